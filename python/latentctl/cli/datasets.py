"""Commands of the robot and its datasets: ``info``, ``generate``, ``inspect``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

from latentctl.flags import add_cluster_flags, add_config_flags, output_dir


def register(sub: argparse._SubParsersAction) -> None:
    from latentctl import available_robots
    from latentctl.data import PRESETS, GenerationConfig
    from latentctl.data.config import ROBOT_FILE_FIELDS

    p = sub.add_parser("info", help="print a robot's model facts")
    p.add_argument("--robot", default="anymal_b", help=f"one of {', '.join(available_robots())}, or a URDF path")
    add_config_flags(p, GenerationConfig, skip=[f.name for f in dataclasses.fields(GenerationConfig)
                                                 if f.name not in ROBOT_FILE_FIELDS])  # --srdf, --feet, --standing
    p.add_argument("--friction", type=float, default=0.5, help="friction coefficient for the stability check")
    p.add_argument("--torque-limit", type=float, default=None,
                   help="joint torque limit [N m] (default: half the robot's smallest effort limit, ANYmal B 40)")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser("generate", help="generate a labelled dataset of static states (resumable)")
    p.add_argument("--out", required=True, type=output_dir, help="output directory (a rerun finishes an interrupted dataset)")
    p.add_argument("--preset", default="paper", choices=sorted(PRESETS), help="parameter preset (default paper)")
    p.add_argument("--config", default=None, help="JSON or TOML file of generation parameters")
    add_config_flags(p, GenerationConfig, skip=("preset",), help={"robot": f"one of {', '.join(available_robots())}"})
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="any generation parameter, e.g. --set step_length=0.1 --set 'swing_heights=[0, 0.05]' "
                        "(JSON values; names in docs/dataset.md and latentctl.data.GenerationConfig)")
    add_cluster_flags(p, "shards")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_generate)

    p = sub.add_parser("inspect", help="summarise a dataset and validate its shards")
    p.add_argument("dir", help="dataset directory")
    p.set_defaults(func=_cmd_inspect)


def _cmd_info(args: argparse.Namespace) -> int:
    """Print the model facts of a robot: mass, joints and limits, standing pose, feet, CoM, torques."""
    from latentctl import load_robot
    from latentctl.robots import default_torque_limit, describe_robot

    t0 = time.perf_counter()
    robot = load_robot(args.robot, srdf_path=args.srdf, feet=args.feet, standing=args.standing)
    print(f"{args.robot}, loaded in {(time.perf_counter() - t0) * 1e3:.1f} ms")
    tau = default_torque_limit(robot) if args.torque_limit is None else args.torque_limit
    print(describe_robot(robot, friction=args.friction, torque_limit=tau))
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    """Generate (or finish) a labelled dataset."""
    from latentctl.data import GenerationConfig, format_summary, generate, make_config, summarise

    # the flags given, over the preset and the config file (make_config ignores the None of a flag not given)
    overrides = {f.name: getattr(args, f.name, None) for f in dataclasses.fields(GenerationConfig) if f.name != "preset"}
    for item in args.set or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"--set expects KEY=VALUE, got '{item}'")
        try:
            overrides[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key.strip()] = value
    config = make_config(args.preset, args.config, **overrides)
    sampler = None
    if config.motion_source == "gaits":   # states along the gait controller's runs, simulated in MuJoCo
        from latentctl.experiments.gait_states import GaitStateSampler as sampler
    dataset = generate(config, args.out, workers=args.workers, progress=not args.quiet, scheduler=args.scheduler,
                       sampler=sampler)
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
