"""The simulator node: the hand, ball and sensors of `simulation`, on ROS topics.

Publishes, at every control sample k (stamp t_k = k T0): /clock, joint states, tactile
contacts, ground truth, and the object pose at the vision rate (with optional latency and
noise). Takes joint position commands (sensor_msgs/JointState, positions by name) and holds
the last one while none arrive.

Clock modes:
- realtime: a wall-clock timer advances T0 per tick whatever the controllers do, applying the
  newest command (a command naming some joints only is merged onto the targets; of two that
  come within a sample only the newer is taken); how the commands keep up is on /diagnostics
  every `realtime_diagnostics_period` (`command_timing`: samples since the first command, those
  whose own command never came or was lost by `command_loss`, and the latency from a sample's
  publication to its command);
- lockstep: physics advances T0 only when the command stamped t_k has arrived, and takes that
  command alone (one stamped with another sample, e.g. a node's copy of an earlier one, is
  not applied), so a run is deterministic and as fast as the graph goes. While waiting, the
  state of sample k is re-published every `lockstep_republish_period` (idempotent: consumers
  key on k), so start-up order and a lost message cannot dead-lock the loop; after
  `lockstep_timeout` without a command the simulator advances holding the last command and
  says so (0: wait forever): a WARN on /diagnostics counts the samples advanced so
  ('lockstep_timeouts'; OK and 0 at start), so that a run can check its lockstep was exact.
  With `lockstep_wait_for_ground_truth` no sample (/clock, sensors, camera, ground truth) is
  published until both ground-truth topics have a matched subscriber: a test or recorder that
  is their only reader hears every sample of them.
  With `commands_need_camera` (controllers with object_pose_source camera) a sample whose
  camera frame was lost (`vision_blackout`, `vision_loss`) cannot be answered by the
  controllers: it is stepped through at once, holding the last command, as in real time;
  without it (the controllers estimate the object pose) every sample from the first
  delivered frame on waits for its command.

Faults to test with: `vision_blackout`, `vision_loss` (camera frames lost at random),
`command_loss` (joint commands lost at random: the servos keep the previous targets) and
`tactile_dropout`; the losses draw from their own seeded stream.

The object is the shared model's (`model_file`, cosam_ros.model): its shape and sizes, mass
and friction. The initial grasp is given in the object's own chart
(`initial_contact_coordinates` on the patches `initial_object_patches`), and tactile η is in
that chart. `true_object_mass` and `true_friction` make the simulated world differ from the
model the planner and controller use (model error), and the published model stays the shared
one.
Once a node with another model is heard, joint commands are ignored (the servos hold the last
targets; a lockstep run stops advancing).
"""

from collections import deque
from dataclasses import replace
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
import numpy as np
import pinocchio as pin
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from cosam_core.exceptions import CosamError
from cosam_msgs.msg import ContactArray
from cosam_msgs.srv import ResetGrasp
from cosam_ros import topics
from cosam_ros.cdr import JointPositionsReader
from cosam_ros.cdr_writers import (
    ContactArraysWriter,
    JointStateWriter,
    PoseStampedWriter,
    clock_bytes,
    sample_stamp,
)
from cosam_ros.conversions import NANOSECONDS, nanoseconds, time_from_sample
from cosam_ros.events import publisher_events, subscription_events
from cosam_ros.main import run
from cosam_ros.model import ModelAgreement, declare_model
from cosam_ros.parameters import ParameterError, ParameterSpec, declare_parameters
from cosam_ros.sync import vision_sample
from cosam_sim.command_timing import CommandTiming
from cosam_sim.diagnostics import lockstep_status, realtime_status
from cosam_sim.simulation import ContactArrays, HandSimulation, SimulationConfig

