"""Mission rehearsal: the whole plan driven in simulation before the vehicle leaves the yard.

The real `Autopilot`, the EKF on the chosen sensor profile and the plant (static friction,
the field's slope when known) drive every leg of a mission in order, as `agbot field-sim`
does but without the base station and the link. Per leg it records when it began and
ended, whether it converged (or why not: stalled, timed out, left its tolerance, too fast
for the vehicle, into a keep-out area), its lane error, its distance off the planned path
and the battery energy from the motor model (`vehicle_agent.model.energy`).

Speed: the mission is cut into segments at legs that begin at rest (a sample leg's stop for
its photo) where it can be, else at any leg whose planned end pose is known; each segment
is driven from its first leg's planned start pose at rest, so segments run in parallel
worker processes (`workers`). One worker drives the mission as one chain wherever a
segment's planned time allows (the simulator's clock spans 24 h). The start error the
previous leg would leave is lost at a cut: within a done_when's tolerance at a stop.

Memory is bounded by the longest leg: each leg's telemetry is reduced to its figures, a
path decimated to about one point a second and the runs of wheels outside their inter-row
spaces, then dropped.
"""

from __future__ import annotations

import csv
import gc
import itertools
import json
import math
import multiprocessing as mp
import resource
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from queue import Empty
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray
from shapely import contains_xy
from shapely.geometry import Polygon
from shapely.prepared import prep

from geo import Projector
from protocol.geometry import Pose2D
from protocol.mission import AtRest, Mission, MissionLeg
from protocol.potentials import ArcPotential, LinePotential, PointPotential, SumPotential
from protocol.vehicle import VehicleParams
from vehicle_agent.control.legs import end_pose
from vehicle_agent.control.potentials import leg_end
from vehicle_agent.platforms.sim import SimPlatform, world_for
from vehicle_agent.sim.analysis import wheel_lane_offsets, wheel_positions
from vehicle_agent.sim.scenario import Disturbances
from vehicle_agent.sim.sensors import SensorConfig

Array = NDArray[np.float64]
Progress = Callable[[int, int, float], None]  # legs done, legs in all, simulated s so far

_STALL_SPEED = 0.01  # [m/s]: slower than this counts as standing
_STALL_S = 20.0  # standing this long on an unfinished leg is a stall (aligning takes < 10 s)
_SEGMENT_MAX_S = 12 * 3600.0  # planned time per segment: well inside the simulator's 24 h
_PATH_EVERY_S = 1.0  # the kept path's spacing in time
_P95_BIN_M = 1e-4  # the lane error histogram's bins, up to _P95_MAX_M
_P95_MAX_M = 1.0
_DAMAGE_MAX = 20_000  # damage runs kept (farm scale: a bad mission is flagged long before)


@dataclass(frozen=True)
class RehearsalConfig:
    """How to rehearse. `row_spacing` [m]: the crop's, for the wheels' inter-row spaces.
    `slope_deg` and `downhill_heading` [rad]: the field's slope when known. `keep_out`:
    polygons (local metres) the vehicle must not enter (the field's holes).
    `off_path_limit_m`: a path leg whose centre gets further than this from its line or
    arc has left its tolerance."""

    row_spacing: float
    params: VehicleParams = field(default_factory=VehicleParams)
    sensors: Literal["ideal", "realistic"] | SensorConfig = "realistic"
    seed: int = 0
    slope_deg: float = 0.0
    downhill_heading: float = 0.0
    keep_out: tuple[Polygon, ...] = ()
    off_path_limit_m: float = 0.5
    row_camera: bool = True
    accelerated: bool = True  # False: the pure-Python modules (vehicle_agent.accel)


@dataclass(frozen=True)
class LegResult:
    """One leg as rehearsed; times from the mission's start [s]."""

    seq: int
    kind: str
    start_s: float
    end_s: float
    converged: bool
    reason: str | None
    lane_rms_m: float | None
    max_off_m: float | None
    energy_wh: float
    distance_m: float


