"""Prebuilt kernels: numba's cache files shipped with the package, so that a fresh install's first flight loads
machine code instead of compiling it for minutes (ahead-of-time compilation by way of numba's own cache).

numba keys a cached kernel on the SHA-256 of its source file, the function's bytecode, its signature and the
target machine (the LLVM triple, CPU name and features), and ignores a cache written by another numba version:
the cache of one checkout is valid in another checkout of the same sources on the same kind of CPU (numba's
documentation calls this cache sharing). A bundle is an xz-compressed tar of the cache files of every kernel
module whose sources, with everything they import (``kernel_cache.module_digests``), are the ones its kernels
were compiled from, and beside it a JSON manifest: the machine (numba, llvmlite and numpy versions, the Python
cache tag, numba's machine key), each module's digest and files, and each file's SHA-256.

On ``import quadcbf`` the bundle built for this machine, if the package ships one, is unpacked into the
``__pycache__`` folders of the modules whose digest equals the bundle's, one function at a time and only where
the function has no cache of its own yet. Everything else compiles as before: another CPU or numba, an edited
kernel module and its importers, a cache kept elsewhere (``NUMBA_CACHE_DIR``).
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import pickle
import re
import sys
import tarfile
from datetime import datetime, timezone
from pathlib import Path

from quadcbf.atomic_files import atomic_path, temporary_name
from quadcbf.kernel_cache import PACKAGE_DIR, module_digests, module_paths, recorded_digests

BUNDLE_DIR = PACKAGE_DIR / "prebuilt_kernels"
FORMAT = 2
MEMBER = re.compile(r"(?:[A-Za-z_]\w*/)*__pycache__/[\w.\-]+\.nb[ic]")
"""A bundle member: a numba index or data file in a ``__pycache__`` folder of the package, nothing else."""
FAILED_NAME = "quadcbf-prebuilt-failed.json"
"""Beside the cache: the manifests whose bundle could not be unpacked here (not tried again)."""
MACHINE_KEYS = ("numba", "llvmlite", "numpy", "python", "triple", "cpu", "features")


def machine() -> dict[str, str]:
    """What a cached kernel must match to load here: the versions of numba, llvmlite and numpy, the Python cache
    tag and numba's target machine (the key numba files every cached kernel under)."""
    import llvmlite
    import numba
    import numpy
    from numba.core.registry import cpu_target

    triple, cpu, features = cpu_target.target_context.codegen().magic_tuple()
    return {"numba": numba.__version__, "llvmlite": llvmlite.__version__, "numpy": numpy.__version__,
            "python": sys.implementation.cache_tag, "triple": triple, "cpu": cpu, "features": features}


def _surely_another_machine(built_for: dict) -> bool:
    """True when a bundle cannot fit this machine, told without importing numba (half a second): the package
    versions from their metadata and, unless numba's CPU is overridden by NUMBA_CPU_NAME/FEATURES, llvmlite's
    host CPU."""
    from importlib.metadata import version

    if built_for.get("python") != sys.implementation.cache_tag:
        return True
    if any(built_for.get(name) != version(name) for name in ("numba", "llvmlite", "numpy")):
        return True
    if os.environ.get("NUMBA_CPU_NAME") or os.environ.get("NUMBA_CPU_FEATURES"):
        return False
    import llvmlite.binding as llvm

    return (built_for.get("cpu"), built_for.get("features")) != (
        llvm.get_host_cpu_name(), llvm.get_host_cpu_features().flatten())


def bundle_stem(built_for: dict[str, str]) -> str:
    """The file name (without suffix) of the bundle for a machine: readable parts, then a hash of all of it."""
    tag = hashlib.sha256(json.dumps(built_for, sort_keys=True).encode()).hexdigest()[:12]
    return f"kernels-{built_for['python']}-numba{built_for['numba']}-{built_for['cpu']}-{tag}"


