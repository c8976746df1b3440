"""cosam_ros.grasp_path (pure logic on CDR bytes): a GraspPath read from its bytes is what
rclpy's deserialisation of it gives, for paths of every shape the planner sends (patches or
none, frame ids and joint names of any length); a reader that reads its probe otherwise, or
bytes it cannot read, leaves the path to rclpy."""

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from cosam_msgs.msg import GraspPath
from cosam_ros import grasp_path
from cosam_ros.grasp_path import GraspPathReader, PathReading, path_reading
from msgfill import random_grasp_path


@pytest.mark.parametrize('frame_id', ['', 'w', 'world', 'palm_frame'])
@pytest.mark.parametrize('patches', [[], [[0, 1, 2]], [[1, 0, 0], [], [2, 2, 2]]])
def test_paths_read_from_the_bytes_are_rclpys(frame_id, patches):
    reader = GraspPathReader()
    assert reader.exact
    msg = random_grasp_path(np.random.default_rng(len(frame_id)), 37, frame_id, patches)
    got = reader.read(serialize_message(msg))
    assert isinstance(got, PathReading)
    assert got == path_reading(msg)
    assert got.poses.shape == (37, 7) and got.wrenches.shape == (37, 6)
    assert got.start_ns == 2_004_000_000 and got.joint_names == list(msg.joint_names)


def test_a_path_of_no_configurations_and_a_path_s_values_as_they_are():
    reader = GraspPathReader()
    empty = GraspPath(path_id=3, sample_period=0.002)
    got = reader.read(serialize_message(empty))
    assert got == path_reading(empty) and got.poses.shape == (0, 7)
    bad = random_grasp_path(np.random.default_rng(1), 2, 'world', [])
    bad.configurations[1].object_pose.orientation.w = float('nan')
    got = reader.read(serialize_message(bad))
    assert np.isnan(got.poses[1, 6]) and got == path_reading(bad)


def test_a_reader_that_reads_its_probe_otherwise_leaves_paths_to_rclpy(monkeypatch):
    parse = grasp_path._parse

    def wrong(data: bytes) -> PathReading:
        reading = parse(data)
        return PathReading(**{**reading.__dict__, 'path_id': reading.path_id + 1})

    monkeypatch.setattr(grasp_path, '_parse', wrong)
    reader = GraspPathReader()
    assert not reader.exact
    msg = random_grasp_path(np.random.default_rng(2), 5, 'world', [])
    assert reader.read(serialize_message(msg)) == path_reading(msg)


def test_bytes_it_cannot_read_go_to_rclpy(monkeypatch):
    msg = random_grasp_path(np.random.default_rng(3), 4, 'world', [[0, 1, 2]])
    data = serialize_message(msg)
    calls = []

    def deserialise(data, msg_type):
        calls.append(msg_type)
        return msg

    monkeypatch.setattr(grasp_path, 'deserialize_message', deserialise)
    reader = GraspPathReader()
    assert reader.read(data + b'\x00' * 8) == path_reading(msg)  # trailing bytes
    assert reader.read(data[:-5]) == path_reading(msg)  # truncated
    assert calls == [GraspPath, GraspPath]
    assert reader.read(data) == path_reading(msg) and len(calls) == 2