@dataclass
class _LaneStats:
    """Wheel lane offsets over lane legs: sums for the RMS, a histogram for the p95."""

    n: int = 0
    sq: float = 0.0
    hist: Array = field(
        default_factory=lambda: np.zeros(round(_P95_MAX_M / _P95_BIN_M) + 1, dtype=np.float64)
    )

    def add(self, off: Array) -> None:
        a = np.abs(off).ravel()
        self.n += a.size
        # no BLAS (np.dot): OpenBLAS's threads spin on for milliseconds after each call,
        # taking the core of the other rehearsal worker
        self.sq += float(np.square(a).sum())
        idx = np.minimum((a / _P95_BIN_M).astype(np.int64), self.hist.size - 1)
        self.hist += np.bincount(idx, minlength=self.hist.size)

    def merge(self, other: _LaneStats) -> None:
        self.n += other.n
        self.sq += other.sq
        self.hist += other.hist

    @property
    def rms(self) -> float:
        return math.sqrt(self.sq / self.n) if self.n else math.nan

    @property
    def p95(self) -> float:
        if not self.n:
            return math.nan
        k = int(np.searchsorted(np.cumsum(self.hist), 0.95 * self.n))
        return (k + 1) * _P95_BIN_M


@dataclass
class SegmentResult:
    """A run of consecutive legs driven as one chain. `path`: (m, 5) rows of t, x, y, the
    worst wheel's lane error (NaN off lanes) and seq. `damage`: wheel tracks (k, 2) where a
    wheel was outside its inter-row space. Times from the segment's start."""

    legs: list[LegResult]
    duration_s: float
    steps: int
    lanes: _LaneStats
    path: Array
    damage: list[Array]
    wheel_crossings: int
    implementation: str


@dataclass
class Rehearsal(SegmentResult):
    """The whole mission rehearsed: its segments put back in order on one clock, times
    from the mission's start."""

    mission: Mission = field(kw_only=True)
    config: RehearsalConfig = field(kw_only=True)
    wall_s: float = field(kw_only=True)
    cpu_s: float = field(kw_only=True)  # this process's and its workers' (a loaded machine's
    # wall time hides how fast the rehearsal itself is)
    workers: int = field(kw_only=True)

    @property
    def failed(self) -> list[LegResult]:
        return [r for r in self.legs if not r.converged]

    def samples(self) -> tuple[list[str], list[str]]:
        """The sample ids reached (their leg converged) and missed."""
        ok = {r.seq for r in self.legs if r.converged}
        reached: list[str] = []
        missed: list[str] = []
        for leg in self.mission.legs:
            for a in leg.actions:
                (reached if leg.seq in ok else missed).append(a.sample_id)
        return reached, missed

    def summary(self) -> dict[str, Any]:
        """summary.json's figures."""
        p = self.config.params
        energy = sum(r.energy_wh for r in self.legs)
        reached, missed = self.samples()
        return {
            "mission_id": self.mission.mission_id,
            "duration_s": round(self.duration_s, 2),
            "distance_m": round(sum(r.distance_m for r in self.legs), 2),
            "energy_wh": round(energy, 2),
            "battery_used_pct": round(100.0 * energy / p.battery_wh, 2),
            "battery_ok": energy <= p.usable_wh,
            "legs": len(self.legs),
            "legs_failed": [
                {"seq": r.seq, "kind": r.kind, "reason": r.reason} for r in self.failed
            ],
            "samples_total": len(reached) + len(missed),
            "samples_reached": len(reached),
            "samples_missed": missed,
            "lane_error_rms_m": _round(self.lanes.rms, 5),
            "lane_error_p95_m": _round(self.lanes.p95, 5),
            "max_off_path_m": _round(
                max((r.max_off_m for r in self.legs if r.max_off_m is not None), default=0.0),
                4,
            ),
            "wheel_crossings": self.wheel_crossings,
            "planned_duration_s": round(self.mission.stats.estimated_time_s, 2),
            "planned_distance_m": round(self.mission.stats.path_length_m, 2),
            "wall_s": round(self.wall_s, 2),
            "cpu_s": round(self.cpu_s, 2),
            "vehicle_steps_per_cpu_s": round(self.steps / self.cpu_s) if self.cpu_s > 0 else None,
            "vehicle_steps": self.steps,
            "vehicle_steps_per_s": round(self.steps / self.wall_s) if self.wall_s > 0 else None,
            "workers": self.workers,
            "implementation": self.implementation,
        }


def _round(v: float, nd: int) -> float | None:
    return round(v, nd) if math.isfinite(v) else None


