"""The centroidal MPC (latentctl.control.mpc) against an independent formulation: the sparse problem over states
and forces, its dynamics written from the rigid-body equations, solved by a different solver (Clarabel's
interior point); its pyramids against the static reference's; the swing legs' footholds and arcs."""

from __future__ import annotations

import numpy as np
import pytest

from latentctl.constants import G_WORLD
from latentctl.control.mpc import STATE, CentroidalMPC, MPCConfig, pyramid_faces
from latentctl.control.swing import foothold, swing_point, within_reach
from reference.statics import surface_faces

clarabel = pytest.importorskip("clarabel", reason="Clarabel, the independent solver, is the optional [solvers] extra")
pytest.importorskip("daqp", reason="DAQP, the MPC's solver, is the optional [solvers] extra")


def _random_problem(rng: np.random.Generator, config: MPCConfig):
    """A trot-like problem: the CoM near 0.45 m, diagonal pairs in stance, a velocity reference."""
    N = config.horizon
    x0 = np.concatenate([rng.uniform(-0.05, 0.05, 3), [0.0, 0.0, 0.45] + rng.uniform(-0.02, 0.02, 3),
                         rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.5, 0.5, 3)])
    ref = np.zeros((N, STATE))
    ref[:, 2] = rng.uniform(-0.3, 0.3)
    ref[:, 3:6] = x0[3:6] + np.outer(np.arange(1, N + 1) * config.dt, [0.6, 0.0, 0.0])
    ref[:, 5] = 0.45
    ref[:, 9] = 0.6
    feet = np.array([[0.35, 0.2, 0.0], [-0.35, 0.2, 0.0], [0.35, -0.2, 0.0], [-0.35, -0.2, 0.0]])
    feet = np.repeat(feet[None], N, axis=0) + rng.uniform(-0.03, 0.03, (N, 4, 3)) * [1, 1, 0]
    contacts = np.ones((N, 4), dtype=bool)
    half = rng.integers(1, N)
    contacts[:half, [0, 3]] = False   # LF + RH in the air, then all down
    return x0, ref, feet, contacts


def _sparse_solution(mpc: CentroidalMPC, x0, ref, feet, contacts, applied=None,
                     normal=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, float]:
    """The same MPC as a sparse QP over z = (x_1..x_N, u_0..u_(N-1)), dynamics from the rigid-body equations
    (forward Euler), the pyramids of the static reference, the force changes of a foot that stays down written
    term by term; solved by Clarabel. Returns (U, cost) (the cost without its constant part)."""
    from scipy import sparse

    c, m = mpc.config, mpc.mass
    N, dt, nx, nu = c.horizon, c.dt, STATE, 12
    yaw = ref[:, 2].mean()
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    I_world_inv = np.linalg.inv(Rz @ mpc.inertia @ Rz.T)
    nz = N * (nx + nu)

    def xi(k: int) -> slice:   # x_(k+1)
        return slice(k * nx, (k + 1) * nx)

    def ui(k: int) -> slice:   # u_k
        return slice(N * nx + k * nu, N * nx + (k + 1) * nu)

    # equalities x_(k+1) - x_k - dt f(x_k, u_k) = 0, f linear: rows of (rpy, c, omega, v)
    Aeq, beq = np.zeros((N * nx, nz)), np.zeros(N * nx)
    for k in range(N):
        r = slice(k * nx, (k + 1) * nx)
        Aeq[r, xi(k)] = np.eye(nx)
        prev = np.eye(nx)           # d x_(k+1) / d x_k
        prev[0:3, 6:9] += Rz.T * dt            # rpy' = Rz^T omega
        prev[3:6, 9:12] += np.eye(3) * dt      # c' = v
        if k > 0:
            Aeq[r, xi(k - 1)] = -prev
        for i in range(4):
            lever = feet[k, i] - ref[k, 3:6]
            lever_cross = np.array([[0, -lever[2], lever[1]], [lever[2], 0, -lever[0]], [-lever[1], lever[0], 0]])
            Aeq[r.start + 6:r.start + 9, ui(k).start + 3 * i:ui(k).start + 3 * i + 3] = -I_world_inv @ lever_cross * dt
            Aeq[r.start + 9:r.start + 12, ui(k).start + 3 * i:ui(k).start + 3 * i + 3] = -np.eye(3) * dt / m
        beq[r.start + 9:r.start + 12] = G_WORLD * dt
        if k == 0:
            beq[r] += prev @ x0
    weight = m * 9.81
    P = np.zeros((nz, nz))
    q = np.zeros(nz)
    for k in range(N):
        P[xi(k), xi(k)] = 2 * np.diag(mpc.weights)
        q[xi(k)] = -2 * mpc.weights * ref[k]
        P[ui(k), ui(k)] = 2 * c.force_weight / weight ** 2 * np.eye(nu)
    # w ||(u_k,i - u_(k-1),i) / m g||^2 for a foot down at both steps; at k = 0 the change from the applied force
    w = c.force_rate_weight / weight ** 2
    for k in range(N):
        for i in range(4):
            now = slice(ui(k).start + 3 * i, ui(k).start + 3 * i + 3)
            if k == 0 and contacts[0, i] and applied is not None and np.any(applied[i]):
                P[now, now] += 2 * w * np.eye(3)
                q[now] -= 2 * w * applied[i]
            elif k > 0 and contacts[k, i] and contacts[k - 1, i]:
                before = slice(ui(k - 1).start + 3 * i, ui(k - 1).start + 3 * i + 3)
                P[now, now] += 2 * w * np.eye(3)
                P[before, before] += 2 * w * np.eye(3)
                P[now, before] -= 2 * w * np.eye(3)
                P[before, now] -= 2 * w * np.eye(3)
    # inequalities G z <= h: -faces f <= 0 and f_min <= f_z <= f_max in stance; f = 0 in swing (equalities)
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    faces = surface_faces(n, c.friction, c.cone_edges)
    G, h, swing_rows = [], [], []
    for k in range(N):
        for i in range(4):
            cols = slice(ui(k).start + 3 * i, ui(k).start + 3 * i + 3)
            if contacts[k, i]:
                for face in faces:
                    row = np.zeros(nz)
                    row[cols] = -face
                    G.append(row), h.append(0.0)
                for sign, bound in ((1.0, c.max_normal * weight), (-1.0, -c.min_normal * weight)):
                    row = np.zeros(nz)
                    row[cols] = sign * n
                    G.append(row), h.append(bound)
            else:
                for j in range(3):
                    row = np.zeros(nz)
                    row[cols.start + j] = 1.0
                    swing_rows.append(row)
    A_all = np.vstack([Aeq] + ([np.array(swing_rows)] if swing_rows else []) + [np.array(G)])
    b_all = np.concatenate([beq, np.zeros(len(swing_rows)), np.array(h)])
    cones = [clarabel.ZeroConeT(len(beq) + len(swing_rows)), clarabel.NonnegativeConeT(len(h))]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    sol = clarabel.DefaultSolver(sparse.csc_matrix(np.triu(P)), q, sparse.csc_matrix(A_all), b_all, cones, settings).solve()
    z = np.array(sol.x)
    return z[N * nx:], float(0.5 * z @ P @ z + q @ z)