def bundle_of(manifest: Path) -> Path:
    """The archive beside a manifest (``<stem>.json`` -> ``<stem>.tar.xz``; the stem has dots of its own)."""
    return manifest.with_name(manifest.name.removesuffix(".json") + ".tar.xz")


def manifest_of(bundle: Path) -> Path:
    """The manifest beside an archive."""
    return bundle.with_name(bundle.name.removesuffix(".tar.xz") + ".json")


def _valid_index(index: Path, source: Path, built_for: dict[str, str]) -> list[str] | None:
    """The data files of a numba index if it is current (this numba, this source's hash) and every entry
    is for this machine; None otherwise (an unreadable index included)."""
    try:
        with index.open("rb") as f:
            version = pickle.load(f)
            rest = f.read()
        if version != built_for["numba"]:
            return None
        stamp, overloads = pickle.loads(rest)
    except (OSError, EOFError, ValueError, TypeError, AttributeError, ImportError, pickle.UnpicklingError):
        return None
    if stamp != hashlib.sha256(source.read_bytes()).digest():
        return None
    machine_key = (built_for["triple"], built_for["cpu"], built_for["features"])
    if not overloads or any(key[1] != machine_key for key in overloads):
        return None
    return sorted(overloads.values())


def cached_kernels(package_dir: Path = PACKAGE_DIR, built_for: dict[str, str] | None = None,
                   digests: dict[str, str] | None = None) -> dict[str, dict[str, list[str]]]:
    """Per kernel module whose cache is current (``kernel_cache``'s stamp records its present digest): each
    index file (relative to the package) with its data files. ``digests``: the package's module_digests,
    when the caller has them already."""
    built_for = built_for or machine()
    digests = module_digests(package_dir) if digests is None else digests
    recorded, paths = recorded_digests(package_dir), module_paths(package_dir)
    out: dict[str, dict[str, list[str]]] = {}
    for name, digest in digests.items():
        if recorded.get(name) != digest or name not in paths:
            continue
        source = paths[name]
        files = {}
        for index in sorted((source.parent / "__pycache__").glob(f"{source.stem}.*.nbi")):
            data = _valid_index(index, source, built_for)
            if data and all((index.parent / d).exists() for d in data):
                files[index.relative_to(package_dir).as_posix()] = [
                    (index.parent / d).relative_to(package_dir).as_posix() for d in data]
        if files:
            out[name] = files
    return out


def _normalised(info: tarfile.TarInfo) -> tarfile.TarInfo:
    """A member without its owner and time, so that the same cache packs to the same bytes."""
    info.uid = info.gid = 0
    info.uname = info.gname = ""
    info.mtime = 0
    info.mode = 0o644
    return info


def build(out_dir: Path = BUNDLE_DIR, package_dir: Path = PACKAGE_DIR) -> Path:
    """Pack every current cached kernel of the package into ``out_dir`` (bundle and manifest, each written
    atomically) and return the bundle's path. Raises ValueError when nothing is cached."""
    built_for, digests = machine(), module_digests(package_dir)
    kernels = cached_kernels(package_dir, built_for, digests)
    if not kernels:
        raise ValueError(f"{package_dir}: no current compiled kernels in its __pycache__ folders to pack")
    members = sorted(m for files in kernels.values() for index, data in files.items() for m in (index, *data))
    buffer = io.BytesIO()
    with tarfile.open(fileobj=buffer, mode="w:xz", preset=6) as tar:
        for member in members:
            tar.add(package_dir / member, arcname=member, filter=_normalised)
    manifest = {"format": FORMAT, "machine": built_for,
                "built": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                "modules": {name: {"digest": digests[name], "files": files} for name, files in sorted(kernels.items())},
                "sha256": {m: hashlib.sha256((package_dir / m).read_bytes()).hexdigest() for m in members}}
    out_dir.mkdir(parents=True, exist_ok=True)
    bundle = out_dir / f"{bundle_stem(built_for)}.tar.xz"
    _replace(bundle, buffer.getvalue())
    _replace(manifest_of(bundle), (json.dumps(manifest, indent=1, sort_keys=True) + "\n").encode())
    return bundle


