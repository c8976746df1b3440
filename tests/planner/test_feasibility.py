"""Definition 1: the feasibility check, each constraint made to fail on purpose."""

import dataclasses
import functools

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from cosam_core.exceptions import InvalidInputError
from cosam_core.inverse_kinematics import grasp_configuration
from cosam_planner.feasibility import (
    CollisionScene,
    FeasibilityChecker,
    FeasibilityConfig,
    GraspState,
    Obstacle,
)
from cosam_planner.planning import measured_state
import models

RADIUS = models.MODEL.object.radius


def with_model(config: FeasibilityConfig, **values) -> FeasibilityConfig:
    """`config` with the shared model's object or grasp values replaced (checked)."""
    sections = {'object': {}, 'grasp': {}}
    for name, value in values.items():
        sections['object' if name in ('friction', 'mass', 'radius') else 'grasp'][name] = value
    return dataclasses.replace(config, model=config.model.with_overrides(sections))


@pytest.fixture(scope='module')
def checker() -> FeasibilityChecker:
    return FeasibilityChecker(models.hand(), CollisionScene('scene_obstacle', RADIUS))


def grasp(
    checker: FeasibilityChecker, center=models.SECTION5_BALL_START, eta=models.SECTION5_INITIAL_ETA
) -> GraspState:
    """The touching grasp at η's contacts, η then read off the fingertips (closure exact)."""
    pose = models.ball_pose(center)
    q = grasp_configuration(checker.hand, pose, RADIUS, eta)
    return measured_state(checker, pose, q)


