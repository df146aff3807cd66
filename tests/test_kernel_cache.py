"""The numba cache guard: cached kernels are dropped exactly when the package's sources change."""

from __future__ import annotations

import json
from pathlib import Path

from quadcbf.kernel_cache import (
    IMPORTS_NAME,
    STAMP_NAME,
    _imports,
    invalidate_stale_cache,
    module_digests,
    sources_digest,
)


def kernel_source(root: Path, value: int, extra_import: str = "") -> str:
    """A module with one compiled function (``root`` is the package, named after its folder)."""
    head = f"from {root.name}.{extra_import} import GRAVITY\n" if extra_import else ""
    return f"{head}from numba import njit\n\n\n@njit(cache=True)\ndef f():\n    return {value}\n"


def fake_package(root: Path) -> tuple[Path, Path]:
    """A package with one kernel module and its cached compilation (index and data)."""
    (root / "sub" / "__pycache__").mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (root / "sub" / "__init__.py").write_text("")
    (root / "sub" / "kernel.py").write_text(kernel_source(root, 1))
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
    assert json.loads(stamp.read_text()) == module_digests(tmp_path)

    index.write_bytes(b"index")  # recompiled from these sources
    assert invalidate_stale_cache(tmp_path) == 0 and index.exists()

    (tmp_path / "cli.py").write_text("print('edited')\n")  # the front end, never in a kernel: cache kept
    assert invalidate_stale_cache(tmp_path) == 0 and index.exists()

    (tmp_path / "sub" / "kernel.py").write_text(kernel_source(tmp_path, 2))
    assert invalidate_stale_cache(tmp_path) == 1 and not index.exists()
    assert invalidate_stale_cache(tmp_path) == 0

    index.write_bytes(b"index")
    (tmp_path / "runner.py").write_text("GRAVITY = 9.81\n")  # no kernel imports it: cache kept
    assert invalidate_stale_cache(tmp_path) == 0 and index.exists()
    (tmp_path / "constants.py").write_text("GRAVITY = 9.81\n")
    (tmp_path / "sub" / "kernel.py").write_text(kernel_source(tmp_path, 2, "constants"))
    assert invalidate_stale_cache(tmp_path) == 1 and not index.exists()
    index.write_bytes(b"index")
    (tmp_path / "constants.py").write_text("GRAVITY = 9.80665\n")  # no numba, but a kernel imports it
    assert invalidate_stale_cache(tmp_path) == 1 and not index.exists()


def test_digest_covers_file_names_and_contents(tmp_path):
    fake_package(tmp_path)
    before = sources_digest(tmp_path)
    (tmp_path / "sub" / "kernel.py").rename(tmp_path / "sub" / "renamed.py")
    assert sources_digest(tmp_path) != before
    assert len(before) == 64 and all(c in "0123456789abcdef" for c in before)


def test_an_edit_drops_only_the_kernels_that_import_it(tmp_path):
    index, _ = fake_package(tmp_path)
    (tmp_path / "other.py").write_text(kernel_source(tmp_path, 3))
    other = tmp_path / "__pycache__" / "other.f-5.py311.nbi"
    other.parent.mkdir(exist_ok=True)
    invalidate_stale_cache(tmp_path)
    index.write_bytes(b"index")
    other.write_bytes(b"index")
    (tmp_path / "other.py").write_text(kernel_source(tmp_path, 4))  # sub.kernel does not import it
    assert invalidate_stale_cache(tmp_path) == 1 and index.exists() and not other.exists()
    other.write_bytes(b"index")
    (tmp_path / "sub" / "kernel.py").write_text(kernel_source(tmp_path, 5, "other"))
    (tmp_path / "other.py").write_text(kernel_source(tmp_path, 6))  # now it does: both recompile
    assert invalidate_stale_cache(tmp_path) == 2 and not index.exists() and not other.exists()


