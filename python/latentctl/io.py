"""Atomic file writes: every result file is written under a temporary name and then renamed over the
target, so that an interrupted job never leaves a half-written file behind (a rerun finds it whole or not
at all)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def write_json_atomic(path: str | os.PathLike, data: Any, sort_keys: bool = False) -> Path:
    return write_text_atomic(path, json.dumps(data, indent=2, sort_keys=sort_keys) + "\n")


def write_npz_atomic(path: str | os.PathLike, **arrays: np.ndarray) -> Path:
    """Compressed .npz; the temporary name keeps the suffix, which NumPy would otherwise append."""
    path = Path(path)
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)
    return path
