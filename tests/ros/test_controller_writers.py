"""The controller's message writers (cosam_ros.cdr_writers, pure logic on CDR bytes): the joint
command, the object twist and the pose estimate it writes deserialise to the messages rclpy would
build, for frame ids and names of every length modulo the CDR alignments."""

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseWithCovarianceStamped, TwistStamped
import numpy as np
import pinocchio as pin
import pytest
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from cosam_ros.cdr_writers import JointStateWriter, PoseWithCovarianceWriter, TwistStampedWriter
from cosam_ros.conversions import pose_with_covariance

FRAME_IDS = ('', 'w', 'wo', 'wor', 'world', 'a_longer_frame')
NAMES = ['finger1_abduction', 'b', 'cc', 'ddd', 'eeee']


@pytest.mark.parametrize('frame_id', FRAME_IDS)
@pytest.mark.parametrize('count', [0, 1, 2, 5])
def test_joint_commands_have_positions_alone(frame_id: str, count: int) -> None:
    rng = np.random.default_rng(count)
    writer = JointStateWriter(NAMES[:count], frame_id, positions_only=True)
    for k in range(3):
        position = rng.standard_normal(count)
        data = writer.serialize(k, 7 * k, position)
        assert isinstance(data, bytes) and writer.exact
        got = deserialize_message(data, JointState)
        assert got == writer.message(k, 7 * k, position)
        assert list(got.position) == position.tolist() and not got.velocity and not got.effort


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_twists_are_twist_stampeds(frame_id: str) -> None:
    rng = np.random.default_rng(1)
    writer = TwistStampedWriter(frame_id)
    for k in range(3):
        twist = rng.standard_normal(6)
        data = writer.serialize(twist, k, 13 * k)
        assert isinstance(data, bytes) and writer.exact
        got = deserialize_message(data, TwistStamped)
        assert got == writer.message(twist, k, 13 * k)
        t = got.twist
        assert [t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z] == (
            twist.tolist()
        )
        assert got.header.frame_id == frame_id


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_pose_estimates_are_rclpys(frame_id: str) -> None:
    writer = PoseWithCovarianceWriter(frame_id)
    rng = np.random.default_rng(2)
    pin.seed(4)
    for k in range(3):
        T = pin.SE3.Random()
        A = rng.standard_normal((6, 6))
        covariance = A @ A.T
        data = writer.serialize(T, covariance, k, 17 * k)
        assert isinstance(data, bytes) and writer.exact
        expected = pose_with_covariance(T, covariance, Time(sec=k, nanosec=17 * k), frame_id)
        assert deserialize_message(data, PoseWithCovarianceStamped) == expected


def test_a_writer_whose_bytes_differ_from_rclpys_sends_messages(monkeypatch) -> None:
    writer = TwistStampedWriter('ball')
    monkeypatch.setattr(writer, 'message', lambda twist, sec, nanosec: TwistStamped())
    first = writer.serialize(np.ones(6), 1, 2)
    assert not writer.exact and isinstance(first, TwistStamped)
    assert isinstance(writer.serialize(np.ones(6), 2, 2), TwistStamped)
