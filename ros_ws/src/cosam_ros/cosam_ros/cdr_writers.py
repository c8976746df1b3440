"""Messages written as their CDR bytes, without rclpy's Python message objects.

Each writer fills a template serialised once (`cosam_ros.cdr.CdrTemplate`) with the values of
one message and hands the bytes to `Publisher.publish(bytes)`: the simulator's joint states,
tactile contacts, camera frames and clock, and the controller's joint command, object twist and
pose estimate, 1/T0 each. A writer checks its first message against the message rclpy would
build and sends that message instead from then on when they differ (`exact` False).
"""

from dataclasses import dataclass
import struct

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, TwistStamped
import numpy as np
import pinocchio as pin
from rclpy.serialization import deserialize_message

from cosam_msgs.msg import Contact, ContactArray
from cosam_ros.cdr import CDR_LITTLE_ENDIAN, CdrTemplate, joint_state_type
from cosam_ros.conversions import (
    FINGERS,
    NANOSECONDS,
    contact_message,
    covariance_in_frame_axes,
    pose_stamped,
    pose_values,
    pose_with_covariance,
)

_CONTACT_FLOATS = (
    ('point_world', 3),
    ('normal_world', 3),
    ('point_fingertip', 3),
    ('normal_fingertip', 3),
    ('force_contact', 3),
    ('contact_coordinates', 5),
    ('friction_use', 1),
    ('slip_speed', 1),
)


class ContactArrayWriter:
    """The CDR bytes of a ContactArray straight from tactile contacts (cosam_sim's
    TactileContact or anything with its fields), for `Publisher.publish(bytes)`: rclpy would
    build some thirty Python objects a message (five nested messages a finger) and convert them
    back to C for serialisation.

    The layout is the message definitions' (std_msgs/Header, uint64 sample, a sequence of
    Contact: uint8 finger, bool in_contact, uint8 object_patch, 22 float64); the first
    message's bytes are also deserialised by rclpy and compared with the message rclpy would
    have sent. If the
    definitions differ or the messages do, every message is built as a ContactArray instead
    (`exact` False).
    """

    def __init__(self, frame_id: str):
        contact_fields = Contact.get_fields_and_field_types()
        expected = {'finger': 'uint8', 'in_contact': 'boolean', 'object_patch': 'uint8'}
        for name, count in _CONTACT_FLOATS:
            expected[name] = 'double' if count == 1 else f'double[{count}]'
        expected.update(
            (name, 'geometry_msgs/Point' if name.startswith('point') else 'geometry_msgs/Vector3')
            for name, count in _CONTACT_FLOATS[:5]
        )
        self.exact = contact_fields == expected and list(
            ContactArray.get_fields_and_field_types()
        ) == ['header', 'sample', 'contacts']
        self.frame_id = frame_id
        frame = frame_id.encode() + b'\x00'
        self._frame = struct.pack('<I', len(frame)) + frame
        after_frame = 8 + len(self._frame)  # payload offset after the header
        self._pad_sample = b'\x00' * (-after_frame % 8)
        self._first_element = after_frame + len(self._pad_sample) + 12  # after sample, count
        self._checked = False

    def message(self, contacts: list, sample: int, stamp: Time) -> ContactArray:
        """The same as a ContactArray message (rclpy's way)."""
        msg = ContactArray(sample=int(sample), contacts=[contact_message(c) for c in contacts])
        msg.header.stamp = stamp
        msg.header.frame_id = self.frame_id
        return msg

    def serialize(self, contacts: list, sample: int, stamp: Time):
        """The bytes of the ContactArray of `contacts` (in the order given) at `sample`
        stamped `stamp`; a ContactArray message when not `exact`."""
        if not self.exact:
            return self.message(contacts, sample, stamp)
        parts = [
            CDR_LITTLE_ENDIAN,
            struct.pack('<iI', stamp.sec, stamp.nanosec),
            self._frame,
            self._pad_sample,
            struct.pack('<QI', sample, len(contacts)),
        ]
        pos = self._first_element
        for c in contacts:
            values = np.empty(22)
            values[0:3] = c.point_world
            values[3:6] = c.normal_world
            values[6:9] = c.point_fingertip
            values[9:12] = c.normal_fingertip
            values[12:15] = c.force_contact
            values[15:20] = c.contact_coordinates
            values[20] = c.friction_use
            values[21] = c.slip_speed
            pad = -(pos + 3) % 8
            flags = struct.pack(
                '<B?B', c.finger, bool(c.in_contact), int(getattr(c, 'object_patch', 0))
            )
            parts.append(flags + b'\x00' * pad)
            parts.append(values.tobytes())
            pos += 3 + pad + values.nbytes
        data = b''.join(parts)
        if not self._checked:
            self._checked = True
            # (CDR padding is not compared: rclpy's serialiser leaves it uninitialised.)
            if deserialize_message(data, ContactArray) != self.message(contacts, sample, stamp):
                self.exact = False
                return self.message(contacts, sample, stamp)
        return data


