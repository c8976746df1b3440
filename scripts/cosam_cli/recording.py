"""Read a recording (MCAP, as `cosam record` writes it) into numpy time series for plots.

Streaming read with CRC checks, so a truncated or damaged file yields what precedes the damage
(and says so); messages are decoded with mcap_ros2 from the schemas in the file, each topic when
it is first used (`DecodedTopics`). The tactile contacts, two streams at 1/T0 of three nested
contacts each, are read as arrays straight from their bytes where every message has the same
layout (`contacts_of`), checked against mcap_ros2's decoding of the first and the last.
"""

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
import struct
from typing import Optional

from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import zstandard

from cosam_core.exceptions import InvalidInputError
from cosam_ros import topics
from cosam_ros.cdr import CDR_LITTLE_ENDIAN, CdrCursor, ContactArrayLayout
from cosam_ros.model import parse_model_message

from .graph import CliError

MAGIC = b'\x89MCAP0\r\n'
CONTACTS = topics.CONTACTS
TRUTH_CONTACTS = topics.GROUND_TRUTH_CONTACTS
TRUTH_POSE = topics.GROUND_TRUTH_OBJECT_POSE
OBJECT_POSE = topics.OBJECT_POSE
GRASP_FORCES = topics.GRASP_FORCES
STATUS = topics.STATUS
PATH = topics.PATH
MODEL = topics.MODEL
OBJECT_POSE_ESTIMATE = topics.OBJECT_POSE_ESTIMATE
TOPICS = (
    CONTACTS,
    TRUTH_CONTACTS,
    TRUTH_POSE,
    OBJECT_POSE,
    OBJECT_POSE_ESTIMATE,
    GRASP_FORCES,
    STATUS,
    PATH,
    MODEL,
)
FORCES_PER_MODEL = {0: 1, 1: 3, 2: 4}  # GraspForces.contact_models -> entries of x per contact
# What a damaged file raises while streamed: bad records, and a chunk that does not decompress
# (the chunk CRC is over the decompressed bytes, so zstd or lz4 fails first; lz4 raises
# RuntimeError).
DAMAGE_ERRORS = (
    McapError,
    EOFError,
    ValueError,
    IndexError,
    KeyError,
    struct.error,
    zstandard.ZstdError,
    RuntimeError,
)


@dataclass
class Raw:
    """The readable part of a file: raw messages of the wanted topics."""

    messages: dict = field(default_factory=dict)  # topic -> [(schema, log_time_ns, data)]
    total: int = 0  # messages of every topic
    damage: Optional[str] = None  # why reading stopped early, if it did


def read_raw(path: Path, topics: tuple = TOPICS) -> Raw:
    """Stream `path`; CliError if it is not MCAP or nothing can be read."""
    try:
        with open(path, 'rb') as f:
            if f.read(len(MAGIC)) != MAGIC:
                raise CliError(
                    f'{path} is not an MCAP file (its first bytes are not the MCAP magic)'
                )
    except OSError as exc:
        raise CliError(f'cannot read {path}: {exc.strerror or exc}') from None
    raw = Raw()
    schemas, channels = {}, {}
    footer = False
    try:
        with open(path, 'rb') as f:
            for record in StreamReader(f, validate_crcs=True).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    raw.total += 1
                    channel = channels.get(record.channel_id)
                    if channel is not None and channel.topic in topics:
                        raw.messages.setdefault(channel.topic, []).append(
                            (schemas.get(channel.schema_id), record.log_time, record.data)
                        )
                elif isinstance(record, Footer):
                    footer = True
    except DAMAGE_ERRORS as exc:
        raw.damage = f'{type(exc).__name__}: {exc}'.splitlines()[0][:160]
    if raw.damage is None and not footer:
        raw.damage = 'no footer (the recorder did not finish the file)'
    if raw.damage and raw.total == 0 and not channels:
        raise CliError(
            f'nothing readable in {path}: it is truncated or damaged at the start ({raw.damage})'
        )
    return raw


def _stamp(header) -> float:
    return header.stamp.sec + 1e-9 * header.stamp.nanosec


def series_times(stamps: np.ndarray, log_times: list) -> np.ndarray:
    """The times [s] of a topic's messages: their header stamps, or where every stamp is zero
    (a message without a header, a publisher that leaves it unset) the log times [ns] from the
    first."""
    if stamps.size and not np.any(stamps):
        return 1e-9 * (np.array(log_times, dtype=float) - log_times[0])
    return stamps


