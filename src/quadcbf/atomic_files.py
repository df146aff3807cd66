"""Atomic file writes for every file quadcbf produces (flight logs, metrics, tables, plots, reports).

A file is written to a temporary name beside its target and renamed over it, so a reader (or a crash)
never sees half a file. The temporary file is created with mode 0666 filtered by the process umask,
like any file ``open(..., "w")`` makes (0644 under the usual umask 022), not mkstemp's private 0600.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


def _create_temporary(path: Path) -> Path:
    """A new empty file beside ``path``, same suffix (writers infer the format), umask-respecting mode."""
    for _ in range(100):
        tmp = path.with_name(f".{path.stem}.{secrets.token_hex(4)}{path.suffix}")
        try:
            fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            continue
        os.close(fd)
        return tmp
    raise FileExistsError(f"no free temporary name beside {path}")


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` to write to; it is renamed to ``path`` on success."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _create_temporary(path)
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write UTF-8 text with Unix newlines atomically."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="\n")
    return path


def write_json_atomic(path: str | Path, payload: Any) -> Path:
    """Write JSON atomically; NaN or infinity is an error (ValueError), never silently written."""
    return write_text_atomic(path, json.dumps(payload, indent=2, allow_nan=False) + "\n")
