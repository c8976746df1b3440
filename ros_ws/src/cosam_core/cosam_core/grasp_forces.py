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
feasible for eq. (3) (up to rounding, guarded by shrinking mu by 1e-10 relative, 1e-7 for
iterative solvers, which meet constraints only to eps_abs): there is no
repair step that could break F = G x or the effort limits.

Refinement is driven and stopped by the duals (column generation with a certificate). After
each QP the facet multipliers of contact i, s_i = Σ_j lam_ij a_ij, are projected onto the dual
cone K*_i; with the QP's other multipliers they are multipliers of the EXACT second-order-cone
problem, and the Lagrangian dual function there (closed form, P is positive definite) is a
lower bound of the exact optimum (weak duality). The QP objective minus that bound is a
certified duality gap; refinement stops when it is below ``gap_rtol`` × |objective|, so the
returned objective is within gap_rtol (5e-5) of the exact optimum. When the force sits on a
ray the QP's multipliers are not unique; a "dual polish" refits them along the exact cone
normals by least squares, which certifies such vertex optima at once. Otherwise, each contact
whose s_i is not in -K*_i gets the ray theta* = atan2(s_i2, s_i1) (the exact-cone ray that most
improves the objective: the pricing step), its force's own direction phi, and the ray midway
between them (phi and theta* bracket the optimum's direction). Typically 3-5 QPs cold, 1-2
warm.

This beats the alternatives for our sizes: an outer (tangent-plane) approximation converges as
fast but returns forces slightly outside the cone, and repairing them moves G x; a conic solver
(Clarabel) is exact but about 10× slower per solve than a dense active-set QP (DAQP) on 9-12
variables. Warm start is structural and therefore always safe: rays around the previous
result's force directions seed the polyhedra (any ray set is a valid inner approximation, so a
stale warm start can cost iterations but never correctness), the previous problem structure
(constant rows, QP matrices, DAQP's matrix templates) is reused when the read-only problem
arrays are the same objects, its contact part (cone data, normal-force and torsion rows)
when a new problem has new G, J, g_ext but equal contact data (the controller's case), and
DAQP also gets the previous forces as a primal start.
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

import bisect
from collections.abc import Sequence
import ctypes
from dataclasses import dataclass, field
import math
import time
from typing import Optional
import warnings

import daqp
import numpy as np
import qpsolvers

from cosam_core.contact_models import (
    ContactModel,
    check_friction_coefficients,
    cone_margin,
    friction_margin,
)
from cosam_core.exceptions import InvalidInputError

OBJECTIVES = ('min_force', 'max_margin')
# Solvers reached through qpsolvers, plus 'proxsuite' (proxsuite.proxqp.dense used directly).
QPSOLVERS_SOLVERS = ('daqp', 'quadprog', 'proxqp', 'osqp', 'clarabel', 'highs')
SOLVERS = QPSOLVERS_SOLVERS + ('proxsuite', 'daqp-direct')
# Fastest solver that was always right in benchmarks/bench_grasp_forces.py (docs/benchmarks.md):
# DAQP through its own API; 'daqp' (through qpsolvers) gives the same answers ~20 µs slower.
DEFAULT_SOLVER = 'daqp-direct'
# Solvers with exact (active-set) constraint satisfaction; the others get eps_abs.
ACTIVE_SET_SOLVERS = ('daqp', 'daqp-direct', 'quadprog')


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
    max_iterations: most QPs per refinement stage; max_rays: most rays per contact cone;
    max_solver_iterations: iteration cap of the iterative solvers (proxsuite, proxqp, osqp).
    """

    eps_abs: float = 1e-10
    eps_rel: float = 0.0
    eps_primal_inf: float = 1e-9
    daqp_tol: float = 1e-12
    gap_rtol: float = 5e-5
    gap_floor: float = 1e-9
    feasibility_rtol: float = 1e-7
    cone_rtol: float = 1e-9
    max_iterations: int = 40
    max_rays: int = 96
    max_solver_iterations: int = 1000


def _finite_array(
    value: object, name: str, shape: tuple[int, ...], allow_inf: bool = False
) -> np.ndarray:
    """A read-only float copy of value (or value itself if it already is one), NaN-free.

    Unless allow_inf, also finite (an InvalidInputError names NaN or an infinite entry).
    """
    if not (
        isinstance(value, np.ndarray) and value.dtype == np.float64 and not value.flags.writeable
    ):
        try:
            value = np.array(value, dtype=float)
        except (TypeError, ValueError) as error:
            raise InvalidInputError(f'{name} must be a numeric array: {error}', value) from None
        value.setflags(write=False)
    if value.shape != shape:
        raise InvalidInputError(f'{name} must have shape {shape}, got {value.shape}', value)
    # A finite sum means every entry is finite (one reduction); otherwise look closer.
    if not math.isfinite(float(np.add.reduce(value, axis=None))):
        if np.isnan(value).any():
            raise InvalidInputError(f'{name} contains NaN', value)
        if not allow_inf and not np.isfinite(value).all():
            raise InvalidInputError(f'{name} must be finite', value)
    return value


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
        models = self.models
        if not (
            isinstance(models, tuple) and all(type(model) is ContactModel for model in models)
        ):
            models = tuple(ContactModel.from_name(model) for model in models)
        self.models = models
        k = len(models)
        if k == 0:
            raise InvalidInputError('a grasp needs at least one contact', self.models)
        m = sum(model.force_dimension for model in models)
        self.F = _finite_array(self.F, 'F', (6,))
        self.G = _finite_array(self.G, 'G', (6, m))
        self.mu = _finite_array(self.mu, 'mu', (k,), True)
        self.torsional_friction = (
            np.zeros(k)
            if self.torsional_friction is None
            else _finite_array(self.torsional_friction, 'torsional_friction', (k,), True)
        )
        check_friction_coefficients(list(models), self.mu, self.torsional_friction)
        if self.J is None:
            for name in ('g_ext', 'tau_lower', 'tau_upper'):
                if getattr(self, name) is not None:
                    raise InvalidInputError(f'{name} given without a hand Jacobian J', name)
        else:
            J = np.array(self.J, dtype=float) if not isinstance(self.J, np.ndarray) else self.J
            if J.ndim != 2 or J.shape[0] != m:
                raise InvalidInputError(f'J must have shape ({m}, n), got {J.shape}', self.J)
            self.J = _finite_array(J, 'J', J.shape)
            n = self.J.shape[1]
            self.g_ext = (
                np.zeros(n) if self.g_ext is None else _finite_array(self.g_ext, 'g_ext', (n,))
            )
            self.tau_lower = (
                np.full(n, -np.inf)
                if self.tau_lower is None
                else _finite_array(self.tau_lower, 'tau_lower', (n,), True)
            )
            self.tau_upper = (
                np.full(n, np.inf)
                if self.tau_upper is None
                else _finite_array(self.tau_upper, 'tau_upper', (n,), True)
            )
            if (self.tau_lower > self.tau_upper).any():
                raise InvalidInputError('tau_lower must be <= tau_upper', self.tau_lower)
        minimum = self.min_normal_force
        if isinstance(minimum, (float, int)) and not isinstance(minimum, bool):
            minimum = np.full(k, float(minimum))
        elif not (isinstance(minimum, np.ndarray) and minimum.shape == (k,)):
            try:
                minimum = np.broadcast_to(np.asarray(minimum, dtype=float), (k,)).copy()
            except (TypeError, ValueError) as error:
                raise InvalidInputError(
                    f'min_normal_force must be a scalar or ({k},) [N]: {error}', minimum
                ) from None
        minimum = _finite_array(minimum, 'min_normal_force', (k,), True)
        if not np.isfinite(minimum).all() or (minimum < 0.0).any():
            raise InvalidInputError('min_normal_force must be finite and >= 0 [N]', minimum)
        self.min_normal_force = minimum
        if self.max_normal_force is not None:
            maximum = float(self.max_normal_force)
            if not (math.isfinite(maximum) and maximum > 0.0):
                raise InvalidInputError('max_normal_force must be finite and > 0 [N]', maximum)
            if (minimum > maximum).any():
                raise InvalidInputError('min_normal_force exceeds max_normal_force', minimum)
            self.max_normal_force = maximum
        if self.force_weights is None:
            self.force_weights = np.ones(m)
        else:
            self.force_weights = _finite_array(self.force_weights, 'force_weights', (m,), True)
            weights = self.force_weights
            if not np.isfinite(weights).all() or (weights <= 0).any():
                raise InvalidInputError('force_weights must be finite and > 0', weights)

        for name in (
            'F',
            'G',
            'mu',
            'torsional_friction',
            'J',
            'g_ext',
            'tau_lower',
            'tau_upper',
            'min_normal_force',
            'force_weights',
        ):
            value = getattr(self, name)
            if isinstance(value, np.ndarray) and value.flags.writeable:
                value.setflags(write=False)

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
    cone_angles: ray angles [rad] kept per friction contact for a warm start (property).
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
    _structure: object = field(default=None, repr=False, compare=False)
    # Per friction contact: (sorted ray angles [rad], facet normals for mu = 1), for warm starts.
    _rays: tuple = field(default=(), repr=False, compare=False)

    @property
    def cone_angles(self) -> tuple:
        """Ray angles [rad] of each friction contact's polyhedral cone kept for warm starts."""
        return tuple(np.array(angles) for angles, _ in self._rays)

    @property
    def margin(self) -> float:
        """Smallest friction margin over the contacts [N]."""
        return float(np.min(self.margins))


# Rays of the first polyhedral cone: an octagonal pyramid with facets facing ±x, ±y (8 rays
# save about half a QP per cold solve over 4 in the benchmark).
_BASE_ANGLES = (np.arange(8) + 0.5) * (math.pi / 4.0)
# mu is shrunk by this relative amount in the polyhedra so rounding stays inside the cone.
# Iterative solvers meet constraints only to eps_abs, so their polyhedra keep a wider berth.
_MU_SHRINK = {'active_set': 1e-10, 'iterative': 1e-7}
# Tikhonov weight on x in the elastic problem (keeps its QP strictly convex).
_ELASTIC_REGULARISATION = 1e-8
# Rays closer than this [rad] to an existing one are not added.
_RAY_RESOLUTION = 1e-7
_TWO_PI = 2.0 * math.pi


class _Workspace:
    """Per-solve constants: scaling, the friction contacts and their cone parameters."""

    def __init__(self, problem: GraspForceProblem, scale: float, mu_shrink: float):
        self.problem = problem
        self.scale = scale
        self.m = problem.force_dimension
        self.slices = problem.contact_slices
        friction = [
            i for i, model in enumerate(problem.models) if model is not ContactModel.FRICTIONLESS
        ]
        self.friction_contacts = friction
        self.cone_start = [self.slices[i].start for i in friction]
        self.cone_mu = [float(problem.mu[i]) for i in friction]
        self.cone_mu_inner = [mu * (1.0 - mu_shrink) for mu in self.cone_mu]
        # Margin shift of the normal force: x - s t e_3 in the cone <=> d_i(x) >= t.
        self.cone_shift = [math.sqrt(1.0 + mu * mu) / mu for mu in self.cone_mu]
        self.has_limits = _has_limits(problem)
        self.n = problem.J.shape[1] if problem.J is not None else 0


@dataclass
class _Family:
    """One QP family (main or elastic): fixed P, q, C0 z <= d0, A z = b; facets vary.

    P_inverse_diagonal is set when P is diagonal (then P_inverse is unused).
    """

    P: np.ndarray
    q: np.ndarray
    C0: np.ndarray
    d0: np.ndarray
    A: np.ndarray
    b: np.ndarray
    margin_column: Optional[int]
    P_inverse: Optional[np.ndarray] = None
    P_inverse_diagonal: Optional[np.ndarray] = None
    P_diagonal: Optional[np.ndarray] = None
    # Added to ½ z'Pz + q'z so the objective is the true one (the elastic residual is >= 0).
    constant: float = 0.0
    # Absolute gap accepted near a zero objective; None: tolerances.gap_floor.
    gap_floor: Optional[float] = None
    # DAQP constraint matrices [C0; facets; A] with zero facet rows, by facet count.
    daqp_templates: dict = field(default_factory=dict)

    def daqp_rows(self, n_facets: int) -> tuple:
        """(rows, upper, lower, sense) of DAQP's l <= rows z <= u with zero facet rows."""
        template = self.daqp_templates.get(n_facets)
        if template is None:
            n0, n_eq = self.d0.size, self.b.size
            n_in = n0 + n_facets
            rows = np.zeros((n_in + n_eq, self.q.size))
            rows[:n0] = self.C0
            rows[n_in:] = self.A
            sense = np.zeros(n_in + n_eq, dtype=ctypes.c_int)
            sense[n_in:] = 5  # equality rows
            template = self.daqp_templates[n_facets] = (rows, sense, n_in)
        rows, sense, n_in = template
        upper = np.concatenate([self.d0, np.zeros(n_facets), self.b])
        lower = upper.copy()
        lower[:n_in] = -1e30
        return rows.copy(), upper, lower, sense, n_in

    def inverse_quadratic(self, r: np.ndarray) -> float:
        """r' P^-1 r."""
        if self.P_inverse_diagonal is not None:
            return float(r @ (r * self.P_inverse_diagonal))
        return float(r @ self.P_inverse @ r)


def _equality(problem: GraspForceProblem, scale: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Rows of G x = F reduced to the range of G; returns A, b and the out-of-range residual."""
    U, S, Vt = np.linalg.svd(problem.G, full_matrices=False)
    rank = int(np.sum(S > 1e-10 * max(S[0], 1e-300))) if S.size else 0
    F = problem.F / scale
    projected = U[:, :rank].T @ F
    residual = float(np.linalg.norm(F - U[:, :rank] @ projected))
    return S[:rank, None] * Vt[:rank], projected, residual


def _constant_rows(
    work: _Workspace, n_var: int, margin_column: Optional[int], slack_columns: Optional[slice]
) -> tuple[np.ndarray, np.ndarray]:
    """Inequality rows C0 z <= d0 that do not change during refinement (d0 in [N], [N·m]).

    Effort limits eq. (2) (minus slacks v in the elastic problem), normal force bounds,
    frictionless f_n >= 0 (>= t for 'max_margin') and the soft-finger torsion wedge.
    """
    limits, limit_bounds = _limit_rows(work, n_var, slack_columns)
    contacts, contact_bounds = _contact_rows(work, n_var, margin_column)
    return np.concatenate([limits, contacts]), np.concatenate([limit_bounds, contact_bounds])


def _limit_rows(
    work: _Workspace, n_var: int, slack_columns: Optional[slice]
) -> tuple[np.ndarray, np.ndarray]:
    """Effort-limit rows of eq. (2), J' x <= tau^U - g_ext and -J' x <= g_ext - tau^L [N·m]
    (finite limits only; minus the slacks v in the elastic problem)."""
    problem, m = work.problem, work.m
    if not work.has_limits:
        return np.zeros((0, n_var)), np.zeros(0)
    JT = problem.J.T
    upper = problem.tau_upper - problem.g_ext
    lower = problem.tau_lower - problem.g_ext
    if n_var == m and slack_columns is None and math.isfinite(float(np.add.reduce(upper - lower))):
        # Every limit finite (the common case): the rows are J' and -J'.
        return np.concatenate([JT, -JT]), np.concatenate([upper, -lower])
    blocks, bounds = [], []
    for sign, bound in ((1.0, upper), (-1.0, -lower)):
        finite = np.isfinite(bound)
        every = bool(finite.all())
        block = np.zeros((bound.size if every else int(finite.sum()), n_var))
        block[:, :m] = sign * (JT if every else JT[finite])
        if slack_columns is not None:
            block[:, slack_columns] = -(np.eye(work.n) if every else np.eye(work.n)[finite])
        blocks.append(block)
        bounds.append(bound if every else bound[finite])
    return np.concatenate(blocks), np.concatenate(bounds)


def _contact_rows(
    work: _Workspace, n_var: int, margin_column: Optional[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Per-contact rows: normal force bounds, frictionless f_n >= 0 (>= t), torsion wedge."""
    problem = work.problem
    entries, bounds = [], []  # (row, column, value) of the per-contact rows, and their bounds
    for index, model in enumerate(problem.models):
        normal = work.slices[index].start + model.normal_index
        row = len(bounds)
        entries.append((row, normal, -1.0))
        if margin_column is not None and model is ContactModel.FRICTIONLESS:
            entries.append((row, margin_column, 1.0))
        bounds.append(-float(problem.min_normal_force[index]))
        if problem.max_normal_force is not None:
            entries.append((len(bounds), normal, 1.0))
            bounds.append(problem.max_normal_force)
        if model is ContactModel.SOFT_FINGER:
            gamma = float(problem.torsional_friction[index])
            for sign in (1.0, -1.0):
                row = len(bounds)
                entries += [(row, work.slices[index].start + 3, sign), (row, normal, -gamma)]
                if margin_column is not None:
                    entries.append((row, margin_column, math.sqrt(2.0) * gamma))
                bounds.append(0.0)
    C = np.zeros((len(bounds), n_var))
    for entry_row, column, value in entries:
        C[entry_row, column] = value
    return C, np.array(bounds, dtype=float)


def _facet_normal(theta_a: float, theta_b: float, mu_inner: float) -> list[float]:
    """Outward normal a of the facet between rays theta_a < theta_b (gap < π), a' u <= 0.

    The facet is cos(mid) x_1 + sin(mid) x_2 <= mu cos(gap / 2) x_3: it contains both rays,
    which lie on the exact cone, so the polyhedral cone is inscribed in it.
    """
    half_gap = 0.5 * (theta_b - theta_a)
    middle = theta_a + half_gap
    return [math.cos(middle), math.sin(middle), -mu_inner * math.cos(half_gap)]


def _facet_normals(theta: list[float], mu_inner: float) -> list[list[float]]:
    """Facet normals of the cone spanned by rays at sorted angles theta [rad] in [0, 2π)."""
    following = theta[1:] + [theta[0] + _TWO_PI]
    return [_facet_normal(a, b, mu_inner) for a, b in zip(theta, following, strict=True)]


_BASE_ANGLE_LIST = tuple(_BASE_ANGLES.tolist())
_BASE_UNIT_NORMALS = np.array(_facet_normals(list(_BASE_ANGLE_LIST), 1.0))


# Warm-start ray template [rad], relative to the last force direction, sorted in [0, 2π);
# the facet normals of the template for mu = 1, and the cyclic orders starting at each ray.
_WARM_RAYS = (
    0.0,
    0.01,
    0.05,
    0.5 * math.pi,
    math.pi,
    1.5 * math.pi,
    _TWO_PI - 0.05,
    _TWO_PI - 0.01,
)
_WARM_UNIT_NORMALS = np.array(_facet_normals(list(_WARM_RAYS), 1.0))
_WARM_ORDERS = [np.roll(np.arange(len(_WARM_RAYS)), -first) for first in range(len(_WARM_RAYS))]
# Facet normals of the template turned by phi for friction coefficient mu, flattened:
# (cos phi, sin phi, mu) @ _WARM_BASIS.
_WARM_BASIS = np.zeros((3, len(_WARM_RAYS), 3))
_WARM_BASIS[0, :, 0] = _WARM_UNIT_NORMALS[:, 0]
_WARM_BASIS[0, :, 1] = _WARM_UNIT_NORMALS[:, 1]
_WARM_BASIS[1, :, 0] = -_WARM_UNIT_NORMALS[:, 1]
_WARM_BASIS[1, :, 1] = _WARM_UNIT_NORMALS[:, 0]
_WARM_BASIS[2, :, 2] = _WARM_UNIT_NORMALS[:, 2]
_WARM_BASIS = _WARM_BASIS.reshape(3, -1)


def _angle_distance(a: float, b: float) -> float:
    return abs((a - b + math.pi) % _TWO_PI - math.pi)


class _Cones:
    """The polyhedral inner approximations of every friction cone, refined in place.

    angles[slot]: sorted ray angles [rad] in [0, 2π); normals[slot][j]: the facet between
    rays j and j + 1 (cyclically). Plain lists: a few rays per contact, updated one at a time.
    """

    def __init__(self, work: _Workspace, rays: object, max_rays: int):
        """rays: a previous solve's _RaySeed, per contact (angles, facet normals for mu = 1),
        or None for the base pyramid."""
        self.work = work
        self.max_rays = max_rays
        k = len(work.cone_start)
        # Force directions [rad] of a warm seed whose sorted angles are not made yet.
        self.phis = [None] * k
        if isinstance(rays, _RaySeed) and None not in rays.phis:
            # The warm template rotated to every contact's force direction at once (rows in
            # template order, starting at phi; `add` sorts them when a contact is refined).
            # Facet normals are linear in (cos phi, sin phi, mu): one product for all.
            factors = np.array(
                [
                    (math.cos(phi), math.sin(phi), mu)
                    for phi, mu in zip(rays.phis, work.cone_mu_inner, strict=True)
                ]
            )
            normals = (factors @ _WARM_BASIS).reshape(k, len(_WARM_RAYS), 3)
            self.arrays = list(normals)
            self.angles = [None] * k
            self.phis = list(rays.phis)
        else:
            if rays is None:
                rays = [(_BASE_ANGLE_LIST, _BASE_UNIT_NORMALS)] * k
            self.angles = [list(angles) for angles, _ in rays]
            self.arrays = []
            for (_, unit), mu in zip(rays, work.cone_mu_inner, strict=True):
                normals = unit.copy()
                normals[:, 2] *= mu
                self.arrays.append(normals)
        self.normals = [None] * len(self.arrays)  # list forms, made when a contact is refined

    def add(self, slot: int, new: list[float]) -> int:
        """Add rays [rad] to one contact's cone, skipping near-duplicates; returns the count."""
        if self.normals[slot] is None:
            if self.angles[slot] is None:
                # A warm seed: sort its rays (the template is cyclically sorted from phi).
                phi = self.phis[slot]
                angles = [(angle + phi) % _TWO_PI for angle in _WARM_RAYS]
                first = angles.index(min(angles))
                self.angles[slot] = angles[first:] + angles[:first]
                self.arrays[slot] = self.arrays[slot][_WARM_ORDERS[first]]
            self.normals[slot] = self.arrays[slot].tolist()
        theta, normals = self.angles[slot], self.normals[slot]
        mu_inner = self.work.cone_mu_inner[slot]
        added = 0
        for angle in new:
            if len(theta) >= self.max_rays:
                break
            angle %= _TWO_PI
            position = bisect.bisect(theta, angle)
            before, after = theta[position - 1], theta[position % len(theta)]
            if min(_angle_distance(angle, before), _angle_distance(angle, after)) <= (
                _RAY_RESOLUTION
            ):
                continue
            # The new ray splits the facet between its neighbours into two.
            if position == len(theta):
                after += _TWO_PI
            if position == 0:
                before -= _TWO_PI
            theta.insert(position, angle)
            facet = (position - 1) % (len(theta) - 1)
            normals[facet : facet + 1] = [
                _facet_normal(before, angle, mu_inner),
                _facet_normal(angle, after, mu_inner),
            ]
            if position == 0:
                # The wrapped facet was the last one; keep facet j between rays j and j + 1.
                normals.insert(0, normals.pop())
            added += 1
        if added:
            self.arrays[slot] = np.array(normals)
        return added

    def count(self) -> int:
        return sum(a.shape[0] for a in self.arrays)

    def fill(self, C: np.ndarray, first_row: int, margin_column: Optional[int]) -> None:
        """Write the facet rows (C z <= 0) on u_i = (x_1, x_2, x_3 - s_i t) into C."""
        row = first_row
        for slot, a in enumerate(self.arrays):
            start = self.work.cone_start[slot]
            end = row + a.shape[0]
            C[row:end, start : start + 3] = a
            if margin_column is not None:
                C[row:end, margin_column] = -self.work.cone_shift[slot] * a[:, 2]
            row = end


def _solve_qp(
    P: np.ndarray,
    q: np.ndarray,
    C: np.ndarray,
    d: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    solver: str,
    tolerances: SolverTolerances,
    initvals: Optional[np.ndarray],
):
    """min ½ z'Pz + q'z, C z <= d, A z = b; returns (z, y, lam, status), z None on failure.

    Duals follow qpsolvers: P z + q + C' lam + A' y = 0, lam >= 0. Never raises.
    """
    try:
        if solver == 'proxsuite':
            return _solve_proxsuite(P, q, C, d, A, b, tolerances, initvals)
        if solver == 'daqp-direct':
            return _solve_daqp(P, q, C, d, A, b, tolerances, initvals)

        options: dict = {}
        if solver == 'daqp':
            options = {'primal_tol': tolerances.daqp_tol, 'dual_tol': tolerances.daqp_tol}
        elif solver in ('proxqp', 'osqp'):
            options = {
                'eps_abs': tolerances.eps_abs,
                'eps_rel': tolerances.eps_rel,
                'max_iter': tolerances.max_solver_iterations,
            }
            if solver == 'osqp':
                options.update(polish=True, max_iter=100 * tolerances.max_solver_iterations)
        elif solver == 'clarabel':
            options = {
                'tol_feas': tolerances.eps_abs,
                'tol_gap_abs': tolerances.eps_abs,
                'tol_gap_rel': max(tolerances.eps_rel, 1e-12),
            }
        elif solver == 'highs':
            options = {
                'primal_feasibility_tolerance': tolerances.eps_abs,
                'dual_feasibility_tolerance': tolerances.eps_abs,
            }
        problem = qpsolvers.Problem(
            P,
            q,
            C if C.shape[0] else None,
            d if d.size else None,
            A if A.shape[0] else None,
            b if b.size else None,
        )
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            solution = qpsolvers.solve_problem(
                problem,
                solver=solver,
                initvals=initvals if solver == 'daqp' else None,
                **options,
            )
        if not solution.found or solution.x is None or not np.isfinite(solution.x).all():
            return None, None, None, f'{solver} found no solution (infeasible or failed)'
        y = np.zeros(b.size) if solution.y is None or not b.size else solution.y
        lam = np.zeros(d.size) if solution.z is None or not d.size else solution.z
        return np.asarray(solution.x, dtype=float), y, lam, 'solved'
    except Exception as error:  # a solver must never take the caller down
        return None, None, None, f'{solver} raised {type(error).__name__}: {error}'


def _solve_daqp(P, q, C, d, A, b, tolerances, initvals):
    """DAQP through its own API: the call qpsolvers makes, without its problem checks."""
    n_in, n_eq = d.size, b.size
    rows = np.empty((n_in + n_eq, q.size))
    rows[:n_in] = C
    rows[n_in:] = A
    upper = np.concatenate([d, b])
    lower = np.concatenate([np.full(n_in, -1e30), b])
    sense = np.zeros(n_in + n_eq, dtype=ctypes.c_int)
    sense[n_in:] = 5  # equality rows
    return _solve_daqp_rows(P, q, rows, upper, lower, sense, n_in, tolerances, initvals)


def _solve_daqp_rows(P, q, rows, upper, lower, sense, n_in, tolerances, initvals):
    """DAQP on lower <= rows z <= upper, rows n_in: equalities (sense 5); as _solve_qp.

    Never raises.
    """
    try:
        x, _, exitflag, info = daqp.solve(
            P,
            q,
            rows,
            upper,
            lower,
            sense,
            primal_start=initvals,
            primal_tol=tolerances.daqp_tol,
            dual_tol=tolerances.daqp_tol,
        )
    except Exception as error:  # a solver must never take the caller down
        return None, None, None, f'daqp raised {type(error).__name__}: {error}'
    if exitflag <= 0 or not np.isfinite(x).all():
        return None, None, None, f'daqp exit flag {exitflag} (infeasible or failed)'
    lam = info['lam']
    return np.asarray(x, dtype=float), lam[n_in:], lam[:n_in], 'solved'


def _solve_proxsuite(P, q, C, d, A, b, tolerances, initvals):
    """ProxQP dense used directly, with eps_primal_inf set (qpsolvers cannot pass it)."""
    from proxsuite import proxqp

    qp = proxqp.dense.QP(q.size, A.shape[0], C.shape[0])
    qp.settings.eps_abs = tolerances.eps_abs
    qp.settings.eps_rel = tolerances.eps_rel
    qp.settings.eps_primal_inf = tolerances.eps_primal_inf
    # Its default 10000 iterations can take ~1 s on a stalled QP; fail fast instead.
    qp.settings.max_iter = tolerances.max_solver_iterations
    qp.settings.verbose = False
    # Cold starts only: WARM_START_WITH_PREVIOUS_RESULT is unsafe in 0.8.0, and a primal-only
    # WARM_START guess made it report false infeasibility on refined QPs in our tests.
    qp.settings.initial_guess = proxqp.InitialGuess.NO_INITIAL_GUESS
    lower = np.full(d.size, -1e20)
    qp.init(
        P,
        q,
        A if A.shape[0] else None,
        b if b.size else None,
        C if C.shape[0] else None,
        lower if d.size else None,
        d if d.size else None,
    )
    qp.solve()
    status = qp.results.info.status
    if status != proxqp.QPSolverOutput.PROXQP_SOLVED:
        return None, None, None, f'proxsuite status {status.name}'
    y = np.array(qp.results.y, dtype=float) if b.size else np.zeros(0)
    # l <= C z <= u with l = -inf: its dual is already the multiplier of C z <= d.
    lam = np.array(qp.results.z, dtype=float) if d.size else np.zeros(0)
    return np.array(qp.results.x, dtype=float), y, lam, 'solved'


def _dual_cone_projection(n1: float, n2: float, n3: float, mu: float):
    """Projection of (n1, n2, n3) onto the dual cone K* = {mu ||nu_t|| <= nu_n} of eq. (3)."""
    c = 1.0 / mu
    r = math.hypot(n1, n2)
    if r <= c * n3:
        return n1, n2, n3
    alpha = (c * r + n3) / (1.0 + c * c)
    if alpha <= 0.0:
        return 0.0, 0.0, 0.0
    ratio = c * alpha / r
    return n1 * ratio, n2 * ratio, alpha


def _lagrangian_gap(work, family, stationarity, nus, points) -> float:
    """f(z) - g(y, lam0, nu): duality gap of z for the EXACT-cone problem (weak duality).

    g is the Lagrangian dual function of the exact problem at multipliers y (equalities),
    lam0 >= 0 (constant rows) and nu_i ∈ K*_i (cones, term -nu_i' M_i z), in closed form since
    P is positive definite: g = L(z) - ½ r' P^-1 r, r the Lagrangian gradient at z. With z
    feasible and complementary for the rows of the QP (to solver precision, neglected),
    f(z) - L(z) = Σ nu_i' u_i, so the gap is Σ nu_i' u_i + ½ r' P^-1 r.
    stationarity: P z + q + A' y + C0' lam0; nus, points: per friction contact 3-tuples.
    """
    residual = stationarity.copy()
    column = family.margin_column
    cone_term = 0.0
    for slot, (nu, u) in enumerate(zip(nus, points, strict=True)):
        start = work.cone_start[slot]
        residual[start] -= nu[0]
        residual[start + 1] -= nu[1]
        residual[start + 2] -= nu[2]
        if column is not None:
            residual[column] += work.cone_shift[slot] * nu[2]
        cone_term += nu[0] * u[0] + nu[1] * u[1] + nu[2] * u[2]
    return cone_term + 0.5 * family.inverse_quadratic(residual)


def _polished_gap(work, family, z, gradient, points, selection) -> float:
    """Duality gap with multipliers re-fitted to the exact cone normals (dual polish).

    When a force sits on a polyhedron vertex (a ray on the exact cone) the QP's multipliers
    are not unique and rarely the exact-cone ones. Refitting y and one multiplier beta_i >= 0
    per selected contact along the exact cone's normal at u_i, by least squares on the
    stationarity condition (lam0 kept), recovers them when z is optimal.
    gradient: P z + q + C0' lam0.
    """
    column = family.margin_column
    n_eq = family.A.shape[0]
    slots = [slot for slot in selection if math.hypot(points[slot][0], points[slot][1]) > 0.0]
    basis = np.zeros((z.size, n_eq + len(slots)))
    basis[:, :n_eq] = family.A.T
    directions = []
    for column_index, slot in enumerate(slots, start=n_eq):
        u = points[slot]
        tangential = math.hypot(u[0], u[1])
        # Exact multiplier nu = beta (-cos phi, -sin phi, mu) ∈ K* at a boundary point u.
        direction = (-u[0] / tangential, -u[1] / tangential, work.cone_mu[slot])
        directions.append(direction)
        start = work.cone_start[slot]
        basis[start : start + 3, column_index] = [-direction[0], -direction[1], -direction[2]]
        if column is not None:
            basis[column, column_index] = work.cone_shift[slot] * direction[2]
    normal = basis.T @ basis
    normal.flat[:: normal.shape[0] + 1] += 1e-14 * (1.0 + float(np.trace(normal)))
    try:
        solution = np.linalg.solve(normal, -(basis.T @ gradient))
    except np.linalg.LinAlgError:
        return math.inf
    y = solution[:n_eq]
    nus = [(0.0, 0.0, 0.0)] * len(points)
    for offset, slot in enumerate(slots):
        beta = max(float(solution[n_eq + offset]), 0.0)
        direction = directions[offset]
        nus[slot] = (beta * direction[0], beta * direction[1], beta * direction[2])
    return _lagrangian_gap(work, family, gradient + family.A.T @ y, nus, points)


def _cone_points(work: _Workspace, family: _Family, z: np.ndarray) -> list[tuple]:
    """u_i = M_i z = (x_1, x_2, x_3 - s_i t) of each friction contact."""
    values = z.tolist()
    t = values[family.margin_column] if family.margin_column is not None else 0.0
    return [
        (values[start], values[start + 1], values[start + 2] - shift * t)
        for start, shift in zip(work.cone_start, work.cone_shift, strict=True)
    ]


def _certify(work, family, facets, z, y, lam, objective, target, polish, multiplied=None):
    """Certified duality gap of z for the exact-cone problem, and the rays the duals ask for.

    First the polyhedral multipliers s_i = Σ lam_ij a_ij projected onto the dual cones K*_i;
    if that bound misses `target` and `polish`, the dual polish. Returns (gap, points,
    pricing): u_i per contact and, for each contact whose s_i is not in -K*_i, (slot, theta*)
    with theta* the tangential direction of s_i: the exact-cone ray that most improves the
    objective (column-generation pricing). facets: the facet rows of the QP (z-space);
    multiplied: C' lam + A' y over all rows if the caller has it (one product), else None.
    """
    n0 = family.d0.size
    points = _cone_points(work, family, z)
    # Facet multipliers mapped to z: their x_i entries are s_i = Σ lam_ij a_ij.
    facet_part = lam[n0:] @ facets
    facet_force = facet_part.tolist()
    if multiplied is None:
        multiplied = lam[:n0] @ family.C0 + facet_part + family.A.T @ y
    P_z = family.P_diagonal * z if family.P_diagonal is not None else family.P @ z
    # The Lagrangian gradient of the QP; the facet terms are swapped for the exact-cone
    # multipliers nu_i below (see _lagrangian_gap).
    residual = P_z + family.q + multiplied
    column = family.margin_column
    nus, pricing, touching = [], [], []
    cone_term = 0.0
    for slot, start in enumerate(work.cone_start):
        s1, s2, s3 = facet_force[start : start + 3]
        mu = work.cone_mu[slot]
        nu = _dual_cone_projection(-s1, -s2, -s3, mu)
        nus.append(nu)
        if mu * math.hypot(s1, s2) + s3 > 0.0:
            pricing.append((slot, math.atan2(s2, s1)))
        touching.append(s1 != 0.0 or s2 != 0.0 or s3 != 0.0)
        # Facet force s_i out, exact multiplier -nu_i in (the x_i entries and the margin
        # column, whose facet coefficient is -s_i a_i3).
        residual[start] -= s1 + nu[0]
        residual[start + 1] -= s2 + nu[1]
        residual[start + 2] -= s3 + nu[2]
        if column is not None:
            residual[column] += work.cone_shift[slot] * (s3 + nu[2])
        u = points[slot]
        cone_term += nu[0] * u[0] + nu[1] * u[1] + nu[2] * u[2]
    # Weak duality, as in _lagrangian_gap: the gap is Σ nu_i' u_i + ½ r' P^-1 r.
    gap = cone_term + 0.5 * family.inverse_quadratic(residual)
    if gap > target and pricing:
        on_ray = [
            slot
            for slot, u in enumerate(points)
            if abs(work.cone_mu[slot] * u[2] - math.hypot(u[0], u[1]))
            <= 1e-9 * (abs(u[2]) + 1e-12)
        ]
        # Exact normals at every contact on a ray (vertex) or on its polyhedron, tried when a
        # contact sits on a ray or the last refinement changed little (near the optimum).
        if on_ray or polish:
            selection = sorted(set(on_ray) | {slot for slot, flag in enumerate(touching) if flag})
            gradient = P_z + family.q + lam[:n0] @ family.C0
            gap = min(gap, _polished_gap(work, family, z, gradient, points, selection))
    return gap, points, pricing


def _stage(work, cones, family, solver, tolerances, initvals, warm=False):
    """Solve-and-refine loop of one QP family; returns (z, objective, gap, status, qps, rays).

    warm: the cones come from a previous solve, so the first QP is probably near-optimal.
    """
    z_best, objective_best, gap_best, status = None, math.inf, math.inf, 'not run'
    qps = rays = 0
    column = family.margin_column
    n_var = family.q.size
    n0 = family.d0.size
    if family.b.size:
        # ||A z - b||_inf accepted as G x = F (normalised units).
        equality_tolerance = 1e-9 * (1.0 + max(abs(v) for v in family.b.tolist()))
    for _ in range(tolerances.max_iterations):
        if solver == 'daqp-direct':
            rows, upper, lower, sense, n_in = family.daqp_rows(cones.count())
            cones.fill(rows, n0, column)
            C = rows[:n_in]
            z, y, lam, status = _solve_daqp_rows(
                family.P, family.q, rows, upper, lower, sense, n_in, tolerances, initvals
            )
            # C' lam + A' y in one product (DAQP's multipliers are in row order).
            multiplied = None if z is None else np.concatenate([lam, y]) @ rows
        else:
            multiplied = None
            C = np.zeros((n0 + cones.count(), n_var))
            C[:n0] = family.C0
            cones.fill(C, n0, column)
            d = np.zeros(C.shape[0])
            d[:n0] = family.d0
            z, y, lam, status = _solve_qp(
                family.P, family.q, C, d, family.A, family.b, solver, tolerances, initvals
            )
        qps += 1
        if z is not None and family.b.size:
            # Some solvers return a point for inconsistent (rank-deficient) equalities.
            if float(np.abs(family.A @ z - family.b).max()) > equality_tolerance:
                z, status = None, f'{solver} returned a point violating G x = F'
        if z is None:
            if z_best is not None:
                status = f'solved to duality gap {gap_best:.3g} ({status} when refining)'
            return z_best, objective_best, gap_best, status, qps, rays
        objective = float(0.5 * z @ (family.P @ z) + family.q @ z) + family.constant
        floor = tolerances.gap_floor if family.gap_floor is None else family.gap_floor
        target = tolerances.gap_rtol * max(abs(objective), floor)
        # The polish pays off near the optimum: when the last refinement changed little.
        polish = (warm and qps == 1) or objective_best - objective <= 1e3 * target
        gap, points, pricing = _certify(
            work, family, C[n0:], z, y, lam, objective, target, polish, multiplied
        )
        z_best, objective_best, gap_best, initvals = z, objective, gap, z
        if gap <= target:
            return z, objective, gap, 'optimal', qps, rays
        added = 0
        for slot, theta in pricing:
            u = points[slot]
            new = [theta]
            if math.hypot(u[0], u[1]) > 1e-9 * max(abs(u[2]), 1e-12):
                # The primal direction phi and the pricing direction theta* bracket the
                # optimum's direction; the ray halfway between them is usually closest.
                phi = math.atan2(u[1], u[0])
                middle = phi + 0.5 * ((theta - phi + math.pi) % _TWO_PI - math.pi)
                new += [middle, phi]
            added += cones.add(slot, new)
        rays += added
        if added == 0:
            return z, objective, gap, f'solved to duality gap {gap:.3g} (no ray left)', qps, rays
    return (
        z_best,
        objective_best,
        gap_best,
        (f'solved to duality gap {gap_best:.3g} (iteration limit)'),
        qps,
        rays,
    )


def _seed_cold_rays(work: _Workspace, cones: _Cones) -> None:
    """Add, per contact, the direction of the least-norm force x_ls = W^-1 G' (G W^-1 G')^-1 F.

    Without cones the forces would go there; when x_ls leaves a cone the optimum is usually on
    that cone near the same tangential direction (saves about half a QP per cold solve).
    """
    problem = work.problem
    inverse_weights = 1.0 / problem.force_weights
    try:
        x_ls = inverse_weights * (
            problem.G.T @ np.linalg.solve((problem.G * inverse_weights) @ problem.G.T, problem.F)
        )
    except np.linalg.LinAlgError:
        return
    values = x_ls.tolist()
    for slot, start in enumerate(work.cone_start):
        if values[start] != 0.0 or values[start + 1] != 0.0:
            cones.add(slot, [math.atan2(values[start + 1], values[start])])


class _Structure:
    """What a solve derives from a problem's fixed data (all but F): workspace, constant rows.

    Carried by results so a warm-started solve of a problem built with dataclasses.replace
    (same read-only arrays, new F) skips rebuilding it; `matches` checks object identity of
    the read-only arrays, which then cannot have changed. A problem with new G, J, g_ext or
    limits but the same contacts (the controller's measured grasp, rebuilt every sample)
    reuses the previous structure's contact part (`contact_key` compares values) and only
    rebuilds the effort-limit rows.
    """

    def __init__(
        self,
        problem: GraspForceProblem,
        objective: str,
        mu_shrink: float,
        previous: Optional['_Structure'] = None,
    ):
        self.arrays = _structure_arrays(problem)
        self.settings = (problem.models, problem.max_normal_force, objective, mu_shrink)
        self.contact_key = (
            problem.mu.tobytes(),
            problem.torsional_friction.tobytes(),
            problem.min_normal_force.tobytes(),
            problem.force_weights.tobytes(),
        )
        reuse = (
            previous is not None
            and previous.settings == self.settings
            and previous.contact_key == self.contact_key
        )
        if reuse:
            # Same contacts, mu and bounds: only the J-dependent parts are new.
            work = object.__new__(_Workspace)
            work.__dict__.update(previous.work.__dict__)
            work.problem = problem
            work.has_limits = _has_limits(problem)
            work.n = problem.J.shape[1] if problem.J is not None else 0
            self.work = work
        else:
            self.work = _Workspace(problem, 1.0, mu_shrink)
        m = self.work.m
        self.margin_column = None if objective == 'min_force' else m
        n_var = m + (0 if self.margin_column is None else 1)
        limits, limit_bounds = _limit_rows(self.work, n_var, None)
        if reuse:
            contacts, contact_bounds = previous.contact_rows
        else:
            contacts, contact_bounds = _contact_rows(self.work, n_var, self.margin_column)
        self.contact_rows = (contacts, contact_bounds)
        self.C0 = np.concatenate([limits, contacts])
        self.d0 = np.concatenate([limit_bounds, contact_bounds])
        # The largest finite |value| of the fixed data [N], [N·m] (see _force_scale).
        fixed = [problem.min_normal_force]
        if problem.max_normal_force is not None:
            fixed.append(np.array([problem.max_normal_force]))
        if problem.J is not None:
            fixed += [problem.g_ext, problem.tau_lower, problem.tau_upper]
        fixed = np.abs(np.concatenate(fixed))
        fixed = fixed[np.isfinite(fixed)]
        self.fixed_scale = float(fixed.max()) if fixed.size else 0.0
        # The main QP family's fixed parts (objective 'min_force': all but b and d0).
        if reuse and objective == 'min_force':
            self.P_diagonal, self.P = previous.P_diagonal, previous.P
            self.P_inverse_diagonal = previous.P_inverse_diagonal
        elif objective == 'min_force':
            self.P_diagonal = 2.0 * problem.force_weights
            self.P = np.diag(self.P_diagonal)
            self.P_inverse_diagonal = 1.0 / self.P_diagonal
        if n_var == m:
            self.A_main = problem.G  # read-only; DAQP gets it copied into its rows
        else:
            self.A_main = np.zeros((6, n_var))
            self.A_main[:, :m] = problem.G
        # DAQP constraint matrices [C0; facets; A] (facet rows zero) per facet count.
        self.daqp_templates = {}

    def matches(self, problem: GraspForceProblem, objective: str, mu_shrink: float) -> bool:
        arrays = _structure_arrays(problem)
        return (
            all(a is b for a, b in zip(arrays, self.arrays, strict=True))
            and all(a is None or not a.flags.writeable for a in arrays)
            and self.settings == (problem.models, problem.max_normal_force, objective, mu_shrink)
        )


def _has_limits(problem: GraspForceProblem) -> bool:
    return problem.J is not None and bool(
        np.isfinite(problem.tau_lower).any() or np.isfinite(problem.tau_upper).any()
    )


def _structure_arrays(problem: GraspForceProblem) -> tuple:
    return (
        problem.G,
        problem.J,
        problem.g_ext,
        problem.tau_lower,
        problem.tau_upper,
        problem.mu,
        problem.torsional_friction,
        problem.min_normal_force,
        problem.force_weights,
    )


def _force_scale(problem: GraspForceProblem) -> float:
    """A force scale [N] that normalises the QP to O(1) numbers."""
    values = problem.F.tolist() + problem.min_normal_force.tolist()
    if problem.max_normal_force is not None:
        values.append(problem.max_normal_force)
    if problem.J is not None:
        values += (
            problem.g_ext.tolist() + problem.tau_lower.tolist() + (problem.tau_upper.tolist())
        )
    scale = max((abs(v) for v in values if math.isfinite(v)), default=0.0)
    return scale if scale > 1e-9 else 1.0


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
        raise InvalidInputError(
            f'objective must be one of {OBJECTIVES}, got {objective!r}', objective
        )
    if solver not in SOLVERS:
        raise InvalidInputError(f'solver must be one of {SOLVERS}, got {solver!r}', solver)
    if objective == 'max_margin':
        if problem.max_normal_force is None:
            raise InvalidInputError("objective 'max_margin' needs max_normal_force [N]", problem)
        if not (math.isfinite(margin_regularisation) and margin_regularisation > 0):
            raise InvalidInputError(
                'margin_regularisation must be finite and > 0', margin_regularisation
            )
    if warm_start is not None and not isinstance(warm_start, GraspForceResult):
        raise InvalidInputError('warm_start must be a GraspForceResult or None', warm_start)

    previous = warm_start._structure if warm_start is not None else None
    mu_shrink = _MU_SHRINK['active_set' if solver in ACTIVE_SET_SOLVERS else 'iterative']
    if previous is not None and previous.matches(problem, objective, mu_shrink):
        structure = previous
    else:
        structure = _Structure(problem, objective, mu_shrink, previous)
    # A force scale [N] that normalises the QP to O(1) numbers (see _force_scale).
    scale = max(structure.fixed_scale, float(np.abs(problem.F).max()))
    if not scale > 1e-9:
        scale = 1.0
    work = structure.work
    # Only F differs between problems sharing a structure.
    work.problem = problem
    work.scale = scale
    m = work.m
    margin_column = structure.margin_column
    rays = warm_start._rays if warm_start is not None else ()
    if len(rays) != len(work.friction_contacts):
        rays = None
    cones = _Cones(work, rays, tolerances.max_rays)
    if rays is None:
        _seed_cold_rays(work, cones)
    initvals = None
    if (
        warm_start is not None
        and warm_start.feasible
        and warm_start.x.shape == (m,)
        and warm_start.objective_name == objective
    ):
        initvals = warm_start.x / scale
        if objective == 'max_margin':
            initvals = np.append(initvals, warm_start.margin / scale)

    # QP variables z = x / scale (and t / scale for 'max_margin'); objectives in those units.
    if objective == 'min_force':
        P_diagonal = structure.P_diagonal
        P_inverse_diagonal = structure.P_inverse_diagonal
        P = structure.P
        q = np.zeros(m)
    else:
        regulariser = margin_regularisation * scale / problem.max_normal_force
        P_diagonal = np.full(m + 1, regulariser)
        P_inverse_diagonal = 1.0 / P_diagonal
        P = np.diag(P_diagonal)
        q = np.zeros(m + 1)
        q[m] = -1.0
    n_var = q.size
    C0 = structure.C0
    d0 = structure.d0 / scale

    def main_family(A_eq: np.ndarray, b_eq: np.ndarray) -> _Family:
        if A_eq is problem.G:
            A_main, templates = structure.A_main, structure.daqp_templates
        else:
            A_main, templates = np.zeros((A_eq.shape[0], n_var)), {}
            A_main[:, :m] = A_eq
        return _Family(
            P,
            q,
            C0,
            d0,
            A_main,
            b_eq,
            margin_column,
            P_inverse_diagonal=P_inverse_diagonal,
            P_diagonal=P_diagonal,
            daqp_templates=templates,
        )

    qps = rays = 0

    def run(family: _Family, start: Optional[np.ndarray], warm: bool = False):
        nonlocal qps, rays
        z, value, _, status, stage_qps, stage_rays = _stage(
            work, cones, family, solver, tolerances, start, warm
        )
        qps += stage_qps
        rays += stage_rays
        return z, value, status

    # G is used as is first; only if that fails is it reduced to its range (rank-deficient G).
    main = main_family(problem.G, problem.F / scale)
    z, value, status = run(main, initvals, rays is not None)
    range_residual = 0.0
    if z is None:
        A_eq, b_eq, range_residual = _equality(problem, scale)
        if A_eq.shape[0] < 6 and range_residual <= tolerances.feasibility_rtol:
            main = main_family(A_eq, b_eq)
            z, value, status = run(main, None)
    if z is None:
        # Always-feasible elastic problem: least wrench residual and effort-limit excess; its
        # rays seed one more attempt at the original problem.
        elastic = _elastic_family(work, tolerances)
        z_elastic, _, elastic_status = run(elastic, None)
        if z_elastic is None:
            return _result(
                work,
                np.zeros(m),
                None,
                math.nan,
                objective,
                solver,
                f'solver failed: {elastic_status}',
                qps,
                rays,
                cones,
                start_time,
                feasible_claim=False,
            )
        if range_residual <= tolerances.feasibility_rtol:
            z, value, status = run(main, None)
        if z is None:
            return _result(
                work,
                z_elastic[:m] * scale,
                None,
                math.nan,
                objective,
                solver,
                'infeasible',
                qps,
                rays,
                cones,
                start_time,
                feasible_claim=False,
            )
    x = z[:m] * scale
    claim = True
    margin_variable = None
    if objective == 'min_force':
        value *= scale**2
    else:
        value *= scale
        margin_variable = float(z[m]) * scale
        claim = margin_variable >= 0.0
        if not claim:
            status = 'infeasible'
    result = _result(
        work,
        x,
        margin_variable,
        value,
        objective,
        solver,
        status,
        qps,
        rays,
        cones,
        start_time,
        feasible_claim=claim,
    )
    result._structure = structure
    return result


def _elastic_family(work: _Workspace, tolerances: SolverTolerances) -> _Family:
    """Least ||G x - F||² + ||v||² with x in the polyhedral cones, tau within limits ± v.

    Normalised units; v [N·m] relaxes the effort limits eq. (2); a 1e-8 Tikhonov term on x
    keeps the QP strictly convex. Always feasible (x = 0, large v) unless the normal force
    bounds contradict each other, which validation rules out.
    """
    problem, scale, m = work.problem, work.scale, work.m
    n_slack = work.n if work.has_limits else 0
    G = problem.G
    P = np.zeros((m + n_slack, m + n_slack))
    P[:m, :m] = 2.0 * (G.T @ G) + 2.0 * _ELASTIC_REGULARISATION * np.eye(m)
    P[m:, m:] = 2.0 * np.eye(n_slack)
    q = np.zeros(m + n_slack)
    q[:m] = -2.0 * G.T @ (problem.F / scale)
    slacks = slice(m, m + n_slack) if n_slack else None
    C0, d0 = _constant_rows(work, m + n_slack, None, slacks)
    d0 = d0 / scale
    F = problem.F / scale
    return _Family(
        P,
        q,
        C0,
        d0,
        np.zeros((0, m + n_slack)),
        np.zeros(0),
        None,
        P_inverse=np.linalg.inv(P),
        constant=float(F @ F),
        # Feasible problems have a zero elastic optimum: certify it to (feasibility_rtol)².
        gap_floor=tolerances.feasibility_rtol**2 / tolerances.gap_rtol,
    )


class _RaySeed:
    """Rays worth keeping for the next solve: per friction contact, the force direction.

    The next solve's cones are the template _WARM_RAYS rotated to each direction phi: fine
    rays at phi + (0, ±0.01, ±0.05) rad, where the next optimum usually is, and three coarse
    ones closing the cone (the base pyramid for a contact without tangential force, phi
    None). Iterating gives (sorted ray angles [rad], facet normals for mu = 1) per contact.
    """

    __slots__ = ('phis',)

    def __init__(self, phis: list):
        self.phis = phis

    def __len__(self) -> int:
        return len(self.phis)

    def __iter__(self):
        for phi in self.phis:
            if phi is None:
                yield _BASE_ANGLE_LIST, _BASE_UNIT_NORMALS
                continue
            angles = [(angle + phi) % _TWO_PI for angle in _WARM_RAYS]
            first = angles.index(min(angles))
            c, s = math.cos(phi), math.sin(phi)
            unit = _WARM_UNIT_NORMALS[_WARM_ORDERS[first]]
            rotated = unit.copy()
            rotated[:, 0] = c * unit[:, 0] - s * unit[:, 1]
            rotated[:, 1] = s * unit[:, 0] + c * unit[:, 1]
            yield tuple(angles[first:] + angles[:first]), rotated


def _warm_start_rays(work: _Workspace, z: np.ndarray) -> _RaySeed:
    """The force direction of every friction contact (None without tangential force)."""
    values = z.tolist()
    phis = []
    for start in work.cone_start:
        x1, x2 = values[start], values[start + 1]
        phis.append(None if x1 == 0.0 and x2 == 0.0 else math.atan2(x2, x1))
    return _RaySeed(phis)


def _result(
    work,
    x,
    margin_variable,
    value,
    objective,
    solver,
    status,
    qps,
    rays,
    cones,
    start_time,
    feasible_claim,
) -> GraspForceResult:
    """Evaluate x exactly (cones, eq. (1), eq. (2)) and package the result."""
    problem = work.problem
    wrench = problem.G @ x
    residual = math.sqrt(sum(v * v for v in (wrench - problem.F).tolist()))
    tau = None
    violation = 0.0
    if problem.J is not None:
        tau = x @ problem.J + problem.g_ext
        violation = max(
            max((tau - problem.tau_upper).tolist()), max((problem.tau_lower - tau).tolist()), 0.0
        )
    values = x.tolist()
    margin_list, sizes = [], []
    for index, (model, piece) in enumerate(zip(problem.models, work.slices, strict=True)):
        force = values[piece]
        sizes.append(math.sqrt(sum(v * v for v in force)))
        if model is ContactModel.PCWF:
            margin_list.append(cone_margin(force, float(problem.mu[index])))
        else:
            margin_list.append(
                friction_margin(
                    model, np.array(force), problem.mu[index], problem.torsional_friction[index]
                )
            )
    margins = np.array(margin_list)
    tolerance = 1e-7 * work.scale
    feasible = feasible_claim
    if feasible:
        issues = []
        for index, size in enumerate(sizes):
            # Relative to the contact force; a floor for (near-)zero forces.
            if margin_list[index] < -1e-9 * max(size, 1e-6 * work.scale):
                issues.append(
                    f'contact {index} outside its friction cone by {-margins[index]:.3g} N'
                )
        if residual > tolerance:
            issues.append(f'wrench residual {residual:.3g}')
        if violation > tolerance:
            issues.append(f'effort limits exceeded by {violation:.3g} N·m')
        if issues:
            feasible = False
            status = 'inaccurate: ' + '; '.join(issues)
    elif status == 'infeasible':
        reasons = []
        if residual > tolerance:
            reasons.append(f'best wrench residual ||G x - F|| = {residual:.4g}')
        if violation > tolerance:
            reasons.append(f'effort limits exceeded by {violation:.4g} N·m')
        if margin_variable is not None and margin_variable < 0.0 and not reasons:
            reasons.append(
                f'friction cones cannot hold the wrench (best margin {margin_variable:.4g} N)'
            )
        status = 'infeasible: ' + (
            '; '.join(reasons)
            if reasons
            else 'no force within the cones, effort and normal-force limits'
        )
    return GraspForceResult(
        x=x,
        tau=tau,
        wrench=wrench,
        feasible=bool(feasible),
        margins=margins,
        objective=float(value),
        objective_name=objective,
        solver=solver,
        status=status,
        iterations=qps,
        cuts=rays,
        solve_time=time.perf_counter() - start_time,
        wrench_residual=residual,
        effort_violation=violation,
        _rays=_warm_start_rays(work, x),
    )
