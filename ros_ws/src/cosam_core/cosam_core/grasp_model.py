"""The grasp as the statics see it: contact frames, G, J, g_ext and limits in one problem.

`grasp_force_problem` builds the grasp force problem of eq. (1)–(4) (Problems 1 and 2) from
the hand state, the object pose and the contacts. It is the only place that problem is
assembled: the planner's Definition 1, the force optimiser and the eq. (10) baseline
(`grasp_matrices`) all call it, with the limits of the one shared model
(`cosam_core.model.GraspLimits`), so what the planner accepts the controller can realise.

Contact frames follow one convention, `cosam_core.grasp_map.contact_frame`: origin at the
contact point, z the inward normal into the object, tangents from the normal alone (what a
tactile sensor can build). Frames: world = palm frame; G is expressed in the object frame.
"""

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import Optional

import numpy as np
import pinocchio as pin

from cosam_core.contact_models import ContactModel
from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_forces import GraspForceProblem
from cosam_core.grasp_map import (
    WRENCH_BASES,
    _grasp_map,
    checked_rotations,
    contact_frame_rotations,
)
from cosam_core.hand_jacobian import _hand_jacobian, _kinematics
from cosam_core.hand_model import FingertipKinematics, HandModel, fingertip_kinematics
from cosam_core.model import GraspLimits


def contact_rotations(inward_normals_world: np.ndarray) -> np.ndarray:
    """(k, 3, 3) contact frames R_world_contact for (k, 3) inward normals (world frame).

    The convention of `cosam_core.grasp_map.contact_frame` (z = inward normal).
    """
    normals = np.asarray(inward_normals_world, dtype=float)
    if normals.ndim != 2 or normals.shape[1] != 3:
        raise InvalidInputError(f'inward normals must be (k, 3), got {normals.shape}', normals)
    return contact_frame_rotations(normals)


def object_weight_wrench(T_world_object: pin.SE3, mass: float, gravity: np.ndarray) -> np.ndarray:
    """F (6,) [N, N·m], object frame: the wrench the fingers apply to hold the object still
    against gravity, −m g (eq. (1) with F = G x).

    mass [kg]; gravity: (3,) world-frame acceleration [m/s²] (`HandModel.gravity`).
    """
    if not (np.isfinite(mass) and mass > 0.0):
        raise InvalidInputError(f'object mass must be positive [kg], got {mass!r}', mass)
    force_world = -mass * np.asarray(gravity, dtype=float)
    return np.concatenate([T_world_object.rotation.T @ force_world, np.zeros(3)])


@dataclass(frozen=True)
class GraspMatrices:
    """G (6, m) in the object frame and J (m, n), on the same contact frames, for PCWF
    contacts; R_world_contact (k, 3, 3) those frames."""

    G: np.ndarray
    J: np.ndarray
    R_world_contact: np.ndarray
    models: tuple


def grasp_matrices(
    hand: HandModel,
    q: np.ndarray,
    T_world_object: pin.SE3,
    contact_points_world: np.ndarray,
    R_world_contact: np.ndarray,
    models: Sequence[ContactModel] | None = None,
    kinematics: Optional[FingertipKinematics] = None,
) -> GraspMatrices:
    """The grasp map G of eq. (1) (object frame) and hand Jacobian J of eq. (1)/(10).

    q: joint positions [rad]; contact_points_world: (k, 3) [m]; R_world_contact: (k, 3, 3)
    contact frames (`contact_rotations`); models: k contact models (default PCWF each);
    kinematics: the `fingertip_kinematics` of q when the caller has them. The contacts are
    checked once here for both (`grasp_map` and `hand_jacobian` check the same alone).
    """
    k = hand.num_fingers
    models = (
        tuple(ContactModel.from_name(m) for m in models)
        if models is not None
        else (ContactModel.PCWF,) * k
    )
    if len(models) != k:
        raise InvalidInputError(f'need {k} contact models, got {len(models)}', models)
    points = np.asarray(contact_points_world, dtype=float)
    R_world_contact = np.asarray(R_world_contact, dtype=float)
    if points.shape != (k, 3) or R_world_contact.shape != (k, 3, 3):
        raise InvalidInputError(
            f'contact points must be ({k}, 3) and frames ({k}, 3, 3), got '
            f'{points.shape} and {R_world_contact.shape}',
            points,
        )
    if not math.isfinite(
        np.add.reduce(points, axis=None) + np.add.reduce(R_world_contact, axis=None)
    ):
        raise InvalidInputError('contact points and frames must be finite', points)
    # The tolerances of hand_jacobian (the contact frames) and grasp_map (in the object frame).
    checked_rotations(R_world_contact, 1e-9, 'R_world_contact')
    R_world_object = T_world_object.rotation
    checked_rotations(R_world_object, 1e-6, 'T_world_object.rotation')
    kinematics = _kinematics(hand, q, kinematics)
    p_object = (points - T_world_object.translation) @ R_world_object
    G = _grasp_map(p_object, R_world_object.T @ R_world_contact, models)
    J = _hand_jacobian(kinematics, points, R_world_contact, [WRENCH_BASES[m] for m in models])
    return GraspMatrices(G, J, R_world_contact, models)


