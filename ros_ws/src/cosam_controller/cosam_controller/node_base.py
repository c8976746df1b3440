"""What the four controller nodes share: parameters, inputs of sample k, the desired path.

Every node ticks on the joint states of sample k, combines them with the tactile contacts
of the same k, the object pose g_po^m(k) and (per node) the outputs of upstream blocks for k,
and runs its block once for k. The measured grasp of k is computed as soon as the sensor
inputs of k are in, before the upstream outputs of k come (in separate processes it then runs
while the upstream blocks compute; on the estimate, once object_motion_generator's estimate of
k is in). The object pose is the object state estimator's
(`object_pose_source` estimate: blocks.ObjectPoseTracker, stepped once a sample in the
measured-grasp step; camera frames are fed to it as they arrive, each at its capture sample)
or the newest camera frame at k (`camera`). The estimator runs once a sample: in the composed
process in the shared measured grasp, in separate processes in object_motion_generator
(`RUNS_ESTIMATOR`), which publishes it on /object/pose_estimate, and the other nodes take the
pose of k from there, an input of k like the others; every node computes on the pose as that
message carries it (`cosam_ros.conversions.se3_as_sent`), so both layouts compute alike bit for
bit. A node never mixes samples; when an
input of k is missing it does not answer k (the simulator then holds the last command).
Without a path it holds the object where it first saw it. The object and the grasp limits
come from the shared model (`model_file`, cosam_ros.model); a node that hears another with a
different model stops answering samples. A node's ROS time is the time of its newest sample
(cosam_ros.sample_clock): it takes no /clock.
"""

import functools
import math
from typing import Optional

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState

from cosam_controller.blocks import DesiredPath, MeasuredGrasp, ObjectPoseTracker
from cosam_controller.messages import (
    BlockOutput,
    BlockOutputReader,
    contact_forces,
    desired_path,
)
from cosam_core.exceptions import CosamError, InvalidInputError
from cosam_core.grasp_model import object_weight_wrench
from cosam_core.hand_model import fingertip_kinematics, load_hand_model
from cosam_core.object_estimation import CameraFrame, EstimatorConfig, EstimatorNotReadyError
from cosam_core.screws import low_pass_pose
from cosam_msgs.msg import ContactArray, GraspPath
from cosam_ros import topics
from cosam_ros.cdr import (
    CameraPoseReader,
    JointPositions,
    JointPositionsReader,
    PoseEstimateReader,
    StampedPose,
    TactileReader,
    joint_state_reading,
    stamped_pose,
)
from cosam_ros.conversions import (
    TactileReadings,
    nanoseconds,
    pose_from_se3,
    sample_from_nanoseconds,
    sample_from_time,
    se3_as_sent,
    se3_from_pose,
    se3_from_position_quaternion,
    tactile_readings,
    time_from_sample,
)
from cosam_ros.events import publisher_events, subscription_events
from cosam_ros.grasp_path import GraspPathReader, PathReading
from cosam_ros.intra_process import IntraProcessBus, IntraProcessPublisher
from cosam_ros.main import run
from cosam_ros.model import ModelAgreement, declare_model
from cosam_ros.parameters import ParameterError, ParameterSpec, declare_parameters
from cosam_ros.sample_clock import SampleClock
from cosam_ros.sync import SampleSynchronizer, vision_sample

COMMON_PARAMETERS = [
    ParameterSpec('control_period', 0.002, 'T0, the control sampling period [s]', 1e-4, 0.1),
    ParameterSpec(
        'lock_spin_joints',
        False,
        'the distal spin joints are locked (3-joint fingers): contacts cannot roll',
    ),
    ParameterSpec(
        'vision_period',
        0.002,
        'period of the camera frames of the object [s] (a multiple of T0)',
        1e-4,
        1.0,
    ),
    ParameterSpec(
        'vision_latency',
        0.0,
        'camera latency, capture to delivery [s] (a multiple of T0)',
        0.0,
        1.0,
    ),
    ParameterSpec(
        'vision_filter_time_constant',
        0.0,
        'τ of a first-order low-pass filter on '
        'the camera pose (SE(3)) before the blocks use it [s]; 0: the frames as '
        'they come (object_pose_source camera only)',
        0.0,
        1.0,
    ),
    ParameterSpec(
        'object_pose_source',
        'estimate',
        'the object pose g_po^m(k) the blocks use: estimate (the object state estimator: '
        'tactile contacts, grasp odometry, camera frames at their capture sample) or camera '
        '(the newest camera frame alone)',
        choices=topics.OBJECT_POSE_SOURCES,
    ),
    ParameterSpec(
        'vision_position_sigma',
        0.002,
        "σ of a camera frame's position per axis, as the estimator weighs it [m]",
        1e-6,
        1.0,
    ),
    ParameterSpec(
        'vision_orientation_sigma',
        0.0175,
        "σ of a camera frame's orientation per axis, as the estimator weighs it [rad]",
        1e-6,
        3.2,
    ),
]

