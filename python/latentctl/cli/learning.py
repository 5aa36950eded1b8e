"""Commands of the learned models: ``train``, ``evaluate``, ``sweep``, ``robustify``, ``predictor``, ``export``,
``bench``."""

from __future__ import annotations

import argparse

from latentctl.flags import add_cluster_flags, add_config_flags, config_from_args, output_dir, output_file, positive_int

#: TrainConfig fields whose flags need more than their default's type
_TRAIN_CHOICES = {"model": ("latent", "input"), "forces": ("star", "bal", "none")}
_TRAIN_TYPES = {"max_train_states": positive_int}


def register(sub: argparse._SubParsersAction) -> None:
    from latentctl.training import TrainConfig
    from latentctl.training.robustify import HEAD_DEFAULTS, HEADS, RobustifyConfig
    from latentctl.training.sweep import DEFAULT_BETAS, DEFAULT_FORCES

    p = sub.add_parser("train", help="train the latent model or the input-space baseline")
    p.add_argument("--data", required=True, help="dataset directory")
    p.add_argument("--out", required=True, type=output_dir, help="run directory")
    add_config_flags(p, TrainConfig, choices=_TRAIN_CHOICES, types=_TRAIN_TYPES)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("evaluate", help="test-split metrics of a trained run")
    p.add_argument("run", help="run directory")
    p.add_argument("--data", default=None, help="dataset directory (default: the one the run records)")
    p.add_argument("--split", default="test", choices=["train", "test"])
    p.add_argument("--figures", action="store_true", help="also write the latent-space figures (PNG)")
    p.set_defaults(func=_cmd_evaluate)

    p = sub.add_parser("sweep", help="train a grid (beta x force source) and tabulate it")
    p.add_argument("--data", required=True, help="dataset directory")
    p.add_argument("--out", required=True, type=output_dir, help="sweep directory (finished runs are kept)")
    p.add_argument("--betas", type=float, nargs="+", default=list(DEFAULT_BETAS))
    p.add_argument("--forces", dest="force_sources", nargs="+", default=list(DEFAULT_FORCES),
                   choices=_TRAIN_CHOICES["forces"], help="force sources in x")
    add_config_flags(p, TrainConfig, skip=("model", "forces", "locomotion"), types=_TRAIN_TYPES)
    add_cluster_flags(p, "trainings")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("robustify", help="oracle-in-the-loop rounds: heads trained on the states AM visits")
    p.add_argument("run", help="run directory (a latent model, or an input classifier)")
    p.add_argument("--data", default=None, help="dataset directory (default: the one the run records)")
    p.add_argument("--out", default=None, type=output_dir, help="the robustified run's directory (a new run)")
    p.add_argument("--overwrite", action="store_true", help="replace the run's own head instead (no --out)")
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

    from latentctl.training.predictor import PredictorConfig

    p = sub.add_parser("predictor", help="the dynamic constraint predictor of a model of motion: the motion head "
                                         "fitted, and the three forms compared (accuracy, plans fooled)")
    p.add_argument("run", help="run directory (a latent model trained on a dynamic dataset)")
    p.add_argument("--data", default=None, help="dataset directory (default: the one the run records)")
    p.add_argument("--refit", action="store_true", help="fit the motion head again (default: the run's, if fitted)")
    add_config_flags(p, PredictorConfig, types={"max_train_states": positive_int})
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_cmd_predictor)

    p = sub.add_parser("export", help="export a run's stability path to the C++ network oracle file")
    p.add_argument("run", help="run directory")
    p.add_argument("--out", required=True, type=output_file, help="output file (.lcnet)")
    p.set_defaults(func=_cmd_export)

    p = sub.add_parser("bench", help="time the learned oracle against the analytical one on the same states")
    p.add_argument("run", help="run directory of a trained model")
    p.add_argument("--data", default=None, help="dataset directory, whose test states are timed (default: the run's)")
    p.add_argument("--states", type=positive_int, default=1000)
    p.add_argument("--solvers", action=argparse.BooleanOptionalAction, default=True,
                   help="also time the core's solvers beside maintained ones (HiGHS; ProxQP with the [solvers] "
                        "extra) and the oracle beside hpp-centroidal-dynamics (the [peers] extra), on up to 300 "
                        "of the states")
    p.set_defaults(func=_cmd_bench)


def _cmd_train(args: argparse.Namespace) -> int:
    from latentctl.training import TrainConfig, train
    from latentctl.training.evaluate import evaluate_run, format_evaluation

    summary = train(args.data, args.out, config_from_args(TrainConfig, args), progress=not args.quiet)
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
    from latentctl.training import TrainConfig
    from latentctl.training.sweep import format_table, sweep

    rows = sweep(args.data, args.out, betas=args.betas, forces=args.force_sources,
                 base=config_from_args(TrainConfig, args), progress=not args.quiet, scheduler=args.scheduler,
                 workers=args.workers)
    print(format_table(rows))
    return 0


def _cmd_robustify(args: argparse.Namespace) -> int:
    from latentctl.training.evaluate import evaluate_run, format_evaluation
    from latentctl.training.robustify import RobustifyConfig, format_robustify, robustify

    if (args.out is None) == (not args.overwrite):
        raise ValueError("robustify writes a new run: give --out NEW_RUN, or --overwrite to replace the head of "
                         f"'{args.run}' in place (not both)")
    out = args.run if args.overwrite else args.out
    record = robustify(args.run, args.data, out, config_from_args(RobustifyConfig, args), progress=not args.quiet)
    print(f"robustified {record['head']} head into {out} in {format_robustify(record)}")
    print(format_evaluation(evaluate_run(out, args.data)))
    return 0


def _cmd_predictor(args: argparse.Namespace) -> int:
    from latentctl.training.predictor import PredictorConfig, evaluate_predictor, format_predictor

    record = evaluate_predictor(args.run, args.data, config_from_args(PredictorConfig, args), progress=not args.quiet,
                                refit=args.refit)
    print(format_predictor(record))
    from pathlib import Path

    from latentctl.analysis.figures import plans_figure

    print(f"figure: {plans_figure(record, Path(args.run) / 'figures' / 'predictor_plans.png')}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from latentctl.export import export_to_file

    print(f"wrote {export_to_file(args.run, args.out)}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from latentctl.timing.oracles import PAPER_MS, bench_run, format_timings

    print(format_timings(bench_run(args.run, args.data, states=args.states)))
    print(f"The paper: {PAPER_MS['network']} ms (network) vs {PAPER_MS['analytical']} ms (analytical) per state.")
    if args.solvers:
        from latentctl.timing.solvers import format_comparison, solver_comparison

        print()
        from latentctl.runs import open_run

        data = args.data if args.data is not None else open_run(args.run).dataset.path
        print(format_comparison(solver_comparison(data, states=min(args.states, 300))))
    return 0
