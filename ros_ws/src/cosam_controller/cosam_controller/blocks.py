"""The four blocks of CoSAM² (paper §4, figure 5) as plain Python, free of ROS.

Each block is a small class holding only the state its block needs across samples; its
`step` takes the measurements of sample k and the desired path, and returns its output for k.
The equations themselves are functions of cosam_core (`screws.object_twist`,
`contact_motion`, `grasp_model`, `compliant_motion`), shared with the planner; the blocks add
the state and the limits. The controller nodes are thin adapters around these classes, and the
pure closed-loop tests run them directly against the simulator.

- `ObjectMotionGenerator`: V_po^d(k) from g_po^m(k) and g_po^d(k+1), eq. (12).
- `ContactMotionGenerator`: η̃̇^d(k) = (η̃^d(k+1) − η̃^m(k)) / T0, eq. (13); free contacts climb
  the grasp quality (on the ball the contact triangle area of footnote 1, on any other shape
  the squeeze balance); rolling fixes the other rates.
- `GraspForceOptimizer`: Problem 2 (eq. (1)–(4)) for F^d(k+1) on the measured grasp.
- `CompliantMotionControl`: V_pf^d = V_pf^K + K_c (F^d − F^m), eq. (9), (14), (15), then
  inverse kinematics to joint position targets with the limits (7).
- `ObjectPoseTracker`: g_po^m(k), the measured object pose every block uses, from the object
  state estimator (`cosam_core.object_estimation`: tactile contacts, grasp odometry of
  eq. (9)–(10), camera frames at their capture sample).

Units: SI, angles in radians; twists [v; ω] (Pinocchio's order); poses are pin.SE3 in the
world (palm) frame; contact forces in the contact frames of `cosam_core.grasp_map.contact_frame`
(z along the inward normal) built from world-frame normals. The object and the grasp limits are
the shared model's (`cosam_core.model.Model`); the grasp force problem is
`cosam_core.grasp_model.grasp_force_problem`. Contacts are on the model's object surface, any
shape (`cosam_core.tip_contacts`: α_o in the charts of its patches).
"""

from dataclasses import dataclass, field
from typing import Optional

import numpy as np
import pinocchio as pin

from cosam_core.compliant_motion import (
    compliance_velocities,
    desired_tip_velocities,
    kinematic_tip_velocities,
    tip_velocity_joint_rates,
)
from cosam_core.contact_motion import contact_rate_command, quality_ascent_rate
from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_forces import (
    DEFAULT_SOLVER,
    GraspForceProblem,
    GraspForceResult,
    SolverTolerances,
    solve_grasp_forces,
)
from cosam_core.grasp_model import (
    contact_rotations,
    grasp_force_problem,
    grasp_matrices,
    object_motion_joint_velocities,
    slip_guard_floors,
)
from cosam_core.hand_model import (
    FingertipKinematics,
    HandModel,
    clamp_joint_velocities,
    clamp_to_limits,
    fingertip_kinematics,
    integrate_configuration,
)
from cosam_core.model import Model, ObjectModel
from cosam_core.object_estimation import (
    CameraFrame,
    EstimatorConfig,
    ObjectStateEstimator,
    PoseEstimate,
    TactileContacts,
)
from cosam_core.screws import clamp_twist, object_twist
from cosam_core.surfaces import Surface
from cosam_core.tip_contacts import TipContacts, closed_form, measure_tip_contacts, rolling_rates


