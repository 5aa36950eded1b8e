"""Figures of a stabilisation experiment: maximum joint velocity and acceleration distributions (the
paper's Fig. 6 and 7), a latent trajectory drawn over the 2-D latent map, and top-view snapshots of a decoded
trajectory (feet, support polygon, CoM projection)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np


def _load(res: Path) -> tuple[dict, dict]:
    return json.loads((res / "config.json").read_text()), dict(np.load(res / "trajectories.npz"))


def stabilisation_figures(results: list[str | os.PathLike], out: str | os.PathLike, episode: int = 0) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import latentctl
    from latentctl.analysis.figures import kernel_pca, save_figure
    from latentctl.judge.physics import SPEED_LIMIT, Trajectories
    from latentctl.models import model_outputs
    from latentctl.runs import open_run

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    loaded = [(Path(r), *_load(Path(r))) for r in results]
    for res, meta, data in loaded:
        tr = Trajectories.from_x(data["x"], data["contacts"], meta["x_layout"])
        vel = np.abs(np.diff(tr.q, axis=1)).max(axis=(1, 2)) * meta["rate_hz"]
        acc = np.abs(np.diff(tr.q, n=2, axis=1)).max(axis=(1, 2)) * meta["rate_hz"] ** 2
        label = f"{meta['method']}-AM ({res.name})"
        axes[0].hist(vel, bins=50, alpha=0.6, label=label)
        axes[1].hist(acc, bins=50, alpha=0.6, label=label)
    axes[0].axvline(SPEED_LIMIT, color="k", ls="--", lw=0.8, label="12 rad/s limit")
    axes[0].set_xlabel("max joint velocity per trajectory [rad/s] (strict: from the true state)")
    axes[1].set_xlabel("max joint acceleration per trajectory [rad/s^2]")
    for ax in axes:
        ax.set_ylabel("trajectories")
        ax.legend(fontsize=7)
    paths.append(save_figure(fig, out / "joint_velocity_acceleration.png"))

    latent = [(r, m, d) for r, m, d in loaded if m["method"] == "latent"]
    if latent:
        res, meta, data = latent[0]
        opened = open_run(meta["run"], meta["dataset"])
        model, arrays = opened.model, opened.arrays("test")
        rng = np.random.default_rng(0)
        pick = rng.choice(len(arrays["x"]), size=min(1500, len(arrays["x"])), replace=False)
        mu = model_outputs(model, arrays["x"][pick])["mu"]
        path_z = data["variables"][episode]
        proj = kernel_pca(np.vstack([mu, path_z]).astype(np.float64))
        bg, tz = proj[: len(mu)], proj[len(mu):]
        y = arrays["y"][pick].astype(bool)
        fig, ax = plt.subplots(figsize=(6, 5))
        ax.scatter(bg[~y, 0], bg[~y, 1], s=3, color="tab:red", alpha=0.4, label="unstable (test states)")
        ax.scatter(bg[y, 0], bg[y, 1], s=3, color="tab:green", alpha=0.4, label="stable")
        ax.plot(tz[:, 0], tz[:, 1], color="k", lw=1.5, label=f"latent-AM trajectory (episode {episode})")
        ax.scatter(*tz[0], color="k", marker="o", zorder=3)
        ax.scatter(*tz[-1], color="k", marker="*", s=120, zorder=3)
        ax.set_title("a latent trajectory over the latent map (RBF kernel PCA)")
        ax.legend(fontsize=7)
        paths.append(save_figure(fig, out / "latent_trajectory.png"))

        robot = opened.dataset.robot()
        tr = Trajectories.from_x(data["x"][episode:episode + 1], data["contacts"][episode:episode + 1], meta["x_layout"])
        steps = np.linspace(0, tr.q.shape[1] - 1, 4).astype(int)
        fig, axes = plt.subplots(1, 4, figsize=(14, 3.8), sharex=True, sharey=True)
        contacts = tr.contacts[0]
        for ax, t in zip(axes, steps):
            q, g = tr.q[0, t], tr.g_b[0, t]
            n, t1, t2 = latentctl.ground_frame(g)
            feet = robot.foot_positions(q)
            com = robot.center_of_mass(q)
            poly = latentctl.support_polygon(robot, q, g, contacts)
            ax.fill(np.r_[poly[:, 0], poly[0, 0]], np.r_[poly[:, 1], poly[0, 1]], alpha=0.2, color="tab:blue")
            for k, name in enumerate(latentctl.LEG_NAMES):
                p = feet[k] @ np.stack([t1, t2]).T
                ax.scatter(*p, color="tab:blue" if contacts[k] else "tab:orange", s=30)
                ax.annotate(name, p, fontsize=7)
            c = com @ np.stack([t1, t2]).T
            margin = float(latentctl.support_margin(robot, q, g, contacts))
            ax.scatter(*c, color="tab:green" if margin > 0 else "tab:red", marker="x", s=60)
            ax.set_title(f"step {t} ({t / meta['rate_hz']:.2f} s): margin {1000 * margin:+.0f} mm", fontsize=9)
            ax.set_aspect("equal")
        fig.suptitle(f"decoded trajectory, episode {episode}: feet (orange: swing), support polygon, CoM projection")
        paths.append(save_figure(fig, out / "trajectory_snapshots.png"))
    return paths
