"""Dynamic feasibility (docs/oracle.md, "Dynamic feasibility"): labels, depths and forces of moving states
against an independent Pinocchio + HiGHS reference (tests/reference/dynamics.py) on every bundled robot, the
known answers (at rest bit for bit the static oracle; a base translation is the static oracle under g_b - a_b;
the friction threshold of a horizontal acceleration, pyramid and exact cone), the centroidal form against
Pinocchio's centroidal momentum rate, exact gradients against central differences, the acceleration region
against boundaries found one check at a time, and bad input refused by name.
(tools/dynamic_reference.py runs the reference comparison on 10,000 states per robot.)"""

from __future__ import annotations

import numpy as np
import pytest

import latentctl
from helpers import random_dynamic_states, random_static_states
from reference.dynamics import DynamicReference, build_dynamic_lp, dynamic_depth, dynamics_residual

ROBOTS = latentctl.available_robots()
G0 = np.array([0.0, 0.0, -9.81])
ALL = np.ones(4, dtype=bool)
N_REFERENCE = 400   # per robot (2,400 over the six); tools/dynamic_reference.py: 10,000 per robot


def _reference_depths(robot, oracle, q, g, contacts, v, a):
    """(depth (N,), the reference's generalised force (N, 6 + nq) and foot Jacobians (N, 4, 3, 6 + nq))."""
    ref = DynamicReference(robot.urdf_path, tuple(robot.foot_names))
    n = len(q)
    depth = np.empty(n)
    tau = np.empty((n, 6 + robot.nq))
    J = np.empty((n, 4, 3, 6 + robot.nq))
    for i in range(n):
        tau[i] = ref.generalised_force(q[i], v[i], a[i], g[i])
        J[i] = ref.foot_jacobians(q[i])
        lp = build_dynamic_lp(tau[i], J[i], contacts[i], g[i], oracle.friction, oracle.torque_limits, oracle.cone_edges)
        depth[i] = dynamic_depth(lp)
    return depth, tau, J


@pytest.mark.parametrize("name", ROBOTS)
def test_labels_depths_and_forces_match_the_reference(name):
    robot = latentctl.load_robot(name)
    oracle = latentctl.StabilityOracle(robot)
    q, g, contacts, v, a = random_dynamic_states(robot, N_REFERENCE, seed=3)
    got = oracle.check_batch(q, g, contacts, v=v, a=a)
    want, tau, J = _reference_depths(robot, oracle, q, g, contacts, v, a)
    clear = np.abs(want) > 1e-6
    assert clear.mean() > 0.99
    np.testing.assert_array_equal(got["stable"][clear], want[clear] > 0)
    assert 0.3 < got["stable"].mean() < 0.8           # both labels well represented
    finite = np.isfinite(want)
    np.testing.assert_allclose(got["depth"][finite], want[finite], atol=1e-6)
    # The forces and motor torques the oracle returns satisfy M a + h = S^T tau + sum J^T lambda.
    scale = np.maximum(1.0, np.abs(tau).max(axis=1))
    residual = np.array([dynamics_residual(tau[i], J[i], got["forces"][i], got["torques"][i]) for i in range(len(q))])
    assert np.all(residual <= 1e-8 * scale), residual.max()


def test_at_rest_it_is_the_static_oracle_bit_for_bit(robot):
    oracle = latentctl.StabilityOracle(robot)
    q, g, contacts = random_static_states(robot, 300, seed=5)
    zero = np.zeros(6 + robot.nq)
    for kw in (dict(), dict(gradient=True), dict(forces=False, depth=False), dict(margin=True)):
        static = oracle.check_batch(q, g, contacts, **kw)
        moving = oracle.check_batch(q, g, contacts, v=zero, a=zero, **kw)
        for key, value in static.items():
            np.testing.assert_array_equal(moving[key], value, err_msg=f"{key} with {kw}")
        if kw.get("gradient"):  # and the motion's own gradients exist
            assert moving["depth_grad_v"].shape == moving["depth_grad_a"].shape == (300, 6 + robot.nq)
    one = oracle.check(q[0], g[0], contacts[0], v=zero, a=zero, gradient=True)
    for key, value in oracle.check(q[0], g[0], contacts[0], gradient=True).items():
        np.testing.assert_array_equal(one[key], value)


