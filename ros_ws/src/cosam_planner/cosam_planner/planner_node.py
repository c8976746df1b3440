"""The planner node: the Manipulate action and goal poses to feasible GraspPaths (paper §3).

* Goals: the action `Manipulate` on topics.MANIPULATE_ACTION, or a bare PoseStamped on
  topics.GOAL_POSE (a GUI click; sent to this node's own action server with the default
  speeds, so both run the same way). A new goal preempts the running one.
* Bad goals (NaN or infinite values, a zero or clearly non-unit quaternion, a frame other than
  'world', a duration < 0 or > 1 h) end at once with INVALID_GOAL; a goal outside the
  workspace, in collision, out of the fingers' reach or with no path within the planning
  budget with UNREACHABLE; both with a reason, and no path is published, so the controller
  keeps holding.
* Current state: the object pose of `object_pose_source`: /object/pose_estimate (the
  controller's object state estimate, `estimate`) or /object/pose (vision, `camera`), the
  mean of the poses of pose_average_window (so camera noise does not enter the plan),
  /hand/joint_states, /hand/contacts (all fingers must touch); η is read off the fingertip
  poses so that closure (8) holds exactly. The three are subscribed only while a plan, a
  replan or a hold path needs them: subscribed, a measurement waits for a joint state,
  contacts and object poses spanning pose_average_window (at most pose_window_timeout, then
  it averages the poses that came: a stalled simulator), and up to measurement_timeout for
  inputs that do not come at all.
* Paths: a GraspPath, latched on topics.PATH, path_id increasing; start_time = now (sim time)
  + start_lead rounded up to a sample; its first configuration is the measured one.
* Execution: /cosam/status (ManipulationStatus from the controller) of the path is relayed as
  action feedback, the newest every feedback_period; every status since the last look is
  examined, so a final one is never missed (the first final one of the path ends the goal);
  SUCCEEDED ends the goal with success, ABORTED or SAFE_HOLD with ABORTED;
  no final status status_timeout after the path's end (sim time) also aborts, and so does no
  status at all for controller_silence_timeout (wall time: a hung node stalls a lockstep
  simulation's clock too), after publishing a hold path.
* Cancel (and preemption): a hold path (the current measured configuration) is published.
* Obstacles: visualization_msgs/MarkerArray on topics.OBSTACLES (frame 'world'; CUBE, SPHERE,
  CYLINDER; ADD/MODIFY by (ns, id), DELETE, DELETEALL; lifetime ignored: an obstacle stays
  until deleted). When they change while a path runs, the samples ahead are re-checked; if
  one collides, a hold path is published and a new path planned from the measured state.
* Model: the object and the grasp limits of Definition 1 are the shared model (`model_file`,
  cosam_ros.model), the controller's own; a node heard with another model makes every goal
  end ABORTED with the mismatch as the reason.
* Load: nothing of the 1/T0 streams reaches the executor. A message the executor takes costs
  far more than its use here (measured with a bare node, 500 Hz of /clock alone: 85 % of a
  core on this multi-threaded executor, 32 % single-threaded, 14 % on
  FastSubscriptionExecutor), and the planner needs the sensors only to measure and the status
  only a few times a second. So the sensors are subscribed only while measuring (above: no
  DDS delivery at all in between); /cosam/status (subscribed while a goal runs) and rclpy's
  /clock subscription (use_sim_time) sit in a callback group the executor never runs
  (`OnDemandGroup`) and are read where used: the statuses by the goal every feedback_period
  from a deep history (`_STATUS_HISTORY`), the clock before every reading of sim time (and
  before a goal's acceptance is stamped). These readers carry no QoS event handler: one in
  the executor's wait set wakes it at every message (rmw_fastrtps). A goal pose goes through
  an action client made for it (a client kept would take every feedback of every goal). The
  executor stays multi-threaded: a goal runs in the action's execute callback (planning, then
  relaying its status until the end) while cancel requests, newer goals, obstacles and
  parameter services are served; FastSubscriptionExecutor, which ignores callback groups,
  would take the on-demand readers.
"""

from collections import deque
import contextlib
from dataclasses import dataclass, field
import math
import threading
import time
from typing import Optional

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, Wrench
import numpy as np
import rclpy
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import (
    MutuallyExclusiveCallbackGroup,
    ReentrantCallbackGroup,
)
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.time import Time
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from cosam_core.exceptions import CosamError, InvalidInputError
from cosam_core.hand_model import load_hand_model
from cosam_core.screws import mean_pose
from cosam_msgs.action import Manipulate
from cosam_msgs.msg import ContactArray, GraspConfiguration, GraspPath, ManipulationStatus
from cosam_planner.feasibility import (
    CollisionScene,
    FeasibilityChecker,
    FeasibilityConfig,
    GraspState,
    Obstacle,
)
from cosam_planner.planning import (
    INVALID_GOAL,
    STOPPED,
    ManipulationPlanner,
    PlannedPath,
    PlannerConfig,
    check_goal,
    measured_state,
)
from cosam_ros import topics
from cosam_ros.conversions import NANOSECONDS, nanoseconds, pose_from_se3, se3_from_pose
from cosam_ros.main import DrainingMultiThreadedExecutor, run
from cosam_ros.model import ModelAgreement, declare_model
from cosam_ros.on_demand import NO_EVENTS as _NO_EVENTS
from cosam_ros.on_demand import OnDemandGroup, move_clock_subscriptions, refresh_clock, take_all
from cosam_ros.on_demand import unused as _unused
from cosam_ros.parameters import ParameterError, ParameterSpec, declare_parameters

