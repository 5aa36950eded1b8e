"""Dataset generation: labels reproduced by the core, kinematics by Pinocchio, byte-identical seeds whatever
the workers, resume after a kill, damaged shards reported by name, stance geometry and the loader."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import latentctl
from latentctl import gait
from latentctl.data import Dataset, generate, make_config
from latentctl.data.dataset import shard_name
from reference.pinocchio_ref import PinocchioReference

SMALL = dict(n=480, shard_size=120)


def _bytes(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.glob("shard-*.parquet"))}


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Dataset:
    return generate(make_config(**SMALL), tmp_path_factory.mktemp("small"), workers=1, progress=False)


# --- geometry of the walk ----------------------------------------------------------------------------------

def test_stance_labels_one_hot_and_two_hot():
    labels = np.stack([gait.CRAWL.stance_label(s) for s in range(8)])
    np.testing.assert_array_equal(labels[0::2], np.eye(4))
    np.testing.assert_array_equal(labels[1::2], np.eye(4) + np.roll(np.eye(4), 1, axis=1))
    assert [gait.LEGS[gait.CRAWL.swing_foot(s)] for s in (1, 3, 5, 7)] == ["LH", "LF", "RH", "RF"]  # footfall order
    assert gait.CRAWL.contacts(3).tolist() == [False, True, True, True]


def test_foothold_offsets():
    L = 0.12
    for k in range(4):
        off = gait.CRAWL.foothold_offsets(2 * k, L)
        np.testing.assert_allclose(sorted(off), np.array([-3, -1, 1, 3]) * L / 8)
        about_to_swing = gait.CRAWL.swing_foot(2 * k + 1)
        assert off[about_to_swing] == pytest.approx(-3 * L / 8)  # rearmost
        swing = gait.CRAWL.foothold_offsets(2 * k + 1, L)
        assert swing[about_to_swing] == pytest.approx(-3 * L / 8 + L / 2)  # mid-swing, L/2 ahead
        nxt = gait.CRAWL.foothold_offsets((2 * k + 2) % 8, L)
        assert nxt[about_to_swing] == pytest.approx(3 * L / 8)  # landed frontmost


# --- the generated data ------------------------------------------------------------------------------------

def test_labels_and_forces_are_reproduced_by_the_core(small):
    c = small.columns()
    robot = latentctl.load_robot(small.config["robot"])
    oracle = latentctl.StabilityOracle(robot, friction=small.config["friction"],
                                       torque_limit=small.config["torque_limit"], cone_edges=small.config["cone_edges"])
    res = oracle.check_batch(c["q"], c["g_b"], c["contacts"], margin=True)
    np.testing.assert_array_equal(res["stable"], c["stable"])
    np.testing.assert_array_equal(res["forces"].reshape(-1, 12), c["forces"])
    np.testing.assert_array_equal(res["torques"], c["tau"])
    np.testing.assert_array_equal(res["margin"], c["margin"])
    f_bal, t_bal = oracle.balance_forces(c["q"], c["g_b"], c["contacts"])
    np.testing.assert_array_equal(f_bal.reshape(-1, 12), c["forces_bal"])
    np.testing.assert_array_equal(t_bal, c["tau_bal"])
    np.testing.assert_array_equal(latentctl.support_margin(robot, c["q"], c["g_b"], c["contacts"]), c["support_margin"])
    # Contact flags and labels follow the stance.
    for s in range(8):
        m = c["stance"] == s
        assert np.all(c["contacts"][m] == gait.CRAWL.contacts(s)) and np.all(c["stance_label"][m] == gait.CRAWL.stance_label(s))


def test_kinematics_match_pinocchio(small):
    c = small.columns()
    robot = latentctl.load_robot(small.config["robot"])
    ref = PinocchioReference(robot.urdf_path, tuple(robot.foot_names))
    feet = np.array([ref.foot_positions(q) for q in c["q"]]).reshape(-1, 12)
    com = np.array([ref.center_of_mass(q) for q in c["q"]])
    np.testing.assert_allclose(c["feet"], feet, atol=1e-9)
    np.testing.assert_allclose(c["com"], com, atol=1e-9)


def test_states_follow_the_sampling_design(small):
    c = small.columns()
    cfg = small.config
    robot = latentctl.load_robot(cfg["robot"])
    assert np.all(np.abs(np.linalg.norm(c["g_b"], axis=1) - 9.81) < 1e-9)
    assert np.all((c["q"] >= robot.lower_limits) & (c["q"] <= robot.upper_limits))
    assert not robot.self_collision(c["q"]).any()
    assert np.abs(c["roll"]).max() <= cfg["tilt_range"] and np.abs(c["pitch"]).max() <= cfg["tilt_range"]
    swing = c["stance"] % 2 == 1
    assert set(np.round(c["swing_height"][swing], 6)) <= set(cfg["swing_heights"]) and np.all(c["swing_height"][~swing] == 0)
    # The feet stand on the ground plane (normal -g_b) at the stance's height: contact feet coplanar.
    n = -c["g_b"] / 9.81
    feet = c["feet"].reshape(-1, 4, 3)
    height = -np.einsum("nkj,nj->nk", feet, n)  # distance below the base along the normal
    for i in range(len(feet)):
        down = c["contacts"][i]
        assert np.ptp(height[i][down]) < 1e-9
        if swing[i]:
            lift = height[i][down].mean() - height[i][~down][0]
            assert lift == pytest.approx(c["swing_height"][i], abs=1e-9)
    # Stances are balanced and both labels appear in every swing stance.
    assert np.all(np.bincount(c["stance"], minlength=8) == len(c["stance"]) // 8)
    for s in (1, 3, 5, 7):
        assert 0.15 < c["stable"][c["stance"] == s].mean() < 0.85


def test_split_is_fixed_and_sized(small):
    c = small.columns()
    assert c["test"].sum() == round(0.2 * SMALL["n"])
    train, test = small.arrays("train"), small.arrays("test")
    assert len(train["x"]) + len(test["x"]) == SMALL["n"]
    assert not set(train["index"]) & set(test["index"])


def test_loader_arrays(small):
    a = small.arrays("train")
    assert a["x"].shape == (len(a["y"]), 51) and a["x"].dtype == np.float32
    assert a["s"].shape == (len(a["y"]), 4)
    c = small.columns("train")
    np.testing.assert_allclose(a["x"][:, 36:48], c["forces"], rtol=1e-6, atol=1e-4)
    bal = small.arrays("train", forces="bal")
    np.testing.assert_allclose(bal["x"][:, 36:48], c["forces_bal"], rtol=1e-6, atol=1e-4)
    assert small.arrays("train", forces="none")["x"].shape[1] == 27
    assert small.arrays("test", locomotion=True)["x"].shape[1] == 54
    with pytest.raises(ValueError, match="forces must be one of"):
        small.arrays("train", forces="lambda")
    with pytest.raises(ValueError, match="split must be"):
        small.columns("val")


def test_summary(small):
    from latentctl.data import summarise

    s = summarise(small)
    assert s["states"] == SMALL["n"] and len(s["per_stance"]) == 8
    assert s["torque_decided_fraction"] < 0.01  # docs/design-learning.md#dataset: at 40 N m the torque limits never bind
    assert set(s["rejections"]) == {"ik", "joint_limits", "self_collision"}


def test_actuation_preset_lets_torques_decide(tmp_path):
    from latentctl.data import summarise

    ds = generate(make_config("actuation", n=800, shard_size=400), tmp_path, workers=1, progress=False)
    s = summarise(ds)
    assert ds.config["torque_limit"] == 20.0 and ds.config["base_height_range"][0] == -0.12
    assert s["torque_decided_fraction"] >= 0.05


# --- reproducibility, resume, damage -----------------------------------------------------------------------

def test_same_seed_is_byte_identical_whatever_the_workers(small, tmp_path):
    two = generate(make_config(**SMALL), tmp_path / "two", workers=2, progress=False)
    assert _bytes(two.path) == _bytes(small.path)
    # generate keeps the columns its validation read: they are the shards' as read afresh
    kept, fresh = two.columns(), Dataset(two.path).columns()
    assert kept.keys() == fresh.keys() and all(np.array_equal(kept[k], fresh[k]) for k in fresh)
    other_seed = generate(make_config(n=120, shard_size=120, seed=1), tmp_path / "seed1", workers=1, progress=False)
    assert _bytes(other_seed.path)[shard_name(0)] != _bytes(small.path)[shard_name(0)]


@pytest.mark.slow
def test_killed_run_resumes_to_the_same_dataset(small, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "latentctl.cli", "generate", "--out", str(out), "--n", str(SMALL["n"]),
           "--shard-size", str(SMALL["shard_size"]), "--workers", "1", "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("shard-*.parquet")):
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    written = list(out.glob("shard-*.parquet"))
    assert 1 <= len(written) < 4, "the kill should land mid-run"
    resumed = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert "resuming" in resumed.stdout + resumed.stderr
    assert _bytes(out) == _bytes(small.path)


def test_damaged_shards_are_reported_by_name(small, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(small.path, copy)
    victim = copy / shard_name(2)
    victim.write_bytes(victim.read_bytes()[: victim.stat().st_size // 2])  # truncated
    ds = Dataset(copy)
    problems = ds.validate()
    assert [p.name for p in problems] == [shard_name(2)] and "corrupt or truncated" in problems[0].reason
    with pytest.raises(ValueError, match=f"shard {shard_name(2)} is corrupt"):
        ds.arrays("train")
    # A shard of another dataset is refused too.
    other = generate(make_config(n=120, shard_size=120, seed=5), tmp_path / "other", workers=1, progress=False)
    shutil.copy(other.path / shard_name(0), copy / shard_name(0))
    assert {p.name for p in ds.validate()} == {shard_name(0), shard_name(2)}
    assert "belongs to another dataset" in ds.validate()[0].reason
    # inspect says so and exits 2; generate regenerates them and the result is identical again.
    from latentctl.cli import main

    assert main(["inspect", str(copy)]) == 2
    generate(make_config(**SMALL), copy, workers=1, progress=False, log=lambda m: None)
    assert _bytes(copy) == _bytes(small.path)


def test_single_byte_flips_in_a_shard_never_pass_silently(small, tmp_path):
    """Reliability item 12: of 300 single-byte flips, 272 had passed as intact, changing joint angles."""
    from latentctl.data.dataset import read_shard

    good = small.shard_path(1).read_bytes()
    want = small.read_shard(1)
    rng = np.random.default_rng(12)
    victim, caught = tmp_path / shard_name(1), 0
    for pos in rng.choice(len(good), 300, replace=False):
        damaged = bytearray(good)
        damaged[pos] ^= 1 << int(rng.integers(8))
        victim.write_bytes(bytes(damaged))
        try:
            table = read_shard(victim, small.fingerprint, small.shard_rows(1), 1)
        except ValueError:
            caught += 1
            continue
        assert table.equals(want), f"a flip at byte {pos} changed the data silently"
    assert caught > 250  # the rest fell on bytes that carry no value (page statistics, padding)


@pytest.mark.parametrize("edit, match", [
    (lambda m: [m], "must hold a JSON object, got a list"),
    (lambda m: {k: v for k, v in m.items() if k != "config"}, "'config' is missing or not a JSON object"),
    (lambda m: {**m, "config": {**m["config"], "shard_size": 0}}, "shard_size must be positive"),
    (lambda m: {**m, "config": {**m["config"], "n": "480"}}, "generation parameter n must be an integer, got '480'"),
    (lambda m: {**m, "config": {k: v for k, v in m["config"].items() if k != "n"}}, r"the config lacks \['n'\]"),
    (lambda m: {**m, "config": {**m["config"], "torque_limit": 20.0}}, "was edited: its config and robot no longer match"),
    (lambda m: {**m, "robot": {**m["robot"], "total_mass": 1.0}}, "was edited"),
    (lambda m: {**m, "fingerprint": 7}, "'fingerprint' is missing or not a JSON string"),
])
def test_damaged_or_edited_dataset_json_is_refused_by_name(small, tmp_path, edit, match, capsys):
    """Reliability item 13: these gave tracebacks, and an edited robot or torque limit went unnoticed."""
    import shutil

    from latentctl.cli import main

    copy = tmp_path / "copy"
    shutil.copytree(small.path, copy)
    meta = json.loads((copy / "dataset.json").read_text())
    (copy / "dataset.json").write_text(json.dumps(edit(meta)))
    with pytest.raises(ValueError, match=match):
        Dataset(copy)
    assert main(["inspect", str(copy)]) == 2
    err = capsys.readouterr().err.strip()
    assert "dataset.json" in err and len(err.splitlines()) == 1


def test_a_directory_named_dataset_json_or_bad_shard_metadata_is_refused(small, tmp_path):
    import pyarrow.parquet as pq

    from latentctl.data.dataset import META_KEY, read_shard

    (tmp_path / "dir" / "dataset.json").mkdir(parents=True)
    with pytest.raises(ValueError, match="dataset.json' is a directory, not a file"):
        Dataset(tmp_path / "dir")
    table = small.read_shard(0)
    for raw in (b"[1, 2]", b"{not json", b"\xff\xfe"):
        path = tmp_path / f"shard-{len(raw)}.parquet"
        pq.write_table(table.replace_schema_metadata({META_KEY: raw}), path)
        with pytest.raises(ValueError, match="metadata is not a JSON object"):
            read_shard(path, small.fingerprint, small.shard_rows(0), 0)


def test_refuses_other_parameters_in_the_same_directory(small):
    with pytest.raises(ValueError, match="holds a dataset made with other parameters.*'seed': \\(0, 3\\)"):
        generate(make_config(**SMALL, seed=3), small.path, workers=1, progress=False)


def test_bad_inputs(tmp_path):
    with pytest.raises(ValueError, match="n must be positive"):
        make_config(n=0)
    with pytest.raises(ValueError, match="gives 50000000000000000 shards, at most 100000"):
        make_config(n=10**20)  # hung after writing dataset.json
    with pytest.raises(ValueError, match="generation parameter friction must be a finite number, got 'high'"):
        make_config(friction="high")
    with pytest.raises(ValueError, match="unknown preset 'fast'"):
        make_config("fast")
    with pytest.raises(ValueError, match=r"unknown generation parameter\(s\) \['steps'\]"):
        make_config(steps=3)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="is not valid JSON"):
        make_config(config_file=bad)
    with pytest.raises(ValueError, match="not a latentctl dataset"):
        Dataset(tmp_path)
    (tmp_path / "dataset.json").write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(ValueError, match="not a latentctl dataset"):
        Dataset(tmp_path)


def test_config_file_and_cli(tmp_path, capsys):
    from latentctl.cli import main

    cfg = tmp_path / "gen.toml"
    cfg.write_text("n = 96\nshard_size = 48\nseed = 2\nstep_length = 0.1\n")
    out = tmp_path / "ds"
    assert main(["generate", "--out", str(out), "--config", str(cfg), "--workers", "1", "--quiet"]) == 0
    ds = Dataset(out)
    assert ds.config["step_length"] == 0.1 and ds.config["n"] == 96 and ds.config["seed"] == 2
    assert ds.metadata["robot"]["name"] == "anymal" and ds.metadata["latentctl_version"] == latentctl.__version__
    assert main(["inspect", str(out)]) == 0
    assert "all 2 shards intact" in capsys.readouterr().out
    assert main(["generate", "--out", str(out), "--n", "-5", "--quiet"]) == 2
    assert "n must be positive" in capsys.readouterr().err
    flagged = tmp_path / "flags"
    assert main(["generate", "--out", str(flagged), "--n", "48", "--shard-size", "48", "--workers", "1", "--quiet",
                 "--set", "swing_heights=[0.0, 0.05]", "--set", "tilt_range=0.05"]) == 0
    assert Dataset(flagged).config["swing_heights"] == [0.0, 0.05] and Dataset(flagged).config["tilt_range"] == 0.05
    assert main(["generate", "--out", str(tmp_path / "x"), "--set", "wobble=1", "--quiet"]) == 2
    assert "unknown generation parameter" in capsys.readouterr().err


def test_terrain_preset_labels_with_each_contacts_surface(tmp_path):
    """Issue 22: per-foot ground heights (steps up to 8 cm) and surface normals (up to 30 degrees), labelled
    with those normals, stored with per-contact friction; reproducible and resumable like the rest."""
    from latentctl.data.generate import _rotation

    ds = generate(make_config("terrain", n=240, shard_size=120), tmp_path / "t", workers=1, progress=False)
    assert ds.terrain and ds.config["step_height"] == 0.08 and ds.config["slope"] == pytest.approx(np.radians(30), abs=1e-4)
    c = ds.columns()
    normals = c["normals"].reshape(-1, 4, 3)
    R = _rotation(c["roll"], c["pitch"])
    up = np.einsum("nij,nkj->nki", R, normals)[..., 2]  # the world z of each normal
    assert np.allclose(np.linalg.norm(normals, axis=2), 1.0) and np.degrees(np.arccos(up)).max() <= 30.0 + 1e-6
    assert np.degrees(np.arccos(up)).max() > 20.0 and np.all(c["friction"] == 0.5)
    heights = np.einsum("nij,nkj->nki", R, c["feet"].reshape(-1, 4, 3))[..., 2]
    spread = np.array([np.ptp(heights[i, c["contacts"][i]]) for i in range(len(heights))])
    assert 0.02 < np.median(spread) and spread.max() <= 0.08 + 1e-9
    got = ds.oracle().check_batch(c["q"], c["g_b"], c["contacts"], normals=normals, friction=c["friction"])
    np.testing.assert_array_equal(got["stable"], c["stable"])
    np.testing.assert_array_equal(got["depth"], c["depth"])
    again = generate(make_config("terrain", n=240, shard_size=120), tmp_path / "t2", workers=2, progress=False)
    assert _bytes(again.path) == _bytes(ds.path)


def test_flat_configs_keep_their_fingerprint(small):
    """The terrain fields enter dataset.json only when set: a flat dataset's fingerprint is unchanged."""
    assert "step_height" not in small.config and "slope" not in small.config
    assert not make_config().terrain and "slope" not in make_config().to_dict()


