"""Compliant motion control and inverse kinematics: eq. (9), (14), (15), then the joints.

For each finger i: V_pf^K from eq. (9) given the desired object twist and contact rates, the
compliance term K_ci (F_i^d − F_i^m) of eq. (14), their sum V_pf^d of eq. (15), and the joint
velocities that realise it (damped least squares on the finger's four joints). Velocities are
[v (tip centre); ω] in the world frame; K_c is diagonal in the contact frame, so a force error
moves the tip as position-servoed fingers need.
"""

from collections.abc import Sequence
from typing import Optional

import numpy as np
import pinocchio as pin

from cosam_core.contact_kinematics import matvec
from cosam_core.exceptions import InvalidInputError
from cosam_core.hand_model import (
    FINGER_JOINTS,
    SPIN_JOINT,
    FingertipKinematics,
    HandModel,
    fingertip_kinematics,
)
from cosam_core.tip_contacts import TipContacts, fingertip_twists

VERTICAL = np.array([0.0, 0.0, 1.0])  # world z: the axis the tips roll about on the equator
# The joints of a finger that stay when its spin joint is locked (positions within the finger).
_UNLOCKED = np.array([j for j, name in enumerate(FINGER_JOINTS) if name != SPIN_JOINT])


def kinematic_tip_velocities(
    R_world_tips: np.ndarray | Sequence[pin.SE3],
    contacts: TipContacts,
    object_twist: np.ndarray,
    eta_rates: np.ndarray,
) -> np.ndarray:
    """V_pf^K (k, 6): eq. (9) solved for each fingertip (`tip_contacts.fingertip_twists`, on
    the object's surface), in the world frame.

    R_world_tips: (k, 3, 3) fingertip rotations (or the fingertip poses, pin.SE3); contacts:
    the measured contacts (η, patches, gaps; `TipContacts`); object_twist: V_po^d, body twist
    [m/s, rad/s]; eta_rates: (k, 5) η̇^d [chart units/s, rad/s].
    """
    if not isinstance(R_world_tips, np.ndarray):
        R_world_tips = np.array([T.rotation for T in R_world_tips])
    V_tip = fingertip_twists(contacts, object_twist, eta_rates)
    velocities = np.empty(V_tip.shape)
    velocities[:, :3] = matvec(R_world_tips, V_tip[:, :3])
    velocities[:, 3:] = matvec(R_world_tips, V_tip[:, 3:])
    return velocities


def compliance_velocities(
    R_world_contact: np.ndarray,
    forces_desired: np.ndarray,
    forces_measured: np.ndarray,
    in_contact: np.ndarray,
    compliance_normal: float,
    compliance_tangential: float,
    max_speed: float,
) -> np.ndarray:
    """K_c (F^d − F^m) of eq. (14) (k, 6): tip-centre velocities [m/s] from force errors.

    R_world_contact: (k, 3, 3) contact frames; forces (k, 3) [N] in them; compliance gains
    [m/(N·s)] along the normal and the tangents; each speed capped at max_speed [m/s]. A finger
    without tactile contact gets none: its force error is unknown (a sensor fault would
    otherwise drive the tip into the object).
    """
    gains = np.array([compliance_tangential, compliance_tangential, compliance_normal])
    errors = np.asarray(forces_desired, dtype=float) - forces_measured
    v = matvec(np.asarray(R_world_contact), gains * errors)
    speed = np.sqrt(np.vecdot(v, v))
    if np.maximum.reduce(speed) > max_speed:
        # Scaled down to max_speed where faster (a zero speed is never faster).
        too_fast = speed > max_speed
        v[too_fast] *= (max_speed / speed[too_fast])[:, None]
    velocities = np.zeros((len(v), 6))
    in_contact = np.asarray(in_contact, dtype=bool)
    velocities[in_contact, :3] = v[in_contact]
    return velocities


def desired_tip_velocities(kinematic: np.ndarray, compliance: np.ndarray) -> np.ndarray:
    """Eq. (15): V_pf^d = V_pf^K + K_c (F^d − F^m), (k, 6) [m/s, rad/s], world frame."""
    return np.asarray(kinematic) + np.asarray(compliance)


def tip_velocity_joint_rates(
    hand: HandModel,
    q: np.ndarray,
    tip_velocities: np.ndarray,
    damping: float,
    rotation_weight: float,
    spin_locked: bool = False,
    kinematics: Optional[FingertipKinematics] = None,
) -> np.ndarray:
    """θ̇ (nv,) [rad/s] realising the fingertip velocities (k, 6) by damped least squares.

    Per finger, the four joints realise the tip-centre velocity and the tip's rotation rate
    about the world vertical (the axis of rolling along the equator), weighted by
    rotation_weight [m/rad]; with spin_locked the three other joints realise the velocity
    alone. damping [m]: of the least squares. q [rad]; kinematics: the `fingertip_kinematics`
    of q when the caller has them. The fingers are solved together, one 4×4 (3×3) system each.
    """
    if kinematics is None:
        kinematics = fingertip_kinematics(hand, q)
    elif not kinematics.matches(q):
        raise InvalidInputError('the fingertip kinematics given are not those of q', q)
    J = kinematics.finger_jacobians  # (k, 6, 4): each finger's own joints
    tip_velocities = np.asarray(tip_velocities, dtype=float)
    qdot = np.zeros(hand.nv)
    if spin_locked:
        joints = hand.finger_indices[:, _UNLOCKED]
        qdot[joints] = damped_least_squares(J[:, :3, _UNLOCKED], tip_velocities[:, :3], damping)
        return qdot
    w = rotation_weight
    rows = np.empty((len(J), 4, J.shape[-1]))
    rows[:, :3] = J[:, :3]
    rows[:, 3] = w * (VERTICAL @ J[:, 3:])
    target = np.empty((len(J), 4))
    target[:, :3] = tip_velocities[:, :3]
    target[:, 3] = w * (tip_velocities[:, 3:] @ VERTICAL)
    qdot[hand.finger_indices] = damped_least_squares(rows, target, damping)
    return qdot


def damped_least_squares(A: np.ndarray, b: np.ndarray, damping: float) -> np.ndarray:
    """argmin ‖A x − b‖² + damping² ‖x‖² (damped least squares): A (m, n), b (m,), or stacks
    A (..., m, n), b (..., m) solved together."""
    A_T = A.mT
    normal = A_T @ A
    normal += damping**2 * _identity(A.shape[-1])
    return np.linalg.solve(normal, A_T @ b[..., None])[..., 0]


_IDENTITIES: dict = {}


def _identity(n: int) -> np.ndarray:
    """The n × n identity, made once (read-only)."""
    if n not in _IDENTITIES:
        _IDENTITIES[n] = np.eye(n)
        _IDENTITIES[n].setflags(write=False)
    return _IDENTITIES[n]
