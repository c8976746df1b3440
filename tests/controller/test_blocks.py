"""Each CoSAM² block's computation against known answers, without ROS."""

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from cosam_controller.blocks import (
    CompliantMotionControl,
    ContactMotionGenerator,
    DesiredPath,
    GraspForceOptimizer,
    MeasuredGrasp,
    ObjectMotionGenerator,
)
from cosam_controller.safety import GraspMonitor
from cosam_controller.servo import servo_gains
from cosam_core.contact_models import cone_margin
from cosam_core.contact_motion import contact_quality
from cosam_core.grasp_model import object_weight_wrench
from cosam_core.grasp_quality import (
    contact_triangle_quality,
    contact_triangle_quality_gradient,
    optimal_triangle_area,
)
from cosam_core.hand_model import fingertip_jacobians
from cosam_core.screws import screw_trajectory
from cosam_core.surfaces import Ellipsoid
from cosam_core.tip_contacts import TipContacts
from cosam_sim.simulation import HandSimulation, SimulationConfig
from models import MODEL, SECTION5_FINAL_ETA, SECTION5_INITIAL_ETA, SHAPE_GRASPS, hand

T0 = 0.002
R = MODEL.object.radius


def weight(T_world_object: pin.SE3) -> np.ndarray:
    """F^d that holds the model's object still against gravity [N, N·m], object frame."""
    return object_weight_wrench(T_world_object, MODEL.object.mass, hand().gravity)


@pytest.fixture(scope='module')
def measured():
    """The §5 initial grasp as measured on the simulated hand (forces from its tactile sensors)."""
    sim = HandSimulation(SimulationConfig())
    sim.reset_grasp()
    q, _, _ = sim.joint_state()
    p, quat = sim.object_pose(noisy=False)
    T = pin.SE3(pin.Quaternion(quat[3], quat[0], quat[1], quat[2]).toRotationMatrix(), p)
    contacts = sim.contacts(noisy=False)
    forces = np.array([c.force_contact for c in contacts])
    return MeasuredGrasp.from_measurements(
        hand(), q, T, MODEL.object.surface(), forces, np.array([c.in_contact for c in contacts])
    )


def on_ball(eta: np.ndarray) -> TipContacts:
    """Contacts η (3, 5) of the hand's tips on the model's ball."""
    return TipContacts.checked(MODEL.object.surface(), hand().tip_radii, eta)


def lift_path(
    start: pin.SE3,
    height: float = 0.01,
    duration: float = 1.0,
    free: bool = False,
    eta=SECTION5_INITIAL_ETA,
) -> DesiredPath:
    _, poses = screw_trajectory(start, np.array([0, 0, 1.0, 0, 0, 0]), height, duration, T0)
    n = len(poses)
    wrench = weight(start)
    return DesiredPath(
        1,
        0,
        list(poses),
        np.tile(eta, (n, 1, 1)),
        np.zeros((n, 12)),
        np.tile(wrench, (n, 1)),
        contacts_free=free,
    )


# -- object motion generator -----------------------------------------------------------------


def test_object_twist_on_the_path_is_the_screw_feed_forward():
    start = pin.SE3(np.eye(3), np.array([0, 0, 0.09]))
    path = lift_path(start, 0.01, 1.0)
    omg = ObjectMotionGenerator(T0, time_constant=0.1)
    twist = omg.step(10, path.poses[10], path)
    expected = pin.log6(path.poses[10].actInv(path.poses[11])).vector / T0
    np.testing.assert_allclose(twist, expected, atol=1e-12)
    assert twist[2] > 0 and np.allclose(twist[[0, 1, 3, 4, 5]], 0)


def test_object_twist_with_one_period_time_constant_is_eq_12():
    start = pin.SE3(np.eye(3), np.array([0, 0, 0.09]))
    path = lift_path(start, 0.01, 1.0)
    omg = ObjectMotionGenerator(
        T0, time_constant=T0, max_linear_speed=10.0, max_angular_speed=100.0
    )
    measured = pin.SE3(
        pin.rpy.rpyToMatrix(0.001, -0.002, 0.0005),
        path.poses[10].translation + [2e-5, -1e-5, 3e-5],
    )
    eq12 = pin.log6(measured.actInv(path.poses[11])).vector / T0
    np.testing.assert_allclose(omg.step(10, measured, path), eq12, rtol=1e-2, atol=1e-4)


