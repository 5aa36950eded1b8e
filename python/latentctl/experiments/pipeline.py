"""`latentctl reproduce`: the whole pipeline, generate -> train (latent and input models) -> evaluate ->
stabilise -> benchmark -> walk (locomotion model, latent trajectory optimisation, MuJoCo) -> trot (states along
gaits, the model of motion, its dynamic constraint predictor, a trot planned in its latent space) -> report, each
stage skipped when its output is already complete (so an interrupted run resumes). `--quick` is a small
preset for a few minutes on 2 cores; the full preset is the paper's scale."""

from __future__ import annotations

import json
import os
import platform
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Callable

from latentctl.io import write_json_atomic, write_text_atomic



@dataclass(frozen=True)
class Preset:
    n: int
    epochs: int
    episodes: int
    walk_cycles: int = 2
    walk_horizon: int = 400
    walk_iterations: int = 300
    oracle_rounds: int = 3
    mining_episodes: int = 2000
    seed: int = 0
    #: the trot: states along gaits (the `gait` preset), the model of motion, its predictor, the planned trot
    gait_n: int = 88_000
    gait_seconds: float = 3.0
    predictor: tuple[tuple[str, Any], ...] = ()     #: PredictorConfig overrides
    trot_iterations: int = 1200
    trot_seconds: float = 20.0


PRESETS = {"quick": Preset(n=24_000, epochs=30, episodes=200, oracle_rounds=1, mining_episodes=500, gait_n=16_000,
                           predictor=(("rounds", 1), ("mining_episodes", 200), ("episodes", 150)), trot_seconds=10.0),
           "full": Preset(n=88_000, epochs=60, episodes=1000),
           "tiny": Preset(n=960, epochs=3, episodes=20, walk_cycles=1, walk_horizon=16, walk_iterations=5, oracle_rounds=1,
                          mining_episodes=50, gait_n=800, gait_seconds=2.0, trot_iterations=5, trot_seconds=1.5,
                          predictor=(("epochs", 3), ("episodes", 20), ("steps", 20), ("alphas", (0.03,)),
                                     ("oracle_alphas", (1e-3,)), ("rounds", 1), ("mining_episodes", 20)))}  # tests


class _Stages:
    """The pipeline's stages: each runs unless its result is there, and its seconds are kept in timings.json
    across resumed invocations, so the report times every result."""

    def __init__(self, out: Path, log: Callable[[str], None]) -> None:
        self.path, self.log = out / "timings.json", log
        self.timings: dict[str, float] = json.loads(self.path.read_text()) if self.path.is_file() else {}

    def __call__(self, name: str, done: bool, fn: Callable[[], Any]) -> None:
        if done:
            self.log(f"[reproduce] {name}: already complete")
            return
        self.log(f"[reproduce] {name} ...")
        t0 = time.perf_counter()
        fn()
        self.timings[name] = round(time.perf_counter() - t0, 1)
        write_json_atomic(self.path, self.timings)


def reproduce(out: str | os.PathLike, preset: str = "quick", workers: int = 1,
              log: Callable[[str], None] = print, robot: str = "anymal_b") -> Path:
    """Run (or finish) the pipeline of `robot` (a bundled name) in `out`; returns the report's path. The
    dataset's parameters are the paper's scaled to the robot (latentctl.data.config.SCALED)."""
    import latentctl
    from latentctl.data import Dataset, generate, make_config

    if preset not in PRESETS:
        raise ValueError(f"unknown preset '{preset}'; known: {', '.join(PRESETS)}")
    p = PRESETS[preset]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    params_path = out / "pipeline.json"
    params = {"preset": preset, "robot": robot, **asdict(p), "latentctl_version": latentctl.__version__}
    if params_path.is_file():
        held = json.loads(params_path.read_text())
        if (held["preset"], held.get("robot", "anymal_b")) != (preset, robot):
            raise ValueError(f"'{out}' holds a '{held['preset']}' run of {held.get('robot', 'anymal_b')}; use another "
                             "directory")
    write_json_atomic(params_path, params)
    stage = _Stages(out, log)
    data_dir = out / "data"
    stage("generate", (data_dir / "summary.json").is_file() and not Dataset(data_dir).missing_shards()
          if (data_dir / "dataset.json").is_file() else False,
          lambda: generate(make_config(robot=robot, n=p.n, seed=p.seed), data_dir, workers=workers, progress=False))
    dataset = Dataset(data_dir)
    _learning_stages(stage, out, p, dataset)
    _walk_stages(stage, out, p, latentctl.load_robot(robot))
    _trot_stages(stage, out, p, robot, workers)
    report = write_report(out, dataset, params, stage.timings)
    log(f"[reproduce] report: {report}")
    return report