def test_home_grasp_is_feasible_with_a_grasp_force(checker):
    state = grasp(checker)
    result = checker.check(state)
    assert result.feasible, result
    assert result.violated == '' and result.kind == ''
    forces = result.grasp_forces
    assert forces is not None and forces.feasible
    # F = G x is the gravity compensation: m g upward, object frame, no torque.
    weight = -models.MODEL.object.mass * checker.hand.gravity[2]
    np.testing.assert_allclose(state.object_wrench, [0, 0, weight, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(forces.wrench, state.object_wrench, atol=1e-6)
    limits = models.MODEL.grasp
    assert np.all(np.abs(forces.tau) <= limits.effort_margin * checker.hand.effort_limit + 1e-9)
    assert np.all(forces.x[2::3] >= limits.min_normal_force - 1e-9)


def test_ball_in_the_obstacle_is_a_named_collision(checker):
    # The straight §5 lift runs the ball into the obstacle at z = 140 mm.
    state = grasp(checker, center=[0.0, 0.0, 0.14])
    result = checker.check(state)
    assert not result.feasible
    assert result.violated == 'collision: ball_geom-obstacle'
    assert result.kind == 'collision'
    assert result.collisions[0].distance < 0.0
    # The ball alone, wherever the hand is.
    assert [str(c) for c in checker.scene.object_collisions(state.object_pose)] == [
        'ball_geom-obstacle'
    ]


def test_finger_link_in_a_run_time_obstacle_is_named(checker):
    state = grasp(checker)
    scene = checker.scene
    data = mujoco.MjData(scene.model)
    data.qpos[:12] = state.joint_positions
    mujoco.mj_kinematics(scene.model, data)
    link = scene.model.geom('finger2_distal_collision').id
    centre = data.geom_xpos[link].copy()
    blocker = Obstacle('marker:test/1', 'sphere', (0.004,), pin.SE3(np.eye(3), centre))
    local = FeasibilityChecker(checker.hand, scene.with_obstacles([blocker]), checker.config)
    result = local.check(state)
    assert result.violated == 'collision: finger2_distal_collision-marker:test/1'
    # MuJoCo's distance agrees: the two geoms overlap.
    assert (
        local.scene.geom_distance(
            state.joint_positions, state.object_pose, 'finger2_distal_collision', 'marker:test/1'
        )
        < 0.0
    )
    # Away from the hand the same obstacle is harmless.
    far = dataclasses.replace(blocker, pose=pin.SE3(np.eye(3), np.array([0.3, 0.3, 0.3])))
    assert (
        FeasibilityChecker(checker.hand, scene.with_obstacles([far]), checker.config)
        .check(state)
        .feasible
    )


def test_clearance_counts_as_collision(checker):
    state = grasp(checker)
    scene = checker.scene
    # A box 1 mm from the ball's top: inside the 2 mm clearance, not touching.
    top = state.object_pose.translation + [0.0, 0.0, RADIUS + 0.001 + 0.005]
    box = Obstacle('marker:test/top', 'box', (0.005, 0.005, 0.005), pin.SE3(np.eye(3), top))
    local = FeasibilityChecker(checker.hand, scene.with_obstacles([box]), checker.config)
    result = local.check(state)
    assert result.violated == 'collision: ball_geom-marker:test/top'
    assert result.collisions[0].distance == pytest.approx(0.001, abs=1e-6)


def test_ball_in_the_palm_collides(checker):
    pose = models.ball_pose([0.0, 0.0, 0.03])
    assert [str(c) for c in checker.scene.object_collisions(pose)] == ['ball_geom-palm_collision']


def test_joint_limit_is_named(checker):
    state = grasp(checker)
    hand = checker.hand
    j = hand.joint_names.index('finger3_abduction')
    q = state.joint_positions.copy()
    q[j] = hand.q_upper[j] + 0.01
    result = checker.check(dataclasses.replace(state, joint_positions=q))
    assert result.violated == 'joint_limit: finger3_abduction'
    assert 'outside' in result.details


def test_closure_is_named(checker):
    state = grasp(checker)
    hand = checker.hand
    q = state.joint_positions.copy()
    q[hand.joint_names.index('finger1_proximal')] += 0.01  # within limits, off the ball
    result = checker.check(dataclasses.replace(state, joint_positions=q))
    assert result.violated == 'closure: finger1'
    # The contact angle alone (the tip's rotation part of (8)).
    eta = state.contact_coordinates.copy()
    eta[1, 2] += 0.01
    result = checker.check(dataclasses.replace(state, contact_coordinates=eta))
    assert result.violated == 'closure: finger2'
    relaxed = dataclasses.replace(checker.config, check_rotation_closure=False)
    assert (
        FeasibilityChecker(hand, checker.scene, relaxed)
        .check(dataclasses.replace(state, contact_coordinates=eta))
        .feasible
    )


def test_contact_limits_are_named(checker):
    # A real grasp with contacts 0.3 rad above the equator, under a tighter latitude limit.
    eta = models.SECTION5_INITIAL_ETA.copy()
    eta[:, 0] = 0.3
    state = grasp(checker, eta=eta)
    assert checker.check(state).feasible
    tight = dataclasses.replace(checker.config, max_contact_latitude=0.2)
    result = FeasibilityChecker(checker.hand, checker.scene, tight).check(state)
    assert result.violated == 'contact_limit: finger1 latitude'
    # The contact on the tip: no further than a small angle from the distal link's axis.
    cap = dataclasses.replace(checker.config, max_tip_contact_angle=0.1)
    result = FeasibilityChecker(checker.hand, checker.scene, cap).check(state)
    assert result.violated == 'contact_limit: finger1 tip'


def test_grasp_force_failures_are_named(checker):
    state = grasp(checker)
    # Effort limits (2): the servos cannot hold a ball 100 times as heavy.
    heavy = dataclasses.replace(state, object_wrench=100.0 * state.object_wrench)
    result = checker.check(heavy)
    assert result.kind == 'grasp_force'
    assert result.violated.startswith('grasp_force: infeasible')
    assert result.grasp_forces is not None and not result.grasp_forces.feasible
    # Friction cones (4): with μ = 0.01 the weight needs ~80 N of squeeze, beyond (2).
    slippery = with_model(checker.config, friction=0.01)
    result = FeasibilityChecker(checker.hand, checker.scene, slippery).check(state)
    assert result.kind == 'grasp_force'
    # Effort margin: the weight needs some effort; 1 % of the limits is too little.
    weak = with_model(checker.config, effort_margin=0.01)
    result = FeasibilityChecker(checker.hand, checker.scene, weak).check(state)
    assert result.kind == 'grasp_force'
    # Skipping the forces skips that constraint only.
    assert checker.check(heavy, check_forces=False).feasible


def test_bad_inputs_are_reported_not_raised(checker):
    state = grasp(checker)
    q = state.joint_positions.copy()
    q[0] = np.nan
    assert checker.check(dataclasses.replace(state, joint_positions=q)).violated == (
        'input: not finite'
    )
    assert (
        checker.check(dataclasses.replace(state, contact_coordinates=np.zeros((2, 5)))).violated
        == 'input: shapes'
    )


def egg_checker_and_grasp() -> tuple:
    """A checker of the egg (another shape than the ball) in scene_obstacle and its grasp of
    models.SHAPE_GRASPS at the §5 start."""
    obj, eta, patches = models.SHAPE_GRASPS['egg']
    model = models.MODEL.with_overrides({'object': obj})
    egg = FeasibilityChecker(
        models.hand(),
        CollisionScene('scene_obstacle', object_model=model.object),
        FeasibilityConfig(model=model),
    )
    pose = models.ball_pose(models.SECTION5_BALL_START)
    q = grasp_configuration(egg.hand, pose, egg.surface, eta, object_patches=np.array(patches))
    return egg, measured_state(egg, pose, q)


@pytest.mark.parametrize('shape', ['ball', 'egg'])
def test_a_path_s_first_infeasible_sample_is_the_one_check_finds(checker, shape):
    """first_infeasible_sample checks the limits of all samples stacked: it reports the
    sample and the violation that checking each in turn (check, no forces, the closure on every
    stride-th and the last) reports first, whatever comes first, also where one sample
    violates two constraints."""
    if shape == 'ball':
        good = grasp(checker)
    else:
        checker, good = egg_checker_and_grasp()
    assert checker.check(good, check_forces=False).feasible
    hand = checker.hand
    j = hand.joint_names.index('finger2_distal')

    def changed(state: GraspState = good, **values) -> GraspState:
        return dataclasses.replace(state, **values)

    q_limit, q_closure, q_nan = (good.joint_positions.copy() for _ in range(3))
    q_limit[j] = hand.q_upper[j] + 0.01
    q_closure[hand.joint_names.index('finger1_proximal')] += 0.01
    q_nan[3] = np.nan
    eta_off = good.contact_coordinates.copy()
    if shape == 'ball':
        eta_off[2, 0] = 1.2  # beyond max_contact_latitude
    else:
        eta_off[2, 0] = 2.0  # off the ellipsoid's chart (latitude > 90°)
    bad = {
        'joint_limit': changed(joint_positions=q_limit),
        'closure': changed(joint_positions=q_closure),
        'contact_limit': changed(contact_coordinates=eta_off),
        'not finite': changed(joint_positions=q_nan),
        'shapes': changed(penetration=np.zeros(2)),
        'collision': dataclasses.replace(
            good, object_pose=models.ball_pose([0.0, 0.0, 0.14])
        ),  # the object in the obstacle (and off the tips: closure fails too)
        'nan and joint limit': changed(joint_positions=np.where(np.isnan(q_nan), np.nan, q_limit)),
        'limit and contact': changed(joint_positions=q_limit, contact_coordinates=eta_off),
    }
    for name, state in bad.items():
        result = checker.check(state, check_forces=False)
        assert not result.feasible, name
    stride = 3

    def one_by_one(states):
        for k, state in enumerate(states):
            closure = k % stride == 0 or k == len(states) - 1
            result = checker.check(state, check_forces=False, check_closure=closure)
            if not result.feasible:
                return k, result
        return None

    assert checker.first_infeasible_sample([good] * 7, stride) is None
    kinds = set()
    for first in bad:
        for second in bad:
            for where in ((2, 5), (6, 3), (0, 4)):
                states = [good] * 8
                states[where[1]] = bad[second]
                states[where[0]] = bad[first]
                ticks = []
                tick = functools.partial(ticks.append, 1)
                found = checker.first_infeasible_sample(states, stride, tick)
                expected = one_by_one(states)
                if expected is None:  # the closure only, on samples it is not checked on
                    assert found is None and {first, second} == {'closure'}
                    continue
                assert found is not None, (first, second, where)
                assert found[0] == expected[0], (first, second, where)
                assert str(found[1]) == str(expected[1]), (first, second, where)
                # The budget's tick first and before each further sample's closure and
                # collision check, up to the one found.
                assert 1 <= len(ticks) <= found[0] + 1, (first, second, where)
                kinds.add(found[1].kind)
    assert kinds == {'joint_limit', 'closure', 'contact_limit', 'input', 'collision'}
    # The closure is checked on the stride's samples only: an unchecked one passes.
    states = [good] * 5
    states[1] = bad['closure']
    assert checker.first_infeasible_sample(states, stride) is None


def test_obstacles_and_configs_are_validated():
    pose = pin.SE3.Identity()
    with pytest.raises(InvalidInputError):
        Obstacle('a', 'torus', (0.1,), pose)
    with pytest.raises(InvalidInputError):
        Obstacle('a', 'box', (0.1, 0.1), pose)
    with pytest.raises(InvalidInputError):
        Obstacle('a', 'sphere', (-0.1,), pose)
    with pytest.raises(InvalidInputError):
        CollisionScene('scene', obstacles=[Obstacle('a', 'sphere', (0.1,), pose)] * 2)
    with pytest.raises(InvalidInputError, match='object.friction'):
        with_model(FeasibilityConfig(), friction=0.0)
    with pytest.raises(InvalidInputError, match='grasp.effort_margin'):
        with_model(FeasibilityConfig(), effort_margin=1.5)
    with pytest.raises(InvalidInputError, match='model'):
        FeasibilityConfig(model={'object': {}})
    with pytest.raises(InvalidInputError):
        FeasibilityChecker(models.hand(), CollisionScene('scene', 0.04), FeasibilityConfig())