def top_speed(params: VehicleParams, *, slope_deg: float = 0.0) -> float:
    """The straight line's steady speed at full voltage against static friction and uphill
    on `slope_deg` (5.11 at rest: 4 (D1 Vmax - tau_s0) / r_w = D2 v 4 / r_w^2 + m g sin a)."""
    push = 4.0 * (params.d1 * params.voltage_max - params.tau_s0) / params.r_w
    pull = params.mass * 9.81 * math.sin(math.radians(abs(slope_deg)))
    return max(push - pull, 0.0) * params.r_w**2 / (4.0 * params.d2)


def planned_start(mission: Mission, seq: int, params: VehicleParams | None = None) -> Pose2D | None:
    """Where leg `seq` begins as planned: the set-off pose, or the previous leg's end with
    the body as it drove that leg (`end_pose`: a lane driven backwards ends facing back)."""
    if seq == 0:
        return mission.set_off
    return end_pose(mission.legs[seq - 1].potential, params or VehicleParams())


def _leg_length(leg: MissionLeg, start: tuple[float, float]) -> float:
    pot = leg.potential
    if isinstance(pot, SumPotential):
        pot = pot.terms[0]
    if isinstance(pot, LinePotential | ArcPotential):
        return float(pot.length)
    if isinstance(pot, PointPotential):
        return math.dist(start, (pot.target.x, pot.target.y))
    return 0.0


def _leg_speed(leg: MissionLeg) -> float:
    v = leg.controller.v_ref
    return v if v is not None and v > 0.05 else 0.5


def planned_times(mission: Mission) -> list[float]:
    """Each leg's length over its reference speed [s]: the budgets and the cuts use them."""
    out = []
    at = (mission.set_off.x, mission.set_off.y) if mission.set_off else (0.0, 0.0)
    for leg in mission.legs:
        out.append(_leg_length(leg, at) / _leg_speed(leg))
        end = leg_end(leg.potential)
        if end is not None:
            at = (end[0], end[1])
    return out


def segments(mission: Mission, *, parts: int) -> list[range]:
    """The mission's legs cut into about `parts` runs of similar planned time (more where a
    run would be longer than `_SEGMENT_MAX_S`), each beginning where its start pose is known;
    cuts prefer legs that begin at rest."""
    times = planned_times(mission)
    n = len(times)
    total = sum(times)
    parts = max(parts, math.ceil(total / _SEGMENT_MAX_S), 1)
    at_rest = [k for k in range(1, n) if isinstance(mission.legs[k - 1].done_when, AtRest)]
    # where the start is known: the leg before ends at a known pose (its heading not needed)
    known = [k for k in range(1, n) if leg_end(mission.legs[k - 1].potential) is not None]
    cuts: list[int] = []
    acc = np.cumsum(times)
    for j in range(1, parts):
        goal = total * j / parts
        slack = 0.25 * total / parts  # how far a cut may move to reach a stop
        near = [k for k in at_rest if abs(acc[k - 1] - goal) <= slack]
        pool = near or known
        if not pool:
            break
        k = min(pool, key=lambda k: abs(acc[k - 1] - goal))
        if (not cuts or k > cuts[-1]) and k < n:
            cuts.append(k)
    bounds = [0, *cuts, n]
    return [range(a, b) for a, b in itertools.pairwise(bounds) if b > a]


class _Geometry:
    """Where the vehicle may not go, prepared once per segment."""

    def __init__(self, mission: Mission, config: RehearsalConfig) -> None:
        self.keep_out = [prep(p) for p in config.keep_out]
        self.keep_out_raw = list(config.keep_out)
        g = mission.geofence
        self.fence = Polygon(g.boundary).buffer(g.margin) if g is not None else None

    def violation(self, x: Array, y: Array) -> str | None:
        for poly in self.keep_out_raw:
            inside = contains_xy(poly, x, y)
            if inside.any():
                i = int(np.argmax(inside))
                return f"entered a keep-out area (a hole in the field) at ({x[i]:.1f}, {y[i]:.1f})"
        if self.fence is not None:
            inside = contains_xy(self.fence, x, y)
            if not inside.all():
                i = int(np.argmin(inside))
                return f"left the geofence at ({x[i]:.1f}, {y[i]:.1f})"
        return None