def _learning_stages(stage: _Stages, out: Path, p: Any, dataset: Any) -> None:
    """Train the runs, stabilise with each (Table I), time the oracles and the solvers."""
    from latentctl.analysis.figures import latent_figures
    from latentctl.analysis.stabilisation import stabilisation_figures
    from latentctl.experiments.stabilise import StabiliseConfig, evaluate_result, stabilise
    from latentctl.timing.solvers import solver_comparison
    from latentctl.training import TrainConfig, train
    from latentctl.training.evaluate import evaluate_run

    # latent: the default (beta 1e-3, pose head, oracle rounds); latent-beta0.3: the previous default's model, for
    # its Table I rows; input: the baseline after the same oracle rounds; locomotion: the walk's model.
    rounds = dict(oracle_rounds=p.oracle_rounds, mining_episodes=p.mining_episodes)
    runs = {"latent": TrainConfig(epochs=p.epochs, seed=p.seed, **rounds),
            "latent-beta0.3": TrainConfig(epochs=p.epochs, seed=p.seed, beta=0.3, pose_head=False),
            "input": TrainConfig(model="input", epochs=p.epochs, seed=p.seed, **rounds),
            "locomotion": TrainConfig(epochs=p.epochs, seed=p.seed, locomotion=True)}
    for kind, cfg in runs.items():
        run = out / kind
        stage(f"train {kind}", (run / "evaluation.json").is_file(),
              lambda run=run, cfg=cfg: (train(dataset, run, cfg, progress=False), evaluate_run(run, dataset)))
    stage("latent figures", (out / "latent" / "figures" / "latent_kpca.png").is_file(),
          lambda: latent_figures(out / "latent", dataset))
    experiments = {name: (out / run, StabiliseConfig(episodes=p.episodes, seed=p.seed, **overrides))
                   for name, (run, overrides) in EXPERIMENTS.items()}
    for name, (run, cfg) in experiments.items():
        res = out / name
        stage(name, (res / "results.json").is_file(),
              lambda run=run, cfg=cfg, res=res: (stabilise(run, dataset, cfg, out=res), evaluate_result(res)))
    stage("stabilisation figures", (out / "figures" / "joint_velocity_acceleration.png").is_file(),
          lambda: stabilisation_figures([out / n for n in experiments], out / "figures"))
    stage("benchmark", (out / "bench.json").is_file(), lambda: _bench(out, dataset))
    stage("solvers and peer", (out / "solvers.json").is_file(),
          lambda: write_json_atomic(out / "solvers.json", solver_comparison(dataset)))


def _walk_stages(stage: _Stages, out: Path, p: Any, robot: Any) -> None:
    """The walk open loop and closed, in MuJoCo, and the same push on each; the locomotion run is opened once,
    when a stage first needs it."""
    from functools import cache

    from latentctl.experiments.closed_loop import CLOSED_LOOP_DEFAULTS, closed_loop_walk
    from latentctl.experiments.walk import walk
    from latentctl.experiments.walk_sim import simulate_walk
    from latentctl.planning.walk.plan import WalkConfig
    from latentctl.runs import open_workspace
    from latentctl.sim.controllers import TrackingConfig

    locomotion = cache(lambda: open_workspace(out / "locomotion", out / "data"))
    tracking = TrackingConfig(**CLOSED_LOOP_DEFAULTS["tracking"])
    walk_cfg = WalkConfig(cycles=p.walk_cycles, horizon=p.walk_horizon, iterations=p.walk_iterations, seed=p.seed)
    stage("walk", (out / "walk" / "walk.json").is_file(),
          lambda: walk(locomotion(), walk_cfg, out=out / "walk", progress=False))
    stage("simulate walk", (out / "walk" / "simulation.json").is_file(), lambda: simulate_walk(out / "walk"))
    # the closed loop with its defaults (the best measured combination, docs/walking.md)
    loop_walk = CLOSED_LOOP_DEFAULTS["walk"]
    loop_cfg = replace(walk_cfg, **{**loop_walk, "iterations": min(walk_cfg.iterations, loop_walk["iterations"])})
    stage("closed-loop walk", (out / "walk-closed-loop" / "simulation.json").is_file(),
          lambda: closed_loop_walk(locomotion(), loop_cfg, out / "walk-closed-loop", tracking=tracking,
                                   gif_seconds=(0.0, 12.0), progress=False))
    # the same push mid-swing, open loop and closed (docs/walking.md, "Push recovery")
    push, shown = report_push(robot, walk_cfg)
    stage("push, open loop", (out / "walk-push" / "simulation.json").is_file(),
          lambda: simulate_walk(out / "walk", tracking=tracking, pushes=[push], out=out / "walk-push",
                                gif_seconds=shown, figures=False))
    stage("push, closed loop", (out / "walk-closed-loop-push" / "simulation.json").is_file(),
          lambda: closed_loop_walk(locomotion(), loop_cfg, out / "walk-closed-loop-push",
                                   nominal_dir=out / "walk-closed-loop" / "nominal",   # the same plan, made once
                                   tracking=tracking, pushes=[push], gif_seconds=shown, figures=False,
                                   progress=False))