@pytest.mark.parametrize("seed,solver,rate,normal", [(0, "daqp", 0.0, None), (1, "daqp", 1.0, None),
                                                     (2, "proxqp", 1.0, None), (3, "daqp", 20.0, (0.17, -0.05, 1.0))])
def test_condensed_qp_matches_the_sparse_problem_solved_by_clarabel(seed, solver, rate, normal):
    if solver == "proxqp":
        pytest.importorskip("proxsuite", reason="proxsuite is the optional [solvers] extra")
    rng = np.random.default_rng(seed)
    config = MPCConfig(solver=solver, force_rate_weight=rate)
    mpc = CentroidalMPC(30.0, np.diag([0.6, 1.8, 2.0]) + 0.05 * rng.normal(size=(3, 3)) * np.eye(3), config)
    x0, ref, feet, contacts = _random_problem(rng, config)
    # the forces applied now: the feet down at step 0 carry some, one of them none (no change weighed)
    applied = np.where(contacts[0][:, None], [0.0, 0.0, 70.0] + rng.uniform(-10, 10, (4, 3)), 0.0)
    applied[np.flatnonzero(contacts[0])[0]] = 0.0
    if normal is not None:   # a ramp's: the pyramids and the normal forces' bounds about it
        mpc.set_normal(np.asarray(normal))
    ours = mpc.solve(x0, ref, feet, contacts, applied=applied)
    assert ours.solved
    theirs, _ = _sparse_solution(mpc, x0, ref, feet, contacts, applied, normal if normal is not None else (0, 0, 1))
    scale = 30.0 * 9.81
    np.testing.assert_allclose(ours.forces.reshape(-1), theirs, atol=2e-3 * scale)
    # the predicted states are the forces' consequences under the same dynamics
    H, g, C, lo, hi, Phi, Gamma, Delta = mpc.qp(x0, ref, feet, contacts, applied=applied)
    np.testing.assert_allclose(ours.states.reshape(-1), Phi @ x0 + Gamma @ ours.forces.reshape(-1) + Delta, atol=1e-9)
    # and the forces respect the pyramids, the bounds and the swing legs
    f = ours.forces
    assert np.all(np.abs(f[~contacts]) <= 1e-5 * scale)
    assert np.all(f[contacts] @ mpc.faces.T >= -1e-5 * scale)
    assert np.all(f[contacts] @ mpc.normal <= config.max_normal * scale * (1 + 1e-6))


