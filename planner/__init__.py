"""Pure planning: from a field and a crop to a mission of potential-function legs.

The stages, one module each: `field` (the model and its validation), `io` (GeoJSON, WKT and
TaskData in), `lanes` (rows, lanes, cells), `headland` (free space, lane ends, routes between
lanes), `order` (the order of cells and lanes, a replaceable strategy), `timing` (how long
legs take), `legs` (potentials, path pieces, waypoints), `stats`; `mission.plan_mission` runs
them in turn and `export` draws the plan.
"""

from planner.export import plan_geojson
from planner.field import Field, FieldError, Hole, Loc, build_field, local_polygon
from planner.headland import Footprint
from planner.io import field_from_input, parse_field, read_field, to_geojson_geometry
from planner.legs import PathPiece
from planner.mission import Plan, plan_mission
from planner.order import FastestOrder, GreedyOrder, LaneVisit, Order, Route, Task, Visit
from planner.stats import wheel_crossings
from planner.timing import TimeModel

__all__ = [
    "FastestOrder",
    "Field",
    "FieldError",
    "Footprint",
    "GreedyOrder",
    "Hole",
    "LaneVisit",
    "Loc",
    "Order",
    "PathPiece",
    "Plan",
    "Route",
    "Task",
    "TimeModel",
    "Visit",
    "build_field",
    "field_from_input",
    "local_polygon",
    "parse_field",
    "plan_geojson",
    "plan_mission",
    "read_field",
    "to_geojson_geometry",
    "wheel_crossings",
]
