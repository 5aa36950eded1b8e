"""One descent step of a trot's cycle planned in latent space (latentctl.planning.gait_plan, `latentctl trot`): the
kinematic phase's step (decoder, kinematics, the kinematic terms) against the full step (plus the motion head's
features through the core's RNEA derivatives and the dynamic oracle's depth gradient), on ANYmal B's 35-sample
0.7 s trot cycle. A model of motion and a motion head with seeded, untrained weights (the cost does not depend on
them). Times are per step: the closed loop's 60 ms budget over one is the steps it can take."""

from __future__ import annotations

import pytest
import torch

import latentctl
from latentctl import gait as gaits
from latentctl.models import LatentModel, ModelConfig
from latentctl.models.motion_head import MotionHead
from latentctl.planning.gait_plan import CyclePlanConfig, CycleProblem

REF = "test_full_step"


@pytest.fixture(scope="module")
def problem(anymal_b):
    torch.manual_seed(0)
    model = LatentModel(ModelConfig(input_dim=66, forces="none", locomotion=True, motion=True)).eval()
    oracle = latentctl.StabilityOracle(anymal_b, friction=0.5, torque_limit=80.0)
    return CycleProblem(model, anymal_b, gaits.trot(), CyclePlanConfig(), MotionHead().eval(), 80.0, 0.005,
                        oracle=oracle)


def _step(problem: CycleProblem, z: torch.Tensor, feasibility: bool) -> None:
    terms, _ = problem.terms(z, feasibility=feasibility)
    problem.loss(terms, kinematic=not feasibility).backward()


@pytest.mark.benchmark(group="trot: a descent step")
def test_full_step(benchmark, problem):
    z = problem.standing_latent().repeat(problem.n, 1).requires_grad_(True)
    benchmark.extra_info.update(samples=problem.n)
    torch.set_num_threads(1)
    benchmark(_step, problem, z, True)


@pytest.mark.benchmark(group="trot: a descent step")
def test_kinematic_step(benchmark, problem):
    z = problem.standing_latent().repeat(problem.n, 1).requires_grad_(True)
    benchmark.extra_info.update(samples=problem.n, ratio_to=REF)
    torch.set_num_threads(1)
    benchmark(_step, problem, z, False)
