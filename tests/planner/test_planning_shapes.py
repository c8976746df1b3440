"""Problem 3 for every object shape of the shared model (issue 15), not only the ball.

The grasps are `models.SHAPE_GRASPS` (each in its own chart, the object upright at the §5
start): the egg lifted 60 mm and turned 30° about z, the capsule standing on end lifted 40 mm
with its contacts rolling up the squeeze balance, the rounded box lifted 30 mm on two faces and
an edge. Each plan is checked at every sample against Definition 1 (closure (8) on the real
surface, collisions with the object's own geoms, the grasp forces), independently against the
simulator's MuJoCo model, and for its quality (the controller's `contact_quality`).
"""

import functools

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from cosam_controller.messages import desired_path
from cosam_core.contact_kinematics import wrap_angle
from cosam_core.contact_motion import contact_quality
from cosam_core.exceptions import InvalidInputError
from cosam_core.hand_model import fingertip_poses
from cosam_core.inverse_kinematics import grasp_configuration
from cosam_core.model import ObjectModel
from cosam_core.tip_contacts import measure_tip_contacts
from cosam_msgs.msg import GraspPath
from cosam_planner.contacts import ContactSpace
from cosam_planner.feasibility import (
    BALL_BODY,
    CollisionScene,
    FeasibilityChecker,
    FeasibilityConfig,
    GraspState,
)
from cosam_planner.messages import configuration_message
from cosam_planner.planning import PLANNED, ManipulationPlanner, PlannerConfig, measured_state
from cosam_planner.timing import rolled_contact_coordinates, rolled_tip_contacts
from cosam_sim.simulation import HandSimulation, SimulationConfig
import models

T0 = 0.02  # coarser than the graph's 2 ms: the every-sample checks stay short
START = models.SECTION5_BALL_START
GOALS = {
    'egg': pin.SE3(pin.exp3(np.array([0.0, 0.0, np.radians(30.0)])), START + [0.0, 0.0, 0.06]),
    'capsule': models.ball_pose(START + [0.0, 0.0, 0.04]),
    'rounded_box': models.ball_pose(START + [0.0, 0.0, 0.03]),
}
FORCE_STRIDE = 5  # Problem 1 on every 5th sample (the rest of Definition 1 on every one)


def shape_model(shape: str):
    return models.MODEL.with_overrides({'object': models.SHAPE_GRASPS[shape][0]})


def make_planner(shape: str, scene_name: str = 'scene', **config) -> ManipulationPlanner:
    model = shape_model(shape)
    scene = CollisionScene(scene_name, object_model=model.object)
    checker = FeasibilityChecker(models.hand(), scene, FeasibilityConfig(model=model))
    config.setdefault('time_budget', 600.0)
    return ManipulationPlanner(checker, PlannerConfig(**config))


def start_state(planner: ManipulationPlanner, shape: str) -> GraspState:
    _, eta, patches = models.SHAPE_GRASPS[shape]
    pose = models.ball_pose(START)
    q = grasp_configuration(
        planner.hand, pose, planner.surface, eta, object_patches=np.array(patches)
    )
    return measured_state(planner.checker, pose, q)


@functools.cache
def planned(shape: str) -> dict:
    """The plan of `shape` to its goal (made once for all the tests)."""
    planner = make_planner(shape)
    start = start_state(planner, shape)
    result = planner.plan(start, GOALS[shape], T0)
    print(
        f'{shape}: {result.reason}; quality {result.path.quality[0]:.4f} -> '
        f'{result.path.quality[-1]:.4f}, {len(result.path.waypoints)} waypoints'
        if result.success
        else f'{shape}: {result.reason}'
    )
    return {'shape': shape, 'planner': planner, 'start': start, 'result': result}


@pytest.fixture(params=sorted(GOALS))
def plan(request) -> dict:
    return planned(request.param)


def test_every_shape_is_planned_to_its_goal(plan):
    result = plan['result']
    assert result.status == PLANNED, result.reason
    path = result.path
    assert path.states[0] is plan['start']
    goal = GOALS[plan['shape']]
    np.testing.assert_allclose(
        path.states[-1].object_pose.homogeneous, goal.homogeneous, atol=1e-12
    )
    np.testing.assert_allclose(np.diff(path.times), T0, atol=1e-9)


