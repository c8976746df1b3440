"""The data of a grasp force problem and of its answer, Problems 1-2 of the paper (§2.1).

`GraspForceProblem` holds and validates the data of eq. (1)-(4) (object wrench, grasp map,
contact models and friction coefficients, hand Jacobian, joint loads and effort limits,
normal force bounds, force weights); its arrays are made read-only so a solve can recognise
them by identity. `GraspForceResult` is what `solve_grasp_forces` returns, feasible or not.
"""

from collections.abc import Sequence
from dataclasses import dataclass, field
import math
from typing import Optional

import numpy as np

from cosam_core.contact_models import ContactModel, check_friction_coefficients
from cosam_core.exceptions import InvalidInputError

# The objectives of Problem 2 (see the package docstring).
OBJECTIVES = ('min_force', 'max_margin')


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


def _normal_force_floors(value: object, k: int, maximum: Optional[float]) -> np.ndarray:
    """min_normal_force as a read-only (k,) array [N] from a scalar or (k,): finite, >= 0 and
    at most max_normal_force (`maximum`, checked already, or None)."""
    if isinstance(value, (float, int)) and not isinstance(value, bool):
        value = np.full(k, float(value))
    elif not (isinstance(value, np.ndarray) and value.shape == (k,)):
        try:
            value = np.broadcast_to(np.asarray(value, dtype=float), (k,)).copy()
        except (TypeError, ValueError) as error:
            raise InvalidInputError(
                f'min_normal_force must be a scalar or ({k},) [N]: {error}', value
            ) from None
    minimum = _finite_array(value, 'min_normal_force', (k,), True)
    low, high = float(np.minimum.reduce(minimum)), float(np.maximum.reduce(minimum))
    if not (math.isfinite(high) and low >= 0.0):
        raise InvalidInputError('min_normal_force must be finite and >= 0 [N]', minimum)
    if maximum is not None and high > maximum:
        raise InvalidInputError('min_normal_force exceeds max_normal_force', minimum)
    return minimum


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
    # What built the constant data, if a builder records it (`grasp_model.grasp_force_problem`:
    # its hand, μ and limits), so that it can keep them for a new grasp (`with_grasp`).
    origin: object = field(default=None, repr=False, compare=False)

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
        if self.max_normal_force is not None:
            maximum = float(self.max_normal_force)
            if not (math.isfinite(maximum) and maximum > 0.0):
                raise InvalidInputError('max_normal_force must be finite and > 0 [N]', maximum)
            self.max_normal_force = maximum
        self.min_normal_force = _normal_force_floors(
            self.min_normal_force, k, self.max_normal_force
        )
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

    def with_grasp(
        self,
        F: np.ndarray,
        G: np.ndarray,
        J: Optional[np.ndarray],
        g_ext: Optional[np.ndarray],
        min_normal_force: object,
    ) -> 'GraspForceProblem':
        """The problem of a new grasp of the same contacts and hand: F (6,), G (6, m), J (m, n)
        and g_ext (n,) (None, None when this problem has no J) and the normal force floors
        (scalar or (k,)) [N] replaced, validated as the constructor validates them; the
        contact models, μ, torsional friction, effort limits, largest normal force and weights
        are this problem's (validated when it was built) and shared with it, read-only.

        What a controller building the problem of every sample calls: the constant data are
        neither built nor checked again, and a warm-started solve recognises them.
        """
        problem = object.__new__(GraspForceProblem)
        problem.__dict__.update(self.__dict__)
        problem.F = _finite_array(F, 'F', (6,))
        problem.G = _finite_array(G, 'G', self.G.shape)
        if self.J is None:
            if J is not None or g_ext is not None:
                raise InvalidInputError('J and g_ext given to a problem without J', J)
        else:
            problem.J = _finite_array(J, 'J', self.J.shape)
            problem.g_ext = _finite_array(g_ext, 'g_ext', self.g_ext.shape)
        problem.min_normal_force = _normal_force_floors(
            min_normal_force, len(self.models), self.max_normal_force
        )
        return problem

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
    objective: value of the minimised function at x (see the package docstring) [N²] or [N];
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
