"""Messages as their CDR bytes, read and written without rclpy's Python message objects.

rclpy builds a Python object for every nested message, string and stamp of a message it
deserialises, and the per-sample streams (joint states, tactile contacts, camera frames, the
blocks' outputs) are read and written at 1/T0 by every node that uses them. The readers here
take what a node uses straight from the bytes of a raw subscription; the writers fill a
template serialised once. Each checks its first message against rclpy's own (de)serialisation
and leaves every message to rclpy when they differ or when a message has a shape it does not
know, so what the nodes get is what rclpy would give them.
"""

from dataclasses import dataclass
import importlib
import struct
from typing import Optional

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped, TwistStamped
import numpy as np
import pinocchio as pin
from rclpy.serialization import deserialize_message

from cosam_msgs.msg import Contact, ContactArray
from cosam_ros.conversions import (
    FINGERS,
    NANOSECONDS,
    TactileReadings,
    contact_message,
    covariance_in_frame_axes,
    pose_stamped,
    pose_with_covariance,
    tactile_readings,
    tactile_readings_from,
)

_PRIMITIVE_SIZES = {
    'boolean': 1,
    'octet': 1,
    'char': 1,
    'uint8': 1,
    'int8': 1,
    'uint16': 2,
    'int16': 2,
    'uint32': 4,
    'int32': 4,
    'float': 4,
    'uint64': 8,
    'int64': 8,
    'double': 8,
}


def _fixed_layout(msg_class) -> Optional[list]:
    """[(field name, [primitive sizes])] of a message of fixed size (CDR aligns each primitive
    to its size), or None if it holds a string or a sequence."""
    layout = []
    for name, type_text in msg_class.get_fields_and_field_types().items():
        count = 1
        if type_text.endswith(']'):
            type_text, _, size = type_text[:-1].partition('[')
            if not size.isdigit():
                return None
            count = int(size)
        if type_text in _PRIMITIVE_SIZES:
            sizes = [_PRIMITIVE_SIZES[type_text]] * count
        elif '/' in type_text and '<' not in type_text:
            package, _, type_name = type_text.partition('/')
            nested = _fixed_layout(getattr(importlib.import_module(f'{package}.msg'), type_name))
            if nested is None:
                return None
            sizes = [size for _, sub in nested for size in sub] * count
        else:
            return None
        layout.append((name, sizes))
    return layout


class ContactArrayLayout:
    """Where `fields` of each Contact stand in the CDR bytes of a ContactArray, read without
    building the Python message (the readers of the controller and of the run script).

    The layout comes from the message definitions: std_msgs/Header, uint64 sample, a sequence
    of Contact whose fields all have a fixed size (`known` False otherwise, or when a field of
    `fields` is not one of them). CDR aligns each primitive to its size, so a Contact's field
    offsets depend on where the element starts modulo 8; they are computed once for each.
    """

    def __init__(self, fields: tuple):
        layout = _fixed_layout(Contact)
        names = {name for name, _ in layout or ()}
        self.known = (
            layout is not None
            and set(fields) <= names
            and list(ContactArray.get_fields_and_field_types()) == ['header', 'sample', 'contacts']
        )
        self._layout = layout if self.known else None
        self._fields = tuple(fields)
        self._offsets: dict = {}  # element start % 8 -> (offsets of `fields`, size)

    def _element(self, start: int) -> tuple:
        """(offsets of `fields` from `start`, size) of a Contact at payload offset `start`."""
        found = self._offsets.get(start % 8)
        if found is None:
            pos, offsets = start, {}
            for name, sizes in self._layout:
                for i, size in enumerate(sizes):
                    pos += -pos % size
                    if i == 0:
                        offsets[name] = pos - start
                    pos += size
            found = self._offsets[start % 8] = (
                tuple(offsets[name] for name in self._fields),
                pos - start,
            )
        return found

    def parse(self, data: bytes) -> tuple:
        """(header.stamp sec, nanosec, sample, payload, [(element start, offsets of `fields`)])
        of one serialised ContactArray (`known` only); ValueError or struct.error when the
        bytes are not little-endian CDR of it or are truncated."""
        if data[1] != 1:  # encapsulation: CDR little endian
            raise ValueError('not little-endian CDR')
        payload = memoryview(data)[4:]
        sec, nanosec, length = struct.unpack_from('<iII', payload, 0)
        pos = 12 + length
        pos += -pos % 8
        sample, count = struct.unpack_from('<QI', payload, pos)
        pos += 12
        elements = []
        for _ in range(count):
            offsets, size = self._element(pos)
            if pos + size > len(payload):
                raise ValueError('truncated')
            elements.append((pos, offsets))
            pos += size
        return sec, nanosec, sample, payload, elements


