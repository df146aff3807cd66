"""The benchmark suite: quadcbf against its peers, in one run, as a JSON-serialisable dict.

    results = run_benchmarks(quick=False, paper_command=None)
    print(format_table(results))

Sections: ``closed_loop`` (real-time factor of a 10 s Iris mission at 500 Hz, no filter and C3BF with
three obstacles; RotorPy on the same waypoints), ``cold_start`` (a fresh copy of the sources' first flight
in a new process: bench/cold_start.py), ``filter`` (one filter call, rows built and solved,
for 1, 3 and 8 obstacles: compiled, Python objects with active-set and OSQP, and cvxpy / daqp /
quadprog on the same rows), ``minsnap`` (trajectory generation, ours and RotorPy's), ``paper`` (the
``quadcbf paper`` command, when a callable that runs it is given), ``tick_breakdown`` (each part of a
control tick alone, ns per tick, beside its flop estimate: bench/breakdown.py), ``batch`` (fly_many on one
thread, on every thread, on one process per core: bench/batch.py), ``crazyflow`` (crazyflow's JAX physics
steps/s for one world and batches beside our loop and fly_many, in a child process: bench/crazyflow_peer.py),
``imperfect`` (the mission with wind,
turbulence, EKF and latency on, and with robust rows: bench/imperfect.py), ``campaign`` (a C3BF random-field
campaign one flight at a time, on 1 worker, on all cores and on Ray: bench/campaign.py), then ``ratios``
and ``targets``.
Every figure is the median over repeats with min, max and quartiles. Peers that are not installed
are listed under ``skipped`` with the reason. Quick mode (CI smoke test) shortens everything.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass

from quadcbf.bench import ours, peers
from quadcbf.bench.batch import batch_benchmark
from quadcbf.bench.breakdown import tick_breakdown
from quadcbf.bench.campaign import campaign_benchmark
from quadcbf.bench.cases import (
    FILTER_OBSTACLE_COUNTS,
    MINSNAP_WAYPOINT_COUNTS,
    MISSION_WAYPOINTS_M,
    RATE_HZ,
    filter_case,
    minsnap_waypoints,
)
from quadcbf.bench.cold_start import fresh_install_first_flight
from quadcbf.bench.crazyflow_peer import crazyflow_benchmark
from quadcbf.bench.ecosystem import ecosystem_benchmark
from quadcbf.bench.imperfect import imperfect_benchmark
from quadcbf.bench.machine import load_average, machine_info
from quadcbf.bench.report import format_table
from quadcbf.bench.targets import compute_ratios, evaluate_targets
from quadcbf.bench.timing import summarize, time_once

SCHEMA = "quadcbf-bench/1"
PAPER_SINGLE_RUN_S = 20.0  # a paper command slower than this is run once, faster ones three times

__all__ = ["SCHEMA", "format_table", "run_benchmarks"]


@dataclass(frozen=True)
class Plan:
    """How long and how often each measurement runs."""

    flight_s: float
    closed_loop_repeats: int
    rotorpy_flight_s: float
    rotorpy_repeats: int
    compiled_calls: int
    python_calls: int
    cvxpy_calls: int
    filter_repeats: int
    minsnap_number: int
    minsnap_repeats: int
    rotorpy_minsnap_number: int
    rotorpy_minsnap_repeats: int
    campaign_flights: int
    breakdown_calls: int
    batch_flights: int
    batch_flight_s: float
    batch_processes: bool
    batch_rounds: int


FULL = Plan(flight_s=10.0, closed_loop_repeats=11, rotorpy_flight_s=10.0, rotorpy_repeats=3,
            compiled_calls=20000, python_calls=2000, cvxpy_calls=40, filter_repeats=7,
            minsnap_number=20, minsnap_repeats=7, rotorpy_minsnap_number=3, rotorpy_minsnap_repeats=5,
            campaign_flights=200, breakdown_calls=20000, batch_flights=40, batch_flight_s=10.0, batch_processes=True,
            batch_rounds=3)
QUICK = Plan(flight_s=2.0, closed_loop_repeats=3, rotorpy_flight_s=0.5, rotorpy_repeats=1,
             compiled_calls=2000, python_calls=200, cvxpy_calls=5, filter_repeats=3,
             minsnap_number=3, minsnap_repeats=3, rotorpy_minsnap_number=1, rotorpy_minsnap_repeats=1,
             campaign_flights=8, breakdown_calls=2000, batch_flights=4, batch_flight_s=1.0, batch_processes=False,
             batch_rounds=2)


class _Run:
    """Collects results and skip reasons while the suite runs."""

    def __init__(self, progress: Callable[[str], None] | None) -> None:
        self.skipped: list[dict] = []
        self._progress = progress
        self._loaded: dict[str, tuple[object, str | None]] = {}

    def say(self, message: str) -> None:
        if self._progress is not None:
            self._progress(message)

    def peer(self, name: str) -> str | None:
        """None if the peer is importable, else the reason (recorded once per peer)."""
        if name not in self._loaded:
            self._loaded[name] = peers.load(name)
        return self._loaded[name][1]

    def skip(self, what: str, peer: str | None, reason: str) -> None:
        self.skipped.append({"what": what, "peer": peer, "reason": reason})
        self.say(f"skipped {what}: {reason}")

    def attempt(self, what: str, peer: str, fn: Callable[[], dict]) -> dict | None:
        """fn() if the peer imports and runs; otherwise None and a skip record."""
        reason = self.peer(peer)
        if reason is not None:
            self.skip(what, peer, reason)
            return None
        try:
            return fn()
        except Exception as exc:  # a peer's failure is reported, not fatal
            self.skip(what, peer, f"{peer} failed: {type(exc).__name__}: {exc}")
            return None


def _closed_loop(run: _Run, plan: Plan) -> dict:
    run.say("closed loop: first simulate (numba compile or cache load)")
    first = ours.first_simulate(plan.flight_s)
    out: dict = {"rate_hz": RATE_HZ, "vehicle": "iris", "flight_s": plan.flight_s,
                 "waypoints_m": MISSION_WAYPOINTS_M.tolist(), "first_call": first, "ours": {}}
    for name in ("none", "c3bf"):
        run.say(f"closed loop: ours, filter {name}")
        out["ours"][name] = ours.closed_loop(name, plan.flight_s, plan.closed_loop_repeats)
    run.say("closed loop: RotorPy")
    out["rotorpy"] = run.attempt("closed_loop.rotorpy", "rotorpy", lambda: peers.rotorpy_closed_loop(
        MISSION_WAYPOINTS_M, plan.rotorpy_flight_s, RATE_HZ, plan.rotorpy_repeats))
    return out


def _cvxpy_default(run: _Run) -> str | None:
    """The solver cvxpy picks by default for the filter QP, or None without cvxpy."""
    if run.peer("cvxpy") is not None:
        return None
    try:
        return peers.cvxpy_default_solver_name(filter_case(3))
    except Exception as exc:
        return f"unknown ({type(exc).__name__})"


def _filter(run: _Run, plan: Plan) -> dict:
    default = _cvxpy_default(run)
    out: dict = {"solvers_note": "compiled and python_* build the rows and solve; the peers solve the same "
                                 "rows given ready-made (rows cost excluded for them)",
                 "cvxpy_default_solver": default, "cases": {}}
    warm = None
    for n in FILTER_OBSTACLE_COUNTS:
        run.say(f"filter: {n} obstacle(s)")
        case = filter_case(n)
        if warm is None:
            warm = ours.warm_up_compiled(case)
        reference = ours.reference_commands(case)
        counts = ours.active_rows(case)
        compiled, rows = ours.compiled_filter_us(case, plan.compiled_calls, plan.filter_repeats)
        entry: dict = {"obstacles": n, "states": len(case.states), "active_rows": [min(counts), max(counts)],
                       "compiled": compiled, "rows_only": rows,
                       "python_active_set": ours.python_filter_us(case, "active-set", plan.python_calls,
                                                                  plan.filter_repeats, reference),
                       "python_osqp": ours.python_filter_us(case, "osqp", plan.python_calls,
                                                            plan.filter_repeats, reference)}
        for key, (peer, factory) in peers.QP_PEERS.items():
            if key == "cvxpy_default" and default == "OSQP":
                entry[key] = None  # the seed-style row already is cvxpy + OSQP
                continue
            calls = plan.cvxpy_calls if peer == "cvxpy" else plan.python_calls
            entry[key] = run.attempt(
                f"filter.{n}.{key}", peer,
                lambda f=factory, c=calls, cs=case, ref=reference: peers.qp_peer_us(f(), cs, c, plan.filter_repeats,
                                                                                   ref))
        out["cases"][str(n)] = entry
    out["compile_or_load_s"] = warm
    return out


def _minsnap(run: _Run, plan: Plan) -> dict:
    out: dict = {"speed_m_s": 1.0, "cases": {}}
    for n in MINSNAP_WAYPOINT_COUNTS:
        run.say(f"minsnap: {n} waypoints")
        wp = minsnap_waypoints(n)
        out["cases"][str(n)] = {
            "waypoints": n,
            "ours": ours.minsnap_ms(wp, plan.minsnap_number, plan.minsnap_repeats),
            "rotorpy": run.attempt(f"minsnap.{n}.rotorpy", "rotorpy", lambda wp=wp: peers.rotorpy_minsnap_ms(
                wp, plan.rotorpy_minsnap_number, plan.rotorpy_minsnap_repeats)),
        }
    return out


def _campaign(run: _Run, plan: Plan) -> dict:
    out, skipped = campaign_benchmark(plan.campaign_flights, run.say)
    out["quick"] = plan is QUICK
    for entry in skipped:
        run.skip(entry["what"], entry["peer"], entry["reason"])
    return out


def _paper(run: _Run, quick: bool, paper_command: Callable[[], object] | None) -> dict:
    if quick:
        reason = "not run in quick mode"
    elif paper_command is None:
        reason = "no paper_command given (the CLI passes one that runs `quadcbf paper` into a temp dir)"
    else:
        run.say("paper: running the paper command")
        walls = [time_once(paper_command)[0]]
        if walls[0] < PAPER_SINGLE_RUN_S:
            walls += [time_once(paper_command)[0] for _ in range(2)]
        return {"measured": True, "wall_s": summarize(walls, "s"), "reason": None}
    run.skip("paper", None, reason)
    return {"measured": False, "wall_s": None, "reason": reason}


def run_benchmarks(quick: bool = False, paper_command: Callable[[], object] | None = None, *,
                   progress: Callable[[str], None] | None = None) -> dict:
    """Run every benchmark and return the results (JSON-serialisable, structure fixed by SCHEMA).

    ``paper_command``: a callable that runs ``quadcbf paper`` (into a temp dir); timed in full mode only.
    ``progress``: called with a short message before each step (e.g. ``lambda m: print(m, file=sys.stderr)``).
    """
    plan = QUICK if quick else FULL
    run = _Run(progress)
    start = time.perf_counter()
    results: dict = {"schema": SCHEMA, "quick": bool(quick), "machine": machine_info(), "plan": asdict(plan)}
    results["closed_loop"] = _closed_loop(run, plan)
    run.say("cold start: a fresh copy of the sources, a new process, its first C3BF flight")
    results["cold_start"] = fresh_install_first_flight(plan.flight_s, compile_allowed=not quick)
    if not results["cold_start"]["measured"]:
        run.skip("cold_start", None, results["cold_start"]["reason"])
    results["filter"] = _filter(run, plan)
    run.say("tick breakdown: each part of a control tick alone")
    results["tick_breakdown"] = tick_breakdown(plan.flight_s, plan.breakdown_calls, plan.filter_repeats)
    run.say(f"batch: {plan.batch_flights} C3BF flights through fly_many, 1 thread, all threads, processes")
    results["batch"] = batch_benchmark(plan.batch_flights, plan.batch_flight_s, plan.batch_processes,
                                       plan.batch_rounds)
    results["crazyflow"], skipped = crazyflow_benchmark(quick, run.say)  # its own plan, quick or full
    run.skipped += skipped
    results["minsnap"] = _minsnap(run, plan)
    run.say("imperfect world: perfect, imperfect and robust flights")
    results["imperfect"] = imperfect_benchmark(plan.flight_s, plan.closed_loop_repeats)
    results["campaign"] = _campaign(run, plan)
    results["paper"] = _paper(run, quick, paper_command)
    results["ecosystem"], skipped = ecosystem_benchmark(quick, run.say)  # gym envs, MuJoCo: bench/ecosystem.py
    run.skipped += skipped
    results["ratios"] = compute_ratios(results)
    results["targets"] = evaluate_targets(results)
    results["skipped"] = run.skipped
    results["machine"]["load_average_end"] = load_average()
    results["total_s"] = time.perf_counter() - start
    return results
