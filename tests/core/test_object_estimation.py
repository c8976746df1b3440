"""cosam_core.object_estimation: the object pose from grasp odometry, contacts and camera.

Synthetic data with known truth: the object moves, the fingertips roll on it (their poses from
the closure, eq. (8), `contact_kinematics.tip_pose_from_contact`), the tactile contacts and
camera frames are the truth with the stated noise. Errors are e = log6(T_est⁻¹ T_true), the
body-frame tangent vector the covariance describes.
"""

from dataclasses import dataclass
import math

import numpy as np
import pinocchio as pin
import pytest

from cosam_core import surface_kinematics as sk
from cosam_core.contact_kinematics import (
    contact_point_and_normal,
    fingertip_twist,
    rolling_contact_rates,
    tip_pose_from_contact,
)
from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_core.hand_model import fingertip_poses
from cosam_core.inverse_kinematics import grasp_configuration
from cosam_core.linalg import cross
from cosam_core.object_estimation import (
    CameraFrame,
    EstimatorConfig,
    EstimatorNotReadyError,
    EstimatorStatus,
    ObjectStateEstimator,
    PoseEstimate,
    TactileContacts,
    contact_linearisation,
    grasp_odometry,
    object_twist_from_fingertips,
)
from cosam_core.surfaces import Ellipsoid, Sphere, Surface
from models import (
    MODEL,
    SECTION5_BALL_START,
    SECTION5_FINAL_ETA,
    SECTION5_INITIAL_ETA,
    SECTION5_LIFT,
    ball_pose,
    hand,
)

RADIUS = MODEL.object.radius
TIP_RADII = hand().tip_radius
BALL = Sphere(RADIUS)
ELLIPSOID = Ellipsoid(np.array([0.045, 0.035, 0.03]))
TIP = Sphere(TIP_RADII[0])
ALL = np.ones(3, dtype=bool)
# Exact data: measurement σ far below the process noise, so the contacts decide.
EXACT = EstimatorConfig(
    contact_point_sigma=1e-8,
    contact_normal_sigma=1e-8,
    contact_slip_density=1e-6,
    translation_walk_density=1e-3,
    rotation_walk_density=1e-3,
)
EXACT_TOLERANCE = 1e-9  # [m], [rad]
# The noise of the statistical tests: tactile 0.5 mm / 0.02 rad, camera 2 mm / 1°; the truth
# has no slip and no unmodelled motion, so the estimator is told so.
NOISY = EstimatorConfig(
    contact_point_sigma=5e-4,
    contact_normal_sigma=0.02,
    camera_position_sigma=2e-3,
    camera_orientation_sigma=math.radians(1.0),
    contact_slip_density=1e-5,
    translation_walk_density=0.0,
    rotation_walk_density=0.0,
)
PRIOR_SIGMA = np.array([3e-3] * 3 + [0.05] * 3)  # [m], [rad]
# χ² quantile of 3 DOF at 99.9 %.
CHI2_3_999 = 16.266


@dataclass(frozen=True)
class Truth:
    """One sample of a synthetic grasp: the object pose, the tip frames, and the exact tactile
    contacts (points [m], inward normals), world frame."""

    T_world_object: pin.SE3
    tips: tuple
    points: np.ndarray
    normals: np.ndarray

    def contacts(self, in_contact: np.ndarray = ALL) -> TactileContacts:
        return TactileContacts(self.points, self.normals, in_contact)


def ball_truth(T_world_object: pin.SE3, eta: np.ndarray) -> Truth:
    tips = tuple(
        tip_pose_from_contact(T_world_object, e, RADIUS, r)
        for e, r in zip(eta, TIP_RADII, strict=True)
    )
    pairs = [
        contact_point_and_normal(T_world_object, T, RADIUS, r)
        for T, r in zip(tips, TIP_RADII, strict=True)
    ]
    return Truth(
        T_world_object, tips, np.array([p for p, _ in pairs]), np.array([n for _, n in pairs])
    )


def spinning_lift(
    samples: int, T0: float, spin: float = 0.5, lift_speed: float = 0.05
) -> list[Truth]:
    """The §5 grasp rising at lift_speed [m/s] while the ball turns at spin [rad/s] about the
    vertical through its centre, the tips rolling on it in place (turning about their own
    spin axes): the contacts roll over ball and tips, every body moves at a constant twist."""
    rates = rolling_contact_rates(
        SECTION5_INITIAL_ETA, np.tile([0.0, -spin], (3, 1)), 0.0, RADIUS, np.array(TIP_RADII)
    )
    path = []
    for k in range(samples):
        t = k * T0
        T_world_object = pin.SE3(
            pin.rpy.rpyToMatrix(0.0, 0.0, spin * t),
            SECTION5_BALL_START + np.array([0.0, 0.0, lift_speed * t]),
        )
        path.append(ball_truth(T_world_object, SECTION5_INITIAL_ETA + rates * t))
    return path