PARAMETERS = [
    ParameterSpec(
        'scene',
        'scene',
        'scene MJCF of cosam_description whose static obstacles the plans avoid (without .xml)',
        choices=('scene', 'scene_obstacle'),
    ),
    ParameterSpec('control_period', 0.002, 'T0, the sampling period of the paths [s]', 1e-4, 0.1),
    ParameterSpec(
        'collision_clearance',
        0.002,
        'least distance between hand, ball and obstacles [m]',
        0.0,
        0.05,
    ),
    ParameterSpec(
        'closure_tolerance', 1e-5, 'accepted position residual of closure (8) [m]', 1e-9, 0.01
    ),
    ParameterSpec(
        'max_contact_latitude', 1.0, 'largest |latitude| of a contact on the ball [rad]', 0.05, 1.5
    ),
    ParameterSpec(
        'max_tip_contact_angle',
        2.4,
        'largest angle of a contact on the tip from the distal link axis [rad]',
        0.1,
        3.1,
    ),
    ParameterSpec('max_linear_speed', 0.01, 'object speed limit [m/s]', 1e-4, 1.0),
    ParameterSpec('max_angular_speed', 0.1, 'object angular speed limit [rad/s]', 1e-3, 10.0),
    ParameterSpec(
        'max_contact_speed',
        0.06,
        'speed limit of each contact coordinate on the ball [rad/s]',
        1e-3,
        10.0,
    ),
    ParameterSpec(
        'joint_speed_fraction',
        0.5,
        'share of the joint speed limits a path may use [-]',
        0.01,
        1.0,
    ),
    ParameterSpec('acceleration_time', 1.0, 'time from rest to full speed [s]', 0.0, 60.0),
    ParameterSpec(
        'position_resolution',
        0.002,
        'largest object step between checked configurations [m]',
        1e-4,
        0.05,
    ),
    ParameterSpec(
        'rotation_resolution',
        0.02,
        'largest rotation step between checked configurations [rad]',
        1e-3,
        0.5,
    ),
    ParameterSpec(
        'contact_resolution',
        0.02,
        'largest contact step between checked configurations [rad]',
        1e-3,
        0.5,
    ),
    ParameterSpec(
        'planning_time_budget',
        60.0,
        'wall-time safety cap of a plan: reaching it '
        'aborts the goal as unreachable (the iteration budgets end the search) [s]',
        0.1,
        600.0,
    ),
    ParameterSpec(
        'max_iterations',
        5000,
        'RRT iterations of a plan, its search budget (a plan is deterministic for a seed)',
        1,
        1000000,
    ),
    ParameterSpec('shortcut_iterations', 40, 'random shortcut attempts', 0, 10000),
    ParameterSpec(
        'workspace_min',
        [-0.07, -0.07, 0.07],
        'lower corner of the ball-centre box [m], world',
        -1.0,
        1.0,
        length=3,
    ),
    ParameterSpec(
        'workspace_max',
        [0.07, 0.07, 0.23],
        'upper corner of the ball-centre box [m], world',
        -1.0,
        1.0,
        length=3,
    ),
    ParameterSpec(
        'sampling_margin',
        0.03,
        'RRT samples within this distance of the straight path [m]',
        0.0,
        0.5,
    ),
    ParameterSpec(
        'ik_stride', 10, 'IK at every n-th sample of a path (interpolated between)', 1, 1000
    ),
    ParameterSpec(
        'verify_stride', 4, 'closure (8) checked on every n-th sample of a path', 1, 1000
    ),
    ParameterSpec('seed', 0, 'seed of the RRT', 0, 2**31 - 1),
    ParameterSpec(
        'start_lead', 0.1, 'from publishing a path to its first sample [s, sim time]', 0.0, 10.0
    ),
    ParameterSpec(
        'status_timeout',
        5.0,
        "after the end of a path, wait this long for the controller's final status [s, sim time]",
        0.1,
        3600.0,
    ),
    ParameterSpec(
        'object_pose_source',
        'estimate',
        "the start pose's object pose: estimate (/object/pose_estimate, the controller's "
        'object state estimate) or camera (/object/pose)',
        choices=topics.OBJECT_POSE_SOURCES,
    ),
    ParameterSpec(
        'pose_average_window',
        0.05,
        'the start pose of a plan is the mean of the '
        'camera frames of this long before the newest (vision noise averaged out; a '
        'moving object lags by half of it) [s, stamps]',
        0.0,
        10.0,
    ),
    ParameterSpec(
        'measurement_timeout',
        10.0,
        'a goal waits this long for a measured configuration before it is aborted [s, wall]',
        0.0,
        3600.0,
    ),
    ParameterSpec(
        'pose_window_timeout',
        1.0,
        'a measurement waits at most this long for camera '
        'frames spanning pose_average_window (the sensors are subscribed only to '
        'measure), then averages the frames that came [s, wall]',
        0.0,
        60.0,
    ),
    ParameterSpec(
        'feedback_period',
        0.1,
        "while a goal runs, it reads the controller's statuses "
        'this often (all of them: a final one is never missed) and relays the newest '
        'as feedback [s, wall]',
        0.005,
        10.0,
    ),
    ParameterSpec(
        'controller_silence_timeout',
        10.0,
        'while a path runs, no status at all from '
        'the controller for this long means a node stopped answering: hold and abort '
        '[s, wall]',
        0.5,
        3600.0,
    ),
    ParameterSpec(
        'replan_check_stride', 10, 'when obstacles change, check every n-th sample ahead', 1, 1000
    ),
    ParameterSpec(
        'contacts_free',
        False,
        'paths let the contact motion generator move the contacts (else it follows the planned η)',
    ),
]

