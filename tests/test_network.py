"""The C++ network oracle matches torch (latent model and input classifier), saves and loads exactly, and
refuses bad input and files."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from latentctl import _core
from latentctl.export import export_network, export_to_file
from latentctl.models import InputClassifier, LatentModel, ModelConfig
from latentctl.training import save_checkpoint


def _random_run(tmp_path, kind: str):
    torch.manual_seed(0)
    cfg = ModelConfig(kind=kind)
    model = LatentModel(cfg) if kind == "latent" else InputClassifier(cfg)
    gen = torch.Generator().manual_seed(1)
    model.standardizer.set(torch.randn(51, generator=gen), torch.rand(51, generator=gen) + 0.5)
    for p in model.parameters():  # scale weights so the logits spread over both classes
        p.data.mul_(1.5)
    save_checkpoint(tmp_path / kind, model, {"dataset": {}, "train": {}})
    return model, tmp_path / kind


@pytest.mark.parametrize("kind", ["latent", "input"])
def test_cpp_network_matches_torch(tmp_path, kind):
    model, run = _random_run(tmp_path, kind)
    net = export_network(run)
    x = (torch.randn(2000, 51, generator=torch.Generator().manual_seed(2)) * 2.0 * model.standardizer.std
         + model.standardizer.mean)
    with torch.no_grad():
        want = model.stability_probability(x).numpy()
    got = net.probabilities(x.numpy().astype(np.float64))
    assert got.shape == (2000,) and 0.05 < (want > 0.5).mean() < 0.95
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert net.probabilities(x[0].numpy()) == pytest.approx(float(want[0]), abs=1e-5)
    path = export_to_file(run, tmp_path / f"{kind}.lcnet")
    loaded = _core.NetworkOracle.load(str(path))
    np.testing.assert_array_equal(loaded.probabilities(x.numpy()), got)


def test_bad_network_input(tmp_path):
    _, run = _random_run(tmp_path, "latent")
    net = export_network(run)
    with pytest.raises(ValueError, match=r"x: expected shape \(51,\)"):
        net.probabilities(np.zeros((3, 50)))
    with pytest.raises(ValueError, match="x: contains NaN"):
        net.probabilities(np.full(51, np.nan))
    bad = tmp_path / "bad.lcnet"
    bad.write_bytes(b"not a network")
    with pytest.raises(ValueError, match="not a latentctl network file|truncated"):
        _core.NetworkOracle.load(str(bad))
    with pytest.raises(ValueError, match="does not chain"):
        _core.NetworkOracle([(np.zeros((4, 3), np.float32), np.zeros(4, np.float32), True),
                             (np.zeros((1, 5), np.float32), np.zeros(1, np.float32), False)],
                            np.zeros(3, np.float32), np.ones(3, np.float32))
