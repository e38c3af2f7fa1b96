"""What every plan must be, checked on any plan a test makes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point

from planner import Footprint, Plan, local_polygon, wheel_crossings
from protocol import VehicleParams
from protocol.mission import MissionStats
from protocol.plan import CropSpec
from protocol.potentials import LinePotential

P = VehicleParams()


def crop(direction: float = 30.0, spacing: float = 0.5, headland: float = 4.0) -> CropSpec:
    return CropSpec(row_spacing=spacing, sowing_direction_deg=direction, headland_m=headland)


def check_plan(plan: Plan) -> MissionStats:
    """The properties every plan must have."""
    m = plan.mission
    fp = Footprint.of(P)
    boundary = plan.field.boundary
    seqs = [leg.seq for leg in m.legs]
    assert seqs == list(range(len(m.legs)))  # ordered from 0, none skipped or repeated
    # consecutive legs join: each piece starts where the previous one ended
    for a, b in zip(plan.pieces, plan.pieces[1:], strict=False):
        assert math.dist(a.path[-1], b.path[0]) < 1e-6
    # and the first starts where the vehicle sets off
    assert math.dist(plan.start, plan.pieces[0].path[0]) < 1e-6
    # the whole footprint stays inside the field and off the holes on every leg
    inside = boundary.buffer(1e-6)
    for piece in plan.pieces:
        path = LineString(piece.path) if len(piece.path) > 1 else Point(piece.path[0])
        assert inside.contains(path.buffer(fp.radius)), piece
    # lanes are parallel to the rows and a whole number of tracks apart
    offs = sorted({round(lane.across, 6) for lane in plan.layout.lanes})
    steps = np.diff(offs) / P.track
    assert np.allclose(steps, np.round(steps), atol=1e-6)
    for leg in m.legs:
        if leg.kind == "lane":
            assert isinstance(leg.potential, LinePotential)
            assert math.remainder(
                leg.potential.heading - plan.layout.frame.heading, math.pi
            ) == pytest.approx(0, abs=1e-9)
    # samples lie on lanes inside the cropped area
    crop_area = plan.layout.cropped.buffer(1e-6)
    for s in plan.samples:
        assert crop_area.contains(Point(s.x, s.y))
    # a stopping leg ends at each sample, with its photo
    photos = {a.sample_id: leg for leg in m.legs for a in leg.actions}
    assert set(photos) == {s.id for s in plan.samples}
    for s in plan.samples:
        pot = photos[s.id].potential
        assert isinstance(pot, LinePotential)
        end = (
            pot.origin.x + pot.length * math.cos(pot.heading),
            pot.origin.y + pot.length * math.sin(pot.heading),
        )
        assert math.dist(end, (s.x, s.y)) < 1e-6 and pot.stop_at_end
    assert m.mission_id == m.content_hash()
    # no wheel crosses a crop row on a lane
    assert wheel_crossings([p for p in plan.pieces if p.kind == "lane"], plan.layout, P) == 0
    return m.stats


# sowing directions are true bearings: the ones along a `local_polygon` field's x and y axes
# (its frame is the UTM grid at 0.5 E 52 N, 2 degrees off true north)
_LOCAL = local_polygon([(0, 0), (1, 0), (1, 1), (0, 1)]).projector
ALONG_X = _LOCAL.true_bearing(0.0, 0.0, 0.0)
ALONG_Y = _LOCAL.true_bearing(0.0, 0.0, math.pi / 2)