def test_a_base_translation_is_the_static_oracle_under_shifted_gravity(robot):
    """v = 0, qdd = 0, wd = 0, base acceleration a_b: the static check under g_b - a_b with the normals kept at
    -g_b/|g_b| (200 states)."""
    oracle = latentctl.StabilityOracle(robot)
    q, g, contacts = random_static_states(robot, 200, seed=9)
    a_b = np.random.default_rng(9).uniform(-4, 4, (200, 3))
    a = np.zeros((200, 6 + robot.nq))
    a[:, :3] = a_b
    moving = oracle.check_batch(q, g, contacts, a=a)
    normals = np.repeat((-g / np.linalg.norm(g, axis=1, keepdims=True))[:, None], 4, axis=1)
    shifted = oracle.check_batch(q, g - a_b, contacts, normals=normals)
    np.testing.assert_array_equal(moving["stable"], shifted["stable"])
    np.testing.assert_allclose(moving["depth"], shifted["depth"], atol=1e-9)
    assert 0.2 < moving["stable"].mean() < 0.9


def _threshold(feasible, hi: float) -> float:
    """The largest s in [0, hi] with feasible(s) (feasible(0) holds, feasible(hi) not), by bisection."""
    lo = 0.0
    assert feasible(lo) and not feasible(hi)
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    return lo


@pytest.mark.parametrize("backend,cone,edges", [("lp", "pyramid", 4), ("lp", "pyramid", 8), ("ipopt", "exact", 4)])
def test_horizontal_acceleration_beyond_the_friction_limit_is_infeasible(anymal_b, backend, cone, edges):
    """Flat ground, four feet down, no torque limit: the CoM can accelerate horizontally up to mu g along a
    pyramid's edge and mu cos(pi/k) g along its face normal; the exact cone allows mu g (tan theta = mu) in
    every direction."""
    mu = 0.5
    oracle = latentctl.StabilityOracle(anymal_b, friction=mu, torque_limit=np.inf, cone_edges=edges, backend=backend,
                                       cone=cone)
    q = anymal_b.standing
    for angle in (0.0, np.pi / 4, 1.0):
        d = np.array([np.cos(angle), np.sin(angle), 0.0])
        limit = _threshold(lambda s: oracle.check(q, G0, ALL, com_acceleration=s * d)["stable"], 3 * mu * 9.81)
        if cone == "exact":
            expected = mu * 9.81
        else:  # the pyramid's support in direction d: mu g cos(pi/k) / cos(angle to the nearest face normal)
            deviation = (angle - np.pi / 4) % (2 * np.pi / edges) - np.pi / edges   # faces at pi/4 + pi/k + 2 pi j/k
            expected = mu * 9.81 * np.cos(np.pi / edges) / np.cos(deviation)
        if backend == "lp":
            assert limit == pytest.approx(expected, rel=1e-6), (angle, limit, expected)
        else:  # the Ipopt backend rounds the cone's apex by 0.01 N a foot (ipopt_backend.cpp): 4 feet, 0.04 N
            assert expected * (1 - 1e-6) <= limit <= expected + 0.04 / anymal_b.total_mass + 1e-5, (angle, limit)


def test_the_centroidal_form_matches_pinocchios_centroidal_momentum_rate(robot):
    ref = DynamicReference(robot.urdf_path, tuple(robot.foot_names))
    rng = np.random.default_rng(4)
    oracle = latentctl.StabilityOracle(robot)
    q, g, contacts = random_static_states(robot, 50, seed=4)
    cdd = rng.uniform(-3, 3, (50, 3))
    ldot = rng.uniform(-2, 2, (50, 3)) * robot.total_mass
    a = robot.centroidal_motion(q, cdd, ldot)
    zero = np.zeros(6 + robot.nq)
    for i in range(50):
        rate = ref.centroidal_rate(q[i], zero, a[i])
        np.testing.assert_allclose(rate[:3], robot.total_mass * cdd[i], atol=1e-9 * robot.total_mass)
        np.testing.assert_allclose(rate[3:], ldot[i], atol=1e-9 * robot.total_mass)
    assert np.all(a[:, 6:] == 0.0)
    by_centroidal = oracle.check_batch(q, g, contacts, com_acceleration=cdd, angular_momentum_rate=ldot)
    by_motion = oracle.check_batch(q, g, contacts, a=a)
    for key in ("stable", "depth", "forces", "torques"):
        np.testing.assert_array_equal(by_centroidal[key], by_motion[key])
    single = oracle.check(q[0], g[0], contacts[0], com_acceleration=cdd[0], angular_momentum_rate=ldot[0])
    assert single["depth"] == by_motion["depth"][0]


