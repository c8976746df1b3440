"""Inverse kinematics: grasps at given η within the joint limits, velocity IK within eq. (7)."""

import numpy as np
import pinocchio as pin
import pytest

from cosam_core import contact_kinematics
from cosam_core.contact_kinematics import contact_coordinates, contact_gap, wrap_angle
from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_core.hand_model import fingertip_jacobians, fingertip_poses, integrate_configuration
from cosam_core.inverse_kinematics import (
    GraspTarget,
    grasp_configuration,
    grasp_tip_poses,
    joint_velocities_for_tip_twists,
    velocity_bounds,
)
from cosam_core.surfaces import Sphere
import models

RADIUS = 0.035


def shape_grasp(name: str) -> tuple:
    """(the object's Surface, η, patches) of models.SHAPE_GRASPS[name]."""
    values, eta, patches = models.SHAPE_GRASPS[name]
    return models.MODEL.with_overrides({'object': values}).object.surface(), eta, patches


def _check_grasp(hand, center, eta, penetration=0.0) -> np.ndarray:
    ball = models.ball_pose(center)
    q = grasp_configuration(hand, ball, RADIUS, eta, penetration)
    assert np.all(q >= hand.q_lower) and np.all(q <= hand.q_upper)
    for i, tip in enumerate(fingertip_poses(hand, q)):
        got = contact_coordinates(ball, tip, RADIUS, hand.tip_radius[i])
        np.testing.assert_allclose(wrap_angle(got[0:2] - eta[i][0:2]), 0.0, atol=1e-8)
        assert contact_gap(ball, tip, RADIUS, hand.tip_radius[i]) == pytest.approx(
            -penetration, abs=1e-9
        )
    return q


def test_section5_initial_grasp_meets_eta() -> None:
    hand = models.hand()
    eta = models.SECTION5_INITIAL_ETA
    q = _check_grasp(hand, models.SECTION5_BALL_START, eta)
    ball = models.ball_pose(models.SECTION5_BALL_START)
    for i, tip in enumerate(fingertip_poses(hand, q)):
        got = contact_coordinates(ball, tip, RADIUS, hand.tip_radius[i])
        # Four joints: ψ and α_f follow the tip's tilt; at home they are within a few degrees
        # of the paper's (180°, 0, 0), the spin joint zeroing the longitude on the tip.
        assert abs(wrap_angle(got[2] - np.pi)) < np.deg2rad(8.0)
        assert abs(got[3]) < np.deg2rad(8.0)
        assert abs(got[4]) < np.deg2rad(1.0)
    # Finger One's contact is at its base longitude: the tip is upright there (design point).
    got = contact_coordinates(ball, fingertip_poses(hand, q)[0], RADIUS, hand.tip_radius[0])
    np.testing.assert_allclose(wrap_angle(got - eta[0]), 0.0, atol=np.deg2rad(0.5))


@pytest.mark.parametrize('fraction', np.linspace(0.0, 1.0, 6))
def test_section5_task_is_inside_the_workspace(fraction: float) -> None:
    hand = models.hand()
    center = models.SECTION5_BALL_START + [0.0, 0.0, models.SECTION5_LIFT * fraction]
    eta = models.SECTION5_INITIAL_ETA + fraction * (
        models.SECTION5_FINAL_ETA - models.SECTION5_INITIAL_ETA
    )
    _check_grasp(hand, center, eta, penetration=0.001)
    # The lift with the contacts left where they start, and the relocation at the start height.
    _check_grasp(hand, center, models.SECTION5_INITIAL_ETA)
    _check_grasp(hand, models.SECTION5_BALL_START, eta)


@pytest.mark.parametrize('fraction', np.linspace(0.0, 1.0, 5))
def test_example1_is_inside_the_workspace(fraction: float) -> None:
    hand = models.hand()
    center = models.EXAMPLE1_BALL_START + fraction * models.EXAMPLE1_SHIFT
    _check_grasp(hand, center, models.SECTION5_FINAL_ETA)
    # Without contact control the other two contacts roll towards Finger Two (~15°).
    rolled = models.SECTION5_FINAL_ETA.copy()
    rolled[0, 1] += fraction * np.deg2rad(15.0)
    rolled[2, 1] -= fraction * np.deg2rad(15.0)
    _check_grasp(hand, center, rolled)


@pytest.mark.parametrize('fraction', np.linspace(0.0, 1.0, 4))
def test_the_ball_is_the_sphere_surface_of_its_radius(fraction: float) -> None:
    """The general path (surface_kinematics on the ball's Sphere) gives the closed-form
    ball closure of contact_kinematics, and a radius and its Sphere give the same grasp."""
    hand = models.hand()
    ball = models.ball_pose(models.SECTION5_BALL_START + [0.0, 0.0, 0.05 * fraction])
    eta = models.SECTION5_INITIAL_ETA + fraction * (
        models.SECTION5_FINAL_ETA - models.SECTION5_INITIAL_ETA
    )
    eta[:, 0] += 0.2 * fraction  # off the equator too
    depth = np.array([0.0, 0.5e-3, 1e-3])
    poses = grasp_tip_poses(hand, ball, RADIUS, eta, depth)
    for i, pose in enumerate(poses):
        closed = contact_kinematics.tip_pose_from_contact(
            ball, eta[i], RADIUS, hand.tip_radius[i], -depth[i]
        )
        np.testing.assert_allclose(pose.homogeneous, closed.homogeneous, rtol=0.0, atol=1e-15)
    q = grasp_configuration(hand, ball, RADIUS, eta, depth)
    np.testing.assert_array_equal(grasp_configuration(hand, ball, Sphere(RADIUS), eta, depth), q)


