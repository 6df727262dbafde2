"""Reference routes as waypoint polylines in the local east/north frame.

A route is the sequence of straight segments between waypoints ``w_0 ... w_{n-1}``
(ch. 4.2: segment j from waypoint j to j+1, length ``l_j`` and path angle ``psi_j``).
Path angles are measured from east (the x axis), counter-clockwise, so that the path
frame of segment j is the inertial frame rotated by ``psi_j`` as R(psi) in (3.1):

    l_j   = || w_{j+1} - w_j ||_2
    psi_j = atan2(y_{j+1} - y_j, x_{j+1} - x_j)

The along-track coordinate ``s`` runs from 0 at the first waypoint to the total length
at the last one. The cross-track coordinate of a point p on segment j is its y
coordinate in the path frame, ``e = -sin(psi_j)(p_x - x_j) + cos(psi_j)(p_y - y_j)``:
positive to the left (port side) of the direction of travel.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Route:
    """A polyline of at least two waypoints; every segment has positive length.

    Parameters
    ----------
    waypoints : (n, 2) array of (east, north) metres, n >= 2.
    names : optional tuple of n waypoint names (e.g. "APM Terminal", "Waypoint 1").
    """

    waypoints: np.ndarray
    names: tuple[str, ...] | None = None
    segment_lengths: np.ndarray = field(init=False, repr=False)
    headings: np.ndarray = field(init=False, repr=False)
    cumulative: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        w = np.array(self.waypoints, dtype=float)
        if w.ndim != 2 or w.shape[1] != 2:
            raise ValueError(f"route waypoints must be an (n, 2) array, got shape {w.shape}")
        if w.shape[0] < 2:
            raise ValueError(f"a route needs at least two waypoints, got {w.shape[0]}")
        if not np.all(np.isfinite(w)):
            raise ValueError("route waypoints must be finite numbers")
        d = np.diff(w, axis=0)
        lengths = np.hypot(d[:, 0], d[:, 1])
        if np.any(lengths <= 0.0):
            j = int(np.flatnonzero(lengths <= 0.0)[0])
            raise ValueError(f"route segment {j} has zero length (waypoints {j} and {j + 1} coincide)")
        if self.names is not None:
            names = tuple(str(n) for n in self.names)
            if len(names) != w.shape[0]:
                raise ValueError(f"route has {w.shape[0]} waypoints but {len(names)} names")
            object.__setattr__(self, "names", names)
        object.__setattr__(self, "waypoints", _frozen(w))
        object.__setattr__(self, "segment_lengths", _frozen(lengths))
        object.__setattr__(self, "headings", _frozen(np.arctan2(d[:, 1], d[:, 0])))
        object.__setattr__(self, "cumulative", _frozen(np.concatenate([[0.0], np.cumsum(lengths)])))

    # ------------------------------------------------------------------ basic facts
    @property
    def length(self) -> float:
        """Total length sum_j l_j in metres."""
        return float(self.cumulative[-1])

    @property
    def n_segments(self) -> int:
        return int(self.segment_lengths.shape[0])

    @property
    def start(self) -> np.ndarray:
        return self.waypoints[0]

    @property
    def end(self) -> np.ndarray:
        return self.waypoints[-1]

    def segment_at(self, s: float) -> int:
        """Index j of the segment containing along-track coordinate s (clipped to the route)."""
        s = float(np.clip(s, 0.0, self.length))
        j = int(np.searchsorted(self.cumulative, s, side="right")) - 1
        return min(max(j, 0), self.n_segments - 1)

    def heading_at(self, s: float) -> float:
        """Path angle psi_j (rad, from east CCW) of the segment containing s."""
        return float(self.headings[self.segment_at(s)])

    def point_at(self, s: float) -> tuple[float, float]:
        """Point (x, y) at along-track distance s from the first waypoint (clipped to [0, length])."""
        s = float(np.clip(s, 0.0, self.length))
        j = self.segment_at(s)
        t = s - self.cumulative[j]
        psi = self.headings[j]
        x0, y0 = self.waypoints[j]
        return float(x0 + t * np.cos(psi)), float(y0 + t * np.sin(psi))

    def project(self, xy) -> tuple[float, float, int]:
        """Orthogonal projection of a point onto the route.

        Returns ``(s, cross_track, j)``: the along-track coordinate of the closest point,
        the signed cross-track distance (positive to the left of travel, see module
        docstring; its magnitude is the distance to the closest point) and the segment
        index. Ties between segments go to the lower index.
        """
        p = np.asarray(xy, dtype=float).reshape(2)
        w0 = self.waypoints[:-1]
        d = self.waypoints[1:] - w0
        t = np.einsum("ij,ij->i", p - w0, d) / self.segment_lengths**2
        t = np.clip(t, 0.0, 1.0)
        foot = w0 + t[:, None] * d
        dist = np.hypot(*(p - foot).T)
        j = int(np.argmin(dist))
        s = float(self.cumulative[j] + t[j] * self.segment_lengths[j])
        psi = self.headings[j]
        rel = p - w0[j]
        signed = float(-np.sin(psi) * rel[0] + np.cos(psi) * rel[1])
        # magnitude: distance to the closest point (beyond an end that is the distance to
        # the end waypoint); sign: side of the segment's line, + (left) when on the line
        cross = float(dist[j]) if signed >= 0.0 else -float(dist[j])
        return s, cross, j

    # ------------------------------------------------------------------ transforms
    def reversed(self) -> "Route":
        """The same polyline travelled from its last waypoint to its first."""
        names = None if self.names is None else tuple(reversed(self.names))
        return Route(self.waypoints[::-1].copy(), names)

    def transformed(self, angle_rad: float = 0.0, offset=(0.0, 0.0)) -> "Route":
        """Route rotated by ``angle_rad`` (CCW, about the frame origin) then shifted by ``offset``."""
        c, s = np.cos(angle_rad), np.sin(angle_rad)
        rot = np.array([[c, -s], [s, c]])
        w = self.waypoints @ rot.T + np.asarray(offset, dtype=float)
        return Route(w, self.names)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Route):
            return NotImplemented
        return self.names == other.names and np.array_equal(self.waypoints, other.waypoints)

    def __hash__(self) -> int:
        return hash((self.waypoints.tobytes(), self.names))
