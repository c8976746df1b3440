"""Conversions between ROS messages and the numpy / Pinocchio values cosam_core works on.

Quaternions are checked on the way in (cosam_core.screws.checked_quaternion: near-unit ones
normalised, others rejected with InvalidInputError); frame ids are set on the way out.
"""

from dataclasses import dataclass
import math
from typing import Optional

from builtin_interfaces.msg import Time
from geometry_msgs.msg import (
    Point,
    Pose,
    PoseStamped,
    PoseWithCovarianceStamped,
    Quaternion,
    Vector3,
)
import numpy as np
import pinocchio as pin

from cosam_core.exceptions import InvalidInputError
from cosam_core.screws import checked_quaternion
from cosam_msgs.msg import Contact, ContactArray

NANOSECONDS = 1_000_000_000


def time_from_sample(sample: int, sample_period_ns: int) -> Time:
    """Stamp of control sample k: t = k T0 (eq. (11)), exact in integer nanoseconds."""
    return time_from_nanoseconds(int(sample) * int(sample_period_ns))


def time_from_nanoseconds(total: int) -> Time:
    """A stamp of `total` integer nanoseconds."""
    return Time(sec=total // NANOSECONDS, nanosec=total % NANOSECONDS)


def nanoseconds(stamp: Time) -> int:
    """A stamp as integer nanoseconds."""
    return int(stamp.sec) * NANOSECONDS + int(stamp.nanosec)


def sample_from_time(stamp: Time, sample_period_ns: int) -> int:
    """The control sample k whose stamp is `stamp`, or -1 when it is not a sample instant."""
    return sample_from_nanoseconds(nanoseconds(stamp), sample_period_ns)


def sample_from_nanoseconds(total: int, sample_period_ns: int) -> int:
    """The control sample k of a stamp of `total` nanoseconds, or -1 when it is not a sample
    instant."""
    if total % int(sample_period_ns):
        return -1
    return total // int(sample_period_ns)


def point(p: np.ndarray) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def vector3(v: np.ndarray) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def array3(v) -> np.ndarray:
    """Point or Vector3 as a (3,) array."""
    return np.array([v.x, v.y, v.z], dtype=float)


def pose_values(T: pin.SE3) -> np.ndarray:
    """A Pose's seven numbers of T: position [m], then the quaternion (x, y, z, w) of its
    rotation."""
    q = pin.Quaternion(T.rotation)
    return np.concatenate((T.translation, (q.x, q.y, q.z, q.w)))


def pose_from_se3(T: pin.SE3) -> Pose:
    """Pinocchio SE3 to a geometry_msgs/Pose (`pose_values`)."""
    x, y, z, qx, qy, qz, qw = pose_values(T).tolist()
    return Pose(position=Point(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))


def se3_as_sent(T: pin.SE3) -> pin.SE3:
    """T as a node that reads it from a Pose message of T gets it: the pose of its position and
    quaternion (`pose_values`, `se3_from_position_quaternion`), T to within rounding, and the
    same bits as the reader's, so that a node computing on T and one on the message agree."""
    values = pose_values(T)
    return se3_from_position_quaternion(values[0:3], values[3:7])


def se3_from_pose(pose: Pose) -> pin.SE3:
    """geometry_msgs/Pose to SE3; raises InvalidInputError on NaN or a non-unit quaternion."""
    o, p = pose.orientation, pose.position
    return se3_from_position_quaternion(
        np.array([p.x, p.y, p.z], dtype=float), np.array([o.x, o.y, o.z, o.w], dtype=float)
    )


def se3_from_position_quaternion(position: np.ndarray, quaternion: np.ndarray) -> pin.SE3:
    """A pose from its position (3,) [m] and quaternion (4,) (x, y, z, w), as a Pose message
    carries them; raises InvalidInputError on NaN or a non-unit quaternion."""
    x, y, z, w = checked_quaternion(quaternion)
    if not math.isfinite(np.add.reduce(position)):
        raise InvalidInputError('pose position is not finite', position)
    return pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), position)


def pose_stamped(T: pin.SE3, stamp: Time, frame_id: str) -> PoseStamped:
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.pose = pose_from_se3(T)
    return msg


