"""The simulated vehicle: the closed-loop simulator with legs fed in as the base serves them,
and a camera rendering the synthetic ground under it.

Time is simulated: the link's round trips take no simulated time, so between two legs the
vehicle runs one control tick on the finished leg's hold.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any, Literal

from protocol.geometry import Pose2D
from protocol.mission import Mission, MissionLeg
from protocol.potentials import LinePotential
from protocol.vehicle import VehicleParams
from transport import Callbacks, Handle
from vehicle_agent import accel
from vehicle_agent.control.autopilot import Halt
from vehicle_agent.control.legs import LegFeed, drive_leg
from vehicle_agent.control.manual import ManualInput
from vehicle_agent.estimation.rows import RowPattern
from vehicle_agent.platforms.base import Photo, PlatformTelemetry, settled
from vehicle_agent.sim.camera import CameraModel, SowingDrift, World, png_bytes, render
from vehicle_agent.sim.scenario import Disturbances, Scenario
from vehicle_agent.sim.sensors import SensorConfig
from vehicle_agent.sim.simulator import ENDED, STOOD, TIMED_OUT, Simulation
from vehicle_agent.sim.weeds import WeedField

_MAX_S = 24 * 3600.0
_WHY: dict[int, Literal["ended", "timed out", "stood"]] = {
    ENDED: "ended",
    TIMED_OUT: "timed out",
    STOOD: "stood",
}


class SimPlatform:
    """The simulator as a platform with every capability (`ManualDriving`, `LiveTuning`,
    `SampleCamera`); `sim.tel` holds the true-state telemetry. In lockstep: the plant steps
    one control period per control tick, whatever the wall clock does."""

    lockstep = True

    def __init__(
        self,
        first: MissionLeg,
        *,
        start: Pose2D,
        world: World,
        params: VehicleParams | None = None,
        sensors: Literal["ideal", "realistic"] | SensorConfig = "realistic",
        disturbances: Disturbances | None = None,
        seed: int = 0,
        camera: CameraModel | None = None,
        align_steering_rad: float | None = 0.05,
        row_camera: bool = True,
        accelerated: bool = True,
        record: Literal["full", "path"] = "full",
    ) -> None:
        """`align_steering_rad`: a leg begun at rest first steers to within this of its
        references (None: drive at once); see `Scenario.align_steering_rad`. `row_camera`:
        lane legs follow the rows of `world` as sown, seen by the crop-row camera (the
        world's rows without drift are taken as the plan's). `accelerated`: False runs the
        pure-Python modules even where the compiled ones are built (`vehicle_agent.accel`).
        `record`: the simulator's logging (`Simulation`; "path": `sim.tel` only the pose and
        speed, no diagnostics, so `telemetry()` reports no torques or gradient)."""
        scenario = Scenario(
            duration_s=_MAX_S,
            seed=seed,
            sensors=sensors,
            start=start,
            disturbances=disturbances or Disturbances(),
            legs=[drive_leg(first)],
            align_steering_rad=align_steering_rad,
        )
        rows = None
        if row_camera and world.row_spacing is not None and world.row_offsets:
            planned = RowPattern(world.heading, world.row_offsets[0], world.row_spacing)
            rows = (world, planned)
        # the simulator compiled with the modules it drives when they are (its per-tick glue;
        # vehicle_agent.accel), else the pure one
        simulation: type[Simulation] = accel.load("simulator", accelerated=accelerated).Simulation
        self.sim = simulation(
            scenario, params, stop_last=False, rows=rows, accelerated=accelerated, record=record
        )
        self.params = self.sim.params
        self.legs = LegFeed(self.sim, first.seq, lambda: self.time)
        self.world = world
        self.camera = camera or CameraModel()
        self._k = 0
        self._interrupted = False
        self._ticked = Callbacks[[float]]()

    @property
    def time(self) -> float:
        return self._k * self.sim.dt

    def begin_leg(self, leg: MissionLeg) -> None:
        """Make `leg` the one being driven (the same one again: go on with it)."""
        self.legs.begin(leg)

    def leg_end(self) -> float | None:
        """When the leg being driven was completed, or None while it is not."""
        return self.legs.end()

    def drive_leg(self, leg: MissionLeg, *, budget_s: float) -> float | None:
        self.begin_leg(leg)
        end = self.time + budget_s
        self._interrupted = False
        while not self._done(leg) and self.time < end and not self._interrupted:
            self.tick()
        return self.leg_end() if self._done(leg) else None

    def _done(self, leg: MissionLeg) -> bool:
        return self.leg_end() is not None and settled(leg, self.speed)

    @property
    def tick_late_s(self) -> float:
        return 0.0  # simulated time never runs late

    @property
    def faults(self) -> list[str]:
        return []  # the simulated drive does not fail

    def tick(self) -> None:
        """One control tick on whatever the vehicle is doing (holding, between legs)."""
        sim = self.sim
        if self._k >= sim.n:
            raise RuntimeError("the simulation ran out of time")
        sim.step(self._k)
        self._k += 1
        if len(self._ticked):
            self._ticked(self.time)

    def drive_ticks(
        self, *, budget_s: float, still_speed: float, still_s: float
    ) -> Literal["ended", "timed out", "stood"]:
        """Tick the leg being driven until it ends, `budget_s` has passed, or the vehicle has
        stood (true speed below `still_speed` [m/s]) for `still_s`; say which. With no tick
        listener (the rehearsal) the loop runs inside the simulator, compiled with it."""
        sim = self.sim
        if not len(self._ticked):
            self._k, why = sim.drive(self._k, budget_s, still_speed, still_s)
            return _WHY[why]
        t0 = self.time
        still_since: float | None = None
        while self.leg_end() is None:
            if self.time - t0 >= budget_s:
                return "timed out"
            self.tick()
            if sim.speed < still_speed:
                if still_since is None:
                    still_since = self.time
                elif self.time - still_since >= still_s:
                    return "stood"
            else:
                still_since = None
        return "ended"

    @property
    def energy_j(self) -> float:
        """Drawn from the battery since the start [J] (the motor model's)."""
        return self.sim.energy_j

    def on_tick(self, fn: Callable[[float], None]) -> Handle:
        """Call `fn` with the time [s] after every control tick (the agent publishes from it)."""
        return self._ticked.add(fn)

    def interrupt(self) -> None:
        """Make `drive_leg` return (None) after the current tick."""
        self._interrupted = True

    def stop(self, how: Halt = "brake") -> None:
        self.sim.stop(how)

    def release(self) -> None:
        self.sim.release(self.time)

    def set_overrides(self, overrides: dict[str, Any]) -> None:
        self.sim.set_overrides(overrides)

    def manual(self, inp: ManualInput | None) -> None:
        self.sim.set_manual(inp, self.time)

    @property
    def speed(self) -> float:
        return float(self.sim.est.speed) if hasattr(self.sim, "est") else 0.0

    def telemetry(self) -> PlatformTelemetry:
        """The fields of a `Telemetry` message from the estimate and the controller."""
        sim = self.sim
        last = sim.diag[-1] if sim.diag else None
        torque = last[5:9] if last is not None else (0.0,) * 4
        tel = PlatformTelemetry.of(sim.est, sim.ctrl, torque, last[13:16] if last else None)
        return dataclasses.replace(tel, battery=self.state_of_charge)

    @property
    def state_of_charge(self) -> float:
        """The battery's charge left, 0..1: full at the start, less what the motors and the
        always-on load drew (`vehicle_agent.model.energy`)."""
        used = self.energy_j / 3600.0 / self.params.battery_wh
        return min(max(1.0 - used, 0.0), 1.0)

    def pose(self) -> tuple[float, float, float]:
        """The true pose (x, y, theta): where the camera really is."""
        s = self.sim.state
        return (s.x, s.y, s.theta)

    def render(self, pose: tuple[float, float, float], t: float) -> Photo:
        """The photo the camera takes at `pose` (no state touched: safe off the loop)."""
        x, y, theta = pose
        img = render(self.world, x, y, theta, self.camera)
        return Photo(image=png_bytes(img), t=t, x=x, y=y, theta=theta)

    def photograph(self) -> Photo:
        return self.render(self.pose(), self.time)


def world_for(
    legs: list[MissionLeg],
    *,
    row_spacing: float,
    track: float,
    seed: int = 0,
    drift: SowingDrift | None = None,
    weeds: WeedField | None = None,
) -> World:
    """The synthetic ground of a mission: rows along its lanes every `row_spacing`, placed as
    the planner places them (the lane's centre over the middle of the n = track / spacing rows
    it straddles), moved by `drift` where they were really sown; rows continue through the
    headlands. `weeds`: the ground truth the weeds are drawn from (default a uniform few)."""
    lane = next(leg.potential for leg in legs if isinstance(leg.potential, LinePotential))
    assert isinstance(lane, LinePotential)
    h = lane.heading
    n = round(track / row_spacing)
    across = -math.sin(h) * lane.origin.x + math.cos(h) * lane.origin.y - (n - 1) * row_spacing / 2
    return World(
        heading=h,
        row_offsets=[across],
        row_spacing=row_spacing,
        seed=seed,
        drift=drift or SowingDrift(),
        **({"weed_density": weeds.density} if weeds is not None else {}),
    )


def photograph_samples(
    mission: Mission, world: World, camera: CameraModel | None = None
) -> list[Photo]:
    """Each sample of `mission` photographed where the plan puts it, facing along its leg (a
    line's heading, else 0), in the order of its waypoints: the photos a vehicle driving the
    plan exactly would send, with no driving (t = 0)."""
    camera = camera or CameraModel()
    photos = []
    for w in mission.waypoints:
        if w.kind != "sample":
            continue
        pot = mission.legs[w.seq].potential
        heading = pot.heading if isinstance(pot, LinePotential) else 0.0
        image = png_bytes(render(world, w.x, w.y, heading, camera))
        photos.append(Photo(image=image, t=0.0, x=w.x, y=w.y, theta=heading))
    return photos
