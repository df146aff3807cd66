"""Peers measured side by side: RotorPy (simulator, min snap), cvxpy as the seed used it, daqp, quadprog,
and crazyflow (JAX, bench/crazyflow_peer.py).

All are optional (``pip install -e '.[bench]'``). `load` imports a peer or says why it cannot;
a peer that is missing, or fails at run time, is skipped with its reason, never fatal. A peer in
``CHILD_PEERS`` runs in a child process only: `load` finds its modules without importing them here.
"""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from types import ModuleType

import numpy as np

from quadcbf.bench.cases import FilterCase
from quadcbf.bench.timing import inverted, scaled, summarize, time_calls, time_once

INSTALL_HINT = "pip install -e '.[bench]'"
PEER_MODULES = {
    "rotorpy": ("rotorpy", "rotorpy.environments", "rotorpy.vehicles.multirotor",
                "rotorpy.controllers.quadrotor_control", "rotorpy.trajectories.minsnap",
                "rotorpy.vehicles.hummingbird_params", "rotorpy.world"),
    "cvxpy": ("cvxpy",),
    "daqp": ("daqp",),
    "quadprog": ("quadprog",),
}
CHILD_PEERS = {"crazyflow": ("crazyflow", "jax", "mujoco")}  # never imported into this process
ROTORPY_VEHICLE = "hummingbird"  # RotorPy ships crazyflie and hummingbird parameters; no Iris
NO_LIMIT = 1e30


def load(peer: str) -> tuple[ModuleType | None, str | None]:
    """(top-level module, None) if the peer imports, else (None, reason); (None, None) for a child-process
    peer whose modules are all found."""
    if peer in CHILD_PEERS:
        try:
            missing = [name for name in CHILD_PEERS[peer] if importlib.util.find_spec(name) is None]
        except (ImportError, ValueError) as exc:
            missing = [f"{type(exc).__name__}: {exc}"]
        if missing:
            return None, f"{peer} not importable (not found: {', '.join(missing)}); install with {INSTALL_HINT}"
        return None, None
    names = PEER_MODULES[peer]
    try:
        top = importlib.import_module(names[0])  # the top level first: a None in sys.modules blocks it
        for name in names[1:]:
            importlib.import_module(name)
    except Exception as exc:  # ImportError, or anything a broken install raises at import
        return None, f"{peer} not importable ({type(exc).__name__}: {exc}); install with {INSTALL_HINT}"
    return top, None


# ---------------------------------------------------------------- RotorPy


def _rotorpy_parts() -> tuple:
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.trajectories.minsnap import MinSnap
    from rotorpy.vehicles.hummingbird_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor
    from rotorpy.world import World

    return Environment, Multirotor, SE3Control, MinSnap, quad_params, World


def rotorpy_minsnap_ms(waypoints: np.ndarray, number: int, repeats: int) -> dict:
    """RotorPy's MinSnap (cvxopt QPs) through the same waypoints at v_avg = 1 m/s, in milliseconds."""
    MinSnap = _rotorpy_parts()[3]
    MinSnap(waypoints, v_avg=1.0, verbose=False)
    samples = time_calls(lambda: MinSnap(waypoints, v_avg=1.0, verbose=False), number, repeats)
    return scaled(summarize(samples, "s"), 1e3, "ms")