def grasp_force_problem(
    hand: HandModel,
    q: np.ndarray,
    T_world_object: pin.SE3,
    contact_points_world: np.ndarray,
    R_world_contact: np.ndarray,
    wrench: np.ndarray,
    friction: float,
    limits: GraspLimits,
    min_normal_forces: np.ndarray | None = None,
    kinematics: Optional[FingertipKinematics] = None,
    previous: Optional[GraspForceProblem] = None,
) -> GraspForceProblem:
    """The grasp force problem of eq. (1)–(4) for the object wrench F = `wrench`.

    Equilibrium (1) F = G x, τ = Jᵀx + g_ext (gravity on the links, `gravity_torques`); effort
    limits (2) |τ| ≤ effort_margin · the MJCF's limits; friction cones (4) of the design
    friction μ (1 − friction_margin) (`GraspLimits.design_friction`); normal forces within
    [min_normal_force, max_normal_force] [N]. q [rad]; T_world_object: g_po; contact points
    (k, 3) [m] and frames (k, 3, 3) in the world frame; wrench (6,) [N, N·m], object frame;
    friction: the model's μ [-]; limits: the shared model's grasp limits; min_normal_forces:
    (k,) per-contact floors [N] that replace limits.min_normal_force (`slip_guard_floors`);
    kinematics: the `fingertip_kinematics` of q when the caller has them (J and g_ext are
    read from them; computed here otherwise); previous: a problem this function built for the
    same hand, friction and limits (the last sample's), whose constant data (effort limits, μ,
    contact models, weights) the new problem keeps (`GraspForceProblem.with_grasp`).
    """
    if kinematics is None:
        kinematics = fingertip_kinematics(hand, q)
    matrices = grasp_matrices(
        hand, q, T_world_object, contact_points_world, R_world_contact, kinematics=kinematics
    )
    floors = limits.min_normal_force if min_normal_forces is None else min_normal_forces
    origin = (hand, friction, limits)
    if previous is not None and _same_origin(previous.origin, origin):
        return previous.with_grasp(
            wrench, matrices.G, matrices.J, kinematics.gravity, np.asarray(floors, dtype=float)
        )
    tau_upper = limits.effort_margin * hand.effort_limit
    tau_lower = -tau_upper
    mu = np.full(hand.num_fingers, limits.design_friction(friction))
    # Read-only, so that the problem keeps these arrays instead of copying them.
    for array in (matrices.G, matrices.J, tau_lower, tau_upper, mu):
        array.setflags(write=False)
    problem = GraspForceProblem(
        F=np.asarray(wrench, dtype=float),
        G=matrices.G,
        models=matrices.models,
        mu=mu,
        J=matrices.J,
        g_ext=kinematics.gravity,
        tau_lower=tau_lower,
        tau_upper=tau_upper,
        min_normal_force=np.asarray(floors, dtype=float),
        max_normal_force=limits.max_normal_force,
    )
    problem.origin = origin
    return problem


def _same_origin(recorded: object, origin: tuple) -> bool:
    """Whether a problem's recorded (hand, friction, limits) are `origin`'s."""
    return (
        isinstance(recorded, tuple)
        and recorded[0] is origin[0]
        and recorded[1] == origin[1]
        and recorded[2] == origin[2]
    )


def slip_guard_floors(
    forces_measured: np.ndarray, in_contact: np.ndarray, friction: float, limits: GraspLimits
) -> np.ndarray:
    """Per-contact least normal forces (k,) [N] that bring a contact whose measured friction
    use exceeds `GraspLimits.slip_guard_use` back under it: max(min_normal_force,
    ‖f_t^m‖ / (μ · slip_guard_use)), at most max_normal_force.

    The real tangential forces follow the desired ones only as well as the servos and the
    model allow (a wrong mass or centre of mass, an unmodelled load); a contact measured near
    its cone then gets more squeeze before the monitor declares it slipping. Forces that track
    their design (use 1 − friction_margin < slip_guard_use) are not touched, so the optimiser
    may lower the squeeze again. forces_measured (k, 3) [N], contact frames; contacts out of
    touch keep the base floor.
    """
    forces = np.asarray(forces_measured, dtype=float)
    tangential = forces[:, :2]
    floors = np.sqrt(np.vecdot(tangential, tangential)) / (friction * limits.slip_guard_use)
    floors[~np.asarray(in_contact, dtype=bool)] = 0.0
    return np.minimum(np.maximum(floors, limits.min_normal_force), limits.max_normal_force)


def object_motion_joint_velocities(
    matrices: GraspMatrices,
    object_twist: np.ndarray,
) -> np.ndarray:
    """Eq. (10) solved by the generalised inverse: θ̇ = J⁺ Gᵀ V_po (minimum norm) [rad/s].

    object_twist: V_po, the object's body twist [m/s, rad/s], object frame. This ignores the
    contacts' motion, which is why Example 1's grasp degrades.
    """
    twist = np.asarray(object_twist, dtype=float)
    if twist.shape != (6,) or not np.isfinite(twist).all():
        raise InvalidInputError('object twist must be 6 finite numbers [m/s, rad/s]', twist)
    return np.linalg.pinv(matrices.J) @ (matrices.G.T @ twist)
