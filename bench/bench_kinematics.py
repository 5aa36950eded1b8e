"""Batch kinematics of the C++ core against Pinocchio's Python calls, on the same 1000 states."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest


REF = "pinocchio_loop"


@pytest.fixture(scope="module")
def pin_model(anymal_b):
    model = pin.buildModelFromUrdf(str(anymal_b.urdf_path), pin.JointModelFreeFlyer())
    return model, model.createData(), [model.getFrameId(f) for f in anymal_b.foot_names]


def _full(states: np.ndarray) -> np.ndarray:
    base = np.tile([0, 0, 0, 0, 0, 0, 1.0], (len(states), 1))
    return np.hstack([base, states])


@pytest.mark.benchmark(group="feet+jacobians")
def test_core_batch_feet_jacobians(benchmark, anymal_b, states):
    benchmark.extra_info.update(states=len(states), ratio_to=REF)
    benchmark(lambda: (anymal_b.foot_positions(states), anymal_b.foot_jacobians(states)))


@pytest.mark.benchmark(group="feet+jacobians")
def test_core_single_calls_feet_jacobians(benchmark, anymal_b, states):
    benchmark.extra_info.update(states=len(states), ratio_to=REF)
    benchmark(lambda: [(anymal_b.foot_positions(q), anymal_b.foot_jacobians(q)) for q in states])


@pytest.mark.benchmark(group="feet+jacobians")
def test_pinocchio_loop_feet_jacobians(benchmark, pin_model, states):
    model, data, ids = pin_model
    qs = _full(states)
    rf = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def run():
        for q in qs:
            pin.computeJointJacobians(model, data, q)
            pin.updateFramePlacements(model, data)
            [(data.oMf[i].translation, pin.getFrameJacobian(model, data, i, rf)) for i in ids]

    benchmark.extra_info.update(states=len(states))
    benchmark(run)


@pytest.mark.benchmark(group="com+gravity")
def test_core_batch_com_gravity(benchmark, anymal_b, states):
    g = np.array([0.0, 0.0, -9.81])
    benchmark.extra_info.update(states=len(states), ratio_to=REF)
    benchmark(lambda: (anymal_b.center_of_mass(states), anymal_b.gravity_torques(states, g)))


@pytest.mark.benchmark(group="com+gravity")
def test_pinocchio_loop_com_gravity(benchmark, pin_model, states):
    model, data, _ = pin_model
    qs = _full(states)

    def run():
        for q in qs:
            pin.centerOfMass(model, data, q)
            pin.computeGeneralizedGravity(model, data, q)

    benchmark.extra_info.update(states=len(states))
    benchmark(run)


@pytest.mark.benchmark(group="inverse kinematics")
def test_core_batch_ik(benchmark, anymal_b, states):
    feet = anymal_b.foot_positions(states)
    benchmark.extra_info.update(states=len(states))
    q, ok, _ = benchmark(anymal_b.inverse_kinematics, feet)
    assert ok.all()
