"""Conversions between the controller's messages and the block logic's numpy values."""

from geometry_msgs.msg import TwistStamped
import numpy as np

from cosam_controller.blocks import DesiredPath
from cosam_core.exceptions import InvalidInputError
from cosam_msgs.msg import ContactArray, ContactVelocities, ContactVelocity, GraspPath
from cosam_ros.conversions import array3, nanoseconds, se3_from_pose


def desired_path(msg: GraspPath, sample_period_ns: int, joint_names: list) -> DesiredPath:
    """A GraspPath message as a DesiredPath; InvalidInputError when it does not fit this graph.

    The path must be sampled at this graph's T0 and name the hand's joints; its start time is
    rounded to the nearest control sample.
    """
    period_ns = int(round(msg.sample_period * 1e9))
    if period_ns != sample_period_ns:
        raise InvalidInputError(f'path sampled at {msg.sample_period} s, the graph runs at '
                                f'{sample_period_ns * 1e-9} s')
    if not msg.configurations:
        raise InvalidInputError('path has no configurations')
    if list(msg.joint_names) != list(joint_names):
        raise InvalidInputError('path joint names do not match the hand')
    start_sample = int(round(nanoseconds(msg.start_time) / sample_period_ns))
    poses, etas, thetas, wrenches = [], [], [], []
    for c in msg.configurations:
        poses.append(se3_from_pose(c.object_pose))
        eta = np.asarray(c.contact_coordinates, dtype=float)
        theta = np.asarray(c.joint_positions, dtype=float)
        if eta.size != 15 or theta.size != len(joint_names):
            raise InvalidInputError('path configuration has the wrong number of coordinates')
        etas.append(eta.reshape(3, 5))
        thetas.append(theta)
        w = c.object_wrench
        wrenches.append([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z])
    return DesiredPath(int(msg.path_id), start_sample, poses, np.array(etas), np.array(thetas),
                       np.array(wrenches), contacts_free=bool(msg.contacts_free))


def contact_forces(msg: ContactArray) -> tuple:
    """(forces (3, 3) [N] in the contact frames, in_contact (3,)) in finger order 1..3."""
    if len(msg.contacts) != 3:
        raise InvalidInputError(f'expected 3 contacts, got {len(msg.contacts)}')
    ordered = sorted(msg.contacts, key=lambda c: c.finger)
    forces = np.array([array3(c.force_contact) for c in ordered])
    in_contact = np.array([bool(c.in_contact) for c in ordered])
    if not np.isfinite(forces).all():
        raise InvalidInputError('contact forces are not finite')
    return forces, in_contact


def twist_message(twist: np.ndarray, stamp, frame_id: str) -> TwistStamped:
    """V_po^d as TwistStamped: body twist of the object, in the object frame `frame_id`."""
    msg = TwistStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.twist.linear.x, msg.twist.linear.y, msg.twist.linear.z = (float(v) for v in twist[:3])
    msg.twist.angular.x, msg.twist.angular.y, msg.twist.angular.z = (float(v)
                                                                    for v in twist[3:])
    return msg


def twist_from_message(msg: TwistStamped) -> np.ndarray:
    t = msg.twist
    twist = np.array([t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y,
                      t.angular.z])
    if not np.isfinite(twist).all():
        raise InvalidInputError('object twist is not finite')
    return twist


def contact_velocities_message(rates: np.ndarray, sample: int, stamp, frame_id: str,
                               baseline: bool) -> ContactVelocities:
    msg = ContactVelocities(sample=sample, baseline=baseline)
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.contacts = [ContactVelocity(finger=i + 1, contact_coordinate_rates=np.asarray(r))
                    for i, r in enumerate(rates)]
    return msg


def contact_rates_from_message(msg: ContactVelocities) -> np.ndarray:
    ordered = sorted(msg.contacts, key=lambda c: c.finger)
    if len(ordered) != 3:
        raise InvalidInputError(f'expected 3 contact velocities, got {len(ordered)}')
    rates = np.array([np.asarray(c.contact_coordinate_rates, dtype=float) for c in ordered])
    if not np.isfinite(rates).all():
        raise InvalidInputError('contact velocities are not finite')
    return rates
