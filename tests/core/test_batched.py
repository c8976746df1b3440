"""The per-sample mathematics computed for all fingers at once equals the per-finger reference.

Each batched form (one numpy call for the three fingers) is checked against a reference
computed here, finger by finger, from the Pinocchio API or the paper's formulas directly.
"""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from cosam_controller.blocks import CompliantMotionControl, GraspForceOptimizer, MeasuredGrasp
from cosam_controller.servo import servo_gains
from cosam_core.compliant_motion import (
    compliance_velocities,
    damped_least_squares,
    kinematic_tip_velocities,
    tip_velocity_joint_rates,
)
from cosam_core.contact_kinematics import (
    contact_coordinates,
    contact_coordinates_of_tips,
    contact_points_of_tips,
    cross,
    fingertip_twist,
    relative_pose,
    relative_pose_jacobian,
    relative_poses,
    rolling_contact_rates,
    tip_pose_from_contact,
    wrap_angle,
)
from cosam_core.contact_models import ContactModel
from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_forces import solve_grasp_forces
from cosam_core.grasp_map import contact_frame, contact_frames, grasp_map, wrench_transform
from cosam_core.grasp_model import (
    contact_rotations,
    grasp_force_problem,
    object_weight_wrench,
)
from cosam_core.grasp_quality import (
    contact_triangle_quality_gradient,
    triangle_area_gradient,
    triangle_area_gradient_in_coordinates,
)
from cosam_core.hand_jacobian import contact_point_jacobians, hand_jacobian
from cosam_core.hand_model import fingertip_kinematics
from cosam_core.inverse_kinematics import grasp_configuration
from cosam_core.surfaces import Sphere
from cosam_core.tip_contacts import TipContacts
import models

R, r = 0.035, 0.01


def _random_eta(rng: np.random.Generator, k: int = 3) -> np.ndarray:
    return rng.uniform(
        [-1.3, -np.pi, -np.pi, -1.3, -np.pi], [1.3, np.pi, np.pi, 1.3, np.pi], size=(k, 5)
    )


def _gauss(alpha: np.ndarray) -> np.ndarray:
    """The Gauss frame at α = (u, v) by its definition: east, north, outward normal."""
    u, v = alpha
    return np.column_stack(
        [
            [-np.sin(v), np.cos(v), 0.0],
            [-np.sin(u) * np.cos(v), -np.sin(u) * np.sin(v), np.cos(u)],
            [np.cos(u) * np.cos(v), np.cos(u) * np.sin(v), np.sin(u)],
        ]
    )


def _grasp(hand, eta=models.SECTION5_INITIAL_ETA):
    ball = models.ball_pose(models.SECTION5_BALL_START)
    radius = models.MODEL.object.radius
    return ball, radius, grasp_configuration(hand, ball, radius, eta, penetration=1e-3)


def test_fingertip_kinematics_are_pinocchios() -> None:
    hand = models.hand()
    rng = np.random.default_rng(1)
    q = rng.uniform(hand.q_lower, hand.q_upper)
    kinematics = fingertip_kinematics(hand, q)
    model = hand.model
    data = model.createData()  # the reference on data of its own
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    for i, fid in enumerate(hand.tip_frame_ids):
        np.testing.assert_array_equal(kinematics.positions[i], data.oMf[fid].translation)
        np.testing.assert_array_equal(kinematics.rotations[i], data.oMf[fid].rotation)
        J = pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        np.testing.assert_array_equal(kinematics.jacobians[i], J)
        np.testing.assert_array_equal(kinematics.finger_jacobians[i], J[:, hand.finger_q[i]])
    np.testing.assert_array_equal(
        kinematics.gravity, pin.computeGeneralizedGravity(model, model.createData(), q)
    )
    for pose, reference in zip(
        kinematics.poses(), [data.oMf[f] for f in hand.tip_frame_ids], strict=True
    ):
        assert pose.isApprox(reference, 0.0)
    assert kinematics.matches(q) and not kinematics.matches(q + 1e-9)
    assert not kinematics.jacobians.flags.writeable


