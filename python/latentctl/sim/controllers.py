"""Tracking controllers for a planned walk in MuJoCo: joint PD with the planned static torques, and a
contact-force balance controller (`latentctl simulate WALK --controller balance`).

Joint PD tracks the planned joint angles; the floating base goes wherever the legs' compliance takes it, and
whatever internal forces the tracking errors make between the stance feet reach the ground. On μ = 0.5 they
exceed friction and the feet slide (docs/walking.md).

The balance controller is the quasi-static one of the legged-robot literature (virtual model / force
distribution). Each millisecond, from the measured state:
1. the desired total wrench on the robot: the weight, a PD pull of the measured CoM towards the planned one
   (in the world) and of the base's attitude towards the planned one;
2. distributed over the stance feet (planned in contact and touching the floor) as forces inside friction
   pyramids that use only `friction_fraction` of μ: non-negative least squares on the pyramid edges, with a
   small regularisation that picks the least-force solution;
3. mapped to joint torques τ = b(q, q̇) − Σ J_iᵀ f_i (b: MuJoCo's gravity and Coriolis terms at the joints,
   J_i: the foot's contact-point Jacobian), plus joint PD towards the plan: softer on stance legs, so that
   the forces, not the joint stiffness, carry the body.

The planned world motion of the base comes from the plan itself (`planned_base_motion`): the rigid motion
that keeps each held foot where it touched down.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING, Protocol

import numpy as np

from latentctl.constants import G_WORLD

if TYPE_CHECKING:
    import latentctl
    from latentctl.sim.mujoco_sim import Simulation

CONTROLLERS = ("pd", "balance")


class Controller(Protocol):
    """What drives the plant (`latentctl.sim.Simulation`): joint torques each physics step.

    `reset(sim)` is called when the controller takes over (at the start of a run, or of a piece of one),
    with the simulation at its current state; `torque(sim, sample, q_ref, tau_ff)` returns the joint torques
    (nq,) [N m] for the current physics step, given the index of the plan's sample being tracked (1..T in a
    piece of T samples; 0 while settling), the interpolated reference joint angles q_ref (nq,) [rad] and
    feed-forward torques tau_ff (nq,) [N m]. The plant clips them to the effort limits."""

    def reset(self, sim: Simulation) -> None: ...

    def torque(self, sim: Simulation, sample: int, q_ref: np.ndarray, tau_ff: np.ndarray) -> np.ndarray: ...


#: ANYmal B's joint PD gains (kp [N m/rad], kd [N m s/rad]); other robots' scale with their effort limits
PD_GAINS = (300.0, 6.0)


def pd_gains(robot: "latentctl.Robot") -> tuple[float, float]:
    """The default joint PD gains of `robot`: PD_GAINS times its smallest effort limit relative to ANYmal
    B's (exactly PD_GAINS for ANYmal B)."""
    from latentctl.robots import relative_size

    f = relative_size(robot)["effort"]
    return PD_GAINS[0] * f, PD_GAINS[1] * f


@dataclass(frozen=True)
class TrackingConfig:
    """How MuJoCo tracks a plan. Gains are per joint; the balance gains are accelerations per metre (CoM) and
    torques per radian (attitude)."""

    controller: str = "balance"     #: 'balance': contact-force balance; 'pd': joint PD (+ planned static torques)
    kp: float | None = None         #: [N m/rad] joint PD stiffness (every leg with 'pd', swing legs with 'balance');
                                    #: None: ANYmal B's 300, scaled by the robot's efforts (for_robot)
    kd: float | None = None         #: [N m s/rad] joint PD damping; None: ANYmal B's 6, scaled the same way
    feedforward: bool = True        #: 'pd': add the planned static joint torques (the oracle's force distribution)
    # the balance controller's gains are ANYmal B's for every robot: scaled by the effort limits like the joint
    # PD's, A1's closed loop fell and Solo12's diverged (docs/robots.md)
    stance_kp: float = 50.0         #: [N m/rad] 'balance': joint PD stiffness of the stance legs
    stance_kd: float = 6.0          #: [N m s/rad] 'balance': joint PD damping of the stance legs
    com_kp: float = 50.0            #: [1/s^2] 'balance': CoM position gain
    com_kd: float = 10.0            #: [1/s] 'balance': CoM velocity gain
    height_kp: float = 50.0         #: [1/s^2] 'balance': CoM height gain (vertical forces cannot make feet slide)
    height_kd: float = 10.0         #: [1/s] 'balance': CoM vertical velocity gain
    attitude_kp: float = 100.0      #: [N m/rad] 'balance': base attitude gain
    attitude_kd: float = 10.0       #: [N m s/rad] 'balance': base angular velocity gain
    friction_fraction: float = 0.2  #: 'balance': the share of μ the force distribution may use
    relative: bool = True           #: 'balance': targets from the measured stance feet (see BalanceController)
    regularisation: float = 1e-4    #: 'balance': weight of the edge forces' squared norm [1/N^2 relative]

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(f"controller must be one of {CONTROLLERS}, got '{self.controller}'")
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{f.name} must be finite and nonnegative, got {v}")
        if not 0 < self.friction_fraction <= 1:
            raise ValueError(f"friction_fraction must be in (0, 1], got {self.friction_fraction}")

    def for_robot(self, robot: "latentctl.Robot") -> "TrackingConfig":
        """This config with the joint PD gains left at None set to `robot`'s (`pd_gains`)."""
        kp, kd = pd_gains(robot)
        return replace(self, kp=kp if self.kp is None else self.kp, kd=kd if self.kd is None else self.kd)


