"""The planner node alone: action goals, the latched path, status relay, cancel, bad goals,
obstacles at run time. The test plays the simulator (sensors, /clock) and the controller
(/cosam/status)."""

from dataclasses import dataclass
import math
import subprocess
import threading

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Pose, PoseStamped
import numpy as np
import pinocchio as pin
import pytest
from rclpy.action import ActionClient
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from cosam_core.inverse_kinematics import grasp_configuration
from cosam_core.model import dump_model
from cosam_msgs.action import Manipulate
from cosam_msgs.msg import Contact, ContactArray, GraspPath, ManipulationStatus
from cosam_planner.feasibility import CollisionScene, FeasibilityChecker, Obstacle
from cosam_planner.messages import obstacle_from_marker
from cosam_ros import topics
from cosam_ros.conversions import nanoseconds, pose_from_se3, se3_from_pose
from graphutil import log_text, node_command, running_nodes
import models
from rosutil import REPO, isolated_env, next_domain_id

pytestmark = pytest.mark.ros

PARAMS = REPO / 'ros_ws' / 'src' / 'cosam_planner' / 'config' / 'planner.yaml'
T0 = 0.01
CLOCK_NS = 1_000_000_000  # the sensors' fixed sim time: 1 s
RADIUS = 0.035
Result = Manipulate.Result


