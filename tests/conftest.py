"""Shared fixtures: the two bundled robots, their Pinocchio references and seeded random states."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
os.environ.setdefault("MUJOCO_GL", "egl")  # before any test imports MuJoCo: offscreen rendering

import latentctl  # noqa: E402
from reference.pinocchio_ref import PinocchioReference  # noqa: E402

ROBOT_NAMES = ("anymal_b", "anymal_c")


@pytest.fixture(scope="session", params=ROBOT_NAMES)
def robot(request) -> latentctl.Robot:
    return latentctl.load_robot(request.param)


@pytest.fixture(scope="session")
def anymal_b() -> latentctl.Robot:
    return latentctl.load_robot("anymal_b")


@pytest.fixture(scope="session")
def pin_ref(robot) -> PinocchioReference:
    return PinocchioReference(robot.urdf_path, tuple(robot.foot_names))


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    """The tests' shared dataset: 960 states of the paper preset in two shards, seed 4 (tests that are about
    generation itself make their own)."""
    from latentctl.data import generate, make_config

    return generate(make_config(n=960, shard_size=480, seed=4), tmp_path_factory.mktemp("tiny") / "data",
                    workers=1, progress=False)


@pytest.fixture(scope="session")
def tiny_runs(tiny_data, tmp_path_factory):
    """`tiny_data`, a beta 0.3 latent model with its pose head (no oracle rounds) and an input classifier,
    without oracle rounds (tests run them)."""
    from latentctl.training import TrainConfig, train

    data, root = tiny_data, tmp_path_factory.mktemp("am")
    train(data, root / "latent", TrainConfig(epochs=40, patience=40, beta=0.3, oracle_rounds=0), progress=False)
    train(data, root / "input", TrainConfig(model="input", epochs=40, patience=40, oracle_rounds=0), progress=False)
    return data, root


#: Fixtures that train a model or run a pipeline: every test using one is `slow` (outside the fast loop)
SLOW_FIXTURES = {"tiny_runs", "loco_run", "latent_run", "tiny_pipeline", "motion_run"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def motion_run(tmp_path_factory):
    """A small gait dataset (800 states of two simulated runs) and a model of motion trained on it: (dataset, run
    directory, the training summary)."""
    pytest.importorskip("mujoco", reason="the gait preset simulates in MuJoCo (the [sim] extra)")
    from latentctl.data import make_config
    from latentctl.experiments.gait_states import generate_gait_states
    from latentctl.training import TrainConfig, train

    root = tmp_path_factory.mktemp("predictor")
    data = generate_gait_states(make_config("gait", n=800, shard_size=400, gait_seconds=2.0), root / "data",
                                workers=1, progress=False)
    summary = train(data, root / "run", TrainConfig(forces="none", locomotion=True, beta=1e-3, epochs=30, patience=30,
                                                   threads=1), progress=False)
    return data, root / "run", summary
