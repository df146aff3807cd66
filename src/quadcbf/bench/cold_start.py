"""A fresh install's first flight: a copy of the package's sources without any numba cache (what a new clone
or install holds), a new interpreter, ``import quadcbf`` (which unpacks the shipped prebuilt kernels when
they fit this machine: kernel_bundle.py) and one 10 s C3BF mission, timed from the process's start to its
exit. Without prebuilt kernels for this machine the copy compiles every kernel (minutes: docs/benchmarks.md):
the full benchmark then times that compile, the quick one skips it."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from quadcbf.kernel_bundle import BUNDLE_DIR, machine, shipped_manifests
from quadcbf.kernel_cache import PACKAGE_DIR, module_digests

CHILD = """
import json, sys, time
start = time.perf_counter()
import quadcbf
from quadcbf.bench.cases import mission_scenario
from quadcbf.simulation.loop import fly
from quadcbf.simulation.runner import simulate
imported = time.perf_counter()
simulate(mission_scenario(float(sys.argv[1])), "c3bf")
print(json.dumps({"package": quadcbf.__file__, "import_s": imported - start,
                  "flight_s": time.perf_counter() - imported,
                  "cache_hits": sum(fly.stats.cache_hits.values()), "compiled": sum(fly.stats.cache_misses.values())}))
"""


def prebuilt_fits() -> str | None:
    """None if the package ships prebuilt kernels for this machine, built from these sources; else why not."""
    target, digests = machine(), module_digests()
    for _, manifest in shipped_manifests(BUNDLE_DIR):
        if manifest.get("machine") == target:
            loop = manifest.get("modules", {}).get("simulation.loop", {})
            return None if loop.get("digest") == digests.get("simulation.loop") else (
                "the shipped prebuilt kernels were built from other sources (run `quadcbf kernels build`)")
    return (f"no prebuilt kernels shipped for this machine (numba {target['numba']}, {target['python']}, "
            f"CPU {target['cpu']}): a fresh copy would compile for minutes")


def fresh_install_first_flight(flight_s: float = 10.0, compile_allowed: bool = True) -> dict:
    """Wall seconds of a new process's whole first flight from a fresh copy of the sources, and its parts.
    Without prebuilt kernels that fit, the copy compiles them (minutes) unless ``compile_allowed`` is False."""
    reason = prebuilt_fits()
    if reason is not None and not compile_allowed:
        return {"measured": False, "reason": reason}
    with tempfile.TemporaryDirectory(prefix="quadcbf-cold-") as tmp:
        shutil.copytree(PACKAGE_DIR, Path(tmp) / PACKAGE_DIR.name, ignore=shutil.ignore_patterns("__pycache__"))
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [tmp, os.environ.get("PYTHONPATH")]))}
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-c", CHILD, str(flight_s)], env=env, capture_output=True,
                              text=True, check=True)
        wall = time.perf_counter() - start
    child = json.loads(done.stdout.strip().splitlines()[-1])
    if not child["package"].startswith(tmp):
        raise RuntimeError(f"the fresh copy's child imported {child['package']}, not the copy in {tmp}")
    return {"measured": True, "reason": None, "prebuilt": reason is None, "wall_s": wall, "flight_s": flight_s,
            "import_s": child["import_s"],
            "first_flight_s": child["flight_s"], "fly_loaded_from_cache": child["cache_hits"] > 0,
            "fly_compiled": child["compiled"] > 0}