def rotorpy_closed_loop(waypoints: np.ndarray, flight_s: float, rate_hz: float, repeats: int) -> dict:
    """RotorPy 3.x Environment.run: Multirotor (solve_ivp RK45) + SE3Control on its MinSnap, no wind.

    Its default mocap, IMU and null estimator run too (that is its simulator as shipped); the
    world is an empty box large enough for the mission, so no collision checks run.
    """
    Environment, Multirotor, SE3Control, MinSnap, quad_params, World = _rotorpy_parts()
    trajectory = MinSnap(waypoints, v_avg=1.0, verbose=False)
    hover = float(np.sqrt(quad_params["mass"] * 9.81 / (4.0 * quad_params["k_eta"])))
    lo, hi = waypoints.min(axis=0) - 10.0, waypoints.max(axis=0) + 10.0
    world = World.empty((lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]))
    walls, result = [], None
    for _ in range(repeats):
        initial = {"x": waypoints[0].astype(float), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
                   "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, hover)}
        env = Environment(vehicle=Multirotor(quad_params, initial_state=initial),
                          controller=SE3Control(quad_params), trajectory=trajectory, world=world,
                          sim_rate=int(rate_hz))
        wall, result = time_once(lambda env=env: env.run(t_final=flight_s, terminate=False))
        walls.append(wall)
    err = np.linalg.norm(result["state"]["x"] - result["flat"]["x"], axis=1)
    return {"flight_s": float(flight_s), "rate_hz": float(rate_hz), "vehicle": ROTORPY_VEHICLE,
            "integrator": "scipy solve_ivp RK45", "exit": str(result["exit"].value),
            "steps": len(result["time"]) - 1, "tracking_rmse_m": float(np.sqrt(np.mean(err**2))),
            "wall_s": summarize(walls, "s"),
            "real_time_factor": inverted(summarize(walls, "s"), flight_s, "x real time")}


# ---------------------------------------------------------------- QP peers on our rows


def cvxpy_solver(solver_name: str | None) -> Callable[[np.ndarray, np.ndarray, np.ndarray, float], np.ndarray]:
    """The seed's style: the cvxpy problem built on every call, then solved (default solver or named)."""
    import cvxpy as cp

    def solve(v_nom: np.ndarray, G: np.ndarray, b: np.ndarray, v_max: float) -> np.ndarray:
        u = cp.Variable(3)
        problem = cp.Problem(cp.Minimize(cp.sum_squares(u - v_nom)), [G @ u <= b, cp.abs(u) <= v_max])
        problem.solve(solver=solver_name) if solver_name else problem.solve()
        return np.asarray(u.value, dtype=float)

    return solve


def cvxpy_default_solver_name(case: FilterCase) -> str:
    """The solver cvxpy picks by default for this QP (it changes between cvxpy releases)."""
    import cvxpy as cp

    u = cp.Variable(3)
    problem = cp.Problem(cp.Minimize(cp.sum_squares(u - case.v_nom[0])),
                         [case.G[0] @ u <= case.b[0], cp.abs(u) <= case.v_max])
    problem.solve()
    return str(problem.solver_stats.solver_name)


def daqp_solve(v_nom: np.ndarray, G: np.ndarray, b: np.ndarray, v_max: float) -> np.ndarray:
    """daqp.solve on min 1/2 |u|^2 - v_nom.u, the box as simple bounds, the rows as general ones."""
    import daqp

    m = b.shape[0]
    upper = np.concatenate([np.full(3, v_max), b])
    lower = np.concatenate([np.full(3, -v_max), np.full(m, -NO_LIMIT)])
    x, _, exitflag, _ = daqp.solve(_EYE3, -v_nom, G, upper, lower, np.zeros(3 + m, dtype=np.int32))
    if exitflag < 1:
        raise RuntimeError(f"daqp exit flag {exitflag}")
    return np.asarray(x, dtype=float)


def quadprog_solve(v_nom: np.ndarray, G: np.ndarray, b: np.ndarray, v_max: float) -> np.ndarray:
    """quadprog.solve_qp (Goldfarb-Idnani) with its C^T x >= b convention, box as six rows."""
    import quadprog

    C = np.vstack([-G, _EYE3, -_EYE3]).T
    rhs = np.concatenate([-b, np.full(6, -v_max)])
    return np.asarray(quadprog.solve_qp(_EYE3, v_nom, C, rhs, 0)[0], dtype=float)


_EYE3 = np.eye(3)
QP_PEERS: dict[str, tuple[str, Callable[[], Callable]]] = {
    # key: (peer package, factory of solve(v_nom, G, b, v_max) -> u)
    "cvxpy_osqp": ("cvxpy", lambda: cvxpy_solver("OSQP")),
    "cvxpy_default": ("cvxpy", lambda: cvxpy_solver(None)),
    "daqp": ("daqp", lambda: daqp_solve),
    "quadprog": ("quadprog", lambda: quadprog_solve),
}


def qp_peer_us(solve: Callable, case: FilterCase, n_calls: int, repeats: int, reference: np.ndarray) -> dict:
    """One solve of the case's rows (given ready-made) by a peer, in microseconds; checked against ours."""
    K = len(case.states)
    err = 0.0
    for k in range(K):
        u = solve(case.v_nom[k], case.G[k], case.b[k], case.v_max)
        err = max(err, float(np.max(np.abs(u - reference[k]))))
    counter = iter(range(10**12))

    def call() -> None:
        k = next(counter) % K
        solve(case.v_nom[k], case.G[k], case.b[k], case.v_max)

    stats = scaled(summarize(time_calls(call, n_calls, repeats), "s"), 1e6, "us")
    stats["max_abs_diff_vs_compiled"] = err
    return stats
