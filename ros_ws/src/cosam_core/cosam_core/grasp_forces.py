"""Grasp force feasibility and optimisation, the paper's Problems 1 and 2 (§2.1).

Find contact forces x ∈ R^m and joint efforts tau ∈ R^n with

- force equilibrium and joint efforts, eq. (1): ``F = G x`` and ``tau = J^T x + g_ext``;
- joint effort limits, eq. (2): ``tau^L <= tau <= tau^U``;
- friction sets, eq. (3)-(4): ``x_i ∈ F_i`` for every contact (exact second-order cones for
  PCWF and soft-finger contacts, see `cosam_core.contact_models`);

and, for Problem 2, the best such x for one of two physically meaningful objectives:

- ``'min_force'``: least weighted squared force ``Σ_j w_j x_j²`` [N²]: the gentlest grasp that
  does the job (least squeeze, least actuator effort spent on internal forces);
- ``'max_margin'``: largest friction margin ``t = min_i d_i(x_i)`` [N], d_i the distance of x_i
  to the boundary of F_i: every contact force may be perturbed by up to t (model error, force
  control error, a slightly smaller mu) without slipping. Margins grow with squeeze, so the
  normal forces are capped, ``x_i3 <= max_normal_force``, and a small regulariser
  ``(epsilon / (2 f_max)) (||x||² + t²)`` picks the least-squeeze force set among the
  equally good ones and keeps the QP strictly convex; the minimised function is
  ``-t + epsilon / (2 f_max) (||x||² + t²)`` [N].

Design: exact cones through QPs, by adaptive inner polyhedral approximation
----------------------------------------------------------------------------
Every friction cone {||x_t|| <= mu x_n} is replaced by the polyhedral cone spanned by rays on
its surface, ``(mu cos theta_j, mu sin theta_j, 1)``, written as facet inequalities
``cos(theta_mid) x_1 + sin(theta_mid) x_2 <= mu cos(gap / 2) x_3`` between neighbouring rays.
Such an inscribed polyhedron lies inside the exact cone, so every QP solution is exactly
feasible for eq. (3) (up to rounding, guarded by a 1e-10 relative shrink of mu): there is no
repair step that could break F = G x or the effort limits. The approximation is refined where
it matters: after each QP, each contact whose force sits on its polyhedron boundary gets new
rays at its current tangential direction phi and at phi ± delta_k, with delta_k shrinking
geometrically per iteration. The polyhedron then has a vertex on the exact cone right where
the optimum lies, so the QP optimum converges to the second-order-cone optimum in a few QPs
(typically 3-6; the inscribed facet around the optimum is within cos(delta_k / 2) of the cone).
Refinement stops when the relative objective change falls below ``objective_rtol`` or no
contact touches its polyhedron (then the cones are inactive and the QP optimum is exact).

This beats the alternatives for our sizes: an outer (tangent-plane) approximation converges as
fast but returns forces slightly outside the cone, and repairing them moves G x; a conic solver
(Clarabel) is exact but about 10× slower per solve than a dense active-set QP (DAQP) on 9-12
variables. Warm start is structural and therefore always safe: the previous result's rays seed
the polyhedra (any ray set is a valid inner approximation, so a stale warm start can cost
iterations but never correctness), and DAQP also gets the previous forces as a primal start.
ProxQP's WARM_START_WITH_PREVIOUS_RESULT (unsafe in proxsuite 0.8.0) is never used.

Infeasibility: if the polyhedral problem is infeasible, an always-feasible elastic problem
minimises ``||G x - F||² + ||v||² (+ a 1e-8 regulariser)`` with x in the (refined) cones and
``tau^L - v <= tau <= tau^U + v``; its rays seed a final attempt at the original problem. If
that fails too the result is infeasible, carries the elastic (least-violating) forces and a
status naming the residual wrench and the effort-limit violation. For 'max_margin' a negative
best margin means the cones cannot be satisfied; the result carries the least-slipping forces.

Units: forces [N], torques and joint efforts [N·m] (or [N] for prismatic joints), all wrenches
in the object frame, contact forces in their contact frames.
"""

from collections.abc import Sequence
from dataclasses import dataclass, field
import math
import time
from typing import Optional
import warnings

import numpy as np

from cosam_core.contact_models import (
    ContactModel,
    check_friction_coefficients,
    friction_margin,
)
from cosam_core.exceptions import InvalidInputError

OBJECTIVES = ('min_force', 'max_margin')
# Solvers reached through qpsolvers, plus 'proxsuite' (proxsuite.proxqp.dense used directly).
QPSOLVERS_SOLVERS = ('daqp', 'quadprog', 'proxqp', 'osqp', 'clarabel', 'highs')
SOLVERS = QPSOLVERS_SOLVERS + ('proxsuite',)
# Fastest solver that was always right in benchmarks/bench_grasp_forces.py.
DEFAULT_SOLVER = 'daqp'
# Solvers with exact (active-set) constraint satisfaction; the others get eps_abs.
ACTIVE_SET_SOLVERS = ('daqp', 'quadprog')


