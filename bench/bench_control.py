"""The whole stabilisation experiment on the CPU: 1000 episodes x 300 AM steps (latent-AM with delta
decoding, every step decoded; the head on z, and the default pose head through contact-consistent decoding,
which adds forward kinematics, leg IK and their Jacobians at every step), and its physical judgement by the core (strict reading, self-collision at
every step). Needs a trained model: it trains a small one on a small dataset first (not timed), so the
timing is of the experiment's size, not of a good model's results."""

from __future__ import annotations

import pytest

from latentctl.judge.physics import Trajectories, judge
from latentctl.experiments.stabilise import StabiliseConfig, stabilise
from latentctl.data import generate, make_config
from latentctl.training import TrainConfig, train
from latentctl.training.robustify import RobustifyConfig, robustify

EPISODES, STEPS = 1000, 300


def episodes(benchmark) -> int:
    """The experiment's size when timed; 100 episodes when the test command only checks that it runs
    (--benchmark-disable)."""
    return 100 if benchmark.disabled else EPISODES


@pytest.fixture(scope="module")
def setup(tmp_path_factory, anymal_b):
    root = tmp_path_factory.mktemp("control")
    data = generate(make_config(n=8000, shard_size=2000), root / "data", workers=1, progress=False)
    train(data, root / "latent", TrainConfig(epochs=2, pose_head=False), progress=False)
    robustify(root / "latent", data, root / "latent", RobustifyConfig(rounds=0, episodes=50), progress=False)  # pose head
    return data, root / "latent"


#: the paper's head on z with contacts as decoded; the default: the pose head through contact-consistent decoding
HEADS = {"z-head": dict(head="latent", contact="free"), "pose-head-contact-consistent": {}}


@pytest.mark.benchmark(group="stabilisation experiment")
@pytest.mark.parametrize("head", list(HEADS))
def test_latent_am_1000x300(benchmark, setup, head):
    data, run = setup
    cfg = StabiliseConfig(episodes=episodes(benchmark), steps=STEPS, split="train", **HEADS[head])
    benchmark.extra_info.update(episodes=cfg.episodes, steps=STEPS, head=head)
    benchmark.pedantic(stabilise, args=(run, data, cfg), rounds=1, iterations=1)


@pytest.mark.benchmark(group="stabilisation experiment")
def test_judge_1000x300_strict_with_collisions(benchmark, setup, anymal_b):
    data, run = setup
    n = episodes(benchmark)
    res = stabilise(run, data, StabiliseConfig(episodes=n, steps=STEPS, split="train", **HEADS["z-head"]))
    traj = Trajectories.from_x(res.x, res.contacts, res.meta["x_layout"], res.p_stable)
    benchmark.extra_info.update(episodes=n, steps=STEPS)
    benchmark.pedantic(judge, args=(traj, anymal_b), kwargs={"reading": "strict"}, rounds=1, iterations=1)
