"""waterborne.port: where things are.

Berths, reference routes (waypoint polylines), rectangular obstacles, and the
conversion between latitude/longitude and the local east/north frame of a scenario.
Local frame: x = east, y = north (metres); headings from east, counter-clockwise.
"""

from waterborne.port.berth import Berth
from waterborne.port.geodesy import geodetic_to_local, local_to_geodetic
from waterborne.port.obstacle import RectObstacle
from waterborne.port.route import Route

__all__ = ["Berth", "RectObstacle", "Route", "geodetic_to_local", "local_to_geodetic"]
