"""Dynamics: the 6-DoF rigid body with rotor thrusts, and the physics back-end interface."""
