"""Keep numba's on-disk cache of the compiled kernels consistent with their sources.

numba keys each cached function on its own file's timestamp and size only, so a kernel that calls
a function from another module (the flight loop calls the controller, the dynamics, the filter)
keeps running the old callee after that module changes: after a ``git pull`` of an editable
install, say; constants a kernel reads from another module are frozen into it, too. On import,
quadcbf hashes every module a kernel could depend on and, if that differs from the hash recorded
beside the cache, deletes the cached kernels compiled from the old sources so that they recompile once.

A kernel can depend only on what its module imports: each module that defines a compiled function (a numba
decorator: ``KERNEL_DECORATOR``) is hashed with every quadcbf module it imports (anywhere in the file),
transitively, and only the kernels of a module whose hash changed are dropped. An edit of a Python-only module
no kernel module imports (the command line, the runner, the benchmarks' drivers, the reports) keeps the whole
cache, and an edit of one kernel module recompiles it and its importers only, not the whole package.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent
STAMP_NAME = "quadcbf-kernels.sha256"
CACHE_SUFFIXES = (".nbi", ".nbc")
KERNEL_DECORATOR = re.compile(rb"^\s*@(numba\.)?(njit|jit|intrinsic|vectorize|guvectorize|overload)\b", re.M)
"""A line that makes the function below it a compiled kernel (or a numba extension)."""


def _module_name(package_dir: Path, path: Path) -> str:
    parts = path.relative_to(package_dir).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


IMPORT_STATEMENT = re.compile(
    rb"^[ \t]*(?:from[ \t]+([\w.]+)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)|import[ \t]+([^\n]*))", re.M)
"""An import statement at the start of a line (at any indentation): ``from module import names`` (names on one
line or in parentheses) or ``import modules``. A regular expression, not ``ast``: parsing the package's sources
took 0.6 s of every ``import quadcbf``. A match inside a string only adds a dependency, never loses one."""


def _names(text: bytes) -> list[str]:
    """The imported names of a statement's tail: parentheses and ``as`` aliases removed."""
    text = text.strip(b"() \t\n")
    return [part.split()[0].decode() for part in text.split(b",") if part.split()]


def _imports(source: bytes, package: str) -> set[str]:
    """The package's modules a source imports (absolute imports of ``package.*``), each with its parents."""
    code = re.sub(rb"#[^\n]*", b"", source).replace(b"\\\n", b" ")  # comments out, continued lines joined
    names: set[str] = set()
    for module, imported, plain in IMPORT_STATEMENT.findall(code):
        if module:
            names.add(module.decode())
            names.update(f"{module.decode()}.{name}" for name in _names(imported))
        else:
            names.update(_names(plain))
    return package_modules(names, package)


def package_modules(names: set[str], package: str) -> set[str]:
    """The package's modules among imported dotted names (``package.a.b`` -> ``a`` and ``a.b``)."""
    out: set[str] = set()
    for name in names:
        parts = name.split(".")
        if parts[0] == package:
            out.update(".".join(parts[1:i]) for i in range(2, len(parts) + 1))
    return out


def _package(package_dir: Path) -> tuple[dict[str, Path], dict[str, bytes]]:
    modules = {_module_name(package_dir, p): p for p in package_dir.rglob("*.py")}
    return modules, {name: path.read_bytes() for name, path in modules.items()}


def _import_graph(modules: dict[str, Path], sources: dict[str, bytes], package: str) -> dict[str, set[str]]:
    """Each module's imports of the package's modules (each source parsed once: parsing is most of the cost)."""
    return {name: {dep for dep in _imports(source, package) if dep in modules} for name, source in sources.items()}


def _closure(roots: list[str], graph: dict[str, set[str]]) -> set[str]:
    todo, seen = list(roots), set(roots)
    while todo:
        for name in graph[todo.pop()]:
            if name not in seen:
                seen.add(name)
                todo.append(name)
    return seen


def kernel_inputs(package_dir: Path = PACKAGE_DIR) -> list[Path]:
    """The modules a compiled kernel could depend on: those defining one, and what they import, transitively."""
    modules, sources = _package(package_dir)
    roots = [name for name, source in sources.items() if KERNEL_DECORATOR.search(source)]
    return sorted(modules[name] for name in _closure(roots, _import_graph(modules, sources, package_dir.name)))


def module_digests(package_dir: Path = PACKAGE_DIR) -> dict[str, str]:
    """Per module defining a kernel: SHA-256 over the relative path and bytes of it and of everything it imports,
    transitively (what its cached kernels were compiled from)."""
    modules, sources = _package(package_dir)
    graph = _import_graph(modules, sources, package_dir.name)
    out = {}
    for name, source in sources.items():
        if not KERNEL_DECORATOR.search(source):
            continue
        digest = hashlib.sha256()
        for dep in sorted(_closure([name], graph)):
            digest.update(modules[dep].relative_to(package_dir).as_posix().encode())
            digest.update(sources[dep])
        out[name] = digest.hexdigest()
    return out


def sources_digest(package_dir: Path = PACKAGE_DIR) -> str:
    """SHA-256 over the relative path and bytes of every module a compiled kernel could depend on."""
    digest = hashlib.sha256()
    for path in kernel_inputs(package_dir):
        digest.update(path.relative_to(package_dir).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _recorded(stamp: Path) -> dict[str, str]:
    try:
        data = json.loads(stamp.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def invalidate_stale_cache(package_dir: Path = PACKAGE_DIR, digests: dict[str, str] | None = None) -> int:
    """Delete the cached kernels of every module whose sources (its own or an import's) changed since they were
    cached; returns how many files were removed. Other modules' kernels stay cached. ``digests``: the
    package's ``module_digests`` when the caller has them already.

    Best effort: a read-only install (numba then caches elsewhere) or a race with another process
    only means the check is skipped, never that the import fails.
    """
    stamp = package_dir / "__pycache__" / STAMP_NAME
    try:
        current = module_digests(package_dir) if digests is None else digests
        recorded = _recorded(stamp)
        stale = [name for name, digest in current.items() if recorded.get(name) != digest]
        if not stale:
            return 0
        modules = {_module_name(package_dir, p): p for p in package_dir.rglob("*.py")}
        removed = 0
        for name in stale:
            path = modules[name]
            for cached in (path.parent / "__pycache__").glob(f"{path.stem}.*"):
                if cached.suffix in CACHE_SUFFIXES:
                    cached.unlink(missing_ok=True)
                    removed += 1
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{STAMP_NAME}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(current, indent=0, sort_keys=True) + "\n")
        tmp.replace(stamp)
        return removed
    except OSError:
        return 0