@dataclass
class DesiredPath:
    """The desired path (g_po^d, η^d, θ^d, F^d)(k) sampled at T0 (eq. (11)).

    start_sample: the control sample k at which configuration 0 applies; before it the first
    configuration holds, after the end the last one. poses: list of pin.SE3 (world);
    contact_coordinates: (N, 3, 5) [rad]; joint_positions: (N, 12) [rad]; wrenches: (N, 6)
    F^d = G x, the wrench the fingers apply to the object [N, N·m], object frame.
    contacts_free: the contact motion generator may move the contacts (§5). object_patches:
    the patch of the object's surface each contact's α_o is on: (k,) for every configuration,
    or (N, k), one row per configuration (a path whose contacts cross seams); None: patch 0
    for all (the ball's one chart). `patches(i)` gives those of configuration i.
    """

    path_id: int
    start_sample: int
    poses: list
    contact_coordinates: np.ndarray
    joint_positions: np.ndarray
    wrenches: np.ndarray
    contacts_free: bool = True
    object_patches: Optional[tuple] = None

    def __post_init__(self) -> None:
        n = len(self.poses)
        if n == 0:
            raise InvalidInputError('a path needs at least one configuration')
        self.contact_coordinates = np.asarray(self.contact_coordinates, dtype=float)
        self.joint_positions = np.asarray(self.joint_positions, dtype=float)
        self.wrenches = np.asarray(self.wrenches, dtype=float)
        if self.wrenches.shape != (n, 6) or self.contact_coordinates.shape[0] != n:
            raise InvalidInputError('path arrays must have one row per configuration')
        for name in ('contact_coordinates', 'joint_positions', 'wrenches'):
            if not np.isfinite(getattr(self, name)).all():
                raise InvalidInputError(f'path {name} must be finite')
        if self.object_patches is not None:
            patches = np.asarray(self.object_patches, dtype=int)
            k = self.contact_coordinates.shape[1]
            if patches.shape == (k,):
                patches = np.broadcast_to(patches, (n, k))
            if patches.shape != (n, k) or (patches < 0).any():
                raise InvalidInputError(
                    f'path object_patches must be {k} patch indices, or {k} per configuration'
                )
            self.object_patches = tuple(tuple(row) for row in patches.tolist())

    def patches(self, index: int) -> tuple:
        """The object patch of each contact's α_o at configuration `index` ((k,); patch 0
        each without object_patches)."""
        if self.object_patches is None:
            return (0,) * self.contact_coordinates.shape[1]
        return self.object_patches[index]

    def __len__(self) -> int:
        return len(self.poses)

    def index(self, k: int) -> int:
        """Configuration index of sample k, clamped to the path."""
        return int(min(max(k - self.start_sample, 0), len(self.poses) - 1))

    def progress(self, k: int) -> float:
        """Fraction of the path done at sample k [0, 1]."""
        if len(self.poses) == 1:
            return 1.0 if k >= self.start_sample else 0.0
        return self.index(k) / (len(self.poses) - 1)

    def finished(self, k: int) -> bool:
        return k - self.start_sample >= len(self.poses) - 1

    @classmethod
    def hold(
        cls,
        pose: pin.SE3,
        contact_coords: np.ndarray,
        q: np.ndarray,
        wrench: np.ndarray,
        path_id: int = 0,
        start_sample: int = 0,
        object_patches: Optional[tuple] = None,
    ) -> 'DesiredPath':
        """A one-configuration path: hold the object where it is (its contacts' α_o on
        `object_patches`)."""
        return cls(
            path_id,
            start_sample,
            [pose],
            np.asarray(contact_coords)[None],
            np.asarray(q)[None],
            np.asarray(wrench)[None],
            contacts_free=False,
            object_patches=object_patches,
        )


# -- Object motion generator, eq. (12) -------------------------------------------------------


@dataclass
class ObjectMotionGenerator:
    """Eq. (12): the desired object twist V_po^d(k) from g_po^m(k) and g_po^d(k+1), in the
    form `cosam_core.screws.object_twist` gives (feed-forward screw plus a correction with time
    constant T_c), clamped to the speed limits."""

    control_period: float  # T0 [s]
    time_constant: float = 0.1  # T_c of the correction [s]
    max_linear_speed: float = 0.05  # [m/s]
    max_angular_speed: float = 1.0  # [rad/s]

    def step(self, k: int, T_measured: pin.SE3, path: DesiredPath) -> np.ndarray:
        """V_po^d(k): body twist of the object [m/s, rad/s], object frame."""
        twist = object_twist(
            T_measured,
            path.poses[path.index(k)],
            path.poses[path.index(k + 1)],
            self.control_period,
            self.time_constant,
        )
        return clamp_twist(twist, self.max_linear_speed, self.max_angular_speed)


# -- Contact motion generator, eq. (13) ------------------------------------------------------