H = 1e-6
RTOL = 1e-5


def test_gradients_match_central_differences(anymal_b):
    """d depth / d (q, v, a) of 60 moving states against central differences (states with a kink inside the
    stencil, where forward and backward differences disagree, are left out and counted)."""
    robot = anymal_b
    oracle = latentctl.StabilityOracle(robot)
    n, nq, nv = 60, robot.nq, 6 + robot.nq
    q, g, contacts, v, a = random_dynamic_states(robot, n, seed=11)
    got = oracle.check_batch(q, g, contacts, v=v, a=a, forces=False, gradient=True)
    k = nq + 2 * nv
    Q, V, A = (np.repeat(x[:, None], 2 * k, axis=1) for x in (q, v, a))
    for j in range(k):
        for s, col in ((1.0, 2 * j), (-1.0, 2 * j + 1)):
            target, index = (Q, j) if j < nq else (V, j - nq) if j < nq + nv else (A, j - nq - nv)
            target[:, col, index] += s * H
    flat = oracle.check_batch(Q.reshape(-1, nq), np.repeat(g, 2 * k, axis=0), np.repeat(contacts, 2 * k, axis=0),
                              v=V.reshape(-1, nv), a=A.reshape(-1, nv), forces=False)["depth"].reshape(n, 2 * k)
    plus, minus = flat[:, 0::2], flat[:, 1::2]
    fd = (plus - minus) / (2 * H)
    centre = got["depth"][:, None]
    smooth = np.all(np.abs((plus - centre) - (centre - minus)) / H <= 1e-3 * np.abs(fd).max(axis=1, keepdims=True), axis=1)
    checked = smooth & ~got["depth_degenerate"] & np.isfinite(got["depth"])
    assert checked.mean() > 0.9, checked.mean()
    grad = np.concatenate([got["depth_grad_q"], got["depth_grad_v"], got["depth_grad_a"]], axis=1)
    error = np.abs(grad - fd).max(axis=1) / np.abs(fd).max(axis=1)
    assert np.all(error[checked] < RTOL), np.sort(error[checked])[-5:]
    # not vacuous: each block carries weight
    for block in ("depth_grad_q", "depth_grad_v", "depth_grad_a"):
        assert np.abs(got[block][checked]).max() > 1e-2, block
    # the single call agrees with the batch
    one = oracle.check(q[0], g[0], contacts[0], v=v[0], a=a[0], gradient=True)
    np.testing.assert_allclose(one["depth_grad_v"], got["depth_grad_v"][0], rtol=1e-12, atol=1e-12)


def test_rnea_derivatives_match_central_differences(robot):
    rng = np.random.default_rng(2)
    nv = 6 + robot.nq
    q = robot.standing + rng.uniform(-0.3, 0.3, robot.nq)
    v, a = rng.uniform(-2, 2, nv), rng.uniform(-10, 10, nv)
    tau, dq, dv, da = robot.rnea_derivatives(q, v, a, G0)
    np.testing.assert_allclose(tau, robot.rnea(q, v, a, G0), atol=1e-12 * np.abs(tau).max())
    h = 1e-6
    fq = np.stack([(robot.rnea(q + h * e, v, a, G0) - robot.rnea(q - h * e, v, a, G0)) / (2 * h) for e in np.eye(robot.nq)], 1)
    fv = np.stack([(robot.rnea(q, v + h * e, a, G0) - robot.rnea(q, v - h * e, a, G0)) / (2 * h) for e in np.eye(nv)], 1)
    scale = max(1.0, np.abs(fq).max())
    np.testing.assert_allclose(dq, fq, atol=1e-6 * scale)
    np.testing.assert_allclose(dv, fv, atol=1e-6 * max(1.0, np.abs(fv).max()))
    np.testing.assert_array_equal(da, robot.mass_matrix(q))


