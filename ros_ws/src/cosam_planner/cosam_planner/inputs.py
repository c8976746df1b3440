"""What the planner node reads from the graph, each 1/T0 stream only while it is needed.

* The measured configuration c⁰ (`PlannerInputs.wait_measured`): the sensors (the object pose
  of `object_pose_source`, /hand/joint_states, /hand/contacts) and /clock are subscribed
  inside `PlannerInputs.sensors()` only: a plan's start, a hold path, a replan. The readers are
  made after the request, so every message is of a sample at or after it; a measurement waits
  for a joint state, contacts, a /clock message and object poses spanning pose_average_window
  (at most pose_window_timeout, then it averages the poses that came: a stalled simulator),
  and up to measurement_timeout for inputs that do not come at all. A new reader's discovery
  only delays it: a lockstep simulator keeps stepping while the controller commands it.
* Sim time (use_sim_time): rclpy's own /clock subscription is dropped; the node's clock is set
  from a /clock reader held while sim time must be fresh (`clock()`: from a measurement to
  the path published from it, the plan between included; a running goal whose controller has
  sent no status for a while), else from the stamps of the controller's statuses
  (`advance_to`), else it keeps the last time seen (the stamp of a goal's acceptance while
  nothing runs).
* The controller's statuses (`goal_statuses()`, while a goal runs): one reliable reader with a
  deep history (`STATUS_HISTORY`), taken every feedback_period (`take_statuses`): every status
  since the last take is seen, so a final one is never missed (`status_of_path`).

All readers sit in an `OnDemandGroup` (the executor never runs them) and carry no QoS event
handler (with rmw_fastrtps one in the executor's wait set wakes it at every message).
"""

from collections import deque
import contextlib
import threading
import time
from typing import Optional

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message
from rclpy.time import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from cosam_core.exceptions import CosamError, InvalidInputError
from cosam_core.hand_model import HandModel
from cosam_core.screws import mean_pose
from cosam_msgs.msg import ContactArray, ManipulationStatus
from cosam_planner.feasibility import FeasibilityChecker, GraspState
from cosam_planner.planning import measured_state
from cosam_ros import topics
from cosam_ros.conversions import NANOSECONDS, nanoseconds, se3_from_pose
from cosam_ros.on_demand import OnDemandGroup, on_demand_reader, take_all

FINAL_STATES = (
    ManipulationStatus.SUCCEEDED,
    ManipulationStatus.ABORTED,
    ManipulationStatus.SAFE_HOLD,
)
# How often a measurement looks for its sensor messages [s, wall].
POLL = 0.02
# Camera frames kept for the start pose's mean (pose_average_window) at most.
MAX_AVERAGED_FRAMES = 1000
# Statuses a running goal's reader keeps between two takes: 2 s at T0 = 2 ms, so that not even
# a take delayed by a replan's check of the path ahead loses the final one.
STATUS_HISTORY = 1000


def _deeper(profile: QoSProfile, depth: int) -> QoSProfile:
    """`profile` keeping the last `depth` messages."""
    return QoSProfile(
        history=profile.history,
        depth=depth,
        reliability=profile.reliability,
        durability=profile.durability,
    )


# The camera frames of a measurement (best effort, as the other sensors), the statuses of a
# goal (reliable, as the controller publishes them); /clock as rclpy subscribes it.
FRAMES_QOS = _deeper(topics.SENSOR_DATA_QOS, MAX_AVERAGED_FRAMES)
STATUS_QOS = _deeper(topics.SENSOR_QOS, STATUS_HISTORY)
CLOCK_READER_QOS = _deeper(topics.SENSOR_DATA_QOS, 1)


def status_of_path(
    statuses: list, path_id: int, pending: Optional[ManipulationStatus]
) -> Optional[ManipulationStatus]:
    """The status of path `path_id` to act on after `statuses` (oldest first) came: `pending`
    if it is final (the first final one ends the goal) or path_id is 0 (none counts), else
    the first final one of the path among `statuses`, else its newest, else `pending`."""
    if path_id == 0 or (pending is not None and pending.state in FINAL_STATES):
        return pending
    ours = [s for s in statuses if s.path_id == path_id]
    final = [s for s in ours if s.state in FINAL_STATES]
    return final[0] if final else ours[-1] if ours else pending


