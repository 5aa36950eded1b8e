"""States along the reference controller's gaits (`--preset gait`, latentctl.data.gait_states): a simulated trot's
own motion is dynamically feasible by the oracle with contact patches (and not with point feet), the columns are
the contact sets the gait scheduled, the labels are reproduced from the stored motion, the same seed gives the same
bytes, and datasets of other presets keep their fingerprints."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

pytest.importorskip("mujoco", reason="the gait preset simulates in MuJoCo (the [sim] extra)")

import json  # noqa: E402

from latentctl.data import generate, make_config  # noqa: E402
from latentctl.data.config import GAIT_FIELDS  # noqa: E402
from latentctl.experiments.gait_states import GaitStateSampler, contact_code, generate_gait_states  # noqa: E402
from latentctl.support_line import check_dynamic  # noqa: E402

SMALL = dict(n=400, shard_size=200, gait_seconds=2.0)


def _bytes(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.glob("shard-*.parquet"))}


def test_a_simulated_trot_is_feasible_with_patches_and_not_with_point_feet():
    config = make_config("gait", n=200, shard_size=200)
    sampler = GaitStateSampler(config)
    states = sampler.simulate(dict(gait="trot", cycle=0.7, speed=0.8, lateral=0.0, yaw_rate=0.0, push=None))
    two = states["contacts"].sum(axis=1) == 2
    assert 0.5 < two.mean() < 0.9 and len(two) > 250          # a trot at 0.7 s, duty 0.6, from 0.5 s to 2 s ... 4 s
    args = (sampler.labeller.oracle, sampler.robot, states["q"], states["g_b"], states["contacts"], states["v"],
            states["a"])
    patched = check_dynamic(*args, config.patch_radius, forces=False)
    strict = check_dynamic(*args, 0.0, forces=False)
    assert patched["stable"][two].mean() > 0.95 and patched["stable"][~two].mean() > 0.95
    assert strict["stable"][two].mean() < 0.05                # point feet: a knife edge
    # the moment about the diagonal is small against the weight's (510 N over 1 cm: 5 N m)
    assert np.median(np.abs(patched["line_moment"][two])) < 1.0


def test_gait_dataset_columns_labels_and_reproducibility(tmp_path):
    ds = generate_gait_states(make_config("gait", **SMALL), tmp_path / "g", workers=1, progress=False)
    assert ds.gaits and ds.dynamic and not ds.terrain
    c = ds.columns()
    np.testing.assert_array_equal(c["stance"], contact_code(c["contacts"]))
    np.testing.assert_array_equal(c["stance_label"], c["contacts"].astype(np.float32))
    np.testing.assert_array_equal(ds.stance_patterns()[c["stance"]], c["stance_label"])
    assert ds.config["torque_limit"] == pytest.approx(80.0) and ds.config["patch_radius"] == pytest.approx(0.005)
    got = check_dynamic(ds.oracle(), ds.robot(), c["q"], c["g_b"], c["contacts"], c["v"], c["a"],
                        ds.config["patch_radius"], forces=False)
    np.testing.assert_array_equal(got["stable"], c["stable"])
    assert 0.3 < c["stable"].mean() < 0.95 and (c["contacts"].sum(axis=1) == 2).any()
    # the test split is whole shards (runs): no simulated state on both sides
    per_shard = c["test"].reshape(ds.num_shards, -1)
    assert (per_shard.all(axis=1) | ~per_shard.any(axis=1)).all() and per_shard.any() and not per_shard.all()
    runs = [json.loads(pq.read_schema(p).metadata[b"latentctl"])["run"] for p in sorted(ds.path.glob("shard-*.parquet"))]
    assert all(r["gait"] in ("trot", "crawl") for r in runs)
    again = generate_gait_states(make_config("gait", **SMALL), tmp_path / "g2", workers=1, progress=False)
    with pytest.raises(ValueError, match="simulated by the gait controller"):
        generate(make_config("gait", **SMALL), tmp_path / "g3", workers=1, progress=False)
    assert _bytes(again.path) == _bytes(ds.path)
    # the other presets' datasets keep their fingerprints: none of the gait fields enters them
    for preset in ("paper", "dynamic"):
        recorded = make_config(preset).to_dict()
        assert not any(k in recorded for k in GAIT_FIELDS + ("patch_radius",))
    still = make_config("gait", base_velocity=0.0, base_acceleration=0.0, base_angular_acceleration=0.0,
                        joint_velocity=0.0, joint_acceleration=0.0)
    assert still.dynamic                               # unperturbed states along gaits still move
    with pytest.raises(ValueError, match="patch_radius applies to moving states"):
        make_config("paper", patch_radius=0.005)
    with pytest.raises(ValueError, match="motion_source"):
        make_config("gait", motion_source="walks")
    with pytest.raises(ValueError, match="gait_seconds"):
        make_config("gait", gait_seconds=0.1)
