"""Open-loop model runs as in the thesis's model verification (figure 5.5).

Input rows `t,V1,V2,V3,V4,beta1,beta2` (optional `x,y,theta` on the first row give the start
pose): voltages are held from each row to the next; wheels 1 and 2 are steered as measured,
linearly in time between rows; wheels 3 and 4 follow the ICR. The vehicle starts at rest.
Output rows at the input's times: `t,x,y,theta,v,omega,beta1..4,phidot1..4` (v the
translational speed, omega the yaw rate, phidot the wheel speeds).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
from numpy.typing import NDArray

from protocol.vehicle import VehicleParams
from vehicle_agent import accel
from vehicle_agent.model.kinematics import PAIR_12
from vehicle_agent.sim.plant import STATE_COLUMNS, Loads, Plant, PlantState

INPUT_COLUMNS = ("t", "V1", "V2", "V3", "V4", "beta1", "beta2")
POSE_COLUMNS = ("x", "y", "theta")
OUTPUT_COLUMNS = (*STATE_COLUMNS, "phidot1", "phidot2", "phidot3", "phidot4")
Array = NDArray[np.float64]


class ReplayInputError(ValueError):
    """A problem with the replay input, naming the row and column at fault."""


@dataclass(frozen=True)
class ReplayInput:
    """t (n,), volts (n, 4), beta12 (n, 2), start pose (x, y, theta)."""

    t: Array
    volts: Array
    beta12: Array
    start: tuple[float, float, float]


def read_inputs(path: str | Path) -> ReplayInput:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise ReplayInputError(f"{p}: cannot read: {e.strerror or e}") from e
    rows = list(csv.reader(line for line in text.splitlines() if line.strip()))
    if not rows:
        raise ReplayInputError(f"{p}: empty file; expected a header {','.join(INPUT_COLUMNS)}")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in INPUT_COLUMNS if c not in header]
    if missing:
        raise ReplayInputError(
            f"{p}: missing column(s) {', '.join(missing)} (header: {','.join(header)})"
        )
    idx = {c: header.index(c) for c in header}
    if len(rows) < 3:
        raise ReplayInputError(f"{p}: need at least two data rows, got {len(rows) - 1}")
    data: list[list[float]] = []
    start = [0.0, 0.0, 0.0]
    for n, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ReplayInputError(f"{p}: line {n}: {len(row)} fields, header has {len(header)}")
        vals = []
        for c in INPUT_COLUMNS:
            cell = row[idx[c]].strip()
            try:
                v = float(cell)
            except ValueError:
                raise ReplayInputError(
                    f"{p}: line {n}, column {c}: {cell!r} is not a number"
                ) from None
            if not math.isfinite(v):
                raise ReplayInputError(f"{p}: line {n}, column {c}: {cell!r} is not finite")
            vals.append(v)
        if n == 2:
            for k, c in enumerate(POSE_COLUMNS):
                if c in idx and row[idx[c]].strip():
                    try:
                        start[k] = float(row[idx[c]])
                    except ValueError:
                        raise ReplayInputError(
                            f"{p}: line 2, column {c}: {row[idx[c]]!r} is not a number"
                        ) from None
        data.append(vals)
    a = np.array(data)
    dt = np.diff(a[:, 0])
    bad = np.nonzero(dt <= 0)[0]
    if bad.size:
        i = int(bad[0])
        raise ReplayInputError(
            f"{p}: line {i + 3}, column t: times must increase ({a[i, 0]} then {a[i + 1, 0]})"
        )
    return ReplayInput(a[:, 0], a[:, 1:5], a[:, 5:7], (start[0], start[1], start[2]))


def replay(
    inp: ReplayInput,
    params: VehicleParams,
    *,
    static_friction: bool = True,
    max_step: float = 0.01,
    accelerated: bool = True,
) -> Array:
    """Integrate the model through the inputs; returns (n, 14) in OUTPUT_COLUMNS order."""
    # the compiled plant when built and fresh (vehicle_agent.accel), unless told otherwise
    impl: ModuleType = accel.load("plant", accelerated=accelerated)
    plant: Plant = impl.Plant(params, static_friction=static_friction)
    b0 = inp.beta12[0]
    state: PlantState = plant.settle(
        impl.PlantState(
            x=inp.start[0],
            y=inp.start[1],
            theta=inp.start[2],
            beta=[float(b0[0]), float(b0[1]), float(b0[0]), float(b0[0])],
            pair=PAIR_12,
        )
    )
    out = np.empty((len(inp.t), len(OUTPUT_COLUMNS)))
    out[0] = _row(float(inp.t[0]), state, params)
    loads: Loads = impl.Loads()
    for k in range(len(inp.t) - 1):
        t0, t1 = float(inp.t[k]), float(inp.t[k + 1])
        n = max(1, math.ceil((t1 - t0) / max_step - 1e-9))
        h = (t1 - t0) / n
        ba, bb = inp.beta12[k], inp.beta12[k + 1]
        volts = [float(v) for v in inp.volts[k]]
        for j in range(n):
            fa, fb = j / n, (j + 1) / n
            m0 = (float(ba[0] + fa * (bb[0] - ba[0])), float(ba[1] + fa * (bb[1] - ba[1])))
            m1 = (float(ba[0] + fb * (bb[0] - ba[0])), float(ba[1] + fb * (bb[1] - ba[1])))
            state = plant.advance(state, h, volts, loads, impl.linear_masters(m0, m1, h))
        out[k + 1] = _row(t1, state, params)
    return out


def _row(t: float, s: PlantState, params: VehicleParams) -> tuple[float, ...]:
    kin = s.kin
    assert kin is not None
    k = kin.upsilon * s.p1
    return (
        t,
        s.x,
        s.y,
        s.theta,
        abs(k) * kin.sxy,
        k * kin.sigma[2],
        *s.beta,
        *(xi * k / params.r_w for xi in kin.x),
    )


def write_csv(path: str | Path, columns: tuple[str, ...], rows: Array) -> None:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(columns)
        for r in rows:
            w.writerow([f"{v:.9g}" for v in r])