def test_object_twist_is_clamped_to_the_speed_limits():
    start = pin.SE3(np.eye(3), np.array([0, 0, 0.09]))
    path = lift_path(start)
    far = pin.SE3(np.eye(3), np.array([0.05, 0, 0.09]))
    twist = ObjectMotionGenerator(T0, max_linear_speed=0.02).step(0, far, path)
    assert np.linalg.norm(twist[:3]) == pytest.approx(0.02)
    assert twist[0] < 0  # towards the path


# -- contact motion generator ----------------------------------------------------------------


def test_quality_gradient_in_coordinates_matches_finite_differences():
    alpha = np.deg2rad([[5.0, 170.0], [-3.0, -50.0], [2.0, 20.0]])
    g = contact_triangle_quality_gradient(alpha, R)
    h = 1e-7
    for i in range(3):
        for j in range(2):
            d = np.zeros((3, 2))
            d[i, j] = h
            numeric = (
                contact_triangle_quality(alpha + d, R) - contact_triangle_quality(alpha - d, R)
            ) / (2 * h)
            assert g[i, j] == pytest.approx(numeric, rel=1e-5, abs=1e-9)


def test_quality_ascent_moves_the_paper_contacts_towards_the_equilateral(measured):
    cmg = ContactMotionGenerator(T0, MODEL.object)
    start = measured.T_world_object
    rates = cmg.step(0, measured.contacts, lift_path(start, free=True), measured.q, hand())
    # Finger Two (at -50°) moves to smaller longitudes, Finger Three (20°) to larger ones.
    assert rates[1, 1] < 0 < rates[2, 1]
    assert np.max(np.abs(rates[:, 1])) <= cmg.max_contact_rate + 1e-12
    np.testing.assert_allclose(rates[:, 0], 0.0, atol=1e-15)  # latitudes: kinematics
    # Rolling: ψ and α_f rates follow, and the spin rolls the tip ((R + r)/r gear).
    assert np.all(np.abs(rates[:, 4]) > np.abs(rates[:, 1]))


def test_equilateral_contacts_stay_put():
    eta = SECTION5_FINAL_ETA.copy()
    cmg = ContactMotionGenerator(T0, MODEL.object)
    path = lift_path(pin.SE3(np.eye(3), np.zeros(3)), free=True, eta=eta)
    np.testing.assert_allclose(cmg.step(0, on_ball(eta), path), 0.0, atol=1e-12)
    assert contact_triangle_quality(eta[:, 0:2], R) == pytest.approx(1.0)


def test_fixed_contacts_are_driven_back_to_the_path_eq_13():
    eta_path = SECTION5_INITIAL_ETA.copy()
    eta_measured = eta_path.copy()
    eta_measured[1, 1] += np.deg2rad(2.0)
    cmg = ContactMotionGenerator(T0, MODEL.object, time_constant=0.5)
    path = lift_path(pin.SE3(np.eye(3), np.zeros(3)), eta=eta_path)
    rates = cmg.step(0, on_ball(eta_measured), path)
    assert rates[1, 1] == pytest.approx(-np.deg2rad(2.0) / 0.5)
    np.testing.assert_allclose(rates[[0, 2], 1], 0.0, atol=1e-12)
    assert np.all(
        ContactMotionGenerator(T0, MODEL.object, baseline=True).step(
            0, on_ball(eta_measured), path
        )
        == 0.0
    )


# -- grasp force optimiser -------------------------------------------------------------------


