"""`latentctl trot RUN --sequence ...`: a sequence of gaits (crawl -> trot -> crawl) planned as one plan in latent
space (latentctl.planning.gait_plan on a latentctl.gait.GaitSequence), tracked in MuJoCo by the gait controller on
the sequence's schedule (docs/trot.md, "Crawl -> trot -> crawl in one plan")."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any

import numpy as np

import latentctl
from latentctl.control.reference import MotionReference
from latentctl.experiments.locomote import locomote
from latentctl.experiments.trot import TrotContext, planned_cycle, principal_path
from latentctl.gait import GaitSequence
from latentctl.io import write_json_atomic
from latentctl.planning.gait_plan import CyclePlan, CyclePlanConfig
from latentctl.sim.locomotion import LocomotionConfig


def trot_sequence(context: TrotContext, sequence: GaitSequence, plan_config: CyclePlanConfig = CyclePlanConfig(),
                  friction: float = 0.5, out: str | Path | None = None, render: bool = True,
                  progress: bool = True, iterations: int = 300) -> dict[str, Any]:
    """A sequence of gaits in one plan (crawl -> trot -> crawl): each segment's cycle planned alone at its speed
    (from the standing encoding), the sequence warm-started with them (each tiled over its cycles from its
    all-feet-down start) and descended as one, `iterations` steps (not periodic: from standing to the end; each step
    costs the samples of every segment), tracked in MuJoCo by the
    gait controller on the sequence's schedule for its whole duration. Writes out/sequence.json (the report: each
    segment's speed, the plan's feasibility per segment), sequence.npz (the plan), cycle-GAIT-CYCLE-SPEED.npz (the
    segments' cycles, each planned once), plan/ (the run) and sequence_plan.png (the latent path and the
    velocities)."""
    from latentctl.support_line import check_dynamic

    out = Path(out) if out is not None else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    rate = plan_config.rate
    cycles = []
    for seg in sequence.segments:
        cycle_config = dataclasses.replace(plan_config, speed=seg.speed)
        name = f"cycle-{seg.gait.name}-{seg.gait.cycle:g}s-{seg.speed:g}.npz"
        cycles.append(planned_cycle(context, seg.gait, cycle_config, out, progress, file=name)[0])

    def warm_start() -> np.ndarray:
        parts = []
        for seg, cycle in zip(sequence.segments, cycles):
            n = len(cycle.z)
            first = int(round(seg.gait.all_down_phase() * n))    # the segment starts at its gait's all-down phase
            parts.append(np.roll(cycle.z, -first, axis=0)[np.arange(seg.cycles * n) % n])
        return np.concatenate(parts)

    # from its segments' cycles, planned whole: one phase, at a third of their step size
    sequence_config = dataclasses.replace(plan_config, iterations=iterations, kinematic_share=0.0, lr=plan_config.lr / 3)
    plan, planned_now = planned_cycle(context, sequence, sequence_config, out, progress, file="sequence.npz",
                                      z0=warm_start)
    reference = MotionReference.from_motion(context.robot, plan.q, plan.g_b, plan.v, plan.contacts, rate,
                                            periodic=False)
    first = sequence.segments[0].gait
    locomotion = LocomotionConfig(gait=first.name, cycle=first.cycle, duty=first.duty,
                                  mpc=dataclasses.replace(LocomotionConfig().mpc, friction=friction))
    if progress:
        print(f"tracking the sequence for {sequence.cycle:g} s", file=sys.stderr)
    run = locomote(context.robot, locomotion, seconds=sequence.cycle, friction=friction,
                   out=None if out is None else out / "plan", render=render, reference=reference, schedule=sequence)
    m = run["metrics"]
    t = np.arange(len(plan.z)) / rate
    segment = sequence.segment_at(t)
    verdict = plan.oracle_feasible if plan.oracle_feasible is not None else check_dynamic(
        context.oracle, context.robot, plan.q, plan.g_b, plan.contacts, plan.v, plan.a, context.patch_radius,
        forces=False, depth=False)["stable"]
    segments = []
    tracked = dict(np.load(out / "plan" / "locomotion.npz")) if out is not None else None
    for k, seg in enumerate(sequence.segments):
        row: dict[str, Any] = {"gait": seg.gait.name, "cycle_s": seg.gait.cycle, "cycles": seg.cycles,
                               "speed_command_m_s": seg.speed,
                               "planned_speed_m_s": float(reference.velocity[segment == k, 0].mean()),
                               "oracle_feasible": float(verdict[segment == k].mean())}
        if tracked is not None:
            time, x = tracked["time"], tracked["base_position"][:, 0]
            inside = (time >= sequence.starts[k]) & (time <= sequence.starts[k + 1])
            if inside.sum() > 1 and time[inside][-1] > time[inside][0]:
                row["speed_m_s"] = float((x[inside][-1] - x[inside][0]) / (time[inside][-1] - time[inside][0]))
            row["contacts_as_scheduled"] = float((tracked["contacts"][inside] == tracked["scheduled"][inside]).mean())
        segments.append(row)
    report: dict[str, Any] = {"robot": run["robot"], "sequence": str(sequence), "seconds": sequence.cycle,
                              "friction": float(friction), "plan": {**plan.summary(), "planned_now": planned_now,
                                                                  "config": dataclasses.asdict(sequence_config)},
                              "segments": segments, "run": m, "latentctl_version": latentctl.__version__}
    if out is not None:
        report["files"] = run.get("files", [])
        try:
            report["figure"] = str(sequence_figure(plan, reference, sequence, out / "plan" / "locomotion.npz",
                                                   out / "sequence_plan.png"))
        except ImportError as exc:
            print(f"warning: no figure: {exc}", file=sys.stderr)
        write_json_atomic(out / "sequence.json", report)
    return report


def sequence_figure(plan: CyclePlan, reference: MotionReference, sequence: GaitSequence, tracked: Path,
                    path: Path) -> Path:
    """sequence_plan.png: the latent path (its first two principal components, coloured by segment) and the
    planned forward velocity against the tracked robot's, over the sequence."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from latentctl.analysis.figures import save_figure

    t = np.arange(len(plan.z)) / plan.rate
    segment = sequence.segment_at(t)
    fig, axes = plt.subplots(1, 2, figsize=(12, 4))
    pc = principal_path(plan.z)
    ax = axes[0]
    ax.plot(pc[:, 0], pc[:, 1], "-", color="0.75", lw=0.8)
    for k, seg in enumerate(sequence.segments):
        rows = segment == k
        ax.plot(pc[rows, 0], pc[rows, 1], ".", ms=3, label=f"{k}: {seg.gait.name} ({seg.gait.cycle:g} s, "
                                                            f"{seg.speed:g} m/s)")
    ax.set(xlabel="PC 1", ylabel="PC 2", title="the latent path")
    ax.legend(fontsize=8)
    ax = axes[1]
    ax.plot(t, reference.velocity[:, 0], "k", lw=1.5, label="plan (CoM)")
    if tracked.is_file():
        with np.load(tracked) as f:
            time, x = f["time"], f["base_position"][:, 0]
        window = max(1, int(round(0.35 / np.median(np.diff(time)))))   # half a trot cycle's moving average
        speed = np.convolve(np.gradient(x, time), np.ones(window) / window, mode="same")
        ax.plot(time, speed, lw=1, label="tracked (base, 0.35 s average)")
    for b in sequence.starts[1:-1]:
        ax.axvline(b, color="0.6", ls="--", lw=0.8)
    ax.set(xlabel="time [s]", ylabel="forward velocity [m/s]", title=str(sequence).replace(" -> ", "\n-> ")
           if len(sequence.segments) > 3 else str(sequence))
    ax.title.set_fontsize(8)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def format_sequence(report: dict[str, Any]) -> str:
    m = report["run"]
    lines = [f"{Path(report['robot']['urdf']).stem}: {report['sequence']} planned in latent space as one plan "
             f"({report['plan']['samples']} samples; {'planned in %.1f s' % report['plan']['seconds'] if report['plan']['planned_now'] else 'the kept plan'}), "
             f"tracked {report['seconds']:g} s: {'FELL at %.2f s' % m['fall_time_s'] if m['fell'] else 'no fall'}, "
             f"contacts as planned {100 * m['contacts_as_scheduled']:.1f} %, the planned samples "
             f"{100 * report['plan'].get('oracle_feasible', float('nan')):.1f} % dynamically feasible by the oracle"]
    for k, seg in enumerate(report["segments"]):
        lines.append(f"  {k}: {seg['gait']} ({seg['cycle_s']:g} s) x{seg['cycles']}, command {seg['speed_command_m_s']:g} "
                     f"m/s: planned {seg['planned_speed_m_s']:.3f}, tracked {seg.get('speed_m_s', float('nan')):.3f} m/s, "
                     f"contacts as planned {100 * seg.get('contacts_as_scheduled', float('nan')):.1f} %, planned samples "
                     f"feasible {100 * seg['oracle_feasible']:.1f} %")
    return "\n".join(lines)


__all__ = ["format_sequence", "sequence_figure", "trot_sequence"]