# -- the simulator's per-sample messages straight to their CDR bytes -------------------------


def sample_stamp(sample: int, sample_period_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of the stamp of control sample k (`time_from_sample` without the
    message)."""
    total = int(sample) * int(sample_period_ns)
    return total // NANOSECONDS, total % NANOSECONDS


def clock_bytes(sec: int, nanosec: int) -> bytes:
    """The CDR bytes of a rosgraph_msgs/Clock at (sec, nanosec) (its one field, a
    builtin_interfaces/Time), for `Publisher.publish(bytes)`."""
    return CDR_LITTLE_ENDIAN + struct.pack('<iI', sec, nanosec)


class _CheckedWriter:
    """A writer of CDR bytes checked once: its first message's bytes are deserialised by rclpy
    and compared with the message rclpy would have sent (`message`); if they differ, every
    message is that message instead (`exact` False)."""

    msg_type: type
    exact = True
    _checked = False

    def _checked_bytes(self, data: bytes, message):
        """`data`, or the message (made by `message()`) when not `exact`."""
        if self._checked:
            return data
        self._checked = True
        reference = message()
        if deserialize_message(data, self.msg_type) != reference:
            self.exact = False
            return reference
        return data


class JointStateWriter(_CheckedWriter):
    """The CDR bytes of sensor_msgs/JointState messages of fixed joint names and frame id
    (std_msgs/Header, string[] name, float64[] position, velocity, effort of one length), for
    `Publisher.publish(bytes)`: the names are serialised once, the numbers written into the
    same buffer each message (rclpy would build the message and its lists in Python and
    convert them to C to serialise them)."""

    def __init__(self, names: list, frame_id: str, positions_only: bool = False):
        """positions_only: velocity and effort are left empty (a joint command)."""
        self.msg_type = joint_state_type()
        self.names = list(names)
        self.frame_id = frame_id
        self.positions_only = positions_only
        t = CdrTemplate()
        self._stamp = t.reserve(8, 4)
        t.string(frame_id)
        t.uint32(len(self.names))
        for name in self.names:
            t.string(name)
        n = len(self.names)
        offsets = [t.doubles(n, sequence=True)]
        if positions_only:
            t.uint32(0)  # velocity, effort: empty
            t.uint32(0)
        else:
            offsets += [t.doubles(n, sequence=True) for _ in range(2)]
        self._arrays = [t.view(offset, (n,)) for offset in offsets]
        self._buffer = t.buffer

    def message(self, sec: int, nanosec: int, position, velocity=(), effort=()):
        """The same as a JointState message (rclpy's way)."""
        msg = self.msg_type(
            name=self.names,
            position=np.asarray(position, dtype=float).tolist(),
            velocity=np.asarray(velocity, dtype=float).tolist(),
            effort=np.asarray(effort, dtype=float).tolist(),
        )
        msg.header.stamp = Time(sec=sec, nanosec=nanosec)
        msg.header.frame_id = self.frame_id
        return msg

    def serialize(self, sec: int, nanosec: int, position, velocity=(), effort=()):
        """The bytes of the JointState stamped (sec, nanosec) of position [rad], velocity
        [rad/s] and effort [N·m] (each one value a name; none of the last two when
        `positions_only`); a JointState when not `exact`."""
        if not self.exact:
            return self.message(sec, nanosec, position, velocity, effort)
        struct.pack_into('<iI', self._buffer, self._stamp, sec, nanosec)
        for array, values in zip(self._arrays, (position, velocity, effort), strict=False):
            array[:] = values
        return self._checked_bytes(
            bytes(self._buffer), lambda: self.message(sec, nanosec, position, velocity, effort)
        )


class _StampedDoublesWriter(_CheckedWriter):
    """A writer of messages made of a std_msgs/Header of one frame id and then float64 fields
    alone (`sizes`: their numbers of values, in order), like PoseStamped and TwistStamped."""

    def __init__(self, frame_id: str, *sizes: int):
        self.frame_id = frame_id
        t = CdrTemplate()
        self._stamp = t.reserve(8, 4)
        t.string(frame_id)
        offsets = [t.doubles(size) for size in sizes]
        self._fields = [t.view(o, (n,)) for o, n in zip(offsets, sizes, strict=True)]
        self._buffer = t.buffer

    def _written(self, sec: int, nanosec: int, message, *values) -> bytes:
        """The bytes of the fields' `values` stamped (sec, nanosec), checked once against
        `message()`."""
        struct.pack_into('<iI', self._buffer, self._stamp, sec, nanosec)
        for field_values, given in zip(self._fields, values, strict=True):
            field_values[:] = given
        return self._checked_bytes(bytes(self._buffer), message)


class PoseStampedWriter(_StampedDoublesWriter):
    """The CDR bytes of geometry_msgs/PoseStamped messages of one frame id, for
    `Publisher.publish(bytes)`: the same message as `pose_stamped` (the orientation the
    quaternion of T's rotation), without building it."""

    msg_type = PoseStamped

    def __init__(self, frame_id: str):
        super().__init__(frame_id, 7)

    def serialize(self, T: pin.SE3, sec: int, nanosec: int):
        """The bytes of the PoseStamped of T stamped (sec, nanosec); a PoseStamped when not
        `exact`."""

        def message():
            return pose_stamped(T, Time(sec=sec, nanosec=nanosec), self.frame_id)

        if not self.exact:
            return message()
        return self._written(sec, nanosec, message, pose_values(T))


class PoseWithCovarianceWriter(_StampedDoublesWriter):
    """The CDR bytes of geometry_msgs/PoseWithCovarianceStamped messages of one frame id: the
    same message as `pose_with_covariance` (a pose estimate and its body-frame covariance),
    without building it."""

    msg_type = PoseWithCovarianceStamped

    def __init__(self, frame_id: str):
        super().__init__(frame_id, 7, 36)

    def serialize(self, T: pin.SE3, covariance: np.ndarray, sec: int, nanosec: int):
        """The bytes of the estimate T with `covariance` (6, 6) of T · exp6(δ) stamped
        (sec, nanosec); a PoseWithCovarianceStamped when not `exact`."""

        def message():
            return pose_with_covariance(
                T, covariance, Time(sec=sec, nanosec=nanosec), self.frame_id
            )

        if not self.exact:
            return message()
        in_frame_axes = covariance_in_frame_axes(T, covariance).reshape(-1)
        return self._written(sec, nanosec, message, pose_values(T), in_frame_axes)


class TwistStampedWriter(_StampedDoublesWriter):
    """The CDR bytes of geometry_msgs/TwistStamped messages of one frame id (linear, then
    angular), without building them."""

    msg_type = TwistStamped

    def __init__(self, frame_id: str):
        super().__init__(frame_id, 6)

    def message(self, twist: np.ndarray, sec: int, nanosec: int) -> TwistStamped:
        """The same as a TwistStamped message (rclpy's way)."""
        msg = TwistStamped()
        msg.header.stamp = Time(sec=sec, nanosec=nanosec)
        msg.header.frame_id = self.frame_id
        t = msg.twist
        t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = (
            float(v) for v in twist
        )
        return msg

    def serialize(self, twist: np.ndarray, sec: int, nanosec: int):
        """The bytes of the twist (6,) [m/s, rad/s] stamped (sec, nanosec); a TwistStamped
        when not `exact`."""
        if not self.exact:
            return self.message(twist, sec, nanosec)
        return self._written(sec, nanosec, lambda: self.message(twist, sec, nanosec), twist)


class ContactArraysWriter(_CheckedWriter):
    """The CDR bytes of ContactArray messages of a fixed frame id and fixed fingers, from the
    contacts as arrays (cosam_sim's ContactArrays, or anything with its fields: row i the
    contact of finger `fingers[i]`), for `Publisher.publish(bytes)`: the layout is
    `ContactArrayWriter`'s, serialised once; each message writes its numbers into the same
    buffer with a few array assignments (no Python object a contact)."""

    msg_type = ContactArray

    def __init__(self, frame_id: str, fingers: tuple = FINGERS):
        self.frame_id = frame_id
        self.fingers = tuple(int(f) for f in fingers)
        # The layout ContactArrayWriter checked against the message definitions.
        self.exact = ContactArrayWriter(frame_id).exact
        n = len(self.fingers)
        t = CdrTemplate()
        self._stamp = t.reserve(8, 4)
        t.string(frame_id)
        self._sample = t.reserve(8, 8)
        t.uint32(n)
        flags, values = [], []
        for _ in range(n):
            flags.append(t.reserve(3, 1))  # finger, in_contact, object_patch
            values.append(t.doubles(sum(count for _, count in _CONTACT_FLOATS)))
        self._buffer = t.buffer
        self._bytes = np.frombuffer(self._buffer, dtype=np.uint8)
        self._flags = np.array(flags, dtype=np.intp)
        self._bytes[self._flags] = self.fingers
        # Each contact's 22 float64 at a fixed stride from the second on (the first may be
        # padded differently): one (n, 22) view when the strides agree.
        stride = values[1] - values[0] if n > 1 else 0
        if all(b - a == stride for a, b in zip(values[:-1], values[1:], strict=True)):
            self._values = [t.view(values[0], (n, 22), (stride, 8))]
        else:
            self._values = [t.view(offset, (1, 22)) for offset in values]
        self._columns = []
        column = 0
        for name, count in _CONTACT_FLOATS:
            self._columns.append((name, column, count))
            column += count

    def message(self, contacts, sample: int, sec: int, nanosec: int) -> ContactArray:
        """The same as a ContactArray message (rclpy's way)."""
        rows = [
            _ContactRow(
                finger,
                contacts.in_contact[i],
                contacts.object_patch[i],
                *(getattr(contacts, name)[i] for name, _ in _CONTACT_FLOATS),
            )
            for i, finger in enumerate(self.fingers)
        ]
        msg = ContactArray(sample=int(sample), contacts=[contact_message(c) for c in rows])
        msg.header.stamp = Time(sec=sec, nanosec=nanosec)
        msg.header.frame_id = self.frame_id
        return msg

    def serialize(self, contacts, sample: int, sec: int, nanosec: int):
        """The bytes of the ContactArray of `contacts` at `sample` stamped (sec, nanosec); a
        ContactArray message when not `exact`."""
        if not self.exact:
            return self.message(contacts, sample, sec, nanosec)
        struct.pack_into('<iI', self._buffer, self._stamp, sec, nanosec)
        struct.pack_into('<Q', self._buffer, self._sample, sample)
        self._bytes[self._flags + 1] = contacts.in_contact
        self._bytes[self._flags + 2] = contacts.object_patch
        if len(self._values) == 1:
            np.concatenate(
                [
                    getattr(contacts, name) if count > 1 else getattr(contacts, name)[:, None]
                    for name, _, count in self._columns
                ],
                axis=1,
                out=self._values[0],
            )
        else:
            for i, values in enumerate(self._values):
                for name, column, count in self._columns:
                    values[0, column : column + count] = getattr(contacts, name)[i]
        return self._checked_bytes(
            bytes(self._buffer), lambda: self.message(contacts, sample, sec, nanosec)
        )


@dataclass(frozen=True)
class _ContactRow:
    """One contact of a ContactArraysWriter's arrays, with the fields contact_message reads."""

    finger: int
    in_contact: bool
    object_patch: int
    point_world: np.ndarray
    normal_world: np.ndarray
    point_fingertip: np.ndarray
    normal_fingertip: np.ndarray
    force_contact: np.ndarray
    contact_coordinates: np.ndarray
    friction_use: float
    slip_speed: float
