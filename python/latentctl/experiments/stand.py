"""A pose held standing still on terrain in MuJoCo, beside the oracle's verdict on the same ground: the
check that a planned pose holds on a ramp or a step (`latentctl stand --terrain ramp:DEG|step:HEIGHT`).

The pose is the robot's standing configuration; on a step its front feet are raised by the step's height
(leg IK, the base level). The oracle sees each foot's surface (the ramp's or the step's normal in the base
frame) and gravity in the base frame; MuJoCo holds the pose by joint PD with the oracle's static torques as
feed-forward, on the same friction."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

import latentctl
from latentctl.constants import G_WORLD, RATE_HZ
from latentctl.io import write_json_atomic
from latentctl.robots import default_torque_limit
from latentctl.sim.controllers import PDController
from latentctl.sim.mujoco_sim import Simulation
from latentctl.sim.terrain import Terrain

def stand_pose(robot: latentctl.Robot, terrain: Terrain) -> np.ndarray:
    """Joint angles (nq,) [rad] of the robot standing on `terrain`."""
    if terrain.kind != "step":
        return robot.standing.copy()
    feet = robot.foot_positions(robot.standing)
    feet[[0, 2], 2] += terrain.value  # LF, RF on the step
    q, converged, residual = robot.inverse_kinematics(feet, robot.standing)
    if not converged.all():
        raise ValueError(f"{robot.name} cannot put its front feet on a {terrain.value} m step from standing "
                         f"(IK residual {residual.max():.3g} m)")
    return q


def stand_on_terrain(robot: latentctl.Robot, terrain: Terrain, seconds: float = 2.0, friction: float = 0.5,
                     torque_limit: float | None = None, kp: float | None = None, kd: float | None = None,
                     out: str | os.PathLike | None = None) -> dict[str, Any]:
    """Hold the standing pose on `terrain` for `seconds` [s] in MuJoCo. Returns the oracle's verdict (label,
    margin [m], depth [N] under the pyramid and label under the exact cone) and the simulation's: fell,
    all four feet in contact throughout, and each foot's largest drift from where it settled [m]; written
    to OUT/stand.json when `out` is given (its path under the key "files"). torque_limit [N m] (None: the
    robot's default, `robots.default_torque_limit`) and kp, kd (None: the robot's, `tracking.pd_gains`)."""
    if not (np.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be positive, got {seconds}")
    if torque_limit is None:
        torque_limit = default_torque_limit(robot)
    q = stand_pose(robot, terrain)
    g_b = terrain.rotation().T @ G_WORLD
    up = np.tile([0.0, 0.0, 1.0], (4, 1))  # ramp and step surfaces are parallel to the base's xy plane
    contacts = np.ones(4, dtype=bool)
    oracle = latentctl.StabilityOracle(robot, friction=friction, torque_limit=torque_limit)
    verdict = oracle.check(q, g_b, contacts, margin=True, normals=up)
    exact = latentctl.StabilityOracle(robot, friction=friction, torque_limit=torque_limit, backend="ipopt").check(
        q, g_b, contacts, normals=up)
    sim = Simulation(robot, friction=friction, terrain=terrain)
    steps = int(round(seconds * RATE_HZ))
    result = sim.run(np.tile(q, (steps + 1, 1)), PDController(kp, kd), rate=RATE_HZ,
                     feedforward=np.tile(verdict["torques"], (steps + 1, 1)))
    drift = np.linalg.norm(result.feet_world - result.feet_world[0], axis=2).max(axis=0)
    report = {
        "robot": robot.name, "terrain": str(terrain), "seconds": float(seconds), "friction": float(friction),
        "torque_limit": float(torque_limit), "g_b": g_b.tolist(),
        "oracle": {"stable": bool(verdict["stable"]), "margin_m": float(verdict["margin"]),
                   "depth_n": float(verdict["depth"]), "exact_cone_stable": bool(exact["stable"])},
        "simulation": {"fell": bool(result.fell), "all_feet_in_contact": bool(result.contacts.all()),
                       "foot_drift_m": drift.round(6).tolist(), "max_foot_drift_m": float(drift.max())},
        "latentctl_version": latentctl.__version__,
        "files": [],
    }
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        report["files"] = [str(Path(out) / "stand.json")]
        write_json_atomic(Path(out) / "stand.json", report, indent=2)
    return report


def format_stand(report: dict[str, Any]) -> str:
    o, s = report["oracle"], report["simulation"]
    held = "held" if not s["fell"] and s["max_foot_drift_m"] < 0.002 and s["all_feet_in_contact"] else "did not hold"
    return (f"{report['robot']} standing on {report['terrain']} (mu {report['friction']:g}) for {report['seconds']:g} s\n"
            f"  oracle: {'stable' if o['stable'] else 'unstable'} (pyramid; margin {o['margin_m'] * 1000:.1f} mm, "
            f"depth {o['depth_n']:.2f} N), exact cone {'stable' if o['exact_cone_stable'] else 'unstable'}\n"
            f"  MuJoCo: {held}: largest foot drift {s['max_foot_drift_m'] * 1000:.2f} mm, "
            f"{'all feet in contact' if s['all_feet_in_contact'] else 'a foot lost contact'}"
            f"{', fell' if s['fell'] else ''}" + "".join(f"\nwrote {f}" for f in report["files"]))
