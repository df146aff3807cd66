"""Vehicle parameters: a frozen dataclass with units in the names, and the airframe presets.

The allocation matrix maps the four rotor thrusts to collective thrust and body moments,
built from the rotor geometry:
    [f, Mx, My, Mz]^T = A [f_1..f_4]^T,  rows [1 1 1 1], [y_i], [-x_i], [dir_i k_m / k_f].
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field
from functools import cache
from typing import NamedTuple

import numpy as np

GRAVITY_M_S2 = 9.81


class VehicleArrays(NamedTuple):
    """The vehicle in the flat form the compiled kernels take (all float64 arrays or floats)."""

    mass_kg: float
    inertia_kg_m2: np.ndarray  # (3, 3)
    inertia_inv: np.ndarray  # (3, 3)
    allocation: np.ndarray  # (4, 4) thrusts -> [f, M]
    allocation_inv: np.ndarray  # (4, 4) [f, M] -> thrusts
    thrust_coefficient: float  # N / (rad/s)^2
    torque_coefficient: float  # N m / (rad/s)^2
    rotor_speed_min_rad_s: float
    rotor_speed_max_rad_s: float
    drag_body: np.ndarray  # (3,) N / (m/s), F_body = -drag_body * v_body
    motor_time_constant_s: float


def copy_arrays(arrays: VehicleArrays) -> VehicleArrays:
    """A copy with its own arrays (equal entries, the same numba type): for a second record of one vehicle,
    cheaper than ``Vehicle.arrays()`` again."""
    return VehicleArrays(*(v.copy() if isinstance(v, np.ndarray) else v for v in arrays))


def _frozen_array(values, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.array(values, dtype=float).reshape(shape)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Vehicle:
    """A quadrotor: rigid body, four rotors, linear body drag. SI units, body frame FLU."""

    name: str
    mass_kg: float
    inertia_kg_m2: np.ndarray  # (3, 3) about the centre of mass, body frame
    rotor_positions_m: np.ndarray  # (4, 3) FLU, from the centre of mass
    rotor_directions: np.ndarray  # (4,) +1 / -1: sign of the reaction yaw torque
    thrust_coefficient: float  # N / (rad/s)^2
    torque_coefficient: float  # N m / (rad/s)^2
    rotor_speed_max_rad_s: float
    rotor_speed_min_rad_s: float = 0.0
    drag_body: np.ndarray = field(default_factory=lambda: np.zeros(3))  # N / (m/s)
    motor_time_constant_s: float = 0.0  # 0: rotor speed follows the command at once (Pegasus)
    rotor_radius_m: float = 0.0  # propeller blade radius; the rotor discs are centred on rotor_positions_m

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertia_kg_m2", _frozen_array(self.inertia_kg_m2, (3, 3)))
        object.__setattr__(self, "rotor_positions_m", _frozen_array(self.rotor_positions_m, (4, 3)))
        object.__setattr__(self, "rotor_directions", _frozen_array(self.rotor_directions, (4,)))
        object.__setattr__(self, "drag_body", _frozen_array(self.drag_body, (3,)))
        problem = next(self._problems(), None)
        if problem is not None:
            raise ValueError(f"vehicle {self.name!r}: {problem}")

    def _problems(self):
        """What makes these parameters unusable by the dynamics and the allocator (first found first)."""
        scalars = (self.mass_kg, self.thrust_coefficient, self.torque_coefficient, self.rotor_speed_min_rad_s,
                   self.rotor_speed_max_rad_s, self.motor_time_constant_s, self.rotor_radius_m)
        arrays = (self.inertia_kg_m2, self.rotor_positions_m, self.rotor_directions, self.drag_body)
        if not (all(np.isfinite(scalars)) and all(np.all(np.isfinite(a)) for a in arrays)):
            yield "every parameter must be a finite number"
        if self.mass_kg <= 0 or self.thrust_coefficient <= 0 or self.rotor_speed_max_rad_s <= 0:
            yield "mass, thrust coefficient and max rotor speed must be > 0"
        if not 0 <= self.rotor_speed_min_rad_s <= self.rotor_speed_max_rad_s:
            yield "rotor speeds need 0 <= rotor_speed_min_rad_s <= rotor_speed_max_rad_s"
        if self.motor_time_constant_s < 0:
            yield "motor_time_constant_s must be >= 0"
        if self.rotor_radius_m < 0:
            yield "rotor_radius_m must be >= 0"
        if not np.all(np.abs(self.rotor_directions) == 1.0):
            yield "rotor_directions must each be +1 or -1"
        J = self.inertia_kg_m2
        if not np.allclose(J, J.T, rtol=1e-12, atol=0.0) or np.any(np.linalg.eigvalsh(J) <= 0):
            yield "inertia must be symmetric positive definite"
        A = self.allocation
        if np.linalg.cond(A) > 1e12:
            yield "the rotor layout gives a singular allocation matrix (thrusts cannot set every moment)"
        elif np.any(np.linalg.solve(A, [1.0, 0.0, 0.0, 0.0]) <= 0):
            yield ("the centre of mass must lie inside the rotor polygon: pure collective thrust needs "
                   "every rotor to push (the allocator relies on it)")

    @property
    def allocation(self) -> np.ndarray:
        """A with [f, Mx, My, Mz] = A @ thrusts (moments from r_i x f_i e3 and rotor drag)."""
        x, y = self.rotor_positions_m[:, 0], self.rotor_positions_m[:, 1]
        yaw = self.rotor_directions * self.torque_coefficient / self.thrust_coefficient
        return np.vstack([np.ones(4), y, -x, yaw])

    @property
    def envelope_radius_m(self) -> float:
        """Radius of the smallest sphere about the centre of mass holding the four rotor discs (m): the
        farthest rotor tip, sqrt((|r_xy| + rotor radius)^2 + r_z^2) for the rotor centre r."""
        r = self.rotor_positions_m
        return float(np.max(np.hypot(np.hypot(r[:, 0], r[:, 1]) + self.rotor_radius_m, r[:, 2])))

    @property
    def max_rotor_thrust_n(self) -> float:
        return self.thrust_coefficient * self.rotor_speed_max_rad_s**2

    @property
    def hover_thrusts_n(self) -> np.ndarray:
        """Per-rotor thrusts that hold the vehicle level with zero moments."""
        return np.linalg.solve(self.allocation, np.array([self.mass_kg * GRAVITY_M_S2, 0.0, 0.0, 0.0]))

    @property
    def hover_rotor_speeds_rad_s(self) -> np.ndarray:
        return _derived(self).hover_rotor_speeds_rad_s.copy()

    def with_motor_lag(self, time_constant_s: float) -> Vehicle:
        from dataclasses import replace

        return replace(self, motor_time_constant_s=time_constant_s)

    def arrays(self) -> VehicleArrays:
        """The kernels' record of this vehicle, with arrays of its own (a flight may hold it as it likes)."""
        return copy_arrays(_derived(self).arrays)


