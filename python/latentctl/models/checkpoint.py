"""A trained model on disk, the files of a run directory: the weights (torch tensors only, loaded with
weights_only=True) and run.json (model config, normalisation, training record, dataset fingerprint).
Loading never executes code from the files. `latentctl.runs` opens a run together with its dataset."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import torch

import latentctl
from latentctl.io import atomic_path, write_json_atomic
from latentctl.models.latent import ModelConfig, build_model

WEIGHTS = "weights.pt"
CONFIG = "run.json"


def save_checkpoint(run_dir: Path, model: torch.nn.Module, info: dict[str, Any]) -> None:
    """Write weights and run.json atomically (temporary names, then rename)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    with atomic_path(run_dir / WEIGHTS) as tmp:
        torch.save({k: v.detach().cpu() for k, v in model.state_dict().items()}, tmp)
    meta = dict(info, model=model.config.to_dict(), latentctl_version=latentctl.__version__)
    write_json_atomic(run_dir / CONFIG, meta, sort_keys=True)


def load_checkpoint(run_dir: str | os.PathLike, device: str = "cpu") -> tuple[torch.nn.Module, dict[str, Any]]:
    """Rebuild the model of a run. Raises ValueError naming the file for a missing or foreign run, a run.json
    that is not a valid description, or weights that are not tensors, do not fit the recorded architecture,
    or are not finite. The architecture is checked against the weights' shapes before anything is allocated
    for it (a hostile run.json could otherwise ask for terabytes)."""
    run_dir = Path(run_dir)
    cfg_path, w_path = run_dir / CONFIG, run_dir / WEIGHTS
    if not cfg_path.is_file() or not w_path.is_file():
        raise ValueError(f"'{run_dir}' is not a latentctl run (expected {CONFIG} and {WEIGHTS})")
    try:
        info = json.loads(cfg_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise ValueError(f"'{cfg_path}' is not a valid run description: {type(e).__name__}: {e}") from None
    if not isinstance(info, dict) or not isinstance(info.get("model"), dict):
        raise ValueError(f"'{cfg_path}' is not a valid run description: expected a JSON object with a 'model' object")
    try:
        model_cfg = ModelConfig(**info["model"])
    except (TypeError, ValueError) as e:
        raise ValueError(f"'{cfg_path}' is not a valid run description: {e}") from None
    try:
        state = torch.load(w_path, map_location=device, weights_only=True)
    except Exception as e:
        raise ValueError(f"'{w_path}' could not be read as tensors: {e}") from None
    if not isinstance(state, dict) or not all(isinstance(k, str) and isinstance(v, torch.Tensor)
                                              for k, v in state.items()):
        raise ValueError(f"'{w_path}' does not hold a model's weights (expected a dict of named tensors)")
    with torch.device("meta"):  # shapes only: no memory
        expected = {k: tuple(v.shape) for k, v in build_model(model_cfg).state_dict().items()}
    got = {k: tuple(v.shape) for k, v in state.items()}
    if got != expected:
        wrong = sorted(set(got) ^ set(expected)) or [k for k in expected if got[k] != expected[k]]
        raise ValueError(f"the weights in '{w_path}' do not fit the model described in {CONFIG} "
                         f"({model_cfg.kind}, input_dim {model_cfg.input_dim}): first mismatch at '{wrong[0]}' "
                         f"(weights {got.get(wrong[0])}, model {expected.get(wrong[0])})")
    bad = [k for k, v in state.items() if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        raise ValueError(f"the weights in '{w_path}' hold NaN or infinite values (first in '{bad[0]}'): the "
                         "training diverged or the file is damaged")
    model = build_model(model_cfg)
    model.load_state_dict(state)
    return model.to(device).eval(), info
