"""The status monitor of the run script: its node, what it watches, the live status line.

`Monitor` is the run script's ROS node (`cosam_run`): it keeps the latest messages of the
topics it shows (raw, decoded when looked at), sends the goal, lists the nodes' parameters,
publishes the run's model on /cosam/model and hears the nodes' models there, and counts the
samples the lockstep simulator advanced without a command (/diagnostics). `Watch` turns that
into contact events (a finger losing or regaining contact, the ball dropped: fewer than two
fingers in contact), the grasp quality of the contacts and the status line.

What it costs: the per-sample topics (/clock, /cosam/status, the contacts, /object/pose) are not
spun. Their subscriptions are in a callback group no executor runs
(`cosam_ros.on_demand.OnDemandGroup`), so a message wakes nothing; the run script takes them itself
once a tick (`Monitor.take`, 10 Hz of wall time): the newest /clock, status and pose (keep-last-1
readers: DDS keeps only the newest), and every contact sample since the last tick (a reader
KEEP_LAST `CONTACT_QUEUE_DEPTH`), read for its `in_contact` flags straight from the CDR bytes
(`ContactFlags`), so that a finger that loses contact for a single sample is still seen. Messages
are decoded only when looked at, once. The latched topics (/cosam/model, /diagnostics), the action
(its feedback kept 1 deep) and the parameter clients are served by the run script's executor once a
tick too, without waiting (`record.serve_ready`)."""

import math
import time
from typing import NamedTuple, Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
from rcl_interfaces.srv import ListParameters
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_quality import squeeze_balance, triangle_quality
from cosam_core.model import Model, ObjectModel
from cosam_msgs.action import Manipulate
from cosam_msgs.msg import ContactArray, ManipulationStatus
from cosam_ros import topics
from cosam_ros.cdr import CheckedReader, ContactArrayLayout
from cosam_ros.model import model_message, parse_model_message
from cosam_ros.on_demand import OnDemandGroup, unused
from cosam_sim.command_timing import CommandTimingReport
from cosam_sim.diagnostics import command_timing_of, lockstep_timeouts_of

from . import goal as goal_tool
from .record import take_raw

NODE_NAME = 'cosam_run'
PARAMETER_RETRY = 3.0  # [s, wall] before a parameter listing is asked for again
# The contact samples kept between two takes: 2 s at T0 = 2 ms in real time (20 ticks).
CONTACT_QUEUE_DEPTH = 1000
# The newest sample only (best effort: the next one replaces a lost one).
LATEST_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)
LATEST_FEEDBACK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# Every contact sample (reliable: none lost on the way; the publishers are reliable).
CONTACT_QUEUE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=CONTACT_QUEUE_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
STATE_NAMES = {
    ManipulationStatus.IDLE: 'IDLE',
    ManipulationStatus.EXECUTING: 'EXECUTING',
    ManipulationStatus.SAFE_HOLD: 'SAFE_HOLD',
    ManipulationStatus.SUCCEEDED: 'SUCCEEDED',
    ManipulationStatus.ABORTED: 'ABORTED',
}


def state_name(state: int) -> str:
    """The name of a ManipulationStatus state."""
    return STATE_NAMES.get(state, f'state {state}')


def samples_text(count: int) -> str:
    """'1 sample', 'N samples'."""
    return f'{count} sample' + ('' if count == 1 else 's')


class LockstepCount:
    """Samples the lockstep simulator advanced without a command, from its /diagnostics
    status (cosam_sim.diagnostics). Its count starts again at 0 in a restarted
    simulator: the counts of the earlier processes are kept."""

    def __init__(self):
        self.heard = False
        self._earlier = 0  # counts of simulator processes that ended
        self._last = 0  # the current process's count

    def update(self, count: int) -> None:
        if count < self._last:
            self._earlier += self._last
        self._last = count
        self.heard = True

    @property
    def total(self) -> int:
        return self._earlier + self._last


class ContactSample(NamedTuple):
    """What the contact events need of one ContactArray."""

    time: float  # header.stamp [s] simulated
    sample: int  # control sample k
    fingers: tuple  # ((finger, in_contact), ...) in message order


