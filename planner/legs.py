"""From a route to the mission's legs: potential-function legs, their path pieces and
waypoints.

A lane is a line leg, cut at its samples into legs that stop at each with a photo action (the
lanes driven against the body heading get mirrored lane offsets). Between lanes and cells the
vehicle moves through the corners of a route as point legs: a crab sideways through the
headland to the next lane's extended start. A semicircle (thesis figure 7.17) would need a
radius of half the lane pitch, 0.5 m for 1 m lanes: the inner wheels would pivot on the spot,
slower than the 1 m crab and no gentler on the headland, so every-lane driving always crabs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from planner.headland import LaneEnds
from planner.lanes import Lane, Layout, Point
from planner.order import Route
from planner.sampling import Sample
from protocol import defaults as dflt
from protocol.control import ControllerSettings
from protocol.geometry import Point2D, Pose2D
from protocol.mission import AtRest, LegKind, MissionLeg, PhotoAction, Travelled, Waypoint
from protocol.plan import PlanOptions
from protocol.potentials import LinePotential, PointPotential
from protocol.vehicle import VehicleParams

# navigation points passed on the way (not stopped at) are reached within this
PASS_TOLERANCE = AtRest(position=0.25, heading=0.05, speed=0.5)
_AT_REST = AtRest(position=0.05, heading=0.02, speed=0.05)


@dataclass
class PathPiece:
    """Geometry of one leg for display and stats: kind, seq, the centre's path, and whether the
    vehicle comes to rest at its end (a photo; a point move's last corner)."""

    seq: int
    kind: LegKind
    path: list[tuple[float, float]]
    stops: bool


@dataclass(frozen=True)
class Legs:
    """A mission's legs in order, one path piece per leg (the same seq), and the waypoints
    (samples and the navigation points the point legs go to)."""

    legs: list[MissionLeg]
    pieces: list[PathPiece]
    waypoints: list[Waypoint]


def build_legs(
    route: Route,
    *,
    layout: Layout,
    ends: LaneEnds,
    paths: Callable[[Sequence[tuple[Point, Point]]], list[list[Point]]],
    samples: Sequence[Sample],
    start: Point,
    params: VehicleParams,
    options: PlanOptions,
) -> Legs:
    """The legs that drive `route` from `start`: `paths(moves)` is the centre's way for each
    move (a, b) between lanes, as its corners; each sample (on `layout.lanes[sample.lane]`)
    ends a leg."""
    b = _Builder(layout.frame.heading, params, options)
    by_lane: dict[int, list[Sample]] = {}
    for s in samples:
        by_lane.setdefault(s.lane, []).append(s)
    lanes = [pair for visit in route.visits for pair in visit.lanes(layout)]
    driven: list[tuple[Lane, bool, LegKind]] = [
        (lane, fwd, kind) for (lane, fwd), kind in zip(lanes, route.moves(layout), strict=True)
    ]
    on_off = [ends.of(lane, forward=fwd) for lane, fwd, _ in driven]
    # every move is known before any is found: from each lane's way off to the next way on
    moves = list(
        zip([start] + [off for _, off in on_off[:-1]], [on for on, _ in on_off], strict=True)
    )
    for (lane, fwd, kind), (on, off), way in zip(driven, on_off, paths(moves), strict=True):
        b.move(way, kind)
        # the lane, cut at its samples in the order of travel
        stops = sorted(
            by_lane.get(layout.position(lane), []), key=lambda s: s.along, reverse=not fwd
        )
        at = on
        for smp in stops:
            b.lane(at, (smp.x, smp.y), fwd, photo=smp.id)
            at = (smp.x, smp.y)
        b.lane(at, off, fwd, photo=None)
    return Legs(b.legs, b.pieces, b.waypoints)


class _Builder:
    def __init__(self, heading: float, params: VehicleParams, options: PlanOptions) -> None:
        self.h = heading
        self.params = params
        t2 = params.track / 2
        self._offsets = {True: (t2, t2, -t2, -t2), False: (-t2, -t2, t2, t2)}
        self.legs: list[MissionLeg] = []
        self.pieces: list[PathPiece] = []
        self.waypoints: list[Waypoint] = []
        # the vehicle's tilt sensor feeds gravity forward on sloped fields
        c = dict(dflt.PATH_CONTROLLER, v_ref=options.speed, gravity_compensation=1.0)
        self.path_ctrl = ControllerSettings(**c)
        self.point_ctrl = ControllerSettings(**dflt.POINT_CONTROLLER, gravity_compensation=1.0)

    def lane(self, start: Point, end: Point, forward: bool, *, photo: str | None) -> None:
        """A line leg start -> end; with `photo`, it stops at the end and takes that sample."""
        length = math.dist(start, end)
        if length < 1e-6:
            return
        offsets = self._offsets[forward]
        pot = LinePotential(
            origin=Point2D(x=start[0], y=start[1]),
            heading=math.atan2(end[1] - start[1], end[0] - start[0]),
            length=length,
            lane_offsets=offsets,
            stop_at_end=photo is not None,
            fade_length=min(2.0, max(0.2, 0.5 * length)),
            **dflt.LINE_POTENTIAL,
        )
        seq = len(self.legs)
        actions = [PhotoAction(sample_id=photo)] if photo else []
        self.legs.append(
            MissionLeg(
                seq=seq,
                kind="lane",
                potential=pot,
                controller=self.path_ctrl,
                done_when=Travelled(length=length),
                actions=actions,
            )
        )
        self.pieces.append(PathPiece(seq, "lane", [start, end], stops=photo is not None))
        if photo:
            self.waypoints.append(Waypoint(id=photo, kind="sample", x=end[0], y=end[1], seq=seq))

    def move(self, path: Sequence[Point], kind: LegKind) -> None:
        """Point legs through the corners of `path` (its first point is where the vehicle is)."""
        for k, p in enumerate(path[1:], start=1):
            last = k == len(path) - 1
            seq = len(self.legs)
            pot = PointPotential(
                target=Pose2D(x=p[0], y=p[1], theta=self.h), **dflt.POINT_POTENTIAL
            )
            done = _AT_REST if last else PASS_TOLERANCE
            self.legs.append(
                MissionLeg(
                    seq=seq, kind=kind, potential=pot, controller=self.point_ctrl, done_when=done
                )
            )
            self.pieces.append(PathPiece(seq, kind, [path[k - 1], p], stops=last))
            self.waypoints.append(
                Waypoint(id=f"n{seq:05d}", kind="navigation", x=p[0], y=p[1], seq=seq)
            )