PARAMETERS = [
    ParameterSpec(
        'scene',
        'scene',
        'scene MJCF of cosam_description (without .xml)',
        choices=('scene', 'scene_obstacle'),
    ),
    ParameterSpec(
        'clock_mode',
        'lockstep',
        'realtime: paced by the wall clock; lockstep: '
        'advance when the command of the sample has arrived',
        choices=('realtime', 'lockstep'),
    ),
    ParameterSpec('control_period', 0.002, 'T0, the control sampling period [s]', 1e-4, 0.1),
    ParameterSpec(
        'timestep', 0.001, 'physics timestep [s]; T0 must be a multiple of it', 1e-5, 1e-2
    ),
    ParameterSpec(
        'lockstep_timeout',
        5.0,
        'lockstep: advance holding the last command after '
        'this long without one [s, wall]; 0 waits forever',
        0.0,
        3600.0,
    ),
    ParameterSpec(
        'lockstep_wait_for_ground_truth',
        False,
        'lockstep: publish no sample until each ground-truth topic has a matched subscriber '
        '(a test or recorder that is its only reader hears every sample of it)',
    ),
    ParameterSpec(
        'lockstep_republish_period',
        0.5,
        'lockstep: re-publish the waiting sample this often [s, wall]',
        0.01,
        60.0,
    ),
    ParameterSpec(
        'realtime_command_history',
        50,
        'realtime: samples a command may come after its own and still answer it',
        1,
        100000,
    ),
    ParameterSpec(
        'realtime_diagnostics_period',
        0.5,
        'realtime: publish the command timing on /diagnostics this often [s, wall]',
        0.01,
        60.0,
    ),
    ParameterSpec(
        'realtime_missed_share_warn',
        0.01,
        'realtime: the command timing is a WARN above this share of missed samples [-]',
        0.0,
        1.0,
    ),
    ParameterSpec('vision_rate', 500.0, 'object pose rate [Hz]; capped at 1/T0', 1.0, 10000.0),
    ParameterSpec('vision_latency', 0.0, 'object pose latency [s] (a multiple of T0)', 0.0, 1.0),
    ParameterSpec(
        'vision_blackout',
        [0.0, 0.0],
        'no camera frames from this time for this '
        'long [s, s] (sim time since sample 0; a fault to test with)',
        0.0,
        1e6,
        length=2,
    ),
    ParameterSpec(
        'vision_loss',
        0.0,
        'probability that a camera frame is lost [-] (the '
        'controller does not answer the samples that needed it)',
        0.0,
        0.5,
    ),
    ParameterSpec(
        'commands_need_camera',
        False,
        'in lockstep, a sample whose camera frame was lost gets no command and is stepped '
        'through (the controllers take the object pose from the camera alone); false: every '
        'sample after the first delivered frame waits for its command',
    ),
    ParameterSpec(
        'command_loss',
        0.0,
        'probability that a joint command is lost [-] (the servos keep the previous one)',
        0.0,
        0.5,
    ),
    ParameterSpec(
        'tactile_dropout',
        [0.0, 0.0, 0.0],
        'finger (1-3; 0: none) whose tactile '
        'sensor reads nothing from this time for this long [-, s, s] (a fault)',
        0.0,
        1e6,
        length=3,
    ),
    ParameterSpec('vision_position_noise', 0.0, 'σ of the seen object position [m]', 0.0, 0.1),
    ParameterSpec(
        'vision_orientation_noise', 0.0, 'σ of the seen object rotation [rad]', 0.0, 1.0
    ),
    ParameterSpec('tactile_force_noise', 0.0, 'σ of tactile forces, relative [-]', 0.0, 1.0),
    ParameterSpec('tactile_position_noise', 0.0, 'σ of tactile contact points [m]', 0.0, 0.01),
    ParameterSpec(
        'true_object_mass',
        0.0,
        "mass of the simulated object [kg], to simulate a model error; 0: the shared model's",
        0.0,
        100.0,
    ),
    ParameterSpec(
        'true_friction',
        0.0,
        'friction μ of the simulated object and fingertips '
        "[-], to simulate a model error; 0: the shared model's",
        0.0,
        3.0,
    ),
    ParameterSpec('lock_spin_joints', False, 'hold the distal spin joints fixed'),
    ParameterSpec('seed', 0, 'seed of every noise source', 0, 2**31 - 1),
    ParameterSpec(
        'initial_contact_coordinates',
        [
            0.0,
            2.9670597283903604,
            3.141592653589793,
            0.0,
            0.0,
            0.0,
            -0.8726646259971648,
            3.141592653589793,
            0.0,
            0.0,
            0.0,
            0.3490658503988659,
            3.141592653589793,
            0.0,
            0.0,
        ],
        'η of the initial grasp, 5 per finger: α_o in the chart of the object patch '
        'initial_object_patches names [chart units: rad, or m on a flat or cylinder patch], '
        'ψ [rad], α_f on the tip [rad] (default: the paper §5 on the ball)',
        -7.0,
        7.0,
        length=15,
    ),
    ParameterSpec(
        'initial_object_patches',
        [0, 0, 0],
        "patch of the object's surface each initial α_o is on, one per finger (also for "
        'ResetGrasp requests); indices of cosam_core.surfaces: sphere, ellipsoid 0; capsule 0 '
        'side, 1 top, 2 bottom cap; rounded box 0-5 faces +x -x +y -y +z -z, 6-17 edges, '
        '18-25 corners',
        0,
        25,
        length=3,
    ),
    ParameterSpec(
        'initial_object_position',
        [0.0, 0.0, 0.0],
        'ball centre of the initial grasp [m], world; all zero: the scene keyframe',
        -1.0,
        1.0,
        length=3,
    ),
    ParameterSpec(
        'grasp_normal_force', 1.5, 'squeeze per contact of the initial grasp [N]', 0.01, 20.0
    ),
    ParameterSpec(
        'settle_time', 0.3, 'physics run holding the initial grasp before k = 0 [s]', 0.0, 10.0
    ),
    ParameterSpec('publish_ground_truth', True, 'publish noise-free pose and contacts'),
]


