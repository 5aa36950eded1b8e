"""A dynamic-gait controller for the plant (docs/gaits.md): the centroidal MPC (latentctl.control.mpc) re-planned
at `replan_hz` chooses the stance feet's ground forces; each physics step the stance legs make them,
τ = h_j(q, v) − Jᵀ f (h_j: the joint rows of the floating base's inverse dynamics from the core's RNEA), and the
swing legs follow an arc (latentctl.control.swing) to Raibert's foothold by joint PD on the leg IK (at the foot
through Jᵀ where the IK jumps branch after a push), the arc's acceleration through the same inverse dynamics. The feet are their
contact spheres' lowest points, the ground the plane through their last contacts with the floor (its
penetration undone). The gait's schedule (latentctl.gait.Gait) decides which legs stand; velocity commands are
forward, lateral and yaw rate.

It implements `latentctl.sim.controllers.Controller`; the plan arguments of `torque` (sample, q_ref, tau_ff)
are not used: the gait starts with the first tracked sample (after the plant's settling, when the robot
stands on all four feet)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable

import numpy as np

from latentctl import gait as gaits
from latentctl.constants import G_WORLD
from latentctl.control.mpc import STATE, CentroidalMPC, MPCConfig
from latentctl.control.reference import MotionReference
from latentctl.control.swing import foothold, swing_point, within_reach

if TYPE_CHECKING:
    import latentctl
    from latentctl.sim.mujoco_sim import Simulation


#: [m/s] a horizontal velocity error beyond this is a disturbance (a push): the velocity integral holds, and a
#: swing leg whose IK jumps branch is driven at the foot
RECOVERY_ERROR = 0.3
#: [m] the swing arc ends this far below the ground, so that a foot lagging its arc still lands on schedule
TOUCHDOWN_DEPTH = 0.002


@dataclass(frozen=True)
class LocomotionConfig:
    """The gait, the command and the controller's gains."""

    gait: str = "trot"                 #: a name of latentctl.gait.GAITS
    cycle: float | None = None         #: [s] the gait's cycle (None: its default, trot 0.7 s)
    duty: float | None = None          #: stance fraction (None: the gait's default)
    speed: float = 0.5                 #: [m/s] forward command (base heading)
    lateral: float = 0.0               #: [m/s] lateral command
    yaw_rate: float = 0.0              #: [rad/s]
    ramp: float = 1.0                  #: [s] the command rises linearly to its value over this time
    swing_height: float = 0.08         #: [m] ANYmal B's; scaled with the standing height
    replan_hz: float = 100.0           #: MPC re-planning rate [Hz]
    swing_kp: float | None = None      #: [N m/rad] swing legs' joint PD (None: the robot's pd_gains)
    swing_kd: float | None = None      #: [N m s/rad]
    stance_kd: float | None = None     #: [N m s/rad] stance legs' damping of foot slip (None: half the swing kd)
    lift_slope: float = 3.0            #: the swing arc's rise at lift-off, in swing heights per swing (swing_point)
    land_slope: float = 2.0            #: its fall at touch-down, likewise
    swing_feedforward: bool = True     #: the arc's acceleration through the legs' inverse dynamics
    foothold_freeze: float = 0.75      #: the swing's progress after which its touch-down point stays fixed
    #: [1/s] integral gain on the horizontal velocity error: the MPC's reference velocity is the command plus
    #: this times the integrated error (the single rigid body's model errs by a few percent on the speed)
    velocity_ki: float = 1.0
    #: [m] the farthest a foothold lands from its hip's point below, forward and sideways (the body's heading
    #: frame; an ellipse): ANYmal B's legs, scaled with the standing height. Beyond it the capture-point step
    #: of a hard push leaves the leg's workspace, the IK fails, and the leg flails
    reach: tuple[float, float] = (0.45, 0.3)
    #: 'joint': PD on the leg IK (after a push at the foot through J^T where the IK jumps branch); 'cartesian': at
    #: the foot always
    swing_control: str = "joint"
    branch_jump: float = 0.5           #: [rad] an IK solution this far from a leg's joints is another branch
    ground_pyramids: bool = True       #: the MPC's pyramids about the ground plane's normal (False: the vertical)
    mpc: MPCConfig = field(default_factory=MPCConfig)

    def __post_init__(self) -> None:
        numbers = (self.speed, self.lateral, self.yaw_rate, self.ramp, self.swing_height, self.replan_hz,
                   self.velocity_ki, self.branch_jump, *self.reach)
        if not np.all(np.isfinite(numbers)):
            raise ValueError(f"LocomotionConfig: finite numbers expected, got {self}")
        if not (self.ramp >= 0 and self.swing_height > 0 and self.replan_hz > 0 and self.velocity_ki >= 0
                and self.branch_jump > 0 and min(self.reach) > 0 and len(self.reach) == 2):
            raise ValueError("LocomotionConfig: ramp >= 0, swing_height > 0, replan_hz > 0, velocity_ki >= 0, "
                             "branch_jump > 0 and two positive reach half-axes expected")
        if not (0.0 <= self.lift_slope <= 6.0 and 0.0 <= self.land_slope <= 6.0 and 0.0 <= self.foothold_freeze <= 1.0):
            raise ValueError(f"LocomotionConfig: lift_slope and land_slope in [0, 6] and foothold_freeze in [0, 1] "
                             f"expected, got {self.lift_slope}, {self.land_slope}, {self.foothold_freeze}")
        if self.swing_control not in ("joint", "cartesian"):
            raise ValueError(f"swing_control must be 'joint' or 'cartesian', got '{self.swing_control}'")

    def make_gait(self) -> gaits.Gait:
        timing = {k: v for k, v in (("cycle", self.cycle), ("duty", self.duty)) if v is not None}
        return gaits.gait_from_name(self.gait, **timing)