def test_every_sample_meets_definition_1_on_the_real_surface(plan):
    """Definition 1 at every sample (the forces at every FORCE_STRIDE-th), the closure residual
    (8) on each contact's patch below its tolerance, and the tips on the surface: eq. (8)
    inverted by the controller's measure_tip_contacts gives the planned squeeze and patches."""
    planner, path = plan['planner'], plan['result'].path
    checker, cfg = planner.checker, planner.checker.config
    worst = 0.0
    for k, state in enumerate(path.states):
        result = checker.check(state, check_forces=k % FORCE_STRIDE == 0)
        assert result.feasible, f'{plan["shape"]} sample {k}: {result}'
        worst = max(worst, checker.closure_residuals(state)[:, 0].max())
        tips = fingertip_poses(planner.hand, state.joint_positions)
        contacts, _, _ = measure_tip_contacts(
            state.object_pose,
            np.array([t.rotation for t in tips]),
            np.array([t.translation for t in tips]),
            planner.surface,
            planner.hand.tip_radius,
        )
        np.testing.assert_allclose(-contacts.gaps, state.penetration, atol=cfg.closure_tolerance)
        assert contacts.object_patches == state.patches()
    assert worst < cfg.closure_tolerance
    print(f'{plan["shape"]}: largest closure residual {worst * 1e3:.2e} mm')


