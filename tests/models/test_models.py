"""Models and training on tiny data: the loss falls, checkpoints round-trip exactly and refuse foreign
configurations, gradients reach the encoder from each head, the stance encoding matches docs/design.md#gait."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from latentctl import gait
from latentctl.data import generate, make_config
from latentctl.models import LatentModel, ModelConfig, kl_divergence, loss_terms, stance_from_logits
from latentctl.models.latent import STANCE_PATTERNS
from latentctl.training import TrainConfig, load_checkpoint, save_checkpoint, train
from latentctl.training.evaluate import evaluate_run

TINY = TrainConfig(epochs=6, patience=6, batch_size=64, seed=0, beta=1e-2, pose_head=False, oracle_rounds=0)


@pytest.fixture(scope="module")
def latent_run(tiny_data, tmp_path_factory):
    run = tmp_path_factory.mktemp("run")
    train(tiny_data, run, TINY, progress=False)
    return run


def test_stance_encoding_matches_design():
    np.testing.assert_array_equal(STANCE_PATTERNS.numpy(), np.stack([gait.CRAWL.stance_label(s) for s in range(8)]))
    np.testing.assert_array_equal(STANCE_PATTERNS[0::2].numpy(), np.eye(4))  # one-hot
    assert STANCE_PATTERNS[1::2].sum(1).tolist() == [2, 2, 2, 2]  # two-hot
    logits = 20 * (2 * STANCE_PATTERNS - 1)
    assert stance_from_logits(logits).tolist() == list(range(8))


def test_architecture_sizes():
    model = LatentModel(ModelConfig())
    linear = [m for m in model.encoder if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linear] == [(51, 256), (256, 256)]
    assert model.mu.out_features == 64 and model.logvar.out_features == 64
    dec = [m for m in model.decoder if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in dec] == [(64, 256), (256, 256), (256, 51)]
    head = [m for m in model.stability_head if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in head] == [(64, 64), (64, 64), (64, 64), (64, 1)]
    assert [m for m in model.stance_head if isinstance(m, torch.nn.Linear)][-1].out_features == 4
    assert all(isinstance(m, torch.nn.ELU) for m in model.encoder if not isinstance(m, torch.nn.Linear))


def test_kl_reduction():
    mu = torch.tensor([[1.0, 0.0], [0.0, 2.0]])
    logvar = torch.tensor([[0.0, np.log(2.0)], [0.0, 0.0]])
    # per dim: 0.5 (var + mu^2 - 1 - log var)
    per_state = [0.5 * 1 + 0.5 * (2 - 1 - np.log(2)), 0.5 * 4]
    assert float(kl_divergence(mu, logvar)) == pytest.approx(np.mean(per_state))


def test_loss_falls(latent_run):
    lines = [json.loads(line) for line in (latent_run / "metrics.jsonl").read_text().splitlines()]
    assert len(lines) == TINY.epochs
    assert lines[-1]["train_loss"] < 0.7 * lines[0]["train_loss"]
    assert lines[-1]["val_loss"] < lines[0]["val_loss"]
    for key in ("train_mse", "train_kl", "train_bce_stability", "train_bce_stance", "val_stability_accuracy"):
        assert key in lines[0]


@pytest.mark.slow
def test_training_is_seeded(tiny_data, tmp_path, latent_run):
    train(tiny_data, tmp_path, TINY, progress=False)
    a = torch.load(tmp_path / "weights.pt", weights_only=True)
    b = torch.load(latent_run / "weights.pt", weights_only=True)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_checkpoint_round_trip_is_exact(latent_run, tmp_path):
    model, info = load_checkpoint(latent_run)
    x = torch.randn(32, 51) * 0.3 + model.standardizer.mean
    with torch.no_grad():
        ref = model(x, sample=False)
    save_checkpoint(tmp_path, model, {k: v for k, v in info.items() if k not in ("model", "latentctl_version")})
    again, _ = load_checkpoint(tmp_path)
    with torch.no_grad():
        out = again(x, sample=False)
    for k in ("mu", "logvar", "x_rec_n", "stability", "stance"):
        assert torch.equal(ref[k], out[k]), k
    assert torch.equal(model.standardizer.mean, again.standardizer.mean)  # normalisation travels with it
    assert info["dataset"]["fingerprint"] and info["normalisation"]["mean"]


def test_gradients_reach_the_encoder_from_each_head(tiny_data):
    model = LatentModel(ModelConfig())
    a = tiny_data.arrays("train")
    x, y, s = (torch.as_tensor(a[k][:64]) for k in ("x", "y", "s"))
    for term in ("bce_stability", "bce_stance"):
        model.zero_grad()
        out = model(x)
        loss_terms(model, out, model.standardizer(x), y, s)[term].backward()
        grads = [p.grad for p in model.encoder.parameters()]
        assert all(g is not None and g.abs().sum() > 0 for g in grads), term
        other = model.stance_head if term == "bce_stability" else model.stability_head
        assert all(p.grad is None or p.grad.abs().sum() == 0 for p in other.parameters())


def test_input_classifier_trains_and_evaluates(tiny_data, tmp_path):
    train(tiny_data, tmp_path, TrainConfig(model="input", forces="bal", epochs=3, oracle_rounds=0), progress=False)
    m = evaluate_run(tmp_path, tiny_data)
    assert "reconstruction" not in m and 0 <= m["stability_accuracy"] <= 1
    model, info = load_checkpoint(tmp_path)
    assert info["model"]["kind"] == "input" and info["model"]["forces"] == "bal"


def test_evaluation_metrics(latent_run, tiny_data):
    m = evaluate_run(latent_run, tiny_data)
    assert m["states"] == round(0.2 * tiny_data.config["n"]) and m["same_dataset_as_training"]
    assert set(m["reconstruction"]) == {"q", "feet", "tau", "forces", "g_b"}
    assert len(m["posterior_variance"]) == 64 and 0 <= m["active_dimensions"] <= 64
    assert m["joint_error_max_per_state"]["p95"] >= m["joint_error_max_per_state"]["median"] > 0
    assert sum(b["count"] for b in m["calibration"]["reliability"]) == m["states"]
    assert (latent_run / "evaluation.json").is_file()


def test_foreign_checkpoints_and_layouts_are_refused(latent_run, tiny_data, tmp_path):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(latent_run, bad)
    info = json.loads((bad / "run.json").read_text())
    info["model"]["input_dim"] = 54
    (bad / "run.json").write_text(json.dumps(info))
    with pytest.raises(ValueError, match="do not fit the model described in run.json"):
        load_checkpoint(bad)
    with pytest.raises(ValueError, match="is not a latentctl run"):
        load_checkpoint(tmp_path / "nothing")
    other = generate(make_config(robot="anymal_c", n=120, shard_size=120), tmp_path / "c", workers=1, progress=False)
    with pytest.raises(ValueError, match="trained on robot 'anymal_b'"):
        evaluate_run(latent_run, other)
    (bad / "weights.pt").write_bytes(b"not a tensor file")
    info["model"]["input_dim"] = 51
    (bad / "run.json").write_text(json.dumps(info))
    with pytest.raises(ValueError, match="could not be read as tensors"):
        load_checkpoint(bad)


@pytest.mark.parametrize("edit, match", [
    (lambda info: {**info, "model": {**info["model"], "hidden": 10**9}}, r"first mismatch at 'encoder.0.weight'"),
    (lambda info: {**info, "model": {**info["model"], "hidden": "256"}}, "model parameter hidden must be an integer"),
    (lambda info: {**info, "model": {**info["model"], "locomotion": 1}}, "model parameter locomotion must be true or false"),
    (lambda info: {**info, "model": {**info["model"], "wings": 2}}, "unexpected keyword argument 'wings'"),
    (lambda info: {**info, "model": [1, 2]}, "expected a JSON object with a 'model' object"),
    (lambda info: [info], "expected a JSON object with a 'model' object"),
])
def test_hostile_run_json_is_refused_before_allocating(latent_run, tmp_path, edit, match):
    """Reliability item 15: huge hidden sizes allocated terabytes before the weights were checked; wrong
    types gave tracebacks."""
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(latent_run, bad)
    info = json.loads((bad / "run.json").read_text())
    (bad / "run.json").write_text(json.dumps(edit(info)))
    with pytest.raises(ValueError, match=match):
        load_checkpoint(bad)


def test_deep_json_wrong_weights_and_nan_weights_are_refused(latent_run, tmp_path):
    import shutil

    import torch

    bad = tmp_path / "bad"
    shutil.copytree(latent_run, bad)
    (bad / "run.json").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ValueError, match="is not a valid run description: RecursionError"):
        load_checkpoint(bad)
    shutil.copy(latent_run / "run.json", bad / "run.json")
    state = torch.load(latent_run / "weights.pt", weights_only=True)
    for wrong in ([1, 2, 3], {"encoder.0.weight": 3}, {1: torch.zeros(1)}):
        torch.save(wrong, bad / "weights.pt")
        with pytest.raises(ValueError, match="does not hold a model's weights"):
            load_checkpoint(bad)
    state["mu.bias"][3] = float("nan")
    torch.save(state, bad / "weights.pt")
    with pytest.raises(ValueError, match="hold NaN or infinite values \\(first in 'mu.bias'\\)"):
        load_checkpoint(bad)
    from latentctl.cli import main

    assert main(["export", str(bad), "--out", str(tmp_path / "nan.lcnet")]) == 2  # no silent NaN export
    assert not (tmp_path / "nan.lcnet").exists()


def test_bad_train_config():
    with pytest.raises(ValueError, match="model must be 'latent' or 'input'"):
        TrainConfig(model="gan")
    with pytest.raises(ValueError, match="lr must be positive"):
        TrainConfig(lr=0)
    with pytest.raises(ValueError, match="forces must be"):
        ModelConfig(forces="lambda")


def test_figures_and_kernel_pca(latent_run, tiny_data):
    from latentctl.analysis.figures import kernel_pca, latent_figures

    rng = np.random.default_rng(0)
    z = np.vstack([rng.normal(-3, 0.3, (50, 5)), rng.normal(3, 0.3, (50, 5))])
    p = kernel_pca(z)
    assert p.shape == (100, 2) and abs(p[:, 0].mean()) < 1e-9
    assert np.sign(p[:50, 0]).std() == 0 and np.sign(p[:50, 0][0]) != np.sign(p[50:, 0][0])  # clusters split
    # scikit-learn's projection equals the closed form the figures used before it (up to each component's sign)
    z = rng.normal(size=(120, 4))
    sq = np.sum(z ** 2, axis=1)
    d2 = np.maximum(sq[:, None] + sq[None, :] - 2 * z @ z.T, 0.0)
    K = np.exp(-d2 / np.median(d2[np.triu_indices(len(z), 1)]))
    one = np.full(K.shape, 1.0 / len(z))
    vals, vecs = np.linalg.eigh(K - one @ K - K @ one + one @ K @ one)
    closed_form = vecs[:, ::-1][:, :2] * np.sqrt(vals[::-1][:2])
    np.testing.assert_allclose(np.abs(kernel_pca(z)), np.abs(closed_form), atol=1e-9)
    assert np.all(np.abs(np.sum(kernel_pca(z) * closed_form, axis=0)) > 0.999 * np.sum(closed_form ** 2, axis=0))
    paths = latent_figures(latent_run, tiny_data, points=90)
    assert all(path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for path in paths)


@pytest.mark.slow
def test_cli_train_and_evaluate(tiny_data, tmp_path, capsys):
    from latentctl.cli import main

    run = tmp_path / "cli"
    assert main(["train", "--data", str(tiny_data.path), "--out", str(run), "--epochs", "2", "--oracle-rounds", "1",
                 "--mining-episodes", "50", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "stability: accuracy" in out and "pose head: true pose: accuracy" in out  # fitted by default
    assert main(["evaluate", str(run), "--data", str(tiny_data.path)]) == 0
    assert main(["evaluate", str(tmp_path / "none"), "--data", str(tiny_data.path)]) == 2
    assert "is not a latentctl run" in capsys.readouterr().err


def test_sweep_tabulates_and_resumes(tiny_data, tmp_path):
    from latentctl.training.sweep import sweep

    base = TrainConfig(epochs=2)
    rows = sweep(tiny_data.path, tmp_path, betas=[1e-3, 0.3], forces=["star"], base=base, progress=False)
    assert [r["run"] for r in rows] == ["latent-beta=0.001-forces=star", "latent-beta=0.3-forces=star",
                                        "input-forces=star"]
    table = (tmp_path / "sweep.md").read_text()
    assert table.count("\n") == 5 and "| latent | 0.3 | star |" in table
    stamp = (tmp_path / rows[0]["run"] / "weights.pt").stat().st_mtime_ns
    sweep(tiny_data.path, tmp_path, betas=[1e-3, 0.3], forces=["star"], base=base, progress=False)
    assert (tmp_path / rows[0]["run"] / "weights.pt").stat().st_mtime_ns == stamp  # not retrained
