"""`latentctl locomote`: a dynamic gait in MuJoCo under the centroidal-MPC controller (latentctl.sim.locomotion),
measured as docs/design.md defines it (docs/gaits.md), every MPC plan checked by the dynamic oracle.

Writes into `out`: locomotion.json (the report), locomotion.npz (the signals and the MPC's log) and
locomotion.gif."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

import latentctl
from latentctl.constants import G_WORLD, RATE_HZ
from latentctl.io import write_json_atomic, write_npz_atomic
from latentctl.control.reference import MotionReference
from latentctl.planning.walk.contacts import contact_phases
from latentctl.sim.locomotion import GaitController, LocomotionConfig, Replanner
from latentctl.sim.mujoco_sim import Push, Simulation, SimulationResult
from latentctl.sim.terrain import Terrain

#: [m] a contact phase whose foot slid more than this is a slip (the issue's bound)
SLIP_BOUND = 0.005


def locomotion_metrics(result: SimulationResult, controller: GaitController, config: LocomotionConfig,
                       robot: latentctl.Robot, rate: float = RATE_HZ) -> dict[str, Any]:
    """The measures of docs/design.md ("Measures") of one run."""
    gait = controller.gait
    t = result.time
    scheduled = gait.contacts_at(t)
    cycle = int(round(gait.cycle * rate))
    x = result.base_position[:, 0]
    cycles = (len(x) - 1) // cycle
    first = 1 if cycles > 1 else 0   # after the first cycle (the command's ramp)
    per_cycle = np.array([(x[(k + 1) * cycle] - x[k * cycle]) / gait.cycle for k in range(first, cycles)])
    last = per_cycle[-min(len(per_cycle), max(1, cycles // 2)):] if len(per_cycle) else np.array([np.nan])
    speed = float(np.mean(last))
    command = float(config.speed)
    sliding = np.linalg.norm(result.contact_slip()[:, :, :2], axis=2)
    phases = [p for p in contact_phases(scheduled) if p[2] - p[1] > 2]
    slips = np.array([sliding[a:b - 1, f].sum() for f, a, b in phases]) if phases else np.zeros(1)
    length = float(np.ptp(robot.foot_positions(robot.standing)[:, 0]))
    distance = float(x[-1] - x[0])
    weight = controller.mass * abs(G_WORLD[2])
    mpc = controller.summary()
    return {
        "fell": bool(result.fell), "fall_time_s": result.fall_time,
        "speed_m_s": speed, "speed_body_lengths_s": speed / length if length > 0 else float("nan"),
        "command_m_s": command, "forward_distance_m": distance,
        "speed_per_cycle_m_s": [float(v) for v in per_cycle],
        "velocity_tracking_error": {
            "rms_m_s": float(np.sqrt(np.mean((per_cycle - command) ** 2))) if len(per_cycle) else float("nan"),
            "relative": float(np.sqrt(np.mean((per_cycle - command) ** 2)) / command) if command and len(per_cycle)
            else float("nan")},
        "lateral_drift_m": float(result.base_position[-1, 1] - result.base_position[0, 1]),
        "yaw_drift_rad": float(result.base_rpy[-1, 2] - result.base_rpy[0, 2]),
        "max_abs_roll_rad": float(np.abs(result.base_rpy[:, 0]).max()),
        "max_abs_pitch_rad": float(np.abs(result.base_rpy[:, 1]).max()),
        "contacts_as_scheduled": float((result.contacts == scheduled).mean()),
        "slip_per_contact_phase_m": {"median": float(np.median(slips)), "p95": float(np.percentile(slips, 95)),
                                     "max": float(slips.max()), "within_5mm": float((slips <= SLIP_BOUND).mean())},
        "cost_of_transport": float(controller.energy / (weight * distance)) if distance > 0 else float("nan"),
        "mpc": {"replans": int(len(mpc["time"])), "solved": float(np.mean(mpc["solved"])),
                "solve_ms": {"median": 1e3 * float(np.median(mpc["solve_seconds"])),
                             "p99": 1e3 * float(np.percentile(mpc["solve_seconds"], 99))},
                "replan_ms": {"median": 1e3 * float(np.median(mpc["seconds"])),
                              "p99": 1e3 * float(np.percentile(mpc["seconds"], 99))},
                "control_step_ms": {"median": 1e3 * float(np.median(controller.step_seconds)),
                                    "p99": 1e3 * float(np.percentile(controller.step_seconds, 99)),
                                    "mean": 1e3 * float(np.mean(controller.step_seconds))}},
    }


def check_plans(controller: GaitController, robot: latentctl.Robot, friction: float) -> dict[str, Any]:
    """Every MPC plan's first step by the dynamic oracle: the measured pose with the CoM acceleration and angular
    momentum rate its forces make (the centroidal form: Σf = m(c̈ - g), Σ (p_i - c) × f_i = L̇, about the
    oracle's own CoM and feet, in the base frame; with two feet down the balance is exact only on one geometry),
    its contacts, the motors' effort limits and the MPC's μ, pyramid and ground normal. Returns the fraction
    feasible and the least acceleration margin [m/s^2] over the plans on three or four feet (L_c' = 0; None for a
    gait that never has three down), the gait's plans alone (not the settling's)."""
    log = controller.summary()
    contacts = log["contacts"]
    forces = np.einsum("nji,nfj->nfi", log["rotation"], log["forces"])        # base frame
    feet, com = robot.foot_positions(log["q"]), robot.center_of_mass(log["q"])
    log["com_acceleration"] = forces.sum(axis=1) / controller.mass + log["g_b"]
    log["angular_momentum_rate"] = np.cross(feet - com[:, None], forces).sum(axis=1)
    keep = contacts.any(axis=1) & log["walking"]      # the gait's plans (not the settling's, on four feet)
    oracle = latentctl.StabilityOracle(robot, friction=friction, torque_limit=np.minimum(robot.effort_limits, 1e6),
                                       cone_edges=controller.config.mpc.cone_edges)
    normals = np.repeat(log["normal"][:, None], 4, axis=1)                   # the MPC's ground, every foot
    res = oracle.check_batch(log["q"][keep], log["g_b"][keep], contacts[keep], forces=False,
                             com_acceleration=log["com_acceleration"][keep],
                             angular_momentum_rate=log["angular_momentum_rate"][keep], normals=normals[keep])
    # the acceleration region holds L_c' = 0: on two feet it is a line's (no margin); every tenth plan on three or
    # four feet (a region is slow)
    margins = [oracle.acceleration_region(log["q"][i], log["g_b"][i], contacts[i], normals=normals[i],
                                          com_acceleration=log["com_acceleration"][i])["margin"]
               for i in np.flatnonzero(keep & (contacts.sum(axis=1) >= 3))[::10]]
    return {"plans": int(keep.sum()), "feasible": float(np.mean(res["stable"])) if keep.any() else float("nan"),
            "least_acceleration_margin_m_s2": float(np.min(margins)) if margins else None,
            "median_depth_N": float(np.median(res["depth"])) if keep.any() else float("nan")}


def check_states(result: SimulationResult, controller: GaitController, robot: latentctl.Robot,
                 friction: float, pushes: Sequence[Push] = ()) -> dict[str, Any]:
    """The simulated robot's own states by the dynamic oracle (latentctl.support_line.check_dynamic): every 200 Hz
    sample of the gait after its first half second (and before any fall) with the acceleration MuJoCo
    integrated from it, on the gait's scheduled contacts, with the motors' effort limits, the MPC's μ and pyramid
    and the gait dataset's contact patches (PRESETS["gait"]: ANYmal B's 5 mm, scaled with the standing height). Impacts (a joint accelerating beyond 300 rad/s², the base's
    rotation beyond 60 rad/s²: touch-down spikes of MuJoCo's soft contacts, no rigid-contact model's) are counted
    apart; the samples while a push acts are left out (its force is not the feet's). Returns the fractions
    feasible, of all such states and on two feet (experiments.gait_states.kept_samples)."""
    from latentctl.data.config import PRESETS
    from latentctl.experiments.gait_states import kept_samples
    from latentctl.robots import relative_size
    from latentctl.support_line import check_dynamic

    m = result.motion
    fall = result.fall_time if result.fell else None
    rows = kept_samples(m, fall, pushes)
    keep = kept_samples(m, fall, pushes, impacts=True)
    impact = keep & ~rows
    if not rows.any():
        return {"states": 0, "feasible": float("nan"), "two_feet_feasible": float("nan"),
                "impacts": float(impact[keep].mean()) if keep.any() else float("nan")}
    contacts = controller.gait.contacts_at(m["time"][rows])
    oracle = latentctl.StabilityOracle(robot, friction=friction, torque_limit=np.minimum(robot.effort_limits, 1e6),
                                       cone_edges=controller.config.mpc.cone_edges)
    res = check_dynamic(oracle, robot, m["q"][rows], m["g_b"][rows], contacts, m["v"][rows], m["a"][rows],
                        PRESETS["gait"]["patch_radius"] * relative_size(robot)["z"], forces=False, depth=False)
    two = contacts.sum(axis=1) == 2
    return {"states": int(rows.sum()), "feasible": float(res["stable"].mean()),
            "two_feet_feasible": float(res["stable"][two].mean()) if two.any() else None,
            "impacts": float(impact[keep].mean())}


def locomote(robot: latentctl.Robot, config: LocomotionConfig = LocomotionConfig(), seconds: float = 20.0,
             friction: float = 0.5, terrain: Terrain = Terrain(), pushes: Sequence[Push] = (), payload: float = 0.0,
             out: str | Path | None = None, render: bool = True,
             gif_seconds: tuple[float, float] | None = None, reference: MotionReference | None = None,
             replanner: Replanner | None = None, replanner_hz: float = 10.0,
             schedule: latentctl.gait.GaitSequence | None = None) -> dict[str, Any]:
    """Run the gait for `seconds` in MuJoCo (ground friction μ, terrain, pushes timed from the gait's start, a
    payload [kg] on the base) and return the report; with `out`, write it (module docstring). `reference`: a
    planned cycle the controller follows instead of its command (latentctl.control.reference, docs/trot.md); with
    `replanner`, replaced by the replanner's from the measured state at `replanner_hz` (the closed loop).
    `schedule`: a sequence of gaits instead of the config's gait (latentctl.gait.GaitSequence)."""
    if not (np.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds must be positive, got {seconds}")
    controller = GaitController(robot, config, reference, replanner, replanner_hz, schedule)
    sim = Simulation(robot, friction=friction, payload=payload, terrain=terrain)
    T = int(round(seconds * RATE_HZ))
    from threadpoolctl import threadpool_limits

    # the MPC's matrices are small (144 x 144): a second BLAS thread only contends with the simulation
    import time

    with threadpool_limits(1, user_api="blas"):
        sim.start(robot.standing, controller, pushes=pushes)
        wall = time.perf_counter()
        second = int(RATE_HZ)
        for first in range(0, T, second):   # a second at a time: a fall ends the run (what follows is no gait)
            sim.track(np.tile(robot.standing, (min(second, T - first), 1)))
            if sim.fell:
                break
        wall = time.perf_counter() - wall
        result = sim.result()
    metrics = locomotion_metrics(result, controller, config, robot)
    simulated = float(result.time[-1] - result.time[0]) if len(result.time) > 1 else 0.0
    metrics["wall_s"] = wall     # the gait's simulation and control, the settling excluded
    metrics["real_time_factor"] = simulated / wall if wall > 0 else float("nan")
    if replanner is not None:
        seconds_each = np.array([s for _, s in controller.reference_log]) if controller.reference_log else np.zeros(1)
        metrics["closed_loop"] = {"replans": len(controller.reference_log), "rate_hz": float(replanner_hz),
                                  "replan_ms": {"median": 1e3 * float(np.median(seconds_each)),
                                                "p99": 1e3 * float(np.percentile(seconds_each, 99)),
                                                "max": 1e3 * float(seconds_each.max())},
                                  "within_period": float(np.mean(seconds_each <= 1.0 / replanner_hz))}
    metrics["oracle"] = check_plans(controller, robot, config.mpc.friction)
    metrics["oracle"]["simulated_states"] = check_states(result, controller, robot, config.mpc.friction, pushes)
    metrics["pushes"] = [{**dataclasses.asdict(p), "impulse_N_s": p.force * p.duration,
                          "delta_v_m_s": p.force * p.duration / controller.mass,
                          "survived": None if result.fell and result.fall_time < p.time else not result.fell}
                         for p in pushes]
    from latentctl.data.generate import robot_description

    report = {"robot": robot_description(robot), "gait": dataclasses.asdict(controller.gait), "seconds": float(seconds),
              "reference": "command" if reference is None else "plan",
              "friction": float(friction), "terrain": str(terrain), "payload_kg": float(payload),
              "config": dataclasses.asdict(config), "latentctl_version": latentctl.__version__, "metrics": metrics}
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        files = []
        if render:
            from latentctl.experiments.walk_sim import RenderingUnavailable, render_gif

            try:
                # a trot steps at 1.4 Hz: 20 frames a second, in real time (the walk's GIFs: 10, twice real time)
                files.append(str(render_gif(sim, result, out / "locomotion.gif", fps=20.0, speedup=1.0,
                                            seconds=gif_seconds)))
            except RenderingUnavailable as exc:
                print(f"warning: no GIF rendered: {exc}", file=sys.stderr)
        report["files"] = files
        log = controller.summary()
        write_npz_atomic(out / "locomotion.npz", time=result.time, base_position=result.base_position,
                         base_rpy=result.base_rpy, q=result.q, contacts=result.contacts, feet_world=result.feet_world,
                         scheduled=controller.gait.contacts_at(result.time),
                         replan_time=np.array([t for t, _ in controller.reference_log]),
                         replan_seconds=np.array([s for _, s in controller.reference_log]),
                         **{f"mpc_{k}": v for k, v in log.items()})
        write_json_atomic(out / "locomotion.json", report)
    return report


def format_locomotion(report: dict[str, Any]) -> str:
    m = report["metrics"]
    lines = [f"{Path(report['robot']['urdf']).stem} {report['gait']['name']} ({report['gait']['cycle']:g} s cycle, duty "
             f"{report['gait']['duty']:g}), command {m['command_m_s']:g} m/s, {report['seconds']:g} s, "
             f"μ {report['friction']:g}, terrain {report['terrain']}",
             f"  {'FELL at %.2f s' % m['fall_time_s'] if m['fell'] else 'no fall'}; speed {m['speed_m_s']:.3f} m/s "
             f"({m['speed_body_lengths_s']:.2f} body lengths/s), tracking error "
             f"{100 * m['velocity_tracking_error']['relative']:.1f} %",
             f"  contacts as scheduled {100 * m['contacts_as_scheduled']:.1f} %, slip per contact phase median "
             f"{1e3 * m['slip_per_contact_phase_m']['median']:.1f} mm (within 5 mm: "
             f"{100 * m['slip_per_contact_phase_m']['within_5mm']:.0f} %), cost of transport "
             f"{m['cost_of_transport']:.2f}",
             f"  MPC: {m['mpc']['replans']} re-plans, solve {m['mpc']['solve_ms']['median']:.2f} ms median "
             f"({m['mpc']['solve_ms']['p99']:.2f} p99), whole re-plan {m['mpc']['replan_ms']['median']:.2f} ms; "
             f"plans feasible by the dynamic oracle {100 * m['oracle']['feasible']:.1f} %",
             f"  the simulated states by the dynamic oracle (5 mm patches): {100 * m['oracle']['simulated_states']['feasible']:.1f} "
             f"% feasible of {m['oracle']['simulated_states']['states']} (impacts apart: "
             f"{100 * m['oracle']['simulated_states']['impacts']:.1f} %)",
             f"  control per 1 ms step {m['mpc']['control_step_ms']['median']:.3f} ms median "
             f"({m['mpc']['control_step_ms']['p99']:.2f} p99); {m['real_time_factor']:.2f}x real time"]
    for p in m["pushes"]:
        lines.append(f"  push {p['force']:g} N along {p['axis']} at {p['time']:g} s for {p['duration']:g} s "
                     f"({p['impulse_N_s']:g} N s, Δv {p['delta_v_m_s']:.2f} m/s): "
                     f"{'survived' if p['survived'] else 'fell'}")
    return "\n".join(lines)
