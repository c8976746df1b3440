"""The recording's series read as numpy columns of the messages' bytes (`cosam_cli.recording`:
contacts_from_bytes, stamped_doubles_from_bytes) give exactly what mcap_ros2's decoding gives,
and leave a topic to that decoding where they do not apply (other lengths or frame ids, another
schema, a message that reads otherwise)."""

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from mcap.records import Schema
import numpy as np
import pytest
from rclpy.serialization import serialize_message

from cosam_cli import recording as rec
from cosam_cli.ros2msg import full_definition
from cosam_msgs.msg import Contact, ContactArray

COUNT = 40


def schema(type_name: str, schema_id: int = 1) -> Schema:
    return Schema(
        id=schema_id,
        name=type_name,
        encoding='ros2msg',
        data=full_definition(type_name).encode(),
    )


def contact_entries(
    rng: np.random.Generator, frame_id: str = 'world', fingers=(1, 2, 3), stamped: bool = True
) -> list:
    """(schema, log time [ns], CDR bytes) of COUNT ContactArrays, one contact per finger."""
    s = schema(rec.CONTACT_ARRAY_SCHEMA)
    entries = []
    for k in range(COUNT):
        msg = ContactArray(sample=k)
        if stamped:
            msg.header.stamp.sec, msg.header.stamp.nanosec = k // 500, (k % 500) * 2_000_000
        msg.header.frame_id = frame_id
        for finger in fingers:
            c = Contact(finger=finger, in_contact=bool(rng.random() < 0.8))
            c.contact_coordinates = rng.normal(size=5).tolist()
            c.point_world.x, c.point_world.y, c.point_world.z = rng.normal(size=3)
            c.force_contact.x, c.force_contact.y, c.force_contact.z = rng.normal(size=3)
            c.friction_use = float(rng.random())
            msg.contacts.append(c)
        entries.append((s, 1000 + k, serialize_message(msg)))
    return entries


def pose_entries(rng: np.random.Generator, covariance: bool = False) -> list:
    type_name = rec.POSE_WITH_COVARIANCE_SCHEMA if covariance else rec.POSE_STAMPED_SCHEMA
    s = schema(type_name)
    entries = []
    for k in range(COUNT):
        msg = PoseWithCovarianceStamped() if covariance else PoseStamped()
        msg.header.stamp.sec, msg.header.stamp.nanosec = 3, k * 2_000_000
        msg.header.frame_id = 'world'
        pose = msg.pose.pose if covariance else msg.pose
        pose.position.x, pose.position.y, pose.position.z = rng.normal(size=3)
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        o = pose.orientation
        o.x, o.y, o.z, o.w = q
        if covariance:
            msg.pose.covariance = rng.random(36).tolist()
        entries.append((s, k, serialize_message(msg)))
    return entries


def decoded_topics(topic: str, entries: list) -> rec.DecodedTopics:
    return rec.DecodedTopics(rec.Raw(messages={topic: entries}, total=len(entries)), [])


