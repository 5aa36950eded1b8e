"""Commands of stabilisation (Table I) and of the whole pipeline: ``stabilise``, ``table``, ``ablate``,
``reproduce``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from latentctl.flags import add_cluster_flags, add_config_flags, config_from_args, output_dir, positive_int


def register(sub: argparse._SubParsersAction) -> None:
    from latentctl.planning.heads import HEADS
    from latentctl.planning.stabilise import StabiliseConfig

    p = sub.add_parser("stabilise", help="latent-AM / input-AM stabilisation of unstable states, judged by physics")
    p.add_argument("run", help="run directory of a latent model (latent-AM) or an input classifier (input-AM)")
    p.add_argument("--data", default=None, help="dataset directory (default: the one the run records)")
    p.add_argument("--out", required=True, type=output_dir, help="result directory (trajectories.npz, results.json)")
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
    }, choices={"split": ("train", "test"), "loss": ("auto", "bce", "hinge", "margin"), "head": ("auto", *HEADS),
                "contact": ("project", "free")})
    p.add_argument("--no-collisions", action="store_true", help="skip the self-collision check (faster)")
    p.set_defaults(func=_cmd_stabilise)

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
    add_cluster_flags(p, "ablations")
    p.set_defaults(func=_cmd_ablate)

    p = sub.add_parser("reproduce", help="the whole pipeline with a report (resumes finished stages)")
    p.add_argument("--out", required=True, type=output_dir, help="run directory")
    p.add_argument("--quick", action="store_true", help="small preset: a few minutes on 2 cores")
    p.add_argument("--robot", default="anymal_b", metavar="NAME",
                   help="a bundled robot (latentctl info --robot NAME; docs/robots.md); default anymal_b")
    add_cluster_flags(p, "dataset's shards", scheduler=False)
    p.set_defaults(func=_cmd_reproduce)


def _cmd_stabilise(args: argparse.Namespace) -> int:
    from latentctl.experiments.stabilise import StabiliseConfig, stabilise
    from latentctl.experiments.stabilise import evaluate_result
    from latentctl.judge.table import format_table

    stabilise(args.run, args.data, config_from_args(StabiliseConfig, args), out=args.out)
    print(format_table([evaluate_result(args.out, collisions=not args.no_collisions)]))
    return 0


def _cmd_table(args: argparse.Namespace) -> int:
    from latentctl.experiments.stabilise import evaluate_result
    from latentctl.judge.table import format_table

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
    from latentctl.experiments.ablations import ablate, format_ablations

    rows = ablate(args.models, args.data, args.out, episodes=args.episodes, steps=args.steps, seed=args.seed,
                  scheduler=args.scheduler, workers=args.workers)
    if not rows:
        raise ValueError(f"no models of the ablations found in '{args.models}' (run `latentctl sweep` there first)")
    print(format_ablations(rows, args.episodes))
    return 0


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from latentctl.experiments.pipeline import reproduce

    reproduce(args.out, preset="quick" if args.quick else "full", workers=args.workers, robot=args.robot)
    return 0
