"""Small numeric helpers of the tools: grasp quality from contact points, rotations.

The grasp quality itself is cosam_core.grasp_quality's (footnote 1 of the paper).
"""

import math

import numpy as np

from cosam_core.grasp_quality import optimal_triangle_area, triangle_area

DEFAULT_BALL_RADIUS = 0.035  # [m] the scene's ball (simulator.yaml ball_radius)


def grasp_quality(points: np.ndarray, radius: float) -> float:
    """Contact triangle area / optimum [-] (paper footnote 1); `points`: (3, 3) [m]."""
    return triangle_area(points) / optimal_triangle_area(radius)


def ball_radius(points: np.ndarray, centres: np.ndarray) -> float:
    """The ball radius [m] seen in contact points (N, 3) about the object centres (N, 3) [m]:
    the median distance (contacts lie on the ball's surface)."""
    distances = np.linalg.norm(np.asarray(points) - np.asarray(centres), axis=-1)
    distances = distances[np.isfinite(distances) & (distances > 0)]
    return float(np.median(distances)) if distances.size else DEFAULT_BALL_RADIUS


def quaternion_from_rpy(roll: float, pitch: float, yaw: float) -> tuple:
    """Quaternion (x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll) [rad]."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def quaternion_multiply(a: tuple, b: tuple) -> tuple:
    """Hamilton product a ⊗ b of quaternions (x, y, z, w): rotation a after b."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def rotation_angle(a: tuple, b: tuple) -> float:
    """Angle of the rotation between unit quaternions a and b (x, y, z, w) [rad]."""
    dot = abs(sum(x * y for x, y in zip(a, b, strict=True)))
    return 2.0 * math.acos(min(1.0, dot))
