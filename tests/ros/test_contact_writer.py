"""cosam_ros.cdr_writers.ContactArrayWriter (pure logic on CDR bytes): the simulator's
ContactArray bytes, written without building the message, deserialise with rclpy to the message
rclpy would have built, for any frame id, sample, stamp, number and order of contacts; the
controller's TactileReader reads them; a message the writer cannot match is built by rclpy."""

from dataclasses import dataclass, field

import numpy as np
import pytest
from rclpy.serialization import deserialize_message

from cosam_msgs.msg import ContactArray
from cosam_ros import cdr_writers
from cosam_ros.cdr import TactileReader
from cosam_ros.cdr_writers import ContactArrayWriter
from cosam_ros.conversions import time_from_sample


@dataclass
class Tactile:
    """The fields of a tactile contact (cosam_sim.simulation.TactileContact's)."""

    finger: int
    in_contact: bool
    point_world: np.ndarray
    normal_world: np.ndarray
    point_fingertip: np.ndarray
    normal_fingertip: np.ndarray
    force_contact: np.ndarray
    contact_coordinates: np.ndarray = field(default_factory=lambda: np.zeros(5))
    friction_use: float = 0.0
    slip_speed: float = 0.0
    object_patch: int = 0


def contacts(fingers=(1, 2, 3), seed=0) -> list:
    rng = np.random.default_rng(seed)
    return [
        Tactile(
            finger=f,
            in_contact=bool(f % 2),
            point_world=rng.normal(size=3),
            normal_world=rng.normal(size=3),
            point_fingertip=rng.normal(size=3),
            normal_fingertip=rng.normal(size=3),
            force_contact=rng.normal(size=3),
            contact_coordinates=rng.normal(size=5),
            friction_use=float(rng.uniform()),
            slip_speed=float(rng.uniform()),
            object_patch=int(rng.integers(0, 26)),
        )
        for f in fingers
    ]


@pytest.mark.parametrize('frame_id', ['', 'w', 'world', 'world_', 'a_longer_frame_name'])
@pytest.mark.parametrize('fingers', [(1, 2, 3), (3, 1, 2), (2,), ()])
def test_the_bytes_are_the_message_rclpy_would_send(frame_id, fingers):
    writer = ContactArrayWriter(frame_id)
    for k, seed in ((0, 1), (2001, 2), (123_456_789, 3)):
        given = contacts(fingers, seed)
        stamp = time_from_sample(k, 2_000_000)
        data = writer.serialize(given, k, stamp)
        assert isinstance(data, bytes) and writer.exact
        msg = deserialize_message(data, ContactArray)
        assert msg == writer.message(given, k, stamp)
        assert msg.sample == k and msg.header.frame_id == frame_id
        assert [c.finger for c in msg.contacts] == list(fingers)
        for c, g in zip(msg.contacts, given, strict=True):
            assert c.in_contact == g.in_contact and c.object_patch == g.object_patch
            np.testing.assert_array_equal(
                [c.force_contact.x, c.force_contact.y, c.force_contact.z], g.force_contact
            )
            np.testing.assert_array_equal(c.contact_coordinates, g.contact_coordinates)
            assert c.slip_speed == g.slip_speed


def test_the_controller_reads_the_written_bytes():
    writer, reader = ContactArrayWriter('world'), TactileReader()
    given = contacts((1, 2, 3), seed=4)
    for k in (5, 6):
        readings = reader.read(writer.serialize(given, k, time_from_sample(k, 2_000_000)))
        assert reader.exact and readings.stamp_ns == k * 2_000_000
        np.testing.assert_array_equal(readings.forces, [g.force_contact for g in given])
        assert list(readings.in_contact) == [True, False, True]


def test_bytes_that_do_not_decode_to_rclpys_message_switch_the_writer_to_rclpy(monkeypatch):
    # As if the writer's layout were wrong: its first message decodes to another message.
    real = cdr_writers.deserialize_message

    def decoded_wrong(data, msg_type):
        msg = real(data, msg_type)
        msg.contacts[0].point_world.x += 1.0
        return msg

    monkeypatch.setattr(cdr_writers, 'deserialize_message', decoded_wrong)
    writer = ContactArrayWriter('world')
    given = contacts((1, 2, 3), seed=5)
    stamp = time_from_sample(7, 2_000_000)
    first = writer.serialize(given, 7, stamp)
    assert not writer.exact
    assert isinstance(first, ContactArray) and first == writer.message(given, 7, stamp)
    assert isinstance(writer.serialize(given, 8, stamp), ContactArray)


def test_a_definition_the_writer_does_not_know_is_built_by_rclpy(monkeypatch):
    monkeypatch.setattr(cdr_writers, '_CONTACT_FLOATS', cdr_writers._CONTACT_FLOATS[:-1])
    writer = ContactArrayWriter('world')
    assert not writer.exact
    assert isinstance(
        writer.serialize(contacts(), 3, time_from_sample(3, 2_000_000)), ContactArray
    )