@dataclass(frozen=True)
class SolverTolerances:
    """Explicit tolerances of `solve_grasp_forces` (forces are normalised to O(1) first).

    eps_abs: absolute primal/dual residual of iterative solvers (proxqp, proxsuite, osqp,
    clarabel, highs), in units of the normalised forces; eps_rel: their relative residual;
    eps_primal_inf: ProxSuite's primal infeasibility threshold (its 1e-4 default reports false
    infeasibility; only settable with solver='proxsuite'); daqp_tol: DAQP primal/dual tolerance;
    gap_rtol: refinement stops when the certified duality gap to the exact-cone optimum is
    below gap_rtol × |objective| (or gap_floor, in normalised units, for objectives near 0);
    feasibility_rtol: accepted ||G x - F|| and effort-limit violation, relative to the force
    scale; cone_rtol: accepted exact-cone violation (eq. (3)) relative to ||x_i||;
    max_iterations: most QPs per refinement stage; max_rays: most rays per contact cone.
    """

    eps_abs: float = 1e-10
    eps_rel: float = 0.0
    eps_primal_inf: float = 1e-9
    daqp_tol: float = 1e-12
    gap_rtol: float = 1e-6
    gap_floor: float = 1e-9
    feasibility_rtol: float = 1e-7
    cone_rtol: float = 1e-9
    max_iterations: int = 40
    max_rays: int = 96


def _finite_array(value: object, name: str, shape: tuple[int, ...]) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError) as error:
        raise InvalidInputError(f'{name} must be a numeric array: {error}', value) from None
    if array.shape != shape:
        raise InvalidInputError(f'{name} must have shape {shape}, got {array.shape}', value)
    if np.any(np.isnan(array)):
        raise InvalidInputError(f'{name} contains NaN', value)
    return array


@dataclass
class GraspForceProblem:
    """One grasp force problem, Problems 1-2 of the paper; validated on construction.

    F: (6,) object wrench [N, N·m] the contact forces must exert, object frame (eq. (1));
    G: (6, m) grasp map (eq. (1), `cosam_core.grasp_map.grasp_map`);
    models: k contact models, Σ m_i = m;
    mu: (k,) Coulomb friction coefficients (ignored for frictionless contacts);
    torsional_friction: (k,) soft-finger torsional coefficients gamma [m] (others ignored);
    J: (m, n) hand Jacobian, optional; g_ext: (n,) joint loads [N·m] (default zeros);
    tau_lower, tau_upper: (n,) joint effort limits eq. (2) [N·m], optional, ±inf allowed;
    min_normal_force: smallest normal force per contact [N] (scalar or (k,)), default 0;
    max_normal_force: largest normal force per contact [N], required for 'max_margin';
    force_weights: (m,) positive weights w_j [1/N²] of 'min_force' (default ones).
    """

    F: np.ndarray
    G: np.ndarray
    models: Sequence[ContactModel]
    mu: np.ndarray
    torsional_friction: Optional[np.ndarray] = None
    J: Optional[np.ndarray] = None
    g_ext: Optional[np.ndarray] = None
    tau_lower: Optional[np.ndarray] = None
    tau_upper: Optional[np.ndarray] = None
    min_normal_force: object = 0.0
    max_normal_force: Optional[float] = None
    force_weights: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        self.models = tuple(ContactModel.from_name(model) for model in self.models)
        k = len(self.models)
        if k == 0:
            raise InvalidInputError('a grasp needs at least one contact', self.models)
        m = sum(model.force_dimension for model in self.models)
        self.F = _finite_array(self.F, 'F', (6,))
        if not np.all(np.isfinite(self.F)):
            raise InvalidInputError('F must be finite', self.F)
        self.G = _finite_array(self.G, 'G', (6, m))
        if not np.all(np.isfinite(self.G)):
            raise InvalidInputError('G must be finite', self.G)
        self.mu = _finite_array(self.mu, 'mu', (k,))
        self.torsional_friction = (
            np.zeros(k)
            if self.torsional_friction is None
            else _finite_array(self.torsional_friction, 'torsional_friction', (k,))
        )
        check_friction_coefficients(list(self.models), self.mu, self.torsional_friction)
        if self.J is None:
            for name in ('g_ext', 'tau_lower', 'tau_upper'):
                if getattr(self, name) is not None:
                    raise InvalidInputError(f'{name} given without a hand Jacobian J', name)
        else:
            J = np.array(self.J, dtype=float) if not isinstance(self.J, np.ndarray) else self.J
            if J.ndim != 2 or J.shape[0] != m:
                raise InvalidInputError(f'J must have shape ({m}, n), got {J.shape}', self.J)
            self.J = _finite_array(J, 'J', J.shape)
            if not np.all(np.isfinite(self.J)):
                raise InvalidInputError('J must be finite', self.J)
            n = self.J.shape[1]
            self.g_ext = (
                np.zeros(n) if self.g_ext is None else _finite_array(self.g_ext, 'g_ext', (n,))
            )
            if not np.all(np.isfinite(self.g_ext)):
                raise InvalidInputError('g_ext must be finite', self.g_ext)
            self.tau_lower = (
                np.full(n, -np.inf)
                if self.tau_lower is None
                else _finite_array(self.tau_lower, 'tau_lower', (n,))
            )
            self.tau_upper = (
                np.full(n, np.inf)
                if self.tau_upper is None
                else _finite_array(self.tau_upper, 'tau_upper', (n,))
            )
            if np.any(self.tau_lower > self.tau_upper):
                raise InvalidInputError('tau_lower must be <= tau_upper', self.tau_lower)
        minimum = _finite_array(np.broadcast_to(self.min_normal_force, (k,)), 'min_normal_force',
                                (k,))
        if not np.all(np.isfinite(minimum)) or np.any(minimum < 0.0):
            raise InvalidInputError('min_normal_force must be finite and >= 0 [N]', minimum)
        self.min_normal_force = minimum
        if self.max_normal_force is not None:
            maximum = float(self.max_normal_force)
            if not (math.isfinite(maximum) and maximum > 0.0):
                raise InvalidInputError('max_normal_force must be finite and > 0 [N]', maximum)
            if np.any(minimum > maximum):
                raise InvalidInputError('min_normal_force exceeds max_normal_force', minimum)
            self.max_normal_force = maximum
        if self.force_weights is None:
            self.force_weights = np.ones(m)
        else:
            self.force_weights = _finite_array(self.force_weights, 'force_weights', (m,))
            if not np.all(np.isfinite(self.force_weights)) or np.any(self.force_weights <= 0):
                raise InvalidInputError('force_weights must be finite and > 0', self.force_weights)

    @property
    def force_dimension(self) -> int:
        """m, the number of contact force components."""
        return self.G.shape[1]

    @property
    def contact_slices(self) -> list[slice]:
        """Slices of x that hold each contact's force x_i."""
        slices, start = [], 0
        for model in self.models:
            slices.append(slice(start, start + model.force_dimension))
            start += model.force_dimension
        return slices


