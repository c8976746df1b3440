"""Problem assembly: the QP matrices of a solve, built from a GraspForceProblem.

QP variables z = x / scale (and t / scale for 'max_margin'), the force scale [N] making the
numbers O(1). A QP family (`_Family`) is min ½ z'Pz + q'z subject to constant rows
C0 z <= d0, equalities A z = b and the facet rows of the polyhedral cones (filled in by
`polyhedral_cones._Cones.fill` when each QP is solved):

- eq. (1) F = G x: `_main_family` (G itself, or reduced to its range by `_equality`);
- eq. (2) effort limits tau^L <= J' x + g_ext <= tau^U: `_limit_rows`;
- normal force bounds, frictionless f_n >= 0 (>= t) and the soft-finger torsion wedge of
  eq. (4): `_contact_rows`;
- the objectives of Problem 2: `_objective_terms`;
- the always-feasible elastic problem of an infeasible one: `_elastic_family`.

`_Structure` holds what a problem's fixed data (all but F) determines, so that warm-started
solves of similar problems reuse it; `_Workspace` holds the per-solve constants (scale, the
friction contacts and their cone parameters).
"""

from dataclasses import dataclass, field
import math
from typing import Optional

import numpy as np

from cosam_core.contact_models import ContactModel
from cosam_core.grasp_forces.problem import GraspForceProblem
from cosam_core.grasp_forces.qp_backends import (
    DAQP_EQUALITY_SENSE,
    DAQP_NO_LOWER_BOUND,
    DAQP_SENSE_DTYPE,
)
from cosam_core.grasp_forces.tolerances import SolverTolerances

# Tikhonov weight on x in the elastic problem (keeps its QP strictly convex).
_ELASTIC_REGULARISATION = 1e-8
# Singular values of G below this fraction of the largest count as zero (rank of eq. (1)).
_RANK_RTOL = 1e-10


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
            sense = np.zeros(n_in + n_eq, dtype=DAQP_SENSE_DTYPE)
            sense[n_in:] = DAQP_EQUALITY_SENSE
            template = self.daqp_templates[n_facets] = (rows, sense, n_in)
        rows, sense, n_in = template
        upper = np.concatenate([self.d0, np.zeros(n_facets), self.b])
        lower = upper.copy()
        lower[:n_in] = DAQP_NO_LOWER_BOUND
        return rows.copy(), upper, lower, sense, n_in

    def inverse_quadratic(self, r: np.ndarray) -> float:
        """r' P^-1 r."""
        if self.P_inverse_diagonal is not None:
            return float(r @ (r * self.P_inverse_diagonal))
        return float(r @ self.P_inverse @ r)


def _equality(problem: GraspForceProblem, scale: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Rows of G x = F reduced to the range of G; returns A, b and the out-of-range residual."""
    U, S, Vt = np.linalg.svd(problem.G, full_matrices=False)
    rank = int(np.sum(S > _RANK_RTOL * max(S[0], 1e-300))) if S.size else 0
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
        # The same effort limits (the read-only arrays of GraspForceProblem.with_grasp):
        # whether there are any, and their part of the force scale, are the previous ones.
        same_limits = (
            reuse
            and problem.tau_lower is previous.work.problem.tau_lower
            and problem.tau_upper is previous.work.problem.tau_upper
            and (problem.J is None) == (previous.work.problem.J is None)
        )
        if reuse:
            # Same contacts, mu and bounds: only the J-dependent parts are new.
            work = object.__new__(_Workspace)
            work.__dict__.update(previous.work.__dict__)
            work.problem = problem
            if not same_limits:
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
        # The largest finite |value| of the fixed data [N], [N·m]: with max |F| it is the
        # force scale that normalises the QP to O(1) numbers (see solve_grasp_forces).
        if same_limits:
            self.limit_scale = previous.limit_scale
        else:
            fixed = [np.zeros(1)]
            if problem.max_normal_force is not None:
                fixed.append(np.array([problem.max_normal_force]))
            if problem.J is not None:
                fixed += [problem.tau_lower, problem.tau_upper]
            fixed = np.abs(np.concatenate(fixed))
            self.limit_scale = float(fixed[np.isfinite(fixed)].max())
        # min_normal_force is finite and >= 0 (validated).
        self.fixed_scale = max(
            self.limit_scale, float(np.maximum.reduce(problem.min_normal_force))
        )
        if problem.J is not None and problem.g_ext.size:
            self.fixed_scale = max(
                self.fixed_scale, float(np.maximum.reduce(np.abs(problem.g_ext)))
            )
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


def _objective_terms(
    structure: _Structure,
    problem: GraspForceProblem,
    objective: str,
    scale: float,
    margin_regularisation: float,
) -> tuple:
    """(P, q, P_diagonal, P_inverse_diagonal) of the main QP, in z = x / scale (t / scale).

    'min_force': ½ z'Pz with P = 2 diag(w), i.e. Σ w_j x_j² / scale² (P from the structure);
    'max_margin': -t + epsilon / (2 f_max) (||x||² + t²) divided by scale, so P is
    epsilon scale / f_max times the identity and q = -1 on t. scale: the force scale [N];
    margin_regularisation: epsilon, dimensionless.
    """
    m = structure.work.m
    if objective == 'min_force':
        return structure.P, np.zeros(m), structure.P_diagonal, structure.P_inverse_diagonal
    regulariser = margin_regularisation * scale / problem.max_normal_force
    P_diagonal = np.full(m + 1, regulariser)
    P_inverse_diagonal = 1.0 / P_diagonal
    q = np.zeros(m + 1)
    q[m] = -1.0
    return np.diag(P_diagonal), q, P_diagonal, P_inverse_diagonal


def _main_family(
    structure: _Structure,
    problem: GraspForceProblem,
    terms: tuple,
    d0: np.ndarray,
    A_eq: np.ndarray,
    b_eq: np.ndarray,
) -> _Family:
    """The QP family of Problems 1-2: eq. (1) as A_eq z = b_eq, eq. (2) and bounds in C0.

    terms: `_objective_terms`; d0: the structure's constant bounds / scale; A_eq: problem.G
    (then the structure's equality block and DAQP templates are reused) or G reduced to its
    range (`_equality`), b_eq: F / scale or its projection, normalised units.
    """
    P, q, P_diagonal, P_inverse_diagonal = terms
    if A_eq is problem.G:
        A_main, templates = structure.A_main, structure.daqp_templates
    else:
        A_main, templates = np.zeros((A_eq.shape[0], q.size)), {}
        A_main[:, : structure.work.m] = A_eq
    return _Family(
        P,
        q,
        structure.C0,
        d0,
        A_main,
        b_eq,
        structure.margin_column,
        P_inverse_diagonal=P_inverse_diagonal,
        P_diagonal=P_diagonal,
        daqp_templates=templates,
    )