def test_the_import_scan_reads_every_form_of_import_statement():
    source = b"""'''A docstring: from here import (the rest of a sentence'''
import os, quadcbf.alpha as a  # a comment (with a parenthesis
from quadcbf.beta import (  # noqa: F401 (re-exported)
    one,
    two as second,  # two's alias
)
from quadcbf.gamma import three, \\
    four
import numpy as np; from quadcbf.eta import theta
if True: from quadcbf.iota import kappa
try: import quadcbf.lam
except ImportError: pass
def f():
    from quadcbf import delta
    import quadcbf.epsilon.zeta
from . import sibling
from ..mu import nu
from numpy import quadcbf
"""
    assert _imports(source, "quadcbf", "sub.module", False) == {
        "alpha", "beta", "beta.one", "beta.two", "gamma", "gamma.three", "gamma.four", "eta", "eta.theta", "iota",
        "iota.kappa", "lam", "delta", "epsilon", "epsilon.zeta", "sub", "sub.sibling", "mu", "mu.nu"}
    assert _imports(b"from . import sibling\nfrom .inner import x\n", "quadcbf", "sub", True) == {
        "sub", "sub.sibling", "sub.inner", "sub.inner.x"}


def test_imports_are_remembered_per_source_and_read_again_when_it_changes(tmp_path):
    fake_package(tmp_path)
    (tmp_path / "constants.py").write_text("GRAVITY = 9.81\n")
    first = module_digests(tmp_path)
    remembered = json.loads((tmp_path / "__pycache__" / IMPORTS_NAME).read_text())
    assert remembered["files"]["sub/kernel.py"][1] == []
    (tmp_path / "sub" / "kernel.py").write_text(kernel_source(tmp_path, 1, "constants"))
    second = module_digests(tmp_path)
    assert second["sub.kernel"] != first["sub.kernel"]
    remembered = json.loads((tmp_path / "__pycache__" / IMPORTS_NAME).read_text())
    assert remembered["files"]["sub/kernel.py"][1] == ["constants", "constants.GRAVITY"]
    (tmp_path / "constants.py").write_text("GRAVITY = 9.80665\n")  # the remembered import still counts
    assert module_digests(tmp_path)["sub.kernel"] != second["sub.kernel"]


def test_an_unreadable_file_is_no_module(tmp_path):
    fake_package(tmp_path)
    before = module_digests(tmp_path)
    (tmp_path / "sub" / ".#kernel.py").symlink_to(tmp_path / "nowhere")  # an editor's lock link
    assert module_digests(tmp_path) == before
    assert invalidate_stale_cache(tmp_path) >= 0


def test_a_damaged_imports_file_is_read_again_and_the_guard_still_drops_stale_kernels(tmp_path):
    index, _ = fake_package(tmp_path)
    clean = module_digests(tmp_path)
    invalidate_stale_cache(tmp_path)
    remembered = tmp_path / "__pycache__" / IMPORTS_NAME
    for damage in ({"format": 1, "files": {"sub/kernel.py": [json.loads(remembered.read_text())["files"]
                                                              ["sub/kernel.py"][0], 5]}},
                   {"format": 1, "files": {"sub/kernel.py": None}}, {"format": 99, "files": {}}, [1, 2]):
        remembered.write_text(json.dumps(damage))
        assert module_digests(tmp_path) == clean
    index.write_bytes(b"index")
    remembered.write_text("{not json")
    (tmp_path / "sub" / "kernel.py").write_text(kernel_source(tmp_path, 7))
    assert invalidate_stale_cache(tmp_path) == 1 and not index.exists()


def test_remembered_imports_are_used_without_parsing(tmp_path, monkeypatch):
    import quadcbf.kernel_cache

    fake_package(tmp_path)
    first = module_digests(tmp_path)

    def no_parsing(*args):
        raise AssertionError("parsed a module whose imports were remembered")

    monkeypatch.setattr(quadcbf.kernel_cache, "_imports", no_parsing)
    assert module_digests(tmp_path) == first
