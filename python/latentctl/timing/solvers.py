"""The core's dense solvers beside maintained ones, and the oracle beside a public peer, on the same states in
one run (`latentctl bench`, the report of `reproduce`, docs/performance.md):

- the solvers: the problems the lp oracle solves for each state, in its balance nullspace (the depth LP, lambda*
  of the stable states, the L1 fallback of the unstable ones), given as the same dense matrices to the core's
  solvers and to HiGHS (SciPy, always) and ProxQP (proxsuite, the optional ``solvers`` extra). Every call
  crosses Python on both sides; the C++-only comparison, with Clp and eiquadprog, is tools/solver_bench.py.
- the peer: hpp-centroidal-dynamics (the optional ``peers`` extra), friction only (which is all it models), at
  the states' friction with unlimited torques, single queries from Python on both sides.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
import sys
import sysconfig
import time
from pathlib import Path
from types import ModuleType
from typing import Any, Callable, Iterator

import numpy as np

from latentctl import _core

CMEEL_LIB = Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "lib"
_MISSING = re.compile(r"(lib[^\s:/]+\.so[.\d]*): cannot open shared object file")


def _preload(name: str, loading: frozenset[str] = frozenset()) -> None:
    """Load cmeel's `name` and, first, each library it needs that the loader cannot find: cmeel wheels keep
    them in cmeel.prefix/lib, which is not on the loader's path unless LD_LIBRARY_PATH was set at start.
    `loading`: the libraries whose load is under way further up, so that a cycle raises instead of recursing."""
    loading = loading | {name}
    for _ in range(32):  # each pass loads one more missing dependency first
        try:
            ctypes.CDLL(str(CMEEL_LIB / name), mode=ctypes.RTLD_LOCAL)
            return
        except OSError as e:
            need = _MISSING.search(str(e))
            if need is None or need.group(1) in loading or not (CMEEL_LIB / need.group(1)).exists():
                raise
            _preload(need.group(1), loading)
    raise OSError(f"{name}: its dependencies in {CMEEL_LIB} did not resolve")


def load_hpp() -> ModuleType | None:
    """hpp_centroidal_dynamics, its libraries preloaded from cmeel.prefix/lib; None if it is not installed."""
    for _ in range(32):
        try:
            import hpp_centroidal_dynamics

            return hpp_centroidal_dynamics
        except ImportError as e:
            need = _MISSING.search(str(e))
            if need is None or not (CMEEL_LIB / need.group(1)).exists():
                return None
            _preload(need.group(1))
    return None


def load_proxqp() -> ModuleType | None:
    """proxsuite.proxqp, or None if proxsuite is not installed."""
    try:
        from proxsuite import proxqp

        return proxqp
    except ImportError:
        return None


def _best_seconds(fn: Callable[[], Any], repeats: int) -> tuple[float, Any]:
    """(the best of `repeats` calls' seconds, the last call's result)."""
    best, result = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def min_norm_qp(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
    """lambda* of a stable state, min |y|^2 s.t. A y <= b (A (m, d), b (m,)), as the core's QP
    (H, g, CI, ci): min 1/2 x'Hx + g'x s.t. CI x >= ci."""
    d = A.shape[1]
    return 2.0 * np.eye(d), np.zeros(d), -A, -b


def slack_qp(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, ...]:
    """The L1 fallback of an unstable state over x = (y (d,), s (m,)): min |y|^2 + rho |s|^2 + w sum(s) s.t.
    A y - s <= b, s >= 0, as the core's QP (H, g, CI, ci) with CI x >= ci."""
    m, d = A.shape
    H = np.diag(np.r_[np.full(d, 2.0), np.full(m, 2.0 * _core.SLACK_REGULARISATION)])
    g = np.r_[np.zeros(d), np.full(m, _core.VIOLATION_WEIGHT)]
    CI = np.block([[-A, np.eye(m)], [np.zeros((m, d)), np.eye(m)]])
    return H, g, CI, np.r_[-b, np.zeros(m)]


def solve_qp_core(qp: tuple[np.ndarray, ...]) -> np.ndarray:
    H, g, CI, ci = qp
    return _core._solve_qp(H, g, np.zeros((0, len(g))), np.zeros(0), CI, ci)[1]


