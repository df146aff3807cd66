"""The flat state vector the compiled kernels integrate, and a helper that builds one from readable parts.

Layout (22 floats): position_world (0:3, m), velocity_world (3:6, m/s), R body->world
row-major (6:15), omega_body (15:18, rad/s, FLU), rotor_speeds (18:22, rad/s).
"""

from __future__ import annotations

import numpy as np

from quadcbf.math3d import rpy_to_rotation

STATE_SIZE = 22
POS, VEL, ROT, OMEGA, ROTORS = slice(0, 3), slice(3, 6), slice(6, 15), slice(15, 18), slice(18, 22)


def initial_state(position_m, velocity_m_s=(0.0, 0.0, 0.0), attitude_rpy_rad=(0.0, 0.0, 0.0),
                  rotor_speeds_rad_s=(0.0, 0.0, 0.0, 0.0), omega_body=(0.0, 0.0, 0.0)) -> np.ndarray:
    """State vector from readable parts."""
    x = np.zeros(STATE_SIZE)
    x[POS], x[VEL] = position_m, velocity_m_s
    x[ROT] = rpy_to_rotation(*[float(a) for a in attitude_rpy_rad]).reshape(9)
    x[OMEGA], x[ROTORS] = omega_body, rotor_speeds_rad_s
    return x
