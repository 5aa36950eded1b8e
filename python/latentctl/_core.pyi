"""Type stubs of the compiled core. Arrays are float64 NumPy arrays; shapes in the docstrings."""

import os
from typing import Sequence, TypeAlias

import numpy as np
import numpy.typing as npt
from numpy.typing import ArrayLike

__version__: str
_NDArray: TypeAlias = npt.NDArray[np.float64]  # the stub's own alias, not an attribute of the module

def num_threads() -> int: ...
def set_num_threads(n: int) -> None: ...

class RobotModel:
    def __init__(self, urdf_path: str, feet: Sequence[str], srdf_path: str = "") -> None: ...
    @staticmethod
    def from_urdf_string(urdf_xml: str, feet: Sequence[str], name: str = "robot") -> RobotModel: ...
    @property
    def name(self) -> str: ...
    @property
    def nq(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def foot_names(self) -> list[str]: ...
    @property
    def total_mass(self) -> float: ...
    @property
    def base_mass(self) -> float: ...
    @property
    def lower_limits(self) -> _NDArray: ...
    @property
    def upper_limits(self) -> _NDArray: ...
    @property
    def effort_limits(self) -> _NDArray: ...
    @property
    def velocity_limits(self) -> _NDArray: ...
    def set_position_limits(self, lower: ArrayLike, upper: ArrayLike) -> None: ...
    @property
    def has_leg_structure(self) -> bool: ...
    def leg_joints(self, leg: int) -> list[int]: ...
    @property
    def reference_configurations(self) -> dict[str, _NDArray]: ...
    def reference_configuration(self, name: str) -> _NDArray: ...
    def add_reference_configuration(self, name: str, q: ArrayLike) -> None: ...
    def joint_index(self, name: str) -> int: ...
    def foot_positions(self, q: ArrayLike) -> _NDArray:
        """(4, 3) for q (nq,), (N, 4, 3) for q (N, nq) [m]."""
    def center_of_mass(self, q: ArrayLike) -> _NDArray:
        """(3,) or (N, 3) [m]."""
    def foot_jacobians(self, q: ArrayLike) -> _NDArray:
        """(4, 3, nq) or (N, 4, 3, nq) [m/rad]."""
    def com_jacobian(self, q: ArrayLike) -> _NDArray:
        """(3, nq) or (N, 3, nq) [m/rad]."""
    def gravity_torques(self, q: ArrayLike, g_b: ArrayLike) -> _NDArray:
        """(nq,) or (N, nq) [N m]; g_b (3,) or (N, 3) [m/s^2]."""
    def rnea(self, q: ArrayLike, v: ArrayLike, a: ArrayLike, g_b: ArrayLike) -> _NDArray:
        """tau = M(q) a + h(q, v), (6 + nq,) or (N, 6 + nq): base force [N] and moment [N m], joint torques [N m];
        v = (v_b, w_b, qd), a = (a_b, wd_b, qdd) (6 + nq,) in the base frame (the base at the identity)."""
    def nonlinear_effects(self, q: ArrayLike, v: ArrayLike, g_b: ArrayLike) -> _NDArray:
        """h(q, v) = rnea(q, v, 0, g_b), (6 + nq,) or (N, 6 + nq)."""
    def mass_matrix(self, q: ArrayLike) -> _NDArray:
        """M(q), (6 + nq, 6 + nq) or (N, 6 + nq, 6 + nq)."""
    def rnea_derivatives(self, q: ArrayLike, v: ArrayLike, a: ArrayLike,
                         g_b: ArrayLike) -> tuple[_NDArray, _NDArray, _NDArray, _NDArray]:
        """One state: (tau (6 + nq,), dtau_dq (6 + nq, nq), dtau_dv (6 + nq, 6 + nq), dtau_da = M (6 + nq, 6 + nq))."""
    def centroidal_motion(self, q: ArrayLike, com_acceleration: ArrayLike,
                          angular_momentum_rate: ArrayLike | None = None) -> _NDArray:
        """The generalised acceleration a (6 + nq,) or (N, 6 + nq) of the rigid robot from rest with CoM
        acceleration [m/s^2] and angular momentum rate about the CoM [N m] (base frame)."""
    @property
    def base_inertia(self) -> _NDArray:
        """The base body's rotational inertia about the base frame's origin (3, 3) [kg m^2]."""
    def inverse_kinematics(self, feet: ArrayLike, q_seed: ArrayLike | None = None, tolerance: float = 1e-10,
                           max_iterations: int = 100) -> tuple[_NDArray, npt.NDArray[np.bool_], _NDArray]:
        """(q (nq,)|(N, nq), converged (4,)|(N, 4), residual (4,)|(N, 4) [m])."""

class StabilityOracle:
    """Static stability, force distribution and margin of quadruped states (see the class docstring).

    friction in [1e-6, 1e6]; torque_limit >= 0 [N m], a scalar or (nq,), inf for no limit; cone_edges in
    [3, 64]. Out of range: ValueError naming the parameter. torque_limit=None (the default): the robot's own,
    `latentctl.Robot.default_torque_limit`; a bare RobotModel has none and raises ValueError asking for
    torque_limit."""

    def __init__(self, robot: RobotModel, friction: float = 0.5, torque_limit: float | ArrayLike | None = None,
                 cone_edges: int = 4, backend: str = "lp", cone: str | None = None) -> None: ...
    @property
    def friction(self) -> float: ...
    @property
    def torque_limits(self) -> _NDArray: ...
    @property
    def cone_edges(self) -> int: ...
    @property
    def backend(self) -> str: ...
    @property
    def cone(self) -> str: ...
    def label(self, q: ArrayLike, g_b: ArrayLike, contacts: ArrayLike) -> bool:
        """One state's label alone, check(...)['stable'] (the lp backend: one LP; the fastest single call)."""
    def check(self, q: ArrayLike, g_b: ArrayLike, contacts: ArrayLike, margin: bool = False,
              com: ArrayLike | None = None, gradient: bool = False, normals: ArrayLike | None = None,
              friction: ArrayLike | None = None, forces: bool = True, v: ArrayLike | None = None,
              a: ArrayLike | None = None, com_acceleration: ArrayLike | None = None,
              angular_momentum_rate: ArrayLike | None = None) -> dict:
        """One state -> dict(stable, margin [m], forces (4, 3) [N], torques (nq,) [N m], depth [N], violation,
        status (int, named by SOLVER_STATUSES), iterations); gradient=True adds depth_grad_q (nq,),
        depth_grad_g (3,), depth_grad_com (3,), depth_degenerate (and margin_* with margin=True). normals
        (4, 3) unit surface normals in the base frame and friction (4,) per foot (default: -g_b/|g_b|, the
        oracle's mu). forces=False (lp backend): label and depth by one LP, as check_batch's. A moving state:
        v, a (6 + nq,), or com_acceleration (3,) [m/s^2] and angular_momentum_rate (3,) [N m] (v = 0, qdd = 0);
        with gradient=True also depth_grad_v, depth_grad_a (6 + nq,)."""
    def check_batch(self, q: ArrayLike, g_b: ArrayLike, contacts: ArrayLike, margin: bool = False,
                    forces: bool = True, gradient: bool = False, normals: ArrayLike | None = None,
                    friction: ArrayLike | None = None, depth: bool = True, v: ArrayLike | None = None,
                    a: ArrayLike | None = None, com_acceleration: ArrayLike | None = None,
                    angular_momentum_rate: ArrayLike | None = None) -> dict:
        """N states -> check's keys and types with a leading batch axis (stable (N,), margin (N,), forces
        (N, 4, 3), torques (N, nq), depth, violation, status, iterations); normals (4, 3) or (N, 4, 3),
        friction (4,) or (N, 4). forces=False and depth=False: the labels alone (depth NaN where the balance-only
        forces already hold). The motion as in check, one row for all or (N, ...)."""
    def balance_forces(self, q: ArrayLike, g_b: ArrayLike, contacts: ArrayLike, v: ArrayLike | None = None,
                       a: ArrayLike | None = None) -> tuple[_NDArray, _NDArray]:
        """Balance-only minimum-norm forces ((4, 3) or (N, 4, 3) [N]) and their torques ((nq,) or (N, nq))."""
    def feasible_region(self, q: ArrayLike, g_b: ArrayLike, contacts: ArrayLike, tolerance: float = 1e-4,
                        normals: ArrayLike | None = None, friction: ArrayLike | None = None) -> dict:
        """dict(vertices (V, 2) [m], com (2,), margin [m], lp_calls, complete, t1 (3,), t2 (3,))."""
    def acceleration_region(self, q: ArrayLike, g_b: ArrayLike, contacts: ArrayLike,
                            com_acceleration: ArrayLike | None = None, tolerance: float = 1e-4,
                            normals: ArrayLike | None = None, friction: ArrayLike | None = None) -> dict:
        """dict(vertices (V, 2) [m/s^2], com_acceleration (2,), margin [m/s^2], lp_calls, complete, t1, t2)."""

def ground_frame(g_b: ArrayLike) -> tuple[_NDArray, _NDArray, _NDArray]: ...
def support_polygon(robot: RobotModel, q: ArrayLike, g_b: ArrayLike, contacts: ArrayLike,
                    shrink: float = 0.0) -> _NDArray: ...
def support_margin(robot: RobotModel, q: ArrayLike, g_b: ArrayLike, contacts: ArrayLike, shrink: float = 0.0,
                   com: ArrayLike | None = None) -> float | _NDArray:
    """Signed distance [m] of the CoM projection to the shrunk support polygon: float or (N,)."""
def signed_distance(polygon: ArrayLike, point: ArrayLike) -> float: ...

SOLVER_STATUSES: tuple[str, ...]  #: names of the `status` codes of check and check_batch
VIOLATION_WEIGHT: float
SLACK_REGULARISATION: float

class NetworkOracle:
    """The learned stability oracle in C++ (Eigen, float32)."""

    def __init__(self, layers: Sequence[tuple[ArrayLike, ArrayLike, bool]], mean: ArrayLike, std: ArrayLike) -> None: ...
    @staticmethod
    def load(path: str | os.PathLike) -> NetworkOracle: ...
    def save(self, path: str | os.PathLike) -> None: ...
    @property
    def input_dim(self) -> int: ...
    @property
    def num_layers(self) -> int: ...
    def probabilities(self, x: ArrayLike) -> float | npt.NDArray[np.float32]:
        """x (d,) -> float; x (N, d) -> (N,) float32."""
def _solve_lp(c: ArrayLike, A: ArrayLike, b: ArrayLike, held_rhs: float = ...) -> tuple[str, _NDArray, float]: ...
def _solve_qp(H: ArrayLike, g: ArrayLike, CE: ArrayLike, ce: ArrayLike, CI: ArrayLike, ci: ArrayLike,
              /) -> tuple[str, _NDArray, float]: ...  # bound without py::arg names: positional only
def _solve_l1_penalty(A: ArrayLike, b: ArrayLike) -> tuple[str, _NDArray, float]: ...
def _nullspace_problems(oracle: StabilityOracle, q: ArrayLike, g_b: ArrayLike, contacts: ArrayLike) -> dict: ...
