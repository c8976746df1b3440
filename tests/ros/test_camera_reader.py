"""cosam_ros.cdr.CameraPoseReader (pure logic on CDR bytes): the controller's reading of camera
frames gives what rclpy's deserialisation gives, for frame ids of every length modulo the CDR
alignments and for values the node then refuses; a reader whose first reading differs leaves
every message to rclpy."""

import numpy as np
import pinocchio as pin
import pytest
from rclpy.serialization import serialize_message

from cosam_ros import cdr
from cosam_ros.cdr import CameraPose, CameraPoseReader, camera_pose
from cosam_ros.conversions import pose_stamped, time_from_sample

FRAME_IDS = ('', 'w', 'wo', 'wor', 'world', 'a_longer_frame')


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_camera_frames_read_from_the_bytes_are_rclpys(frame_id):
    reader = CameraPoseReader()
    pin.seed(5)
    for k in range(4):
        msg = pose_stamped(pin.SE3.Random(), time_from_sample(k, 2_000_000), frame_id)
        got = reader.read(serialize_message(msg))
        assert isinstance(got, CameraPose) and got == camera_pose(msg)
        assert got.stamp_ns == k * 2_000_000 and got.frame_id == frame_id
        assert got.message == msg and got.message is got.message
    assert reader.exact


def test_values_the_node_refuses_are_read_as_they_are():
    reader = CameraPoseReader()
    good = pose_stamped(pin.SE3.Identity(), time_from_sample(1, 2_000_000), 'world')
    reader.read(serialize_message(good))
    bad = pose_stamped(pin.SE3.Identity(), time_from_sample(2, 2_000_000), 'world')
    bad.pose.position.x = float('nan')
    bad.pose.orientation.w = 0.0
    got = reader.read(serialize_message(bad))
    assert np.isnan(got.position[0]) and got.quaternion[3] == 0.0 and reader.exact


def test_a_reader_whose_first_reading_differs_leaves_every_message_to_rclpy(monkeypatch):
    real = cdr.camera_pose

    def shifted(msg):
        read = real(msg)
        return CameraPose(read.stamp_ns + 1, read.frame_id, read.position, read.quaternion)

    monkeypatch.setattr(cdr, 'camera_pose', shifted)
    reader = CameraPoseReader()
    msg = pose_stamped(pin.SE3.Identity(), time_from_sample(1, 2_000_000), 'world')
    first = reader.read(serialize_message(msg))
    assert not reader.exact and first.stamp_ns == 2_000_001  # rclpy's reading, as told
