"""A centroidal model-predictive controller on the single-rigid-body model (the convex MPC of Di Carlo et al.,
IROS 2018, as Quadruped-PyMPC and the MIT Cheetah use it), for dynamic gaits (docs/gaits.md).

The body is one rigid body of the robot's mass m and composite inertia about its CoM, I_c (from the core's
mass matrix at the standing pose). Its state, in the world frame:

    x = (Θ, c, ω, ċ) ∈ R¹²     Θ = (roll, pitch, yaw) [rad], c the CoM [m], ω the angular velocity [rad/s], ċ [m/s]

and its inputs are the ground forces f_i on the feet (world frame, 3 each). Linearised about small roll and
pitch (Θ̇ = R_z(ψ)ᵀ ω) and about the yaw ψ of the reference, with the feet at p_i:

    ċ̇ = Σ f_i / m + g,     ω̇ = I_w⁻¹ Σ (p_i − c) × f_i,     I_w = R_z(ψ) I_c R_z(ψ)ᵀ

discretised by forward Euler over N steps of dt. The horizon's states are eliminated (condensed): the QP is in
the forces U ∈ R^(12 N) alone,

    min ½ Uᵀ H U + gᵀ U,    H = 2 (Γᵀ Q̄ Γ + R̄ + w Dᵀ D),   g = 2 Γᵀ Q̄ (Φ x₀ + Δ − X_ref) − 2 w Dᵀ e

(D U − e: each standing foot's force change from the step before, the first step's from the force applied
now; w = MPCConfig.force_rate_weight / (m g)²), with each stance foot's force in the oracle's friction pyramid (`pyramid_faces`: the same inscribed pyramid,
edges at π/4 + 2πj/k from t1) about the ground's normal (`set_normal`: vertical, or a ramp's) and its normal
part in [f_min, f_max]; a swing foot's force is zero (its faces'
rows pinned at zero: four faces spanning R³; `solve` drops those variables and rows). Solved by DAQP's dual
active-set method (the fastest of four maintained solvers on this problem, bench/bench_mpc.py) or proxsuite's
dense ProxQP, warm-started with the last plan shifted by a step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from latentctl.constants import G_WORLD

STATE = 12  #: the state's size
SOLVERS = ("daqp", "proxqp")  #: the QP solvers the MPC can use (the `solvers` extra)
#: ANYmal B's mass [kg] and composite inertia about its CoM at standing (diagonal) [kg m^2], from the core's mass
#: matrix (tests/control/test_mpc.py checks them): MPCConfig.weights are ANYmal B's, and another robot's are
#: scaled by its mass (position and velocity) and inertia (attitude and angular velocity), so that every robot
#: gets the closed-loop bandwidths ANYmal B's weights give (with them unscaled A1's 7x smaller inertia oscillated
#: in roll within 0.2 s)
REFERENCE_MASS = 30.4754
REFERENCE_INERTIA = (1.0044, 2.0782, 2.0818)


@dataclass(frozen=True)
class MPCConfig:
    """The MPC's horizon, weights and limits (defaults: Quadruped-PyMPC's and the MIT Cheetah's, scaled by mass
    where they are forces)."""

    horizon: int = 12              #: steps N
    dt: float = 0.025              #: [s] step: a 0.3 s horizon
    #: state weights, per component of (Θ, c, ω, ċ), ANYmal B's (scaled to the robot: REFERENCE_MASS)
    weights: tuple[float, ...] = (25.0, 25.0, 10.0, 2.0, 2.0, 50.0, 0.5, 0.5, 0.3, 4.0, 4.0, 1.0)
    force_weight: float = 0.5      #: weight on each force component's (f / m g)^2: scale-free across robots
    #: weight on each stance foot's force change between steps, ((f_k - f_(k-1)) / m g)^2, the first step's from
    #: the force applied now: it damps the plan-to-plan oscillation of a light robot's forces (A1's grew, period
    #: two re-plans, until it fell)
    force_rate_weight: float = 1.0
    friction: float = 0.5          #: μ of the pyramids (the oracle's)
    cone_edges: int = 4            #: edges of the inscribed pyramid (the oracle's)
    min_normal: float = 0.05       #: stance foot's least normal force, a share of the weight
    max_normal: float = 1.5        #: stance foot's largest normal force, a share of the weight
    #: the QP solver: 'daqp' (dual active set; the fastest on this problem, bench/bench_mpc.py) or 'proxqp'
    solver: str = "daqp"

    def __post_init__(self) -> None:
        if self.horizon < 1 or not self.dt > 0:
            raise ValueError(f"horizon >= 1 and dt > 0 expected, got {self.horizon}, {self.dt}")
        if len(self.weights) != STATE or min(self.weights) < 0:
            raise ValueError(f"weights: {STATE} nonnegative values expected, got {self.weights}")
        if self.solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got '{self.solver}'")
        if not (self.friction > 0 and self.cone_edges >= 3 and 0 <= self.min_normal < self.max_normal):
            raise ValueError("friction > 0, cone_edges >= 3 and 0 <= min_normal < max_normal expected")


def pyramid_faces(mu: float, edges: int, normal: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """(edges, 3) unit inward face normals F of the oracle's pyramid inscribed in the cone of `mu` about `normal`
    (t1 = world x projected on the plane): a force f is inside iff F f >= 0 (the core's pyramidFaces)."""
    n = normal / np.linalg.norm(normal)
    t1 = np.array([1.0, 0.0, 0.0]) - n[0] * n
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    a_n = mu * np.cos(np.pi / edges)
    scale = 1.0 / np.hypot(1.0, a_n)
    angles = np.pi / 4 + np.pi * (2 * np.arange(edges) + 1) / edges
    w = np.cos(angles)[:, None] * t1 + np.sin(angles)[:, None] * t2
    return scale * (a_n * n[None] - w)


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rot_z(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass
class MPCSolution:
    """forces (N, 4, 3) [N] over the horizon (world frame; zero rows for swing feet), states (N, 12) predicted
    after each step, status (proxsuite's), iterations, seconds (the solve alone and the whole call)."""

    forces: np.ndarray
    states: np.ndarray
    solved: bool
    iterations: int
    solve_seconds: float
    seconds: float


class CentroidalMPC:
    """The MPC of the module docstring for a body of `mass` [kg] and composite inertia `inertia` (3, 3) about its
    CoM [kg m^2], body frame."""

    def __init__(self, mass: float, inertia: np.ndarray, config: MPCConfig = MPCConfig()) -> None:
        self.mass, self.inertia, self.config = float(mass), np.asarray(inertia, dtype=float), config
        self.faces = pyramid_faces(config.friction, config.cone_edges)
        self.normal = np.array([0.0, 0.0, 1.0])   # the ground's normal, of the pyramids and the normal forces
        angular = np.diag(self.inertia) / np.asarray(REFERENCE_INERTIA)
        linear = np.full(3, self.mass / REFERENCE_MASS)
        self.weights = np.asarray(config.weights) * np.concatenate([angular, linear, angular, linear])
        # every foot-step's rows: its faces (>= 0) and its normal force; the same for every problem
        self._constraints = np.kron(np.eye(4 * config.horizon), np.vstack([self.faces, [0.0, 0.0, 1.0]]))
        self._warm: np.ndarray | None = None

    def set_normal(self, normal: np.ndarray) -> None:
        """Set the ground's normal (3,) (world; normalised here): the pyramids and the normal forces' bounds of the
        next QPs are about it (a ramp's; default vertical)."""
        n = np.asarray(normal, dtype=float)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or n[2] <= 0:
            raise ValueError(f"normal: a finite (3,) vector with a positive z expected, got {normal}")
        n = n / np.linalg.norm(n)
        if np.allclose(n, self.normal, atol=1e-6):   # the plane through the feet wobbles by less on flat ground:
            return                                   # the constraints stay (rebuilt, they cost a re-plan 0.1 ms)
        self.normal = n
        self.faces = pyramid_faces(self.config.friction, self.config.cone_edges, n)
        self._constraints = np.kron(np.eye(4 * self.config.horizon), np.vstack([self.faces, n]))

    def qp(self, x0: np.ndarray, reference: np.ndarray, feet: np.ndarray, contacts: np.ndarray,
           reduced: bool = False, applied: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """The condensed QP (H, g, C, l, u) and the prediction (Φ, Γ, Δ) for the initial state x0 (12,), the
        reference states X_ref (N, 12), the feet (N, 4, 3) [m, world] and the contacts (N, 4) bool at each step.
        `reduced`: without the swing feet's variables and rows (their forces are zero), Γ's columns likewise.
        `applied` (4, 3) [N]: the forces applied now, from which the first step's change is weighed
        (MPCConfig.force_rate_weight; None: no change is weighed at the first step)."""
        c, m = self.config, self.mass
        N, dt = c.horizon, c.dt
        x0, reference = np.asarray(x0, float), np.asarray(reference, float)
        feet, contacts = np.asarray(feet, float), np.asarray(contacts, bool)
        if x0.shape != (STATE,) or reference.shape != (N, STATE) or feet.shape != (N, 4, 3) or contacts.shape != (N, 4):
            raise ValueError(f"x0 (12,), reference ({N}, 12), feet ({N}, 4, 3), contacts ({N}, 4) expected, got "
                             f"{x0.shape}, {reference.shape}, {feet.shape}, {contacts.shape}")
        yaw = float(np.mean(reference[:, 2]))
        Rz = _rot_z(yaw)
        I_inv = np.linalg.inv(Rz @ self.inertia @ Rz.T)
        A = np.eye(STATE)
        A[0:3, 6:9] = Rz.T * dt
        A[3:6, 9:12] = np.eye(3) * dt
        drift = np.zeros(STATE)
        drift[9:12] = G_WORLD * dt
        # B_k (12, 12) for the four feet at step k: the levers about the reference CoM (the linearisation point)
        lever = feet - reference[:, None, 3:6]                                   # (N, 4, 3)
        skew = np.zeros((N, 4, 3, 3))
        skew[..., 0, 1], skew[..., 0, 2], skew[..., 1, 2] = -lever[..., 2], lever[..., 1], -lever[..., 0]
        skew[..., 1, 0], skew[..., 2, 0], skew[..., 2, 1] = lever[..., 2], -lever[..., 1], lever[..., 0]
        B = np.zeros((N, STATE, 12))
        B[:, 6:9] = (np.einsum("ij,nfjk->nifk", I_inv, skew) * dt).reshape(N, 3, 12)
        B[:, 9:12] = np.tile(np.eye(3) * dt / m, (1, 4))[None]
        # X = Phi x0 + Gamma U + Delta, row block by row block: X_k = A X_(k-1) + B_k u_k + drift
        Phi = np.empty((N * STATE, STATE))
        Gamma = np.zeros((N * STATE, 12 * N))
        Delta = np.empty(N * STATE)
        phi, gam, delta = np.eye(STATE), np.zeros((STATE, 12 * N)), np.zeros(STATE)
        for k in range(N):
            phi, gam, delta = A @ phi, A @ gam, A @ delta + drift
            gam[:, 12 * k:12 * k + 12] = B[k]
            rows = slice(k * STATE, (k + 1) * STATE)
            Phi[rows], Gamma[rows], Delta[rows] = phi, gam, delta
        Q = np.tile(self.weights, N)
        weight = m * abs(G_WORLD[2])
        stance = contacts.reshape(-1)                                           # (4 N,) in step-major order
        # the force changes: D U - e, one row per force component of a foot standing at step k and at k - 1
        # (at k = 0: standing now, with a force applied)
        D, e = self._force_changes(contacts, applied)
        C = self._constraints
        if reduced:
            keep, rows = np.repeat(stance, 3), np.repeat(stance, len(self.faces) + 1)
            Gamma, C, D, stance = Gamma[:, keep], C[np.ix_(rows, keep)], D[:, keep], stance[stance]
        QG = Q[:, None] * Gamma
        H = 2.0 * (Gamma.T @ QG)
        H[np.diag_indices_from(H)] += 2.0 * c.force_weight / weight ** 2   # [1/N^2]
        g = 2.0 * QG.T @ (Phi @ x0 + Delta - reference.reshape(-1))
        if c.force_rate_weight > 0 and len(D):
            H += 2.0 * c.force_rate_weight / weight ** 2 * (D.T @ D)
            g -= 2.0 * c.force_rate_weight / weight ** 2 * (D.T @ e)
        # constraints: per foot-step its faces (>= 0) and its normal force (in [f_min, f_max] m g); swing: all 0
        k_faces = len(self.faces)
        lo = np.zeros((len(stance), k_faces + 1))
        hi = np.zeros((len(stance), k_faces + 1))
        hi[stance, :k_faces] = np.inf
        lo[stance, k_faces] = c.min_normal * weight
        hi[stance, k_faces] = c.max_normal * weight
        lo, hi = lo.reshape(-1), hi.reshape(-1)
        return H, g, C, lo, hi, Phi, Gamma, Delta

    def _force_changes(self, contacts: np.ndarray, applied: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """(D, e): the rows (3 per foot and step, 12 N columns) of the weighed force changes D U - e: a foot
        standing at step k and at k - 1, or at step 0 and now (with a force applied)."""
        N = contacts.shape[0]
        pairs = np.zeros((N, 4), dtype=bool)
        pairs[1:] = contacts[1:] & contacts[:-1]
        if applied is not None:
            pairs[0] = contacts[0] & np.any(np.asarray(applied) != 0, axis=1)
        k, i = np.nonzero(pairs)
        k, i, a = np.repeat(k, 3), np.repeat(i, 3), np.tile(np.arange(3), len(k))
        D = np.zeros((len(k), 12 * N))
        D[np.arange(len(k)), 12 * k + 3 * i + a] = 1.0
        later = k > 0
        D[np.flatnonzero(later), 12 * (k[later] - 1) + 3 * i[later] + a[later]] = -1.0
        e = np.where(later, 0.0, np.asarray(applied)[i, a] if applied is not None else 0.0)
        return D, e

    def solve(self, x0: np.ndarray, reference: np.ndarray, feet: np.ndarray, contacts: np.ndarray,
              applied: np.ndarray | None = None) -> MPCSolution:
        """The forces over the horizon (MPCSolution) for the arguments of `qp`, by MPCConfig.solver."""
        import time

        start = time.perf_counter()
        # a swing foot's force is zero: its variables and rows leave the QP (a trot's is half the size)
        H, g, C, lo, hi, Phi, Gamma, Delta = self.qp(x0, reference, feet, contacts, reduced=True, applied=applied)
        keep = np.repeat(np.asarray(contacts, dtype=bool).reshape(-1), 3)
        t_solve = time.perf_counter()
        x, solved, iterations = (_solve_daqp if self.config.solver == "daqp" else self._solve_proxqp)(
            H, g, C, lo, hi, None if self._warm is None else self._warm[keep])
        solve_seconds = time.perf_counter() - t_solve
        U = np.zeros(keep.size)
        U[keep] = x
        # warm start the next solve with this plan shifted by one step (the last step repeated)
        self._warm = np.concatenate([U[12:], U[-12:]]) if solved else None
        states = (Phi @ x0 + Gamma @ U[keep] + Delta).reshape(-1, STATE)
        return MPCSolution(forces=U.reshape(-1, 4, 3), states=states, solved=bool(solved),
                           iterations=iterations, solve_seconds=solve_seconds,
                           seconds=time.perf_counter() - start)

    @staticmethod
    def _solve_proxqp(H, g, C, lo, hi, warm):
        """proxsuite's dense ProxQP, warm-started (x, solved, iterations)."""
        proxsuite = _require("proxsuite")
        qp = proxsuite.proxqp.dense.QP(H.shape[0], 0, C.shape[0])
        qp.settings.eps_abs = 1e-6
        qp.settings.verbose = False
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START if warm is not None \
            else proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
        qp.init(H, g, None, None, C, lo, hi, compute_preconditioner=False)   # measured: 2x faster, same optimum
        if warm is not None:
            qp.solve(warm, None, None)
        else:
            qp.solve()
        solved = qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        return np.array(qp.results.x), bool(solved), int(qp.results.info.iter)


def _solve_daqp(H, g, C, lo, hi, warm):
    """DAQP's dual active-set method (x, solved, iterations); it takes no warm start."""
    daqp = _require("daqp")
    x, _, flag, info = daqp.solve(H, g, C, np.minimum(hi, 1e30), lo, np.zeros(len(lo), dtype=np.int32))
    return np.asarray(x), flag == 1, int(info.get("iterations", 0)) if isinstance(info, dict) else 0


def _require(name: str):
    import importlib

    try:
        return importlib.import_module(name)
    except ImportError:
        raise ImportError(f"the MPC's QP solver {name} is not installed: pip install 'latentctl[solvers]'") from None