def _off_path(leg: MissionLeg, x: Array, y: Array) -> Array | None:
    """The centre's distance from the leg's planned line or arc [m] (None for a point)."""
    pot = leg.potential
    if isinstance(pot, SumPotential):
        pot = pot.terms[0]
    if isinstance(pot, LinePotential):
        h = pot.heading
        dx, dy = x - pot.origin.x, y - pot.origin.y
        along = np.clip(math.cos(h) * dx + math.sin(h) * dy, 0.0, pot.length)
        px = pot.origin.x + along * math.cos(h)
        py = pot.origin.y + along * math.sin(h)
        out: Array = np.hypot(x - px, y - py)
        return out
    if isinstance(pot, ArcPotential):
        r: Array = np.abs(np.hypot(x - pot.center.x, y - pot.center.y) - pot.radius)
        return r
    return None


def _wheel_across(tel: Array, params: VehicleParams, heading: float) -> Array:
    """Each wheel's position across the rows (m, 4) [m], the rows running along `heading`."""
    wx, wy = wheel_positions(tel[:, 1], tel[:, 2], tel[:, 3], params)
    out: Array = -math.sin(heading) * wx + math.cos(heading) * wy
    return out


class _SegmentDriver:
    """One segment: a fresh simulated vehicle at its first leg's planned start, at rest."""

    def __init__(
        self, mission: Mission, seqs: range, config: RehearsalConfig, start: Pose2D
    ) -> None:
        self.mission, self.seqs, self.config = mission, seqs, config
        p = config.params
        self.world = world_for(mission.legs, row_spacing=config.row_spacing, track=p.track)
        self.platform = self._platform(seqs.start, start)
        self.t_base = 0.0  # the earlier platforms' time (a failed leg ends one)
        self.steps = 0
        self.geometry = _Geometry(mission, config)
        self.times = planned_times(mission)
        self.lanes = _LaneStats()
        self.path: list[Array] = []
        self.damage: list[Array] = []
        self.crossings = 0
        # the rows' pattern across: row k at row0 + k spacing (the world's, as planned)
        self.row0 = self.world.row_offsets[0]
        self.row_heading = self.world.heading
        self.top = top_speed(p, slope_deg=config.slope_deg)

    def _platform(self, seq: int, start: Pose2D) -> SimPlatform:
        c = self.config
        return SimPlatform(
            self.mission.legs[seq],
            start=start,
            world=self.world,
            params=c.params,
            sensors=c.sensors,
            seed=c.seed + seq,
            disturbances=Disturbances(slope_deg=c.slope_deg, downhill_heading=c.downhill_heading),
            row_camera=c.row_camera,
            accelerated=c.accelerated,
            record="path",  # a leg is reduced to its pose and speed
        )

    @property
    def time(self) -> float:
        return self.t_base + self.platform.time

    def run(self, progress: Callable[[int, float], None]) -> SegmentResult:
        results = []
        for seq in self.seqs:
            r, ended = self._leg(self.mission.legs[seq])
            results.append(r)
            progress(seq, self.time)
            if not ended and seq + 1 < self.seqs.stop:
                self._restart(seq + 1)
        sim = self.platform.sim
        self.steps += self.platform._k
        return SegmentResult(
            legs=results,
            duration_s=self.time,
            steps=self.steps,
            lanes=self.lanes,
            path=np.concatenate(self.path) if self.path else np.zeros((0, 5)),
            damage=self.damage,
            wheel_crossings=self.crossings,
            implementation=sim.implementation,
        )

    def _restart(self, seq: int) -> None:
        """After a leg that did not end, the vehicle is put at the next one's planned start
        (where it is, if that is not known), at rest: the autopilot would not go on."""
        s = self.platform.sim.state
        start = planned_start(self.mission, seq, self.config.params) or Pose2D(
            x=s.x, y=s.y, theta=s.theta
        )
        self.t_base += self.platform.time
        self.steps += self.platform._k
        self.platform = self._platform(seq, start)

    def _leg(self, leg: MissionLeg) -> tuple[LegResult, bool]:
        """The leg driven, and whether it ended (the autopilot can go on to the next)."""
        pf = self.platform
        sim = pf.sim
        budget = 60.0 + 3.0 * self.times[leg.seq]
        t_start = self.time
        pf.begin_leg(leg)
        energy0 = pf.energy_j
        reason: str | None = None
        dt = sim.dt
        why = pf.drive_ticks(budget_s=budget, still_speed=_STALL_SPEED, still_s=_STALL_S)
        if why == "timed out":
            reason = f"timed out after {budget:.0f} s (planned {self.times[leg.seq]:.0f} s)"
        elif why == "stood":
            reason = self._stall_reason(leg)
        end = pf.leg_end()
        tel = sim.path()
        # the leg's figures are taken: its telemetry goes (memory bounded by one leg)
        sim.clear_logs()
        energy_j = pf.energy_j - energy0
        lane_rms, max_off, reason = self._figures(leg, tel, reason)
        if reason is not None:
            reason += self._slope_note(leg)
        t_end = self.time if end is None else self.t_base + end
        dist = float(np.sum(np.abs(tel[:, 4]))) * dt if len(tel) else 0.0
        return LegResult(
            seq=leg.seq,
            kind=leg.kind,
            start_s=t_start,
            end_s=t_end,
            converged=end is not None and reason is None,
            reason=reason,
            lane_rms_m=lane_rms,
            max_off_m=max_off,
            energy_wh=energy_j / 3600.0,
            distance_m=dist,
        ), end is not None

    def _stall_reason(self, leg: MissionLeg) -> str:
        return f"stalled: standing for {_STALL_S:.0f} s short of its end"

    def _slope_note(self, leg: MissionLeg) -> str:
        """Why a leg up the slope could not be driven, when the slope is the reason."""
        c, p = self.config, self.config.params
        pot = leg.potential
        heading = pot.heading if isinstance(pot, LinePotential) else None
        if not c.slope_deg or heading is None:
            return ""
        up = -math.cos(heading - c.downhill_heading)  # 1: straight up the slope
        need = p.mass * 9.81 * math.sin(math.radians(c.slope_deg)) * max(up, 0.0)
        give = 4.0 * (p.d1 * p.voltage_max - p.tau_s0) / p.r_w
        if need <= give:
            return ""
        return (
            f" (up a {c.slope_deg:g} degree slope: it pulls {need:.0f} N back, the motors"
            f" push at most {give:.0f} N)"
        )

    def _figures(
        self, leg: MissionLeg, tel: Array, reason: str | None
    ) -> tuple[float | None, float | None, str | None]:
        """The leg's lane RMS, its worst distance off the path and a reason it failed, if it
        did; the path, the damage and the crossings are kept."""
        if not len(tel):
            return None, None, reason
        p = self.config.params
        x, y = tel[:, 1], tel[:, 2]
        worst = np.full(len(tel), np.nan)
        lane_rms: float | None = None
        pot = leg.potential
        if leg.kind == "lane" and isinstance(pot, LinePotential):
            off = wheel_lane_offsets(tel, pot, p)
            self.lanes.add(off)
            lane_rms = float(np.sqrt(np.mean(off * off)))
            worst = np.abs(off).max(axis=1)
            self._damage(tel, off)
        d = _off_path(leg, x, y)
        max_off = float(d.max()) if d is not None else None
        if reason is None:
            reason = self.geometry.violation(x[::5], y[::5])
        limit = self.config.off_path_limit_m
        if reason is None and max_off is not None and max_off > limit:
            reason = f"left its tolerance: {max_off:.2f} m off its path (limit {limit:g} m)"
        v_ref = leg.controller.v_ref
        if reason is None and v_ref is not None and v_ref > self.top:
            reached = float(np.abs(tel[:, 4]).max())
            reason = (
                f"speed above the vehicle's limit: v_ref {v_ref:g} m/s, top speed "
                f"{self.top:.2f} m/s (reached {reached:.2f} m/s)"
            )
        every = max(1, round(_PATH_EVERY_S / self.platform.sim.dt))
        keep = np.r_[np.arange(0, len(tel), every), len(tel) - 1]
        self.path.append(
            np.column_stack(
                [tel[keep, 0], x[keep], y[keep], worst[keep], np.full(len(keep), leg.seq)]
            )
        )
        return lane_rms, max_off, reason

    def _damage(self, tel: Array, off: Array) -> None:
        """Count each wheel's crossings of crop rows and keep its tracks outside its space."""
        p = self.config.params
        half_gap = 0.5 * (self.config.row_spacing - p.wheel_width)
        across = _wheel_across(tel, p, self.row_heading)
        band = np.floor((across - self.row0) / self.config.row_spacing)
        self.crossings += int(np.count_nonzero(np.diff(band, axis=0)))
        out = np.abs(off) > half_gap
        if not out.any() or len(self.damage) >= _DAMAGE_MAX:
            return
        wx, wy = wheel_positions(tel[:, 1], tel[:, 2], tel[:, 3], p)
        for i in range(4):
            for a, b in _runs(out[:, i]):
                idx = np.r_[np.arange(a, b, 5), b - 1]
                track = np.column_stack([wx[idx, i], wy[idx, i]])
                if len(track) == 1:
                    track = np.vstack([track, track])
                self.damage.append(track)


