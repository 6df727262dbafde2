"""How a hull moves: the 3-DOF Cybership II model, Froude scaling, ZOH integration, Jacobians (ch. 3)."""

from .frames import from_ned, tau_from_ned, tau_to_ned, to_ned
from .integrate import Integrator
from .linearize import Linearizer, SeedTrajectory, distance_linearization, shift_inputs
from .model import NU, NX, PSI, TAU_R, TAU_U, TAU_V, U, V, R, X, Y, Environment, dynamics, kinetic_energy, mass_matrix
from .params import CYBERSHIP_II, Limits, VesselParams
from .scaling import CSII_SCALE, FroudeScale

__all__ = [
    "CSII_SCALE", "CYBERSHIP_II", "Environment", "FroudeScale", "Integrator", "Limits", "Linearizer",
    "NU", "NX", "PSI", "R", "SeedTrajectory", "TAU_R", "TAU_U", "TAU_V", "U", "V", "VesselParams", "X", "Y",
    "distance_linearization", "dynamics", "from_ned", "kinetic_energy", "mass_matrix", "shift_inputs",
    "tau_from_ned", "tau_to_ned", "to_ned",
]
