"""`latentctl trot RUN`: a trot planned in latent space (latentctl.planning.gait_plan), tracked in MuJoCo by the
gait controller (latentctl.sim.locomotion.GaitController following the plan's MotionReference), beside the
reference controller's own plan (its command, its MPC's constant-velocity reference and Raibert's footholds) on
the same tracker (docs/trot.md).

Sequences of gaits in one plan are experiments.sequence's. Writes into `out`: trot.json (the report: the plan, both runs, their comparison), plan.npz (the planned cycle's
latents and decoded motion), plan/ and command/ (each run's locomotion.json, locomotion.npz, locomotion.gif;
experiments.locomote) and trot_plan.png (the plan against the tracked robot). The plan is kept: a second call
with the same run and settings tracks it again without planning.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch

import latentctl
from latentctl.control.reference import MotionReference
from latentctl.gait import GaitSequence
from latentctl.experiments.locomote import locomote
from latentctl.io import write_json_atomic, write_npz_atomic
from latentctl.planning.gait_plan import CyclePlan, CyclePlanConfig, CycleProblem, plan_cycle
from latentctl.sim.locomotion import LocomotionConfig
from latentctl.sim.mujoco_sim import Push

PLAN_FILE = "plan.npz"
REPORT_FILE = "trot.json"
#: the measures compared between the two plans on the same tracker (experiments.locomote's keys)
COMPARED = ("speed_m_s", "velocity_tracking_error", "contacts_as_scheduled", "slip_per_contact_phase_m",
            "cost_of_transport", "fell", "fall_time_s")


@dataclasses.dataclass(frozen=True)
class TrotContext:
    """What a planned trot needs, opened once at the edge: the model of motion and its motion head, the robot, the
    dataset's oracle, torque limit [N m] and patch radius [m], and a fingerprint of the run and its data."""

    model: torch.nn.Module
    motion_head: torch.nn.Module
    robot: latentctl.Robot
    oracle: latentctl.StabilityOracle
    torque_limit: float
    patch_radius: float
    fingerprint: str


def open_trot_context(run: str | Path, data: str | Path | None = None) -> TrotContext:
    """The TrotContext of a run: a latent model of motion with its fitted motion head (`latentctl predictor RUN`),
    the dataset's robot, oracle, torque limit and patch radius; a clear error for any other run."""
    from latentctl.runs import open_run
    from latentctl.training.predictor import load_motion_head

    opened = open_run(run, data)
    cfg = opened.config
    if cfg.get("kind") != "latent" or not cfg.get("motion", False):
        raise ValueError(f"'{run}' is not a latent model of motion: a trot is planned with one (latentctl generate "
                         "--preset gait, latentctl train on it, latentctl predictor RUN)")
    head = load_motion_head(Path(run))
    model, dataset = opened.model, opened.dataset
    for p in list(model.parameters()) + list(head.parameters()):
        p.requires_grad_(False)
    robot = dataset.robot()
    weights = Path(run) / "weights.pt"
    digest = hashlib.sha256(weights.read_bytes() + (Path(run) / "motion_head.pt").read_bytes()).hexdigest()[:16]
    return TrotContext(model.eval(), head, robot, dataset.oracle(robot), float(dataset.config["torque_limit"]),
                       float(dataset.config.get("patch_radius", 0.0)), f"{digest}:{dataset.fingerprint}")


def plan_key(context: TrotContext, gait: latentctl.gait.Gait | GaitSequence, config: CyclePlanConfig) -> str:
    """The fingerprint of what a plan depends on: the run and its data, the gait (or sequence) and the plan's
    settings."""
    fields = {"gait": dataclasses.asdict(gait), "plan": dataclasses.asdict(config), "run": context.fingerprint}
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()[:16]


