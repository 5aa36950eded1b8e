"""The one writer of result files. Every file is written under a unique temporary name in its own directory,
flushed to disk (fsync), then renamed over the target (`os.replace`, atomic on POSIX), so that an interrupted
job never leaves a half-written file behind: a rerun finds each file whole or not at all. Two writers of the
same file never share a temporary name."""

from __future__ import annotations

import contextlib
import json
import os
import uuid
from pathlib import Path
from typing import Any, Iterator

import numpy as np


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, keep_suffix: bool = False) -> Iterator[Path]:
    """A unique temporary path beside `path` to write to. When the block ends without error the file is
    fsynced and renamed over `path`; on error it is removed. The temporary name ends in '.tmp' (stale ones are
    recognisable), or with `keep_suffix` in '.tmp' + the target's suffix, for writers that choose the format
    by the extension (NumPy's .npz, PIL's .gif)."""
    path = Path(path)
    tag = uuid.uuid4().hex[:12]
    tmp = path.with_name(f"{path.stem}.{tag}.tmp{path.suffix}" if keep_suffix else f"{path.name}.{tag}.tmp")
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json_atomic(path: str | os.PathLike, data: Any, sort_keys: bool = False, indent: int = 2) -> Path:
    return write_text_atomic(path, json.dumps(data, indent=indent, sort_keys=sort_keys) + "\n")


def write_npz_atomic(path: str | os.PathLike, **arrays: np.ndarray) -> Path:
    """Compressed .npz."""
    with atomic_path(path, keep_suffix=True) as tmp:
        np.savez_compressed(tmp, **arrays)
    return Path(path)
