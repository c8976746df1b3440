"""Read a recording (MCAP, as `cosam record` writes it) into numpy time series for plots.

Streaming read with CRC checks, so a truncated or damaged file yields what precedes the damage
(and says so); messages are decoded with mcap_ros2 from the schemas in the file.
"""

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


class Decoded:
    """Messages of one topic decoded with mcap_ros2; `times` [s] from the header stamps (log
    times, from the first, when the stamps are all zero)."""

    def __init__(self, entries: list, notes: list, topic: str):
        self.messages, log_times = [], []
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
        if stamps.size and not np.any(stamps):
            stamps = 1e-9 * (np.array(log_times, dtype=float) - log_times[0])
        self.times = stamps

    def __len__(self) -> int:
        return len(self.messages)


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
    positions = np.array(
        [[m.pose.position.x, m.pose.position.y, m.pose.position.z] for m in decoded.messages]
    ).reshape(-1, 3)
    quats = np.array(
        [
            [
                m.pose.orientation.x,
                m.pose.orientation.y,
                m.pose.orientation.z,
                m.pose.orientation.w,
            ]
            for m in decoded.messages
        ]
    ).reshape(-1, 4)
    return decoded.times, positions, quats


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


def estimate_errors(estimate: Decoded, truth: Decoded) -> Optional[EstimateErrors]:
    """The errors of /object/pose_estimate (PoseWithCovarianceStamped) against the ground
    truth pose at the same (or the next recorded) time; None if either is empty."""
    if not len(estimate) or not len(truth):
        return None
    import pinocchio as pin

    t_truth, p_truth, q_truth = pose_series(truth)
    index = index_at_or_after(t_truth, estimate.times)
    poses = [m.pose.pose for m in estimate.messages]
    p_est = np.array([[p.position.x, p.position.y, p.position.z] for p in poses])

    def rotation(x, y, z, w) -> np.ndarray:
        return pin.Quaternion(w, x, y, z).normalized().matrix()

    orientation = np.array(
        [
            pin.log3(
                rotation(p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)
                @ rotation(*q_truth[i]).T
            )
            for p, i in zip(poses, index, strict=True)
        ]
    )
    variances = np.array(
        [np.diag(np.reshape(m.pose.covariance, (6, 6))) for m in estimate.messages]
    )
    return EstimateErrors(
        estimate.times, p_est - p_truth[index], orientation, np.sqrt(np.maximum(variances, 0.0))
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
