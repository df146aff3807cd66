"""The results dict as Markdown tables (what `quadcbf bench` prints and docs/benchmarks.md shows)."""

from __future__ import annotations

from quadcbf.bench.ecosystem import format_ecosystem
from quadcbf.bench.targets import FILTER_VARIANTS

FILTER_LABELS = {
    "compiled": "ours, compiled call (in an njit loop; what the closed loop pays)",
    "rows_only": "  of which: rows alone (compiled)",
    "python_active_set": "ours, Python object, active-set",
    "python_osqp": "ours, Python object, OSQP warm-started",
    "cvxpy_osqp": "cvxpy, problem built per call, OSQP (seed style)",
    "cvxpy_default": "cvxpy, problem built per call, default solver",
    "daqp": "daqp.solve on the same rows",
    "quadprog": "quadprog.solve_qp on the same rows",
}


def _num(x: float | None) -> str:
    if x is None:
        return "-"
    ax = abs(x)
    if ax >= 1000:
        return f"{x:,.0f}"
    if ax >= 100:
        return f"{x:.0f}"
    if ax >= 10:
        return f"{x:.1f}"
    if ax >= 1:
        return f"{x:.2f}"
    return f"{x:.3g}"


def _stat(stats: dict | None) -> str:
    """'median [min-max]' or '-' when not measured."""
    if stats is None:
        return "-"
    return f"{_num(stats['median'])} [{_num(stats['min'])}-{_num(stats['max'])}]"


def _ratio(x: float | None) -> str:
    return "-" if x is None else f"{_num(x)}x"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return [*lines, ""]


def _machine(results: dict) -> list[str]:
    m = results["machine"]
    v = m["versions"]
    load = m.get("load_average_start")
    mode = "quick (smoke test, not for comparison)" if results["quick"] else "full"
    return [f"Run: {mode}, {m['date']}, {results.get('total_s', 0.0):.0f} s in all.",
            f"Machine: {m['cpu']}, {m['cores']} cores, {m['platform']}; load average at start "
            f"{'-' if load is None else ', '.join(f'{x:.2f}' for x in load)}.",
            f"Python {m['python']}, numpy {v['numpy']}, numba {v['numba']}, scipy {v['scipy']}, osqp {v['osqp']}, "
            f"cvxpy {v['cvxpy'] or '-'}, rotorpy {v['rotorpy'] or '-'}, daqp {v['daqp'] or '-'}, "
            f"quadprog {v['quadprog'] or '-'}.",
            "Figures: median [min-max] over repeats.", ""]


def _closed_loop(results: dict) -> list[str]:
    cl, ratios = results["closed_loop"], results["ratios"]["closed_loop"]
    first = cl["first_call"]
    rows = []
    for name, label in (("none", "ours, no filter"), ("c3bf", "ours, C3BF, 3 obstacles")):
        e = cl["ours"][name]
        rows.append([label, f"{e['flight_s']:g} s", _stat(e["real_time_factor"]), _stat(e["loop_real_time_factor"]),
                     _ratio(ratios.get(f"{name}_vs_rotorpy"))])
    rp = cl.get("rotorpy")
    rows.append([f"RotorPy {rp['vehicle']}, SE3Control, no filter" if rp else "RotorPy (skipped)",
                 f"{rp['flight_s']:g} s" if rp else "-", _stat(rp["real_time_factor"]) if rp else "-", "-", "1x"
                 if rp else "-"])
    lines = [f"### Closed loop: simulated s per wall s, {cl['vehicle']}, {cl['rate_hz']:g} Hz physics and control", ""]
    lines += _table(["simulator", "flight", "end to end (simulate)", "compiled loop only", "vs RotorPy"], rows)
    e = cl["ours"]["c3bf"]
    overhead = first["first_call_s"] - e["wall_s"]["median"]
    lines.append(f"First simulate() in the process: {first['first_call_s']:.2f} s for a {first['flight_s']:g} s C3BF "
                 f"flight, about {overhead:.2f} s more than a later one ({first['numba']['note']}); kept out of "
                 "the medians.")
    cold = results.get("cold_start") or {}
    if cold.get("measured"):
        how = "compiled" if cold["fly_compiled"] else "loaded from the prebuilt kernels"
        unpacking = " (unpacking the prebuilt kernels)" if cold["prebuilt"] else " (no prebuilt kernels fit)"
        lines.append(f"A fresh install's first flight (a copy of the sources without numba's cache, a new process): "
                     f"{cold['wall_s']:.2f} s wall, of which import {cold['import_s']:.2f} s{unpacking} and the "
                     f"first {cold['flight_s']:g} s C3BF flight {cold['first_flight_s']:.2f} s (the flight loop "
                     f"{how}).")
    elif cold:
        lines.append(f"A fresh install's first flight: not measured ({cold['reason']}).")
    if "in_loop_filter_us" in e:
        fl = e["flight"]
        lines.append(f"C3BF flight: collision {fl['collision']}, min clearance {fl['min_clearance_m']:.3f} m, "
                     f"filter changed the command on {100 * fl['filter_active_fraction']:.0f}% of ticks, "
                     f"in-loop filter time p50 {e['in_loop_filter_us']['p50']:.2f} us, "
                     f"p99 {e['in_loop_filter_us']['p99']:.2f} us.")
    return [*lines, ""]


