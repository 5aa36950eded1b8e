"""Physics validation of a planned walk (`latentctl simulate WALK`): MuJoCo tracks the planned joint
trajectory with PD control (plus, by default, the planned static joint torques as feed-forward, as a real
robot's controller would), on flat ground with the oracle's friction coefficient.

Reported: forward distance (per cycle), base height and attitude over time against documented bounds, falls,
foot contacts against the planned contacts, foot slip in the world while a foot is planned in contact, joint
tracking error, joint speeds, and the oracle's verdict on every planned pose (from the plan). Plots and a
rendered GIF show the result.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

import latentctl
from latentctl.constants import RATE_HZ
from latentctl.judge.physics import SLIP_TOLERANCE  # [m] sliding over a contact phase still counted as held
from latentctl.planning.walk.contacts import contact_phases
from latentctl.data.config import robot_from
from latentctl.io import atomic_path, write_json_atomic, write_npz_atomic
from latentctl.robots import relative_size
from latentctl.sim.mujoco_sim import Push, Simulation, SimulationResult
from latentctl.sim.terrain import Terrain
from latentctl.sim.controllers import TrackingConfig, describe_tracking, make_controller

#: "walks without falling": bounds on the base over the whole walk (documented in docs/walking.md)
HEIGHT_TOLERANCE = 0.06   #: [m] |base height - standing height| (ANYmal B's; scaled with the standing height)
TILT_LIMIT = 0.2          #: [rad] |roll|, |pitch|


def load_walk(walk_dir: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """(arrays of walk.npz, walk.json) of a walk directory, with a clear error for anything else."""
    walk_dir = Path(walk_dir)
    meta_path, npz = walk_dir / "walk.json", walk_dir / "walk.npz"
    if not meta_path.exists() or not npz.exists():
        raise ValueError(f"{walk_dir}: not a walk directory (expected walk.json and walk.npz from `latentctl walk`)")
    meta = json.loads(meta_path.read_text())
    if meta.get("format") != "latentctl-walk":
        raise ValueError(f"{meta_path}: not a latentctl walk (format {meta.get('format')!r})")
    return dict(np.load(npz)), meta


def walk_metrics(sim: SimulationResult, plan: dict[str, np.ndarray], rate: float, cycle_samples: int,
                 height_scale: float = 1.0) -> dict[str, Any]:
    """Everything `latentctl simulate` reports, from the simulated signals and the plan. height_scale: the
    robot's standing height relative to ANYmal B's (the base-height bound scales with it)."""
    planned = plan["contacts"].astype(bool)
    contacts = sim.contacts
    # against the height at which the standing pose (the walk's first) just touches the floor, unloaded
    height_dev = sim.base_position[:, 2] - sim.info["touch_height"]
    tilt = np.abs(sim.base_rpy[:, :2])
    # slip: the path length of the contact's material point along the floor over each planned contact phase
    sliding = np.linalg.norm(sim.contact_slip()[:, :, :2], axis=2)                # (T-1, 4)
    phases = contact_phases(planned)
    slips = np.array([sliding[a:b - 1, f].sum() for f, a, b in phases])
    # a phase is held when the foot slid less than SLIP_TOLERANCE and touched the floor 90 % of the time
    # (a foot that hops or drags in the air slides at no contact, which the slip alone would not see)
    touching = np.array([contacts[a:b, f].mean() for f, a, b in phases])
    # the foot frame's own excursion over the phase, rolling included (what the prototype reported)
    excursion = np.array([np.linalg.norm(sim.feet_world[a:b, f, :2] - sim.feet_world[a, f, :2], axis=1).max()
                          for f, a, b in phases])
    swing = ~planned
    travel = np.linalg.norm(np.diff(sim.feet_world[:, :, :2], axis=0), axis=2)   # (T-1, 4)
    held = planned[1:] & planned[:-1]
    err = sim.q - plan["q"]
    speed = np.abs(np.diff(plan["q"], axis=0)) * rate
    speed_sim = np.abs(np.diff(sim.q, axis=0)) * rate
    x = sim.base_position[:, 0]
    n_cycles = (len(x) - 1) // cycle_samples
    per_cycle = [float(x[(k + 1) * cycle_samples] - x[k * cycle_samples]) for k in range(n_cycles)]
    height_bound = HEIGHT_TOLERANCE * height_scale
    within = bool(np.abs(height_dev).max() <= height_bound and tilt.max() <= TILT_LIMIT)
    return {
        "fell": bool(sim.fell), "fall_time_s": sim.fall_time,
        "forward_distance_m": sim.forward_distance, "distance_per_cycle_m": per_cycle,
        "lateral_drift_m": float(sim.base_position[-1, 1] - sim.base_position[0, 1]),
        "yaw_drift_rad": float(sim.base_rpy[-1, 2] - sim.base_rpy[0, 2]),
        "base_height_deviation_m": {"min": float(height_dev.min()), "max": float(height_dev.max())},
        "max_abs_roll_rad": float(tilt[:, 0].max()), "max_abs_pitch_rad": float(tilt[:, 1].max()),
        "within_bounds": within, "bounds": {"height_m": height_bound, "tilt_rad": TILT_LIMIT},
        "walked": bool(not sim.fell and within and per_cycle and min(per_cycle) > 0),
        "contact_agreement_feet": float((contacts == planned).mean()),
        "contact_agreement_all_feet": float((contacts == planned).all(axis=1).mean()),
        "planned_contact_in_contact": float(contacts[planned].mean()),
        "planned_swing_in_air": float((~contacts[swing]).mean()) if swing.any() else 1.0,
        "slip_per_contact_phase_m": {"median": float(np.median(slips)), "p95": float(np.percentile(slips, 95)),
                                     "max": float(slips.max())},
        "contact_phases_held": float(((slips <= SLIP_TOLERANCE) & (touching >= 0.9)).mean()),
        "contact_phases_touching_90pct": float((touching >= 0.9).mean()),
        "foot_excursion_per_contact_phase_m": {"median": float(np.median(excursion)), "max": float(excursion.max())},
        "foot_travel_while_planned_in_contact_m": [float(v) for v in (travel * held).sum(axis=0)],
        "foot_travel_total_m": [float(v) for v in travel.sum(axis=0)],
        "tracking_error_rad": {"rms": float(np.sqrt(np.mean(err ** 2))), "max": float(np.abs(err).max())},
        "max_planned_joint_speed_rad_s": float(speed.max()),
        "max_simulated_joint_speed_rad_s": float(speed_sim.max()),
        "planned_poses_stable_by_oracle": float(plan["oracle_stable"].mean()),
    }


def retime_plan(plan: dict[str, np.ndarray], horizon: int, new_horizon: float) -> dict[str, np.ndarray]:
    """The plan played at another pace: each window of `horizon` samples stretched or squeezed to
    round(new_horizon) samples at the same rate. Real arrays are interpolated linearly in time; flags and
    labels (bool, integer) take the nearest earlier sample."""
    if not (np.isfinite(new_horizon) and round(new_horizon) >= 2):
        raise ValueError(f"transition_seconds: at least 2 samples per stance transition expected, got {new_horizon:.3g}")
    new = int(round(new_horizon))
    T = len(plan["q"])
    positions = np.arange(int(round((T - 1) * new / horizon)) + 1) * (horizon / new)       # in old samples
    lo = np.minimum(positions.astype(int), T - 1)
    hi, w = np.minimum(lo + 1, T - 1), positions - lo
    out = {}
    for k, v in plan.items():
        if v.ndim == 0 or len(v) != T:
            out[k] = v
        elif np.issubdtype(v.dtype, np.floating):
            ww = w.reshape((-1,) + (1,) * (v.ndim - 1))
            out[k] = (1 - ww) * v[lo] + ww * v[hi]
        else:
            out[k] = v[lo]
    return out


class RenderingUnavailable(RuntimeError):
    """No OpenGL context for offscreen rendering on this machine (no EGL or OSMesa library)."""


def render_gif(sim: Simulation, result: SimulationResult, path: Path, fps: float = 10.0, size=(320, 240),
               rate: float = RATE_HZ, speedup: float = 2.0, colors: int = 64,
               seconds: tuple[float, float] | None = None) -> Path:
    """Replay the simulated states offscreen (MUJOCO_GL=egl by default, set by latentctl.sim) into an
    animated GIF played `speedup` times faster than real time, `fps` frames per second, a palette of
    `colors`; `seconds` (t0, t1): only that part of the walk. Raises RenderingUnavailable when no OpenGL
    context can be made."""
    first, last = (0, len(result.time)) if seconds is None else np.searchsorted(result.time, seconds)
    if last <= first:
        raise ValueError(f"gif seconds {seconds}: no simulated sample in that span (0 to {result.time[-1]:.1f} s)")
    import mujoco
    from PIL import Image

    m, d = sim.model, sim.data
    try:
        renderer = mujoco.Renderer(m, height=size[1], width=size[0])
    except Exception as exc:  # MuJoCo raises several types when no OpenGL context can be made
        raise RenderingUnavailable(f"offscreen rendering unavailable (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): "
                                   f"{exc}") from exc
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance, camera.elevation, camera.azimuth = 2.0, -20.0, 120.0
    frames = []
    every = max(1, int(round(rate * speedup / fps)))
    for i in range(first, last, every):
        d.qpos[:3] = result.base_position[i]
        d.qpos[3:7] = result.quaternion[i]
        d.qpos[sim.qadr] = result.q[i]
        mujoco.mj_forward(m, d)
        camera.lookat[:] = [result.base_position[i, 0], result.base_position[i, 1], 0.3]
        renderer.update_scene(d, camera)
        frames.append(Image.fromarray(renderer.render()).quantize(colors, method=Image.Quantize.MEDIANCUT))
    renderer.close()
    with atomic_path(path, keep_suffix=True) as tmp:
        frames[0].save(tmp, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0, optimize=True)
    return path


def walk_figures(sim: SimulationResult, plan: dict[str, np.ndarray], robot: latentctl.Robot, out: Path) -> list[Path]:
    """joints.png (planned and simulated joint angles), stances.png (planned stance, predicted stance
    probabilities, planned and simulated contacts), base.png (base position and attitude)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from latentctl.analysis.figures import save_figure

    t = plan["time"]
    paths = []
    fig, axes = plt.subplots(4, 1, figsize=(10, 9), sharex=True)
    for leg, ax in enumerate(axes):
        for k in robot.leg_joints(leg):  # the model's joint order need not follow the legs (Unitree: FL, FR, RL, RR)
            line, = ax.plot(t, plan["q"][:, k], lw=1.2, label=f"{robot.joint_names[k]} planned")
            ax.plot(t, sim.q[:, k], lw=0.8, ls="--", color=line.get_color(), label="simulated")
        ax.set_ylabel(f"{latentctl.LEG_NAMES[leg]} ({robot.leg_names[leg]}) [rad]")
        ax.legend(fontsize=6, ncol=6, loc="upper right")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle("joint trajectories: planned (solid) and tracked in MuJoCo (dashed)")
    paths.append(save_figure(fig, out / "joints.png"))

    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    axes[0].step(t, plan["planned_stance"], where="post", label="planned", lw=1.5)
    axes[0].step(t, plan["predicted_stance"], where="post", label="stance head", lw=0.8, ls="--")
    axes[0].set_ylabel("stance")
    axes[0].set_yticks(range(8))
    axes[0].legend(fontsize=7)
    for k in range(4):
        axes[1].plot(t, plan["p_stance"][:, k], lw=1, label=f"output {k}")
    axes[1].plot(t, plan["p_stable"], color="k", lw=1, label="p(stable)")
    axes[1].set_ylabel("probability")
    axes[1].legend(fontsize=7, ncol=5)
    for f in range(4):
        axes[2].fill_between(t, f + 0.05, f + 0.45, where=plan["contacts"][:, f], color="tab:blue", step="post",
                             label="planned" if f == 0 else None)
        axes[2].fill_between(t, f - 0.45, f - 0.05, where=sim.contacts[:, f], color="tab:orange", step="post",
                             label="simulated" if f == 0 else None)
    axes[2].set_yticks(range(4), [n.split("_")[0] for n in robot.foot_names])
    axes[2].set_ylabel("contact")
    axes[2].legend(fontsize=7, loc="upper right")
    axes[2].set_xlabel("time [s]")
    paths.append(save_figure(fig, out / "stances.png"))

    fig, axes = plt.subplots(3, 1, figsize=(10, 6), sharex=True)
    axes[0].plot(sim.time, sim.base_position[:, 0], label="x (forward)")
    axes[0].plot(sim.time, sim.base_position[:, 1], label="y")
    axes[0].set_ylabel("base [m]")
    axes[0].legend(fontsize=7)
    axes[1].plot(sim.time, sim.base_position[:, 2])
    axes[1].set_ylabel("height [m]")
    axes[2].plot(sim.time, sim.base_rpy[:, 0], label="roll")
    axes[2].plot(sim.time, sim.base_rpy[:, 1], label="pitch")
    axes[2].axhline(TILT_LIMIT, color="grey", ls=":")
    axes[2].axhline(-TILT_LIMIT, color="grey", ls=":")
    axes[2].set_ylabel("attitude [rad]")
    axes[2].legend(fontsize=7)
    axes[2].set_xlabel("time [s]")
    paths.append(save_figure(fig, out / "base.png"))
    return paths


