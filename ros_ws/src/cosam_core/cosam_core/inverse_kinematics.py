"""Inverse kinematics of the hand on Pinocchio, within the joint limits of eq. (7).

* grasp_configuration: joint positions that put every tip sphere on the object at given
  contact coordinates η in the object's chart (the simulator's reset and the MJCF's ``home``
  keyframe); any `cosam_core.surfaces.Surface`, the ball being a `Sphere`.
* joint_velocities_for_tip_twists: velocity-level IK, θ̇ from desired tip twists V_pf
  (the output of eq. (9) / (15)), bounded by speed limits and by the position limits one
  control period ahead.

With four joints per finger, the tip-sphere centre (3 coordinates) and one rotation are free;
the tip's tilt follows from where the tip is. grasp_configuration therefore meets α_o (and the
penetration) exactly, and of (ψ, α_f) whatever the spin joint can: it minimises the tip's
orientation error in the null space of the position task.
"""

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from cosam_core.exceptions import InvalidInputError, KinematicsError, SolverError
from cosam_core.hand_model import HandModel, checked_configuration
from cosam_core.surface_kinematics import tip_pose_from_contact
from cosam_core.surfaces import SEAM_TOLERANCE, Sphere, Surface

# Initial flexion angles [rad] for the Newton iterations: elbow outward, below the ball.
_PROXIMAL_GUESS = 0.3
_DISTAL_GUESS = 0.9


@dataclass(frozen=True)
class GraspTarget:
    """What grasp_configuration was asked for, carried by KinematicsError when it fails.

    T_world_tip: wanted tip-site pose per finger; position_error: reached error [m] per finger.
    """

    T_world_tip: tuple[pin.SE3, ...]
    position_error: tuple[float, ...]


def object_surface_of(object_surface: Surface | float) -> Surface:
    """The object's Surface: `object_surface` itself, or for a radius [m] the ball `Sphere`."""
    return object_surface if isinstance(object_surface, Surface) else Sphere(object_surface)


def grasp_tip_poses(
    hand: HandModel,
    T_world_object: pin.SE3,
    object_surface: Surface | float,
    contact_coords: np.ndarray,
    penetration: float | np.ndarray = 0.0,
    object_patches: np.ndarray | None = None,
) -> list[pin.SE3]:
    """Tip-site poses T_world_tip of a grasp at contact coordinates η (closure (8) solved,
    `surface_kinematics.tip_pose_from_contact`, each tip the Sphere of its radius).

    T_world_object: object frame; object_surface: the object's Surface in that frame, or the
    ball's radius [m]; contact_coords: (k, 5) η per finger, α_o in the chart of its patch
    [chart units, rad]; penetration: tip-sphere depth into the object along its normal [m],
    scalar or (k,); object_patches: (k,) patch index of each α_o (default 0, the ball's one).
    Raises InvalidInputError naming the contact for an unknown patch or an α_o off its patch
    (outside the patch's domain, or at a chart singularity).
    """
    surface = object_surface_of(object_surface)
    k = hand.num_fingers
    eta = np.asarray(contact_coords, dtype=float)
    if eta.shape != (k, 5):
        raise InvalidInputError(f'contact_coords must be ({k}, 5), got {eta.shape}')
    if not np.isfinite(eta).all():
        raise InvalidInputError('contact_coords must be finite', eta)
    depth = np.broadcast_to(np.asarray(penetration, dtype=float), (k,))
    if not np.isfinite(depth).all():
        raise InvalidInputError('penetration must be finite [m]', penetration)
    patches = np.zeros(k, dtype=int) if object_patches is None else np.asarray(object_patches)
    if patches.shape != (k,) or not np.issubdtype(patches.dtype, np.integer):
        raise InvalidInputError(f'object_patches must be {k} patch indices', object_patches)
    poses = []
    for i in range(k):
        if not 0 <= patches[i] < len(surface.patches):
            raise InvalidInputError(
                f'contact {i + 1}: object patch {patches[i]} is unknown (the surface has '
                f'{len(surface.patches)})',
                patches[i],
            )
        patch, tip = surface.patches[patches[i]], Sphere(hand.tip_radius[i]).patches[0]
        try:
            poses.append(tip_pose_from_contact(T_world_object, eta[i], patch, tip, -depth[i]))
        except InvalidInputError as error:  # a chart singularity
            raise InvalidInputError(f'contact {i + 1}: {error}', eta[i]) from None
        excess = patch.excess(eta[i, 0:2])
        if excess > SEAM_TOLERANCE:
            raise InvalidInputError(
                f'contact {i + 1}: α_o {eta[i, 0:2].tolist()} is off the {patch.name} '
                f'(outside its domain by {excess * 1e3:.3g} mm)',
                eta[i],
            )
    return poses


