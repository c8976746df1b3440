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
from typing import Optional

import numpy as np

from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_map import checked_rotations
from cosam_core.hand_model import (
    FingertipKinematics,
    HandModel,
    checked_configuration,
    fingertip_kinematics,
)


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
    checked_rotations(rotations, rotation_tolerance, 'contact_rotations_world')
    if len(wrench_bases) != k:
        raise InvalidInputError(f'need {k} wrench bases, got {len(wrench_bases)}', wrench_bases)
    bases = [np.asarray(B, dtype=float) for B in wrench_bases]
    for i, B in enumerate(bases):
        if B.ndim != 2 or B.shape[0] != 6 or not np.isfinite(B).all():
            raise InvalidInputError(f'wrench_bases[{i}] must be finite 6×m_i', B)
    return points, rotations, bases


def _kinematics(
    hand: HandModel, q: np.ndarray, kinematics: Optional[FingertipKinematics]
) -> FingertipKinematics:
    """The fingertip kinematics of q [rad]: `kinematics` if given (it must be of q), else
    computed."""
    if kinematics is None:
        return fingertip_kinematics(hand, q)
    q = checked_configuration(hand, q)
    if not kinematics.matches(q):
        raise InvalidInputError('the fingertip kinematics given are not those of q', q)
    return kinematics


def _contact_point_jacobians(
    kinematics: FingertipKinematics,
    points: np.ndarray,
    rotations: np.ndarray,
    angular: bool = True,
) -> np.ndarray:
    """(k, 6, nv): per finger, the twist of the tip's material point at the contact point,
    expressed in C_i, for checked points (k, 3) [m] and rotations (k, 3, 3); angular=False:
    its velocity rows alone, (k, 3, nv)."""
    J = kinematics.jacobians
    J_omega = J[:, 3:6]
    # Velocity of the tip's material point at the contact: v_tip + ω × (p_c − p_tip), i.e.
    # J_v − [p_c − p_tip]× J_ω.
    d = points - kinematics.positions
    skew = np.zeros((len(d), 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -d[:, 2], d[:, 1], -d[:, 0]
    skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = d[:, 2], -d[:, 1], d[:, 0]
    R_T = rotations.mT
    linear = R_T @ (J[:, 0:3] - skew @ J_omega)
    if not angular:
        return linear
    blocks = np.empty(J.shape)
    blocks[:, 0:3] = linear
    blocks[:, 3:6] = R_T @ J_omega
    return blocks


def contact_point_jacobians(
    hand: HandModel,
    q: np.ndarray,
    contact_points_world: np.ndarray,
    contact_rotations_world: np.ndarray,
    rotation_tolerance: float = 1e-9,
    kinematics: Optional[FingertipKinematics] = None,
) -> list[np.ndarray]:
    """Per finger, the 6×nv Jacobian of the fingertip twist at the contact, expressed in C_i.

    Rows: [v; ω], v the velocity of the tip's material point at the contact point, both in the
    contact frame's axes. q: joint positions [rad]; contact_points_world: (k, 3) [m] in the palm
    frame; contact_rotations_world: (k, 3, 3) rotations of C_i in the palm frame; kinematics:
    the `fingertip_kinematics` of q when the caller has them (computed otherwise).
    """
    kinematics = _kinematics(hand, q, kinematics)
    dummy = [np.zeros((6, 0))] * hand.num_fingers
    points, rotations, _ = _checked_contacts(
        hand, contact_points_world, contact_rotations_world, dummy, rotation_tolerance
    )
    return list(_contact_point_jacobians(kinematics, points, rotations))


def hand_jacobian(
    hand: HandModel,
    q: np.ndarray,
    contact_points_world: np.ndarray,
    contact_rotations_world: np.ndarray,
    wrench_bases: Sequence[np.ndarray],
    rotation_tolerance: float = 1e-9,
    kinematics: Optional[FingertipKinematics] = None,
) -> np.ndarray:
    """The hand Jacobian J ∈ R^{m×n} of eq. (1) and (10), m = Σ m_i, n = nv.

    q: joint positions [rad]; contact_points_world: (k, 3) contact points [m] in the palm frame;
    contact_rotations_world: (k, 3, 3) contact frames C_i (z into the object) in the palm frame;
    wrench_bases: k matrices B_i (6×m_i, [force; torque] rows, e.g. ContactModel.wrench_basis).
    Rows are ordered contact by contact, as the grasp map's columns. J θ̇ has units of the
    contact velocities [m/s] (force rows) and [rad/s] (torque rows). kinematics: the
    `fingertip_kinematics` of q when the caller has them (computed otherwise).
    """
    kinematics = _kinematics(hand, q, kinematics)
    points, rotations, bases = _checked_contacts(
        hand, contact_points_world, contact_rotations_world, wrench_bases, rotation_tolerance
    )
    return _hand_jacobian(kinematics, points, rotations, bases)


def _hand_jacobian(
    kinematics: FingertipKinematics,
    points: np.ndarray,
    rotations: np.ndarray,
    bases: Sequence[np.ndarray],
) -> np.ndarray:
    """`hand_jacobian` of checked contacts: points (k, 3) [m], rotations (k, 3, 3), k wrench
    bases (6, m_i)."""
    B = bases[0]
    if all(other is B or np.array_equal(other, B) for other in bases):
        # One contact model for all: B_iᵀ for the whole stack in one product; without torque
        # rows in B (point contacts) only the contact points' velocities are needed.
        if not B[3:].any():
            linear = _contact_point_jacobians(kinematics, points, rotations, angular=False)
            return (B[:3].T @ linear).reshape(-1, linear.shape[-1])
        blocks = _contact_point_jacobians(kinematics, points, rotations)
        return (B.T @ blocks).reshape(-1, blocks.shape[-1])
    blocks = _contact_point_jacobians(kinematics, points, rotations)
    return np.vstack([B.T @ J for B, J in zip(bases, blocks, strict=True)])