class ContactFlags(CheckedReader):
    """`ContactSample`s straight from the CDR bytes of ContactArray messages, without building
    the Python message: rclpy's deserialisation of one takes about 0.3 ms (22 floats and five
    nested messages a finger), which at every sample would be most of the run script's work.

    The layout comes from the message definitions: std_msgs/Header, uint64 sample, a sequence
    of Contact whose fields are all of fixed size (finger and in_contact among them). The
    first message is also deserialised by rclpy and compared; a layout this reader does not
    know, or a difference, and every message is deserialised instead (`self.exact` False).
    """

    msg_type = ContactArray

    def __init__(self):
        self._layout = ContactArrayLayout(('finger', 'in_contact'))
        self.exact = self._layout.known

    def _parse(self, data: bytes) -> ContactSample:
        sec, nanosec, sample, payload, elements = self._layout.parse(data)
        fingers = tuple(
            (payload[pos + finger], payload[pos + flag] != 0) for pos, (finger, flag) in elements
        )
        return ContactSample(sec + 1e-9 * nanosec, sample, fingers)

    def _from_message(self, msg: ContactArray) -> ContactSample:
        return ContactSample(
            msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec,
            msg.sample,
            tuple((c.finger, bool(c.in_contact)) for c in msg.contacts),
        )


