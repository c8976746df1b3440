"""The ROS-free simulation: initial grasp, holding, tactile sensing, η, noise, repeatability."""

from dataclasses import replace

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from cosam_core.contact_kinematics import relative_pose, sphere_coordinates
from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_sim.simulation import PAPER_INITIAL_CONTACTS, HandSimulation, SimulationConfig


@pytest.fixture(scope='module')
def held_simulation():
    """The §5 initial grasp held for 5 simulated seconds (shared: it is expensive-ish)."""
    sim = HandSimulation(SimulationConfig())
    sim.reset_grasp()
    start, _ = sim.object_pose(noisy=False)
    sim.step(5000)
    return sim, start


def test_initial_grasp_holds_for_five_seconds(held_simulation):
    sim, start = held_simulation
    end, quat = sim.object_pose(noisy=False)
    assert np.linalg.norm(end - start) < 1e-3
    assert not sim.ball_dropped()
    assert all(c.in_contact for c in sim.contacts(noisy=False))
    assert sim.non_tip_ball_contacts() == []
    assert sim.warnings() == {}
    assert sim.time == pytest.approx(5.3)  # 0.3 s settling + 5 s


def test_tactile_normal_force_matches_touch_sensors(held_simulation):
    sim, _ = held_simulation
    touch = [sim.data.sensor(f'finger{i}_touch').data[0] for i in (1, 2, 3)]
    normal = [c.force_contact[2] for c in sim.contacts(noisy=False)]
    np.testing.assert_allclose(normal, touch, rtol=1e-6)
    assert min(normal) > 0.5


def test_tactile_forces_balance_the_ball_weight(held_simulation):
    sim, _ = held_simulation
    from cosam_core.grasp_map import contact_frame

    total = np.zeros(3)
    for c in sim.contacts(noisy=False):
        _, R_world_contact = contact_frame(c.point_world, c.normal_world)
        total += R_world_contact @ c.force_contact
    weight = sim.config.object.mass * 9.81
    np.testing.assert_allclose(total, [0.0, 0.0, weight], atol=1e-4 * weight)


def test_contact_coordinates_match_the_poses(held_simulation):
    sim, _ = held_simulation
    ball_id = sim.model.body('ball').id
    T_world_object = pin.SE3(
        sim.data.xmat[ball_id].reshape(3, 3).copy(), sim.data.xpos[ball_id].copy()
    )
    for i, c in enumerate(sim.contacts(noisy=False)):
        # α_o: where the contact point lies on the ball, in the object frame.
        p_object = T_world_object.actInv(c.point_world)
        np.testing.assert_allclose(
            c.contact_coordinates[:2], sphere_coordinates(p_object), atol=1e-9
        )
        # The whole η reproduces the tip frame through the closure (8), up to the gap.
        site = sim.model.site(f'finger{i + 1}_tip').id
        T_world_tip = pin.SE3(
            sim.data.site_xmat[site].reshape(3, 3).copy(), sim.data.site_xpos[site].copy()
        )
        gap = (
            np.linalg.norm(T_world_tip.translation - T_world_object.translation)
            - sim.config.object.radius
            - sim.tip_radius
        )
        T_rebuilt = T_world_object * relative_pose(
            c.contact_coordinates, sim.config.object.radius, sim.tip_radius, gap
        )
        np.testing.assert_allclose(T_rebuilt.homogeneous, T_world_tip.homogeneous, atol=1e-9)


def test_initial_contacts_are_the_papers(held_simulation):
    sim, _ = held_simulation
    eta = np.array([c.contact_coordinates for c in sim.contacts(noisy=False)])
    # Settling under gravity moves the contacts by a fraction of a degree at most.
    np.testing.assert_allclose(eta[:, 1], PAPER_INITIAL_CONTACTS[:, 1], atol=np.deg2rad(1.0))
    np.testing.assert_allclose(eta[:, 0], 0.0, atol=np.deg2rad(1.0))