class FakeWorld:
    """Sensors of a hand holding the ball still (equilateral §5 final grasp at 90 mm), each
    publication stamped as the next sample (so camera frames span the planner's
    pose_average_window), a /clock that stands still unless a test moves it, the paths the
    planner publishes, and a status publisher."""

    def __init__(self, ctx):
        hand = models.hand()
        self.ctx = ctx
        self.pose = models.ball_pose(models.SECTION5_BALL_START)
        self.q = grasp_configuration(hand, self.pose, RADIUS, models.SECTION5_FINAL_ETA)
        self.joint_names = list(hand.joint_names)
        self.clock_ns = CLOCK_NS
        self.sensor_ns = CLOCK_NS
        self.stalled = False  # True: every publication re-sends the same sample
        self.contacts_off = False  # True: no /hand/contacts (a measurement waits for them)
        self.streaming = 0  # a path id: each publication sends its EXECUTING status too
        node = ctx.node
        self.clock_pub = node.create_publisher(Clock, topics.CLOCK, topics.CLOCK_QOS)
        self.pose_pub = node.create_publisher(PoseStamped, topics.OBJECT_POSE, topics.SENSOR_QOS)
        self.joint_pub = node.create_publisher(JointState, topics.JOINT_STATES, topics.SENSOR_QOS)
        self.contact_pub = node.create_publisher(ContactArray, topics.CONTACTS, topics.SENSOR_QOS)
        self.status_pub = node.create_publisher(
            ManipulationStatus, topics.STATUS, topics.SENSOR_QOS
        )
        self.obstacle_pub = node.create_publisher(
            MarkerArray, topics.OBSTACLES, topics.LATCHED_QOS
        )
        self.goal_pub = node.create_publisher(PoseStamped, topics.GOAL_POSE, topics.COMMAND_QOS)
        self.paths: list[GraspPath] = []
        node.create_subscription(GraspPath, topics.PATH, self.paths.append, topics.LATCHED_QOS)
        node.create_timer(0.02, self.publish)

    def stamp(self) -> Time:
        return Time(sec=self.clock_ns // 10**9, nanosec=self.clock_ns % 10**9)

    def publish(self) -> None:
        self.clock_pub.publish(Clock(clock=self.stamp()))
        if not self.stalled:
            self.sensor_ns += round(T0 * 1e9)
        stamp = Time(sec=self.sensor_ns // 10**9, nanosec=self.sensor_ns % 10**9)
        pose = PoseStamped(pose=pose_from_se3(self.pose))
        pose.header.stamp, pose.header.frame_id = stamp, 'world'
        self.pose_pub.publish(pose)
        joints = JointState(name=self.joint_names, position=self.q.tolist())
        joints.header.stamp, joints.header.frame_id = stamp, 'world'
        self.joint_pub.publish(joints)
        contacts = ContactArray(contacts=[Contact(finger=i, in_contact=True) for i in (1, 2, 3)])
        contacts.header.stamp, contacts.header.frame_id = stamp, 'world'
        if not self.contacts_off:
            self.contact_pub.publish(contacts)
        if self.streaming:
            self.status(self.streaming, ManipulationStatus.EXECUTING, progress=0.3)

    def status(self, path_id: int, state: int, **fields) -> None:
        msg = ManipulationStatus(path_id=path_id, state=state, **fields)
        msg.header.stamp, msg.header.frame_id = self.stamp(), 'world'
        self.status_pub.publish(msg)

    def wait_for_paths(self, count: int, timeout: float = 60.0) -> GraspPath:
        assert self.ctx.spin_until(lambda: len(self.paths) >= count, timeout), (
            f'{len(self.paths)} paths, waiting for {count}'
        )
        return self.paths[count - 1]


@dataclass
class Graph:
    ctx: object
    procs: dict
    world: FakeWorld
    client: ActionClient
    tmp: object


@pytest.fixture(scope='module')
def graph(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('planner_node')
    command = node_command(
        'cosam_planner',
        'planner_node',
        PARAMS,
        # The fake world sends a status only when a test says so.
        # The fake world is the camera: the planner takes the object pose from /object/pose.
        {
            'control_period': T0,
            'planning_time_budget': 30.0,
            'controller_silence_timeout': 3600.0,
            'object_pose_source': 'camera',
        },
    )
    with running_nodes(tmp, [('planner', command)]) as (ctx, procs):
        world = FakeWorld(ctx)
        client = ActionClient(ctx.node, Manipulate, topics.MANIPULATE_ACTION)
        assert ctx.spin_until(client.server_is_ready, 60.0), log_text(tmp, 'planner')
        yield Graph(ctx, procs, world, client, tmp)
        assert procs['planner'].poll() is None, log_text(tmp, 'planner')


def goal_at(
    center, frame: str = 'world', quaternion=(0.0, 0.0, 0.0, 1.0), duration: float = 0.0
) -> Manipulate.Goal:
    target = PoseStamped()
    target.header.frame_id = frame
    target.pose.position.x, target.pose.position.y, target.pose.position.z = (
        float(v) for v in center
    )
    o = target.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion)
    return Manipulate.Goal(target_pose=target, duration=duration)


def send(graph: Graph, goal: Manipulate.Goal):
    feedback = []
    future = graph.client.send_goal_async(
        goal, feedback_callback=lambda f: feedback.append(f.feedback)
    )
    assert graph.ctx.spin_until(future.done, 30.0)
    handle = future.result()
    assert handle.accepted
    return handle, handle.get_result_async(), feedback


def result_of(graph: Graph, result_future, timeout: float = 90.0):
    assert graph.ctx.spin_until(result_future.done, timeout), log_text(graph.tmp, 'planner')
    return result_future.result().result


LIFT = models.SECTION5_BALL_START + np.array([0.0, 0.0, 0.01])


def test_action_goal_gets_a_path_and_succeeds_on_status(graph):
    world = graph.world
    count = len(world.paths)
    handle, result_future, feedback = send(graph, goal_at(LIFT))
    path = world.wait_for_paths(count + 1)
    assert path.header.frame_id == 'world'
    assert path.path_id >= 1
    assert path.sample_period == pytest.approx(T0)
    assert list(path.joint_names) == world.joint_names
    assert not path.contacts_free
    # Starts a little after now, on a sample, at the measured configuration (no jump).
    start_ns = nanoseconds(path.start_time)
    assert start_ns >= CLOCK_NS and start_ns % int(T0 * 1e9) == 0
    first, last = path.configurations[0], path.configurations[-1]
    np.testing.assert_allclose(first.joint_positions, world.q, atol=1e-12)
    np.testing.assert_allclose(
        se3_from_pose(first.object_pose).homogeneous, world.pose.homogeneous, atol=1e-9
    )
    np.testing.assert_allclose(se3_from_pose(last.object_pose).translation, LIFT, atol=1e-9)
    assert len(first.contact_coordinates) == 15
    assert first.object_wrench.force.z == pytest.approx(0.08 * 9.81)
    # 10 mm at 10 mm/s with 1 s of acceleration: 2 s, sampled at T0.
    assert len(path.configurations) == round(2.0 / T0) + 1
    # The controller's status of another path is not relayed; this one's is.
    world.status(path.path_id + 100, ManipulationStatus.SUCCEEDED)
    world.status(
        path.path_id,
        ManipulationStatus.EXECUTING,
        progress=0.5,
        position_error=0.002,
        grasp_quality=0.99,
        friction_margin=0.3,
    )
    assert graph.ctx.spin_until(lambda: feedback, 30.0)
    assert feedback[-1].progress == pytest.approx(0.5)
    assert feedback[-1].friction_margin == pytest.approx(0.3)
    assert not result_future.done()
    world.status(
        path.path_id,
        ManipulationStatus.SUCCEEDED,
        progress=1.0,
        position_error=0.0004,
        orientation_error=0.001,
        grasp_quality=1.0,
        reason='goal reached',
    )
    result = result_of(graph, result_future)
    assert result.code == Result.SUCCEEDED and result.success
    assert result.position_error == pytest.approx(0.0004)
    assert result.orientation_error == pytest.approx(0.001)
    assert result.reason == 'goal reached'


@pytest.mark.parametrize(
    'goal, code, reason',
    [
        (goal_at([math.nan, 0.0, 0.1]), Result.INVALID_GOAL, 'not 3 finite'),
        (
            goal_at([0.0, 0.0, 0.1], quaternion=(0.0, 0.0, 0.0, 0.0)),
            Result.INVALID_GOAL,
            'quaternion norm 0',
        ),
        (
            goal_at([0.0, 0.0, 0.1], quaternion=(0.0, 0.0, 0.0, 2.0)),
            Result.INVALID_GOAL,
            'quaternion norm 2',
        ),
        (goal_at([0.0, 0.0, 0.1], frame='map'), Result.INVALID_GOAL, "unknown goal frame 'map'"),
        (goal_at([0.0, 0.0, 0.1], duration=-1.0), Result.INVALID_GOAL, 'duration -1.0'),
        (goal_at([0.0, 0.0, 0.1], duration=1e5), Result.INVALID_GOAL, 'duration 100000.0'),
        (goal_at([0.0, 0.0, 0.5]), Result.UNREACHABLE, 'outside the workspace box'),
        (goal_at([0.0, 0.0, 0.03]), Result.UNREACHABLE, 'outside the workspace box'),
        (goal_at([0.0, 0.0, 0.072]), Result.UNREACHABLE, 'no feasible grasp at the goal pose'),
    ],
)
def test_bad_goals_are_rejected_with_their_code(graph, goal, code, reason):
    count = len(graph.world.paths)
    _, result_future, _ = send(graph, goal)
    result = result_of(graph, result_future)
    assert result.code == code and not result.success
    assert reason in result.reason
    # No path: the controller keeps holding.
    graph.ctx.spin_until(lambda: False, 0.3)
    assert len(graph.world.paths) == count


def test_cancel_publishes_a_hold_path(graph):
    world = graph.world
    count = len(world.paths)
    handle, result_future, _ = send(graph, goal_at(LIFT))
    path = world.wait_for_paths(count + 1)
    cancel = handle.cancel_goal_async()
    assert graph.ctx.spin_until(cancel.done, 30.0)
    result = result_of(graph, result_future)
    assert result.code == Result.CANCELED and not result.success
    hold = world.wait_for_paths(count + 2)
    assert hold.path_id > path.path_id
    assert len(hold.configurations) == 1
    np.testing.assert_allclose(hold.configurations[0].joint_positions, world.q, atol=1e-12)


def test_a_cancel_while_planning_stops_the_search(graph):
    """A goal canceled at once, while its 100 mm lift is still being planned (seconds at
    T0 = 10 ms): the search stops at its next configuration, the goal ends CANCELED with the
    reason, and no path is published."""
    world = graph.world
    count = len(world.paths)
    handle, result_future, _ = send(graph, goal_at(LIFT + np.array([0.0, 0.0, 0.09])))
    cancel = handle.cancel_goal_async()
    assert graph.ctx.spin_until(cancel.done, 30.0)
    result = result_of(graph, result_future)
    assert result.code == Result.CANCELED and not result.success
    assert result.reason == 'canceled while planning'
    assert len(world.paths) == count


SENSORS = (topics.OBJECT_POSE, topics.JOINT_STATES, topics.CONTACTS)


def test_sensors_are_subscribed_only_to_measure_and_a_cancel_measures_afresh(graph):
    """While a path runs and nothing needs a measurement, the planner subscribes to no sensor
    (so it takes no sensor message) and to /cosam/status only while a goal runs; a cancel
    subscribes again and holds where the hand is then, not where the path started."""
    world, node = graph.world, graph.ctx.node

    def subscribed() -> list:
        return [node.count_subscribers(t) for t in (*SENSORS, topics.STATUS)]

    assert graph.ctx.spin_until(lambda: subscribed() == [0, 0, 0, 0], 30.0), subscribed()
    count = len(world.paths)
    handle, result_future, feedback = send(graph, goal_at(LIFT))
    path = world.wait_for_paths(count + 1)
    np.testing.assert_allclose(path.configurations[0].joint_positions, world.q, atol=1e-12)
    assert graph.ctx.spin_until(lambda: subscribed() == [0, 0, 0, 1], 30.0), subscribed()
    # The path runs, its statuses are relayed: the graph shows no sensor subscription at any
    # look (one every spin of the test, ≤ 50 ms apart) meanwhile.
    looks = []
    for progress in (0.2, 0.4, 0.6):
        world.status(path.path_id, ManipulationStatus.EXECUTING, progress=progress)
        assert graph.ctx.spin_until(
            lambda p=progress: (
                looks.append(subscribed())
                or (feedback and feedback[-1].progress == pytest.approx(p))
            ),
            30.0,
        )
        graph.ctx.spin_until(lambda: looks.append(subscribed()) and False, 0.5)
    assert len(looks) > 10 and all(look == [0, 0, 0, 1] for look in looks), looks
    assert not result_future.done()
    # The hand has moved (the ball 2 mm up, the same contacts) when the goal is cancelled.
    start_pose, start_q = world.pose, world.q
    moved = models.ball_pose(models.SECTION5_BALL_START + np.array([0.0, 0.0, 0.002]))
    world.pose = moved
    world.q = grasp_configuration(models.hand(), moved, RADIUS, models.SECTION5_FINAL_ETA)
    try:
        cancel = handle.cancel_goal_async()
        assert graph.ctx.spin_until(cancel.done, 30.0)
        assert result_of(graph, result_future).code == Result.CANCELED
        hold = world.wait_for_paths(count + 2)
        np.testing.assert_allclose(hold.configurations[0].joint_positions, world.q, atol=1e-12)
        np.testing.assert_allclose(
            se3_from_pose(hold.configurations[0].object_pose).homogeneous,
            moved.homogeneous,
            atol=1e-9,
        )
        assert np.abs(world.q - start_q).max() > 1e-3
    finally:
        world.pose, world.q = start_pose, start_q
    # The goal over, the planner subscribes to nothing of the 1/T0 streams.
    assert graph.ctx.spin_until(lambda: subscribed() == [0, 0, 0, 0], 30.0), subscribed()


def test_clock_is_read_only_to_measure_or_while_the_controller_is_silent(graph):
    """No reader of /clock while nothing is measured: a measurement (here one waiting for the
    contacts) subscribes the sensors and /clock; while the path runs and the controller's
    statuses come, only /cosam/status is subscribed (sim time from their stamps); a controller
    silent for a second makes the goal read /clock until a status comes again."""
    world, node = graph.world, graph.ctx.node
    topics_seen = (*SENSORS, topics.CLOCK, topics.STATUS)

    def subscribed() -> list:
        return [node.count_subscribers(t) for t in topics_seen]

    assert graph.ctx.spin_until(lambda: subscribed() == [0, 0, 0, 0, 0], 30.0), subscribed()
    count = len(world.paths)
    world.contacts_off = True
    try:
        handle, result_future, feedback = send(graph, goal_at(LIFT))
        assert graph.ctx.spin_until(lambda: subscribed() == [1, 1, 1, 1, 1], 30.0), subscribed()
        assert len(world.paths) == count
    finally:
        world.contacts_off = False
    path = world.wait_for_paths(count + 1)
    world.streaming = path.path_id
    try:
        assert graph.ctx.spin_until(lambda: subscribed() == [0, 0, 0, 0, 1] and feedback, 30.0), (
            subscribed()
        )
        looks = []
        graph.ctx.spin_until(lambda: looks.append(subscribed()) and False, 1.5)
        assert len(looks) > 10 and all(look == [0, 0, 0, 0, 1] for look in looks), looks
        world.streaming = 0
        assert graph.ctx.spin_until(lambda: subscribed() == [0, 0, 0, 1, 1], 30.0), subscribed()
        world.streaming = path.path_id
        assert graph.ctx.spin_until(lambda: subscribed() == [0, 0, 0, 0, 1], 30.0), subscribed()
    finally:
        world.streaming = 0
    assert feedback[-1].progress == pytest.approx(0.3)
    cancel = handle.cancel_goal_async()
    assert graph.ctx.spin_until(cancel.done, 30.0)
    assert result_of(graph, result_future).code == Result.CANCELED
    assert len(world.wait_for_paths(count + 2).configurations) == 1
    assert graph.ctx.spin_until(lambda: subscribed() == [0, 0, 0, 0, 0], 30.0), subscribed()


def test_a_stalled_simulator_still_gets_a_plan_and_a_hold_path(graph):
    """Stamps that do not advance (a lockstep simulator waiting for a hung node re-sends its
    sample) never span pose_average_window: a measurement averages what came within
    pose_window_timeout (1 s) instead of waiting on."""
    world = graph.world
    count = len(world.paths)
    world.stalled = True
    try:
        handle, result_future, _ = send(graph, goal_at(LIFT))
        path = world.wait_for_paths(count + 1)
        np.testing.assert_allclose(path.configurations[0].joint_positions, world.q, atol=1e-12)
        cancel = handle.cancel_goal_async()
        assert graph.ctx.spin_until(cancel.done, 30.0)
        assert result_of(graph, result_future).code == Result.CANCELED
        hold = world.wait_for_paths(count + 2)
    finally:
        world.stalled = False
    np.testing.assert_allclose(hold.configurations[0].joint_positions, world.q, atol=1e-12)
    assert 'did not come within pose_window_timeout' in log_text(graph.tmp, 'planner')


def test_controller_abort_and_missing_status_abort_the_goal(graph):
    world = graph.world
    count = len(world.paths)
    _, result_future, _ = send(graph, goal_at(LIFT))
    path = world.wait_for_paths(count + 1)
    world.status(
        path.path_id, ManipulationStatus.ABORTED, reason='safe hold: slip', position_error=0.003
    )
    result = result_of(graph, result_future)
    assert result.code == Result.ABORTED
    assert 'safe hold: slip' in result.reason
    assert result.position_error == pytest.approx(0.003)
    # No status at all: aborted status_timeout (5 s of sim time) after the path's end.
    count = len(world.paths)
    _, result_future, _ = send(graph, goal_at(LIFT))
    path = world.wait_for_paths(count + 1)
    end_ns = nanoseconds(path.start_time) + round(2.0 * 1e9)
    world.clock_ns = end_ns + 4 * 10**9
    graph.ctx.spin_until(lambda: False, 0.5)
    assert not result_future.done()
    world.clock_ns = end_ns + 6 * 10**9
    try:
        result = result_of(graph, result_future)
    finally:
        world.clock_ns = CLOCK_NS
    assert result.code == Result.ABORTED
    assert 'no final status' in result.reason
    # The hand is told to hold.
    assert len(world.wait_for_paths(count + 2).configurations) == 1


def test_goal_pose_topic_plans_like_an_action_goal(graph):
    world = graph.world
    count = len(world.paths)
    target = PoseStamped()
    target.header.frame_id = 'world'
    target.pose = pose_from_se3(models.ball_pose(LIFT))
    world.goal_pub.publish(target)
    path = world.wait_for_paths(count + 1)
    np.testing.assert_allclose(
        se3_from_pose(path.configurations[-1].object_pose).translation, LIFT, atol=1e-9
    )
    world.status(path.path_id, ManipulationStatus.SUCCEEDED, reason='goal reached')
    graph.ctx.spin_until(lambda: False, 0.3)


def obstacle_marker(center, action: int = Marker.ADD, marker_id: int = 0) -> Marker:
    marker = Marker(ns='test', id=marker_id, type=Marker.CUBE, action=action)
    marker.header.frame_id = 'world'
    # The scene_obstacle block (at its place: across the straight lift).
    marker.pose = pose_from_se3(
        pin.SE3(pin.exp3(np.array([0.0, 0.0, -0.261799388])), np.asarray(center, dtype=float))
    )
    marker.scale.x, marker.scale.y, marker.scale.z = 0.022, 0.018, 0.04
    return marker


def test_an_obstacle_across_the_path_makes_the_planner_hold_and_replan(graph):
    world = graph.world
    count = len(world.paths)
    goal = models.SECTION5_BALL_START + np.array([0.0, 0.0, 0.1])
    _, result_future, _ = send(graph, goal_at(goal))
    first = world.wait_for_paths(count + 1)
    # The tips have turned a little since the plan: the hold and the new path start there (a
    # fresh measurement), not where the first path started.
    start_q = world.q
    world.q = start_q + 0.01 * np.array(['spin' in n for n in world.joint_names])
    center = [0.037671107, -0.010093943, 0.14]
    try:
        world.obstacle_pub.publish(MarkerArray(markers=[obstacle_marker(center)]))
        hold = world.wait_for_paths(count + 2)
        assert len(hold.configurations) == 1
        replanned = world.wait_for_paths(count + 3)
        turned = world.q
    finally:
        world.q = start_q
    assert replanned.path_id > hold.path_id > first.path_id
    np.testing.assert_allclose(first.configurations[0].joint_positions, start_q, atol=1e-12)
    np.testing.assert_allclose(hold.configurations[0].joint_positions, turned, atol=1e-12)
    np.testing.assert_allclose(replanned.configurations[0].joint_positions, turned, atol=1e-12)
    # The new path keeps clear of the obstacle (checked here with MuJoCo's distances).
    obstacle = obstacle_from_marker(obstacle_marker(center))
    checker = FeasibilityChecker(models.hand(), CollisionScene('scene', RADIUS, [obstacle]))
    assert_path_clear(checker, first, expect_clear=False)
    assert_path_clear(checker, replanned, expect_clear=True)
    # The goal goes on with the new path: its status ends it.
    world.status(first.path_id, ManipulationStatus.SUCCEEDED)
    graph.ctx.spin_until(lambda: False, 0.3)
    assert not result_future.done()
    world.status(replanned.path_id, ManipulationStatus.SUCCEEDED, reason='goal reached')
    assert result_of(graph, result_future).code == Result.SUCCEEDED
    # Remove it again (DELETEALL), for the other tests.
    world.obstacle_pub.publish(MarkerArray(markers=[obstacle_marker(center, Marker.DELETEALL)]))
    graph.ctx.spin_until(lambda: False, 0.5)


def assert_path_clear(checker: FeasibilityChecker, path: GraspPath, expect_clear: bool):
    clear = True
    for c in path.configurations[::5]:
        pose = se3_from_pose(c.object_pose)
        if checker.scene.collisions(np.array(c.joint_positions), pose):
            clear = False
            break
    assert clear == expect_clear


def test_obstacle_markers_are_converted_or_rejected():
    box = obstacle_from_marker(obstacle_marker([0.0, 0.0, 0.1]))
    assert box.shape == 'box' and box.size == pytest.approx((0.011, 0.009, 0.02))
    sphere = Marker(type=Marker.SPHERE)
    sphere.header.frame_id = 'world'
    sphere.pose = Pose()
    sphere.pose.orientation.w = 1.0
    sphere.scale.x = sphere.scale.y = sphere.scale.z = 0.02
    assert isinstance(obstacle_from_marker(sphere), Obstacle)
    assert obstacle_from_marker(sphere).size == (0.01,)
    sphere.scale.z = 0.04
    assert obstacle_from_marker(sphere).shape == 'ellipsoid'
    cylinder = Marker(type=Marker.CYLINDER, pose=sphere.pose)
    cylinder.header.frame_id = 'world'
    cylinder.scale.x, cylinder.scale.y, cylinder.scale.z = 0.02, 0.03, 0.1
    assert obstacle_from_marker(cylinder).size == pytest.approx((0.015, 0.05))
    bad_frame = Marker(type=Marker.CUBE, pose=sphere.pose, scale=sphere.scale)
    bad_frame.header.frame_id = 'map'
    with pytest.raises(ValueError, match='frame'):
        obstacle_from_marker(bad_frame)
    no_orientation = Marker(type=Marker.CUBE, scale=sphere.scale)
    no_orientation.header.frame_id = 'world'
    no_orientation.pose.orientation.w = 0.0  # all zero
    with pytest.raises(ValueError, match='quaternion'):
        obstacle_from_marker(no_orientation)
    arrow = Marker(type=Marker.ARROW, pose=sphere.pose, scale=sphere.scale)
    arrow.header.frame_id = 'world'
    with pytest.raises(ValueError, match='not an obstacle shape'):
        obstacle_from_marker(arrow)
    flat = Marker(type=Marker.CUBE, pose=sphere.pose)
    flat.header.frame_id = 'world'
    with pytest.raises(ValueError, match='scale'):
        obstacle_from_marker(flat)


def test_bad_parameters_refuse_to_start(tmp_path):
    args = node_command('cosam_planner', 'planner_node', PARAMS, {'control_period': -1.0})
    proc = subprocess.run(
        args, env=isolated_env(next_domain_id()), capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = [line for line in proc.stdout.splitlines() if 'cannot start' in line]
    assert len(lines) == 1 and 'control_period' in lines[0]


def test_a_model_of_another_shape_starts(tmp_path):
    """The planner plans every shape of the shared model (issue 15): an egg model starts, the
    node reaching its 'planning on' line, where it used to refuse a shape other than the
    ball."""
    egg = models.MODEL.with_overrides({'object': models.SHAPE_GRASPS['egg'][0]})
    given = {'model_file': str(dump_model(egg, tmp_path / 'egg.yaml'))}
    args = node_command('cosam_planner', 'planner_node', PARAMS, given)
    proc = subprocess.Popen(
        args,
        env=isolated_env(next_domain_id()),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines = []
    timer = threading.Timer(90.0, proc.kill)  # a node that never says either line
    timer.start()
    try:
        for line in proc.stdout:
            lines.append(line)
            if 'planning on' in line or 'cannot start' in line:
                break
    finally:
        timer.cancel()
        proc.terminate()
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    text = ''.join(lines)
    assert 'planning on' in text and 'cannot start' not in text, text
