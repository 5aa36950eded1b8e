"""Figures of a trained latent model: the latent space projected to 2-D by kernel PCA with an RBF kernel,
coloured by stance and by stability (the paper's Fig. 3 and Fig. 5), and the per-dimension posterior
variance. PNG files, written with matplotlib's Agg backend."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def save_figure(fig, path: Path) -> Path:
    """Lay out, write (PNG, 110 dpi) and close a matplotlib figure; returns the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def kernel_pca(z: np.ndarray, components: int = 2, gamma: float | None = None) -> np.ndarray:
    """RBF kernel PCA of points z (N, d) -> (N, components), by scikit-learn's KernelPCA (dense eigensolver,
    signs fixed by sklearn). gamma [1/length^2] defaults to 1 / median of the squared pairwise distances
    (the median heuristic: 1 / (2 sigma^2) with sigma^2 = median / 2)."""
    from scipy.spatial.distance import pdist
    from sklearn.decomposition import KernelPCA

    if gamma is None:
        gamma = 1.0 / max(float(np.median(pdist(z, "sqeuclidean"))), 1e-12)
    return KernelPCA(components, kernel="rbf", gamma=gamma, eigen_solver="dense").fit_transform(z)


def latent_figures(run: str | os.PathLike, data, points: int = 2000, seed: int = 0) -> list[Path]:
    """Write RUN/figures/latent_kpca.png and posterior_variance.png; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from latentctl.gait import CRAWL, LEGS
    from latentctl.models import ACTIVE_VARIANCE, model_outputs
    from latentctl.runs import open_run

    run = Path(run)
    opened = open_run(run, data)
    model, info = opened.model, opened.info
    if opened.config["kind"] != "latent":
        raise ValueError("figures of the latent space need a latent model run")
    arrays = opened.arrays("test")
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(arrays["x"]), size=min(points, len(arrays["x"])), replace=False)
    out = model_outputs(model, arrays["x"][pick])
    proj = kernel_pca(out["mu"].astype(np.float64))
    figdir = run / "figures"
    figdir.mkdir(exist_ok=True)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.8))
    stance = arrays["stance"][pick]
    cmap = plt.get_cmap("tab10")
    for s in range(CRAWL.num_stances):
        m = stance == s
        name = f"{s}: all down" if not CRAWL.is_swing_stance(s) else f"{s}: {LEGS[CRAWL.swing_foot(s)]} swings"
        axes[0].scatter(proj[m, 0], proj[m, 1], s=4, color=cmap(s), label=name)
    axes[0].set_title("latent space (RBF kernel PCA) by stance")
    axes[0].legend(markerscale=3, fontsize=7, loc="best")
    y = arrays["y"][pick].astype(bool)
    axes[1].scatter(proj[~y, 0], proj[~y, 1], s=4, color="tab:red", label="unstable")
    axes[1].scatter(proj[y, 0], proj[y, 1], s=4, color="tab:green", label="stable")
    axes[1].set_title("latent space by stability label")
    axes[1].legend(markerscale=3, fontsize=8)
    for ax in axes:
        ax.set_xlabel("kPCA 1")
        ax.set_ylabel("kPCA 2")
    fig.suptitle(f"{run.name}: beta {info['train']['beta']}, forces {info['model']['forces']}, {len(pick)} test states")
    kpca_path = save_figure(fig, figdir / "latent_kpca.png")

    variance = np.exp(model_outputs(model, arrays["x"][: min(len(arrays["x"]), 20000)])["logvar"]).mean(axis=0)
    order = np.argsort(variance)
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.bar(np.arange(len(variance)), variance[order], color=["tab:blue" if v < ACTIVE_VARIANCE else "tab:gray" for v in variance[order]])
    ax.axhline(ACTIVE_VARIANCE, color="k", lw=0.8, ls="--", label=f"active below {ACTIVE_VARIANCE}")
    ax.set_xlabel("latent dimension (sorted)")
    ax.set_ylabel("mean posterior variance")
    ax.set_title(f"posterior variance per dimension: {(variance < ACTIVE_VARIANCE).sum()} active of {len(variance)}")
    ax.legend()
    var_path = save_figure(fig, figdir / "posterior_variance.png")
    return [kpca_path, var_path]


def plans_figure(record: dict, path: Path) -> Path:
    """The held-out plans of each form of a dynamic constraint predictor's record (training.predictor,
    RUN/predictor.json), step by step: the share the oracle calls feasible, and the share fooled
    (the head says feasible, the oracle not). PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for name, plans in record["plans"].items():
        curve = plans["test"]["by_step"]
        label = f"{name} (alpha {plans['alpha']:g})"
        axes[0].plot(curve["step"], 100 * np.array(curve["feasible"]), label=label)
        axes[1].plot(curve["step"], 100 * np.array(curve["fooled"]), label=label)
    axes[0].set(xlabel="AM step", ylabel="feasible by the oracle [%]", ylim=(0, 100))
    axes[1].set(xlabel="AM step", ylabel="fooled: head feasible, oracle not [%]", ylim=(0, 100))
    axes[0].legend(fontsize=8)
    fig.suptitle(f"plans from {record['plans']['motion']['test']['episodes']} infeasible held-out states",
                 fontsize=9)
    return save_figure(fig, path)