def _replace(path: Path, data: bytes) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def _create(path: Path, data: bytes) -> bool:
    """Write a file whole or not at all, only if it does not exist yet (a hard link of the finished temporary
    fails on an existing name); False if another process got there first. On a file system without hard
    links the name is taken if it is still free and the file replaced whole."""
    tmp = temporary_name(path)
    try:
        tmp.write_bytes(data)
        try:
            os.link(tmp, path)
        except FileExistsError:
            return False
        except OSError:
            if path.exists():
                return False
            tmp.replace(path)
        return True
    finally:
        tmp.unlink(missing_ok=True)


def _well_formed(manifest: object) -> bool:
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        return False
    built_for, modules, hashes = manifest.get("machine"), manifest.get("modules"), manifest.get("sha256")
    if not (isinstance(built_for, dict) and all(isinstance(built_for.get(k), str) for k in MACHINE_KEYS)):
        return False
    if not (isinstance(modules, dict) and isinstance(hashes, dict)):
        return False
    for module in modules.values():
        if not (isinstance(module, dict) and isinstance(module.get("digest"), str)
                and isinstance(module.get("files"), dict)):
            return False
        for index, data in module["files"].items():
            if not isinstance(data, list):
                return False
            for member in (index, *data):
                if not (isinstance(member, str) and MEMBER.fullmatch(member) and isinstance(hashes.get(member), str)):
                    return False
    return True


def shipped_manifests(bundle_dir: Path = BUNDLE_DIR) -> list[tuple[Path, dict]]:
    """The well-formed manifests in ``bundle_dir`` (others are ignored), each with its path."""
    out = []
    for path in sorted(bundle_dir.glob("kernels-*.json")):
        try:
            manifest = json.loads(path.read_text())
        except (OSError, ValueError):
            continue
        if _well_formed(manifest):
            out.append((path, manifest))
    return out


def missing_functions(manifest: dict, digests: dict[str, str], package_dir: Path = PACKAGE_DIR
                      ) -> list[tuple[str, list[str]]]:
    """The bundle's functions to unpack, each as (index, data files): those of a module whose digest is the
    bundle's and which have no file in the package yet (an index there is the user's own cache, a data file
    there may be another process's: both kept)."""
    out = []
    for name, module in manifest["modules"].items():
        if digests.get(name) != module["digest"]:
            continue
        for index, data in module["files"].items():
            if not any((package_dir / member).exists() for member in (index, *data)):
                out.append((index, data))
    return out


def _writable(package_dir: Path, functions: list[tuple[str, list[str]]]) -> bool:
    """Whether every folder the functions go into can be written (or created, under a writable parent)."""
    for folder in {(package_dir / index).parent for index, _ in functions}:
        there = folder if folder.exists() else folder.parent
        if not os.access(there, os.W_OK):
            return False
    return True


def install(bundle_dir: Path = BUNDLE_DIR, package_dir: Path = PACKAGE_DIR,
            digests: dict[str, str] | None = None) -> int:
    """Unpack the shipped bundle that fits this machine into the package's ``__pycache__`` folders (the missing
    functions of the modules whose sources it was built from); returns how many files it wrote.

    Cheap when there is nothing to do: the manifests are read and the files looked for; whether a bundle fits
    is asked of the package metadata and llvmlite first, of numba only for a bundle that may fit. Best effort:
    an unwritable package, a broken bundle or a failing check only means that the kernels compile as they
    would have, never that the import fails."""
    try:
        if os.environ.get("NUMBA_CACHE_DIR"):
            return 0  # numba reads its cache from there, not from beside the sources
        manifests = shipped_manifests(bundle_dir)
        if not manifests:
            return 0
        digests = module_digests(package_dir) if digests is None else digests
        failed = _failed(package_dir)
        here: dict[str, str] | None = None
        for path, manifest in manifests:
            functions = missing_functions(manifest, digests, package_dir)
            if (not functions or _fingerprint(path) in failed or not _writable(package_dir, functions)
                    or _surely_another_machine(manifest["machine"])):
                continue
            here = here or machine()
            if manifest["machine"] == here:
                try:
                    return _unpack(bundle_of(path), manifest["sha256"], functions, package_dir)
                except Exception:
                    _remember_failure(package_dir, path)  # tried once, not on every import
                    raise
        return 0
    except Exception:  # never let the prebuilt kernels break an import: they are an optimisation
        return 0