@dataclass
class ContactMotionGenerator:
    """Eq. (13): desired contact velocities η̇^d(k) from the planned and measured contacts.

    The controlled contact coordinates η̃ are the second coordinates of the contacts' α_o in
    their patches' charts (on the ball and the egg the longitudes, on a capsule's side the
    angle round it, on a rounded box's faces ±x the y coordinate, on ±y the z coordinate): a
    four-joint finger has one degree of freedom left once its three no-slip constraints and
    the object twist are met (12 joints + 6 object DOF − 9 constraints = 6 + 3), and it is
    spent rolling the contact along the object (the spin joint). The first coordinate (the
    latitude) then follows from the fingers' kinematics; with `control_latitude` (for hands
    with more joints) it is controlled too. The other rates follow from pure rolling
    (`cosam_core.tip_contacts.rolling_rates`, no spin about the normal) on the object's
    surface.
    With a path that fixes the contacts, η̃^d(k+1) comes from the path. With free contacts
    (§5) the generator keeps its own η̃^d and moves it up the gradient of the grasp quality
    (`contact_motion.quality_ascent_rate`: on the ball the contact triangle's area of
    footnote 1, on any other shape the squeeze balance), at most `max_contact_rate`, and stops
    a finger whose joints are within `joint_limit_margin` of a limit or whose contact would
    leave the latitude band.
    As in eq. (12), the correction η̃^d(k) − η̃^m(k) acts with a time constant T_c ≥ T0; a
    desired contact on another patch than the measured one is compared in the measured
    patch's (extended) chart.
    `baseline=True` switches contact motion off (η̇ from eq. (10) alone, Example 1).
    """

    control_period: float  # T0 [s]
    object: ObjectModel  # the shared model's object: its surface and length
    time_constant: float = 0.5  # T_c of the correction [s]
    # [rad/s] on the ball; other shapes: a surface speed of this times the bounding radius
    max_contact_rate: float = 0.06
    # α̇ = gain · ∂q/∂α [1/s]; q the triangle area / its optimum on the ball, else the squeeze
    # balance
    quality_gain: float = 2.0
    latitude_limit: float = 0.35  # |latitude| band the contacts stay in [rad] (the ball)
    joint_limit_margin: float = 0.05  # [rad]
    control_latitude: bool = False
    baseline: bool = False
    desired_alpha: Optional[np.ndarray] = field(default=None, repr=False)
    desired_patches: Optional[tuple] = field(default=None, repr=False)

    def step(
        self,
        k: int,
        contacts: TipContacts,
        path: DesiredPath,
        q: Optional[np.ndarray] = None,
        hand: Optional[HandModel] = None,
    ) -> np.ndarray:
        """η̇^d(k) (3, 5) [chart units/s, rad/s] for the measured contacts η^m(k)
        (`MeasuredGrasp.contacts`)."""
        if self.baseline:
            return np.zeros((3, 5))
        alpha_measured = contacts.eta[:, 0:2]
        if path.contacts_free:
            if self.desired_alpha is None:
                self.desired_alpha = alpha_measured.copy()
                self.desired_patches = contacts.object_patches
            moved = self.desired_alpha + self.control_period * self.quality_rate(q, hand)
            alpha_desired = self._in_measured_charts(
                self.desired_alpha, self.desired_patches, contacts
            )
            alpha_next = self._in_measured_charts(moved, self.desired_patches, contacts)
            self._advance(moved)
        else:
            here, ahead = path.index(k), path.index(k + 1)
            alpha_desired = self._in_measured_charts(
                path.contact_coordinates[here, :, 0:2], path.patches(here), contacts
            )
            alpha_next = self._in_measured_charts(
                path.contact_coordinates[ahead, :, 0:2], path.patches(ahead), contacts
            )
            self.desired_alpha = None
        alpha_rate = contact_rate_command(
            alpha_desired, alpha_next, alpha_measured, self.control_period, self.time_constant
        )
        if not self.control_latitude:
            alpha_rate[:, 0] = 0.0
        return rolling_rates(contacts, alpha_rate, 0.0)

    def _advance(self, alpha: np.ndarray) -> None:
        """Move the desired contacts to α (k, 2) on their patches: on a surface of patches
        continued across its seams (`Surface.continue_contact`)."""
        surface = self.object.surface()
        if closed_form(surface):
            self.desired_alpha = alpha
            return
        moved = [
            surface.continue_contact(patch, a)
            for patch, a in zip(self.desired_patches, alpha, strict=True)
        ]
        self.desired_alpha = np.array([m.alpha for m in moved])
        self.desired_patches = tuple(m.patch for m in moved)

    def _in_measured_charts(
        self, alpha: np.ndarray, patches: tuple, contacts: TipContacts
    ) -> np.ndarray:
        """The desired α (k, 2) on `patches`, each in the chart of the measured contact's
        patch (its extended chart: the point's coordinates there)."""
        if tuple(patches) == tuple(contacts.object_patches):
            return alpha
        surface = self.object.surface()
        result = np.array(alpha, dtype=float)
        for i, (mine, theirs) in enumerate(zip(patches, contacts.object_patches, strict=True)):
            if mine != theirs:
                point = surface.patches[mine].point(alpha[i])
                result[i] = surface.patches[theirs].coordinates(point)
        return result

    def quality_rate(self, q: Optional[np.ndarray], hand: Optional[HandModel]) -> np.ndarray:
        """α̇ (3, 2) [chart units/s] of the desired contacts up the quality gradient
        (`quality_ascent_rate`), stopped for a finger near a joint limit or leaving the
        latitude band."""
        alpha = self.desired_alpha
        rate = quality_ascent_rate(
            self.object.surface(),
            self.desired_patches,
            alpha,
            self.object.bounding_radius,
            self.quality_gain,
            self.max_contact_rate,
            self.control_latitude,
        )
        if self.object.is_ball:
            # Leaving the latitude band: at its edge and moving outwards (rate and latitude of
            # one sign). Another shape's first chart coordinate is no latitude.
            latitude = alpha[:, 0]
            leaving = (np.abs(latitude) >= self.latitude_limit) & (rate[:, 0] * latitude > 0.0)
            rate[leaving, 0] = 0.0
        if q is not None and hand is not None:
            q = np.asarray(q)
            near = np.minimum(q - hand.q_lower, hand.q_upper - q) < self.joint_limit_margin
            # A finger with any joint near a limit stops (hand.finger_indices: its joints).
            rate[np.logical_or.reduce(near[hand.finger_indices], axis=1)] = 0.0
        return rate