class Decoded:
    """Messages of one topic decoded with mcap_ros2; `times` [s] from the header stamps (log
    times, from the first, when the stamps are all zero)."""

    def __init__(self, entries: list, notes: list, topic: str):
        self.messages, log_times = [], []
        self.times = np.zeros(0)
        factory = DecoderFactory()
        decoders = {}
        for schema, log_time, data in entries:
            if schema is None:
                continue
            decoder = decoders.get(schema.id)
            if decoder is None:
                try:
                    decoder = decoders[schema.id] = factory.decoder_for('cdr', schema)
                except Exception as exc:  # mcap_ros2 raises several types on a bad schema
                    notes.append(f'{topic} not decoded: schema {schema.name}: {exc}')
                    return
            try:
                self.messages.append(decoder(data))
            except Exception as exc:  # a damaged message: keep the others
                notes.append(f'{topic}: a message failed to decode ({exc})')
                continue
            log_times.append(log_time)
        stamps = np.array(
            [_stamp(m.header) if hasattr(m, 'header') else 0.0 for m in self.messages]
        )
        self.times = series_times(stamps, log_times)

    def __len__(self) -> int:
        return len(self.messages)


class DecodedTopics(Mapping):
    """topic -> `Decoded` of a `Raw` read, each topic decoded when first asked for (a figure
    that is not drawn does not pay for its topics); a topic with no decodable message is
    absent. Decoding notes go to `notes`."""

    def __init__(self, raw: Raw, notes: list):
        self.raw = raw
        self.notes = notes
        self._decoded: dict = {}

    def _get(self, topic: str) -> Optional[Decoded]:
        if topic not in self._decoded:
            entries = self.raw.messages.get(topic)
            decoded = Decoded(entries, self.notes, topic) if entries else None
            self._decoded[topic] = decoded if decoded is not None and len(decoded) else None
        return self._decoded[topic]

    def __getitem__(self, topic: str) -> Decoded:
        decoded = self._get(topic) if isinstance(topic, str) else None
        if decoded is None:
            raise KeyError(topic)
        return decoded

    def __contains__(self, topic) -> bool:
        return isinstance(topic, str) and self._get(topic) is not None

    def __iter__(self) -> Iterator[str]:
        return iter([t for t in self.raw.messages if t in self])

    def __len__(self) -> int:
        return sum(1 for _ in self)


@dataclass
class Contacts:
    """Per-sample contact data, fingers in message order."""

    times: np.ndarray  # (N,) [s]
    fingers: list  # finger numbers
    eta: np.ndarray  # (N, F, 5) contact coordinates [rad]
    points: np.ndarray  # (N, F, 3) contact points, world [m]
    forces: np.ndarray  # (N, F, 3) force in the contact frame [N]
    in_contact: np.ndarray  # (N, F) bool


def contacts_series(decoded: Decoded) -> Optional[Contacts]:
    """Contact series from ContactArray messages with a constant number of contacts."""
    rows = [
        (t, m)
        for t, m in zip(decoded.times, decoded.messages, strict=True)
        if len(m.contacts) == 3
    ]
    if not rows:
        return None
    times = np.array([t for t, _ in rows])
    fingers = [int(c.finger) for c in rows[0][1].contacts]
    eta = np.array([[list(c.contact_coordinates) for c in m.contacts] for _, m in rows])
    points = np.array(
        [
            [[c.point_world.x, c.point_world.y, c.point_world.z] for c in m.contacts]
            for _, m in rows
        ]
    )
    forces = np.array(
        [
            [[c.force_contact.x, c.force_contact.y, c.force_contact.z] for c in m.contacts]
            for _, m in rows
        ]
    )
    touching = np.array([[bool(c.in_contact) for c in m.contacts] for _, m in rows])
    return Contacts(times, fingers, eta, points, forces, touching)


# The Contact fields the series takes, with their element type and count.
CONTACT_FIELDS = {
    'finger': ('u1', 1),
    'in_contact': ('u1', 1),
    'contact_coordinates': ('<f8', 5),
    'point_world': ('<f8', 3),
    'force_contact': ('<f8', 3),
}
CONTACT_ARRAY_SCHEMA = 'cosam_msgs/msg/ContactArray'