def simulate_walk(walk_dir: str | os.PathLike, friction: float | None = None, tracking: TrackingConfig | None = None,
                  pushes: Sequence[Push] = (), payload: float = 0.0, transition_seconds: float | None = None,
                  render: bool = True, figures: bool = True, gif_seconds: tuple[float, float] | None = None,
                  terrain: Terrain = Terrain(), out: str | os.PathLike | None = None) -> dict[str, Any]:
    """Simulate WALK/walk.npz; writes simulation.json, simulation.npz, the figures and walk.gif into `out`
    (default: the walk directory itself; another directory keeps several simulations of one plan apart).
    friction: the ground's (default: the oracle's, from walk.json); tracking: the controller and its gains
    (default: joint PD with the planned static torques); pushes: forces on the base; payload [kg]: a mass
    on the base that the plan does not know of; transition_seconds: the time per stance transition, the plan
    played faster or slower (default: as planned, its horizon at its rate); gif_seconds: the part of the
    walk the GIF shows (default: all of it). terrain: the ground (a ramp; the plan
    was made for flat ground, so this shows what that plan does there)."""
    if terrain.kind == "step":
        raise ValueError("--terrain step: a walk is planned on flat ground; a step is for standing still "
                         "(`latentctl stand --terrain step:HEIGHT`)")
    walk_dir = Path(walk_dir)
    tracking = TrackingConfig() if tracking is None else tracking
    plan, meta = load_walk(walk_dir)
    robot = robot_from({"robot": meta["robot"], **meta.get("robot_files", {})})
    tracking = tracking.for_robot(robot)  # gains left at None: the robot's
    mu = float(meta["oracle"]["friction"] if friction is None else friction)
    sim = Simulation(robot, friction=mu, payload=payload, terrain=terrain)
    rate, horizon = float(meta["rate_hz"]), int(meta["config"]["horizon"])
    if transition_seconds is not None:
        plan = retime_plan(plan, horizon, transition_seconds * rate)
        horizon = int(round(transition_seconds * rate))
        plan["time"] = np.arange(len(plan["q"])) / rate
    # the planned static torques: the PD law's feed-forward (the balance controller makes its own)
    tau_ff = plan["torques"] if tracking.controller == "pd" and tracking.feedforward else None
    # the controller assumes the plan's friction, not the ground's: it is not told of a slippery floor
    controller = make_controller(tracking, plan, rate, friction=float(meta["oracle"]["friction"]))
    result = sim.run(plan["q"], rate=rate, feedforward=tau_ff, controller=controller, pushes=pushes)
    out_dir = walk_dir if out is None else Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    return write_simulation(out_dir, sim, result, plan, meta, tracking, pushes, payload, horizon, rate,
                            render=render, figures=figures, gif_seconds=gif_seconds, walk_dir=walk_dir)