def _boundary_by_bisection(oracle, q, g, contacts, directions: np.ndarray, t1, t2, hi: float) -> np.ndarray:
    """Points of the acceleration region's boundary along rays from 0, each found by checking one
    acceleration at a time: (D, 2) in (t1, t2) coordinates [m/s^2]."""
    points = []
    for d in directions:
        dd = d[0] * t1 + d[1] * t2
        s = _threshold(lambda s: oracle.check(q, g, contacts, com_acceleration=s * dd)["stable"], hi)
        points.append(s * d)
    return np.array(points)


def _distance_to_boundary(poly: np.ndarray, p: np.ndarray) -> float:
    return abs(latentctl.signed_distance(poly, p))


@pytest.mark.parametrize("tilt,contacts", [(0.0, ALL), (0.2, ALL), (0.1, np.array([True, True, True, False]))])
def test_acceleration_region_matches_the_boundary_found_one_check_at_a_time(anymal_b, tilt, contacts):
    oracle = latentctl.StabilityOracle(anymal_b)
    g = 9.81 * np.array([np.sin(tilt), 0.0, -np.cos(tilt)])
    rng = np.random.default_rng(1)
    q = anymal_b.standing
    while oracle.check(q, g, contacts)["depth"] < 2.0:   # a state that stands at rest, with room to accelerate
        q = anymal_b.standing + rng.uniform(-0.2, 0.2, anymal_b.nq)
    region = oracle.acceleration_region(q, g, contacts, tolerance=1e-6)
    poly = region["vertices"]
    assert region["complete"] and len(poly) >= 3
    angles = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    rays = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    boundary = _boundary_by_bisection(oracle, q, g, contacts, rays, region["t1"], region["t2"], 40.0)
    # Hausdorff distance between the polygon and the true boundary: every bisected point lies on the polygon's
    # boundary, and every vertex on the bisected boundary (a convex region: its chords lie inside).
    to_poly = max(_distance_to_boundary(poly, p) for p in boundary)
    assert to_poly <= 1e-4, to_poly
    for vertex in poly:
        accel = vertex[0] * region["t1"] + vertex[1] * region["t2"]
        assert oracle.check(q, g, contacts, com_acceleration=accel)["depth"] >= -1e-6
        out = 1.0 + 1e-4 / np.linalg.norm(vertex)
        assert not oracle.check(q, g, contacts, com_acceleration=out * accel)["stable"]
    # the margin of a command is its signed distance, and a push F/m keeps it feasible iff it stays inside
    command = 0.3 * poly.mean(axis=0)
    accel = command[0] * region["t1"] + command[1] * region["t2"]
    at = oracle.acceleration_region(q, g, contacts, com_acceleration=accel, tolerance=1e-6)
    assert at["margin"] == pytest.approx(latentctl.signed_distance(poly, command), abs=1e-4)
    np.testing.assert_allclose(at["com_acceleration"], command, atol=1e-12)


def test_bad_motion_input_is_refused_by_name(anymal_b):
    oracle = latentctl.StabilityOracle(anymal_b)
    q, nv = anymal_b.standing, 6 + anymal_b.nq
    with pytest.raises(ValueError, match="v: expected shape"):
        oracle.check(q, G0, ALL, v=np.zeros(12))
    with pytest.raises(ValueError, match="a: contains NaN"):
        oracle.check(q, G0, ALL, a=np.full(nv, np.nan))
    with pytest.raises(ValueError, match="not both"):
        oracle.check(q, G0, ALL, v=np.zeros(nv), com_acceleration=np.zeros(3))
    with pytest.raises(ValueError, match="com_acceleration: expected shape"):
        oracle.check_batch(np.tile(q, (3, 1)), G0, ALL, com_acceleration=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="a batch of 2 needs as many states"):
        oracle.check_batch(np.tile(q, (3, 1)), G0, ALL, v=np.zeros((2, nv)))
    with pytest.raises(ValueError, match="angular_momentum_rate: contains NaN"):
        anymal_b.centroidal_motion(q, np.zeros(3), np.array([np.inf, 0, 0]))