def solve_qp_proxqp(proxqp: ModuleType, qp: tuple[np.ndarray, ...]) -> np.ndarray:
    H, g, CI, ci = qp
    solver = proxqp.dense.QP(len(g), 0, len(ci))
    solver.settings.eps_abs, solver.settings.eps_rel, solver.settings.verbose = 1e-9, 0.0, False
    solver.init(H, g, None, None, CI, ci, np.full(len(ci), 1e20))
    solver.solve()
    return solver.results.x


def l1_as_oracle(p: dict[str, np.ndarray], slack: tuple[np.ndarray, ...]) -> np.ndarray:
    """The oracle's solution of an unstable state's L1 fallback: the active set over y, or the slack QP where
    that cycles at a degenerate vertex."""
    status, y, _ = _core._solve_l1_penalty(p["A"], p["b"])
    return y if status == "optimal" else solve_qp_core(slack)[:len(y)]


def depth_highs(p: dict[str, np.ndarray]) -> float:
    from scipy.optimize import linprog

    return linprog(p["depth_c"], A_ub=p["depth_A"], b_ub=p["depth_b"], bounds=(None, None), method="highs-ds").fun


def solver_timings(oracle: Any, q: np.ndarray, g_b: np.ndarray, contacts: np.ndarray,
                   repeats: int = 3) -> list[dict[str, Any]]:
    """The core's solvers beside the maintained ones on the problems `oracle` (an lp StabilityOracle) solves
    for states (q (N, nq), g_b (N, 3), contacts (N, 4)). Rows: problem, problems, solver, seconds per problem
    (best of `repeats` passes over all), time relative to the core's solver in the same run, and the largest
    difference from the core's solution (the depth LP: its optimal value [N]; the QPs: the nullspace
    coordinates y, equal to the difference in forces [N] since the basis is orthonormal)."""
    problems = [_core._nullspace_problems(oracle, q[i], g_b[i], contacts[i]) for i in range(len(q))]
    stable = oracle.check_batch(q, g_b, contacts, False, False, depth=False)["stable"]
    proxqp = load_proxqp()
    rows: list[dict[str, Any]] = []
    scalar = lambda a, b: abs(float(a) - float(b))  # noqa: E731
    vector = lambda a, b: float(np.max(np.abs(np.asarray(a) - np.asarray(b)), initial=0.0))  # noqa: E731

    def compare(problem: str, items: list, distance: Callable[[Any, Any], float],
                solvers: list[tuple[str, Callable[[Any], Any], int]]) -> None:
        """Time each solver over `items`, the first being the core's: its rows' reference."""
        core: list = []
        for solver, fn, reps in solvers:
            seconds, out = _best_seconds(lambda: [fn(it) for it in items], reps)
            if not core:
                core, core_seconds = out, seconds
            rows.append(dict(problem=problem, problems=len(items), solver=solver,
                             seconds_per_problem=seconds / len(items), relative_to_core=seconds / core_seconds,
                             largest_difference=max(distance(a, b) for a, b in zip(out, core))))

    compare("depth LP", problems, scalar, [
        ("latentctl solveLp (dense simplex)",
         lambda p: _core._solve_lp(p["depth_c"], p["depth_A"], p["depth_b"], 1e5)[2], repeats),
        ("HiGHS dual simplex (SciPy)", depth_highs, 1)])
    # the stable states whose balance-only forces break a row: the only ones the oracle gives to the QP
    stable_qps = [min_norm_qp(p["A"], p["b"]) for p, s in zip(problems, stable) if s and (p["b"] < 0).any()]
    if stable_qps:
        compare("lambda* QP (stable states)", stable_qps, vector, [
            ("latentctl solveQp (Goldfarb-Idnani)", solve_qp_core, repeats),
            *([("ProxQP dense (proxsuite)", lambda qp: solve_qp_proxqp(proxqp, qp), repeats)] if proxqp else [])])
    unstable = [p for p, s in zip(problems, stable) if not s]
    if unstable:
        slack = {id(p): slack_qp(p["A"], p["b"]) for p in unstable}  # y: the first A.shape[1] of (y, s)
        compare("L1 fallback QP (unstable states)", unstable, vector, [
            ("latentctl solveL1Penalty (slacks eliminated; solveQp where it cycles, as the oracle)",
             lambda p: l1_as_oracle(p, slack[id(p)]), repeats),
            ("latentctl solveQp (Goldfarb-Idnani), slack QP", lambda p: solve_qp_core(slack[id(p)])[:p["A"].shape[1]], repeats),
            *([("ProxQP dense (proxsuite), slack QP", lambda p: solve_qp_proxqp(proxqp, slack[id(p)])[:p["A"].shape[1]], repeats)]
              if proxqp else [])])
    return rows


