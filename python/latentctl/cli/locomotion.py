"""Commands of walking: ``walk`` (plan in latent space, open loop or closed in MuJoCo), ``simulate`` (track a
planned walk in MuJoCo), ``locomote`` (a dynamic gait under the centroidal MPC), ``trot`` (a trot planned in latent
space, tracked by the same controller) and ``stand`` (hold the standing pose on a terrain)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from latentctl.flags import add_config_flags, config_from_args, output_dir, positive_int, span


def register(sub: argparse._SubParsersAction) -> None:
    from latentctl.planning.walk.plan import WalkConfig
    from latentctl.planning.walk.plan import ROBOT_SCALED
    from latentctl.planning.walk.terms import TERMS
    from latentctl.experiments.closed_loop import PLANNING_BUDGET, START_MODES, WARM_STARTS, closed_loop_flags

    p = sub.add_parser("walk", help="optimise a walking trajectory in the latent space of a locomotion model")
    p.add_argument("run", help="run directory of a latent model trained with --locomotion")
    p.add_argument("--out", required=True, type=output_dir, help="walk directory (walk.npz, walk.json; resumes finished windows)")
    p.add_argument("--data", default=None, help="dataset directory (default: the run's; gives the oracle's mu, tau)")
    weights = {t.weight: t.name for t in TERMS.values()}
    add_config_flags(p, WalkConfig, help={
        "cycles": "gait cycles of eight stances", "horizon": "samples per stance transition at 200 Hz",
        "iterations": "gradient steps per window", "alpha": "step size",
        "delta_decoding": "x_t = x_stand + dec(z_t) - dec(z_0) (--no-delta-decoding: the paper's decoding)",
        "contact": "project: contact-consistent decoding inside the optimisation, the held feet fixed by "
                   "construction; free: the decoded joint angles",
        "base_motion": "with --contact project, how the base may move against the held feet",
        "contact_projection": "make the decoded trajectory contact-consistent by IK after the optimisation",
        "oracle_margin": "m: the feasible-region margin the 'oracle' term keeps every planned pose above",
        **{w: f"weight of the '{name}' loss term (latentctl.planning.walk.terms; 0 switches it off)"
              + (f"; default ANYmal B's {ROBOT_SCALED[w]:g} scaled to the robot" if w in ROBOT_SCALED else "")
           for w, name in weights.items()}},
        choices={"contact": ("free", "project"), "base_motion": ("translate", "yaw", "tilt")}, skip=("seed",))
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    g = p.add_argument_group("closed loop", "plan each window from the simulated robot's measured state and "
                             "track it in MuJoCo (latentctl.experiments.closed_loop); the simulate flags below apply")
    g.add_argument("--closed-loop", action="store_true", help="plan window by window from the simulated state")
    g.add_argument("--loop-start", default=START_MODES[0], choices=START_MODES,
                   help="each window starts at the plan's latents with the decoding re-anchored at the measured "
                        "state (plan, the default), or at the encoding of the measured state (encode). Without "
                        f"flags saying otherwise the closed loop uses {closed_loop_flags()} "
                        "(latentctl.experiments.closed_loop.CLOSED_LOOP_DEFAULTS)")
    g.add_argument("--planning-budget", type=float, default=PLANNING_BUDGET, metavar="FRACTION",
                   help="the share of a window's duration its planning may take: the descent stops early when "
                        f"it is spent, so the loop runs in real time (default {PLANNING_BUDGET:g}; 0: no limit, "
                        "every window takes --iterations steps)")
    g.add_argument("--warm-start", default=WARM_STARTS[0], choices=WARM_STARTS,
                   help="where each window's descent starts: the same window of a nominal open-loop plan, made "
                        "before the walk (in OUT/nominal) and moved to this window's start (nominal, the "
                        "default), or the last planned latent repeated (none)")
    _add_simulation_flags(g)
    p.set_defaults(func=_cmd_walk)

    p = sub.add_parser("simulate", help="track a planned walk in MuJoCo and report how it walks")
    p.add_argument("walk", help="walk directory of `latentctl walk`")
    _add_simulation_flags(p)
    p.add_argument("--terrain", default="flat", metavar="flat|ramp:DEG",
                   help="the ground: a ramp inclined by DEG degrees, rising along +x (negative: falling; the robot faces +x); default flat")
    p.add_argument("--out", type=output_dir, default=None,
                   help="where simulation.json, .npz, the figures and walk.gif go (default: the walk directory)")
    p.add_argument("--transition-seconds", type=float, default=None, metavar="S",
                   help="time per stance transition: the plan played at this pace (default: as planned, 2 s)")
    p.set_defaults(func=_cmd_simulate)

    _register_locomote(sub)
    _register_trot(sub)

    p = sub.add_parser("stand", help="hold the standing pose in MuJoCo on a terrain, beside the oracle's verdict")
    p.add_argument("--robot", default="anymal_b", help="a bundled robot (default anymal_b)")
    p.add_argument("--terrain", default="flat", metavar="flat|ramp:DEG|step:HEIGHT",
                   help="the ground: a ramp inclined by DEG degrees, rising along +x (negative: falling; the robot faces +x), or a step HEIGHT [m] "
                        "high under the front feet; default flat")
    p.add_argument("--seconds", type=float, default=2.0, help="how long the pose is held [s] (default 2)")
    p.add_argument("--friction", type=float, default=0.5, help="ground friction, also the oracle's (default 0.5)")
    p.add_argument("--torque-limit", type=float, default=None,
                   help="the oracle's torque limit [N m] (default: half the robot's smallest effort limit, ANYmal B 40)")
    p.add_argument("--out", type=output_dir, default=None, help="where stand.json goes")
    p.set_defaults(func=_cmd_stand)


def _register_locomote(sub: argparse._SubParsersAction) -> None:
    from latentctl.gait import GAITS

    p = sub.add_parser("locomote", help="a dynamic gait in MuJoCo under the centroidal-MPC controller (docs/gaits.md)")
    p.add_argument("--robot", default="anymal_b", help="a bundled robot (default anymal_b)")
    p.add_argument("--gait", default="trot", choices=sorted(GAITS), help="the footfall schedule (default trot)")
    p.add_argument("--cycle", type=float, default=None, metavar="S", help="the gait's cycle [s] (default: the gait's)")
    p.add_argument("--duty", type=float, default=None, help="the stance fraction (default: the gait's)")
    p.add_argument("--speed", type=float, default=0.5, help="forward velocity command [m/s] (default 0.5)")
    p.add_argument("--lateral", type=float, default=0.0, help="lateral velocity command [m/s] (default 0)")
    p.add_argument("--yaw-rate", type=float, default=0.0, help="yaw rate command [rad/s] (default 0)")
    p.add_argument("--seconds", type=float, default=20.0, help="how long it runs [s] (default 20)")
    p.add_argument("--friction", type=float, default=0.5, help="ground friction, also the MPC's μ (default 0.5)")
    p.add_argument("--terrain", default="flat", metavar="flat|ramp:DEG|step:HEIGHT",
                   help="the ground: a ramp rising (DEG > 0) or falling along +x, or a step (default flat)")
    p.add_argument("--push", action="append", default=[], metavar="T:NEWTONS:AXIS[:SECONDS]",
                   help="an external force on the base at T s after the gait starts (default 0.1 s); repeatable")
    p.add_argument("--payload", type=float, default=0.0, metavar="KG", help="extra mass on the base [kg]")
    p.add_argument("--out", type=output_dir, default=None,
                   help="where locomotion.json, locomotion.npz and locomotion.gif go (default: none written)")
    p.add_argument("--no-render", action="store_true", help="skip the GIF")
    p.add_argument("--gif-seconds", type=span, default=None, metavar="T0:T1", help="the GIF shows only this part [s]")
    p.set_defaults(func=_cmd_locomote)


def _register_trot(sub: argparse._SubParsersAction) -> None:
    from latentctl.experiments.trot import ClosedLoopConfig
    from latentctl.gait import GAITS
    from latentctl.planning.gait_plan import CyclePlanConfig

    p = sub.add_parser("trot", help="a trot planned in latent space, tracked in MuJoCo, beside the reference "
                                    "controller's MPC plan on the same tracker (docs/trot.md)")
    p.add_argument("run", help="run directory of a latent model of motion with its motion head (latentctl predictor)")
    p.add_argument("--data", default=None, help="dataset directory (default: the run's; gives the oracle)")
    add_config_flags(p, CyclePlanConfig, help={"speed": "forward velocity command [m/s]"})
    p.add_argument("--gait", default="trot", choices=sorted(GAITS),
                   help="the gait whose cycle is planned (default trot; crawl: a fast crawl, with --cycle 2)")
    p.add_argument("--cycle", type=float, default=None, metavar="S", help="the gait's cycle [s] (default: the "
                   "gait's, trot 0.7)")
    p.add_argument("--seconds", type=float, default=20.0, help="how long it is tracked [s] (default 20)")
    p.add_argument("--friction", type=float, default=0.5, help="ground friction, also the MPC's μ (default 0.5)")
    p.add_argument("--push", action="append", default=[], metavar="T:NEWTONS:AXIS[:SECONDS]",
                   help="push the base at T seconds of the gait (repeatable), in both runs")
    p.add_argument("--sequence", default=None, metavar="GAIT:CYCLE:SPEED:CYCLES[,...]",
                   help="plan a sequence of gaits as one plan instead (e.g. crawl:2:0.1:2,trot:0.7:0.5:6,crawl:2:0.1:2:"
                        " a crawl -> trot -> crawl transition) and track it for its whole duration")
    p.add_argument("--sequence-iterations", type=int, default=300, metavar="N",
                   help="Adam steps of the sequence's plan, from its segments' cycles (default 300)")
    p.add_argument("--no-compare", action="store_true", help="track the plan only (no reference-controller run)")
    p.add_argument("--out", type=output_dir, default=None, help="where trot.json, plan.npz and the runs go")
    p.add_argument("--no-render", action="store_true", help="skip the GIFs")
    p.add_argument("--gif-seconds", type=span, default=None, metavar="T0:T1", help="the GIFs show only this part [s]")
    p.add_argument("--threads", type=positive_int, default=1, help="torch CPU threads (default 1: a shared CPU)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    g = p.add_argument_group("closed loop", "re-plan a horizon of one cycle in latent space from the measured state")
    g.add_argument("--closed-loop", action="store_true", help="re-plan from the simulated robot as it runs")
    g.add_argument("--replan-hz", type=float, default=ClosedLoopConfig.rate, help=f"re-plans per second (default "
                   f"{ClosedLoopConfig.rate:g})")
    g.add_argument("--replan-iterations", type=positive_int, default=ClosedLoopConfig.iterations,
                   help=f"Adam steps per re-plan at most (default {ClosedLoopConfig.iterations})")
    g.add_argument("--replan-lr", type=float, default=ClosedLoopConfig.lr, help=f"their step size (default "
                   f"{ClosedLoopConfig.lr:g})")
    g.add_argument("--replan-budget", type=float, default=ClosedLoopConfig.budget, metavar="S",
                   help=f"wall time of a re-plan's descent at most [s] (default {ClosedLoopConfig.budget:g})")
    p.set_defaults(func=_cmd_trot)


def _cmd_trot(args: argparse.Namespace) -> int:
    import torch

    from latentctl.control.mpc import MPCConfig
    from latentctl.experiments.trot import ClosedLoopConfig, format_trot, open_trot_context, trot
    from latentctl.planning.gait_plan import CyclePlanConfig
    from latentctl.sim.locomotion import LocomotionConfig
    from latentctl.sim.mujoco_sim import Push

    if not (np.isfinite(args.seconds) and args.seconds > 0) or not (np.isfinite(args.friction) and args.friction > 0):
        raise ValueError(f"--seconds and --friction must be positive, got {args.seconds}, {args.friction}")
    torch.set_num_threads(args.threads)
    context = open_trot_context(args.run, args.data)
    if args.sequence is not None:
        from latentctl.experiments.sequence import format_sequence, trot_sequence
        from latentctl.gait import parse_sequence

        report = trot_sequence(context, parse_sequence(args.sequence), config_from_args(CyclePlanConfig, args),
                               friction=args.friction, out=args.out, render=not args.no_render,
                               progress=not args.quiet, iterations=args.sequence_iterations)
        print(format_sequence(report))
        if args.out:
            print(f"wrote {Path(args.out) / 'sequence.json'}")
        return 0
    locomotion = LocomotionConfig(gait=args.gait, cycle=args.cycle, mpc=MPCConfig(friction=args.friction))
    report = trot(context, config_from_args(CyclePlanConfig, args), locomotion, seconds=args.seconds,
                  friction=args.friction, pushes=[Push.parse(p) for p in args.push], compare=not args.no_compare,
                  out=args.out, render=not args.no_render, gif_seconds=args.gif_seconds, progress=not args.quiet,
                  closed_loop=ClosedLoopConfig(args.replan_hz, args.replan_iterations, args.replan_lr,
                                               args.replan_budget) if args.closed_loop else None)
    print(format_trot(report))
    if args.out:
        print(f"wrote {Path(args.out) / 'trot.json'}")
    return 0


def _add_simulation_flags(p: Any) -> None:
    """The MuJoCo flags of `simulate` and `walk --closed-loop`: tracking controller, ground, disturbances."""
    from latentctl.sim.controllers import CONTROLLERS, TrackingConfig

    p.add_argument("--friction", type=float, default=None, help="ground friction (default: the oracle's)")
    add_config_flags(p, TrackingConfig, choices={"controller": CONTROLLERS})
    p.add_argument("--push", action="append", default=[], metavar="T:NEWTONS:AXIS[:SECONDS]",
                   help="an external force on the base at T s (axis x, y or z; default 0.1 s); repeatable")
    p.add_argument("--payload", type=float, default=0.0, metavar="KG", help="extra mass on the base [kg]")
    p.add_argument("--no-render", action="store_true", help="skip the GIF")
    p.add_argument("--gif-seconds", type=span, default=None, metavar="T0:T1",
                   help="the GIF shows only this part of the walk [s] (default: all of it)")


def _cmd_walk(args: argparse.Namespace) -> int:
    from latentctl.experiments.walk import walk
    from latentctl.planning.walk.plan import WalkConfig

    if args.closed_loop:
        from latentctl.experiments.closed_loop import CLOSED_LOOP_DEFAULTS, closed_loop_walk
        from latentctl.sim.mujoco_sim import Push
        from latentctl.sim.controllers import TrackingConfig
        from latentctl.experiments.walk_sim import format_walk

        # the closed loop's own defaults, under the flags given
        config = config_from_args(WalkConfig, args, CLOSED_LOOP_DEFAULTS["walk"])
        tracking = config_from_args(TrackingConfig, args, CLOSED_LOOP_DEFAULTS["tracking"])
        report = closed_loop_walk(args.run, config, args.out, data=args.data, tracking=tracking,
                                  pushes=[Push.parse(p) for p in args.push], payload=args.payload,
                                  friction=args.friction, start=args.loop_start, render=not args.no_render,
                                  progress=not args.quiet, gif_seconds=args.gif_seconds,
                                  planning_budget=args.planning_budget, warm_start=args.warm_start)
        loop = report["closed_loop"]
        print(f"closed loop: {loop['windows_planned']} of {loop['windows_asked']} windows planned from the measured "
              f"state ({loop['planning_seconds_total']:.1f} s of planning for "
              f"{loop['windows_planned'] * loop['window_seconds']:.0f} s of walk; per window "
              + ", ".join(f"{t:.1f}" for t in loop["planning_seconds"]) + " s; descent steps "
              + ", ".join(str(k) for k in loop["descent_steps"]) + ")")
        if loop["nominal_seconds"] is not None:
            print(f"warm start: the nominal plan in {Path(args.out) / 'nominal'}, made before the walk in "
                  f"{loop['nominal_seconds']:.1f} s")
        print(format_walk(report))
        for f in report["files"]:
            print(f"wrote {f}")
        return 0
    config = config_from_args(WalkConfig, args)
    res = walk(args.run, config, out=args.out, data=args.data, progress=not args.quiet)
    s = res["meta"]["summary"]
    print(f"planned {s['seconds']:.1f} s ({config.cycles} cycles, {s['samples']} samples at 200 Hz) into {args.out}")
    print(f"  oracle: {100 * s['oracle_stable_fraction']:.1f} % of planned poses stable "
          f"(min margin {1e3 * s['min_oracle_margin_m']:+.1f} mm); stance head agrees with the plan "
          f"{100 * s['predicted_stance_agreement']:.1f} %")
    print(f"  max joint speed {s['max_joint_speed_rad_s']:.2f} rad/s (limit {s['speed_limit_rad_s']:.0f}); within "
          f"joint limits: {s['within_joint_limits']}; self-collisions: {s['self_collisions']}")
    print(f"next: latentctl simulate {args.out}")
    return 0


def _cmd_simulate(args: argparse.Namespace) -> int:
    from latentctl.sim.mujoco_sim import Push
    from latentctl.sim.terrain import Terrain
    from latentctl.sim.controllers import TrackingConfig
    from latentctl.experiments.walk_sim import format_walk, simulate_walk

    report = simulate_walk(args.walk, friction=args.friction, tracking=config_from_args(TrackingConfig, args),
                           pushes=[Push.parse(p) for p in args.push], payload=args.payload,
                           transition_seconds=args.transition_seconds, render=not args.no_render,
                           gif_seconds=args.gif_seconds, terrain=Terrain.parse(args.terrain), out=args.out)
    print(format_walk(report))
    for f in report["files"]:
        print(f"wrote {f}")
    return 0


def _cmd_locomote(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from latentctl import load_robot
    from latentctl.control.mpc import MPCConfig
    from latentctl.experiments.locomote import format_locomotion, locomote
    from latentctl.sim.locomotion import LocomotionConfig
    from latentctl.sim.mujoco_sim import Push
    from latentctl.sim.terrain import Terrain

    config = LocomotionConfig(gait=args.gait, cycle=args.cycle, duty=args.duty, speed=args.speed,
                              lateral=args.lateral, yaw_rate=args.yaw_rate,
                              mpc=replace(MPCConfig(), friction=args.friction))
    report = locomote(load_robot(args.robot), config, seconds=args.seconds, friction=args.friction,
                      terrain=Terrain.parse(args.terrain), pushes=[Push.parse(p) for p in args.push],
                      payload=args.payload, out=args.out, render=not args.no_render, gif_seconds=args.gif_seconds)
    print(format_locomotion(report))
    for f in report.get("files", []):
        print(f"wrote {f}")
    return 0


def _cmd_stand(args: argparse.Namespace) -> int:
    from latentctl import load_robot
    from latentctl.experiments.stand import format_stand, stand_on_terrain
    from latentctl.sim.terrain import Terrain

    report = stand_on_terrain(load_robot(args.robot), Terrain.parse(args.terrain), seconds=args.seconds,
                              friction=args.friction, torque_limit=args.torque_limit, out=args.out)
    print(format_stand(report))
    return 0
