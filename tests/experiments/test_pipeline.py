"""`reproduce` runs the whole pipeline into a report and resumes without redoing finished stages; the
bench and export commands work on its run."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from latentctl import _core
from latentctl.cli import main
from latentctl.experiments.pipeline import reproduce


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
                    "Maintained solvers, on the problems the lp oracle solves", "| depth LP |",
                    "| latent-AM (beta 0.001, pose head, delta decoding, contact-consistent, margin alpha 0.003) | strict |",
                    "| latent-AM (beta 0.001, oracle head, delta decoding, contact-consistent, margin alpha 0.003) | strict |",
                    "| latent-AM (beta 0.3, latent head, delta decoding, free contacts, bce alpha 0.01) | strict |",
                    "| latent-AM (beta 0.3, latent head, paper decoding, free contacts, bce alpha 0.001) | loose |",
                    "| input-AM (contact-consistent, alpha 0.001) | loose |", "0.72 ms (network) vs 6.56 ms",
                    "## Walking", "| contacts as planned (all four feet / per foot) |", "- **Ran**: the **tiny** preset",
                    "- **Table I, strict protocol**", "| setting | strict: success & feasible (95 % CI) |",
                    "## Appendix: Table I, every column"):
        assert section in text, section
    compact = text[text.index("## Table I"):text.index("## Models")]
    assert compact.count("| latent-AM (") == 4 and compact.count("| input-AM (") == 1  # one row per setting
    for png in ("latent/figures/latent_kpca.png", "figures/joint_velocity_acceleration.png",
                "figures/trajectory_snapshots.png", "walk/stances.png", "walk/joints.png",
                "walk-closed-loop/stances.png"):
        assert (out / png).is_file() and png in text
    assert not any("already complete" in m for m in messages)
    # the trot: states along gaits, the model of motion and its predictor, the planned trot beside the MPC's
    assert "## Trot (planned in latent space" in text and "- **Trot** (MuJoCo, 1.5 s at 0.5 m/s" in text
    assert "dynamic constraint predictor of" in text and "reference controller (MPC plan)" in text
    trot = json.loads((out / "trot" / "trot.json").read_text())
    assert set(trot["runs"]) == {"plan", "command"} and trot["plan"]["config"]["iterations"] == 5
    assert (out / "trot" / "trot_plan.png").is_file() and "trot/trot_plan.png" in text
    assert json.loads((out / "motion" / "run.json").read_text())["model"]["motion"] is True
    assert "closed loop (re-planned from the measured state each window, balance controller)" in text
    # the same push, open loop and closed, in one table with both GIFs; it lands mid-swing of the walk
    assert "### A sideways push mid-swing" in text and "![closed loop, pushed](walk-closed-loop-push/walk.gif)" in text
    for name in ("walk-push", "walk-closed-loop-push"):
        push = json.loads((out / name / "simulation.json").read_text())["metrics"]["pushes"]
        assert len(push) == 1 and push[0]["axis"] == "y" and push[0]["time"] == pytest.approx(5 * 16 / 200)
    # simulate_walk(..., out=) left the unpushed simulation of the same plan where it was
    unpushed = json.loads((out / "walk" / "simulation.json").read_text())
    assert unpushed["metrics"]["pushes"] == [] and not (out / "walk-push" / "walk.npz").exists()
    assert json.loads((out / "walk-push" / "simulation.json").read_text())["walk"] == str(out / "walk")


def test_reproduce_resumes_without_redoing(tiny_pipeline):
    out, report, _ = tiny_pipeline
    stamps = {p: p.stat().st_mtime_ns for p in (out / "latent" / "weights.pt", out / "stab-latent" / "results.json",
                                                out / "bench.json",
                                                out / "walk" / "walk.npz", out / "walk" / "simulation.json",
                                                out / "motion" / "weights.pt", out / "trot" / "trot.json")}
    messages: list[str] = []
    reproduce(out, preset="tiny", log=messages.append)
    assert sum("already complete" in m for m in messages) == 23  # every stage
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
    printed = capsys.readouterr().out
    assert "analytical ipopt (exact cone)" in printed and "| depth LP | 50 | HiGHS dual simplex (SciPy) |" in printed


#: where the browser's screenshot of the report is kept (a test artefact, not committed)
ARTEFACTS = Path(os.environ.get("LATENTCTL_TEST_ARTEFACTS", Path(__file__).resolve().parents[2] / "build" / "test-artefacts"))


def test_html_report_is_self_contained_and_renders_in_chromium(tiny_pipeline):
    out, report, _ = tiny_pipeline
    page = (out / "report.html").read_text()
    sources = re.findall(r'<img [^>]*src="([^"]+)"', page)
    figures = [m for m in re.findall(r"^!\[[^\]]*\]\(([^)]+)\)$", report.read_text(), flags=re.M) if (out / m).is_file()]
    assert len(sources) == len(figures) >= 8 and all(s.startswith("data:image/") for s in sources)
    links = [u for u in re.findall(r'(?:src|href)="([^"]*)"', page) if not u.startswith("data:")]  # base64 may spell "http"
    assert "<table>" in page and "<pre>" in page and not any("http" in u for u in links)
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("no Chromium on this machine (scripts/test.sh installs Debian's)")
    flags = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--virtual-time-budget=10000"]
    url = (out / "report.html").resolve().as_uri()
    dom = subprocess.run(flags + ["--dump-dom", url], capture_output=True, text=True, timeout=120).stdout
    body = re.search(r"<body([^>]*)>", dom).group(1)
    total, loaded = (int(re.search(rf'{k}="(\d+)"', body).group(1)) for k in ("data-images-total", "data-images-loaded"))
    assert total == loaded == len(sources)
    ARTEFACTS.mkdir(parents=True, exist_ok=True)
    shot = ARTEFACTS / "report.png"
    subprocess.run(flags + ["--window-size=1280,2400", f"--screenshot={shot}", url], capture_output=True, timeout=120)
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_markdown_to_html_handles_the_report_subset(tmp_path):
    from latentctl.analysis.html import markdown_to_html

    (tmp_path / "a.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"0" * 16)
    md = "\n".join(["# Title *x*", "", "- **bold** `c<d>`", "- second", "  continued", "", "| h1 | h2 |", "|---|---|",
                    "| a & b | 1 |", "", "```", "<raw>", "```", "", "![fig](a.png)", "", "![gone](missing.png)", "",
                    "para one", "para two"])
    page = markdown_to_html(md, tmp_path)
    assert "<h1>Title <em>x</em></h1>" in page
    assert "<li><strong>bold</strong> <code>c&lt;d&gt;</code></li><li>second continued</li>" in page
    assert "<th>h1</th><th>h2</th>" in page and "<td>a &amp; b</td>" in page and "---" not in page
    assert "<pre>&lt;raw&gt;</pre>" in page and 'src="data:image/png;base64,' in page
    assert "[figure not available: missing.png]" in page and "<p>para one para two</p>" in page