START_CHECK_PERIOD = 0.01  # [s, wall] how often a held start checks for its subscribers
HOLD_REPORT_PERIOD = 5.0  # [s, wall] how often a held start says what it still waits for
LOSS_STREAM = 1  # seed stream of the message losses (the noise uses the seed alone)
# The command latencies' histogram (real time): its bin and the latency its last bin starts at.
LATENCY_RESOLUTION = 50e-6  # [s]
MAX_LATENCY = 1.0  # [s]


class SimulatorNode(Node):
    """MuJoCo hand simulator on ROS topics (see the module docstring)."""

    def __init__(self, **kwargs):
        """kwargs: rclpy Node's (a context, for a node in another process's graph)."""
        super().__init__('simulator', **kwargs)
        p = declare_parameters(self, PARAMETERS)
        self.model = declare_model(self)
        self.period_ns = int(round(p['control_period'] * 1e9))
        steps = p['control_period'] / p['timestep']
        if abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ParameterError(
                f'control_period {p["control_period"]} s is not a multiple '
                f'of timestep {p["timestep"]} s'
            )
        self.physics_steps = int(round(steps))
        self.vision_every = max(1, int(round(1.0 / (p['vision_rate'] * p['control_period']))))
        self.vision_delay = int(round(p['vision_latency'] / p['control_period']))
        finger, dropout_start, dropout_length = p['tactile_dropout']
        if finger not in (0.0, 1.0, 2.0, 3.0):
            raise ParameterError(f'tactile_dropout finger {finger} is not 0, 1, 2 or 3')
        self.dropout_finger = int(finger)
        self.dropout = (
            int(round(dropout_start / p['control_period'])),
            int(round((dropout_start + dropout_length) / p['control_period'])),
        )
        blackout_start, blackout_length = p['vision_blackout']
        self.blackout = (
            int(round(blackout_start / p['control_period'])),
            int(round((blackout_start + blackout_length) / p['control_period'])),
        )
        self.vision_loss = p['vision_loss']
        self.commands_need_camera = p['commands_need_camera']
        self.command_loss = p['command_loss']
        # Losses draw from their own stream: the sensor noise is the same with or without.
        self._loss_rng = np.random.default_rng([p['seed'], LOSS_STREAM])
        self._lost_frames = set()  # capture samples of the lost camera frames
        self._frames_decided = -1  # newest capture sample whose loss was drawn
        self._command_decided = -1  # newest sample whose command loss was drawn
        self.lost_commands = 0
        self.skipped_samples = 0
        self.lockstep = p['clock_mode'] == 'lockstep'
        self.lockstep_timeout = p['lockstep_timeout']
        self.publish_ground_truth = p['publish_ground_truth']
        if self.lockstep and p['lockstep_wait_for_ground_truth'] and not self.publish_ground_truth:
            raise ParameterError(
                'lockstep_wait_for_ground_truth needs publish_ground_truth: the start would '
                'wait for subscribers of topics that are never published'
            )
        self.reset_defaults = p
        shared = self.model.object
        config = SimulationConfig(
            scene=p['scene'],
            timestep=p['timestep'],
            # The model's object, with the simulated mass and friction (model error).
            object=replace(
                shared,
                mass=p['true_object_mass'] or shared.mass,
                friction=p['true_friction'] or shared.friction,
            ),
            lock_spin_joints=p['lock_spin_joints'],
            seed=p['seed'],
            vision_position_noise=p['vision_position_noise'],
            vision_orientation_noise=p['vision_orientation_noise'],
            tactile_force_noise=p['tactile_force_noise'],
            tactile_position_noise=p['tactile_position_noise'],
        )
        self.sim = HandSimulation(config)
        self.model_agreement = ModelAgreement(self, self.model)
        self._joint_index = {n: i for i, n in enumerate(self.sim.joint_names)}
        # Every per-sample message is written as its CDR bytes (cosam_ros.conversions).
        self._contacts_writer = ContactArraysWriter(topics.WORLD_FRAME)
        self._joint_writer = JointStateWriter(self.sim.joint_names, topics.WORLD_FRAME)
        self._pose_writer = PoseStampedWriter(topics.WORLD_FRAME)
        try:
            self._reset_to_default_grasp()
        except CosamError as error:
            raise ParameterError(
                f'initial grasp of the {shared.shape} refused (initial_contact_coordinates, '
                f'initial_object_patches, initial_object_position): {error}'
            ) from None

        self.sample = 0
        self._last_command_wall = time.monotonic()
        self._vision_queue = deque()
        sensor = topics.SENSOR_QOS
        self.clock_pub = self._sample_publisher(Clock, topics.CLOCK, topics.CLOCK_QOS)
        self.joint_pub = self._sample_publisher(JointState, topics.JOINT_STATES, sensor)
        self.contacts_pub = self._sample_publisher(ContactArray, topics.CONTACTS, sensor)
        self._last_vision = None
        self.pose_pub = self._sample_publisher(PoseStamped, topics.OBJECT_POSE, sensor)
        self.truth_pose_pub = self._sample_publisher(
            PoseStamped, topics.GROUND_TRUTH_OBJECT_POSE, sensor
        )
        self.truth_contacts_pub = self._sample_publisher(
            ContactArray, topics.GROUND_TRUTH_CONTACTS, sensor
        )
        # Commands come as CDR bytes: those of the simulator's joints in its order (the
        # controller's) are read straight from them, any other is deserialised.
        self._command_reader = JointPositionsReader(self.sim.joint_names)
        self.create_subscription(
            JointState,
            topics.JOINT_COMMANDS,
            self._on_command_data,
            topics.NEWEST_INPUT_QOS,
            event_callbacks=subscription_events(self, topics.JOINT_COMMANDS),
            raw=True,
        )
        self.create_service(ResetGrasp, topics.RESET_GRASP, self._on_reset)
        self.diagnostics_pub = self.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS, topics.LATCHED_QOS
        )
        if self.lockstep:
            self.lockstep_timeouts = 0  # samples advanced without their command
            self._publish_lockstep_diagnostics()
            self.create_timer(p['lockstep_republish_period'], self._on_lockstep_wait)
        else:
            self.command_timing = CommandTiming(
                p['realtime_command_history'], LATENCY_RESOLUTION, MAX_LATENCY
            )
            self.missed_share_warn = p['realtime_missed_share_warn']
            self.create_timer(p['realtime_diagnostics_period'], self._publish_realtime_diagnostics)
            self.create_timer(p['control_period'], self._on_realtime_tick)
        self.started = False
        if self.lockstep and p['lockstep_wait_for_ground_truth']:
            self._start_timer = self.create_timer(START_CHECK_PERIOD, self._start_when_subscribed)
        else:
            self._start()
        self.get_logger().info(
            f'simulating {p["scene"]} in {p["clock_mode"]} mode, T0 = {p["control_period"]} s '
            f'({self.physics_steps} physics steps), vision every {self.vision_every} samples'
        )

    # -- stepping ------------------------------------------------------------------------

    def _start(self) -> None:
        """Publish sample 0; the loop runs from here."""
        self.started = True
        self._last_command_wall = time.monotonic()
        self._publish_state()
        if self.lockstep and self._frame_lost_for(self.sample):
            self._advance()  # no command can answer sample 0 (vision latency, a blackout)

    def unsubscribed_ground_truth(self) -> list:
        """The ground-truth topics no subscriber has matched yet (DDS matches each endpoint on
        its own, seconds apart on a loaded machine)."""
        return [
            pub.topic_name
            for pub in (self.truth_pose_pub, self.truth_contacts_pub)
            if pub.get_subscription_count() == 0
        ]

    def _start_when_subscribed(self) -> None:
        """`lockstep_wait_for_ground_truth`: start once both ground-truth publishers have
        matched a subscriber."""
        unmatched = self.unsubscribed_ground_truth()
        if unmatched:
            self.get_logger().info(
                f'holding sample 0: no subscriber yet on {", ".join(unmatched)}',
                throttle_duration_sec=HOLD_REPORT_PERIOD,
            )
            return
        self.destroy_timer(self._start_timer)
        self.get_logger().info('ground truth subscribed: starting at sample 0')
        self._start()

    def _sample_publisher(self, msg_type: type, topic: str, qos_profile):
        """A publisher of a per-sample topic (one QoS event handler, cosam_ros.events)."""
        return self.create_publisher(
            msg_type, topic, qos_profile, event_callbacks=publisher_events(self, topic)
        )

    def _on_command_data(self, data: bytes) -> None:
        """A serialised joint command (see `_on_command`)."""
        read = self._command_reader.read(data)
        if read is None or self.model_agreement.mismatch or not np.isfinite(read[2]).all():
            self._on_command(deserialize_message(data, JointState))
            return
        sec, nanosec, targets = read
        self._command(sec * NANOSECONDS + nanosec, targets)

    def _on_command(self, msg: JointState) -> None:
        if self.model_agreement.mismatch:
            # A controller with another model: its commands are not taken (the servos hold
            # the last targets) and a lockstep run does not advance.
            self.get_logger().error(
                f'joint command ignored: {self.model_agreement.mismatch}',
                throttle_duration_sec=5.0,
            )
            return
        try:
            targets = self._targets_from_command(msg)
        except ValueError as error:
            self.get_logger().warn(f'joint command rejected: {error}', throttle_duration_sec=1.0)
            return
        self._command(nanoseconds(msg.header.stamp), targets)

    def _command(self, stamp_ns: int, targets: np.ndarray) -> None:
        """Take the joint targets [rad] (the simulator's order) of a command stamped
        `stamp_ns`; in lockstep, the command of the current sample advances it."""
        k = stamp_ns // self.period_ns
        current = self.started and k == self.sample and stamp_ns % self.period_ns == 0
        if self.lockstep and not current:
            # A copy of an older sample's command (a node sends its outputs again when the
            # sample it waits for is re-sent) or one ahead of us: not the step we wait for.
            return
        if not self._command_lost(k):
            if not self.lockstep and stamp_ns % self.period_ns == 0:
                self.command_timing.command(k, time.monotonic())
            self.sim.set_joint_targets(targets)
        if self.lockstep:
            self._advance()

    def _command_lost(self, k: int) -> bool:
        """Draw, once per command sample k, whether it is lost (the `command_loss` fault); a
        re-sent command of a sample already drawn for is not lost again."""
        if self.command_loss <= 0.0 or k <= self._command_decided:
            return False
        self._command_decided = k
        lost = bool(self._loss_rng.random() < self.command_loss)
        self.lost_commands += lost
        return lost

    def _targets_from_command(self, msg: JointState) -> np.ndarray:
        if len(msg.name) != len(msg.position):
            raise ValueError(f'{len(msg.name)} names but {len(msg.position)} positions')
        if msg.name == self.sim.joint_names:
            # Every joint in the simulator's order (the controller's commands): one array.
            targets = np.array(msg.position, dtype=float)
            if np.isfinite(targets).all():
                return targets
        targets = self.sim.targets.copy()
        for name, position in zip(msg.name, msg.position, strict=True):
            if name not in self._joint_index:
                raise ValueError(f'unknown joint {name!r}')
            if not np.isfinite(position):
                raise ValueError(f'joint {name!r} position {position} is not finite')
            targets[self._joint_index[name]] = position
        return targets

    def _advance(self) -> None:
        """Step to the next sample and publish it. In lockstep, samples that no command can
        answer (their camera frame was lost) are stepped through at once, holding the last
        command, as a real-time loop would."""
        while self.context.ok():
            self.sim.step(self.physics_steps)
            self.sample += 1
            self._last_command_wall = time.monotonic()
            self._publish_state()
            if not (self.lockstep and self._frame_lost_for(self.sample)):
                return
            self.skipped_samples += 1
            self.get_logger().info(
                f'sample {self.sample}: its camera frame was lost, no command expected; '
                f'holding the last command ({self.skipped_samples} samples so far)',
                throttle_duration_sec=5.0,
            )

    def _frame_lost_for(self, k: int) -> bool:
        """True if sample `k` has no camera frame to be answered with: none was delivered yet
        (k < the vision latency), or, with `commands_need_camera`, its frame was lost
        (blackout or loss)."""
        frame = vision_sample(k, self.vision_every, self.vision_delay)
        return frame < 0 or (self.commands_need_camera and frame in self._lost_frames)

    def _on_realtime_tick(self) -> None:
        self._advance()

    def _on_lockstep_wait(self) -> None:
        if not self.started:
            return
        waited = time.monotonic() - self._last_command_wall
        if self.lockstep_timeout > 0.0 and waited > self.lockstep_timeout:
            self.get_logger().warn(
                f'no command for sample {self.sample} in {waited:.1f} s: advancing, holding '
                'the last command',
                throttle_duration_sec=5.0,
            )
            self.lockstep_timeouts += 1
            self._publish_lockstep_diagnostics()
            self._advance()
        else:
            self._publish_state(republish=True)

    def _publish_lockstep_diagnostics(self) -> None:
        """The lockstep's status (cosam_sim.diagnostics): the samples advanced after
        `lockstep_timeout` without a command so far."""
        self._publish_diagnostic(lockstep_status(self.lockstep_timeouts, self.get_name()))

    def _publish_realtime_diagnostics(self) -> None:
        """The real-time loop's status (cosam_sim.diagnostics): how its commands keep up."""
        self._publish_diagnostic(
            realtime_status(self.command_timing.report(), self.missed_share_warn, self.get_name())
        )

    def _publish_diagnostic(self, status: DiagnosticStatus) -> None:
        """`status` on /diagnostics, stamped with the current sample."""
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = time_from_sample(self.sample, self.period_ns)
        self.diagnostics_pub.publish(msg)

    # -- publishing ----------------------------------------------------------------------

    def _publish_state(self, republish: bool = False) -> None:
        """Publish the state of the current sample (again, when `republish`). /clock first: a
        recorder that logs in simulated time (`cosam record --use-sim-time`) then logs the
        sample's messages at its time."""
        if not (republish or self.lockstep):
            self.command_timing.published(self.sample, time.monotonic())
        sec, nanosec = sample_stamp(self.sample, self.period_ns)
        self.clock_pub.publish(clock_bytes(sec, nanosec))
        q, v, tau = self.sim.joint_state()
        self.joint_pub.publish(self._joint_writer.serialize(sec, nanosec, q, v, tau))
        stamp = (sec, nanosec)
        readings, truth = self.sim.contact_arrays()
        self.contacts_pub.publish(self._contact_array(self._tactile(readings), stamp))
        if republish:
            if self._last_vision is not None:
                self.pose_pub.publish(self._last_vision)
        else:
            self._publish_vision(stamp)
        # Ground-truth messages are for recorders and tests: made only while subscribed.
        if self.publish_ground_truth and self.truth_pose_pub.get_subscription_count() > 0:
            position, quat = self.sim.object_pose(noisy=False)
            self.truth_pose_pub.publish(self._pose_writer.serialize(_se3(position, quat), *stamp))
        if self.publish_ground_truth and self.truth_contacts_pub.get_subscription_count() > 0:
            self.truth_contacts_pub.publish(self._contact_array(truth, stamp))

    def _publish_vision(self, stamp: tuple) -> None:
        if self.sample % self.vision_every == 0 and self._frames_decided < self.sample:
            self._frames_decided = self.sample
            if self._frame_is_lost():
                self._lost_frames.add(self.sample)
            self._lost_frames = {
                c
                for c in self._lost_frames
                if c >= self.sample - self.vision_delay - self.vision_every
            }
        if (
            self.sample % self.vision_every == 0
            and self.sample not in self._lost_frames
            and (not self._vision_queue or self._vision_queue[-1][0] != self.sample)
        ):
            position, quat = self.sim.object_pose(noisy=True)
            self._vision_queue.append(
                (self.sample, self._pose_writer.serialize(_se3(position, quat), *stamp))
            )
        # A pose is published `vision_delay` samples after it was seen, stamped when seen.
        while self._vision_queue and self._vision_queue[0][0] + self.vision_delay <= self.sample:
            self._last_vision = self._vision_queue.popleft()[1]
            self.pose_pub.publish(self._last_vision)

    def _frame_is_lost(self) -> bool:
        """Whether the frame captured now is lost: the blackout, or the `vision_loss` draw."""
        if self.blackout[0] <= self.sample < self.blackout[1]:
            return True
        return self.vision_loss > 0.0 and bool(self._loss_rng.random() < self.vision_loss)

    def _tactile(self, contacts: ContactArrays) -> ContactArrays:
        """The tactile sensors' readings, with the configured sensor dropout applied (in
        place: the readings' own arrays)."""
        if self.dropout_finger and self.dropout[0] <= self.sample < self.dropout[1]:
            lost = self.dropout_finger - 1
            contacts.in_contact[lost] = False
            contacts.force_contact[lost] = 0.0
            contacts.friction_use[lost] = 0.0
        return contacts

    def _contact_array(self, contacts: ContactArrays, stamp: tuple):
        """The ContactArray of `contacts` at the current sample stamped (sec, nanosec), as its
        CDR bytes (cosam_ros.cdr_writers.ContactArraysWriter; a message if the writer
        cannot)."""
        return self._contacts_writer.serialize(contacts, self.sample, *stamp)

    # -- reset ---------------------------------------------------------------------------

    def _reset_to_default_grasp(self) -> None:
        p = self.reset_defaults
        center = np.array(p['initial_object_position'])
        self.sim.reset_grasp(
            np.array(p['initial_contact_coordinates']).reshape(3, 5),
            None if not np.any(center) else center,
            normal_force=p['grasp_normal_force'],
            settle_time=p['settle_time'],
            object_patches=np.array(p['initial_object_patches']),
        )

    def _on_reset(self, request: ResetGrasp.Request, response: ResetGrasp.Response):
        p = self.reset_defaults
        eta = (
            np.array(request.contact_coordinates)
            if len(request.contact_coordinates)
            else np.array(p['initial_contact_coordinates'])
        )
        center = None
        if not request.use_default_position:
            pos = request.object_position
            center = np.array([pos.x, pos.y, pos.z])
        elif np.any(p['initial_object_position']):
            center = np.array(p['initial_object_position'])
        try:
            if eta.size != 15:
                raise ValueError(f'need 15 contact coordinates (5 per finger), got {eta.size}')
            patches = (
                np.array(request.object_patches, dtype=int)
                if len(request.object_patches)
                else np.array(p['initial_object_patches'])
            )
            if patches.size != 3:
                raise ValueError(f'need 3 object patches (one per finger), got {patches.size}')
            targets = self.sim.reset_grasp(
                eta.reshape(3, 5),
                center,
                normal_force=p['grasp_normal_force'],
                settle_time=p['settle_time'],
                object_patches=patches,
            )
        except (CosamError, ValueError) as error:
            response.success = False
            response.message = str(error)
            self.get_logger().warn(f'reset rejected: {error}')
            self._reset_to_default_grasp()
            return response
        response.success = True
        response.message = 'grasp placed'
        response.joint_positions = targets.tolist()
        if self.started:
            self._publish_state()
        return response


def _se3(position: np.ndarray, quat_xyzw: np.ndarray) -> pin.SE3:
    rotation = pin.Quaternion(
        quat_xyzw[3], quat_xyzw[0], quat_xyzw[1], quat_xyzw[2]
    ).toRotationMatrix()
    return pin.SE3(rotation, position)


def main(args=None):
    run(SimulatorNode, 'simulator', args, executor='fast')


if __name__ == '__main__':
    main()
