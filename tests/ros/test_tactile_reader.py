"""cosam_ros.cdr.TactileReader (pure logic on CDR bytes): the controller's contact
readings straight from serialised ContactArray messages equal those of rclpy's
deserialisation, for any frame id, finger order and bad message; an unknown layout falls back
to rclpy."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from cosam_msgs.msg import Contact, ContactArray
from cosam_ros.cdr import TactileReader
from cosam_ros.conversions import tactile_readings


def contact_array(frame_id='world', fingers=(1, 2, 3), forces=None, stamp=(3, 4_000_000)):
    rng = np.random.default_rng(len(frame_id) + sum(fingers))
    forces = rng.normal(size=(len(fingers), 3)) if forces is None else forces
    msg = ContactArray(sample=2001)
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    for finger, force in zip(fingers, forces, strict=True):
        c = Contact(finger=finger, in_contact=bool(finger % 2))
        c.force_contact.x, c.force_contact.y, c.force_contact.z = (float(v) for v in force)
        # Every other field set too, so that an offset error would show.
        c.point_world.x, c.normal_world.y, c.point_fingertip.z = 0.1 * finger, 0.2, 0.3
        c.normal_fingertip.x, c.friction_use, c.slip_speed = 0.4, 0.5, 0.6
        c.contact_coordinates = np.full(5, 0.7 * finger)
        msg.contacts.append(c)
    return msg


@pytest.mark.parametrize('frame_id', ['', 'w', 'world', 'world_', 'a_longer_frame_name'])
@pytest.mark.parametrize('fingers', [(1, 2, 3), (3, 1, 2)])
def test_readings_from_the_bytes_equal_rclpys(frame_id, fingers):
    reader = TactileReader()
    for stamp in ((3, 4_000_000), (0, 0), (12, 999_999_999)):
        msg = contact_array(frame_id, fingers, stamp=stamp)
        data = serialize_message(msg)
        got = reader.read(data)
        expected = tactile_readings(deserialize_message(data, ContactArray))
        assert reader.exact
        assert got.stamp_ns == stamp[0] * 1_000_000_000 + stamp[1] == expected.stamp_ns
        np.testing.assert_array_equal(got.forces, expected.forces)
        np.testing.assert_array_equal(got.in_contact, expected.in_contact)
        np.testing.assert_array_equal(got.points, expected.points)
        np.testing.assert_array_equal(got.normals, expected.normals)
        # In finger order, whatever the message's order.
        by_finger = {c.finger: c for c in msg.contacts}
        np.testing.assert_array_equal(
            got.forces,
            [
                [
                    by_finger[f].force_contact.x,
                    by_finger[f].force_contact.y,
                    by_finger[f].force_contact.z,
                ]
                for f in (1, 2, 3)
            ],
        )
        assert list(got.in_contact) == [True, False, True]
        np.testing.assert_array_equal(got.points[:, 0], [0.1 * f for f in (1, 2, 3)])
        np.testing.assert_array_equal(got.normals[:, 1], [0.2, 0.2, 0.2])


def test_a_bad_message_is_read_as_an_error_named_when_used():
    reader = TactileReader()
    reader.read(serialize_message(contact_array()))  # the first one checked against rclpy
    nan = reader.read(serialize_message(contact_array(forces=np.full((3, 3), np.nan))))
    assert nan.error == 'contact forces are not finite' and nan.forces is None
    two = reader.read(serialize_message(contact_array(fingers=(1, 2))))
    assert two.error == 'expected 3 contacts, got 2'
    with pytest.raises(Exception, match='expected 3 contacts'):
        two.checked()
    assert reader.exact


def test_a_layout_that_reads_wrong_is_caught_on_the_first_message():
    reader = TactileReader()
    layout = reader._layout  # ContactArrayLayout: drop a field from the Contact layout
    layout._layout = [(n, sizes) for n, sizes in layout._layout if n != 'point_fingertip']
    msg = contact_array(fingers=(2, 3, 1))
    got = reader.read(serialize_message(msg))
    assert not reader.exact  # its reading differed from rclpy's: rclpy's from now on
    expected = tactile_readings(msg)
    np.testing.assert_array_equal(got.forces, expected.forces)
    again = reader.read(serialize_message(msg))
    np.testing.assert_array_equal(again.forces, expected.forces)
