"""`reproduce` runs the whole pipeline into a report and resumes without redoing finished stages; the
bench and export commands work on its run."""

from __future__ import annotations

import numpy as np
import pytest

from latentctl import _core
from latentctl.cli import main
from latentctl.pipeline import reproduce


@pytest.fixture(scope="module")
def tiny_pipeline(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    messages: list[str] = []
    report = reproduce(out, preset="tiny", log=messages.append)
    return out, report, messages


def test_report_builds(tiny_pipeline):
    out, report, messages = tiny_pipeline
    text = report.read_text()
    for section in ("## Dataset", "## Models (test split)", "## Table I: stabilisation", "## Oracle timing",
                    "| latent-AM (beta 0.001, pose head, delta decoding, contact-consistent, margin alpha 0.003) | strict |",
                    "| latent-AM (beta 0.3, latent head, delta decoding, free contacts, bce alpha 0.01) | strict |",
                    "| latent-AM (beta 0.3, latent head, paper decoding, free contacts, bce alpha 0.001) | loose |",
                    "| input-AM (contact-consistent, alpha 0.001) | loose |", "0.72 ms (network) vs 6.56 ms",
                    "## Walking", "| contacts as planned (all four feet / per foot) |"):
        assert section in text, section
    for png in ("latent/figures/latent_kpca.png", "figures/joint_velocity_acceleration.png",
                "figures/trajectory_snapshots.png", "walk/stances.png", "walk/joints.png"):
        assert (out / png).is_file() and png in text
    assert not any("already complete" in m for m in messages)


def test_reproduce_resumes_without_redoing(tiny_pipeline):
    out, report, _ = tiny_pipeline
    stamps = {p: p.stat().st_mtime_ns for p in (out / "latent" / "weights.pt", out / "stab-latent" / "results.json",
                                                out / "bench.json",
                                                out / "walk" / "walk.npz", out / "walk" / "simulation.json")}
    messages: list[str] = []
    reproduce(out, preset="tiny", log=messages.append)
    assert sum("already complete" in m for m in messages) == 14  # every stage
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items())
    with pytest.raises(ValueError, match="holds a 'tiny' run"):
        reproduce(out, preset="quick")


def test_export_and_bench_cli(tiny_pipeline, tmp_path, capsys):
    out, _, _ = tiny_pipeline
    path = tmp_path / "latent.lcnet"
    assert main(["export", str(out / "latent"), "--out", str(path)]) == 0
    net = _core.NetworkOracle.load(str(path))
    assert net.input_dim == 51 and 0.0 <= net.probabilities(np.zeros(51)) <= 1.0
    assert main(["bench", str(out / "input"), "--data", str(out / "data"), "--states", "50"]) == 0
    assert "analytical ipopt (exact cone)" in capsys.readouterr().out
