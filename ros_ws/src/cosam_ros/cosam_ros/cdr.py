"""Messages read as their CDR bytes, without rclpy's Python message objects, and the CDR
primitives the writers (`cosam_ros.cdr_writers`) share.

rclpy builds a Python object for every nested message, string and stamp of a message it
deserialises, and the per-sample streams (joint states, tactile contacts, camera frames, the
blocks' outputs) are read at 1/T0 by every node that uses them. The readers here take what a
node uses straight from the bytes of a raw subscription. Each checks its first message against
rclpy's own deserialisation (`CheckedReader`) and leaves every message to rclpy when they differ
or when a message has a shape it does not know, so what the nodes get is what rclpy would give
them.
"""

from dataclasses import dataclass
import functools
import importlib
import struct
from typing import Optional

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
from rclpy.serialization import deserialize_message

from cosam_msgs.msg import Contact, ContactArray
from cosam_ros.conversions import (
    NANOSECONDS,
    TactileReadings,
    nanoseconds,
    tactile_readings,
    tactile_readings_from,
    time_from_nanoseconds,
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
class StampedPose:
    """What a node takes of a geometry_msgs/PoseStamped (a camera frame) or of the pose of a
    PoseWithCovarianceStamped (the object state estimate): its stamp [ns], frame id and the
    pose's position (3,) [m] and quaternion (4,) (x, y, z, w), unchecked
    (`cosam_ros.conversions.se3_from_position_quaternion` checks them)."""

    stamp_ns: int
    frame_id: str
    position: np.ndarray
    quaternion: np.ndarray

    def __eq__(self, other) -> bool:
        return (
            isinstance(other, StampedPose)
            and (self.stamp_ns, self.frame_id) == (other.stamp_ns, other.frame_id)
            and np.array_equal(self.position, other.position, equal_nan=True)
            and np.array_equal(self.quaternion, other.quaternion, equal_nan=True)
        )

    @functools.cached_property
    def message(self) -> PoseStamped:
        """As a PoseStamped (that of a camera frame is the message it was read from), made
        once (the nodes of one process get the same frame, and the composed process shares
        what it computes of the same message)."""
        msg = PoseStamped()
        msg.header.stamp = time_from_nanoseconds(self.stamp_ns)
        msg.header.frame_id = self.frame_id
        p, o = msg.pose.position, msg.pose.orientation
        p.x, p.y, p.z = (float(v) for v in self.position)
        o.x, o.y, o.z, o.w = (float(v) for v in self.quaternion)
        return msg


def stamped_pose(msg: PoseStamped | PoseWithCovarianceStamped) -> StampedPose:
    """The `StampedPose` of a PoseStamped or PoseWithCovarianceStamped message."""
    pose = msg.pose.pose if isinstance(msg, PoseWithCovarianceStamped) else msg.pose
    p, o = pose.position, pose.orientation
    return StampedPose(
        nanoseconds(msg.header.stamp),
        msg.header.frame_id,
        np.array([p.x, p.y, p.z]),
        np.array([o.x, o.y, o.z, o.w]),
    )


class CameraPoseReader(CheckedReader):
    """`StampedPose`s straight from the CDR bytes of PoseStamped messages (a raw subscription):
    rclpy's deserialisation builds the message, its header, stamp, pose, point and quaternion in
    Python; every controller node takes one a sample."""

    msg_type = PoseStamped

    def _parse(self, data: bytes) -> StampedPose:
        # A PoseWithCovarianceStamped begins as a PoseStamped does: header, then the pose.
        cursor = CdrCursor(data)
        stamp = cursor.stamp_ns()
        frame_id = cursor.string()
        values = cursor.float64s(7)
        return StampedPose(stamp, frame_id, values[0:3], values[3:7])

    def _from_message(self, msg: PoseStamped) -> StampedPose:
        return stamped_pose(msg)


class PoseEstimateReader(CameraPoseReader):
    """The pose of PoseWithCovarianceStamped messages (the object state estimate) as
    `StampedPose`s straight from their CDR bytes; the covariance after it is not read."""

    msg_type = PoseWithCovarianceStamped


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
CDR_LITTLE_ENDIAN = b'\x00\x01\x00\x00'


class CdrTemplate:
    """The CDR bytes (little endian) of a message whose size is fixed once its strings and
    sequence lengths are: built part by part, each primitive aligned to its size from the
    payload's start; the offsets of the parts to fill in every message are returned."""

    def __init__(self):
        self.buffer = bytearray(CDR_LITTLE_ENDIAN)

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


def joint_state_type() -> type:
    """sensor_msgs/JointState (imported where used: only the simulator's writer and reader)."""
    from sensor_msgs.msg import JointState

    return JointState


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
        t = CdrTemplate()
        t.uint32(len(names))
        for name in names:
            t.string(name)
        self._names_cdr = bytes(t.buffer[4:])
        self.exact = list(joint_state_type().get_fields_and_field_types()) == [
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
            msg = deserialize_message(data, joint_state_type())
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
        return deserialize_message(data, joint_state_type())
    sec, nanosec, position = parsed
    return JointPositions(sec * 1_000_000_000 + nanosec, position)
