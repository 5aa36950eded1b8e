"""Objects opened once at the edge (latentctl.workspace, latentctl.runs.open_workspace): the planners run on
states from anywhere, with no dataset or run on disk (a closed-loop walk opening its run once:
tests/planning/test_walk.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import latentctl
import latentctl.runs
from latentctl.data import Dataset
from latentctl.workspace import States, Workspace


@pytest.fixture
def nothing_on_disk(monkeypatch):
    """Opening a dataset or a run fails the test."""
    def refuse(*args, **kwargs):
        raise AssertionError("an algorithm opened a dataset or a run")

    monkeypatch.setattr(Dataset, "__init__", refuse)
    monkeypatch.setattr(latentctl.runs, "load_checkpoint", refuse)


def _in_memory(robot: latentctl.Robot, locomotion: bool) -> Workspace:
    from latentctl.models import ModelConfig, build_model

    torch.manual_seed(0)
    model = build_model(ModelConfig(input_dim=54 if locomotion else 51, locomotion=locomotion)).eval()
    return Workspace.in_memory(model, robot, latentctl.StabilityOracle(robot), step_length=0.12)


def test_stabilisation_on_in_memory_states(anymal_b, nothing_on_disk):
    """run_am on poses given as arrays: the strict trajectory starts at the true state, and contact-consistent
    decoding holds the contact feet rigid at every step while the oracle head climbs its own margin."""
    from latentctl.planning.stabilise import StabiliseConfig, run_am

    ws = _in_memory(anymal_b, locomotion=False)
    rng = np.random.default_rng(0)
    n = 6
    q = anymal_b.standing + rng.uniform(-0.1, 0.1, (n, 12))
    g = np.tile([0.0, 0.0, -9.81], (n, 1))
    contacts = np.ones((n, 4), dtype=bool)
    contacts[np.arange(n), rng.integers(0, 4, n)] = False
    states = States.from_poses(ws, q, g, contacts)
    np.testing.assert_array_equal(states.x[:, :12], q.astype(np.float32))
    res = run_am(ws.model, ws.robot, ws.oracle, states, StabiliseConfig(episodes=n, steps=8, head="oracle"))
    assert res.x.shape == (n, 9, 51) and res.meta["head"] == "oracle"
    np.testing.assert_array_equal(res.x[:, 0], states.x.astype(np.float64))
    for e in range(n):
        feet = anymal_b.foot_positions(res.x[e, 1:, :12])[:, contacts[e]]            # (T, k, 3)
        d = np.linalg.norm(feet[:, :, None] - feet[:, None, :], axis=-1)
        np.testing.assert_allclose(d, np.broadcast_to(d[0], d.shape), atol=1e-6)     # rigid: no slip
    with pytest.raises(ValueError, match="states: contacts of shape"):
        States(states.x, states.q, states.g_b, states.contacts[:2], states.stance, states.index)
    with pytest.raises(ValueError, match="NaN"):
        States(states.x, np.full_like(states.q, np.nan), states.g_b, states.contacts, states.stance, states.index)


def test_a_walk_window_in_memory(anymal_b, nothing_on_disk):
    """One window of the walk's optimisation from an in-memory locomotion model: the latents of the window and
    finite losses at every step; the contact-consistent decoding keeps the three held feet where they are."""
    from latentctl.constants import G_WORLD
    from latentctl.planning.walk.contacts import Anchor
    from latentctl.planning.walk.plan import WalkConfig, plan_walk
    from latentctl.planning.walk.planner import WalkProblem, locomotion_model, optimise_window, standing_state

    ws = _in_memory(anymal_b, locomotion=True)
    config = WalkConfig(cycles=1, horizon=40, iterations=3).for_robot(anymal_b)
    model = locomotion_model(ws)
    x_stand = torch.as_tensor(standing_state(ws), dtype=torch.float32)
    with torch.no_grad():
        z0 = model.encode(x_stand[None])[0][0]
    problem = WalkProblem(model, anymal_b, x_stand, z0, config, ws.oracle)
    plans = plan_walk(config, ws.step_length)
    assert len(plans) == 8 and plans[0].lift_off and not plans[1].lift_off
    anchor = Anchor(anymal_b.foot_positions(anymal_b.standing), G_WORLD.copy(), np.repeat(anymal_b.standing[None], 2, 0))
    v, forward, history = optimise_window(problem, plans[0], z0[None].repeat(2, 1), anchor)
    assert v.shape == (40, 64)
    assert history and all(len(h) == 4 and np.isfinite(h).all() for h in history.values())
    with torch.no_grad():
        q = forward(v)["q"][2:].double().numpy()
    held = plans[0].contacts.all(axis=0)          # the feet held through the whole window
    feet = anymal_b.foot_positions(q)[:, held]
    d = np.linalg.norm(feet[:, :, None] - feet[:, None, :], axis=-1)
    np.testing.assert_allclose(d, np.broadcast_to(d[0], d.shape), atol=1e-6)


def test_an_input_classifier_is_refused_by_the_walk(anymal_b):
    from latentctl.models import ModelConfig, build_model
    from latentctl.planning.walk.planner import locomotion_model

    model = build_model(ModelConfig(kind="input", input_dim=54, locomotion=True))
    ws = Workspace.in_memory(model, anymal_b, latentctl.StabilityOracle(anymal_b))
    with pytest.raises(ValueError, match="walking needs a latent model"):
        locomotion_model(ws)
    with pytest.raises(ValueError, match="expects x of width 51"):
        Workspace.in_memory(build_model(ModelConfig(input_dim=51, locomotion=True)), anymal_b, ws.oracle)
