"""Closed-loop walking in MuJoCo (`latentctl walk RUN --closed-loop --out W`): each window is planned in the
latent space from the simulated robot's measured state, tracked in MuJoCo, and the next one is planned from
where the robot really is.

Per window (a receding horizon of one stance transition):
1. Measure what a real robot would: the joint angles, gravity in the base frame (the simulated IMU: the
   base's orientation), and the planned contacts. Fill the other blocks of x as the dataset does: feet and CoM
   by forward kinematics, the oracle's force distribution λ* and its joint torques (`control.walk.state_x`).
2. Encode it (the posterior mean z_m) and plan the window by the open-loop walk's optimisation
   (`control.walk.optimise_window`), from z_m: with delta decoding, x(z) = x_m + dec(z) − dec(z_m), so the
   window starts exactly at the measured state; with `--contact project`, the held feet are anchored where
   the robot's feet are, and with `--hold-height` (the default here) the window ends with the base at the
   standing height over them, so that re-anchoring at the measured robot cannot ratchet the height down.
   The descent starts from the nominal plan's latents of the same window (`--warm-start nominal`, the
   default): the open-loop walk of the same configuration, planned before the walk starts, moved to this
   window's start. A window that affords few descent steps then corrects a whole step instead of stopping
   short of one.
3. Track the window in MuJoCo with the chosen controller (`--controller pd | balance`), from the state the
   previous window left, under the disturbances asked for (pushes, payload, friction).

Planning is held to real time: a window's planning (measuring, encoding, the descent, decoding) may take
`planning_budget` of the window's duration (default 90 %); the descent stops early, with the latents it
has, when what is left of the budget is only the longest time a window has taken after its descent (the
number of steps each window took is reported). The budget is what makes the loop real time on any machine;
on the 2-core CPU, at an ordinary hour, the default 90 steps finish within it, and with the warm start a
budget of a fifth of real time (about 10 steps a window) still walks as far (docs/walking.md).

The first window starts from the encoding of the true standing state, like the open-loop walk. A fall
ends the walk. Windows are saved as they finish (W/windows.npz); an interrupted walk resumes by replaying the
saved windows' latents through MuJoCo (deterministic: the same states, bit for bit) and planning on.
Outputs: W/walk.npz and W/walk.json in the open-loop walk's format (the plan that was tracked, window by
window), W/simulation.json and .npz, the figures and walk.gif as `latentctl simulate` writes them, and the
planning time of each window.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

import latentctl
from latentctl.constants import G_WORLD, RATE_HZ
from latentctl.control.walk import (WalkProblem, config_hash, open_locomotion, optimise_window, standing_state,
                                    state_x, summarise_plan, walk_meta)
from latentctl.control.walk_contacts import Anchor, planned_gravity
from latentctl.control.walk_plan import WalkConfig, plan_walk
from latentctl.io import write_json_atomic, write_npz_atomic
from latentctl.models.latent import stance_from_logits
from latentctl.sim.mujoco_sim import Push, Simulation
from latentctl.sim.tracking import TrackingConfig, make_controller
from latentctl.sim.walk_sim import write_simulation


START_MODES = ("plan", "encode")  #: the context a window is planned from; the first is the default
WARM_STARTS = ("nominal", "none")  #: where a window's descent starts; the first is the default
PLANNING_BUDGET = 0.9  #: the share of a window's duration that planning it may take (0: no limit)

#: What `latentctl walk --closed-loop` uses unless its flags say otherwise: the combination that walked best
#: (docs/walking.md, "Closed-loop walking"). The open-loop walk's defaults are not changed by it.
CLOSED_LOOP_DEFAULTS: dict[str, dict[str, Any]] = {
    "walk": {"contact": "project", "swing_path": "step", "iterations": 90, "hold_height": True},
    "tracking": {"controller": "balance"},
}


def closed_loop_flags() -> str:
    """CLOSED_LOOP_DEFAULTS as the command-line flags that give them (for help texts and reports)."""
    values = {**CLOSED_LOOP_DEFAULTS["walk"], **CLOSED_LOOP_DEFAULTS["tracking"]}

    def flag(k: str, v: Any) -> str:
        name = k.replace("_", "-")
        if isinstance(v, bool):
            return f"--{name}" if v else f"--no-{name}"
        return f"--{name} {v:g}" if isinstance(v, float) else f"--{name} {v}"

    return " ".join(flag(k, v) for k, v in values.items())


def nominal_windows(run: str | os.PathLike, config: WalkConfig, out: Path, data: str | os.PathLike | None,
                    progress: bool) -> tuple[list[np.ndarray], list[np.ndarray], float]:
    """The nominal plan, made before the walk starts: the open-loop walk of the same configuration from the
    standing state, all config.iterations steps per window (`control.walk.walk`, kept in the directory `out`
    and resumed from there; a plan of another configuration there is re-planned). Returns its latents per
    window ((H, d) each), the last latent of each window's context ((d,) each: the window before's last, z_0
    for the first), and the seconds it took."""
    from latentctl.control.walk import walk

    t0 = time.perf_counter()
    z = walk(run, config, out=out, data=data, progress=progress)["z"]
    H = config.horizon
    windows = [z[1 + w * H: 1 + (w + 1) * H] for w in range(config.windows)]
    contexts = [z[0]] + [v[-1] for v in windows[:-1]]
    return windows, contexts, time.perf_counter() - t0


def measured_gravity(sim: Simulation) -> np.ndarray:
    """g_b (3,) [m/s^2]: gravity in the simulated base frame, what an IMU at rest measures."""
    rot = sim.data.xmat[sim.base].reshape(3, 3)
    return rot.T @ G_WORLD


def closed_loop_walk(run: str | os.PathLike, config: WalkConfig, out: str | os.PathLike,
                     data: str | os.PathLike | None = None, tracking: TrackingConfig | None = None,
                     pushes: Sequence[Push] = (), payload: float = 0.0, friction: float | None = None,
                     start: str = "plan", render: bool = True, figures: bool = True,
                     progress: bool = True, gif_seconds: tuple[float, float] | None = None,
                     planning_budget: float = PLANNING_BUDGET, warm_start: str = "nominal",
                     nominal_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    """Plan and track a walk window by window from the simulated robot's measured state (module docstring).
    friction: the ground's μ (default: the dataset's, which the planner and controller always assume).
    start: where each window's latents start: 'plan' (the default), the
    previous window's last planned latents, the decoding re-anchored at the measured state (x(z) = x_m +
    dec(z) − dec(z_last)), so that the heads read the plan's own latents and the measured state enters
    through the decoded poses and the held feet; 'encode', the encoding of the measured state.
    planning_budget: the share of a window's duration its planning may take, the descent stopping early when
    it is spent (0: no limit, every window takes config.iterations steps; results then do not depend on the
    machine's speed). warm_start: where each window's descent starts: 'nominal' (the default), the nominal
    plan's latents of the same window (`nominal_windows`, made before the walk and not counted as planning)
    moved by the difference between this window's last context latent and the nominal one's, so that a
    window that affords few steps starts at a whole step and only corrects it; 'none', the last context
    latent repeated (the open-loop walk's start). nominal_dir: where the nominal plan is kept (default
    out/nominal; walks of the same configuration may share one). Returns the simulation report (also in out/simulation.json)."""
    if start not in START_MODES:
        raise ValueError(f"start must be one of {START_MODES}, got '{start}'")
    if warm_start not in WARM_STARTS:
        raise ValueError(f"warm_start must be one of {WARM_STARTS}, got '{warm_start}'")
    if not (np.isfinite(planning_budget) and planning_budget >= 0):
        raise ValueError(f"planning_budget: a nonnegative share of the window's duration expected (0: no limit), "
                         f"got {planning_budget}")
    tracking = TrackingConfig() if tracking is None else tracking
    model, _, dataset, robot, oracle, layout = open_locomotion(run, data)
    config = config.for_robot(robot)      # the robot-scaled walk defaults get their values
    tracking = tracking.for_robot(robot)  # gains left at None: the robot's
    torch.manual_seed(config.seed)
    mu_plan = float(dataset.config["friction"])
    mu = mu_plan if friction is None else float(friction)
    H, rate = config.horizon, float(RATE_HZ)
    plans = plan_walk(config, dataset.config["step_length"])
    project = config.contact == "project"

    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    # the latents depend on the simulation too: its controller, disturbances and ground
    fields = [start, config_hash(str(run), config, dataset, oracle), dataclasses.asdict(tracking),
              [dataclasses.asdict(p) for p in pushes], payload, mu, planning_budget, warm_start]
    key = hashlib.sha256(json.dumps(fields).encode()).hexdigest()[:16]
    saved: list[np.ndarray] = []
    saved_seconds: list[float] = []
    saved_steps: list[int] = []
    partial = out_dir / "windows.npz"
    if partial.exists():
        old = np.load(partial)
        if str(old["key"]) == key:
            saved = [old[f"z{w}"] for w in range(int(old["done"]))]
            saved_seconds = [float(t) for t in old["planning_seconds"]]
            saved_steps = [int(k) for k in old["descent_steps"]]

    nominal_v: list[np.ndarray] | None = None   # the nominal plan's latents and context latent, per window
    nominal_ctx: list[np.ndarray] = []
    nominal_seconds: float | None = None
    if warm_start == "nominal":
        nominal_v, nominal_ctx, nominal_seconds = nominal_windows(
            run, config, Path(nominal_dir) if nominal_dir else out_dir / "nominal", data, progress)

    sim = Simulation(robot, kp=tracking.kp, kd=tracking.kd, friction=mu, payload=payload)
    x_stand = standing_state(robot, oracle, layout)
    with torch.no_grad():
        z0 = model.encode(torch.as_tensor(x_stand, dtype=torch.float32)[None])[0][0]
    contacts0 = np.ones(4, dtype=bool)
    stand = {"feet": robot.foot_positions(robot.standing)[None], "com": robot.center_of_mass(robot.standing)[None],
             "contacts": contacts0[None]}
    standing = oracle.check(robot.standing, G_WORLD, contacts0, margin=True)
    tau0 = standing["torques"]
    use_ff = tracking.controller == "pd" and tracking.feedforward
    sim.start(robot.standing, rate, feedforward0=tau0 if use_ff else None,
              controller=make_controller(tracking, stand, rate, friction=mu_plan), pushes=pushes)

    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("z", "q", "x", "g_b", "contacts", "stable", "margin",
                                                          "torques")}
    planning: list[float] = []
    steps: list[int] = []
    budget = planning_budget * H / rate if planning_budget > 0 else None   # [s] per window
    # [s] the longest time a window has taken from the end of its descent to the ready plan (before the
    # first: a tenth of a window), kept free at the end of the budget
    finishing = 0.1 * H / rate
    from tqdm import tqdm

    bar = tqdm(total=config.windows, desc="closed-loop walk", unit="window", disable=not progress, file=sys.stderr)
    for w in range(config.windows):
        if sim.fell:
            break
        t0 = time.perf_counter()   # planning starts at the measurement
        q_m = sim.data.qpos[sim.qadr].copy() if w else robot.standing.copy()
        g_m = measured_gravity(sim) if w else G_WORLD.copy()
        c_m = plans[w - 1].contacts[-1] if w else contacts0
        x_m = state_x(robot, oracle, layout, q_m, g_m, c_m) if w else x_stand
        x_t = torch.as_tensor(x_m, dtype=torch.float32)
        if w and start == "plan":
            context = torch.as_tensor(rows["z"][-1][-2:])
        else:
            with torch.no_grad():
                z_m = model.encode(x_t[None])[0][0] if w else z0
            context = z_m[None].repeat(2, 1)
        problem = WalkProblem(model, robot, x_t, context[-1], config, oracle)
        anchor = Anchor(robot.foot_positions(q_m), g_m, np.repeat(q_m[None], 2, 0))
        if w < len(saved):
            v = torch.as_tensor(saved[w])
            forward = problem.window_terms(plans[w], context, anchor if project else None)[1]
            n_steps = saved_steps[w]
        else:
            # the descent ends early enough to leave the time that finishing a window has taken
            v0 = None
            if nominal_v is not None:
                v0 = torch.as_tensor(nominal_v[w]) + (context[-1] - torch.as_tensor(nominal_ctx[w]))
            # a controller must return a plan: a descent that diverges ends at its best latents
            v, forward, history = optimise_window(problem, plans[w], context, anchor, v0=v0, keep_best=True,
                                                  deadline=None if budget is None else t0 + budget - finishing)
            n_steps = len(next(iter(history.values()))) - 1
        descended = time.perf_counter()
        with torch.no_grad():
            x_w = problem.decode(torch.cat([context, v]))[2:].double().numpy()
            if project:
                o = forward(v)
                q_w, g_w = o["q"][2:].double().numpy(), o["g_b"].double().numpy()
            else:
                q_w = x_w[:, : robot.nq]
                g_w = planned_gravity(robot.foot_positions(q_w), plans[w].contacts)
        verdict = oracle.check_batch(q_w, g_w, plans[w].contacts, margin=True)
        ready = time.perf_counter()
        seconds = saved_seconds[w] if w < len(saved) else ready - t0
        finishing = max(finishing, ready - descended)
        piece = {"feet": robot.foot_positions(np.vstack([q_m[None], q_w])),
                 "com": robot.center_of_mass(np.vstack([q_m[None], q_w])),
                 "contacts": np.vstack([c_m[None], plans[w].contacts])}
        sim.track(q_w, verdict["torques"] if use_ff else None,
                  controller=make_controller(tracking, piece, rate, friction=mu_plan))
        for k, val in (("z", v.numpy()), ("q", q_w), ("x", x_w), ("g_b", g_w), ("contacts", plans[w].contacts),
                       ("stable", verdict["stable"]), ("margin", verdict["margin"]), ("torques", verdict["torques"])):
            rows[k].append(val)
        planning.append(round(seconds, 3))
        steps.append(n_steps)
        write_npz_atomic(partial, key=np.array(key), done=np.array(w + 1), planning_seconds=np.array(planning),
                         descent_steps=np.array(steps),
                         **{f"z{i}": z for i, z in enumerate(rows["z"])})
        bar.update(1)
        bar.set_postfix(planned=f"{seconds:.1f}s", steps=n_steps, x=f"{sim.data.qpos[0]:+.3f}m")
    bar.close()

    n = len(rows["q"])
    z = np.vstack([z0[None].numpy()] + rows["z"])
    with torch.no_grad():
        stab, stance_logits = model.predict(torch.as_tensor(z))
    plan = {
        "time": np.arange(1 + n * H) / rate, "q": np.vstack([robot.standing[None]] + rows["q"]), "z": z,
        "x": np.vstack([x_stand[None]] + rows["x"]), "contacts": np.vstack([contacts0[None]] + rows["contacts"]),
        "g_b": np.vstack([G_WORLD[None]] + rows["g_b"]),
        "oracle_stable": np.concatenate([[True]] + rows["stable"]),
        "oracle_margin": np.concatenate([[standing["margin"]]] + rows["margin"]),
        "torques": np.vstack([tau0[None]] + rows["torques"]),
        "p_stable": torch.sigmoid(stab).numpy(), "p_stance": torch.sigmoid(stance_logits).numpy(),
        "predicted_stance": stance_from_logits(stance_logits).numpy(),
        "planned_stance": np.concatenate([[0]] + [p.stance for p in plans[:n]]),
        "stance_target": np.vstack([config.schedule.stance_label(0)[None]] + [p.target for p in plans[:n]]),
    }
    plan["feet"], plan["com"] = robot.foot_positions(plan["q"]), robot.center_of_mass(plan["q"])
    plan["support_margin"] = latentctl.support_margin(robot, plan["q"], plan["g_b"], plan["contacts"])
    loop = {"start": start, "windows_planned": n, "windows_asked": config.windows, "planning_seconds": planning,
            "planning_seconds_total": float(sum(planning)), "window_seconds": H / rate,
            "planning_budget_s": budget, "descent_steps": steps, "iterations": config.iterations,
            "warm_start": warm_start, "nominal_seconds": None if nominal_seconds is None else round(nominal_seconds, 3),
            "real_time": bool(max(planning, default=0.0) <= H / rate), "stopped_by_fall": bool(n < config.windows)}
    meta = walk_meta(run, config, dataset, layout, summarise_plan(plan, robot), closed_loop=loop,
                     tracking=dataclasses.asdict(tracking))
    write_npz_atomic(out_dir / "walk.npz", **plan)
    write_json_atomic(out_dir / "walk.json", meta)
    return write_simulation(out_dir, sim, sim.result(), plan, meta, tracking, pushes, payload, H, rate,
                            render=render, figures=figures, extra={"closed_loop": loop}, gif_seconds=gif_seconds)
