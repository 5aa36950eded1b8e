"""Walking: the cost of one descent step of a window (decode + heads + core kinematics + backward), of the
core's differentiable kinematics alone inside it, of planning one full cycle (8 windows x 300 steps x 400
samples), and of tracking that cycle in MuJoCo. Needs a locomotion model: a small one is trained first (not
timed), so the timings are of the problem's size, not of a good model's walk. Times are per sample."""

from __future__ import annotations

import pytest
import torch

from latentctl.planning.kinematics import feet_and_com
from latentctl.experiments.walk import walk
from latentctl.planning.walk.plan import WalkConfig
from latentctl.data import generate, make_config
from latentctl.training import TrainConfig, train

H = 400
REF = "test_core_kinematics_forward_backward"


@pytest.fixture(scope="module")
def loco_run(tmp_path_factory):
    pytest.importorskip("mujoco", reason="MuJoCo is the optional [sim] extra")
    root = tmp_path_factory.mktemp("walk")
    data = generate(make_config(n=4000, shard_size=2000), root / "data", workers=1, progress=False)
    train(data, root / "loco", TrainConfig(epochs=2, locomotion=True), progress=False)
    return root


@pytest.mark.benchmark(group="walk: one descent step, per sample")
def test_core_kinematics_forward_backward(benchmark, anymal_b):
    q = torch.tensor(anymal_b.standing, dtype=torch.float32).repeat(H, 1).requires_grad_(True)

    def step():
        feet, com = feet_and_com(anymal_b, q)
        (feet.sum() + com.sum()).backward()

    benchmark.extra_info.update(states=H, ratio_to=REF)
    benchmark(step)


@pytest.mark.benchmark(group="walk: one descent step, per sample")
def test_window_descent_step(benchmark, loco_run):
    cfg = WalkConfig(cycles=1, horizon=H, iterations=20, support_weight=3e4, contact_weight=3e5,
                     clearance_weight=3e4)
    benchmark.extra_info.update(states=H * cfg.iterations * cfg.windows, ratio_to=REF)
    benchmark.pedantic(walk, args=(loco_run / "loco", cfg), kwargs={"progress": False}, rounds=1, iterations=1)


@pytest.mark.benchmark(group="walk: a cycle")
def test_plan_and_simulate_one_cycle(benchmark, loco_run, tmp_path):
    from latentctl.experiments.walk_sim import simulate_walk

    # Timed: the default plan. Run once with --benchmark-disable (the test command): 5 descent steps a window of
    # 100 samples, the same code path at a sixtieth of the descent and a quarter of the simulated time.
    cfg = WalkConfig(cycles=1) if benchmark.enabled else WalkConfig(cycles=1, iterations=5, horizon=100)

    def plan_and_simulate():
        walk(loco_run / "loco", cfg, out=tmp_path / "walk", progress=False)
        simulate_walk(tmp_path / "walk", render=False, figures=False)

    benchmark.extra_info.update(states=1 + 8 * H)
    benchmark.pedantic(plan_and_simulate, rounds=1, iterations=1)
