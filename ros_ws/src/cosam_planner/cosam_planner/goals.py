"""Checks of a manipulation goal before any planning (paper §3, the goal object pose g_po¹).

- `check_goal`: a malformed goal (non-finite values, a quaternion that is not near-unit, an
  unknown frame, a duration or speed out of range) is an INVALID_GOAL, with its reason.
- `workspace_violation`: a well-formed goal whose object centre is outside the workspace box is
  UNREACHABLE at once, before the search.
"""

import math
from typing import Optional

import numpy as np
import pinocchio as pin

from cosam_core.screws import QUATERNION_TOLERANCE

KNOWN_FRAMES = ('world',)
# Longest accepted goal duration [s].
MAX_DURATION = 3600.0


def check_goal(
    position: np.ndarray,
    quaternion_xyzw: np.ndarray,
    frame_id: str,
    duration: float,
    max_linear_speed: float = 0.0,
    max_angular_speed: float = 0.0,
) -> tuple[Optional[pin.SE3], str]:
    """Validate a goal; returns (goal pose, '') or (None, reason) for an INVALID_GOAL.

    position [m]; quaternion (x, y, z, w), near-unit ones normalised; frame_id: must be known
    (KNOWN_FRAMES); duration [s]: 0 (from the speed limits) up to MAX_DURATION; speed limits:
    0 (the planner's default) or positive and finite [m/s, rad/s].
    """
    p = np.asarray(position, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        return None, f'goal position {p.tolist()} is not 3 finite coordinates [m]'
    quat = np.asarray(quaternion_xyzw, dtype=float)
    if quat.shape != (4,) or not np.all(np.isfinite(quat)):
        return None, f'goal orientation {quat.tolist()} is not a finite quaternion'
    norm = float(np.linalg.norm(quat))
    if norm == 0.0 or abs(norm - 1.0) > QUATERNION_TOLERANCE:
        return None, (
            f'goal quaternion norm {norm:.6g} is not within {QUATERNION_TOLERANCE:g} of 1'
        )
    if frame_id not in KNOWN_FRAMES:
        return None, f'unknown goal frame {frame_id!r} (known: {", ".join(KNOWN_FRAMES)})'
    if not math.isfinite(duration) or duration < 0.0 or duration > MAX_DURATION:
        return None, f'goal duration {duration} s is not within [0, {MAX_DURATION:g}] s'
    for name, value in (
        ('max_linear_speed', max_linear_speed),
        ('max_angular_speed', max_angular_speed),
    ):
        if not math.isfinite(value) or value < 0.0:
            return None, f'goal {name} {value} is not 0 (default) or a positive speed'
    x, y, z, w = quat / norm
    return pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), p), ''


def workspace_violation(
    goal: pin.SE3, workspace_min: np.ndarray, workspace_max: np.ndarray
) -> str:
    """'' if the goal's object centre is inside the box workspace_min..workspace_max (3 values
    each [m], world frame, bounds included), else the reason the goal is unreachable."""
    p_goal = goal.translation
    lo, hi = np.asarray(workspace_min, dtype=float), np.asarray(workspace_max, dtype=float)
    if np.any(p_goal < lo) or np.any(p_goal > hi):
        return (
            f'goal position {np.round(p_goal, 4).tolist()} m is outside the workspace box '
            f'{lo.tolist()}..{hi.tolist()} m'
        )
    return ''