def write_simulation(out_dir: Path, sim: Simulation, result: SimulationResult, plan: dict[str, np.ndarray],
                     meta: dict[str, Any], tracking: TrackingConfig, pushes: Sequence[Push], payload: float,
                     horizon: int, rate: float, render: bool = True, figures: bool = True,
                     extra: dict[str, Any] | None = None, gif_seconds: tuple[float, float] | None = None,
                     walk_dir: Path | None = None) -> dict[str, Any]:
    """The report of a simulated walk (metrics against the plan, the disturbances) with its figures and GIF,
    written into out_dir: simulation.json (the report, plus `extra`), simulation.npz (the signals). walk_dir:
    the plan's directory, named in the report (default: out_dir)."""
    metrics = walk_metrics(result, plan, rate, 8 * horizon, height_scale=relative_size(sim.robot)["z"])
    # a push is survived when the robot does not fall after it (None: it had fallen before)
    metrics["pushes"] = [{**dataclasses.asdict(p), "survived": None if result.fell and result.fall_time < p.time
                          else not result.fell} for p in pushes]
    metrics["payload_kg"] = float(payload)
    metrics["transition_seconds"] = horizon / rate
    report = {"walk": str(out_dir if walk_dir is None else walk_dir), "robot": meta["robot"], "friction": sim.friction, "terrain": str(sim.terrain),
              "tracking": dataclasses.asdict(tracking), "latentctl_version": latentctl.__version__,
              "metrics": metrics, "plan": meta["summary"], **(extra or {})}
    files = []
    if figures:
        files += [str(p) for p in walk_figures(result, plan, sim.robot, out_dir)]
    if render:
        try:
            files.append(str(render_gif(sim, result, out_dir / "walk.gif", rate=rate, seconds=gif_seconds)))
        except RenderingUnavailable as exc:  # keep the metrics and figures; say why there is no GIF
            print(f"warning: no GIF rendered: {exc}", file=sys.stderr)
    report["files"] = files
    write_npz_atomic(out_dir / "simulation.npz", time=result.time, base_position=result.base_position,
                     base_rpy=result.base_rpy, q=result.q, contacts=result.contacts, feet_world=result.feet_world)
    write_json_atomic(out_dir / "simulation.json", report)
    return report


