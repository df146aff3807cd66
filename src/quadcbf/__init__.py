"""quadcbf: safe quadrotor flight research.

Iris rigid-body and rotor dynamics, a geometric SE(3) tracking controller, minimum-snap
trajectories and Collision-Cone Control Barrier Function (C3BF) safety filters.
Conventions: SI units, world frame ENU (z up), body frame FLU.
"""

import os
import warnings

from quadcbf import kernel_bundle
from quadcbf.kernel_cache import invalidate_stale_cache, module_digests

__version__ = "0.1.0"


def _prepare_kernel_cache() -> None:
    """Before any compiled kernel is loaded from numba's cache: drop the kernels of edited sources, then unpack
    the shipped prebuilt kernels this machine can use (QUADCBF_PREBUILT_KERNELS=0: compile them instead).
    Best effort: neither may keep the package from importing."""
    try:
        digests = module_digests()
    except Exception as exc:
        warnings.warn(f"quadcbf could not check its cached kernels against its sources ({exc!r}); if a kernel "
                      f"misbehaves, delete the __pycache__ folders under {kernel_bundle.PACKAGE_DIR}", stacklevel=2)
        return
    invalidate_stale_cache(digests=digests)
    if os.environ.get("QUADCBF_PREBUILT_KERNELS", "1") != "0":
        kernel_bundle.install(digests=digests)


_prepare_kernel_cache()
