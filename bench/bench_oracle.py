"""The paper's timing claim, measured on the same states: the learned stability oracle (torch eager, single
state and batched; the C++ network oracle, single and batched) against the analytical oracle (lp label,
lp with forces, Ipopt exact cone). The paper: 0.72 ms (network) vs 6.56 ms (analytical), per state.
Weights are random with the paper's sizes (timing does not depend on training)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import latentctl
from latentctl.export import export_network
from latentctl.models import InputClassifier, LatentModel, ModelConfig
from latentctl.training import save_checkpoint
from helpers import random_static_states

N = 1000
REF = "ipopt_exact"


@pytest.fixture(scope="module")
def states(anymal_b):
    q, g, c = random_static_states(anymal_b, N, seed=0)
    oracle = latentctl.StabilityOracle(anymal_b)
    res = oracle.check_batch(q, g, c)
    x = np.hstack([q, anymal_b.foot_positions(q).reshape(N, 12), res["torques"], res["forces"].reshape(N, 12), g])
    return q, g, c, x.astype(np.float32)


@pytest.fixture(scope="module", params=["latent", "input"])
def nets(request, tmp_path_factory, states):
    torch.manual_seed(0)
    cfg = ModelConfig(kind=request.param)
    model = (LatentModel if request.param == "latent" else InputClassifier)(cfg).eval()
    x = torch.as_tensor(states[3])
    model.standardizer.set(x.mean(0), x.std(0))
    run = tmp_path_factory.mktemp(request.param)
    save_checkpoint(run, model, {"dataset": {}, "train": {}})
    return request.param, model, export_network(run)


@pytest.mark.benchmark(group="learned vs analytical oracle")
def test_torch_single(benchmark, nets, states):
    kind, model, _ = nets
    x = torch.as_tensor(states[3][:200])
    benchmark.extra_info.update(states=200, ratio_to=REF)

    def run():
        with torch.no_grad():
            for i in range(len(x)):
                model.stability_probability(x[i:i + 1])

    benchmark(run)


@pytest.mark.benchmark(group="learned vs analytical oracle")
def test_torch_batch(benchmark, nets, states):
    kind, model, _ = nets
    x = torch.as_tensor(states[3])
    benchmark.extra_info.update(states=N, ratio_to=REF)

    def run():
        with torch.no_grad():
            model.stability_probability(x)

    benchmark(run)


@pytest.mark.benchmark(group="learned vs analytical oracle")
def test_cpp_network_single(benchmark, nets, states):
    _, _, net = nets
    x = states[3][:200].astype(np.float64)
    benchmark.extra_info.update(states=200, ratio_to=REF)
    benchmark(lambda: [net.probabilities(row) for row in x])


@pytest.mark.benchmark(group="learned vs analytical oracle")
def test_cpp_network_batch(benchmark, nets, states):
    _, _, net = nets
    benchmark.extra_info.update(states=N, ratio_to=REF)
    benchmark(net.probabilities, states[3])


@pytest.mark.benchmark(group="learned vs analytical oracle")
def test_lp_label_batch(benchmark, anymal_b, states):
    q, g, c, _ = states
    oracle = latentctl.StabilityOracle(anymal_b)
    benchmark.extra_info.update(states=N, ratio_to=REF)
    benchmark(oracle.check_batch, q, g, c, False, False)


@pytest.mark.benchmark(group="learned vs analytical oracle")
def test_lp_label_single(benchmark, anymal_b, states):
    q, g, c, _ = states
    oracle = latentctl.StabilityOracle(anymal_b)
    benchmark.extra_info.update(states=200, ratio_to=REF)
    benchmark(lambda: [oracle.check_batch(q[i], g[i], c[i], False, False) for i in range(200)])


@pytest.mark.benchmark(group="learned vs analytical oracle")
def test_ipopt_exact(benchmark, anymal_b, states):
    q, g, c, _ = states
    oracle = latentctl.StabilityOracle(anymal_b, backend="ipopt")
    benchmark.extra_info.update(states=20)
    benchmark.pedantic(lambda: [oracle.check(q[i], g[i], c[i]) for i in range(20)], rounds=2, iterations=1)