def section5_lift(duration: float, T0: float) -> list[Truth]:
    """A §5-like task sampled at T0 [s]: the ball lifted SECTION5_LIFT (100 mm) in `duration`
    [s] (smooth speed profile) while the contacts roll along its equator from
    SECTION5_INITIAL_ETA to the equilateral SECTION5_FINAL_ETA (pure rolling, no spin: the
    tips orbit the ball)."""
    samples = int(round(duration / T0)) + 1
    unit = rolling_contact_rates(
        SECTION5_INITIAL_ETA, np.tile([0.0, 1.0], (3, 1)), 0.0, RADIUS, np.array(TIP_RADII)
    )
    turn = SECTION5_FINAL_ETA[:, 1] - SECTION5_INITIAL_ETA[:, 1]
    path = []
    for k in range(samples):
        tau = k / (samples - 1)
        s = tau * tau * (3.0 - 2.0 * tau)
        lift = np.array([0.0, 0.0, SECTION5_LIFT * s])
        path.append(
            ball_truth(
                ball_pose(SECTION5_BALL_START + lift),
                SECTION5_INITIAL_ETA + (s * turn)[:, None] * unit,
            )
        )
    return path


ELLIPSOID_ETA = np.array(
    [
        [0.3, math.radians(170.0), math.pi, 0.0, 0.0],
        [-0.2, math.radians(-50.0), math.pi, 0.0, 0.0],
        [0.1, math.radians(20.0), math.pi, 0.0, 0.0],
    ]
)


def ellipsoid_truth(T_world_object: pin.SE3, eta: np.ndarray) -> Truth:
    patch, tip_patch = ELLIPSOID.patches[0], TIP.patches[0]
    tips = tuple(sk.tip_pose_from_contact(T_world_object, e, patch, tip_patch) for e in eta)
    pairs = [sk.contact_point_and_normal(T_world_object, e, patch) for e in eta]
    return Truth(
        T_world_object, tips, np.array([p for p, _ in pairs]), np.array([n for _, n in pairs])
    )


def ellipsoid_path(samples: int, T0: float) -> list[Truth]:
    """An ellipsoid moving at a constant body twist while the three tips roll on it (α̇_o
    constant, no spin; η integrated by RK4 at the sample period)."""
    twist = np.array([0.01, -0.02, 0.05, 0.3, -0.2, 0.4])
    alpha_rate = np.array([[0.2, -0.3], [-0.1, 0.4], [0.3, 0.2]])
    patch, tip_patch = ELLIPSOID.patches[0], TIP.patches[0]

    def rate(eta: np.ndarray) -> np.ndarray:
        return np.array(
            [
                sk.rolling_contact_rates(e, a, 0.0, patch, tip_patch)
                for e, a in zip(eta, alpha_rate, strict=True)
            ]
        )

    T_start = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), SECTION5_BALL_START)
    eta = ELLIPSOID_ETA.copy()
    path = []
    for k in range(samples):
        path.append(ellipsoid_truth(T_start * pin.exp6(twist * k * T0), eta))
        k1 = rate(eta)
        k2 = rate(eta + 0.5 * T0 * k1)
        k3 = rate(eta + 0.5 * T0 * k2)
        k4 = rate(eta + T0 * k3)
        eta = eta + T0 / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return path


def error(T_estimate: pin.SE3, T_true: pin.SE3) -> np.ndarray:
    """e = log6(T_est⁻¹ T_true) [m, rad]: T_true = T_est · exp6(e)."""
    return pin.log6(T_estimate.actInv(T_true)).vector


def position_error(T_estimate: pin.SE3, T_true: pin.SE3) -> float:
    return float(np.linalg.norm(T_estimate.translation - T_true.translation))


def orientation_error(T_estimate: pin.SE3, T_true: pin.SE3) -> float:
    return float(np.linalg.norm(pin.log3(T_estimate.rotation.T @ T_true.rotation)))


def nees(
    T_estimate: pin.SE3, covariance: np.ndarray, T_true: pin.SE3, block: slice = slice(0, 6)
) -> float:
    e = error(T_estimate, T_true)[block]
    return float(e @ np.linalg.solve(covariance[block, block], e))


def chi2_band(dof: int) -> tuple[float, float]:
    """The 2.5 % and 97.5 % quantiles of χ²(dof) (Wilson–Hilferty; within 1e-4 relative of the
    exact quantiles from 100 DOF on)."""
    z = 1.959963984540054
    c = 2.0 / (9.0 * dof)
    return (dof * (1.0 - c - z * math.sqrt(c)) ** 3, dof * (1.0 - c + z * math.sqrt(c)) ** 3)


