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


# --- dynamic feasibility beside the static oracle (issue 37: the dynamic label <= 1.5x the static one, batch;
# the acceleration region <= 2x the feasible region) ------------------------------------------------------------

@pytest.fixture(scope="module")
def oracle(anymal_b):
    import latentctl

    return latentctl.StabilityOracle(anymal_b)


@pytest.fixture(scope="module")
def moving_states(anymal_b, states):
    """The shared states with three feet down half the time, and motions of a trot's size: |qd| <= 5 rad/s,
    |qdd| <= 20 rad/s^2, base velocities <= 1 m/s, base accelerations <= 3 m/s^2 (half of them stable)."""
    rng, n = np.random.default_rng(2), len(states)
    contacts = np.ones((n, 4), dtype=bool)
    lifted = rng.random(n) < 0.5
    contacts[np.flatnonzero(lifted), rng.integers(0, 4, size=lifted.sum())] = False
    v = np.hstack([rng.uniform(-1, 1, (n, 6)), rng.uniform(-5, 5, (n, anymal_b.nq))])
    a = np.hstack([rng.uniform(-3, 3, (n, 6)), rng.uniform(-20, 20, (n, anymal_b.nq))])
    return states, contacts, v, a


G = np.array([0.0, 0.0, -9.81])


@pytest.mark.benchmark(group="dynamic feasibility: label (batch)")
def test_static_label_batch(benchmark, oracle, moving_states):
    q, contacts, _, _ = moving_states
    benchmark.extra_info.update(states=len(q))
    benchmark(oracle.check_batch, q, G, contacts, forces=False, depth=False)


@pytest.mark.benchmark(group="dynamic feasibility: label (batch)")
def test_dynamic_label_batch(benchmark, oracle, moving_states):
    q, contacts, v, a = moving_states
    benchmark.extra_info.update(states=len(q), ratio_to="test_static_label_batch")
    benchmark(oracle.check_batch, q, G, contacts, forces=False, depth=False, v=v, a=a)


@pytest.mark.benchmark(group="dynamic feasibility: depth and gradient (batch)")
def test_static_depth_gradient_batch(benchmark, oracle, moving_states):
    q, contacts, _, _ = moving_states
    benchmark.extra_info.update(states=len(q))
    benchmark(oracle.check_batch, q, G, contacts, forces=False, gradient=True)


@pytest.mark.benchmark(group="dynamic feasibility: depth and gradient (batch)")
def test_dynamic_depth_gradient_batch(benchmark, oracle, moving_states):
    q, contacts, v, a = moving_states
    benchmark.extra_info.update(states=len(q), ratio_to="test_static_depth_gradient_batch")
    benchmark(oracle.check_batch, q, G, contacts, forces=False, gradient=True, v=v, a=a)


REGION_STATES = 100


@pytest.mark.benchmark(group="dynamic feasibility: region")
def test_feasible_region(benchmark, oracle, moving_states):
    q = moving_states[0][:REGION_STATES]
    benchmark.extra_info.update(states=len(q))
    benchmark(lambda: [oracle.feasible_region(x, G, np.ones(4, dtype=bool)) for x in q])


@pytest.mark.benchmark(group="dynamic feasibility: region")
def test_acceleration_region(benchmark, oracle, moving_states):
    q = moving_states[0][:REGION_STATES]
    benchmark.extra_info.update(states=len(q), ratio_to="test_feasible_region")
    benchmark(lambda: [oracle.acceleration_region(x, G, np.ones(4, dtype=bool)) for x in q])


@pytest.mark.benchmark(group="dynamic feasibility: peer (single query, friction only)")
def test_dynamic_label_single_ours(benchmark, anymal_b, moving_states):
    import latentctl

    q, contacts, _, _ = moving_states
    cdd = np.random.default_rng(3).uniform(-3, 3, (len(q), 3))
    friction_only = latentctl.StabilityOracle(anymal_b, torque_limit=np.inf, cone_edges=16)
    benchmark.extra_info.update(states=len(q))
    benchmark(lambda: [friction_only.check(q[i], G, contacts[i], com_acceleration=cdd[i], forces=False)["stable"]
                       for i in range(len(q))])


@pytest.mark.benchmark(group="dynamic feasibility: peer (single query, friction only)")
def test_dynamic_label_single_hpp(benchmark, anymal_b, moving_states):
    from latentctl.timing.solvers import hpp_labels, load_hpp

    hpp = load_hpp()
    if hpp is None:
        pytest.skip("hpp-centroidal-dynamics is the optional [peers] extra")
    q, contacts, _, _ = moving_states
    cdd = np.random.default_rng(3).uniform(-3, 3, (len(q), 3))
    normals = np.tile(-G / 9.81, (len(q), 4, 1))
    benchmark.extra_info.update(states=len(q), ratio_to="test_dynamic_label_single_ours")
    benchmark.pedantic(hpp_labels, args=(hpp, anymal_b, q, np.tile(G, (len(q), 1)), contacts, normals, 0.5, 16),
                       kwargs=dict(com_acceleration=cdd), rounds=1, iterations=1)


# --- the dynamic constraint predictor's forms, on the same states (half on a trot's diagonal) ------------------
PREDICTOR_REF = "test_check_dynamic_with_patches"


@pytest.fixture(scope="module")
def moving_contacts(dynamic_states):
    n = len(dynamic_states[0])
    return np.where((np.arange(n) % 2 == 0)[:, None], [True, False, False, True], [True, True, True, True])


@pytest.mark.benchmark(group="dynamics: predictor")
def test_check_dynamic_with_patches(benchmark, anymal_b, dynamic_states, moving_contacts):
    import latentctl
    from latentctl.support_line import check_dynamic

    q, v, a = dynamic_states
    g = np.tile([0.0, 0.0, -9.81], (len(q), 1))
    oracle = latentctl.StabilityOracle(anymal_b, torque_limit=80.0)
    benchmark.extra_info.update(states=len(q))
    benchmark(check_dynamic, oracle, anymal_b, q, g, moving_contacts, v, a, 0.005, forces=False, depth=False)


@pytest.mark.benchmark(group="dynamics: predictor")
@pytest.mark.parametrize("gradient", [False, True], ids=["forward", "gradient"])
def test_motion_head(benchmark, anymal_b, dynamic_states, moving_contacts, gradient):
    import torch

    from latentctl.models.motion_head import MotionHead
    from latentctl.planning.dynamics import motion_features

    q, v, a = (torch.tensor(x, requires_grad=gradient) for x in dynamic_states)
    g = torch.tensor(np.tile([0.0, 0.0, -9.81], (len(q), 1)))
    contacts = torch.as_tensor(moving_contacts)
    head = MotionHead()

    def run():
        logit = head(motion_features(anymal_b, 80.0, 0.005, q, g, v, a, contacts).float())
        if gradient:
            logit.sum().backward()

    benchmark.extra_info.update(states=len(q), ratio_to=PREDICTOR_REF)
    benchmark(run)
