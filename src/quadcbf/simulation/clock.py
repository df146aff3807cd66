"""A cycle counter readable from compiled code, calibrated against time.perf_counter.

Numba has no clock in nopython mode; LLVM's readcyclecounter intrinsic (the TSC on x86-64)
costs about 10 ns and keeps the flight loop cacheable, unlike a ctypes call.
"""

from __future__ import annotations

import time
from functools import lru_cache

from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic


@intrinsic
def _read_cycle_counter(typingctx):
    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(64), [])
        fn = builder.module.declare_intrinsic("llvm.readcyclecounter", fnty=fnty)
        return builder.call(fn, [])

    return types.int64(), codegen


@njit(cache=True)
def cycles() -> int:
    return _read_cycle_counter()


@lru_cache(maxsize=1)
def cycles_per_second() -> float:
    """Counter rate, measured over 50 ms against the wall clock (once per process)."""
    cycles()
    c0, t0 = cycles(), time.perf_counter()
    while time.perf_counter() - t0 < 0.05:
        pass
    c1, t1 = cycles(), time.perf_counter()
    rate = (c1 - c0) / (t1 - t0)
    if rate <= 0:
        raise RuntimeError("the cycle counter does not advance on this machine")
    return rate
