"""Rectangular static obstacles (ch. 4.5, (4.29g)-(4.29k)).

An obstacle is a rectangle of ``length_m`` along its heading and ``width_m`` across it,
centred at ``center``; ``heading_rad`` is measured from east, counter-clockwise. The
thesis writes its obstacles as axis-aligned boxes in the path frame {p_j} of the segment
they lie on, i.e. rectangles with the segment's heading. As in the thesis, the area is the
region the vessel's *centre* must avoid: the hull size is already included (ch. 4.5).

With the unit vectors ``a = (cos h, sin h)`` (along) and ``n = (-sin h, cos h)`` (across),
the interior is the intersection of four open half-planes

    a.p < a.c + L/2,   -a.p < -a.c + L/2,   n.p < n.c + W/2,   -n.p < -n.c + W/2,

written ``A p < b``; a point is outside as soon as one row is violated, which is what
the big-M disjunction of (4.29g)-(4.29k) expresses with one binary per row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class RectObstacle:
    """A possibly rotated rectangle the vessel centre must stay out of."""

    center: np.ndarray
    length_m: float
    width_m: float
    heading_rad: float = 0.0
    name: str = ""

    def __post_init__(self) -> None:
        c = np.array(self.center, dtype=float).reshape(-1)
        if c.shape != (2,) or not np.all(np.isfinite(c)):
            raise ValueError(f"obstacle centre must be two finite numbers, got {self.center!r}")
        for key in ("length_m", "width_m"):
            v = float(getattr(self, key))
            if not np.isfinite(v) or v <= 0.0:
                raise ValueError(f"obstacle {key} must be a positive number, got {v}")
            object.__setattr__(self, key, v)
        h = float(self.heading_rad)
        if not np.isfinite(h):
            raise ValueError("obstacle heading must be finite")
        c.setflags(write=False)
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "heading_rad", h)

    @property
    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Unit vectors (along, across) of the rectangle."""
        h = self.heading_rad
        return np.array([np.cos(h), np.sin(h)]), np.array([-np.sin(h), np.cos(h)])

    def corners(self) -> np.ndarray:
        """The four corners (4, 2), counter-clockwise, starting at the rear right corner."""
        a, n = self.axes
        hl, hw = self.length_m / 2.0, self.width_m / 2.0
        signs = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
        return self.center + signs[:, :1] * hl * a + signs[:, 1:] * hw * n

    def halfplanes(self) -> tuple[np.ndarray, np.ndarray]:
        """(A (4, 2), b (4,)) with p strictly inside  <=>  A @ p < b for all rows."""
        a, n = self.axes
        A = np.vstack([a, -a, n, -n])
        hl, hw = self.length_m / 2.0, self.width_m / 2.0
        b = A @ self.center + np.array([hl, hl, hw, hw])
        return A, b

    def inflated(self, margin: float) -> "RectObstacle":
        """The rectangle grown by ``margin`` on every side (length and width + 2 margin).

        This is the box that contains the Minkowski sum with a disc of radius margin
        (the sum itself has rounded corners); a negative margin shrinks the box.
        """
        return RectObstacle(
            self.center.copy(),
            self.length_m + 2.0 * margin,
            self.width_m + 2.0 * margin,
            self.heading_rad,
            self.name,
        )

    def _local(self, p) -> np.ndarray:
        a, n = self.axes
        rel = np.asarray(p, dtype=float) - self.center
        return np.stack([rel @ a, rel @ n], axis=-1)

    def signed_distance(self, p) -> float | np.ndarray:
        """Euclidean distance from p to the rectangle's boundary: negative inside, positive outside.

        Accepts one point (2,) or many (m, 2).
        """
        q = np.abs(self._local(p)) - np.array([self.length_m / 2.0, self.width_m / 2.0])
        outside = np.hypot(*np.maximum(q, 0.0).T) if q.ndim > 1 else float(np.hypot(*np.maximum(q, 0.0)))
        inside = np.minimum(np.max(q, axis=-1), 0.0)
        d = outside + inside
        return float(d) if np.ndim(d) == 0 else d

    def contains(self, p) -> bool | np.ndarray:
        """True where p lies strictly inside the rectangle."""
        A, b = self.halfplanes()
        res = np.asarray(p, dtype=float) @ A.T < b
        return bool(np.all(res)) if res.ndim == 1 else np.all(res, axis=-1)
