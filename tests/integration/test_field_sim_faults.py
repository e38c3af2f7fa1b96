"""Faults on the whole chain over real Zenoh: a link cut mid-row, GPS drop-outs of 3 s and
10 s, an agent killed and restarted. One faulted mission on a small field; each test checks
one fault's effect on the vehicle's true state and on the base's records."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray

from agbot.field_sim import run_field_sim
from planner import plan_mission, read_field
from protocol.mission import Mission
from protocol.plan import CropSpec, SamplingSpec
from protocol.vehicle import VehicleParams
from vehicle_agent.sim.analysis import wheel_lane_offsets
from vehicle_agent.sim.harness import Faults, FieldSimSummary
from vehicle_agent.sim.simulator import TELEMETRY_COLUMNS

pytestmark = pytest.mark.slow  # one faulted mission, 16 s, shared by the module

# Times on this mission's own timeline, which the sensors' noise decides (re-timed for the
# EKF and the harsh sensors, then for photos taken at rest: a sample leg now hands over once
# the vehicle is below 0.05 m/s, which can be later than before and shifts what follows).
# Not lane 9: the sideways turn before it takes 13 s (the wheel pair choosing opposite
# branches of a 90 degree crab, issue 14's steering) and hands the lane over 3.8 cm off.
CUT = (133.0, 143.0)  # mid-row: leg 13, a lane from 128 s to 145 s
GPS_SHORT = (227.0, 230.0)  # mid-row: leg 22, at speed from 226 s to 232 s (after the cut)
GPS_LONG = (284.0, 294.0)  # mid-row: leg 27, a lane from 282 s to 297 s
KILL = 400.0
LINK_TIMEOUT = 2.0
GPS_LIMIT = 5.0
V = TELEMETRY_COLUMNS.index("v")
LEG = TELEMETRY_COLUMNS.index("leg")


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


class Run:
    def __init__(self, out: Path, summary: FieldSimSummary) -> None:
        self.out, self.summary = out, summary
        self.mission = Mission.model_validate_json((out / "mission.json").read_text())
        self.tel: NDArray[np.float64] = np.loadtxt(out / "telemetry.csv", delimiter=",", skiprows=1)
        self.events = _rows(out / "events.csv")
        self.legs = _rows(out / "legs.csv")

    def window(self, t0: float, t1: float) -> NDArray[np.float64]:
        t = self.tel[:, 0]
        return self.tel[(t >= t0) & (t <= t1)]

    def stops(self, reason: str) -> list[float]:
        return [
            float(e["t"])
            for e in self.events
            if e["kind"] == "stop" and e["detail"].startswith(reason)
        ]


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    tmp = tmp_path_factory.mktemp("faults")
    lon, lat, dlon, dlat = 5.0, 52.0, 0.0006, 0.0003  # about 41 m by 33 m
    ring = [[lon, lat], [lon + dlon, lat], [lon + dlon, lat + dlat], [lon, lat + dlat], [lon, lat]]
    field = tmp / "field.geojson"
    field.write_text(json.dumps({"type": "Polygon", "coordinates": [ring]}))
    plan = plan_mission(
        read_field(field),
        CropSpec(row_spacing=0.5, sowing_direction_deg=0.0),
        sampling=SamplingSpec(spacing_m=10.0),
    )
    faults = Faults(link_cuts=[CUT], gps_outages=[GPS_SHORT, GPS_LONG], agent_restarts=[KILL])
    out = tmp / "run"
    summary = run_field_sim(plan, out, row_spacing=0.5, faults=faults, report=lambda m: None)
    return Run(out, summary)


def test_the_faulted_mission_still_matches_the_plan(run: Run) -> None:
    s = run.summary
    assert s.completed and s.record_equals_plan and s.every_sample_photographed
    photos = _rows(run.out / "photos.csv")
    assert len(photos) == len({p["sample_id"] for p in photos}) == s.samples_planned
    assert [int(r["seq"]) for r in run.legs] == list(range(len(run.mission.legs)))


def test_link_cut_mid_row_stops_holds_and_resumes_the_same_leg(run: Run) -> None:
    t0, t1 = CUT
    (stop,) = run.stops("link_lost")
    assert t0 < stop <= t0 + LINK_TIMEOUT + 0.05  # the last answer came before the cut
    seq = int(run.window(t0, t0 + 0.1)[0, LEG])
    assert run.mission.legs[seq].kind == "lane"
    # at rest within 1 s of the timeout, and held there until the link is back
    held = run.window(stop + 1.0, t1)
    assert np.abs(held[:, V]).max() < 0.01
    moved = np.hypot(*(held[-1, 1:3] - held[0, 1:3]))
    assert moved < 0.01
    # the operator's resume (sent once the link was back) is accepted, then the same leg goes on
    resume = [e for e in run.events if e["kind"] == "command" and e["detail"].startswith("resume")]
    assert resume and resume[0]["detail"] == "resume (accepted)"
    assert t1 <= float(resume[0]["t"]) < t1 + 2.0
    after = run.window(float(resume[0]["t"]), float(resume[0]["t"]) + 3.0)
    assert set(after[:, LEG].astype(int)) == {seq} and after[-1, V] > 0.5
    # the leg was served once: the cut did not make the base serve it again
    assert int(run.legs[seq]["attempts"]) == 1
    # wheels stayed in their lanes through the stop and the restart
    lane = run.mission.legs[seq].potential
    rows = run.tel[run.tel[:, LEG] == seq]
    assert np.abs(wheel_lane_offsets(rows, lane, VehicleParams())).max() < 0.03  # type: ignore[arg-type]


def test_a_3_s_gps_drop_out_is_driven_through_by_dead_reckoning(run: Run) -> None:
    t0, t1 = GPS_SHORT
    assert not [t for t in run.stops("gps_lost") if t0 <= t <= t1 + 1.0]
    rows = run.window(t0, t1 + 1.0)
    seq = int(rows[0, LEG])
    assert run.mission.legs[seq].kind == "lane" and set(rows[:, LEG].astype(int)) == {seq}
    assert rows[:, V].min() > 0.95  # it kept driving at speed
    off = wheel_lane_offsets(rows, run.mission.legs[seq].potential, VehicleParams())  # type: ignore[arg-type]
    assert np.abs(off).max() < 0.05


def test_a_10_s_gps_drop_out_stops_at_the_limit_and_goes_on_when_the_fix_returns(
    run: Run,
) -> None:
    t0, t1 = GPS_LONG
    (stop,) = run.stops("gps_lost")
    assert t0 + GPS_LIMIT <= stop <= t0 + GPS_LIMIT + 0.05
    assert np.abs(run.window(stop + 1.0, t1)[:, V]).max() < 0.01
    clear = [
        float(e["t"]) for e in run.events if e["kind"] == "clear" and e["detail"].startswith("gps")
    ]
    assert clear and t1 <= clear[0] <= t1 + 0.1  # by itself, no operator needed
    assert run.window(clear[0] + 2.0, clear[0] + 4.0)[:, V].max() > 0.5


def test_an_agent_killed_mid_leg_resumes_at_the_next_undone_leg(run: Run) -> None:
    kinds = [(e["kind"], e["detail"]) for e in run.events]
    assert ("fault", "agent killed") in kinds and ("fault", "agent started") in kinds
    assert run.summary.agent_restarts == 1
    seq = int(run.window(KILL - 0.05, KILL)[0, LEG])
    # the leg in progress was served again (to the new agent) and completed once
    assert int(run.legs[seq]["attempts"]) == 2
    assert sum(int(r["attempts"]) for r in run.legs) == len(run.legs) + 1
    # propulsion was off while the agent was down: it rolled to a stop
    down = run.window(KILL + 1.5, KILL + 3.0)
    assert np.abs(down[:, V]).max() < 0.01
