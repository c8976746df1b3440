"""Grasp odometry: the object's motion implied by the fingertips' motion through rolling
contacts (paper §2.2, eq. (9)–(10)), the prediction step of the estimator.

Eq. (9), V_po = Ad_{g_fo}⁻¹ V_pf + T(η) η̇, holds for each finger i; under rolling without
slip (a point contact with friction, PCWF) the relative motion T(η) η̇ of tip and object is a
rotation about the contact point, so it has no velocity there, and projecting eq. (9) on the
contact's translational directions (the wrench basis of a PCWF contact) leaves eq. (10),
G_iᵀ V_po = J_i θ̇: the object's material point at the contact moves with the tip's. In the
world frame, with spatial twists ξ = [v; ω] (ξ_o = Ad_{g_po} V_po of the object,
ξ_i = Ad_{g_pf_i} V_pf_i of tip i) and the contact point c_i,

    [I, −[c_i]×] ξ_o = [I, −[c_i]×] ξ_i        (3 rows per contact; v + ω × c is the velocity
                                                  of the point at c of a body moving at ξ)

(`object_twist_from_fingertips`, exact for instantaneous twists). Between samples k−1 and k
the estimator knows the tip poses, not their twists: each tip's spatial displacement
ζ_i = log6(T_tip_i(k) T_tip_i(k−1)⁻¹) is a constant twist over the step, and the object's is
ζ_o = Ad_{T_world_object(k−1)} δ, T_world_object(k) = T_world_object(k−1) · exp6(δ). The rows
are linear in c, so the mean of the equations at the step's two ends is the equation at the
mean contact point c̄_i = (c_i(k−1) + c_i(k))/2:

    [I, −[c̄_i]×] (Ad_{T_world_object(k−1)} δ − ζ_i) = 0      [m]          (`grasp_odometry`)

exact when object and tips move at constant twists over the step (the contact velocities then
agree at both ends), and the midpoint rule of the integrated eq. (10) otherwise: its error is
O(Δt³) a step, O(Δt²) over a path. Three contacts not on a line fix δ; two leave the rotation
about the line through them, one or none leave more.

Noise of each contact's 3 rows: slip, σ² = contact_slip_density² Δt per axis, and the contact
points' error, which moves the rows by [Δω_i]× δc̄ (Δω_i = ω_o − ω_i, the angular displacement
of the object relative to the tip): σ_point² [Δω_i]×[Δω_i]×ᵀ. Each measured point serves two
consecutive steps, so its full σ_point² is counted (not the σ_point²/2 of a mean of two). Δω
comes from a first solve that takes the object as not turning (Δω_i = −ω_i). Directions the
contacts do not observe get a zero-mean prior of σ = unobserved_speed Δt (translation of the
object origin) and unobserved_angular_speed Δt (rotation): in the prior's metric,
eigen-directions whose contact information is at least the prior's are taken from the contacts
alone (no shrinkage of the motion they see), the others from contacts and prior combined.

Prediction (`predict`): T̂ = T · exp6(δ), P̂ = P + J Σ_δ Jᵀ + diag(q_t² I, q_r² I) Δt with
J = Jexp6(δ), Σ_δ the covariance of δ above and q the walk densities. The error of the
estimate carries over unchanged in the body frame (the odometry measures the object's motion
in the world, which does not depend on where the estimate puts the object), so no transition
matrix multiplies P.
"""

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_core.object_estimation._algebra import skew_matrices
from cosam_core.object_estimation.config import EstimatorConfig, PoseEstimate

# Relative singular value below which the rows of `object_twist_from_fingertips` are rank
# deficient (the contacts do not fix the object twist).
RANK_TOLERANCE = 1e-9
_IDENTITY_3, _IDENTITY_6 = np.eye(3), np.eye(6)


def point_velocity_rows(point: np.ndarray) -> np.ndarray:
    """[I, −[c]×] (3, 6): the velocity [m/s] of the material point at c (3,) [m] of a body
    moving at the spatial twist ξ = [v; ω] (same frame as c) is [I, −[c]×] ξ = v + ω × c."""
    return np.hstack([np.eye(3), -skew_matrices(np.asarray(point, dtype=float))])


