"""How quadcbf starts worker processes (the campaign's flight workers, the paper's drawing workers)."""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Sequence
from typing import Any


def process_context(preload: Sequence[str] = ()) -> Any:
    """forkserver where the platform has it (clean children, fork-free of this process's threads), else spawn.

    ``preload``: modules the fork server imports once for every worker it starts (only the first call of a
    process sets them: the server is started once)."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(preload))
    return context


def ignore_interrupts() -> None:
    """A worker's initializer: Ctrl-C is the parent's to handle (it shuts the pool down), not each worker's."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