def test_dynamic_preset_labels_moving_states_with_the_dynamic_oracle(tmp_path):
    """Issue 37: the `dynamic` preset's states carry v and a within its documented bounds, labelled (and their
    forces distributed) by the dynamic oracle, with the label the same pose has at rest beside it;
    reproducible over workers, and datasets at rest keep their fingerprints."""
    from latentctl.data.config import DYNAMIC_FIELDS, PRESETS

    ds = generate(make_config("dynamic", n=240, shard_size=120), tmp_path / "d", workers=1, progress=False)
    assert ds.dynamic and not ds.terrain
    bounds = PRESETS["dynamic"]
    c = ds.columns()
    v, a = c["v"], c["a"]
    assert v.shape == a.shape == (240, 18)
    for block, bound in ((v[:, :6], bounds["base_velocity"]), (v[:, 6:], bounds["joint_velocity"]),
                         (a[:, :3], bounds["base_acceleration"]), (a[:, 3:6], bounds["base_angular_acceleration"]),
                         (a[:, 6:], bounds["joint_acceleration"])):
        assert np.abs(block).max() <= bound and np.abs(block).max() > 0.9 * bound
    oracle = ds.oracle()
    got = oracle.check_batch(c["q"], c["g_b"], c["contacts"], v=v, a=a)
    np.testing.assert_array_equal(got["stable"], c["stable"])
    np.testing.assert_array_equal(got["depth"], c["depth"])
    np.testing.assert_array_equal(got["torques"], c["tau"])
    forces_bal, _ = oracle.balance_forces(c["q"], c["g_b"], c["contacts"], v=v, a=a)
    np.testing.assert_array_equal(forces_bal.reshape(-1, 12), c["forces_bal"])
    at_rest = oracle.check_batch(c["q"], c["g_b"], c["contacts"])["stable"]
    np.testing.assert_array_equal(at_rest, c["stable_at_rest"])
    assert 0.05 < (at_rest != c["stable"]).mean() < 0.5   # the motion decides labels
    again = generate(make_config("dynamic", n=240, shard_size=120), tmp_path / "d2", workers=2, progress=False)
    assert _bytes(again.path) == _bytes(ds.path)
    assert not any(k in make_config().to_dict() for k in DYNAMIC_FIELDS) and not make_config().dynamic
    with pytest.raises(ValueError, match="joint_acceleration must be in"):
        make_config(joint_acceleration=-1.0)
