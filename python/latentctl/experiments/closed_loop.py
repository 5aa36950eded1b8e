"""Closed-loop walking in MuJoCo (`latentctl walk RUN --closed-loop --out W`): each window is planned in the
latent space from the simulated robot's measured state, tracked in MuJoCo, and the next one is planned from
where the robot really is.

Per window (a receding horizon of one stance transition):
1. Measure what a real robot would: the joint angles, gravity in the base frame (the simulated IMU: the
   base's orientation), and the planned contacts. Fill the other blocks of x as the dataset does: feet and CoM
   by forward kinematics, the oracle's force distribution λ* and its joint torques (`Workspace.state_x`).
2. Encode it (the posterior mean z_m) and plan the window by the open-loop walk's optimisation
   (`planning.walk.planner.optimise_window`), from z_m: with delta decoding, x(z) = x_m + dec(z) − dec(z_m), so the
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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch

import latentctl
from latentctl.constants import G_WORLD, RATE_HZ
from latentctl.experiments.walk import WindowStore, walk, walk_meta, workspace_of
from latentctl.experiments.walk_sim import write_simulation
from latentctl.io import write_json_atomic, write_npz_atomic
from latentctl.models.latent import stance_from_logits
from latentctl.planning.walk.contacts import Anchor, planned_gravity
from latentctl.planning.walk.plan import WalkConfig, plan_walk
from latentctl.planning.walk.planner import (WalkProblem, config_hash, locomotion_model, optimise_window,
                                             standing_state, summarise_plan)
from latentctl.sim.controllers import TrackingConfig, make_controller
from latentctl.sim.mujoco_sim import Push, Simulation
from latentctl.workspace import Workspace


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


def nominal_windows(ws: Workspace, config: WalkConfig, out: Path, progress: bool
                    ) -> tuple[list[np.ndarray], list[np.ndarray], float]:
    """The nominal plan, made before the walk starts: the open-loop walk of the same configuration from the
    standing state, all config.iterations steps per window (`experiments.walk.walk`, kept in the directory `out`
    and resumed from there; a plan of another configuration there is re-planned). Returns its latents per
    window ((H, d) each), the last latent of each window's context ((d,) each: the window before's last, z_0
    for the first), and the seconds it took."""
    t0 = time.perf_counter()
    z = walk(ws, config, out=out, progress=progress)["z"]
    H = config.horizon
    windows = [z[1 + w * H: 1 + (w + 1) * H] for w in range(config.windows)]
    contexts = [z[0]] + [v[-1] for v in windows[:-1]]
    return windows, contexts, time.perf_counter() - t0


def measured_gravity(sim: Simulation) -> np.ndarray:
    """g_b (3,) [m/s^2]: gravity in the simulated base frame, what an IMU at rest measures."""
    rot = sim.data.xmat[sim.base].reshape(3, 3)
    return rot.T @ G_WORLD


@dataclass(frozen=True)
class LoopConfig:
    """How the closed loop plans (closed_loop_walk's docstring): start 'plan' or 'encode'; planning_budget, the
    share of a window's duration its planning may take (0: no limit); warm_start 'nominal' or 'none'."""

    start: str = "plan"
    planning_budget: float = PLANNING_BUDGET
    warm_start: str = "nominal"

    def __post_init__(self) -> None:
        if self.start not in START_MODES:
            raise ValueError(f"start must be one of {START_MODES}, got '{self.start}'")
        if self.warm_start not in WARM_STARTS:
            raise ValueError(f"warm_start must be one of {WARM_STARTS}, got '{self.warm_start}'")
        if not (np.isfinite(self.planning_budget) and self.planning_budget >= 0):
            raise ValueError(f"planning_budget: a nonnegative share of the window's duration expected (0: no "
                             f"limit), got {self.planning_budget}")


class ClosedLoop:
    """One closed-loop walk: the workspace, the simulated robot, and the rows of the plan tracked so far."""

    def __init__(self, ws: Workspace, config: WalkConfig, loop: LoopConfig, tracking: TrackingConfig,
                 sim: Simulation, saved: dict[str, list]) -> None:
        self.ws, self.config, self.loop, self.tracking, self.sim, self.saved = ws, config, loop, tracking, sim, saved
        self.model, self.robot, self.oracle = locomotion_model(ws), ws.robot, ws.oracle
        self.plans = plan_walk(config, ws.step_length)
        self.H, self.rate = config.horizon, float(RATE_HZ)
        self.mu_plan = float(ws.oracle.friction)   # what the planner and the controller assume
        self.x_stand = standing_state(ws)
        with torch.no_grad():
            self.z0 = self.model.encode(torch.as_tensor(self.x_stand, dtype=torch.float32)[None])[0][0]
        self.rows: dict[str, list[np.ndarray]] = {k: [] for k in ("z", "q", "x", "g_b", "contacts", "stable", "margin",
                                                                   "torques")}
        self.planning: list[float] = []
        self.steps: list[int] = []
        self.budget = loop.planning_budget * self.H / self.rate if loop.planning_budget > 0 else None  # [s] per window
        # [s] the longest time a window has taken from the end of its descent to the ready plan (before the
        # first: a tenth of a window), kept free at the end of the budget
        self.finishing = 0.1 * self.H / self.rate

    def start(self, pushes: Sequence[Push]) -> None:
        """The robot standing, settled by the controller of the standing pose."""
        robot, contacts0 = self.robot, np.ones(4, dtype=bool)
        stand = {"feet": robot.foot_positions(robot.standing)[None], "com": robot.center_of_mass(robot.standing)[None],
                 "contacts": contacts0[None]}
        self.standing = self.oracle.check(robot.standing, G_WORLD, contacts0, margin=True)
        self.use_ff = self.tracking.controller == "pd" and self.tracking.feedforward
        self.sim.start(robot.standing, make_controller(self.tracking, stand, self.rate, friction=self.mu_plan), self.rate,
                       feedforward0=self.standing["torques"] if self.use_ff else None, pushes=pushes)

    def measure(self, w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What a robot measures before window w (joint angles, IMU gravity, the planned contacts), and x of it."""
        if w == 0:
            return self.robot.standing.copy(), G_WORLD.copy(), np.ones(4, dtype=bool), self.x_stand
        q_m, g_m, c_m = self.sim.data.qpos[self.sim.qadr].copy(), measured_gravity(self.sim), self.plans[w - 1].contacts[-1]
        return q_m, g_m, c_m, self.ws.state_x(q_m, g_m, c_m)

    def plan(self, w: int, nominal: tuple[list[np.ndarray], list[np.ndarray]] | None) -> dict[str, Any]:
        """Plan window w from the measured state (the saved latents when resuming) and check it by the oracle."""
        t0 = time.perf_counter()   # planning starts at the measurement
        q_m, g_m, c_m, x_m = self.measure(w)
        x_t = torch.as_tensor(x_m, dtype=torch.float32)
        if w and self.loop.start == "plan":
            context = torch.as_tensor(self.rows["z"][-1][-2:])
        else:
            with torch.no_grad():
                z_m = self.model.encode(x_t[None])[0][0] if w else self.z0
            context = z_m[None].repeat(2, 1)
        problem = WalkProblem(self.model, self.robot, x_t, context[-1], self.config, self.oracle)
        anchor = Anchor(self.robot.foot_positions(q_m), g_m, np.repeat(q_m[None], 2, 0))
        project = self.config.contact == "project"
        if w < len(self.saved["z"]):
            v = torch.as_tensor(self.saved["z"][w])
            forward = problem.window_terms(self.plans[w], context, anchor if project else None)[1]
            n_steps = self.saved["steps"][w]
        else:
            v0 = None
            if nominal is not None:
                v0 = torch.as_tensor(nominal[0][w]) + (context[-1] - torch.as_tensor(nominal[1][w]))
            # a controller must return a plan: a descent that diverges ends at its best latents; the descent
            # ends early enough to leave the time that finishing a window has taken
            deadline = None if self.budget is None else t0 + self.budget - self.finishing
            v, forward, history = optimise_window(problem, self.plans[w], context, anchor, v0=v0, keep_best=True,
                                                  deadline=deadline)
            n_steps = len(next(iter(history.values()))) - 1
        descended = time.perf_counter()
        with torch.no_grad():
            x_w = problem.decode(torch.cat([context, v]))[2:].double().numpy()
            if project:
                o = forward(v)
                q_w, g_w = o["q"][2:].double().numpy(), o["g_b"].double().numpy()
            else:
                q_w = x_w[:, : self.robot.nq]
                g_w = planned_gravity(self.robot.foot_positions(q_w), self.plans[w].contacts)
        verdict = self.oracle.check_batch(q_w, g_w, self.plans[w].contacts, margin=True)
        ready = time.perf_counter()
        seconds = self.saved["seconds"][w] if w < len(self.saved["z"]) else ready - t0
        self.finishing = max(self.finishing, ready - descended)
        return {"q_m": q_m, "c_m": c_m, "v": v, "q_w": q_w, "x_w": x_w, "g_w": g_w, "verdict": verdict,
                "seconds": seconds, "steps": n_steps}

    def track(self, w: int, p: dict[str, Any]) -> None:
        """Track window w's plan `p` in MuJoCo from where the robot is, and keep its rows."""
        q_both = np.vstack([p["q_m"][None], p["q_w"]])
        piece = {"feet": self.robot.foot_positions(q_both), "com": self.robot.center_of_mass(q_both),
                 "contacts": np.vstack([p["c_m"][None], self.plans[w].contacts])}
        self.sim.track(p["q_w"], p["verdict"]["torques"] if self.use_ff else None,
                       controller=make_controller(self.tracking, piece, self.rate, friction=self.mu_plan))
        v = p["verdict"]
        for k, val in (("z", p["v"].numpy()), ("q", p["q_w"]), ("x", p["x_w"]), ("g_b", p["g_w"]),
                       ("contacts", self.plans[w].contacts), ("stable", v["stable"]), ("margin", v["margin"]),
                       ("torques", v["torques"])):
            self.rows[k].append(val)
        self.planning.append(round(p["seconds"], 3))
        self.steps.append(p["steps"])

    def tracked_plan(self) -> dict[str, np.ndarray]:
        """The plan that was tracked, window by window, in the open-loop walk's walk.npz format."""
        rows, robot, n = self.rows, self.robot, len(self.rows["q"])
        z = np.vstack([self.z0[None].numpy()] + rows["z"])
        with torch.no_grad():
            stab, stance_logits = self.model.predict(torch.as_tensor(z))
        plan = {
            "time": np.arange(1 + n * self.H) / self.rate, "q": np.vstack([robot.standing[None]] + rows["q"]), "z": z,
            "x": np.vstack([self.x_stand[None]] + rows["x"]),
            "contacts": np.vstack([np.ones((1, 4), dtype=bool)] + rows["contacts"]),
            "g_b": np.vstack([G_WORLD[None]] + rows["g_b"]),
            "oracle_stable": np.concatenate([[True]] + rows["stable"]),
            "oracle_margin": np.concatenate([[self.standing["margin"]]] + rows["margin"]),
            "torques": np.vstack([self.standing["torques"][None]] + rows["torques"]),
            "p_stable": torch.sigmoid(stab).numpy(), "p_stance": torch.sigmoid(stance_logits).numpy(),
            "predicted_stance": stance_from_logits(stance_logits).numpy(),
            "planned_stance": np.concatenate([[0]] + [p.stance for p in self.plans[:n]]),
            "stance_target": np.vstack([self.config.schedule.stance_label(0)[None]] + [p.target for p in self.plans[:n]]),
        }
        plan["feet"], plan["com"] = robot.foot_positions(plan["q"]), robot.center_of_mass(plan["q"])
        plan["support_margin"] = latentctl.support_margin(robot, plan["q"], plan["g_b"], plan["contacts"])
        return plan


def closed_loop_walk(source: Workspace | str | os.PathLike, config: WalkConfig, out: str | os.PathLike,
                     data: str | os.PathLike | None = None, tracking: TrackingConfig | None = None,
                     pushes: Sequence[Push] = (), payload: float = 0.0, friction: float | None = None,
                     start: str = "plan", render: bool = True, figures: bool = True,
                     progress: bool = True, gif_seconds: tuple[float, float] | None = None,
                     planning_budget: float = PLANNING_BUDGET, warm_start: str = "nominal",
                     nominal_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    """Plan and track a walk window by window from the simulated robot's measured state (module docstring),
    with the locomotion model of `source` (an opened workspace, or a run's path opened here, once, with `data`).
    friction: the ground's μ (default: the dataset's, which the planner and controller always assume).
    start: where each window's latents start: 'plan' (the default), the previous window's last planned
    latents, the decoding re-anchored at the measured state (x(z) = x_m + dec(z) − dec(z_last)), so that the
    heads read the plan's own latents and the measured state enters through the decoded poses and the held
    feet; 'encode', the encoding of the measured state. planning_budget: the share of a window's duration its
    planning may take, the descent stopping early when it is spent (0: no limit, every window takes
    config.iterations steps; results then do not depend on the machine's speed). warm_start: where each
    window's descent starts: 'nominal' (the default), the nominal plan's latents of the same window
    (`nominal_windows`, made before the walk and not counted as planning) moved by the difference between
    this window's last context latent and the nominal one's, so that a window that affords few steps starts at
    a whole step and only corrects it; 'none', the last context latent repeated (the open-loop walk's start).
    nominal_dir: where the nominal plan is kept (default out/nominal; walks of the same configuration may share
    one). Returns the simulation report (also in out/simulation.json)."""
    loop_cfg = LoopConfig(start, planning_budget, warm_start)
    ws = workspace_of(source, data)
    config = config.for_robot(ws.robot)          # the robot-scaled walk defaults get their values
    tracking = (TrackingConfig() if tracking is None else tracking).for_robot(ws.robot)  # gains left at None: the robot's
    torch.manual_seed(config.seed)
    mu = float(ws.oracle.friction) if friction is None else float(friction)
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    # the latents depend on the simulation too: its controller, disturbances and ground
    fields = [start, config_hash(ws, config), dataclasses.asdict(tracking), [dataclasses.asdict(p) for p in pushes],
              payload, mu, planning_budget, warm_start]
    store = WindowStore(out_dir / "windows.npz", hashlib.sha256(json.dumps(fields).encode()).hexdigest()[:16])
    latents, _, rest = store.load()
    saved = {"z": latents, "seconds": [float(t) for t in rest.get("planning_seconds", [])],
             "steps": [int(k) for k in rest.get("descent_steps", [])]}
    nominal, nominal_seconds = None, None
    if warm_start == "nominal":
        *nominal, nominal_seconds = nominal_windows(ws, config, Path(nominal_dir) if nominal_dir else out_dir / "nominal",
                                                    progress)
    cl = ClosedLoop(ws, config, loop_cfg, tracking, Simulation(ws.robot, friction=mu, payload=payload), saved)
    cl.start(pushes)
    from tqdm import tqdm

    bar = tqdm(total=config.windows, desc="closed-loop walk", unit="window", disable=not progress, file=sys.stderr)
    for w in range(config.windows):
        if cl.sim.fell:
            break
        p = cl.plan(w, nominal)
        cl.track(w, p)
        store.save(cl.rows["z"], planning_seconds=np.array(cl.planning), descent_steps=np.array(cl.steps))
        bar.update(1)
        bar.set_postfix(planned=f"{p['seconds']:.1f}s", steps=p["steps"], x=f"{cl.sim.data.qpos[0]:+.3f}m")
    bar.close()
    return _report(cl, out_dir, nominal_seconds, pushes, payload, render, figures, gif_seconds)


def _report(cl: ClosedLoop, out_dir: Path, nominal_seconds: float | None, pushes: Sequence[Push], payload: float,
            render: bool, figures: bool, gif_seconds: tuple[float, float] | None) -> dict[str, Any]:
    """Write the tracked plan (walk.npz, walk.json with the loop's record) and the simulation's files."""
    plan, n, H, config = cl.tracked_plan(), len(cl.rows["q"]), cl.H, cl.config
    window = H / cl.rate
    loop = {"start": cl.loop.start, "windows_planned": n, "windows_asked": config.windows,
            "planning_seconds": cl.planning, "planning_seconds_total": float(sum(cl.planning)), "window_seconds": window,
            "planning_budget_s": cl.budget, "descent_steps": cl.steps, "iterations": config.iterations,
            "warm_start": cl.loop.warm_start,
            "nominal_seconds": None if nominal_seconds is None else round(nominal_seconds, 3),
            "real_time": bool(max(cl.planning, default=0.0) <= window), "stopped_by_fall": bool(n < config.windows)}
    meta = walk_meta(cl.ws, config, summarise_plan(plan, cl.robot), closed_loop=loop,
                     tracking=dataclasses.asdict(cl.tracking))
    write_npz_atomic(out_dir / "walk.npz", **plan)
    write_json_atomic(out_dir / "walk.json", meta)
    return write_simulation(out_dir, cl.sim, cl.sim.result(), plan, meta, cl.tracking, pushes, payload, H, cl.rate,
                            render=render, figures=figures, extra={"closed_loop": loop}, gif_seconds=gif_seconds)
