"""The planner on the running graph, in lockstep: simulator + the four controller
nodes + the planner; goals go through the Manipulate action, the graph executes the plans.

- A goal +20 mm along z in 3 s from the start pose: SUCCEEDED, and the ground-truth object
  ends within 1 mm and 1° of the goal.
- A box placed across the straight path after the goal was sent: the planner holds, replans
  around it, and the system still reaches the goal; neither the ground-truth ball nor any
  finger link (at the measured joint positions) ever touches the box (MuJoCo distances).

The planner's contact speed limit is raised (the §5 grasp turns its contacts by up to 30° on
the way to the optimum: 9 s at the default 0.06 rad/s), which keeps the runs a few simulated
seconds long.
"""

from collections.abc import Iterator
import contextlib
from dataclasses import dataclass, field
from pathlib import Path

from geometry_msgs.msg import PoseStamped
import numpy as np
import pinocchio as pin
import pytest
from rclpy.action import ActionClient
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from cosam_msgs.action import Manipulate
from cosam_msgs.msg import GraspPath, ManipulationStatus
from cosam_planner.feasibility import CollisionScene
from cosam_planner.messages import obstacle_from_marker
from cosam_ros import topics
from cosam_ros.conversions import nanoseconds, pose_from_se3, se3_from_pose
from graphutil import (
    T0_NS,
    GraphObserver,
    check_lockstep_exact,
    controller_nodes,
    log_text,
    node_command,
    running_nodes,
    simulator_node,
)
import models
from rosutil import REPO

pytestmark = [pytest.mark.ros, pytest.mark.graph]

PLANNER_PARAMS = REPO / 'ros_ws' / 'src' / 'cosam_planner' / 'config' / 'planner.yaml'
RADIUS = 0.035  # ball radius [m], as in the configs
FAST_CONTACTS = {'max_contact_speed': 0.2}  # [rad/s]
PLANNER_CLEARANCE = 0.002  # [m], planner.yaml collision_clearance
HANG_GUARD = 900.0  # [s] wall: a hang guard, never a speed assertion
Result = Manipulate.Result


@dataclass
class PlannerGraph:
    """The running graph as seen by the test: what it publishes, the action client, and
    the paths the planner published (in order)."""

    observer: GraphObserver
    client: ActionClient
    procs: dict
    tmp_path: Path
    joints: dict = field(default_factory=dict)
    paths: list = field(default_factory=list)

    @property
    def ctx(self):
        return self.observer.ctx

    def logs(self, *names: str, tail: int = 3000) -> str:
        """The last `tail` characters of the named nodes' logs (all nodes if none named)."""
        return '\n'.join(
            f'--- {n}\n{log_text(self.tmp_path, n)[-tail:]}' for n in (names or self.procs)
        )

    def wait_for_paths(self, count: int) -> GraspPath:
        """The `count`-th path the planner published (waits for it)."""
        assert self.ctx.spin_until(lambda: len(self.paths) >= count, HANG_GUARD), (
            f'{len(self.paths)} paths, waiting for {count}\n' + self.logs('planner')
        )
        return self.paths[count - 1]


def planner_node(**overrides) -> tuple:
    """(name, command) of the planner with its config and `overrides`."""
    return ('planner', node_command('cosam_planner', 'planner_node', PLANNER_PARAMS, overrides))


