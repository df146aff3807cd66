"""Ratios of ours against each peer, and the issue's targets judged met or missed."""

from __future__ import annotations

FILTER_VARIANTS = ("python_active_set", "python_osqp", "cvxpy_osqp", "cvxpy_default", "daqp", "quadprog")
SEED_STYLE = "cvxpy_osqp"  # the seed built a cvxpy problem every call and solved it with OSQP


def _median(entry: dict | None, key: str = "median") -> float | None:
    if entry is None:
        return None
    return float(entry[key])


def _ratio(num: float | None, den: float | None) -> float | None:
    if num is None or den is None or den <= 0:
        return None
    return num / den


def compute_ratios(results: dict) -> dict:
    """Ours against each peer, from medians: how many times faster ours is (None where not measured)."""
    cl = results["closed_loop"]
    rotorpy = cl.get("rotorpy")
    rp_rtf = _median(rotorpy["real_time_factor"]) if rotorpy else None
    closed = {f"{name}_vs_rotorpy": _ratio(_median(cl["ours"][name]["real_time_factor"]), rp_rtf)
              for name in cl["ours"]}
    filt = {}
    for n, case in results["filter"]["cases"].items():
        ours_us = _median(case["compiled"])
        filt[n] = {v: _ratio(_median(case.get(v)), ours_us) for v in FILTER_VARIANTS}
    minsnap = {n: {"vs_rotorpy": _ratio(_median(c["rotorpy"]), _median(c["ours"]))}
               for n, c in results["minsnap"]["cases"].items()}
    return {"note": "how many times faster ours is: peer time / our time "
                    "(closed loop: our real-time factor / the peer's)",
            "closed_loop": closed, "filter": filt, "minsnap": minsnap}


def _target(key: str, name: str, value: float | None, op: str, threshold: float, unit: str,
            missing: str) -> dict:
    met = None if value is None else (value >= threshold if op == ">=" else value <= threshold)
    return {"key": key, "name": name, "value": value, "op": op, "threshold": threshold, "unit": unit,
            "met": met, "note": missing if value is None else None}


def evaluate_targets(results: dict) -> list[dict]:
    """The issue's targets, each with the measured value (a median, or a ratio of medians) and met."""
    cl, ratios = results["closed_loop"], results["ratios"]
    filt3 = results["filter"]["cases"].get("3", {})
    ms10 = results["minsnap"]["cases"].get("10", {})
    paper = results["paper"]
    no_rotorpy = "RotorPy not measured (see skipped)"
    return [
        _target("closed_loop_c3bf_rtf", "closed loop, C3BF, 3 obstacles",
                _median(cl["ours"]["c3bf"]["real_time_factor"]), ">=", 300.0, "x real time", ""),
        _target("closed_loop_c3bf_vs_rotorpy", "closed loop, C3BF vs RotorPy (no filter)",
                ratios["closed_loop"].get("c3bf_vs_rotorpy"), ">=", 100.0, "x RotorPy", no_rotorpy),
        _target("filter_3_us", "filter call, 3 obstacles (compiled)", _median(filt3.get("compiled")), "<=",
                10.0, "us", "not measured"),
        _target("filter_3_vs_cvxpy", "filter call, 3 obstacles vs cvxpy seed style",
                ratios["filter"].get("3", {}).get(SEED_STYLE), ">=", 100.0, "x cvxpy",
                "cvxpy not measured (see skipped)"),
        _target("minsnap_10_ms", "min snap, 10 waypoints", _median(ms10.get("ours")), "<=", 1.0, "ms",
                "not measured"),
        _target("minsnap_10_vs_rotorpy", "min snap, 10 waypoints vs RotorPy",
                ratios["minsnap"].get("10", {}).get("vs_rotorpy"), ">=", 10.0, "x RotorPy", no_rotorpy),
        *_imperfect_targets(results.get("imperfect")),
        *_campaign_targets(results.get("campaign") or {}),
        *_speed_targets(results),
        _target("paper_s", "quadcbf paper (wall)", _median(paper["wall_s"]) if paper["measured"] else None,
                "<=", 60.0, "s", paper["reason"] or "not measured"),
    ]