class PlannerInputs:
    """The planner node's readers of the 1/T0 streams (see the module docstring).

    `params` are the node's declared parameters (object_pose_source, pose_average_window,
    pose_window_timeout, measurement_timeout); `hand` names the joints a joint state must
    hold. Measurements, status takes and clock holds may come from several executor threads.
    """

    def __init__(self, node: Node, params: dict, hand: HandModel):
        self.node = node
        self.params = params
        self.hand = hand
        estimate = params['object_pose_source'] == 'estimate'
        self.pose_type = PoseWithCovarianceStamped if estimate else PoseStamped
        self.pose_topic = topics.OBJECT_POSE_ESTIMATE if estimate else topics.OBJECT_POSE
        self.group = OnDemandGroup()
        self._lock = threading.RLock()  # the readers and the clock below
        self._clock_reader = None
        self._clock_holds = 0
        self._clock_seen = False  # a /clock message taken since the reader was made
        self._sensor_readers: list = []  # (frames, joints, contacts) while measuring
        self._status_reader = None
        self.last_status_wall = -np.inf  # [s, monotonic] when the newest status was taken
        # The measurement's sensor messages as taken (serialised): deserialised only when the
        # measured configuration is computed.
        self._poses = deque(maxlen=MAX_AVERAGED_FRAMES)  # newest camera frames, last newest
        self._joints: Optional[bytes] = None
        self._contacts: Optional[bytes] = None
        self._drop_rclpy_clock()

    # -- sim time ----------------------------------------------------------------------------

    def _sim_time(self) -> bool:
        return self.node.get_parameter('use_sim_time').value

    def _drop_rclpy_clock(self) -> None:
        """Destroy rclpy's own /clock subscription (use_sim_time), which would take every
        message: the node's clock is set here instead (also one rclpy makes anew when
        use_sim_time is set again)."""
        for reader in list(self.node.subscriptions):
            if reader.topic_name == topics.CLOCK and reader is not self._clock_reader:
                self.node.destroy_subscription(reader)
                source = getattr(self.node, '_time_source', None)
                if source is not None and getattr(source, '_clock_sub', None) is reader:
                    source._clock_sub = None  # so that use_sim_time set again subscribes anew

    @contextlib.contextmanager
    def clock(self):
        """Hold a /clock reader for the block (nested holds share it): sim time read inside
        is the newest /clock message. Without use_sim_time a no-op."""
        with self._lock:
            self._drop_rclpy_clock()
            if self._clock_holds == 0 and self._sim_time():
                self._clock_reader = on_demand_reader(
                    self.node, self.group, Clock, topics.CLOCK, CLOCK_READER_QOS
                )
                self._clock_seen = False
            self._clock_holds += 1
        try:
            yield
        finally:
            with self._lock:
                self._clock_holds -= 1
                if self._clock_holds == 0 and self._clock_reader is not None:
                    self.node.destroy_subscription(self._clock_reader)
                    self._clock_reader = None

    def now_ns(self) -> int:
        """The node's time [ns, sim time]: the newest /clock message while a reader is held,
        else the newest time set (`advance_to`) or seen."""
        with self._lock:
            if self._clock_reader is not None:
                messages = take_all(self._clock_reader)
                if messages:
                    self._clock_seen = True
                    self.node.get_clock().set_ros_time_override(Time.from_msg(messages[-1].clock))
            return self.node.get_clock().now().nanoseconds

    def advance_to(self, stamp_ns: int) -> None:
        """Move the node's sim time forward to `stamp_ns` [ns] (a status's stamp: the sample
        the controller computed), unless a /clock reader is held or the clock is ahead."""
        with self._lock:
            if not self._sim_time() or self._clock_reader is not None:
                return
            if stamp_ns > self.node.get_clock().now().nanoseconds:
                self.node.get_clock().set_ros_time_override(Time(nanoseconds=stamp_ns))

    # -- the controller's statuses -----------------------------------------------------------

    @contextlib.contextmanager
    def goal_statuses(self):
        """Subscribe to /cosam/status for the block (a goal: made before its plan, so that it
        is matched when the path goes out)."""
        self._status_reader = on_demand_reader(
            self.node, self.group, ManipulationStatus, topics.STATUS, STATUS_QOS
        )
        try:
            yield
        finally:
            self.node.destroy_subscription(self._status_reader)
            self._status_reader = None

    def take_statuses(self) -> list:
        """The statuses that came since the last take (inside `goal_statuses`), oldest first;
        any one is a sign of life (`last_status_wall`) and moves sim time to its stamp."""
        statuses = take_all(self._status_reader) if self._status_reader is not None else []
        if statuses:
            self.last_status_wall = time.monotonic()
            self.advance_to(max(nanoseconds(s.header.stamp) for s in statuses))
        return statuses

    # -- the measured configuration ----------------------------------------------------------

    @contextlib.contextmanager
    def sensors(self):
        """Subscribe to the sensors and hold /clock for the block (a measurement, or a hold and
        a replan in one, and the paths published from them); a nested block shares them.
        Call with the node's planning lock held."""
        if self._sensor_readers:
            yield
            return
        self._poses.clear()
        self._joints = self._contacts = None
        with self.clock():
            self.now_ns()  # a /clock reader held already (a silent controller's) is drained:
            with self._lock:  # only a message at or after this measurement counts
                self._clock_seen = False
            try:
                for message_type, topic, qos in (
                    (self.pose_type, self.pose_topic, FRAMES_QOS),
                    (JointState, topics.JOINT_STATES, topics.SENSOR_DATA_QOS),
                    (ContactArray, topics.CONTACTS, topics.SENSOR_DATA_QOS),
                ):
                    self._sensor_readers.append(
                        on_demand_reader(self.node, self.group, message_type, topic, qos, True)
                    )
                yield
            finally:
                for reader in self._sensor_readers:
                    self.node.destroy_subscription(reader)
                self._sensor_readers = []

    def sensor_readers(self) -> int:
        """How many sensor readers exist (3 while measuring, else 0)."""
        return len(self._sensor_readers)

    def _take_sensors(self) -> None:
        """Take what the sensor readers and the clock got since the last take."""
        frames, joints, contacts = (take_all(reader) for reader in self._sensor_readers)
        self._poses.extend(frames)
        if joints:
            self._joints = joints[-1]
        if contacts:
            self._contacts = contacts[-1]
        self.now_ns()

    def _missing(self) -> list:
        """The inputs of a measurement not taken yet."""
        clock_missing = self._clock_reader is not None and not self._clock_seen
        return [
            name
            for name, absent in (
                (self.pose_topic, not self._poses),
                (topics.JOINT_STATES, self._joints is None),
                (topics.CONTACTS, self._contacts is None),
                (topics.CLOCK, clock_missing),
            )
            if absent
        ]

    def _window_filled(self) -> bool:
        """True once the camera frames taken span pose_average_window (stamps), or fill the
        buffer: the frames before the first one taken are not seen."""
        if len(self._poses) == self._poses.maxlen:
            return True
        first, newest = (
            nanoseconds(deserialize_message(self._poses[i], self.pose_type).header.stamp)
            for i in (0, -1)
        )
        return newest - first >= int(self.params['pose_average_window'] * NANOSECONDS)

    def wait_measured(self, checker: FeasibilityChecker) -> tuple[Optional[GraspState], str]:
        """The measured configuration c⁰ from sensors subscribed for it (`sensors`), or (None,
        why not): it waits up to pose_window_timeout [s, wall] for camera frames spanning
        pose_average_window, and up to measurement_timeout [s, wall] while an input has not
        arrived at all (a goal may come before the first sensor messages do); any other
        reason is final then. Call with the node's planning lock held."""
        with self.sensors():
            start = time.monotonic()
            while rclpy.ok(context=self.node.context):
                self._take_sensors()
                waited = time.monotonic() - start
                if self._missing():
                    if waited >= self.params['measurement_timeout']:
                        break
                elif self._window_filled() or waited >= self.params['pose_window_timeout']:
                    break
                time.sleep(POLL)
            missing = self._missing()
            if missing:
                return None, f'no measured configuration yet (waiting for {", ".join(missing)})'
            if not self._window_filled():
                self.node.get_logger().warn(
                    f'camera frames spanning pose_average_window did not come within '
                    f'pose_window_timeout: the measured pose is the mean of the '
                    f'{len(self._poses)} that came (one per stamp)'
                )
            return self._measured(checker)

    def _measured(self, checker: FeasibilityChecker) -> tuple[Optional[GraspState], str]:
        """The measured configuration c⁰ from the messages taken, or (None, why not)."""
        joints = deserialize_message(self._joints, JointState)
        contacts = deserialize_message(self._contacts, ContactArray)
        index = {name: i for i, name in enumerate(joints.name)}
        try:
            q = np.array([joints.position[index[n]] for n in self.hand.joint_names])
        except (KeyError, IndexError):
            return None, 'joint states do not name every joint of the hand'
        lost = [c.finger for c in contacts.contacts if not c.in_contact]
        if lost or len(contacts.contacts) != self.hand.num_fingers:
            return None, f'not grasping the object: fingers {lost} out of contact'
        try:
            T_world_object = mean_pose(self._recent_poses(list(self._poses)))
            return measured_state(checker, T_world_object, q), ''
        except CosamError as error:
            return None, f'bad measurement: {error}'

    def _recent_poses(self, frames: list) -> list:
        """The poses of the serialised camera frames `frames` (oldest first) stamped within
        pose_average_window before the newest, one per stamp (lockstep re-publishes a
        frame); the newest must be valid (CosamError), an invalid older one is left out."""
        newest_frame = deserialize_message(frames[-1], self.pose_type)
        newest = nanoseconds(newest_frame.header.stamp)
        window = int(self.params['pose_average_window'] * NANOSECONDS)
        poses, stamps = [self._pose_of(newest_frame)], {newest}
        for data in reversed(frames[:-1]):
            frame = deserialize_message(data, self.pose_type)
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
                f'{self.pose_topic} in frame {msg.header.frame_id!r}, expected '
                f'{topics.WORLD_FRAME!r}'
            )
        return se3_from_pose(
            msg.pose.pose if self.pose_type is PoseWithCovarianceStamped else msg.pose
        )