def _filter(results: dict) -> list[str]:
    f = results["filter"]
    counts = list(f["cases"])
    ratios = results["ratios"]["filter"]
    rows = []
    for key in ("compiled", "rows_only", *FILTER_VARIANTS):
        label = FILTER_LABELS[key]
        default = f.get("cvxpy_default_solver")
        if key == "cvxpy_default" and default:
            label += " (OSQP here: same as the seed-style row)" if default == "OSQP" else f" ({default})"
        row = [label] + [_stat(f["cases"][n].get(key)) for n in counts]
        row.append("-" if key in ("compiled", "rows_only") else
                   ", ".join(_ratio(ratios[n].get(key)) for n in counts))
        rows.append(row)
    active = ", ".join(f"{n}: {f['cases'][n]['active_rows'][0]}-{f['cases'][n]['active_rows'][1]}" for n in counts)
    lines = ["### Safety filter: one call, rows built and solved (us)", ""]
    lines += _table(["solver", *[f"{n} obstacle{'s' if n != '1' else ''}" for n in counts],
                     f"slower than compiled ({', '.join(counts)})"], rows)
    lines.append(f"Active rows at the optimum (min-max over the states): {active}. The peers get the rows "
                 "ready-made (their cost excluded) and are checked against our answer.")
    diffs = []
    for key in FILTER_VARIANTS:
        values = [c[key]["max_abs_diff_vs_compiled"] for c in f["cases"].values() if c.get(key)]
        if values:
            diffs.append(f"{key} {max(values):.1g}")
    if diffs:
        lines.append(f"Largest |u - u_compiled| (m/s) over all states: {', '.join(diffs)}.")
    if f.get("compile_or_load_s") is not None:
        lines.append(f"Compiling or loading the njit timing loops: {f['compile_or_load_s']:.2f} s "
                     "(not in the medians).")
    return [*lines, ""]


PART_LABELS = {"dynamics": "dynamics (RK4, 4 derivatives)", "controller": "controller (SE(3) law, allocation)",
               "rows": "barrier rows (3 spheres + ground)", "qp": "QP (active set, 3 variables)",
               "estimator_disturbances": "estimator and disturbances", "logging": "logging (per-tick rows)"}


def _breakdown(results: dict) -> list[str]:
    b = results.get("tick_breakdown")
    if not b:
        return []
    rows = [[PART_LABELS[name], _stat(stats), _num(b["flops"][name]) if b["flops"][name] else "0 (memory only)"]
            for name, stats in b["parts"].items()]
    rows.append(["other (guidance, integral, checks, loop)", _num(b["other_ns"]), "-"])
    rows.append(["whole compiled tick (C3BF flight)", _stat(b["tick"]), _num(b["flops_per_tick"])])
    lines = ["### Per-tick cost breakdown (ns per control tick, C3BF, 3 obstacles, 500 Hz)", ""]
    lines += _table(["part", "ns/tick", "flop estimate"], rows)
    lines.append(f"Each part timed alone in a compiled loop of {b['calls']:,} calls over a flight's logged inputs; "
                 f"the tick achieves {b['gflops_achieved']:.2f} GFLOP/s on the flop estimate "
                 "(docs/benchmarks.md, \"Physical limit\", says how they were counted).")
    return [*lines, ""]


