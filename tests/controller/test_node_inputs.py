"""One controller node in this process (tier 2): bad measurements are refused by name, the
sample is not answered, and the node carries on (the node on the camera pose alone,
object_pose_source camera, on the object state estimate, and on the estimate another node
publishes); a node with the egg as the
model's object measures its grasp on the egg's surface; after falling behind, the node that
chooses the sample takes the newest sensors and its followers keep the last five."""

import math

from geometry_msgs.msg import PoseStamped, TwistStamped
import numpy as np
import pinocchio as pin
import pytest
import rclpy
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from cosam_controller.contact_motion_generator import ContactMotionGeneratorNode
from cosam_controller.messages import contact_rates_of
from cosam_controller.object_motion_generator import ObjectMotionGeneratorNode
from cosam_core.exceptions import InvalidInputError
from cosam_core.model import dump_model
from cosam_msgs.msg import Contact, ContactArray, GraspConfiguration, GraspPath
from cosam_ros import topics
from cosam_ros.cdr import StampedPose
from cosam_ros.conversions import pose_values, se3_as_sent
from cosam_sim.simulation import HandSimulation, SimulationConfig
from graphutil import JOINTS
import models
from rosutil import wait_for

pytestmark = pytest.mark.ros


CAMERA_ONLY = ['--ros-args', '-p', 'object_pose_source:=camera']


@pytest.fixture
def node():
    rclpy.init(args=CAMERA_ONLY)
    created = ObjectMotionGeneratorNode()
    published = []
    created.publisher.publish = published.append  # what the node would send
    created.published = published
    yield created
    created.destroy_node()
    rclpy.try_shutdown()


def inputs(**changes) -> dict:
    """Inputs of one sample; `changes` replace fields of them."""
    joints = JointState(name=list(JOINTS), position=[0.0] * 12)
    pose = PoseStamped()
    pose.header.frame_id = 'world'
    pose.pose.position.z = 0.09
    pose.pose.orientation.w = 1.0
    contacts = ContactArray(contacts=[Contact(finger=i, in_contact=True) for i in (1, 2, 3)])
    values = {'joint_states': joints, 'pose': pose, 'contacts': contacts}
    for key, change in changes.items():
        change(values[key])
    return values


def _drop_joint(msg: JointState) -> None:
    msg.name, msg.position = msg.name[1:], msg.position[1:]


def _nan_joint(msg: JointState) -> None:
    msg.position[3] = float('nan')


def _camera_frame(msg: PoseStamped) -> None:
    msg.header.frame_id = 'camera'


def _zero_quaternion(msg: PoseStamped) -> None:
    msg.pose.orientation.w = 0.0


def _nan_position(msg: PoseStamped) -> None:
    msg.pose.position.x = float('inf')


@pytest.mark.parametrize(
    'changes, message',
    [
        ({'joint_states': _drop_joint}, 'joint states lack'),
        ({'joint_states': _nan_joint}, 'not finite'),
        ({'pose': _camera_frame}, "frame 'camera'"),
        ({'pose': _zero_quaternion}, 'quaternion'),
        ({'pose': _nan_position}, 'position is not finite'),
    ],
)
def test_a_bad_measurement_is_refused_by_name_and_not_answered(node, changes, message):
    bad = inputs(**changes)
    with pytest.raises(InvalidInputError, match=message):
        node.measured_grasp(bad)
    node._on_sensors(7, bad)  # the node's own path for sample 7: logged, not raised
    assert node.published == []
    assert node.path is None  # no hold path was made from the bad measurement


def test_a_good_measurement_is_answered_once(node):
    """The same path with valid inputs publishes the sample's twist: the refusals above are
    the measurement's doing."""
    node._on_sensors(7, inputs())
    assert len(node.published) == 1
    twist = deserialize_message(node.published[0], TwistStamped)  # written as CDR bytes
    assert twist.header.frame_id == 'ball' and twist.header.stamp.nanosec == 7 * 2_000_000
    assert node.path is not None  # holding where it first saw the object


def test_the_outputs_of_a_sample_are_sent_again_when_its_tick_comes_again(node):
    """In lockstep the simulator re-sends the sample it waits for: the node sends the twist of
    that sample again, the same bytes (for a node that came up or matched after the first
    copy), and computes nothing; a re-sent older sample sends nothing."""
    node._on_sensors(7, inputs())
    node.sensors.last_done = 7  # (as the synchroniser that called _on_sensors(7) left it)
    node.sensors.add('joint_states', 7, inputs()['joint_states'])
    assert len(node.published) == 2 and node.published[1] == node.published[0]
    node._on_sensors(8, inputs())
    node.sensors.last_done = 8
    node.sensors.add('joint_states', 7, inputs()['joint_states'])
    assert len(node.published) == 3
    twist = deserialize_message(node.published[2], TwistStamped)
    assert twist.header.stamp.nanosec == 8 * 2_000_000
    # Sample 9 not answered (a bad measurement): its re-sent tick sends nothing, not 8's twist.
    node._on_sensors(9, inputs(joint_states=_nan_joint))
    node.sensors.last_done = 9
    node.sensors.add('joint_states', 9, inputs()['joint_states'])
    assert len(node.published) == 3


