"""Dataset generation: static ANYmal states in the eight stances of a walk, labelled by the core.

Work is split into shards of ``shard_size`` states; shard k draws from its own generator
``SeedSequence([seed, k])`` and takes the states with indices [k * shard_size, ...), stance = index mod 8.
So the data do not depend on how many workers run or in which order shards finish, and a rerun after an
interruption regenerates exactly the missing shards.

Sampling one state (docs/design-learning.md#dataset): nominal footholds from the standing configuration plus the
stance's stride offsets (gait.py), the swing foot raised to a height drawn from ``swing_heights``; the CoM
uniform within +-com_range_x / +-com_range_y of the four nominal footholds' centroid; base height and roll /
pitch uniform around standing (so g_b varies); joint angles by IK (the base is shifted until the CoM lands
on its target, ``com_iterations`` fixed-point passes). Rejected and counted: IK failures, joint-limit
violations (the robot's limit profile), self-collisions. Labels: the lp oracle (a troubled solve is labelled
by its minimum violation, never dropped), the feasible-region margin, the support-polygon margin, and both
force distributions.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

import latentctl
from latentctl import gait
from latentctl.cluster import map_tasks
from latentctl.constants import G_WORLD
from latentctl.data.config import GenerationConfig
from latentctl.data.dataset import (
    FORMAT,
    FORMAT_VERSION,
    Dataset,
    fingerprint,
    read_shard,
    shard_name,
    write_shard,
)
from latentctl.io import write_json_atomic

REJECTION_REASONS = ("ik", "joint_limits", "self_collision")
MAX_DRAWS_PER_STATE = 1000  # guards against settings under which almost nothing is accepted
IK_TOLERANCE = 1e-10  # [m]


def robot_description(robot: latentctl.Robot) -> dict[str, Any]:
    import hashlib

    return {
        "name": robot.name,
        "urdf": robot.urdf_path.name,
        "urdf_sha256": hashlib.sha256(robot.urdf_path.read_bytes()).hexdigest(),
        "total_mass": robot.total_mass,
        "joint_names": list(robot.joint_names),
        "lower_limits": robot.lower_limits.tolist(),
        "upper_limits": robot.upper_limits.tolist(),
        "limits_source": robot.limits_source,
    }


def _rotation(roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """(N, 3, 3) world-from-base rotations R = Ry(pitch) Rx(roll) (yaw 0: the walk goes along world x)."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    R = np.zeros((len(roll), 3, 3))
    R[:, 0] = np.stack([cp, sp * sr, sp * cr], axis=1)
    R[:, 1] = np.stack([np.zeros_like(cr), cr, -sr], axis=1)
    R[:, 2] = np.stack([-sp, cp * sr, cp * cr], axis=1)
    return R


