"""The robust latent space: contact-consistent decoding, the pose head, oracle-in-the-loop rounds and certified
stopping. References are independent of the code under test: NumPy/SciPy geometry (pairwise distances, a
Kabsch fit, plane normals, rotations) and finite differences."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

import latentctl
from latentctl.planning.contact import ContactProjection
from helpers import random_gravity

#: What contact-consistent decoding promises (m): the core's IK converges to 1e-9 m per foot.
HELD_FEET_TOLERANCE = 1e-6


def _kabsch_residual(a: np.ndarray, b: np.ndarray) -> float:
    """Largest point residual of the best rigid motion taking points a (k, 3) to b (k, 3)."""
    ac, bc = a - a.mean(0), b - b.mean(0)
    u, _, vt = np.linalg.svd(ac.T @ bc)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return float(np.linalg.norm(ac @ rot.T - bc, axis=1).max())


def _episodes(data, n: int):
    cols = data.columns("train")
    pick = np.flatnonzero(~cols["stable"])[:n]
    return cols["q"][pick], cols["g_b"][pick], cols["contacts"][pick]


def test_contact_projection_holds_feet_on_random_latents(tiny_runs, anymal_b):
    from latentctl.data import layout_slices, x_layout
    from latentctl.models.checkpoint import load_checkpoint

    data, root = tiny_runs
    model, _ = load_checkpoint(root / "latent")
    q0, g0, contacts = _episodes(data, 40)
    proj = ContactProjection(anymal_b, q0, g0, contacts)
    sl = layout_slices(x_layout())
    feet0 = anymal_b.foot_positions(q0)
    worst_rigid = worst_angle = 0.0
    for seed in range(3):
        z = torch.randn(len(q0), model.config.latent_dim, generator=torch.Generator().manual_seed(seed))
        with torch.no_grad():
            x = model.decode(z).double()
            q, g = x[:, sl["q"]], x[:, sl["g_b"]]
            q_c, g_c = proj.project(q, g)
        q_c, g_c = q_c.numpy(), g_c.numpy()
        feet = anymal_b.foot_positions(q_c)
        for e in range(len(q0)):
            c = contacts[e]
            worst_rigid = max(worst_rigid, _kabsch_residual(feet0[e, c], feet[e, c]))
            centred = feet[e, c] - feet[e, c].mean(0)
            normal = np.linalg.svd(centred)[2][-1]
            g_hat = g_c[e] / np.linalg.norm(g_c[e])
            worst_angle = max(worst_angle, np.degrees(np.arccos(min(1.0, abs(normal @ g_hat)))))
            # swing legs keep their decoded angles
            legs = np.repeat(~c, 3)
            np.testing.assert_array_equal(q_c[e, legs], q.numpy()[e, legs])
        np.testing.assert_allclose(np.linalg.norm(g_c, axis=1), np.linalg.norm(g0, axis=1), rtol=1e-12)
    assert worst_rigid <= HELD_FEET_TOLERANCE
    # the dataset's feet are on the ground plane, normal to gravity: the correction keeps it so
    assert worst_angle <= 1e-4
    # at the initial pose the correction is the identity
    q_id, g_id = proj.project(torch.as_tensor(q0), torch.as_tensor(g0))
    np.testing.assert_allclose(q_id.numpy(), q0, atol=1e-9)
    np.testing.assert_allclose(g_id.numpy(), g0, atol=1e-12)


def test_contact_projection_gradient_matches_finite_differences(anymal_b):
    rng = np.random.default_rng(3)
    n = 6
    q0 = anymal_b.standing + 0.05 * rng.standard_normal((n, 12))
    g0 = random_gravity(n, seed=4, max_tilt=0.2)
    contacts = np.ones((n, 4), dtype=bool)
    contacts[::2, 1] = False
    proj = ContactProjection(anymal_b, q0, g0, contacts)
    q = torch.tensor(q0 + 0.03 * rng.standard_normal((n, 12)), requires_grad=True)
    g = torch.tensor(g0 + 0.3 * rng.standard_normal((n, 3)), requires_grad=True)
    wq, wg = torch.randn(n, 12, dtype=torch.float64), torch.randn(n, 3, dtype=torch.float64)

    def objective(qv, gv):
        qc, gc = proj.project(qv, gv)
        return (qc * wq).sum() + (gc * wg).sum()

    objective(q, g).backward()
    eps = 1e-6
    for e, k in [(0, 0), (1, 4), (2, 7), (3, 11), (4, 2)]:
        dq = torch.zeros(n, 12, dtype=torch.float64)
        dq[e, k] = eps
        fd = (objective(q.detach() + dq, g.detach()) - objective(q.detach() - dq, g.detach())) / (2 * eps)
        assert float(q.grad[e, k]) == pytest.approx(float(fd), rel=1e-4, abs=1e-6)
    for k in range(3):
        dg = torch.zeros(n, 3, dtype=torch.float64)
        dg[1, k] = eps
        fd = (objective(q.detach(), g.detach() + dg) - objective(q.detach(), g.detach() - dg)) / (2 * eps)
        assert float(g.grad[1, k]) == pytest.approx(float(fd), rel=1e-4, abs=1e-6)


def test_contact_projection_rejects_bad_input(anymal_b):
    q0 = np.tile(anymal_b.standing, (2, 1))
    g0 = np.tile([0.0, 0.0, -9.81], (2, 1))
    with pytest.raises(ValueError, match="q0"):
        ContactProjection(anymal_b, q0[:, :6], g0, np.ones((2, 4), bool))
    with pytest.raises(ValueError, match="contact foot"):
        ContactProjection(anymal_b, q0, g0, np.zeros((2, 4), bool))
    with pytest.raises(ValueError, match="finite"):
        ContactProjection(anymal_b, q0 * np.nan, g0, np.ones((2, 4), bool))
    proj = ContactProjection(anymal_b, q0, g0, np.ones((2, 4), bool))
    with pytest.raises(ValueError, match="expected shapes"):
        proj.project(torch.zeros(3, 12, dtype=torch.float64), torch.zeros(3, 3, dtype=torch.float64))


def test_pose_features_against_scipy(anymal_b):
    from latentctl.models import pose_features
    from latentctl.models.pose_head import FEATURE_SCALE

    rng = np.random.default_rng(5)
    q = anymal_b.standing + 0.1 * rng.standard_normal((5, 12))
    g = random_gravity(5, seed=6, max_tilt=0.4)
    contacts = rng.random((5, 4)) > 0.3
    feet, com = anymal_b.foot_positions(q), anymal_b.center_of_mass(q)
    f = pose_features(torch.as_tensor(feet), torch.as_tensor(com), torch.as_tensor(g), torch.as_tensor(contacts)).numpy()
    for e in range(5):
        g_hat = g[e] / np.linalg.norm(g[e])
        rot, _ = Rotation.align_vectors([[0.0, 0.0, -1.0]], [g_hat])  # the minimal rotation taking g_hat to -z
        rel = rot.apply(feet[e] - com[e]) / FEATURE_SCALE * contacts[e][:, None]
        np.testing.assert_allclose(f[e, :12], rel.ravel(), atol=1e-9)
        np.testing.assert_allclose(f[e, 12:15], g_hat, atol=1e-12)
        np.testing.assert_array_equal(f[e, 15:], contacts[e].astype(float))


def test_pose_head_learns_the_support_polygon(tiny_runs):
    from latentctl.training.evaluate import evaluate_run

    data, root = tiny_runs
    ev = evaluate_run(root / "latent", data)["pose_head"]
    assert ev["true pose"]["accuracy"] >= 0.97          # 960 states; the paper dataset gives 99.8 % (docs)
    assert ev["true pose"]["margin_mae_m"] <= 0.005


def test_oracle_rounds_lower_the_fooled_rate(tiny_runs, tmp_path):
    """The pose head with contacts as decoded (the decoded g_b can tilt the support polygon away from the
    feet, so the head is fooled sometimes): oracle rounds on the visited poses lower the rate."""
    from latentctl.training.robustify import RobustifyConfig, robustify

    data, root = tiny_runs
    # 500 fine-tuning steps a round instead of the 2000 of min_steps' default (the fits were most of this test's
    # time): over config seeds 0-5 the rounds still go 3/150 fooled -> 1/150, as with 2000, and never lose accuracy
    cfg = RobustifyConfig(rounds=2, episodes=150, min_steps=500, stabilise=dict(contact="free"))
    rec = robustify(root / "latent", data, tmp_path / "r", cfg, progress=False)
    fooled = [r["fooled"] for r in rec["rounds"]]
    assert rec["head"] == "pose" and len(fooled) >= 2 and fooled[0] > 0
    assert rec["fooled"] < fooled[0]                     # the kept head is fooled less than the first one
    assert rec["kept_round"] > 0
    assert rec["rounds"][0]["mined"] == 150 * 30         # 300 steps: every 10th pose is mined
    assert all(r["train_accuracy"] >= rec["rounds"][0]["train_accuracy"] - 0.005  # the label heads' drop
               for r in rec["rounds"][:rec["kept_round"] + 1])
    run = json.loads((tmp_path / "r" / "run.json").read_text())
    assert run["robustify"]["kept_round"] == rec["kept_round"]


def test_gradient_matching_aligns_the_head_with_physics(tiny_runs, tmp_path):
    """Sobolev rounds on the head on z: its gradient along its own AM trajectories turns towards the oracle's
    exact gradient (through the decoder), the fooled rate falls, and the head classifies the data (the
    oracle's labels of the decoded poses) no worse than before."""
    import torch

    from latentctl.runs import open_run
    from latentctl.training.robustify import RobustifyConfig, physical_targets, robustify

    data, root = tiny_runs
    cfg = RobustifyConfig(head="gradient-matched", rounds=2, episodes=60, collect_every=20, patience=2, min_steps=300,
                          stabilise=dict(steps=100))
    rec = robustify(root / "latent", data, tmp_path / "gm", cfg, progress=False)
    cosines = [r["gradient_cosine"] for r in rec["rounds"]]
    assert rec["head"] == "gradient-matched" and len(cosines) >= 2
    assert cosines[-1] > cosines[0] + 0.2
    assert rec["fooled"] < rec["rounds"][0]["fooled"]

    def agreement(run) -> float:
        model = open_run(run, data).model
        arrays = data.arrays("train", forces=model.config.forces, locomotion=model.config.locomotion)
        with torch.no_grad():
            z = model.encode(torch.as_tensor(arrays["x"]))[0]
        margin, _ = physical_targets(model, data.oracle(), z, data.columns("train")["contacts"])
        with torch.no_grad():
            return float(((model.stability_head(z).squeeze(-1) > 0) == (margin > 0)).float().mean())

    after, before = agreement(tmp_path / "gm"), agreement(root / "latent")
    assert after >= before


def test_rounds_take_their_heads_defaults():
    from latentctl.training.robustify import RobustifyConfig

    plain, gm = RobustifyConfig().for_head("pose"), RobustifyConfig().for_head("gradient-matched")
    assert (plain.rounds, plain.patience, plain.accuracy_drop) == (3, 1, 0.005)
    assert (gm.rounds, gm.patience, gm.accuracy_drop) == (10, 3, 0.02)
    given = RobustifyConfig(rounds=2, patience=0, accuracy_drop=0.1).for_head("gradient-matched")
    assert (given.rounds, given.patience, given.accuracy_drop) == (2, 0, 0.1)  # what was given stays
    with pytest.raises(ValueError, match="patience"):
        RobustifyConfig(patience=-1)


def test_certified_stopping_freezes_certified_episodes(tiny_runs):
    from latentctl.experiments.stabilise import StabiliseConfig, stabilise
    from latentctl.data import layout_slices

    data, root = tiny_runs
    res = stabilise(root / "latent", data, StabiliseConfig(episodes=30, steps=40, alpha=0.05, split="train", certify=0.0))
    steps = res.steps
    assert (steps < 40).any() and (steps >= 1).all()
    sl = layout_slices(res.meta["x_layout"])
    robot, oracle = data.robot(), data.oracle()
    for e in np.flatnonzero(steps < 40):
        q = res.x[e, steps[e]:, sl["q"]]
        np.testing.assert_array_equal(q, np.broadcast_to(q[0], q.shape))  # it stops moving when certified
        g = res.x[e, steps[e], sl["g_b"]]
        assert oracle.check(q[0], g, res.contacts[e])["stable"]
        assert latentctl.support_margin(robot, q[0], g, res.contacts[e]) >= 0.0


def test_dataset_physics_judge_the_table(tmp_path):
    """A dataset of the actuation preset (20 N m) is labelled and judged with 20 N m."""
    from latentctl.experiments.stabilise import StabiliseConfig, stabilise
    from latentctl.experiments.stabilise import evaluate_result
    from latentctl.data import generate, make_config
    from latentctl.training import TrainConfig, train

    data = generate(make_config(preset="actuation", n=480, shard_size=480, seed=2), tmp_path / "d", workers=1,
                    progress=False)
    oracle = data.oracle()
    assert np.all(oracle.torque_limits == 20.0) and oracle.friction == data.config["friction"]
    train(data, tmp_path / "input", TrainConfig(model="input", epochs=2, oracle_rounds=0), progress=False)
    stabilise(tmp_path / "input", data, StabiliseConfig(episodes=10, steps=5, split="train"), out=tmp_path / "res")
    res = evaluate_result(tmp_path / "res", collisions=False)
    traj = np.load(tmp_path / "res" / "trajectories.npz")
    q, g = traj["x"][:, -1, :12], traj["x"][:, -1, -3:]
    expected = latentctl.StabilityOracle(data.robot(), torque_limit=20.0).check_batch(q, g, traj["contacts"])["stable"]
    assert res["strict"]["rates"]["oracle_final"]["count"] == int(expected.sum())


def test_train_defaults_by_task():
    from latentctl.training import TrainConfig

    assert TrainConfig().beta == 1e-3 and TrainConfig().pose_head
    assert TrainConfig(locomotion=True).beta == 0.3 and not TrainConfig(locomotion=True).pose_head
    assert not TrainConfig(model="input").pose_head
    with pytest.raises(ValueError, match="pose head"):
        TrainConfig(model="input", pose_head=True)


def test_robustify_cli(tiny_runs, tmp_path, capsys):
    from latentctl.cli import main

    data, root = tiny_runs
    # --min-steps 100: the round's fine-tuning in 100 steps, not 2000 (what the CLI prints is under test, not the
    # fit), and one more flag whose plumbing the run's record shows
    args = ["robustify", str(root / "latent"), "--data", str(data.path), "--out", str(tmp_path / "r"), "--rounds", "1",
            "--episodes", "20", "--min-steps", "100", "--quiet"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "robustified pose head" in out and "round 0: fooled" in out and "pose head:" in out
    record = json.loads((tmp_path / "r" / "run.json").read_text())["robustify"]
    assert (record["config"]["rounds"], record["config"]["episodes"], record["config"]["min_steps"]) == (1, 20, 100)
    other = tmp_path / "other"
    from latentctl.data import generate, make_config

    generate(make_config(n=480, shard_size=480, seed=9), other, workers=1, progress=False)
    assert main(["robustify", str(root / "latent"), "--data", str(other), "--out", str(tmp_path / "o"),
                 "--rounds", "0"]) == 2
    assert "another dataset" in capsys.readouterr().err
    # a new run unless told to overwrite: neither (or both) is refused before anything is written
    for extra in ([], ["--out", str(tmp_path / "both"), "--overwrite"]):
        assert main(["robustify", str(root / "latent"), "--rounds", "0"] + extra) == 2
        assert "robustify writes a new run" in capsys.readouterr().err
    assert not (tmp_path / "both").exists()


def test_robustify_heads_behind_one_protocol(tiny_runs):
    """Each trained head is one class in TRAININGS; 'auto' resolves by the model's type; a head the model
    cannot have is refused; the per-head defaults are the classes' own."""
    from latentctl.models.checkpoint import load_checkpoint
    from latentctl.training.robustify import (HEAD_DEFAULTS, HEADS, TRAININGS, GradientMatchedTraining, InputTraining,
                                              LatentTraining, PoseTraining, RobustifyConfig, trained_head)

    data, root = tiny_runs
    assert list(TRAININGS) == ["pose", "latent", "gradient-matched", "input"]
    assert HEADS == ("auto",) + tuple(name for name, h in TRAININGS.items() if h.latent_model)
    assert issubclass(GradientMatchedTraining, LatentTraining)
    assert {name: h.mines_with for name, h in TRAININGS.items()} == {
        "pose": "pose", "latent": "latent", "gradient-matched": "latent", "input": "input"}
    for name, h in TRAININGS.items():
        assert h.defaults == HEAD_DEFAULTS.get(name, HEAD_DEFAULTS["default"])
        assert RobustifyConfig().with_defaults(h.defaults) == RobustifyConfig().for_head(name)
    latent, _ = load_checkpoint(root / "latent")
    classifier, _ = load_checkpoint(root / "input")
    assert trained_head("auto", latent, root / "latent") is PoseTraining
    assert trained_head("auto", classifier, root / "input") is InputTraining
    assert trained_head("gradient-matched", latent, root / "latent") is GradientMatchedTraining
    for name in ("pose", "latent", "gradient-matched"):
        with pytest.raises(ValueError, match="needs a latent model"):
            trained_head(name, classifier, root / "input")
    with pytest.raises(ValueError, match="input-classifier run"):
        trained_head("input", latent, root / "latent")


def test_robustify_module_has_no_head_switches_nor_long_functions():
    """robustify() never asks which head it holds: no comparison with a head's name in the module (besides
    'auto', resolved in trained_head) and no function over 80 lines."""
    import ast
    import inspect

    import latentctl.training.robustify as rb
    import latentctl.training.trained_heads as th

    names = set(rb.TRAININGS)
    for module in (rb, th):
        tree = ast.parse(inspect.getsource(module))
        for node in ast.walk(tree):
            if isinstance(node, ast.Compare):
                consts = {c.value for c in ast.walk(node) if isinstance(c, ast.Constant) and isinstance(c.value, str)}
                assert not consts & names, f"{module.__name__}:{node.lineno} compares with a head's name"
        longest = max((n.end_lineno - n.lineno + 1, n.name) for n in ast.walk(tree)
                      if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)))
        assert longest[0] <= 80, longest


