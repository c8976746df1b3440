"""Shared grasp force problems with known answers, and seeded random generators.

Like qpsolvers' tests/problems.py: each function returns a ready `GraspForceProblem`.
`reference_solve` is the independent reference: CVXPY + Clarabel with the exact second-order
cones (test-only dependency).
"""

import math
from typing import Optional

import numpy as np

from cosam_core.contact_models import ContactModel
from cosam_core.grasp_forces import GraspForceProblem
from cosam_core.grasp_map import contact_frames, grasp_map

GRAVITY = 9.81  # [m/s²]


def equator_contacts(radius: float, azimuths_deg: tuple = (90.0, 210.0, 330.0)):
    """Points (k, 3) [m] and inward normals (k, 3) on the equator of a ball centred at O."""
    azimuths = np.radians(np.asarray(azimuths_deg, dtype=float))
    directions = np.column_stack([np.cos(azimuths), np.sin(azimuths), np.zeros_like(azimuths)])
    return radius * directions, -directions


def ball_three_contacts(
    mass: float = 0.2,
    radius: float = 0.05,
    mu: float = 0.5,
    models: Optional[list] = None,
    **problem_options,
) -> GraspForceProblem:
    """Three contacts 120° apart on the equator holding a ball against gravity (-z of O).

    The fingers must exert F = (0, 0, m g, 0, 0, 0); with PCWF contacts the least normal force
    per contact is m g / (3 mu) and the least-squared-force solution pushes exactly that.
    mass [kg], radius [m], mu: friction coefficient; problem_options go to GraspForceProblem.
    """
    models = models or [ContactModel.PCWF] * 3
    points, normals = equator_contacts(radius)
    p_oc, R_oc = contact_frames(points, normals)
    G = grasp_map(p_oc, R_oc, models)
    F = np.array([0.0, 0.0, mass * GRAVITY, 0.0, 0.0, 0.0])
    problem_options.setdefault('torsional_friction', np.full(3, 0.01))
    return GraspForceProblem(F=F, G=G, models=models, mu=np.full(3, mu), **problem_options)


def well_conditioned_jacobian(
    rng: np.random.Generator, m: int = 9, n: int = 12, condition: float = 5.0, length: float = 0.1
) -> np.ndarray:
    """A random m × n hand Jacobian [m/rad] with singular values in [length/condition, length]."""
    U, _ = np.linalg.qr(rng.standard_normal((m, m)))
    V, _ = np.linalg.qr(rng.standard_normal((n, n)))
    singular = np.linspace(length, length / condition, min(m, n))
    S = np.zeros((m, n))
    S[: min(m, n), : min(m, n)] = np.diag(singular)
    return U @ S @ V.T


def random_sphere_grasp(
    rng: np.random.Generator, k: int = 3, radius: float = 0.05, spread: float = 1.0
):
    """Random contact frames on a sphere: p_oc (k, 3) [m], R_oc (k, 3, 3), well spread."""
    base = np.radians(np.array([90.0, 210.0, 330.0, 30.0, 150.0, 270.0]))[:k]
    azimuth = base + spread * rng.uniform(-0.6, 0.6, k)
    elevation = spread * rng.uniform(-0.6, 0.6, k)
    directions = np.column_stack(
        [
            np.cos(elevation) * np.cos(azimuth),
            np.cos(elevation) * np.sin(azimuth),
            np.sin(elevation),
        ]
    )
    return contact_frames(radius * directions, -directions)


def random_interior_forces(
    rng: np.random.Generator, models: list, mu: np.ndarray, gamma: np.ndarray, scale: float = 5.0
) -> np.ndarray:
    """Random contact forces strictly inside their friction sets [N, N·m]."""
    forces = []
    for index, model in enumerate(models):
        normal = scale * rng.uniform(0.5, 1.5)
        if model is ContactModel.FRICTIONLESS:
            forces.append([normal])
            continue
        angle = rng.uniform(0, 2 * math.pi)
        tangential = mu[index] * normal * rng.uniform(0.0, 0.9)
        force = [tangential * math.cos(angle), tangential * math.sin(angle), normal]
        if model is ContactModel.SOFT_FINGER:
            force.append(gamma[index] * normal * rng.uniform(-0.9, 0.9))
        forces.append(force)
    return np.concatenate([np.asarray(f, dtype=float) for f in forces])


