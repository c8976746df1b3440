"""Conversions between the controller's messages and the block logic's numpy values.

The blocks' outputs of sample k also exist as plain values (`BlockOutput`): within the
composed process they reach compliant motion control as such (`IntraProcessPublisher.
publish_value`), and the message is made only for a subscriber in another process; the nodes
of the separate layout send the messages, and compliant motion control reads the values
straight from their bytes (`BlockOutputReader`). `*_of` read either.
"""

from dataclasses import dataclass
import math

from geometry_msgs.msg import TwistStamped
import numpy as np

from cosam_controller.blocks import DesiredPath
from cosam_core.exceptions import InvalidInputError
from cosam_msgs.msg import (
    ContactArray,
    ContactVelocities,
    ContactVelocity,
    GraspForces,
    GraspPath,
)
from cosam_ros.cdr import CdrCursor, CheckedReader
from cosam_ros.conversions import (
    TactileReadings,
    sample_from_nanoseconds,
    se3_from_position_quaternion,
    tactile_readings,
)
from cosam_ros.grasp_path import PathReading, path_reading


@dataclass(frozen=True)
class BlockOutput:
    """A block's output for control sample `sample` (k), as a value."""

    sample: int


@dataclass(frozen=True)
class ObjectTwistOutput(BlockOutput):
    """V_po^d(k) (6,) [m/s, rad/s], object frame (a TwistStamped on DDS)."""

    twist: np.ndarray


@dataclass(frozen=True)
class ContactRatesOutput(BlockOutput):
    """η̇^d(k) (3, 5) [rad/s] (a ContactVelocities on DDS)."""

    rates: np.ndarray


@dataclass(frozen=True)
class GraspForcesOutput(BlockOutput):
    """What compliant motion control takes of the optimised grasp (a GraspForces on DDS):
    forces x^d (3, 3) [N] in the contact frames, joint efforts τ^d (12,) [N·m], whether they
    solve this sample's problem (`feasible`) or are the last feasible ones held (`held`), and
    the smallest friction margin [N]."""

    forces: np.ndarray
    efforts: np.ndarray
    feasible: bool
    held: bool
    friction_margin: float


def twist_of(output) -> np.ndarray:
    """V_po^d (6,) of an `ObjectTwistOutput` or a TwistStamped."""
    return output.twist if isinstance(output, ObjectTwistOutput) else twist_from_message(output)


def contact_rates_of(output) -> np.ndarray:
    """η̇^d (3, 5) of a `ContactRatesOutput` or a ContactVelocities message."""
    if isinstance(output, ContactRatesOutput):
        return output.rates
    return contact_rates_from_message(output)


def grasp_forces_of(output) -> GraspForcesOutput:
    """The `GraspForcesOutput` itself, or the one a GraspForces message carries (ValueError
    for arrays of the wrong size)."""
    if isinstance(output, GraspForcesOutput):
        return output
    return GraspForcesOutput(
        int(output.sample),
        np.asarray(output.contact_forces, dtype=float).reshape(3, 3),
        np.asarray(output.joint_efforts, dtype=float),
        bool(output.feasible),
        bool(output.held),
        float(output.friction_margin),
    )


def desired_path(
    path: PathReading | GraspPath, sample_period_ns: int, joint_names: list
) -> DesiredPath:
    """A GraspPath (its message, or its `PathReading` from the bytes) as a DesiredPath;
    InvalidInputError when it does not fit this graph.

    The path must be sampled at this graph's T0 and name the hand's joints; its start time is
    rounded to the nearest control sample. Each configuration's object patches (empty: patch 0
    for every finger) become the path's `object_patches` (None when all are 0).
    """
    if isinstance(path, GraspPath):
        path = path_reading(path)
    period_ns = int(round(path.sample_period * 1e9))
    if period_ns != sample_period_ns:
        raise InvalidInputError(
            f'path sampled at {path.sample_period} s, the graph runs at '
            f'{sample_period_ns * 1e-9} s'
        )
    if not len(path.poses):
        raise InvalidInputError('path has no configurations')
    if list(path.joint_names) != list(joint_names):
        raise InvalidInputError('path joint names do not match the hand')
    start_sample = int(round(path.start_ns / sample_period_ns))
    for eta, theta in zip(path.contact_coordinates, path.joint_positions, strict=True):
        if eta.size != 15 or theta.size != len(joint_names):
            raise InvalidInputError('path configuration has the wrong number of coordinates')
    patches = [list(p) or [0] * 3 for p in path.object_patches]  # empty: patch 0 each (ball)
    for p in patches:
        if len(p) != 3:
            raise InvalidInputError(f'path configuration names {len(p)} object patches, not 3')
    return DesiredPath(
        path.path_id,
        start_sample,
        [se3_from_position_quaternion(pose[0:3], pose[3:7]) for pose in path.poses],
        np.array(path.contact_coordinates).reshape(-1, 3, 5),
        np.array(path.joint_positions),
        path.wrenches,
        contacts_free=path.contacts_free,
        object_patches=None if not any(map(any, patches)) else patches,
    )