def _runs(mask: NDArray[np.bool_]) -> Iterator[tuple[int, int]]:
    """The [start, end) index ranges where `mask` is True."""
    m = np.r_[False, mask, False].astype(np.int8)
    edges = np.flatnonzero(np.diff(m))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        yield int(a), int(b)


def drive_segment(
    mission: Mission,
    seqs: range,
    config: RehearsalConfig,
    progress: Callable[[int, float], None] | None = None,
) -> SegmentResult:
    """Drive legs `seqs` of `mission` as one chain from the first one's planned start."""
    start = planned_start(mission, seqs.start, config.params)
    if start is None:
        start = Pose2D(x=0.0, y=0.0, theta=0.0)
    gc_was = gc.isenabled()
    gc.disable()  # many small acyclic objects per tick: refcounting frees them
    try:
        return _SegmentDriver(mission, seqs, config, start).run(progress or (lambda s, t: None))
    finally:
        if gc_was:
            gc.enable()


def _drive_in_worker(
    mission: Mission, seqs: range, config: RehearsalConfig, queue: Any
) -> SegmentResult:
    return drive_segment(mission, seqs, config, lambda seq, t: queue.put((seq, t)))


def rehearse(
    mission: Mission,
    config: RehearsalConfig,
    *,
    workers: int = 1,
    progress: Progress | None = None,
) -> Rehearsal:
    """Rehearse `mission`: its segments on `workers` processes (1: in this one)."""
    if not mission.legs:
        raise ValueError("the mission has no legs")
    wall0, cpu0 = time.perf_counter(), _cpu_s()
    n = len(mission.legs)
    report = progress or (lambda k, n, t: None)
    parts = segments(mission, parts=1 if workers <= 1 else 4 * workers)
    done = 0
    results: dict[int, SegmentResult] = {}
    if workers <= 1:
        for seg in parts:
            base = done

            def tick(seq: int, t: float, seg: range = seg, base: int = base) -> None:
                report(base + seq - seg.start + 1, n, t)

            results[seg.start] = drive_segment(mission, seg, config, tick)
            done += len(seg)
    else:
        ctx = mp.get_context("fork")  # the mission and the compiled modules inherited
        with ctx.Manager() as manager, ProcessPoolExecutor(workers, mp_context=ctx) as pool:
            queue = manager.Queue()
            futures = {pool.submit(_drive_in_worker, mission, s, config, queue): s for s in parts}
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, timeout=0.5)
                for f in finished:
                    results[futures[f].start] = f.result()
                drained = 0
                while True:
                    try:
                        queue.get_nowait()
                    except Empty:
                        break
                    drained += 1
                if drained:
                    done += drained
                    report(min(done, n), n, 0.0)
    wall, cpu = time.perf_counter() - wall0, _cpu_s() - cpu0
    return _assemble(mission, config, parts, results, wall, cpu, workers)