def pose_with_covariance(
    T: pin.SE3, covariance: np.ndarray, stamp: Time, frame_id: str
) -> PoseWithCovarianceStamped:
    """A pose estimate as PoseWithCovarianceStamped: T in `frame_id`, and its covariance of
    the body-frame perturbation T · exp6(δ), δ = [v; ω] (6, 6) [m², rad²], turned to the
    message's convention (x, y, z, rotation about x, y, z, all in the axes of `frame_id`):
    blockdiag(R, R) Σ blockdiag(R, R)ᵀ, row-major."""
    msg = PoseWithCovarianceStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.pose.pose = pose_from_se3(T)
    msg.pose.covariance = covariance_in_frame_axes(T, covariance).reshape(-1).tolist()
    return msg


def covariance_in_frame_axes(T: pin.SE3, covariance: np.ndarray) -> np.ndarray:
    """The covariance (6, 6) of the body-frame perturbation T · exp6(δ) of a pose T in the axes
    of T's parent frame, as ROS messages carry it: blockdiag(R, R) Σ blockdiag(R, R)ᵀ."""
    rotate = np.zeros((6, 6))
    rotate[0:3, 0:3] = rotate[3:6, 3:6] = T.rotation
    return rotate @ covariance @ rotate.T


def contact_message(contact) -> Contact:
    """A cosam_sim TactileContact (or anything with its fields) as a cosam_msgs/Contact."""
    return Contact(
        finger=int(contact.finger),
        in_contact=bool(contact.in_contact),
        object_patch=int(getattr(contact, 'object_patch', 0)),
        point_world=point(contact.point_world),
        normal_world=vector3(contact.normal_world),
        point_fingertip=point(contact.point_fingertip),
        normal_fingertip=vector3(contact.normal_fingertip),
        force_contact=vector3(contact.force_contact),
        contact_coordinates=np.asarray(contact.contact_coordinates, dtype=float),
        friction_use=float(contact.friction_use),
        slip_speed=float(contact.slip_speed),
    )


# -- tactile contacts ------------------------------------------------------------------------

FINGERS = (1, 2, 3)


@dataclass(frozen=True)
class TactileReadings:
    """What the controller takes of a ContactArray: its stamp [ns], the contact forces (3, 3)
    [N] in the contact frames and the in-contact flags (3,), in finger order 1..3, and the
    contact points (3, 3) [m] and inward normals (3, 3), world frame (the object state
    estimator's tactile measurement). `error` says what is wrong with the message (then the
    arrays are None); it is raised where the readings are used (`checked`), as a bad message
    would be."""

    stamp_ns: int
    forces: Optional[np.ndarray]
    in_contact: Optional[np.ndarray]
    error: str = ''
    points: Optional[np.ndarray] = None
    normals: Optional[np.ndarray] = None

    def checked(self) -> tuple:
        """(forces, in_contact), or InvalidInputError(error)."""
        if self.error:
            raise InvalidInputError(self.error)
        return self.forces, self.in_contact


def tactile_readings(msg: ContactArray) -> TactileReadings:
    """The `TactileReadings` of a ContactArray message."""
    contacts = msg.contacts
    return tactile_readings_from(
        nanoseconds(msg.header.stamp),
        [c.finger for c in contacts],
        [bool(c.in_contact) for c in contacts],
        [(c.force_contact.x, c.force_contact.y, c.force_contact.z) for c in contacts],
        [
            (
                c.point_world.x,
                c.point_world.y,
                c.point_world.z,
                c.normal_world.x,
                c.normal_world.y,
                c.normal_world.z,
            )
            for c in contacts
        ],
    )


def tactile_readings_from(
    stamp_ns: int, fingers: list, in_contact: list, forces: list, geometry: list
) -> TactileReadings:
    """geometry: per contact (point_world (3), normal_world (3))."""
    if len(fingers) != len(FINGERS):
        return TactileReadings(
            stamp_ns, None, None, f'expected {len(FINGERS)} contacts, got {len(fingers)}'
        )
    if fingers != list(FINGERS):
        order = sorted(range(len(fingers)), key=fingers.__getitem__)
        in_contact = [in_contact[i] for i in order]
        forces = [forces[i] for i in order]
        geometry = [geometry[i] for i in order]
    forces = np.array(forces, dtype=float)
    if not math.isfinite(np.add.reduce(forces, axis=None)):
        return TactileReadings(stamp_ns, None, None, 'contact forces are not finite')
    geometry = np.array(geometry, dtype=float)
    return TactileReadings(
        stamp_ns,
        forces,
        np.array(in_contact, dtype=bool),
        points=geometry[:, 0:3],
        normals=geometry[:, 3:6],
    )
