"""Path coordinate systems of a waypoint route, (4.1)–(4.5) and (4.19)–(4.20).

Frame {p_j} has its origin at waypoint j, its x axis along segment j (path angle ψ_j from
east, counter-clockwise) and its y axis π/2 counter-clockwise of it. A position given in
the inertial frame {n} maps into {p_j} by (4.5)

    [x_pj, y_pj]ᵀ = R₂(ψ_j)ᵀ ([x, y]ᵀ − w_j),        ψ_pj = ψ − ψ_j            (4.4)

and between consecutive frames by (4.2)–(4.3)

    [x_pj+1, y_pj+1]ᵀ = R₂(ψ_j+1 − ψ_j)ᵀ ([x_pj, y_pj]ᵀ − [l_j, 0]ᵀ).

The along-track distance travelled is s_j = x_pj + Σ_{i<j} l_i (4.19), and the tracking
error vector of (4.20) is e_j = [s_j − s_l, y_pj, ψ_pj]ᵀ.

Every one of these maps is affine in the inertial pose (x, y, ψ). So the path-frame
kinematics (4.1) are the inertial kinematics (3.1) seen through a constant affine map, and
successively linearising (4.1) in {p_j} (Figure 4.4) gives exactly the inertial
linearisation of :mod:`waterborne.vessel.linearize` followed by that map. The controller
therefore linearises once in {n} and writes each error row as ``G_j @ (x, y, ψ) + h_j``
(:meth:`PathFrames.error_map`), which is what makes the frame switch of (4.22) a change of
a few matrix coefficients.

Headings are unwrapped: ψ_j is replaced by the representative ψ_j + 2πn nearest to the
vessel's (continuous) heading, and the next segment's by ψ_j + wrap(ψ_j+1 − ψ_j), so that
ψ_pj stays a continuous, linear function of ψ across a switch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def wrap_angle(a: float) -> float:
    """Angle mapped to [−π, π)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass(frozen=True)
class PathFrames:
    """The connected path frames {p_1}, …, {p_n} of a polyline (Figure 4.1).

    ``waypoints`` (n+1, 2) east/north metres; segment j runs from waypoint j to j+1.
    """

    waypoints: np.ndarray
    lengths: np.ndarray  # l_j (n,)
    headings: np.ndarray  # ψ_j (n,), from east CCW
    starts: np.ndarray  # Σ_{i<j} l_i (n,), along-track position of waypoint j

    @classmethod
    def from_waypoints(cls, waypoints: np.ndarray) -> "PathFrames":
        """Frames of the polyline through ``waypoints`` (n+1, 2); every segment must have positive length."""
        w = np.asarray(waypoints, dtype=float)
        if w.ndim != 2 or w.shape[1] != 2 or w.shape[0] < 2:
            raise ValueError(f"waypoints must be an (n>=2, 2) array, got shape {w.shape}")
        d = np.diff(w, axis=0)
        lengths = np.hypot(d[:, 0], d[:, 1])
        if np.any(lengths <= 0):
            raise ValueError("every path segment needs a positive length")
        headings = np.arctan2(d[:, 1], d[:, 0])
        starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
        return cls(w, lengths, headings, starts)

    @classmethod
    def from_route(cls, route) -> "PathFrames":
        """Frames of a :class:`waterborne.port.Route` (anything with ``waypoints``)."""
        return cls.from_waypoints(np.asarray(route.waypoints))

    # ----------------------------------------------------------------- facts
    @property
    def n_segments(self) -> int:
        return int(self.lengths.shape[0])

    @property
    def total_length(self) -> float:
        """s_tf: the terminal along-track state, the sum of all segment lengths."""
        return float(self.starts[-1] + self.lengths[-1])

    @property
    def end(self) -> np.ndarray:
        return self.waypoints[-1]

    # ----------------------------------------------------------------- transforms
    def to_frame(self, xy: np.ndarray, j: int) -> np.ndarray:
        """(4.5): inertial position(s) (…, 2) to (x_pj, y_pj) in frame {p_j}."""
        c, s = math.cos(self.headings[j]), math.sin(self.headings[j])
        rel = np.asarray(xy, dtype=float) - self.waypoints[j]
        return np.stack([c * rel[..., 0] + s * rel[..., 1], -s * rel[..., 0] + c * rel[..., 1]], axis=-1)

    def to_next_frame(self, xy_p: np.ndarray, j: int) -> np.ndarray:
        """(4.2): coordinates in {p_j} to coordinates in {p_j+1}."""
        dpsi = self.headings[j + 1] - self.headings[j]
        c, s = math.cos(dpsi), math.sin(dpsi)
        q = np.asarray(xy_p, dtype=float) - np.array([self.lengths[j], 0.0])
        return np.stack([c * q[..., 0] + s * q[..., 1], -s * q[..., 0] + c * q[..., 1]], axis=-1)

    def from_frame(self, xy_p: np.ndarray, j: int) -> np.ndarray:
        """Inverse of (4.5): (x_pj, y_pj) back to the inertial frame."""
        c, s = math.cos(self.headings[j]), math.sin(self.headings[j])
        q = np.asarray(xy_p, dtype=float)
        return np.stack([c * q[..., 0] - s * q[..., 1], s * q[..., 0] + c * q[..., 1]], axis=-1) + self.waypoints[j]

    def along_track(self, x_p: float | np.ndarray, j: int) -> float | np.ndarray:
        """(4.19): s_j = x_pj + Σ_{i<j} l_i."""
        return x_p + self.starts[j]

    def heading_reference(self, psi: float, j: int) -> float:
        """Representative ψ_j + 2πn of the path angle nearest to the (unwrapped) heading ψ, (4.4)."""
        return float(self.headings[j] + 2.0 * math.pi * round((psi - self.headings[j]) / (2.0 * math.pi)))

    def next_heading_reference(self, psi_ref_j: float, j: int) -> float:
        """ψ_j+1's representative continuing ``psi_ref_j`` through the smaller turn, (4.3)."""
        return float(psi_ref_j + wrap_angle(self.headings[j + 1] - self.headings[j]))

    def locate(self, xy: np.ndarray, j_prev: int = 0) -> int:
        """Segment of Definition 4.1: from ``j_prev`` advance while x_pj > l_j (never back, never past the last)."""
        j = int(j_prev)
        while j < self.n_segments - 1 and self.to_frame(xy, j)[0] > self.lengths[j]:
            j += 1
        return j

    def error_map(self, j: int, psi_ref: float) -> tuple[np.ndarray, np.ndarray]:
        """(G, h) with [s_j, y_pj, ψ_pj] = G @ [x, y, ψ] + h, (4.4), (4.5), (4.19).

        The along-track error of (4.20) is then the first row minus s_l.
        """
        c, s = math.cos(self.headings[j]), math.sin(self.headings[j])
        G = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        w = self.waypoints[j]
        h = np.array([-(c * w[0] + s * w[1]) + self.starts[j], -(-s * w[0] + c * w[1]), -psi_ref])
        return G, h

    def tracking_errors(self, x: np.ndarray, j: int, s_l: float, psi_ref: float | None = None) -> np.ndarray:
        """(4.20): [s_j − s_l, y_pj, ψ_pj] for pose x = (x, y, ψ, …)."""
        pose = np.asarray(x, dtype=float)[:3]
        ref = self.heading_reference(pose[2], j) if psi_ref is None else psi_ref
        G, h = self.error_map(j, ref)
        e = G @ pose + h
        e[0] -= s_l
        return e
