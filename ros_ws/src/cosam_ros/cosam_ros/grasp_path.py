"""A cosam_msgs/GraspPath read straight from its CDR bytes (`GraspPathReader`).

A path of the §5 lift is 5502 configurations, 1.9 MB: rclpy builds some 30,000 Python objects
to deserialise it (about 0.24 s), and every controller process takes it at the moment the path
starts, while the lockstep graph waits. The reader takes the same values as arrays in a tenth
of that. It is checked once, at construction, against rclpy's serialisation of a probe path
(the first real path is often the only one, so checking it would cost what the reader saves);
where the probe reads otherwise, or a path's bytes cannot be read, rclpy deserialises it.
"""

from dataclasses import dataclass
import functools
import struct

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

from cosam_msgs.msg import GraspConfiguration, GraspPath
from cosam_ros.cdr import CdrCursor
from cosam_ros.conversions import nanoseconds


@dataclass(frozen=True)
class PathReading:
    """What a controller takes of a GraspPath: path_id; start_ns: start_time [ns]; sample_period
    T0 [s]; contacts_free; joint_names; per configuration (N of them) poses (N, 7) (position
    [m], quaternion x, y, z, w: unchecked), contact_coordinates and joint_positions (N arrays,
    as long as the message's sequences), wrenches (N, 6) [N, N·m], object_patches (N tuples)."""

    path_id: int
    start_ns: int
    sample_period: float
    contacts_free: bool
    joint_names: list
    poses: np.ndarray
    contact_coordinates: list
    joint_positions: list
    wrenches: np.ndarray
    object_patches: list

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, PathReading)
            and (self.path_id, self.start_ns, self.contacts_free, self.joint_names)
            == (other.path_id, other.start_ns, other.contacts_free, other.joint_names)
            and _same_floats(self.sample_period, other.sample_period)
            and _same_arrays([self.poses, self.wrenches], [other.poses, other.wrenches])
            and _same_arrays(self.contact_coordinates, other.contact_coordinates)
            and _same_arrays(self.joint_positions, other.joint_positions)
            and self.object_patches == other.object_patches
        )


def _same_floats(a: float, b: float) -> bool:
    return np.array_equal(np.array(a), np.array(b), equal_nan=True)


def _same_arrays(a: list, b: list) -> bool:
    return len(a) == len(b) and all(
        np.shape(x) == np.shape(y) and np.array_equal(x, y, equal_nan=True)
        for x, y in zip(a, b, strict=True)
    )


def path_reading(msg: GraspPath) -> PathReading:
    """The `PathReading` of a GraspPath message."""
    poses, wrenches = [], []
    for c in msg.configurations:
        p, o, w = c.object_pose.position, c.object_pose.orientation, c.object_wrench
        poses.append([p.x, p.y, p.z, o.x, o.y, o.z, o.w])
        wrenches.append([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z])
    return PathReading(
        int(msg.path_id),
        nanoseconds(msg.start_time),
        float(msg.sample_period),
        bool(msg.contacts_free),
        list(msg.joint_names),
        np.array(poses, dtype=float).reshape(-1, 7),
        [np.asarray(c.contact_coordinates, dtype=float) for c in msg.configurations],
        [np.asarray(c.joint_positions, dtype=float) for c in msg.configurations],
        np.array(wrenches, dtype=float).reshape(-1, 6),
        [tuple(int(i) for i in c.object_patches) for c in msg.configurations],
    )


def _parse(data: bytes) -> PathReading:
    """The `PathReading` of a GraspPath's CDR bytes, in the message's field order; ValueError,
    struct.error or UnicodeDecodeError for bytes that are not one."""
    cursor = CdrCursor(data)
    cursor.stamp_ns()  # header: the stamp and frame id are not used
    cursor.string()
    path_id = cursor.uint32()
    start_ns = cursor.stamp_ns()
    sample_period = cursor.float64()
    contacts_free = cursor.uint8() != 0
    joint_names = cursor.string_sequence()
    count = cursor.uint32()
    if count > len(cursor.payload):
        raise ValueError('more configurations than bytes')
    poses, wrenches = np.empty((count, 7)), np.empty((count, 6))
    etas, thetas, patches = [], [], []
    for i in range(count):
        poses[i] = cursor.float64s(7)
        etas.append(cursor.float64_sequence())
        thetas.append(cursor.float64_sequence())
        wrenches[i] = cursor.float64s(6)
        patches.append(tuple(cursor.uint8_sequence()))
    if cursor.pos != len(cursor.payload):
        raise ValueError('bytes after the last configuration')
    return PathReading(
        path_id,
        start_ns,
        sample_period,
        contacts_free,
        joint_names,
        poses,
        etas,
        thetas,
        wrenches,
        patches,
    )


def _probe_path() -> GraspPath:
    """A GraspPath whose every field differs from its neighbours: sequences of several lengths
    (the alignment after each), names of odd lengths, a patch list empty and one not."""
    msg = GraspPath(path_id=7, sample_period=0.002, contacts_free=True)
    msg.header.frame_id = 'world'
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 5
    msg.start_time.sec, msg.start_time.nanosec = 11, 13
    msg.joint_names = ['a', 'joint_bc', 'def']
    values = iter(np.linspace(-1.0, 1.0, 100).tolist())
    for patches, size in (([1, 2, 0], 15), ([], 4), ([3], 1)):
        c = GraspConfiguration()
        p, o = c.object_pose.position, c.object_pose.orientation
        p.x, p.y, p.z, o.x, o.y, o.z, o.w = (next(values) for _ in range(7))
        c.contact_coordinates = [next(values) for _ in range(size)]
        c.joint_positions = [next(values) for _ in range(3)]
        w = c.object_wrench
        w.force.x, w.force.y, w.force.z = (next(values) for _ in range(3))
        w.torque.x, w.torque.y, w.torque.z = (next(values) for _ in range(3))
        c.object_patches = patches
        msg.configurations.append(c)
    return msg


@functools.cache
def _reads_the_probe(parse) -> bool:
    """Whether `parse` reads the probe path's bytes as rclpy's message of it reads (once a
    process: every reader of it shares the answer)."""
    probe = _probe_path()
    try:
        return parse(serialize_message(probe)) == path_reading(probe)
    except (ValueError, struct.error, IndexError, UnicodeDecodeError):
        return False


class GraspPathReader:
    """`read(data)`: the `PathReading` of a GraspPath's CDR bytes (a raw subscription), from
    the bytes where the probe path read the same as rclpy's message of it (`exact`), else, and
    for bytes it cannot read, through rclpy's deserialisation."""

    def __init__(self):
        self.exact = _reads_the_probe(_parse)

    def read(self, data: bytes) -> PathReading:
        if self.exact:
            try:
                return _parse(data)
            except (ValueError, struct.error, IndexError, UnicodeDecodeError):
                pass
        return path_reading(deserialize_message(data, GraspPath))