def _imperfect_targets(imp: dict | None) -> list[dict]:
    """The imperfect world's loop against the perfect one's, the robust filter call against the nominal one."""
    imp = imp or {}
    return [
        _target("imperfect_loop_ratio", "closed loop, C3BF, imperfections on vs off",
                imp.get("loop_ratio_imperfect_vs_perfect"), "<=", 2.0, "x", "not measured"),
        _target("robust_filter_ratio", "filter call, robust rows vs nominal (in loop, p50)",
                imp.get("filter_ratio_robust_vs_nominal"), "<=", 1.5, "x", "not measured"),
    ]


def _campaign_targets(c: dict) -> list[dict]:
    """Scaling of the local engine, the per-flight overhead, Ray against local (bench/campaign.py)."""
    why = c.get("reason") or "not measured"
    cores = c.get("cores") or 0
    few = "quick mode: too few flights for a rate (start-up dominates)"
    scaling = c.get("scaling") if cores >= 2 and not c.get("quick") else None
    ray = c.get("ray_vs_local") if not c.get("quick") else None
    if not c.get("measured"):
        scaling_note = ray_note = why
    elif c.get("quick"):
        scaling_note = ray_note = few
    else:
        scaling_note = "one core: no scaling to measure" if cores < 2 else why
        ray_note = "Ray not measured (see skipped)"
    return [
        _target("campaign_scaling", f"campaign, all {cores or '?'} cores vs 1 worker", scaling, ">=",
                0.9 * max(cores, 2), "x", scaling_note),
        _target("campaign_overhead", "campaign, per-flight overhead outside the flight loop", c.get("overhead"), "<=",
                0.10, "of loop time", why),
        _target("campaign_ray_vs_local", "campaign on Ray vs local, same machine", ray, ">=", 0.8, "x local", ray_note),
    ]


def _speed_targets(results: dict) -> list[dict]:
    """The speed issue's targets (issue 11): real-time factors, filter calls, batch throughput, cold start."""
    cl, ratios = results["closed_loop"], results["ratios"]
    cases = results["filter"]["cases"]
    batch = results.get("batch") or {}
    cold = results.get("cold_start") or {}
    two_cores = (batch.get("cores") or 0) >= 2
    quick = bool(results.get("quick"))
    few = "quick mode: too few flights for a rate"
    return [
        _target("speed_c3bf_rtf", "closed loop, C3BF, 3 obstacles, end to end (issue 11)",
                _median(cl["ours"]["c3bf"]["real_time_factor"]), ">=", 1000.0, "x real time", ""),
        _target("speed_c3bf_vs_rotorpy", "closed loop, C3BF vs RotorPy (issue 11)",
                ratios["closed_loop"].get("c3bf_vs_rotorpy"), ">=", 800.0, "x RotorPy",
                "RotorPy not measured (see skipped)"),
        _target("speed_none_rtf", "closed loop, no filter, end to end (issue 11)",
                _median(cl["ours"]["none"]["real_time_factor"]), ">=", 2500.0, "x real time", ""),
        _target("speed_filter_3_us", "filter call, 3 obstacles, compiled (issue 11)",
                _median(cases.get("3", {}).get("compiled")), "<=", 1.0, "us", "not measured"),
        _target("speed_filter_8_us", "filter call, 8 obstacles, compiled (issue 11)",
                _median(cases.get("8", {}).get("compiled")), "<=", 2.0, "us", "not measured"),
        _target("batch_steps_per_s", "batch, C3BF 3-obstacle flights, all cores",
                None if quick else (batch.get("all_threads") or {}).get("vehicle_steps_per_s"), ">=", 1e6,
                "vehicle-steps/s", few if quick else "not measured"),
        _target("batch_scaling", "batch, all cores vs 1 thread",
                batch.get("threads_speedup") if two_cores and not quick else None, ">=", 1.8, "x",
                few if quick else "one core: no scaling to measure"),
        _target("first_flight_s", "first flight after a fresh install (a copy of the sources, a new process, "
                "wall)", cold.get("wall_s"), "<=", 10.0, "s", cold.get("reason") or "not measured"),
    ]