def noisy_pose(rng: np.random.Generator, T: pin.SE3, sigma: np.ndarray) -> pin.SE3:
    """T · exp6(ε), ε ~ N(0, diag(σ²)) (σ (6,) [m, rad])."""
    return T * pin.exp6(rng.normal(0.0, 1.0, 6) * sigma)


def noisy_contacts(
    rng: np.random.Generator, truth: Truth, config: EstimatorConfig, in_contact: np.ndarray = ALL
) -> TactileContacts:
    """The truth's contacts with σ_point on each point coordinate and the normal turned by
    σ_normal about each of two tangent axes."""
    points = truth.points + rng.normal(0.0, config.contact_point_sigma, (3, 3))
    normals = []
    for n in truth.normals:
        helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = cross(n, helper)
        e1 /= np.linalg.norm(e1)
        e2 = cross(n, e1)
        angles = rng.normal(0.0, config.contact_normal_sigma, 2)
        normals.append(pin.exp3(angles[0] * e1 + angles[1] * e2) @ n)
    return TactileContacts(points, np.array(normals), in_contact)


def camera_sigma(config: EstimatorConfig) -> np.ndarray:
    return np.array([config.camera_position_sigma] * 3 + [config.camera_orientation_sigma] * 3)


def perturbed_prior(rng: np.random.Generator, T_true: pin.SE3) -> PoseEstimate:
    """A prior drawn around the truth with the covariance it states."""
    return PoseEstimate(noisy_pose(rng, T_true, PRIOR_SIGMA), np.diag(PRIOR_SIGMA**2))


# Grasp odometry -----------------------------------------------------------------------------


def test_odometry_inverts_eq9_for_rolling_contacts():
    """Eq. (9) gives the tips' twists of an object twist and rolling contact rates
    (`contact_kinematics.fingertip_twist`); eq. (10) in least squares gives the object twist
    back from them, whatever the contacts' rolling and spin."""
    rng = np.random.default_rng(3)
    T_world_object = pin.SE3(pin.rpy.rpyToMatrix(0.2, -0.1, 0.4), SECTION5_BALL_START)
    eta = SECTION5_INITIAL_ETA + rng.normal(0.0, 0.2, (3, 5))
    truth = ball_truth(T_world_object, eta)
    for _ in range(5):
        V_po = rng.normal(0.0, 0.1, 6)
        rates = rolling_contact_rates(
            eta, rng.normal(0.0, 1.0, (3, 2)), rng.normal(0.0, 1.0, 3), RADIUS, np.array(TIP_RADII)
        )
        V_tips = fingertip_twist(eta, V_po, rates, RADIUS, np.array(TIP_RADII))
        recovered = object_twist_from_fingertips(T_world_object, truth.tips, V_tips, truth.points)
        np.testing.assert_allclose(recovered, V_po, atol=1e-12)
    with pytest.raises(KinematicsError, match='do not fix'):
        object_twist_from_fingertips(T_world_object, truth.tips[:2], V_tips[:2], truth.points[:2])


def test_odometry_is_exact_at_constant_twists_and_second_order_on_a_rolled_path():
    """The tips rolling in place on a turning, rising ball (constant twists): one odometry
    step is the ball's displacement to rounding. Tips orbiting the ball (§5 rolling): the
    ball's orientation carried by odometry alone drifts by O(T0²) (4× less at half the
    period)."""
    T0 = EXACT.sample_period
    path = spinning_lift(2, T0)
    step = grasp_odometry(
        path[0].T_world_object,
        path[0].tips,
        path[1].tips,
        path[0].points,
        path[1].points,
        T0,
        EXACT,
    )
    truth = pin.log6(path[0].T_world_object.actInv(path[1].T_world_object)).vector
    np.testing.assert_allclose(step.displacement, truth, atol=1e-15)
    assert step.contacts == 3

    def drift(dt: float) -> float:
        path = section5_lift(0.4, dt)
        T = path[0].T_world_object
        for before, after in zip(path[:-1], path[1:], strict=True):
            step = grasp_odometry(
                T, before.tips, after.tips, before.points, after.points, dt, EXACT
            )
            T = T * pin.exp6(step.displacement)
        return orientation_error(T, path[-1].T_world_object)

    coarse, fine = drift(0.004), drift(0.002)
    assert 1e-8 < coarse < 1e-4
    assert 3.5 < coarse / fine < 4.5


# Exact contacts -----------------------------------------------------------------------------


