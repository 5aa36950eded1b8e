"""The dynamic constraint predictor end to end on a small gait dataset (`latentctl predictor`): a model of motion
trains on x with v and a and predicts contact sets, the motion head is fitted and saved, the three forms are
compared on the held-out split and along plans (every fraction consistent with its definition, the oracle's
plans judged by itself), and a model at rest is refused."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("mujoco", reason="the gait preset simulates in MuJoCo (the [sim] extra)")

from latentctl.layout import x_layout  # noqa: E402
from latentctl.training.predictor import HEAD_FILE, PredictorConfig, evaluate_predictor, format_predictor  # noqa: E402


def test_a_model_of_motion_reads_v_and_a_and_predicts_contact_sets(motion_run):
    data, run, _ = motion_run
    info = json.loads((run / "run.json").read_text())
    assert info["model"]["motion"] is True and info["model"]["input_dim"] == 66
    assert info["dataset"]["x_layout"] == [list(b) for b in x_layout("none", True, True)]
    assert info["val"]["stance_accuracy"] > 0.8        # contact flags among 16 sets (a trot's three, a crawl's five)


def test_predictor_compares_the_three_forms(motion_run):
    data, run, _ = motion_run
    config = PredictorConfig(epochs=3, episodes=20, steps=20, alphas=(0.03,), oracle_alphas=(1e-3,), rounds=1,
                             mining_episodes=20)
    record = evaluate_predictor(run, data, config, progress=False)
    assert (run / HEAD_FILE).is_file() and json.loads((run / "predictor.json").read_text()) == json.loads(
        json.dumps(record))
    t = record["test"]
    for name in ("latent", "motion"):
        for value in (*t["accuracy"][name].values(), *t["accuracy_on_reconstructions"][name].values()):
            assert value is None or 0.0 <= value <= 1.0   # None: no state of that kind in the test shard
    assert t["accuracy"]["motion"]["all"] > 0.8
    for name, plans in record["plans"].items():
        p = plans["test"]
        assert p["fooled"] <= p["head_says_feasible"] + 1e-12 and 0.0 <= p["success"] <= 1.0
        if name == "oracle":          # judged by its own labels: never fooled
            assert p["fooled"] == 0.0 and p["fooled_along"] == 0.0
    assert len(record["fit"]["fits"]) == 2 and record["fit"]["rounds_mined"]
    from latentctl.analysis.figures import plans_figure

    assert "motion" in format_predictor(record) and plans_figure(record, run / "plans.png").is_file()
    curve = record["plans"]["motion"]["test"]["by_step"]
    assert curve["step"] == [0, 10, 20] and curve["fooled"][-1] == record["plans"]["motion"]["test"]["fooled"]
    # the fitted head is reused unless asked to refit
    again = evaluate_predictor(run, data, config, progress=False)
    assert again["fit"] == record["fit"]


def test_a_model_of_motion_is_refused_where_poses_at_rest_are_planned(motion_run):
    from latentctl.runs import open_workspace
    from latentctl.training.robustify import RobustifyConfig, robustify

    data, run, _ = motion_run
    with pytest.raises(ValueError, match="model of motion"):
        open_workspace(run, data)
    with pytest.raises(ValueError, match="model of motion"):
        robustify(run, data, run, RobustifyConfig(rounds=1), progress=False)


def test_predictor_refuses_a_model_at_rest(tiny_runs):
    data, root = tiny_runs
    with pytest.raises(ValueError, match="not a latent model of motion"):
        evaluate_predictor(root / "latent", data, PredictorConfig(episodes=2, steps=1), progress=False)
