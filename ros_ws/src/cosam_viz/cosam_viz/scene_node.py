"""The scene node: the manipulation in 3D as a visualization_msgs/MarkerArray on /cosam/scene,
every marker in frame world (the scene is `cosam_viz.scene`).

Inputs: the per-sample topics of the control loop, /hand/joint_states, /hand/contacts, the
object pose (/sim/ground_truth/object_pose once one has been heard, else /object/pose),
/cosam/grasp_forces (x^d, in the contact frames of the contacts) and /cosam/status, and rclpy's
/clock subscription (use_sim_time) sit in a callback group the executor never runs
(cosam_ros.on_demand): at each array the newest sample of each is taken serialised, and
deserialised only if it is new, so that no Python runs per message of the 500 Hz loop;
/object/pose is unsubscribed once a ground-truth pose has been heard. /cosam/path (latched)
and /cosam/model are subscribed as usual.

The arrays are published at `rate` per second of simulated time, never from an input's
callback: a wall-clock timer reads /clock and publishes when an array is due (none before
/clock is heard), and is set again to wake when the next one is due at the real-time factor it
saw since its last look (at least `poll_period`, at most MAX_POLL_WAIT apart), so a lockstep
simulation at a fraction of real time costs as few wake-ups as arrays. The first array is a
lone DELETEALL, so that a viewer drops what an earlier run left. Then each array holds the
markers that changed since they were last sent (the palm and the path, which do not move, only
come with the whole scene), and every `refresh_period` the whole scene, for a viewer that joins
late or a recording opened in the middle. Each marker message is made once and updated in
place.
"""

from geometry_msgs.msg import Point, PoseStamped
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from cosam_core.exceptions import InvalidInputError
from cosam_msgs.msg import ContactArray, GraspForces, GraspPath, ManipulationStatus
from cosam_ros import topics
from cosam_ros.main import run
from cosam_ros.model import ModelAgreement, declare_model
from cosam_ros.on_demand import OnDemandGroup, on_demand_reader, refresh_clock, take_all
from cosam_ros.parameters import ParameterSpec, declare_parameters
from cosam_viz.scene import (
    HandGeometry,
    MarkerSpec,
    SceneBuilder,
    SceneState,
    SceneStyle,
    contacts_from_message,
    desired_from_message,
    path_from_message,
    pose_from_message,
    status_from_message,
)

STYLE = SceneStyle()
PARAMETERS = [
    ParameterSpec(
        'rate', 30.0, 'marker arrays published per second of simulated time [Hz]', 0.1, 1000.0
    ),
    ParameterSpec(
        'poll_period',
        0.01,
        'shortest wall-clock wait between two looks at /clock for a due array [s]',
        1e-3,
        1.0,
    ),
    ParameterSpec(
        'refresh_period',
        1.0,
        'the whole scene is published this often, the '
        'changed markers only in between [s, simulated time]; 0: always the whole',
        0.0,
        3600.0,
    ),
    ParameterSpec(
        'force_scale', STYLE.force_scale, 'length of a force arrow per newton [m/N]', 1e-4, 1.0
    ),
    ParameterSpec(
        'arrow_width',
        STYLE.arrow_width,
        'shaft diameter of the arrows and width of the path line [m]',
        1e-4,
        0.05,
    ),
    ParameterSpec(
        'point_size', STYLE.point_size, 'diameter of the contact points [m]', 1e-4, 0.05
    ),
    ParameterSpec('cone_length', STYLE.cone_length, 'height of the friction cones [m]', 1e-3, 0.5),
    ParameterSpec('cone_sides', STYLE.cone_sides, 'facets of each friction cone [-]', 3, 128),
    ParameterSpec('cone_alpha', STYLE.cone_alpha, 'opacity of the friction cones [-]', 0.0, 1.0),
    ParameterSpec(
        'path_points', STYLE.path_points, 'most points of the planned path line [-]', 2, 100000
    ),
    ParameterSpec('text_height', STYLE.text_height, 'height of the status text [m]', 1e-3, 1.0),
    ParameterSpec(
        'text_position',
        list(STYLE.text_position),
        'position of the status text [m], world',
        -10.0,
        10.0,
        length=3,
    ),
]
STYLE_FIELDS = (
    'force_scale',
    'arrow_width',
    'point_size',
    'cone_length',
    'cone_sides',
    'cone_alpha',
    'path_points',
    'text_height',
)
# Per-sample inputs, polled: topic -> message type.
INPUTS = {
    topics.JOINT_STATES: JointState,
    topics.CONTACTS: ContactArray,
    topics.GROUND_TRUTH_OBJECT_POSE: PoseStamped,
    topics.OBJECT_POSE: PoseStamped,
    topics.GRASP_FORCES: GraspForces,
    topics.STATUS: ManipulationStatus,
}
WARN_PERIOD = 5.0  # [s] between repeated warnings about bad inputs
# [s] wall: the longest wait between two looks at /clock (before it is heard, or while the
# simulation stands still), so that a simulation that starts or speeds up is seen within it.
MAX_POLL_WAIT = 0.25


