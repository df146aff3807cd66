"""The flat state vector the compiled kernels integrate, and a readable view of it.

Layout (22 floats): position_world (0:3, m), velocity_world (3:6, m/s), R body->world
row-major (6:15), omega_body (15:18, rad/s, FLU), rotor_speeds (18:22, rad/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcbf.math3d import rpy_to_rotation

STATE_SIZE = 22
POS, VEL, ROT, OMEGA, ROTORS = slice(0, 3), slice(3, 6), slice(6, 15), slice(15, 18), slice(18, 22)


@dataclass(frozen=True, eq=False)
class VehicleState:
    """One vehicle state, frames in the names (world ENU, body FLU)."""

    position_world: np.ndarray
    velocity_world: np.ndarray
    rotation_body_to_world: np.ndarray
    omega_body: np.ndarray
    rotor_speeds: np.ndarray

    @classmethod
    def from_vector(cls, x: np.ndarray) -> VehicleState:
        x = np.asarray(x, dtype=float)
        return cls(x[POS].copy(), x[VEL].copy(), x[ROT].reshape(3, 3).copy(), x[OMEGA].copy(), x[ROTORS].copy())

    def to_vector(self) -> np.ndarray:
        x = np.empty(STATE_SIZE)
        x[POS], x[VEL] = self.position_world, self.velocity_world
        x[ROT] = np.asarray(self.rotation_body_to_world).reshape(9)
        x[OMEGA], x[ROTORS] = self.omega_body, self.rotor_speeds
        return x

    @property
    def quaternion_xyzw(self) -> np.ndarray:
        """Attitude as a unit quaternion in scipy/Pegasus order [x, y, z, w]."""
        from scipy.spatial.transform import Rotation

        return Rotation.from_matrix(self.rotation_body_to_world).as_quat()


def initial_state(position_m, velocity_m_s=(0.0, 0.0, 0.0), attitude_rpy_rad=(0.0, 0.0, 0.0),
                  rotor_speeds_rad_s=(0.0, 0.0, 0.0, 0.0), omega_body=(0.0, 0.0, 0.0)) -> np.ndarray:
    """State vector from readable parts."""
    x = np.zeros(STATE_SIZE)
    x[POS], x[VEL] = position_m, velocity_m_s
    x[ROT] = rpy_to_rotation(*[float(a) for a in attitude_rpy_rad]).reshape(9)
    x[OMEGA], x[ROTORS] = omega_body, rotor_speeds_rad_s
    return x
