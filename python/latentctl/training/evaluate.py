"""Evaluation of a trained run on the test split: stability accuracy, precision, recall and calibration;
stance accuracy; reconstruction error per block of x in physical units (with the largest joint-angle error
per state); the per-dimension posterior variance and the number of active latent dimensions."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from latentctl.data import Dataset, layout_slices, x_layout
from latentctl.io import write_json_atomic
from latentctl.models import ACTIVE_VARIANCE, LatentModel, model_outputs, stance_from_logits
from latentctl.runs import open_run

UNITS = {"q": "rad", "feet": "m", "tau": "N m", "forces": "N", "g_b": "m/s^2", "com": "m",
         "v": "m/s, rad/s", "a": "m/s^2, rad/s^2"}
def calibration(p: np.ndarray, y: np.ndarray, bins: int = 10) -> dict[str, Any]:
    """Expected calibration error and the reliability table (equal-width bins of predicted probability)."""
    edges = np.linspace(0, 1, bins + 1)
    which = np.clip(np.digitize(p, edges[1:-1]), 0, bins - 1)
    table, ece = [], 0.0
    for b in range(bins):
        m = which == b
        if not m.any():
            continue
        conf, acc = float(p[m].mean()), float(y[m].mean())
        ece += m.mean() * abs(conf - acc)
        table.append({"bin": [float(edges[b]), float(edges[b + 1])], "count": int(m.sum()), "confidence": conf,
                      "frequency": acc})
    return {"ece": float(ece), "reliability": table}


def evaluate_run(run: str | os.PathLike, data: str | os.PathLike | Dataset, split: str = "test") -> dict[str, Any]:
    """Metrics of run `run` on `data`'s split; written to RUN/evaluation.json."""
    run = Path(run)
    opened = open_run(run, data)
    model, info, dataset, cfg = opened.model, opened.info, opened.dataset, opened.config
    arrays = opened.arrays(split)
    out = model_outputs(model, arrays["x"])
    y = arrays["y"].astype(bool)
    pred = out["p_stable"] > 0.5
    tp, fp, fn = int((pred & y).sum()), int((pred & ~y).sum()), int((~pred & y).sum())
    stance_pred = stance_from_logits(torch.as_tensor(out["stance_logits"]),
                                     patterns=torch.as_tensor(dataset.stance_patterns())).numpy()
    metrics: dict[str, Any] = {
        "split": split,
        "states": int(len(y)),
        "same_dataset_as_training": dataset.fingerprint == info["dataset"]["fingerprint"],
        "stability_accuracy": float((pred == y).mean()),
        "stability_precision": tp / (tp + fp) if tp + fp else float("nan"),
        "stability_recall": tp / (tp + fn) if tp + fn else float("nan"),
        "stable_fraction": float(y.mean()),
        "calibration": calibration(out["p_stable"], y.astype(float)),
        "stance_accuracy": float((stance_pred == arrays["stance"]).mean()),
    }
    if "x_rec" in out:
        err = out["x_rec"] - arrays["x"]
        blocks = {}
        for name, cols in layout_slices(x_layout(cfg["forces"], cfg["locomotion"], cfg.get("motion", False))).items():
            e = err[:, cols]
            blocks[name] = {"unit": UNITS[name], "mae": float(np.abs(e).mean()), "rmse": float(np.sqrt((e ** 2).mean()))}
        joint_max = np.abs(err[:, :12]).max(axis=1)
        variance = np.exp(out["logvar"]).mean(axis=0)
        metrics["reconstruction"] = blocks
        metrics["joint_error_max_per_state"] = {"median": float(np.median(joint_max)),
                                                "p95": float(np.percentile(joint_max, 95)), "unit": "rad"}
        metrics["posterior_variance"] = variance.tolist()
        metrics["active_dimensions"] = int((variance < ACTIVE_VARIANCE).sum())
        metrics["active_dimensions_au"] = int((out["mu"].var(axis=0) > 0.01).sum())  # Burda et al.'s AU
    if getattr(model, "pose_head", None) is not None:
        metrics["pose_head"] = pose_head_metrics(model, dataset, split, out["x_rec"])
    write_json_atomic(run / "evaluation.json", metrics)
    return metrics


@torch.no_grad()
def pose_head_metrics(model: LatentModel, dataset: Dataset, split: str, x_rec: np.ndarray) -> dict[str, Any]:
    """Accuracy of the pose head and error of its margin [m] on the split's poses, read two ways: from the
    true joint angles and gravity, and from the reconstruction (decoded q and g_b of the posterior mean, the
    poses latent-AM sees)."""
    import latentctl
    from latentctl.models import pose_features
    from latentctl.models.pose_head import MARGIN_UNIT

    cols = dataset.columns(split)
    robot = dataset.robot()
    sl = layout_slices(x_layout(model.config.forces, model.config.locomotion))
    y = cols["stable"].astype(bool)
    res: dict[str, Any] = {}
    for reading, q, g in (("true pose", cols["q"], cols["g_b"]),
                          ("decoded pose", x_rec[:, sl["q"]].astype(np.float64), x_rec[:, sl["g_b"]].astype(np.float64))):
        feet, com = robot.foot_positions(q), robot.center_of_mass(q)
        f = pose_features(torch.as_tensor(feet), torch.as_tensor(com), torch.as_tensor(g),
                          torch.as_tensor(cols["contacts"])).float()
        logit, margin = model.pose_head(f)
        true_margin = latentctl.support_margin(robot, q, g, cols["contacts"])
        near = np.abs(true_margin) < 0.05
        res[reading] = {"accuracy": float(((logit.numpy() > 0) == y).mean()),
                        "margin_mae_m": float(np.abs(margin.numpy() * MARGIN_UNIT - true_margin)[near].mean())}
    return res


def format_evaluation(m: dict[str, Any]) -> str:
    lines = [
        f"{m['split']} split, {m['states']} states ({100 * m['stable_fraction']:.1f} % stable)"
        + ("" if m["same_dataset_as_training"] else "  [not the dataset the run was trained on]"),
        f"stability: accuracy {100 * m['stability_accuracy']:.2f} %, precision {100 * m['stability_precision']:.2f} %, "
        f"recall {100 * m['stability_recall']:.2f} %, ECE {m['calibration']['ece']:.4f}",
        f"stance:    accuracy {100 * m['stance_accuracy']:.2f} %",
    ]
    if "reconstruction" in m:
        lines.append("reconstruction (posterior mean): " + ", ".join(
            f"{k} MAE {v['mae']:.4g} {v['unit']}" for k, v in m["reconstruction"].items()))
        j = m["joint_error_max_per_state"]
        lines.append(f"largest joint-angle error per state: median {j['median']:.4f} rad, 95th percentile {j['p95']:.4f} rad")
        lines.append(f"active latent dimensions: {m['active_dimensions']} of {len(m['posterior_variance'])} "
                     f"(mean posterior variance < {ACTIVE_VARIANCE}); AU (Var mu > 0.01): {m['active_dimensions_au']}")
    if "pose_head" in m:
        lines.append("pose head: " + "; ".join(
            f"{k}: accuracy {100 * v['accuracy']:.2f} %, margin MAE {1e3 * v['margin_mae_m']:.2f} mm (|margin| < 5 cm)"
            for k, v in m["pose_head"].items()))
    return "\n".join(lines)
