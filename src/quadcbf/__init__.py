"""quadcbf: safe quadrotor flight research.

Iris rigid-body and rotor dynamics, a geometric SE(3) tracking controller, minimum-snap
trajectories and Collision-Cone Control Barrier Function (C3BF) safety filters.
Conventions: SI units, world frame ENU (z up), body frame FLU.
"""

__version__ = "0.1.0"
