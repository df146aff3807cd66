"""Prebuilt kernels: numba's cache files shipped with the package, so that a fresh install's first flight loads
machine code instead of compiling it for minutes (ahead-of-time compilation by way of numba's own cache).

numba keys a cached kernel on the SHA-256 of its source file, the function's bytecode, its signature and the
target machine (the LLVM triple, CPU name and features), and ignores a cache written by another numba version:
the cache of one checkout is valid in another checkout of the same sources on the same kind of CPU (numba's
documentation calls this cache sharing). A bundle is an xz-compressed tar of the cache files of every kernel
module whose sources, with everything they import (``kernel_cache.module_digests``), are the ones its kernels
were compiled from, and beside it a JSON manifest naming numba's version, the Python cache tag, the machine and
each module's digest and files.

On ``import quadcbf`` the bundle of this numba, Python and machine, if the package ships one, is unpacked into
the ``__pycache__`` folders of the modules whose digest equals the bundle's and which have no cache of their
own yet. Everything else compiles as before: another CPU, another numba, an edited kernel module.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import sys
import tarfile
from datetime import datetime, timezone
from pathlib import Path

from quadcbf.kernel_cache import PACKAGE_DIR, STAMP_NAME, module_digests

BUNDLE_DIR = PACKAGE_DIR / "prebuilt_kernels"
FORMAT = 1


def machine() -> dict[str, str]:
    """What a cached kernel must match to load here: numba's version, the Python cache tag and numba's
    target machine (the key numba files every cached kernel under)."""
    import numba
    from numba.core.registry import cpu_target

    triple, cpu, features = cpu_target.target_context.codegen().magic_tuple()
    return {"numba": numba.__version__, "python": sys.implementation.cache_tag, "triple": triple, "cpu": cpu,
            "features": features}


def bundle_stem(target: dict[str, str]) -> str:
    """The file name (without suffix) of the bundle for ``target``: readable parts, then a hash of all of it."""
    tag = hashlib.sha256(json.dumps(target, sort_keys=True).encode()).hexdigest()[:12]
    return f"kernels-{target['python']}-numba{target['numba']}-{target['cpu']}-{tag}"


def bundle_of(manifest: Path) -> Path:
    """The archive beside a manifest (``<stem>.json`` -> ``<stem>.tar.xz``; the stem has dots of its own)."""
    return manifest.with_name(manifest.name.removesuffix(".json") + ".tar.xz")


def manifest_of(bundle: Path) -> Path:
    """The manifest beside an archive."""
    return bundle.with_name(bundle.name.removesuffix(".tar.xz") + ".json")


def _valid_index(index: Path, source: Path, target: dict[str, str]) -> list[str] | None:
    """The data files of a numba index if it is current (this numba, this source's hash) and every entry
    is for ``target``'s machine; None otherwise."""
    with index.open("rb") as f:
        version = pickle.load(f)
        rest = f.read()
    if version != target["numba"]:
        return None
    stamp, overloads = pickle.loads(rest)
    if stamp != hashlib.sha256(source.read_bytes()).digest():
        return None
    machine_key = (target["triple"], target["cpu"], target["features"])
    if not overloads or any(key[1] != machine_key for key in overloads):
        return None
    return sorted(overloads.values())


def cached_kernels(package_dir: Path = PACKAGE_DIR, target: dict[str, str] | None = None
                   ) -> dict[str, dict[str, list[str]]]:
    """Per kernel module whose cache is current (``kernel_cache``'s stamp records its present digest): each
    index file (relative to the package) with its data files."""
    target = target or machine()
    digests = module_digests(package_dir)
    try:
        recorded = json.loads((package_dir / "__pycache__" / STAMP_NAME).read_text())
    except (OSError, ValueError):
        recorded = {}
    out: dict[str, dict[str, list[str]]] = {}
    for name, digest in digests.items():
        if recorded.get(name) != digest:
            continue
        source = package_dir.joinpath(*name.split(".")).with_suffix(".py")
        if not source.exists():
            source = package_dir.joinpath(*name.split("."), "__init__.py")
        files = {}
        for index in sorted((source.parent / "__pycache__").glob(f"{source.stem}.*.nbi")):
            data = _valid_index(index, source, target)
            if data and all((index.parent / d).exists() for d in data):
                files[index.relative_to(package_dir).as_posix()] = [
                    (index.parent / d).relative_to(package_dir).as_posix() for d in data]
        if files:
            out[name] = files
    return out


def build(out_dir: Path = BUNDLE_DIR, package_dir: Path = PACKAGE_DIR) -> Path:
    """Pack every current cached kernel of the package into ``out_dir`` (bundle and manifest, each written
    atomically) and return the bundle's path. Raises ValueError when nothing is cached."""
    target = machine()
    kernels = cached_kernels(package_dir, target)
    if not kernels:
        raise ValueError(f"{package_dir}: no current compiled kernels in its __pycache__ folders to pack")
    digests = module_digests(package_dir)
    manifest = {"format": FORMAT, "machine": target, "built": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                "modules": {name: {"digest": digests[name], "files": files} for name, files in sorted(kernels.items())}}
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:xz", preset=6) as tar:
        for files in manifest["modules"].values():
            for index, data in files["files"].items():
                for member in (*data, index):
                    tar.add(package_dir / member, arcname=member)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = bundle_stem(target)
    bundle = out_dir / f"{stem}.tar.xz"
    _write_atomic(bundle, buffer.getvalue())
    _write_atomic(manifest_of(bundle), (json.dumps(manifest, indent=1, sort_keys=True) + "\n").encode())
    return bundle


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    tmp.replace(path)


def shipped_manifests(bundle_dir: Path) -> list[tuple[Path, dict]]:
    out = []
    for path in sorted(bundle_dir.glob("kernels-*.json")):
        try:
            manifest = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(manifest, dict) and manifest.get("format") == FORMAT:
            out.append((path, manifest))
    return out


def missing_files(manifest: dict, digests: dict[str, str], package_dir: Path = PACKAGE_DIR) -> list[str]:
    """The bundle's members to unpack: the index and data files of every function of a module whose digest
    is the bundle's and whose index is not in the package yet (an index present is the user's own cache:
    kept, and its data files with it)."""
    out = []
    for name, module in manifest.get("modules", {}).items():
        if digests.get(name) != module.get("digest"):
            continue
        for index, data in module["files"].items():
            if not (package_dir / index).exists():
                out.extend([*data, index])
    return out


def install(bundle_dir: Path = BUNDLE_DIR, package_dir: Path = PACKAGE_DIR,
            digests: dict[str, str] | None = None) -> int:
    """Unpack the shipped bundle that matches this machine into the package's ``__pycache__`` folders (the
    missing functions of the modules whose sources it was built from); returns how many files it wrote.

    Cheap when there is nothing to do (the manifests are read and the index files looked for; numba's machine
    is asked only when something is missing). Best effort: an unwritable package or a broken bundle only means
    the kernels compile as they would have, never that the import fails."""
    try:
        manifests = shipped_manifests(bundle_dir)
        if not manifests:
            return 0
        digests = module_digests(package_dir) if digests is None else digests
        wanted = [(path, manifest, missing_files(manifest, digests, package_dir)) for path, manifest in manifests]
        wanted = [item for item in wanted if item[2]]
        if not wanted:
            return 0
        target = machine()
        for path, manifest, members in wanted:
            if manifest.get("machine") == target:
                return _unpack(bundle_of(path), members, package_dir)
        return 0
    except (OSError, ValueError, KeyError, tarfile.TarError, pickle.UnpicklingError):
        return 0


def _unpack(bundle: Path, members: list[str], package_dir: Path) -> int:
    """Write each wanted member, each atomically, in one pass over the archive (a compressed tar read out
    of order decompresses again from its start). The bundle stores a function's data files before its index,
    so numba never sees an index without its data."""
    wanted = set(members)
    written = 0
    with tarfile.open(bundle, mode="r:xz") as tar:
        for info in tar:
            if info.name not in wanted:
                continue
            if not info.isfile() or info.name.startswith("/") or ".." in Path(info.name).parts:
                raise ValueError(f"{bundle}: member {info.name!r} is not a file inside the package")
            target = package_dir / info.name
            target.parent.mkdir(parents=True, exist_ok=True)
            _write_atomic(target, tar.extractfile(info).read())
            written += 1
    return written


def status(bundle_dir: Path = BUNDLE_DIR, package_dir: Path = PACKAGE_DIR) -> list[str]:
    """Lines for ``quadcbf kernels status``: this machine, each shipped bundle, whether it matches it, and how
    many of its modules were built from these sources."""
    target = machine()
    digests = module_digests(package_dir)
    lines = [f"this machine: numba {target['numba']}, {target['python']}, {target['triple']}, CPU {target['cpu']}",
             f"bundle for this machine: {bundle_stem(target)}.tar.xz"]
    manifests = shipped_manifests(bundle_dir)
    if not manifests:
        lines.append(f"no prebuilt kernels shipped in {bundle_dir}")
    for path, manifest in manifests:
        modules = manifest.get("modules", {})
        current = sum(digests.get(name) == module.get("digest") for name, module in modules.items())
        there = manifest.get("machine", {})
        fits = "matches this machine" if there == target else (
            f"for another machine (numba {there.get('numba')}, {there.get('python')}, CPU {there.get('cpu')})")
        lines.append(f"{bundle_of(path).name}: built {manifest.get('built')}, {fits}; {current} of its "
                     f"{len(modules)} modules current (built from these sources)")
    return lines