@dataclass
class GraspForceResult:
    """Outcome of `solve_grasp_forces`; never raised, always returned.

    x: (m,) contact forces [N, N·m], each in its contact frame (least-violating if infeasible);
    tau: (n,) joint efforts J^T x + g_ext [N·m], eq. (1), or None without J;
    wrench: (6,) achieved object wrench G x [N, N·m], object frame;
    feasible: True when x satisfies eq. (1), (2) and the exact cones (3)-(4) within tolerance;
    margins: (k,) exact friction margin of each contact [N] (`contact_models.friction_margin`);
    objective: value of the minimised function at x (see module docstring) [N²] or [N];
    objective_name: 'min_force' or 'max_margin'; solver: QP solver used;
    status: 'optimal', or 'infeasible: ...' / 'solver failed: ...' / 'inaccurate: ...';
    iterations: number of QPs solved; cuts: rays added by refinement;
    solve_time: wall time of the whole call [s];
    wrench_residual: ||G x - F|| [N, N·m]; effort_violation: largest tau limit excess [N·m];
    cone_angles: ray angles [rad] of each contact's polyhedral cone (for warm starts).
    """

    x: np.ndarray
    tau: Optional[np.ndarray]
    wrench: np.ndarray
    feasible: bool
    margins: np.ndarray
    objective: float
    objective_name: str
    solver: str
    status: str
    iterations: int
    cuts: int
    solve_time: float
    wrench_residual: float = 0.0
    effort_violation: float = 0.0
    cone_angles: tuple = field(default_factory=tuple)

    @property
    def margin(self) -> float:
        """Smallest friction margin over the contacts [N]."""
        return float(np.min(self.margins))


# Rays of the first polyhedral cone: a square pyramid, rotated by 45° so its facets face ±x, ±y.
_BASE_ANGLES = np.array([0.25, 0.75, 1.25, 1.75]) * math.pi
# First refinement half-width [rad] and its shrink factor per iteration.
_FIRST_DELTA = math.pi / 8.0
_DELTA_SHRINK = 0.2
# mu is shrunk by this relative amount in the polyhedra so rounding stays inside the cone.
_MU_SHRINK = 1e-10
_ELASTIC_REGULARISATION = 1e-8


class _Layout:
    """Indices of the QP variables and the constant constraint rows of one problem."""

    def __init__(self, problem: GraspForceProblem, objective: str, scale: float):
        self.problem = problem
        self.objective = objective
        self.scale = scale
        self.m = problem.force_dimension
        self.slices = problem.contact_slices
        self.friction_contacts = [
            index for index, model in enumerate(problem.models)
            if model is not ContactModel.FRICTIONLESS
        ]
        mu = problem.mu
        self.mu_inner = mu * (1.0 - _MU_SHRINK)
        # Margin shift of the normal force: x - s t e_3 in the cone <=> d_i(x) >= t.
        with np.errstate(divide='ignore'):
            self.shift = np.where(mu > 0, np.sqrt(1.0 + mu**2) / np.where(mu > 0, mu, 1.0), 1.0)
        self.has_limits = problem.J is not None and bool(
            np.any(np.isfinite(problem.tau_lower)) or np.any(np.isfinite(problem.tau_upper))
        )
        self.n = problem.J.shape[1] if problem.J is not None else 0


