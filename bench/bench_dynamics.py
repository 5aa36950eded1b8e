"""Inverse dynamics of the floating base (RobotModel.rnea, mass_matrix) against Pinocchio's Python calls, on the
same 1000 states (v and a random, gravity down). Times are per batch of the 1000 states; divide by it for one
state (issue 37's goal: RNEA <= 1 us a state)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

REF = "test_pinocchio_loop_rnea"


@pytest.fixture(scope="module")
def dynamic_states(anymal_b, states):
    rng, n = np.random.default_rng(1), len(states)
    return (states, np.hstack([rng.uniform(-2, 2, (n, 6)), rng.uniform(-5, 5, (n, anymal_b.nq))]),
            np.hstack([rng.uniform(-10, 10, (n, 6)), rng.uniform(-50, 50, (n, anymal_b.nq))]))


@pytest.fixture(scope="module")
def pin_model(anymal_b):
    model = pin.buildModelFromUrdf(str(anymal_b.urdf_path), pin.JointModelFreeFlyer())
    model.gravity.linear = np.array([0.0, 0.0, -9.81])
    return model, model.createData()


def _full(q: np.ndarray) -> np.ndarray:
    return np.hstack([np.tile([0, 0, 0, 0, 0, 0, 1.0], (len(q), 1)), q])


@pytest.mark.benchmark(group="dynamics: rnea")
def test_core_batch_rnea(benchmark, anymal_b, dynamic_states):
    q, v, a = dynamic_states
    benchmark.extra_info.update(states=len(q), ratio_to=REF)
    benchmark(anymal_b.rnea, q, v, a, [0.0, 0.0, -9.81])


@pytest.mark.benchmark(group="dynamics: rnea")
def test_pinocchio_loop_rnea(benchmark, pin_model, dynamic_states):
    model, data = pin_model
    q, v, a = dynamic_states
    qf = _full(q)
    benchmark.extra_info.update(states=len(q))
    benchmark(lambda: [pin.rnea(model, data, qf[i], v[i], a[i]) for i in range(len(qf))])


@pytest.mark.benchmark(group="dynamics: mass matrix")
def test_core_batch_mass_matrix(benchmark, anymal_b, dynamic_states):
    q = dynamic_states[0]
    benchmark.extra_info.update(states=len(q), ratio_to="test_pinocchio_loop_crba")
    benchmark(anymal_b.mass_matrix, q)


@pytest.mark.benchmark(group="dynamics: mass matrix")
def test_pinocchio_loop_crba(benchmark, pin_model, dynamic_states):
    model, data = pin_model
    qf = _full(dynamic_states[0])
    benchmark.extra_info.update(states=len(qf))
    benchmark(lambda: [pin.crba(model, data, x) for x in qf])