def _checked_points(points: np.ndarray, count: int, name: str) -> np.ndarray:
    array = np.asarray(points, dtype=float)
    if array.shape != (count, 3) or not np.isfinite(array).all():
        raise InvalidInputError(f'{name} must be ({count}, 3) finite points [m]', points)
    return array


def object_twist_from_fingertips(
    T_world_object: pin.SE3,
    T_world_tips: Sequence[pin.SE3],
    V_tips: np.ndarray,
    contact_points: np.ndarray,
) -> np.ndarray:
    """Eq. (10) solved for the object in least squares: the object body twist V_po [m/s, rad/s]
    (object frame) whose velocity at each contact point equals the tip's (rolling, no slip).

    T_world_tips: the k tip frames g_pf_i; V_tips (k, 6): their body twists V_pf_i (tip frames)
    [m/s, rad/s], e.g. J_pf_i θ̇ (eq. (6)); contact_points (k, 3) [m], world frame. Raises
    KinematicsError when the contacts do not fix V_po (fewer than three, or on a line).
    """
    k = len(T_world_tips)
    points = _checked_points(contact_points, k, 'contact_points')
    V = np.asarray(V_tips, dtype=float)
    if V.shape != (k, 6) or not np.isfinite(V).all():
        raise InvalidInputError(f'V_tips must be ({k}, 6) finite twists', V_tips)
    A = (
        np.vstack([point_velocity_rows(c) @ T_world_object.action for c in points])
        if k
        else np.zeros((0, 6))
    )
    b = (
        np.concatenate(
            [
                point_velocity_rows(c) @ T.action @ v
                for c, T, v in zip(points, T_world_tips, V, strict=True)
            ]
        )
        if k
        else np.zeros(0)
    )
    singular = np.linalg.svd(A, compute_uv=False) if k else np.zeros(1)
    if len(singular) < 6 or singular[-1] <= RANK_TOLERANCE * max(singular[0], 1.0):
        raise KinematicsError(
            f'{k} contacts do not fix the object twist (eq. (10) rank '
            f'{int(np.sum(singular > RANK_TOLERANCE * singular[0]))} < 6)',
            (A, b),
        )
    return np.linalg.lstsq(A, b, rcond=None)[0]


class OdometryStep(NamedTuple):
    """The object's body displacement δ (6,) over a step [m, rad] (T(k) = T(k−1) · exp6(δ)),
    its covariance Σ_δ (6, 6) [m², rad²] and the number of contacts that carried it."""

    displacement: np.ndarray
    covariance: np.ndarray
    contacts: int