def _batch(results: dict) -> list[str]:
    b = results.get("batch")
    if not b:
        return []
    rows = [["fly_many, 1 thread", _num(b["one_thread"]["vehicle_steps_per_s"]),
             _num(b["one_thread"]["kernel_vehicle_steps_per_s"]), "1x"],
            [f"fly_many, {b['cores']} threads (prange over flights)", _num(b["all_threads"]["vehicle_steps_per_s"]),
             _num(b["all_threads"]["kernel_vehicle_steps_per_s"]), _ratio(b["threads_speedup"])]]
    procs = b.get("all_processes")
    rows.append([f"fly_many, {b['cores']} processes x 1 thread", _num(procs["vehicle_steps_per_s"]) if procs else
                 "not run (quick mode)", "-", _ratio(b["processes_speedup"])])
    lines = [f"### Batch: {b['flights']} C3BF 3-obstacle flights of {b['flight_s']:g} s (vehicle-steps/s)", ""]
    lines += _table(["how", "end to end", "compiled call only", "vs 1 thread"], rows)
    rounds = b.get("rounds", 1)
    how = (f"medians of {rounds} alternating rounds, each speed-up the median of the rounds' own ratios"
           if rounds > 1 else "one round")
    lines.append(f"{b['steps']:,} physics steps ({how}); faster on all cores: {b['faster'] or '-'}.")
    return [*lines, ""]


def _crazyflow(results: dict) -> list[str]:
    c = results.get("crazyflow")
    if not c:
        return []
    lines = [f"### Beside crazyflow (JAX, CPU): vehicle-steps/s at {c['rate_hz']:g} Hz physics and control", ""]
    if not c["measured"]:
        return [*lines, f"Not measured: {c['reason']}.", ""]
    rows = []
    for peer in c["peer"].values():
        for n, e in peer["worlds"].items():
            rows.append([f"crazyflow {peer['crazyflow']}, {c['drone']}, Mellinger cascade + RK4 first principles",
                         n, e["dtype"], _stat(e["vehicle_steps_per_s"]), f"jit {e['jit_s']:.1f} s"])
    o = c["ours"]
    for name, label in (("none", "no filter"), ("c3bf", "C3BF, 3 spheres")):
        rows.append([f"ours, compiled loop, Iris, {label} (min snap + SE(3) + RK4 + log)", "1", "float64",
                     _stat(o["single"][name]), "-"])
    b = o["batch"]
    for name, label in (("none", "no filter"), ("c3bf", "C3BF")):
        for key, how in (("one_thread", "1 thread"), ("all_threads", f"{b['cores']} threads")):
            rows.append([f"ours, fly_many, {b['flight_s']:g} s mission flights, {label}, {how}, compiled call",
                         str(b["flights"]), "float64", _num(b[name][key]["kernel"]),
                         f"end to end {_num(b[name][key]['wall'])}"])
    lines += _table(["simulator, one step", "vehicles", "float", "vehicle-steps/s", "note"], rows)
    first = next(iter(c["peer"].values()))
    lines.append(f"crazyflow: JAX {first['jax']} on {first['device']}, step({c['steps_per_call']}) per call, "
                 f"{c['repeats']} timed calls per size after its jit warm-up (kept out of the rates); a constant "
                 "hover setpoint, no trajectory, obstacles, filter or log. Ours: the same run, warm. "
                 "docs/benchmarks.md says what each step computes.")
    return [*lines, ""]


def _minsnap(results: dict) -> list[str]:
    ms = results["minsnap"]["cases"]
    ratios = results["ratios"]["minsnap"]
    counts = list(ms)
    rows = [["ours (banded linear solve)", *[_stat(ms[n]["ours"]) for n in counts]],
            ["RotorPy MinSnap (cvxopt QPs)", *[_stat(ms[n]["rotorpy"]) for n in counts]],
            ["ours vs RotorPy", *[_ratio(ratios[n]["vs_rotorpy"]) for n in counts]]]
    lines = ["### Minimum-snap generation (ms)", ""]
    return lines + _table(["generator", *[f"{n} waypoints" for n in counts]], rows)