def _fingerprint(manifest: Path) -> str:
    return hashlib.sha256(manifest.read_bytes()).hexdigest()


def _failed(package_dir: Path) -> set[str]:
    """The manifests (by content hash) whose bundle failed to unpack here before."""
    try:
        failed = json.loads((package_dir / "__pycache__" / FAILED_NAME).read_text())
    except (OSError, ValueError):
        return set()
    return {f for f in failed if isinstance(f, str)} if isinstance(failed, list) else set()


def _remember_failure(package_dir: Path, manifest: Path) -> None:
    try:
        path = package_dir / "__pycache__" / FAILED_NAME
        path.parent.mkdir(exist_ok=True)
        _replace(path, json.dumps(sorted(_failed(package_dir) | {_fingerprint(manifest)})).encode())
    except OSError:
        pass


def _unpack(bundle: Path, hashes: dict[str, str], functions: list[tuple[str, list[str]]], package_dir: Path) -> int:
    """Read the wanted members in one pass over the archive (a compressed tar read out of order decompresses
    again from its start), check each against its SHA-256, then write each function's data files and last its
    index, each whole and only where no file is yet."""
    wanted = {member for index, data in functions for member in (index, *data)}
    blobs: dict[str, bytes] = {}
    with tarfile.open(bundle, mode="r:xz") as tar:
        for info in tar:
            if info.name in wanted and info.isfile():
                blob = tar.extractfile(info).read()
                if hashlib.sha256(blob).hexdigest() != hashes[info.name]:
                    raise ValueError(f"{bundle}: {info.name} does not match its manifest")
                blobs[info.name] = blob
                if len(blobs) == len(wanted):
                    break
    if len(blobs) != len(wanted):
        raise ValueError(f"{bundle}: {sorted(wanted - set(blobs))[:3]} missing from the archive")
    written = 0
    for index, data in functions:
        (package_dir / index).parent.mkdir(parents=True, exist_ok=True)
        created = [_create(package_dir / member, blobs[member]) for member in data]
        written += sum(created)
        if all(created) and _create(package_dir / index, blobs[index]):
            written += 1
    return written


def status(bundle_dir: Path = BUNDLE_DIR, package_dir: Path = PACKAGE_DIR) -> list[str]:
    """Lines for ``quadcbf kernels status``: this machine, each shipped bundle, whether it fits this machine,
    and how many of its modules were built from these sources."""
    here = machine()
    digests = module_digests(package_dir)
    lines = [f"this machine: numba {here['numba']}, llvmlite {here['llvmlite']}, numpy {here['numpy']}, "
             f"{here['python']}, {here['triple']}, CPU {here['cpu']}",
             f"bundle for this machine: {bundle_stem(here)}.tar.xz"]
    manifests = shipped_manifests(bundle_dir)
    if not manifests:
        lines.append(f"no prebuilt kernels shipped in {bundle_dir}")
    for path, manifest in manifests:
        modules = manifest["modules"]
        current = sum(digests.get(name) == module["digest"] for name, module in modules.items())
        there = manifest["machine"]
        differs = [key for key in MACHINE_KEYS if there[key] != here[key]]
        fits = "fits this machine" if not differs else f"for another machine ({', '.join(differs)} differ)"
        lines.append(f"{bundle_of(path).name}: built {manifest.get('built')}, {fits}; {current} of its "
                     f"{len(modules)} modules current (built from these sources)")
    return lines
