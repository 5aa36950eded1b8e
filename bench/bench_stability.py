"""The analytical stability oracle on the same states: lp (single call and batch), ipopt (exact cone and
pyramid), the feasible-region polygon and the margin; the HiGHS reference LP for scale."""

from __future__ import annotations

import numpy as np
import pytest

import latentctl
from helpers import random_static_states

N_STATES = 200
REF = "ipopt_exact_single"


@pytest.fixture(scope="module")
def static_states(anymal_b):
    return random_static_states(anymal_b, N_STATES, seed=0)


@pytest.fixture(scope="module")
def lp(anymal_b):
    return latentctl.StabilityOracle(anymal_b)


@pytest.mark.benchmark(group="stability oracle")
def test_lp_batch(benchmark, lp, static_states):
    q, g, c = static_states
    benchmark.extra_info.update(states=len(q), ratio_to=REF)
    benchmark(lp.check_batch, q, g, c)


@pytest.mark.benchmark(group="stability oracle")
def test_lp_batch_label_only(benchmark, lp, static_states):
    q, g, c = static_states
    benchmark.extra_info.update(states=len(q), ratio_to=REF)
    benchmark(lp.check_batch, q, g, c, False, False)


@pytest.mark.benchmark(group="stability oracle")
def test_lp_single(benchmark, lp, static_states):
    q, g, c = static_states
    benchmark.extra_info.update(states=len(q), ratio_to=REF)
    benchmark(lambda: [lp.check(q[i], g[i], c[i]) for i in range(len(q))])


@pytest.mark.benchmark(group="stability oracle")
def test_ipopt_exact_single(benchmark, anymal_b, static_states):
    oracle = latentctl.StabilityOracle(anymal_b, backend="ipopt")
    q, g, c = static_states
    n = 20  # Ipopt takes milliseconds per state
    benchmark.extra_info.update(states=n)
    benchmark.pedantic(lambda: [oracle.check(q[i], g[i], c[i]) for i in range(n)], rounds=3, iterations=1)


@pytest.mark.benchmark(group="stability oracle")
def test_ipopt_pyramid_single(benchmark, anymal_b, static_states):
    oracle = latentctl.StabilityOracle(anymal_b, backend="ipopt", cone="pyramid")
    q, g, c = static_states
    n = 20
    benchmark.extra_info.update(states=n, ratio_to=REF)
    benchmark.pedantic(lambda: [oracle.check(q[i], g[i], c[i]) for i in range(n)], rounds=3, iterations=1)


@pytest.mark.benchmark(group="stability oracle")
def test_highs_reference_single(benchmark, anymal_b, static_states):
    from reference import statics as ref
    from reference.pinocchio_ref import PinocchioReference

    pin_ref = PinocchioReference(anymal_b.urdf_path, tuple(anymal_b.foot_names))
    q, g, c = static_states
    n = 20
    inputs = [(pin_ref.foot_positions(q[i]), c[i], pin_ref.center_of_mass(q[i]), anymal_b.total_mass, g[i],
               pin_ref.foot_jacobians(q[i]), pin_ref.gravity_torques(q[i], g[i])) for i in range(n)]
    benchmark.extra_info.update(states=n, ratio_to=REF)
    benchmark.pedantic(lambda: [ref.feasibility_lp(*args) for args in inputs], rounds=3, iterations=1)


@pytest.mark.benchmark(group="feasible region")
def test_feasible_region_single(benchmark, lp, static_states):
    q, g, c = static_states
    n = 50
    benchmark.extra_info.update(states=n)
    regions = benchmark(lambda: [lp.feasible_region(q[i], g[i], c[i]) for i in range(n)])
    benchmark.extra_info["mean_vertices"] = float(np.mean([len(r["vertices"]) for r in regions]))
    benchmark.extra_info["mean_lp_calls"] = float(np.mean([r["lp_calls"] for r in regions]))


@pytest.mark.benchmark(group="feasible region")
@pytest.mark.parametrize("ground", ["flat", "non-coplanar"])
def test_feasible_region_on_terrain(benchmark, anymal_b, lp, ground):
    """The region with every contact on its own tilted surface (up to 30 degrees) against flat ground, on the
    same states: the ratio of the two rows is the cost of terrain."""
    from test_terrain import random_terrain

    q, g, c, normals, friction = random_terrain(anymal_b, 50, seed=0)
    kw = [dict(normals=normals[i], friction=friction[i]) if ground == "non-coplanar" else {} for i in range(len(q))]
    benchmark.extra_info.update(states=len(q))
    regions = benchmark(lambda: [lp.feasible_region(q[i], g[i], c[i], **kw[i]) for i in range(len(q))])
    benchmark.extra_info["mean_vertices"] = float(np.mean([len(r["vertices"]) for r in regions]))
    benchmark.extra_info["mean_lp_calls"] = float(np.mean([r["lp_calls"] for r in regions]))


@pytest.mark.benchmark(group="feasible region")
def test_margin_batch(benchmark, lp, static_states):
    q, g, c = static_states
    benchmark.extra_info.update(states=len(q))
    benchmark(lp.check_batch, q, g, c, True)


# --- gradients (issue 16: the gradient should cost at most twice the label) ---------------------------------

def _batch_case(quantity: str, gradient: bool):
    """One row of the batch gradient groups: the label (or margin) alone, or with its gradient."""
    name = quantity + ("+gradient" if gradient else "")
    return pytest.param(quantity, gradient, id=name,
                        marks=pytest.mark.benchmark(group=f"oracle gradient: {quantity}, batch"))


@pytest.mark.parametrize("quantity,gradient", [_batch_case(k, g) for k in ("depth", "margin") for g in (False, True)])
def test_gradient_batch(benchmark, lp, static_states, quantity, gradient):
    q, g, c = static_states
    benchmark.extra_info.update(states=len(q), ratio_to=f"test_gradient_batch[{quantity}]")
    benchmark(lp.check_batch, q, g, c, margin=quantity == "margin", forces=False, gradient=gradient)


@pytest.mark.benchmark(group="oracle gradient: depth, single call (with forces)")
@pytest.mark.parametrize("gradient", [False, True], ids=["label", "label+gradient"])
def test_depth_single(benchmark, lp, static_states, gradient):
    q, g, c = static_states
    benchmark.extra_info.update(states=len(q), ratio_to="test_depth_single[label]")
    benchmark(lambda: [lp.check(q[i], g[i], c[i], gradient=gradient) for i in range(len(q))])