# -- Grasp force optimiser, Problem 2 --------------------------------------------------------


@dataclass
class MeasuredGrasp:
    """The grasp as measured at sample k: what every block computes from.

    q: joint positions [rad]; T_world_object: object pose (vision); contact_points, normals:
    (3, 3) world frame [m] / unit inward; forces: (3, 3) measured contact forces [N] in the
    contact frames; in_contact: (3,) bools; eta: (3, 5) contact coordinates (α_o in the
    chart of the object's surface, ψ and α_f [rad]) from the fingertip poses (forward
    kinematics of q) and the object pose; gaps: (3,) [m]; contacts: the same contacts with
    their patches and surfaces (`cosam_core.tip_contacts.TipContacts`), which the rolling
    rates and eq. (9) work on;
    kinematics: the fingertips' forward kinematics of q (poses, Jacobians, g_ext), computed
    once for every block of the sample (`cosam_core.hand_model.fingertip_kinematics`);
    estimate: the object state estimate (`ObjectPoseTracker`: its pose and covariance (6, 6))
    when T_world_object is that pose as /object/pose_estimate carries it, else None. The
    arrays are read-only: the nodes of one process share one grasp (cosam_controller.composed).
    """

    q: np.ndarray
    T_world_object: pin.SE3
    contact_points: np.ndarray
    normals: np.ndarray
    forces: np.ndarray
    in_contact: np.ndarray
    eta: np.ndarray
    gaps: np.ndarray
    kinematics: Optional[FingertipKinematics] = field(default=None, repr=False)
    estimate: Optional[PoseEstimate] = field(default=None, repr=False)
    contacts: Optional[TipContacts] = field(default=None, repr=False)
    _rotations: Optional[np.ndarray] = field(default=None, repr=False)

    @classmethod
    def from_measurements(
        cls,
        hand: HandModel,
        q: np.ndarray,
        T_world_object: pin.SE3,
        object_surface: Surface,
        forces: np.ndarray,
        in_contact: np.ndarray,
        kinematics: Optional[FingertipKinematics] = None,
        estimate: Optional[PoseEstimate] = None,
        previous: Optional[TipContacts] = None,
    ) -> 'MeasuredGrasp':
        """Contact geometry from forward kinematics and the object pose (the camera's, or that
        of the `estimate` of `ObjectPoseTracker`); forces from the tactile sensors.

        object_surface: the object's `Surface` (the shared model's `object.surface()`). Each
        tip sphere's contact on it is the inverse of eq. (8)
        (`cosam_core.tip_contacts.measure_tip_contacts`: the ball's closed forms, or on any
        surface the object's point nearest the tip's centre confirmed by Newton's method, with
        `previous`, the last sample's `contacts`, the fallback start); the contact point lies
        midway between the surfaces along the normal. The fingertips' forward kinematics
        are computed once for all blocks (`kinematics`; here unless given).
        """
        q = np.array(q, dtype=float)
        q.setflags(write=False)
        if kinematics is None:
            kinematics = fingertip_kinematics(hand, q)
        contacts, points, normals = measure_tip_contacts(
            T_world_object,
            kinematics.rotations,
            kinematics.positions,
            object_surface,
            hand.tip_radii,
            previous,
        )
        arrays = [
            points,
            normals,
            np.array(forces, dtype=float),
            np.array(in_contact, dtype=bool),
            contacts.eta,
            contacts.gaps,
        ]
        for array in arrays:
            array.setflags(write=False)
        points, normals, forces, in_contact, etas, gaps = arrays
        return cls(
            q,
            T_world_object,
            points,
            normals,
            forces,
            in_contact,
            etas,
            gaps,
            kinematics,
            estimate,
            contacts=contacts,
        )

    def contact_rotations_world(self) -> np.ndarray:
        """(3, 3, 3) contact frames R_world_contact (z = inward normal), computed once."""
        if self._rotations is None:
            self._rotations = contact_rotations(self.normals)
        return self._rotations

    def kinematics_of(self, hand: HandModel) -> FingertipKinematics:
        """The fingertip kinematics of q (`kinematics`; computed if the grasp was built
        without them)."""
        if self.kinematics is None:
            self.kinematics = fingertip_kinematics(hand, self.q)
        return self.kinematics


