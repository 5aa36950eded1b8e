"""States along dynamic gaits (`latentctl generate --preset gait`): the reference controller's own runs in MuJoCo,
and perturbations of their motion around them, labelled by the dynamic oracle (docs/dataset.md#states-along-gaits).
It composes the plant (latentctl.sim) with the dataset's labelling (latentctl.data), which know nothing of each
other: `generate_gait_states` is latentctl.data.generate with this module's shard sampler.

Shard k draws from ``SeedSequence([seed, k])``, as every shard does, and simulates one run of the gait controller
(latentctl.sim.locomotion.GaitController, the plant of latentctl.sim.mujoco_sim):

- **the run**: a trot (3 shards in 4: cycle uniform in [0.5, 0.8] s, forward command uniform in [0, gait_speed]
  m/s, lateral ±0.15 m/s and yaw rate ±0.3 rad/s) or a fast crawl (cycle uniform in [2, 4] s, forward command
  uniform in [0, 0.2 / cycle] m/s: up to 0.1 m/s at a 2 s cycle), `gait_seconds` long, every other one pushed once
  (a horizontal push of 0.1 s changing the base's velocity by up to `push_delta_v` m/s, at a uniform time after
  1.5 s);
- **the states**: the simulated states after the first half second of gait (and before any fall), at the 200 Hz
  samples, each with the acceleration MuJoCo integrated from it (`SimulationResult.motion`, the core's
  convention) and the gait's scheduled contacts; the shard's rows are drawn from them uniformly. Left out: the
  impacts, samples accelerating a joint beyond JOINT_IMPACT or the base's rotation beyond BASE_IMPACT (a
  touch-down's spike and ringing, up to 4,000 rad/s² in MuJoCo's soft contacts: events of no rigid-contact
  model, which the oracle is, and no plan's), and the samples while a push acts (its force is not the feet's);
- **the perturbation**: one row in four keeps the simulated motion; the others add s·u ⊙ bound to v and a, with
  u uniform in [-1, 1] per component, one s = r² (r uniform in [0, 1]) per row, and the bounds of the dynamic
  preset's fields (`base_velocity` ... `joint_acceleration`). The poses are the gait's; the motions cross the
  oracle's boundary on both sides.

The test split is whole shards (runs), a seeded fifth of them: a shard's rows share its run's states, so a
split by rows would put the same simulated state on both sides.

Columns as for the `dynamic` preset; `stance` is the contact set's code Σ_i c_i 2^i (legs LF, LH, RF, RH),
`stance_label` the contact flags, `swing_height` the highest swing foot above the lowest stance foot [m],
`base_height` the base above its standing height [m], `roll`/`pitch` the simulated attitude. MuJoCo is
deterministic on one machine, so the same seed gives byte-identical shards there; on another CPU the simulated
states may differ in their last bits (and a label on the boundary with them).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from latentctl.constants import RATE_HZ
from latentctl.data.config import GenerationConfig
from latentctl.data.dataset import Dataset

#: [s] the states after this much of the gait (the command's ramp has begun, the settling's transient is gone)
WARMUP = 0.5
#: [s] the states within this of a fall are dropped (the robot is no longer walking)
BEFORE_FALL = 0.2
#: the share of rows that keep their simulated motion
UNPERTURBED = 0.25
#: [rad/s^2] a sample accelerating a joint, or the base's rotation, faster than this is an impact (10 times the
#: dynamic preset's perturbation bounds; 1-12 % of a trot's samples)
JOINT_IMPACT = 300.0
BASE_IMPACT = 60.0


def kept_samples(motion: dict[str, np.ndarray], fall_time: float | None, pushes: Any = (),
                 impacts: bool = False) -> np.ndarray:
    """(T,) bool: the samples of a simulated gait (SimulationResult.motion) that are its states: after WARMUP,
    before any fall (BEFORE_FALL), no push acting (`pushes`: latentctl.sim.mujoco_sim.Push) and, unless
    `impacts`, no impact."""
    t, a = motion["time"], motion["a"]
    end = fall_time - BEFORE_FALL if fall_time is not None else np.inf
    smooth = impacts | ((np.abs(a[:, 6:]).max(axis=1) <= JOINT_IMPACT) & (np.abs(a[:, 3:6]).max(axis=1) <= BASE_IMPACT))
    pushed = np.zeros(len(t), dtype=bool)
    for p in pushes:
        pushed |= (t >= p.time) & (t < p.time + p.duration)
    return (t >= WARMUP) & (t < end) & smooth & ~pushed


def contact_code(contacts: np.ndarray) -> np.ndarray:
    """(N,) int8 code Σ_i c_i 2^i of contact flags (N, 4) (legs LF, LH, RF, RH): a gait dataset's `stance`."""
    return (np.asarray(contacts, dtype=np.int64) @ (1 << np.arange(4))).astype(np.int8)