def format_walk(report: dict[str, Any]) -> str:
    """A Markdown table of `simulate_walk`'s report (printed by `latentctl simulate`, used in report.md)."""
    m, plan = report["metrics"], report["plan"]
    # reports written before the tracking controllers name PD's gains at the top level
    tracking = report.get("tracking") or {"controller": "pd", **{k: report[k] for k in ("kp", "kd", "feedforward")}}
    h, sl, tr = m["base_height_deviation_m"], m["slip_per_contact_phase_m"], m["tracking_error_rad"]
    rows = [
        ("walked (no fall, base within bounds, forward every cycle)", str(m["walked"])),
        ("forward distance", f"{100 * m['forward_distance_m']:.1f} cm (per cycle: "
                             + ", ".join(f"{100 * d:.1f}" for d in m["distance_per_cycle_m"]) + " cm)"),
        ("base height from the unloaded standing height", f"{1e3 * h['min']:+.1f} .. {1e3 * h['max']:+.1f} mm (bound "
                                      f"{1e3 * m['bounds']['height_m']:.0f} mm)"),
        ("max abs roll / pitch", f"{m['max_abs_roll_rad']:.3f} / {m['max_abs_pitch_rad']:.3f} rad (bound "
                                 f"{m['bounds']['tilt_rad']} rad)"),
        ("contacts as planned (all four feet / per foot)", f"{100 * m['contact_agreement_all_feet']:.1f} % / "
                                                           f"{100 * m['contact_agreement_feet']:.1f} %"),
        ("swing feet in the air", f"{100 * m['planned_swing_in_air']:.1f} %"),
        ("foot slip per contact phase (median / max)", f"{1e3 * sl['median']:.1f} / {1e3 * sl['max']:.1f} mm"),
        ("contact phases held (slip under 10 mm, in contact 90 % of the time)", f"{100 * m['contact_phases_held']:.0f} %"),
        ("joint tracking error (rms / max)", f"{tr['rms']:.4f} / {tr['max']:.3f} rad"),
        ("planned poses stable by the oracle", f"{100 * m['planned_poses_stable_by_oracle']:.1f} %"),
        ("max planned joint speed", f"{m['max_planned_joint_speed_rad_s']:.2f} rad/s (limit {plan['speed_limit_rad_s']:.0f})"),
    ]
    if "transition_seconds" in m:
        rows.append(("time per stance transition", f"{m['transition_seconds']:g} s"))
    if m.get("payload_kg"):
        rows.append(("payload on the base", f"{m['payload_kg']:g} kg"))
    for p in m.get("pushes", []):
        rows.append((f"push {p['force']:+g} N along {p['axis']} at {p['time']:g} s for {p['duration']:g} s",
                     {True: "survived", False: "fell", None: "fell before it"}[p["survived"]]))
    lines = [f"MuJoCo, friction {report['friction']}, {describe_tracking(tracking)}.", "",
             "| quantity | value |", "|---|---|"]
    return "\n".join(lines + [f"| {a} | {b} |" for a, b in rows])
