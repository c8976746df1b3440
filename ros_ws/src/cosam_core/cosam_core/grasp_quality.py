"""Grasp quality measures: the paper's contact triangle area (footnote 1) and classic ones.

- `triangle_area` and `triangle_area_gradient`: the area of the triangle of three contact
  points, the quality the paper's Example 1 and §5 use, and its gradient, which the contact
  motion generator climbs (chain it with ∂p/∂η for contact coordinates).
- `optimal_triangle_area`: its largest value for a ball, an equilateral triangle on a great
  circle, 3√3/4 R².
- `triangle_quality`: the ratio of the two, the grasp quality every node reports [-];
  `contact_triangle_quality` the same from the contacts' (latitude, longitude) on the ball.
- `squeeze_balance`: the quality for any object shape [-]: how near equal normal squeezes of
  the contacts are to equilibrium, 1 when they balance with no friction at all (then Problem
  2's max-margin force reaches the best margin any grasp has); on the ball exactly the
  equilateral triangles on great circles, the optimum of footnote 1.
  `squeeze_balance_in_coordinates` gives it with its gradient in the contacts' α_o on the
  object's `Surface` charts (for the contact motion generator, eq. (13)).
- `smallest_singular_value`: σ_min(G), how far the grasp map is from losing a wrench
  direction.
- `is_force_closure`: whether internal forces strictly inside the friction cones exist and G
  spans every wrench (Murray, Li and Sastry, Prop. 5.2).
"""

import math
from typing import Optional

import numpy as np

from cosam_core.contact_kinematics import (
    cross,
    matvec,
    sphere_direction,
    sphere_gauss_frame,
    transpose,
)
from cosam_core.contact_models import ContactModel
from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_forces import GraspForceProblem, solve_grasp_forces


def _points(points: np.ndarray) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    if p.shape != (3, 3) or not math.isfinite(np.add.reduce(p, axis=None)):
        raise InvalidInputError('three finite contact points (3, 3) [m] are needed', points)
    return p


def triangle_area(points: np.ndarray) -> float:
    """Area [m²] of the triangle of three contact points (3, 3) [m] (paper, footnote 1)."""
    p = _points(points)
    return float(0.5 * np.linalg.norm(cross(p[1] - p[0], p[2] - p[0])))


def triangle_area_gradient(points: np.ndarray, degenerate_tolerance: float = 1e-12) -> np.ndarray:
    """∂A/∂p_i (3, 3) [m]: row i is the gradient of the area with respect to point i.

    For the unit normal u of the triangle, ∂A/∂p_i = ½ u × (p_{i+2} − p_{i+1}) (indices mod
    3): it lies in the triangle's plane, perpendicular to the opposite edge, pointing away
    from it. A degenerate triangle (area below `degenerate_tolerance` [m²]) has no defined
    normal: InvalidInputError.
    """
    p = _points(points)
    normal = cross(p[1] - p[0], p[2] - p[0])
    twice_area = math.sqrt(normal @ normal)
    if 0.5 * twice_area < degenerate_tolerance:
        raise InvalidInputError('the contact triangle is degenerate (collinear points)', p)
    u = normal / twice_area
    return 0.5 * cross(u[None], p[_NEXT_BUT_ONE] - p[_NEXT])


_NEXT = np.array([1, 2, 0])  # i + 1 (mod 3)
_NEXT_BUT_ONE = np.array([2, 0, 1])  # i + 2 (mod 3)


def triangle_area_gradient_in_coordinates(
    points: np.ndarray, point_jacobians: list, degenerate_tolerance: float = 1e-12
) -> np.ndarray:
    """∂A/∂η [m² per unit of η]: the area gradient chained through the contact coordinates.

    point_jacobians[i] (3 × d_i) is ∂p_i/∂η_i of contact point i [m per unit of η_i] (e.g. the
    object-surface coordinates α_o of contact i, from the contact kinematics), or all three as
    one array (3, 3, d); the result is the concatenation of ∂A/∂η_i = (∂p_i/∂η_i)^T ∂A/∂p_i,
    shape (Σ d_i,), which the contact motion generator climbs.
    """
    gradient = triangle_area_gradient(points, degenerate_tolerance)
    if isinstance(point_jacobians, np.ndarray) and point_jacobians.ndim == 3:
        if point_jacobians.shape[:2] != (3, 3) or not math.isfinite(
            np.add.reduce(point_jacobians, axis=None)
        ):
            raise InvalidInputError(
                'point Jacobians must be finite, shape (3, 3, d)', point_jacobians
            )
        return matvec(transpose(point_jacobians), gradient).reshape(-1)
    if len(point_jacobians) != 3:
        raise InvalidInputError('three point Jacobians (3 × d_i) are needed', point_jacobians)
    blocks = []
    for index, jacobian in enumerate(point_jacobians):
        jacobian = np.asarray(jacobian, dtype=float)
        if jacobian.ndim != 2 or jacobian.shape[0] != 3 or not np.isfinite(jacobian).all():
            raise InvalidInputError(
                f'point_jacobians[{index}] must be a finite 3 × d matrix', jacobian
            )
        blocks.append(jacobian.T @ gradient[index])
    return np.concatenate(blocks)