def _cpu_s() -> float:
    """CPU seconds of this process and its finished children."""
    me, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _assemble(
    mission: Mission,
    config: RehearsalConfig,
    parts: Sequence[range],
    results: dict[int, SegmentResult],
    wall_s: float,
    cpu_s: float,
    workers: int,
) -> Rehearsal:
    """The segments put back in order on one clock."""
    legs: list[LegResult] = []
    paths, damage = [], []
    lanes = _LaneStats()
    offset = 0.0
    steps = crossings = 0
    impl = "compiled"
    for seg in parts:
        r = results[seg.start]
        for leg in r.legs:
            legs.append(
                LegResult(
                    **{
                        **leg.__dict__,
                        "start_s": leg.start_s + offset,
                        "end_s": leg.end_s + offset,
                    }
                )
            )
        if len(r.path):
            shifted = r.path.copy()
            shifted[:, 0] += offset
            paths.append(shifted)
        damage.extend(r.damage)
        lanes.merge(r.lanes)
        offset += r.duration_s
        steps += r.steps
        crossings += r.wheel_crossings
        if r.implementation != "compiled":
            impl = r.implementation
    return Rehearsal(
        mission=mission,
        config=config,
        legs=legs,
        duration_s=offset,
        steps=steps,
        lanes=lanes,
        path=np.concatenate(paths) if paths else np.zeros((0, 5)),
        damage=damage[:_DAMAGE_MAX],
        wheel_crossings=crossings,
        wall_s=wall_s,
        cpu_s=cpu_s,
        workers=workers,
        implementation=impl,
    )