def test_a_node_that_stopped_answering_on_a_model_mismatch_sends_nothing_again(node):
    node._on_sensors(7, inputs())
    node.sensors.last_done = 7
    node.model_agreement.mismatch = 'model mismatch: /planner has object.radius 0.03'
    node.sensors.add('joint_states', 7, inputs()['joint_states'])
    assert len(node.published) == 1


def test_a_path_naming_a_patch_the_object_has_not_is_rejected(node):
    """A GraspPath whose configuration names object patch 5 of the ball (it has one) is
    rejected in one line and not followed; the same path on patch 0 is."""
    configuration = GraspConfiguration(
        contact_coordinates=[0.0] * 15, joint_positions=[0.0] * 12, object_patches=[0, 5, 0]
    )
    configuration.object_pose.orientation.w = 1.0
    path = GraspPath(
        path_id=3, sample_period=0.002, joint_names=list(JOINTS), configurations=[configuration]
    )
    node._on_path(path)
    assert node.path is None
    configuration.object_patches = [0, 0, 0]
    node._on_path(path)
    assert node.path is not None and node.path.path_id == 3


def frame(z: float, k: int) -> PoseStamped:
    """A camera frame of sample k (T0 = 2 ms) with the ball at height z [m]."""
    msg = PoseStamped()
    msg.header.frame_id = 'world'
    msg.header.stamp.nanosec = 2_000_000 * k
    msg.pose.position.z = z
    msg.pose.orientation.w = 1.0
    return msg


def test_the_camera_pose_filter_smooths_frames_and_ignores_resent_ones():
    tau = 0.02
    rclpy.init(args=[*CAMERA_ONLY, '-p', f'vision_filter_time_constant:={tau}'])
    node = ObjectMotionGeneratorNode()
    try:
        node._on_pose(frame(0.09, 1))
        node._on_pose(frame(0.10, 2))
        node._on_pose(frame(0.50, 2))  # a re-sent sample 2 (other values): no effect
        stored = node.sensors.store['pose']
        a = 1.0 - math.exp(-0.002 / tau)
        assert stored[1].pose.position.z == pytest.approx(0.09)
        assert stored[2].pose.position.z == pytest.approx(0.09 + a * 0.01)
        assert stored[2].header.frame_id == 'world'
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def test_the_estimating_node_keeps_good_camera_frames_and_refuses_bad_ones_by_name():
    """object_pose_source estimate: a camera frame is kept for the estimator under its capture
    sample; one in another frame or with a zero quaternion is refused with one line; no
    sample waits for a frame (the synchronizer has no pose input)."""
    rclpy.init()
    node = ObjectMotionGeneratorNode()
    try:
        assert node.estimating and 'pose' not in node.sensors.store
        node._on_pose(frame(0.09, 3))
        bad = frame(0.09, 4)
        bad.header.frame_id = 'camera'
        node._on_pose(bad)
        zero = frame(0.09, 5)
        zero.pose.orientation.w = 0.0
        node._on_pose(zero)
        assert list(node._frames) == [3]
        assert node._frames[3].translation[2] == pytest.approx(0.09)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def test_the_other_nodes_take_the_pose_of_the_estimate_and_refuse_a_bad_one_by_name():
    """object_pose_source estimate in separate processes: object_motion_generator runs the
    estimator; contact_motion_generator runs none and takes the pose of sample k from
    /object/pose_estimate (an input of k, no camera frame), computing on the pose the message
    carries exactly as the estimating node computes on its estimate (se3_as_sent); an
    estimate in another frame is refused with one line and the sample not answered."""
    rclpy.init()
    estimating = ObjectMotionGeneratorNode()
    node = ContactMotionGeneratorNode()
    try:
        assert estimating.estimating and not estimating.follows_estimate
        assert node.follows_estimate and not node.estimating
        assert not hasattr(node, 'tracker')
        assert 'estimate' in node.sensors.store and 'pose' not in node.sensors.store
        subscribed = {s.topic_name for s in node.subscriptions}
        assert '/object/pose_estimate' in subscribed and '/object/pose' not in subscribed
        T = pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.2, 1.1), np.array([0.01, -0.02, 0.09]))
        values = pose_values(T)
        estimate = StampedPose(7 * 2_000_000, 'world', values[0:3], values[3:7])
        sample = inputs()
        del sample['pose']
        measured = node.measured_grasp({**sample, 'estimate': estimate})
        expected = se3_as_sent(T)
        assert np.array_equal(measured.T_world_object.homogeneous, expected.homogeneous)
        assert np.allclose(expected.homogeneous, T.homogeneous, atol=1e-15)
        published = []
        node.publisher.publish = published.append
        wrong = StampedPose(estimate.stamp_ns, 'camera', estimate.position, estimate.quaternion)
        with pytest.raises(InvalidInputError, match="frame 'camera'"):
            node.measured_grasp({**sample, 'estimate': wrong})
        node._on_sensors(7, {**sample, 'estimate': wrong})
        assert published == [] and node.path is None
    finally:
        node.destroy_node()
        estimating.destroy_node()
        rclpy.try_shutdown()