class ObjectPoseTracker:
    """g_po^m(k) for every block: the object state estimator (`ObjectStateEstimator`, the
    object's surface from the shared model) stepped once a sample on the fingertip frames of
    the sample's forward kinematics (eq. (5)), the tactile contacts (points and inward normals,
    world frame) and the camera frames that arrived, each at its capture sample.

    model: the shared model (its `object.surface()`); config: the estimator's noise model and
    history (`EstimatorConfig`).
    """

    def __init__(self, model: Model, config: EstimatorConfig):
        self.estimator = ObjectStateEstimator(model.object.surface(), config)

    @property
    def ready(self) -> bool:
        """True once the estimator has an estimate (after the first camera frame)."""
        return self.estimator.has_estimate

    def step(
        self,
        k: int,
        kinematics: FingertipKinematics,
        points: np.ndarray,
        normals: np.ndarray,
        in_contact: np.ndarray,
        frames: list[CameraFrame],
    ) -> PoseEstimate:
        """The estimate of sample k (T_world_object, covariance (6, 6), object body frame).
        Raises EstimatorNotReadyError before the first frame, InvalidInputError for bad
        input (the estimator then stays as it was)."""
        tips = [
            pin.SE3(R, p) for R, p in zip(kinematics.rotations, kinematics.positions, strict=True)
        ]
        contacts = TactileContacts(points, normals, in_contact)
        return PoseEstimate(*self.estimator.step(k, tips, contacts, frames))


