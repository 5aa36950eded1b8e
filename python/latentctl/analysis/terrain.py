"""Feasible regions on terrain (docs/terrain.md): ANYmal on flat ground, on a 15 degree ramp, and with one
foot on a step, each region drawn over the support polygon in the plane normal to gravity.

``python -m latentctl.analysis.terrain docs/img/terrain_regions.png`` redraws the figure."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

import latentctl
from latentctl.constants import G_WORLD

UP = np.tile([0.0, 0.0, 1.0], (4, 1))


def terrain_cases(robot: latentctl.Robot, ramp_deg: float = 15.0, step: float = 0.1) -> dict[str, dict[str, Any]]:
    """Three standing states, as keyword arguments of StabilityOracle.feasible_region: flat ground; all four
    feet on a ramp inclined by `ramp_deg` about the base y axis (the base parallel to it); LF on a step
    `step` [m] high, the other feet on flat ground."""
    theta = np.radians(ramp_deg)
    feet = robot.foot_positions(robot.standing)
    feet[0, 2] += step
    q_step, converged, _ = robot.inverse_kinematics(feet, robot.standing)
    if not converged[0]:
        raise ValueError(f"{robot.name}: LF cannot reach a step of {step} m from standing")
    return {
        "flat ground": dict(q=robot.standing, g_b=G_WORLD, contacts=np.ones(4, bool)),
        f"{ramp_deg:g}° ramp": dict(q=robot.standing, g_b=9.81 * np.array([np.sin(theta), 0.0, -np.cos(theta)]),
                                     contacts=np.ones(4, bool), normals=UP),
        f"LF on a {step * 100:g} cm step": dict(q=q_step, g_b=G_WORLD, contacts=np.ones(4, bool), normals=UP),
    }


def terrain_figure(robot: latentctl.Robot, path: str | Path, friction: float = 0.5, torque_limit: float = 40.0) -> Path:
    """The three regions of terrain_cases side by side (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    oracle = latentctl.StabilityOracle(robot, friction=friction, torque_limit=torque_limit)
    cases = terrain_cases(robot)
    fig, axes = plt.subplots(1, len(cases), figsize=(4.4 * len(cases), 3.6))
    for ax, (title, kw) in zip(axes, cases.items()):
        region = oracle.feasible_region(**kw)
        t1, t2 = region["t1"], region["t2"]
        feet = robot.foot_positions(kw["q"])
        pts = np.stack([feet @ t1, feet @ t2], axis=1)
        hull = latentctl.support_polygon(robot, kw["q"], kw["g_b"], kw["contacts"])
        v = region["vertices"]
        ax.fill(v[:, 0], v[:, 1], color="tab:blue", alpha=0.3, label="feasible region")
        ax.plot(*np.vstack([hull, hull[:1]]).T, "k--", lw=1, label="support polygon")
        ax.plot(pts[:, 0], pts[:, 1], "ko", ms=4)
        ax.plot(*region["com"], "rx", ms=8, label="CoM")
        ax.set_title(f"{title}: margin {region['margin'] * 1000:.0f} mm", fontsize=10)
        ax.set_aspect("equal")
        ax.set_xlabel("along t1 [m]")
    axes[0].set_ylabel("along t2 [m]")
    fig.legend(*axes[0].get_legend_handles_labels(), loc="lower center", ncol=3, fontsize=8)
    fig.subplots_adjust(bottom=0.3, top=0.82, wspace=0.25)
    fig.suptitle(f"{robot.name}: CoM projections along gravity that can be balanced (μ {friction}, "
                 f"{torque_limit:g} N m); regions in the plane normal to gravity", fontsize=10)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


if __name__ == "__main__":
    print(terrain_figure(latentctl.load_robot("anymal_b"), sys.argv[1] if len(sys.argv) > 1 else "terrain_regions.png"))