class Monitor(Node):
    """The run script's node (see the module docstring)."""

    TOPICS = {
        'clock': (topics.CLOCK, Clock),
        'status': (topics.STATUS, ManipulationStatus),
        'contacts': (topics.CONTACTS, ContactArray),
        'truth_contacts': (topics.GROUND_TRUTH_CONTACTS, ContactArray),
        'pose': (topics.OBJECT_POSE, PoseStamped),
        'truth_pose': (topics.GROUND_TRUTH_OBJECT_POSE, PoseStamped),
    }

    def __init__(self, ground_truth: bool, need_pose: bool, model: Model, context=None):
        """Subscribes (raw, taken by hand: see the module docstring) to /clock, /cosam/status,
        one contact topic (the ground truth if `ground_truth`; every sample), if `need_pose`
        /object/pose until released, and, when `model`'s object is not the ball, the object
        pose of the contacts' source for the whole run (`centre_key`: the grasp quality of
        another shape needs its centre); publishes `model`, the run's, on /cosam/model
        (latched) and listens to the nodes'. `context`: rclpy's (default) or a private one."""
        super().__init__(NODE_NAME, context=context)
        self._raw = {}  # key -> the newest message taken (CDR bytes)
        self._decoded = {}  # key -> that message decoded
        self._polled = {}  # key -> subscription
        self.contacts_key = 'truth_contacts' if ground_truth else 'contacts'
        self.centre_key = (
            None if model.object.is_ball else ('truth_pose' if ground_truth else 'pose')
        )
        self.contact_flags = ContactFlags()
        self.contact_samples: list = []  # ContactSample of every sample since the last take
        by_hand = OnDemandGroup()
        keys = ['clock', 'status', self.contacts_key, self.centre_key]
        keys += ['pose'] if need_pose else []
        for key in dict.fromkeys(k for k in keys if k is not None):
            topic, cls = self.TOPICS[key]
            qos = CONTACT_QUEUE_QOS if key == self.contacts_key else LATEST_QOS
            self._polled[key] = self.create_subscription(
                cls, topic, unused, qos, callback_group=by_hand, raw=True
            )
        # Feedback: only the newest is of use (the run script shows the status instead).
        self.action = ActionClient(
            self, Manipulate, goal_tool.ACTION, feedback_sub_qos_profile=LATEST_FEEDBACK_QOS
        )
        self.feedback: Optional[Manipulate.Feedback] = None
        self.result: Optional[Manipulate.Result] = None
        self.goal_future = None
        self.result_future = None
        self.rejected = False
        self.parameter_futures = {}
        self.parameter_clients = {}
        self.parameter_asked = {}  # node -> when it was asked [s, monotonic]
        self.model = model
        self.models = {}  # node -> the Model it published on /cosam/model
        self.model_differences = {}  # node -> how its model differs from the run's
        self.unreadable_model = ''  # why a /cosam/model message could not be read
        self.model_publisher = self.create_publisher(String, topics.MODEL, topics.LATCHED_QOS)
        self.model_publisher.publish(model_message(self.get_fully_qualified_name(), model))
        self.create_subscription(String, topics.MODEL, self._on_model, topics.LATCHED_MANY_QOS)
        self.lockstep = LockstepCount()
        # The real-time simulator's newest command timing (None: not heard, or lockstep).
        self.command_timing: Optional[CommandTimingReport] = None
        self.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics, topics.LATCHED_MANY_QOS
        )

    def release(self, key: str) -> None:
        """Stop listening to `key` (TOPICS) (less work for the run script); the object pose of
        `centre_key` stays."""
        if key == self.centre_key:
            return
        sub = self._polled.pop(key, None)
        if sub is not None:
            self.destroy_subscription(sub)

    def take(self) -> None:
        """Take what came since the last take: the newest message of each topic, and every
        contact sample (appended to `contact_samples`, read by `Watch.watch_contacts`)."""
        for key, sub in self._polled.items():
            data = None
            while True:
                taken = take_raw(sub)
                if taken is None:
                    break
                data = taken[0]
                if key == self.contacts_key:
                    self.contact_samples.append(self.contact_flags.read(data))
            if data is not None:
                self._raw[key] = data
                self._decoded.pop(key, None)

    def _on_model(self, msg: String) -> None:
        try:
            name, model = parse_model_message(msg)
        except InvalidInputError as error:
            self.unreadable_model = str(error)
            return
        if name != self.get_fully_qualified_name():
            self.models[name] = model
            # Compared once, when it comes (latched: a node publishes it once).
            self.model_differences[name] = model.differences(self.model)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            self.command_timing = command_timing_of(status) or self.command_timing
            timeouts = lockstep_timeouts_of(status)
            if timeouts is not None:
                self.lockstep.update(timeouts)

    def model_mismatch(self) -> Optional[str]:
        """Why a node's model is not the run's (its first differing values), or None."""
        if self.unreadable_model:
            return f'a node published a model that cannot be read: {self.unreadable_model}'
        for name, differences in sorted(self.model_differences.items()):
            if differences:
                return (
                    f"node {name.lstrip('/')} runs another model than the run's "
                    f"({'; '.join(differences[:3])}: its value vs the run's)"
                )
        return None

    def latest(self, key: str):
        """The latest message of `key` (TOPICS) taken, decoded (once), or None."""
        decoded = self._decoded.get(key)
        if decoded is None:
            data = self._raw.get(key)
            if data is None:
                return None
            decoded = self._decoded[key] = deserialize_message(data, self.TOPICS[key][1])
        return decoded

    def sim_time(self) -> Optional[float]:
        """Latest /clock [s]."""
        clock = self.latest('clock')
        return None if clock is None else clock.clock.sec + 1e-9 * clock.clock.nanosec

    def send_goal(self, goal: Manipulate.Goal) -> None:
        def on_feedback(message) -> None:
            self.feedback = message.feedback

        def on_goal(future) -> None:
            handle = future.result()
            if handle is None or not handle.accepted:
                self.rejected = True
                return
            self.result_future = handle.get_result_async()
            self.result_future.add_done_callback(
                lambda f: setattr(self, 'result', f.result().result)
            )

        self.goal_future = self.action.send_goal_async(goal, feedback_callback=on_feedback)
        self.goal_future.add_done_callback(on_goal)

    def request_parameters(self, node_name: str) -> None:
        """Ask `node_name` for its declared parameter names (answer in parameter_futures)."""
        old = self.parameter_clients.pop(node_name, None)
        if old is not None:
            self.destroy_client(old)
        client = self.create_client(ListParameters, f'/{node_name}/list_parameters')
        if client.service_is_ready():
            self.parameter_clients[node_name] = client
            self.parameter_futures[node_name] = client.call_async(ListParameters.Request())
            self.parameter_asked[node_name] = time.monotonic()
        else:
            self.destroy_client(client)

    def parameters_answered(self, node_name: str) -> None:
        """The answer of `node_name` is read: its client is not needed any more."""
        client = self.parameter_clients.pop(node_name, None)
        if client is not None:
            self.destroy_client(client)

    def parameter_request_stale(self, node_name: str) -> bool:
        """No answer PARAMETER_RETRY [s, wall] after asking: right after discovery a response
        can be lost while the client's response reader is still being matched; ask again."""
        future = self.parameter_futures.get(node_name)
        return (
            future is not None
            and not future.done()
            and time.monotonic() - self.parameter_asked[node_name] > PARAMETER_RETRY
        )


