"""Exact gradients of the depth and of the feasible-region margin (docs/oracle.md, "Gradients") against
central finite differences, a known answer (the support polygon's edge normal), the kinks a line search
finds, and the batch path."""

from __future__ import annotations

import numpy as np
import pytest

import latentctl
from helpers import random_static_states

H = 1e-6           # finite-difference step [rad, m/s^2, m]
RTOL = 1e-5        # the agreement, relative to the largest finite-difference component
N_DEPTH = 1000     # states per robot
N_MARGIN = 500     # states per robot (1000 over both): each needs a feasible region per stencil point


@pytest.fixture(scope="module")
def oracle(robot):
    return latentctl.StabilityOracle(robot)


def finite_differences(oracle, robot, q, g, contacts, key: str):
    """Central differences of `key` along q (nq), g_b (3) and the CoM (3) for N states: (N, nq + 6), and
    whether the forward and backward differences agree (no kink inside the stencil)."""
    n, nq = q.shape
    k = nq + 6
    com = robot.center_of_mass(q)
    Q = np.repeat(q[:, None], 2 * k, axis=1)
    G = np.repeat(g[:, None], 2 * k, axis=1)
    C = np.repeat(com[:, None], 2 * k, axis=1)
    for j in range(k):
        for s, col in ((1.0, 2 * j), (-1.0, 2 * j + 1)):
            if j < nq:
                Q[:, col, j] += s * H
            elif j < nq + 3:
                G[:, col, j - nq] += s * H
            else:
                C[:, col, j - nq - 3] += s * H
    flat = dict(q=Q.reshape(-1, nq), g=G.reshape(-1, 3), c=np.repeat(contacts, 2 * k, axis=0))
    # The CoM is an explicit input only for its own columns: check(com=...) one state at a time.
    values = np.empty((n, 2 * k))
    batch = oracle.check_batch(flat["q"], flat["g"], flat["c"], margin=key == "margin", forces=False)
    values[:] = batch[key].reshape(n, 2 * k)
    for i in range(n):
        for col in range(2 * (nq + 3), 2 * k):
            values[i, col] = oracle.check(Q[i, col], G[i, col], contacts[i], margin=key == "margin", com=C[i, col])[key]
    centre = oracle.check_batch(q, g, contacts, margin=key == "margin", forces=False)[key]
    plus, minus = values[:, 0::2], values[:, 1::2]
    with np.errstate(invalid="ignore"):  # -inf margins: no region, left out by the caller
        fd = (plus - minus) / (2 * H)
        one_sided = np.abs((plus - centre[:, None]) - (centre[:, None] - minus)) / H
        smooth = np.all(one_sided <= 1e-3 * (np.abs(fd).max(axis=1, keepdims=True) + 1e-9), axis=1)
    return fd, smooth