def contacts_of(decoded: DecodedTopics, topic: str) -> Optional[Contacts]:
    """The contact series of a ContactArray topic: `contacts_from_bytes` where it applies,
    else `contacts_series` of its decoded messages; None if it has none of three contacts."""
    entries = decoded.raw.messages.get(topic)
    if not entries:
        return None
    fast = contacts_from_bytes(entries)
    if fast is not None:
        return fast
    messages = decoded.get(topic)
    return contacts_series(messages) if messages is not None else None


def contacts_from_bytes(entries: list) -> Optional[Contacts]:
    """`contacts_series` of ContactArray messages [(schema, log time [ns], CDR bytes)] read as
    numpy columns of their bytes, or None where that does not apply: a schema other than this
    package's ContactArray, messages of different lengths or layouts (frame id, number of
    contacts), other than three contacts, or a first or last message that reads otherwise than
    mcap_ros2 decodes it."""
    if not entries:
        return None
    layout = ContactArrayLayout(tuple(CONTACT_FIELDS))
    equal = _equal_rows(entries, CONTACT_ARRAY_SCHEMA) if layout.known else None
    if equal is None:
        return None
    rows, _ = equal
    try:
        _, _, _, _, elements = layout.parse(entries[0][2])
    except (ValueError, struct.error):
        return None
    if len(elements) != 3:
        return None
    # The same number of contacts in every message too: the same layout (the sample number and
    # the alignment padding before it, which rclpy leaves unset, may differ).
    start = 4 + elements[0][0]
    if np.any(rows[:, start - 4 : start] != rows[0, start - 4 : start]):
        return None

    def column(offset: int, dtype: str, count: int = 1) -> np.ndarray:
        size = np.dtype(dtype).itemsize * count
        return rows[:, 4 + offset : 4 + offset + size].copy().view(dtype)

    stamps = _stamps(rows, entries)
    per_contact = [
        [
            column(pos + o, dtype, n)
            for o, (dtype, n) in zip(offsets, CONTACT_FIELDS.values(), strict=True)
        ]
        for pos, offsets in elements
    ]
    finger, flag, eta, point, force = (np.stack(f, axis=1) for f in zip(*per_contact, strict=True))
    contacts = Contacts(
        stamps,
        [int(f) for f in finger[0, :, 0]],
        eta,
        point,
        force,
        flag[..., 0] != 0,
    )
    reference = contacts_series(Decoded([entries[0], entries[-1]], [], CONTACT_ARRAY_SCHEMA))
    ends = [0, len(entries) - 1]
    if (
        reference is None
        or reference.fingers != contacts.fingers
        or not all(
            np.array_equal(getattr(reference, name), getattr(contacts, name)[ends], equal_nan=True)
            for name in ('times', 'eta', 'points', 'forces', 'in_contact')
        )
    ):
        return None
    return contacts


def recorded_models(decoded: Optional[Decoded], notes: list) -> list:
    """[(node name, cosam_core.model.Model)] of the /cosam/model messages, first heard first,
    one per node; a message that does not hold a valid model is left out with a note."""
    models = {}
    for msg in decoded.messages if decoded is not None else ():
        try:
            name, model = parse_model_message(msg)
        except InvalidInputError as error:
            notes.append(f'{MODEL}: a message left out ({error})')
            continue
        models.setdefault(name, model)
    return list(models.items())


def pose_series(decoded: Decoded) -> tuple:
    """(times (N,) [s], positions (N, 3) [m], quaternions (N, 4) xyzw)."""
    values = np.array([_pose_values(m.pose) for m in decoded.messages]).reshape(-1, 7)
    return decoded.times, values[:, 0:3], values[:, 3:7]


def _pose_values(pose) -> list:
    """[x, y, z, qx, qy, qz, qw] of a geometry_msgs/Pose (as decoded)."""
    p, o = pose.position, pose.orientation
    return [p.x, p.y, p.z, o.x, o.y, o.z, o.w]


def _estimate_values(msg) -> list:
    """The pose's 7 values and the 36 of the covariance of a PoseWithCovarianceStamped."""
    return _pose_values(msg.pose.pose) + list(msg.pose.covariance)