def _imperfect(results: dict) -> list[str]:
    imp = results.get("imperfect")
    if not imp:
        return []
    lines = [f"### The imperfect world: C3BF on the mission, {imp['imperfections']}", ""]
    labels = {"perfect": "perfect world", "imperfect": "imperfections on", "imperfect_robust": "imperfections on, "
              "robust = \"auto\""}
    rows = [[label, _stat(imp["loop_wall_s"][k]), _stat(imp["filter_p50_us"][k])] for k, label in labels.items()]
    lines += _table(["flight", "loop wall (s)", "filter call p50 (us)"], rows)
    lines.append(f"Loop {imp['loop_ratio_imperfect_vs_perfect']:.2f}x the perfect world's; robust filter call "
                 f"{imp['filter_ratio_robust_vs_nominal']:.2f}x the nominal one's (same run).")
    return [*lines, ""]


def _campaign(results: dict) -> list[str]:
    c = results.get("campaign")
    lines = ["### Campaign: C3BF random-field flights (`quadcbf campaign`)", ""]
    if not c or not c.get("measured"):
        return [*lines, f"Not measured: {(c or {}).get('reason', 'not run')}.", ""]
    base = c["baseline"]
    rows = [[label, _num(base[key]["flights_per_s"]), _num(base[key]["steps_per_s"]), "-"]
            for key, label in (("simulate", "one at a time, simulate()"),
                               ("simulate_and_metrics", "one at a time, simulate() + flight_metrics()"),
                               ("simulate_metrics", "one at a time, simulate_metrics() (no log)"))
            if key in base]
    for key, label in (("one_worker", "campaign, 1 worker (in process)"),
                       ("all_cores", f"campaign, {c['cores']} worker processes"),
                       ("ray", f"campaign, Ray ({c['cores']} CPUs, local instance)")):
        run = c.get(key)
        if run is None:
            rows.append([label, "-", "-", "skipped"])
            continue
        rows.append([label, _num(run["flights_per_s"]), _num(run["steps_per_s"]),
                     f"{run['wall_s']:.1f} s ({run['warmup_s']:.1f} s start-up)"])
    lines += _table(["engine", "flights/s", "vehicle-steps/s", "wall"], rows)
    split = c["overhead_split_ms"]
    overhead = "-" if c["overhead"] is None else f"{100 * c['overhead']:.0f}%"
    lines.append(f"{c['flights']} flights, {base['steps']:,} physics steps. Scaling {_ratio(c['scaling'])}, Ray vs "
                 f"local {_ratio(c['ray_vs_local'])}; per-flight overhead outside the compiled loop on 1 worker "
                 f"{overhead} of the loop time (ms per flight: loop {split['loop']:.2f}, the flight's set-up and "
                 f"metrics {split['simulate_setup']:.2f}, the campaign's field, validation, batch and row "
                 f"{split['campaign']:.2f}).")
    return [*lines, ""]


def _paper(results: dict) -> list[str]:
    p = results["paper"]
    value = _stat(p["wall_s"]) if p["measured"] else f"not measured: {p['reason']}"
    return ["### `quadcbf paper` (s)", "", *_table(["command", "wall time"], [["quadcbf paper", value]])]


def _targets(results: dict) -> list[str]:
    rows = []
    for t in results["targets"]:
        status = "not measured" if t["met"] is None else ("met" if t["met"] else "MISSED")
        value = t["note"] if t["value"] is None else f"{_num(t['value'])} {t['unit']}"
        rows.append([t["name"], f"{t['op']} {_num(t['threshold'])} {t['unit']}", value, status])
    return ["### Targets", "", *_table(["target", "goal", "measured (median)", "status"], rows)]


def _skipped(results: dict) -> list[str]:
    if not results["skipped"]:
        return ["Skipped: nothing."]
    by_reason: dict[str, list[str]] = {}
    for s in results["skipped"]:
        by_reason.setdefault(s["reason"], []).append(s["what"])
    return ["Skipped:", *[f"- {', '.join(whats)}: {reason}" for reason, whats in by_reason.items()]]


def format_table(results: dict) -> str:
    """The results as Markdown: machine, one table per benchmark, targets, and what was skipped."""
    lines = ["## quadcbf benchmarks", ""]
    for part in (_machine, _closed_loop, _filter, _breakdown, _batch, _crazyflow, _minsnap, _imperfect, _campaign,
                 _paper, format_ecosystem, _targets, _skipped):
        lines += part(results)
    return "\n".join(lines).rstrip() + "\n"