class SceneNode(Node):
    """Publishes the scene of the latest inputs on a timer (see the module docstring);
    `node_options` go to rclpy's Node (context, parameter_overrides)."""

    def __init__(self, **node_options):
        super().__init__('scene', **node_options)
        p = declare_parameters(self, PARAMETERS)
        self.model = declare_model(self)
        style = SceneStyle(
            text_position=tuple(p['text_position']), **{name: p[name] for name in STYLE_FIELDS}
        )
        self.builder = SceneBuilder(self.model, style, HandGeometry())
        self.model_agreement = ModelAgreement(self, self.model)
        self._latest = {}  # topic -> newest serialised message
        self._converted = {}  # topic -> (serialised message, what it was converted to)
        self._path_msg = None
        self._path = None
        self._markers = {}  # (ns, id) -> Marker, updated in place
        self._deletes = {}  # (ns, id) -> its DELETE Marker
        self._held = {}  # (ns, id) -> signature of what its ADD Marker holds
        self._sent = {}  # (ns, id) -> signature of what was last sent
        self._refresh_ns = int(round(p['refresh_period'] * 1e9))
        self._period_ns = int(round(1e9 / p['rate']))
        self._last_refresh = None  # [ns] simulated time of the last whole scene
        self._last_array = None  # [ns] simulated time of the last array
        self._poll_ns = int(round(p['poll_period'] * 1e9))
        self._looked = None  # (simulated [ns], wall [ns]) at the last look at /clock
        self._real_time_factor = None  # simulated over wall time between the last two looks
        self._on_demand = OnDemandGroup()
        self._inputs = {
            topic: on_demand_reader(
                self, self._on_demand, msg_type, topic, topics.SENSOR_DATA_QOS, raw=True
            )
            for topic, msg_type in INPUTS.items()
        }
        self.create_subscription(GraspPath, topics.PATH, self._on_path, topics.LATCHED_QOS)
        self.publisher = self.create_publisher(MarkerArray, topics.SCENE, topics.SCENE_QOS)
        deleteall = self.builder.deleteall()
        clear = Marker(ns=deleteall.ns, id=deleteall.id, action=deleteall.action)
        clear.header.frame_id = topics.WORLD_FRAME
        self.publisher.publish(MarkerArray(markers=[clear]))
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._timer = self.create_timer(MAX_POLL_WAIT, self._on_timer, clock=self._wall)
        self.get_logger().info(
            f'publishing {topics.SCENE} at {p["rate"]:g} Hz of simulated '
            f'time, {len(self.builder.markers(SceneState()))} markers'
        )

    # -- inputs -------------------------------------------------------------------------------

    def _poll(self) -> None:
        """Take the newest sample of each polled input; once a ground-truth pose has been
        heard, /object/pose is unsubscribed (its samples would only cost)."""
        for topic, reader in self._inputs.items():
            taken = take_all(reader)
            if taken:
                self._latest[topic] = taken[-1]
        if topics.GROUND_TRUTH_OBJECT_POSE in self._latest and topics.OBJECT_POSE in self._inputs:
            self.destroy_subscription(self._inputs.pop(topics.OBJECT_POSE))

    def _on_path(self, msg: GraspPath) -> None:
        self._path_msg = msg

    def _converted_input(self, topic: str, convert):
        """`convert(message)` of the newest message of `topic`, once per message; None before
        the first one. A message that does not convert (InvalidInputError) is warned about
        and the previous conversion kept."""
        data = self._latest.get(topic)
        if data is None:
            return None
        seen = self._converted.get(topic)
        if seen is not None and seen[0] is data:
            return seen[1]
        try:
            value = convert(deserialize_message(data, INPUTS[topic]))
        except InvalidInputError as error:
            self.get_logger().warn(f'{topic} ignored: {error}', throttle_duration_sec=WARN_PERIOD)
            value = seen[1] if seen is not None else None
        self._converted[topic] = (data, value)
        return value

    def _joints(self, msg: JointState) -> tuple:
        names = tuple(msg.name)
        return names, self.builder.hand.check_joint_positions(names, msg.position)

    def _path_state(self):
        """The PathState of the newest path, converted once per message."""
        msg = self._path_msg
        if msg is None:
            return None
        if self._path is None or self._path[0] is not msg:
            try:
                path = path_from_message(msg)
            except InvalidInputError as error:
                self.get_logger().warn(
                    f'{topics.PATH} ignored: {error}', throttle_duration_sec=WARN_PERIOD
                )
                path = None
            self._path = (msg, path)
        return self._path[1]

    def state(self) -> SceneState:
        """The scene state of the newest inputs."""
        self._poll()
        joints = self._converted_input(topics.JOINT_STATES, self._joints)
        pose_topic = (
            topics.GROUND_TRUTH_OBJECT_POSE
            if topics.GROUND_TRUTH_OBJECT_POSE in self._latest
            else topics.OBJECT_POSE
        )
        pose = self._converted_input(pose_topic, lambda m: pose_from_message(m.pose))
        return SceneState(
            joint_names=joints[0] if joints else None,
            joint_positions=joints[1] if joints else None,
            object_position=pose[0] if pose else None,
            object_quaternion=pose[1] if pose else None,
            contacts=self._converted_input(topics.CONTACTS, contacts_from_message) or (),
            desired_forces=self._converted_input(topics.GRASP_FORCES, desired_from_message),
            path=self._path_state(),
            status=self._converted_input(topics.STATUS, status_from_message),
            note=self.model_agreement.mismatch,
        )

    # -- output -------------------------------------------------------------------------------

    def _on_timer(self) -> None:
        """Publish an array if one is due in simulated time (none before /clock is heard)."""
        refresh_clock(self, self._on_demand)
        now = self.get_clock().now()
        try:
            if now.nanoseconds == 0:
                return
            last = self._last_array
            if last is None or not 0 <= now.nanoseconds - last < self._period_ns:
                self._last_array = now.nanoseconds  # also after a clock reset
                self._publish(now)
        finally:
            self._schedule(now.nanoseconds)

    def _schedule(self, sim_ns: int) -> None:
        """Wake the timer when the next array is due at the real-time factor seen since the
        last look, within [poll_period, MAX_POLL_WAIT]."""
        wall_ns = self._wall.now().nanoseconds
        if self._looked is not None:
            advanced, waited = sim_ns - self._looked[0], wall_ns - self._looked[1]
            if advanced >= 0 and waited > 0:
                self._real_time_factor = advanced / waited
        self._looked = (sim_ns, wall_ns)
        wait = int(MAX_POLL_WAIT * 1e9)
        if sim_ns > 0 and self._last_array is not None and self._real_time_factor:
            ahead = self._last_array + self._period_ns - sim_ns
            wait = min(wait, max(self._poll_ns, int(ahead / self._real_time_factor)))
        if wait != self._timer.timer_period_ns:
            self._timer.timer_period_ns = wait
            self._timer.reset()

    def _publish(self, now) -> None:
        """The array of simulated time `now`: the changed markers, or the whole scene."""
        since = None if self._last_refresh is None else now.nanoseconds - self._last_refresh
        whole = since is None or not 0 <= since < self._refresh_ns  # also after a clock reset
        if whole:
            self._last_refresh = now.nanoseconds
        stamp = now.to_msg()
        markers = []
        for spec in self.builder.markers(self.state()):
            key, signature = (spec.ns, spec.id), _signature(spec)
            if whole or self._sent.get(key) != signature:
                self._sent[key] = signature
                markers.append(self._message(key, spec, signature, stamp))
        if markers:
            self.publisher.publish(MarkerArray(markers=markers))

    def _message(self, key: tuple, spec: MarkerSpec, signature: tuple, stamp) -> Marker:
        """The Marker of `spec`, made on first use and then updated in place: only the fields
        whose part of the signature changed are set again."""
        if spec.action != Marker.ADD:
            marker = self._deletes.get(key)
            if marker is None:
                marker = self._deletes[key] = Marker(ns=spec.ns, id=spec.id, action=spec.action)
                marker.header.frame_id = topics.WORLD_FRAME
            marker.header.stamp = stamp
            return marker
        marker = self._markers.get(key)
        held = self._held.get(key)
        if marker is None:
            marker = self._markers[key] = Marker(ns=spec.ns, id=spec.id)
            marker.header.frame_id = topics.WORLD_FRAME
            held = (None,) * len(signature)
        marker.header.stamp = stamp
        _, kind, position, orientation, scale, rgba, points, text = signature
        if kind != held[1]:
            marker.type = kind
        if position != held[2]:
            p = marker.pose.position
            p.x, p.y, p.z = spec.position.tolist()
        if orientation != held[3]:
            q = marker.pose.orientation
            q.x, q.y, q.z, q.w = spec.orientation.tolist()
        if scale != held[4]:
            marker.scale.x, marker.scale.y, marker.scale.z = np.asarray(spec.scale).tolist()
        if rgba != held[5]:
            c = marker.color
            c.r, c.g, c.b, c.a = rgba
        if points != held[6]:
            marker.points = (
                []
                if spec.points is None
                else [Point(x=x, y=y, z=z) for x, y, z in spec.points.tolist()]
            )
        if text != held[7]:
            marker.text = text
        self._held[key] = signature
        return marker


def _signature(spec: MarkerSpec) -> tuple:
    """What a viewer sees of a marker: equal signatures need not be sent again. For an ADD:
    (action, type, position, orientation, scale, rgba, points, text), arrays as bytes."""
    if spec.action != Marker.ADD:
        return (spec.action,)
    return (
        spec.action,
        spec.kind,
        spec.position.tobytes(),
        spec.orientation.tobytes(),
        np.asarray(spec.scale, dtype=float).tobytes(),
        tuple(float(v) for v in spec.rgba),
        None if spec.points is None else spec.points.tobytes(),
        spec.text,
    )


def main(args=None) -> None:
    # rclpy's executor: FastSubscriptionExecutor ignores callback groups (cosam_ros.on_demand).
    run(SceneNode, 'scene', args, executor_factory=SingleThreadedExecutor)


if __name__ == '__main__':
    main()