def test_robustify_heads_losses_are_the_documented_ones(tiny_runs):
    """Each head's loss on a batch is its documented formula, computed here from its outputs: the pose head's
    BCE + margin_weight MSE, the head on z's BCE, the classifier's BCE + stance BCE, and the Sobolev loss on the
    oracle's targets of the decoded poses (labels the margin's sign)."""
    import torch.nn.functional as F

    from latentctl.models.checkpoint import load_checkpoint
    from latentctl.training.robustify import (GradientMatchedTraining, InputTraining, LatentTraining, PoseTraining,
                                              RobustifyConfig)

    data, root = tiny_runs
    cfg = RobustifyConfig(margin_weight=0.3, value_weight=0.2, gradient_weight=2.0)
    oracle = data.oracle()
    latent, _ = load_checkpoint(root / "latent")
    classifier, _ = load_checkpoint(root / "input")
    b = torch.arange(0, 64)

    def batch(head):
        return {k: t[b] for k, t in head.split().items()}

    pose = PoseTraining(latent, data, oracle)
    assert not pose.fresh and pose.module is latent.pose_head
    bt = batch(pose)
    logit, margin = latent.pose_head(bt["inputs"])
    want = F.binary_cross_entropy_with_logits(logit, bt["y"]) + 0.3 * F.mse_loss(margin, bt["margin"])
    assert torch.equal(pose.loss(bt, cfg), want)
    head = LatentTraining(latent, data, oracle)
    bt = batch(head)
    assert head.module is latent.stability_head and set(bt) == {"inputs", "y", "margin", "s"}
    assert torch.equal(head.loss(bt, cfg), F.binary_cross_entropy_with_logits(
        latent.stability_head(bt["inputs"]).squeeze(-1), bt["y"]))
    inp = InputTraining(classifier, data, oracle)
    bt = batch(inp)
    logit, stance = classifier.predict_x(bt["inputs"])
    assert torch.equal(inp.loss(bt, cfg), F.binary_cross_entropy_with_logits(logit, bt["y"])
                       + F.binary_cross_entropy_with_logits(stance, bt["s"]))
    gm = GradientMatchedTraining(latent, data, oracle)
    bt = batch(gm)
    assert set(bt) == {"inputs", "y", "margin", "s", "g"}
    torch.testing.assert_close(gm.y, (gm.margin > 0).float(), rtol=0, atol=0)
    z = bt["inputs"].clone().requires_grad_(True)
    logit = latent.stability_head(z).squeeze(-1)
    (g,) = torch.autograd.grad(logit.sum(), z)
    has = bt["g"].abs().sum(1) > 0
    cos = (g * bt["g"]).sum(1) / (g.norm(dim=1) * bt["g"].norm(dim=1)).clamp_min(1e-8)
    want = (F.binary_cross_entropy_with_logits(logit, bt["y"]) + 0.2 * ((logit - bt["margin"]) ** 2).mean()
            + 2.0 * ((1 - cos)[has]).mean())
    assert float(gm.loss(bt, cfg).detach()) == pytest.approx(float(want.detach()), rel=1e-5)
    assert gm.tuning(cfg) == (cfg.sobolev_epochs, cfg.sobolev_lr) and head.tuning(cfg) == (cfg.tune_epochs, cfg.tune_lr)