LEG_COLUMNS = ("seq", "kind", "start_s", "end_s", "converged", "lane_rms_m", "max_off_m",
               "energy_wh", "reason")  # fmt: skip


def write_outputs(r: Rehearsal, out: Path) -> dict[str, Any]:
    """OUT's files: summary.json, legs.csv, damage.geojson, path.geojson and rehearsal.png;
    returns the summary."""
    out.mkdir(parents=True, exist_ok=True)
    summary = r.summary()
    with (out / "legs.csv").open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(LEG_COLUMNS)
        for leg in r.legs:
            w.writerow([leg.seq, leg.kind, f"{leg.start_s:.2f}", f"{leg.end_s:.2f}",
                        int(leg.converged), _cell(leg.lane_rms_m), _cell(leg.max_off_m),
                        f"{leg.energy_wh:.4f}", leg.reason or ""])  # fmt: skip
    (out / "damage.geojson").write_text(json.dumps(damage_geojson(r)) + "\n", encoding="utf-8")
    (out / "path.geojson").write_text(json.dumps(path_geojson(r)) + "\n", encoding="utf-8")
    plot_rehearsal(r, out / "rehearsal.png")
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    return summary


def _cell(v: float | None) -> str:
    return "" if v is None or not math.isfinite(v) else f"{v:.5f}"


def damage_geojson(r: Rehearsal) -> dict[str, Any]:
    """Where wheels left their inter-row spaces on lanes, as WGS84 lines."""
    proj = Projector.from_frame(r.mission.frame)
    feats = []
    for track in r.damage:
        coords = [list(proj.point_to_wgs84(float(x), float(y))) for x, y in track]
        feats.append(
            {
                "type": "Feature",
                "properties": {"kind": "damage", "length_m": round(_length(track), 3)},
                "geometry": {"type": "LineString", "coordinates": coords},
            }
        )
    return {"type": "FeatureCollection", "features": feats}


def path_geojson(r: Rehearsal, *, max_points: int = 20_000) -> dict[str, Any]:
    """The driven path in WGS84, one line per leg (decimated to at most `max_points` in
    all), each with its lane error and whether it converged; the missed samples as points."""
    proj = Projector.from_frame(r.mission.frame)
    path = r.path
    step = max(1, math.ceil(len(path) / max_points))
    by_seq = {leg.seq: leg for leg in r.legs}
    feats: list[dict[str, Any]] = []
    seqs = path[:, 4].astype(int) if len(path) else np.zeros(0, dtype=int)
    for seq in np.unique(seqs):
        rows = path[seqs == seq]
        rows = rows[np.r_[np.arange(0, len(rows), step), len(rows) - 1]]
        if len(rows) < 2:
            rows = np.vstack([rows, rows])
        leg = by_seq.get(int(seq))
        err = rows[:, 3]
        feats.append(
            {
                "type": "Feature",
                "properties": {
                    "kind": "driven",
                    "seq": int(seq),
                    "converged": bool(leg.converged) if leg else False,
                    "lane_error_max_m": _round(float(np.nanmax(err)), 4)
                    if np.isfinite(err).any()
                    else None,
                },
                "geometry": {
                    "type": "LineString",
                    "coordinates": [
                        list(proj.point_to_wgs84(float(x), float(y))) for x, y in rows[:, 1:3]
                    ],
                },
            }
        )
    _, missed = r.samples()
    missing = set(missed)
    for w in r.mission.waypoints:
        if w.kind == "sample" and w.id in missing:
            feats.append(
                {
                    "type": "Feature",
                    "properties": {"kind": "missed_sample", "id": w.id, "seq": w.seq},
                    "geometry": {
                        "type": "Point",
                        "coordinates": list(proj.point_to_wgs84(w.x, w.y)),
                    },
                }
            )
    return {"type": "FeatureCollection", "features": feats}