def test_reference_weights_are_anymal_bs(anymal_b):
    """The weights' reference body is ANYmal B's, from the core's mass matrix; its own weights are unscaled."""
    from latentctl.control.mpc import REFERENCE_INERTIA, REFERENCE_MASS
    from latentctl.sim.locomotion import GaitController

    mpc = GaitController(anymal_b).mpc
    assert mpc.mass == pytest.approx(REFERENCE_MASS, abs=1e-4)
    np.testing.assert_allclose(np.diag(mpc.inertia), REFERENCE_INERTIA, atol=1e-4)
    np.testing.assert_allclose(mpc.weights, MPCConfig().weights, rtol=1e-4)


def test_pyramid_faces_are_the_oracles():
    for mu, k in ((0.5, 4), (0.8, 8), (0.3, 16)):
        np.testing.assert_allclose(pyramid_faces(mu, k), surface_faces([0, 0, 1], mu, k), atol=1e-12)


def test_bad_shapes_are_refused():
    mpc = CentroidalMPC(30.0, np.eye(3))
    with pytest.raises(ValueError, match="x0 \\(12,\\)"):
        mpc.qp(np.zeros(11), np.zeros((12, 12)), np.zeros((12, 4, 3)), np.ones((12, 4), bool))
    with pytest.raises(ValueError, match="horizon"):
        MPCConfig(horizon=0)
    with pytest.raises(ValueError, match="solver must be one of"):
        MPCConfig(solver="cplex")
    with pytest.raises(ValueError, match="normal"):
        mpc.set_normal(np.array([0.0, 0.0, -1.0]))


@pytest.mark.parametrize("lift,land", [(0.0, 0.0), (3.0, 2.0)])
def test_swing_arc_and_foothold(lift, land):
    start, end, h = np.array([0.0, 0.0, 0.0]), np.array([0.2, 0.05, 0.02]), 0.08

    def arc(s):
        return swing_point(start, end, s, h, lift, land)

    (p0, v0, _), (p1, v1, _), (mid, _, _) = arc(0.0), arc(1.0), arc(0.5)
    np.testing.assert_allclose(p0, start)
    np.testing.assert_allclose(p1, end)
    # horizontally at rest at both ends; vertically rising and falling with the given slopes (heights per swing)
    np.testing.assert_allclose(v0, [0.0, 0.0, lift * h], atol=1e-12)
    np.testing.assert_allclose(v1, [0.0, 0.0, -land * h], atol=1e-12)
    assert mid[2] == pytest.approx(0.01 + h)
    assert max(arc(s)[0][2] for s in np.linspace(0, 1, 101)) == pytest.approx(0.01 + h, abs=2e-3)
    # both derivatives by s against differences, on each half
    for s in (0.3, 0.8):
        d = 1e-5
        _, dv, ddv = arc(s)
        np.testing.assert_allclose(dv, (arc(s + d)[0] - arc(s - d)[0]) / (2 * d), atol=1e-7)
        np.testing.assert_allclose(ddv, (arc(s + d)[1] - arc(s - d)[1]) / (2 * d), atol=1e-5)
    with pytest.raises(ValueError, match="lift_slope"):
        swing_point(start, end, 0.5, h, 7.0, 0.0)
    hip = np.array([1.0, 0.2, 0.5])
    # at the commanded velocity, half a stance ahead; a velocity error adds sqrt(h/g) of it
    np.testing.assert_allclose(foothold(hip, [0.5, 0, 0], [0.5, 0, 0], 0.4, 0.45)[:2], [1.1, 0.2])
    ahead = foothold(hip, [0.7, 0, 0], [0.5, 0, 0], 0.4, 0.45)
    assert ahead[0] - 1.1 == pytest.approx(np.sqrt(0.45 / 9.81) * 0.2)


def test_footholds_stay_within_reach():
    hip, reach = np.array([1.0, 2.0, 0.5]), np.array([0.35, 0.3])
    inside = np.array([1.2, 2.1, 0.0])
    np.testing.assert_array_equal(within_reach(inside, hip, 0.3, reach), inside)
    # straight sideways in a body turned by 90 degrees: world -x is the body's left
    far = within_reach(np.array([0.0, 2.0, -0.01]), hip, np.pi / 2, reach)
    np.testing.assert_allclose(far, [1.0 - 0.3, 2.0, -0.01], atol=1e-12)
    # any point outside lands on the ellipse, along the same direction from the hip
    rng = np.random.default_rng(0)
    for yaw, p in zip(rng.uniform(-np.pi, np.pi, 20), rng.uniform(-2, 2, (20, 3))):
        q = within_reach(p, hip, yaw, reach)
        c, s = np.cos(yaw), np.sin(yaw)
        local = np.array([[c, s], [-s, c]]) @ (q[:2] - hip[:2])
        assert np.hypot(*(local / reach)) <= 1.0 + 1e-12
        a, b = q[:2] - hip[:2], p[:2] - hip[:2]
        assert a[0] * b[1] - a[1] * b[0] == pytest.approx(0.0, abs=1e-9) and a @ b >= 0
