"""The plant: a robot in MuJoCo (its model from latentctl.sim.model) driven each physics step by a controller's
joint torques, with pushes and payloads, sampled at the trajectory's rate (SimulationResult), its motion in the
core's convention (`pinocchio_motion`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Sequence

import numpy as np

import latentctl
from latentctl.constants import G_WORLD, RATE_HZ
from latentctl.robots import relative_size
from latentctl.sim.model import load_model
from latentctl.sim.terrain import Terrain

if TYPE_CHECKING:
    from latentctl.sim.controllers import Controller


def pinocchio_motion(qpos: np.ndarray, qvel: np.ndarray, qacc: np.ndarray, qadr: np.ndarray, dadr: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """MuJoCo's state of a free-floating robot (qpos, qvel, qacc; free joint first) in the core's (Pinocchio's
    free-flyer) convention: joint angles q (nq,) in the core's order, v = (v_b, ω_b, q̇) and a = (a_b, ω̇_b, q̈)
    (6 + nq,) in the base frame, and gravity g_b (3,) [m/s^2].

    MuJoCo's free joint holds the base's world linear velocity and its body-frame angular velocity; the core's
    v_b = Rᵀ ṗ is the linear velocity in the (moving) base frame, so a_b = d(Rᵀ ṗ)/dt = Rᵀ p̈ − ω_b × v_b."""
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(qpos[3:7], dtype=float))
    R = R.reshape(3, 3)
    v_b, omega = R.T @ qvel[:3], np.asarray(qvel[3:6], dtype=float)
    v = np.concatenate([v_b, omega, qvel[dadr]])
    a = np.concatenate([R.T @ qacc[:3] - np.cross(omega, v_b), qacc[3:6], qacc[dadr]])
    return np.asarray(qpos[qadr], dtype=float), v, a, R.T @ G_WORLD


@dataclass(frozen=True)
class Push:
    """An external force on the base: `force` [N] along world axis `axis` ('x', 'y' or 'z'; negative force
    pushes the other way), from `time` [s after the trajectory's start] for `duration` [s]."""

    time: float
    force: float
    axis: str = "y"
    duration: float = 0.1

    def __post_init__(self) -> None:
        if self.axis not in ("x", "y", "z"):
            raise ValueError(f"push axis must be x, y or z, got '{self.axis}'")
        if not (np.isfinite([self.time, self.force, self.duration]).all() and self.time >= 0 and self.duration > 0):
            raise ValueError(f"push: time >= 0, a finite force and a positive duration expected, got {self}")

    @classmethod
    def parse(cls, text: str) -> "Push":
        """From 'T:NEWTONS:AXIS[:SECONDS]' (the `--push` flag), e.g. '6:80:y:0.2'."""
        parts = text.split(":")
        if len(parts) not in (3, 4):
            raise ValueError(f"--push: expected T:NEWTONS:AXIS[:SECONDS], got '{text}'")
        try:
            numbers = [float(parts[0]), float(parts[1])] + ([float(parts[3])] if len(parts) == 4 else [])
        except ValueError:
            raise ValueError(f"--push: T, NEWTONS and SECONDS must be numbers, got '{text}'") from None
        return cls(numbers[0], numbers[1], parts[2], *numbers[2:])

    def wrench(self, t: float) -> np.ndarray:
        """The force (3,) [N, world] at time t [s]."""
        out = np.zeros(3)
        if self.time <= t < self.time + self.duration:
            out["xyz".index(self.axis)] = self.force
        return out


@dataclass
class SimulationResult:
    """Signals sampled at the trajectory's rate: time (T,), base position (T, 3) [m], roll/pitch/yaw (T, 3)
    [rad], joint angles (T, nq), foot contact flags (T, 4), foot positions in the world (T, 4, 3) [m], base
    orientation quaternion (T, 4) (w, x, y, z), contact points with the floor (T, 4, 3) [m] (NaN: no contact),
    foot body orientations (T, 4, 3, 3); `motion`: the robot's state one physics step before each sample with
    the acceleration MuJoCo integrated from it, in the core's convention (`pinocchio_motion`): "time" (T,) [s],
    "q" (T, nq), "v" and "a" (T, 6 + nq), "g_b" (T, 3)."""

    def contact_slip(self) -> np.ndarray:
        """(T-1, 4, 3) [m] sliding of each foot at its contact between consecutive samples: the displacement
        of the foot's material point that touched the floor (a rolling foot moves its centre, not this
        point); zero where the foot is not in contact at both samples."""
        p, R, c = self.feet_world, self.feet_rotation, self.contact_points
        local = np.einsum("tfji,tfj->tfi", R[:-1], np.nan_to_num(c[:-1] - p[:-1]))   # contact point in the foot frame
        moved = p[1:] + np.einsum("tfij,tfj->tfi", R[1:], local) - np.nan_to_num(c[:-1])
        both = self.contacts[1:] & self.contacts[:-1]
        return np.where(both[..., None], moved, 0.0)

    time: np.ndarray
    base_position: np.ndarray
    base_rpy: np.ndarray
    q: np.ndarray
    contacts: np.ndarray
    feet_world: np.ndarray
    quaternion: np.ndarray | None = None
    contact_points: np.ndarray | None = None
    feet_rotation: np.ndarray | None = None
    fell: bool = False
    fall_time: float | None = None
    info: dict = field(default_factory=dict)
    motion: dict | None = None

    @property
    def forward_distance(self) -> float:
        return float(self.base_position[-1, 0] - self.base_position[0, 0])


def _rpy(quat: np.ndarray) -> np.ndarray:
    w, x, y, z = quat
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


#: [m] ANYmal B's fall height: the base below it counts as a fall (0.52 of its standing height)
FALL_HEIGHT = 0.25


class Simulation:
    """The plant: the robot in MuJoCo on the ground of `terrain` (flat by default), driven each physics step by
    the joint torques of a controller (any `latentctl.sim.controllers.Controller`, given to `run` or `start`;
    the plant builds none), clipped to the URDF effort limits.

    A fall: the base lower than `min_height` [m] above the floor's plane (default: ANYmal B's FALL_HEIGHT,
    scaled with the robot's standing height; on a ramp, its distance from the inclined plane) or |roll|, |pitch| above `max_tilt` [rad]. `payload` [kg]: a point mass added to the base
    at its origin (a carried load the plan does not know of)."""

    def __init__(self, robot: latentctl.Robot, friction: float = 1.0, min_height: float | None = None,
                 max_tilt: float = 0.6, timestep: float = 1e-3, payload: float = 0.0,
                 terrain: Terrain = Terrain()) -> None:
        import mujoco

        if not (np.isfinite(payload) and payload >= 0):
            raise ValueError(f"payload must be a nonnegative mass [kg], got {payload}")
        if min_height is None:  # ANYmal B's 0.25 m, scaled with the standing height
            min_height = FALL_HEIGHT * relative_size(robot)["z"]
        self.robot, self.friction = robot, float(friction)
        self.min_height, self.max_tilt, self.payload = min_height, max_tilt, float(payload)
        self.terrain = terrain
        self._floor_normal = terrain.rotation()[:, 2]   # the floor's plane passes through the world origin
        self.model, self.qadr, self.dadr = load_model(robot, friction, timestep, terrain)
        self.base = self.model.body(robot.base_link).id
        if payload > 0:  # a point mass at the base origin: the base's mass grows, its CoM moves towards the origin
            base = self.base
            m0, c0 = self.model.body_mass[base], self.model.body_ipos[base].copy()
            self.model.body_mass[base] = m0 + payload
            self.model.body_ipos[base] = c0 * m0 / (m0 + payload)
            # the inertia about the new CoM gains the parallel-axis terms of both masses (diagonal part)
            shift = m0 * payload / (m0 + payload) * (np.dot(c0, c0) - c0 ** 2)
            self.model.body_inertia[base] += shift
            mujoco.mj_setConst(self.model, mujoco.MjData(self.model))
        self.data = mujoco.MjData(self.model)
        self.effort = np.minimum(robot.effort_limits, 1e6)
        self.foot_bodies = [self.model.body(f).id for f in robot.foot_names]
        self.floor = self.model.geom("floor").id
        self.ground = {self.floor} | ({self.model.geom("step").id} if terrain.kind == "step" else set())
        # the feet's contact spheres (ANYmal C's foot bodies also carry a shank cylinder)
        on_feet = [g for g in range(self.model.ngeom) if self.model.geom_bodyid[g] in self.foot_bodies]
        self.foot_geoms = [g for g in on_feet if self.model.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE] or on_feet

    def reset(self, q0: np.ndarray) -> None:
        """The robot at joint angles q0 with its lowest foot on the floor (on a ramp: its base parallel to the
        ramp, the lowest foot on it), at rest."""
        import mujoco

        d = self.data
        mujoco.mj_resetData(self.model, d)
        R = self.terrain.rotation()
        d.qpos[3:7] = self.terrain.quaternion()
        d.qpos[self.qadr] = q0
        mujoco.mj_forward(self.model, d)
        # move the base along the floor's normal until the lowest point of the feet's collision geometry
        # touches it (the floor passes through the world origin)
        n = R[:, 2]
        d.qpos[:3] = -n * min(d.geom_xpos[g] @ n - self.model.geom_rbound[g] for g in self.foot_geoms)
        mujoco.mj_forward(self.model, d)

    def foot_contacts(self) -> tuple[np.ndarray, np.ndarray]:
        """Flags (4,) of feet touching the floor and their contact points (4, 3) [m] (NaN: none)."""
        flags = np.zeros(4, dtype=bool)
        points = np.full((4, 3), np.nan)
        d = self.data
        for c in d.contact[: d.ncon]:
            for g in (c.geom1, c.geom2):
                body = self.model.geom_bodyid[g]
                other = c.geom2 if g == c.geom1 else c.geom1
                if other in self.ground and body in self.foot_bodies:
                    k = self.foot_bodies.index(body)
                    flags[k] = True
                    points[k] = c.pos
        return flags, points

    def run(self, q_traj: np.ndarray, controller: Controller, rate: float = RATE_HZ, settle: float = 0.5,
            feedforward: np.ndarray | None = None, pushes: Sequence[Push] = ()) -> SimulationResult:
        """Track q_traj (T, nq) at `rate` [Hz] (linear interpolation at the physics rate) after holding its
        first pose for `settle` seconds; signals are sampled at `rate`. `feedforward` (T, nq) [N m]: joint
        torques given to the controller (for instance the planned static torques), interpolated the same way.
        `controller`: a `latentctl.sim.controllers.Controller` (reset(sim), torque(sim, sample, q_ref, tau_ff) ->
        (nq,) [N m]); torques are clipped to the URDF efforts. `pushes`: external forces on the base (`Push`), timed from the trajectory's start."""
        q_traj, feedforward = self._checked(q_traj, feedforward)
        self.start(q_traj[0], controller, rate, settle, feedforward[0], pushes)
        self.track(q_traj[1:], feedforward[1:])
        return self.result()

    def _checked(self, q_traj: np.ndarray, feedforward: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        q_traj = np.asarray(q_traj, dtype=float)
        if q_traj.ndim != 2 or q_traj.shape[1] != self.robot.nq:
            raise ValueError(f"q_traj: expected shape (T, {self.robot.nq}), got {q_traj.shape}")
        if not np.isfinite(q_traj).all():
            raise ValueError("q_traj: contains NaN or infinite values")
        feedforward = np.zeros_like(q_traj) if feedforward is None else np.asarray(feedforward, dtype=float)
        if feedforward.shape != q_traj.shape or not np.isfinite(feedforward).all():
            raise ValueError(f"feedforward: expected finite torques of shape {q_traj.shape}, got {feedforward.shape}")
        return q_traj, feedforward

    def start(self, q0: np.ndarray, controller: Controller, rate: float = RATE_HZ, settle: float = 0.5,
              feedforward0: np.ndarray | None = None, pushes: Sequence[Push] = ()) -> None:
        """Begin a run in pieces (`track`, then `result`): the robot at q0 on the floor, held there for `settle`
        seconds by `controller`, then sampled (row 0). Pushes are timed from the end of the settling."""
        q0s, ff0s = self._checked(np.asarray(q0, dtype=float)[None],
                                  None if feedforward0 is None else np.asarray(feedforward0, dtype=float)[None])
        if not (callable(getattr(controller, "reset", None)) and callable(getattr(controller, "torque", None))):
            raise ValueError(f"controller: expected a Controller (reset(sim), torque(sim, sample, q_ref, tau_ff)), "
                             f"got {type(controller).__name__}")
        self.controller = controller
        self.rate, self.settle, self.pushes = float(rate), float(settle), tuple(pushes)
        self.reset(q0s[0])
        self.controller.reset(self)
        self.touch_height = float(self.data.qpos[2])  # base height of the first pose with its feet just on the floor
        self._t0 = None
        self._rows: dict[str, list] = {k: [] for k in ("time", "base", "rpy", "q", "contacts", "feet", "quat", "points",
                                                       "rot", "motion")}
        self.fell, self.fall_time = False, None
        self._ref, self._ff = q0s[0], ff0s[0]
        self._sample = 0
        self._before = (self.data.time, self.data.qpos.copy(), self.data.qvel.copy())   # (no step yet: settle 0)
        for _ in range(int(settle / self.model.opt.timestep)):
            self._step(self._ref, self._ff)
        self._t0 = self.data.time
        self._record()

    def track(self, q_traj: np.ndarray, feedforward: np.ndarray | None = None, controller: Controller | None = None
              ) -> None:
        """Continue the run: the reference moves from the last tracked sample through q_traj (T, nq), one
        sample per 1/rate seconds, each recorded. The controller sees the samples of each call as 1..T (0 is
        the sample before the call), so a controller built for one piece of a plan indexes that piece;
        `controller` replaces the current one (it is reset at the current state)."""
        q_traj, feedforward = self._checked(q_traj, feedforward)
        if controller is not None:
            self.controller = controller
            controller.reset(self)
        self._sample = 0
        substeps = max(1, int(round(1.0 / (self.rate * self.model.opt.timestep))))
        for q_i, ff_i in zip(q_traj, feedforward):
            self._sample += 1
            for s in range(1, substeps + 1):
                u = s / substeps
                self._step(self._ref + (q_i - self._ref) * u, self._ff + (ff_i - self._ff) * u)
            self._ref, self._ff = q_i, ff_i
            self._record()

    def _step(self, q_ref: np.ndarray, tau_ff: np.ndarray) -> None:
        import mujoco

        d = self.data
        tau = np.clip(self.controller.torque(self, self._sample, q_ref, tau_ff), -self.effort, self.effort)
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self.dadr] = tau
        if self.pushes:  # none while settling (no trajectory time yet)
            t = d.time - self._t0 if self._t0 is not None else -1.0
            d.xfrc_applied[self.base, :3] = sum((p.wrench(t) for p in self.pushes), np.zeros(3))
        self._before = (d.time, d.qpos.copy(), d.qvel.copy())   # the state the step's acceleration belongs to
        mujoco.mj_step(self.model, d)

    def _record(self) -> None:
        d, rows = self.data, self._rows
        t, qpos, qvel = self._before
        rows["motion"].append((t - self._t0, *pinocchio_motion(qpos, qvel, d.qacc, self.qadr, self.dadr)))
        rpy = _rpy(d.qpos[3:7])
        rows["time"].append(d.time - self._t0)
        rows["base"].append(d.qpos[:3].copy())
        rows["rpy"].append(rpy)
        rows["quat"].append(d.qpos[3:7].copy())
        rows["q"].append(d.qpos[self.qadr].copy())
        flags, points = self.foot_contacts()
        rows["contacts"].append(flags)
        rows["points"].append(points)
        rows["feet"].append(np.array([d.xpos[b] for b in self.foot_bodies]))
        rows["rot"].append(np.array([d.xmat[b].reshape(3, 3) for b in self.foot_bodies]))
        if not self.fell and (d.qpos[:3] @ self._floor_normal < self.min_height or abs(rpy[0]) > self.max_tilt or abs(rpy[1]) > self.max_tilt):
            self.fell, self.fall_time = True, float(d.time - self._t0)

    def result(self) -> SimulationResult:
        """The signals of the run so far (`start`, `track`)."""
        rows = self._rows
        return SimulationResult(time=np.array(rows["time"]), base_position=np.array(rows["base"]),
                                base_rpy=np.array(rows["rpy"]), q=np.array(rows["q"]),
                                contacts=np.array(rows["contacts"]), feet_world=np.array(rows["feet"]),
                                quaternion=np.array(rows["quat"]), contact_points=np.array(rows["points"]),
                                feet_rotation=np.array(rows["rot"]), fell=self.fell, fall_time=self.fall_time,
                                motion={k: np.array([m[i] for m in rows["motion"]])
                                        for i, k in enumerate(("time", "q", "v", "a", "g_b"))},
                                info={"controller": type(self.controller).__name__, "rate": self.rate,
                                      "settle": self.settle, "touch_height": self.touch_height})