def _damped_pinv(J: np.ndarray, damping: float) -> np.ndarray:
    """Jᵀ (J Jᵀ + λ² I)⁻¹ of J (..., m, n), damping λ."""
    return J.mT @ np.linalg.inv(J @ J.mT + damping**2 * np.eye(J.shape[-2]))


def _initial_finger_guess(hand: HandModel, finger: int, p_world_tip: np.ndarray) -> np.ndarray:
    """Abduction pointing the finger's plane at the target, flexion at a nominal pose."""
    sl = hand.finger_q[finger]
    jid = hand.model.getJointId(hand.joint_names[sl.start])
    p_base = hand.model.jointPlacements[jid].actInv(p_world_tip)
    # At zero abduction the distal link leans towards -x of the post frame.
    abduction = np.arctan2(-p_base[1], -p_base[0])
    guess = np.array([abduction, _PROXIMAL_GUESS, _DISTAL_GUESS, 0.0])
    return np.clip(guess, hand.q_lower[sl], hand.q_upper[sl])


def grasp_configuration(
    hand: HandModel,
    T_world_object: pin.SE3,
    object_surface: Surface | float,
    contact_coords: np.ndarray,
    penetration: float | np.ndarray = 0.0,
    q_init: np.ndarray | None = None,
    tol: float = 1e-10,
    max_iterations: int = 200,
    damping: float = 1e-6,
    object_patches: np.ndarray | None = None,
) -> np.ndarray:
    """Joint positions q [rad] (nq,) grasping the object at contact coordinates η.

    T_world_object: object pose (palm = world frame); object_surface: its Surface in the
    object frame, or the ball's radius [m]; contact_coords: (3, 5) η per finger in the
    object's chart (see grasp_tip_poses, surface_kinematics); object_patches: (3,) patch of
    each α_o (default 0); penetration: depth of each tip sphere into the object along its
    normal [m] (positive squeezes under position servos), scalar or (3,); q_init: start of
    the iterations (default: a nominal pose);
    tol: accepted tip-centre position error [m]; damping: of the least-squares steps [m].
    The tip-centre position is met to tol within the joint limits; the tip orientation given by
    (ψ, α_f) is then approached as closely as the remaining spin freedom allows.
    Raises KinematicsError (problem: GraspTarget) if a tip cannot be placed.
    """
    targets = grasp_tip_poses(
        hand, T_world_object, object_surface, contact_coords, penetration, object_patches
    )
    model, data = hand.model, hand.data
    if q_init is None:
        q = np.zeros(hand.nq)
        for i, target in enumerate(targets):
            q[hand.finger_q[i]] = _initial_finger_guess(hand, i, target.translation)
    else:
        q = np.clip(checked_configuration(hand, q_init), hand.q_lower, hand.q_upper)
    # Every finger's step at once: (k, ...) stacks of its tip errors and its 6 × 4 Jacobian.
    joints = hand.finger_indices
    lower, upper = hand.q_lower[joints], hand.q_upper[joints]
    count = hand.num_fingers
    e_p, e_R = np.empty((count, 3)), np.empty((count, 3))
    J = np.empty((count, 6, joints.shape[1]))
    for _ in range(max_iterations):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        for i, (fid, target) in enumerate(zip(hand.tip_frame_ids, targets, strict=True)):
            oMf = data.oMf[fid]
            e_p[i] = target.translation - oMf.translation
            e_R[i] = oMf.rotation @ pin.log3(oMf.rotation.T @ target.rotation)
            J[i] = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[
                :, joints[i]
            ]
        errors = np.sqrt(np.vecdot(e_p, e_p))
        J_p, J_R = J[:, 0:3], J[:, 3:6]
        # Freeze joints sitting on a limit (their column is dropped from both tasks).
        step_p = np.matvec(_damped_pinv(J_p, damping), e_p)
        q_fingers = q[joints]
        at_lower = (q_fingers <= lower + 1e-12) & (step_p < 0.0)
        at_upper = (q_fingers >= upper - 1e-12) & (step_p > 0.0)
        free = ~(at_lower | at_upper)[:, None, :]
        J_p = J_p * free
        J_R = J_R * free
        J_p_pinv = _damped_pinv(J_p, damping)
        dq1 = np.matvec(J_p_pinv, e_p)
        N = (np.eye(joints.shape[1]) - J_p_pinv @ J_p) * free
        dq2 = np.matvec(_damped_pinv(J_R @ N, 1e-3), e_R - np.matvec(J_R, dq1))
        dq = dq1 + np.matvec(N, dq2)
        # Trust region: keep Newton steps small far from the solution.
        norm = np.sqrt(np.vecdot(dq, dq))
        dq *= np.minimum(1.0, 0.3 / np.maximum(norm, 1e-300))[:, None]
        v = np.zeros(hand.nv)
        v[joints] = dq
        if np.all(errors < tol) and np.linalg.norm(v) < 1e-9:
            break
        q = np.clip(pin.integrate(model, q, v), hand.q_lower, hand.q_upper)
    pin.framesForwardKinematics(model, data, q)
    errors = np.array(
        [
            np.linalg.norm(t.translation - data.oMf[fid].translation)
            for fid, t in zip(hand.tip_frame_ids, targets, strict=True)
        ]
    )
    if np.any(errors > tol):
        worst = int(np.argmax(errors))
        raise KinematicsError(
            f'{hand.finger_names[worst]} cannot reach its grasp point: tip error '
            f'{errors[worst] * 1e3:.3f} mm (tol {tol:g} m) within the joint limits',
            GraspTarget(tuple(targets), tuple(float(e) for e in errors)),
        )
    return q