class CdrCursor:
    """Reads the CDR payload (little endian) of a serialised message field by field, in
    order, each primitive aligned to its size from the payload's start. Reading past the end
    raises struct.error or ValueError; bytes of another encoding, ValueError."""

    def __init__(self, data: bytes):
        if len(data) < 4 or data[1] != 1:
            raise ValueError('not little-endian CDR')
        self.payload = memoryview(data)[4:]
        self.pos = 0

    def _unpack(self, fmt: str, size: int) -> tuple:
        self.pos += -self.pos % size
        values = struct.unpack_from(fmt, self.payload, self.pos)
        self.pos += struct.calcsize(fmt)
        return values

    def uint8(self) -> int:
        return self._unpack('<B', 1)[0]

    def uint32(self) -> int:
        return self._unpack('<I', 4)[0]

    def uint64(self) -> int:
        return self._unpack('<Q', 8)[0]

    def float64(self) -> float:
        return self._unpack('<d', 8)[0]

    def stamp_ns(self) -> int:
        """A builtin_interfaces/Time (int32 sec, uint32 nanosec) [ns]."""
        sec, nanosec = self._unpack('<iI', 4)
        return sec * NANOSECONDS + nanosec

    def string(self) -> str:
        length = self.uint32()  # with the terminating NUL
        if length == 0 or self.pos + length > len(self.payload):
            raise ValueError('bad string length')
        text = bytes(self.payload[self.pos : self.pos + length - 1]).decode()
        self.pos += length
        return text

    def float64s(self, count: int) -> np.ndarray:
        """`count` float64 (a fixed array, or a sequence's elements), copied."""
        self.pos += -self.pos % 8
        if self.pos + 8 * count > len(self.payload):
            raise ValueError('array past the end')
        values = np.frombuffer(self.payload, dtype='<f8', count=count, offset=self.pos)
        self.pos += 8 * count
        return values.astype(float)

    def float64_sequence(self) -> np.ndarray:
        return self.float64s(self.uint32())

    def uint8_sequence(self) -> bytes:
        count = self.uint32()
        if self.pos + count > len(self.payload):
            raise ValueError('sequence past the end')
        values = bytes(self.payload[self.pos : self.pos + count])
        self.pos += count
        return values

    def string_sequence(self) -> list:
        return [self.string() for _ in range(self.uint32())]


class CheckedReader:
    """A reader of the CDR bytes of one message type (a raw subscription), checked once.

    `read(data)` gives `_parse(data)`, what the node takes of the message, read straight from
    its bytes. The first message it parses is also deserialised by rclpy, read by
    `_from_message`, and the two compared (`_same`); on a difference, or on bytes `_parse`
    cannot read (a layout it does not know), every message from then on is deserialised by
    rclpy instead (`exact` False). `_parse` returns None for a message it leaves to rclpy,
    that one alone.
    """

    msg_type: type
    exact = True
    _checked = False

    def _parse(self, data: bytes):
        raise NotImplementedError

    def _from_message(self, msg):
        raise NotImplementedError

    def _same(self, parsed, reference) -> bool:
        return parsed == reference

    def read(self, data: bytes):
        """What the node takes of one serialised message."""
        parsed = None
        if self.exact:
            try:
                parsed = self._parse(data)
            except (ValueError, struct.error, IndexError, UnicodeDecodeError):
                self.exact = False
            if self._checked and parsed is not None:
                return parsed
        reference = self._from_message(deserialize_message(data, self.msg_type))
        if parsed is not None:
            self._checked = True
            self.exact = self._same(parsed, reference)
        return reference


@dataclass(frozen=True)
class CameraPose:
    """What a node takes of a geometry_msgs/PoseStamped (a camera frame): its stamp [ns], frame
    id and the pose's position (3,) [m] and quaternion (4,) (x, y, z, w), unchecked
    (`cosam_ros.conversions.se3_from_position_quaternion` checks them)."""

    stamp_ns: int
    frame_id: str
    position: np.ndarray
    quaternion: np.ndarray

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, CameraPose)
            and (self.stamp_ns, self.frame_id) == (other.stamp_ns, other.frame_id)
            and np.array_equal(self.position, other.position, equal_nan=True)
            and np.array_equal(self.quaternion, other.quaternion, equal_nan=True)
        )

    def message(self) -> PoseStamped:
        """The PoseStamped it was read from."""
        msg = PoseStamped()
        msg.header.stamp = Time(
            sec=self.stamp_ns // NANOSECONDS, nanosec=self.stamp_ns % NANOSECONDS
        )
        msg.header.frame_id = self.frame_id
        p, o = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z = (float(v) for v in self.position)
        o.x, o.y, o.z, o.w = (float(v) for v in self.quaternion)
        return msg


