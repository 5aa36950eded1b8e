"""The centroidal MPC's QP (latentctl.control.mpc) on maintained solvers, on the same 40 trot-like problems
(12 steps of 25 ms, two feet down: 72 forces and 120 rows, as the controller solves them): DAQP (the
controller's default), proxsuite's dense ProxQP, OSQP and Clarabel, each solve from scratch; and the QP's assembly (condensing) beside them. Times per problem; the ratios
are to ProxQP. Each solver's answer is checked: feasible, its cost within 1e-5 of the optimum (the bench fails
on a wrong answer)."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

from latentctl.control.mpc import STATE, CentroidalMPC, MPCConfig

N_PROBLEMS = 40
REF = "test_mpc[proxqp]"


def _problems():
    rng = np.random.default_rng(0)
    config = MPCConfig()
    mpc = CentroidalMPC(30.5, np.diag([0.6, 1.8, 2.0]), config)
    N = config.horizon
    out = []
    for k in range(N_PROBLEMS):
        x0 = np.concatenate([rng.uniform(-0.05, 0.05, 3), [0.0, 0.0, 0.45], rng.uniform(-0.3, 0.3, 3),
                             [0.5, 0.0, 0.0] + rng.uniform(-0.2, 0.2, 3)])
        ref = np.zeros((N, STATE))
        ref[:, 3:6] = x0[3:6] + np.outer(np.arange(1, N + 1) * config.dt, [0.5, 0.0, 0.0])
        ref[:, 5], ref[:, 9] = 0.45, 0.5
        feet = np.repeat(np.array([[0.35, 0.2, 0.0], [-0.35, 0.2, 0.0], [0.35, -0.2, 0.0], [-0.35, -0.2, 0.0]])[None],
                         N, axis=0) + rng.uniform(-0.05, 0.05, (N, 4, 3)) * [1, 1, 0]
        contacts = np.ones((N, 4), dtype=bool)
        switch = (k % N) + 1
        contacts[:switch, [0, 3]] = False
        contacts[switch:, [1, 2]] = False
        out.append((mpc, x0, ref, feet, contacts))
    return out


@pytest.fixture(scope="module", autouse=True)
def one_blas_thread():
    """As `latentctl locomote` runs the MPC: one BLAS thread (the matrices are small)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1, user_api="blas"):
        yield


@pytest.fixture(scope="module")
def problems():
    items = _problems()
    return items, [mpc.qp(x0, ref, feet, c, reduced=True)[:5] for mpc, x0, ref, feet, c in items]


def _proxqp(H, g, C, lo, hi):
    import proxsuite

    qp = proxsuite.proxqp.dense.QP(H.shape[0], 0, C.shape[0])
    qp.settings.eps_abs = 1e-6
    qp.init(H, g, None, None, C, lo, hi, compute_preconditioner=False)
    qp.solve()
    return np.array(qp.results.x)


def _osqp(H, g, C, lo, hi):
    import osqp
    from scipy import sparse

    prob = osqp.OSQP()
    prob.setup(sparse.triu(sparse.csc_matrix(H), format="csc"), g, sparse.csc_matrix(C), lo,
               np.minimum(hi, 1e30), verbose=False, eps_abs=1e-6, eps_rel=1e-6, polishing=True)
    with contextlib.redirect_stdout(io.StringIO()):   # "Polishing not needed ..." on every solve
        return np.array(prob.solve(raise_error=True).x)


def _clarabel(H, g, C, lo, hi, tolerance: float | None = None):
    import clarabel
    from scipy import sparse

    upper = np.isfinite(hi)
    A = np.vstack([C[upper], -C])
    b = np.concatenate([hi[upper], -lo])
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    if tolerance is not None:
        settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = tolerance
    return np.array(clarabel.DefaultSolver(sparse.csc_matrix(np.triu(H)), g, sparse.csc_matrix(A), b,
                                           [clarabel.NonnegativeConeT(len(b))], settings).solve().x)


def _daqp(H, g, C, lo, hi):
    import daqp

    x, _, flag, _ = daqp.solve(H, g, C, np.minimum(hi, 1e30), lo, np.zeros(len(lo), dtype=np.int32))
    return np.asarray(x)


SOLVERS = {"proxqp": _proxqp, "osqp": _osqp, "clarabel": _clarabel, "daqp": _daqp}


@pytest.mark.parametrize("name", sorted(SOLVERS))
@pytest.mark.benchmark(group="mpc: the QP on maintained solvers")
def test_mpc(benchmark, problems, name):
    pytest.importorskip(name if name != "proxqp" else "proxsuite", reason="the QP solvers are the optional [solvers] extra")
    _, qps = problems
    solve = SOLVERS[name]
    benchmark.extra_info.update(states=len(qps), ratio_to=REF)
    xs = benchmark.pedantic(lambda: [solve(*qp) for qp in qps], rounds=3, iterations=1)
    # the optimum: feasible, and its cost within 1e-5 of Clarabel's interior point run to 1e-10 (the QP is
    # nearly flat along internal forces, so equally good force distributions differ by newtons; ProxQP stops
    # at its 1e-6 residual tolerance, a little short in cost)
    for x, (H, g, C, lo, hi) in zip(xs, qps):
        best = _clarabel(H, g, C, lo, hi, tolerance=1e-10)
        cost = lambda z: 0.5 * z @ H @ z + g @ z   # noqa: E731
        assert cost(x) - cost(best) <= 1e-5 * abs(cost(best)), (name, cost(x), cost(best))
        assert np.all(C @ x >= lo - 1e-4) and np.all(C @ x <= hi + 1e-4)


@pytest.mark.benchmark(group="mpc: the QP on maintained solvers")
def test_mpc_assembly(benchmark, problems):
    items, _ = problems
    benchmark.extra_info.update(states=len(items), ratio_to=REF)
    benchmark(lambda: [mpc.qp(x0, ref, feet, c, reduced=True) for mpc, x0, ref, feet, c in items])