def planned_cycle(context: TrotContext, gait: latentctl.gait.Gait | GaitSequence, config: CyclePlanConfig,
                  out: Path | None = None, progress: bool = True, file: str = PLAN_FILE,
                  z0: Callable[[], np.ndarray] | None = None) -> tuple[CyclePlan, bool]:
    """The planned cycle of a gait, or the plan of a sequence (and whether it was planned now): read from out/file
    when its key matches, else descended (from z0(), default the standing encoding) and written there."""
    from latentctl.robots import relative_size

    key = plan_key(context, gait, config)
    path = out / file if out is not None else None
    if path is not None and path.is_file():
        with np.load(path, allow_pickle=False) as f:
            if str(f["key"]) == key:
                record = json.loads(str(f["record"]))
                plan = CyclePlan(z=f["z"], q=f["q"], g_b=f["g_b"], v=f["v"], a=f["a"], contacts=f["contacts"],
                                 rate=float(f["rate"]), losses=record["losses"], history=record["history"],
                                 seconds=record["seconds"], head_feasible=f["head_feasible"],
                                 oracle_feasible=f["oracle_feasible"])
                return plan, False
    problem = CycleProblem(context.model, context.robot, gait, config, context.motion_head, context.torque_limit,
                           context.patch_radius, clearance_scale=relative_size(context.robot)["z"], oracle=context.oracle)
    bar = None
    if progress and config.iterations:
        from tqdm import tqdm

        bar = tqdm(total=config.iterations, desc=f"planning {getattr(gait, 'name', 'the gait')}", unit="step",
                   file=sys.stderr)

    def on_step(step: int, loss: float) -> None:
        bar.update(1)
        if step % 25 == 0:
            bar.set_postfix(loss=f"{loss:.4f}", refresh=False)

    plan = plan_cycle(problem, None if z0 is None else torch.as_tensor(z0()), oracle=context.oracle,
                      on_step=None if bar is None else on_step)
    if bar is not None:
        bar.close()
    if path is not None:
        record = {"losses": plan.losses, "history": plan.history, "seconds": plan.seconds}
        write_npz_atomic(path, key=np.array(key), record=np.array(json.dumps(record)), z=plan.z, q=plan.q,
                         g_b=plan.g_b, v=plan.v, a=plan.a, contacts=plan.contacts, rate=np.array(plan.rate),
                         head_feasible=plan.head_feasible, oracle_feasible=plan.oracle_feasible)
    return plan, True


@dataclasses.dataclass(frozen=True)
class ClosedLoopConfig:
    """The closed loop's re-planning (planning.gait_plan.HorizonPlanner)."""

    rate: float = 10.0          #: [Hz] re-plans from the measured state
    iterations: int = 20        #: Adam steps at most per re-plan
    lr: float = 0.01            #: their step size
    #: [s] a re-plan's descent stops after this much wall time (its decoding and the reference take ~10 ms more)
    budget: float = 0.06
    horizon: float | None = None    #: [s] the horizon re-planned (None: one cycle of the gait)

    def __post_init__(self) -> None:
        if not (self.rate > 0 and self.iterations >= 1 and self.lr > 0 and self.budget > 0
                and np.all(np.isfinite([self.rate, self.lr, self.budget]))):
            raise ValueError(f"ClosedLoopConfig: positive rate, iterations, lr and budget expected, got {self}")


def _closed_loop(context: TrotContext, gait: latentctl.gait.Gait, plan_config: CyclePlanConfig, nominal: CyclePlan,
                 config: ClosedLoopConfig) -> tuple[Any, Any]:
    """(the GaitController's replanner, the HorizonPlanner behind it): each re-plan a horizon from the measured
    state, as a MotionReference from its gait time."""
    from latentctl.constants import G_WORLD
    from latentctl.planning.gait_plan import HorizonPlanner
    from latentctl.robots import relative_size

    horizon_config = dataclasses.replace(plan_config, iterations=config.iterations, lr=config.lr, kinematic_share=0.0)
    problem = CycleProblem(context.model, context.robot, gait, horizon_config, context.motion_head,
                           context.torque_limit, context.patch_radius, clearance_scale=relative_size(context.robot)["z"],
                           oracle=context.oracle)
    samples = None if config.horizon is None else max(4, int(round(config.horizon * plan_config.rate)))
    planner = HorizonPlanner(problem, nominal, horizon_config, config.budget, 1.0 / config.rate, samples)
    # one re-plan before the run, forgotten: the first call's one-off costs (~1 s) stall no re-plan of the loop
    planner.plan(0.0, nominal.q[0], nominal.v[0], nominal.g_b[0])
    planner.previous, planner.executed, planner.steps = None, [], []

    def replanner(t: float, s: dict) -> MotionReference:
        horizon = planner.plan(t, s["q"], np.concatenate([s["v_base"], s["omega_b"], s["qd"]]), s["R"].T @ G_WORLD)
        return MotionReference.from_motion(context.robot, horizon.q, horizon.g_b, horizon.v, horizon.contacts,
                                           horizon.rate, periodic=False, start=t)

    return replanner, planner