def test_robustify_fits_a_missing_pose_head_first(tiny_runs):
    """A latent model without a pose head gets a new one, fitted on the dataset before the rounds; the run's
    other weights are untouched."""
    from latentctl.models import ModelConfig, build_model
    from latentctl.models.checkpoint import load_checkpoint
    from latentctl.training.robustify import PoseTraining, RobustifyConfig

    data, root = tiny_runs
    latent, _ = load_checkpoint(root / "latent")
    bare = build_model(ModelConfig(**dict(latent.config.to_dict(), pose_head=False)))
    missing, unexpected = bare.load_state_dict(latent.state_dict(), strict=False)
    assert not missing and all(k.startswith("pose_head.") for k in unexpected)
    head = PoseTraining(bare.eval(), data, data.oracle())
    assert head.fresh and head.model is not bare and head.model.pose_head is not None
    fit = head.initial_fit(RobustifyConfig(fit_epochs=2, min_steps=20), torch.Generator().manual_seed(0))
    assert fit["epochs"] == 2 and np.isfinite(fit["loss"]) and 0.0 <= fit["train_accuracy"] <= 1.0
    for k, v in bare.state_dict().items():
        assert torch.equal(head.model.state_dict()[k], v)
    assert PoseTraining(latent, data, data.oracle()).initial_fit(RobustifyConfig(), torch.Generator()) is None


def test_robustify_input_classifier(tiny_runs, tmp_path):
    """'auto' on an input classifier tunes the classifier itself (mined with its own head): a record per round
    without a gradient cosine, and a run that opens."""
    from latentctl.runs import open_run
    from latentctl.training.robustify import RobustifyConfig, robustify

    data, root = tiny_runs
    rec = robustify(root / "input", data, tmp_path / "i", RobustifyConfig(rounds=1, episodes=20, min_steps=50,
                                                                         stabilise=dict(steps=50)), progress=False)
    assert rec["head"] == "input" and rec["config"]["rounds"] == 1 and "fit" not in rec
    assert all("gradient_cosine" not in r for r in rec["rounds"])
    assert all(r["mined"] == 20 * 5 for r in rec["rounds"])   # 50 steps: every 10th pose is mined
    assert rec["fooled"] == min(r["fooled"] for r in rec["rounds"][:rec["kept_round"] + 1])
    opened = open_run(tmp_path / "i", data)
    assert opened.info["robustify"]["kept_round"] == rec["kept_round"]