def optimal_triangle_area(object_radius: float) -> float:
    """Largest contact triangle area on a ball of radius R [m]: 3√3/4 R² [m²]."""
    if not (np.isfinite(object_radius) and object_radius > 0.0):
        raise InvalidInputError('object radius must be positive [m]', object_radius)
    return float(3.0 * np.sqrt(3.0) / 4.0 * object_radius**2)


def triangle_quality(points: np.ndarray, object_radius: float) -> np.ndarray | float:
    """Grasp quality of footnote 1: contact triangle area / its optimum on the ball [-].

    points: (3, 3) contact points [m] (any frame), or (N, 3, 3) for N grasps; object_radius R
    [m]. Returns a float, or (N,) qualities. 1 is the equilateral triangle on a great circle.
    """
    p = np.asarray(points, dtype=float)
    if p.shape[-2:] != (3, 3) or not np.isfinite(p).all():
        raise InvalidInputError('contact points must be finite, shape (..., 3, 3) [m]', points)
    normal = cross(p[..., 1, :] - p[..., 0, :], p[..., 2, :] - p[..., 0, :])
    quality = 0.5 * np.sqrt((normal * normal).sum(axis=-1)) / optimal_triangle_area(object_radius)
    return float(quality) if quality.ndim == 0 else quality


def contact_triangle_quality(alpha_o: np.ndarray, object_radius: float) -> np.ndarray | float:
    """`triangle_quality` of contacts at α_o = (latitude, longitude) [rad] on a ball of radius
    R [m]: alpha_o (3, 2), or (N, 3, 2) for N grasps (the planner scores many at once)."""
    return triangle_quality(object_radius * sphere_direction(alpha_o), object_radius)


def contact_triangle_quality_gradient(alpha_o: np.ndarray, object_radius: float) -> np.ndarray:
    """∂q/∂α_o (3, 2) [1/rad] of `contact_triangle_quality` for contacts α_o (3, 2) [rad].

    The area gradient chained through ∂p_i/∂α_o = R [north, cos(u) east] (the ball's chart),
    over the optimum area.
    """
    alpha = np.asarray(alpha_o, dtype=float)
    if alpha.shape != (3, 2):
        raise InvalidInputError('three contacts (3, 2) [rad] are needed', alpha_o)
    frames = sphere_gauss_frame(alpha)  # columns east, north, outward normal
    points = object_radius * frames[:, :, 2]
    jacobians = np.empty((3, 3, 2))
    jacobians[:, :, 0] = object_radius * frames[:, :, 1]
    jacobians[:, :, 1] = object_radius * (np.cos(alpha[:, 0])[:, None] * frames[:, :, 0])
    gradient = triangle_area_gradient_in_coordinates(points, jacobians).reshape(3, 2)
    return gradient / optimal_triangle_area(object_radius)


def smallest_singular_value(G: np.ndarray) -> float:
    """σ_min of the grasp map G (6 × m) [N/N or m, mixed]: 0 when a wrench is not reachable."""
    G = np.asarray(G, dtype=float)
    if G.ndim != 2 or G.shape[0] != 6 or not np.isfinite(G).all():
        raise InvalidInputError('G must be a finite 6 × m matrix', G)
    singular = np.linalg.svd(G, compute_uv=False)
    return float(singular[-1]) if G.shape[1] >= 6 else 0.0


def is_force_closure(
    G: np.ndarray,
    models: list,
    mu: np.ndarray,
    rank_tolerance: float = 1e-9,
    margin_tolerance: float = 1e-9,
    torsional_friction: Optional[np.ndarray] = None,
) -> bool:
    """Force closure: G has rank 6 and some x with G x = 0 lies strictly inside the cones.

    Decided with the grasp force optimiser: the largest friction margin of an internal force
    (F = 0) with normal forces at most 1 N must be positive. mu: (k,) friction coefficients;
    torsional_friction: (k,) gamma [m], needed for soft-finger contacts.
    """
    G = np.asarray(G, dtype=float)
    models = [ContactModel.from_name(m) for m in models]
    if smallest_singular_value(G) <= rank_tolerance:
        return False
    problem = GraspForceProblem(
        F=np.zeros(6),
        G=G,
        models=models,
        mu=np.asarray(mu, float),
        torsional_friction=torsional_friction,
        max_normal_force=1.0,
    )
    result = solve_grasp_forces(problem, objective='max_margin')
    return bool(result.feasible and np.min(result.margins) > margin_tolerance)


