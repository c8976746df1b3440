"""An ellipsoid with semi-axes (a₁, a₂, a₃) along the body axes, in a latitude/longitude chart.

The chart is the parametric ("reduced") latitude u and longitude v [rad],
c(u, v) = (a₁ cos u cos v, a₂ cos u sin v, a₃ sin u). It is NOT orthogonal unless a₁ = a₂
(c_u · c_v = (a₁² − a₂²) sin u cos u sin v cos v): the general form of the interface is used,
with the full metric M = [x y]ᵀ ∂c/∂α, and nothing in the kinematics assumes orthogonality.
The frame is x = c_v/‖c_v‖ (along the parallel, "east"), z = outward normal, y = z × x; for
a₁ = a₂ = a₃ it is the sphere's chart and frame. Singular at the poles u = ±90°.
"""

import math

import numpy as np

from cosam_core.contact_kinematics import wrap_angle
from cosam_core.exceptions import InvalidInputError
from cosam_core.linalg import cross
from cosam_core.surfaces.base import (
    PatchGeometry,
    Surface,
    SurfacePatch,
    SurfacePoint,
    checked_length,
    checked_vector,
)
from cosam_core.surfaces.spheres import MAX_LATITUDE

# Steps of the closest-point root: Newton's, kept in a shrinking bracket (a bisection where a
# Newton step would leave it); 200 reach any double even by bisection alone.
CLOSEST_POINT_ITERATIONS = 200


class EllipsoidPatch(SurfacePatch):
    """The whole ellipsoid (minus its poles ±a₃ e_z) in the parametric latitude/longitude chart.

    With N = (cos u cos v / a₁, cos u sin v / a₂, sin u / a₃) (normal direction) and
    X = (−a₁ sin v, a₂ cos v, 0) (c_v / cos u): z = N/‖N‖, x = X/‖X‖, y = z × x;
    M = [[x·c_u, ‖X‖ cos u], [y·c_u, 0]]; K = [x y]ᵀ ∂N/∂α M⁻¹ / ‖N‖;
    T = (0, y·∂X/∂v / ‖X‖) M⁻¹. Domain: |u| ≤ 90° − POLE_MARGIN, every longitude.
    """

    units = ('rad', 'rad')

    def __init__(self, semi_axes: np.ndarray, name: str = 'ellipsoid'):
        super().__init__(name)
        axes = checked_vector(semi_axes, 3, 'semi_axes')
        for k in range(3):
            checked_length(float(axes[k]), f'semi_axes[{k}]')
        self.semi_axes = axes

    def geometry(self, alpha: np.ndarray) -> PatchGeometry:
        alpha = checked_vector(alpha, 2, 'alpha')
        if abs(alpha[0]) > MAX_LATITUDE:
            raise InvalidInputError('latitude at a chart pole (±90°)', alpha)
        a1, a2, a3 = self.semi_axes
        su, cu = math.sin(alpha[0]), math.cos(alpha[0])
        sv, cv = math.sin(alpha[1]), math.cos(alpha[1])
        point = np.array([a1 * cu * cv, a2 * cu * sv, a3 * su])
        c_u = np.array([-a1 * su * cv, -a2 * su * sv, a3 * cu])
        X = np.array([-a1 * sv, a2 * cv, 0.0])
        X_norm = math.hypot(X[0], X[1])
        N = np.array([cu * cv / a1, cu * sv / a2, su / a3])
        N_norm = float(np.linalg.norm(N))
        x = X / X_norm
        z = N / N_norm
        y = cross(z, x)
        metric = np.array([[x @ c_u, X_norm * cu], [y @ c_u, 0.0]])
        metric_inv = np.linalg.inv(metric)
        N_u = np.array([-su * cv / a1, -su * sv / a2, cu / a3])
        N_v = np.array([-cu * sv / a1, cu * cv / a2, 0.0])
        normal_turn = np.array([[x @ N_u, x @ N_v], [y @ N_u, y @ N_v]]) / N_norm
        X_v = np.array([-a1 * cv, -a2 * sv, 0.0])
        frame_turn = np.array([0.0, (y @ X_v) / X_norm])
        return PatchGeometry(
            point=point,
            frame=np.column_stack([x, y, z]),
            metric=metric,
            curvature=normal_turn @ metric_inv,
            torsion=frame_turn @ metric_inv,
        )

    def coordinates(self, point: np.ndarray) -> np.ndarray:
        closest = closest_ellipsoid_point(self.semi_axes, checked_vector(point, 3, 'point'))
        return self.surface_coordinates(closest)

    def surface_coordinates(self, point: np.ndarray) -> np.ndarray:
        """α (parametric latitude, longitude) [rad] of a point (3,) [m] on the ellipsoid."""
        scaled = point / self.semi_axes
        return np.array(
            [
                math.atan2(scaled[2], math.hypot(scaled[0], scaled[1])),
                math.atan2(scaled[1], scaled[0]),
            ]
        )

    def excess(self, alpha: np.ndarray) -> float:
        return float(self.semi_axes.min()) * max(0.0, abs(float(alpha[0])) - MAX_LATITUDE)

    def clamp(self, alpha: np.ndarray) -> np.ndarray:
        return np.array([np.clip(alpha[0], -MAX_LATITUDE, MAX_LATITUDE), alpha[1]])

    def wrap(self, alpha: np.ndarray) -> np.ndarray:
        return np.array([alpha[0], float(wrap_angle(alpha[1]))])


