"""The simulator's message writers and command reader (cosam_ros.cdr_writers, cosam_ros.cdr;
pure logic on CDR bytes): what they write deserialises to the message rclpy would build, for
frame ids and names of every length modulo the CDR alignments; the reader gives the stamp and
positions of the commands it knows and leaves every other one to rclpy."""

from types import SimpleNamespace

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
import numpy as np
import pinocchio as pin
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from cosam_msgs.msg import ContactArray
from cosam_ros.cdr import JointPositionsReader
from cosam_ros.cdr_writers import (
    ContactArraysWriter,
    JointStateWriter,
    PoseStampedWriter,
    clock_bytes,
    sample_stamp,
)
from cosam_ros.conversions import pose_stamped, time_from_sample

FRAME_IDS = ('', 'w', 'wo', 'wor', 'world', 'a_longer_frame')
NAMES = ['finger1_abduction', 'b', 'cc', 'ddd', 'eeee']


def test_a_clock_and_a_stamp_are_rclpys() -> None:
    for sample in (0, 1, 499, 500, 123_456_789):
        sec, nanosec = sample_stamp(sample, 2_000_000)
        assert Time(sec=sec, nanosec=nanosec) == time_from_sample(sample, 2_000_000)
        clock = deserialize_message(clock_bytes(sec, nanosec), Clock)
        assert clock == Clock(clock=time_from_sample(sample, 2_000_000))


@pytest.mark.parametrize('frame_id', FRAME_IDS)
@pytest.mark.parametrize('count', [0, 1, 2, 5])
def test_joint_states_are_rclpys(frame_id: str, count: int) -> None:
    rng = np.random.default_rng(count)
    writer = JointStateWriter(NAMES[:count], frame_id)
    for k in range(3):
        values = rng.standard_normal((3, count))
        data = writer.serialize(k, 7 * k, *values)
        assert isinstance(data, bytes) and writer.exact
        assert deserialize_message(data, JointState) == writer.message(k, 7 * k, *values)


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_poses_are_pose_stampeds(frame_id: str) -> None:
    writer = PoseStampedWriter(frame_id)
    pin.seed(3)
    for k in range(3):
        T = pin.SE3.Random()
        data = writer.serialize(T, k, 11 * k)
        assert isinstance(data, bytes) and writer.exact
        expected = pose_stamped(T, Time(sec=k, nanosec=11 * k), frame_id)
        assert deserialize_message(data, PoseStamped) == expected


def _contacts(rng, count: int) -> SimpleNamespace:
    """Contacts as arrays (the fields of cosam_sim's ContactArrays), random."""
    return SimpleNamespace(
        in_contact=rng.random(count) < 0.5,
        point_world=rng.standard_normal((count, 3)),
        normal_world=rng.standard_normal((count, 3)),
        point_fingertip=rng.standard_normal((count, 3)),
        normal_fingertip=rng.standard_normal((count, 3)),
        force_contact=rng.standard_normal((count, 3)),
        contact_coordinates=rng.standard_normal((count, 5)),
        friction_use=rng.random(count),
        object_patch=rng.integers(0, 26, count),
        slip_speed=rng.random(count),
    )


@pytest.mark.parametrize('frame_id', FRAME_IDS)
@pytest.mark.parametrize('fingers', [(1, 2, 3), (2,), (3, 1)])
def test_contact_arrays_are_rclpys(frame_id: str, fingers: tuple) -> None:
    rng = np.random.default_rng(len(frame_id))
    writer = ContactArraysWriter(frame_id, fingers)
    for k in range(3):
        contacts = _contacts(rng, len(fingers))
        data = writer.serialize(contacts, 1000 + k, k, 3 * k)
        assert isinstance(data, bytes) and writer.exact
        msg = deserialize_message(data, ContactArray)
        assert msg == writer.message(contacts, 1000 + k, k, 3 * k)
        assert [c.finger for c in msg.contacts] == list(fingers)
        assert [c.object_patch for c in msg.contacts] == contacts.object_patch.tolist()


def _command(names: list, positions, frame_id: str = '', sec: int = 4, nanosec: int = 6):
    msg = JointState(name=names, position=list(positions))
    msg.header.stamp = Time(sec=sec, nanosec=nanosec)
    msg.header.frame_id = frame_id
    return serialize_message(msg)


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_commands_of_the_joints_in_order_are_read_from_their_bytes(frame_id: str) -> None:
    reader = JointPositionsReader(NAMES)
    positions = np.arange(len(NAMES)) * 0.1 - 0.2
    for k in range(3):
        sec, nanosec, read = reader.read(_command(NAMES, positions + k, frame_id, k, 9 * k))
        assert (sec, nanosec) == (k, 9 * k)
        np.testing.assert_array_equal(read, positions + k)
    assert reader.exact
    # Non-finite positions are read as they are (the simulator refuses them).
    assert np.isnan(reader.read(_command(NAMES, [np.nan] * len(NAMES)))[2]).all()


def test_any_other_command_is_left_to_rclpy() -> None:
    reader = JointPositionsReader(NAMES)
    positions = np.zeros(len(NAMES))
    assert reader.read(_command(NAMES[::-1], positions)) is None  # another order
    assert reader.read(_command(NAMES[:-1], positions[:-1])) is None  # fewer joints
    assert reader.read(_command(NAMES, positions[:-1])) is None  # fewer positions
    assert reader.read(_command(['x' + n for n in NAMES], positions)) is None  # other names
    assert reader.read(_command(NAMES, positions)[:40]) is None  # truncated
    assert reader.exact