def kabsch(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotation R (3, 3) and translation t (3,) minimising Σ |R a_i + t − b_i|² for points a, b (n, 3),
    n ≥ 3 not collinear (Kabsch, with the reflection excluded)."""
    ca, cb = a.mean(axis=0), b.mean(axis=0)
    u, _, vt = np.linalg.svd((a - ca).T @ (b - cb))
    d = np.diag([1.0, 1.0, np.sign(np.linalg.det(vt.T @ u.T))])
    rot = vt.T @ d @ u.T
    return rot, cb - rot @ ca


def planned_base_motion(feet: np.ndarray, contacts: np.ndarray, rotation0: np.ndarray | None = None,
                        translation0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The world pose of the base implied by a plan whose held feet stay where they touched down.

    feet (T, 4, 3) [m]: planned feet in the base frame; contacts (T, 4) bool: planned contacts. The first pose
    is (rotation0, translation0) (default: identity, origin). At each sample the pose is the rigid fit
    (`kabsch`) of the held feet to their anchors (three or more feet held; with one or two, a translation);
    a foot touching down is anchored where the current pose puts it, at the height of the other held feet.
    Returns rotations (T, 3, 3) and translations (T, 3): world = R · base + t."""
    feet, contacts = np.asarray(feet, dtype=float), np.asarray(contacts, dtype=bool)
    if feet.ndim != 3 or feet.shape[1:] != (4, 3) or contacts.shape != feet.shape[:2]:
        raise ValueError(f"feet (T, 4, 3) and contacts (T, 4) expected, got {feet.shape} and {contacts.shape}")
    rot = np.eye(3) if rotation0 is None else np.asarray(rotation0, dtype=float)
    trans = np.zeros(3) if translation0 is None else np.asarray(translation0, dtype=float)
    rots, transs = np.empty((len(feet), 3, 3)), np.empty((len(feet), 3))
    anchors: dict[int, np.ndarray] = {}
    for i in range(len(feet)):
        held = np.flatnonzero(contacts[i])
        anchors = {f: a for f, a in anchors.items() if f in held}
        kept = [f for f in held if f in anchors]
        if len(kept) >= 3:
            rot, trans = kabsch(feet[i, kept], np.array([anchors[f] for f in kept]))
        elif kept:
            trans = np.mean([anchors[f] - rot @ feet[i, f] for f in kept], axis=0)
        for f in held:
            if f not in anchors:
                w = rot @ feet[i, f] + trans
                if kept:
                    w[2] = np.mean([anchors[g][2] for g in kept])
                anchors[f] = w
        rots[i], transs[i] = rot, trans
    return rots, transs


def _rotation_log(rot: np.ndarray) -> np.ndarray:
    """The rotation vector (3,) [rad] of a rotation matrix (angles below π)."""
    angle = np.arccos(np.clip((np.trace(rot) - 1) / 2, -1.0, 1.0))
    axis = np.array([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    return axis * (0.5 if angle < 1e-9 else angle / (2 * np.sin(angle)))


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def distribute_wrench(points: np.ndarray, com: np.ndarray, wrench: np.ndarray, mu: float,
                      regularisation: float = 1e-4) -> np.ndarray:
    """Contact forces (n, 3) [N] at `points` (n, 3) [m, world] whose total force and moment about `com` (3,)
    best match `wrench` (6,) (force [N], moment [N m]), each inside the 4-edge friction pyramid of coefficient
    `mu` about the world's z axis (flat ground). Non-negative least squares on the edge forces."""
    from scipy.optimize import nnls

    points = np.asarray(points, dtype=float).reshape(-1, 3)
    n = len(points)
    if n == 0:
        return np.zeros((0, 3))
    edges = np.array([[mu, 0, 1], [0, mu, 1], [-mu, 0, 1], [0, -mu, 1]]) / np.sqrt(1 + mu * mu)   # (4, 3)
    a = np.zeros((6, 4 * n))
    for j, p in enumerate(points):
        a[:3, 4 * j:4 * j + 4] = edges.T
        a[3:, 4 * j:4 * j + 4] = _skew(p - com) @ edges.T
    scale = np.sqrt(regularisation)
    beta, _ = nnls(np.vstack([a, scale * np.eye(4 * n)]), np.concatenate([wrench, np.zeros(4 * n)]))
    return (beta.reshape(n, 4) @ edges).reshape(n, 3)


class BalanceController:
    """The contact-force balance controller of the module docstring, for one plan.

    plan_feet (T, 4, 3), plan_com (T, 3) [m]: the plan's feet and CoM in the base frame; contacts (T, 4);
    rate [Hz]: the plan's sample rate; friction: the μ the controller assumes (the plan's oracle's: it does
    not know the ground's), None for the simulated ground's."""

    def __init__(self, config: TrackingConfig, plan_feet: np.ndarray, plan_com: np.ndarray, contacts: np.ndarray,
                 rate: float, friction: float | None = None) -> None:
        self.config, self.rate = config, float(rate)
        self.friction = friction  # the μ the controller assumes (the plan's); None: the simulated ground's
        self.plan_feet, self.plan_com = np.asarray(plan_feet, float), np.asarray(plan_com, float)
        self.contacts = np.asarray(contacts, dtype=bool)
        if self.plan_feet.shape != (len(self.contacts), 4, 3) or self.plan_com.shape != (len(self.contacts), 3):
            raise ValueError(f"plan: feet (T, 4, 3), com (T, 3) and contacts (T, 4) expected, got "
                             f"{self.plan_feet.shape}, {self.plan_com.shape} and {self.contacts.shape}")

    def reset(self, sim: Simulation) -> None:
        """Anchor the plan's world motion at the simulated robot's first pose (after `Simulation.reset`); gains
        left at None become the robot's (`TrackingConfig.for_robot`)."""
        import mujoco

        self.config = self.config.for_robot(sim.robot)
        d, m = sim.data, sim.model
        base = sim.base
        rot0 = d.xmat[base].reshape(3, 3).copy()
        self.rotations, trans = planned_base_motion(self.plan_feet, self.contacts, rot0, d.xpos[base].copy())
        self.com = np.einsum("tij,tj->ti", self.rotations, self.plan_com) + trans
        self.com_velocity = np.gradient(self.com, 1 / self.rate, axis=0) if len(self.com) > 1 else 0 * self.com
        self.base, self.mass = base, float(m.body_subtreemass[base])
        # the contact point of a foot on flat ground: below its sphere's centre by the radius
        self.radius = np.zeros(4)
        for g in sim.foot_geoms:
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE and m.geom_bodyid[g] in sim.foot_bodies:
                self.radius[sim.foot_bodies.index(m.geom_bodyid[g])] = m.geom_size[g][0]
        self.jacobian = np.zeros((3, m.nv))
        self.mu = (sim.friction if self.friction is None else self.friction) * self.config.friction_fraction
        self.leg_of_joint = np.zeros(sim.robot.nq, dtype=int)  # the leg (foot index) that moves each joint
        for leg in range(4):
            self.leg_of_joint[sim.robot.leg_joints(leg)] = leg

    def _targets(self, sim: Simulation, k: int, q_ref: np.ndarray, stance: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(base rotation (3, 3), CoM (3,), joint angles (nq,)) to track at sample k. With config.relative and
        three or more stance feet, the base pose is the plan's relative to where those feet are now (the rigid
        fit of the planned feet to the measured ones), and the stance legs' joint targets reach the measured
        feet from it (leg IK): the stance PD then moves the body as planned instead of pulling the feet
        towards where the plan had put them. Otherwise, the plan's world motion and joint angles."""
        if not (self.config.relative and len(stance) >= 3):
            return self.rotations[k], self.com[k], q_ref
        feet = np.array([sim.data.xpos[sim.foot_bodies[f]] for f in stance])
        rot, trans = kabsch(self.plan_feet[k, stance], feet)
        targets = sim.robot.foot_positions(q_ref)
        targets[stance] = (feet - trans) @ rot                       # the measured feet in the target base frame
        q_ik, _, residual = sim.robot.inverse_kinematics(targets, q_ref)
        legs = np.zeros(4, dtype=bool)
        legs[stance] = residual[stance] <= 1e-10  # reached: a target past a joint limit only presses on MuJoCo's limit
        return rot, rot @ self.plan_com[k] + trans, np.where(legs[self.leg_of_joint], q_ik, q_ref)

    def torque(self, sim: Simulation, k: int, q_ref: np.ndarray, tau_ff: np.ndarray) -> np.ndarray:
        """Joint torques (nq,) [N m] towards sample k of the plan (q_ref: its interpolated joint angles)."""
        import mujoco

        c, d, m = self.config, sim.data, sim.model
        touching, _ = sim.foot_contacts()
        stance = np.flatnonzero(self.contacts[k] & touching)
        rot_target, com_target, q_target = self._targets(sim, k, q_ref, stance)
        q, qd = d.qpos[sim.qadr], d.qvel[sim.dadr]
        stance_joint = self.contacts[k][self.leg_of_joint]
        kp = np.where(stance_joint, c.stance_kp, c.kp)
        kd = np.where(stance_joint, c.stance_kd, c.kd)
        tau = kp * (q_target - q) - kd * qd + d.qfrc_bias[sim.dadr]
        com = d.subtree_com[self.base].copy()
        rot = d.xmat[self.base].reshape(3, 3)
        kp_com = np.array([c.com_kp, c.com_kp, c.height_kp])
        kd_com = np.array([c.com_kd, c.com_kd, c.height_kd])
        force = self.mass * (-G_WORLD + kp_com * (com_target - com)
                             + kd_com * (self.com_velocity[k] - d.qvel[:3]))
        moment = c.attitude_kp * _rotation_log(rot_target @ rot.T) - c.attitude_kd * (rot @ d.qvel[3:6])
        points = np.array([d.xpos[sim.foot_bodies[f]] - [0, 0, self.radius[f]] for f in stance]).reshape(-1, 3)
        forces = distribute_wrench(points, com, np.concatenate([force, moment]), self.mu, c.regularisation)
        for f, p, fc in zip(stance, points, forces):
            mujoco.mj_jac(m, d, self.jacobian, None, p, sim.foot_bodies[f])
            tau -= self.jacobian[:, sim.dadr].T @ fc
        return tau


class PDController:
    """Joint PD towards the plan plus the given feed-forward torques (the planned static ones, or zeros)."""

    def __init__(self, kp: float | None = None, kd: float | None = None) -> None:
        self.kp, self.kd = kp, kd  # None: the robot's (pd_gains), at reset

    def reset(self, sim: Simulation) -> None:
        kp, kd = pd_gains(sim.robot)
        self.kp, self.kd = float(kp if self.kp is None else self.kp), float(kd if self.kd is None else self.kd)

    def torque(self, sim: Simulation, k: int, q_ref: np.ndarray, tau_ff: np.ndarray) -> np.ndarray:
        return self.kp * (q_ref - sim.data.qpos[sim.qadr]) - self.kd * sim.data.qvel[sim.dadr] + tau_ff


def describe_tracking(tracking: dict) -> str:
    """One line naming a TrackingConfig (as a dict, from a report) and its gains."""
    t = tracking
    if t["controller"] == "pd":
        return f"joint PD Kp {t['kp']:g} Kd {t['kd']:g}, static-torque feed-forward {t['feedforward']}"
    return (f"balance controller (CoM {t['com_kp']:g}/{t['com_kd']:g}, attitude {t['attitude_kp']:g}/"
            f"{t['attitude_kd']:g}, {t['friction_fraction']:g} of mu), joint PD swing {t['kp']:g}/{t['kd']:g}, "
            f"stance {t['stance_kp']:g}/{t['stance_kd']:g}")


def make_controller(config: TrackingConfig, plan: dict[str, np.ndarray], rate: float, friction: float | None = None
                    ) -> PDController | BalanceController:
    """The controller of `config` for a plan (walk.npz arrays: feet, com, contacts); friction: the μ it
    assumes (see BalanceController)."""
    if config.controller == "pd":
        return PDController(config.kp, config.kd)
    return BalanceController(config, plan["feet"], plan["com"], plan["contacts"], rate, friction)
