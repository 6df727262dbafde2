"""Berths: the pick-up and delivery locations of the ITT network (ch. 7.2)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Berth:
    """A waterborne AGV berth: ``position`` (east, north) metres in the scenario frame.

    ``lat``/``lon`` (degrees) are kept where the scenario gave them or could compute
    them from its origin; they are None for purely local scenarios.
    """

    id: str
    name: str
    position: np.ndarray
    lat: float | None = None
    lon: float | None = None
    #: holding points given by the scenario (east, north) metres; empty: derived from the lanes
    #: (:func:`waterborne.guidance.berth_zones.berth_zones`)
    holding_points: tuple = ()

    def __post_init__(self) -> None:
        p = np.array(self.position, dtype=float).reshape(-1)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ValueError(f"berth {self.id!r} position must be two finite numbers, got {self.position!r}")
        p.setflags(write=False)
        object.__setattr__(self, "position", p)
        holds = tuple(np.array(h, dtype=float).reshape(2) for h in self.holding_points)
        for h in holds:
            h.setflags(write=False)
        object.__setattr__(self, "holding_points", holds)
        object.__setattr__(self, "id", str(self.id))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Berth):
            return NotImplemented
        return (self.id, self.name, self.lat, self.lon) == (other.id, other.name, other.lat, other.lon) and np.array_equal(
            self.position, other.position
        ) and len(self.holding_points) == len(other.holding_points) and all(
            np.array_equal(a, b) for a, b in zip(self.holding_points, other.holding_points))

    def __hash__(self) -> int:
        return hash((self.id, self.name))