def test_batch_equals_single_calls(anymal_b):
    oracle = latentctl.StabilityOracle(anymal_b)
    q, g, contacts, v, a = random_dynamic_states(anymal_b, 20, seed=8)
    batch = oracle.check_batch(q, g, contacts, v=v, a=a, margin=True)
    for i in range(20):
        one = oracle.check(q[i], g[i], contacts[i], v=v[i], a=a[i], margin=True)
        for key in ("stable", "depth", "margin", "forces", "torques"):
            np.testing.assert_array_equal(one[key], batch[key][i])
    # one motion broadcast to every state
    shared = oracle.check_batch(q, g, contacts, v=v[0], a=a[0])
    assert shared["depth"][3] == oracle.check(q[3], g[3], contacts[3], v=v[0], a=a[0])["depth"]


@pytest.mark.parametrize("quantity", ["depth", "margin"])
def test_torch_op_backward_is_the_core_gradient_of_a_moving_state(anymal_b, quantity):
    """The autograd op with v and a: torch's own finite differences of the forward pass against its backward
    (with respect to q, v and a), and the values those of check_batch."""
    import torch

    from latentctl.planning.oracle_grad import oracle_quantity

    oracle = latentctl.StabilityOracle(anymal_b)
    q, g, contacts, v, a = random_dynamic_states(anymal_b, 40, seed=12, three_contact_fraction=0.0)
    probe = oracle.check_batch(q, g, contacts, v=v, a=a, margin=True, gradient=True)
    keep = np.flatnonzero(np.isfinite(probe["margin"]) & ~probe["depth_degenerate"] & ~probe["margin_degenerate"])[:5]
    q, g, contacts, v, a = q[keep], g[keep], contacts[keep], v[keep], a[keep]
    qt, vt, at = (torch.tensor(x, requires_grad=True) for x in (q, v, a))
    gt = torch.tensor(g)
    assert torch.autograd.gradcheck(lambda x, y, z: oracle_quantity(oracle, x, gt, contacts, quantity, v=y, a=z),
                                    (qt, vt, at), eps=1e-6, atol=1e-5 * (100.0 if quantity == "depth" else 1.0),
                                    rtol=1e-5)
    value = oracle_quantity(oracle, qt, gt, contacts, quantity, a=at)   # v absent: zero
    value.sum().backward()
    want = oracle.check_batch(q, g, contacts, a=a, margin=quantity == "margin", gradient=True)
    np.testing.assert_allclose(value.detach().numpy(), want[quantity], rtol=1e-12)
    np.testing.assert_allclose(at.grad.numpy(), want[f"{quantity}_grad_a"], rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="v: expected shape"):
        oracle_quantity(oracle, qt, gt, contacts, quantity, v=vt[:, :12])


def test_moving_states_on_uneven_ground_use_each_contacts_surface(anymal_b):
    """Per-contact normals and friction carry over: a base translation on tilted surfaces is the static check
    under g_b - a_b on the same surfaces, and the batch equals single calls."""
    oracle = latentctl.StabilityOracle(anymal_b)
    q, g, contacts = random_static_states(anymal_b, 100, seed=13)
    rng = np.random.default_rng(13)
    normals = rng.normal(size=(100, 4, 3)) * 0.3 + np.array([0.0, 0.0, 1.0])
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    friction = rng.uniform(0.3, 0.9, (100, 4))
    a = np.zeros((100, 6 + anymal_b.nq))
    a[:, :3] = rng.uniform(-3, 3, (100, 3))
    moving = oracle.check_batch(q, g, contacts, a=a, normals=normals, friction=friction)
    shifted = oracle.check_batch(q, g - a[:, :3], contacts, normals=normals, friction=friction)
    np.testing.assert_array_equal(moving["stable"], shifted["stable"])
    np.testing.assert_allclose(moving["depth"], shifted["depth"], atol=1e-9)
    one = oracle.check(q[7], g[7], contacts[7], a=a[7], normals=normals[7], friction=friction[7])
    assert one["depth"] == moving["depth"][7]