def trot(context: TrotContext, plan_config: CyclePlanConfig = CyclePlanConfig(),
         locomotion: LocomotionConfig | None = None, seconds: float = 20.0, friction: float = 0.5,
         pushes: Sequence[Push] = (), compare: bool = True, out: str | Path | None = None, render: bool = True,
         gif_seconds: tuple[float, float] | None = None, progress: bool = True,
         closed_loop: ClosedLoopConfig | None = None) -> dict[str, Any]:
    """Plan the trot's cycle at plan_config's command, track it for `seconds` in MuJoCo (μ `friction`, `pushes`
    timed from the gait's start) and, with `compare`, run the reference controller's own plan of the same command
    on the same tracker; with `closed_loop`, the plan is re-planned from the measured state as it runs (a horizon
    of one cycle, from the planned cycle). Returns the report (module docstring), written to `out` when given."""
    from latentctl.support_line import check_dynamic

    locomotion = locomotion or LocomotionConfig(gait="trot")
    locomotion = dataclasses.replace(locomotion, speed=plan_config.speed, lateral=plan_config.lateral,
                                     yaw_rate=plan_config.yaw_rate)
    gait = locomotion.make_gait()
    out = Path(out) if out is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    plan, planned_now = planned_cycle(context, gait, plan_config, out, progress)
    reference = MotionReference.from_motion(context.robot, plan.q, plan.g_b, plan.v, plan.contacts, plan.rate)
    runs = {"plan": reference} if not compare else {"plan": reference, "command": None}
    reports, planner = {}, None
    for name, ref in runs.items():
        if progress:
            print(f"tracking the {'latent plan' if ref is not None else 'reference controller'} for {seconds:g} s"
                  + (" (closed loop)" if ref is not None and closed_loop else ""), file=sys.stderr)
        replanner = None
        if ref is not None and closed_loop is not None:
            replanner, planner = _closed_loop(context, gait, plan_config, plan, closed_loop)
        reports[name] = locomote(context.robot, locomotion, seconds=seconds, friction=friction, pushes=pushes,
                                 out=None if out is None else out / name, render=render, gif_seconds=gif_seconds,
                                 reference=ref, replanner=replanner,
                                 replanner_hz=closed_loop.rate if closed_loop else 10.0)
    if planner is not None and planner.executed:
        # every executed sample of every re-plan (those up to the next), by the dynamic oracle; a horizon's first
        # sample is held to the measured state (the 'start' term), the others are planned
        parts = {k: np.concatenate([getattr(h, k) for h in planner.executed]) for k in ("q", "g_b", "v", "a", "contacts")}
        verdict = check_dynamic(context.oracle, context.robot, parts["q"], parts["g_b"], parts["contacts"], parts["v"],
                                parts["a"], context.patch_radius, forces=False, depth=False)["stable"]
        first = np.concatenate([np.arange(len(h.z)) == 0 for h in planner.executed])
        reports["plan"]["metrics"]["closed_loop"].update(
            config=dataclasses.asdict(closed_loop), executed_samples=int(len(verdict)),
            executed_oracle_feasible=float(verdict[~first].mean()) if (~first).any() else float("nan"),
            anchored_oracle_feasible=float(verdict[first].mean()),
            descent_steps={"median": float(np.median(planner.steps)), "min": int(min(planner.steps))})
    summary = plan.summary()
    summary.update(planned_now=planned_now, config=dataclasses.asdict(plan_config),
                   reference={"mean_velocity_m_s": reference.mean_velocity.tolist(),
                              "height_m": [float(reference.height.min()), float(reference.height.max())],
                              "max_abs_roll_pitch_rad": np.abs(reference.attitude).max(axis=0).tolist()})
    report: dict[str, Any] = {"robot": reports["plan"]["robot"], "gait": dataclasses.asdict(gait),
                              "seconds": float(seconds), "friction": float(friction),
                              "locomotion": dataclasses.asdict(locomotion), "plan": summary,
                              "runs": {name: r["metrics"] for name, r in reports.items()},
                              "latentctl_version": latentctl.__version__}
    if out is not None:
        report["files"] = {name: r.get("files", []) for name, r in reports.items()}
        try:
            report["figure"] = str(plan_figure(plan, reference, out / "plan" / "locomotion.npz", out / "trot_plan.png"))
        except ImportError as exc:   # matplotlib is the `plots` extra
            print(f"warning: no figure: {exc}", file=sys.stderr)
        write_json_atomic(out / REPORT_FILE, report)
    return report


def principal_path(z: np.ndarray) -> np.ndarray:
    """(N, 2): latents z (N, k) on their first two principal components."""
    centred = z - z.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return centred @ vt[:2].T


