"""Froude scaling between the 1:λ model ship and full scale.

Froude similarity keeps the Froude number U/sqrt(g L) equal at both scales. With
length ratio λ (70 for Cybership II, THESIS_NOTES) and a density ratio ρ_full/ρ_model:

    length λ, time λ^½, speed λ^½, acceleration 1, mass ρ·λ³, force ρ·λ³,
    moment ρ·λ⁴, energy ρ·λ⁴, power ρ·λ^3.5, yaw rate λ^-½, inertia ρ·λ⁵.

A quantity of dimension M^a L^b T^c therefore scales by ρ^a · λ^(3a + b + c/2). This
module is the only place where the scale enters: every other module works at full scale.
The thesis scales with no density ratio, so the default is ``density_ratio = 1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import numpy as np

#: Named quantities as (mass, length, time) exponents.
QUANTITIES: dict[str, tuple[int, int, int]] = {
    "dimensionless": (0, 0, 0),
    "angle": (0, 0, 0),
    "length": (0, 1, 0),
    "time": (0, 0, 1),
    "speed": (0, 1, -1),
    "acceleration": (0, 1, -2),
    "yaw_rate": (0, 0, -1),
    "yaw_acceleration": (0, 0, -2),
    "mass": (1, 0, 0),
    "force": (1, 1, -2),
    "moment": (1, 2, -2),
    "energy": (1, 2, -2),
    "power": (1, 2, -3),
    "inertia": (1, 2, 0),
    "mass_length": (1, 1, 0),
}

Quantity = Union[str, tuple[int, int, int]]


@dataclass(frozen=True)
class FroudeScale:
    """Froude scaling with length ratio ``lam`` (full/model) and density ratio (full/model)."""

    lam: float = 70.0
    density_ratio: float = 1.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lam) and self.lam > 0):
            raise ValueError(f"FroudeScale.lam must be a positive number, got {self.lam!r}")
        if not (np.isfinite(self.density_ratio) and self.density_ratio > 0):
            raise ValueError(f"FroudeScale.density_ratio must be positive, got {self.density_ratio!r}")

    def factor(self, quantity: Quantity) -> float:
        """Full-scale value / model-scale value for ``quantity`` (a name or (M, L, T) exponents)."""
        if isinstance(quantity, str):
            try:
                a, b, c = QUANTITIES[quantity]
            except KeyError:
                raise ValueError(
                    f"unknown quantity {quantity!r}; expected one of {sorted(QUANTITIES)} or (M, L, T) exponents"
                ) from None
        else:
            a, b, c = quantity
        return float(self.density_ratio**a * self.lam ** (3 * a + b + 0.5 * c))

    def to_full(self, value, quantity: Quantity):
        """Model-scale ``value`` of ``quantity`` to full scale."""
        return value * self.factor(quantity)

    def to_model(self, value, quantity: Quantity):
        """Full-scale ``value`` of ``quantity`` to model scale (inverse of :meth:`to_full`)."""
        return value / self.factor(quantity)


#: The Cybership II scale used throughout the thesis (1:70, no density ratio).
CSII_SCALE = FroudeScale(lam=70.0, density_ratio=1.0)