def test_contact_geometry_of_all_tips_equals_each_tip() -> None:
    rng = np.random.default_rng(2)
    for _ in range(20):
        ball = pin.SE3.Random()
        eta = _random_eta(rng)
        gaps = rng.uniform(-0.003, 0.01, size=3)
        radii = np.array([0.01, 0.012, 0.009])
        tips = [
            tip_pose_from_contact(ball, e, R, ri, g)
            for e, ri, g in zip(eta, radii, gaps, strict=True)
        ]
        R_tips = np.array([t.rotation for t in tips])
        p_tips = np.array([t.translation for t in tips])
        batched = contact_coordinates_of_tips(ball, R_tips, p_tips, R, radii)
        points, normals, got_gaps = contact_points_of_tips(ball.translation, p_tips, R, radii)
        np.testing.assert_allclose(wrap_angle(batched - eta), 0.0, atol=1e-9)
        for i, tip in enumerate(tips):
            np.testing.assert_allclose(
                batched[i], contact_coordinates(ball, tip, R, radii[i]), atol=1e-14
            )
            # The reference from the definitions: the line of centres, midway between surfaces.
            outward = tip.translation - ball.translation
            distance = np.linalg.norm(outward)
            np.testing.assert_allclose(got_gaps[i], distance - R - radii[i], atol=1e-15)
            np.testing.assert_allclose(normals[i], -outward / distance, atol=1e-15)
            np.testing.assert_allclose(
                points[i],
                ball.translation + (R + 0.5 * (distance - R - radii[i])) * outward / distance,
                atol=1e-15,
            )
            np.testing.assert_allclose(got_gaps[i], gaps[i], atol=1e-12)


def test_relative_poses_and_jacobians_of_many_contacts() -> None:
    rng = np.random.default_rng(3)
    eta = _random_eta(rng, 4)
    gaps = rng.uniform(-0.002, 0.005, size=4)
    rotations, positions = relative_poses(eta, R, r, gaps)
    J = relative_pose_jacobian(eta, R, r)
    for i, e in enumerate(eta):
        # g_of by its definition: centre along the object's normal at α_o, rotation
        # R_o_Lo R(ψ) R_f_Lfᵀ.
        psi = np.array(
            [
                [np.cos(e[2]), -np.sin(e[2]), 0.0],
                [-np.sin(e[2]), -np.cos(e[2]), 0.0],
                [0.0, 0.0, -1.0],
            ]
        )
        np.testing.assert_allclose(
            rotations[i], _gauss(e[0:2]) @ psi @ _gauss(e[3:5]).T, atol=1e-14
        )
        np.testing.assert_allclose(
            positions[i], (R + r + gaps[i]) * _gauss(e[0:2])[:, 2], atol=1e-15
        )
        assert relative_pose(e, R, r, gaps[i]).isApprox(pin.SE3(rotations[i], positions[i]), 1e-14)
        np.testing.assert_allclose(J[i], relative_pose_jacobian(e, R, r), atol=1e-15)


