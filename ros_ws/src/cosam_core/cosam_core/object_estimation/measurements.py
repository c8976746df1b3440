"""The measurement update: Gauss–Newton on SE(3) over the tactile contacts and camera frames.

The object pose g_po = T_world_object is perturbed in its body frame, T · exp6(δ), δ = [v; ω].
A measured contact (point c, inward normal n, world frame) must lie on the object's surface with
the surface's outward normal there along −n: closure eq. (8) seen through the tactile sensor
(the tip touches the object where the sensor says, with the normal it says). With p = T⁻¹ c the
point in the object frame and s(p), ν(p), d(p) its closest surface point, outward normal and
signed distance (`Surface.closest_point`), the residuals are

    r_d = d(p) − contact_offset                       [m]    (1 per contact)
    r_n = Bᵀ R ν(p)                                   [-]    (2 per contact)

where R is the object's rotation and B (3×2) spans the plane normal to the measured normal
(the tangent axes of `cosam_core.grasp_map.contact_frame`), so r_n is the misalignment of the
two normals (≈ the angle, in its two components). Their Jacobians in δ follow from
∂p/∂δ = [−I, [p]×] and the surface's local geometry at s (`PatchGeometry`: Gauss frame
E = [x y ν], curvature K): ∂d/∂p = νᵀ, and ∂ν/∂p = S = E₂ K (I + d K)⁻¹ E₂ᵀ with E₂ = [x y]
(the closest point moves by (I + d K)⁻¹ of the tangential displacement, the normal turns by K
times that), so

    ∂r_d/∂δ = νᵀ [−I, [p]×],     ∂r_n/∂δ = Bᵀ R (S [−I, [p]×] − [ν]× [0, I]).

Their noise: the point's error δc ~ N(0, σ_point² I) moves p by Rᵀ δc, so r_d gets σ_point²
and r_n gets Bᵀ R S Sᵀ Rᵀ B σ_point² (the normal at a displaced point) plus σ_normal² I; the two
are uncorrelated (Sᵀ ν = 0). A camera frame T_c (T_c = T · exp6(ε)) gives r_c = log6(T_c⁻¹ T),
∂r_c/∂δ = Jlog6, Σ_c = diag(σ_p² I, σ_r² I); the prediction (T̂, P̂) gives r_p = log6(T̂⁻¹ T),
∂r_p/∂δ = Jlog6, Σ = P̂. Gauss–Newton minimises Σ rᵀ Σ⁻¹ r (the iterated extended Kalman
filter's MAP); the posterior covariance is the inverse of the Gauss–Newton Hessian
H = Σ Jᵀ Σ⁻¹ J at the last linearisation. A step shorter than step_tolerance posterior σ is
taken as the last one without linearising again: what another linearisation would change is
that step times the residuals' relative nonlinearity over it (e.g. the step over the radius of
curvature), a small share of a σ.
"""

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_map import contact_frame_rotations
from cosam_core.object_estimation._algebra import inverse_2x2, skew_matrices
from cosam_core.object_estimation.config import CameraFrame, EstimatorConfig, PoseEstimate
from cosam_core.surfaces import Sphere, Surface

# Most halvings of a Gauss–Newton step that raised the cost.
MAX_STEP_HALVINGS = 10
# Step [m] of the finite-difference normal derivative at a chart singularity.
NORMAL_DERIVATIVE_STEP = 1e-6


class Linearisation(NamedTuple):
    """Stacked residuals r (m,), their Jacobian J (m, 6) in the body perturbation δ, and the
    information Σ⁻¹ (m, m) of their noise; the unit of each row is its residual's."""

    residual: np.ndarray
    jacobian: np.ndarray
    information: np.ndarray


def _normal_derivative(surface: Surface, point: np.ndarray) -> np.ndarray:
    """∂ν/∂p (3, 3) at `point` (3,) [m] by central differences of the closest point's normal
    (steps of NORMAL_DERIVATIVE_STEP [m]), for points whose closest point is a chart
    singularity."""
    columns = []
    for axis in np.eye(3):
        step = NORMAL_DERIVATIVE_STEP * axis
        columns.append(
            (
                surface.closest_point(point + step).normal
                - surface.closest_point(point - step).normal
            )
            / (2.0 * NORMAL_DERIVATIVE_STEP)
        )
    return np.column_stack(columns)


def normal_tangents(normals: np.ndarray) -> np.ndarray:
    """B (k, 3, 2): two unit tangents normal to each inward normal (k, 3), the x and y axes of
    `cosam_core.grasp_map.contact_frame`."""
    normals = np.asarray(normals, dtype=float).reshape(-1, 3)
    if not len(normals):
        return np.zeros((0, 3, 2))
    return contact_frame_rotations(normals)[:, :, 0:2]


class ContactTerms(NamedTuple):
    """Per-contact residuals (k, 3) = [r_d [m], r_n (2) [-]], Jacobians (k, 3, 6) and noise
    information blocks (k, 3, 3) of k contacts (`contact_terms`)."""

    residual: np.ndarray
    jacobian: np.ndarray
    information: np.ndarray


