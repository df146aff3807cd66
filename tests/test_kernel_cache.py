"""The numba cache guard: cached kernels are dropped exactly when the package's sources change."""

from __future__ import annotations

from pathlib import Path

from quadcbf.kernel_cache import STAMP_NAME, invalidate_stale_cache, sources_digest


def fake_package(root: Path) -> tuple[Path, Path]:
    """A package with one kernel module and its cached compilation (index and data)."""
    (root / "sub" / "__pycache__").mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (root / "sub" / "kernel.py").write_text("from numba import njit\n\n\ndef f():\n    return 1\n")
    (root / "cli.py").write_text("print('no kernels here')\n")
    index = root / "sub" / "__pycache__" / "kernel.f-1.py311.nbi"
    data = root / "sub" / "__pycache__" / "kernel.f-1.py311.1.nbc"
    index.write_bytes(b"index")
    data.write_bytes(b"data")
    return index, data


def test_cache_kept_while_sources_are_unchanged_and_dropped_when_one_changes(tmp_path):
    index, data = fake_package(tmp_path)
    assert invalidate_stale_cache(tmp_path) == 2  # no stamp yet: unknown provenance, dropped
    assert not index.exists() and not data.exists()
    stamp = tmp_path / "__pycache__" / STAMP_NAME
    assert stamp.read_text().strip() == sources_digest(tmp_path)

    index.write_bytes(b"index")  # recompiled from these sources
    assert invalidate_stale_cache(tmp_path) == 0 and index.exists()

    (tmp_path / "cli.py").write_text("print('edited')\n")  # the front end, never in a kernel: cache kept
    assert invalidate_stale_cache(tmp_path) == 0 and index.exists()

    (tmp_path / "sub" / "kernel.py").write_text("from numba import njit\n\n\ndef f():\n    return 2\n")
    assert invalidate_stale_cache(tmp_path) == 1 and not index.exists()
    assert invalidate_stale_cache(tmp_path) == 0

    index.write_bytes(b"index")
    (tmp_path / "constants.py").write_text("GRAVITY = 9.81\n")  # no numba, but a kernel may read it
    assert invalidate_stale_cache(tmp_path) == 1 and not index.exists()


def test_digest_covers_file_names_and_contents(tmp_path):
    fake_package(tmp_path)
    before = sources_digest(tmp_path)
    (tmp_path / "sub" / "kernel.py").rename(tmp_path / "sub" / "renamed.py")
    assert sources_digest(tmp_path) != before
    assert len(before) == 64 and all(c in "0123456789abcdef" for c in before)
