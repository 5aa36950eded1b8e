"""The motion head's features (latentctl.models.motion_head): the core's inverse dynamics as a torch function
passes gradcheck in q, v, a and g_b; the line moment is support_line's; the features are finite, scaled, and
differentiable; bad shapes are refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import latentctl
from latentctl.models.motion_head import MOTION_FEATURES, MotionHead
from latentctl.planning.dynamics import inverse_dynamics, motion_features
from latentctl.support_line import project_line_motion


def _states(robot, n=6, seed=0):
    rng = np.random.default_rng(seed)
    q = robot.standing + rng.uniform(-0.2, 0.2, (n, robot.nq))
    g = np.array([0.3, -0.2, -9.8]) + rng.normal(0, 0.2, (n, 3))
    v = rng.normal(0, 1, (n, 6 + robot.nq))
    a = rng.normal(0, 3, (n, 6 + robot.nq))
    contacts = np.array([[1, 0, 0, 1], [0, 1, 1, 0], [1, 1, 1, 1], [0, 1, 1, 1], [1, 0, 0, 1], [1, 1, 1, 0]],
                        dtype=bool)[np.arange(n) % 6]
    return q, g, v, a, contacts


def test_inverse_dynamics_is_the_core_rnea_and_passes_gradcheck():
    robot = latentctl.load_robot("anymal_b")
    q, g, v, a, _ = _states(robot, 3)
    t = [torch.tensor(x, dtype=torch.float64, requires_grad=True) for x in (q, v, a, g)]
    out = inverse_dynamics(robot, *t[:3], t[3])
    np.testing.assert_allclose(out.detach().numpy(), np.stack([robot.rnea(q[i], v[i], a[i], g[i]) for i in range(3)]),
                               rtol=1e-12, atol=1e-9)
    assert torch.autograd.gradcheck(lambda q_, v_, a_, g_: inverse_dynamics(robot, q_, v_, a_, g_), t,
                                    eps=1e-6, atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="inverse_dynamics"):
        inverse_dynamics(robot, t[0], t[1][:, :12], t[2], t[3])


def test_features_line_moment_matches_support_line_and_are_differentiable():
    robot = latentctl.load_robot("anymal_b")
    q, g, v, a, contacts = _states(robot)
    _, moment, force, _ = project_line_motion(robot, q, g, contacts, v, a)
    t = {k: torch.tensor(x, dtype=torch.float64, requires_grad=True) for k, x in (("q", q), ("g", g), ("v", v), ("a", a))}
    rho = 0.005
    f = motion_features(robot, 80.0, rho, t["q"], t["g"], t["v"], t["a"], torch.as_tensor(contacts))
    assert f.shape == (len(q), MOTION_FEATURES) and torch.isfinite(f).all()
    weight = robot.total_mass * 9.81
    np.testing.assert_allclose(f[:, -2].detach().numpy() * weight * 0.005, moment, rtol=1e-9, atol=1e-9)
    two = contacts.sum(axis=1) == 2
    excess = np.where(two, np.abs(moment) - rho * force, 0.0)
    np.testing.assert_allclose(f[:, -1].detach().numpy() * weight * 0.005, excess, rtol=1e-9, atol=1e-9)
    # the contact flags, and zero rows for feet off the ground, as the pose head's
    np.testing.assert_array_equal(f[:, 15:19].detach().numpy(), contacts.astype(float))
    head = MotionHead()
    logit = head(f.float())
    assert logit.shape == (len(q),)
    logit.sum().backward()
    assert all(torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0 for x in t.values())