def _length(track: Array) -> float:
    return float(np.hypot(*np.diff(track, axis=0).T).sum()) if len(track) > 1 else 0.0


def _hmin(seconds: float) -> str:
    """A duration as h:min."""
    m = round(seconds / 60.0)
    return f"{m // 60}:{m % 60:02d} h"


def plot_rehearsal(r: Rehearsal, path: Path) -> None:
    """The field (its geofence ring and keep-out areas), the driven path coloured by the
    worst wheel's lane error (grey off lanes), the damage in red, missed samples and failed
    legs marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    fig, ax = plt.subplots(figsize=(9, 7), layout="constrained")
    g = r.mission.geofence
    if g is not None:
        ring = np.array([*g.boundary, g.boundary[0]])
        ax.plot(ring[:, 0], ring[:, 1], color="#1d3b1d", lw=1.2, label="field")
    for poly in r.config.keep_out:
        hx, hy = poly.exterior.xy
        ax.fill(hx, hy, color="#999999", alpha=0.5, lw=0)
    p = r.path
    if len(p) > 1:
        same = p[1:, 4] == p[:-1, 4]
        segs = np.stack([p[:-1, 1:3], p[1:, 1:3]], axis=1)[same]
        err = p[:-1, 3][same]
        lanes = np.isfinite(err)
        ax.add_collection(LineCollection(segs[~lanes], colors="0.6", linewidths=0.6,
                                         label="driven off the lanes"))  # fmt: skip
        if lanes.any():
            lc = LineCollection(segs[lanes], cmap="viridis", linewidths=1.0,
                                label="driven on the lanes (by lane error)")  # fmt: skip
            lc.set_array(err[lanes] * 100.0)
            lc.set_clim(0.0, max(2.0, float(np.percentile(err[lanes], 99)) * 100.0))
            ax.add_collection(lc)
            fig.colorbar(lc, ax=ax, label="worst wheel's lane error [cm]",
                         location="bottom", shrink=0.6, aspect=40)  # fmt: skip
    for k, track in enumerate(r.damage[:5000]):
        ax.plot(track[:, 0], track[:, 1], color="red", lw=1.5,
                label="wheels outside their spaces" if k == 0 else None)  # fmt: skip
    reached, missed = r.samples()
    got, gone = set(reached), set(missed)
    ok = [(w.x, w.y) for w in r.mission.waypoints if w.kind == "sample" and w.id in got]
    if ok:
        ax.plot(*zip(*ok, strict=True), "o", ms=4, mfc="white", mec="#c00000", mew=1,
                label=f"samples reached ({len(ok)})")  # fmt: skip
    pts = [(w.x, w.y) for w in r.mission.waypoints if w.kind == "sample" and w.id in gone]
    if pts:
        ax.plot(*zip(*pts, strict=True), "x", color="red", ms=8, mew=2,
                label=f"missed samples ({len(pts)})")  # fmt: skip
    ends = [leg_end(r.mission.legs[f.seq].potential) for f in r.failed]
    ends_xy = [(e[0], e[1]) for e in ends if e is not None]
    if ends_xy:
        ax.plot(*zip(*ends_xy, strict=True), "o", mfc="none", mec="red", ms=12, mew=2,
                label=f"failed legs ({len(r.failed)})")  # fmt: skip
    ax.set_aspect("equal")
    ax.autoscale()
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    s = r.summary()
    ax.set_title(
        f"rehearsal: {_hmin(s['duration_s'])} (planned {_hmin(s['planned_duration_s'])}),"
        f" {s['energy_wh']:.0f} Wh ({s['battery_used_pct']:.0f} % of the battery)\n"
        f"{len(r.failed)} of {len(r.legs)} legs failed, {s['samples_reached']} of"
        f" {s['samples_total']} samples reached, lane error RMS"
        f" {100.0 * (s['lane_error_rms_m'] or 0.0):.1f} cm",
        fontsize=10,
    )
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