@contextlib.contextmanager
def running_planner_graph(
    tmp_path: Path, planner: dict = None, sim: dict = None, controller: dict = None
) -> Iterator[PlannerGraph]:
    """The simulator, the four controller nodes and the planner in lockstep on an isolated
    domain; yields a PlannerGraph once the loop is closed and the action server answers, and
    checks at the end that no node died (every process is stopped also on failure)."""
    sim = {'lockstep_timeout': 2.0, **(sim or {})}
    nodes = (
        [simulator_node(**sim)]
        + controller_nodes(**(controller or {}))
        + [planner_node(**(planner or {}))]
    )
    with running_nodes(tmp_path, nodes) as (ctx, procs):
        observer = GraphObserver(ctx)
        client = ActionClient(ctx.node, Manipulate, topics.MANIPULATE_ACTION)
        graph = PlannerGraph(observer, client, procs, tmp_path)
        ctx.node.create_subscription(
            GraspPath, topics.PATH, graph.paths.append, topics.LATCHED_QOS
        )
        ctx.node.create_subscription(
            JointState,
            topics.JOINT_STATES,
            lambda m: graph.joints.setdefault(nanoseconds(m.header.stamp) // T0_NS, m),
            1000,
        )
        assert observer.wait_for_sample(10, timeout=HANG_GUARD), graph.logs()
        assert ctx.spin_until(client.server_is_ready, HANG_GUARD), graph.logs('planner')
        yield graph
        for name, proc in procs.items():
            assert proc.poll() is None, f'{name} died:\n{graph.logs(name)}'


def start_pose(graph: PlannerGraph) -> tuple[int, pin.SE3]:
    """(k, ground-truth object pose) of the newest sample the whole graph answered."""
    k = graph.observer.latest_sample()
    return k, se3_from_pose(graph.observer.truth[k].pose)


def goal_message(goal: pin.SE3, duration: float) -> Manipulate.Goal:
    target = PoseStamped(pose=pose_from_se3(goal))
    target.header.frame_id = topics.WORLD_FRAME
    return Manipulate.Goal(target_pose=target, duration=duration)


def send_goal(graph: PlannerGraph, goal: pin.SE3, duration: float) -> tuple:
    """Send a Manipulate goal; (result future, feedback list)."""
    feedback = []
    future = graph.client.send_goal_async(
        goal_message(goal, duration), feedback_callback=lambda f: feedback.append(f.feedback)
    )
    assert graph.ctx.spin_until(future.done, HANG_GUARD), graph.logs('planner')
    handle = future.result()
    assert handle.accepted
    return handle.get_result_async(), feedback


def wait_result(graph: PlannerGraph, future) -> Manipulate.Result:
    assert graph.ctx.spin_until(future.done, HANG_GUARD), graph.logs()
    return future.result().result


def final_sample(graph: PlannerGraph, path_id: int) -> int:
    """The first sample at which the controller reported SUCCEEDED for `path_id` (waits for
    it: the action result may arrive before the status message it came from)."""

    def done() -> list:
        return [
            k
            for k, s in graph.observer.status.items()
            if s.path_id == path_id and s.state == ManipulationStatus.SUCCEEDED
        ]

    assert graph.ctx.spin_until(lambda: bool(done()), HANG_GUARD), (
        f'no SUCCEEDED status of path {path_id}'
    )
    return min(done())


def pose_errors(actual: pin.SE3, goal: pin.SE3) -> tuple[float, float]:
    """(position error [m], orientation error [rad]) of `actual` from `goal`."""
    position = float(np.linalg.norm(actual.translation - goal.translation))
    orientation = float(np.linalg.norm(pin.log3(goal.rotation.T @ actual.rotation)))
    return position, orientation


def assert_at_goal(graph: PlannerGraph, k: int, goal: pin.SE3) -> None:
    """The ground-truth object at sample k is within 1 mm and 1° of `goal`."""
    position, orientation = pose_errors(se3_from_pose(graph.observer.truth[k].pose), goal)
    assert position < 1e-3, f'{1e3 * position:.3f} mm from the goal at sample {k}'
    assert orientation < np.deg2rad(1.0), f'{np.rad2deg(orientation):.3f} deg from the goal'


def assert_never_dropped(graph: PlannerGraph, k0: int, k_end: int) -> None:
    contacts = graph.observer.contacts
    lost = [
        k
        for k in range(k0, k_end + 1)
        if k in contacts and not all(c.in_contact for c in contacts[k].contacts)
    ]
    assert not lost, f'contact lost at samples {lost[:5]}...'


def planner_subscriptions(graph: PlannerGraph) -> set:
    """The 1/T0 topics the planner subscribes to now (as the graph shows it)."""
    return {
        t
        for t in (
            topics.OBJECT_POSE,
            topics.OBJECT_POSE_ESTIMATE,
            topics.JOINT_STATES,
            topics.CONTACTS,
            topics.STATUS,
        )
        if any(i.node_name == 'planner' for i in graph.ctx.node.get_subscriptions_info_by_topic(t))
    }


def test_action_goal_20mm_up_is_executed_to_within_1mm_and_1deg(tmp_path):
    with running_planner_graph(tmp_path, planner=FAST_CONTACTS) as graph:
        k0, start = start_pose(graph)
        goal = pin.SE3(start.rotation, start.translation + np.array([0.0, 0.0, 0.02]))
        future, feedback = send_goal(graph, goal, 3.0)
        # While the path runs (from its first feedback to the result, by which the goal's
        # status reader may be gone already), the planner subscribes to no sensor.
        looks = []
        assert graph.ctx.spin_until(
            lambda: (
                (feedback and not future.done() and looks.append(planner_subscriptions(graph)))
                or future.done()
            ),
            HANG_GUARD,
        )
        assert len(looks) > 10 and looks[0] == {topics.STATUS}, looks[:3]
        assert all(look <= {topics.STATUS} for look in looks), [k for k in looks if k]
        result = wait_result(graph, future)
        assert result.code == Result.SUCCEEDED, f'{result.code}: {result.reason}\n' + graph.logs(
            'planner'
        )
        assert result.success and result.position_error < 1e-3
        # The path the graph executed: the planner's, from the measured start to the goal.
        path = graph.paths[-1]
        assert len(path.configurations) > 1 and path.sample_period == pytest.approx(0.002)
        assert path.header.frame_id == topics.WORLD_FRAME
        first, last = (
            se3_from_pose(c.object_pose) for c in (path.configurations[0], path.configurations[-1])
        )
        assert pose_errors(first, start)[0] < 1e-3
        np.testing.assert_allclose(last.homogeneous, goal.homogeneous, atol=1e-9)
        k_end = final_sample(graph, path.path_id)
        # A last look a little later: the object stays there.
        assert graph.observer.wait_for_sample(k_end + 100, timeout=HANG_GUARD)
        check_lockstep_exact(graph.observer, k0)  # every sample advanced on its command
    assert_at_goal(graph, k_end, goal)
    assert_at_goal(graph, k_end + 100, goal)
    assert_never_dropped(graph, k0, k_end + 100)
    # Feedback relayed from the controller's status: progress up to 1.
    progress = [f.progress for f in feedback]
    assert progress and progress[-1] == pytest.approx(1.0)
    assert np.all(np.diff(progress) >= -1e-9)
    # It went up on the way, not in a jump: at half time the ball is about half way.
    start_k = nanoseconds(path.start_time) // T0_NS
    middle = start_k + len(path.configurations) // 2
    rise = graph.observer.position(middle)[2] - start.translation[2]
    assert 0.005 < rise < 0.015


def blocking_box(start: pin.SE3, lift: float) -> Marker:
    """A flat box beside the ball, half way up a straight lift of `lift` [m] from `start`,
    between Fingers One and Three (longitude 105° in the world frame): its inner face 33 mm
    from the lift axis, so the straight lift grazes it by 2 mm while the start and the goal
    clear it by more than the planner's 2 mm clearance; a detour of ~5 mm sideways passes."""
    longitude = np.deg2rad(105.0)
    inward = 0.033  # [m] inner face from the lift axis
    size = np.array([0.006, 0.024, 0.002])  # [m] radial, tangential, vertical
    direction = np.array([np.cos(longitude), np.sin(longitude), 0.0])
    center = (
        start.translation + np.array([0.0, 0.0, lift / 2.0]) + direction * (inward + size[0] / 2.0)
    )
    marker = Marker(ns='test', id=1, type=Marker.CUBE, action=Marker.ADD)
    marker.header.frame_id = topics.WORLD_FRAME
    marker.pose = pose_from_se3(pin.SE3(pin.exp3(np.array([0.0, 0.0, longitude])), center))
    marker.scale.x, marker.scale.y, marker.scale.z = (float(s) for s in size)
    return marker


def obstacle_distances(scene: CollisionScene, name: str, poses: list, joints: list) -> list:
    """Per configuration, the smallest signed distance [m] of any hand link or the ball to the
    geom `name` (only pairs closer than the scene's clearance are seen; farther: inf)."""
    distances = []
    for q, pose in zip(joints, poses, strict=True):
        near = [c.distance for c in scene.collisions(q, pose) if name in (c.geom1, c.geom2)]
        distances.append(min(near, default=np.inf))
    return distances


def test_an_obstacle_across_the_running_path_is_avoided_by_a_replan(tmp_path):
    lift = 0.04
    with running_planner_graph(tmp_path, planner=FAST_CONTACTS) as graph:
        k0, start = start_pose(graph)
        goal = pin.SE3(start.rotation, start.translation + np.array([0.0, 0.0, lift]))
        future, _ = send_goal(graph, goal, 0.0)
        first = graph.wait_for_paths(1)
        assert len(first.configurations) > 1
        marker = blocking_box(start, lift)
        obstacle_pub = graph.ctx.node.create_publisher(
            MarkerArray, topics.OBSTACLES, topics.LATCHED_QOS
        )
        obstacle_pub.publish(MarkerArray(markers=[marker]))
        k_obstacle = graph.observer.latest_sample()
        hold = graph.wait_for_paths(2)
        replanned = graph.wait_for_paths(3)
        result = wait_result(graph, future)
        assert result.code == Result.SUCCEEDED, f'{result.code}: {result.reason}\n' + graph.logs(
            'planner'
        )
        k_end = final_sample(graph, replanned.path_id)
        check_lockstep_exact(graph.observer, k0)  # every sample advanced on its command
    assert len(graph.paths) == 3, [len(p.configurations) for p in graph.paths]
    assert len(hold.configurations) == 1
    assert first.path_id < hold.path_id < replanned.path_id
    # The box was placed before the ball got near it.
    k_first = nanoseconds(first.start_time) // T0_NS
    assert k_obstacle < k_first + len(first.configurations) // 4
    assert_at_goal(graph, k_end, goal)
    assert_never_dropped(graph, k0, k_end)

    hand = models.hand()
    obstacle = obstacle_from_marker(marker)
    # MuJoCo distances up to 20 mm: the real geometry (touching is < 0 + nothing else).
    scene = CollisionScene('scene', RADIUS, [obstacle], clearance=0.02)
    scene.set_hand_joints(hand.joint_names)

    def planned(path: GraspPath) -> list:
        configs = path.configurations[::5]
        return obstacle_distances(
            scene,
            obstacle.name,
            [se3_from_pose(c.object_pose) for c in configs],
            [np.array(c.joint_positions) for c in configs],
        )

    # The straight path the planner first chose runs into the box; the new one clears it by
    # the planner's clearance.
    assert min(planned(first)) < 0.0
    assert min(planned(replanned)) >= PLANNER_CLEARANCE - 1e-6
    # What the graph did: the ground-truth ball and the fingers at the measured joint
    # positions never touched the box, at any sample of the run.
    samples = [k for k in range(k0, k_end + 1) if k in graph.observer.truth and k in graph.joints]
    assert len(samples) > 0.9 * (k_end - k0)
    index = {n: i for i, n in enumerate(graph.joints[samples[0]].name)}
    poses = [se3_from_pose(graph.observer.truth[k].pose) for k in samples]
    joints = [
        np.array([graph.joints[k].position[index[n]] for n in hand.joint_names]) for k in samples
    ]
    executed = obstacle_distances(scene, obstacle.name, poses, joints)
    closest = int(np.argmin(executed))
    assert executed[closest] > 0.0, (
        f'touched the box at sample {samples[closest]}: {executed[closest]} m'
    )
    print(
        f'closest approach to the box: {1e3 * executed[closest]:.2f} mm at sample '
        f'{samples[closest]}; straight path {1e3 * min(planned(first)):.2f} mm'
    )