# Samples the estimator keeps beyond the camera latency for late frames.
ESTIMATOR_HISTORY_MARGIN = 4


INPUT_HISTORY = 200  # [samples] of inputs kept beyond the oldest camera frame still usable


def _samples(value: float, period: float, name: str) -> int:
    ratio = value / period
    if abs(ratio - round(ratio)) > 1e-6:
        raise ParameterError(f'{name} = {value} s is not a multiple of control_period')
    return int(round(ratio))


class ControllerNode(Node):
    """Base of the controller nodes: subclasses set UPSTREAM and implement `compute`."""

    # Upstream block outputs needed for a sample: {name: (message type, topic)}.
    UPSTREAM: dict = {}
    # In separate processes, the node that steps the object state estimator and publishes it
    # (object_motion_generator, which uses it in eq. (12)); the others read it.
    RUNS_ESTIMATOR = False

    def __init__(self, name: str, parameters: list, bus: Optional[IntraProcessBus] = None):
        """bus: shared by the nodes of one process (cosam_controller.composed); None: every
        input and output goes through DDS."""
        super().__init__(name)
        self.bus = bus
        self.params = declare_parameters(self, COMMON_PARAMETERS + parameters)
        self.model = declare_model(self)
        self.object_surface = self.model.object.surface()
        self._last_contacts = None  # the last measured contacts: the next one's fallback start
        T0 = self.params['control_period']
        self.period_ns = int(round(T0 * 1e9))
        frame_period = max(1, _samples(self.params['vision_period'], T0, 'vision_period'))
        latency = _samples(self.params['vision_latency'], T0, 'vision_latency')
        self.hand = load_hand_model()
        self.sample_clock = SampleClock(self)  # ROS time from the samples, no /clock
        self.model_agreement = ModelAgreement(self, self.model)
        self.joint_names = list(self.hand.joint_names)
        self.path: Optional[DesiredPath] = None
        on_estimate = self.params['object_pose_source'] == 'estimate'
        # One estimator a sample: the composed process shares the measured grasp.
        self.estimating = on_estimate and (bus is not None or self.RUNS_ESTIMATOR)
        self.follows_estimate = on_estimate and not self.estimating
        self._frame_period, self._latency = frame_period, latency
        sensors = {'contacts': None}
        if self.follows_estimate:
            sensors['estimate'] = None  # the estimate of k itself
        elif self.estimating:
            # The estimate needs no frame at a sample: frames go to the estimator as they come.
            self.tracker = ObjectPoseTracker(
                self.model,
                EstimatorConfig(
                    sample_period=T0,
                    camera_position_sigma=self.params['vision_position_sigma'],
                    camera_orientation_sigma=self.params['vision_orientation_sigma'],
                    history_length=latency + frame_period + ESTIMATOR_HISTORY_MARGIN,
                ),
            )
            self._frames: dict = {}  # capture sample -> pin.SE3, not yet given to the estimator
            self._waiting: Optional[tuple] = None  # (k, inputs) of a sample before the first frame
        else:
            sensors['pose'] = lambda k: vision_sample(k, frame_period, latency)
        # Two stages: the sensor inputs of k make its measured grasp, which with the upstream
        # outputs of k makes the sample. Inputs are kept long enough for the oldest camera
        # frame a sample can use.
        self.sensors = SampleSynchronizer(
            'joint_states',
            sensors,
            self._on_sensors,
            history=latency + frame_period + INPUT_HISTORY,
            on_repeat=self._publish_again,
        )
        self._resend: tuple = (-1, [])  # (k, [(publisher, message)]): the outputs of sample k
        self.sync = SampleSynchronizer(
            'grasp', {n: None for n in self.UPSTREAM}, self._on_sample, history=INPUT_HISTORY
        )
        # The composed process, or the node stepping the estimator, chooses the samples the
        # others follow: it takes the newest joint states and contacts; a follower keeps a few
        # for the chosen k. Camera frames are kept a few deep by all: in lockstep the frame
        # published with sample k may be taken after the command of k, once k + 1 is out.
        sensor_qos = (
            topics.NEWEST_INPUT_QOS if bus is not None or self.estimating else topics.INPUT_QOS
        )
        self._vision_filter = self.params['vision_filter_time_constant']
        self._filtered: Optional[tuple] = None  # (stamp [ns], filtered pose) of the newest
        if self.follows_estimate:
            # The estimate's pose raw (its covariance is the estimator's business).
            self.subscribe_input(
                PoseWithCovarianceStamped,
                topics.OBJECT_POSE_ESTIMATE,
                lambda m: self._add('estimate', m),
                topics.INPUT_QOS,
                reader=PoseEstimateReader().read,
            )
        else:
            # The camera frames raw: stamp, frame id and pose read straight from the bytes.
            self.subscribe_input(
                PoseStamped,
                topics.OBJECT_POSE,
                self._on_pose,
                topics.INPUT_QOS,
                reader=CameraPoseReader().read,
            )
        # The contacts raw: the nine forces and three flags read straight from the bytes.
        self.subscribe_input(
            ContactArray,
            topics.CONTACTS,
            lambda m: self._add('contacts', m),
            sensor_qos,
            reader=TactileReader().read,
        )
        # The upstream blocks' outputs raw: their values read straight from the bytes.
        for input_name, (msg_type, topic) in self.UPSTREAM.items():
            self.subscribe_input(
                msg_type,
                topic,
                lambda m, n=input_name: self._add(n, m),
                topics.INPUT_QOS,
                reader=BlockOutputReader(msg_type, self.period_ns).read,
            )
        # The path raw: its 1/T0 configurations read as arrays (cosam_ros.grasp_path).
        self.subscribe_input(
            GraspPath,
            topics.PATH,
            self._on_path,
            topics.LATCHED_QOS,
            reader=GraspPathReader().read,
        )
        # The joint states raw: the positions read straight from the bytes when they name the
        # hand's joints in its order (else the message, for measured_grasp to sort or refuse).
        self.subscribe_input(
            JointState,
            topics.JOINT_STATES,
            lambda m: self._add('joint_states', m),
            sensor_qos,
            reader=functools.partial(joint_state_reading, JointPositionsReader(self.joint_names)),
        )

    # -- endpoints: DDS, or the process's intra-process bus ------------------------------

    def subscribe_input(self, msg_type: type, topic: str, callback, qos, reader=None) -> None:
        """Subscribe `callback` to `topic`: on DDS, or through the process's bus; with a
        `reader`, raw, and `callback` gets what it reads of each message's bytes."""
        if self.bus is not None:
            self.bus.subscribe(self, msg_type, topic, callback, qos, reader=reader)
        elif reader is None:
            self.create_subscription(
                msg_type, topic, callback, qos, event_callbacks=subscription_events(self, topic)
            )
        else:
            self.create_subscription(
                msg_type,
                topic,
                lambda data: callback(reader(data)),
                qos,
                event_callbacks=subscription_events(self, topic),
                raw=True,
            )

    def output_publisher(self, msg_type: type, topic: str, qos):
        """A publisher of `topic`: rclpy's, or the bus's (intra-process for its topics)."""
        if self.bus is None:
            return self.create_publisher(
                msg_type, topic, qos, event_callbacks=publisher_events(self, topic)
            )
        return self.bus.publisher(self, msg_type, topic, qos)

    def publish_output(self, publisher, value: BlockOutput, message) -> None:
        """Publish a block's output: as the value itself to the nodes of this process (the
        bus), and as `message()` on DDS (made only when it goes there)."""
        if isinstance(publisher, IntraProcessPublisher):
            publisher.publish_value(value, message)
        else:
            self.publish_sample_output(publisher, value.sample, message)

    def publish_sample_output(self, publisher, k: int, message) -> None:
        """Publish `message()`, an output of sample k that another process waits for, on DDS,
        and keep `message` to publish again when the tick of sample k comes again: in
        lockstep the simulator re-sends the sample it waits for, so a node that came up or
        matched after an output of k was sent still gets it (a reader keys on k: a second
        copy is ignored)."""
        if self._resend[0] != k:
            self._resend = (k, [])
        self._resend[1].append((publisher, message))
        publisher.publish(message())

    def _publish_again(self, k: int) -> None:
        """The tick of sample k, done already, came again: publish its outputs again (none
        when k was not answered, or the node stopped answering on a model mismatch)."""
        sample, outputs = self._resend
        if sample != k or self.model_agreement.mismatch:
            return
        for publisher, message in outputs:
            publisher.publish(message())

    def publish_after_command(self, publisher, message) -> None:
        """Publish `message()` on DDS for observers (nothing of the sample waits for it), made
        only while some process subscribes; in the composed process after the sample's
        command and before its status (`IntraProcessBus.after_delivery`), else at once."""
        if publisher.get_subscription_count() == 0:
            return
        if self.bus is None:
            publisher.publish(message())
        else:
            self.bus.after_delivery(lambda: publisher.publish(message()))

    # -- inputs --------------------------------------------------------------------------

    def _on_pose(self, msg: StampedPose | PoseStamped) -> None:
        """A camera frame: read from its bytes (`StampedPose`), or a PoseStamped."""
        if self.estimating:
            self._on_frame(msg if isinstance(msg, StampedPose) else stamped_pose(msg))
        else:
            self._on_camera_pose(msg.message if isinstance(msg, StampedPose) else msg)

    def _on_frame(self, frame: StampedPose) -> None:
        """A camera frame for the estimator, kept under its capture sample until a sample
        takes it; a bad one is refused here with one line. A sample that waited for the
        first frame is computed when it comes."""
        sample = self._sample_of(frame)
        try:
            if frame.frame_id != topics.WORLD_FRAME:
                raise InvalidInputError(
                    f'frame id {frame.frame_id!r}, expected {topics.WORLD_FRAME!r}'
                )
            if sample < 0:
                raise InvalidInputError('stamp is not a control sample')

            def convert():
                return se3_from_position_quaternion(frame.position, frame.quaternion)

            # In the composed process every node gets the same frame: converted once.
            T = (
                convert()
                if self.bus is None
                else self.bus.shared(('camera_frame', id(frame)), (frame,), convert)
            )
        except (CosamError, ValueError) as error:
            self.get_logger().warn(f'camera frame refused: {error}', throttle_duration_sec=1.0)
            return
        self._frames.setdefault(sample, T)
        while len(self._frames) > self.tracker.estimator.config.history_length:
            del self._frames[min(self._frames)]  # frames no sample of this node took
        if self._waiting is not None and not self.tracker.ready:
            k, inputs = self._waiting
            self._waiting = None
            self._on_sensors(k, inputs)

    def _frames_for(self, k: int) -> list:
        """The camera frames the estimator takes at sample k: before its first estimate every
        frame there is; then those delivered (capture + latency) by sample k − 1, so that a
        frame published with sample k's state (after it, in lockstep) is taken at k + 1 in
        every run, not at k or k + 1 by the order of arrival (a late frame is fused at its
        capture sample either way)."""
        newest = k if not self.tracker.ready else k - 1 - self._latency
        taken = [s for s in self._frames if s <= newest]
        return [CameraFrame(s, self._frames.pop(s)) for s in sorted(taken)]

    def _on_camera_pose(self, msg: PoseStamped) -> None:
        """A camera frame, low-pass filtered when vision_filter_time_constant > 0. Every node
        gets the same frames in order (reliable), so all filter alike; a re-sent or older frame
        and a bad one (left for measured_grasp to refuse) do not move the filter."""
        if self._vision_filter > 0.0:
            stamp = nanoseconds(msg.header.stamp)
            try:
                measured = se3_from_pose(msg.pose)
            except CosamError:
                measured = None
            if measured is not None and (self._filtered is None or stamp > self._filtered[0]):
                pose = (
                    measured
                    if self._filtered is None
                    else low_pass_pose(
                        self._filtered[1],
                        measured,
                        1e-9 * (stamp - self._filtered[0]),
                        self._vision_filter,
                    )
                )
                self._filtered = (stamp, pose)
            if measured is not None and stamp == self._filtered[0]:
                msg = PoseStamped(header=msg.header, pose=pose_from_se3(self._filtered[1]))
        self._add('pose', msg)

    def _sample_of(self, msg) -> int:
        """The control sample k an input is stamped with (−1: not a sample instant)."""
        if isinstance(msg, BlockOutput):
            return msg.sample
        if isinstance(msg, (TactileReadings, JointPositions, StampedPose)):
            return sample_from_nanoseconds(msg.stamp_ns, self.period_ns)
        return sample_from_time(msg.header.stamp, self.period_ns)

    def _add(self, name: str, msg) -> None:
        sample = self._sample_of(msg)
        (self.sync if name in self.UPSTREAM else self.sensors).add(name, sample, msg)

    def _on_path(self, msg: PathReading) -> None:
        try:
            path = desired_path(msg, self.period_ns, self.joint_names)
            patches = len(self.object_surface.patches)
            if path.object_patches is not None and max(map(max, path.object_patches)) >= patches:
                raise InvalidInputError(
                    f'object_patches name a patch the {self.model.object.shape} has not '
                    f'(it has {patches})'
                )
        except (CosamError, ValueError) as error:
            self.get_logger().error(f'path {msg.path_id} rejected: {error}')
            return
        self.path = path
        self.on_new_path(self.path)
        self.get_logger().info(
            f'following path {msg.path_id} ({len(self.path)} samples from '
            f'sample {self.path.start_sample})'
        )

    def on_estimate(self, k: int, estimate) -> None:
        """Called with the object state estimate of sample k as soon as it is made, before the
        grasp is measured on it (object_motion_generator publishes it)."""

    def on_new_path(self, path: DesiredPath) -> None:
        """Called when a new path replaces the current one (subclasses reset block state)."""

    def _on_sensors(self, k: int, inputs: dict) -> None:
        """The sensor inputs of sample k are in: its measured grasp, for the sample's stage."""
        self.sample_clock.advance(k * self.period_ns)
        if self.model_agreement.mismatch:
            self.get_logger().error(
                f'sample {k} not computed: {self.model_agreement.mismatch}',
                throttle_duration_sec=5.0,
            )
            return
        try:
            if self.bus is None:
                grasp = self.measured_grasp(inputs)
            else:  # the nodes of one process got the same inputs: compute it once
                if self.estimating:
                    refs = (inputs['joint_states'], inputs['contacts'])
                    frame = 'estimate'
                elif self._vision_filter > 0.0:
                    refs = (inputs['joint_states'], inputs['contacts'], inputs['pose'])
                    # The pose by value: with the vision filter each node makes its own message.
                    pose = inputs['pose'].pose
                    frame = (
                        pose.position.x,
                        pose.position.y,
                        pose.position.z,
                        pose.orientation.x,
                        pose.orientation.y,
                        pose.orientation.z,
                        pose.orientation.w,
                        inputs['pose'].header.frame_id,
                    )
                else:  # the camera frame as it came, the same message for every node
                    refs = (inputs['joint_states'], inputs['contacts'], inputs['pose'])
                    frame = id(refs[2])
                key = ('measured_grasp', id(refs[0]), id(refs[1]), frame, self.model.object)
                grasp = self.bus.shared(key, refs, lambda: self.measured_grasp(inputs))
                # Whichever node computed it, the next sample starts from these contacts.
                self._last_contacts = grasp.contacts
        except EstimatorNotReadyError:
            self._waiting = (k, inputs)  # computed when the first camera frame comes
            return
        except (CosamError, ValueError) as error:
            self.get_logger().warn(
                f'sample {k}: bad measurement, holding: {error}', throttle_duration_sec=1.0
            )
            return
        self.sync.add('grasp', k, grasp)

    def _on_sample(self, k: int, inputs: dict) -> None:
        """The measured grasp and the upstream outputs of sample k are in: run the block."""
        if self.model_agreement.mismatch:
            return  # (logged by _on_sensors)
        grasp = inputs['grasp']
        if self.path is None:
            wrench = object_weight_wrench(
                grasp.T_world_object, self.model.object.mass, self.hand.gravity
            )
            self.path = DesiredPath.hold(
                grasp.T_world_object,
                grasp.eta,
                grasp.q,
                wrench,
                start_sample=k,
                object_patches=grasp.contacts.object_patches,
            )
        try:
            self.compute(k, inputs, grasp, self.path)
        except (CosamError, ValueError) as error:
            self.get_logger().error(f'sample {k}: {error}', throttle_duration_sec=1.0)

    def measured_grasp(self, inputs: dict) -> MeasuredGrasp:
        """The grasp of sample k from joint states, camera frame and tactile contacts."""
        joint_state = inputs['joint_states']
        if isinstance(joint_state, JointPositions):  # read from the bytes, in the hand's order
            q = joint_state.position
        elif joint_state.name == self.joint_names and len(joint_state.position) == len(
            self.joint_names
        ):
            q = np.array(joint_state.position, dtype=float)  # the hand's order already
        else:
            index = {n: i for i, n in enumerate(joint_state.name)}
            missing = [n for n in self.joint_names if n not in index]
            if missing:
                raise InvalidInputError(f'joint states lack {missing}')
            q = np.array([joint_state.position[index[n]] for n in self.joint_names])
        if not math.isfinite(np.add.reduce(q)):
            raise InvalidInputError('joint positions are not finite')
        forces, in_contact = contact_forces(inputs['contacts'])
        if self.estimating:
            return self._estimated_grasp(inputs, q, forces, in_contact)
        if self.follows_estimate:
            estimate = inputs['estimate']
            _check_world_frame(estimate.frame_id)
            T_world_object = se3_from_position_quaternion(estimate.position, estimate.quaternion)
        else:
            pose = inputs['pose']
            _check_world_frame(pose.header.frame_id)
            T_world_object = se3_from_pose(pose.pose)
        grasp = MeasuredGrasp.from_measurements(
            self.hand,
            q,
            T_world_object,
            self.object_surface,
            forces,
            in_contact,
            previous=self._last_contacts,
        )
        self._last_contacts = grasp.contacts
        return grasp

    def _estimated_grasp(self, inputs: dict, q, forces, in_contact) -> MeasuredGrasp:
        """The grasp of sample k on the object state estimate (one estimator step a sample:
        in the composed process the grasp is shared, so only one node steps)."""
        readings = inputs['contacts']
        if not isinstance(readings, TactileReadings):
            readings = tactile_readings(readings)
        k = self._sample_of(inputs['joint_states'])
        kinematics = fingertip_kinematics(self.hand, q)
        estimate = self.tracker.step(
            k, kinematics, readings.points, readings.normals, in_contact, self._frames_for(k)
        )
        self.on_estimate(k, estimate)
        grasp = MeasuredGrasp.from_measurements(
            self.hand,
            q,
            se3_as_sent(estimate.T_world_object),  # the pose the other nodes read
            self.object_surface,
            forces,
            in_contact,
            kinematics=kinematics,
            estimate=estimate,
            previous=self._last_contacts,
        )
        self._last_contacts = grasp.contacts
        return grasp

    def stamp(self, k: int):
        return time_from_sample(k, self.period_ns)

    def compute(self, k: int, inputs: dict, grasp: MeasuredGrasp, path: DesiredPath) -> None:
        raise NotImplementedError


def _check_world_frame(frame_id: str) -> None:
    """InvalidInputError unless an object pose's frame id is the world frame."""
    if frame_id != topics.WORLD_FRAME:
        raise InvalidInputError(
            f'object pose in frame {frame_id!r}, expected {topics.WORLD_FRAME!r}'
        )


def run_node(node_class) -> None:
    """main() of a controller node (cosam_ros.main.run)."""
    run(node_class, node_class.__name__, executor='fast')