POSE_STAMPED_SCHEMA = 'geometry_msgs/msg/PoseStamped'
POSE_WITH_COVARIANCE_SCHEMA = 'geometry_msgs/msg/PoseWithCovarianceStamped'


def poses_of(decoded: DecodedTopics, topic: str) -> Optional[tuple]:
    """`pose_series` of a PoseStamped topic, read from the bytes where that applies
    (`stamped_doubles_from_bytes`); None without messages."""
    entries = decoded.raw.messages.get(topic)
    if not entries:
        return None
    fast = stamped_doubles_from_bytes(
        entries, POSE_STAMPED_SCHEMA, 7, lambda m: _pose_values(m.pose)
    )
    if fast is not None:
        times, values = fast
        return times, values[:, 0:3], values[:, 3:7]
    return pose_series(decoded[topic]) if topic in decoded else None


def estimates_of(decoded: DecodedTopics, topic: str) -> Optional[tuple]:
    """(times (N,) [s], positions (N, 3) [m], quaternions (N, 4) xyzw, covariances (N, 6, 6))
    of a PoseWithCovarianceStamped topic (read from the bytes where that applies); None
    without messages."""
    entries = decoded.raw.messages.get(topic)
    if not entries:
        return None
    fast = stamped_doubles_from_bytes(
        entries,
        POSE_WITH_COVARIANCE_SCHEMA,
        43,
        _estimate_values,
    )
    if fast is None:
        if topic not in decoded:
            return None
        messages = decoded[topic]
        times = messages.times
        values = np.array([_estimate_values(m) for m in messages.messages]).reshape(-1, 43)
    else:
        times, values = fast
    return times, values[:, 0:3], values[:, 3:7], values[:, 7:43].reshape(-1, 6, 6)


def stamped_doubles_from_bytes(
    entries: list, schema_name: str, count: int, reference: Callable
) -> Optional[tuple]:
    """(times (N,) [s], values (N, count)) of messages [(schema, log time [ns], CDR bytes)] of
    a std_msgs/Header followed by `count` float64 (PoseStamped: 7, PoseWithCovarianceStamped:
    43), read as numpy columns of their bytes; `reference(msg)`: the values of a message as
    mcap_ros2 decodes it, for the check. None where this does not apply: another schema,
    messages of other lengths or frame ids, or a first or last message that reads otherwise
    than mcap_ros2 decodes it."""
    equal = _equal_rows(entries, schema_name)
    if equal is None:
        return None
    rows, header_end = equal
    start = header_end + -(header_end - 4) % 8  # the float64 aligned in the payload
    if rows.shape[1] != start + 8 * count:
        return None
    values = rows[:, start:].copy().view('<f8')
    times = _stamps(rows, entries)
    ends = [0, len(entries) - 1]
    check = Decoded([entries[0], entries[-1]], [], schema_name)
    if len(check) != 2 or not np.array_equal(check.times, times[ends]):
        return None
    expected = np.array([reference(m) for m in check.messages], dtype=float)
    if not np.array_equal(expected, values[ends], equal_nan=True):
        return None
    return times, values


def _equal_rows(entries: list, schema_name: str) -> Optional[tuple]:
    """(rows, header end): the messages' CDR bytes as rows (N, L) of uint8 and the offset just
    after their std_msgs/Header's frame id, when all are of the schema named schema_name,
    little-endian CDR, L bytes long and of the same frame id; else None."""
    if not entries:
        return None
    schema = entries[0][0]
    if schema is None or schema.name != schema_name:
        return None
    length = len(entries[0][2])
    if length < 16 or any(
        e[0] is not schema and (e[0] is None or e[0].id != schema.id) or len(e[2]) != length
        for e in entries
    ):
        return None
    try:
        cursor = CdrCursor(entries[0][2])
        cursor.stamp_ns()
        cursor.string()
    except (ValueError, struct.error, UnicodeDecodeError):
        return None
    header_end = 4 + cursor.pos
    rows = np.frombuffer(b''.join(e[2] for e in entries), dtype=np.uint8).reshape(len(entries), -1)
    # The encapsulation, and the frame id with its length (the stamps between them differ).
    same = np.concatenate([rows[:, 0:4], rows[:, 12:header_end]], axis=1)
    if np.any(same != same[0]) or bytes(rows[0, 0:4]) != CDR_LITTLE_ENDIAN:
        return None
    return rows, header_end