#: a closed loop's planner: (gait time [s], the measured state of GaitController._measure) -> the new reference
Replanner = Callable[[float, dict], MotionReference]


def _rpy(R: np.ndarray) -> np.ndarray:
    return np.array([np.arctan2(R[2, 1], R[2, 2]), np.arcsin(-np.clip(R[2, 0], -1, 1)), np.arctan2(R[1, 0], R[0, 0])])


class GaitController:
    """The controller of the module docstring for `robot` under `config`."""

    def __init__(self, robot: latentctl.Robot, config: LocomotionConfig = LocomotionConfig(),
                 reference: MotionReference | None = None, replanner: Replanner | None = None,
                 replanner_hz: float = 10.0, schedule: gaits.GaitSequence | None = None) -> None:
        from latentctl.robots import relative_size
        from latentctl.sim.controllers import pd_gains

        # the footfall schedule: the config's gait, or a sequence of gaits (its `gait` ignored)
        self.gait: gaits.Gait | gaits.GaitSequence = schedule if schedule is not None else config.make_gait()
        self.robot, self.config = robot, config
        if replanner is not None and (reference is None or not (np.isfinite(replanner_hz) and replanner_hz > 0)):
            raise ValueError("a replanner needs the reference it starts from and a positive rate")
        self._check_reference(reference)
        self.reference, self.replanner, self.replanner_hz = reference, replanner, float(replanner_hz)
        M = robot.mass_matrix(robot.standing)
        mass = M[0, 0]
        mc = M[3:6, 0:3]                          # m [c]x: the base block of M is the composite inertia at the base
        inertia = M[3:6, 3:6] + mc @ mc / mass   # about the CoM: I_o + m [c]x^2
        self.mpc = CentroidalMPC(mass, inertia, config.mpc)
        self.mass = mass
        kp, kd = pd_gains(robot)
        self.kp = kp if config.swing_kp is None else config.swing_kp
        self.kd = kd if config.swing_kd is None else config.swing_kd
        self.stance_kd = 0.5 * self.kd if config.stance_kd is None else config.stance_kd
        self.swing_height = config.swing_height * relative_size(robot)["z"]
        self.reach = np.asarray(config.reach) * relative_size(robot)["z"]
        self.hips = np.array(robot.foot_positions(robot.standing))   # (4, 3) the feet at standing, below the hips
        leg = float(abs(self.hips[0, 2]))                             # [m] about the hip's height at standing
        self.cartesian_kp, self.cartesian_kd = self.kp / leg ** 2, self.kd / leg ** 2
        self.leg_joints = [np.asarray(robot.leg_joints(i)) for i in range(4)]
        self.log: dict[str, list] = {"time": [], "solve_seconds": [], "seconds": [], "solved": [], "forces": [],
                                     "contacts": [], "rotation": [], "q": [], "g_b": [], "normal": [],
                                     "walking": []}   # per re-plan; forces in the world

    def _check_reference(self, reference: MotionReference | None) -> None:
        """A ValueError unless the reference's contacts are the gait's at its times (and a cycle's length the
        gait's cycle)."""
        if reference is None:
            return
        t = reference.start + np.arange(len(reference.contacts)) / reference.rate
        if (reference.periodic and abs(reference.cycle - self.gait.cycle) > 1e-9) or not np.array_equal(
                reference.contacts, self.gait.contacts_at(t)):
            raise ValueError(f"the reference's cycle ({reference.cycle:g} s) and contacts must be the gait's "
                             f"({self.gait})")

    # --- the plant's state ---------------------------------------------------------------------------------
    def _measure(self, sim: Simulation) -> dict[str, np.ndarray]:
        import mujoco

        d, m = sim.data, sim.model
        mujoco.mj_subtreeVel(m, d)
        R = d.xmat[sim.base].reshape(3, 3).copy()
        # each foot's lowest point: its sphere's centre less the radius (ANYmal's foot frames sit on the sphere's
        # axis, below its centre: their height over the ground changes with the shank's tilt, up to 5 mm)
        feet = d.geom_xpos[self.sphere] - np.array([0.0, 0.0, 1.0])[None] * self.radius[:, None]
        return dict(R=R, base=d.qpos[:3].copy(), com=d.subtree_com[sim.base].copy(),
                    com_velocity=d.subtree_linvel[sim.base].copy(), omega=R @ d.qvel[3:6], rpy=_rpy(R),
                    q=d.qpos[sim.qadr].copy(), qd=d.qvel[sim.dadr].copy(), v_base=R.T @ d.qvel[:3],
                    omega_b=d.qvel[3:6].copy(), feet=feet)

    def reset(self, sim: Simulation) -> None:
        import mujoco

        m = sim.model
        self.radius, self.sphere = np.zeros(4), np.array([m.body_geomadr[b] for b in sim.foot_bodies])
        for g in sim.foot_geoms:
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE and m.geom_bodyid[g] in sim.foot_bodies:
                k = sim.foot_bodies.index(m.geom_bodyid[g])
                self.radius[k], self.sphere[k] = m.geom_size[g][0], g
        self.sphere_offset = m.geom_pos[self.sphere].copy()   # (4, 3) the spheres' centres in the foot frames
        s = self._measure(sim)
        self.height = float(s["com"][2] - s["feet"][:, 2].mean())  # CoM above the ground, standing
        self.jacobian = np.zeros((3, m.nv))
        self.start: float | None = None        # when the gait starts (the first tracked sample)
        self.forces = np.zeros((4, 3))
        self.velocity_error = np.zeros(3)      # [m] the integrated horizontal velocity error (world)
        self.recovering = False                # the velocity error beyond RECOVERY_ERROR (a push)
        self.lift = s["feet"].copy()           # each foot's position at its last lift-off
        self.target = s["feet"].copy()         # each swing foot's touch-down point
        self.was_contact = np.ones(4, dtype=bool)
        ground = self._ground_points(sim, s["feet"])
        self.touched = np.where(np.isnan(ground), s["feet"], ground)   # under each foot's last stance: the ground
        self.replan_steps = max(1, int(round(1.0 / (self.config.replan_hz * m.opt.timestep))))
        self._steps = 0
        self.energy = 0.0                      # [J] sum |tau . qd| dt of the gait (the cost of transport's)
        self.step_seconds: list[float] = []    # [s] each physics step's whole control (re-plans included)
        self._next_reference = 1.0 / self.replanner_hz   # the closed loop's first re-plan, gait time [s]
        self.reference_log: list[tuple[float, float]] = []   # (gait time, seconds) of each re-planned reference

    # --- the command and the schedule -----------------------------------------------------------------------
    def _ramp(self, t: float) -> float:
        c = self.config
        return min(1.0, t / c.ramp) if c.ramp > 0 else 1.0

    def _command(self, t: float, yaw: float) -> tuple[np.ndarray, float]:
        """The world velocity command (3,) and yaw rate at gait time t (ramped): the config's, or the reference's
        CoM velocity (horizontal) in the heading of `yaw`."""
        c, k = self.config, self._ramp(t)
        heading = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        v = np.zeros(3)
        if self.reference is not None:
            v[:2] = heading @ self.reference.velocity_at(t)[:2] * k
            return v, float(self.reference.yaw_rate_at(t)) * k
        v[:2] = heading @ np.array([c.speed, c.lateral]) * k
        return v, c.yaw_rate * k

    def _reference_horizon(self, t: float, yaw: float, N: int, dt: float) -> dict[str, np.ndarray]:
        """The reference's velocities (N, 3) [m/s, world], CoM offsets from now (N, 3) [m], yaw rates (N,), heights
        over the ground relative to the cycle's mean (N,) [m] and roll and pitch (N, 2) at the horizon's steps
        t + k dt, k = 1..N (ramped as the command)."""
        ref, k = self.reference, self._ramp(t)
        times = t + dt * np.arange(1, N + 1)
        Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        velocity = ref.velocity_at(times) @ Rz.T * k
        velocity[:, 2] = 0.0    # the height follows the reference's heights, not its vertical velocity
        offsets = np.array([ref.displacement(t, s) for s in times]) @ Rz.T * k
        offsets[:, 2] = 0.0
        return {"velocity": velocity, "offsets": offsets, "yaw_rate": ref.yaw_rate_at(times) * k,
                "height": (ref.height_at(times) - ref.height.mean()) * k, "attitude": ref.attitude_at(times) * k}

    def _contacts(self, t: float | np.ndarray) -> np.ndarray:
        return self.gait.contacts_at(t) if self.start is not None else np.ones(np.shape(t) + (4,), dtype=bool)

    def _plan(self, sim: Simulation, s: dict, t: float) -> None:
        c = self.config.mpc
        N, dt = c.horizon, c.dt
        contacts = self._contacts(t + dt * np.arange(N))   # the feet that carry step k's forces, from its start
        v_cmd, yaw_rate = self._command(t, s["rpy"][2])
        error = v_cmd[:2] - s["com_velocity"][:2]
        # the integral of the velocity error, bounded, and held while the error is large (a push, a stumble: no
        # wind-up)
        self.recovering = self.start is not None and bool(np.linalg.norm(error) >= RECOVERY_ERROR)
        if self.start is not None and not self.recovering:
            dt_plan = self.replan_steps * sim.model.opt.timestep
            self.velocity_error[:2] += error * dt_plan
            bound = 0.25 / max(self.config.velocity_ki, 1e-9)       # at most 0.25 m/s of correction
            self.velocity_error[:2] = np.clip(self.velocity_error[:2], -bound, bound)
            v_cmd = v_cmd + self.config.velocity_ki * self.velocity_error
        x0 = np.concatenate([s["rpy"], s["com"], s["omega"], s["com_velocity"]])
        ref = np.zeros((N, STATE))
        yaw = s["rpy"][2]
        planned = None
        if self.reference is None:
            ref[:, 2] = yaw + yaw_rate * dt * np.arange(1, N + 1)
            ref[:, 3:6] = s["com"] + v_cmd * dt * np.arange(1, N + 1)[:, None]
        else:   # the plan's velocities and path from here, plus the velocity integral's correction
            planned = self._reference_horizon(t, yaw, N, dt)
            correction = v_cmd - self._command(t, yaw)[0]
            ref[:, 2] = yaw + np.cumsum(planned["yaw_rate"]) * dt
            ref[:, 3:6] = s["com"] + planned["offsets"] + correction * dt * np.arange(1, N + 1)[:, None]
        # the ground plane through the feet's last stance positions: the body follows its slope and height
        a, b, c0 = self._ground_plane()
        along = a * np.cos(yaw) + b * np.sin(yaw)          # slope along the heading, and across it
        across = -a * np.sin(yaw) + b * np.cos(yaw)
        ref[:, 0], ref[:, 1] = np.arctan(across), -np.arctan(along)
        ref[:, 5] = a * ref[:, 3] + b * ref[:, 4] + c0 + self.height * np.sqrt(1 + a * a + b * b)
        normal = np.array([-a, -b, 1.0]) / np.sqrt(1 + a * a + b * b) if self.config.ground_pyramids \
            else np.array([0.0, 0.0, 1.0])
        self.mpc.set_normal(normal)
        ref[:, 8] = yaw_rate
        ref[:, 9:12] = v_cmd
        if planned is not None:
            ref[:, 0:2] += planned["attitude"]
            ref[:, 5] += planned["height"]
            ref[:, 8] = planned["yaw_rate"]
            ref[:, 9:12] = planned["velocity"] + correction
        feet = np.repeat(s["feet"][None], N, axis=0)
        now = self._contacts(t)
        for i in range(4):   # a foot that lands within the horizon stands on its touch-down point
            if not now[i]:
                feet[:, i] = self.target[i]
        sol = self.mpc.solve(x0, ref, feet, contacts, applied=self.forces)
        self.forces = sol.forces[0] if sol.solved else self.forces
        f = self.forces
        self.log["time"].append(t)
        self.log["solve_seconds"].append(sol.solve_seconds)
        self.log["seconds"].append(sol.seconds)
        self.log["solved"].append(sol.solved)
        self.log["forces"].append(f.copy())
        self.log["contacts"].append(contacts[0])
        self.log["rotation"].append(s["R"])
        self.log["q"].append(s["q"])
        self.log["g_b"].append(s["R"].T @ G_WORLD)
        self.log["normal"].append(s["R"].T @ normal)    # base frame, the oracle's
        self.log["walking"].append(self.start is not None)   # False while the plant settles, before the gait

    # --- the torques ----------------------------------------------------------------------------------------
    def torque(self, sim: Simulation, sample: int, q_ref: np.ndarray, tau_ff: np.ndarray) -> np.ndarray:
        import time

        import mujoco

        started = time.perf_counter()
        d = sim.data
        if self.start is None and sample >= 1:
            self.start = float(d.time)
        t = float(d.time - self.start) if self.start is not None else 0.0
        s = self._measure(sim)
        contact = self._contacts(t)
        replan = self._steps % self.replan_steps == 0
        if self.replanner is not None and self.start is not None and t >= self._next_reference:
            # the closed loop: a new reference planned from the measured state (before the MPC reads it)
            began = time.perf_counter()
            reference = self.replanner(t, s)
            self._check_reference(reference)
            self.reference = reference
            self.reference_log.append((t, time.perf_counter() - began))
            self._next_reference += 1.0 / self.replanner_hz
        if replan or np.any(contact != self.was_contact):
            # at once when a leg lifts off: its arc starts where the foot is now (a re-plan up to 10 ms later left
            # the arc starting at the last lift-off, a cycle behind, and the leg lunging back and forth)
            self._update_targets(sim, s, t, contact)
        if replan:
            self._plan(sim, s, t)
        self._steps += 1
        swing_feet, swing_velocity, swing_acceleration = self._swing_references(s, t, contact)
        jac = self.robot.foot_jacobians(s["q"])                   # (4, 3, nq), base frame
        qd_ref, qdd_ref, relative = self._leg_rates(s, contact, jac, swing_feet, swing_velocity, swing_acceleration)
        # the legs' own dynamics: the joint rows of the floating base's inverse dynamics (the core's RNEA) with the
        # swing legs' reference accelerations (the stance legs' and the base's taken as zero)
        v = np.concatenate([s["v_base"], s["omega_b"], s["qd"]])
        g_b = s["R"].T @ G_WORLD
        tau = self.robot.rnea(s["q"], v, np.concatenate([np.zeros(6), qdd_ref]), g_b)[6:]
        for i in np.flatnonzero(contact):
            mujoco.mj_jac(sim.model, d, self.jacobian, None, s["feet"][i], sim.foot_bodies[i])
            tau -= self.jacobian[:, sim.dadr].T @ self.forces[i]
            j = self.leg_joints[i]
            tau[j] += self.stance_kd * (qd_ref[j] - s["qd"][j])
        if not contact.all():
            tau += self._swing_torques(sim, s, ~contact, jac, swing_feet, relative, qd_ref)
        if self.start is not None:
            self.energy += float(np.abs(np.clip(tau, -sim.effort, sim.effort) @ s["qd"])) * sim.model.opt.timestep
        self.step_seconds.append(time.perf_counter() - started)
        return tau

    def _swing_references(self, s: dict, t: float, contact: np.ndarray) -> tuple[np.ndarray, ...]:
        """The swing feet's arc points (4, 3) [m], velocities [m/s] and accelerations [m/s^2], world frame (the
        stance feet's rows: where they are, at rest)."""
        cfg = self.config
        swing_feet, swing_velocity, swing_acceleration = s["feet"].copy(), np.zeros((4, 3)), np.zeros((4, 3))
        swing_time = self.gait.swing_time(t)
        phases = self.gait.swing_progress(t)
        for i in np.flatnonzero(~contact):
            swing_feet[i], ds, dds = swing_point(self.lift[i], self.target[i], 0.0 if np.isnan(phases[i]) else phases[i],
                                                 self.swing_height, cfg.lift_slope, cfg.land_slope)
            swing_velocity[i], swing_acceleration[i] = ds / swing_time, dds / swing_time ** 2
        return swing_feet, swing_velocity, swing_acceleration

    def _leg_rates(self, s: dict, contact: np.ndarray, jac: np.ndarray, swing_feet: np.ndarray,
                   swing_velocity: np.ndarray, swing_acceleration: np.ndarray) -> tuple[np.ndarray, ...]:
        """Joint rates (nq,) and swing accelerations (nq,) of the reference foot motions, through the leg Jacobians
        jac (4, 3, nq) (the body moves under the feet), and the feet's velocities relative to the base (4, 3), base
        frame. A swing foot moves at its arc's world velocity (without it the damping carries the foot along with
        the body, and it lands skidding); a stance foot rests in the world, its damping only resisting slip (a
        light robot's legs, undamped, let the forces ring: A1 diverged in roll within 0.2 s)."""
        omega_w = s["R"] @ s["omega_b"]
        relative = (swing_velocity - s["R"] @ s["v_base"] - np.cross(omega_w, swing_feet - s["base"])) @ s["R"]
        qd_ref, qdd_ref = np.zeros_like(s["qd"]), np.zeros_like(s["qd"])
        feedforward = self.config.swing_feedforward and not contact.all()
        if feedforward:
            # the arc's acceleration relative to the base (the base's own neglected), less the legs' J' qd
            eps = 1e-6
            jdot_qd = np.einsum("fij,j->fi", self.robot.foot_jacobians(s["q"] + eps * s["qd"]) - jac, s["qd"]) / eps
            relative_acc = swing_acceleration @ s["R"] - jdot_qd
        for i in range(4):
            j = self.leg_joints[i]
            if abs(np.linalg.det(jac[i][:, j])) > 1e-9:
                qd_ref[j] = np.linalg.solve(jac[i][:, j], relative[i])
                if feedforward and not contact[i]:
                    qdd_ref[j] = np.linalg.solve(jac[i][:, j], relative_acc[i])
        return qd_ref, qdd_ref, relative

    def _swing_torques(self, sim: Simulation, s: dict, swing: np.ndarray, jac: np.ndarray, swing_feet: np.ndarray,
                       relative: np.ndarray, qd_ref: np.ndarray) -> np.ndarray:
        """The swing legs' feedback torques (nq,): joint PD on the leg IK; recovering from a push, where the IK
        jumps branch (an outstretched leg), a spring and damper at the foot through J^T, which cannot flip the
        knee ('cartesian': always; gains: the joint gains over the leg's length squared)."""
        d = sim.data
        # the foot frame's target: the sphere's centre above the arc's point, less the centre's offset in the foot
        # frame (at the foot's present orientation)
        centre = swing_feet + self.radius[:, None] * np.array([0.0, 0.0, 1.0])
        offset = np.einsum("fij,fj->fi", d.xmat[sim.foot_bodies].reshape(4, 3, 3), self.sphere_offset)
        local = (centre - offset - s["base"]) @ s["R"]      # world -> base frame
        converged = np.zeros(4, dtype=bool)
        if self.config.swing_control != "cartesian":
            # recovering (the velocity error beyond 0.3 m/s: a push), a solution half a radian from the leg's
            # joints is another branch (a flipped knee), not a step. In a steady trot the joint PD stays on the
            # IK's answer even so: at 1 m/s the outstretched hind legs' IK jumps at lift-off, and at the foot
            # instead ANYmal C slid 6.2 mm a contact phase against 3.5 and spent two thirds more energy
            q_ik, _, _ = self.robot.inverse_kinematics(local, s["q"])
            converged = np.array([not self.recovering or np.abs(q_ik[j] - s["q"][j]).max() < self.config.branch_jump
                                  for j in self.leg_joints])
        here = self.robot.foot_positions(s["q"])
        tau = np.zeros_like(s["qd"])
        for i in np.flatnonzero(swing):
            j = self.leg_joints[i]
            if converged[i]:
                tau[j] = self.kp * (q_ik[j] - s["q"][j]) + self.kd * (qd_ref[j] - s["qd"][j])
            else:
                leg = jac[i][:, j]
                force = self.cartesian_kp * (local[i] - here[i]) + self.cartesian_kd * (relative[i] - leg @ s["qd"][j])
                tau[j] = leg.T @ force
        return tau

    def _ground_plane(self) -> tuple[float, float, float]:
        """(a, b, c) of the plane z = a x + b y + c through the feet's last stance positions (least squares; a
        flat plane at their mean height when they are collinear)."""
        A = np.column_stack([self.touched[:, :2], np.ones(4)])
        if np.linalg.matrix_rank(A, tol=1e-3) < 3:
            return 0.0, 0.0, float(self.touched[:, 2].mean())
        coef, *_ = np.linalg.lstsq(A, self.touched[:, 2], rcond=None)
        return float(coef[0]), float(coef[1]), float(coef[2])

    def _ground_points(self, sim: Simulation, feet: np.ndarray) -> np.ndarray:
        """(4, 3) the ground's surface under the feet (4, 3): each foot's lowest point raised by its penetration
        into the ground (MuJoCo's soft contacts let a loaded foot sink, ANYmal B's by up to 8 mm: footholds set
        on the sunk feet would land the swing feet a few centimetres of arc early); NaN rows for feet not
        touching the ground."""
        d = sim.data
        out = np.full((4, 3), np.nan)
        for c in d.contact[: d.ncon]:
            for g, other in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                if other in sim.ground and g in self.sphere:
                    k = int(np.flatnonzero(self.sphere == g)[0])
                    out[k] = feet[k] + max(0.0, -float(c.dist)) * np.array([0.0, 0.0, 1.0])
        return out

    def _update_targets(self, sim: Simulation, s: dict, t: float, contact: np.ndarray) -> None:
        """Each swing foot's touch-down point, from where its hip will be at touch-down."""
        lifted = self.was_contact & ~contact
        self.lift[lifted] = s["feet"][lifted]
        ground = self._ground_points(sim, s["feet"])
        on = contact & ~np.isnan(ground[:, 0])
        self.touched[on] = ground[on]
        self.was_contact = contact.copy()
        if self.start is None:
            return
        v_cmd, _ = self._command(t, s["rpy"][2])
        stance_time = self.gait.stance_time(t)
        phase = self.gait.swing_progress(t)
        swing_time = self.gait.swing_time(t)
        # the touch-down point is fixed over the swing's last part: the arc's end, moving, would carry the foot
        # with it into the ground
        for i in np.flatnonzero(~contact & (phase < self.config.foothold_freeze)):
            remaining = (1.0 - phase[i]) * swing_time
            hip = s["base"] + s["R"] @ self.hips[i] + s["com_velocity"] * remaining
            if self.reference is None:
                self.target[i] = foothold(hip, s["com_velocity"], v_cmd, stance_time, self.height)
            else:
                self.target[i] = self._planned_foothold(s, t, remaining, i, v_cmd)
            self.target[i] = within_reach(self.target[i], hip, s["rpy"][2], self.reach)
            a, b, c0 = self._ground_plane()
            # on the ground plane, a little below it: the foot lands on time
            self.target[i, 2] = a * self.target[i, 0] + b * self.target[i, 1] + c0 - TOUCHDOWN_DEPTH

    def _planned_foothold(self, s: dict, t: float, remaining: float, foot: int, v_ref: np.ndarray) -> np.ndarray:
        """Where the reference lands `foot` (3,) [m, world]: the measured CoM, the plan's CoM travel until the
        touch-down `remaining` [s] from now and the plan's foot relative to the CoM there (both in the measured
        heading; their change from the cycle's mean foot ramped as the command), plus the capture-point term
        sqrt(h / g) (v - v_ref) (v_ref (3,) [m/s]: the reference's velocity now, world)."""
        ref, k, yaw = self.reference, self._ramp(t), s["rpy"][2]
        Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        touchdown = t + remaining
        mean_foot = ref.feet[:, foot].mean(axis=0)
        offset = k * ref.displacement(t, touchdown) + mean_foot + k * (ref.foot_at(touchdown)[foot] - mean_foot)
        out = s["com"] + Rz @ offset
        out[:2] += np.sqrt(self.height / abs(G_WORLD[2])) * (s["com_velocity"][:2] - v_ref[:2])
        return out

    def summary(self) -> dict[str, np.ndarray]:
        """The re-plans' log as arrays."""
        return {k: np.asarray(v) for k, v in self.log.items()}