def plan_figure(plan: CyclePlan, reference: MotionReference, tracked: Path, path: Path) -> Path:
    """trot_plan.png: the plan's CoM velocity over the cycle against the tracked robot's (its cycles folded onto
    one), the planned feet's heights, and the latent path (its first two principal components)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from latentctl.analysis.figures import save_figure

    t = np.arange(len(plan.z)) / plan.rate
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    ax = axes[0]
    ax.plot(t, reference.velocity[:, 0], "k", lw=2, label="plan")
    if tracked.is_file():
        with np.load(tracked) as f:
            time, x = f["time"], f["base_position"][:, 0]
        speed = np.gradient(x, time)
        fold = np.mod(time, reference.cycle)
        later = time > 2 * reference.cycle
        ax.plot(fold[later], speed[later], ".", ms=1, alpha=0.3, label="tracked (base, every cycle)")
    ax.set(xlabel="time in the cycle [s]", ylabel="forward velocity [m/s]", title="CoM velocity")
    ax.legend(fontsize=8)
    ax = axes[1]
    ground = np.nanmean(np.where(reference.contacts, reference.feet[:, :, 2], np.nan), axis=1, keepdims=True)
    lift = reference.feet[:, :, 2] - ground
    for i, name in enumerate(("LF", "LH", "RF", "RH")):
        ax.plot(t, 100 * lift[:, i], label=name)
    ax.set(xlabel="time in the cycle [s]", ylabel="height over the stance feet [cm]", title="the planned feet")
    ax.legend(fontsize=8, ncol=2)
    ax = axes[2]
    pc = principal_path(plan.z)
    ax.plot(*np.vstack([pc, pc[:1]]).T, "-", color="0.6")
    ok = plan.oracle_feasible if plan.oracle_feasible is not None else np.ones(len(pc), dtype=bool)
    ax.scatter(pc[:, 0], pc[:, 1], c=t, s=14, cmap="viridis", edgecolors=np.where(ok, "none", "red"))
    ax.set(xlabel="PC 1", ylabel="PC 2", title="the latent path (colour: time; red: infeasible)")
    return save_figure(fig, path)


def format_trot(report: dict[str, Any]) -> str:
    p = report["plan"]
    lines = [f"{Path(report['robot']['urdf']).stem} {report['gait']['name']} ({report['gait']['cycle']:g} s cycle) "
             f"planned in latent space: {p['samples']} samples at "
             f"{p['rate_hz']:g} Hz ({'planned in %.1f s' % p['seconds'] if p['planned_now'] else 'the kept plan'}); "
             f"mean velocity {p['mean_velocity_m_s'][0]:.3f} m/s (command {p['config']['speed']:g}); "
             f"dynamically feasible by the oracle {100 * p.get('oracle_feasible', float('nan')):.1f} %, by the "
             f"motion head {100 * p.get('head_feasible', float('nan')):.1f} %"]
    for name, m in report["runs"].items():
        label = "latent plan" if name == "plan" else "reference controller (MPC plan)"
        lines.append(f"  {label:32s}: {'FELL at %.2f s' % m['fall_time_s'] if m['fell'] else 'no fall'}; speed "
                     f"{m['speed_m_s']:.3f} m/s, tracking error {100 * m['velocity_tracking_error']['relative']:.1f} %, "
                     f"contacts as planned {100 * m['contacts_as_scheduled']:.1f} %, slip median "
                     f"{1e3 * m['slip_per_contact_phase_m']['median']:.1f} mm, cost of transport "
                     f"{m['cost_of_transport']:.2f}, least acceleration margin "
                     f"{_margin(m['oracle']['least_acceleration_margin_m_s2'])}")
        if "closed_loop" in m:
            c = m["closed_loop"]
            lines.append(f"    closed loop: {c['replans']} re-plans at {c['rate_hz']:g} Hz, {c['replan_ms']['median']:.0f} ms "
                         f"median ({c['replan_ms']['p99']:.0f} p99), {100 * c['within_period']:.0f} % within the "
                         f"period, {c.get('descent_steps', {}).get('median', float('nan')):g} descent steps; executed "
                         f"planned samples feasible by the oracle {100 * c.get('executed_oracle_feasible', float('nan')):.1f} "
                         f"% (those held to the measured state: {100 * c.get('anchored_oracle_feasible', float('nan')):.1f} %)")
        for push in m["pushes"]:
            lines.append(f"    push {push['impulse_N_s']:g} N s (Δv {push['delta_v_m_s']:.2f} m/s): "
                         f"{'survived' if push['survived'] else 'fell'}")
    return "\n".join(lines)


def _margin(value: float | None) -> str:
    return "—" if value is None else f"{value:+.2f} m/s²"


__all__ = ["ClosedLoopConfig", "TrotContext", "format_trot", "open_trot_context", "plan_key", "planned_cycle", "trot"]
