"""quadcbf: safe quadrotor flight research.

Iris rigid-body and rotor dynamics, a geometric SE(3) tracking controller, minimum-snap
trajectories and Collision-Cone Control Barrier Function (C3BF) safety filters.
Conventions: SI units, world frame ENU (z up), body frame FLU.
"""

from quadcbf.kernel_cache import invalidate_stale_cache

__version__ = "0.1.0"

invalidate_stale_cache()  # before any compiled kernel is loaded from numba's cache