def _equality(problem: GraspForceProblem, scale: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Rows of G x = F reduced to the range of G; returns A, b and the out-of-range residual."""
    U, S, Vt = np.linalg.svd(problem.G, full_matrices=False)
    rank = int(np.sum(S > 1e-10 * max(S[0], 1e-300))) if S.size else 0
    F = problem.F / scale
    projected = U[:, :rank].T @ F
    residual = float(np.linalg.norm(F - U[:, :rank] @ projected))
    if rank == 6:
        return problem.G, F, residual
    return S[:rank, None] * Vt[:rank], projected, residual


def _constant_rows(layout: _Layout, n_extra: int, margin_column: Optional[int],
                   slack_columns: Optional[slice]) -> tuple[np.ndarray, np.ndarray]:
    """Inequality rows C z <= d that do not change during refinement (normalised units)."""
    problem, scale = layout.problem, layout.scale
    n_var = layout.m + n_extra
    rows, bounds = [], []
    if layout.has_limits:
        JT = problem.J.T
        upper = (problem.tau_upper - problem.g_ext) / scale
        lower = (problem.tau_lower - problem.g_ext) / scale
        for sign, bound in ((1.0, upper), (-1.0, -lower)):
            finite = np.isfinite(bound)
            block = np.zeros((int(finite.sum()), n_var))
            block[:, : layout.m] = sign * JT[finite]
            if slack_columns is not None:
                block[:, slack_columns] = -np.eye(layout.n)[finite]
            rows.append(block)
            bounds.append(bound[finite])
    for index, model in enumerate(problem.models):
        normal = layout.slices[index].start + model.normal_index
        # Smallest normal force (and f_n >= 0 for frictionless contacts, or >= t).
        row = np.zeros(n_var)
        row[normal] = -1.0
        if margin_column is not None and model is ContactModel.FRICTIONLESS:
            row[margin_column] = 1.0
        rows.append(row[None])
        bounds.append(np.array([-problem.min_normal_force[index] / scale]))
        if problem.max_normal_force is not None:
            row = np.zeros(n_var)
            row[normal] = 1.0
            rows.append(row[None])
            bounds.append(np.array([problem.max_normal_force / scale]))
        if model is ContactModel.SOFT_FINGER:
            gamma = problem.torsional_friction[index]
            torque = layout.slices[index].start + 3
            for sign in (1.0, -1.0):
                row = np.zeros(n_var)
                row[torque] = sign
                row[normal] = -gamma
                if margin_column is not None:
                    row[margin_column] = math.sqrt(2.0) * gamma
                rows.append(row[None])
                bounds.append(np.zeros(1))
    if not rows:
        return np.zeros((0, n_var)), np.zeros(0)
    return np.vstack(rows), np.concatenate(bounds)


def _facets(layout: _Layout, angles: list[np.ndarray]) -> list[np.ndarray]:
    """Outward facet normals a_j (N_i, 3) of each inscribed polyhedral cone, a_j' u_i <= 0."""
    normals = []
    for slot, index in enumerate(layout.friction_contacts):
        theta = angles[slot]
        gap = np.mod(np.roll(theta, -1) - theta, 2.0 * math.pi)
        middle = theta + 0.5 * gap
        normals.append(np.column_stack(
            [np.cos(middle), np.sin(middle), -layout.mu_inner[index] * np.cos(0.5 * gap)]))
    return normals


def _facet_rows(layout: _Layout, normals: list[np.ndarray], n_extra: int,
                margin_column: Optional[int]) -> np.ndarray:
    """Facet rows (C z <= 0) on u_i = (x_1, x_2, x_3 - s_i t) of every friction contact."""
    n_var = layout.m + n_extra
    blocks = []
    for slot, index in enumerate(layout.friction_contacts):
        a = normals[slot]
        block = np.zeros((a.shape[0], n_var))
        start = layout.slices[index].start
        block[:, start: start + 3] = a
        if margin_column is not None:
            block[:, margin_column] = -a[:, 2] * layout.shift[index]
        blocks.append(block)
    if not blocks:
        return np.zeros((0, n_var))
    return np.vstack(blocks)


def _merge_angles(theta: np.ndarray, new: list[float], max_rays: int) -> np.ndarray:
    """Add new ray angles [rad] to a sorted set, skipping near-duplicates (< 1e-7 rad)."""
    merged = theta
    for angle in np.mod(np.asarray(new, dtype=float), 2.0 * math.pi):
        if merged.size >= max_rays:
            break
        distance = np.abs(np.angle(np.exp(1j * (merged - angle))))
        if distance.min() > 1e-7:
            merged = np.sort(np.append(merged, angle))
    return merged


def _solve_qp(P: np.ndarray, q: np.ndarray, C: np.ndarray, d: np.ndarray, A: np.ndarray,
              b: np.ndarray, solver: str, tolerances: SolverTolerances,
              initvals: Optional[np.ndarray]):
    """min ½ z'Pz + q'z, C z <= d, A z = b; returns (z, y, lam, status), z None on failure.

    Duals follow qpsolvers: P z + q + C' lam + A' y = 0, lam >= 0. Never raises.
    """
    try:
        if solver == 'proxsuite':
            return _solve_proxsuite(P, q, C, d, A, b, tolerances, initvals)
        import qpsolvers

        options: dict = {}
        if solver == 'daqp':
            options = {'primal_tol': tolerances.daqp_tol, 'dual_tol': tolerances.daqp_tol}
        elif solver in ('proxqp', 'osqp'):
            options = {'eps_abs': tolerances.eps_abs, 'eps_rel': tolerances.eps_rel}
            if solver == 'osqp':
                options.update(polish=True, max_iter=100000)
        elif solver == 'clarabel':
            options = {'tol_feas': tolerances.eps_abs, 'tol_gap_abs': tolerances.eps_abs,
                       'tol_gap_rel': max(tolerances.eps_rel, 1e-12)}
        elif solver == 'highs':
            options = {'primal_feasibility_tolerance': tolerances.eps_abs,
                       'dual_feasibility_tolerance': tolerances.eps_abs}
        problem = qpsolvers.Problem(P, q, C if C.shape[0] else None, d if d.size else None,
                                    A if A.shape[0] else None, b if b.size else None)
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            solution = qpsolvers.solve_problem(
                problem, solver=solver,
                initvals=initvals if solver == 'daqp' else None, **options,
            )
        if not solution.found or solution.x is None or not np.all(np.isfinite(solution.x)):
            return None, None, None, f'{solver} found no solution (infeasible or failed)'
        y = np.zeros(b.size) if solution.y is None or not b.size else solution.y
        lam = np.zeros(d.size) if solution.z is None or not d.size else solution.z
        return np.asarray(solution.x, dtype=float), y, lam, 'solved'
    except Exception as error:  # a solver must never take the caller down
        return None, None, None, f'{solver} raised {type(error).__name__}: {error}'


def _solve_proxsuite(P, q, C, d, A, b, tolerances, initvals):
    """ProxQP dense used directly, with eps_primal_inf set (qpsolvers cannot pass it)."""
    from proxsuite import proxqp

    qp = proxqp.dense.QP(q.size, A.shape[0], C.shape[0])
    qp.settings.eps_abs = tolerances.eps_abs
    qp.settings.eps_rel = tolerances.eps_rel
    qp.settings.eps_primal_inf = tolerances.eps_primal_inf
    qp.settings.verbose = False
    # User-provided guesses only; WARM_START_WITH_PREVIOUS_RESULT is unsafe in 0.8.0.
    qp.settings.initial_guess = (
        proxqp.InitialGuess.WARM_START if initvals is not None
        else proxqp.InitialGuess.NO_INITIAL_GUESS
    )
    lower = np.full(d.size, -1e20)
    qp.init(P, q, A if A.shape[0] else None, b if b.size else None,
            C if C.shape[0] else None, lower if d.size else None, d if d.size else None)
    if initvals is not None:
        qp.solve(initvals, None, None)
    else:
        qp.solve()
    status = qp.results.info.status
    if status != proxqp.QPSolverOutput.PROXQP_SOLVED:
        return None, None, None, f'proxsuite status {status.name}'
    y = np.array(qp.results.y, dtype=float) if b.size else np.zeros(0)
    # l <= C z <= u with l = -inf: its dual is already the multiplier of C z <= d.
    lam = np.array(qp.results.z, dtype=float) if d.size else np.zeros(0)
    return np.array(qp.results.x, dtype=float), y, lam, 'solved'


def _project_dual_cone(nu: np.ndarray, mu: float) -> np.ndarray:
    """Projection of nu onto the dual cone K* = {mu ||nu_t|| <= nu_n} of eq. (3)'s cone."""
    c = 1.0 / mu
    r = math.hypot(nu[0], nu[1])
    if r <= c * nu[2]:
        return nu.copy()
    alpha = (c * r + nu[2]) / (1.0 + c * c)
    if alpha <= 0.0:
        return np.zeros(3)
    scale = c * alpha / r
    return np.array([nu[0] * scale, nu[1] * scale, alpha])


@dataclass
class _Family:
    """One QP family (main or elastic): fixed P, q, C0, d0, A, b; facets vary."""

    P: np.ndarray
    q: np.ndarray
    C0: np.ndarray
    d0: np.ndarray
    A: np.ndarray
    b: np.ndarray
    n_extra: int
    margin_column: Optional[int]
    P_diagonal: bool


def _cone_points(layout, family, z) -> list[np.ndarray]:
    """u_i = M_i z = (x_1, x_2, x_3 - s_i t) of each friction contact (t = 0 unless margin)."""
    column = family.margin_column
    t = z[column] if column is not None else 0.0
    points = []
    for index in layout.friction_contacts:
        start = layout.slices[index].start
        shift = layout.shift[index] if column is not None else 0.0
        points.append(np.array([z[start], z[start + 1], z[start + 2] - shift * t]))
    return points


def _dual_gap(layout, family, z, y, lam0, nus, points) -> float:
    """f(z) - g(y, lam0, nu): duality gap of z for the EXACT-cone problem (weak duality).

    g is the Lagrangian dual function of the exact problem at multipliers y (equalities),
    lam0 >= 0 (constant rows) and nu_i ∈ K*_i (cones, term -nu_i' M_i z), in closed form since
    P is positive definite: g = L(z) - ½ r' P^-1 r with r the Lagrangian gradient at z.
    """
    P, q = family.P, family.q
    residual = P @ z + q + family.A.T @ y + family.C0.T @ lam0
    lagrangian = 0.5 * z @ P @ z + q @ z + y @ (family.A @ z - family.b) + lam0 @ (
        family.C0 @ z - family.d0)
    column = family.margin_column
    for slot, index in enumerate(layout.friction_contacts):
        nu = nus[slot]
        start = layout.slices[index].start
        residual[start: start + 3] -= nu
        if column is not None:
            residual[column] += layout.shift[index] * nu[2]
        lagrangian -= nu @ points[slot]
    if family.P_diagonal:
        correction = 0.5 * float(residual @ (residual / np.diag(P)))
    else:
        correction = 0.5 * float(residual @ np.linalg.solve(P, residual))
    return float(0.5 * z @ P @ z + q @ z - (lagrangian - correction))


def _polished_gap(layout, family, z, lam0, points, touching, tolerance) -> float:
    """Duality gap with multipliers re-fitted to the exact cone normals (dual polish).

    When a force sits on a polyhedron vertex (a ray on the exact cone) the QP's multipliers
    are not unique and rarely the exact-cone ones. Fitting y, the active constant-row
    multipliers and one multiplier beta_i >= 0 per contact along the exact cone's normal at
    u_i, by least squares on the stationarity condition, recovers them when z is optimal.
    touching: per friction contact, whether its polyhedron constraint is active.
    """
    slack = family.C0 @ z - family.d0
    active = np.flatnonzero((slack >= -tolerance) | (lam0 > 0.0))
    columns = [family.A.T, family.C0[active].T]
    directions = []
    column = family.margin_column
    for slot, index in enumerate(layout.friction_contacts):
        u = points[slot]
        mu = layout.problem.mu[index]
        tangential = math.hypot(u[0], u[1])
        direction = np.zeros(3)
        # Exact multiplier nu = beta (-cos phi, -sin phi, mu) ∈ K* at a boundary point u.
        if touching[slot] and tangential > 0.0:
            direction = np.array([-u[0] / tangential, -u[1] / tangential, mu])
        directions.append(direction)
        block = np.zeros(z.size)
        start = layout.slices[index].start
        block[start: start + 3] = -direction
        if column is not None:
            block[column] = layout.shift[index] * direction[2]
        columns.append(block[:, None])
    basis = np.hstack(columns)
    gradient = family.P @ z + family.q
    solution = np.linalg.lstsq(basis, -gradient, rcond=None)[0]
    n_eq = family.A.shape[0]
    y = solution[:n_eq]
    lam_fit = np.zeros_like(lam0)
    lam_fit[active] = np.maximum(solution[n_eq: n_eq + active.size], 0.0)
    betas = np.maximum(solution[n_eq + active.size:], 0.0)
    nus = [beta * direction for beta, direction in zip(betas, directions, strict=True)]
    return _dual_gap(layout, family, z, y, lam_fit, nus, points)


def _certify(layout, family, normals, z, y, lam, target):
    """Certified duality gap of z for the exact-cone problem, and the rays the duals ask for.

    First the polyhedral multipliers s_i = Σ lam_ij a_ij projected onto the dual cones K*_i;
    if that bound is not within `target`, the dual polish. Returns (gap, [(slot, theta*)])
    with theta* the tangential direction of s_i for each contact whose s_i is not in -K*_i:
    the ray of the exact cone that most improves the objective (column-generation pricing).
    """
    n0 = family.d0.size
    lam0 = lam[:n0]
    points = _cone_points(layout, family, z)
    pricing, nus, touching = [], [], []
    offset = n0
    for slot, index in enumerate(layout.friction_contacts):
        a = normals[slot]
        s = lam[offset: offset + a.shape[0]] @ a
        offset += a.shape[0]
        mu = layout.problem.mu[index]
        nus.append(_project_dual_cone(-s, mu))
        touching.append(bool(np.any(s)))
        if mu * math.hypot(s[0], s[1]) + s[2] > 0.0:
            pricing.append((slot, math.atan2(s[1], s[0])))
    gap = _dual_gap(layout, family, z, y, lam0, nus, points)
    if gap > target and pricing:
        # Fit the exact normals at contacts on a ray (vertex), then at every active contact.
        on_ray = [
            abs(layout.problem.mu[index] * u[2] - math.hypot(u[0], u[1]))
            <= 1e-9 * (abs(u[2]) + 1e-12)
            for index, u in zip(layout.friction_contacts, points, strict=True)
        ]
        for selection in (on_ray, touching):
            if gap > target and any(selection):
                gap = min(gap, _polished_gap(layout, family, z, lam0, points, selection, 1e-9))
    return gap, pricing


def _stage(layout, angles, family, solver, tolerances, initvals):
    """Solve-and-refine loop of one QP family; returns (z, objective, gap, status, qps, rays)."""
    z_best, objective_best, gap_best, status = None, math.inf, math.inf, 'not run'
    qps = rays = 0
    column = family.margin_column
    for _ in range(tolerances.max_iterations):
        normals = _facets(layout, angles)
        facets = _facet_rows(layout, normals, family.n_extra, column)
        C = np.vstack([family.C0, facets])
        d = np.concatenate([family.d0, np.zeros(facets.shape[0])])
        z, y, lam, status = _solve_qp(family.P, family.q, C, d, family.A, family.b, solver,
                                      tolerances, initvals)
        qps += 1
        if z is None:
            if z_best is not None:
                status = f'solved to duality gap {gap_best:.3g} ({status} when refining)'
            return z_best, objective_best, gap_best, status, qps, rays
        objective = float(0.5 * z @ family.P @ z + family.q @ z)
        target = tolerances.gap_rtol * max(abs(objective), tolerances.gap_floor)
        gap, pricing = _certify(layout, family, normals, z, y, lam, target)
        z_best, objective_best, gap_best, initvals = z, objective, gap, z
        if gap <= target:
            return z, objective, gap, 'optimal', qps, rays
        added = 0
        t = z[column] if column is not None else 0.0
        for slot, theta in pricing:
            index = layout.friction_contacts[slot]
            start = layout.slices[index].start
            x3 = z[start + 2] - (layout.shift[index] * t if column is not None else 0.0)
            new = [theta]
            if math.hypot(z[start], z[start + 1]) > 1e-9 * max(abs(x3), 1e-12):
                new.append(math.atan2(z[start + 1], z[start]))
            before = angles[slot].size
            angles[slot] = _merge_angles(angles[slot], new, tolerances.max_rays)
            added += angles[slot].size - before
        rays += added
        if added == 0:
            return z, objective, gap, f'solved to duality gap {gap:.3g} (no ray left)', qps, rays
    return z_best, objective_best, gap_best, f'solved to duality gap {gap_best:.3g} ' \
        '(iteration limit)', qps, rays


def _initial_angles(layout: _Layout, warm_start: Optional[GraspForceResult]) -> list[np.ndarray]:
    count = len(layout.friction_contacts)
    if (
        warm_start is not None
        and len(warm_start.cone_angles) == count
        and all(np.asarray(a).ndim == 1 and np.asarray(a).size >= 3
                for a in warm_start.cone_angles)
    ):
        return [np.sort(np.mod(np.asarray(a, dtype=float), 2 * math.pi))
                for a in warm_start.cone_angles]
    return [_BASE_ANGLES.copy() for _ in range(count)]


def solve_grasp_forces(
    problem: GraspForceProblem,
    objective: str = 'min_force',
    solver: str = DEFAULT_SOLVER,
    tolerances: SolverTolerances = SolverTolerances(),
    warm_start: Optional[GraspForceResult] = None,
    margin_regularisation: float = 1e-3,
) -> GraspForceResult:
    """Solve Problem 1 (feasibility) and Problem 2 (optimisation) of the paper with exact cones.

    Constraints eq. (1) F = G x, tau = J^T x + g_ext; eq. (2) tau^L <= tau <= tau^U;
    eq. (3)-(4) x_i ∈ F_i exactly; plus min_normal_force <= x_i3 (<= max_normal_force).
    objective: 'min_force' minimises Σ w_j x_j² [N²]; 'max_margin' maximises the smallest
    friction margin t [N] (minimises -t + epsilon/(2 f_max)(||x||² + t²),
    epsilon = margin_regularisation, dimensionless). See the module docstring for the method.

    problem: the validated problem; solver: one of SOLVERS; tolerances: explicit tolerances;
    warm_start: a previous result of a similar problem (same contacts) to start from.
    Returns a GraspForceResult; infeasible problems and solver failures are reported in it,
    never raised. Raises InvalidInputError for a bad objective, solver or regulariser.
    """
    start_time = time.perf_counter()
    if not isinstance(problem, GraspForceProblem):
        raise InvalidInputError('problem must be a GraspForceProblem', problem)
    if objective not in OBJECTIVES:
        raise InvalidInputError(f'objective must be one of {OBJECTIVES}, got {objective!r}',
                                objective)
    if solver not in SOLVERS:
        raise InvalidInputError(f'solver must be one of {SOLVERS}, got {solver!r}', solver)
    if objective == 'max_margin':
        if problem.max_normal_force is None:
            raise InvalidInputError("objective 'max_margin' needs max_normal_force [N]", problem)
        if not (math.isfinite(margin_regularisation) and margin_regularisation > 0):
            raise InvalidInputError('margin_regularisation must be finite and > 0',
                                    margin_regularisation)

    scale = _force_scale(problem)
    layout = _Layout(problem, objective, scale)
    A_eq, b_eq, range_residual = _equality(problem, scale)
    m = layout.m
    angles = _initial_angles(layout, warm_start)
    total_qps = total_rays = 0
    initvals = None
    if warm_start is not None and warm_start.x.shape == (m,) and warm_start.objective_name == (
            objective):
        initvals = warm_start.x / scale
        if objective == 'max_margin':
            initvals = np.append(initvals, warm_start.margin / scale)

    # QP variables z = x / scale (and t / scale for 'max_margin'); objectives in those units.
    weights = problem.force_weights
    if objective == 'min_force':
        margin_column = None
        n_extra = 0
        P = np.diag(2.0 * weights)
        q = np.zeros(m)
    else:
        margin_column = m
        n_extra = 1
        regulariser = margin_regularisation / (problem.max_normal_force / scale)
        P = regulariser * np.eye(m + 1)
        q = np.zeros(m + 1)
        q[m] = -1.0

    C0, d0 = _constant_rows(layout, n_extra, margin_column, None)
    A_main = np.hstack([A_eq, np.zeros((A_eq.shape[0], n_extra))])
    main = _Family(P, q, C0, d0, A_main, b_eq, n_extra, margin_column, P_diagonal=True)

    z, value, status = None, math.inf, 'infeasible'
    if range_residual <= tolerances.feasibility_rtol:
        z, value, _, status, qps, rays = _stage(layout, angles, main, solver, tolerances,
                                                initvals)
        total_qps += qps
        total_rays += rays
    elastic_x = None
    if z is None:
        # Always-feasible elastic problem: least wrench residual and effort-limit excess; its
        # rays seed one more attempt at the original problem.
        elastic_x, elastic_status, qps, rays = _solve_elastic(layout, angles, solver,
                                                              tolerances)
        total_qps += qps
        total_rays += rays
        if elastic_x is None:
            return _result(problem, layout, np.zeros(m), None, math.nan, objective, solver,
                           f'solver failed: {elastic_status}', total_qps, total_rays, angles,
                           start_time, feasible_claim=False)
        if range_residual <= tolerances.feasibility_rtol:
            z, value, _, status, qps, rays = _stage(layout, angles, main, solver, tolerances,
                                                    None)
            total_qps += qps
            total_rays += rays
    if z is None:
        return _result(problem, layout, elastic_x * scale, None, math.nan, objective, solver,
                       'infeasible', total_qps, total_rays, angles, start_time,
                       feasible_claim=False)
    x = z[:m] * scale
    claim = True
    if objective == 'min_force':
        value *= scale**2
    else:
        value *= scale
        claim = bool(z[m] >= 0.0)
        if not claim:
            status = 'infeasible'
    return _result(problem, layout, x, z[m] * scale if objective == 'max_margin' else None,
                   value, objective, solver, status, total_qps, total_rays, angles,
                   start_time, feasible_claim=claim)


def _force_scale(problem: GraspForceProblem) -> float:
    """A force scale [N] that normalises the QP to O(1) numbers."""
    candidates = [np.max(np.abs(problem.F)), np.max(problem.min_normal_force)]
    if problem.max_normal_force is not None:
        candidates.append(problem.max_normal_force)
    if problem.J is not None:
        candidates.append(np.max(np.abs(problem.g_ext), initial=0.0))
        for bound in (problem.tau_lower, problem.tau_upper):
            finite = bound[np.isfinite(bound)]
            candidates.append(np.max(np.abs(finite), initial=0.0))
    scale = float(max(candidates))
    return scale if scale > 1e-9 else 1.0


def _solve_elastic(layout, angles, solver, tolerances):
    """Least ||G x - F||² + ||v||² with x in the polyhedral cones, tau within limits ± v."""
    problem, scale, m = layout.problem, layout.scale, layout.m
    n_slack = layout.n if layout.has_limits else 0
    G = problem.G
    F = problem.F / scale
    P = np.zeros((m + n_slack, m + n_slack))
    P[:m, :m] = 2.0 * (G.T @ G) + 2.0 * _ELASTIC_REGULARISATION * np.eye(m)
    P[m:, m:] = 2.0 * np.eye(n_slack)
    q = np.zeros(m + n_slack)
    q[:m] = -2.0 * G.T @ F
    slacks = slice(m, m + n_slack) if n_slack else None
    C0, d0 = _constant_rows(layout, n_slack, None, slacks)
    family = _Family(P, q, C0, d0, np.zeros((0, m + n_slack)), np.zeros(0), n_slack, None,
                     P_diagonal=False)
    z, _, _, status, qps, rays = _stage(layout, angles, family, solver, tolerances, None)
    return (None if z is None else z[:m]), status, qps, rays


def _result(problem, layout, x, margin_variable, value, objective, solver, status, qps, rays,
            angles, start_time, feasible_claim) -> GraspForceResult:
    """Evaluate x exactly (cones, eq. (1), eq. (2)) and package the result."""
    wrench = problem.G @ x
    residual = float(np.linalg.norm(wrench - problem.F))
    tau = None
    violation = 0.0
    if problem.J is not None:
        tau = problem.J.T @ x + problem.g_ext
        excess = np.concatenate([tau - problem.tau_upper, problem.tau_lower - tau])
        violation = float(max(np.max(excess[np.isfinite(excess)], initial=0.0), 0.0))
    margins = np.array([
        friction_margin(model, x[piece], problem.mu[index], problem.torsional_friction[index])
        for index, (model, piece) in enumerate(zip(problem.models, layout.slices, strict=True))
    ])
    tolerances_scale = layout.scale
    feasible = feasible_claim
    if feasible:
        problems = []
        for index, piece in enumerate(layout.slices):
            size = float(np.linalg.norm(x[piece]))
            if margins[index] < -1e-9 * max(size, 1e-12):
                problems.append(f'contact {index} outside its friction cone by '
                                f'{-margins[index]:.3g} N')
        if residual > 1e-7 * tolerances_scale:
            problems.append(f'wrench residual {residual:.3g}')
        if violation > 1e-7 * tolerances_scale:
            problems.append(f'effort limits exceeded by {violation:.3g} N·m')
        if problems:
            feasible = False
            status = 'inaccurate: ' + '; '.join(problems)
    elif status == 'infeasible':
        reasons = []
        if residual > 1e-7 * tolerances_scale:
            reasons.append(f'best wrench residual ||G x - F|| = {residual:.4g}')
        if violation > 1e-7 * tolerances_scale:
            reasons.append(f'effort limits exceeded by {violation:.4g} N·m')
        if np.min(margins) < 0.0 and not reasons:
            reasons.append(f'friction cones violated (best margin {np.min(margins):.4g} N)')
        if margin_variable is not None and margin_variable < 0 and not reasons:
            reasons.append(f'friction cones violated (best margin {margin_variable:.4g} N)')
        status = 'infeasible: ' + ('; '.join(reasons) if reasons else
                                   'no force within the cones, effort and normal-force limits')
    return GraspForceResult(
        x=x, tau=tau, wrench=wrench, feasible=bool(feasible), margins=margins,
        objective=float(value), objective_name=objective, solver=solver, status=status,
        iterations=qps, cuts=rays, solve_time=time.perf_counter() - start_time,
        wrench_residual=residual, effort_violation=violation,
        cone_angles=tuple(a.copy() for a in angles),
    )