def velocity_bounds(hand: HandModel, q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Joint-speed bounds of eq. (7) [rad/s]: speed limits and the position limits dt ahead.

    q: joint positions [rad]; dt: control period [s] (> 0).
    """
    q = checked_configuration(hand, q)
    if not np.isfinite(dt) or dt <= 0.0:
        raise InvalidInputError(f'dt must be a positive period [s], got {dt}', dt)
    lower = np.maximum(-hand.v_limit, (hand.q_lower - q) / dt)
    upper = np.minimum(hand.v_limit, (hand.q_upper - q) / dt)
    # Outside a limit already: allow only motion back towards it (or none).
    lower = np.minimum(lower, np.maximum(upper, 0.0))
    upper = np.maximum(upper, np.minimum(lower, 0.0))
    return lower, upper


def joint_velocities_for_tip_twists(
    hand: HandModel,
    q: np.ndarray,
    tip_twists: np.ndarray,
    dt: float,
    weights: np.ndarray | None = None,
    reference: pin.ReferenceFrame = pin.ReferenceFrame.LOCAL,
    damping: float = 1e-3,
    solver: str = 'daqp',
) -> np.ndarray:
    """θ̇ [rad/s] (nv,) realising the tip twists V_pf_i = J_pf_i θ̇ (eq. (6)) best, within eq. (7).

    Per finger: min ‖W (J θ̇ − V)‖² + damping² ‖θ̇‖² subject to the bounds of velocity_bounds.
    q: joint positions [rad]; tip_twists: (k, 6) twists [m/s, rad/s], order [v; ω], body twists
    in the tip frames for reference LOCAL (as eq. (9) gives them) or tip-origin velocity and
    angular velocity in the palm frame for LOCAL_WORLD_ALIGNED; dt: control period [s];
    weights: (k, 6) row weights (e.g. 0 on a rotation the task leaves free), default ones;
    damping [dimensionless, per rad/s]; solver: qpsolvers back-end for the box-bounded QP.
    Integrate the result with hand_model.integrate_configuration (pin.integrate).
    """
    q = checked_configuration(hand, q)
    V = np.asarray(tip_twists, dtype=float)
    k = hand.num_fingers
    if V.shape != (k, 6) or not np.isfinite(V).all():
        raise InvalidInputError(f'tip_twists must be finite with shape ({k}, 6)', V)
    W = np.ones((k, 6)) if weights is None else np.asarray(weights, dtype=float)
    if W.shape != (k, 6) or not np.isfinite(W).all() or np.any(W < 0.0):
        raise InvalidInputError(f'weights must be non-negative with shape ({k}, 6)', W)
    import qpsolvers  # here: it loads scipy.sparse (about 0.5 s), which grasp IK users skip

    lower, upper = velocity_bounds(hand, q, dt)
    pin.computeJointJacobians(hand.model, hand.data, q)
    pin.updateFramePlacements(hand.model, hand.data)
    v = np.zeros(hand.nv)
    for i, fid in enumerate(hand.tip_frame_ids):
        sl = hand.finger_q[i]
        J = pin.getFrameJacobian(hand.model, hand.data, fid, reference)[:, sl]
        WJ = W[i][:, None] * J
        P = WJ.T @ WJ + damping**2 * np.eye(J.shape[1])
        c = -WJ.T @ (W[i] * V[i])
        x = qpsolvers.solve_qp(P, c, lb=lower[sl], ub=upper[sl], solver=solver)
        if x is None or not np.isfinite(x).all():
            raise SolverError(
                f'{solver} failed on the velocity IK of {hand.finger_names[i]}',
                (P, c, lower[sl], upper[sl]),
            )
        v[sl] = np.clip(x, lower[sl], upper[sl])
    return v