class ShardSampler:
    """Samples and labels the states of one shard; one per process (it owns the robot and the oracle)."""

    def __init__(self, config: GenerationConfig) -> None:
        self.config = config
        self.gait = gait.CRAWL  #: the stances sampled (the paper's crawl: every dataset so far)
        self.robot = latentctl.load_robot(**config.robot_spec())
        self.oracle = latentctl.StabilityOracle(self.robot, friction=config.friction,
                                                torque_limit=config.torque_limit, cone_edges=config.cone_edges)
        standing_feet = self.robot.foot_positions(self.robot.standing)
        self.standing_height = float(-standing_feet[:, 2].mean())
        self.standing_feet_w = standing_feet + np.array([0.0, 0.0, self.standing_height])  # on z = 0
        # The fixed seeded split: the first round(0.2 n) of a permutation of all indices are the test states.
        split_rng = np.random.default_rng(np.random.SeedSequence([config.seed, 2**32 - 1]))
        self.test_indices = split_rng.permutation(config.n)[: config.num_test]

    def _candidates(self, rng: np.random.Generator, stances: np.ndarray) -> dict[str, np.ndarray]:
        c, m = self.config, len(stances)
        feet_w = np.repeat(self.standing_feet_w[None], m, axis=0)
        feet_w[:, :, 0] += np.stack([self.gait.foothold_offsets(int(s), c.step_length) for s in stances])
        centroid = feet_w[:, :, :2].mean(axis=1)
        swing = ~np.stack([self.gait.contacts(int(s)) for s in stances])     # (m, 4) the feet in the air
        heights = np.asarray(c.swing_heights)[rng.integers(0, len(c.swing_heights), size=m)]  # one per state
        heights = np.where(swing.any(axis=1), heights, 0.0)
        feet_w[:, :, 2] = np.where(swing, heights[:, None], feet_w[:, :, 2])
        com_target = centroid + rng.uniform([-c.com_range_x, -c.com_range_y], [c.com_range_x, c.com_range_y], size=(m, 2))
        base_height = rng.uniform(*c.base_height_range, size=m)
        roll, pitch = rng.uniform(-c.tilt_range, c.tilt_range, size=(2, m))
        cand = dict(stance=stances, feet_w=feet_w, com_target=com_target, swing_height=heights,
                    base_height=base_height, roll=roll, pitch=pitch)
        if c.terrain:  # drawn after everything else: flat datasets keep their random stream
            feet_w[:, :, 2] += rng.uniform(0.0, c.step_height, size=(m, 4))  # each foot's ground (a swing foot's too)
            tilt, azimuth = rng.uniform(0.0, c.slope, size=(m, 4)), rng.uniform(0.0, 2 * np.pi, size=(m, 4))
            cand["normals_w"] = np.stack([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth),
                                          np.cos(tilt)], axis=2)  # (m, 4, 3) in the world
        if c.dynamic:  # drawn last: datasets at rest keep their random stream
            nq = self.robot.nq
            v_max = np.r_[np.full(6, c.base_velocity), np.full(nq, c.joint_velocity)]
            a_max = np.r_[np.full(3, c.base_acceleration), np.full(3, c.base_angular_acceleration),
                          np.full(nq, c.joint_acceleration)]
            cand["v"] = rng.uniform(-1.0, 1.0, size=(m, 6 + nq)) * v_max
            cand["a"] = rng.uniform(-1.0, 1.0, size=(m, 6 + nq)) * a_max
        return cand

    def _solve_pose(self, cand: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """IK with the base placed so that the CoM projects onto its target: (q, converged (N,), g_b)."""
        m = len(cand["stance"])
        R = _rotation(cand["roll"], cand["pitch"])
        Rt = np.transpose(R, (0, 2, 1))
        base = np.zeros((m, 3))
        base[:, 2] = self.standing_height + cand["base_height"]
        com_b = np.repeat(self.robot.center_of_mass(self.robot.standing)[None], m, axis=0)
        for _ in range(self.config.com_iterations):
            base[:, :2] = cand["com_target"] - np.einsum("nij,nj->ni", R, com_b)[:, :2]
            feet_b = np.einsum("nij,nkj->nki", Rt, cand["feet_w"] - base[:, None, :])
            q, _, residual = self.robot.inverse_kinematics(feet_b, tolerance=IK_TOLERANCE)
            com_b = self.robot.center_of_mass(q)
        g_b = np.einsum("nij,j->ni", Rt, G_WORLD)
        # reached, whatever the limits: the joint limits are a rejection reason of their own (sample)
        return q, (residual <= IK_TOLERANCE).all(axis=1), g_b

    def sample(self, shard: int) -> tuple[dict[str, np.ndarray], dict[str, int]]:
        """Columns of shard `shard` (in index order) and its rejection counts."""
        c = self.config
        start = shard * c.shard_size
        indices = np.arange(start, min(c.n, start + c.shard_size))
        rng = np.random.default_rng(np.random.SeedSequence([c.seed, shard]))
        rejections = dict.fromkeys(REJECTION_REASONS, 0)
        lower, upper = self.robot.lower_limits, self.robot.upper_limits
        accepted: dict[int, dict[str, Any]] = {}
        pending = indices.copy()
        draws = 0
        while pending.size:
            draws += pending.size
            if draws > MAX_DRAWS_PER_STATE * len(indices):
                raise RuntimeError(f"shard {shard}: fewer than 1 in {MAX_DRAWS_PER_STATE} candidates accepted "
                                   f"({rejections}); the sampling ranges do not fit the robot")
            cand = self._candidates(rng, pending % self.gait.num_stances)
            q, ik_ok, g_b = self._solve_pose(cand)
            within = np.all((q >= lower - 1e-12) & (q <= upper + 1e-12), axis=1)
            ok = ik_ok & within
            collide = np.zeros(len(q), dtype=bool)
            collide[ok] = self.robot.self_collision(q[ok]) if ok.any() else collide[ok]
            rejections["ik"] += int((~ik_ok).sum())
            rejections["joint_limits"] += int((ik_ok & ~within).sum())
            rejections["self_collision"] += int(collide.sum())
            good = ok & ~collide
            for j in np.flatnonzero(good):
                accepted[int(pending[j])] = {k: v[j] for k, v in cand.items()} | {"q": q[j], "g_b": g_b[j]}
            pending = pending[~good]
        return self._label([accepted[i] for i in indices], indices), rejections

    def _label(self, states: list[dict[str, Any]], indices: np.ndarray) -> dict[str, np.ndarray]:
        rows = {k: np.stack([s[k] for s in states]) for k in states[0] if k != "feet_w"}
        stance = rows["stance"].astype(np.int8)
        rows["contacts"] = np.stack([self.gait.contacts(int(s)) for s in stance])
        if self.config.terrain:  # the surfaces in the base frame: n_b = R^T n_w
            R = _rotation(rows["roll"], rows["pitch"])
            rows["normals"] = np.einsum("nji,nkj->nki", R, rows.pop("normals_w"))
        return self.label_states(rows, indices, stance, self.gait.stance_labels(stance))

    def label_states(self, rows: dict[str, np.ndarray], indices: np.ndarray, stance: np.ndarray,
                     stance_label: np.ndarray) -> dict[str, np.ndarray]:
        """The columns of states `rows` (q, g_b, contacts (N, 4), swing_height, base_height, roll, pitch; the
        normals (N, 4, 3) of a terrain dataset, v and a of a dynamic one) with indices (N,), labelled by the
        oracle: one labelling for every source of states."""
        q, g_b, contacts = rows["q"], rows["g_b"], rows["contacts"]
        surfaces: dict[str, np.ndarray] = {}
        if self.config.terrain:
            surfaces = {"normals": rows["normals"], "friction": np.full((len(q), 4), self.config.friction)}
        motion: dict[str, np.ndarray] = {}
        if self.config.dynamic:  # the dynamic oracle: the balance holds the inertial load M a + C v too
            motion = {k: rows[k] for k in ("v", "a")}
        if motion and self.config.patch_radius > 0:   # two feet down: their line's moment resisted by the patches
            from latentctl.support_line import check_dynamic

            res = check_dynamic(self.oracle, self.robot, q, g_b, contacts, motion["v"], motion["a"],
                                self.config.patch_radius, margin=True, **surfaces)
        else:
            res = self.oracle.check_batch(q, g_b, contacts, margin=True, **surfaces, **motion)
        forces_bal, tau_bal = self.oracle.balance_forces(q, g_b, contacts, **motion)
        return {
            "index": indices,
            "stance": np.asarray(stance, dtype=np.int8),
            "stance_label": stance_label,
            "contacts": contacts,
            "q": q,
            "feet": self.robot.foot_positions(q).reshape(len(q), 12),
            "tau": res["torques"],
            "forces": res["forces"].reshape(len(q), 12),
            "tau_bal": tau_bal,
            "forces_bal": forces_bal.reshape(len(q), 12),
            "g_b": g_b,
            "com": self.robot.center_of_mass(q),
            "stable": res["stable"],
            "margin": res["margin"],
            "support_margin": latentctl.support_margin(self.robot, q, g_b, contacts),
            "depth": res["depth"],
            "violation": res["violation"],
            "status": res["status"].astype(np.int8),
            "swing_height": rows["swing_height"],
            "base_height": rows["base_height"],
            "roll": rows["roll"],
            "pitch": rows["pitch"],
            "test": np.isin(indices, self.test_indices),
            **({"normals": surfaces["normals"].reshape(len(q), 12), "friction": surfaces["friction"]}
               if surfaces else {}),
            **motion,
            **({"stable_at_rest": self.oracle.check_batch(q, g_b, contacts, forces=False, depth=False,
                                                          **surfaces)["stable"]} if motion else {}),
        }


# --- the task: one shard --------------------------------------------------------------------------------

_SAMPLER: tuple[str, Any] | None = None  # (fingerprint, sampler) last used in this process

#: A shard sampler's factory: config -> an object with sample(shard) -> (columns, rejections) (ShardSampler's)
SamplerFactory = Callable[[GenerationConfig], Any]


def _shard_task(config_dict: dict[str, Any], shard: int, out: str, fp: str,
                sampler: SamplerFactory | None = None) -> tuple[int, dict[str, int]]:
    """One shard, inline or on a cluster worker; the sampler (robot, oracle, collision model) is built once per
    process and dataset, by `sampler` (default ShardSampler; pickled by reference to a cluster's workers)."""
    global _SAMPLER
    if _SAMPLER is None or _SAMPLER[0] != fp:
        _SAMPLER = (fp, (sampler or ShardSampler)(GenerationConfig.from_dict(config_dict)))
    return _produce(_SAMPLER[1], shard, Path(out), fp)


def _produce(sampler: Any, shard: int, out: Path, fp: str) -> tuple[int, dict[str, int]]:
    columns, rejections = sampler.sample(shard)
    meta = {"fingerprint": fp, "shard": shard, "rows": len(columns["index"]), "rejections": rejections,
            "latentctl_version": latentctl.__version__,
            **({"run": sampler.last_run} if getattr(sampler, "last_run", None) is not None else {})}
    write_shard(out / shard_name(shard), columns, meta)
    return shard, rejections


# --- the driver ------------------------------------------------------------------------------------------

LOCK_NAME = ".generate.lock"


@contextlib.contextmanager
def _exclusive(out: Path) -> Iterator[None]:
    """Hold the dataset directory for one `generate` at a time (an advisory lock, released when the process
    ends however it ends): a second run into the same directory would delete the first one's temporary files."""
    import fcntl

    handle = open(out / LOCK_NAME, "w")
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.close()
        raise ValueError(f"'{out}' is being written by another `latentctl generate` (it holds "
                         f"{out / LOCK_NAME}); wait for it to finish, or use another directory") from None
    try:
        yield
    finally:
        fcntl.flock(handle, fcntl.LOCK_UN)
        handle.close()


def generate(config: GenerationConfig, out: str | Path, workers: int = 1, progress: bool = True,
             log: Callable[[str], None] = print, scheduler: str | None = None,
             sampler: SamplerFactory | None = None) -> Dataset:
    """Generate (or finish) the dataset of `config` in directory `out`; returns it, validated.

    workers = 1 runs in this process (the core's threads label each batch); workers > 1 runs the shards on a
    local Dask cluster of that many processes on 127.0.0.1; `scheduler` sends them to a running Dask cluster
    (latentctl.cluster.map_tasks). The same seed gives byte-identical shards whatever the workers.
    `sampler` makes each process's shard sampler (default ShardSampler, the sampled poses); states along gaits
    are simulated by latentctl.experiments.gait_states.GaitStateSampler (`generate_gait_states`).
    Raises ValueError when `out` holds a dataset made with other parameters or another robot, when another
    `generate` is writing `out`, or when shards fail on a cluster after their retries (named in the message).
    """
    if config.motion_source == "gaits" and sampler is None:
        raise ValueError("states along gaits are simulated by the gait controller: generate them with "
                         "latentctl.experiments.gait_states.generate_gait_states (as `latentctl generate` does)")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with _exclusive(out):
        return _generate(config, out, workers, progress, log, scheduler, sampler)


def _generate(config: GenerationConfig, out: Path, workers: int, progress: bool, log: Callable[[str], None],
              scheduler: str | None, sampler: SamplerFactory | None) -> Dataset:
    robot = latentctl.load_robot(**config.robot_spec())
    robot_meta = robot_description(robot)
    fp = fingerprint(config.to_dict(), robot_meta)
    meta_path = out / "dataset.json"
    if meta_path.is_file():
        existing = Dataset(out)
        if existing.fingerprint != fp:
            wanted = json.loads(json.dumps(config.to_dict()))  # tuples as lists, as stored
            diff = {k: (existing.config.get(k), v) for k, v in wanted.items() if existing.config.get(k) != v}
            raise ValueError(f"'{out}' holds a dataset made with other parameters {diff or '(robot differs)'}; "
                             "use another directory")
    else:
        write_json_atomic(meta_path, sort_keys=True, data={
            "format": FORMAT, "format_version": FORMAT_VERSION, "fingerprint": fp, "config": config.to_dict(),
            "robot": robot_meta, "latentctl_version": latentctl.__version__, "shard_checksums": True,
            "columns": "see latentctl.data.dataset.COLUMNS",
        })
    dataset = Dataset(out)
    todo = []
    for k in range(config.num_shards):
        path = dataset.shard_path(k)
        if path.is_file():
            try:
                read_shard(path, fp, dataset.shard_rows(k), k, checksum=dataset.checksums, terrain=dataset.terrain,
                           dynamic=dataset.dynamic)
                continue
            except ValueError as e:
                log(f"regenerating {path.name}: {e}")
        todo.append(k)
    for stale in out.glob("*.tmp"):
        stale.unlink()
    done_states = config.n - sum(dataset.shard_rows(k) for k in todo)
    if done_states:
        log(f"resuming: {config.num_shards - len(todo)} of {config.num_shards} shards already complete")
    bar = _progress_bar(config.n, done_states, progress)
    t0 = time.perf_counter()
    try:
        cluster_address = map_tasks(_shard_task, [(config.to_dict(), k, str(out), fp, sampler) for k in todo],
                                    [shard_name(k) for k in todo], what="shard", workers=workers, scheduler=scheduler,
                                    on_done=lambda i, result: bar.update(dataset.shard_rows(todo[i])))
    finally:
        bar.close()
    elapsed = time.perf_counter() - t0
    problems = dataset.validate(keep_columns=True)  # the summary below reads nothing again
    if problems:
        raise ValueError("dataset incomplete after generation: " + "; ".join(f"{p.name}: {p.reason}" for p in problems))
    from latentctl.data.summary import summarise

    summary = summarise(dataset)
    summary["generation_seconds_last_run"] = round(elapsed, 3)
    summary["cluster_address_last_run"] = cluster_address
    write_json_atomic(out / "summary.json", summary, sort_keys=True)
    return dataset


def _progress_bar(total: int, initial: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="state", unit_scale=True, desc="generate",
                disable=not enabled, file=sys.stderr, smoothing=0.1)