def camera_pose(msg: PoseStamped) -> CameraPose:
    """The `CameraPose` of a PoseStamped message."""
    p, o = msg.pose.position, msg.pose.orientation
    return CameraPose(
        msg.header.stamp.sec * NANOSECONDS + msg.header.stamp.nanosec,
        msg.header.frame_id,
        np.array([p.x, p.y, p.z]),
        np.array([o.x, o.y, o.z, o.w]),
    )


class CameraPoseReader(CheckedReader):
    """`CameraPose`s straight from the CDR bytes of PoseStamped messages (a raw subscription):
    rclpy's deserialisation builds the message, its header, stamp, pose, point and quaternion in
    Python; every controller node takes one a sample."""

    msg_type = PoseStamped

    def _parse(self, data: bytes) -> CameraPose:
        cursor = CdrCursor(data)
        stamp = cursor.stamp_ns()
        frame_id = cursor.string()
        values = cursor.float64s(7)
        return CameraPose(stamp, frame_id, values[0:3], values[3:7])

    def _from_message(self, msg: PoseStamped) -> CameraPose:
        return camera_pose(msg)


class TactileReader(CheckedReader):
    """`TactileReadings` straight from the CDR bytes of ContactArray messages (a raw
    subscription): rclpy's deserialisation builds some thirty Python objects a message (five
    nested messages a finger) of which the controller reads nine numbers and three flags.

    The layout comes from the message definitions (std_msgs/Header, uint64 sample, a sequence
    of Contact whose fields all have a fixed size); the first message is also deserialised by
    rclpy and the two readings compared. A layout this reader does not know, a difference or
    bytes it cannot read, and it deserialises every message with rclpy instead (`exact`
    False).
    """

    msg_type = ContactArray

    def __init__(self):
        self._layout = ContactArrayLayout(
            ('finger', 'in_contact', 'force_contact', 'point_world', 'normal_world')
        )
        self.exact = self._layout.known

    def _parse(self, data: bytes) -> TactileReadings:
        sec, nanosec, _, payload, elements = self._layout.parse(data)
        fingers, in_contact, forces, geometry = [], [], [], []
        for pos, (finger, flag, force, point, normal) in elements:
            fingers.append(payload[pos + finger])
            in_contact.append(payload[pos + flag] != 0)
            forces.append(struct.unpack_from('<3d', payload, pos + force))
            geometry.append(
                struct.unpack_from('<3d', payload, pos + point)
                + struct.unpack_from('<3d', payload, pos + normal)
            )
        return tactile_readings_from(
            sec * 1_000_000_000 + nanosec, fingers, in_contact, forces, geometry
        )

    def _from_message(self, msg: ContactArray) -> TactileReadings:
        return tactile_readings(msg)

    def _same(self, parsed: TactileReadings, reference: TactileReadings) -> bool:
        return _same_readings(parsed, reference)


def _same_readings(a: TactileReadings, b: TactileReadings) -> bool:
    return (
        a.stamp_ns == b.stamp_ns
        and a.error == b.error
        and (a.forces is None) == (b.forces is None)
        and (
            a.forces is None
            or (
                np.array_equal(a.forces, b.forces)
                and np.array_equal(a.in_contact, b.in_contact)
                and np.array_equal(a.points, b.points)
                and np.array_equal(a.normals, b.normals)
            )
        )
    )


# -- tactile contacts straight to their CDR bytes --------------------------------------------

# The Contact fields after finger and in_contact, all float64, in message order: the layout the
# writer packs (checked against the message definition and, once, against rclpy's bytes).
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
_CDR_LITTLE_ENDIAN = b'\x00\x01\x00\x00'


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
            _CDR_LITTLE_ENDIAN,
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
    return _CDR_LITTLE_ENDIAN + struct.pack('<iI', sec, nanosec)