def closest_ellipsoid_point(semi_axes: np.ndarray, point: np.ndarray) -> np.ndarray:
    """The point of the ellipsoid Σ (x_i/a_i)² = 1 nearest `point` (3,) [m] (any point).

    The nearest x satisfies x_i = a_i² p_i / (a_i² + t) with Σ (a_i p_i / (a_i² + t))² = 1
    (Lagrange), a root t in (−a_k², ∞), a_k the least semi-axis with p_k ≠ 0, found by Newton's
    method in Eberly's bracket from its upper end (the function is convex and decreasing, so a
    step from above may fall below the root; a step that would leave the bracket is a
    bisection). Not from the lower end: there a component near zero makes the function nearly
    singular and the steps crawl. When p has a zero component along a smaller axis a_j, the
    other stationary family t = −a_j² is a candidate too (points deep inside); zero components
    along equal axes (a spheroid's axis) are one family, a circle of nearest points. The
    nearest candidate wins. Ties (the centre of a sphere, a point on a spheroid's axis) are
    broken towards +x_j of the first such axis.
    """
    a = np.asarray(semi_axes, dtype=float)
    signs = np.where(point < 0.0, -1.0, 1.0)
    p = np.abs(point)
    candidates = []
    nonzero = p > 0.0
    if nonzero.any():
        a_k = float(a[nonzero].min())
        scaled = a * p
        lo = -a_k * a_k + a_k * float(p[nonzero][a[nonzero] == a_k].max())
        hi = -a_k * a_k + float(np.linalg.norm(scaled))
        # Plain floats: three terms, where numpy's per-call cost would dominate.
        (s1, s2, s3), (b1, b2, b3) = (scaled * scaled).tolist(), (a * a).tolist()
        t = hi
        for _ in range(CLOSEST_POINT_ITERATIONS):
            i1, i2, i3 = 1.0 / (b1 + t), 1.0 / (b2 + t), 1.0 / (b3 + t)
            t1, t2, t3 = s1 * i1 * i1, s2 * i2 * i2, s3 * i3 * i3
            excess = t1 + t2 + t3 - 1.0  # f(t): > 0 below the root, < 0 above it
            if excess == 0.0:
                break
            if excess > 0.0:
                lo = t
            else:
                hi = t
            slope = -2.0 * (t1 * i1 + t2 * i2 + t3 * i3)
            step = t - excess / slope if slope < 0.0 else 0.5 * (lo + hi)
            if abs(step - t) <= 4.0 * math.ulp(t):  # converged to rounding
                t = step
                break
            if not lo < step < hi:
                step = 0.5 * (lo + hi)
                if step in (lo, hi):
                    break
            t = step
        candidates.append(np.where(nonzero, a * a * p / (a * a + t), 0.0))
    for j in np.flatnonzero(~nonzero):
        tied = ~nonzero & (a == a[j])  # zero components along axes equal to a_j: one family
        if j != np.flatnonzero(tied)[0]:
            continue
        others = ~tied
        if (a[others] <= a[j]).any():
            continue
        x = np.zeros(3)
        x[others] = a[others] ** 2 * p[others] / (a[others] ** 2 - a[j] ** 2)
        rest = 1.0 - float(((x[others] / a[others]) ** 2).sum())
        if rest >= 0.0:
            x[j] = a[j] * math.sqrt(rest)
            candidates.append(x)
    if not candidates:
        candidates.append(np.array([0.0, 0.0, 0.0]))
        k = int(np.argmin(a))
        candidates[0][k] = a[k]
    best = min(candidates, key=lambda x: float(np.linalg.norm(x - p)))
    return signs * best


class Ellipsoid(Surface):
    """An ellipsoid about the body origin with semi-axes (a₁, a₂, a₃) [m] along x, y, z: one
    `EllipsoidPatch` (the poles ±a₃ e_z are chart singularities: orient the body so that no
    contact passes over them)."""

    def __init__(self, semi_axes: np.ndarray):
        self.patches = (EllipsoidPatch(semi_axes),)
        self.semi_axes = self.patches[0].semi_axes

    def closest_point(self, point: np.ndarray) -> SurfacePoint:
        p = checked_vector(point, 3, 'point')
        closest = closest_ellipsoid_point(self.semi_axes, p)
        normal = closest / self.semi_axes**2
        normal = normal / np.linalg.norm(normal)
        inside = float(((p / self.semi_axes) ** 2).sum()) < 1.0
        distance = float(np.linalg.norm(p - closest))
        return SurfacePoint(
            0,
            self.patches[0].surface_coordinates(closest),
            closest,
            normal,
            -distance if inside else distance,
        )

    def support(self, direction: np.ndarray) -> np.ndarray:
        d = checked_vector(direction, 3, 'direction')
        scaled = self.semi_axes * d
        norm = float(np.linalg.norm(scaled))
        if norm == 0.0:
            raise InvalidInputError('direction must be non-zero', direction)
        return self.semi_axes * scaled / norm
