"""The estimator's configuration, its inputs and its outcome types (see the package docstring).

Frames: the world frame is the palm frame P (REP 103), as in `cosam_core.hand_model`; the
object frame O is the body frame of the object's `Surface`. Twists and tangent vectors are
[v; ω] (Pinocchio's order), body-frame perturbations T_world_object · exp6(δ).
"""

from dataclasses import dataclass, field
import enum
import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from cosam_core.contact_kinematics import cross
from cosam_core.exceptions import InvalidInputError, ProblemError
from cosam_core.object_estimation._algebra import determinant_3x3

# Accepted |‖n‖ − 1| of a measured contact normal before it is rejected rather than normalised.
NORMAL_TOLERANCE = 1e-3
# Accepted ‖RᵀR − I‖ (largest entry) of a camera frame's rotation.
ROTATION_TOLERANCE = 1e-6
_IDENTITY = np.eye(3)


def _positive(owner: str, name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
        raise InvalidInputError(f'{owner}.{name} must be a number, got {value!r}', value)
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise InvalidInputError(
            f'{owner}.{name} must be positive and finite, got {value!r}', value
        )
    return value


def _non_negative(owner: str, name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
        raise InvalidInputError(f'{owner}.{name} must be a number, got {value!r}', value)
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise InvalidInputError(f'{owner}.{name} must be finite and >= 0, got {value!r}', value)
    return value


def _count(owner: str, name: str, value: object, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < least:
        raise InvalidInputError(
            f'{owner}.{name} must be an integer >= {least}, got {value!r}', value
        )
    return int(value)


@dataclass(frozen=True)
class EstimatorConfig:
    """Noise model and numerics of `ObjectStateEstimator` (docs/estimation.md).

    sample_period: T0, the control sample period [s].
    Tactile contacts: contact_point_sigma σ_point [m], isotropic Gaussian error of a measured
    contact point (world frame); contact_normal_sigma σ_normal [rad], of the measured normal's
    direction about each of its two tangent axes; contact_offset [m]: the signed distance of a
    reported contact point from the object's surface (0: on it; negative: inside, e.g. half the
    penetration of a soft contact whose point lies midway between the surfaces).
    Camera: camera_position_sigma [m] and camera_orientation_sigma [rad], each axis, of a frame
    T_camera = T_world_object · exp6(ε), ε ~ N(0, diag(σ_p² I, σ_r² I)).
    Grasp odometry: contact_slip_density [m/√s], the unmodelled slip of a contact, a random
    walk: over a step Δt its displacement has σ = density · √Δt; translation_walk_density
    [m/√s] and rotation_walk_density [rad/√s]: a random walk of the object pose itself added to
    every prediction (motion the contacts do not carry); unobserved_speed [m/s] and
    unobserved_angular_speed [rad/s]: σ of the object's speed in the directions the contacts
    leave unobserved (fewer than three contacts), a zero-mean displacement of σ = speed · Δt a
    step.
    min_contacts: contacts (in_contact) needed for a contact update; with fewer and no camera
    frame the estimate holds on odometry (`EstimatorStatus.ODOMETRY`).
    history_length: samples kept for late camera frames [samples]; a frame captured earlier
    than the oldest kept sample is dropped.
    max_iterations: Gauss–Newton steps a sample; step_tolerance [σ]: they stop when a step's
    Mahalanobis length (in the posterior's metric) is below it.
    """

    sample_period: float = 0.002
    contact_point_sigma: float = 5e-4
    contact_normal_sigma: float = 0.02
    contact_offset: float = 0.0
    camera_position_sigma: float = 1e-3
    camera_orientation_sigma: float = 0.01
    contact_slip_density: float = 2.5e-4
    translation_walk_density: float = 1e-4
    rotation_walk_density: float = 1e-3
    unobserved_speed: float = 0.2
    unobserved_angular_speed: float = 2.0
    min_contacts: int = 2
    history_length: int = 30
    max_iterations: int = 8
    step_tolerance: float = 0.5

    def __post_init__(self) -> None:
        owner = 'EstimatorConfig'
        for name in (
            'sample_period',
            'contact_point_sigma',
            'contact_normal_sigma',
            'camera_position_sigma',
            'camera_orientation_sigma',
            'contact_slip_density',
            'unobserved_speed',
            'unobserved_angular_speed',
            'step_tolerance',
        ):
            object.__setattr__(self, name, _positive(owner, name, getattr(self, name)))
        for name in ('translation_walk_density', 'rotation_walk_density'):
            object.__setattr__(self, name, _non_negative(owner, name, getattr(self, name)))
        offset = self.contact_offset
        if (
            isinstance(offset, bool)
            or not isinstance(offset, (int, float, np.floating))
            or not math.isfinite(offset)
        ):
            raise InvalidInputError(
                f'{owner}.contact_offset must be a finite length [m], got {offset!r}', offset
            )
        object.__setattr__(self, 'contact_offset', float(offset))
        object.__setattr__(
            self, 'min_contacts', _count(owner, 'min_contacts', self.min_contacts, 1)
        )
        object.__setattr__(
            self, 'history_length', _count(owner, 'history_length', self.history_length, 1)
        )
        object.__setattr__(
            self, 'max_iterations', _count(owner, 'max_iterations', self.max_iterations, 1)
        )

    def camera_covariance(self) -> np.ndarray:
        """Σ_camera (6, 6) of a camera frame [m², rad²], body frame, [v; ω] (read-only; made
        once: the estimator asks for it every sample)."""
        covariance = self.__dict__.get('_camera_covariance')
        if covariance is None:
            covariance = np.diag(
                [self.camera_position_sigma**2] * 3 + [self.camera_orientation_sigma**2] * 3
            )
            covariance.setflags(write=False)
            self.__dict__['_camera_covariance'] = covariance  # frozen: not through setattr
        return covariance

    def camera_information(self) -> np.ndarray:
        """Σ_camera⁻¹ (6, 6) [1/m², 1/rad²] (read-only, made once)."""
        information = self.__dict__.get('_camera_information')
        if information is None:
            information = np.diag(1.0 / np.diag(self.camera_covariance()))
            information.setflags(write=False)
            self.__dict__['_camera_information'] = information
        return information


def checked_poses(poses: object, name: str) -> tuple[pin.SE3, ...]:
    """Copies of a sequence of finite pin.SE3 with rotation matrices, checked at once, else
    InvalidInputError naming the first bad one (name[i])."""
    poses = list(poses)
    for i, T in enumerate(poses):
        if not isinstance(T, pin.SE3):
            raise InvalidInputError(
                f'{name}[{i}] must be a pinocchio.SE3, got {type(T).__name__}', T
            )
    if not poses:
        return ()
    H = np.array([T.homogeneous for T in poses])
    R = H[:, 0:3, 0:3]
    # One reduction each for the usual case (every pose good); per pose only to name a bad one.
    if not (
        math.isfinite(np.add.reduce(H, axis=None))
        and np.maximum.reduce(np.abs(R.mT @ R - _IDENTITY), axis=None) <= ROTATION_TOLERANCE
        and np.minimum.reduce(np.vecdot(R[:, :, 0], cross(R[:, :, 1], R[:, :, 2]))) >= 0.0
    ):
        finite = np.isfinite(H).all(axis=(1, 2))
        orthonormal = np.abs(R.mT @ R - _IDENTITY).max(axis=(1, 2)) <= ROTATION_TOLERANCE
        proper = np.linalg.det(R) >= 0.0
        bad = np.flatnonzero(~(finite & orthonormal & proper))
        if bad.size:  # (else only the sum overflowed: huge but finite entries)
            i = int(bad[0])
            what = (
                'has NaN or infinite entries'
                if not finite[i]
                else 'rotation is not a rotation matrix'
            )
            raise InvalidInputError(f'{name}[{i}] {what}', poses[i])
    return tuple(pin.SE3(T) for T in poses)


def checked_pose(T: object, name: str) -> pin.SE3:
    """A copy of T if it is a finite pin.SE3 with a rotation matrix, else InvalidInputError."""
    if not isinstance(T, pin.SE3):
        raise InvalidInputError(f'{name} must be a pinocchio.SE3, got {type(T).__name__}', T)
    R, p = T.rotation, T.translation
    if not (np.isfinite(R).all() and np.isfinite(p).all()):
        raise InvalidInputError(f'{name} has NaN or infinite entries', T)
    if np.abs(R.T @ R - _IDENTITY).max() > ROTATION_TOLERANCE or determinant_3x3(R) < 0.0:
        raise InvalidInputError(f'{name} rotation is not a rotation matrix', T)
    return pin.SE3(T)


def checked_covariance(covariance: object, name: str) -> np.ndarray:
    """covariance as a symmetric positive definite (6, 6) array, else InvalidInputError."""
    P = np.array(covariance, dtype=float)
    if P.shape != (6, 6) or not np.isfinite(P).all():
        raise InvalidInputError(f'{name} must be a finite (6, 6) covariance', covariance)
    if not np.allclose(P, P.T, rtol=1e-9, atol=0.0):
        raise InvalidInputError(f'{name} must be symmetric', covariance)
    try:
        np.linalg.cholesky(P)
    except np.linalg.LinAlgError:
        raise InvalidInputError(f'{name} must be positive definite', covariance) from None
    return P


@dataclass(frozen=True, eq=False)
class TactileContacts:
    """The tactile contacts of the n fingertips at one sample, world frame.

    points: (n, 3) contact points [m]; normals: (n, 3) inward unit normals (into the object;
    near-unit ones are normalised, others rejected); in_contact: (n,) bools. Rows of fingers
    not in contact are not read (they may hold anything, NaN included).
    """

    points: np.ndarray
    normals: np.ndarray
    in_contact: np.ndarray

    def __post_init__(self) -> None:
        flags = np.asarray(self.in_contact)
        if flags.ndim != 1 or (flags.size and flags.dtype != bool):
            raise InvalidInputError('in_contact must be a 1-D array of bools', self.in_contact)
        n = flags.size
        points = np.array(self.points, dtype=float).reshape(-1, 3) if n else np.zeros((0, 3))
        normals = np.array(self.normals, dtype=float).reshape(-1, 3) if n else np.zeros((0, 3))
        if points.shape != (n, 3) or normals.shape != (n, 3):
            raise InvalidInputError(
                f'points and normals must be ({n}, 3) for {n} fingers', (self.points, self.normals)
            )
        used = flags.astype(bool)
        every = bool(used.all())  # the usual case: no rows to select
        used_points = points if every else points[used]
        used_normals = normals if every else normals[used]
        # One sum each in the usual case; element by element only if a sum is not finite
        # (NaN or infinite entries, or only huge finite ones overflowing the sum).
        if not (
            math.isfinite(np.add.reduce(used_points, axis=None))
            and math.isfinite(np.add.reduce(used_normals, axis=None))
        ) and not (np.isfinite(used_points).all() and np.isfinite(used_normals).all()):
            raise InvalidInputError('a contact in contact has NaN or infinite entries', points)
        lengths = np.sqrt(np.vecdot(used_normals, used_normals))
        if lengths.size and np.maximum.reduce(np.abs(lengths - 1.0)) > NORMAL_TOLERANCE:
            raise InvalidInputError(
                f'contact normals must be unit vectors (within '
                f'{NORMAL_TOLERANCE:g}), got lengths {lengths}',
                normals,
            )
        if every:
            normals /= lengths[:, None]
        else:
            normals[used] /= lengths[:, None]
        for array in (points, normals, used):
            array.setflags(write=False)
        object.__setattr__(self, 'points', points)
        object.__setattr__(self, 'normals', normals)
        object.__setattr__(self, 'in_contact', used)

    @property
    def count(self) -> int:
        """Number of fingers in contact."""
        return int(np.count_nonzero(self.in_contact))


@dataclass(frozen=True, eq=False)
class CameraFrame:
    """A camera measurement of the object pose: T_world_object seen in the image captured at
    control sample capture_sample (its latency is the difference to the sample it arrives at).
    """

    capture_sample: int
    T_world_object: pin.SE3 = field(repr=False)

    def __post_init__(self) -> None:
        _count('CameraFrame', 'capture_sample', self.capture_sample, 0)
        object.__setattr__(self, 'capture_sample', int(self.capture_sample))
        object.__setattr__(
            self, 'T_world_object', checked_pose(self.T_world_object, 'CameraFrame.T_world_object')
        )


class PoseEstimate(NamedTuple):
    """An object pose with its uncertainty: T_world_object = g_po, and covariance (6, 6) of δ in
    T_true = T_world_object · exp6(δ), object body frame, [v; ω] [m², m·rad, rad²]."""

    T_world_object: pin.SE3
    covariance: np.ndarray


class EstimatorStatus(enum.Enum):
    """What the estimate of a sample rests on.

    UNINITIALISED: no estimate (no camera frame and no prior yet); TRACKING: a measurement
    update was made (at least `min_contacts` contacts, or a camera frame); ODOMETRY: fewer
    contacts and no camera frame: the estimate holds on grasp odometry, its covariance grows.
    """

    UNINITIALISED = 'uninitialised'
    TRACKING = 'tracking'
    ODOMETRY = 'odometry'


@dataclass(frozen=True)
class StepReport:
    """What `ObjectStateEstimator.step` did at sample `sample`.

    status: `EstimatorStatus`; contacts: contacts fused in the update; odometry_contacts:
    contacts that carried the prediction (in contact at both samples); camera_frames: camera
    frames fused at this sample (late ones included); iterations: Gauss–Newton steps taken;
    late_samples: how late [samples] the latest of this call's late frames was (how far back
    its update reached);
    dropped_frames: camera frames dropped so far (captured before the kept history, or at a
    sample that had no step).
    """

    sample: int
    status: EstimatorStatus
    contacts: int = 0
    odometry_contacts: int = 0
    camera_frames: int = 0
    iterations: int = 0
    late_samples: int = 0
    dropped_frames: int = 0


class EstimatorNotReadyError(ProblemError):
    """The estimator has no estimate yet: no camera frame and no prior have initialised it
    (`problem` is the sample)."""