def test_exact_contacts_give_the_ball_position_and_odometry_its_orientation():
    """Exact tactile contacts on the ball: the position at every sample (the closed form too:
    the centre is R along the inward normal behind each contact point), from a prior 7 mm off;
    the orientation, which no contact on a sphere observes, carried by the odometry of the
    rolling tips while the ball turns by 0.1 rad."""
    path = spinning_lift(101, EXACT.sample_period)
    T_start = path[0].T_world_object
    prior = PoseEstimate(
        pin.SE3(T_start.rotation, T_start.translation + [5e-3, -4e-3, 3e-3]),
        np.diag([1e-2**2] * 3 + [0.1**2] * 3),
    )
    estimator = ObjectStateEstimator(BALL, EXACT, prior)
    for k, truth in enumerate(path):
        T, P = estimator.step(k, truth.tips, truth.contacts())
        assert np.abs(error(T, truth.T_world_object)).max() < EXACT_TOLERANCE
        centres = truth.points + RADIUS * truth.normals
        assert np.abs(centres - T.translation).max() < EXACT_TOLERANCE
        assert estimator.status is EstimatorStatus.TRACKING
    assert orientation_error(T_start, path[-1].T_world_object) > 0.099
    # Contacts fix the position; the orientation's spread is what the prior and odometry left.
    assert np.sqrt(np.diag(P)[0:3]).max() < 1e-7
    assert np.sqrt(np.diag(P)[3:6]).min() > 1e-3


def test_exact_contacts_from_forward_kinematics_give_the_section5_grasp():
    """The §5 grasp: joint angles from the IK, tip frames from forward kinematics
    (`hand_model.fingertip_poses`); the contacts put the ball at its true centre."""
    T_true = ball_pose(SECTION5_BALL_START)
    q = grasp_configuration(hand(), T_true, RADIUS, SECTION5_INITIAL_ETA)
    tips = fingertip_poses(hand(), q)
    pairs = [
        contact_point_and_normal(T_true, T, RADIUS, r)
        for T, r in zip(tips, TIP_RADII, strict=True)
    ]
    contacts = TactileContacts(
        np.array([p for p, _ in pairs]), np.array([n for _, n in pairs]), ALL
    )
    prior = PoseEstimate(
        pin.SE3(np.eye(3), SECTION5_BALL_START + [3e-3, 2e-3, -4e-3]),
        np.diag([1e-2**2] * 3 + [0.1**2] * 3),
    )
    T, _ = ObjectStateEstimator(BALL, EXACT, prior).step(0, tips, contacts)
    assert np.abs(T.translation - SECTION5_BALL_START).max() < EXACT_TOLERANCE


def test_exact_contacts_fix_the_whole_pose_of_an_ellipsoid():
    """On an ellipsoid three contacts observe the orientation too: from a prior 6 mm and 5°
    off, the exact pose at every sample of a moving, rolled path, with a covariance that is
    small in every direction (the ball's stays at the prior's in orientation)."""
    path = ellipsoid_path(21, EXACT.sample_period)
    T_start = path[0].T_world_object
    prior = PoseEstimate(
        T_start * pin.exp6(np.array([5e-3, -3e-3, 2e-3, 0.05, -0.06, 0.04])),
        np.diag([1e-2**2] * 3 + [0.2**2] * 3),
    )
    estimator = ObjectStateEstimator(ELLIPSOID, EXACT, prior)
    for k, truth in enumerate(path):
        T, P = estimator.step(k, truth.tips, truth.contacts())
        assert np.abs(error(T, truth.T_world_object)).max() < EXACT_TOLERANCE
    assert np.sqrt(np.linalg.eigvalsh(P)).max() < 1e-5


def test_contact_jacobian_matches_finite_differences_on_an_ellipsoid():
    """The analytic Jacobian of the residuals (through the surface's curvature) against
    central differences of the residuals in the body perturbation."""
    truth = ellipsoid_path(1, 0.01)[0]
    rng = np.random.default_rng(5)
    offset = rng.normal(0.0, 1.0, 6) * np.array([2e-3] * 3 + [0.03] * 3)
    T = truth.T_world_object * pin.exp6(offset)
    points = truth.points + rng.normal(0.0, 1e-3, (3, 3))
    jacobian = contact_linearisation(ELLIPSOID, T, points, truth.normals, NOISY).jacobian
    h = 1e-6
    numeric = np.empty_like(jacobian)
    for j in range(6):
        delta = np.zeros(6)
        delta[j] = h
        plus = contact_linearisation(ELLIPSOID, T * pin.exp6(delta), points, truth.normals, NOISY)
        minus = contact_linearisation(
            ELLIPSOID, T * pin.exp6(-delta), points, truth.normals, NOISY
        )
        numeric[:, j] = (plus.residual - minus.residual) / (2.0 * h)
    np.testing.assert_allclose(jacobian, numeric, atol=1e-7)