def test_grasp_forces_balance_gravity_within_exact_cones(measured):
    gfo = GraspForceOptimizer(hand(), MODEL)
    F = weight(measured.T_world_object)
    result, held = gfo.step(measured, F)
    assert result.feasible and not held
    problem = gfo.problem(measured, F)
    np.testing.assert_allclose(problem.G @ result.x, F, atol=1e-8)
    np.testing.assert_allclose(result.tau, problem.J.T @ result.x + problem.g_ext, atol=1e-12)
    x = result.x.reshape(3, 3)
    # Inside the design cones μ (1 − friction_margin), so inside the monitor's limit.
    assert all(cone_margin(xi, MODEL.design_friction) >= -1e-12 for xi in x)
    assert np.all(np.linalg.norm(x[:, :2], axis=1) <= MODEL.design_friction * x[:, 2] + 1e-9)
    assert MODEL.design_friction < MODEL.grasp.friction_use_limit * MODEL.object.friction
    assert np.all(x[:, 2] >= MODEL.grasp.min_normal_force - 1e-9)
    assert np.all(np.abs(result.tau) <= MODEL.grasp.effort_margin * hand().effort_limit + 1e-9)


def test_infeasible_forces_hold_the_last_feasible_ones(measured):
    gfo = GraspForceOptimizer(hand(), MODEL)
    F = weight(measured.T_world_object)
    good, _ = gfo.step(measured, F)
    impossible = F * 1e4  # far beyond the servos' efforts
    result, held = gfo.step(measured, impossible)
    assert held
    np.testing.assert_array_equal(result.x, good.x)


# -- compliant motion control and inverse kinematics -----------------------------------------


def test_tips_follow_a_translating_object_when_contacts_hold(measured):
    cmc = CompliantMotionControl(hand(), servo_gains(hand()), T0)
    twist = np.array([0.0, 0.01, 0.0, 0.0, 0.0, 0.0])  # object frame ≈ world (upright ball)
    world_velocity = measured.T_world_object.rotation @ twist[:3]
    tips = cmc.kinematic_tip_velocities(measured, twist, np.zeros((3, 5)))
    for v in tips:
        np.testing.assert_allclose(v[:3], world_velocity, atol=1e-9)
        np.testing.assert_allclose(v[3:], 0.0, atol=1e-9)


def test_compliance_pushes_along_the_normal_on_a_force_deficit(measured):
    cmc = CompliantMotionControl(hand(), servo_gains(hand()), T0, compliance_normal=0.02)
    desired = measured.forces.copy()
    desired[0, 2] += 0.5
    v = cmc.compliance_velocities(measured, desired)
    np.testing.assert_allclose(v[0, :3], 0.02 * 0.5 * measured.normals[0], atol=1e-12)
    np.testing.assert_allclose(v[1:], 0.0)