@dataclass
class GraspForceOptimizer:
    """Problem 2 on the measured grasp: x^d(k+1) and τ = Jᵀx + g_ext with limits (2), cones (4).

    The problem is `cosam_core.grasp_model.grasp_force_problem` on the measured contacts,
    with the shared model's friction and grasp limits (the planner's Definition 1 uses the
    same), and a contact measured near its cone squeezed harder (`slip_guard_floors`;
    `slip_guard=False`: the model's floor alone).
    When the problem is infeasible, the last feasible forces are held and the result says so
    (`held`).
    """

    hand: HandModel
    model: Model  # the object's μ and the grasp limits
    objective: str = 'min_force'
    solver: str = DEFAULT_SOLVER
    slip_guard: bool = True
    tolerances: SolverTolerances = field(default_factory=SolverTolerances)
    last_feasible: Optional[GraspForceResult] = field(default=None, repr=False)
    # The last problem built: the next one keeps its constant data (grasp_force_problem).
    _problem: Optional[GraspForceProblem] = field(default=None, repr=False)

    def problem(
        self, grasp: MeasuredGrasp, wrench: np.ndarray, guarded: bool = True
    ) -> GraspForceProblem:
        """The force problem of eq. (1)–(4) for the desired object wrench F^d [N, N·m];
        guarded=False: without the slip guard's floors."""
        floors = (
            slip_guard_floors(
                grasp.forces, grasp.in_contact, self.model.object.friction, self.model.grasp
            )
            if self.slip_guard and guarded
            else None
        )
        self._problem = grasp_force_problem(
            self.hand,
            grasp.q,
            grasp.T_world_object,
            grasp.contact_points,
            grasp.contact_rotations_world(),
            wrench,
            self.model.object.friction,
            self.model.grasp,
            floors,
            kinematics=grasp.kinematics_of(self.hand),
            previous=self._problem,
        )
        return self._problem

    def step(self, grasp: MeasuredGrasp, wrench: np.ndarray) -> tuple:
        """(result, held): the solution for F^d(k+1); held=True when the last one is kept.

        When the slip guard's extra squeeze makes the problem infeasible (e.g. beyond the
        effort limits), the problem without it is solved: the guard never costs feasibility.
        """
        result = self._solve(self.problem(grasp, wrench))
        if not result.feasible and self.slip_guard:
            result = self._solve(self.problem(grasp, wrench, guarded=False))
        if result.feasible:
            self.last_feasible = result
            return result, False
        if self.last_feasible is None:
            return result, True
        return self.last_feasible, True

    def _solve(self, problem: GraspForceProblem) -> GraspForceResult:
        return solve_grasp_forces(
            problem,
            objective=self.objective,
            solver=self.solver,
            tolerances=self.tolerances,
            warm_start=self.last_feasible,
        )


# -- Compliant motion control and inverse kinematics, eq. (9), (14), (15), (7) ---------------