def assert_same_contacts(a: rec.Contacts, b: rec.Contacts) -> None:
    assert a.fingers == b.fingers
    for name in ('times', 'eta', 'points', 'forces', 'in_contact'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def with_padding(data: bytes, frame_id: str, fill: int) -> bytes:
    """The message's bytes with its alignment padding after the frame id set to `fill`."""
    end = 16 + len(frame_id) + 1  # encapsulation, stamp, length, the string and its NUL
    padding = -(end - 4) % 8
    return data[:end] + bytes([fill]) * padding + data[end + padding :]


@pytest.mark.parametrize('frame_id', ['', 'w', 'world', 'object_frame'])
@pytest.mark.parametrize('stamped', [True, False])
def test_contacts_from_bytes_are_the_decoded_contacts(frame_id, stamped):
    rng = np.random.default_rng(1)
    entries = contact_entries(rng, frame_id, stamped=stamped)
    # Padding bytes as they come (rclpy leaves them unset): they may differ between messages.
    entries = [(sc, t, with_padding(d, frame_id, i % 256)) for i, (sc, t, d) in enumerate(entries)]
    fast = rec.contacts_from_bytes(entries)
    assert fast is not None and fast.eta.shape == (COUNT, 3, 5)
    expected = rec.contacts_series(rec.Decoded(entries, [], 'contacts'))
    assert_same_contacts(fast, expected)
    assert np.any(fast.in_contact) and not np.all(fast.in_contact)
    if not stamped:  # all stamps zero: the log times from the first
        np.testing.assert_allclose(fast.times, 1e-9 * np.arange(COUNT))


@pytest.mark.parametrize(
    'change', ['frame_id', 'same_length_frame_id', 'two_contacts', 'all_two_contacts', 'schema']
)
def test_contacts_of_other_layouts_are_decoded(change):
    rng = np.random.default_rng(2)
    entries = contact_entries(rng)
    if change == 'frame_id':  # one message longer: each is decoded on its own
        entries[-1] = contact_entries(rng, frame_id='world_longer')[-1]
    elif change == 'same_length_frame_id':
        entries[5] = contact_entries(rng, frame_id='wrldx')[5]
    elif change == 'all_two_contacts':  # the same layout, but not three contacts
        entries = contact_entries(rng, fingers=(1, 2))
        assert rec.contacts_from_bytes(entries) is None
        topics = decoded_topics('/hand/contacts', entries)
        assert rec.contacts_of(topics, '/hand/contacts') is None
        return
    elif change == 'two_contacts':
        msg = ContactArray(sample=99, contacts=[Contact(finger=1), Contact(finger=2)])
        entries.append((entries[0][0], 5000, serialize_message(msg)))
    else:
        other = Schema(id=2, name='other_msgs/msg/ContactArray', encoding='ros2msg', data=b'')
        entries = [(other, t, d) for _, t, d in entries]
    assert rec.contacts_from_bytes(entries) is None
    if change == 'schema':
        return
    series = rec.contacts_of(decoded_topics('/hand/contacts', entries), '/hand/contacts')
    expected = rec.contacts_series(rec.Decoded(entries, [], 'contacts'))
    assert_same_contacts(series, expected)


def test_poses_and_estimates_from_bytes_are_the_decoded_ones():
    rng = np.random.default_rng(3)
    poses = pose_entries(rng)
    times, positions, quaternions = rec.poses_of(decoded_topics('/p', poses), '/p')
    expected = rec.pose_series(rec.Decoded(poses, [], 'p'))
    for a, b in zip((times, positions, quaternions), expected, strict=True):
        np.testing.assert_array_equal(a, b)
    estimates = pose_entries(rng, covariance=True)
    assert (
        rec.stamped_doubles_from_bytes(
            estimates, rec.POSE_WITH_COVARIANCE_SCHEMA, 43, lambda m: [0.0] * 43
        )
        is None  # a reference that reads otherwise: left to the decoding
    )
    fast = rec.estimates_of(decoded_topics('/e', estimates), '/e')
    decoded = rec.Decoded(estimates, [], 'e')
    values = np.array(
        [rec._pose_values(m.pose.pose) + list(m.pose.covariance) for m in decoded.messages]
    )
    expected = (decoded.times, values[:, 0:3], values[:, 3:7], values[:, 7:].reshape(-1, 6, 6))
    for a, b in zip(fast, expected, strict=True):
        np.testing.assert_array_equal(a, b)
    # One message of another frame id: every message decoded, the same series.
    estimates[3] = (estimates[3][0], 3, serialize_message(PoseWithCovarianceStamped()))
    assert (
        rec.stamped_doubles_from_bytes(estimates, rec.POSE_WITH_COVARIANCE_SCHEMA, 43, list)
        is None
    )
    t, p, q, covariance = rec.estimates_of(decoded_topics('/e', estimates), '/e')
    assert t.shape == (COUNT,) and np.all(covariance[3] == 0.0)


def test_decoded_topics_decode_only_what_is_asked_for():
    rng = np.random.default_rng(4)
    raw = rec.Raw(messages={'/a': pose_entries(rng), '/b': pose_entries(rng)}, total=2 * COUNT)
    topics = rec.DecodedTopics(raw, [])
    assert len(topics['/a']) == COUNT
    assert set(topics._decoded) == {'/a'}
    assert '/c' not in topics and topics.get('/c') is None
    assert sorted(topics) == ['/a', '/b'] and len(topics) == 2