class Watch:
    """What the run script makes of the monitor's messages while the graph runs.

    obj: the run's model's object (`cosam_core.model.ObjectModel`), for the grasp quality of
    the contacts; events: [(simulated time [s], text)] of contact losses, returns and the drop,
    from every contact sample; samples_missed: contact samples whose number was skipped (none
    unless the run script fell CONTACT_QUEUE_DEPTH samples behind).
    """

    def __init__(self, obj: ObjectModel):
        self.object = obj
        self.events: list = []
        self.in_contact: dict = {}
        self.dropped_at: Optional[float] = None  # [s] simulated
        self.last_sample: Optional[int] = None
        self.samples_missed = 0

    def watch_contacts(self, monitor: Monitor) -> None:
        """Every contact sample the monitor took since the last call."""
        samples, monitor.contact_samples = monitor.contact_samples, []
        for sample in samples:
            self.observe(sample)

    def observe(self, contacts: ContactSample) -> None:
        """One contact sample: losses, returns, the drop."""
        last = self.last_sample
        if contacts.sample == last:
            return  # re-published while the lockstep simulator waits for its command
        if last is not None and contacts.sample > last + 1:
            self.samples_missed += contacts.sample - last - 1
        # (a sample number below the last one: a restarted simulator)
        self.last_sample = contacts.sample
        t = contacts.time
        touching = 0
        for finger, in_contact in contacts.fingers:
            touching += in_contact
            before = self.in_contact.get(finger)
            if before and not in_contact:
                self.events.append((t, f'finger {finger} lost contact'))
            elif before is False and in_contact:
                self.events.append((t, f'finger {finger} touched again'))
            self.in_contact[finger] = in_contact
        if touching < 2 and self.dropped_at is None and contacts.fingers:
            self.dropped_at = t
            self.events.append((t, f'ball dropped ({touching} finger(s) in contact)'))

    def quality_from_contacts(self, monitor: Monitor) -> Optional[float]:
        """The grasp quality of the newest contacts [-], or None: on the ball the contact
        triangle's area / its optimum (footnote 1); on another shape the squeeze balance
        (`grasp_quality.squeeze_balance`, invariant to the object's orientation), which needs
        the object's centre, from the pose of the contacts' source (`Monitor.centre_key`):
        None until one came."""
        contacts = monitor.latest('truth_contacts') or monitor.latest('contacts')
        if contacts is None or len(contacts.contacts) != 3:
            return None
        points = np.array(
            [[c.point_world.x, c.point_world.y, c.point_world.z] for c in contacts.contacts]
        )
        if self.object.is_ball:
            return triangle_quality(points, self.object.radius)
        pose = monitor.latest(monitor.centre_key)
        if pose is None:
            return None
        centre = np.array([pose.pose.position.x, pose.pose.position.y, pose.pose.position.z])
        normals = np.array(
            [[c.normal_world.x, c.normal_world.y, c.normal_world.z] for c in contacts.contacts]
        )
        try:
            return squeeze_balance(points - centre, normals, self.object.bounding_radius)
        except InvalidInputError:  # a contact without a unit normal (out of contact)
            return None

    def status_text(self, monitor: Monitor) -> str:
        t = monitor.sim_time()
        parts = [f't {t:8.3f} s' if t is not None else 't -']
        status = monitor.latest('status')
        if status is not None:
            parts += [
                f'object error {1e3 * status.position_error:6.2f} mm '
                f'{math.degrees(status.orientation_error):5.2f} deg',
                f'quality {status.grasp_quality:.3f}',
                f'margin {status.friction_margin:.3f} N',
                f'{state_name(status.state)} {100 * status.progress:3.0f}%',
            ]
        else:
            quality = self.quality_from_contacts(monitor)
            parts.append(
                'quality ' + (f'{quality:.3f} (contacts)' if quality is not None else '-')
            )
            parts.append('no /cosam/status')
        if self.dropped_at is not None:
            parts.append(f'DROPPED at {self.dropped_at:.3f} s')
        if monitor.lockstep.total:
            parts.append(f'LOCKSTEP: {samples_text(monitor.lockstep.total)} without a command')
        timing = monitor.command_timing
        if timing is not None and timing.missed:
            parts.append(f'REAL TIME: {100 * timing.missed_share:.0f}% of samples missed')
        return ' | '.join(parts)
