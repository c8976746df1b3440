"""The hand Jacobian J of eq. (1) and (10): joint velocities to contact-frame fingertip velocities.

Contact frame C_i (shared with the grasp map): origin at the contact point, z = inward normal
into the object, x and y tangent (any right-handed choice; the rotation is an argument).
B_i (6×m_i) is the contact's wrench basis, [force; torque] rows, so that power is
x_iᵀ B_iᵀ V for a twist V = [v; ω] of the fingertip at the contact expressed in C_i.

J = blockdiag_i(B_iᵀ) · [Ad_{g_pc_i}⁻¹ J^s_pf_i(θ)]: the rows of J for contact i are B_iᵀ applied
to the twist, expressed in C_i, of the fingertip's material point at the contact. Then eq. (10)
reads Gᵀ V_po = J θ̇ with G_i = Ad^T_{g_oc_i⁻¹} B_i and V_po the object's body twist, and the
statics of eq. (1) τ = Jᵀ x + g_ext.
"""

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from cosam_core.exceptions import InvalidInputError
from cosam_core.hand_model import HandModel, checked_configuration


def _checked_contacts(
    hand: HandModel,
    contact_points_world: np.ndarray,
    contact_rotations_world: np.ndarray,
    wrench_bases: Sequence[np.ndarray],
    rotation_tolerance: float,
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    k = hand.num_fingers
    points = np.asarray(contact_points_world, dtype=float)
    rotations = np.asarray(contact_rotations_world, dtype=float)
    if points.shape != (k, 3) or not np.isfinite(points).all():
        raise InvalidInputError(f'contact_points_world must be finite, shape ({k}, 3)', points)
    if rotations.shape != (k, 3, 3) or not np.isfinite(rotations).all():
        raise InvalidInputError(f'contact_rotations_world must be ({k}, 3, 3)', rotations)
    for i, R in enumerate(rotations):
        if np.linalg.norm(R.T @ R - np.eye(3)) > rotation_tolerance or np.linalg.det(R) < 0:
            raise InvalidInputError(f'contact_rotations_world[{i}] is not a rotation', R)
    if len(wrench_bases) != k:
        raise InvalidInputError(f'need {k} wrench bases, got {len(wrench_bases)}', wrench_bases)
    bases = [np.asarray(B, dtype=float) for B in wrench_bases]
    for i, B in enumerate(bases):
        if B.ndim != 2 or B.shape[0] != 6 or not np.isfinite(B).all():
            raise InvalidInputError(f'wrench_bases[{i}] must be finite 6×m_i', B)
    return points, rotations, bases


def contact_point_jacobians(
    hand: HandModel,
    q: np.ndarray,
    contact_points_world: np.ndarray,
    contact_rotations_world: np.ndarray,
    rotation_tolerance: float = 1e-9,
) -> list[np.ndarray]:
    """Per finger, the 6×nv Jacobian of the fingertip twist at the contact, expressed in C_i.

    Rows: [v; ω], v the velocity of the tip's material point at the contact point, both in the
    contact frame's axes. q: joint positions [rad]; contact_points_world: (k, 3) [m] in the palm
    frame; contact_rotations_world: (k, 3, 3) rotations of C_i in the palm frame.
    """
    q = checked_configuration(hand, q)
    dummy = [np.zeros((6, 0))] * hand.num_fingers
    points, rotations, _ = _checked_contacts(
        hand, contact_points_world, contact_rotations_world, dummy, rotation_tolerance
    )
    pin.computeJointJacobians(hand.model, hand.data, q)
    pin.updateFramePlacements(hand.model, hand.data)
    jacobians = []
    for i, fid in enumerate(hand.tip_frame_ids):
        J = pin.getFrameJacobian(
            hand.model, hand.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        p_tip = hand.data.oMf[fid].translation
        # Velocity of the tip's material point at the contact: v_tip + ω × (p_c − p_tip).
        J_v = J[0:3] - pin.skew(points[i] - p_tip) @ J[3:6]
        R = rotations[i]
        jacobians.append(np.vstack([R.T @ J_v, R.T @ J[3:6]]))
    return jacobians


def hand_jacobian(
    hand: HandModel,
    q: np.ndarray,
    contact_points_world: np.ndarray,
    contact_rotations_world: np.ndarray,
    wrench_bases: Sequence[np.ndarray],
    rotation_tolerance: float = 1e-9,
) -> np.ndarray:
    """The hand Jacobian J ∈ R^{m×n} of eq. (1) and (10), m = Σ m_i, n = nv.

    q: joint positions [rad]; contact_points_world: (k, 3) contact points [m] in the palm frame;
    contact_rotations_world: (k, 3, 3) contact frames C_i (z into the object) in the palm frame;
    wrench_bases: k matrices B_i (6×m_i, [force; torque] rows, e.g. ContactModel.wrench_basis).
    Rows are ordered contact by contact, as the grasp map's columns. J θ̇ has units of the
    contact velocities [m/s] (force rows) and [rad/s] (torque rows).
    """
    points, rotations, bases = _checked_contacts(
        hand, contact_points_world, contact_rotations_world, wrench_bases, rotation_tolerance
    )
    blocks = contact_point_jacobians(hand, q, points, rotations, rotation_tolerance)
    return np.vstack([B.T @ J for B, J in zip(bases, blocks, strict=True)])