def test_inverse_kinematics_realises_the_tip_rows(measured):
    cmc = CompliantMotionControl(hand(), servo_gains(hand()), T0, damping=0.0)
    rng = np.random.default_rng(0)
    tips = rng.normal(scale=0.01, size=(3, 6))
    qdot = cmc.joint_velocities(measured.q, tips)
    jacobians = fingertip_jacobians(hand(), measured.q, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    for i, J in enumerate(jacobians):
        np.testing.assert_allclose((J @ qdot)[:3], tips[i, :3], atol=1e-9)
        assert (J @ qdot)[5] == pytest.approx(tips[i, 5], abs=1e-9)


def test_baseline_is_eq_10(measured):
    cmc = CompliantMotionControl(hand(), servo_gains(hand()), T0, baseline=True)
    twist = np.array([0.0, 0.01, 0.0, 0.0, 0.0, 0.0])
    qdot = cmc.baseline_joint_velocities(measured, twist)
    gfo = GraspForceOptimizer(hand(), MODEL)
    problem = gfo.problem(measured, np.zeros(6))
    np.testing.assert_allclose(problem.J @ qdot, problem.G.T @ twist, atol=1e-9)


def test_servo_targets_add_the_efforts_over_the_gains(measured):
    gains = servo_gains(hand())
    assert gains[0] == pytest.approx(10.0) and gains[3] == pytest.approx(2.0)
    cmc = CompliantMotionControl(hand(), gains, T0)
    efforts = np.linspace(-0.1, 0.1, 12)
    target = cmc.step(measured, np.zeros(6), np.zeros((3, 5)), measured.forces, efforts)
    np.testing.assert_allclose(target, measured.q + efforts / gains, atol=1e-12)


def test_grasp_monitor_names_a_lasting_fault(measured):
    monitor = GraspMonitor(MODEL.object.friction, MODEL.grasp.friction_use_limit, fault_samples=3)
    lost = MeasuredGrasp(**{**measured.__dict__, 'in_contact': np.array([True, False, True])})
    assert monitor.update(lost, True) is None
    assert monitor.update(lost, True) is None
    assert monitor.update(lost, True) == 'finger 2 lost contact'
    assert monitor.update(measured, True) == 'finger 2 lost contact'  # latched
    monitor.reset()
    assert monitor.update(measured, True) is None


def test_optimal_area_is_reached_only_by_equilateral_contacts():
    assert contact_triangle_quality(SECTION5_INITIAL_ETA[:, 0:2], R) == pytest.approx(
        0.8, abs=0.01
    )
    assert optimal_triangle_area(R) == pytest.approx(3 * np.sqrt(3) / 4 * R**2)


def test_no_compliance_for_a_finger_without_tactile_contact(measured):
    cmc = CompliantMotionControl(hand(), servo_gains(hand()), T0, compliance_normal=0.02)
    lost = MeasuredGrasp(
        **{
            **measured.__dict__,
            'in_contact': np.array([True, False, True]),
            'forces': np.zeros((3, 3)),
        }
    )
    desired = np.tile([0.0, 0.0, 1.0], (3, 1))
    v = cmc.compliance_velocities(lost, desired)
    np.testing.assert_allclose(v[1], 0.0)
    assert np.linalg.norm(v[0, :3]) > 0.0 and np.linalg.norm(v[2, :3]) > 0.0


def test_the_balls_blocks_are_the_general_surface_kinematics(measured):
    """The measured grasp, the contact motion generator and compliant motion control on the
    ball (`Sphere`, closed forms) equal those on an ellipsoid of equal axes (the general
    surface kinematics, Newton's method) to rounding."""
    egg_like = Ellipsoid([R, R, R])
    T, q = measured.T_world_object, measured.q
    general = MeasuredGrasp.from_measurements(
        hand(), q, T, egg_like, measured.forces, measured.in_contact
    )
    assert measured.contacts.closed_form and not general.contacts.closed_form
    np.testing.assert_allclose(general.eta, measured.eta, atol=1e-12)
    np.testing.assert_allclose(general.gaps, measured.gaps, atol=1e-15)
    np.testing.assert_allclose(general.contact_points, measured.contact_points, atol=1e-15)
    np.testing.assert_allclose(general.normals, measured.normals, atol=1e-12)
    ball = replace(MODEL.object, shape='ellipsoid', radius=None, semi_axes=(R, R, R))
    path = lift_path(T, eta=measured.eta + [0.0, 0.01, 0.0, 0.0, 0.0])
    rates = ContactMotionGenerator(T0, MODEL.object).step(3, measured.contacts, path)
    np.testing.assert_allclose(
        ContactMotionGenerator(T0, ball).step(3, general.contacts, path), rates, atol=1e-12
    )
    twist = np.array([0.001, -0.002, 0.01, 0.01, 0.02, -0.01])
    args = (twist, rates, measured.forces + 0.1, np.zeros(12))
    targets = CompliantMotionControl(hand(), servo_gains(hand()), T0).step(measured, *args)
    np.testing.assert_allclose(
        CompliantMotionControl(hand(), servo_gains(hand()), T0).step(general, *args),
        targets,
        atol=1e-12,
    )


@pytest.mark.parametrize('name', ['capsule', 'egg'])
def test_free_contacts_climb_the_squeeze_balance_on_another_shape(name):
    """With free contacts on a shape other than the ball the generator climbs the squeeze
    balance (`contact_quality`), every contact no faster on the surface than
    max_contact_rate · ℓ; fed back its own contacts (ideal tracking) for 250 samples."""
    values, eta, patches = SHAPE_GRASPS[name]
    obj = MODEL.with_overrides({'object': values}).object
    surface, length = obj.surface(), obj.bounding_radius
    cmg = ContactMotionGenerator(T0, obj)
    path = lift_path(pin.SE3(np.eye(3), np.zeros(3)), free=True, eta=eta)
    eta = np.array(eta, dtype=float)
    qualities = [contact_quality(surface, patches, eta[:, 0:2], length)]
    for k in range(250):
        contacts = TipContacts.checked(surface, hand().tip_radii, eta, cmg.desired_patches)
        rates = cmg.step(k, contacts, path)
        for i in range(3):
            metric = surface.patches[contacts.object_patches[i]].metric(eta[i, 0:2])
            assert np.linalg.norm(metric @ rates[i, 0:2]) <= cmg.max_contact_rate * length + 1e-12
        eta[:, 0:2] = cmg.desired_alpha
        qualities.append(contact_quality(surface, cmg.desired_patches, eta[:, 0:2], length))
    assert np.all(np.diff(qualities) > 0.0)
    assert qualities[-1] > qualities[0] + 0.005
    np.testing.assert_array_equal(eta[:, 0], SHAPE_GRASPS[name][1][:, 0])  # latitudes kept


def test_a_desired_contact_on_another_patch_is_compared_in_the_measured_chart():
    """On the rounded box, a desired contact on the edge +x+y and a measured one on the face
    +y next to it: the correction of eq. (13) is the desired point's coordinates in the face's
    chart minus the measured ones."""
    values, eta, patches = SHAPE_GRASPS['rounded_box']
    obj = MODEL.with_overrides({'object': values}).object
    surface = obj.surface()
    cmg = ContactMotionGenerator(T0, obj, time_constant=0.5)
    path = lift_path(pin.SE3(np.eye(3), np.zeros(3)), free=True, eta=eta)
    cmg.step(0, TipContacts.checked(surface, hand().tip_radii, eta, patches), path)
    face = surface.patch_index({1: 1})
    edge_alpha = cmg.desired_alpha[2].copy()
    measured = eta.copy()
    measured[2, 0:2] = surface.patches[face].coordinates(surface.patches[14].point(edge_alpha))
    measured[2, 1] -= 0.001  # 1 mm along the face
    contacts = TipContacts.checked(surface, hand().tip_radii, measured, (1, 3, face))
    cmg.quality_gain = 0.0  # no ascent: the correction alone
    rates = cmg.step(1, contacts, path)
    assert rates[2, 1] == pytest.approx(0.001 / 0.5, rel=1e-9)


def test_a_fixed_path_contact_on_another_patch_is_compared_in_the_measured_chart():
    """Fixed contacts: the path holds finger 3 on the rounded box's edge +x+y (patch 14) and
    it is measured on the face +y next to it, 1 mm along the face from the path's point: the
    correction of eq. (13) is the path point's coordinates in the face's chart minus the
    measured ones, not a difference of the two charts' coordinates."""
    values, eta, patches = SHAPE_GRASPS['rounded_box']
    obj = MODEL.with_overrides({'object': values}).object
    surface = obj.surface()
    cmg = ContactMotionGenerator(T0, obj, time_constant=0.5)
    path = replace(
        DesiredPath.hold(pin.SE3.Identity(), eta, np.zeros(12), np.zeros(6)),
        object_patches=tuple(patches),
    )
    face = surface.patch_index({1: 1})
    measured = np.array(eta, dtype=float)
    measured[2, 0:2] = surface.patches[face].coordinates(surface.patches[14].point(eta[2, 0:2]))
    measured[2, 1] -= 0.001  # 1 mm along the face
    contacts = TipContacts.checked(surface, hand().tip_radii, measured, (1, 3, face))
    rates = cmg.step(0, contacts, path)
    assert rates[2, 1] == pytest.approx(0.001 / 0.5, rel=1e-9)
    np.testing.assert_allclose(rates[0:2, 0:2], 0.0, atol=1e-12)  # the others where they are
