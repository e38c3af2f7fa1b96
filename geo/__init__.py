"""Projections and true bearings (pyproj): a leaf every package may use.

`Projector` maps WGS84 longitude/latitude to a field's local metric frame and back, and turns a
local direction into a true bearing (degrees clockwise from true north).
"""

from geo._projector import Projector

__all__ = ["Projector"]
