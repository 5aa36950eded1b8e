"""Export the stability path of a trained run (encoder mean and stability head of the latent model, or the
input-space classifier) to the C++ NetworkOracle, which evaluates it without torch."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from torch import nn

from latentctl import _core


def _linear_chain(*modules: nn.Module) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """(weight, bias, elu) of the Linear layers of `modules` in order; ELU marks the layer before it."""
    layers: list[tuple[np.ndarray, np.ndarray, bool]] = []
    flat: list[nn.Module] = []
    for m in modules:
        flat.extend(m if isinstance(m, nn.Sequential) else [m])
    for m in flat:
        if isinstance(m, nn.Linear):
            layers.append((m.weight.detach().numpy().astype(np.float32), m.bias.detach().numpy().astype(np.float32), False))
        elif isinstance(m, nn.ELU):
            if not layers or m.alpha != 1.0:
                raise ValueError("only ELU(alpha=1) after a Linear layer can be exported")
            w, b, _ = layers[-1]
            layers[-1] = (w, b, True)
        else:
            raise ValueError(f"cannot export layer {type(m).__name__}")
    return layers


def export_network(run: str | os.PathLike) -> _core.NetworkOracle:
    """The C++ stability oracle of a run: probabilities equal torch's stability_probability to ~1e-6."""
    from latentctl.models import LatentModel
    from latentctl.models.checkpoint import load_checkpoint

    model, _ = load_checkpoint(run)
    if isinstance(model, LatentModel):
        layers = _linear_chain(model.encoder, model.mu, model.stability_head)
    else:
        layers = _linear_chain(model.trunk, model.stability_out)
    mean = model.standardizer.mean.numpy().astype(np.float32)
    std = model.standardizer.std.numpy().astype(np.float32)
    return _core.NetworkOracle(layers, mean, std)


def export_to_file(run: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Write the run's network oracle to `path` atomically: a failed export leaves the previous file whole."""
    from latentctl.io import atomic_path

    path = Path(path)
    network = export_network(run)
    with atomic_path(path) as tmp:
        network.save(str(tmp))
    return path