def world_axes(g_b: np.ndarray) -> np.ndarray:
    """(3, 3): the rows are the world axes in base coordinates, world z against gravity, world x the base x
    projected (hpp's frame: its pyramids' first tangent is n x y_world)."""
    z = -g_b / np.linalg.norm(g_b)
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    return np.vstack([x, np.cross(z, x), z])


def hpp_labels(hpp: ModuleType, robot: Any, q: np.ndarray, g_b: np.ndarray, contacts: np.ndarray,
               normals: np.ndarray, friction: float, edges: int,
               com_acceleration: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """hpp-centroidal-dynamics' equilibrium verdicts (its robustness LP on qpOASES, stable where the
    robustness is >= 0) for states (q (N, nq), g_b (N, 3), contacts (N, 4), normals (N, 4, 3) in the base
    frame), friction only; with com_acceleration (N, 3) [m/s^2, base frame] its dynamic equilibrium
    m (cdd - g) = sum f, c x m (cdd - g) = sum p x f (no change of angular momentum): ((N,) bool stable, (N,) bool
    solved: False where its LP gave up, at its iteration limit or on an error; those count as unstable)."""
    feet, com = robot.foot_positions(q), robot.center_of_mass(q)
    with _quiet_stdout():  # hpp prints a DEBUG line for each LP it gives up on
        return _hpp_loop(hpp, robot, feet, com, g_b, contacts, normals, friction, edges, com_acceleration)


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Send the process's file descriptor 1 (C++'s std::cout included) to /dev/null meanwhile."""
    sys.stdout.flush()
    saved, null = os.dup(1), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)


def _hpp_loop(hpp: ModuleType, robot: Any, feet: np.ndarray, com: np.ndarray, g_b: np.ndarray,
              contacts: np.ndarray, normals: np.ndarray, friction: float, edges: int,
              com_acceleration: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    eq = hpp.Equilibrium("latentctl", robot.total_mass, edges, hpp.SOLVER_LP_QPOASES, True, 10, False)
    stable, solved = np.empty(len(g_b), dtype=bool), np.empty(len(g_b), dtype=bool)
    for i in range(len(g_b)):
        R, idx = world_axes(g_b[i]), np.flatnonzero(contacts[i])
        eq.setNewContacts(np.ascontiguousarray(feet[i, idx] @ R.T), np.ascontiguousarray(normals[i, idx] @ R.T),
                          friction, hpp.EquilibriumAlgorithm.EQUILIBRIUM_ALGORITHM_LP)
        if com_acceleration is None:
            status, robustness = eq.computeEquilibriumRobustness(R @ com[i])
        else:
            status, robustness = eq.computeEquilibriumRobustness(R @ com[i], R @ com_acceleration[i])
        stable[i] = status == hpp.LP_STATUS_OPTIMAL and robustness >= 0.0
        solved[i] = status not in (hpp.LP_STATUS_MAX_ITER_REACHED, hpp.LP_STATUS_ERROR, hpp.LP_STATUS_UNKNOWN)
    return stable, solved


def peer_timings(robot: Any, q: np.ndarray, g_b: np.ndarray, contacts: np.ndarray, friction: float,
                 normals: np.ndarray | None = None, edges: tuple[int, ...] = (4, 16),
                 repeats: int = 3) -> list[dict[str, Any]]:
    """Our lp oracle beside hpp-centroidal-dynamics on the same states at `friction` with unlimited torques
    (normals (N, 4, 3), default -g_b/|g_b|: flat ground), one row per pyramid size in `edges`: the states
    hpp solved, how many of those labels agree, our stable count, seconds per single query on each side, their
    ratio. Empty if hpp is not installed."""
    hpp = load_hpp()
    if hpp is None:
        return []
    import latentctl

    if normals is None:
        normals = np.repeat((-g_b / np.linalg.norm(g_b, axis=1, keepdims=True))[:, None], 4, axis=1)
    rows = []
    for k in edges:
        oracle = latentctl.StabilityOracle(robot, friction=friction, torque_limit=np.inf, cone_edges=k)
        t_ours, ours = _best_seconds(lambda: np.array([
            oracle.check(q[i], g_b[i], contacts[i], normals=normals[i], forces=False)["stable"]
            for i in range(len(q))]), repeats)
        t_hpp, (stable, solved) = _best_seconds(
            lambda: hpp_labels(hpp, robot, q, g_b, contacts, normals, friction, k), 1)
        rows.append(dict(edges=k, states=len(q), solved=int(solved.sum()),
                         agree=int((ours == stable)[solved].sum()), stable=int(ours.sum()),
                         seconds_ours=t_ours / len(q), seconds_hpp=t_hpp / len(q), hpp_over_ours=t_hpp / t_ours))
    return rows


def format_solvers(rows: list[dict[str, Any]]) -> str:
    """The solver rows as a markdown table."""
    lines = ["| problem | problems | solver | µs per problem | time / core's | largest difference from the core |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {r['problem']} | {r['problems']} | {r['solver']} | {1e6 * r['seconds_per_problem']:.2f} | "
              f"{r['relative_to_core']:.2f} | {r['largest_difference']:.1e} |" for r in rows]
    return "\n".join(lines)


def format_peer(rows: list[dict[str, Any]]) -> str:
    """The peer rows as a markdown table."""
    lines = ["| pyramid edges | states | hpp solved | labels agree (of those) | stable (ours) | ours, single call µs | "
             "hpp, single query µs | hpp / ours |", "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['edges']} | {r['states']} | {r['solved']} | {r['agree']} | {r['stable']} | "
              f"{1e6 * r['seconds_ours']:.1f} | "
              f"{1e6 * r['seconds_hpp']:.1f} | {r['hpp_over_ours']:.1f}x |" for r in rows]
    return "\n".join(lines)


def solver_comparison(data: Any, states: int = 300) -> dict[str, Any]:
    """Both comparisons on the first `states` test states of dataset `data` (a Dataset or its path), with its
    physics (friction, torque limits, cone edges): {"solvers": solver_timings rows, "peer": peer_timings rows
    (empty without hpp), "states": the count}."""
    from latentctl.data import Dataset

    dataset = data if isinstance(data, Dataset) else Dataset(data)
    cols = dataset.columns("test")
    n = min(states, len(cols["q"]))
    q, g, c = cols["q"][:n], cols["g_b"][:n], cols["contacts"][:n]
    robot = dataset.robot()
    oracle = dataset.oracle(robot)
    return {"states": n, "solvers": solver_timings(oracle, q, g, c),
            "peer": peer_timings(robot, q, g, c, oracle.friction)}


def format_comparison(result: dict[str, Any]) -> str:
    """`solver_comparison`'s result as markdown: both tables, or a line on how to add the missing ones."""
    lines = [f"Maintained solvers, on the problems the lp oracle solves for {result['states']} test states (every "
             "call from Python on both sides; time relative to the core's solver in this run):", "",
             format_solvers(result["solvers"]), ""]
    if not any(r["problem"].startswith("lambda*") for r in result["solvers"]):
        lines += ["(No lambda* QP row: the balance-only forces of every stable state here satisfy every row, so the "
                  "oracle solves no QP for them.)", ""]
    if not any("ProxQP" in r["solver"] for r in result["solvers"]):
        lines += ["(ProxQP: `pip install 'latentctl[solvers]'`.)", ""]
    if result["peer"]:
        lines += ["A public peer, hpp-centroidal-dynamics, friction only (unlimited torques), single queries:", "",
                  format_peer(result["peer"])]
    else:
        lines += ["(The peer, hpp-centroidal-dynamics: `pip install 'latentctl[peers]'`.)"]
    return "\n".join(lines)