def grasp_odometry(
    T_world_object: pin.SE3,
    tips_before: Sequence[pin.SE3],
    tips_after: Sequence[pin.SE3],
    points_before: np.ndarray,
    points_after: np.ndarray,
    dt: float,
    config: EstimatorConfig,
    rotation_guess: np.ndarray | None = None,
) -> OdometryStep:
    """The object's displacement over one step from k fingertips in rolling contact at both
    ends (module docstring: the midpoint form of eq. (10) and its noise).

    T_world_object: the object pose at the step's start; tips_before/after: the k tip frames
    g_pf_i at the start and end (forward kinematics, eq. (5)); points_before/after (k, 3) [m]:
    their measured contact points, world frame; dt: the step's duration [s] (> 0); config:
    slip density [m/√s], σ_point [m], unobserved speeds [m/s, rad/s]. k may be 0 (the prior
    alone: no motion, σ = speed · dt). rotation_guess (3,) [rad]: the object's angular
    displacement over the step expected beforehand (body frame, e.g. the last step's, scaled
    to dt), which sets the contact points' share of the noise in one solve; None: a first
    solve that takes the object as not turning gives it.
    """
    k = len(tips_before)
    if len(tips_after) != k:
        raise InvalidInputError('tips_before and tips_after must hold the same fingers')
    if not (np.isfinite(dt) and dt > 0.0):
        raise InvalidInputError(f'dt must be a positive time [s], got {dt!r}', dt)
    midpoints = 0.5 * (
        _checked_points(points_before, k, 'points_before')
        + _checked_points(points_after, k, 'points_after')
    )
    prior_sigma = np.array(
        [config.unobserved_speed * dt] * 3 + [config.unobserved_angular_speed * dt] * 3
    )
    if k == 0:
        return OdometryStep(np.zeros(6), np.diag(prior_sigma**2), 0)
    R_object, p_object = T_world_object.rotation, T_world_object.translation
    zeta = np.array(
        [
            pin.log6(after * before.inverse()).vector
            for before, after in zip(tips_before, tips_after, strict=True)
        ]
    )
    # [I, −[c̄]×] Ad_T = [R, [p − c̄]× R] (k, 3, 6); [I, −[c̄]×] ζ = ζ_v + ζ_ω × c̄ (k, 3).
    rows = np.empty((k, 3, 6))
    rows[:, :, 0:3] = R_object
    rows[:, :, 3:6] = skew_matrices(p_object - midpoints) @ R_object
    targets = zeta[:, 0:3] + np.matvec(skew_matrices(zeta[:, 3:6]), midpoints)
    slip = config.contact_slip_density**2 * dt
    point_variance = config.contact_point_sigma**2
    # Without a guess, a first pass with the tips' own rotation as Δω gives one.
    if rotation_guess is None:
        omega_object, passes = np.zeros(3), 2
    else:
        omega_object, passes = np.asarray(rotation_guess, dtype=float), 1
    for _ in range(passes):
        # W = (slip I + σ² [a]×[a]×ᵀ)⁻¹ = (I + (σ²/slip) a aᵀ) / (slip + σ² ‖a‖²), a = Δω.
        a = R_object @ omega_object - zeta[:, 3:6]
        W = _IDENTITY_3 + (point_variance / slip) * (a[:, :, None] * a[:, None, :])
        W /= (slip + point_variance * np.vecdot(a, a))[:, None, None]
        WA = W @ rows
        H = np.add.reduce(rows.mT @ WA, axis=0)
        b = np.add.reduce(np.matvec(WA.mT, targets), axis=0)
        displacement, sigma = _solve_with_prior(H, b, prior_sigma)
        omega_object = displacement[3:6]
    return OdometryStep(displacement, sigma, k)


def _solve_with_prior(
    H: np.ndarray, b: np.ndarray, prior_sigma: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """δ and Σ_δ from the contacts' information H δ = b and a zero-mean prior of σ
    prior_sigma (6,): eigen-directions (in the prior's metric) with at least the prior's
    information from the contacts alone, the others combined with the prior."""
    scaled_H = prior_sigma[:, None] * H * prior_sigma[None, :]
    scaled_H = 0.5 * (scaled_H + scaled_H.T)
    try:
        # Every eigenvalue >= 1 (the usual case: three contacts): the contacts alone.
        np.linalg.cholesky(scaled_H - _IDENTITY_6)
        sigma = np.linalg.inv(H)
        return sigma @ b, 0.5 * (sigma + sigma.T)
    except np.linalg.LinAlgError:
        pass
    eigenvalues, U = np.linalg.eigh(scaled_H)
    eigenvalues = np.maximum(eigenvalues, 0.0)
    information = np.where(eigenvalues >= 1.0, eigenvalues, eigenvalues + 1.0)
    y = (U.T @ (prior_sigma * b)) / information
    displacement = prior_sigma * (U @ y)
    sigma = (prior_sigma[:, None] * (U / information) @ U.T) * prior_sigma[None, :]
    return displacement, 0.5 * (sigma + sigma.T)


def predict(
    estimate: PoseEstimate, step: OdometryStep, dt: float, config: EstimatorConfig
) -> PoseEstimate:
    """The prediction (T̂, P̂) of the next sample from the estimate (T, P) and the odometry
    step over dt [s] (module docstring): T̂ = T · exp6(δ),
    P̂ = P + Jexp6(δ) Σ_δ Jexp6(δ)ᵀ + diag(q_t² I, q_r² I) dt."""
    motion = pin.Motion(step.displacement)
    J = pin.Jexp6(motion)
    walk = (
        np.array([config.translation_walk_density**2] * 3 + [config.rotation_walk_density**2] * 3)
        * dt
    )
    covariance = estimate.covariance + J @ step.covariance @ J.T + np.diag(walk)
    return PoseEstimate(
        estimate.T_world_object * pin.exp6(motion), 0.5 * (covariance + covariance.T)
    )
