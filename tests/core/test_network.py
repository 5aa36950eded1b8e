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


def _layer_bytes(rows: int, cols: int, elu: int = 1) -> bytes:
    return np.array([rows, cols, elu], np.uint32).tobytes()


def test_hostile_network_files_are_refused_before_allocating(tmp_path):
    """Reliability item 14: a 64-byte file declaring a huge layer allocated 40 GB before reading; NaN
    weights, trailing bytes and paths with NUL were accepted, pathlib.Path refused."""
    import struct

    _, run = _random_run(tmp_path, "input")
    good = export_to_file(run, tmp_path / "good.lcnet")
    assert _core.NetworkOracle.load(good).input_dim == 51  # a pathlib.Path
    data = good.read_bytes()
    header = b"LCNET001" + struct.pack("<II", 2, 1) + np.ones(4, np.float32).tobytes()
    cases = {
        "huge layer": header + _layer_bytes(100_000, 100_000) + b"\0" * 16,  # 64 bytes asking for 40 GB
        "huge input": b"LCNET001" + struct.pack("<II", 4_000_000_000, 1) + b"\0" * 40,
        "many layers": b"LCNET001" + struct.pack("<II", 2, 4_000_000_000) + np.ones(4, np.float32).tobytes(),
    }
    for name, blob in cases.items():
        path = tmp_path / "hostile.lcnet"
        path.write_bytes(blob)
        with pytest.raises(ValueError, match="truncated or declares a .* larger than the file"):
            _core.NetworkOracle.load(path)
    (tmp_path / "trailing.lcnet").write_bytes(data + b"\0\0\0")
    with pytest.raises(ValueError, match="has 3 trailing bytes after its last layer"):
        _core.NetworkOracle.load(tmp_path / "trailing.lcnet")
    nan = bytearray(data)
    nan[16:20] = np.float32(np.nan).tobytes()  # the first mean entry
    (tmp_path / "nan.lcnet").write_bytes(bytes(nan))
    with pytest.raises(ValueError, match="mean and std must be finite"):
        _core.NetworkOracle.load(tmp_path / "nan.lcnet")
    with pytest.raises(ValueError, match="layer 0 has NaN or infinite weights"):
        _core.NetworkOracle([(np.full((1, 3), np.inf, np.float32), np.zeros(1, np.float32), False)],
                            np.zeros(3, np.float32), np.ones(3, np.float32))
    with pytest.raises(ValueError, match="must not contain NUL"):
        _core.NetworkOracle.load(str(good) + "\0.txt")
    with pytest.raises(TypeError, match="os.PathLike"):
        _core.NetworkOracle.load(42)
