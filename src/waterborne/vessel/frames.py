"""Sign conventions of the state and input vectors, and the mapping from NED data.

This project's frames (3.1), used by every file a user sees (scenarios, force tables,
results):

* local frame: x east, y north (metres, from the scenario's origin);
* heading ψ: the angle of the bow from east, counter-clockwise positive (radians);
* body frame: u forward (surge), **v positive to port** (sway, to the left looking
  forward), **r counter-clockwise positive** (yaw rate seen from above);
* inputs: τ_u forward, τ_v to port, τ_r counter-clockwise (N, N, N·m).

Marine data (basin and sea-trial logs, Fossen's textbook) mostly use NED: x_n north,
y_e east, ψ_NED from north clockwise, v_NED to starboard, r_NED and the yaw moment N
clockwise. The two are mirror images about the north-east diagonal, so:

    x = y_e,   y = x_n,   ψ = π/2 − ψ_NED,
    u = u,     v = −v_NED,   r = −r_NED,
    τ_u = τ_X,   τ_v = −τ_Y,   τ_r = −τ_N.

The map is its own inverse (applying it twice gives back the input), so :func:`to_ned`
and :func:`from_ned` are the same function. Headings are not wrapped, so a continuous
ψ_NED series stays continuous. The model (3.5) of a port/starboard-symmetric hull is
invariant under this mirror, so a NED manoeuvre mapped in and simulated here is the same
manoeuvre. Worked example in ``docs/scenario_format.md`` (``[replay]``).
"""

from __future__ import annotations

import math

import numpy as np

#: Columns of a NED state: (x_n, y_e, ψ_NED, u, v_NED, r_NED).
NED_STATE_NAMES = ("x_n_m", "y_e_m", "psi_ned_rad", "u_mps", "v_ned_mps", "r_ned_radps")
#: Columns of NED inputs: (τ_X, τ_Y, τ_N).
NED_INPUT_NAMES = ("tau_X_N", "tau_Y_N", "tau_N_Nm")


def from_ned(state_ned) -> np.ndarray:
    """This project's state (x, y, ψ, u, v, r) of a NED state (x_n, y_e, ψ_NED, u, v_NED, r_NED).

    ``state_ned`` is array-like of shape (..., 6); returns a float array of the same shape:
    x = y_e, y = x_n, ψ = π/2 − ψ_NED, u = u, v = −v_NED, r = −r_NED.
    """
    s = np.asarray(state_ned, dtype=float)
    if s.shape[-1:] != (6,):
        raise ValueError(f"from_ned: expected a state of 6 components (..., 6), got shape {s.shape}")
    out = np.empty_like(s)
    out[..., 0] = s[..., 1]
    out[..., 1] = s[..., 0]
    out[..., 2] = 0.5 * math.pi - s[..., 2]
    out[..., 3] = s[..., 3]
    out[..., 4] = -s[..., 4]
    out[..., 5] = -s[..., 5]
    return out


def to_ned(state) -> np.ndarray:
    """The NED state (x_n, y_e, ψ_NED, u, v_NED, r_NED) of this project's (x, y, ψ, u, v, r).

    The inverse of :func:`from_ned` (which is its own inverse).
    """
    return from_ned(state)


def tau_from_ned(tau_ned) -> np.ndarray:
    """This project's inputs (τ_u, τ_v, τ_r) of NED inputs (τ_X, τ_Y, τ_N), shape (..., 3).

    τ_u = τ_X, τ_v = −τ_Y (starboard to port), τ_r = −τ_N (clockwise to counter-clockwise).
    """
    t = np.asarray(tau_ned, dtype=float)
    if t.shape[-1:] != (3,):
        raise ValueError(f"tau_from_ned: expected 3 components (..., 3), got shape {t.shape}")
    return t * np.array([1.0, -1.0, -1.0])


def tau_to_ned(tau) -> np.ndarray:
    """NED inputs (τ_X, τ_Y, τ_N) of this project's (τ_u, τ_v, τ_r); inverse of :func:`tau_from_ned`."""
    return tau_from_ned(tau)
