"""Walking by latent trajectory optimisation: the differentiable kinematics against finite differences, the
support-polygon distances against the core, the gait plan against the cycle of eight stances, the
locomotion loss falling on a tiny model, resuming, bad input, and the simulated walk's report."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
import torch

import latentctl
from latentctl.planning.kinematics import feet_and_com
from latentctl.experiments.walk import walk
from latentctl.sim.controllers import PDController
from latentctl.planning.walk.plan import WalkConfig, plan_window
from latentctl.planning.walk.terms import polygon_distances
from latentctl import gait


def test_feet_and_com_gradients_match_finite_differences(robot):
    rng = np.random.default_rng(3)
    q = torch.tensor(robot.standing + 0.2 * rng.standard_normal((4, robot.nq)), dtype=torch.float64, requires_grad=True)
    feet, com = feet_and_com(robot, q)
    np.testing.assert_allclose(feet.detach().numpy(), robot.foot_positions(q.detach().numpy()), atol=1e-12)
    np.testing.assert_allclose(com.detach().numpy(), robot.center_of_mass(q.detach().numpy()), atol=1e-12)
    assert torch.autograd.gradcheck(lambda q: feet_and_com(robot, q), (q,), eps=1e-6, atol=1e-6)
    with pytest.raises(ValueError, match=r"expected shape \(N, 12\)"):
        feet_and_com(robot, q[:, :5])


def test_polygon_distances_match_the_core_support_margin(anymal_b):
    rng = np.random.default_rng(5)
    n = 200
    q = anymal_b.standing + 0.15 * rng.standard_normal((n, 12))
    contacts = np.ones((n, 4), dtype=bool)
    lifted = rng.integers(-1, 4, n)
    contacts[np.arange(n)[lifted >= 0], lifted[lifted >= 0]] = False
    com = rng.uniform(-0.25, 0.25, (n, 3))
    g = np.tile([0.0, 0.0, -9.81], (n, 1))
    feet = anymal_b.foot_positions(q)
    d = polygon_distances(torch.as_tensor(com[:, :2]), torch.as_tensor(feet[:, :, :2]), torch.as_tensor(contacts))
    ours = d.min(dim=1).values.numpy()
    ref = np.array([latentctl.support_margin(anymal_b, q[i], g[i], contacts[i], com=com[i]) for i in range(n)])
    inside = ref > 0
    # inside, the nearest edge is the margin; outside, the distance to an edge line is at most the true one
    np.testing.assert_allclose(ours[inside], ref[inside], atol=1e-9)
    assert np.all(ours[~inside] < 0) and np.all(ours[~inside] >= ref[~inside] - 1e-9)


@pytest.mark.parametrize("start", [0, 1])   # a lift-off window and a touch-down window
def test_height_hold_brings_the_base_back_to_the_standing_height(anymal_b, start):
    """A window that starts with the base 1 cm low over its feet (the closed loop's measured robot, decoded as
    such throughout): with hold_height the contact-consistent plan starts there and ends at the standing
    height, smoothly across the contact switch; without it the base stays low."""
    from latentctl.planning.walk.contacts import Anchor
    from latentctl.planning.walk.projection import project_window

    standing = anymal_b.foot_positions(anymal_b.standing)
    reference = -standing[:, 2].mean()
    low = standing + [0.0, 0.0, 0.01]                  # feet 1 cm higher in the base frame: the base 1 cm low
    q_low, ok, _ = anymal_b.inverse_kinematics(low, anymal_b.standing)
    assert ok.all()
    H = 40
    q = torch.as_tensor(q_low)[None].repeat(H, 1)
    g = torch.tensor([[0.0, 0.0, -9.81]] * H, dtype=q.dtype)
    anchor = Anchor(low, np.array([0.0, 0.0, -9.81]), np.repeat(q_low[None], 2, 0))
    heights = {}
    for hold in (True, False):
        cfg = WalkConfig(horizon=H, hold_height=hold).for_robot(anymal_b)
        plan = plan_window(start, H, cfg, 0.12)
        q_c, _ = project_window(anymal_b, cfg, standing, q, g, plan, anchor)
        feet = anymal_b.foot_positions(q_c.double().numpy())
        heights[hold] = np.array([-feet[k, plan.contacts[k], 2].mean() for k in range(H)])
    np.testing.assert_allclose(heights[False], reference - 0.01, atol=1e-9)
    assert heights[True][-1] == pytest.approx(reference, abs=1e-9)
    assert heights[True][0] == pytest.approx(reference - 0.01, abs=1e-4)    # starts where the robot is
    assert np.all(np.diff(heights[True]) >= -1e-12) and np.diff(heights[True]).max() < 2 * 0.01 / H
    with pytest.raises(ValueError, match="hold_height needs"):
        WalkConfig(hold_height=True, swing_path="decoded")


def test_walk_defaults_scale_to_the_robot(anymal_b):
    """The robot-scaled fields left at None: exactly ANYmal B's values on ANYmal B; on A1 the margin scales with
    the support polygon's smaller extent, the clearance with the standing height and the support weight as the
    fourth inverse power of that extent. Values given are kept; an unresolved config is refused by the plan."""
    from latentctl.planning.walk.plan import ROBOT_SCALED
    from latentctl.robots import relative_size

    assert WalkConfig().support_margin is None and not WalkConfig().resolved
    b = WalkConfig().for_robot(anymal_b)
    assert (b.support_margin, b.support_weight, b.clearance) == (0.03, 3e4, 0.06) and b.resolved
    a1 = latentctl.load_robot("a1")
    size = relative_size(a1)
    s = min(size["x"], size["y"])
    a = WalkConfig().for_robot(a1)
    assert 0.4 < s < 0.6   # A1 is about half ANYmal B's size
    assert a.support_margin == pytest.approx(ROBOT_SCALED["support_margin"] * s, rel=1e-12)
    assert a.support_weight == pytest.approx(ROBOT_SCALED["support_weight"] / s ** 4, rel=1e-12)
    assert a.clearance == pytest.approx(ROBOT_SCALED["clearance"] * size["z"], rel=1e-12)
    assert WalkConfig(support_weight=1e5, clearance=0.05).for_robot(a1).support_weight == 1e5
    assert WalkConfig(clearance=0.05).for_robot(a1).clearance == 0.05
    with pytest.raises(ValueError, match="for_robot"):
        plan_window(0, 40, WalkConfig(horizon=40), 0.12)


def test_plan_follows_the_cycle_of_eight_stances(anymal_b):
    cfg = WalkConfig(horizon=40).for_robot(anymal_b)
    for start in range(gait.CRAWL.num_stances):
        p = plan_window(start, 40, cfg, 0.12)
        end = (start + 1) % 8
        assert p.end == end
        np.testing.assert_allclose(p.target[-1], gait.CRAWL.stance_label(end))
        np.testing.assert_allclose(p.target[0], 39 / 40 * gait.CRAWL.stance_label(start) + 1 / 40 * gait.CRAWL.stance_label(end))
        assert np.all(np.diff(p.target, axis=0) @ (gait.CRAWL.stance_label(end) - gait.CRAWL.stance_label(start)) > 0)  # ramps
        assert p.segments == [0, 19]  # r = t / 40 reaches 1/2 at the 20th new sample
        assert set(p.stance[:19]) == {start} and set(p.stance[19:]) == {end}
        swing = gait.CRAWL.swing_foot(start if gait.CRAWL.is_swing_stance(start) else end)
        assert p.swing_foot == swing
        for t in range(40):
            np.testing.assert_array_equal(p.contacts[t], gait.CRAWL.contacts(int(p.stance[t])))
        assert not p.support_feet[:, swing][:19].any()          # the triangle before lift-off and on three feet
        assert np.all(p.clearance[p.contacts[:, swing]] == 0) and p.clearance.max() == pytest.approx(cfg.clearance, rel=0.02)
        if not gait.CRAWL.is_swing_stance(start):
            assert p.support_weight[0] < 0.1 and p.support_weight[18] == 1.0   # CoM shifted before lift-off


@pytest.fixture(scope="module")
def loco_run(tiny_data, tmp_path_factory):
    from latentctl.training import TrainConfig, train

    data, root = tiny_data, tmp_path_factory.mktemp("walk")
    train(data, root / "loco", TrainConfig(epochs=30, patience=30, beta=0.3, locomotion=True), progress=False)
    train(data, root / "plain", TrainConfig(epochs=2, patience=2, beta=0.3, pose_head=False), progress=False)
    return data, root


SMALL = dict(cycles=1, horizon=16, iterations=30, alpha=1e-3)


def test_locomotion_loss_falls_and_stances_follow_the_cycle(loco_run):
    _, root = loco_run
    res = walk(root / "loco", WalkConfig(**SMALL), progress=False)
    T = 1 + 8 * 16
    assert res["q"].shape == (T, 12) and res["z"].shape == (T, 64) and res["feet"].shape == (T, 4, 3)
    np.testing.assert_allclose(res["q"][0], latentctl.load_robot("anymal_b").standing, atol=1e-6)  # starts standing
    for h in res["histories"]:
        total = sum(h[k] * w for k, w in [("smooth", 1.0), ("stability", 100.0), ("stance", 100.0)])
        assert total[-1] < total[0]
        assert h["stance"][-1] < h["stance"][0]
    planned = res["planned_stance"]
    assert [k for k, _ in itertools.groupby(planned.tolist())] == [0, 1, 2, 3, 4, 5, 6, 7, 0]
    np.testing.assert_array_equal(res["contacts"][1:], np.stack([gait.CRAWL.contacts(int(s)) for s in planned[1:]]))
    assert res["oracle_stable"].shape == (T,) and res["meta"]["summary"]["samples"] == T


@pytest.mark.parametrize("contact", ["free", "project"])
def test_oracle_term_raises_the_oracle_margin(loco_run, contact):
    """The optional term on the core's feasible-region margin of every planned pose (exact gradient): its loss
    falls in every window, and the planned poses end with a larger worst-case margin than without it."""
    _, root = loco_run
    base = dict(SMALL, contact=contact, lambda_stability=0.0, support_weight=0.0, swing_path="decoded")
    plain = walk(root / "loco", WalkConfig(**base), progress=False)
    held = walk(root / "loco", WalkConfig(**base, oracle_weight=3e4, oracle_margin=0.05), progress=False)
    for h in held["histories"]:
        assert h["oracle"][-1] <= h["oracle"][0]
    assert np.mean([h["oracle"][-1] < h["oracle"][0] for h in held["histories"] if h["oracle"][0] > 0]) >= 0.5
    def shortfall(res):  # total distance [m] of the planned poses below the threshold
        m = res["oracle_margin"][np.isfinite(res["oracle_margin"])]
        return np.maximum(0.05 - m, 0.0).sum()

    assert shortfall(plain) > 0 and shortfall(held) < 0.5 * shortfall(plain)


def interrupt_after(windows: int, done_dir, partial_dir) -> None:
    """The partial file of a walk interrupted after `windows` windows, from the one of a finished walk."""
    saved = dict(np.load(done_dir / "windows.npz"))
    keep = {k: v for k, v in saved.items() if not (k[0] in "zh" and int(k[1:].split("_")[0]) >= windows)}
    keep["done"] = np.array(windows)
    partial_dir.mkdir()
    np.savez(partial_dir / "windows.npz", **keep)


def test_walk_resumes_to_the_same_trajectory(loco_run, tmp_path):
    _, root = loco_run
    cfg = WalkConfig(**SMALL)
    full = walk(root / "loco", cfg, out=tmp_path / "a", progress=False)
    interrupt_after(3, tmp_path / "a", tmp_path / "b")
    resumed = walk(root / "loco", cfg, out=tmp_path / "b", progress=False)
    np.testing.assert_array_equal(resumed["z"], full["z"])
    meta = json.loads((tmp_path / "b" / "walk.json").read_text())
    assert meta["config"]["cycles"] == 1 and meta["robot"] == "anymal_b" and meta["latentctl_version"]


def test_walk_refuses_wrong_models_and_config(loco_run):
    _, root = loco_run
    with pytest.raises(ValueError, match="locomotion variant"):
        walk(root / "plain", WalkConfig(**SMALL), progress=False)
    with pytest.raises(ValueError, match="shift_fraction"):
        WalkConfig(shift_fraction=0.9)
    with pytest.raises(ValueError, match="support_weight must be finite"):
        WalkConfig(support_weight=float("nan"))


def test_walk_and_simulate_from_the_command_line(loco_run, tmp_path, capsys):
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.cli import main

    _, root = loco_run
    out = tmp_path / "walk"
    assert main(["walk", str(root / "loco"), "--out", str(out), "--cycles", "1", "--horizon", "16",
                 "--iterations", "10", "--quiet"]) == 0
    assert "latentctl simulate" in capsys.readouterr().out
    assert main(["simulate", str(out), "--no-render"]) == 0
    assert "| contacts as planned (all four feet / per foot) |" in capsys.readouterr().out
    report = json.loads((out / "simulation.json").read_text())
    m = report["metrics"]
    for key in ("forward_distance_m", "contact_agreement_all_feet", "slip_per_contact_phase_m", "tracking_error_rad",
                "planned_poses_stable_by_oracle", "fell"):
        assert key in m
    assert 0.0 <= m["contact_agreement_all_feet"] <= 1.0 and report["friction"] == 0.5
    for name in ("joints.png", "stances.png", "base.png"):
        assert (out / name).stat().st_size > 1000
    assert report["tracking"]["controller"] == "balance" and report["tracking"]["kp"] == 300.0   # the default
    assert main(["simulate", str(out), "--no-render", "--com-kp", "40"]) == 0
    assert "balance controller (CoM 40/10" in capsys.readouterr().out
    report = json.loads((out / "simulation.json").read_text())
    assert report["tracking"]["controller"] == "balance" and report["tracking"]["com_kp"] == 40.0
    assert main(["simulate", str(out), "--no-render", "--controller", "pd"]) == 0
    assert json.loads((out / "simulation.json").read_text())["tracking"]["controller"] == "pd"
    with pytest.raises(SystemExit) as bad:
        main(["simulate", str(out), "--controller", "mpc"])
    assert bad.value.code == 2 and "invalid choice" in capsys.readouterr().err
    assert main(["simulate", str(tmp_path)]) == 2
    assert "not a walk directory" in capsys.readouterr().err


def test_rendered_gif(anymal_b, tmp_path):
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.sim import Simulation
    from latentctl.experiments.walk_sim import RenderingUnavailable, render_gif

    sim = Simulation(anymal_b)
    res = sim.run(np.tile(anymal_b.standing, (40, 1)), PDController(), settle=0.1)
    try:
        path = render_gif(sim, res, tmp_path / "stand.gif", fps=20, speedup=1.0)
    except RenderingUnavailable as exc:  # scripts/setup.sh installs Mesa's EGL; without it, no context
        pytest.skip(f"no OpenGL context for offscreen rendering (install libegl1 libegl-mesa0): {exc}")
    from PIL import Image

    with Image.open(path) as im:
        assert im.n_frames == 4 and im.size == (320, 240)
    part = render_gif(sim, res, tmp_path / "part.gif", fps=20, speedup=1.0, seconds=(0.1, 0.2))
    with Image.open(part) as im:
        assert im.n_frames == 2                                       # samples 20 and 30 of 0..39
    with pytest.raises(ValueError, match="no simulated sample"):
        render_gif(sim, res, tmp_path / "none.gif", seconds=(5.0, 6.0))


def test_planned_slip_is_zero_for_rigid_motion_only(anymal_b):
    from latentctl.planning.walk.contacts import planned_slip

    T = 50
    feet = np.repeat(anymal_b.foot_positions(anymal_b.standing)[None], T, 0)
    feet = feet - np.linspace(0, 0.05, T)[:, None, None] * np.array([1.0, 0.3, 0.1])  # the base translates
    contacts = np.ones((T, 4), dtype=bool)
    contacts[20:30, 2] = False
    feet[20:30, 2, 0] += 0.01 * np.arange(10)                                           # RF swings: not slip
    np.testing.assert_allclose(planned_slip(feet, contacts), 0.0, atol=1e-12)
    feet[35:, 1, 0] += 0.002                                                            # LH slides 2 mm
    slip = planned_slip(feet, contacts)
    assert slip[34, 1] == pytest.approx(0.002, rel=1e-6) and slip[:34].max() < 1e-12
    assert slip[34, [0, 2, 3]] == pytest.approx(0.002 / 3, rel=1e-6)  # each other foot against a mean with LH


def test_contact_projection_holds_the_feet_and_keeps_the_swing(loco_run):
    from latentctl.planning.walk.contacts import contact_phases, planned_slip, project_contacts

    _, root = loco_run
    res = walk(root / "loco", WalkConfig(**SMALL, contact="free"), progress=False)
    robot = latentctl.load_robot("anymal_b")
    q, contacts = res["q_decoded"], res["contacts"]
    q_proj, info = project_contacts(robot, q, contacts, clearance=0.04)
    assert info["max_ik_residual_m"] < 1e-8
    feet = robot.foot_positions(q_proj)
    assert planned_slip(robot.foot_positions(q), contacts).max() > 1e-4    # the decoded plan slides
    np.testing.assert_allclose(planned_slip(feet, contacts), 0.0, atol=1e-7)
    for t in range(len(q)):                                                 # held feet on one level ground
        z = feet[t, contacts[t], 2]
        np.testing.assert_allclose(z, z[0], atol=1e-8)
    for f, a, b in contact_phases(contacts, value=False):                   # swing: lifted, lands on the ground
        ground = feet[a:b][:, contacts[a]][:, :, 2].mean(1)
        u = (np.arange(a, b) - a + 1) / (b - a + 1)
        assert np.all(feet[a:b, f, 2] - ground >= 0.04 * np.sin(np.pi * u) - 1e-8)
    projected = walk(root / "loco", WalkConfig(**SMALL, contact="free", contact_projection=True, clearance=0.04), progress=False)
    np.testing.assert_allclose(projected["q"], q_proj, atol=1e-12)
    assert projected["meta"]["summary"]["planned_slip_per_contact_phase_m"]["max"] < 1e-6


def test_contact_consistent_walk_holds_the_feet_by_construction(loco_run, tmp_path):
    """contact 'project': held feet rigid (level base: fixed in the base frame up to the base's translation),
    landing feet on the ground, gravity unchanged, every window continuous, and a resumed walk identical."""
    from latentctl.planning.walk.contacts import contact_phases, planned_slip

    _, root = loco_run
    cfg = WalkConfig(**SMALL, contact="project", swing_path="decoded", support_weight=3e4, swing_weight=3e4)
    res = walk(root / "loco", cfg, out=tmp_path / "a", progress=False)
    feet, contacts = res["feet"], res["contacts"]
    robot = latentctl.load_robot("anymal_b")
    assert planned_slip(robot.foot_positions(res["q_decoded"]), contacts).max() > 1e-4   # the decoded plan slides
    assert planned_slip(feet, contacts).max() < 1e-7                                     # this one does not
    assert res["meta"]["summary"]["planned_slip_per_contact_phase_m"]["max"] < 1e-6
    for t in range(len(feet)):                                             # held feet on one level ground
        z = feet[t, contacts[t], 2]
        np.testing.assert_allclose(z, z[0], atol=1e-8)
    np.testing.assert_allclose(res["g_b"], np.tile([0.0, 0.0, -9.81], (len(feet), 1)), atol=1e-12)
    for f, a, b in contact_phases(contacts, value=False):                  # a foot lands on the ground
        if b < len(feet):
            ground = feet[b - 1, contacts[b - 1], 2].mean()
            assert abs(feet[b - 1, f, 2] - ground) < 1e-7
    step = np.abs(np.diff(res["q"], axis=0)).max(1)
    decoded_step = np.abs(np.diff(res["q_decoded"], axis=0)).max(1)
    assert step.max() < 3 * decoded_step.max() + 0.05                    # no jump at switches or windows
    # an interruption after window 3 resumes (the projection of the finished windows replayed) to the same walk
    interrupt_after(3, tmp_path / "a", tmp_path / "b")
    resumed = walk(root / "loco", cfg, out=tmp_path / "b", progress=False)
    np.testing.assert_array_equal(resumed["q"], res["q"])
    with pytest.raises(ValueError, match="contact must be"):
        WalkConfig(contact="glue")
    with pytest.raises(ValueError, match="drop contact_projection"):
        WalkConfig(contact="project", contact_projection=True)


def test_step_path_lands_half_a_step_ahead_and_joins_across_windows(anymal_b):
    """The stepped swing ends L/2 ahead of the other feet's mean (each foot from its standing place), peaks
    at the clearance mid-swing, and the touch-down window's path, started from where the lift-off window left
    the foot, is the same path."""
    from latentctl.planning.walk.projection import step_path

    stand = anymal_b.foot_positions(anymal_b.standing)
    feet = stand + np.array([[0.02, 0, 0], [-0.05, 0, 0], [0.01, 0, 0], [0.03, 0, 0]])   # LH (1) swings
    g = np.array([0.0, 0.0, -9.81])
    L, h = 0.12, 0.06
    whole = step_path(feet, g, 1, np.linspace(0, 1, 11), 0.0, L, h, stand)
    np.testing.assert_allclose(whole[0], feet[1], atol=1e-15)
    ahead = whole[-1] - stand[1] - (feet[[0, 2, 3]] - stand[[0, 2, 3]]).mean(0)
    np.testing.assert_allclose(ahead, [L / 2, 0, 0], atol=1e-12)
    np.testing.assert_allclose(whole[5, 2] - feet[1, 2], h, atol=1e-12)       # the peak, mid-swing
    mid = feet.copy()
    mid[1] = whole[5]
    np.testing.assert_allclose(step_path(mid, g, 1, np.linspace(0.5, 1, 6), 0.5, L, h, stand), whole[5:], atol=1e-12)


def test_stepped_swing_walk_holds_the_feet_and_steps_the_gait_length(loco_run):
    """swing_path 'step': held feet still, every landed foot L/2 ahead of the other three (each from its
    standing place), the swing foot as high as the clearance, and no joint jump where feet enter and leave
    the base's fit."""
    from latentctl.planning.walk.contacts import contact_phases, planned_slip

    _, root = loco_run
    L = 0.1
    cfg = WalkConfig(**SMALL, contact="project", support_weight=3e4, swing_path="step", step_length=L)
    res = walk(root / "loco", cfg, progress=False)
    feet, contacts = res["feet"], res["contacts"]
    robot = latentctl.load_robot("anymal_b")
    stand = robot.foot_positions(robot.standing)
    assert planned_slip(feet, contacts).max() < 1e-7
    landed = 0
    for f, a, b in contact_phases(contacts, value=False):
        others = [i for i in range(4) if i != f]
        if b < len(feet):        # touch-down at b: the gait's spacing, restored whatever the previous step was
            rel = (feet[b, f] - stand[f])[0] - (feet[b, others] - stand[others])[:, 0].mean()
            assert rel == pytest.approx(L / 2, abs=1e-6)
            landed += 1
        lift = feet[a:b, f, 2] - feet[a:b, others, 2].mean(1)
        assert lift.max() == pytest.approx(cfg.for_robot(robot).clearance, abs=1e-6)
    assert landed >= 3
    step = np.abs(np.diff(res["q"], axis=0)).max(1)
    decoded_step = np.abs(np.diff(res["q_decoded"], axis=0)).max(1)
    assert step.max() < 3 * decoded_step.max() + 0.05
    with pytest.raises(ValueError, match="swing_path must be"):
        WalkConfig(contact="project", swing_path="hop")
    with pytest.raises(ValueError, match="step_length must be positive"):
        WalkConfig(contact="project", swing_path="step", step_length=-0.1)


@pytest.mark.parametrize("start", ["encode", "plan"])
def test_closed_loop_walk_plans_from_the_measured_state_and_resumes(loco_run, tmp_path, start):
    """The first window is the open-loop walk's own (both start standing); later windows start from the
    simulated robot's measured state, so they differ from the open-loop plan; a rerun resumes from the saved
    windows and replays the same simulation bit for bit."""
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.experiments.closed_loop import closed_loop_walk
    from latentctl.sim.controllers import TrackingConfig

    _, root = loco_run
    cfg = WalkConfig(**{**SMALL, "iterations": 10})
    kw = dict(tracking=TrackingConfig(controller="balance"), start=start, render=False, figures=False, progress=False,
              planning_budget=0.0,   # no time limit: every window takes its 10 steps, on any machine
              warm_start="none")     # each window's descent from its context, as the open-loop walk's
    report = closed_loop_walk(root / "loco", cfg, tmp_path / "cl", **kw)
    loop = report["closed_loop"]
    n = loop["windows_planned"]
    assert n >= 2 and len(loop["planning_seconds"]) == n and report["tracking"]["controller"] == "balance"
    assert loop["descent_steps"] == [10] * n and loop["planning_budget_s"] is None
    assert loop["start"] == start
    plan, sim = np.load(tmp_path / "cl" / "walk.npz"), np.load(tmp_path / "cl" / "simulation.npz")
    assert plan["q"].shape == (1 + 16 * n, 12) and sim["q"].shape == plan["q"].shape
    assert json.loads((tmp_path / "cl" / "walk.json").read_text())["closed_loop"]["windows_planned"] == n
    open_loop = walk(root / "loco", cfg, progress=False)
    np.testing.assert_allclose(plan["q"][:17], open_loop["q"][:17], atol=1e-6)     # window 0: the same plan
    assert np.abs(plan["q"][17:33] - open_loop["q"][17:33]).max() > 1e-4          # window 1: from the robot
    if start == "encode":
        return  # the resume is the same code for both
    (tmp_path / "cl" / "simulation.json").unlink()
    again = closed_loop_walk(root / "loco", cfg, tmp_path / "cl", **kw)
    assert again["closed_loop"]["planning_seconds"] == loop["planning_seconds"]   # loaded, not re-planned
    np.testing.assert_array_equal(np.load(tmp_path / "cl" / "simulation.npz")["q"], sim["q"])


def test_closed_loop_planning_stops_at_its_budget(loco_run, tmp_path):
    """A budget too small for one step: every window's descent stops at its first step (the latents it
    starts from), and the report says so. Those are the nominal plan's (the default warm start): window 0
    starts where the nominal one does, and each later one moved by the difference of its context from the
    nominal's, which is zero when no window took a step. A negative budget is refused."""
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.experiments.closed_loop import closed_loop_walk

    _, root = loco_run
    cfg = WalkConfig(**{**SMALL, "cycles": 1, "iterations": 10})
    kw = dict(render=False, figures=False, progress=False)
    loop = closed_loop_walk(root / "loco", cfg, tmp_path / "cl", planning_budget=1e-9, **kw)["closed_loop"]
    n = loop["windows_planned"]
    assert n >= 1 and loop["descent_steps"] == [0] * n
    assert loop["planning_budget_s"] == pytest.approx(1e-9 * 16 / 200) and loop["window_seconds"] == 16 / 200
    assert loop["warm_start"] == "nominal" and loop["nominal_seconds"] > 0
    nominal = np.load(tmp_path / "cl" / "nominal" / "walk.npz")["z"]
    np.testing.assert_array_equal(np.load(tmp_path / "cl" / "walk.npz")["z"], nominal[: 1 + 16 * n])
    assert np.abs(nominal[1:17] - nominal[0]).max() > 1e-3    # a plan, not the standing latent repeated
    with pytest.raises(ValueError, match="planning_budget"):
        closed_loop_walk(root / "loco", cfg, tmp_path / "bad", planning_budget=-1.0, **kw)


def test_measured_gravity_is_the_imu_reading(anymal_b):
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.sim import Simulation
    from latentctl.experiments.closed_loop import measured_gravity

    sim = Simulation(anymal_b)
    sim.reset(anymal_b.standing)
    np.testing.assert_allclose(measured_gravity(sim), [0, 0, -9.81], atol=1e-12)
    sim.data.qpos[3:7] = [np.cos(0.1), np.sin(0.1), 0, 0]    # rolled by 0.2 rad about x
    import mujoco

    mujoco.mj_forward(sim.model, sim.data)
    np.testing.assert_allclose(measured_gravity(sim), [0, -9.81 * np.sin(0.2), -9.81 * np.cos(0.2)], atol=1e-12)


def test_the_measured_standing_state_encodes_and_decodes_back(loco_run):
    """The state a closed-loop window starts from: measured in the simulation (joint angles, IMU gravity),
    completed by kinematics and the oracle, it is the true standing state to within the PD sag; a window's
    decoding, re-anchored at it, starts there exactly."""
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.planning.walk.planner import WalkProblem, locomotion_model, standing_state
    from latentctl.runs import open_workspace
    from latentctl.sim import Simulation
    from latentctl.sim.controllers import PDController
    from latentctl.experiments.closed_loop import measured_gravity

    _, root = loco_run
    ws = open_workspace(root / "loco")
    model, robot, oracle = locomotion_model(ws), ws.robot, ws.oracle
    sim = Simulation(robot)
    res = sim.run(np.tile(robot.standing, (100, 1)), PDController())
    x_m = ws.state_x(res.q[-1], measured_gravity(sim), np.ones(4, dtype=bool))
    x_true = standing_state(ws)
    q_block = slice(0, robot.nq)
    np.testing.assert_allclose(x_m[q_block], x_true[q_block], atol=0.07)    # the PD sag under load (test_sim)
    g_block = slice(len(x_m) - 6, len(x_m) - 3)                            # g_b, then the CoM, last in x
    np.testing.assert_allclose(x_m[g_block], [0, 0, -9.81], atol=0.01)
    x_t = torch.as_tensor(x_m, dtype=torch.float32)
    with torch.no_grad():
        z_m = model.encode(x_t[None])[0][0]
        problem = WalkProblem(model, robot, x_t, z_m, WalkConfig(), oracle)
        np.testing.assert_allclose(problem.decode(z_m[None])[0].numpy(), x_m, atol=1e-5)
        raw = model.decode(z_m[None])[0].numpy()
    # the raw decoder's own error on it, which the re-anchoring removes: the tiny model's, stated loosely
    assert np.abs(raw[q_block] - x_m[q_block]).max() < 0.5


def test_walk_closed_loop_from_the_command_line(loco_run, tmp_path, capsys):
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.cli import main

    _, root = loco_run
    out = tmp_path / "cl"
    base = ["walk", str(root / "loco"), "--out", str(out), "--cycles", "1", "--horizon", "16", "--iterations", "5",
            "--closed-loop", "--no-render", "--quiet"]
    assert main(base + ["--push", "0.3:40:y:0.1"]) == 0
    printed = capsys.readouterr().out
    assert "closed loop: 8 of 8 windows planned" in printed and "push +40 N along y" in printed
    report = json.loads((out / "simulation.json").read_text())
    walk_meta = json.loads((out / "walk.json").read_text())
    # the closed loop's defaults: contact-consistent decoding with the support term, the balance controller
    assert walk_meta["config"]["contact"] == "project" and walk_meta["config"]["support_weight"] == 3e4
    assert walk_meta["config"]["swing_path"] == "step" and walk_meta["config"]["iterations"] == 5   # flag over default
    assert walk_meta["config"]["hold_height"] is True
    assert report["tracking"]["controller"] == "balance" and report["closed_loop"]["start"] == "plan"
    for bad in ("0.3:40", "x:40:y", "0.3:40:w", "0.3:40:y:-1"):
        assert main(base + ["--push", bad]) == 2
        assert "push" in capsys.readouterr().err


def test_a_push_moves_the_base_its_way(anymal_b):
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.sim import Push, Simulation

    q = np.tile(anymal_b.standing, (60, 1))
    rest = Simulation(anymal_b).run(q, PDController()).base_position[-1]
    for axis, k in (("x", 0), ("y", 1)):
        for force in (80.0, -80.0):
            moved = Simulation(anymal_b).run(q, PDController(), pushes=[Push(0.05, force, axis, 0.15)]).base_position[-1] - rest
            assert np.sign(moved[k]) == np.sign(force) and abs(moved[k]) > 0.003 and abs(moved[k]) > 3 * abs(moved[1 - k])


def test_a_closed_loop_walk_opens_its_run_once(loco_run, tmp_path, monkeypatch):
    """The closed loop with its nominal plan (an open-loop walk) and its resume key: one opening of the run."""
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    from latentctl.experiments.closed_loop import closed_loop_walk
    from latentctl.planning.walk.plan import WalkConfig

    import latentctl.runs

    _, root = loco_run
    opened = []
    real = latentctl.runs.load_checkpoint

    def counting(*args, **kwargs):
        opened.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(latentctl.runs, "load_checkpoint", counting)
    cfg = WalkConfig(cycles=1, horizon=20, iterations=2)
    closed_loop_walk(root / "loco", cfg, tmp_path / "cl", planning_budget=0.0, render=False, figures=False,
                     progress=False)
    assert len(opened) == 1, opened