def test_fingertip_twists_and_rolling_rates_of_all_fingers() -> None:
    rng = np.random.default_rng(4)
    for _ in range(20):
        eta = _random_eta(rng)
        V_po = rng.normal(size=6) * 0.1
        eta_rate = rng.normal(size=(3, 5))
        radii = np.array([0.01, 0.011, 0.012])
        gaps = rng.uniform(-0.002, 0.002, size=3)
        twists = fingertip_twist(eta, V_po, eta_rate, R, radii, gaps)
        alpha_rate = rng.normal(size=(3, 2))
        rolling = rolling_contact_rates(eta, alpha_rate, 0.0, R, radii)
        for i in range(3):
            # Eq. (9) solved with Pinocchio's adjoint: V_pf = Ad_{g_fo} V_po + J η̇.
            g_of = relative_pose(eta[i], R, radii[i], gaps[i])
            J = relative_pose_jacobian(eta[i], R, radii[i], gaps[i])
            expected = g_of.actInv(pin.Motion(V_po)).vector + J @ eta_rate[i]
            np.testing.assert_allclose(twists[i], expected, atol=1e-13)
            np.testing.assert_allclose(
                twists[i],
                fingertip_twist(eta[i], V_po, eta_rate[i], R, radii[i], gaps[i]),
                atol=1e-15,
            )
            np.testing.assert_allclose(
                rolling[i],
                rolling_contact_rates(eta[i], alpha_rate[i], 0.0, R, radii[i]),
                atol=1e-15,
            )
            # Rolling moves α_o as asked, and the tip's contact point does not slip.
            np.testing.assert_allclose(rolling[i, 0:2], alpha_rate[i], atol=1e-12)
            V = (
                J @ rolling[i]
                if gaps[i] == 0.0
                else relative_pose_jacobian(eta[i], R, radii[i]) @ rolling[i]
            )
            contact_in_tip = radii[i] * _gauss(eta[i, 3:5])[:, 2]
            np.testing.assert_allclose(V[:3] + np.cross(V[3:], contact_in_tip), 0.0, atol=1e-12)


