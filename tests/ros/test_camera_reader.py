"""cosam_ros.cdr.CameraPoseReader and PoseEstimateReader (pure logic on CDR bytes): the
controller's reading of camera frames and of the pose of the object state estimate gives what
rclpy's deserialisation gives, for frame ids of every length modulo the CDR alignments and for
values the node then refuses; the pose read from an estimate's bytes makes the pose
se3_as_sent makes of the estimate, bit for bit; a reader whose first reading differs leaves
every message to rclpy."""

import numpy as np
import pinocchio as pin
import pytest
from rclpy.serialization import serialize_message

from cosam_ros import cdr
from cosam_ros.cdr import CameraPoseReader, PoseEstimateReader, StampedPose, stamped_pose
from cosam_ros.cdr_writers import PoseWithCovarianceWriter
from cosam_ros.conversions import (
    pose_stamped,
    pose_with_covariance,
    se3_as_sent,
    se3_from_position_quaternion,
    time_from_sample,
)

FRAME_IDS = ('', 'w', 'wo', 'wor', 'world', 'a_longer_frame')


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_camera_frames_read_from_the_bytes_are_rclpys(frame_id):
    reader = CameraPoseReader()
    pin.seed(5)
    for k in range(4):
        msg = pose_stamped(pin.SE3.Random(), time_from_sample(k, 2_000_000), frame_id)
        got = reader.read(serialize_message(msg))
        assert isinstance(got, StampedPose) and got == stamped_pose(msg)
        assert got.stamp_ns == k * 2_000_000 and got.frame_id == frame_id
        assert got.message == msg and got.message is got.message
    assert reader.exact


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_estimate_poses_read_from_the_bytes_are_rclpys_and_se3_as_sent(frame_id):
    reader = PoseEstimateReader()
    writer = PoseWithCovarianceWriter(frame_id)
    rng = np.random.default_rng(3)
    pin.seed(6)
    for k in range(20):
        T = pin.SE3.Random()
        A = rng.normal(size=(6, 6))
        covariance = A @ A.T
        stamp = time_from_sample(k, 2_000_000)
        data = writer.serialize(T, covariance, stamp.sec, stamp.nanosec)
        got = reader.read(data)
        msg = pose_with_covariance(T, covariance, stamp, frame_id)
        assert isinstance(got, StampedPose) and got == stamped_pose(msg)
        assert got.stamp_ns == k * 2_000_000 and got.frame_id == frame_id
        read = se3_from_position_quaternion(got.position, got.quaternion)
        assert np.array_equal(read.homogeneous, se3_as_sent(T).homogeneous)
    assert reader.exact and writer.exact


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
    real = cdr.stamped_pose

    def shifted(msg):
        read = real(msg)
        return StampedPose(read.stamp_ns + 1, read.frame_id, read.position, read.quaternion)

    monkeypatch.setattr(cdr, 'stamped_pose', shifted)
    reader = CameraPoseReader()
    msg = pose_stamped(pin.SE3.Identity(), time_from_sample(1, 2_000_000), 'world')
    first = reader.read(serialize_message(msg))
    assert not reader.exact and first.stamp_ns == 2_000_001  # rclpy's reading, as told