FINAL_STATES = (
    ManipulationStatus.SUCCEEDED,
    ManipulationStatus.ABORTED,
    ManipulationStatus.SAFE_HOLD,
)
# How often a measurement looks for its sensor messages [s, wall].
_POLL = 0.02
# How long shutdown waits for callbacks already running [s, wall].
_SHUTDOWN_DRAIN = 1.0
# Camera frames kept for the start pose's mean (pose_average_window) at most.
_MAX_AVERAGED_FRAMES = 1000
# Statuses a running goal's reader keeps between two reads: 2 s at T0 = 2 ms, so that not even
# a read delayed by a replan's check of the path ahead loses the final one.
_STATUS_HISTORY = 1000
# How long a goal pose's action client waits to see this node's action server [s, wall].
_SELF_CLIENT_WAIT = 5.0
# Executor threads: a running goal, a newer one waiting for it, the action's services and the
# obstacles at once.
_THREADS = 4


def _deeper(profile: QoSProfile, depth: int) -> QoSProfile:
    """`profile` keeping the last `depth` messages."""
    return QoSProfile(
        history=profile.history,
        depth=depth,
        reliability=profile.reliability,
        durability=profile.durability,
    )


# The readers taken on demand (OnDemandGroup) keep what came since the last read: the camera
# frames of a measurement (best effort, as the other sensors), the statuses of a goal
# (reliable, as the controller publishes them).
_FRAMES_QOS = _deeper(topics.SENSOR_DATA_QOS, _MAX_AVERAGED_FRAMES)
_STATUS_QOS = _deeper(topics.SENSOR_QOS, _STATUS_HISTORY)


@dataclass
class _Execution:
    """One goal being planned or executed."""

    goal_handle: object
    event: threading.Event = field(default_factory=threading.Event)
    preempted: bool = False
    path_id: int = 0  # the path whose status ends the goal (0: none)
    path: Optional[PlannedPath] = None
    start_ns: int = 0  # sim time of the path's first sample [ns]
    scene_version: int = 0
    status: Optional[ManipulationStatus] = None