def _trot_stages(stage: _Stages, out: Path, p: Any, robot: str, workers: int) -> None:
    """States along gaits, the model of motion and its dynamic constraint predictor, and the trot planned in its
    latent space, tracked in MuJoCo beside the reference controller's MPC plan (docs/trot.md)."""
    from latentctl.data import Dataset, make_config
    from latentctl.experiments.gait_states import generate_gait_states
    from latentctl.experiments.trot import open_trot_context, trot
    from latentctl.planning.gait_plan import CyclePlanConfig
    from latentctl.training import TrainConfig, train
    from latentctl.training.evaluate import evaluate_run
    from latentctl.training.predictor import PredictorConfig, evaluate_predictor

    data_dir = out / "data-gait"
    config = make_config("gait", robot=robot, n=p.gait_n, seed=p.seed, gait_seconds=p.gait_seconds,
                         shard_size=min(500, p.gait_n // 2))
    stage("generate gait states", (data_dir / "summary.json").is_file() and not Dataset(data_dir).missing_shards()
          if (data_dir / "dataset.json").is_file() else False,
          lambda: generate_gait_states(config, data_dir, workers=workers, progress=False))
    run = out / "motion"
    stage("train motion", (run / "evaluation.json").is_file(),
          lambda: (train(Dataset(data_dir), run, TrainConfig(forces="none", locomotion=True, beta=1e-3, epochs=p.epochs,
                                                             seed=p.seed, threads=1), progress=False),
                   evaluate_run(run, Dataset(data_dir))))
    stage("predictor", (run / "predictor.json").is_file(),
          lambda: evaluate_predictor(run, Dataset(data_dir), PredictorConfig(seed=p.seed, **dict(p.predictor)),
                                     progress=False))
    def planned_trot() -> None:
        import torch

        torch.set_num_threads(1)    # a shared CPU (docs/performance.md); the predictor's stage sets it too
        trot(open_trot_context(run, data_dir), CyclePlanConfig(iterations=p.trot_iterations, seed=p.seed),
             seconds=p.trot_seconds, out=out / "trot", gif_seconds=(0.0, min(5.0, p.trot_seconds)), progress=False)

    stage("trot", (out / "trot" / "trot.json").is_file(), planned_trot)


#: The report's push: sideways (+y), this share of the robot's weight, for PUSH_SECONDS, at the start of the
#: sixth window, when the right hind foot is at mid-swing (ANYmal B: 120 N, 24 N s, which both loops survive;
#: the table of docs/walking.md goes up to where they fall)
PUSH_WEIGHT_SHARE = 0.4
PUSH_SECONDS = 0.2


def report_push(robot: Any, config: Any) -> tuple[Any, tuple[float, float]]:
    """(the report's Push for `robot` (latentctl.Robot) on a walk of WalkConfig `config`, the seconds its
    GIFs show: 2 s before the push to 4 s after, within the walk)."""
    from latentctl.constants import G_WORLD, RATE_HZ
    from latentctl.sim.mujoco_sim import Push

    window = config.horizon / RATE_HZ
    t = 5 * window
    force = round(PUSH_WEIGHT_SHARE * robot.total_mass * -float(G_WORLD[2]), -1)   # weight [N]
    return Push(t, force, "y", PUSH_SECONDS), (max(0.0, t - 2.0), min(config.windows * window, t + 4.0))


#: Table I's rows: result directory -> (run, StabiliseConfig overrides). The default; the same model climbing
#: the oracle's own margin with its exact gradient (no learned head: the bound a head is measured against); the
#: previous default (beta 0.3, delta decoding, the head on z, free contacts); the paper's setting on that
#: model; input-AM.
EXPERIMENTS: dict[str, tuple[str, dict[str, Any]]] = {
    "stab-latent": ("latent", {}),
    "stab-oracle": ("latent", dict(head="oracle")),
    "stab-latent-previous": ("latent-beta0.3", dict(head="latent", contact="free", alpha=1e-2)),
    "stab-latent-paper": ("latent-beta0.3", dict(head="latent", contact="free", alpha=1e-3, delta_decoding=False)),
    "stab-input": ("input", {}),
}


def _bench(out: Path, dataset) -> None:
    from latentctl.timing.oracles import add_speed_ups, bench_run

    rows = bench_run(out / "latent", dataset) + bench_run(out / "input", dataset, analytical=False)
    add_speed_ups(rows)  # the analytical oracle is timed once, for both models
    write_json_atomic(out / "bench.json", rows)


def _summary(params: dict[str, Any], files: dict[str, Any], timings: dict[str, float], robot: str) -> list[str]:
    """The five lines at the top of the report: what ran, and the headline numbers beside the paper's.
    `files`: the report's loaded result files (write_report)."""
    import latentctl
    from latentctl.judge.table import PAPER

    latent, inp = files["stab-latent"], files["stab-input"]
    ev = files["latent"]
    walk_m, loop_m = files["walk"]["metrics"], files["walk-closed-loop"]["metrics"]
    bench = {r["oracle"]: r["seconds_per_state"] for r in files["bench"]}
    net = next(v for k, v in bench.items() if k.startswith("network (latent), C++") and "single" in k)
    lp = next(v for k, v in bench.items() if k.startswith("analytical lp (label), single"))

    trot, predictor = files["trot"], files["predictor"]
    planned, command = trot["runs"]["plan"], trot["runs"]["command"]

    def strict(res: dict[str, Any]) -> str:
        r = res["strict"]["rates"]["success_and_feasible"]
        return f"{100 * r['rate']:.1f} % ({100 * r['ci95'][0]:.1f}-{100 * r['ci95'][1]:.1f})"

    ran = f"{sum(timings.values()):.0f} s of stages on {os.cpu_count()} CPU cores" if timings else "no stage timed"
    return [
        f"- **Ran**: the **{params['preset']}** preset ({params['n']:,} states of {robot}, "
        f"seed {params['seed']}; latentctl {latentctl.__version__}): {ran}.",
        f"- **Table I, strict protocol** (success & feasible, 95 % CI): latent-AM {strict(latent)}, input-AM "
        f"{strict(inp)}; the paper, judged more loosely: {100 * PAPER['latent']['success_and_feasible']:.1f} % and "
        f"{100 * PAPER['input']['success_and_feasible']:.1f} %.",
        f"- **Model** (test split): stability accuracy {100 * ev['stability_accuracy']:.2f} %, stance "
        f"{100 * ev['stance_accuracy']:.2f} %, joint angles reconstructed to "
        f"{ev['joint_error_max_per_state']['median']:.3f} rad (median of the largest error per state).",
        f"- **Walk** (MuJoCo, {params['walk_cycles']} cycles): {100 * walk_m['forward_distance_m']:.1f} cm forward, "
        f"contacts as planned {100 * walk_m['contact_agreement_all_feet']:.1f} %, slip "
        f"{1e3 * walk_m['slip_per_contact_phase_m']['median']:.1f} mm per contact phase, "
        f"{'no fall' if not walk_m['fell'] else 'fell'}; closed loop (re-planned from the measured state each "
        f"window, balance controller): {100 * loop_m['forward_distance_m']:.1f} cm, "
        f"{100 * loop_m['contact_agreement_all_feet']:.1f} %, {1e3 * loop_m['slip_per_contact_phase_m']['median']:.1f} mm, "
        f"{'no fall' if not loop_m['fell'] else 'fell'}.",
        f"- **Trot** (MuJoCo, {trot['seconds']:g} s at {trot['locomotion']['speed']:g} m/s, planned in the latent space "
        f"of a model of motion): {planned['speed_m_s']:.3f} m/s, contacts as planned "
        f"{100 * planned['contacts_as_scheduled']:.1f} %, {'no fall' if not planned['fell'] else 'fell'}, the planned "
        f"samples {100 * trot['plan']['oracle_feasible']:.1f} % dynamically feasible by the oracle; the reference "
        f"controller's MPC plan on the same tracker {command['speed_m_s']:.3f} m/s. Dynamic constraint predictor: "
        f"{100 * predictor['test']['accuracy']['motion']['all']:.2f} % (the head on z "
        f"{100 * predictor['test']['accuracy']['latent']['all']:.2f} %).",
        f"- **Oracles** (one state): network {1e3 * net:.3f} ms, analytical {1e3 * lp:.3f} ms (the paper: 0.72 and "
        f"6.56 ms). Figures: latent/figures/, figures/, walk/; every column of Table I in the appendix; "
        f"this report as one file: report.html.",
    ]


def _push_section(files: dict[str, Any]) -> list[str]:
    """The report's lines on the push: open loop beside closed, a table and the two GIFs."""
    p = files["walk-push"]["metrics"]["pushes"][0]
    flag = f"--push {p['time']:g}:{p['force']:g}:{p['axis']}:{p['duration']:g}"
    runs = {f"open loop (`latentctl simulate walk {flag} --out walk-push`)": files["walk-push"],
            f"closed loop (`latentctl walk locomotion --closed-loop {flag} --out walk-closed-loop-push`)":
                files["walk-closed-loop-push"]}
    lines = [f"### A sideways push mid-swing: {p['force']:g} N along {p['axis']} for {p['duration']:g} s at "
             f"{p['time']:g} s ({p['force'] * p['duration']:g} N s), open loop and closed", "",
             "| | survived | max abs roll rad | forward cm | contacts as planned, per foot % | slip median mm |",
             "|---|---|---|---|---|---|"]
    for name, r in runs.items():
        m = r["metrics"]
        lines.append(f"| {name} | {m['pushes'][0]['survived']} | {m['max_abs_roll_rad']:.3f} | "
                     f"{100 * m['forward_distance_m']:.1f} | {100 * m['contact_agreement_feet']:.1f} | "
                     f"{1e3 * m['slip_per_contact_phase_m']['median']:.1f} |")
    return lines + ["", "![open loop, pushed](walk-push/walk.gif) ![closed loop, pushed](walk-closed-loop-push/walk.gif)",
                    "", "Where both fall, and why neither survives twice the other's impulse: docs/walking.md, "
                    "\"Push recovery\"."]


def _trot_section(files: dict[str, Any], params: dict[str, Any]) -> list[str]:
    """The report's lines on the trot: the predictor's three forms, the planned trot beside the MPC's, figures."""
    from latentctl.experiments.trot import format_trot
    from latentctl.training.predictor import format_predictor

    return ["## Trot (planned in latent space with the dynamic constraint predictor, tracked in MuJoCo)", "",
            f"States along the reference controller's gaits (`latentctl generate --preset gait`, {params['gait_n']:,} "
            "states), the model of motion trained on them (x with v and a), its dynamic constraint predictor in three "
            "forms (`latentctl predictor motion`; docs/predictor.md):", "", "```", format_predictor(files["predictor"]),
            "```", "",
            f"One trot cycle planned in that latent space and tracked by the gait controller, beside the controller's "
            f"own MPC plan on the same tracker (`latentctl trot motion --seconds {files['trot']['seconds']:g}`; "
            "docs/trot.md):", "", "```", format_trot(files["trot"]), "```", "",
            "![the planned cycle against the tracked robot](trot/trot_plan.png)", "",
            "![the latent plan, tracked](trot/plan/locomotion.gif) ![the MPC plan, tracked](trot/command/locomotion.gif)"]


def write_report(out: Path, dataset, params: dict[str, Any], timings: dict[str, float]) -> Path:
    """Write OUT/report.md and its self-contained copy OUT/report.html (figures embedded)."""
    import latentctl
    from latentctl.analysis.html import markdown_to_html
    from latentctl.judge.table import format_compact, format_table
    from latentctl.data import format_summary, summarise
    from latentctl.experiments.closed_loop import closed_loop_flags
    from latentctl.experiments.walk_sim import format_walk
    from latentctl.timing.solvers import format_comparison
    from latentctl.timing.oracles import format_timings
    from latentctl.training.evaluate import format_evaluation

    def load(path: Path) -> Any:
        return json.loads(path.read_text())

    # every result file the report reads, read once
    files: dict[str, Any] = {n: load(out / n / "results.json") for n in EXPERIMENTS}
    files.update({kind: load(out / kind / "evaluation.json") for kind in ("latent", "input", "locomotion", "motion")},
                 trot=load(out / "trot" / "trot.json"), predictor=load(out / "motion" / "predictor.json"),
                 walk=load(out / "walk" / "simulation.json"), bench=load(out / "bench.json"),
                 solvers=load(out / "solvers.json"),
                 **{k: load(out / k / "simulation.json") for k in ("walk-closed-loop", "walk-push",
                                                                   "walk-closed-loop-push")})
    results = [files[n] for n in EXPERIMENTS]
    lines = [
        "# latentctl: reproduction of *First Steps: Latent-Space Control with Semantic Constraints for Quadruped "
        "Locomotion* (Mitchell et al., IROS 2020)", "",
        *_summary(params, files, timings, dataset.config['robot']), "",
        f"Preset **{params['preset']}** ({params['n']} states, {params['epochs']} epochs at most, {params['episodes']} "
        f"stabilisation episodes, seed {params['seed']}); latentctl {latentctl.__version__}, Python "
        f"{platform.python_version()}, torch {__import__('torch').__version__}, robot {dataset.config['robot']}, "
        f"{os.cpu_count()} CPU cores.", "",
        "## Table I: stabilisation", "",
        "Rows: latent-AM with latentctl's defaults; the same model climbing the oracle's own margin by its exact "
        "gradient (no learned head, so nothing to fool: the bound); the previous default, the paper's setting on "
        "that model, and input-AM (its classifier after the same oracle rounds). The strict protocol is the headline, the paper's "
        "looser reading beside it (docs/stabilisation.md); every column is in the appendix.", "",
        format_compact(results), "",
        "![joint velocity and acceleration](figures/joint_velocity_acceleration.png)", "",
        "![latent trajectory](figures/latent_trajectory.png)", "", "![snapshots](figures/trajectory_snapshots.png)", "",
        "## Models (test split)", "",
        "Latent model (VAE + stability and stance heads):", "", "```",
        format_evaluation(files["latent"]), "```", "",
        "Input-space baseline:", "", "```", format_evaluation(files["input"]), "```", "",
        "Latent space by stance and by stability (the paper's Fig. 3 and 5), and the posterior variance per "
        "dimension:", "",
        "![latent space](latent/figures/latent_kpca.png)", "", "![posterior variance](latent/figures/posterior_variance.png)",
        "",
        "## Walking (latent trajectory optimisation, tracked in MuJoCo)", "",
        "The locomotion variant of the latent model (CoM appended to x):", "", "```",
        format_evaluation(files["locomotion"]), "```", "",
        f"`latentctl walk` ({params['walk_cycles']} cycles of the eight stances, {params['walk_iterations']} "
        f"descent steps per window), then `latentctl simulate` (docs/walking.md):", "",
        format_walk(files["walk"]), "",
        "![walk](walk/walk.gif)", "", "![stances and contacts](walk/stances.png)", "", "![joints](walk/joints.png)", "",
        "![base](walk/base.png)", "",
        f"Closed loop: `latentctl walk --closed-loop` (its defaults: `{closed_loop_flags()}`), each window planned from the simulated robot's measured state, its descent warm-started from a nominal plan made before the walk, and tracked by the "
        "balance controller (planning "
        f"{files['walk-closed-loop']['closed_loop']['planning_seconds_total']:.0f} s in all):", "",
        format_walk(files["walk-closed-loop"]), "",
        "![closed-loop walk, the first 12 s](walk-closed-loop/walk.gif)", "",
        "![stances and contacts](walk-closed-loop/stances.png)", "",
        *_push_section(files), "",
        *_trot_section(files, params), "",
        "## Oracle timing (same states, this machine)", "", format_timings(files["bench"]), "",
        "The paper: 0.72 ms (network) vs 6.56 ms (analytical) per state.", "",
        format_comparison(files["solvers"]), "",
        "## Dataset", "", "```", format_summary(summarise(dataset)), "```", "",
        "## Stage times (s, each when it ran)", "", " | ".join(f"{k} {v:g}" for k, v in timings.items()) or "(none)", "",
        "## Appendix: Table I, every column", "", format_table(results), "",
    ]
    text = "\n".join(lines)
    write_text_atomic(out / "report.html", markdown_to_html(text, out, title=f"latentctl report ({params['preset']})"))
    return write_text_atomic(out / "report.md", text)