def test_the_contact_motion_generator_node_rolls_contacts_on_an_egg(tmp_path):
    """With the egg as the model's object (model_file), the node measures the simulated egg
    grasp on the egg's surface (α_o in its chart, within 1e-3 rad of the tactile one) and answers
    the sample: zero rates, the hold path keeping the contacts it measured."""

    values, eta, patches = models.SHAPE_GRASPS['egg']
    model = models.MODEL.with_overrides({'object': values})
    sim = HandSimulation(SimulationConfig(object=model.object))
    sim.reset_grasp(eta, object_patches=patches)
    path = dump_model(model, tmp_path / 'egg.yaml')
    rclpy.init(args=[*CAMERA_ONLY, '-p', f'model_file:={path}'])
    node = ContactMotionGeneratorNode()
    try:
        published = []
        node.publisher.publish = published.append
        q, _, _ = sim.joint_state()
        position, quat = sim.object_pose(noisy=False)

        def grasp(values: dict) -> None:
            values['joint_states'].position = q.tolist()
            pose = values['pose'].pose
            pose.position.x, pose.position.y, pose.position.z = position.tolist()
            o = pose.orientation
            o.x, o.y, o.z, o.w = quat.tolist()

        sample = inputs()
        grasp(sample)
        measured = node.measured_grasp(sample)
        tactile = np.array([c.contact_coordinates for c in sim.contacts(noisy=False)])
        np.testing.assert_allclose(measured.eta[:, 0:2], tactile[:, 0:2], atol=1e-3)
        node._on_sensors(7, sample)
        assert len(published) == 1
        # The hold path is the grasp measured at this sample: no contact motion.
        np.testing.assert_allclose(contact_rates_of(published[0]), 0.0, atol=1e-12)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def test_the_node_choosing_the_sample_takes_the_newest_sensors_its_followers_the_last_five():
    """A node that fell behind (five samples came while it computed): the one that chooses
    which sample is computed (object_motion_generator, stepping the estimator) takes only the
    newest joint states and contacts (NEWEST_INPUT_QOS) and computes sample 5, not the oldest
    of a backlog, but keeps every camera frame for the estimator (in lockstep the frame of k
    may be taken after k + 1 is out); one that follows the estimate (contact_motion_generator)
    still has samples 1 to 5, so the sensors of the sample the estimate names are there
    (INPUT_QOS)."""
    rclpy.init()
    head = ObjectMotionGeneratorNode()
    follower = ContactMotionGeneratorNode()
    peer = rclpy.create_node('sensor_peer')
    taken = {head: [], follower: []}
    computed = []
    for node in (head, follower):

        def recording(name, sample, msg, node=node, add=node.sensors.add):
            taken[node].append((name, sample))
            add(name, sample, msg)

        node.sensors.add = recording
    head.sensors.callback = lambda k, inputs: computed.append(k)
    try:
        joints = peer.create_publisher(JointState, topics.JOINT_STATES, topics.SENSOR_QOS)
        contacts = peer.create_publisher(ContactArray, topics.CONTACTS, topics.SENSOR_QOS)
        camera = peer.create_publisher(PoseStamped, topics.OBJECT_POSE, topics.SENSOR_QOS)
        assert wait_for(
            lambda: (
                joints.get_subscription_count() == 2 == contacts.get_subscription_count()
                and camera.get_subscription_count() == 1
            ),
            timeout=30.0,
        )
        for k in range(1, 6):
            state = JointState(name=list(JOINTS), position=[0.0] * 12)
            state.header.stamp.nanosec = 2_000_000 * k
            touch = ContactArray(contacts=[Contact(finger=i, in_contact=True) for i in (1, 2, 3)])
            touch.header.stamp.nanosec = 2_000_000 * k
            joints.publish(state)
            contacts.publish(touch)
            camera.publish(frame(0.09, k))
        for publisher in (joints, contacts, camera):
            assert publisher.wait_for_all_acked(Duration(seconds=30.0))
        executor = SingleThreadedExecutor()
        for node in (head, follower):
            executor.add_node(node)
        for _ in range(40):  # far more than the messages there are
            executor.spin_once(timeout_sec=0.05)
        assert sorted(taken[head]) == [('contacts', 5), ('joint_states', 5)]
        assert computed == [5]
        assert sorted(head._frames) == [1, 2, 3, 4, 5]
        for name in ('contacts', 'joint_states'):
            assert [k for n, k in taken[follower] if n == name] == [1, 2, 3, 4, 5]
    finally:
        peer.destroy_node()
        follower.destroy_node()
        head.destroy_node()
        rclpy.try_shutdown()
