"""A trot planned in latent space (`latentctl trot`, planning.gait_plan) on a small model of motion: the constant-
latent plan is the standing encoding, the descent lowers the loss, the plan's terms and its oracle verdicts agree
with an independent computation from its arrays, the command writes the plan and both runs and re-uses the plan,
and runs that cannot plan a trot are refused."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import torch

pytest.importorskip("mujoco", reason="the trot is tracked in MuJoCo (the [sim] extra)")

from latentctl import gait as gaits  # noqa: E402
from latentctl.cli import main  # noqa: E402
from latentctl.experiments.trot import open_trot_context  # noqa: E402
from latentctl.models.motion_head import MotionHead  # noqa: E402
from latentctl.planning.gait_plan import CyclePlanConfig, CycleProblem, plan_cycle  # noqa: E402
from latentctl.support_line import check_dynamic  # noqa: E402


@pytest.fixture(scope="module")
def trot_run(motion_run, tmp_path_factory):
    """The model of motion with a motion head (seeded, unfitted: the tests check the planner, not the head)."""
    data, run, _ = motion_run
    copy = tmp_path_factory.mktemp("trot") / "run"
    shutil.copytree(run, copy)
    torch.manual_seed(0)
    torch.save(MotionHead().state_dict(), copy / "motion_head.pt")
    return data, copy


def _problem(context, **config):
    return CycleProblem(context.model, context.robot, gaits.trot(), CyclePlanConfig(**config), context.motion_head,
                        context.torque_limit, context.patch_radius, oracle=context.oracle)


def test_the_kinematic_phase_comes_first_without_the_feasibility(trot_run):
    context = open_trot_context(trot_run[1], trot_run[0])
    plan = plan_cycle(_problem(context, iterations=6, kinematic_share=0.5))
    assert len(plan.history["slip"]) == 6 and len(plan.history["feasible"]) == len(plan.history["oracle"]) == 3
    with pytest.raises(ValueError, match="kinematic_share"):
        CyclePlanConfig(kinematic_share=1.5)


def test_the_constant_latent_plan_is_the_standing_encoding(trot_run):
    context = open_trot_context(trot_run[1], trot_run[0])
    problem = _problem(context, iterations=0)
    plan = plan_cycle(problem)
    assert plan.z.shape == (35, context.model.config.latent_dim) and plan.contacts.shape == (35, 4)
    np.testing.assert_array_equal(plan.z, np.tile(problem.standing_latent().numpy(), (35, 1)))
    np.testing.assert_array_equal(plan.contacts, gaits.trot().contacts_at(np.arange(35) / 50.0))


def test_the_descent_lowers_the_loss_and_its_terms_are_what_they_say(trot_run):
    context = open_trot_context(trot_run[1], trot_run[0])
    problem = _problem(context, iterations=40, kinematic_share=0.0)
    plan = plan_cycle(problem, oracle=context.oracle)
    w = problem.config.weights
    total = [sum(w[k] * h[i] for k, h in plan.history.items()) for i in (0, -1)]
    assert total[1] < total[0]
    # the command term from the plan's arrays (numpy): the mean horizontal base velocity against the command,
    # the mean vertical velocity and the mean yaw rate against theirs
    up = -plan.g_b / np.linalg.norm(plan.g_b, axis=1, keepdims=True)
    vertical = np.sum(plan.v[:, :3] * up, axis=1)
    horizontal = plan.v[:, :3] - up * vertical[:, None]
    command = ((horizontal[:, 0].mean() - 0.5) ** 2 + horizontal[:, 1].mean() ** 2 + vertical.mean() ** 2
               + np.sum(plan.v[:, 3:6] * up, axis=1).mean() ** 2)
    assert plan.losses["command"] == pytest.approx(command, rel=1e-5)
    # the plan's motion is its poses': the joints' rates and every acceleration the periodic central differences
    def diff(x):
        return (np.roll(x, -1, 0) - np.roll(x, 1, 0)) * 50.0 / 2

    np.testing.assert_allclose(plan.v[:, 6:], diff(plan.q), atol=1e-9)
    np.testing.assert_allclose(plan.a, diff(plan.v), atol=1e-7)
    decoded = problem.motion(torch.as_tensor(plan.z))
    np.testing.assert_allclose(plan.v[:, :6], decoded["v"][:, :6].numpy(), atol=1e-9)   # the decoded base velocity
    assert plan.losses["joint_rates"] == pytest.approx(
        np.mean(np.sum((decoded["v"][:, 6:].numpy() - plan.v[:, 6:]) ** 2, axis=1)), rel=1e-5)
    verdict = check_dynamic(context.oracle, context.robot, plan.q, plan.g_b, plan.contacts, plan.v, plan.a,
                            context.patch_radius, forces=False, depth=False)["stable"]
    np.testing.assert_array_equal(plan.oracle_feasible, verdict)
    assert plan.summary()["oracle_feasible"] == pytest.approx(verdict.mean())


def test_trot_writes_the_plan_and_both_runs_and_keeps_the_plan(trot_run, tmp_path, capsys):
    data, run = trot_run
    out = tmp_path / "W"
    argv = ["trot", str(run), "--data", str(data.path), "--iterations", "10", "--seconds", "1.5", "--no-render",
            "--quiet", "--out", str(out)]
    assert main(argv) == 0
    report = json.loads((out / "trot.json").read_text())
    assert set(report["runs"]) == {"plan", "command"} and report["plan"]["planned_now"]
    assert report["plan"]["samples"] == 35 and 0.0 <= report["plan"]["oracle_feasible"] <= 1.0
    for name in ("plan", "command"):
        assert (out / name / "locomotion.json").is_file() and (out / name / "locomotion.npz").is_file()
        assert json.loads((out / name / "locomotion.json").read_text())["reference"] == (
            "plan" if name == "plan" else "command")
    assert (out / "plan.npz").is_file() and (out / "trot_plan.png").is_file()
    assert "latent plan" in capsys.readouterr().out
    assert main(argv + ["--no-compare"]) == 0     # the same settings: the kept plan, tracked again
    again = json.loads((out / "trot.json").read_text())
    assert not again["plan"]["planned_now"] and set(again["runs"]) == {"plan"}
    assert again["plan"]["losses"] == report["plan"]["losses"]
    assert again["runs"]["plan"]["forward_distance_m"] == report["runs"]["plan"]["forward_distance_m"]


def test_runs_that_cannot_plan_a_trot_are_refused(trot_run, motion_run, tiny_runs, capsys):
    data, root = tiny_runs
    assert main(["trot", str(root / "latent"), "--data", str(data.path), "--no-render"]) == 2
    assert "not a latent model of motion" in capsys.readouterr().err
    assert main(["trot", str(motion_run[1]) + "-missing", "--no-render"]) == 2
    without_head = trot_run[1].parent / "no-head"
    shutil.copytree(trot_run[1], without_head)
    (without_head / "motion_head.pt").unlink()
    assert main(["trot", str(without_head), "--data", str(trot_run[0].path), "--no-render"]) == 2
    assert "latentctl predictor" in capsys.readouterr().err
    for bad in (["--seconds", "0"], ["--friction", "nan"], ["--rate", "-1"]):
        assert main(["trot", str(trot_run[1]), "--data", str(trot_run[0].path), "--no-render", *bad]) == 2


def test_the_closed_loop_replans_from_the_measured_state(trot_run, tmp_path):
    from latentctl.experiments.trot import ClosedLoopConfig, trot

    data, run = trot_run
    context = open_trot_context(run, data)
    report = trot(context, CyclePlanConfig(iterations=5), seconds=1.2, compare=False, render=False, progress=False,
                  closed_loop=ClosedLoopConfig(rate=10.0, iterations=2, budget=1.0), out=tmp_path / "W")
    c = report["runs"]["plan"]["closed_loop"]
    gait_seconds = report["runs"]["plan"]["fall_time_s"] if report["runs"]["plan"]["fell"] else 1.2
    assert c["replans"] == pytest.approx(10 * gait_seconds, abs=1.5)
    assert c["executed_samples"] == 5 * c["replans"] and c["descent_steps"]["median"] == 2
    assert 0.0 <= c["executed_oracle_feasible"] <= 1.0 and 0.0 <= c["within_period"] <= 1.0
    with np.load(tmp_path / "W" / "plan" / "locomotion.npz") as f:
        np.testing.assert_allclose(np.diff(f["replan_time"]), 0.1, atol=2e-3)   # every 0.1 s of gait time
        assert len(f["replan_seconds"]) == c["replans"]
    with pytest.raises(ValueError, match="ClosedLoopConfig"):
        ClosedLoopConfig(rate=0.0)


def test_a_sequence_of_gaits_is_planned_as_one_and_tracked_on_its_schedule(trot_run, tmp_path, capsys):
    data, run = trot_run
    out = tmp_path / "S"
    assert main(["trot", str(run), "--data", str(data.path), "--sequence", "trot:0.7:0.5:2,crawl:2:0.1:1",
                 "--iterations", "3", "--sequence-iterations", "2", "--no-render", "--quiet", "--out", str(out)]) == 0
    report = json.loads((out / "sequence.json").read_text())
    assert report["plan"]["config"]["iterations"] == 2 and report["plan"]["config"]["kinematic_share"] == 0
    assert report["seconds"] == pytest.approx(3.4) and [s["gait"] for s in report["segments"]] == ["trot", "crawl"]
    assert report["plan"]["samples"] == 170                    # 3.4 s at 50 Hz, one plan
    with np.load(out / "sequence.npz") as f:
        sequence_z = f["z"]
    with np.load(out / "cycle-trot-0.7s-0.5.npz") as f:                    # the trot's own cycle, planned first
        assert f["z"].shape == (35, sequence_z.shape[1])
    with np.load(out / "plan" / "locomotion.npz") as f:       # the run followed the sequence's schedule
        from latentctl.gait import parse_sequence

        np.testing.assert_array_equal(f["scheduled"], parse_sequence("trot:0.7:0.5:2,crawl:2:0.1:1").contacts_at(f["time"]))
    for seg in report["segments"]:
        assert 0.0 <= seg["oracle_feasible"] <= 1.0 and "planned_speed_m_s" in seg
    assert (out / "sequence_plan.png").is_file() and "crawl (2 s) x1" in capsys.readouterr().out