def test_runs_are_repeatable_bit_for_bit():
    config = SimulationConfig(seed=7, vision_position_noise=1e-3, tactile_force_noise=0.05)
    digests, readings = [], []
    for _ in range(2):
        sim = HandSimulation(config)
        targets = sim.reset_grasp()
        for k in range(200):
            sim.set_joint_targets(targets + 1e-3 * np.sin(0.05 * k))
            sim.step(2)
        digests.append(sim.state_digest())
        readings.append((sim.object_pose()[0], sim.contacts()[0].force_contact))
    assert digests[0] == digests[1]
    np.testing.assert_array_equal(readings[0][0], readings[1][0])
    np.testing.assert_array_equal(readings[0][1], readings[1][1])


def test_vision_noise_has_the_configured_spread():
    sim = HandSimulation(SimulationConfig(seed=3, vision_position_noise=2e-3))
    sim.reset_grasp()
    truth, _ = sim.object_pose(noisy=False)
    errors = np.array([sim.object_pose()[0] - truth for _ in range(2000)])
    assert np.std(errors) == pytest.approx(2e-3, rel=0.1)
    assert np.all(np.abs(np.mean(errors, axis=0)) < 3e-4)


def test_spin_lock_holds_the_spin_joints():
    sim = HandSimulation(SimulationConfig(lock_spin_joints=True))
    targets = sim.reset_grasp()
    spin = [3, 7, 11]
    before = sim.joint_positions()[spin]
    moved = targets.copy()
    moved[spin] += 0.5
    sim.set_joint_targets(moved)
    sim.step(500)
    np.testing.assert_allclose(sim.joint_positions()[spin], before, atol=2e-3)
    assert not sim.ball_dropped()


def test_bad_configuration_is_rejected():
    ball = SimulationConfig().object
    with pytest.raises(InvalidInputError, match='object.mass'):
        HandSimulation(SimulationConfig(object=replace(ball, mass=-0.1)))
    with pytest.raises(InvalidInputError, match='object.friction'):
        HandSimulation(SimulationConfig(object=replace(ball, friction=float('nan'))))
    with pytest.raises(InvalidInputError, match='timestep'):
        HandSimulation(SimulationConfig(timestep=0.5))


def test_bad_commands_and_grasps_are_rejected():
    sim = HandSimulation(SimulationConfig())
    targets = sim.reset_grasp()
    with pytest.raises(InvalidInputError):
        sim.set_joint_targets(np.full(12, np.nan))
    np.testing.assert_array_equal(sim.targets, targets)  # the servos kept the last command
    unreachable = PAPER_INITIAL_CONTACTS.copy()
    unreachable[:, 0] = np.deg2rad(80.0)  # all three contacts near the ball's top
    with pytest.raises(KinematicsError):
        sim.reset_grasp(unreachable)


def test_scene_steps_without_warnings_from_keyframe():
    sim = HandSimulation(SimulationConfig(scene='scene_obstacle'))
    mujoco.mj_resetDataKeyframe(sim.model, sim.data, sim.model.key('home').id)
    sim.step(1000)
    assert sim.warnings() == {}


def test_contact_readings_are_the_truth_plus_sensor_noise_only():
    """One geometry pass gives both: the noise-free reading equals the truth field for field,
    a noisy one differs only in force, friction use and point."""
    clean = HandSimulation(SimulationConfig())
    clean.reset_grasp()
    readings, truth = clean.contact_readings()
    for reading, true in zip(readings, truth, strict=True):
        assert reading is not true
        for name in ('point_world', 'force_contact', 'contact_coordinates', 'point_fingertip'):
            np.testing.assert_array_equal(getattr(reading, name), getattr(true, name))
        assert reading.friction_use == true.friction_use
    noisy = HandSimulation(SimulationConfig(tactile_force_noise=0.1, tactile_position_noise=1e-3))
    noisy.reset_grasp()
    readings, truth = noisy.contact_readings()
    for reading, true in zip(readings, truth, strict=True):
        assert not np.allclose(reading.force_contact, true.force_contact)
        assert 0.0 < np.linalg.norm(reading.point_world - true.point_world) < 0.01
        np.testing.assert_allclose(
            np.linalg.norm(reading.point_fingertip - true.point_fingertip),
            np.linalg.norm(reading.point_world - true.point_world),
        )
        np.testing.assert_array_equal(reading.contact_coordinates, true.contact_coordinates)