def cross2(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def analytic(result: dict, key: str) -> np.ndarray:
    return np.concatenate([result[f"{key}_grad_q"], result[f"{key}_grad_g"], result[f"{key}_grad_com"]], axis=-1)


@pytest.mark.parametrize("key,n", [("depth", N_DEPTH), ("margin", N_MARGIN)])
def test_gradients_match_finite_differences(oracle, robot, key, n):
    q, g, contacts = random_static_states(robot, n, seed=21)
    got = oracle.check_batch(q, g, contacts, margin=key == "margin", forces=False, gradient=True)
    finite = np.isfinite(got[key])
    fd, smooth = finite_differences(oracle, robot, q, g, contacts, key)
    # A kink inside the stencil (forward and backward differences disagree) makes the difference meaningless,
    # not the gradient wrong: those few states are left out, and counted.
    checked = finite & smooth & ~got[f"{key}_degenerate"]
    assert checked.mean() > 0.97, (checked.mean(), finite.mean(), smooth.mean())
    grad = analytic(got, key)
    with np.errstate(invalid="ignore"):
        error = np.abs(grad - fd).max(axis=1) / np.abs(fd).max(axis=1)
    assert np.all(error[checked] < RTOL), (np.sort(error[checked])[-5:], np.flatnonzero(checked & (error >= RTOL)))
    # Not a vacuous agreement: the gradients are large, and no block is all zero.
    assert np.median(np.abs(fd[checked]).max(axis=1)) > (1.0 if key == "depth" else 1e-2)
    for block in (slice(0, robot.nq), slice(robot.nq, robot.nq + 3), slice(robot.nq + 3, None)):
        assert np.abs(grad[checked, block]).max() > 0


def test_batch_and_single_calls_are_identical(oracle, robot):
    q, g, contacts = random_static_states(robot, 40, seed=5)
    batch = oracle.check_batch(q, g, contacts, margin=True, gradient=True)
    for i in range(40):
        one = oracle.check(q[i], g[i], contacts[i], margin=True, gradient=True)
        for key in ("depth", "margin"):
            for suffix in ("_grad_q", "_grad_g", "_grad_com", "_degenerate"):
                np.testing.assert_array_equal(batch[key + suffix][i], one[key + suffix])
    assert batch["depth_grad_q"].shape == (40, robot.nq) and batch["margin_grad_com"].shape == (40, 3)
    assert batch["depth_degenerate"].dtype == bool


def test_margin_gradient_of_the_support_polygon(anymal_b):
    """Flat ground, coplanar feet, huge mu and torque limits: the region is the support polygon, so the
    margin's CoM gradient is the inward normal of the nearest edge, in the base frame."""
    oracle = latentctl.StabilityOracle(anymal_b, friction=50.0, torque_limit=1e5)
    q = anymal_b.standing
    g = np.array([0.0, 0.0, -9.81])
    n, t1, t2 = latentctl.ground_frame(g)
    for contacts in ([1, 1, 1, 1], [1, 1, 0, 1], [0, 1, 1, 1]):
        contacts = np.array(contacts, dtype=bool)
        for shift in ([0.0, 0.0], [0.05, -0.02], [-0.04, 0.06]):
            com = anymal_b.center_of_mass(q) + shift[0] * t1 + shift[1] * t2
            r = oracle.check(q, g, contacts, margin=True, com=com, gradient=True)
            poly = latentctl.support_polygon(anymal_b, q, g, contacts)
            point = np.array([com @ t1, com @ t2])
            edges = [(poly[i], poly[(i + 1) % len(poly)]) for i in range(len(poly))]
            dist = [cross2(b - a, point - a) / np.linalg.norm(b - a) for a, b in edges]
            a, b = edges[int(np.argmin(dist))]
            inward = np.array([-(b - a)[1], (b - a)[0]]) / np.linalg.norm(b - a)
            assert r["margin"] == pytest.approx(min(dist), abs=2e-4)
            assert not r["margin_degenerate"]
            np.testing.assert_allclose(r["margin_grad_com"], inward[0] * t1 + inward[1] * t2, atol=1e-9)


def _kinks_along_a_line(oracle, robot, key: str, states: int = 12):
    """Kinks of `key` as the CoM moves along a line: located by bisection on a jump of the gradient."""
    q, g, contacts = random_static_states(robot, states, seed=11)
    direction = np.array([1.0, 0.3, 0.0]) / np.hypot(1.0, 0.3)
    found = []
    for i in range(states):
        def at(s):
            com = robot.center_of_mass(q[i]) + s * direction
            r = oracle.check(q[i], g[i], contacts[i], margin=True, com=com, gradient=True)
            return r[f"{key}_grad_com"], bool(r[f"{key}_degenerate"])
        steps = np.linspace(-0.15, 0.15, 31)
        grads = [at(s)[0] for s in steps]
        for k in range(len(steps) - 1):
            ga, gb = grads[k], grads[k + 1]
            if not (np.isfinite(ga).all() and np.isfinite(gb).all()):
                continue
            if np.linalg.norm(ga - gb) <= 1e-3 * np.linalg.norm(ga):
                continue
            lo, hi = steps[k], steps[k + 1]
            for _ in range(55):
                mid = 0.5 * (lo + hi)
                if np.linalg.norm(at(mid)[0] - ga) < np.linalg.norm(at(mid)[0] - gb):
                    lo = mid
                else:
                    hi = mid
            (g_lo, flag_lo), (g_hi, flag_hi) = at(lo), at(hi)
            if np.linalg.norm(g_lo - g_hi) > 1e-3 * np.linalg.norm(ga):  # a jump, not a smooth turn
                found.append(flag_lo or flag_hi)
    return found


@pytest.mark.parametrize("key", ["depth", "margin"])
def test_kinks_are_flagged(anymal_b, key):
    flags = _kinks_along_a_line(latentctl.StabilityOracle(anymal_b), anymal_b, key)
    assert len(flags) >= 5  # the line crosses changes of active set
    assert all(flags)


def test_no_gradient_where_there_is_no_depth_or_margin(anymal_b):
    oracle = latentctl.StabilityOracle(anymal_b)
    g = np.array([0.0, 0.0, -9.81])
    r = oracle.check(anymal_b.standing, g, [1, 1, 0, 0], gradient=True)  # two feet: no balance at this CoM
    assert r["depth"] == -np.inf and r["depth_degenerate"] and np.isnan(r["depth_grad_q"]).all()
    # A lifted leg whose joints cannot hold its own weight: no CoM position is feasible.
    weak = latentctl.StabilityOracle(anymal_b, torque_limit=0.1)
    r = weak.check(anymal_b.standing, g, [1, 1, 1, 0], margin=True, gradient=True)
    assert r["margin"] == -np.inf and r["margin_degenerate"] and np.isnan(r["margin_grad_com"]).all()
    plain = oracle.check(anymal_b.standing, g, [1, 1, 1, 1])
    assert "depth_grad_q" not in plain and "margin_grad_q" not in plain


def test_gradient_needs_the_lp_backend(anymal_b):
    oracle = latentctl.StabilityOracle(anymal_b, backend="ipopt")
    with pytest.raises(ValueError, match="lp backend"):
        oracle.check(anymal_b.standing, [0.0, 0.0, -9.81], [1, 1, 1, 1], gradient=True)
    with pytest.raises(ValueError, match="lp backend"):
        oracle.check_batch(anymal_b.standing[None], [0.0, 0.0, -9.81], [1, 1, 1, 1], gradient=True)


@pytest.mark.parametrize("quantity", ["depth", "margin"])
def test_torch_function_backward_is_the_core_gradient(anymal_b, quantity):
    import torch

    from latentctl.planning.oracle_grad import oracle_quantity

    oracle = latentctl.StabilityOracle(anymal_b)
    q, g, contacts = random_static_states(anymal_b, 6, seed=8)
    qt = torch.tensor(q, requires_grad=True)
    gt = torch.tensor(g, requires_grad=True)
    # torch's own finite differences of the forward pass against the backward pass
    assert torch.autograd.gradcheck(lambda a, b: oracle_quantity(oracle, a, b, contacts, quantity), (qt, gt),
                                    eps=1e-6, atol=1e-5 * (100.0 if quantity == "depth" else 1.0), rtol=1e-5)
    com = torch.tensor(anymal_b.center_of_mass(q), requires_grad=True)
    value = oracle_quantity(oracle, qt, gt, contacts, quantity, com=com)
    value.sum().backward()
    want = oracle.check_batch(q, g, contacts, margin=quantity == "margin", gradient=True)
    np.testing.assert_allclose(value.detach().numpy(), want[quantity], rtol=1e-12)
    np.testing.assert_allclose(com.grad.numpy(), want[f"{quantity}_grad_com"], rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="quantity"):
        oracle_quantity(oracle, qt, gt, contacts, "label")