def test_a_contact_at_a_pole_of_the_chart_is_fused():
    """A tip pressing on the top of the upright ball touches it at the pole of its latitude /
    longitude chart, where the chart has no Gauss frame: the contact is fused all the same
    (the normal's derivative then from the surface's closest points) and the pose is exact."""
    T_true = ball_pose(SECTION5_BALL_START)
    points = SECTION5_BALL_START + RADIUS * np.array(
        [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [-0.5, 0.8, 0.0]]
    )
    points[2] = SECTION5_BALL_START + RADIUS * (points[2] - SECTION5_BALL_START) / np.linalg.norm(
        points[2] - SECTION5_BALL_START
    )
    normals = (SECTION5_BALL_START - points) / RADIUS
    tips = tuple(
        pin.SE3(np.eye(3), p - TIP_RADII[0] * n) for p, n in zip(points, normals, strict=True)
    )
    prior = PoseEstimate(
        pin.SE3(np.eye(3), SECTION5_BALL_START + [2e-3, -1e-3, 3e-3]),
        np.diag([1e-2**2] * 3 + [0.1**2] * 3),
    )
    estimator = ObjectStateEstimator(BALL, EXACT, prior)
    T, _ = estimator.step(0, tips, TactileContacts(points, normals, ALL))
    assert np.abs(error(T, T_true)).max() < EXACT_TOLERANCE


class FailingSphere(Surface):
    """The ball, whose closest-point queries fail once `successes` more have been answered
    (None: never)."""

    def __init__(self):
        self.patches = BALL.patches
        self.successes = None

    def closest_point(self, point: np.ndarray):
        if self.successes is not None:
            if self.successes == 0:
                raise KinematicsError('closest point query failed', point)
            self.successes -= 1
        return BALL.closest_point(point)

    def support(self, direction: np.ndarray) -> np.ndarray:
        return BALL.support(direction)


def test_a_step_that_fails_leaves_the_estimator_as_it_was():
    """A step with a late frame for sample 1, whose surface queries fail, raises; the
    estimator then goes on exactly as if it had never been called (the frame not kept, every
    kept sample's estimate as before), late frames for the same samples included."""
    path = spinning_lift(6, NOISY.sample_period)
    prior = PoseEstimate(path[0].T_world_object, np.diag(PRIOR_SIGMA**2))
    surface = FailingSphere()
    clean = ObjectStateEstimator(surface, NOISY, prior)
    failing = ObjectStateEstimator(surface, NOISY, prior)
    frames = [
        CameraFrame(
            k, noisy_pose(np.random.default_rng(k), truth.T_world_object, camera_sigma(NOISY))
        )
        for k, truth in enumerate(path)
    ]
    for k, truth in enumerate(path):
        if k == 3:
            surface.successes = 2  # the third contact's query fails
            with pytest.raises(KinematicsError, match='failed'):
                failing.step(k, truth.tips, truth.contacts(), frames[1])
            assert surface.successes == 0
            surface.successes = None
        late = [frames[1], frames[2]] if k == 5 else None
        T_clean, _ = clean.step(k, truth.tips, truth.contacts(), late)
        T_failing, _ = failing.step(k, truth.tips, truth.contacts(), late)
        np.testing.assert_array_equal(T_failing.homogeneous, T_clean.homogeneous)
    for k in range(6):
        np.testing.assert_array_equal(
            failing.estimate_at(k).covariance, clean.estimate_at(k).covariance
        )
    assert failing.report == clean.report


# Noise: the error matches the covariance ----------------------------------------------------


def run_nees(
    make_path, surface, samples: int, runs: int, camera: bool, prior_sigma: np.ndarray, seed: int
) -> tuple[float, np.ndarray]:
    """Average NEES (6 DOF) at the last sample of `runs` independent runs, and the mean final
    covariance."""
    rng = np.random.default_rng(seed)
    path = make_path(samples)
    values, covariances = [], []
    for _ in range(runs):
        prior = PoseEstimate(
            noisy_pose(rng, path[0].T_world_object, prior_sigma), np.diag(prior_sigma**2)
        )
        estimator = ObjectStateEstimator(surface, NOISY, prior)
        for k, truth in enumerate(path):
            frame = (
                CameraFrame(k, noisy_pose(rng, truth.T_world_object, camera_sigma(NOISY)))
                if camera
                else None
            )
            T, P = estimator.step(k, truth.tips, noisy_contacts(rng, truth, NOISY), frame)
        values.append(nees(T, P, path[-1].T_world_object))
        covariances.append(P)
    return float(np.mean(values)), np.mean(covariances, axis=0)


# The prior of the odometry case is sharp in orientation, so that the orientation's spread at
# the end is mostly what the odometry of the fast-turning ball added.
SHARP_PRIOR_SIGMA = np.array([3e-3] * 3 + [3e-4] * 3)