@dataclass
class CompliantMotionControl:
    """Eq. (15): V_pf^d = V_pf^K + K_c (F^d(k+1) − F^m(k)), then inverse kinematics.

    V_pf^K is eq. (9) solved for each fingertip (`fingertip_twist`) given V_po^d and η̇^d.
    The compliance K_c is diagonal in the contact frame (normal and tangential gains
    [m/(N·s)]), so a force error moves the tip, as the HKUST hand's position servos need.
    The four joints of a finger realise the tip-centre velocity and the tip's rotation rate
    about the world vertical (the axis of rolling along the equator): a 4×4 damped
    least-squares solve per finger, joint speeds clamped to the limits (7). The kinematic
    reference θ^K is integrated with pin.integrate; the servo target adds K_p⁻¹ τ^d so the
    position servos produce the optimised efforts τ^d = Jᵀx^d + g_ext (eq. (1)).
    `baseline=True` is eq. (10) alone: θ̇ = J⁺ Gᵀ V_po (minimum norm, all twelve joints), no
    contact control and no rotation row.
    """

    hand: HandModel
    servo_gains: np.ndarray  # K_p of the position servos [N·m/rad], (12,)
    control_period: float  # T0 [s]
    compliance_normal: float = 0.02  # [m/(N·s)]
    compliance_tangential: float = 0.0  # [m/(N·s)]
    max_compliance_speed: float = 0.02  # [m/s]
    damping: float = 1e-4  # of the least squares [m]
    rotation_weight: float = 0.01  # [m/rad]: how a rotation row weighs against metres
    baseline: bool = False
    spin_locked: bool = False  # the spin joints are locked: 3 joints a finger
    reference: Optional[np.ndarray] = field(default=None, repr=False)

    def reset(self, q: np.ndarray) -> None:
        """Restart the kinematic reference θ^K at the measured joints [rad]."""
        self.reference = np.asarray(q, dtype=float).copy()

    def kinematic_tip_velocities(
        self, grasp: MeasuredGrasp, object_twist: np.ndarray, eta_rates: np.ndarray
    ) -> np.ndarray:
        """V_pf^K (3, 6): eq. (9) per finger, [v (tip centre); ω] in the world frame."""
        return kinematic_tip_velocities(
            grasp.kinematics_of(self.hand).rotations, grasp.contacts, object_twist, eta_rates
        )

    def compliance_velocities(
        self, grasp: MeasuredGrasp, forces_desired: np.ndarray
    ) -> np.ndarray:
        """K_c (F^d − F^m) of eq. (14) (3, 6) on the measured grasp (`compliance_velocities`);
        the grasp monitor decides what a lasting loss of contact means."""
        return compliance_velocities(
            grasp.contact_rotations_world(),
            forces_desired,
            grasp.forces,
            grasp.in_contact,
            self.compliance_normal,
            self.compliance_tangential,
            self.max_compliance_speed,
        )

    def joint_velocities(
        self,
        q: np.ndarray,
        tip_velocities: np.ndarray,
        kinematics: Optional[FingertipKinematics] = None,
    ) -> np.ndarray:
        """θ̇ (12,) [rad/s] realising the fingertip velocities (damped least squares);
        kinematics: the fingertip kinematics of q, if known."""
        return tip_velocity_joint_rates(
            self.hand,
            q,
            tip_velocities,
            self.damping,
            self.rotation_weight,
            self.spin_locked,
            kinematics,
        )

    def step(
        self,
        grasp: MeasuredGrasp,
        object_twist: np.ndarray,
        eta_rates: np.ndarray,
        forces_desired: np.ndarray,
        efforts_desired: np.ndarray,
        hold: bool = False,
    ) -> np.ndarray:
        """Joint position targets θ^d(k+1) [rad] for the servos (eq. (15), then IK).

        hold: the safe hold: the kinematic reference stops (no motion, no compliance, which
        would chase a faulty tactile reading), the servos keep squeezing with τ^d.
        """
        if self.reference is None:
            self.reset(grasp.q)
        if hold:
            return clamp_to_limits(
                self.hand, self.reference + np.asarray(efforts_desired) / self.servo_gains
            )
        compliance = self.compliance_velocities(grasp, forces_desired)
        kinematics = grasp.kinematics_of(self.hand)
        if self.baseline:
            # Eq. (10) for the motion; the force loop is kept, only the motion law differs.
            qdot = self.baseline_joint_velocities(grasp, object_twist) + self.joint_velocities(
                grasp.q, compliance, kinematics
            )
        else:
            kinematic = self.kinematic_tip_velocities(grasp, object_twist, eta_rates)
            qdot = self.joint_velocities(
                grasp.q, desired_tip_velocities(kinematic, compliance), kinematics
            )
        qdot = clamp_joint_velocities(self.hand, qdot)
        self.reference = integrate_configuration(
            self.hand, self.reference, qdot, self.control_period
        )
        return clamp_to_limits(
            self.hand, self.reference + np.asarray(efforts_desired) / self.servo_gains
        )

    def baseline_joint_velocities(
        self, grasp: MeasuredGrasp, object_twist: np.ndarray
    ) -> np.ndarray:
        """Eq. (10) alone: θ̇ = J⁺ Gᵀ V_po, J the 9×12 PCWF hand Jacobian (Example 1)."""
        matrices = grasp_matrices(
            self.hand,
            grasp.q,
            grasp.T_world_object,
            grasp.contact_points,
            grasp.contact_rotations_world(),
            kinematics=grasp.kinematics_of(self.hand),
        )
        return object_motion_joint_velocities(matrices, object_twist)