class _Derived(NamedTuple):
    arrays: VehicleArrays
    hover_rotor_speeds_rad_s: np.ndarray


_DERIVED: weakref.WeakKeyDictionary[Vehicle, _Derived] = weakref.WeakKeyDictionary()
"""What a vehicle's parameters give (two inverses, the hover solve), computed once per Vehicle: a campaign's
flights share one Vehicle (scenarios/section_memo.py) and each flight's set-up asked for them again."""


def _derived(vehicle: Vehicle) -> _Derived:
    derived = _DERIVED.get(vehicle)
    if derived is None:
        A = vehicle.allocation
        J = np.array(vehicle.inertia_kg_m2)
        arrays = VehicleArrays(
            float(vehicle.mass_kg), J, np.linalg.inv(J), A, np.linalg.inv(A),
            float(vehicle.thrust_coefficient), float(vehicle.torque_coefficient),
            float(vehicle.rotor_speed_min_rad_s), float(vehicle.rotor_speed_max_rad_s),
            np.array(vehicle.drag_body), float(vehicle.motor_time_constant_s),
        )
        derived = _Derived(arrays, np.sqrt(vehicle.hover_thrusts_n / vehicle.thrust_coefficient))
        _DERIVED[vehicle] = derived
    return derived


@cache
def iris() -> Vehicle:
    """The 3DR Iris exactly as the Pegasus Simulator defines it (its Iris vehicle and rotor parameters).
    One shared instance (a Vehicle is immutable), validated once per process rather than per flight.

    The blade radius, 0.133 m, is that of the propellers in Pegasus's iris.usd model, whose hubs sit about
    0.25 m from the centre: the rotor tips reach ``envelope_radius_m`` = 0.388 m. The seed's 0.2 m vehicle
    radius is the body, not the rotors (the paper scenarios keep it; scenarios that leave vehicle.radius
    out get the envelope).
    """
    return Vehicle(
        name="iris",
        mass_kg=1.50,
        inertia_kg_m2=np.diag([0.029125, 0.029125, 0.055225]),
        rotor_positions_m=[
            [0.1380, -0.2067, 0.023],
            [-0.1251, 0.2188, 0.023],
            [0.1380, 0.2026, 0.023],
            [-0.1242, -0.2223, 0.023],
        ],
        rotor_directions=[-1.0, -1.0, 1.0, 1.0],
        thrust_coefficient=8.54858e-6,
        torque_coefficient=1e-6,
        rotor_speed_max_rad_s=1100.0,
        drag_body=[0.50, 0.30, 0.0],
        rotor_radius_m=0.133,
    )


@cache
def crazyflie() -> Vehicle:
    """Bitcraze Crazyflie 2.x, X configuration (one shared instance, as ``iris``).

    Numbers from RotorPy's parameter set (Folk et al., "RotorPy", 2023,
    rotorpy/vehicles/crazyflie_params.py, which cites Forster 2015, "System Identification of the
    Crazyflie 2.0 Nano Quadrocopter"): mass 0.03 kg, Ixx = Iyy = 1.43e-5, Izz = 2.89e-5 kg m^2, arm
    0.043 m on the diagonals, k_thrust 2.3e-8 N/(rad/s)^2, k_m 7.8e-10 N m/(rad/s)^2, rotor speed
    0-2500 rad/s. RotorPy sets the body drag to zero, and so do we; its motor time constant,
    0.072 s, is available through ``with_motor_lag``. Blade radius 0.0225 m: Bitcraze's 45 mm propellers.
    """
    d = 0.043 / np.sqrt(2.0)
    return Vehicle(
        name="crazyflie",
        mass_kg=0.03,
        inertia_kg_m2=np.diag([1.43e-5, 1.43e-5, 2.89e-5]),
        rotor_positions_m=[[d, -d, 0.0], [-d, d, 0.0], [d, d, 0.0], [-d, -d, 0.0]],
        rotor_directions=[-1.0, -1.0, 1.0, 1.0],
        thrust_coefficient=2.3e-8,
        torque_coefficient=7.8e-10,
        rotor_speed_max_rad_s=2500.0,
        rotor_radius_m=0.0225,
    )


PRESETS = {"iris": iris, "crazyflie": crazyflie}


def preset(name: str) -> Vehicle:
    try:
        return PRESETS[name]()
    except KeyError:
        raise ValueError(f"unknown vehicle preset {name!r}; choose from {sorted(PRESETS)}") from None