@pytest.mark.parametrize(
    ('case', 'make_path', 'surface', 'samples', 'runs', 'camera', 'prior_sigma'),
    [
        (
            'ball, contacts and camera',
            lambda n: spinning_lift(n, NOISY.sample_period),
            BALL,
            10,
            30,
            True,
            PRIOR_SIGMA,
        ),
        (
            'ball, contacts and odometry',
            lambda n: spinning_lift(n, NOISY.sample_period, spin=3.0),
            BALL,
            15,
            30,
            False,
            SHARP_PRIOR_SIGMA,
        ),
        (
            'ellipsoid, contacts',
            lambda n: ellipsoid_path(n, NOISY.sample_period),
            ELLIPSOID,
            1,
            30,
            False,
            PRIOR_SIGMA,
        ),
    ],
)
def test_the_error_matches_the_stated_covariance(
    case, make_path, surface, samples, runs, camera, prior_sigma
):
    """Normalised estimation error squared over independent runs (prior drawn from its own
    covariance, contacts and frames with the stated noise): its average lies in the 95 % band
    of χ²(6 runs)/runs. The ball's orientation, which its contacts do not observe, is checked
    with the camera, and without it where the odometry of a ball turning at 3 rad/s carries it
    (its variance more than doubles over the prior's)."""
    average, covariance = run_nees(make_path, surface, samples, runs, camera, prior_sigma, seed=11)
    low, high = chi2_band(6 * runs)
    assert low / runs < average < high / runs, (case, average)
    if case == 'ball, contacts and odometry':
        assert np.trace(covariance[3:6, 3:6]) > 2.0 * np.sum(prior_sigma[3:6] ** 2)


# Lost contacts ------------------------------------------------------------------------------


def test_a_lost_finger_raises_the_covariance_and_the_estimate_recovers():
    """Finger 3 leaves the ball for 40 samples: two contacts still put the ball's centre
    (with more spread) and the odometry loses the rotation about the line through them, whose
    variance grows; errors stay inside their covariance. When the finger touches again the
    position spread returns to its three-contact value."""
    rng = np.random.default_rng(7)
    path = section5_lift(0.24, NOISY.sample_period)
    estimator = ObjectStateEstimator(BALL, NOISY, perturbed_prior(rng, path[0].T_world_object))
    lost = range(40, 80)
    spreads, turns = {}, {}
    for k, truth in enumerate(path):
        in_contact = np.array([True, True, k not in lost])
        T, P = estimator.step(k, truth.tips, noisy_contacts(rng, truth, NOISY, in_contact))
        assert estimator.status is EstimatorStatus.TRACKING
        assert estimator.report.contacts == (2 if k in lost else 3)
        assert nees(T, P, truth.T_world_object, slice(0, 3)) < CHI2_3_999
        assert position_error(T, truth.T_world_object) < 1e-3
        axis = truth.points[1] - truth.points[0]
        axis = T.rotation.T @ axis / np.linalg.norm(axis)
        spreads[k] = np.trace(P[0:3, 0:3])
        turns[k] = axis @ P[3:6, 3:6] @ axis
    assert spreads[60] > 1.3 * spreads[39]
    assert turns[79] - turns[40] > 100.0 * (turns[39] - turns[0])
    assert spreads[100] < 1.1 * spreads[39]
    assert turns[120] - turns[81] < 2.0 * (turns[39] - turns[0])


def test_fewer_than_two_contacts_hold_the_estimate_on_odometry():
    """One contact and no camera: no update, status ODOMETRY, the covariance grows every
    sample and the estimate stays within it."""
    rng = np.random.default_rng(9)
    path = spinning_lift(60, NOISY.sample_period, spin=0.0, lift_speed=0.0)
    estimator = ObjectStateEstimator(BALL, NOISY, perturbed_prior(rng, path[0].T_world_object))
    previous = None
    for k, truth in enumerate(path):
        in_contact = np.array([True, k < 20, k < 20])
        T, P = estimator.step(k, truth.tips, noisy_contacts(rng, truth, NOISY, in_contact))
        if k >= 20:
            assert estimator.status is EstimatorStatus.ODOMETRY
            assert estimator.report.contacts == 0
            assert np.linalg.det(P) > np.linalg.det(previous)
            assert np.all(np.diag(P) > np.diag(previous))
        previous = P
        assert nees(T, P, truth.T_world_object) < 22.46  # χ²(6) at 99.9 %


# The camera ---------------------------------------------------------------------------------


# A late frame is fused at its capture sample to first order (the later samples' contact
# linearisations are not recomputed): its estimates equal the on-time ones within these.
LATE_POSITION_TOLERANCE = 1e-5  # [m] (the contacts σ is 5e-4)
LATE_ORIENTATION_TOLERANCE = 1e-4  # [rad] (the camera σ is 1.7e-2)
LATE_COVARIANCE_TOLERANCE = 1e-2  # relative, in the on-time covariance's metric