def _stamps(rows: np.ndarray, entries: list) -> np.ndarray:
    """The header stamps [s] of CDR rows (`Decoded.times`: the log times from the first when
    the stamps are all zero)."""
    stamps = rows[:, 4:8].copy().view('<i4')[:, 0] + 1e-9 * rows[:, 8:12].copy().view('<u4')[:, 0]
    return series_times(stamps, [e[1] for e in entries])


def index_at_or_after(series_times: np.ndarray, times: np.ndarray) -> np.ndarray:
    """For each of times [s], the index of the first sample of series_times (sorted) at or
    after it, the last sample where none is: the sample to compare a message of another topic
    with (its own time, else the next recorded)."""
    return np.clip(np.searchsorted(series_times, times), 0, len(series_times) - 1)


def index_at_or_before(series_times: np.ndarray, times: np.ndarray) -> np.ndarray:
    """For each of times [s], the index of the last sample of series_times (sorted) at or
    before it, the first sample where none is: the state a series held at that time."""
    index = np.searchsorted(series_times, times, side='right') - 1
    return np.clip(index, 0, len(series_times) - 1)


@dataclass
class EstimateErrors:
    """The object state estimate against the ground truth at the estimate's samples."""

    times: np.ndarray  # (N,) [s]
    position: np.ndarray  # (N, 3) estimate - truth, world frame [m]
    orientation: np.ndarray  # (N, 3) rotation vector of R_est R_trueᵀ, world axes [rad]
    sigma: np.ndarray  # (N, 6) the estimate's standard deviations (covariance diagonal)

    def summary(self) -> dict:
        """Median and max of the position [m] and orientation [rad] error sizes."""
        position = np.linalg.norm(self.position, axis=1)
        angle = np.linalg.norm(self.orientation, axis=1)
        return {
            'position_median': float(np.median(position)),
            'position_max': float(np.max(position)),
            'orientation_median': float(np.median(angle)),
            'orientation_max': float(np.max(angle)),
        }


def estimate_errors(estimate: Optional[tuple], truth: Optional[tuple]) -> Optional[EstimateErrors]:
    """The errors of the object state estimate (`estimates_of` /object/pose_estimate) against
    the ground truth pose (`poses_of`) at the same (or the next recorded) time; None if either
    is missing or empty."""
    if estimate is None or truth is None or not len(estimate[0]) or not len(truth[0]):
        return None
    import pinocchio as pin

    t_est, p_est, q_est, covariance = estimate
    t_truth, p_truth, q_truth = truth
    index = index_at_or_after(t_truth, t_est)

    def rotation(x, y, z, w) -> np.ndarray:
        return pin.Quaternion(w, x, y, z).normalized().matrix()

    orientation = np.array(
        [
            pin.log3(rotation(*q) @ rotation(*q_truth[i]).T)
            for q, i in zip(q_est.tolist(), index, strict=True)
        ]
    )
    variances = np.diagonal(covariance, axis1=1, axis2=2)
    return EstimateErrors(
        t_est, p_est - p_truth[index], orientation, np.sqrt(np.maximum(variances, 0.0))
    )


def desired_forces(decoded: Decoded) -> tuple:
    """(times (N,) [s], normal (N, 3) [N], tangential (N, 3) [N]) of GraspForces, per contact;
    NaN where a message does not hold three contacts."""
    normal = np.full((len(decoded), 3), np.nan)
    tangential = np.full((len(decoded), 3), np.nan)
    for row, msg in enumerate(decoded.messages):
        models = list(msg.contact_models) or [1] * (len(msg.contact_forces) // 3)
        sizes = [FORCES_PER_MODEL.get(int(m), 3) for m in models]
        x = np.asarray(msg.contact_forces, dtype=float)
        if len(sizes) != 3 or sum(sizes) != x.size:
            continue
        start = 0
        for i, size in enumerate(sizes):
            xi = x[start : start + size]
            start += size
            if size == 1:
                normal[row, i], tangential[row, i] = xi[0], 0.0
            else:
                normal[row, i] = xi[2]
                tangential[row, i] = float(np.hypot(xi[0], xi[1]))
    return decoded.times, normal, tangential