def test_no_sample_collides_in_the_simulators_model(plan):
    """Independently of the planner's scene: in the simulator's MuJoCo model of the shape
    (cosam_sim), no geom but the fingertips touches the object at any sample."""
    sim = HandSimulation(SimulationConfig(object=shape_model(plan['shape']).object))
    m = sim.model
    data = mujoco.MjData(m)
    body = m.body(BALL_BODY).id
    pieces = {g for g in range(m.ngeom) if m.geom_bodyid[g] == body}
    tips = {m.geom(f'finger{i}_tip_collision').id for i in (1, 2, 3)}
    joint = m.joint('ball_joint').qposadr[0]
    hand_qpos = [m.joint(n).qposadr[0] for n in plan['planner'].hand.joint_names]
    for k, state in enumerate(plan['result'].path.states):
        data.qpos[hand_qpos] = state.joint_positions
        data.qpos[joint : joint + 3] = state.object_pose.translation
        quat = pin.Quaternion(state.object_pose.rotation)
        data.qpos[joint + 3 : joint + 7] = [quat.w, quat.x, quat.y, quat.z]
        mujoco.mj_kinematics(m, data)
        mujoco.mj_collision(m, data)
        for c in data.contact[: data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            if (g1 in pieces) != (g2 in pieces) and c.dist < 0.0:
                other = g2 if g1 in pieces else g1
                assert other in tips, f'sample {k}: {m.geom(other).name} touches the object'


def test_the_goal_quality_is_at_least_the_starts(plan):
    """The quality of every sample is the controller's contact_quality (the squeeze balance on
    these shapes), and the plan ends at least as high as it starts."""
    planner, path = plan['planner'], plan['result'].path
    for k in (0, len(path.states) // 2, len(path.states) - 1):
        state = path.states[k]
        expected = contact_quality(
            planner.surface,
            state.patches(),
            state.contact_coordinates[:, 0:2],
            planner.checker.model.object.bounding_radius,
        )
        assert path.quality[k] == pytest.approx(expected, abs=1e-12)
    assert path.quality[-1] >= path.quality[0] - 1e-12


def test_the_egg_turns_30_degrees_on_its_way_up():
    plan = planned('egg')
    path = plan['result'].path
    end = path.states[-1].object_pose
    assert np.degrees(np.linalg.norm(pin.log3(end.rotation))) == pytest.approx(30.0, abs=1e-9)
    assert end.translation[2] - START[2] == pytest.approx(0.06, abs=1e-12)
    assert path.quality[-1] > 0.99 > path.quality[0]


def test_the_capsules_contacts_roll_up_the_squeeze_balance():
    plan = planned('capsule')
    """The capsule standing on end: the contacts move on its side (patch 0) towards the
    balance, the tips rolling (their own contact points move)."""
    planner, path = plan['planner'], plan['result'].path
    first, last = path.states[0], path.states[-1]
    assert last.patches() == (0, 0, 0)
    moved = planner.contacts.points(
        last.contact_coordinates[:, 0:2], last.patches()
    ) - planner.contacts.points(first.contact_coordinates[:, 0:2], first.patches())
    assert np.linalg.norm(moved, axis=1).max() > 0.005  # [m]
    rolled = wrap_angle(last.contact_coordinates[:, 3:5] - first.contact_coordinates[:, 3:5])
    assert np.abs(rolled).max() > 0.05  # [rad] on the tip
    assert path.quality[-1] > 0.99 > path.quality[0]


def test_the_rounded_box_keeps_its_faces_and_edge():
    plan = planned('rounded_box')
    path = plan['result'].path
    assert all(s.patches() == (1, 3, 14) for s in path.states)


def test_a_paths_patches_reach_the_controller_through_its_message():
    """Each GraspConfiguration names its contacts' object patches; the controller's
    DesiredPath of the message has them per configuration (the ball's path names patch 0,
    which the controller reads as no patches)."""
    path = planned('rounded_box')['result'].path
    msg = GraspPath(
        sample_period=T0,
        joint_names=list(models.hand().joint_names),
        configurations=[configuration_message(s) for s in path.states],
    )
    desired = desired_path(msg, int(round(T0 * 1e9)), list(models.hand().joint_names))
    assert desired.patches(0) == (1, 3, 14) and desired.patches(len(desired) - 1) == (1, 3, 14)
    np.testing.assert_array_equal(
        desired.contact_coordinates, [s.contact_coordinates for s in path.states]
    )
    msg.configurations = msg.configurations[:1]
    msg.configurations[0].object_patches = [0, 0, 0]
    assert (
        desired_path(msg, int(round(T0 * 1e9)), list(models.hand().joint_names)).object_patches
        is None
    )
    msg.configurations[0].object_patches = [1, 3]
    with pytest.raises(InvalidInputError, match='names 2 object patches'):
        desired_path(msg, int(round(T0 * 1e9)), list(models.hand().joint_names))


def test_the_egg_goes_round_the_obstacle():
    """scene_obstacle's block stops the egg's straight 100 mm lift (the egg's own geom hits
    it); RRT-Connect samples poses and contacts on the egg's surface and goes round it, every
    sample feasible."""
    planner = make_planner('egg', 'scene_obstacle')
    start = start_state(planner, 'egg')
    goal = models.ball_pose(START + [0.0, 0.0, models.SECTION5_LIFT])
    blocked = [
        planner.evaluate(
            models.ball_pose(START + [0.0, 0.0, dz]),
            start.contact_coordinates[:, 0:2],
            None,
            np.zeros(3),
            patches=start.patches(),
        )[1]
        for dz in np.linspace(0.0, models.SECTION5_LIFT, 11)
    ]
    assert any(r.violated == 'collision: ball_geom-obstacle' for r in blocked)
    result = planner.plan(start, goal, T0)
    assert result.status == PLANNED, result.reason
    path = result.path
    assert path.method == 'rrt' and len(path.waypoints) >= 3
    np.testing.assert_allclose(
        path.states[-1].object_pose.homogeneous, goal.homogeneous, atol=1e-12
    )
    for k, state in enumerate(path.states):
        check = planner.checker.check(state, check_forces=k % FORCE_STRIDE == 0)
        assert check.feasible, f'sample {k}: {check}'
    assert path.quality[-1] >= path.quality[0]


def test_the_collision_scene_has_the_simulators_object_geoms():
    """The planner's scene builds the object from the model as the simulator does (the
    simulator's object_geoms): the same geoms, sizes and placements."""
    for shape in GOALS:
        obj = shape_model(shape).object
        scene = CollisionScene('scene', object_model=obj).model
        sim = HandSimulation(SimulationConfig(object=obj)).model
        ours = [g for g in range(scene.ngeom) if scene.geom_bodyid[g] == scene.body('ball').id]
        theirs = [g for g in range(sim.ngeom) if sim.geom_bodyid[g] == sim.body('ball').id]
        assert len(ours) == len(theirs) > 0
        for a, b in zip(ours, theirs, strict=True):
            assert scene.geom_type[a] == sim.geom_type[b]
            np.testing.assert_allclose(scene.geom_size[a], sim.geom_size[b])
            np.testing.assert_allclose(scene.geom_pos[a], sim.geom_pos[b])
            np.testing.assert_allclose(scene.geom_quat[a], sim.geom_quat[b])


def test_contacts_interpolate_across_a_seam_on_the_surface():
    """From the rounded box's face −x (patch 1) round its vertical edge to the face −y: the way
    stays on the surface, changes patch at the seams, and ends exactly at both contacts."""
    obj = shape_model('rounded_box').object
    space = ContactSpace(obj)
    surface = space.surface
    a_point, b_point = np.array([[-0.03, -0.005, 0.0]]), np.array([[-0.01, -0.025, 0.0]])
    a, a_patches = space.on_surface(a_point)
    b, b_patches = space.on_surface(b_point)
    assert a_patches != b_patches
    seen = set()
    previous = a_point[0]
    for s in np.linspace(0.0, 1.0, 41):
        alpha, patches = space.interpolate(a, a_patches, b, b_patches, s)
        point = space.points(alpha, patches)[0]
        assert abs(surface.signed_distance(point)) < 1e-9
        assert surface.patches[patches[0]].excess(alpha[0]) < 1e-9
        assert np.linalg.norm(point - previous) < 0.002
        previous = point
        seen.add(patches[0])
    assert len(seen) >= 3  # face, edge, face
    np.testing.assert_allclose(space.points(alpha, patches), b_point, atol=1e-12)
    assert space.change(a, a_patches, b, b_patches) == pytest.approx(
        np.linalg.norm(b_point - a_point) / obj.bounding_radius
    )


def test_rolled_tips_on_a_round_ellipsoid_are_the_balls():
    """rolled_tip_contacts (tip_contacts.rolling_rates on any surface) on an ellipsoid with
    equal semi-axes, whose chart is the ball's (latitude, longitude), rolls the tips as the
    ball's closed forms do (rolled_contact_coordinates) for a knot's step, to third order."""
    radius = 0.035
    ball = make_planner_ball_eta(radius)
    round_egg = ObjectModel('ellipsoid', 0.08, 0.5, semi_axes=(radius, radius, radius))
    space = ContactSpace(round_egg)
    tip_radius = models.hand().tip_radius
    step = np.array([[0.004, -0.007], [-0.003, 0.008], [0.005, 0.006]])
    alpha = ball[:, 0:2] + step
    expected = rolled_contact_coordinates(ball, alpha, np.zeros(3), radius, tip_radius)
    rolled, patches = rolled_tip_contacts(space, ball, (0, 0, 0), alpha, (0, 0, 0), tip_radius)
    assert patches == (0, 0, 0)
    np.testing.assert_array_equal(rolled[:, 0:2], alpha)
    assert np.abs(rolled[:, 3:5] - ball[:, 3:5]).max() > 1e-2  # the tips rolled
    np.testing.assert_allclose(wrap_angle(rolled - expected), 0.0, atol=1e-6)


def make_planner_ball_eta(radius: float) -> np.ndarray:
    """η of the §5 grasp on the ball of radius [m], read off the fingertips."""
    hand = models.hand()
    pose = models.ball_pose(START)
    q = grasp_configuration(hand, pose, radius, models.SECTION5_INITIAL_ETA)
    checker = FeasibilityChecker(hand, CollisionScene('scene', radius))
    return measured_state(checker, pose, q).contact_coordinates


def test_contacts_off_their_patch_are_named_and_the_latitude_band_is_the_balls():
    planner = make_planner('rounded_box')
    state = start_state(planner, 'rounded_box')
    assert planner.checker.check(state, check_forces=False).feasible
    eta = state.contact_coordinates.copy()
    eta[0, 0:2] += 0.02  # 20 mm off the face −x
    off = GraspState(
        state.object_pose,
        eta,
        state.joint_positions,
        state.object_wrench,
        state.penetration,
        state.object_patches,
    )
    result = planner.checker.check(off, check_forces=False)
    assert result.violated.startswith('contact_limit: finger1 off the')
    # The latitude band is the ball's (as in the controller): on the egg's chart a contact
    # beyond it is not a contact limit (here the closure, the tips left where they were).
    egg = make_planner('egg')
    high = start_state(egg, 'egg')
    eta = high.contact_coordinates.copy()
    eta[:, 0] = 1.2 * egg.checker.config.max_contact_latitude
    moved = GraspState(
        high.object_pose,
        eta,
        high.joint_positions,
        high.object_wrench,
        high.penetration,
        high.object_patches,
    )
    assert egg.checker.check(moved, check_forces=False).kind == 'closure'