@pytest.mark.parametrize('latency', [3, 25])
def test_a_late_frame_applied_at_its_capture_sample_gives_the_on_time_estimate(latency):
    """Frames arriving `latency` samples after their capture give, once all arrived, the
    estimate (and covariance) the same frames gave on time, at the newest sample and at every
    kept one (within the stated first-order tolerances, far below the noise)."""
    rng = np.random.default_rng(13)
    path = spinning_lift(60, NOISY.sample_period)
    contacts = [noisy_contacts(rng, truth, NOISY) for truth in path]
    frames = [
        CameraFrame(k, noisy_pose(rng, truth.T_world_object, camera_sigma(NOISY)))
        for k, truth in enumerate(path[:30])
    ]
    on_time = ObjectStateEstimator(BALL, NOISY)
    late = ObjectStateEstimator(BALL, NOISY)
    for k, truth in enumerate(path):
        T_on_time, P_on_time = on_time.step(
            k, truth.tips, contacts[k], frames[k] if k < len(frames) else None
        )
        arriving = [f for f in frames if f.capture_sample == k - latency]
        if k < latency:
            with pytest.raises(EstimatorNotReadyError):
                late.step(k, truth.tips, contacts[k], arriving)
            continue
        T_late, P_late = late.step(k, truth.tips, contacts[k], arriving)
        assert late.report.late_samples == (latency if arriving else 0)
        assert late.report.camera_frames == (1 if arriving else 0)
    assert late.report.dropped_frames == 0
    for j in range(len(path) - NOISY.history_length, len(path)):
        late_j, on_time_j = late.estimate_at(j), on_time.estimate_at(j)
        e = error(late_j.T_world_object, on_time_j.T_world_object)
        assert np.abs(e[0:3]).max() < LATE_POSITION_TOLERANCE, (j, e)
        assert np.abs(e[3:6]).max() < LATE_ORIENTATION_TOLERANCE, (j, e)
        # The late covariance in the on-time one's metric: I within the tolerance.
        L = np.linalg.cholesky(on_time_j.covariance)
        whitened = np.linalg.solve(L, np.linalg.solve(L, late_j.covariance).T)
        assert np.abs(np.linalg.eigvalsh(whitened) - 1.0).max() < LATE_COVARIANCE_TOLERANCE
    assert late_j.T_world_object == T_late and on_time_j.T_world_object == T_on_time


def test_a_frame_taken_before_the_first_step_starts_the_estimate():
    """An estimator started after the camera's first frame was taken (a node that came up
    late) starts from it at its own first sample, the frame's covariance grown by what the
    object may have moved meanwhile; later samples then track the contacts."""
    path = spinning_lift(30, NOISY.sample_period, spin=0.0, lift_speed=0.0)
    estimator = ObjectStateEstimator(BALL, NOISY)
    for k in range(20, 30):
        frames = CameraFrame(2, path[2].T_world_object) if k == 25 else None
        if k < 25:
            with pytest.raises(EstimatorNotReadyError):
                estimator.step(k, path[k].tips, path[k].contacts(), frames)
            continue
        T, P = estimator.step(k, path[k].tips, path[k].contacts(), frames)
        assert estimator.status is EstimatorStatus.TRACKING
        assert position_error(T, path[k].T_world_object) < 1e-4
    assert estimator.report.dropped_frames == 0
    # Started at sample 20, the oldest kept one: 18 samples after the frame.
    assert estimator.estimate_at(20) is not None


def test_a_sample_without_an_estimate_may_be_stepped_again_when_its_frame_comes():
    """Before the first estimate, the sample just stepped may be stepped again with the
    frame that came after it (a node that got the state before the frame); once there is an
    estimate, samples must increase."""
    path = spinning_lift(3, NOISY.sample_period, spin=0.0, lift_speed=0.0)
    estimator = ObjectStateEstimator(BALL, NOISY)
    with pytest.raises(EstimatorNotReadyError):
        estimator.step(0, path[0].tips, path[0].contacts())
    T, _ = estimator.step(
        0, path[0].tips, path[0].contacts(), CameraFrame(0, path[0].T_world_object)
    )
    assert position_error(T, path[0].T_world_object) < 1e-4
    with pytest.raises(InvalidInputError, match='does not follow'):
        estimator.step(0, path[0].tips, path[0].contacts())
    estimator.step(1, path[1].tips, path[1].contacts())