class GaitStateSampler:
    """Simulates and labels the states of one shard of a gait dataset (module docstring); one per process."""

    def __init__(self, config: GenerationConfig) -> None:
        from latentctl.data.generate import ShardSampler

        try:
            import mujoco  # noqa: F401
        except ImportError:
            raise ValueError("the gait preset simulates the reference controller in MuJoCo: install the [sim] "
                             "extra (pip install 'latentctl[sim]')") from None
        self.config = config
        self.labeller = ShardSampler(config)     # the robot, the oracle, the split and the labels of every dataset
        self.robot = self.labeller.robot
        self.last_run: dict[str, Any] | None = None
        # the test split: whole shards (a seeded fifth, or test_size's share), not rows (module docstring)
        shards = config.num_shards
        n_test = min(shards, max(1 if config.num_test else 0, round(shards * config.num_test / config.n)))
        rng = np.random.default_rng(np.random.SeedSequence([config.seed, 2**32 - 1]))
        test_shards = rng.permutation(shards)[:n_test]
        index = np.arange(config.n)
        self.labeller.test_indices = index[np.isin(index // config.shard_size, test_shards)]

    def run_parameters(self, rng: np.random.Generator) -> dict[str, Any]:
        """The run of a shard: the gait, its timing and command, and its push (module docstring)."""
        c = self.config
        if rng.random() < 0.75:
            cycle = rng.uniform(0.5, 0.8)
            run = dict(gait="trot", cycle=cycle, speed=rng.uniform(0.0, c.gait_speed),
                       lateral=rng.uniform(-0.15, 0.15), yaw_rate=rng.uniform(-0.3, 0.3))
        else:
            cycle = rng.uniform(2.0, 4.0)
            run = dict(gait="crawl", cycle=cycle, speed=rng.uniform(0.0, 0.2 / cycle), lateral=0.0, yaw_rate=0.0)
        push = None
        if rng.random() < 0.5 and c.push_delta_v > 0 and c.gait_seconds > 2.0:
            push = dict(time=rng.uniform(1.5, c.gait_seconds - 0.5), delta_v=rng.uniform(0.1, 1.0) * c.push_delta_v,
                        axis=str(rng.choice(["x", "y"])), sign=float(rng.choice([-1.0, 1.0])))
        return {**run, "push": push}

    def simulate(self, run: dict[str, Any]) -> dict[str, np.ndarray]:
        """The run's states: q, v, a, g_b, contacts (scheduled), and the simulated attitude and heights."""
        from latentctl.sim.locomotion import GaitController, LocomotionConfig
        from latentctl.sim.mujoco_sim import Push, Simulation

        from threadpoolctl import threadpool_limits

        robot = self.robot
        controller = GaitController(robot, LocomotionConfig(gait=run["gait"], cycle=run["cycle"], speed=run["speed"],
                                                            lateral=run["lateral"], yaw_rate=run["yaw_rate"]))
        sim = Simulation(robot, friction=self.config.friction)
        pushes = []
        if run["push"] is not None:
            p = run["push"]
            pushes.append(Push(p["time"], p["sign"] * p["delta_v"] * controller.mass / 0.1, p["axis"], 0.1))
        T = int(round(self.config.gait_seconds * RATE_HZ))
        with threadpool_limits(1, user_api="blas"):   # the MPC's matrices are small (locomote)
            sim.start(robot.standing, controller, pushes=pushes)
            for first in range(0, T, int(RATE_HZ)):
                sim.track(np.tile(robot.standing, (min(int(RATE_HZ), T - first), 1)))
                if sim.fell:
                    break
        res = sim.result()
        m = res.motion
        keep = kept_samples(m, res.fall_time if res.fell else None, pushes)
        if keep.sum() < 10:
            raise RuntimeError(f"gait run {run}: only {int(keep.sum())} of {len(keep)} samples are states (after "
                               f"{WARMUP} s, before a fall at {res.fall_time}, without impacts or a push)")
        contacts = controller.gait.contacts_at(m["time"][keep])
        feet_z = res.feet_world[keep][:, :, 2]
        ground = np.where(contacts, feet_z, np.inf).min(axis=1, keepdims=True)
        swing = np.where(contacts, -np.inf, feet_z - ground).max(axis=1)
        return {"q": m["q"][keep], "v": m["v"][keep], "a": m["a"][keep], "g_b": m["g_b"][keep], "contacts": contacts,
                "swing_height": np.maximum(swing, 0.0),
                "base_height": res.base_position[keep][:, 2] - self.labeller.standing_height,
                "roll": res.base_rpy[keep][:, 0], "pitch": res.base_rpy[keep][:, 1]}

    def sample(self, shard: int) -> tuple[dict[str, np.ndarray], dict[str, int]]:
        """Columns of shard `shard` (in index order) and its rejection counts (none: every state is the plant's)."""
        from latentctl.data.generate import REJECTION_REASONS

        c = self.config
        start = shard * c.shard_size
        indices = np.arange(start, min(c.n, start + c.shard_size))
        rng = np.random.default_rng(np.random.SeedSequence([c.seed, shard]))
        run = self.run_parameters(rng)
        self.last_run = run                      # recorded in the shard's metadata
        states = self.simulate(run)
        m = len(indices)
        pick = rng.integers(0, len(states["q"]), size=m)
        rows = {k: v[pick] for k, v in states.items()}
        nq = self.robot.nq
        v_max = np.r_[np.full(6, c.base_velocity), np.full(nq, c.joint_velocity)]
        a_max = np.r_[np.full(3, c.base_acceleration), np.full(3, c.base_angular_acceleration),
                      np.full(nq, c.joint_acceleration)]
        scale = np.where(rng.random(m) < UNPERTURBED, 0.0, rng.random(m) ** 2)[:, None]
        rows["v"] = rows["v"] + scale * rng.uniform(-1.0, 1.0, size=(m, 6 + nq)) * v_max
        rows["a"] = rows["a"] + scale * rng.uniform(-1.0, 1.0, size=(m, 6 + nq)) * a_max
        columns = self.labeller.label_states(rows, indices, stance=contact_code(rows["contacts"]),
                                             stance_label=rows["contacts"].astype(np.float32))
        return columns, dict.fromkeys(REJECTION_REASONS, 0)


def generate_gait_states(config: GenerationConfig, out: str | Path, workers: int = 1, progress: bool = True,
                         scheduler: str | None = None) -> Dataset:
    """Generate (or finish) the dataset of a gait config (motion_source 'gaits', e.g. make_config('gait')) in
    `out`: latentctl.data.generate with GaitStateSampler (same seeds, shards, resume and checks)."""
    from latentctl.data.generate import generate

    if config.motion_source != "gaits":
        raise ValueError(f"generate_gait_states: a config of states along gaits (motion_source 'gaits') expected, "
                         f"got motion_source '{config.motion_source}'")
    return generate(config, out, workers=workers, progress=progress, scheduler=scheduler, sampler=GaitStateSampler)