class _CdrTemplate:
    """The CDR bytes (little endian) of a message whose size is fixed once its strings and
    sequence lengths are: built part by part, each primitive aligned to its size from the
    payload's start; the offsets of the parts to fill in every message are returned."""

    def __init__(self):
        self.buffer = bytearray(_CDR_LITTLE_ENDIAN)

    def _align(self, size: int) -> int:
        self.buffer += b'\x00' * (-(len(self.buffer) - 4) % size)
        return len(self.buffer)

    def reserve(self, size: int, alignment: int) -> int:
        """Offset of `size` zero bytes aligned to `alignment`."""
        offset = self._align(alignment)
        self.buffer += b'\x00' * size
        return offset

    def uint32(self, value: int) -> None:
        self.buffer[self.reserve(4, 4) :] = struct.pack('<I', value)

    def string(self, text: str) -> None:
        data = text.encode() + b'\x00'
        self.uint32(len(data))
        self.buffer += data

    def doubles(self, count: int, sequence: bool = False) -> int:
        """Offset of `count` float64 (a sequence of them when `sequence`)."""
        if sequence:
            self.uint32(count)
        return self.reserve(8 * count, 8)

    def view(self, offset: int, shape: tuple, strides: Optional[tuple] = None) -> np.ndarray:
        """A writable float64 view of the buffer at `offset`; the template is finished (its
        buffer cannot grow once viewed)."""
        base = np.frombuffer(self.buffer, dtype=np.uint8)
        return np.ndarray(shape, dtype='<f8', buffer=base, offset=offset, strides=strides)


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


def _joint_state_type() -> type:
    """sensor_msgs/JointState (imported where used: only the simulator's writer and reader)."""
    from sensor_msgs.msg import JointState

    return JointState


class JointStateWriter(_CheckedWriter):
    """The CDR bytes of sensor_msgs/JointState messages of fixed joint names and frame id
    (std_msgs/Header, string[] name, float64[] position, velocity, effort of one length), for
    `Publisher.publish(bytes)`: the names are serialised once, the numbers written into the
    same buffer each message (rclpy would build the message and its lists in Python and
    convert them to C to serialise them)."""

    def __init__(self, names: list, frame_id: str, positions_only: bool = False):
        """positions_only: velocity and effort are left empty (a joint command)."""
        self.msg_type = _joint_state_type()
        self.names = list(names)
        self.frame_id = frame_id
        self.positions_only = positions_only
        t = _CdrTemplate()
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


class PoseStampedWriter(_CheckedWriter):
    """The CDR bytes of geometry_msgs/PoseStamped messages of one frame id, for
    `Publisher.publish(bytes)`: the same message as `pose_stamped` (the orientation the
    quaternion of T's rotation), without building it."""

    msg_type = PoseStamped

    def __init__(self, frame_id: str):
        self.frame_id = frame_id
        t = _CdrTemplate()
        self._stamp = t.reserve(8, 4)
        t.string(frame_id)
        self._pose = t.view(t.doubles(7), (7,))
        self._buffer = t.buffer

    def serialize(self, T: pin.SE3, sec: int, nanosec: int):
        """The bytes of the PoseStamped of T stamped (sec, nanosec); a PoseStamped when not
        `exact`."""
        if not self.exact:
            return pose_stamped(T, Time(sec=sec, nanosec=nanosec), self.frame_id)
        q = pin.Quaternion(T.rotation)
        struct.pack_into('<iI', self._buffer, self._stamp, sec, nanosec)
        self._pose[0:3] = T.translation
        self._pose[3:7] = (q.x, q.y, q.z, q.w)
        return self._checked_bytes(
            bytes(self._buffer),
            lambda: pose_stamped(T, Time(sec=sec, nanosec=nanosec), self.frame_id),
        )


class PoseWithCovarianceWriter(_CheckedWriter):
    """The CDR bytes of geometry_msgs/PoseWithCovarianceStamped messages of one frame id: the
    same message as `pose_with_covariance` (a pose estimate and its body-frame covariance),
    without building it."""

    msg_type = PoseWithCovarianceStamped

    def __init__(self, frame_id: str):
        self.frame_id = frame_id
        t = _CdrTemplate()
        self._stamp = t.reserve(8, 4)
        t.string(frame_id)
        pose, covariance = t.doubles(7), t.doubles(36)
        self._pose = t.view(pose, (7,))
        self._covariance = t.view(covariance, (6, 6))
        self._buffer = t.buffer

    def serialize(self, T: pin.SE3, covariance: np.ndarray, sec: int, nanosec: int):
        """The bytes of the estimate T with `covariance` (6, 6) of T · exp6(δ) stamped
        (sec, nanosec); a PoseWithCovarianceStamped when not `exact`."""

        def message():
            return pose_with_covariance(
                T, covariance, Time(sec=sec, nanosec=nanosec), self.frame_id
            )

        if not self.exact:
            return message()
        q = pin.Quaternion(T.rotation)
        struct.pack_into('<iI', self._buffer, self._stamp, sec, nanosec)
        self._pose[0:3] = T.translation
        self._pose[3:7] = (q.x, q.y, q.z, q.w)
        self._covariance[:] = covariance_in_frame_axes(T, covariance)
        return self._checked_bytes(bytes(self._buffer), message)