def test_a_frame_older_than_the_history_is_dropped():
    path = spinning_lift(8, NOISY.sample_period)
    config = EstimatorConfig(history_length=4)
    estimator = ObjectStateEstimator(
        BALL, config, PoseEstimate(path[0].T_world_object, np.diag(PRIOR_SIGMA**2))
    )
    for k, truth in enumerate(path[:7]):
        estimator.step(k, truth.tips, truth.contacts())
    before = estimator.estimate
    estimator.step(7, path[7].tips, path[7].contacts(), CameraFrame(2, path[2].T_world_object))
    assert estimator.report.dropped_frames == 1
    assert estimator.report.camera_frames == 0
    assert estimator.estimate.T_world_object != before.T_world_object  # the step still ran


@pytest.mark.parametrize(
    'camera', ['10 % of frames lost', '0.5 s blackout', 'no camera after the first frame']
)
def test_the_section5_lift_holds_without_frames(camera):
    """The §5 lift (100 mm, contacts rolled to the equilateral triangle; 1 s at T0 = 10 ms)
    with noisy contacts and a camera of σ 2 mm / 1° and 20 ms latency, initialised from its
    first frame (no estimate before it arrives): with frames lost, a blackout or no camera
    after the first frame, at every sample the ball's centre is within 1 mm of the truth, the
    error lies inside its covariance (NEES below χ²(6) at 99.9 %), and the orientation, which
    only the camera observes, moves less than 0.4° away from where the last frame left it."""
    config = EstimatorConfig(
        sample_period=0.01,
        contact_point_sigma=5e-4,
        contact_normal_sigma=0.02,
        camera_position_sigma=2e-3,
        camera_orientation_sigma=math.radians(1.0),
    )
    rng = np.random.default_rng(17)
    path = section5_lift(1.0, config.sample_period)
    latency = 2
    captured = []
    for k, truth in enumerate(path):
        seen = {
            '10 % of frames lost': rng.uniform() > 0.1,
            '0.5 s blackout': not 30 <= k < 80,
            'no camera after the first frame': k == 0,
        }[camera]
        frame = CameraFrame(k, noisy_pose(rng, truth.T_world_object, camera_sigma(config)))
        captured.append(frame if seen else None)
    first = next(k for k, frame in enumerate(captured) if frame is not None)
    estimator = ObjectStateEstimator(BALL, config)
    last_frame_error = None
    for k, truth in enumerate(path):
        arriving = captured[k - latency] if k >= latency else None
        contacts = noisy_contacts(rng, truth, config)
        if k < first + latency:
            with pytest.raises(EstimatorNotReadyError):
                estimator.step(k, truth.tips, contacts, arriving)
            continue
        T, P = estimator.step(k, truth.tips, contacts, arriving)
        assert position_error(T, truth.T_world_object) < 1e-3
        assert nees(T, P, truth.T_world_object) < 22.46
        rotation_error = pin.log3(T.rotation.T @ truth.T_world_object.rotation)
        if arriving is not None:
            last_frame_error = rotation_error
        assert np.linalg.norm(rotation_error - last_frame_error) < math.radians(0.4)


# Bad input ----------------------------------------------------------------------------------


def test_bad_input_is_refused():
    truth = spinning_lift(1, 0.002)[0]
    estimator = ObjectStateEstimator(BALL, NOISY)
    with pytest.raises(EstimatorNotReadyError, match='no prior and no camera'):
        estimator.step(0, truth.tips, truth.contacts())
    assert estimator.status is EstimatorStatus.UNINITIALISED
    estimator.step(1, truth.tips, truth.contacts(), CameraFrame(1, truth.T_world_object))
    assert estimator.status is EstimatorStatus.TRACKING
    with pytest.raises(InvalidInputError, match='does not follow'):
        estimator.step(1, truth.tips, truth.contacts())
    with pytest.raises(InvalidInputError, match='cannot arrive'):
        estimator.step(2, truth.tips, truth.contacts(), CameraFrame(3, truth.T_world_object))
    with pytest.raises(InvalidInputError, match='tip frames'):
        estimator.step(2, truth.tips[:2], truth.contacts())
    points = truth.points.copy()
    points[0, 1] = math.nan
    with pytest.raises(InvalidInputError, match='NaN'):
        TactileContacts(points, truth.normals, ALL)
    TactileContacts(points, truth.normals, np.array([False, True, True]))  # not read
    with pytest.raises(InvalidInputError, match='unit'):
        TactileContacts(truth.points, 2.0 * truth.normals, ALL)
    with pytest.raises(InvalidInputError, match='contact_point_sigma'):
        EstimatorConfig(contact_point_sigma=0.0)
    with pytest.raises(InvalidInputError, match='history_length'):
        EstimatorConfig(history_length=0)
    with pytest.raises(InvalidInputError, match='positive definite'):
        ObjectStateEstimator(BALL, NOISY, PoseEstimate(truth.T_world_object, np.zeros((6, 6))))