@pytest.mark.parametrize('name', sorted(models.SHAPE_GRASPS))
def test_a_grasp_of_any_shape_meets_its_chart(name: str) -> None:
    """The tip centres land on the object's normal at c(α_o), the tip radius less the
    penetration out, on the patch named; the contact the tips make has that α_o."""
    from cosam_core.surface_kinematics import contact_coordinates as surface_contact

    hand = models.hand()
    surface, eta, patches = shape_grasp(name)
    pose = models.ball_pose(models.SECTION5_BALL_START)
    depth = 1e-3
    q = grasp_configuration(hand, pose, surface, eta, depth, object_patches=patches)
    assert np.all(q >= hand.q_lower) and np.all(q <= hand.q_upper)
    tip_surface = Sphere(hand.tip_radius[0])
    for i, tip in enumerate(fingertip_poses(hand, q)):
        g = surface.patches[patches[i]].geometry(eta[i, 0:2])
        wanted = pose.act(g.point + (hand.tip_radius[i] - depth) * g.frame[:, 2])
        np.testing.assert_allclose(tip.translation, wanted, atol=1e-10)
        contact = surface_contact(pose, tip, surface, tip_surface)
        assert contact.object_patch == patches[i]
        np.testing.assert_allclose(contact.eta[0:2], eta[i, 0:2], atol=1e-8)
        assert contact.gap == pytest.approx(-depth, abs=1e-9)


def test_a_grasp_off_the_surface_or_on_an_unknown_patch_is_refused() -> None:
    hand = models.hand()
    surface, eta, patches = shape_grasp('rounded_box')
    assert [surface.patches[p].name for p in patches] == ['face -x', 'face -y', 'edge +x+y']
    pose = models.ball_pose(models.SECTION5_BALL_START)
    off = eta.copy()
    off[1, 0] = 0.05  # 50 mm along face −y: beyond its 22 mm flat part
    with pytest.raises(InvalidInputError, match=r'contact 2: α_o .* is off the face -y'):
        grasp_tip_poses(hand, pose, surface, off, object_patches=patches)
    with pytest.raises(InvalidInputError, match='contact 3: object patch 26 is unknown'):
        grasp_tip_poses(hand, pose, surface, eta, object_patches=[1, 3, 26])
    with pytest.raises(InvalidInputError, match='object_patches must be 3 patch indices'):
        grasp_tip_poses(hand, pose, surface, eta, object_patches=[1.0, 3.0, 14.0])
    pole = models.SECTION5_INITIAL_ETA.copy()
    pole[0, 0] = np.pi / 2  # the ball's chart pole
    with pytest.raises(InvalidInputError, match='contact 1: .*pole'):
        grasp_tip_poses(hand, pose, RADIUS, pole)


def test_unreachable_grasp_raises_with_the_target() -> None:
    hand = models.hand()
    with pytest.raises(KinematicsError) as error:
        grasp_configuration(
            hand, models.ball_pose([0.0, 0.0, 0.4]), RADIUS, models.SECTION5_INITIAL_ETA
        )
    target = error.value.problem
    assert isinstance(target, GraspTarget)
    assert len(target.T_world_tip) == 3 and max(target.position_error) > 0.01


def test_velocity_ik_tracks_feasible_twists_exactly() -> None:
    hand = models.hand()
    q = _check_grasp(hand, models.EXAMPLE1_BALL_START, models.SECTION5_FINAL_ETA)
    J = fingertip_jacobians(hand, q)
    rng = np.random.default_rng(0)
    theta_dot = rng.normal(size=12) * 0.1
    twists = np.array([J[i] @ theta_dot for i in range(3)])
    v = joint_velocities_for_tip_twists(hand, q, twists, 0.002, damping=1e-8)
    for i in range(3):
        np.testing.assert_allclose(J[i] @ v, twists[i], atol=1e-6)


def test_velocity_ik_respects_eq7_bounds_and_weights() -> None:
    hand = models.hand()
    q = _check_grasp(hand, models.EXAMPLE1_BALL_START, models.SECTION5_FINAL_ETA)
    q[1] = hand.q_upper[1] - 1e-4  # finger 1 proximal almost at its upper limit
    dt = 0.01
    lower, upper = velocity_bounds(hand, q, dt)
    twists = np.zeros((3, 6))
    twists[:, 2] = 5.0  # far too fast: 5 m/s upward
    v = joint_velocities_for_tip_twists(
        hand, q, twists, dt, reference=pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    )
    assert np.all(v >= lower - 1e-12) and np.all(v <= upper + 1e-12)
    assert np.any(np.isclose(np.abs(v), hand.v_limit))
    q_next = integrate_configuration(hand, q, v, dt)
    assert np.all(q_next <= hand.q_upper) and np.all(q_next >= hand.q_lower)
    # Weights: a zero-weight rotation row leaves the spin free; only position rows matter.
    weights = np.tile([1.0, 1.0, 1.0, 0.0, 0.0, 0.0], (3, 1))
    twists = np.zeros((3, 6))
    twists[:, 3:] = 1.0
    v = joint_velocities_for_tip_twists(hand, q, twists, dt, weights=weights)
    np.testing.assert_allclose(v, 0.0, atol=1e-9)