def test_hand_jacobian_from_the_shared_kinematics_is_pinocchios() -> None:
    hand = models.hand()
    ball, radius, q = _grasp(hand)
    kinematics = fingertip_kinematics(hand, q)
    points, normals, _ = contact_points_of_tips(
        ball.translation, kinematics.positions, radius, hand.tip_radii
    )
    rotations = contact_rotations(normals)
    data = hand.model.createData()
    pin.computeJointJacobians(hand.model, data, q)
    pin.updateFramePlacements(hand.model, data)
    blocks = contact_point_jacobians(hand, q, points, rotations, kinematics=kinematics)
    for i, fid in enumerate(hand.tip_frame_ids):
        J = pin.getFrameJacobian(hand.model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        J_v = J[0:3] - pin.skew(points[i] - data.oMf[fid].translation) @ J[3:6]
        expected = np.vstack([rotations[i].T @ J_v, rotations[i].T @ J[3:6]])
        np.testing.assert_allclose(blocks[i], expected, atol=1e-15)
    for contact_models in (
        [ContactModel.PCWF] * 3,
        [ContactModel.PCWF, ContactModel.SOFT_FINGER, ContactModel.FRICTIONLESS],
    ):
        bases = [m.wrench_basis for m in contact_models]
        J = hand_jacobian(hand, q, points, rotations, bases, kinematics=kinematics)
        np.testing.assert_allclose(
            J, np.vstack([B.T @ b for B, b in zip(bases, blocks, strict=True)]), atol=1e-15
        )
        np.testing.assert_array_equal(J, hand_jacobian(hand, q, points, rotations, bases))
    with pytest.raises(Exception, match='not those of q'):
        hand_jacobian(hand, q + 0.01, points, rotations, bases, kinematics=kinematics)


@pytest.mark.parametrize(
    'contact_models',
    [
        [ContactModel.PCWF] * 3,
        [ContactModel.SOFT_FINGER] * 3,
        [ContactModel.FRICTIONLESS, ContactModel.PCWF, ContactModel.SOFT_FINGER],
    ],
)
def test_grasp_map_of_all_contacts_is_pinocchios_wrench_action(contact_models) -> None:
    rng = np.random.default_rng(5)
    placements = [pin.SE3.Random() for _ in range(3)]
    p_oc = np.array([g.translation for g in placements])
    R_oc = np.array([g.rotation for g in placements])
    G = grasp_map(p_oc, R_oc, contact_models)
    transforms = wrench_transform(R_oc, p_oc)
    column = 0
    for i, model in enumerate(contact_models):
        np.testing.assert_array_equal(transforms[i], wrench_transform(R_oc[i], p_oc[i]))
        for basis_column in model.wrench_basis.T:
            expected = placements[i].act(pin.Force(basis_column[:3], basis_column[3:])).vector
            np.testing.assert_allclose(G[:, column], expected, atol=1e-14)
            column += 1
    assert column == G.shape[1] and G.flags.c_contiguous
    del rng


def test_contact_frames_of_all_contacts_equal_each_frame() -> None:
    rng = np.random.default_rng(6)
    normals = np.vstack([rng.normal(size=(20, 3)), [[0, 0, 1.0], [0.1, 0, -1.0]]])
    points = rng.normal(size=normals.shape)
    p_oc, R_oc = contact_frames(points, normals)
    for i in range(len(normals)):
        p, R_i = contact_frame(points[i], normals[i])
        np.testing.assert_array_equal(p_oc[i], p)
        np.testing.assert_array_equal(R_oc[i], R_i)
        # The convention by its definition: z the unit normal, x = e × z normalised.
        z = normals[i] / np.linalg.norm(normals[i])
        helper = np.array([1.0, 0, 0]) if abs(z[2]) > 0.9 else np.array([0, 0, 1.0])
        x = np.cross(helper, z)
        np.testing.assert_allclose(
            R_i,
            np.column_stack([x / np.linalg.norm(x), np.cross(z, x / np.linalg.norm(x)), z]),
            atol=1e-15,
        )
    np.testing.assert_array_equal(contact_rotations(normals), R_oc)
    np.testing.assert_array_equal(cross(points, normals), np.cross(points, normals))


def test_compliant_motion_of_all_fingers_equals_each_finger() -> None:
    hand = models.hand()
    ball, radius, q = _grasp(hand)
    kinematics = fingertip_kinematics(hand, q)
    rng = np.random.default_rng(7)
    tips = rng.normal(scale=0.01, size=(3, 6))
    rotations = np.array([pin.exp3(rng.normal(size=3)) for _ in range(3)])
    desired, measured = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    in_contact = np.array([True, False, True])
    gains, cap = np.array([0.01, 0.01, 0.02]), 0.015
    velocities = compliance_velocities(rotations, desired, measured, in_contact, 0.02, 0.01, cap)
    for i in range(3):
        v = rotations[i] @ (gains * (desired[i] - measured[i]))
        if np.linalg.norm(v) > cap:
            v *= cap / np.linalg.norm(v)
        np.testing.assert_allclose(velocities[i, :3], v if in_contact[i] else 0.0, atol=1e-16)
        np.testing.assert_array_equal(velocities[i, 3:], 0.0)
    damping, w = 1e-3, 0.01
    data = hand.model.createData()
    pin.computeJointJacobians(hand.model, data, q)
    pin.updateFramePlacements(hand.model, data)
    for locked in (False, True):
        qdot = tip_velocity_joint_rates(hand, q, tips, damping, w, locked, kinematics)
        np.testing.assert_array_equal(
            qdot, tip_velocity_joint_rates(hand, q, tips, damping, w, locked)
        )
        for i, fid in enumerate(hand.tip_frame_ids):
            J = pin.getFrameJacobian(hand.model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
            joints = [
                j
                for j in range(hand.finger_q[i].start, hand.finger_q[i].stop)
                if not (locked and j in hand.spin_indices)
            ]
            if locked:
                A, b = J[:3, joints], tips[i, :3]
            else:
                A = np.vstack([J[:3, joints], w * J[5, joints]])
                b = np.append(tips[i, :3], w * tips[i, 5])
            expected = np.linalg.solve(A.T @ A + damping**2 * np.eye(len(joints)), A.T @ b)
            np.testing.assert_allclose(qdot[joints], expected, rtol=1e-10, atol=1e-12)
    A = rng.normal(size=(3, 4, 4))
    b = rng.normal(size=(3, 4))
    stacked = damped_least_squares(A, b, 0.1)
    for i in range(3):
        np.testing.assert_allclose(stacked[i], damped_least_squares(A[i], b[i], 0.1), atol=1e-14)
    eta = contact_coordinates_of_tips(
        ball, kinematics.rotations, kinematics.positions, radius, hand.tip_radii
    )
    gaps = contact_points_of_tips(ball.translation, kinematics.positions, radius, hand.tip_radii)[
        2
    ]
    V_po, rates = rng.normal(size=6) * 0.01, rng.normal(size=(3, 5)) * 0.01
    contacts = TipContacts.checked(Sphere(radius), hand.tip_radii, eta, gaps=gaps)
    world = kinematic_tip_velocities(kinematics.rotations, contacts, V_po, rates)
    np.testing.assert_array_equal(
        world, kinematic_tip_velocities(kinematics.poses(), contacts, V_po, rates)
    )
    for i, T_world_tip in enumerate(kinematics.poses()):
        V = fingertip_twist(eta[i], V_po, rates[i], radius, hand.tip_radius[i], gaps[i])
        np.testing.assert_allclose(
            world[i],
            np.concatenate([T_world_tip.rotation @ V[:3], T_world_tip.rotation @ V[3:]]),
            atol=1e-15,
        )


def test_quality_gradient_with_stacked_point_jacobians() -> None:
    rng = np.random.default_rng(8)
    alpha = rng.uniform([-0.3, -np.pi], [0.3, np.pi], size=(3, 2))
    points = R * np.array([_gauss(a)[:, 2] for a in alpha])
    jacobians = [
        R * np.column_stack([_gauss(a)[:, 1], np.cos(a[0]) * _gauss(a)[:, 0]]) for a in alpha
    ]
    np.testing.assert_allclose(
        triangle_area_gradient_in_coordinates(points, np.array(jacobians)),
        triangle_area_gradient_in_coordinates(points, jacobians),
        atol=1e-18,
    )
    normal = np.cross(points[1] - points[0], points[2] - points[0])
    u = normal / np.linalg.norm(normal)
    expected = [0.5 * np.cross(u, points[(i + 2) % 3] - points[(i + 1) % 3]) for i in range(3)]
    np.testing.assert_allclose(triangle_area_gradient(points), expected, atol=1e-18)
    gradient = contact_triangle_quality_gradient(alpha, R)
    area = 3.0 * np.sqrt(3.0) / 4.0 * R**2
    np.testing.assert_allclose(
        gradient.reshape(-1),
        triangle_area_gradient_in_coordinates(points, jacobians) / area,
        atol=1e-14,
    )


def test_measured_grasp_shares_one_kinematics_with_every_block() -> None:
    hand = models.hand()
    ball, radius, q = _grasp(hand)
    forces = np.tile([0.0, 0.0, 1.0], (3, 1))
    grasp = MeasuredGrasp.from_measurements(
        hand, q, ball, Sphere(radius), forces, np.ones(3, bool)
    )
    np.testing.assert_array_equal(grasp.kinematics.q, q)
    for i, tip in enumerate(grasp.kinematics.poses()):
        np.testing.assert_allclose(
            grasp.eta[i], contact_coordinates(ball, tip, radius, hand.tip_radius[i]), atol=1e-14
        )
    # The force problem on the shared kinematics is the one built from q alone.
    wrench = object_weight_wrench(ball, models.MODEL.object.mass, hand.gravity)
    shared = GraspForceOptimizer(hand, models.MODEL).problem(grasp, wrench)
    alone = grasp_force_problem(
        hand,
        q,
        ball,
        grasp.contact_points,
        grasp.contact_rotations_world(),
        wrench,
        models.MODEL.object.friction,
        models.MODEL.grasp,
        shared.min_normal_force,
    )
    for name in ('F', 'G', 'J', 'g_ext', 'tau_lower', 'tau_upper', 'mu', 'min_normal_force'):
        np.testing.assert_array_equal(getattr(shared, name), getattr(alone, name))
    # Compliant motion control: the same joint targets with the kinematics given or not.
    cmc = CompliantMotionControl(hand, servo_gains(hand), 0.002)
    bare = MeasuredGrasp(**{**grasp.__dict__, 'kinematics': None, '_rotations': None})
    twist, rates = np.array([0.0, 0.0, 0.01, 0.0, 0.0, 0.0]), np.zeros((3, 5))
    efforts = np.zeros(12)
    target = cmc.step(grasp, twist, rates, forces, efforts)
    cmc.reset(q)
    np.testing.assert_array_equal(cmc.step(bare, twist, rates, forces, efforts), target)


def test_problem_of_the_next_grasp_keeps_the_constant_data() -> None:
    hand = models.hand()
    ball, radius, q = _grasp(hand)
    friction, limits = models.MODEL.object.friction, models.MODEL.grasp
    wrench = object_weight_wrench(ball, models.MODEL.object.mass, hand.gravity)

    def problem(q, floors=None, previous=None, limits=limits):
        grasp = MeasuredGrasp.from_measurements(
            hand, q, ball, Sphere(radius), np.zeros((3, 3)), np.ones(3, bool)
        )
        return grasp_force_problem(
            hand,
            grasp.q,
            ball,
            grasp.contact_points,
            grasp.contact_rotations_world(),
            wrench,
            friction,
            limits,
            floors,
            previous=previous,
        )

    first = problem(q)
    q_next = q + 1e-3
    floors = np.array([1.0, 1.5, 2.0])
    kept, alone = problem(q_next, floors, previous=first), problem(q_next, floors)
    for name in ('F', 'G', 'J', 'g_ext', 'tau_lower', 'tau_upper', 'mu', 'min_normal_force'):
        np.testing.assert_array_equal(getattr(kept, name), getattr(alone, name))
    assert kept.models == alone.models and kept.max_normal_force == alone.max_normal_force
    # The constant data are the first problem's own (read-only) arrays; the grasp is new.
    for name in ('tau_lower', 'tau_upper', 'mu', 'torsional_friction', 'force_weights'):
        assert getattr(kept, name) is getattr(first, name)
    assert not np.array_equal(kept.J, first.J)
    assert not kept.G.flags.writeable and not kept.min_normal_force.flags.writeable
    # Other limits: built again, not kept.
    other = dataclasses.replace(limits, effort_margin=0.5 * limits.effort_margin)
    rebuilt = problem(q_next, previous=first, limits=other)
    np.testing.assert_allclose(rebuilt.tau_upper, 0.5 * first.tau_upper)
    # The new data are validated as the constructor validates them.
    with pytest.raises(InvalidInputError, match='min_normal_force exceeds max_normal_force'):
        first.with_grasp(first.F, first.G, first.J, first.g_ext, 2.0 * limits.max_normal_force)
    with pytest.raises(InvalidInputError, match='min_normal_force must be finite'):
        first.with_grasp(first.F, first.G, first.J, first.g_ext, -1.0)
    bad = first.F.copy()
    bad[2] = np.nan
    with pytest.raises(InvalidInputError, match='F contains NaN'):
        first.with_grasp(bad, first.G, first.J, first.g_ext, 1.0)
    with pytest.raises(InvalidInputError, match='J must have shape'):
        first.with_grasp(first.F, first.G, first.J[:, :4], first.g_ext, 1.0)
    # Solved warm from the first problem's solution (its structure reused, the effort limits'
    # part kept), the next grasp's forces are those of the problems built from scratch.
    warm = solve_grasp_forces(kept, warm_start=solve_grasp_forces(first))
    scratch = solve_grasp_forces(alone, warm_start=solve_grasp_forces(problem(q)))
    assert warm.feasible and warm.status == scratch.status == 'optimal'
    np.testing.assert_array_equal(warm.x, scratch.x)
    np.testing.assert_array_equal(warm.tau, scratch.tau)
