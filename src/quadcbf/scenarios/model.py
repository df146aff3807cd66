"""A flight scenario: vehicle, mission, obstacles and settings, validated and immutable."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadcbf.control.gains import ControllerGains
from quadcbf.safety.config import SafetyConfig
from quadcbf.safety.obstacles import Obstacle
from quadcbf.trajectories.base import Trajectory
from quadcbf.vehicle import Vehicle


@dataclass(frozen=True, eq=False)
class Scenario:
    """Everything a flight needs, in SI units; built by the loader or directly (defaults as in the files)."""

    name: str
    duration_s: float
    vehicle: Vehicle
    vehicle_radius_m: float
    trajectory: Trajectory
    initial_position_m: np.ndarray
    initial_attitude_rpy_deg: np.ndarray = field(default_factory=lambda: np.zeros(3))
    initial_velocity_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    obstacles: tuple[Obstacle, ...] = ()
    physics_hz: float = 500.0
    control_hz: float = 500.0
    safety: SafetyConfig = field(default_factory=SafetyConfig)  # the c3bf filter at its defaults
    gains: ControllerGains = field(default_factory=ControllerGains)
    description: str = ""
    source: Path | None = None