def contact_forces(msg: ContactArray | TactileReadings) -> tuple:
    """(forces (3, 3) [N] in the contact frames, in_contact (3,)) in finger order 1..3, of a
    ContactArray or of the `TactileReadings` read from one; InvalidInputError for a bad
    one."""
    readings = msg if isinstance(msg, TactileReadings) else tactile_readings(msg)
    return readings.checked()


def twist_from_message(msg: TwistStamped) -> np.ndarray:
    t = msg.twist
    twist = np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z])
    if not np.isfinite(twist).all():
        raise InvalidInputError('object twist is not finite')
    return twist


def contact_velocities_message(
    rates: np.ndarray, sample: int, stamp, frame_id: str, baseline: bool
) -> ContactVelocities:
    msg = ContactVelocities(sample=sample, baseline=baseline)
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.contacts = [
        ContactVelocity(finger=i + 1, contact_coordinate_rates=np.asarray(r))
        for i, r in enumerate(rates)
    ]
    return msg


def contact_rates_from_message(msg: ContactVelocities) -> np.ndarray:
    ordered = sorted(msg.contacts, key=lambda c: c.finger)
    if len(ordered) != 3:
        raise InvalidInputError(f'expected 3 contact velocities, got {len(ordered)}')
    rates = np.array([np.asarray(c.contact_coordinate_rates, dtype=float) for c in ordered])
    if not np.isfinite(rates).all():
        raise InvalidInputError('contact velocities are not finite')
    return rates


# -- the blocks' outputs straight from their CDR bytes ---------------------------------------


def _twist_fields(cursor: CdrCursor) -> tuple:
    """(stamp [ns], V (6,)) of a TwistStamped's bytes (Header, Twist)."""
    stamp = cursor.stamp_ns()
    cursor.string()  # frame_id
    return stamp, ObjectTwistOutput, (cursor.float64s(6),)


def _rates_fields(cursor: CdrCursor) -> tuple:
    """(stamp, η̇ (3, 5)) of a ContactVelocities' bytes, or None unless it lists fingers
    1, 2, 3 in order (rclpy's reading sorts them)."""
    stamp = cursor.stamp_ns()
    cursor.string()
    cursor.uint64()  # sample (the stamp's)
    cursor.uint8()  # baseline
    if cursor.uint32() != 3:
        return None
    rows = []
    for finger in (1, 2, 3):
        if cursor.uint8() != finger:
            return None
        rows.append(cursor.float64s(5))
    return stamp, ContactRatesOutput, (np.array(rows),)


def _forces_fields(cursor: CdrCursor) -> tuple:
    """(stamp, forces (3, 3), efforts, feasible, held, friction margin) of a GraspForces'
    bytes, or None unless it has nine contact forces."""
    stamp = cursor.stamp_ns()
    cursor.string()
    cursor.uint64()
    cursor.uint8_sequence()  # contact_models
    forces = cursor.float64_sequence()
    if forces.size != 9:
        return None
    cursor.string_sequence()  # joint_names
    efforts = cursor.float64_sequence()
    cursor.float64s(12)  # object_wrench, desired_wrench
    feasible, held = bool(cursor.uint8()), bool(cursor.uint8())
    margin = cursor.float64()
    return stamp, GraspForcesOutput, (forces.reshape(3, 3), efforts, feasible, held, margin)


_OUTPUT_FIELDS = {
    TwistStamped: (_twist_fields, twist_of),
    ContactVelocities: (_rates_fields, contact_rates_of),
    GraspForces: (_forces_fields, grasp_forces_of),
}


class BlockOutputReader(CheckedReader):
    """A block's output of sample k (`BlockOutput`) straight from the CDR bytes of its message
    (a raw subscription): rclpy's deserialisation builds every nested message, string and
    stamp in Python, and compliant motion control takes three such messages a sample.

    Its sample is its stamp's (−1 off the sample grid), as the node reads a message's. A message
    this reader leaves to rclpy (values not finite, other sizes or finger order) is deserialised
    and returned as the message, which the `*_of` functions read (and refuse) as before. The
    first output read is compared with the `*_of` reading of rclpy's message (CheckedReader).
    """

    def __init__(self, msg_type: type, sample_period_ns: int):
        self.msg_type = msg_type
        self._fields, self._of = _OUTPUT_FIELDS[msg_type]
        self._period_ns = sample_period_ns

    def _parse(self, data: bytes):
        parsed = self._fields(CdrCursor(data))
        if parsed is None:
            return None
        stamp, output_type, values = parsed
        if not all(
            math.isfinite(np.add.reduce(v, axis=None)) if isinstance(v, np.ndarray) else True
            for v in values
        ):
            return None
        return output_type(sample_from_nanoseconds(stamp, self._period_ns), *values)

    def _from_message(self, msg):
        return msg

    def _same(self, parsed, reference) -> bool:
        return outputs_equal(self._of(parsed), self._of(reference))


def outputs_equal(a, b) -> bool:
    """Whether two readings of a block's output (`*_of`) are the same, value for value."""
    if isinstance(a, GraspForcesOutput):
        return (
            np.array_equal(a.forces, b.forces)
            and np.array_equal(a.efforts, b.efforts)
            and (a.feasible, a.held, a.friction_margin) == (b.feasible, b.held, b.friction_margin)
        )
    return np.array_equal(a, b)