def random_problem(
    seed: int,
    feasible: Optional[bool] = None,
    with_hand: bool = True,
    models: Optional[list] = None,
    k: int = 3,
) -> GraspForceProblem:
    """A seeded random grasp force problem on a sphere, with a 9 × 12 J and effort limits.

    feasible=True: built around interior forces x0 (F = G x0, tau(x0) strictly within the
    limits), so it is feasible by construction. feasible=False: the wrench is pushed away from
    what the cones and limits allow (low mu, large tangential load, tight limits); usually
    infeasible, decided by the reference. None: an unbiased random wrench.
    """
    rng = np.random.default_rng(seed)
    models = models or [ContactModel.PCWF] * k
    k = len(models)
    p_oc, R_oc = random_sphere_grasp(rng, k)
    G = grasp_map(p_oc, R_oc, models)
    m = G.shape[1]
    mu = rng.uniform(0.3, 1.0, k) if feasible is not False else rng.uniform(0.05, 0.3, k)
    gamma = rng.uniform(0.005, 0.02, k)
    x0 = random_interior_forces(rng, models, mu, gamma)
    if feasible is None:
        F = np.concatenate([rng.normal(0.0, 5.0, 3), rng.normal(0.0, 0.1, 3)])
    elif feasible:
        F = G @ x0
    else:
        F = G @ x0 + np.concatenate([rng.normal(0.0, 8.0, 3), rng.normal(0.0, 0.3, 3)])
    options = {}
    if with_hand:
        n = 4 * k
        J = well_conditioned_jacobian(rng, m, n)
        g_ext = rng.normal(0.0, 0.02, n)
        tau0 = J.T @ x0 + g_ext
        width = (
            rng.uniform(0.05, 0.5, (2, n))
            if feasible is not False
            else rng.uniform(0.0, 0.1, (2, n))
        )
        options = dict(J=J, g_ext=g_ext, tau_lower=tau0 - width[0], tau_upper=tau0 + width[1])
    return GraspForceProblem(
        F=F, G=G, models=models, mu=mu, torsional_friction=gamma, max_normal_force=50.0, **options
    )


def reference_solve(
    problem: GraspForceProblem, objective: str = 'min_force', margin_regularisation: float = 1e-3
):
    """CVXPY + Clarabel with the exact cones: returns (status, x or None, objective value).

    Same problem and objective definitions as `solve_grasp_forces` (see its docstring).
    """
    import cvxpy as cp

    m = problem.force_dimension
    x = cp.Variable(m)
    t = cp.Variable()
    constraints = [problem.G @ x == problem.F]
    margin = objective == 'max_margin'
    for index, (model, piece) in enumerate(
        zip(problem.models, problem.contact_slices, strict=True)
    ):
        start = piece.start
        mu = problem.mu[index]
        if model is ContactModel.FRICTIONLESS:
            normal = x[start]
            constraints.append(normal >= (t if margin else 0.0))
        else:
            normal = x[start + 2]
            shift = math.sqrt(1.0 + mu**2) * t if margin else 0.0
            constraints.append(cp.SOC(mu * normal - shift, x[start : start + 2]))
            if model is ContactModel.SOFT_FINGER:
                gamma = problem.torsional_friction[index]
                bound = gamma * normal - (math.sqrt(2.0) * gamma * t if margin else 0.0)
                constraints += [x[start + 3] <= bound, -x[start + 3] <= bound]
        constraints.append(normal >= problem.min_normal_force[index])
        if problem.max_normal_force is not None:
            constraints.append(normal <= problem.max_normal_force)
    if problem.J is not None:
        tau = problem.J.T @ x + problem.g_ext
        upper, lower = np.isfinite(problem.tau_upper), np.isfinite(problem.tau_lower)
        if upper.any():
            constraints.append(tau[upper] <= problem.tau_upper[upper])
        if lower.any():
            constraints.append(tau[lower] >= problem.tau_lower[lower])
    if margin:
        epsilon = margin_regularisation / problem.max_normal_force
        cost = -t + 0.5 * epsilon * (cp.sum_squares(x) + cp.square(t))
    else:
        cost = cp.sum(cp.multiply(problem.force_weights, cp.square(x)))
    program = cp.Problem(cp.Minimize(cost), constraints)
    try:
        program.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return 'solver_error', None, math.nan
    if program.status not in ('optimal', 'optimal_inaccurate'):
        return program.status, None, math.nan
    if margin and t.value < 0:
        return 'infeasible_cones', x.value, float(program.value)
    return program.status, x.value, float(program.value)