class PlannerNode(Node):
    """Manipulate action server and path publisher (see the module docstring)."""

    def __init__(self):
        super().__init__('planner')
        p = declare_parameters(self, PARAMETERS)
        self.params = p
        estimate = p['object_pose_source'] == 'estimate'
        self._pose_type = PoseWithCovarianceStamped if estimate else PoseStamped
        self._pose_topic = topics.OBJECT_POSE_ESTIMATE if estimate else topics.OBJECT_POSE
        self.model = declare_model(self)
        self.period_ns = int(round(p['control_period'] * NANOSECONDS))
        self.hand = load_hand_model()
        self.feasibility = FeasibilityConfig(
            model=self.model,
            closure_tolerance=p['closure_tolerance'],
            max_contact_latitude=p['max_contact_latitude'],
            max_tip_contact_angle=p['max_tip_contact_angle'],
        )
        if np.any(np.array(p['workspace_min']) >= np.array(p['workspace_max'])):
            raise ParameterError('workspace_min must be below workspace_max')
        self.planner_config = PlannerConfig(
            max_linear_speed=p['max_linear_speed'],
            max_angular_speed=p['max_angular_speed'],
            max_contact_speed=p['max_contact_speed'],
            joint_speed_fraction=p['joint_speed_fraction'],
            acceleration_time=p['acceleration_time'],
            position_resolution=p['position_resolution'],
            rotation_resolution=p['rotation_resolution'],
            contact_resolution=p['contact_resolution'],
            time_budget=p['planning_time_budget'],
            max_iterations=p['max_iterations'],
            shortcut_iterations=p['shortcut_iterations'],
            workspace_min=tuple(p['workspace_min']),
            workspace_max=tuple(p['workspace_max']),
            sampling_margin=p['sampling_margin'],
            ik_stride=p['ik_stride'],
            verify_stride=p['verify_stride'],
            seed=p['seed'],
        )
        self.scene = CollisionScene(
            p['scene'], self.model.object.radius, clearance=p['collision_clearance']
        )
        self.scene_version = 0
        self.obstacles: dict = {}
        self.planner = ManipulationPlanner(
            FeasibilityChecker(self.hand, self.scene, self.feasibility), self.planner_config
        )
        self.next_path_id = 1
        self.model_agreement = ModelAgreement(self, self.model)
        self._lock = threading.Lock()  # node state below
        self._last_status_wall = -math.inf  # [s, monotonic] of the newest status
        # The planner, and the sensor and status readers (one plan, check or goal at a time).
        self._planning_lock = threading.Lock()
        self._active: Optional[_Execution] = None
        # Read on demand (module docstring, Load): the sensors while a measurement needs them,
        # the statuses while a goal runs, rclpy's /clock subscription at each sim-time reading.
        self._on_demand = OnDemandGroup()
        self._sensor_readers: list = []  # (frames, joints, contacts) while measuring
        self._status_reader = None
        self._clock_lock = threading.Lock()
        self._clock_readers()
        # The measurement's sensor messages as taken (serialised): deserialised only when the
        # measured configuration is computed.
        self._poses = deque(maxlen=_MAX_AVERAGED_FRAMES)  # newest camera frames, last newest
        self._joints: Optional[bytes] = None
        self._contacts: Optional[bytes] = None

        obstacles = MutuallyExclusiveCallbackGroup()
        goals = self._goals = ReentrantCallbackGroup()
        self.path_pub = self.create_publisher(GraspPath, topics.PATH, topics.LATCHED_QOS)
        self.create_subscription(
            MarkerArray,
            topics.OBSTACLES,
            self._on_obstacles,
            topics.LATCHED_QOS,
            callback_group=obstacles,
        )
        self.create_subscription(
            PoseStamped,
            topics.GOAL_POSE,
            self._on_goal_pose,
            topics.COMMAND_QOS,
            callback_group=goals,
        )
        self.action_server = ActionServer(
            self,
            Manipulate,
            topics.MANIPULATE_ACTION,
            self._execute,
            callback_group=goals,
            goal_callback=self._on_goal_request,
            cancel_callback=lambda _: CancelResponse.ACCEPT,
        )
        self.get_logger().info(
            f'planning on {p["scene"]}, T0 = {p["control_period"]} s, budget '
            f'{p["planning_time_budget"]} s; goals on {topics.MANIPULATE_ACTION} and '
            f'{topics.GOAL_POSE}'
        )

    # -- inputs ------------------------------------------------------------------------------

    @contextlib.contextmanager
    def _sensors(self):
        """Subscribe to the sensors for the block (a measurement, or a hold and a replan in
        one); a nested block shares them. Call with the planning lock held."""
        if self._sensor_readers:
            yield
            return
        self._poses.clear()
        self._joints = self._contacts = None
        self._sensor_readers = [
            self.create_subscription(
                message_type,
                topic,
                _unused,
                qos,
                callback_group=self._on_demand,
                raw=True,
                event_callbacks=_NO_EVENTS,
            )
            for message_type, topic, qos in (
                (self._pose_type, self._pose_topic, _FRAMES_QOS),
                (JointState, topics.JOINT_STATES, topics.SENSOR_DATA_QOS),
                (ContactArray, topics.CONTACTS, topics.SENSOR_DATA_QOS),
            )
        ]
        try:
            yield
        finally:
            for reader in self._sensor_readers:
                self.destroy_subscription(reader)
            self._sensor_readers = []

    def _take_sensors(self) -> None:
        """Take what the sensor readers got since the last take (inside `_sensors`)."""
        frames, joints, contacts = (take_all(reader) for reader in self._sensor_readers)
        self._poses.extend(frames)
        if joints:
            self._joints = joints[-1]
        if contacts:
            self._contacts = contacts[-1]

    def _take_statuses(self, execution: _Execution) -> None:
        """Take the statuses that came since the last take: any one is a sign of life (for
        controller_silence_timeout); of the goal's path, the first final one, else the newest,
        becomes `execution.status`."""
        statuses = take_all(self._status_reader)
        if not statuses:
            return
        with self._lock:
            self._last_status_wall = time.monotonic()
            pending = execution.status
            if execution.path_id == 0 or (pending is not None and pending.state in FINAL_STATES):
                return
            ours = [s for s in statuses if s.path_id == execution.path_id]
            final = [s for s in ours if s.state in FINAL_STATES]
            if ours:
                execution.status = final[0] if final else ours[-1]

    def _clock_readers(self) -> list:
        """rclpy's /clock subscription (use_sim_time) in the on-demand group."""
        return move_clock_subscriptions(self, self._on_demand)

    def _refresh_clock(self) -> None:
        """Give the node's clock the newest /clock message (use_sim_time; else a no-op)."""
        with self._clock_lock:
            refresh_clock(self, self._on_demand)

    def _on_goal_request(self, _goal) -> GoalResponse:
        self._refresh_clock()  # the action server stamps the goal's acceptance with it
        return GoalResponse.ACCEPT

    def _on_goal_pose(self, msg: PoseStamped) -> None:
        """Send the pose to this node's action server, through a client made for the goal and
        destroyed with its result: one kept would take every feedback of every goal."""
        client = ActionClient(
            self, Manipulate, topics.MANIPULATE_ACTION, callback_group=self._goals
        )
        if not client.wait_for_server(timeout_sec=_SELF_CLIENT_WAIT):
            self.get_logger().warn('goal pose dropped: the action server is not ready yet')
            client.destroy()
            return
        future = client.send_goal_async(Manipulate.Goal(target_pose=msg))
        future.add_done_callback(lambda f: self._on_self_goal_sent(client, f))

    def _on_self_goal_sent(self, client: ActionClient, future) -> None:
        handle = future.result()
        if handle is None or not handle.accepted:
            client.destroy()
            return

        def done(result_future) -> None:
            result = result_future.result().result
            self.get_logger().info(f'goal pose done: code {result.code}, {result.reason}')
            client.destroy()

        handle.get_result_async().add_done_callback(done)

    def _on_obstacles(self, msg: MarkerArray) -> None:
        obstacles = dict(self.obstacles)
        for marker in msg.markers:
            key = (marker.ns, marker.id)
            if marker.action == Marker.DELETEALL:
                obstacles.clear()
            elif marker.action == Marker.DELETE:
                obstacles.pop(key, None)
            elif marker.action == Marker.ADD:
                try:
                    obstacles[key] = obstacle_from_marker(marker)
                except (InvalidInputError, ValueError) as error:
                    self.get_logger().warn(f'obstacle {marker.ns}/{marker.id} ignored: {error}')
            else:
                self.get_logger().warn(
                    f'obstacle {marker.ns}/{marker.id}: unknown action {marker.action}'
                )
        try:
            scene = self.scene.with_obstacles(list(obstacles.values()))
        except (CosamError, ValueError) as error:
            self.get_logger().error(f'obstacles rejected: {error}')
            return
        with self._lock:
            self.obstacles = obstacles
            self.scene = scene
            self.scene_version += 1
            if self._active is not None:
                self._active.event.set()
        self.get_logger().info(f'{len(obstacles)} run-time obstacles')

    # -- state -------------------------------------------------------------------------------

    def _measured(self) -> tuple[Optional[GraspState], str]:
        """The measured configuration c⁰, or (None, why not)."""
        frames, joints, contacts = list(self._poses), self._joints, self._contacts
        missing = [
            name
            for name, msg in (
                (self._pose_topic, frames),
                (topics.JOINT_STATES, joints),
                (topics.CONTACTS, contacts),
            )
            if not msg
        ]
        if missing:
            return None, f'no measured configuration yet (waiting for {", ".join(missing)})'
        joints = deserialize_message(joints, JointState)
        contacts = deserialize_message(contacts, ContactArray)
        index = {name: i for i, name in enumerate(joints.name)}
        try:
            q = np.array([joints.position[index[n]] for n in self.hand.joint_names])
        except (KeyError, IndexError):
            return None, 'joint states do not name every joint of the hand'
        lost = [c.finger for c in contacts.contacts if not c.in_contact]
        if lost or len(contacts.contacts) != self.hand.num_fingers:
            return None, f'not grasping the ball: fingers {lost} out of contact'
        try:
            T_world_object = mean_pose(self._recent_poses(frames))
            return measured_state(self.planner.checker, T_world_object, q), ''
        except CosamError as error:
            return None, f'bad measurement: {error}'

    def _recent_poses(self, frames: list) -> list:
        """The poses of the serialised camera frames `frames` (oldest first) stamped within
        pose_average_window before the newest, one per stamp (lockstep re-publishes a
        frame); the newest must be valid (CosamError), an invalid older one is left out."""
        newest_frame = deserialize_message(frames[-1], self._pose_type)
        newest = nanoseconds(newest_frame.header.stamp)
        window = int(self.params['pose_average_window'] * NANOSECONDS)
        poses, stamps = [self._pose_of(newest_frame)], {newest}
        for data in reversed(frames[:-1]):
            frame = deserialize_message(data, self._pose_type)
            stamp = nanoseconds(frame.header.stamp)
            if stamp < newest - window:
                break
            if stamp in stamps or stamp > newest:  # a duplicate, or from before a restart
                continue
            stamps.add(stamp)
            with contextlib.suppress(CosamError):
                poses.append(self._pose_of(frame))
        return poses

    def _pose_of(self, msg):
        """The object pose of a /object/pose or /object/pose_estimate message (frame world,
        else CosamError)."""
        if msg.header.frame_id != topics.WORLD_FRAME:
            raise InvalidInputError(
                f'{self._pose_topic} in frame {msg.header.frame_id!r}, expected '
                f'{topics.WORLD_FRAME!r}'
            )
        return se3_from_pose(
            msg.pose.pose if self._pose_type is PoseWithCovarianceStamped else msg.pose
        )

    def _wait_measured(self) -> tuple[Optional[GraspState], str]:
        """_measured() from the sensors subscribed for it (`_sensors`): it waits up to
        pose_window_timeout [s, wall] for camera frames spanning pose_average_window, and up
        to measurement_timeout [s, wall] while an input has not arrived at all (a goal may come
        before the first sensor messages do); any other reason is final then."""
        with self._sensors():
            start = time.monotonic()
            while rclpy.ok(context=self.context):
                self._take_sensors()
                waited = time.monotonic() - start
                if self._inputs_missing():
                    if waited >= self.params['measurement_timeout']:
                        break
                elif self._window_filled() or waited >= self.params['pose_window_timeout']:
                    break
                time.sleep(_POLL)
            if not self._inputs_missing() and not self._window_filled():
                self.get_logger().warn(
                    f'camera frames spanning pose_average_window did not come within '
                    f'pose_window_timeout: the measured pose is the mean of the '
                    f'{len(self._poses)} that came (one per stamp)'
                )
            return self._measured()

    def _inputs_missing(self) -> bool:
        return not self._poses or self._joints is None or self._contacts is None

    def _window_filled(self) -> bool:
        """True once the camera frames taken span pose_average_window (stamps), or fill the
        buffer: the frames before the first one taken are not seen."""
        if len(self._poses) == self._poses.maxlen:
            return True
        first, newest = (
            nanoseconds(deserialize_message(self._poses[i], self._pose_type).header.stamp)
            for i in (0, -1)
        )
        return newest - first >= int(self.params['pose_average_window'] * NANOSECONDS)

    def _now_ns(self) -> int:
        self._refresh_clock()
        return self.get_clock().now().nanoseconds

    # -- paths -------------------------------------------------------------------------------

    def _publish(
        self, path: PlannedPath, execution: Optional[_Execution] = None
    ) -> tuple[int, int]:
        """Publish path as a GraspPath; returns (path_id, start time [ns, sim]). The path of
        `execution` is registered before it goes out, so no status of it can come first."""
        lead = self._now_ns() + int(self.params['start_lead'] * NANOSECONDS)
        start_ns = -(-lead // self.period_ns) * self.period_ns
        with self._lock:
            path_id = self.next_path_id
            self.next_path_id += 1
            if execution is not None:
                execution.path, execution.start_ns = path, start_ns
                execution.path_id, execution.status = path_id, None
        msg = GraspPath(
            path_id=path_id,
            sample_period=path.sample_period,
            contacts_free=self.params['contacts_free'],
            joint_names=list(self.hand.joint_names),
        )
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = topics.WORLD_FRAME
        msg.start_time = Time(nanoseconds=start_ns).to_msg()
        msg.configurations = [configuration_message(s) for s in path.states]
        self.path_pub.publish(msg)
        self.get_logger().info(
            f'path {path_id}: {path.method}, {len(path.states)} samples, '
            f'{path.duration:.2f} s from t = {start_ns / NANOSECONDS:.3f} s'
        )
        return path_id, start_ns

    def _hold(self) -> None:
        """Publish a hold path at the measured configuration (the hand keeps its grasp)."""
        state, _ = self._wait_measured()
        if state is None:
            return
        self._publish(self.planner.hold_path(state, self.params['control_period']))

    def _use_current_scene(self, execution: _Execution) -> None:
        with self._lock:
            scene, version = self.scene, self.scene_version
        self.planner.checker.set_scene(scene)
        execution.scene_version = version

    # -- goals -------------------------------------------------------------------------------

    def _execute(self, goal_handle) -> Manipulate.Result:
        execution = _Execution(goal_handle)
        with self._lock:
            previous = self._active
            if previous is not None:
                previous.preempted = True
                previous.event.set()
            self._active = execution
        with self._planning_lock:
            # Subscribed before planning, so that it is matched when the path goes out.
            self._status_reader = self.create_subscription(
                ManipulationStatus,
                topics.STATUS,
                _unused,
                _STATUS_QOS,
                callback_group=self._on_demand,
                event_callbacks=_NO_EVENTS,
            )
            try:
                return self._run(execution)
            finally:
                self.destroy_subscription(self._status_reader)
                self._status_reader = None
                with self._lock:
                    if self._active is execution:
                        self._active = None

    def _end(
        self,
        execution: _Execution,
        code: int,
        reason: str,
        status: Optional[ManipulationStatus] = None,
    ) -> Manipulate.Result:
        result = Manipulate.Result(
            code=code, success=code == Manipulate.Result.SUCCEEDED, reason=reason
        )
        if status is not None:
            result.position_error = status.position_error
            result.orientation_error = status.orientation_error
            result.grasp_quality = status.grasp_quality
        handle = execution.goal_handle
        if code == Manipulate.Result.SUCCEEDED:
            handle.succeed()
        elif code == Manipulate.Result.CANCELED:
            handle.canceled()
        else:
            handle.abort()
        if result.success:
            self.get_logger().info(f'goal succeeded: {reason}')
        else:
            self.get_logger().warn(f'goal ended with code {code}: {reason}')
        return result

    def _plan(self, execution: _Execution, goal_pose, request: Manipulate.Goal):
        """Plan from the measured configuration; returns (PlanResult or None, reason)."""
        self._use_current_scene(execution)
        start, why = self._wait_measured()
        if start is None:
            return None, why
        return self.planner.plan(
            start,
            goal_pose,
            self.params['control_period'],
            request.duration,
            request.max_linear_speed,
            request.max_angular_speed,
            stop=lambda: self._stop_reason(execution),
        ), ''

    def _stop_reason(self, execution: _Execution) -> str:
        """Why a plan under way is to stop ('' to go on): a shutdown (Ctrl-C), a cancel, a newer
        goal; asked by the search between configurations, so none waits for the search."""
        if not rclpy.ok(context=self.context):
            return 'planner shutting down'
        if execution.goal_handle.is_cancel_requested:
            return 'canceled while planning'
        if execution.preempted:
            return 'preempted by a newer goal'
        return ''

    def _run(self, execution: _Execution) -> Manipulate.Result:
        request = execution.goal_handle.request
        Result = Manipulate.Result
        if execution.preempted:
            return self._end(execution, Result.ABORTED, 'preempted by a newer goal')
        target = request.target_pose
        o, p = target.pose.orientation, target.pose.position
        goal_pose, reason = check_goal(
            np.array([p.x, p.y, p.z]),
            np.array([o.x, o.y, o.z, o.w]),
            target.header.frame_id,
            request.duration,
            request.max_linear_speed,
            request.max_angular_speed,
        )
        if goal_pose is None:
            return self._end(execution, Result.INVALID_GOAL, reason)
        if self.model_agreement.mismatch:
            return self._end(
                execution, Result.ABORTED, f'refused: {self.model_agreement.mismatch}'
            )
        plan, why = self._plan(execution, goal_pose, request)
        if plan is None:
            return self._end(execution, Result.ABORTED, why)
        if plan.status == STOPPED:
            canceled = execution.goal_handle.is_cancel_requested
            return self._end(
                execution, Result.CANCELED if canceled else Result.ABORTED, plan.reason
            )
        if not plan.success:
            code = Result.INVALID_GOAL if plan.status == INVALID_GOAL else Result.UNREACHABLE
            return self._end(execution, code, plan.reason)
        self._start(execution, plan.path)
        return self._monitor(execution, goal_pose, request)

    def _start(self, execution: _Execution, path: PlannedPath) -> None:
        self._publish(path, execution)

    def _monitor(self, execution: _Execution, goal_pose, request) -> Manipulate.Result:
        """Relay the controller's status of the path until it ends (see the module doc)."""
        Result = Manipulate.Result
        handle = execution.goal_handle
        last_feedback = None
        silence_timeout = self.params['controller_silence_timeout']
        monitor_start = time.monotonic()
        while rclpy.ok(context=self.context):
            execution.event.wait(self.params['feedback_period'])
            execution.event.clear()
            if handle.is_cancel_requested:
                self._hold()
                return self._end(execution, Result.CANCELED, 'canceled: holding the object')
            if execution.preempted:
                self._hold()
                return self._end(execution, Result.ABORTED, 'preempted by a newer goal')
            self._take_statuses(execution)
            with self._lock:
                status = execution.status
                changed = self.scene_version != execution.scene_version
            if status is not None and status is not last_feedback:
                last_feedback = status
                handle.publish_feedback(
                    Manipulate.Feedback(
                        progress=status.progress,
                        position_error=status.position_error,
                        orientation_error=status.orientation_error,
                        grasp_quality=status.grasp_quality,
                        friction_margin=status.friction_margin,
                    )
                )
                if status.state == ManipulationStatus.SUCCEEDED:
                    return self._end(execution, Result.SUCCEEDED, status.reason, status)
                if status.state in FINAL_STATES:
                    return self._end(
                        execution,
                        Result.ABORTED,
                        f'controller stopped path {status.path_id}: {status.reason}',
                        status,
                    )
            if changed:
                ended = self._replan_if_blocked(execution, goal_pose, request)
                if ended is not None:
                    return ended
                self._take_statuses(execution)  # those of the check and replan, for the silence
            with self._lock:
                silence = time.monotonic() - max(self._last_status_wall, monitor_start)
            if silence > silence_timeout:
                self._hold()
                return self._end(
                    execution,
                    Result.ABORTED,
                    f'the controller stopped answering: no status for '
                    f'{silence_timeout:g} s (wall); holding',
                    status,
                )
            end_ns = execution.start_ns + int(round(execution.path.duration * NANOSECONDS))
            if self._now_ns() > end_ns + int(self.params['status_timeout'] * NANOSECONDS):
                self._hold()
                return self._end(
                    execution,
                    Result.ABORTED,
                    f'no final status of path {execution.path_id} from the '
                    f'controller {self.params["status_timeout"]} s after its end',
                    status,
                )
        return self._end(execution, Result.ABORTED, 'planner shutting down')

    def _replan_if_blocked(
        self, execution: _Execution, goal_pose, request
    ) -> Optional[Manipulate.Result]:
        """After an obstacle change: check the path ahead; if blocked, hold and replan."""
        self._use_current_scene(execution)
        k_now = max(0, (self._now_ns() - execution.start_ns) // self.period_ns)
        blocked = self.planner.first_infeasible(
            execution.path.states, int(k_now), self.params['replan_check_stride']
        )
        if blocked is None:
            return None
        k, why = blocked
        self.get_logger().warn(
            f'path {execution.path_id} blocked at sample {k}: {why}; holding and replanning'
        )
        with self._lock:
            execution.path_id = 0  # statuses of the old path and the hold path do not count
        with self._sensors():  # one subscription for both measurements
            self._hold()
            plan, reason = self._plan(execution, goal_pose, request)
        if plan is None or not plan.success:
            reason = reason or plan.reason
            return self._end(
                execution,
                Manipulate.Result.UNREACHABLE,
                f'obstacles block the path ({why}) and replanning failed: {reason}',
            )
        self._start(execution, plan.path)
        return None


def configuration_message(state: GraspState) -> GraspConfiguration:
    """c = (g_po, η, θ, F) as a GraspConfiguration (η 5 per finger, F in the object frame)."""
    F = np.asarray(state.object_wrench, dtype=float)
    wrench = Wrench()
    wrench.force.x, wrench.force.y, wrench.force.z = (float(v) for v in F[:3])
    wrench.torque.x, wrench.torque.y, wrench.torque.z = (float(v) for v in F[3:])
    return GraspConfiguration(
        object_pose=pose_from_se3(state.object_pose),
        contact_coordinates=np.asarray(state.contact_coordinates, dtype=float).ravel().tolist(),
        joint_positions=np.asarray(state.joint_positions, dtype=float).tolist(),
        object_wrench=wrench,
    )


def obstacle_from_marker(marker: Marker) -> Obstacle:
    """A CUBE, SPHERE or CYLINDER marker (frame 'world') as an Obstacle; ValueError otherwise.

    scale is the marker's full extent [m]: a box of half extents scale / 2; a sphere of radius
    scale.x / 2 (an ellipsoid if the scales differ); a cylinder of radius max(scale.x,
    scale.y) / 2 (an elliptic one is enclosed) and half height scale.z / 2, axis along z.
    """
    if marker.header.frame_id != topics.WORLD_FRAME:
        raise ValueError(f'frame {marker.header.frame_id!r} is not {topics.WORLD_FRAME!r}')
    scale = np.array([marker.scale.x, marker.scale.y, marker.scale.z], dtype=float)
    if not np.all(np.isfinite(scale)) or np.any(scale <= 0.0):
        raise ValueError(f'scale {scale.tolist()} must be positive [m]')
    pose = se3_from_pose(marker.pose)
    name = f'marker:{marker.ns}/{marker.id}'
    if marker.type == Marker.CUBE:
        return Obstacle(name, 'box', tuple(scale / 2.0), pose)
    if marker.type == Marker.SPHERE:
        if np.allclose(scale, scale[0]):
            return Obstacle(name, 'sphere', (scale[0] / 2.0,), pose)
        return Obstacle(name, 'ellipsoid', tuple(scale / 2.0), pose)
    if marker.type == Marker.CYLINDER:
        return Obstacle(name, 'cylinder', (max(scale[0], scale[1]) / 2.0, scale[2] / 2.0), pose)
    raise ValueError(
        f'marker type {marker.type} is not an obstacle shape (CUBE {Marker.CUBE}, '
        f'SPHERE {Marker.SPHERE}, CYLINDER {Marker.CYLINDER})'
    )


def main(args=None):
    run(
        PlannerNode,
        'planner',
        args,
        lambda: DrainingMultiThreadedExecutor(num_threads=_THREADS, drain_timeout=_SHUTDOWN_DRAIN),
    )


if __name__ == '__main__':
    main()
