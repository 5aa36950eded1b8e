"""The stability oracle against independent references: a SciPy/HiGHS rewrite of the LP and an NNLS
least-distance solver (tests/reference/statics.py) fed by Pinocchio's kinematics, known answers, the
Ipopt backend, and the feasible region."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import latentctl
from helpers import random_static_states
from reference import statics as ref
from reference.pinocchio_ref import PinocchioReference

G0 = np.array([0.0, 0.0, -9.81])
ALL = np.ones(4, dtype=bool)
N_REFERENCE = 1500  # per robot: 3,000 states over both (the dynamic reference adds 2,400 moving ones)
TOY_URDF = Path(__file__).resolve().parents[2] / "cpp" / "tests" / "data" / "toy_quadruped.urdf"


def reference_inputs(pin_ref: PinocchioReference, q: np.ndarray, g: np.ndarray) -> tuple:
    """(feet, com, mass, jacobians, G) of one state, all from Pinocchio."""
    return (pin_ref.foot_positions(q), pin_ref.center_of_mass(q), pin_ref.total_mass(), pin_ref.foot_jacobians(q),
            pin_ref.gravity_torques(q, g))


@pytest.fixture(scope="module")
def pin_ref_b(anymal_b) -> PinocchioReference:
    return PinocchioReference(anymal_b.urdf_path, tuple(anymal_b.foot_names))


@pytest.fixture(scope="module")
def oracle(robot):
    return latentctl.StabilityOracle(robot)


# --- the dense solvers -------------------------------------------------------------------------------------

def test_dense_lp_matches_highs():
    from scipy.optimize import linprog

    rng = np.random.default_rng(0)
    for trial in range(300):
        d, m = rng.integers(1, 9), rng.integers(10, 45)
        A = rng.standard_normal((m, d))
        b = rng.uniform(-0.5, 1.0, m)
        A = np.vstack([A, np.eye(d), -np.eye(d)])  # a box keeps it bounded
        b = np.concatenate([b, np.full(2 * d, 3.0)])
        c = rng.standard_normal(d)
        status, y, obj = latentctl._core._solve_lp(c, A, b)
        want = linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * d, method="highs")
        if want.status == 2:
            assert status == "infeasible", trial
        else:
            assert status == "optimal", trial
            assert obj == pytest.approx(want.fun, abs=1e-7)
            assert np.all(A @ y <= b + 1e-7)


def test_dense_lp_holding_rows_back_keeps_the_optimum():
    # Rows whose right-hand side exceeds held_rhs are held back while slack and added when violated: the
    # optimum is that of the whole LP, whether none, some or all of them turn out to bind.
    from scipy.optimize import linprog

    rng = np.random.default_rng(2)
    added = 0
    for trial in range(300):
        d, m = rng.integers(1, 7), rng.integers(0, 12)
        A = np.vstack([rng.standard_normal((m, d)), np.eye(d), -np.eye(d)])
        b = np.concatenate([rng.uniform(-0.5, 1.0, m) * 10.0 ** rng.integers(0, 4, m), rng.uniform(2, 50, 2 * d)])
        c = rng.standard_normal(d)
        held = 1.0
        status, y, obj = latentctl._core._solve_lp(c, A, b, held_rhs=held)
        want = linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * d, method="highs")
        if want.status == 2:
            assert status == "infeasible", trial
            continue
        assert status == "optimal", trial
        assert obj == pytest.approx(want.fun, abs=1e-7 * max(1.0, abs(want.fun)))
        assert np.all(A @ y <= b + 1e-7 * np.maximum(1.0, np.abs(b)))
        scaled = b / np.linalg.norm(A, axis=1)
        added += int(np.any(np.isclose(A @ want.x, b, rtol=1e-9) & (scaled > held)))
    assert added > 100  # held rows did bind, and were added back


def test_dense_lp_on_a_degenerate_vertex_keeps_large_pivots(anymal_b, pin_ref_b):
    # A paper-preset state whose depth LP has nine active rows in seven variables. Taking the plain minimum
    # ratio there pivoted on 1.8e-8 (a ratio of -1e-9 from rounding) and stopped 2e-4 N short, with a point
    # violating its rows by 1e-4; Harris's ratio test prefers the largest pivot among near-ties.
    data = np.load(Path(__file__).resolve().parents[1] / "fixtures" / "degenerate_depth_lp.npz")
    A, b = data["A"], data["b"]
    c = np.zeros(A.shape[1])
    c[-1] = 1.0
    status, y, obj = latentctl._core._solve_lp(c, A, b)
    assert status == "optimal" and -obj == pytest.approx(13.927700051757, abs=1e-9)
    assert np.max(A @ y - b) < 1e-9
    q, g, contacts = data["q"], data["g_b"], data["contacts"]
    feet, com, mass, J, G = reference_inputs(pin_ref_b, q, g)
    want = ref.depth_lp(feet, contacts, com, mass, g, J, G, unilateral=False)
    assert latentctl.StabilityOracle(anymal_b).check(q, g, contacts)["depth"] == pytest.approx(want, abs=1e-9)


def test_dense_qp_matches_least_distance_nnls():
    from scipy.optimize import nnls

    rng = np.random.default_rng(1)
    for trial in range(300):
        d, m = rng.integers(1, 8), rng.integers(5, 40)
        G = rng.standard_normal((m, d))
        h = rng.uniform(-1.0, 0.6, m)
        status, x, _ = latentctl._core._solve_qp(np.eye(d), np.zeros(d), np.zeros((0, d)), np.zeros(0), G, h)
        E = np.vstack([G.T, h[None, :]])
        f = np.zeros(d + 1)
        f[-1] = 1.0
        u, _ = nnls(E, f, maxiter=1000)
        r = E @ u - f
        if np.linalg.norm(r) < 1e-10:
            assert status == "infeasible", trial
        else:
            assert status == "optimal", trial
            np.testing.assert_allclose(x, -r[:-1] / r[-1], atol=1e-8)


def test_dense_qp_with_equalities():
    H = np.diag([2.0, 1.0, 4.0])
    g = np.array([1.0, -2.0, 0.5])
    CE, ce = np.array([[1.0, 1.0, 1.0]]), np.array([1.0])
    CI, ci = np.array([[1.0, 0.0, 0.0]]), np.array([0.2])
    status, x, _ = latentctl._core._solve_qp(H, g, CE, ce, CI, ci)
    assert status == "optimal"
    # KKT by hand: x0 = 0.2 active (multiplier 2.26 >= 0); on x1 + x2 = 0.8, x1 - 2 = 4 x2 + 0.5 => x2 = -0.34
    np.testing.assert_allclose(x, [0.2, 1.14, -0.34], atol=1e-12)


# --- agreement with the independent reference ----------------------------------------------------------------

@pytest.mark.slow
def test_labels_and_depth_match_highs_reference(robot, oracle, pin_ref):
    q, g, contacts = random_static_states(robot, N_REFERENCE, seed=7)
    got = oracle.check_batch(q, g, contacts)
    want_depth = np.empty(N_REFERENCE)
    want_stable = np.empty(N_REFERENCE, dtype=bool)
    for i in range(N_REFERENCE):
        feet, com, mass, J, G = reference_inputs(pin_ref, q[i], g[i])
        args = (feet, contacts[i], com, mass, g[i], J, G)
        want_depth[i] = ref.depth_lp(*args, unilateral=False)
        want_stable[i] = ref.feasibility_lp(*args)["stable"]
    clear = np.abs(want_depth) > 1e-6
    assert clear.mean() > 0.99
    np.testing.assert_array_equal(got["stable"][clear], want_stable[clear])
    finite = np.isfinite(want_depth)
    np.testing.assert_allclose(got["depth"][finite], want_depth[finite], atol=1e-6)
    # Both labels are well represented, so the agreement means something.
    assert 0.2 < got["stable"].mean() < 0.9
    assert (got["status"] == 0).mean() > 0.99


def test_forces_are_min_norm_and_balanced(robot, oracle, pin_ref):
    q, g, contacts = random_static_states(robot, 300, seed=8)
    got = oracle.check_batch(q, g, contacts)
    mass = robot.total_mass
    compared = 0
    for i in np.flatnonzero(got["stable"]):
        feet, com, _, J, G = reference_inputs(pin_ref, q[i], g[i])
        lam = got["forces"][i]
        np.testing.assert_allclose(lam.sum(0) + mass * g[i], 0, atol=1e-9)
        np.testing.assert_allclose(np.cross(feet, lam).sum(0) + np.cross(com, mass * g[i]), 0, atol=1e-9)
        np.testing.assert_allclose(got["torques"][i], G - np.einsum("fkj,fk->j", J, lam), atol=1e-9)
        assert np.all(np.abs(got["torques"][i]) <= 40.0 + 1e-7)
        assert np.all(lam[~contacts[i]] == 0)
        want = ref.min_norm_forces(feet, contacts[i], com, mass, g[i], J, G)
        assert want is not None
        np.testing.assert_allclose(lam, want, atol=1e-6)
        compared += 1
    assert compared > 50


def test_unstable_states_get_least_violating_forces(robot, oracle, pin_ref):
    q, g, contacts = random_static_states(robot, 200, seed=9, three_contact_fraction=1.0)
    got = oracle.check_batch(q, g, contacts)
    unstable = np.flatnonzero(~got["stable"])
    assert unstable.size > 20
    for i in unstable[:40]:
        feet, com, mass, J, G = reference_inputs(pin_ref, q[i], g[i])
        lam = got["forces"][i]
        # Balance still holds exactly (three contacts): the violation is in the cones or torques.
        np.testing.assert_allclose(lam.sum(0) + mass * g[i], 0, atol=1e-8)
        lp = ref.build_lp(feet, contacts[i], com, mass, g[i], J, G, unilateral=False)
        v_min, x_ref = ref._phase1(lp)
        w, eps = latentctl._core.VIOLATION_WEIGHT, latentctl._core.SLACK_REGULARISATION

        def objective(x):  # the L1-slack problem of docs/design.md, Statics; slacks at their optimum for x
            slack = np.maximum(0.0, lp["A_ub"] @ x - lp["b_ub"])
            return x @ x + w * slack.sum() + eps * slack @ slack

        x = lam[contacts[i]].ravel()
        # At least as good as the minimum-violation point on the L1-penalised objective...
        assert objective(x) <= objective(x_ref) + 1e-6 * objective(x_ref)
        # ...and its violation exceeds the minimum by at most what the |lambda|^2 term can buy.
        assert v_min - 1e-6 <= got["violation"][i] <= v_min + (x_ref @ x_ref) / w + 1e-6
        assert got["violation"][i] > 0


def test_forces_are_continuous_across_the_boundary(anymal_b):
    oracle = latentctl.StabilityOracle(anymal_b)
    q = anymal_b.standing
    contacts = np.array([True, False, True, True])
    region = oracle.feasible_region(q, G0, contacts)
    # Walk the CoM across the boundary along t2 (the lifted LH foot side) in 0.1 mm steps.
    offsets = np.linspace(-0.01, 0.01, 201)
    base = anymal_b.center_of_mass(q)
    res = [oracle.check(q, G0, contacts, com=base + np.array([0.0, s, 0.0])) for s in offsets]
    labels = np.array([r["stable"] for r in res])
    assert labels.any() and not labels.all()
    forces = np.array([r["forces"] for r in res])
    assert np.abs(np.diff(forces, axis=0)).max() < 5.0  # N per 0.1 mm: no jump at the switch
    assert region["complete"]


# --- known answers -----------------------------------------------------------------------------------------

def test_symmetric_standing_splits_weight_evenly():
    robot = latentctl.load_robot(TOY_URDF)
    oracle = latentctl.StabilityOracle(robot)
    q = np.array([0, 0.6, -1.2, 0, -0.6, 1.2] * 2)  # front knees back, hind knees forward: mirror images
    com = robot.center_of_mass(q)
    assert abs(com[0]) < 1e-12 and abs(com[1]) < 1e-12
    r = oracle.check(q, G0, ALL)
    assert r["stable"]
    np.testing.assert_allclose(r["forces"], np.tile([0, 0, robot.total_mass * 9.81 / 4], (4, 1)), atol=1e-9)


def test_huge_limits_reduce_to_support_polygon(robot):
    # Flat ground: with unbounded friction and torque, stable <=> CoM inside the support polygon. (On a tilted
    # base the feet sit at different heights along the normal and friction can prop the CoM beyond the
    # polygon by up to mu * height spread: see tests/reference/test_statics_reference.py.)
    oracle = latentctl.StabilityOracle(robot, friction=1e3, torque_limit=1e9)
    rng = np.random.default_rng(10)
    n = 2000
    feet = np.tile(robot.foot_positions(robot.standing), (n, 1, 1))
    feet[:, :, :2] += rng.uniform(-0.15, 0.15, size=(n, 4, 2))  # footholds moved within the ground plane
    q, converged, _ = robot.inverse_kinematics(feet)
    assert converged.all()
    _, _, contacts = random_static_states(robot, n, seed=10, three_contact_fraction=0.8)
    got = oracle.check_batch(q, G0, contacts)
    com = robot.center_of_mass(q)
    dist = np.array([latentctl.signed_distance(latentctl.support_polygon(robot, q[i], G0, contacts[i]), com[i, :2])
                     for i in range(len(q))])
    clear = np.abs(dist) > 1e-6
    np.testing.assert_array_equal(got["stable"][clear], dist[clear] > 0)
    assert 0.2 < got["stable"].mean() < 0.9


def test_torque_limits_bind(anymal_b):
    q = anymal_b.standing.copy()
    q[[1, 4, 7, 10]] *= 1.6  # crouch: larger knee torques
    q[[2, 5, 8, 11]] *= 1.6
    oracle_tight = latentctl.StabilityOracle(anymal_b, torque_limit=5.0)
    oracle_loose = latentctl.StabilityOracle(anymal_b, torque_limit=80.0)
    assert oracle_loose.check(q, G0, ALL)["stable"]
    tight = oracle_tight.check(q, G0, ALL)
    assert not tight["stable"] and tight["violation"] > 0
    # Per-joint limits: only the knees tight.
    limits = np.full(12, 80.0)
    limits[[2, 5, 8, 11]] = 5.0
    assert not latentctl.StabilityOracle(anymal_b, torque_limit=limits).check(q, G0, ALL)["stable"]


def test_friction_binds(robot):
    # The ground is normal to g_b, so friction never holds gravity's pull; it binds when the feet stand at
    # different heights along the normal and internal forces must carry a CoM beyond the support polygon.
    # (With mu <= 1 such props hardly ever help ANYmal: the label barely moves from mu = 0.001 to 1.)
    q, g, contacts = random_static_states(robot, 400, seed=16, spread=0.35)
    stable = {mu: latentctl.StabilityOracle(robot, friction=mu, torque_limit=1e9).check_batch(q, g, contacts)["stable"]
              for mu in (0.5, 5.0, 1e3)}
    assert np.all(stable[0.5] <= stable[5.0]) and np.all(stable[5.0] <= stable[1e3])  # monotone in mu
    assert stable[0.5].sum() < stable[5.0].sum() < stable[1e3].sum()


def test_fewer_than_three_contacts_are_unstable(anymal_b):
    oracle = latentctl.StabilityOracle(anymal_b)
    for contacts in ([1, 0, 0, 1], [0, 0, 1, 0]):
        r = oracle.check(anymal_b.standing, G0, contacts)
        assert not r["stable"] and r["violation"] > 0


# --- Ipopt backend -----------------------------------------------------------------------------------------

def test_ipopt_pyramid_agrees_with_lp(robot):
    lp = latentctl.StabilityOracle(robot)
    ipopt = latentctl.StabilityOracle(robot, backend="ipopt", cone="pyramid")
    q, g, contacts = random_static_states(robot, 120, seed=11)
    a, b = lp.check_batch(q, g, contacts), ipopt.check_batch(q, g, contacts)
    clear = np.abs(a["depth"]) > 1e-3
    np.testing.assert_array_equal(a["stable"][clear], b["stable"][clear])
    both = a["stable"] & b["stable"]
    np.testing.assert_allclose(a["forces"][both], b["forces"][both], atol=1e-4)
    assert both.sum() > 20


def test_exact_cone_is_never_less_permissive(robot):
    lp = latentctl.StabilityOracle(robot)
    exact = latentctl.StabilityOracle(robot, backend="ipopt")
    assert exact.cone == "exact"
    q, g, contacts = random_static_states(robot, 120, seed=12)
    a, b = lp.check_batch(q, g, contacts), exact.check_batch(q, g, contacts)
    assert np.all(b["stable"][a["stable"] & (a["depth"] > 1e-4)])
    # ...and strictly more permissive where friction binds (mu = 5 props CoMs beyond the support polygon):
    # states the pyramid's corners cut off.
    q, g, contacts = random_static_states(robot, 100, seed=16, spread=0.35)
    a = latentctl.StabilityOracle(robot, friction=5.0, torque_limit=1e9).check_batch(q, g, contacts)
    b = latentctl.StabilityOracle(robot, friction=5.0, torque_limit=1e9, backend="ipopt").check_batch(q, g, contacts)
    assert np.all(b["stable"][a["stable"] & (a["depth"] > 1e-4)])
    assert np.any(b["stable"] & ~a["stable"] & (a["depth"] < -1e-3))


# --- feasible region and margin ----------------------------------------------------------------------------

def test_feasible_region_contains_exactly_the_stable_com_points(anymal_b):
    oracle = latentctl.StabilityOracle(anymal_b)
    q, g, contacts = random_static_states(anymal_b, 6, seed=13, max_tilt=0.15, three_contact_fraction=0.5)
    for i in range(len(q)):
        region = oracle.feasible_region(q[i], g[i], contacts[i])
        assert region["complete"] and len(region["vertices"]) >= 3
        com = anymal_b.center_of_mass(q[i])
        t1, t2 = region["t1"], region["t2"]
        grid = np.linspace(-0.45, 0.45, 19)
        for a in grid:
            for b in grid:
                point = region["com"] + [a, b]
                dist = latentctl.signed_distance(region["vertices"], point)
                if abs(dist) < 2e-4:  # within the refinement tolerance of the boundary
                    continue
                shifted = com + a * t1 + b * t2
                assert oracle.check(q[i], g[i], contacts[i], com=shifted)["stable"] == (dist > 0), (i, a, b, dist)


def test_margin_is_signed_distance_to_region(oracle, robot):
    q, g, contacts = random_static_states(robot, 50, seed=14)
    got = oracle.check_batch(q, g, contacts, margin=True)
    np.testing.assert_array_equal(got["margin"] > 0, got["stable"] | (got["margin"] > 0))
    # Where the margin is clearly nonzero its sign is the label.
    clear = np.abs(got["margin"]) > 1e-3
    np.testing.assert_array_equal(got["margin"][clear] > 0, got["stable"][clear])
    one = oracle.check(q[0], g[0], contacts[0], margin=True)
    assert one["margin"] == pytest.approx(oracle.feasible_region(q[0], g[0], contacts[0])["margin"])


def test_support_polygon_and_shrink(anymal_b):
    poly = latentctl.support_polygon(anymal_b, anymal_b.standing, G0, ALL)
    feet = anymal_b.foot_positions(anymal_b.standing)
    assert poly.shape == (4, 2)
    def area(P):
        return 0.5 * np.sum(P[:, 0] * np.roll(P[:, 1], -1) - np.roll(P[:, 0], -1) * P[:, 1])

    assert area(poly) == pytest.approx(2 * 0.36991509 * 2 * 0.19857256, rel=1e-6)
    for k in (0.07, 0.13, 0.19, 0.25, 0.31):
        shrunk = latentctl.support_polygon(anymal_b, anymal_b.standing, G0, ALL, shrink=k)
        assert area(shrunk) == pytest.approx((1 - k) * area(poly), rel=1e-9)
        want = ref.shrink_polygon(ref.support_polygon(feet, ALL, G0), k)
        np.testing.assert_allclose(sorted(map(tuple, shrunk)), sorted(map(tuple, want)), atol=1e-12)
    q, g, contacts = random_static_states(anymal_b, 50, seed=17, three_contact_fraction=1.0)
    for i in range(50):
        got = latentctl.support_polygon(anymal_b, q[i], g[i], contacts[i], shrink=0.19)
        want = ref.shrink_polygon(ref.support_polygon(anymal_b.foot_positions(q[i]), contacts[i], g[i]), 0.19)
        assert got.shape == (3, 2)
        np.testing.assert_allclose(sorted(map(tuple, got)), sorted(map(tuple, want)), atol=1e-12)


# --- batches and bad input ---------------------------------------------------------------------------------

def test_batch_equals_single_calls(oracle, robot):
    q, g, contacts = random_static_states(robot, 40, seed=15)
    batch = oracle.check_batch(q, g, contacts, margin=True)
    for i in range(0, 40, 7):
        one = oracle.check(q[i], g[i], contacts[i], margin=True)
        assert one["stable"] == batch["stable"][i]
        np.testing.assert_array_equal(one["forces"], batch["forces"][i])
        assert one["margin"] == batch["margin"][i]
    try:
        latentctl.set_num_threads(1)
        serial = oracle.check_batch(q, g, contacts)
    finally:
        latentctl.set_num_threads(0)
    np.testing.assert_array_equal(serial["forces"], batch["forces"])


@pytest.mark.parametrize("kwargs,match", [
    (dict(friction=-0.5), r"friction must be a Coulomb coefficient in \[1e-06, 1e\+06\], got -0.5"),
    (dict(friction=float("nan")), "friction must be a Coulomb coefficient in"),
    (dict(torque_limit=-1.0), "torque_limit must be nonnegative"),
    (dict(torque_limit=np.ones(11)), r"torque_limit: expected a real scalar or shape \(12,\) \[N m\], got shape \(11,\)"),
    (dict(cone_edges=2), r"cone_edges must be in \[3, 64\], got 2"),
    (dict(backend="highs"), "backend must be 'lp' or 'ipopt'"),
    (dict(cone="exact"), "lp backend linearises the cone"),
    (dict(cone="round"), "cone must be 'pyramid' or 'exact'"),
])
def test_bad_oracle_parameters(anymal_b, kwargs, match):
    with pytest.raises(ValueError, match=match):
        latentctl.StabilityOracle(anymal_b, **kwargs)


def test_bad_state_input(anymal_b):
    oracle = latentctl.StabilityOracle(anymal_b)
    q = anymal_b.standing
    with pytest.raises(ValueError, match=r"q: expected shape \(12,\)"):
        oracle.check(q[:6], G0, ALL)
    with pytest.raises(ValueError, match="q: contains NaN"):
        oracle.check(np.full(12, np.nan), G0, ALL)
    with pytest.raises(ValueError, match="g_b: contains NaN"):
        oracle.check(q, [0, np.inf, -9.81], ALL)
    with pytest.raises(ValueError, match="g_b: gravity vector must be nonzero"):
        oracle.check(q, [0, 0, 0], ALL)
    # beyond any physical acceleration (at 1e154 the ground normal's norm overflowed and the margin came out 0)
    for huge in ([0, 0, -1e154], [0, 0, -2e4]):
        with pytest.raises(ValueError, match="g_b: gravity magnitude must be at most"):
            oracle.check(q, huge, ALL)
        with pytest.raises(ValueError, match="g_b: gravity magnitude must be at most"):
            latentctl.support_margin(anymal_b, q, huge, ALL)
    heavy = oracle.check(q, [0, 0, -9.81e3], ALL, margin=True)  # 1000 g is still accepted, and decided
    assert np.isfinite(heavy["depth"]) and np.isfinite(heavy["forces"]).all()
    np.testing.assert_allclose(heavy["forces"].sum(axis=0), [0, 0, anymal_b.total_mass * 9.81e3], rtol=1e-9, atol=1e-6)
    with pytest.raises(ValueError, match="contacts: state 0 has no foot in contact"):
        oracle.check(q, G0, [0, 0, 0, 0])
    with pytest.raises(ValueError, match=r"contacts: expected shape \(4,\) or \(N, 4\)"):
        oracle.check(q, G0, [1, 1, 1])
    with pytest.raises(ValueError, match="check takes one state"):
        oracle.check(np.tile(q, (2, 1)), G0, ALL)
    with pytest.raises(ValueError, match="batch sizes differ"):
        oracle.check_batch(np.tile(q, (3, 1)), np.tile(G0, (2, 1)), ALL)
    with pytest.raises(ValueError, match="contacts: state 1 has no foot"):
        oracle.check_batch(np.tile(q, (2, 1)), G0, [[1, 1, 1, 1], [0, 0, 0, 0]])
    with pytest.raises(ValueError, match="com: expected shape"):
        oracle.check(q, G0, ALL, com=[0, 0])


def test_label_only_path_gives_the_same_labels(oracle, robot):
    q, g, contacts = random_static_states(robot, 300, seed=18)
    full = oracle.check_batch(q, g, contacts)
    fast = oracle.check_batch(q, g, contacts, forces=False)
    np.testing.assert_array_equal(fast["stable"], full["stable"])
    np.testing.assert_array_equal(fast["depth"], full["depth"])
    assert np.all(fast["forces"] == 0) and np.isnan(fast["violation"][~fast["stable"]]).all()


def test_label_alone_single_and_batch(oracle, robot):
    """label(), check(forces=False) and check_batch(depth=False) give the full check's labels; the label alone
    skips the LP where the balance-only forces already hold (depth NaN there, never for an unstable state)."""
    q, g, contacts = random_static_states(robot, 400, seed=23)
    full = oracle.check_batch(q, g, contacts)
    alone = oracle.check_batch(q, g, contacts, forces=False, depth=False)
    np.testing.assert_array_equal(alone["stable"], full["stable"])
    skipped = np.isnan(alone["depth"])
    assert 0 < skipped.sum() < full["stable"].sum() and alone["stable"][skipped].all()
    np.testing.assert_array_equal(alone["depth"][~skipped], full["depth"][~skipped])
    singles = [oracle.label(q[i], g[i], contacts[i]) for i in range(len(q))]
    assert all(type(v) is bool for v in singles)
    np.testing.assert_array_equal(singles, full["stable"])
    for i in range(0, len(q), 40):
        one = oracle.check(q[i], g[i], contacts[i], forces=False)
        assert one["stable"] == full["stable"][i] and one["depth"] == full["depth"][i]
    with pytest.raises(ValueError, match="label takes one state"):
        oracle.label(q[:2], g[:2], contacts[:2])


@pytest.mark.slow
def test_unstable_forces_solve_the_l1_slack_qp(anymal_b):
    """The unstable states' forces (the slack QP with its slacks eliminated, solved by an active-set method on
    the nullspace coordinates) against the full slack QP over (lambda, s) solved by SciPy's trust-constr, on
    states of three and four contacts: the objective may not be beaten, and the forces agree."""
    from scipy.optimize import LinearConstraint, minimize

    pin = PinocchioReference(anymal_b.urdf_path, tuple(anymal_b.foot_names))
    oracle = latentctl.StabilityOracle(anymal_b)
    q, g, contacts = random_static_states(anymal_b, 120, seed=31)
    got = oracle.check_batch(q, g, contacts)
    w, eps = latentctl._core.VIOLATION_WEIGHT, latentctl._core.SLACK_REGULARISATION
    checked = 0
    for i in np.flatnonzero(~got["stable"])[:12]:
        feet, com, mass, J, G = reference_inputs(pin, q[i], g[i])
        lp = ref.build_lp(feet, contacts[i], com, mass, g[i], J, G, unilateral=False)
        A, b, Aeq, beq = lp["A_ub"], lp["b_ub"], lp["A_eq"], lp["b_eq"]
        nl, m = A.shape[1], A.shape[0]

        def f(z):
            return z[:nl] @ z[:nl] + w * z[nl:].sum() + eps * z[nl:] @ z[nl:]

        def grad(z):
            return np.r_[2 * z[:nl], w + 2 * eps * z[nl:]]

        x = got["forces"][i][contacts[i]].ravel()
        z0 = np.r_[x, np.maximum(0.0, A @ x - b)]
        cons = [LinearConstraint(np.hstack([Aeq, np.zeros((len(beq), m))]), beq, beq),
                LinearConstraint(np.hstack([A, -np.eye(m)]), -np.inf, b),
                LinearConstraint(np.hstack([np.zeros((m, nl)), np.eye(m)]), 0.0, np.inf)]
        res = minimize(f, z0 + 0.5, jac=grad, hess=lambda z: np.diag(np.r_[np.full(nl, 2.0), np.full(m, 2 * eps)]),
                       constraints=cons, method="trust-constr", options={"gtol": 1e-12, "xtol": 1e-14, "maxiter": 5000})
        assert f(z0) <= res.fun + 1e-7 * abs(res.fun)  # ours is optimal: SciPy finds nothing lower
        np.testing.assert_allclose(x, res.x[:nl], atol=1e-3)  # SciPy's interior point stops within ~1e-4 N
        checked += 1
    assert checked >= 8


def test_regression_state_that_crashed_the_qp(anymal_b):
    # A crouched actuation-preset state on which a numerically zero step length once corrupted the
    # active set (double free). It must be decided, with finite forces.
    q = [-0.1616785326005445, 1.3523629197424971, -1.7260732976273234, -0.14004615950387647, -0.7603485889745237,
         1.2909952651507164, 0.09892880071696497, 1.1779443045752316, -1.451967725143064, 0.09523086233346016,
         -0.6202259051827855, 1.3114481888461584]
    g = [0.11371887960004484, -0.6089242631761999, -9.790422833470362]
    r = latentctl.StabilityOracle(anymal_b, torque_limit=20.0).check(q, g, [False, True, True, True], margin=True)
    assert not r["stable"] and np.isfinite(r["forces"]).all() and r["violation"] > 0


def test_many_extreme_states_never_crash(anymal_b):
    # Wide joint spreads, steep tilts, tight and loose limits: every state gets a finite, decided result.
    q, g, contacts = random_static_states(anymal_b, 1500, seed=19, spread=0.8, max_tilt=0.6)
    for tau in (5.0, 20.0, 40.0):
        res = latentctl.StabilityOracle(anymal_b, torque_limit=tau).check_batch(q, g, contacts, margin=True)
        assert np.isfinite(res["forces"]).all() and np.isfinite(res["torques"]).all()
        assert np.all(np.isfinite(res["violation"]))
        assert (res["status"] == 0).mean() > 0.98


def test_unstable_forces_are_physically_sized(anymal_b):
    # Regression: the slack QP once returned "optimal" forces of 1e16 N on ~0.1 % of unstable swing states
    # (normal equations squared the conditioning of nearly dependent constraints). Forces of the least-
    # violating distribution stay of the order of the weight, and no worse than y = 0 on the objective.
    q, g, contacts = random_static_states(anymal_b, 4000, seed=20, three_contact_fraction=1.0)
    res = latentctl.StabilityOracle(anymal_b).check_batch(q, g, contacts)
    weight = anymal_b.total_mass * 9.81
    assert np.abs(res["forces"]).max() < 10 * weight  # measured: at most 3.6 weights (1079 N)
    assert (res["status"] == 0).mean() > 0.99
