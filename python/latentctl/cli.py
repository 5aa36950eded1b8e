"""The ``latentctl`` command line. Each subcommand is a thin layer over the Python API.

Errors a user can fix (bad arguments, unknown robot, missing files) print one line and exit with code 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
import time
from typing import Any, Callable, Sequence

import numpy as np

from latentctl.flags import add_config_flags, config_from_args, output_dir, output_file, positive_int, span


def _cmd_info(args: argparse.Namespace) -> int:
    """Print the model facts of a robot: mass, joints and limits, standing pose, feet, CoM, torques."""
    from latentctl import load_robot

    t0 = time.perf_counter()
    robot = load_robot(args.robot)
    t_load = time.perf_counter() - t0
    q = robot.standing
    feet = robot.foot_positions(q)
    com = robot.center_of_mass(q)
    g_b = np.array([0.0, 0.0, -9.81])
    tau = robot.gravity_torques(q, g_b)
    print(f"robot      {args.robot}  ({robot.urdf_path})")
    print(f"mass       {robot.total_mass:.4f} kg (base {robot.base_mass:.4f} kg), {robot.nq} joints, loaded in {t_load * 1e3:.1f} ms")
    print(f"{'joint':8s} {'lower':>8s} {'upper':>8s} {'effort':>8s} {'vel':>7s} {'standing':>9s} {'G(q)':>8s}")
    for j, name in enumerate(robot.joint_names):
        print(f"{name:8s} {robot.lower_limits[j]:8.3f} {robot.upper_limits[j]:8.3f} {robot.effort_limits[j]:8.1f} "
              f"{robot.velocity_limits[j]:7.2f} {q[j]:9.3f} {tau[j]:8.3f}")
    print("feet at standing, base frame [m]:")
    for name, p in zip(robot.foot_names, feet):
        print(f"  {name:8s} {p[0]:+.4f} {p[1]:+.4f} {p[2]:+.4f}")
    print(f"CoM at standing, base frame [m]: {com[0]:+.4f} {com[1]:+.4f} {com[2]:+.4f}")
    print(f"standing base height {-feet[:, 2].mean():.4f} m; self-collision at standing: "
          f"{bool(robot.self_collision(q))} ({robot.collision.num_pairs} pairs checked)")
    from latentctl import StabilityOracle

    oracle = StabilityOracle(robot, friction=args.friction, torque_limit=args.torque_limit)
    print(f"static stability at standing (mu {oracle.friction}, |tau| <= {args.torque_limit} N m, "
          f"{oracle.cone_edges}-edge pyramid):")
    for lifted in (None, 0, 1, 2, 3):
        contacts = np.ones(4, dtype=bool)
        if lifted is not None:
            contacts[lifted] = False
        r = oracle.check(q, g_b, contacts, margin=True)
        stance = "all feet down" if lifted is None else f"{robot.foot_names[lifted]} lifted"
        normal = "  ".join(f"{f:6.1f}" for f in r["forces"][:, 2])
        print(f"  {stance:16s} stable={str(r['stable']):5s} margin {r['margin'] * 1e3:+7.1f} mm  "
              f"normal forces [N] {normal}  max |tau| {np.abs(r['torques']).max():5.1f} N m")
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    """Generate (or finish) a labelled dataset."""
    from latentctl.data import format_summary, generate, make_config, summarise

    overrides = {k: getattr(args, k) for k in ("robot", "n", "seed", "shard_size", "friction", "torque_limit")}
    for item in args.set or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--set expects KEY=VALUE, got '{item}'")
        try:
            overrides[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key.strip()] = value
    config = make_config(args.preset, args.config, **overrides)
    dataset = generate(config, args.out, workers=args.workers, progress=not args.quiet, scheduler=args.scheduler,
                       cluster=args.scheduler is not None or args.workers > 1)
    print(f"dataset in {args.out} (preset {config.preset}, robot {config.robot}, seed {config.seed})")
    print(format_summary(summarise(dataset)))
    return 0


def _cmd_inspect(args: argparse.Namespace) -> int:
    """Summarise a dataset and validate every shard."""
    from latentctl.data import Dataset, format_summary, summarise

    dataset = Dataset(args.dir)
    c = dataset.config
    print(f"dataset {args.dir}: robot {c['robot']}, preset {c['preset']}, n {c['n']}, seed {c['seed']}, "
          f"{dataset.num_shards} shards, latentctl {dataset.metadata.get('latentctl_version')}")
    problems = dataset.validate()
    if problems:
        for p in problems:
            print(f"  {p.name}: {p.reason}", file=sys.stderr)
        print(f"latentctl inspect: {len(problems)} of {dataset.num_shards} shards missing or damaged; rerun "
              "`latentctl generate` with the same parameters to finish the dataset", file=sys.stderr)
        return 2
    verified = ("content sha256 verified" if dataset.checksums else
                "written before shards carried checksums: their contents are not verified")
    print(f"all {dataset.num_shards} shards intact and consistent with dataset.json ({verified})")
    print(format_summary(summarise(dataset)))
    return 0


def _train_config(args: argparse.Namespace, **extra):
    from latentctl.training import TrainConfig

    fields = ("beta", "beta_warmup", "mu1", "mu2", "lr", "batch_size", "epochs", "patience", "seed", "device",
              "max_train_states", "pose_head", "oracle_rounds", "mining_episodes")
    values = {k: getattr(args, k) for k in fields if getattr(args, k, None) is not None}
    return TrainConfig(**{**values, **extra})


def _add_train_flags(p: argparse.ArgumentParser) -> None:
    from latentctl.training import TrainConfig

    d = TrainConfig()
    p.add_argument("--beta", type=float, default=None, help="KL weight (default 1e-3; 0.3 with --locomotion)")
    p.add_argument("--beta-warmup", type=int, default=None, help="epochs of linear beta annealing (default 0)")
    p.add_argument("--mu1", type=float, default=None, help=f"stability BCE weight (default {d.mu1})")
    p.add_argument("--mu2", type=float, default=None, help=f"stance BCE weight (default {d.mu2})")
    p.add_argument("--lr", type=float, default=None, help=f"Adam learning rate (default {d.lr})")
    p.add_argument("--batch-size", type=int, default=None, help=f"(default {d.batch_size})")
    p.add_argument("--epochs", type=int, default=None, help=f"at most (default {d.epochs})")
    p.add_argument("--patience", type=int, default=None, help=f"early-stopping patience (default {d.patience})")
    p.add_argument("--seed", type=int, default=None, help="(default 0)")
    p.add_argument("--device", default=None, help="cpu (default) or cuda")
    p.add_argument("--max-train-states", type=positive_int, default=None, help="subsample the training split")
    p.add_argument("--pose-head", action=argparse.BooleanOptionalAction, default=None,
                   help="fit the pose head after the VAE (default: latent models without --locomotion)")
    p.add_argument("--oracle-rounds", type=int, default=None,
                   help=f"oracle-in-the-loop rounds at most, for the pose head or the input classifier (default {d.oracle_rounds})")
    p.add_argument("--mining-episodes", type=int, default=None,
                   help=f"AM episodes per oracle round (default {d.mining_episodes})")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _cmd_train(args: argparse.Namespace) -> int:
    from latentctl.training import train
    from latentctl.training.evaluate import evaluate_run, format_evaluation

    config = _train_config(args, model=args.model, forces=args.forces, locomotion=args.locomotion)
    summary = train(args.data, args.out, config, progress=not args.quiet)
    print(f"run {args.out}: best epoch {summary['best_epoch']} of {summary['epochs_run']}, "
          f"{summary['train_seconds']:.1f} s")
    print(format_evaluation(evaluate_run(args.out, args.data)))
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from latentctl.training.evaluate import evaluate_run, format_evaluation

    print(format_evaluation(evaluate_run(args.run, args.data, split=args.split)))
    if args.figures:
        from latentctl.analysis.figures import latent_figures

        for path in latent_figures(args.run, args.data):
            print(f"figure: {path}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from latentctl.training.sweep import format_table, sweep

    rows = sweep(args.data, args.out, betas=args.betas, forces=args.forces, base=_train_config(args),
                 progress=not args.quiet, scheduler=args.scheduler, workers=args.workers)
    print(format_table(rows))
    return 0


def _cmd_stabilise(args: argparse.Namespace) -> int:
    from latentctl.control.stabilise import StabiliseConfig, stabilise
    from latentctl.control.table import evaluate_result, format_table

    config = config_from_args(StabiliseConfig, args)
    stabilise(args.run, args.data, config, out=args.out)
    print(format_table([evaluate_result(args.out, collisions=not args.no_collisions)]))
    return 0


def _cmd_robustify(args: argparse.Namespace) -> int:
    from latentctl.training.evaluate import evaluate_run, format_evaluation
    from latentctl.training.robustify import RobustifyConfig, robustify

    config = config_from_args(RobustifyConfig, args)
    record = robustify(args.run, args.data, args.out or args.run, config, progress=not args.quiet)
    print(f"robustified {record['head']} head into {args.out or args.run} in {record['seconds']:.1f} s; kept round "
          f"{record['kept_round']} (fooled {100 * record['fooled']:.1f} % of training-split episodes)")
    for r in record["rounds"]:
        print(f"  round {r['round']}: fooled {100 * r['fooled']:.1f} %, strict {100 * r['strict']:.1f} %, "
              f"{r['mined']} states mined ({100 * r['mined_stable']:.1f} % stable), head accuracy on them "
              f"{100 * r['head_accuracy_on_mined']:.2f} %"
              + (f", gradient cosine with physics {r['gradient_cosine']:.3f}" if "gradient_cosine" in r else ""))
    print(format_evaluation(evaluate_run(args.out or args.run, args.data)))
    return 0


def _cmd_table(args: argparse.Namespace) -> int:
    from latentctl.control.table import evaluate_result, format_table

    results = []
    for res in args.results:
        path = Path(res) / "results.json"
        results.append(json.loads(path.read_text()) if path.is_file() else evaluate_result(res))
    print(format_table(results))
    if args.figures:
        from latentctl.analysis.stabilisation import stabilisation_figures

        for path in stabilisation_figures(args.results, args.figures):
            print(f"figure: {path}")
    return 0


def _cmd_ablate(args: argparse.Namespace) -> int:
    from latentctl.ablations import ablate, format_ablations

    rows = ablate(args.models, args.data, args.out, episodes=args.episodes, steps=args.steps, seed=args.seed,
                  scheduler=args.scheduler, workers=args.workers)
    if not rows:
        raise ValueError(f"no models of the ablations found in '{args.models}' (run `latentctl sweep` there first)")
    print(format_ablations(rows, args.episodes))
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from latentctl.pipeline import reproduce

    reproduce(args.out, preset="quick" if args.quick else "full", workers=args.workers)
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from latentctl.runs import open_run
    from latentctl.timing import format_timings, oracle_timings

    opened = open_run(args.run, args.data)
    dataset = opened.dataset
    cols = dataset.columns("test")
    x = opened.arrays("test")["x"]
    n = min(args.states, len(x))
    rows = oracle_timings(args.run, x[:n], cols["q"][:n], cols["g_b"][:n], cols["contacts"][:n], dataset)
    print(format_timings(rows))
    print("The paper: 0.72 ms (network) vs 6.56 ms (analytical) per state.")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from latentctl.export import export_to_file

    print(f"wrote {export_to_file(args.run, args.out)}")
    return 0


def _cmd_walk(args: argparse.Namespace) -> int:
    from latentctl.control.walk import WalkConfig, walk

    if args.closed_loop:
        from latentctl.sim.closed_loop import CLOSED_LOOP_DEFAULTS, closed_loop_walk
        from latentctl.sim.mujoco_sim import Push
        from latentctl.sim.tracking import TrackingConfig
        from latentctl.sim.walk_sim import format_walk

        # the closed loop's own defaults, under the flags given
        config = config_from_args(WalkConfig, args, CLOSED_LOOP_DEFAULTS["walk"])
        tracking = config_from_args(TrackingConfig, args, CLOSED_LOOP_DEFAULTS["tracking"])
        report = closed_loop_walk(args.run, config, args.out, data=args.data, tracking=tracking,
                                  pushes=[Push.parse(p) for p in args.push], payload=args.payload,
                                  friction=args.friction, start=args.loop_start, render=not args.no_render,
                                  progress=not args.quiet, gif_seconds=args.gif_seconds)
        loop = report["closed_loop"]
        print(f"closed loop: {loop['windows_planned']} of {loop['windows_asked']} windows planned from the measured "
              f"state ({loop['planning_seconds_total']:.1f} s of planning; per window "
              + ", ".join(f"{t:.1f}" for t in loop["planning_seconds"]) + " s)")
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
    from latentctl.sim.tracking import TrackingConfig
    from latentctl.sim.walk_sim import format_walk, simulate_walk

    terrain = Terrain.parse(args.terrain)
    if args.walk is None:  # a pose held standing still on the terrain, beside the oracle's verdict
        from latentctl import load_robot
        from latentctl.sim.stand import format_stand, stand_on_terrain

        report = stand_on_terrain(load_robot(args.robot), terrain, seconds=args.stand,
                                  friction=0.5 if args.friction is None else args.friction,
                                  torque_limit=args.torque_limit, out=args.out)
        print(format_stand(report))
        return 0
    report = simulate_walk(args.walk, friction=args.friction, tracking=config_from_args(TrackingConfig, args),
                           pushes=[Push.parse(p) for p in args.push], payload=args.payload,
                           transition_seconds=args.transition_seconds, render=not args.no_render,
                           gif_seconds=args.gif_seconds, terrain=terrain)
    print(format_walk(report))
    for f in report["files"]:
        print(f"wrote {f}")
    return 0


def _add_simulation_flags(p: Any) -> None:
    """The MuJoCo flags of `simulate` and `walk --closed-loop`: tracking controller, ground, disturbances."""
    from latentctl.sim.tracking import CONTROLLERS, TrackingConfig

    p.add_argument("--friction", type=float, default=None, help="ground friction (default: the oracle's)")
    add_config_flags(p, TrackingConfig, choices={"controller": CONTROLLERS})
    p.add_argument("--push", action="append", default=[], metavar="T:NEWTONS:AXIS[:SECONDS]",
                   help="an external force on the base at T s (axis x, y or z; default 0.1 s); repeatable")
    p.add_argument("--payload", type=float, default=0.0, metavar="KG", help="extra mass on the base [kg]")
    p.add_argument("--no-render", action="store_true", help="skip the GIF")
    p.add_argument("--gif-seconds", type=span, default=None, metavar="T0:T1",
                   help="the GIF shows only this part of the walk [s] (default: all of it)")


def build_parser() -> argparse.ArgumentParser:
    from latentctl import __version__, available_robots

    parser = argparse.ArgumentParser(prog="latentctl", description=__doc__)
    parser.add_argument("--version", action="version", version=f"latentctl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("info", help="print a robot's model facts")
    p.add_argument("--robot", default="anymal_b", help=f"one of {', '.join(available_robots())}, or a URDF path")
    p.add_argument("--friction", type=float, default=0.5, help="friction coefficient for the stability check")
    p.add_argument("--torque-limit", type=float, default=40.0, help="joint torque limit [N m]")
    p.set_defaults(func=_cmd_info)

    from latentctl.data import PRESETS

    p = sub.add_parser("generate", help="generate a labelled dataset of static states (resumable)")
    p.add_argument("--out", required=True, type=output_dir, help="output directory (a rerun finishes an interrupted dataset)")
    p.add_argument("--robot", default=None, help="robot name (default anymal_b)")
    p.add_argument("--n", type=int, default=None, help="number of states (default 88000)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default 0)")
    p.add_argument("--preset", default="paper", choices=sorted(PRESETS), help="parameter preset (default paper)")
    p.add_argument("--config", default=None, help="JSON or TOML file of generation parameters")
    p.add_argument("--shard-size", type=int, default=None, help="states per shard (default 2000)")
    p.add_argument("--friction", type=float, default=None, help="oracle friction coefficient (default 0.5)")
    p.add_argument("--torque-limit", type=float, default=None, help="oracle torque limit [N m] (default 40)")
    p.add_argument("--workers", type=positive_int, default=max(1, os.cpu_count() or 1),
                   help="local worker processes: a local Dask cluster on 127.0.0.1 when > 1 (default: cores)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="any generation parameter, e.g. --set step_length=0.1 --set 'swing_heights=[0, 0.05]' "
                        "(JSON values; names in docs/dataset.md and latentctl.data.GenerationConfig)")
    p.add_argument("--scheduler", default=None, help="a running Dask scheduler, tcp://HOST:PORT (docs/cluster.md)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_generate)

    p = sub.add_parser("train", help="train the latent model or the input-space baseline")
    p.add_argument("--data", required=True, help="dataset directory")
    p.add_argument("--model", default="latent", choices=["latent", "input"])
    p.add_argument("--forces", default="star", choices=["star", "bal", "none"], help="force source in x")
    p.add_argument("--locomotion", action="store_true", help="append the CoM to x (locomotion variant)")
    p.add_argument("--out", required=True, type=output_dir, help="run directory")
    _add_train_flags(p)
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("evaluate", help="test-split metrics of a trained run")
    p.add_argument("run", help="run directory")
    p.add_argument("--data", required=True, help="dataset directory")
    p.add_argument("--split", default="test", choices=["train", "test"])
    p.add_argument("--figures", action="store_true", help="also write the latent-space figures (PNG)")
    p.set_defaults(func=_cmd_evaluate)

    p = sub.add_parser("sweep", help="train a grid (beta x force source) and tabulate it")
    p.add_argument("--data", required=True, help="dataset directory")
    p.add_argument("--out", required=True, type=output_dir, help="sweep directory (finished runs are kept)")
    p.add_argument("--betas", type=float, nargs="+", default=[1e-3, 1e-2, 1e-1, 0.3])
    p.add_argument("--forces", nargs="+", default=["star", "bal"], choices=["star", "bal", "none"])
    p.add_argument("--scheduler", default=None, help="run every training as a task on this Dask scheduler")
    p.add_argument("--workers", type=positive_int, default=1, help="> 1: a local Dask cluster of this many processes")
    _add_train_flags(p)
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("stabilise", help="latent-AM / input-AM stabilisation of unstable states, judged by physics")
    p.add_argument("run", help="run directory of a latent model (latent-AM) or an input classifier (input-AM)")
    p.add_argument("--data", required=True, help="dataset directory")
    p.add_argument("--out", required=True, type=output_dir, help="result directory (trajectories.npz, results.json)")
    from latentctl.control.stabilise import HEADS as AM_HEADS, StabiliseConfig

    add_config_flags(p, StabiliseConfig, help={
        "episodes": "unstable states to stabilise", "steps": "AM steps per episode (200 Hz)",
        "alpha": "step size (None: per head, pose 3e-3, latent 1e-2, input 1e-3, oracle 3e-3; the paper's 1e-3)",
        "split": "choose settings on 'train'; the test split is for the final table",
        "delta_decoding": "x_t = x0 + dec(z_t) - dec(z_0) (--no-delta-decoding: the paper's decoding)",
        "reencode": "re-encode the decoded pose after each step",
        "loss": "auto: the margin hinge with the pose head, BCE(1, y') otherwise",
        "head": "the head AM climbs (auto: the pose head when the run has one); oracle: the C++ oracle's "
                "feasible-region margin with its exact gradient (no learned head)",
        "certify": "m: stop an episode once the oracle certifies it with this support margin",
    }, choices={"split": ("train", "test"), "loss": ("auto", "bce", "hinge", "margin"), "head": AM_HEADS,
                "contact": ("project", "free")})
    p.add_argument("--no-collisions", action="store_true", help="skip the self-collision check (faster)")
    p.set_defaults(func=_cmd_stabilise)

    p = sub.add_parser("robustify", help="oracle-in-the-loop rounds: heads trained on the states AM visits")
    p.add_argument("run", help="run directory (a latent model, or an input classifier)")
    p.add_argument("--data", required=True, help="the run's dataset directory")
    p.add_argument("--out", default=None, type=output_dir, help="output run directory (default: the run itself)")
    from latentctl.training.robustify import HEAD_DEFAULTS, HEADS, RobustifyConfig

    plain, gm = HEAD_DEFAULTS["default"], HEAD_DEFAULTS["gradient-matched"]
    add_config_flags(p, RobustifyConfig, help={
        "head": "auto: the pose head of a latent model (fitted if missing), the classifier of an input run; "
                "gradient-matched: the head on z fitted to the oracle's margin of the decoded pose and to its "
                "exact gradient in z (Sobolev training)",
        "episodes": "mining episodes per round",
        **{k: f"{text} (None: {plain[k]:g}, {gm[k]:g} for gradient-matched)" for k, text in (
            ("rounds", "fine-tunings at most, they stop when fooling stops falling"),
            ("patience", "rounds without a lower fooled rate before they stop"),
            ("accuracy_drop", "a round whose training-split accuracy falls more than this ends the rounds"))},
    }, choices={"head": HEADS})
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_robustify)

    p = sub.add_parser("table", help="print Table I of stabilisation results beside the paper's")
    p.add_argument("results", nargs="+", help="result directories of `latentctl stabilise`")
    p.add_argument("--figures", default=None, help="also write the figures (PNG) into this directory")
    p.set_defaults(func=_cmd_table)

    p = sub.add_parser("ablate", help="the stabilisation ablation table on training-split states")
    p.add_argument("--models", required=True, help="a `latentctl sweep` directory (beta x forces runs, input runs)")
    p.add_argument("--data", required=True, help="dataset directory")
    p.add_argument("--out", required=True, type=output_dir, help="output directory (rows are cached and not redone)")
    p.add_argument("--episodes", type=positive_int, default=300)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scheduler", default=None, help="run every ablation as a task on this Dask scheduler")
    p.add_argument("--workers", type=positive_int, default=1, help="> 1: a local Dask cluster of this many processes")
    p.set_defaults(func=_cmd_ablate)

    p = sub.add_parser("reproduce", help="the whole pipeline with a report (resumes finished stages)")
    p.add_argument("--out", required=True, type=output_dir, help="run directory")
    p.add_argument("--quick", action="store_true", help="small preset: a few minutes on 2 cores")
    p.add_argument("--workers", type=positive_int, default=max(1, os.cpu_count() or 1))
    p.set_defaults(func=_cmd_reproduce)

    p = sub.add_parser("bench", help="time the learned oracle against the analytical one on the same states")
    p.add_argument("run", help="run directory of a trained model")
    p.add_argument("--data", required=True, help="dataset directory (its test states are timed)")
    p.add_argument("--states", type=positive_int, default=1000)
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("export", help="export a run's stability path to the C++ network oracle file")
    p.add_argument("run", help="run directory")
    p.add_argument("--out", required=True, type=output_file, help="output file (.lcnet)")
    p.set_defaults(func=_cmd_export)

    p = sub.add_parser("walk", help="optimise a walking trajectory in the latent space of a locomotion model")
    p.add_argument("run", help="run directory of a latent model trained with --locomotion")
    p.add_argument("--out", required=True, type=output_dir, help="walk directory (walk.npz, walk.json; resumes finished windows)")
    p.add_argument("--data", default=None, help="dataset directory (default: the run's; gives the oracle's mu, tau)")
    from latentctl.control.walk import WalkConfig
    from latentctl.control.walk_terms import TERMS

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
        **{w: f"weight of the '{name}' loss term (latentctl.control.walk_terms; 0 switches it off)"
           for w, name in weights.items()}},
        choices={"contact": ("free", "project"), "base_motion": ("translate", "yaw", "tilt")}, skip=("seed",))
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    from latentctl.sim.closed_loop import START_MODES, closed_loop_flags

    g = p.add_argument_group("closed loop", "plan each window from the simulated robot's measured state and "
                             "track it in MuJoCo (latentctl.sim.closed_loop); the simulate flags below apply")
    g.add_argument("--closed-loop", action="store_true", help="plan window by window from the simulated state")
    g.add_argument("--loop-start", default=START_MODES[0], choices=START_MODES,
                   help="each window starts at the plan's latents with the decoding re-anchored at the measured "
                        "state (plan, the default), or at the encoding of the measured state (encode). Without "
                        f"flags saying otherwise the closed loop uses {closed_loop_flags()} "
                        "(latentctl.sim.closed_loop.CLOSED_LOOP_DEFAULTS)")
    _add_simulation_flags(g)
    p.set_defaults(func=_cmd_walk)

    p = sub.add_parser("simulate", help="track a planned walk in MuJoCo and report how it walks; without a walk, "
                                          "hold the standing pose on --terrain")
    p.add_argument("walk", nargs="?", default=None,
                   help="walk directory of `latentctl walk` (omit it to stand still on --terrain)")
    _add_simulation_flags(p)
    p.add_argument("--terrain", default="flat", metavar="flat|ramp:DEG|step:HEIGHT",
                   help="the ground: a ramp inclined by DEG degrees (the robot faces uphill), or a step HEIGHT [m] "
                        "high under the front feet (standing only); default flat")
    p.add_argument("--stand", type=float, default=2.0, metavar="SECONDS",
                   help="without a walk: how long the pose is held [s] (default 2)")
    p.add_argument("--robot", default="anymal_b", help="without a walk: the robot (default anymal_b)")
    p.add_argument("--torque-limit", type=float, default=40.0,
                   help="without a walk: the oracle's torque limit [N m] (default 40)")
    p.add_argument("--out", type=output_dir, default=None, help="without a walk: write stand.json here")
    p.add_argument("--transition-seconds", type=float, default=None, metavar="S",
                   help="time per stance transition: the plan played at this pace (default: as planned, 2 s)")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("inspect", help="summarise a dataset and validate its shards")
    p.add_argument("dir", help="dataset directory")
    p.set_defaults(func=_cmd_inspect)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except (ValueError, OSError) as e:  # bad input, or a file that cannot be read or written: one line
        print(f"latentctl {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
