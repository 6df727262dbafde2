"""Latitude/longitude to the local east/north frame of a scenario, and back.

The local frame is the east-north-up (ENU) tangent plane at the scenario's origin, on
the WGS-84 ellipsoid, at height 0: ``x`` = east, ``y`` = north, in metres. The
conversion is delegated to pymap3d (``geodetic2enu`` / ``enu2geodetic``), a well-kept
implementation of the exact ellipsoidal transformation; the "up" component, which is
a few centimetres for port-sized distances, is dropped.

The thesis converts its Google Earth lat/lon to such a frame with the first berth (ch. 7)
or APM Terminal (Table 4.1) as origin.
"""

from __future__ import annotations

import numpy as np
import pymap3d

ArrayLike = float | np.ndarray


def geodetic_to_local(
    lat_deg: ArrayLike, lon_deg: ArrayLike, origin_lat_deg: float, origin_lon_deg: float
) -> tuple[ArrayLike, ArrayLike]:
    """Map latitude/longitude (degrees, WGS-84, height 0) to (east_m, north_m) about the origin."""
    east, north, _up = pymap3d.geodetic2enu(
        lat_deg, lon_deg, 0.0, origin_lat_deg, origin_lon_deg, 0.0, deg=True
    )
    return east, north


def local_to_geodetic(
    east_m: ArrayLike, north_m: ArrayLike, origin_lat_deg: float, origin_lon_deg: float
) -> tuple[ArrayLike, ArrayLike]:
    """Inverse of :func:`geodetic_to_local`: (east_m, north_m) on the tangent plane to (lat, lon).

    The point is taken on the tangent plane (up = 0), as :func:`geodetic_to_local` drops
    the up component; the round trip is exact to well below a millimetre within a few
    kilometres of the origin.
    """
    _, _, up = _up_of_plane(east_m, north_m, origin_lat_deg, origin_lon_deg)
    lat, lon, _h = pymap3d.enu2geodetic(
        east_m, north_m, up, origin_lat_deg, origin_lon_deg, 0.0, deg=True
    )
    return lat, lon


def _up_of_plane(east_m, north_m, lat0, lon0):
    """Up coordinate of the ellipsoid surface point below (east, north).

    ``geodetic_to_local`` returns the east/north of a point on the ellipsoid (height 0),
    whose up component is slightly negative (the surface falls away from the tangent
    plane by about d^2 / 2R). To invert it exactly we find the up value that puts the
    point back on the ellipsoid: two fixed-point iterations of the sagitta correction
    are enough to reach sub-millimetre agreement at port distances.
    """
    east = np.asarray(east_m, dtype=float)
    north = np.asarray(north_m, dtype=float)
    up = np.zeros_like(east + north)
    for _ in range(3):
        lat, lon, h = pymap3d.enu2geodetic(east, north, up, lat0, lon0, 0.0, deg=True)
        # h is the height above the ellipsoid of the current guess; move down by it
        # along the local vertical, which is almost parallel to "up" near the origin.
        up = up - h
    if np.ndim(east_m) == 0 and np.ndim(north_m) == 0:
        up = float(up)
    return east_m, north_m, up
