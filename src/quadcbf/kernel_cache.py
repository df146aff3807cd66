"""Keep numba's on-disk cache of the compiled kernels consistent with their sources.

numba keys each cached function on its own file's contents only, so a kernel that calls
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

import ast
import hashlib
import json
import re
from pathlib import Path

from quadcbf.atomic_files import write_text_atomic

PACKAGE_DIR = Path(__file__).resolve().parent
STAMP_NAME = "quadcbf-kernels.sha256"
IMPORTS_NAME = "quadcbf-imports.json"
IMPORTS_FORMAT = 1
"""The version of ``_imports``' reading that the remembered imports come from (raise it when that changes)."""
CACHE_SUFFIXES = (".nbi", ".nbc")
KERNEL_DECORATOR = re.compile(rb"^\s*@(numba\.)?(njit|jit|intrinsic|vectorize|guvectorize|overload)\b", re.M)
"""A line that makes the function below it a compiled kernel (or a numba extension)."""


def _module_name(package_dir: Path, path: Path) -> str:
    parts = path.relative_to(package_dir).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(source: bytes, package: str, module: str, is_package: bool) -> set[str]:
    """The package's modules a source imports (absolute ``package.*`` imports and relative ones, anywhere in the
    file), each with its parents. ``module`` is the source's own dotted name within the package."""
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return set()
    here = [package, *module.split(".")] if module else [package]
    if not is_package:
        here = here[:-1]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: max(0, len(here) - node.level + 1)]
                origin = ".".join([*base, node.module] if node.module else base)
            else:
                origin = node.module or ""
            names.add(origin)
            names.update(f"{origin}.{alias.name}" for alias in node.names)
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
    """The package's modules and their sources (a file that cannot be read, such as an editor's dangling lock
    link, is no module)."""
    modules, sources = {}, {}
    for path in package_dir.rglob("*.py"):
        try:
            source = path.read_bytes()
        except OSError:
            continue
        name = _module_name(package_dir, path)
        modules[name], sources[name] = path, source
    return modules, sources


class _ImportGraph:
    """Each module's imports of the package's own modules, read with ``ast`` when first asked for. Parsing the
    whole package took 0.6 s of every ``import quadcbf``, so each file's imports are remembered in
    ``__pycache__`` under its relative path and its source's SHA-256 (a version of this reading beside them),
    and parsed again only when that source changes; an entry of any other shape is parsed again too."""

    def __init__(self, package_dir: Path, modules: dict[str, Path], sources: dict[str, bytes]) -> None:
        self._dir, self._modules, self._sources = package_dir, modules, sources
        self._path = package_dir / "__pycache__" / IMPORTS_NAME
        recorded = _recorded(self._path)
        entries = recorded.get("files") if recorded.get("format") == IMPORTS_FORMAT else None
        self._remembered: dict = entries if isinstance(entries, dict) else {}
        self._parsed: dict[str, list] = {}
        self._graph: dict[str, set[str]] = {}

    def _remembered_imports(self, file: str, key: str) -> set[str] | None:
        entry = self._remembered.get(file)
        if (isinstance(entry, list) and len(entry) == 2 and entry[0] == key and isinstance(entry[1], list)
                and all(isinstance(dep, str) for dep in entry[1])):
            return set(entry[1])
        return None

    def __getitem__(self, name: str) -> set[str]:
        if name not in self._graph:
            source, path = self._sources[name], self._modules[name]
            file, key = path.relative_to(self._dir).as_posix(), hashlib.sha256(source).hexdigest()
            deps = self._remembered_imports(file, key)
            if deps is None:
                deps = _imports(source, self._dir.name, name, path.name == "__init__.py")
                self._parsed[file] = [key, sorted(deps)]
            self._graph[name] = {dep for dep in deps if dep in self._modules}
        return self._graph[name]

    def save(self) -> None:
        """Remember what was parsed (best effort: a read-only package parses again next time)."""
        if not self._parsed:
            return
        try:
            self._path.parent.mkdir(exist_ok=True)
            _write_json(self._path, {"format": IMPORTS_FORMAT, "files": {**self._remembered, **self._parsed}})
        except OSError:
            pass


def _closure(roots: list[str], graph: _ImportGraph) -> set[str]:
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
    graph = _ImportGraph(package_dir, modules, sources)
    inputs = sorted(modules[name] for name in _closure(roots, graph))
    graph.save()
    return inputs


def module_digests(package_dir: Path = PACKAGE_DIR) -> dict[str, str]:
    """Per module defining a kernel: SHA-256 over the relative path and bytes of it and of everything it imports,
    transitively (what its cached kernels were compiled from)."""
    modules, sources = _package(package_dir)
    graph = _ImportGraph(package_dir, modules, sources)
    out = {}
    for name, source in sources.items():
        if not KERNEL_DECORATOR.search(source):
            continue
        digest = hashlib.sha256()
        for dep in sorted(_closure([name], graph)):
            digest.update(modules[dep].relative_to(package_dir).as_posix().encode())
            digest.update(sources[dep])
        out[name] = digest.hexdigest()
    graph.save()
    return out


def sources_digest(package_dir: Path = PACKAGE_DIR) -> str:
    """SHA-256 over the relative path and bytes of every module a compiled kernel could depend on."""
    digest = hashlib.sha256()
    for path in kernel_inputs(package_dir):
        digest.update(path.relative_to(package_dir).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _recorded(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _write_json(path: Path, data: dict) -> None:
    write_text_atomic(path, json.dumps(data, indent=0, sort_keys=True) + "\n")


def recorded_digests(package_dir: Path = PACKAGE_DIR) -> dict[str, str]:
    """The module digests the stamp beside the cache records: those of the sources its kernels came from."""
    return _recorded(package_dir / "__pycache__" / STAMP_NAME)


def module_paths(package_dir: Path = PACKAGE_DIR) -> dict[str, Path]:
    """Each module of the package (dotted name within it) and its file."""
    return {_module_name(package_dir, p): p for p in package_dir.rglob("*.py")}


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
        recorded = recorded_digests(package_dir)
        stale = [name for name, digest in current.items() if recorded.get(name) != digest]
        if not stale:
            return 0
        modules = module_paths(package_dir)
        removed = 0
        for name in stale:
            path = modules.get(name)
            if path is None:  # removed since the digests were taken (a checkout running meanwhile)
                continue
            for cached in (path.parent / "__pycache__").glob(f"{path.stem}.*"):
                if cached.suffix in CACHE_SUFFIXES:
                    cached.unlink(missing_ok=True)
                    removed += 1
        stamp.parent.mkdir(exist_ok=True)
        _write_json(stamp, current)
        return removed
    except OSError:
        return 0
