"""Activation maximisation and the physical judge of stabilisation trajectories."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import latentctl
from latentctl.planning.am import AMTerm, activation_maximisation
from latentctl.judge.physics import Trajectories, judge, summarise, wilson_interval

G0 = np.array([0.0, 0.0, -9.81])


def test_wilson_interval_known_values():
    np.testing.assert_allclose(wilson_interval(5, 10), (0.2366, 0.7634), atol=1e-4)
    np.testing.assert_allclose(wilson_interval(0, 10), (0.0, 0.2775), atol=1e-4)
    np.testing.assert_allclose(wilson_interval(946, 1000), (0.9302, 0.9584), atol=1e-4)  # the paper's 94.6 %
    # the closed form latentctl used before SciPy's, to the last bit
    z = 1.959963984540054
    for k, n in ((0, 7), (3, 7), (7, 7), (778, 1000), (995, 1000)):
        p = k / n
        centre, half = (p + z * z / (2 * n)), z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        np.testing.assert_allclose(wilson_interval(k, n), np.array([centre - half, centre + half]) / (1 + z * z / n),
                                   rtol=0, atol=1e-15)


def test_am_descends_each_episode_separately():
    # Two quadratic bowls: each episode's variables go to their own minimum at their own rate.
    target = torch.tensor([[1.0, -2.0], [3.0, 0.5]])
    terms = [AMTerm("bowl", lambda v, out: ((v - target) ** 2).sum(1), 0.1)]
    res = activation_maximisation(torch.zeros(2, 2), lambda v: {}, terms, steps=100)
    assert res["variables"].shape == (101, 2, 2)
    np.testing.assert_allclose(res["variables"][-1].numpy(), target.numpy(), atol=1e-6)
    loss = res["loss_bowl"].numpy()
    assert np.all(np.diff(loss, axis=0) <= 1e-12)
    # Per-episode gradients: the step of episode 0 does not depend on episode 1.
    one = activation_maximisation(torch.zeros(1, 2), lambda v: {}, [AMTerm("b", lambda v, o: ((v - target[:1]) ** 2).sum(1), 0.1)], 5)
    np.testing.assert_allclose(one["variables"][-1, 0].numpy(), activation_maximisation(torch.zeros(2, 2), lambda v: {}, terms, 5)["variables"][-1, 0].numpy())


def test_am_max_step_bounds_each_episodes_step_and_skips_a_non_finite_gradient():
    target = torch.tensor([[100.0, 0.0], [0.3, 0.4]])
    terms = [AMTerm("bowl", lambda v, out: ((v - target) ** 2).sum(1), 0.1)]
    res = activation_maximisation(torch.zeros(2, 2), lambda v: {}, terms, steps=3, max_step=0.5)
    steps = torch.linalg.norm(torch.diff(res["variables"], dim=0), dim=2)
    np.testing.assert_allclose(steps[:, 0].numpy(), 0.5, rtol=1e-6)           # the far bowl: clipped
    np.testing.assert_allclose(res["variables"][1, 1].numpy(), (0.2 * target[1]).numpy(), rtol=1e-6)  # 0.1: free
    # episode 1's gradient is NaN (the square root of -1 and its derivative), episode 0's finite
    nan_at_one = [AMTerm("nan", lambda v, out: (v ** 2).sum(1) - v[:, 0]
                         + torch.sqrt(v[:, 1] + torch.tensor([1.0, -1.0])), 0.1)]
    res = activation_maximisation(torch.zeros(2, 2), lambda v: {}, nan_at_one, steps=2, max_step=1.0)
    assert torch.isfinite(res["variables"]).all() and torch.equal(res["variables"][-1, 1], torch.zeros(2))
    assert res["variables"][-1, 0, 0] > 0


def test_am_stops_at_its_deadline_with_the_steps_it_took(monkeypatch):
    """A deadline already passed: the first forward is recorded and the variables stay at v0. One reached
    mid-descent (a clock that ticks once per reading, so each step takes 1 s) stops before the step that
    would end past it, with a history as long as the steps taken + 1 and the variables those steps reached."""
    import time

    from latentctl.planning import am

    terms = [AMTerm("bowl", lambda v, out: (v ** 2).sum(1), 0.1)]   # one step: v <- 0.8 v
    v0 = torch.ones(1, 3)
    res = activation_maximisation(v0, lambda v: {}, terms, steps=50, history="sums", deadline=time.perf_counter())
    assert res["loss_bowl"].shape == (1,) and torch.equal(res["variables"][0], v0)
    ticks = iter(range(1, 1000))
    monkeypatch.setattr(am.time, "perf_counter", lambda: float(next(ticks)))
    res = activation_maximisation(v0, lambda v: {}, terms, steps=50, history="sums", deadline=5.0)
    # the clock reads 1 at the start, then 2, 3, 4 at t = 0, 1, 2: at t = 2 the next step would end at 5
    assert res["loss_bowl"].shape == (3,)
    np.testing.assert_allclose(res["variables"][0].numpy(), 0.8 ** 2 * np.ones((1, 3)), rtol=1e-6)
    untimed = activation_maximisation(v0, lambda v: {}, terms, steps=2, history="sums")
    torch.testing.assert_close(untimed["variables"], res["variables"])


def test_am_keep_best_ends_a_diverging_descent_at_its_lowest_loss():
    """v <- v - 0.1 grad (v^2 + 4 v^4): from v0 = 0.3 each step shrinks v; from 2 the quartic's curvature
    makes the step overshoot and grow (2 -> -11.2 -> 2239 ...) until the loss overflows. keep_best stops at the
    first loss over DIVERGED times the lowest and returns the iterate of the lowest loss (here v0); on a
    converging descent it returns what the plain one does."""
    from latentctl.planning.am import DIVERGED

    terms = [AMTerm("bowl", lambda v, out: (v ** 2 + 4 * v ** 4).sum(1), 0.1)]
    plain = activation_maximisation(torch.full((1, 1), 2.0), lambda v: {}, terms, steps=20, history="sums")
    assert not torch.isfinite(plain["variables"]).all()
    best = activation_maximisation(torch.full((1, 1), 2.0), lambda v: {}, terms, steps=20, history="sums",
                                   keep_best=True)
    assert best["variables"].item() == 2.0
    loss = best["loss_bowl"]
    assert len(loss) == 2 and loss[-1] > DIVERGED * loss[0]    # stopped at the first diverged iterate
    small = [activation_maximisation(torch.full((1, 1), 0.3), lambda v: {}, terms, steps=20, history="sums",
                                     keep_best=k) for k in (False, True)]
    torch.testing.assert_close(small[1]["variables"], small[0]["variables"], rtol=0, atol=0)
    # a loss below zero (the same bowl lowered by 5) converges alike: divergence is measured from the lowest
    lowered = [AMTerm("bowl", lambda v, out: (v ** 2 + 4 * v ** 4 - 5.0).sum(1), 0.1)]
    below = activation_maximisation(torch.full((1, 1), 0.3), lambda v: {}, lowered, steps=20, history="sums",
                                    keep_best=True)
    assert len(below["loss_bowl"]) == 21
    torch.testing.assert_close(below["variables"], small[0]["variables"], rtol=0, atol=0)
    with pytest.raises(ValueError, match="history must be 'sums'"):
        activation_maximisation(torch.zeros(1, 1), lambda v: {}, terms, steps=2, keep_best=True)


@pytest.fixture(scope="module")
def standing_episode(anymal_b):
    """A trajectory that stays at a stable three-contact pose (RF lifted, CoM shifted into the triangle)."""
    q = anymal_b.standing.copy()
    contacts = np.array([True, True, False, True])
    feet = anymal_b.foot_positions(q)
    # Move the base (all feet shift opposite) so the CoM sits inside the LF-LH-RH triangle.
    shift = np.array([0.05, 0.08, 0.0])
    q_shift, ok, _ = anymal_b.inverse_kinematics(feet - shift)
    assert ok.all()
    assert latentctl.support_margin(anymal_b, q_shift, G0, contacts) > 0.01
    return q_shift, contacts


def _traj(q_steps, contacts, g=G0):
    q = np.asarray(q_steps)[None]
    return Trajectories(q=q, g_b=np.broadcast_to(g, q.shape[:-1] + (3,)).copy(), contacts=contacts[None])


def test_a_still_stable_trajectory_passes(anymal_b, standing_episode):
    q, contacts = standing_episode
    v = judge(_traj([q] * 20, contacts), anymal_b, latentctl.StabilityOracle(anymal_b))
    for key in ("success", "feasible", "no_slip", "gravity_consistent", "oracle_final", "success_and_feasible"):
        assert v[key][0], key
    assert v["max_speed"][0] == 0


def test_joint_limit_violation_fails(anymal_b, standing_episode):
    q, contacts = standing_episode
    bad = q.copy()
    bad[0] = anymal_b.upper_limits[0] + 0.05  # LF HAA past its limit for one step
    steps = [q] * 5 + [bad] + [q] * 5
    v = judge(_traj(steps, contacts), anymal_b, reading="loose")
    assert not v["joint_limits_ok"][0] and not v["kinematic"][0] and not v["feasible"][0]


def test_speed_limit_and_first_step_jump(anymal_b, standing_episode):
    q, contacts = standing_episode
    q_ramp = [q + np.array([0.0, 0.0, 0.0, 0, 0, 0, 0.0, 0.08 * t, 0, 0, 0, 0]) for t in range(10)]  # RF (lifted) leg
    v = judge(_traj(q_ramp, contacts), anymal_b)
    assert v["max_speed"][0] == pytest.approx(0.08 * 200) and not v["dynamic"][0]  # 16 rad/s > 12
    # A jump only between the true state and the first decoded pose: strict fails it, loose does not see it.
    jump = [q + np.r_[np.zeros(7), 0.1, np.zeros(4)]] + [q] * 9
    assert not judge(_traj(jump, contacts), anymal_b)["dynamic"][0]
    assert judge(_traj(jump, contacts), anymal_b, reading="loose")["dynamic"][0]


def test_foot_slip_fails_the_strict_reading(anymal_b, standing_episode):
    q, contacts = standing_episode
    feet = anymal_b.foot_positions(q)
    feet[1, 0] += 0.02  # LH (a contact foot) slides 2 cm
    q_slid, ok, _ = anymal_b.inverse_kinematics(feet, q_seed=q)
    assert ok.all()
    steps = [q] * 5 + [q_slid] * 5
    strict, loose = judge(_traj(steps, contacts), anymal_b), judge(_traj(steps, contacts), anymal_b, reading="loose")
    assert not strict["no_slip"][0] and not strict["success"][0]
    assert strict["max_slip"][0] == pytest.approx(0.02, abs=2e-3)
    assert loose["success"][0]


def test_turning_gravity_instead_of_moving_fails(anymal_b, standing_episode):
    q, contacts = standing_episode
    tilt = 0.1  # 5.7 degrees between decoded g_b and the feet's plane normal
    g = 9.81 * np.array([np.sin(tilt), 0.0, -np.cos(tilt)])
    traj = Trajectories(q=np.array([[q] * 6]), g_b=np.array([[G0] * 3 + [g] * 3]), contacts=contacts[None])
    assert not judge(traj, anymal_b)["gravity_consistent"][0]


def test_support_polygon_failure(anymal_b):
    q = anymal_b.standing
    contacts = np.array([True, True, False, True])
    far = anymal_b.foot_positions(q)
    q_out, ok, _ = anymal_b.inverse_kinematics(far + np.array([0.1, 0.1, 0.0]))  # CoM pushed towards RF
    assert ok.all() and latentctl.support_margin(anymal_b, q_out, G0, contacts) < 0
    v = judge(_traj([q_out] * 4, contacts), anymal_b)
    assert not v["support_0"][0] and not v["success"][0]
    s = summarise(v)
    assert s["rates"]["success"]["rate"] == 0 and s["episodes"] == 1


Z_HEAD = {"head": "latent", "contact": "free"}  # the paper's head on z, contacts as decoded


@pytest.mark.parametrize("kind,kwargs", [("latent", dict(Z_HEAD, delta_decoding=False)), ("latent", dict(Z_HEAD, delta_decoding=True)),
                                         ("latent", dict(Z_HEAD, reencode=True, delta_decoding=False)),
                                         ("latent", dict(Z_HEAD, loss="hinge")), ("latent", dict(Z_HEAD, foot_weight=1e-3)),
                                         ("latent", {"head": "latent"}), ("latent", {}), ("latent", {"loss": "bce"}),
                                         ("latent", {"contact": "free"}), ("input", {"contact": "free"}), ("input", {})])
def test_stabilisation_raises_predicted_stability(tiny_runs, kind, kwargs):
    from latentctl.experiments.stabilise import StabiliseConfig, stabilise

    data, root = tiny_runs
    cfg = StabiliseConfig(episodes=30, steps=40, alpha=0.5 if kwargs.get("head") == "latent" or kind == "input" else 0.05,
                          split="train", **kwargs)
    res = stabilise(root / kind, data, cfg)
    p = res.p_stable
    assert p.shape == (30, 41) and res.x.shape[:2] == (30, 41)
    assert p[:, 0].mean() < 0.5  # unstable states, recognised as such
    assert p[:, -1].mean() > p[:, 0].mean() + 0.2  # the AM loss -log p falls
    np.testing.assert_array_equal(res.x[:, 0], res.x0)  # strict: starts at the true state
    if kind == "latent" and cfg.delta_decoding:
        np.testing.assert_allclose(res.x_first_decoded, res.x0, atol=1e-5)


def test_oracle_head_climbs_the_physics(tiny_runs):
    """Latent-AM on the oracle's own margin, with its exact gradient through the decoder: the feasible-region
    margin of the executed pose rises and the final poses are stable by the core, with nothing to fool."""
    from latentctl.planning.stabilise import StabiliseConfig, run_am
    from latentctl.layout import layout_slices
    from latentctl.runs import open_run, select_unstable

    dataset, root = tiny_runs
    opened = open_run(root / "latent", dataset)
    ws = opened.workspace()
    states = opened.states("train", select_unstable(dataset, "train", 20, 0))
    res = run_am(ws.model, ws.robot, ws.oracle, states, StabiliseConfig(episodes=20, steps=60, head="oracle",
                                                                         alpha=0.05, split="train"))
    assert res.meta["head"] == "oracle" and res.meta["config"]["loss"] == "margin"
    sl = layout_slices([tuple(b) for b in res.meta["x_layout"]])
    final = res.x[:, -1]
    oracle = dataset.oracle()
    stable = oracle.check_batch(final[:, sl["q"]], final[:, sl["g_b"]], res.contacts, forces=False)["stable"]
    assert stable.mean() >= 0.9
    assert (res.p_stable[:, -1] > 0.5).mean() >= 0.9 and res.p_stable[:, 0].mean() < 0.5
    with pytest.raises(ValueError, match="latent model"):
        run_am(open_run(root / "input", dataset).model, ws.robot, ws.oracle, states[:2],
               StabiliseConfig(episodes=2, steps=2, head="oracle"))


def test_stabilise_cli_and_table(tiny_runs, tmp_path, capsys):
    from latentctl.cli import main

    data, root = tiny_runs
    out = tmp_path / "res"
    args = ["stabilise", str(root / "latent"), "--data", str(data.path), "--out", str(out), "--episodes", "20",
            "--steps", "20", "--split", "train", "--alpha", "0.05", "--delta-decoding"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "| latent-AM (beta 0.3, pose head, delta decoding, contact-consistent, margin alpha 0.05) | strict |" in text
    assert "| latent-AM (beta 0.3, pose head, delta decoding, contact-consistent, margin alpha 0.05) | loose |" in text
    assert (out / "trajectories.npz").is_file() and (out / "results.json").is_file()
    assert main(["table", str(out)]) == 0
    assert main(["stabilise", str(root / "latent"), "--data", str(data.path), "--out", str(out), "--episodes", "100000"]) == 2
    assert "unstable states" in capsys.readouterr().err


def test_stabilisation_figures(tiny_runs, tmp_path):
    from latentctl.analysis.stabilisation import stabilisation_figures
    from latentctl.experiments.stabilise import StabiliseConfig, stabilise

    data, root = tiny_runs
    results = []
    for kind in ("latent", "input"):
        out = tmp_path / kind
        stabilise(root / kind, data, StabiliseConfig(episodes=10, steps=12, split="train"), out=out)
        results.append(out)
    paths = stabilisation_figures(results, tmp_path / "fig")
    assert [p.name for p in paths] == ["joint_velocity_acceleration.png", "latent_trajectory.png",
                                       "trajectory_snapshots.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)


def test_ablation_table(tiny_runs, tmp_path, monkeypatch):
    import dataclasses

    import latentctl.training.robustify as robustify_module
    from latentctl.experiments.ablations import ablate
    from latentctl.training import TrainConfig
    from latentctl.training.sweep import sweep

    # The derived runs' fits in 200 optimiser steps instead of min_steps' 2000 (three fine-tunings of the input
    # classifier were most of this test's time): ablate() has no knob for it besides mining_episodes, and what
    # is under test here is the table (its rows, the runs it derives once, its cache), not the fits
    # (tests/training/test_robustify.py). Each robustify() call is recorded.
    derived, robustify = [], robustify_module.robustify

    def short_fits(run, data, out, config, progress=True):
        derived.append(Path(out).name)
        return robustify(run, data, out, dataclasses.replace(config, min_steps=200), progress=progress)

    monkeypatch.setattr(robustify_module, "robustify", short_fits)
    data, _ = tiny_runs
    sweep(data.path, tmp_path / "sweep", betas=[0.3], forces=["star"], base=TrainConfig(epochs=2), progress=False)
    rows = ablate(tmp_path / "sweep", data.path, tmp_path / "abl", episodes=8, steps=6, mining_episodes=8)
    settings = [r["setting"] for r in rows]
    assert "beta 0.3, delta decoding, alpha 1e-2" in settings and "input-AM, alpha 0.001" in settings
    # the rows on robustified runs use them: each derived once (its pose head; oracle rounds)
    assert sorted(derived) == ["input-forces=star-rounds-project", "latent-beta=0.3-forces=star-pose"]
    assert {r["run"] for r in rows} >= set(derived)
    assert all(0 <= r["strict_success_and_feasible"] <= r["strict_success"] <= 1 for r in rows)
    assert (tmp_path / "abl" / "ablations.md").read_text().count("\n") == len(rows) + 4
    again = ablate(tmp_path / "sweep", data.path, tmp_path / "abl", episodes=8, steps=6, mining_episodes=8)  # cached
    assert again == rows and len(derived) == 2  # nothing derived again
