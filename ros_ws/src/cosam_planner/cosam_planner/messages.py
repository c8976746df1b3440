"""The planner's messages: its paths' configurations (GraspConfiguration) and the run-time
obstacles it reads (visualization_msgs/Marker)."""

from geometry_msgs.msg import Wrench
import numpy as np
from visualization_msgs.msg import Marker

from cosam_msgs.msg import GraspConfiguration
from cosam_planner.feasibility import GraspState, Obstacle
from cosam_ros import topics
from cosam_ros.conversions import pose_from_se3, se3_from_pose


def configuration_message(state: GraspState) -> GraspConfiguration:
    """c = (g_po, η, θ, F) as a GraspConfiguration (η 5 per finger, each α_o in the chart of
    its object patch, F in the object frame)."""
    F = np.asarray(state.object_wrench, dtype=float)
    wrench = Wrench()
    wrench.force.x, wrench.force.y, wrench.force.z = (float(v) for v in F[:3])
    wrench.torque.x, wrench.torque.y, wrench.torque.z = (float(v) for v in F[3:])
    return GraspConfiguration(
        object_pose=pose_from_se3(state.object_pose),
        contact_coordinates=np.asarray(state.contact_coordinates, dtype=float).ravel().tolist(),
        joint_positions=np.asarray(state.joint_positions, dtype=float).tolist(),
        object_wrench=wrench,
        object_patches=list(state.patches()),
    )


def obstacle_from_marker(marker: Marker) -> Obstacle:
    """A CUBE, SPHERE or CYLINDER marker (frame 'world') as an Obstacle; ValueError otherwise.

    scale is the marker's full extent [m]: a box of half extents scale / 2; a sphere of radius
    scale.x / 2 (an ellipsoid if the scales differ); a cylinder of radius max(scale.x,
    scale.y) / 2 (an elliptic one is enclosed) and half height scale.z / 2, axis along z.
    """
    if marker.header.frame_id != topics.WORLD_FRAME:
        raise ValueError(f'frame {marker.header.frame_id!r} is not {topics.WORLD_FRAME!r}')
    scale = np.array([marker.scale.x, marker.scale.y, marker.scale.z], dtype=float)
    if not np.all(np.isfinite(scale)) or np.any(scale <= 0.0):
        raise ValueError(f'scale {scale.tolist()} must be positive [m]')
    pose = se3_from_pose(marker.pose)
    name = f'marker:{marker.ns}/{marker.id}'
    if marker.type == Marker.CUBE:
        return Obstacle(name, 'box', tuple(scale / 2.0), pose)
    if marker.type == Marker.SPHERE:
        if np.allclose(scale, scale[0]):
            return Obstacle(name, 'sphere', (scale[0] / 2.0,), pose)
        return Obstacle(name, 'ellipsoid', tuple(scale / 2.0), pose)
    if marker.type == Marker.CYLINDER:
        return Obstacle(name, 'cylinder', (max(scale[0], scale[1]) / 2.0, scale[2] / 2.0), pose)
    raise ValueError(
        f'marker type {marker.type} is not an obstacle shape (CUBE {Marker.CUBE}, '
        f'SPHERE {Marker.SPHERE}, CYLINDER {Marker.CYLINDER})'
    )