class TwistStampedWriter(_CheckedWriter):
    """The CDR bytes of geometry_msgs/TwistStamped messages of one frame id (linear, then
    angular), without building them."""

    msg_type = TwistStamped

    def __init__(self, frame_id: str):
        self.frame_id = frame_id
        t = _CdrTemplate()
        self._stamp = t.reserve(8, 4)
        t.string(frame_id)
        self._twist = t.view(t.doubles(6), (6,))
        self._buffer = t.buffer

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
        struct.pack_into('<iI', self._buffer, self._stamp, sec, nanosec)
        self._twist[:] = twist
        return self._checked_bytes(bytes(self._buffer), lambda: self.message(twist, sec, nanosec))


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
        t = _CdrTemplate()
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


class JointPositionsReader:
    """The stamp and positions of sensor_msgs/JointState messages straight from their CDR bytes
    (a raw subscription), when they name `names` in that order with one position each (the
    controller's joint commands): rclpy's deserialisation builds the message, its header, its
    stamp and a string a joint in Python.

    `read` gives None for any other message (other names or order, other lengths, bytes it
    cannot read): the caller deserialises that one with rclpy. The first message read is also
    deserialised by rclpy and the two compared; on a difference every message is left to
    rclpy (`exact` False)."""

    def __init__(self, names: list):
        self.names = [name.encode() for name in names]
        # The names as rclpy serialises them (count, then each length and bytes; from an
        # offset aligned to 4, as the count is): most messages' names compare as one block.
        t = _CdrTemplate()
        t.uint32(len(names))
        for name in names:
            t.string(name)
        self._names_cdr = bytes(t.buffer[4:])
        self.exact = list(_joint_state_type().get_fields_and_field_types()) == [
            'header',
            'name',
            'position',
            'velocity',
            'effort',
        ]
        self._checked = False

    def _parse(self, data: bytes) -> Optional[tuple]:
        if data[1] != 1:  # encapsulation: CDR little endian
            return None
        payload = memoryview(data)[4:]
        sec, nanosec, length = struct.unpack_from('<iII', payload, 0)
        pos = 12 + length
        pos += -pos % 4
        end = pos + len(self._names_cdr)
        if payload[pos:end] == self._names_cdr:
            pos = end
        else:  # (the same names with other padding bytes, or other names)
            (count,) = struct.unpack_from('<I', payload, pos)
            if count != len(self.names):
                return None
            pos += 4
            for name in self.names:
                pos += -pos % 4
                (length,) = struct.unpack_from('<I', payload, pos)
                if length != len(name) + 1 or payload[pos + 4 : pos + 3 + length] != name:
                    return None
                pos += 4 + length
        pos += -pos % 4
        (count,) = struct.unpack_from('<I', payload, pos)
        if count != len(self.names):
            return None
        pos += 4
        pos += -pos % 8
        if pos + 8 * count > len(payload):
            return None
        positions = np.frombuffer(payload, dtype='<f8', count=count, offset=pos).astype(float)
        return sec, nanosec, positions

    def read(self, data: bytes) -> Optional[tuple]:
        """(stamp sec, nanosec, positions (n,) [rad] in the order of `names`) of one serialised
        JointState, or None (deserialise it with rclpy)."""
        if not self.exact:
            return None
        try:
            parsed = self._parse(data)
        except (ValueError, struct.error, IndexError):
            return None
        if parsed is not None and not self._checked:
            self._checked = True
            msg = deserialize_message(data, _joint_state_type())
            sec, nanosec, positions = parsed
            if not (
                (msg.header.stamp.sec, msg.header.stamp.nanosec) == (sec, nanosec)
                and [name.encode() for name in msg.name] == self.names
                and np.array_equal(
                    np.asarray(msg.position, dtype=float), positions, equal_nan=True
                )
            ):
                self.exact = False
                return None
        return parsed


@dataclass(frozen=True)
class JointPositions:
    """The stamp and joint positions of one sensor_msgs/JointState, read from its bytes
    (`joint_state_reading`)."""

    stamp_ns: int  # [ns] of the header's stamp
    position: np.ndarray  # (n,) [rad], in the order of the reader's names


def joint_state_reading(reader: JointPositionsReader, data: bytes):
    """`JointPositions` of a serialised JointState naming `reader`'s joints in its order, else
    the JointState deserialised by rclpy (other names, order or lengths)."""
    parsed = reader.read(data)
    if parsed is None:
        return deserialize_message(data, _joint_state_type())
    sec, nanosec, position = parsed
    return JointPositions(sec * 1_000_000_000 + nanosec, position)
