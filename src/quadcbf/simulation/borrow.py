"""Borrowed views of a flight's records: the same arrays without their reference counts, for the loop.

Numba counts references to every array atomically: a compiled function increments the count of each array
it receives (a record's arrays included) when it starts and decrements it when it ends, and so does every
view it takes (``x[3:6]``, ``obstacles[i]``). In the C3BF flight loop these ``lock inc`` / ``lock dec``
instructions were about a third of the time of a tick (``perf`` on the loop; the calls, counted by their
call sites, came from every kernel: the QP, the rows, guidance, RK4). An array whose memory-info pointer is
null is not counted (numba's increment and decrement return at once), so ``borrow(record)`` gives the
record again with every array, nested records' included, pointing at the same data with a null
memory-info pointer: the loop then works on the same memory with no atomic operation at all.

A borrowed array owns nothing: it is valid while its owner is, so it must not outlive the call that
borrowed it nor be returned to Python (the loop returns only arrays it allocated itself). Borrow a function's
own arguments (its caller holds them for the whole call), never a temporary: ``borrow(np.zeros(3))`` points at
memory freed right after the call.
"""

from __future__ import annotations

from numba import types
from numba.core import cgutils
from numba.extending import intrinsic


def _borrowed(context, builder, typ, value):
    """``value`` of numba type ``typ`` with each array's meminfo and parent set to null (tuples recursively)."""
    if isinstance(typ, types.Array):
        source = context.make_array(typ)(context, builder, value)
        view = context.make_array(typ)(context, builder)
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        view.nitems = source.nitems
        view.itemsize = source.itemsize
        view.data = source.data
        view.shape = source.shape
        view.strides = source.strides
        return view._getvalue()
    if isinstance(typ, types.BaseTuple):
        items = [_borrowed(context, builder, item, builder.extract_value(value, i)) for i, item in enumerate(typ)]
        return context.make_tuple(builder, typ, items)
    context.nrt.incref(builder, typ, value)  # anything else is returned as itself: a new reference, as numba
    return value  # counts an intrinsic's result (a no-op for scalars; a typed list or a string stays alive)


@intrinsic
def borrow(typingctx, value):
    """``value`` (an array or a record of arrays and scalars) with its arrays borrowed (module docstring)."""

    def codegen(context, builder, signature, args):
        return _borrowed(context, builder, signature.args[0], args[0])

    return value(value), codegen