def _surface_derivatives(
    surface: Surface, local: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Outward normals ν (k, 3), signed distances d (k,) [m] and normal derivatives
    S = ∂ν/∂p (k, 3, 3) [1/m] at the closest surface points of the body-frame points (k, 3).

    A `Sphere` in closed form (q = p − centre: ν = q/‖q‖, d = ‖q‖ − ρ, S = (I − ννᵀ)/‖q‖,
    which is E₂ K (I + d K)⁻¹ E₂ᵀ with K = I/ρ, chart-free); any other surface through its
    closest points and patch geometry."""
    k = len(local)
    if type(surface) is Sphere:
        offset = local - surface.centre
        length = np.sqrt(np.vecdot(offset, offset))
        if not length.all():
            raise InvalidInputError('a contact point at the sphere centre has no normal', local)
        nu = offset / length[:, None]
        S = (np.eye(3) - nu[:, :, None] * nu[:, None, :]) / length[:, None, None]
        return nu, length - surface.radius, S
    nu = np.empty((k, 3))
    distance = np.empty(k)
    S = np.empty((k, 3, 3))
    for i in range(k):
        closest = surface.closest_point(local[i])
        nu[i], distance[i] = closest.normal, closest.distance
        try:
            geometry = surface.patches[closest.patch].geometry(closest.alpha)
        except InvalidInputError:
            # A chart singularity (a sphere's pole): the chart-free derivative instead.
            S[i] = _normal_derivative(surface, local[i])
            continue
        E2, K = geometry.frame[:, 0:2], geometry.curvature
        # S = E₂ K (I + d K)⁻¹ E₂ᵀ: ∂ν/∂p.
        S[i] = E2 @ K @ inverse_2x2(np.eye(2) + distance[i] * K) @ E2.T
    return nu, distance, S


def contact_terms(
    surface: Surface,
    T_world_object: pin.SE3,
    points: np.ndarray,
    normals: np.ndarray,
    config: EstimatorConfig,
    tangents: np.ndarray | None = None,
) -> ContactTerms:
    """Residuals (signed distance, normal misalignment) of k measured contacts at the object
    pose T_world_object, with their Jacobians and noise information, per contact (module
    docstring).

    surface: the object's surface in its body frame; points (k, 3) [m] and inward unit normals
    (k, 3), world frame; config: σ_point [m], σ_normal [rad], contact_offset [m]; tangents:
    B (k, 3, 2), the tangent axes of the measured normals (`normal_tangents`; computed when
    None).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    normals = np.asarray(normals, dtype=float).reshape(-1, 3)
    k = len(points)
    if tangents is None:
        tangents = normal_tangents(normals)
    R = T_world_object.rotation
    local = (points - T_world_object.translation) @ R  # p = T⁻¹ c, (k, 3)
    nu, distance, S = _surface_derivatives(surface, local)
    dp = np.empty((k, 3, 6))  # ∂p/∂δ = [−I, [p]×]
    dp[:, :, 0:3] = -np.eye(3)
    dp[:, :, 3:6] = skew_matrices(local)
    BtR = tangents.mT @ R
    dnu = S @ dp
    dnu[:, :, 3:6] -= skew_matrices(nu)
    residual = np.empty((k, 3))
    residual[:, 0] = distance - config.contact_offset
    residual[:, 1:3] = np.matvec(BtR, nu)
    jacobian = np.empty((k, 3, 6))
    jacobian[:, 0] = np.matvec(dp.mT, nu)
    jacobian[:, 1:3] = BtR @ dnu
    normal_noise = BtR @ S
    normal_covariance = (
        config.contact_point_sigma** 2 * normal_noise @ normal_noise.mT
        + config.contact_normal_sigma** 2 * np.eye(2)
    )
    information = np.zeros((k, 3, 3))
    information[:, 0, 0] = config.contact_point_sigma**-2
    information[:, 1:3, 1:3] = inverse_2x2(normal_covariance)
    return ContactTerms(residual, jacobian, information)


def contact_linearisation(
    surface: Surface,
    T_world_object: pin.SE3,
    points: np.ndarray,
    normals: np.ndarray,
    config: EstimatorConfig,
    tangents: np.ndarray | None = None,
) -> Linearisation:
    """`contact_terms` stacked: r (3k,) = per contact [r_d [m], r_n (2) [-]], J (3k, 6) and
    the block-diagonal Σ⁻¹ (3k, 3k)."""
    terms = contact_terms(surface, T_world_object, points, normals, config, tangents)
    k = len(terms.residual)
    information = np.zeros((3 * k, 3 * k))
    for i, block in enumerate(terms.information):
        information[3 * i : 3 * i + 3, 3 * i : 3 * i + 3] = block
    return Linearisation(terms.residual.reshape(-1), terms.jacobian.reshape(-1, 6), information)


def sphere_centre_measurement(
    surface: Sphere, points: np.ndarray, normals: np.ndarray, config: EstimatorConfig
) -> tuple[np.ndarray, np.ndarray]:
    """The contacts of a sphere in closed form: each contact (point c, inward normal n) puts
    the sphere's centre at z = c + (ρ + contact_offset) n, with the error σ_point along n and
    √(σ_point² + (ρ + offset)² σ_normal²) across it (the point's error, and the normal's turn
    over the lever ρ); the contact residuals (r_d, r_n) of `contact_terms` are these, to first
    order. Returns their information-weighted mean z̄ (3,) [m] (world frame) and its
    information W = Σ W_i (3, 3) [1/m²]: the centre's measurement, linear in the pose."""
    lever = surface.radius + config.contact_offset
    along = config.contact_point_sigma**-2
    across = 1.0 / (config.contact_point_sigma**2 + lever**2 * config.contact_normal_sigma**2)
    centres = points + lever * normals
    # W_i = across I + (along − across) n nᵀ.
    information = len(points) * across * np.eye(3) + (along - across) * (normals.T @ normals)
    weighted = across * np.add.reduce(centres, axis=0) + (along - across) * (
        normals.T @ np.vecdot(normals, centres)
    )
    return np.linalg.solve(information, weighted), information


def pose_linearisation(
    T_world_object: pin.SE3, T_measured: pin.SE3, information: np.ndarray
) -> Linearisation:
    """r = log6(T_measured⁻¹ T_world_object) [m, rad], J = Jlog6 (6, 6) and Σ⁻¹ of a full-pose
    measurement (a camera frame, or the prediction) of information Σ⁻¹ (6, 6) [1/m², 1/rad²].
    """
    error = T_measured.actInv(T_world_object)
    return Linearisation(pin.log6(error).vector, pin.Jlog6(error), information)


class FusedPose(NamedTuple):
    """The Gauss–Newton result: the posterior `PoseEstimate` and the steps taken."""

    estimate: PoseEstimate
    iterations: int


def fuse_measurements(
    prediction: PoseEstimate,
    surface: Surface,
    points: np.ndarray,
    normals: np.ndarray,
    camera: Sequence[CameraFrame],
    config: EstimatorConfig,
) -> FusedPose:
    """The posterior of the object pose from the prediction (T̂, P̂), k contacts (points (k, 3)
    [m], inward normals (k, 3), world frame; k = 0 for none) and camera frames, by at most
    config.max_iterations Gauss–Newton steps on SE(3) from T̂ (module docstring).

    A step that raises the cost is halved (at most MAX_STEP_HALVINGS times); a step whose
    Mahalanobis length √(δᵀ H δ) is below config.step_tolerance [σ] is the last. Returns
    (T_world_object, covariance H⁻¹ (6, 6) of the last linearisation, in the object's body
    frame) and the steps taken.
    """
    camera_information = config.camera_information()
    prior_information = np.linalg.inv(prediction.covariance)
    ball = type(surface) is Sphere and len(points)
    if ball:
        centre, centre_information = sphere_centre_measurement(surface, points, normals, config)
    else:
        tangents = normal_tangents(normals)

    def linearise(T: pin.SE3) -> tuple[float, np.ndarray, np.ndarray]:
        r, J, W = pose_linearisation(T, prediction.T_world_object, prior_information)
        JtW = J.T @ W
        H = JtW @ J
        g = JtW @ r
        cost = float(r @ W @ r)
        for frame in camera:
            r, J, W = pose_linearisation(T, frame.T_world_object, camera_information)
            JtW = J.T @ W
            H += JtW @ J
            g += JtW @ r
            cost += float(r @ W @ r)
        if ball:
            # r = R c₀ + t − z (world), ∂r/∂δ = [R, −R [c₀]×].
            R = T.rotation
            r = R @ surface.centre + T.translation - centre
            J = np.empty((3, 6))
            J[:, 0:3] = R
            J[:, 3:6] = -R @ skew_matrices(surface.centre)
            JtW = J.T @ centre_information
            H += JtW @ J
            g += JtW @ r
            cost += float(r @ centre_information @ r)
        elif len(points):
            r, J, W = contact_terms(surface, T, points, normals, config, tangents)
            Wr = np.matvec(W, r)
            JtW = J.mT @ W
            H += np.add.reduce(JtW @ J, axis=0)
            g += np.add.reduce(np.matvec(J.mT, Wr), axis=0)
            cost += float(np.vecdot(r, Wr).sum())
        return cost, 0.5 * (H + H.T), g

    T = pin.SE3(prediction.T_world_object)
    cost, H, g = linearise(T)
    iterations = 0
    while iterations < config.max_iterations:
        iterations += 1
        step = -np.linalg.solve(H, g)
        length = float(np.sqrt(max(step @ H @ step, 0.0)))
        if length < config.step_tolerance:
            # Converged: a step this far inside the posterior's spread is taken as linear.
            T = T * pin.exp6(step)
            break
        scale = 1.0
        for _ in range(MAX_STEP_HALVINGS):
            trial = T * pin.exp6(scale * step)
            trial_cost, trial_H, trial_g = linearise(trial)
            if trial_cost <= cost:
                break
            scale *= 0.5
        else:
            break
        T, cost, H, g = trial, trial_cost, trial_H, trial_g
    covariance = np.linalg.inv(H)
    return FusedPose(PoseEstimate(T, 0.5 * (covariance + covariance.T)), iterations)