def _squeeze_wrench(points: np.ndarray, normals: np.ndarray, length: float) -> np.ndarray:
    """w = Σ_i [ν_i; p_i × ν_i / ℓ] (6,) of unit normal squeezes."""
    return np.concatenate([normals.sum(axis=0), cross(points, normals).sum(axis=0) / length])


def _checked_contacts(points: np.ndarray, normals: np.ndarray, length: float) -> tuple:
    p = np.asarray(points, dtype=float)
    n = np.asarray(normals, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2 or n.shape != p.shape:
        raise InvalidInputError('k >= 2 contact points and normals (k, 3) are needed', points)
    if not (np.isfinite(p).all() and np.isfinite(n).all()):
        raise InvalidInputError('contact points and normals must be finite', (points, normals))
    if not np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-9):
        raise InvalidInputError('contact normals must be unit vectors', normals)
    if not (math.isfinite(length) and length > 0.0):
        raise InvalidInputError(f'length must be positive [m], got {length!r}', length)
    return p, n, float(length)


def squeeze_balance(points: np.ndarray, normals: np.ndarray, length: float) -> float:
    """Grasp quality of k contacts on an object of any shape [-]: q = 1 − ‖w‖² / k².

    points (k, 3) [m] and normals (k, 3) (unit, inward: into the object), in the object frame
    about its centre of mass; length ℓ [m] the object's scale (`ObjectModel.bounding_radius`).
    w = Σ_i [ν_i; p_i × ν_i / ℓ] is the wrench of equal unit normal squeezes (torque as a force
    at ℓ): what friction has to cancel for the hand to squeeze every contact equally. q = 1
    exactly when equal squeezes balance without friction; then, with normal forces capped at
    f_max, Problem 2's max-margin force is those squeezes and its margin the largest any grasp
    can have, μ f_max / √(1 + μ²). On a ball (ν_i = −p_i / R, no torque) q = 1 − ‖c‖² / R²
    with c the contacts' centroid: 1 exactly when the centroid is the centre, for three
    contacts the equilateral triangles on great circles, the optimum of footnote 1.
    """
    p, n, length = _checked_contacts(points, normals, length)
    w = _squeeze_wrench(p, n, length)
    return float(1.0 - (w @ w) / p.shape[0] ** 2)


def squeeze_balance_in_coordinates(surface, contacts: list, length: float) -> tuple:
    """(`squeeze_balance` q [-], ∂q/∂α_o (k, 2) [per chart unit]) of contacts on `surface`.

    surface: the object's `cosam_core.surfaces.Surface` (body frame at the centre of mass);
    contacts: k (patch index, α_o (2,)) pairs; length ℓ [m]. With the patch geometry at α_o
    (Gauss frame E, metric M, curvature K): ∂p/∂α = E_xy M and, for the inward normal
    ν = −z, ∂ν/∂α = −E_xy K M (the definitions of M and K), so
    ∂q/∂α_i = −(2 / k²) wᵀ ∂w/∂α_i, ∂w/∂α_i = [∂ν_i; (∂p_i × ν_i + p_i × ∂ν_i) / ℓ].
    """
    if len(contacts) < 2:
        raise InvalidInputError('k >= 2 contacts (patch, α_o) are needed', contacts)
    geometries = [
        surface.patches[patch].geometry(np.asarray(alpha, float)) for patch, alpha in contacts
    ]
    points = np.array([g.point for g in geometries])
    normals = np.array([-g.frame[:, 2] for g in geometries])
    p, n, length = _checked_contacts(points, normals, length)
    k = p.shape[0]
    w = _squeeze_wrench(p, n, length)
    gradient = np.empty((k, 2))
    for i, g in enumerate(geometries):
        tangent = g.frame[:, 0:2]
        dp = tangent @ g.metric  # (3, 2)
        dn = -tangent @ (g.curvature @ g.metric)  # (3, 2)
        dw = np.vstack([dn, (cross(dp.T, n[i]).T + cross(p[i], dn.T).T) / length])
        gradient[i] = -2.0 / k**2 * (w @ dw)
    return float(1.0 - (w @ w) / k**2), gradient
