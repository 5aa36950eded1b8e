"""The one writer: results appear whole or not at all, and two writers never share a temporary name."""

from __future__ import annotations

import numpy as np
import pytest

from latentctl.io import atomic_path, write_json_atomic, write_npz_atomic


def test_atomic_writes_leave_no_partial_file(tmp_path):
    target = tmp_path / "result.json"
    write_json_atomic(target, {"a": 1})
    assert target.read_text() == '{\n  "a": 1\n}\n'
    with pytest.raises(RuntimeError, match="interrupted"):
        with atomic_path(target) as tmp:
            tmp.write_text('{"a": ')                         # half a file, then the job dies
            raise RuntimeError("interrupted")
    assert target.read_text() == '{\n  "a": 1\n}\n'           # the old result is whole
    with atomic_path(target) as a, atomic_path(target) as b:  # two writers of one file
        assert a != b and a.parent == b.parent == tmp_path and a.name.endswith(".tmp")
        a.write_text("1")
        b.write_text("2")
    assert target.read_text() == "1"                          # the outer one finished last
    write_npz_atomic(tmp_path / "arrays.npz", x=np.arange(3))
    np.testing.assert_array_equal(np.load(tmp_path / "arrays.npz")["x"], np.arange(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arrays.npz", "result.json"]
