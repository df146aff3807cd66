"""Prebuilt kernels: a bundle of numba's cache, built in one checkout, loads without compiling in another."""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest
from click.testing import CliRunner

from quadcbf import kernel_bundle
from quadcbf.cli import main
from quadcbf.kernel_bundle import BUNDLE_DIR, build, bundle_stem, install, machine
from quadcbf.kernel_cache import PACKAGE_DIR, invalidate_stale_cache, module_digests

KERNEL = ("from numba import njit\n\n\n@njit(cache=True)\ndef f(x):\n    return x + {value}\n\n\n"
          "@njit(cache=True)\ndef g(x):\n    return 2 * x\n")


def toy_package(root: Path, value: int = 1) -> Path:
    """A package ``toykernels`` with one kernel module, not compiled yet."""
    package = root / "toykernels"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "sub" / "__init__.py").write_text("")
    (package / "sub" / "kernel.py").write_text(KERNEL.format(value=value))
    return package


def call_kernel(package: Path) -> dict:
    """In a new process: the cache guard's check on ``package`` (as ``import quadcbf`` runs it), then one call
    of its kernel; the result and numba's cache hits and misses."""
    code = (
        "import json, sys; from pathlib import Path\n"
        "from quadcbf.kernel_cache import invalidate_stale_cache\n"
        "invalidate_stale_cache(Path(sys.argv[1]))\n"
        "from toykernels.sub.kernel import f, g\n"
        "print(json.dumps({'value': f(1.0) + g(1.0), 'hits': sum(f.stats.cache_hits.values())"
        " + sum(g.stats.cache_hits.values()), 'misses': sum(f.stats.cache_misses.values())"
        " + sum(g.stats.cache_misses.values())}))\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(package.parent), *sys.path])}
    done = subprocess.run([sys.executable, "-c", code, str(package)], env=env, capture_output=True, text=True,
                          check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def toy_bundle(tmp_path_factory):
    """A toy package compiled once and its bundle: (package, bundle folder)."""
    root = tmp_path_factory.mktemp("built")
    package = toy_package(root)
    assert call_kernel(package) == {"value": 4.0, "hits": 0, "misses": 2}  # compiled and cached
    bundle = build(root / "bundle", package_dir=package)
    assert bundle.name == f"{bundle_stem(machine())}.tar.xz"
    return package, bundle.parent


def fresh_copy(package: Path, root: Path) -> Path:
    """The package's sources alone (no cache) in another folder, as a new clone would have them."""
    copy = root / "clone" / package.name
    shutil.copytree(package, copy, ignore=shutil.ignore_patterns("__pycache__"))
    invalidate_stale_cache(copy)  # what import runs first in a new checkout: records the sources' digests
    return copy


def cache_files(package: Path) -> list[str]:
    return sorted(p.name for p in package.rglob("*.nb[ic]"))


def test_a_bundle_loads_in_a_fresh_checkout_without_compiling(toy_bundle, tmp_path):
    package, bundle_dir = toy_bundle
    manifest = json.loads(next(bundle_dir.glob("*.json")).read_text())
    assert manifest["machine"] == machine()
    assert manifest["modules"]["sub.kernel"]["digest"] == module_digests(package)["sub.kernel"]
    copy = fresh_copy(package, tmp_path)
    assert install(bundle_dir, copy) == 4  # each function's index and its one data file
    assert cache_files(copy) == cache_files(package)
    assert call_kernel(copy) == {"value": 4.0, "hits": 2, "misses": 0}  # loaded, not compiled
    assert install(bundle_dir, copy) == 0  # already there: nothing to do


def test_a_bundle_is_not_unpacked_for_edited_sources_or_another_machine(toy_bundle, tmp_path):
    package, bundle_dir = toy_bundle
    edited = fresh_copy(package, tmp_path / "edited")
    (edited / "sub" / "kernel.py").write_text(KERNEL.format(value=5))
    assert install(bundle_dir, edited) == 0 and cache_files(edited) == []
    assert call_kernel(edited) == {"value": 8.0, "hits": 0, "misses": 2}  # compiled from the edited source

    for key, value in (("cpu", "another-cpu"), ("numpy", "1.0.0"), ("features", "+sse2")):
        elsewhere = damaged_copy(bundle_dir, tmp_path / key, lambda manifest, _, k=key, v=value:
                                 manifest["machine"].update({k: v}))
        copy = fresh_copy(package, tmp_path / key)
        assert install(elsewhere, copy) == 0 and cache_files(copy) == []


def test_a_users_own_cache_is_kept_and_the_other_functions_unpacked(toy_bundle, tmp_path):
    package, bundle_dir = toy_bundle
    copy = fresh_copy(package, tmp_path)
    (copy / "sub" / "__pycache__").mkdir()
    own = copy / "sub" / "__pycache__" / next(p.name for p in package.rglob("kernel.f-*.nbi"))
    own.write_bytes(b"the user's own index")
    assert install(bundle_dir, copy) == 2  # g's index and data; f's own index kept, its data not written
    assert own.read_bytes() == b"the user's own index"
    assert cache_files(copy) == sorted([own.name, *(p.name for p in package.rglob("kernel.g-*"))])


def damaged_copy(bundle_dir: Path, root: Path, damage) -> Path:
    """The bundle folder copied and ``damage(manifest dict, archive path)`` applied to the copy."""
    copy = root / "damaged"
    shutil.copytree(bundle_dir, copy)
    manifest_path = next(copy.glob("*.json"))
    manifest = json.loads(manifest_path.read_text())
    damage(manifest, kernel_bundle.bundle_of(manifest_path))
    manifest_path.write_text(json.dumps(manifest))
    return copy


def flip_bytes(archive: Path) -> None:
    data = bytearray(archive.read_bytes())
    data[len(data) // 2: len(data) // 2 + 500] = bytes(500)
    archive.write_bytes(bytes(data))


@pytest.mark.parametrize("damage", [
    lambda manifest, archive: flip_bytes(archive),
    lambda manifest, archive: archive.write_bytes(archive.read_bytes()[: len(archive.read_bytes()) // 2]),
    lambda manifest, archive: manifest["sha256"].update(dict.fromkeys(manifest["sha256"], "0" * 64)),
    lambda manifest, archive: manifest.update(modules=[]),
], ids=["zeroed bytes", "truncated", "other hashes", "modules a list"])
def test_a_damaged_bundle_writes_nothing_and_never_raises(toy_bundle, tmp_path, damage):
    package, bundle_dir = toy_bundle
    copy = fresh_copy(package, tmp_path)
    assert install(damaged_copy(bundle_dir, tmp_path, damage), copy) == 0
    assert cache_files(copy) == []
    assert call_kernel(copy)["value"] == 4.0  # compiles as without a bundle


def test_a_member_outside_the_package_or_not_a_file_is_refused(toy_bundle, tmp_path):
    package, _ = toy_bundle
    copy = fresh_copy(package, tmp_path)
    target = machine()
    stem = bundle_stem(target)
    evil = tmp_path / "evil"
    evil.mkdir()
    with tarfile.open(evil / f"{stem}.tar.xz", "w:xz") as tar:
        info = tarfile.TarInfo("../escaped.nbi")
        info.size = 4
        tar.addfile(info, io.BytesIO(b"evil"))
        link = tarfile.TarInfo("sub/__pycache__/kernel.f-4.py311.nbi")
        link.type, link.linkname = tarfile.SYMTYPE, "/etc/passwd"
        tar.addfile(link)
    digest = module_digests(copy)["sub.kernel"]
    for files in ({"../escaped.nbi": []}, {"sub/__pycache__/kernel.f-4.py311.nbi": []}):
        manifest = {"format": kernel_bundle.FORMAT, "machine": target, "sha256": dict.fromkeys(files, "0" * 64),
                    "modules": {"sub.kernel": {"digest": digest, "files": files}}}
        (evil / f"{stem}.json").write_text(json.dumps(manifest))
        assert install(evil, copy) == 0
    assert not (copy.parent / "escaped.nbi").exists() and cache_files(copy) == []


def test_nothing_cached_is_a_clear_error(tmp_path):
    package = toy_package(tmp_path)
    with pytest.raises(ValueError, match="no current compiled kernels"):
        build(tmp_path / "bundle", package_dir=package)


def test_the_shipped_bundle_is_built_from_these_sources():
    """A kernel edited without `quadcbf kernels build` afterwards would leave a fresh install compiling. Only a
    bundle for this machine can be rebuilt here, so only such a bundle is held to it."""
    manifests = kernel_bundle.shipped_manifests(BUNDLE_DIR)
    assert manifests, f"no prebuilt kernels in {BUNDLE_DIR}"
    digests = module_digests(PACKAGE_DIR)
    here = [(path, manifest) for path, manifest in manifests if manifest["machine"] == machine()]
    if not here:
        pytest.skip("no shipped bundle is for this machine")
    for path, manifest in here:
        stale = sorted(name for name, module in manifest["modules"].items()
                       if digests.get(name) != module["digest"])
        assert not stale, f"{path.name}: built from other sources of {stale}: run `quadcbf kernels build`"
        assert any(".fly-" in index for index in manifest["modules"]["simulation.loop"]["files"])
        with tarfile.open(kernel_bundle.bundle_of(path)) as tar:
            hashes = {info.name: hashlib.sha256(tar.extractfile(info).read()).hexdigest() for info in tar}
        assert hashes == manifest["sha256"]  # the archive is the one its manifest describes


def test_kernels_status_and_build_from_the_command_line(tmp_path):
    status = CliRunner().invoke(main, ["kernels", "status"])
    assert status.exit_code == 0, status.output
    assert f"bundle for this machine: {bundle_stem(machine())}.tar.xz" in status.output
    assert "modules current" in status.output
    built = CliRunner().invoke(main, ["kernels", "build", "--out", str(tmp_path)])
    assert built.exit_code == 0, built.output
    manifest = json.loads((tmp_path / f"{bundle_stem(machine())}.json").read_text())
    assert "simulation.loop" in manifest["modules"]  # this process's flights loaded or compiled it
    with tarfile.open(tmp_path / f"{bundle_stem(machine())}.tar.xz") as tar:
        names = set(tar.getnames())
    listed = {f for module in manifest["modules"].values() for index, data in module["files"].items()
              for f in (index, *data)}
    assert names == listed == set(manifest["sha256"])


def test_import_unpacks_the_shipped_kernels_into_a_fresh_copy_unless_told_not_to(tmp_path):
    fits = any(manifest["machine"] == machine() for _, manifest in kernel_bundle.shipped_manifests(BUNDLE_DIR))
    for switch in ("0", "1"):
        copy = tmp_path / switch / PACKAGE_DIR.name
        shutil.copytree(PACKAGE_DIR, copy, ignore=shutil.ignore_patterns("__pycache__"))
        env = {**os.environ, "PYTHONPATH": str(copy.parent), "QUADCBF_PREBUILT_KERNELS": switch}
        done = subprocess.run([sys.executable, "-c", "import quadcbf; print(quadcbf.__file__)"], env=env,
                              capture_output=True, text=True, check=True)
        assert done.stdout.strip() == str(copy / "__init__.py")
        unpacked = cache_files(copy)
        if switch == "0":
            assert unpacked == []
        elif not fits:
            pytest.skip("no shipped bundle is for this machine")
        else:
            assert any(name.startswith("loop.fly-") for name in unpacked) and len(unpacked) > 100


def test_without_hard_links_the_kernels_still_unpack(toy_bundle, tmp_path, monkeypatch):
    package, bundle_dir = toy_bundle
    copy = fresh_copy(package, tmp_path)

    def no_links(src, dst):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(kernel_bundle.os, "link", no_links)
    assert install(bundle_dir, copy) == 4
    monkeypatch.undo()
    assert call_kernel(copy) == {"value": 4.0, "hits": 2, "misses": 0}
    assert not list(copy.rglob("*quadcbf-tmp*"))


def test_a_failed_unpack_is_remembered_and_not_tried_on_every_import(toy_bundle, tmp_path, monkeypatch):
    package, bundle_dir = toy_bundle
    last = max(json.loads(next(bundle_dir.glob("*.json")).read_text())["sha256"])
    damaged = damaged_copy(bundle_dir, tmp_path, lambda manifest, _: manifest["sha256"].update({last: "0" * 64}))
    copy = fresh_copy(package, tmp_path)
    assert install(damaged, copy) == 0 and cache_files(copy) == []  # only the last member's hash is wrong
    assert (copy / "__pycache__" / kernel_bundle.FAILED_NAME).is_file()
    tried = []
    monkeypatch.setattr(kernel_bundle, "_unpack", lambda *args: tried.append(args) or 0)
    assert install(damaged, copy) == 0 and tried == []
    assert install(bundle_dir, copy) == 0 and len(tried) == 1  # another manifest is tried


def test_nothing_is_unpacked_where_numba_keeps_its_cache_elsewhere(toy_bundle, tmp_path, monkeypatch):
    package, bundle_dir = toy_bundle
    copy = fresh_copy(package, tmp_path)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba-cache"))
    assert install(bundle_dir, copy) == 0 and cache_files(copy) == []


@pytest.mark.parametrize("damage", [
    lambda manifest: manifest.update(modules=[]),
    lambda manifest: manifest["modules"]["sub.kernel"].update(files=["x"]),
    lambda manifest: manifest.pop("sha256"),
    lambda manifest: manifest["machine"].pop("numpy"),
    lambda manifest: manifest["modules"]["sub.kernel"]["files"].update({"sub/__pycache__/kernel.h.nbi\n": []}),
], ids=["modules a list", "files a list", "no hashes", "no numpy", "a name with a newline"])
def test_a_malformed_manifest_is_no_bundle(toy_bundle, tmp_path, damage):
    _, bundle_dir = toy_bundle
    damaged = damaged_copy(bundle_dir, tmp_path, lambda manifest, _: damage(manifest))
    assert kernel_bundle.shipped_manifests(damaged) == []
    assert kernel_bundle.status(damaged)[-1] == f"no prebuilt kernels shipped in {damaged}"
