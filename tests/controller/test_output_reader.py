"""cosam_controller.messages.BlockOutputReader (pure logic on CDR bytes): compliant motion
control's reading of the upstream blocks' messages gives what rclpy's deserialisation and the
`*_of` functions give, and leaves to them every message it does not read exactly."""

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from cosam_controller.messages import (
    BlockOutputReader,
    ContactRatesOutput,
    GraspForcesOutput,
    ObjectTwistOutput,
    contact_rates_of,
    contact_velocities_message,
    grasp_forces_of,
    outputs_equal,
    twist_of,
)
from cosam_msgs.msg import ContactVelocity, GraspForces
from cosam_ros.cdr_writers import TwistStampedWriter, sample_stamp
from cosam_ros.conversions import time_from_sample

PERIOD_NS = 2_000_000  # T0 [ns]
JOINTS = [f'finger{f}_joint{j}' for f in (1, 2, 3) for j in (1, 2, 3, 4)]


def twist(k: int, values=None):
    rng = np.random.default_rng(k)
    v = rng.normal(size=6) if values is None else np.asarray(values, dtype=float)
    return TwistStampedWriter('ball').message(v, *sample_stamp(k, PERIOD_NS))


def rates(k: int):
    r = np.random.default_rng(k).normal(size=(3, 5))
    return contact_velocities_message(r, k, time_from_sample(k, PERIOD_NS), 'ball', False)


def forces(k: int, feasible: bool = True):
    rng = np.random.default_rng(k)
    msg = GraspForces(sample=k, feasible=feasible, held=not feasible)
    msg.header.stamp = time_from_sample(k, PERIOD_NS)
    msg.header.frame_id = 'ball'
    msg.contact_models = [GraspForces.CONTACT_POINT_WITH_FRICTION] * 3
    msg.contact_forces = rng.normal(size=9).tolist()
    msg.joint_names = JOINTS
    msg.joint_efforts = rng.normal(size=12).tolist()
    msg.object_wrench.force.x = 1.5
    msg.desired_wrench.torque.z = -0.25
    msg.friction_margins = [0.1, 0.2, 0.3]
    msg.friction_margin = 0.1
    msg.objective = 'min_force'
    msg.solver_status = 'daqp-direct: solved'
    msg.solve_time = 1e-4
    return msg


CASES = [
    (twist, ObjectTwistOutput, twist_of),
    (rates, ContactRatesOutput, contact_rates_of),
    (forces, GraspForcesOutput, grasp_forces_of),
]


@pytest.mark.parametrize('make, output_type, of', CASES)
def test_outputs_read_from_the_bytes_equal_rclpys(make, output_type, of):
    reader = BlockOutputReader(type(make(0)), PERIOD_NS)
    first = reader.read(serialize_message(make(7)))
    assert isinstance(first, type(make(0)))  # the first one through rclpy, compared
    assert reader.exact
    for k in (8, 9, 1000):
        msg = make(k)
        got = reader.read(serialize_message(msg))
        assert isinstance(got, output_type) and got.sample == k
        assert outputs_equal(of(got), of(msg))


def test_a_stamp_off_the_sample_grid_is_sample_minus_one():
    reader = BlockOutputReader(type(twist(0)), PERIOD_NS)
    reader.read(serialize_message(twist(1)))
    msg = twist(3)
    msg.header.stamp.nanosec += 1
    assert reader.read(serialize_message(msg)).sample == -1


def test_what_the_reader_does_not_read_exactly_is_left_to_rclpy():
    reader = BlockOutputReader(type(twist(0)), PERIOD_NS)
    reader.read(serialize_message(twist(1)))
    bad = reader.read(serialize_message(twist(2, [0.0, float('nan'), 0, 0, 0, 0])))
    assert not isinstance(bad, ObjectTwistOutput)  # the message: twist_of refuses it
    with pytest.raises(ValueError, match='not finite'):
        twist_of(bad)
    swapped = rates(3)
    swapped.contacts = [swapped.contacts[1], swapped.contacts[0], swapped.contacts[2]]
    reader = BlockOutputReader(type(swapped), PERIOD_NS)
    reader.read(serialize_message(rates(1)))
    got = reader.read(serialize_message(swapped))
    assert not isinstance(got, ContactRatesOutput)
    np.testing.assert_array_equal(contact_rates_of(got), contact_rates_of(rates(3)))
    short = forces(4)
    short.contact_forces = short.contact_forces[:6]
    reader = BlockOutputReader(GraspForces, PERIOD_NS)
    reader.read(serialize_message(forces(1)))
    assert isinstance(reader.read(serialize_message(short)), GraspForces)
    two = rates(5)
    two.contacts = [ContactVelocity(finger=1), ContactVelocity(finger=2)]
    assert not isinstance(reader_for(two).read(serialize_message(two)), ContactRatesOutput)


def reader_for(msg):
    reader = BlockOutputReader(type(msg), PERIOD_NS)
    reader.read(serialize_message(rates(1)))
    return reader


def test_a_reader_whose_first_reading_differs_leaves_every_message_to_rclpy(monkeypatch):
    from cosam_controller import messages  # noqa: PLC0415

    reader = BlockOutputReader(type(twist(0)), PERIOD_NS)
    wrong = messages._twist_fields

    def off_by_one(cursor):
        stamp, kind, (values,) = wrong(cursor)
        return stamp, kind, (values + 1.0,)

    monkeypatch.setitem(reader.__dict__, '_fields', off_by_one)
    reader.read(serialize_message(twist(1)))
    assert not reader.exact
    assert not isinstance(reader.read(serialize_message(twist(2))), ObjectTwistOutput)
