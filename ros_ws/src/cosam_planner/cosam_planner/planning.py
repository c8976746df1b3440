"""The dextrous manipulation planner: Problem 3 of the paper (§3), over Definition 1.

Given the current configuration c⁰ = (g_po⁰, η⁰, θ⁰, F⁰) and a goal object pose g_po¹, find a
feasible path c(t), t ∈ [0, T] (Definition 2) and sample it at T0 (eq. (11)). The task fixes
only the object pose; the contacts are free (§3), so the planner chooses them to raise the
grasp quality (footnote 1: the area of the contact triangle).

Planning works on the parameterisation variables (g_po, α_o): the object pose and the contact
points on the object, 2 per finger. θ follows from closure (8) by inverse kinematics, and the
rest of η (the contact angle ψ and the point on the tip α_f) from the fingertip poses, so every
configuration meets (8) exactly. Steps:

1. Goal contacts: the equilateral triangle on the ball's horizontal great circle, turned to
   the finger bases (the optimum of footnote 1), or, if that is infeasible at the goal, the
   nearest blend towards the current contacts that is feasible.
2. Direct screw motion: g_po along the screw of eq. (12) from g_po⁰ to g_po¹, contacts
   interpolated to the goal contacts; checked at a resolution (every step of at most
   position_resolution, rotation_resolution and contact_resolution) with Definition 1.
3. Otherwise a bidirectional RRT (RRT-Connect) over (g_po, α_o) with Definition 1 as the
   validity test and the same edge resolution, then random shortcutting.
4. Time parametrisation within the velocity limits (7): object linear and angular speed,
   contact speed, joint speeds (from the hand model); a smooth speed profile that starts and
   ends at rest. Then sampling at T0 (eq. (11)); θ by IK warm-started from the previous sample,
   (ψ, α_f) following the rolling of the tips as far as the spin joints allow, F = the gravity
   compensation (plus an extra wrench, if any).

Every step runs within a wall-time budget: a goal no path reaches is reported unreachable
with a reason, never searched for forever.
"""

from collections.abc import Sequence
import dataclasses
from dataclasses import dataclass, field
import math
import time
from typing import Optional

import numpy as np
import pinocchio as pin

from cosam_core.contact_kinematics import (
    contact_coordinates,
    contact_gap,
        sphere_coordinates,
    sphere_direction,
    wrap_angle,
)
from cosam_core.exceptions import CosamError, InvalidInputError, KinematicsError
from cosam_core.grasp_quality import optimal_triangle_area
from cosam_core.hand_model import fingertip_poses
from cosam_core.inverse_kinematics import grasp_configuration
from cosam_core.screws import QUATERNION_TOLERANCE, sample_times, screw_motion
from cosam_planner.feasibility import FeasibilityChecker, FeasibilityResult, GraspState

KNOWN_FRAMES = ('world',)
# Longest accepted goal duration [s].
MAX_DURATION = 3600.0

INVALID_GOAL = 'invalid_goal'
UNREACHABLE = 'unreachable'
PLANNED = 'planned'


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the planner (SI units, angles in radians).

    max_linear_speed [m/s], max_angular_speed [rad/s]: object speed limits; max_contact_speed:
    of each contact coordinate on the object [rad/s]; joint_speed_fraction: share of the
    hand's joint speed limits (MJCF) the path may use [-]; acceleration_time: time to reach full
    speed from rest [s]; position_resolution [m], rotation_resolution [rad],
    contact_resolution [rad]: largest step between two configurations checked along a motion;
    time_budget: wall time for the whole search [s]; max_iterations: RRT iterations;
    rrt_step: longest RRT extension, in resolution steps [-]; shortcut_iterations: random
    shortcut attempts; workspace_min, workspace_max: box of the ball centre [m], world;
    sampling_margin: the RRT samples the ball centre within this distance of the straight
    path [m]; max_orientation_deviation: of a sample from the start-goal rotation [rad];
    contact_sampling_sigma: spread of sampled contacts around the interpolated ones [rad];
    max_contact_latitude_sample: largest |latitude| of a sampled contact [rad];
    goal_contact_samples: random contact sets tried at the goal when the blends fail;
    ik_tolerance: tip-centre error of IK [m]; ik_iterations: IK iterations per configuration;
    ik_stride: the sampled path gets θ by IK at every ik_stride-th sample (interpolated in
    between); verify_stride: the closure (8) of the interpolated samples is checked on every
    verify_stride-th one (limits and collisions on every sample);
    max_penetration: largest squeeze depth carried over from the measured start [m];
    seed: of the RRT's random numbers (a plan is deterministic for a seed).
    """

    max_linear_speed: float = 0.01
    max_angular_speed: float = 0.1
    max_contact_speed: float = 0.06
    joint_speed_fraction: float = 0.5
    acceleration_time: float = 1.0
    position_resolution: float = 0.002
    rotation_resolution: float = 0.02
    contact_resolution: float = 0.02
    time_budget: float = 10.0
    max_iterations: int = 5000
    rrt_step: float = 6.0
    shortcut_iterations: int = 40
    workspace_min: tuple = (-0.06, -0.06, 0.07)
    workspace_max: tuple = (0.06, 0.06, 0.23)
    sampling_margin: float = 0.03
    max_orientation_deviation: float = 0.3
    contact_sampling_sigma: float = 0.15
    max_contact_latitude_sample: float = 0.35
    goal_contact_samples: int = 30
    ik_tolerance: float = 1e-7
    ik_iterations: int = 30
    ik_stride: int = 10
    verify_stride: int = 4
    max_penetration: float = 0.002
    seed: int = 0

    def __post_init__(self) -> None:
        positive = ('max_linear_speed', 'max_angular_speed', 'max_contact_speed',
                    'joint_speed_fraction', 'position_resolution', 'rotation_resolution',
                    'contact_resolution', 'time_budget', 'rrt_step', 'ik_tolerance',
                    'max_orientation_deviation', 'contact_sampling_sigma',
                    'max_contact_latitude_sample')
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InvalidInputError(f'planner {name} must be positive, got {value!r}')
        for name in ('acceleration_time', 'sampling_margin', 'max_penetration'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise InvalidInputError(f'planner {name} must be >= 0, got {value!r}')
        lo, hi = np.asarray(self.workspace_min, float), np.asarray(self.workspace_max, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(lo < hi):
            raise InvalidInputError('workspace_min must be below workspace_max (3 values [m])')
        if self.joint_speed_fraction > 1.0:
            raise InvalidInputError('joint_speed_fraction must be <= 1')
        for name in ('max_iterations', 'shortcut_iterations', 'goal_contact_samples',
                     'ik_iterations', 'ik_stride', 'verify_stride'):
            if getattr(self, name) < (0 if name in ('shortcut_iterations',
                                                    'goal_contact_samples') else 1):
                raise InvalidInputError(f'planner {name} is out of range')


@dataclass(frozen=True)
class PlannedPath:
    """A feasible path sampled at T0 (eq. (11)).

    times: t_k [s] from the path's start, (K,); states: c(t_k); sample_period: T0 [s];
    waypoints: the coarse path as (g_po, α_o (k, 2)) pairs; method: 'direct', 'rrt' or 'hold';
    quality: grasp quality per sample (contact triangle area / optimum) [-];
    planning_time: wall time spent [s]; sampling_time: of which sampling at T0 [s];
    iterations: RRT iterations (0 for direct);
    max_joint_speed_ratio: largest joint speed / allowed speed over the samples [-].
    """

    times: np.ndarray
    states: list
    sample_period: float
    waypoints: list
    method: str
    quality: np.ndarray
    planning_time: float = 0.0
    iterations: int = 0
    max_joint_speed_ratio: float = 0.0
    sampling_time: float = 0.0

    @property
    def duration(self) -> float:
        """T [s]."""
        return float(self.times[-1])


@dataclass(frozen=True)
class PlanResult:
    """Outcome of plan(): status PLANNED, INVALID_GOAL or UNREACHABLE; reason; path."""

    status: str
    reason: str
    path: Optional[PlannedPath] = None
    planning_time: float = 0.0
    iterations: int = 0

    @property
    def success(self) -> bool:
        return self.status == PLANNED


@dataclass
class _Node:
    """A tree node: object pose, contacts on the object (k, 2), IK solution, parent index."""

    pose: pin.SE3
    alpha: np.ndarray
    q: np.ndarray
    parent: int = -1
    forces: object = None


# Sampling a found path may go on until this many budgets after the start of plan() (IK at
# every knot is slow on a loaded machine; a pathological path must still end).
SAMPLING_BUDGETS = 3.0


class _BudgetExceededError(Exception):
    pass


@dataclass
class _Search:
    """Book-keeping of one plan() call: the wall-time deadlines and the last failure.

    deadline: of the search [s, perf_counter]; sampling_deadline: of sampling a path found
    (IK at every knot), which may go on beyond it (SAMPLING_BUDGETS): a path found late is
    still delivered, a pathological one (IK failing knot after knot) is not waited for
    forever.
    """

    deadline: float
    sampling_deadline: float = math.inf
    last_failure: str = ''
    checks: int = 0
    iterations: int = 0
    sampling_time: float = 0.0
    failures: dict = field(default_factory=dict)

    def tick(self) -> None:
        if time.perf_counter() > self.deadline:
            raise _BudgetExceededError()

    def tick_sampling(self) -> None:
        if time.perf_counter() > self.sampling_deadline:
            raise _BudgetExceededError()

    def record(self, result: FeasibilityResult) -> None:
        self.last_failure = str(result)
        self.failures[result.kind] = self.failures.get(result.kind, 0) + 1


def contact_triangle_quality(alpha: np.ndarray, object_radius: float) -> np.ndarray | float:
    """Footnote 1's grasp quality, vectorised over configurations (the planner scores many at
    once; cosam_core.grasp_quality is the per-grasp reference): triangle area / optimum [-].

    alpha: (3, 2) contact (latitude, longitude) on the object [rad], or (N, 3, 2) for N
    configurations; the optimum is the equilateral triangle on a great circle, (3√3/4) R².
    """
    alpha = np.asarray(alpha, dtype=float)
    lat, lon = alpha[..., 0], alpha[..., 1]
    points = object_radius * np.stack(
        [np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=-1)
    cross = np.cross(points[..., 1, :] - points[..., 0, :], points[..., 2, :] - points[..., 0, :])
    quality = 0.5 * np.linalg.norm(cross, axis=-1) / optimal_triangle_area(object_radius)
    return float(quality) if quality.ndim == 0 else quality


def check_goal(position: np.ndarray, quaternion_xyzw: np.ndarray, frame_id: str,
               duration: float, max_linear_speed: float = 0.0,
               max_angular_speed: float = 0.0) -> tuple[Optional[pin.SE3], str]:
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
        return None, (f'goal quaternion norm {norm:.6g} is not within {QUATERNION_TOLERANCE:g} '
                      'of 1')
    if frame_id not in KNOWN_FRAMES:
        return None, f'unknown goal frame {frame_id!r} (known: {", ".join(KNOWN_FRAMES)})'
    if not math.isfinite(duration) or duration < 0.0 or duration > MAX_DURATION:
        return None, f'goal duration {duration} s is not within [0, {MAX_DURATION:g}] s'
    for name, value in (('max_linear_speed', max_linear_speed),
                        ('max_angular_speed', max_angular_speed)):
        if not math.isfinite(value) or value < 0.0:
            return None, f'goal {name} {value} is not 0 (default) or a positive speed'
    x, y, z, w = quat / norm
    return pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), p), ''


class ManipulationPlanner:
    """Problem 3 for one hand and scene (see the module docstring).

    checker: Definition 1 (its scene may be swapped when obstacles change); config: settings.
    Not thread-safe (IK and the checker use scratch data): one planner per thread.
    """

    def __init__(self, checker: FeasibilityChecker, config: PlannerConfig = PlannerConfig()):
        self.checker = checker
        self.hand = checker.hand
        self.config = config
        self.radius = checker.config.ball_radius
        self.joint_speed_limit = config.joint_speed_fraction * self.hand.v_limit
        self.base_longitudes = self._finger_base_longitudes()

    # -- helpers -----------------------------------------------------------------------

    def _finger_base_longitudes(self) -> np.ndarray:
        """Longitude [rad] of each finger's base in the world frame (from the model)."""
        model = self.hand.model
        angles = []
        for sl in self.hand.finger_q:
            jid = model.getJointId(self.hand.joint_names[sl.start])
            p = model.jointPlacements[jid].translation
            angles.append(math.atan2(p[1], p[0]))
        return np.array(angles)

    def equilateral_contacts(self, T_world_object: pin.SE3) -> np.ndarray:
        """Contacts (k, 2) [rad] in the object frame of footnote 1's optimum: an equilateral
        triangle on the ball's world-horizontal great circle, turned closest to the finger
        bases' longitudes."""
        k = self.hand.num_fingers
        order = np.argsort(self.base_longitudes)
        offsets = np.zeros(k)
        offsets[order] = 2.0 * math.pi * np.arange(k) / k
        phi = np.angle(np.sum(np.exp(1j * (self.base_longitudes - offsets))))
        azimuths = phi + offsets
        directions = np.column_stack([np.cos(azimuths), np.sin(azimuths), np.zeros(k)])
        R = T_world_object.rotation
        return np.array([sphere_coordinates(R.T @ d) for d in directions])

    def _penetration(self, start: GraspState) -> np.ndarray:
        return np.clip(np.asarray(start.penetration, dtype=float), 0.0,
                       self.config.max_penetration)

    def _eta_target(self, alpha: np.ndarray, reference: Optional[np.ndarray]) -> np.ndarray:
        """η (k, 5) with the contacts alpha and (ψ, α_f) of reference (default: π, (0, 0))."""
        eta = np.zeros((self.hand.num_fingers, 5))
        eta[:, 2] = math.pi
        if reference is not None:
            eta[:, 2:5] = reference[:, 2:5]
        eta[:, 0:2] = alpha
        return eta

    def _solve_ik(self, pose: pin.SE3, eta: np.ndarray, q_init: Optional[np.ndarray],
                  depth: np.ndarray, iterations: Optional[int] = None) -> np.ndarray:
        return grasp_configuration(self.hand, pose, self.radius, eta, penetration=depth,
                                   q_init=q_init, tol=self.config.ik_tolerance,
                                   max_iterations=iterations or self.config.ik_iterations)

    def _state(self, pose: pin.SE3, q: np.ndarray, depth: np.ndarray,
               extra_wrench: Optional[np.ndarray]) -> GraspState:
        tips = fingertip_poses(self.hand, q)
        eta = np.array([contact_coordinates(pose, tip, self.radius, self.hand.tip_radius[i])
                        for i, tip in enumerate(tips)])
        return GraspState(pose, eta, q, self.checker.object_wrench(pose, extra_wrench),
                          depth.copy())

    def evaluate(self, pose: pin.SE3, alpha: np.ndarray, q_init: Optional[np.ndarray],
                 depth: np.ndarray, extra_wrench: Optional[np.ndarray] = None,
                 warm_start=None, reference_eta: Optional[np.ndarray] = None,
                 ) -> tuple[Optional[GraspState], FeasibilityResult]:
        """The configuration at (g_po, α_o) and its Definition 1 check.

        The ball alone is checked against the environment first (no IK needed), then θ from
        IK (q_init: warm start; a failure is 'reach: <finger>', no θ within the limits (7)
        meets the closure (8)), then the whole of Definition 1. Returns (state or None, result).
        """
        blocked = self.checker.scene.object_collisions(pose)
        if blocked:
            return None, FeasibilityResult(
                False, f'collision: {blocked[0]}',
                f'the ball alone: distance {blocked[0].distance * 1e3:.2f} mm',
                collisions=tuple(blocked))
        if np.any(np.abs(alpha[:, 0]) > self.checker.config.max_contact_latitude):
            return None, FeasibilityResult(False, 'contact_limit: latitude',
                                           f'{np.abs(alpha[:, 0]).max():.3f} rad')
        eta = self._eta_target(alpha, reference_eta)
        try:
            q = self._solve_ik(pose, eta, q_init, depth)
        except KinematicsError as error:
            if q_init is None:
                return None, FeasibilityResult(False, f'reach: {_finger_of(error)}', str(error))
            try:
                q = self._solve_ik(pose, eta, None, depth, iterations=200)
            except KinematicsError as error2:
                return None, FeasibilityResult(False, f'reach: {_finger_of(error2)}',
                                               str(error2))
        state = self._state(pose, q, depth, extra_wrench)
        return state, self.checker.check(state, warm_start=warm_start)

    # -- metric and interpolation ----------------------------------------------------------

    def _steps(self, a_pose: pin.SE3, a_alpha: np.ndarray, b_pose: pin.SE3,
               b_alpha: np.ndarray) -> float:
        """Largest component of the motion a → b in resolution steps [-]."""
        c = self.config
        delta = pin.log6(a_pose.actInv(b_pose)).vector
        linear = np.linalg.norm(b_pose.translation - a_pose.translation)
        return max(linear / c.position_resolution,
                   np.linalg.norm(delta[3:]) / c.rotation_resolution,
                   float(np.max(np.abs(b_alpha - a_alpha))) / c.contact_resolution)

    def _distance(self, a: _Node, pose: pin.SE3, alpha: np.ndarray) -> float:
        """Weighted distance [resolution steps] for nearest-neighbour queries."""
        c = self.config
        linear = np.linalg.norm(pose.translation - a.pose.translation) / c.position_resolution
        angle = np.linalg.norm(pin.log3(a.pose.rotation.T @ pose.rotation))
        contacts = np.linalg.norm(alpha - a.alpha) / c.contact_resolution
        return math.sqrt(linear**2 + (angle / c.rotation_resolution)**2 + contacts**2)

    @staticmethod
    def _interpolate(a_pose: pin.SE3, a_alpha: np.ndarray, b_pose: pin.SE3, b_alpha: np.ndarray,
                     s: float) -> tuple[pin.SE3, np.ndarray]:
        """The screw of eq. (12) from a to b (object frame) and linear contacts, at s ∈ [0, 1]."""
        twist = pin.log6(a_pose.actInv(b_pose)).vector
        pose = screw_motion(a_pose, twist, 1.0, s, spatial=False)
        return pose, a_alpha + s * (b_alpha - a_alpha)

    def _check_motion(self, start: _Node, b_pose: pin.SE3, b_alpha: np.ndarray,
                      depth: np.ndarray, extra_wrench, search: _Search,
                      partial: bool = False) -> list[_Node]:
        """Check the motion start → b at the resolution; returns the feasible nodes reached
        (all of them up to b, or [] if any is infeasible; with partial, the feasible prefix)."""
        n = max(1, math.ceil(self._steps(start.pose, start.alpha, b_pose, b_alpha) - 1e-9))
        nodes, previous = [], start
        for i in range(1, n + 1):
            search.tick()
            pose, alpha = self._interpolate(start.pose, start.alpha, b_pose, b_alpha, i / n)
            state, result = self.evaluate(pose, alpha, previous.q, depth, extra_wrench,
                                          warm_start=previous.forces)
            search.checks += 1
            if not result.feasible:
                search.record(result)
                return nodes if partial else []
            previous = _Node(pose, alpha, state.joint_positions, forces=result.grasp_forces)
            nodes.append(previous)
        return nodes

    # -- goal contacts -----------------------------------------------------------------------

    def goal_contacts(self, goal: pin.SE3, start_alpha: np.ndarray, depth: np.ndarray,
                      extra_wrench: Optional[np.ndarray] = None,
                      search: Optional[_Search] = None,
                      rng: Optional[np.random.Generator] = None,
                      ) -> tuple[Optional[_Node], str]:
        """The best-quality feasible contacts at the goal: the equilateral optimum, else blends
        towards the current contacts, else random sets around them. Returns (node, reason).

        start_alpha: current contacts (k, 2) [rad]; depth: squeeze per finger [m];
        search / rng: the budget and random numbers of a plan (default: fresh ones).
        """
        search = search or _Search(deadline=time.perf_counter() + self.config.time_budget)
        rng = rng or np.random.default_rng(self.config.seed)
        target = self.equilateral_contacts(goal)
        target[:, 1] = start_alpha[:, 1] + wrap_angle(target[:, 1] - start_alpha[:, 1])
        first_failure = ''
        for blend in (1.0, 0.75, 0.5, 0.25, 0.0):
            search.tick()
            alpha = start_alpha + blend * (target - start_alpha)
            state, result = self.evaluate(goal, alpha, None, depth, extra_wrench)
            if result.feasible:
                return _Node(goal, alpha, state.joint_positions,
                             forces=result.grasp_forces), ''
            if result.kind == 'collision' and state is None:
                return None, f'the goal pose is in collision: {result}'
            first_failure = first_failure or str(result)
        best, best_quality = None, -1.0
        sigma = self.config.contact_sampling_sigma
        for _ in range(self.config.goal_contact_samples):
            search.tick()
            alpha = target + rng.normal(0.0, sigma, target.shape)
            alpha[:, 0] = np.clip(alpha[:, 0], -self.config.max_contact_latitude_sample,
                                  self.config.max_contact_latitude_sample)
            state, result = self.evaluate(goal, alpha, None, depth, extra_wrench)
            if result.feasible:
                quality = contact_triangle_quality(alpha, self.radius)
                if quality > best_quality:
                    best = _Node(goal, alpha, state.joint_positions, forces=result.grasp_forces)
                    best_quality = quality
        if best is not None:
            return best, ''
        return None, f'no feasible grasp at the goal pose: {first_failure}'

    # -- the planner ---------------------------------------------------------------------------

    def plan(self, start: GraspState, goal: pin.SE3, sample_period: float,
             duration: float = 0.0, max_linear_speed: float = 0.0,
             max_angular_speed: float = 0.0, extra_wrench: Optional[np.ndarray] = None,
             time_budget: Optional[float] = None) -> PlanResult:
        """Problem 3 from c⁰ = start to the goal object pose, sampled at T0 = sample_period.

        start: the current (measured) configuration, the first sample of the path; goal: g_po¹
        (world frame); duration: T [s], 0 for the fastest within the limits (a shorter one is
        stretched to that); max_linear_speed [m/s], max_angular_speed [rad/s]: 0 for the
        configured limits, else the smaller one applies; extra_wrench: added to F along the
        path, object frame [N, N·m]; time_budget: wall time [s] (default config.time_budget).
        """
        t0 = time.perf_counter()
        cfg = self.config
        budget = cfg.time_budget if time_budget is None else float(time_budget)
        search = _Search(deadline=t0 + budget, sampling_deadline=t0 + SAMPLING_BUDGETS * budget)
        rng = np.random.default_rng(cfg.seed)
        if not (math.isfinite(sample_period) and sample_period > 0.0):
            raise InvalidInputError(f'sample_period must be positive [s], got {sample_period}')
        p_goal = goal.translation
        lo, hi = np.asarray(cfg.workspace_min), np.asarray(cfg.workspace_max)
        if np.any(p_goal < lo) or np.any(p_goal > hi):
            return PlanResult(UNREACHABLE, f'goal position {np.round(p_goal, 4).tolist()} m is '
                              f'outside the workspace box {lo.tolist()}..{hi.tolist()} m')
        depth = self._penetration(start)
        start_alpha = np.asarray(start.contact_coordinates, dtype=float)[:, 0:2].copy()
        start_check = self.checker.check(start)
        if not start_check.feasible:
            return PlanResult(UNREACHABLE,
                              f'the start configuration is not feasible: {start_check}')
        root = _Node(start.object_pose, start_alpha, np.asarray(start.joint_positions, float),
                     forces=start_check.grasp_forces)
        sampling = (start, depth, sample_period, duration, max_linear_speed, max_angular_speed,
                    extra_wrench)
        path = None
        try:
            goal_node, reason = self.goal_contacts(goal, start_alpha, depth, extra_wrench,
                                                   search, rng)
            if goal_node is None:
                return PlanResult(UNREACHABLE, reason, planning_time=time.perf_counter() - t0)
            waypoints = self._direct(root, goal_node, start_alpha, depth, extra_wrench, search)
            if waypoints is not None:
                path = self._try_sample(waypoints, 'direct', search, *sampling)
            while path is None:
                # A sampled path can still fail (the rolling tips reach a limit the search
                # did not see): search again, with the random numbers going on.
                waypoints = self._rrt(root, goal_node, depth, extra_wrench, search, rng)
                waypoints = self._shortcut(waypoints, depth, extra_wrench, search, rng)
                path = self._try_sample(waypoints, 'rrt', search, *sampling)
        except _BudgetExceededError:
            elapsed = time.perf_counter() - t0
            why = f'; last infeasible configuration: {search.last_failure}' if (
                search.last_failure) else ''
            return PlanResult(UNREACHABLE, f'no feasible path found within the planning budget '
                              f'of {budget:g} s ({search.checks} configurations checked, '
                              f'failures by constraint {search.failures}){why}',
                              planning_time=elapsed, iterations=search.iterations)
        except _ExhaustedError as error:
            return PlanResult(UNREACHABLE, str(error), planning_time=time.perf_counter() - t0,
                              iterations=search.iterations)
        elapsed = time.perf_counter() - t0
        path = dataclasses.replace(path, planning_time=elapsed, iterations=search.iterations,
                                   sampling_time=search.sampling_time)
        return PlanResult(PLANNED, f'{path.method} path of {path.duration:.2f} s, '
                          f'{len(path.states)} samples, planned in {elapsed:.2f} s',
                          path, elapsed, search.iterations)

    def _try_sample(self, waypoints: list[_Node], method: str, search: _Search, *sampling,
                    ) -> Optional[PlannedPath]:
        """_sample, or None (the failure recorded in search) if a sample is infeasible."""
        t0 = time.perf_counter()
        try:
            path = self._sample(*sampling[:2], waypoints, *sampling[2:], search=search)
        except (CosamError, ValueError) as error:
            search.last_failure = f'sampling the {method} path: {error}'
            search.failures['sampling'] = search.failures.get('sampling', 0) + 1
            return None
        finally:
            search.sampling_time += time.perf_counter() - t0
        return dataclasses.replace(path, method=method)

    def _direct(self, root: _Node, goal: _Node, start_alpha: np.ndarray, depth, extra_wrench,
                search: _Search) -> Optional[list[_Node]]:
        """The screw motion to the goal with the contacts moving to the goal contacts; then
        with the contacts held, if those are feasible at the goal. None if both fail."""
        nodes = self._check_motion(root, goal.pose, goal.alpha, depth, extra_wrench, search)
        if nodes:
            return [root, nodes[-1]]
        if np.allclose(goal.alpha, start_alpha):
            return None
        nodes = self._check_motion(root, goal.pose, start_alpha, depth, extra_wrench, search)
        if nodes:
            return [root, nodes[-1]]
        return None

    # -- RRT-Connect ---------------------------------------------------------------------------

    def _sample_config(self, root: _Node, goal: _Node, rng: np.random.Generator,
                       ) -> tuple[pin.SE3, np.ndarray]:
        """A random (g_po, α_o) around the straight start-goal motion."""
        cfg = self.config
        u = rng.uniform()
        p = (1.0 - u) * root.pose.translation + u * goal.pose.translation
        p = p + rng.uniform(-cfg.sampling_margin, cfg.sampling_margin, 3)
        p = np.clip(p, cfg.workspace_min, cfg.workspace_max)
        relative = pin.log3(root.pose.rotation.T @ goal.pose.rotation)
        w = rng.normal(size=3)
        w *= cfg.max_orientation_deviation * rng.uniform() ** (1.0 / 3.0) / np.linalg.norm(w)
        R = root.pose.rotation @ pin.exp3(u * relative) @ pin.exp3(w)
        alpha = root.alpha + u * (goal.alpha - root.alpha)
        alpha = alpha + rng.normal(0.0, cfg.contact_sampling_sigma, alpha.shape)
        alpha[:, 0] = np.clip(alpha[:, 0], -cfg.max_contact_latitude_sample,
                              cfg.max_contact_latitude_sample)
        return pin.SE3(R, p), alpha

    def _extend(self, tree: list[_Node], pose: pin.SE3, alpha: np.ndarray, depth, extra_wrench,
                search: _Search) -> tuple[int, bool]:
        """Grow tree one step towards (pose, alpha); returns (new index or -1, reached)."""
        distances = [self._distance(node, pose, alpha) for node in tree]
        nearest = int(np.argmin(distances))
        near = tree[nearest]
        steps = self._steps(near.pose, near.alpha, pose, alpha)
        reached = steps <= self.config.rrt_step
        if not reached:
            pose, alpha = self._interpolate(near.pose, near.alpha, pose, alpha,
                                            self.config.rrt_step / steps)
        nodes = self._check_motion(near, pose, alpha, depth, extra_wrench, search)
        if not nodes:
            return -1, False
        node = nodes[-1]
        node.parent = nearest
        tree.append(node)
        return len(tree) - 1, reached

    def _rrt(self, root: _Node, goal: _Node, depth, extra_wrench, search: _Search,
             rng: np.random.Generator) -> list[_Node]:
        """RRT-Connect (Kuffner & LaValle) between the start and goal configurations; the
        iterations count in search (max_iterations over all attempts of a plan)."""
        trees = ([_Node(root.pose, root.alpha, root.q, forces=root.forces)],
                 [_Node(goal.pose, goal.alpha, goal.q, forces=goal.forces)])
        a, b = 0, 1
        while search.iterations < self.config.max_iterations:
            search.iterations += 1
            search.tick()
            pose, alpha = self._sample_config(root, goal, rng)
            index, _ = self._extend(trees[a], pose, alpha, depth, extra_wrench, search)
            if index >= 0:
                target = trees[a][index]
                while True:
                    other, reached = self._extend(trees[b], target.pose, target.alpha, depth,
                                                  extra_wrench, search)
                    if other < 0:
                        break
                    if reached:
                        path_a = _branch(trees[a], index)
                        path_b = _branch(trees[b], other)
                        # The two meet at the same configuration: drop one copy.
                        path = path_a + path_b[::-1][1:]
                        if a == 1:
                            path = path[::-1]
                        return path
            a, b = b, a
        raise _ExhaustedError(f'no feasible path found in {self.config.max_iterations} RRT '
                              f'iterations; last infeasible configuration: '
                              f'{search.last_failure}', search.iterations)

    def _shortcut(self, path: list[_Node], depth, extra_wrench, search: _Search,
                  rng: np.random.Generator) -> list[_Node]:
        """Random shortcutting: replace a sub-path by the direct motion when it is feasible."""
        path = list(path)
        for _ in range(self.config.shortcut_iterations):
            if len(path) <= 2:
                break
            try:
                search.tick()
            except _BudgetExceededError:
                break  # a path is known: the budget only shortens the shortcutting
            i, j = sorted(rng.choice(len(path), size=2, replace=False))
            if j - i < 2:
                continue
            try:
                nodes = self._check_motion(path[i], path[j].pose, path[j].alpha, depth,
                                           extra_wrench, search)
            except _BudgetExceededError:
                break
            if nodes:
                path = path[:i + 1] + path[j:]
        return path

    # -- time parametrisation and sampling ---------------------------------------------------

    def _segment_times(self, waypoints: list[_Node], linear_speed: float,
                       angular_speed: float) -> np.ndarray:
        """Time [s] of each segment at full speed within the object and contact limits."""
        times = []
        for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
            linear = np.linalg.norm(b.pose.translation - a.pose.translation)
            angle = np.linalg.norm(pin.log3(a.pose.rotation.T @ b.pose.rotation))
            contacts = float(np.max(np.abs(b.alpha - a.alpha)))
            joints = float(np.max(np.abs(b.q - a.q) / self.joint_speed_limit))
            times.append(max(linear / linear_speed, angle / angular_speed,
                             contacts / self.config.max_contact_speed, joints, 1e-9))
        return np.array(times)

    def _sample(self, start: GraspState, depth: np.ndarray, waypoints: list[_Node],
                sample_period: float, duration: float, max_linear_speed: float,
                max_angular_speed: float, extra_wrench,
                search: Optional[_Search] = None) -> PlannedPath:
        """Time-parametrise the waypoints and sample them at T0 (eq. (11)); `search`: its
        sampling deadline is checked at every IK knot and verified sample (None: none)."""
        cfg = self.config
        linear = min(cfg.max_linear_speed, max_linear_speed or math.inf)
        angular = min(cfg.max_angular_speed, max_angular_speed or math.inf)
        segment = self._segment_times(waypoints, linear, angular)
        stretch = 1.0
        for _ in range(4):
            profile = SpeedProfile(float(np.sum(segment)) * stretch, cfg.acceleration_time)
            T = max(profile.duration, duration)
            times = sample_times(T, sample_period)
            states = self._dense_states(start, waypoints, segment, profile, T, times, depth,
                                        extra_wrench, search)
            ratio = self._joint_speed_ratio(states, times)
            if ratio <= 1.0 + 1e-9:
                break
            # Joints faster than allowed between the waypoints' own samples: slow down.
            stretch *= ratio * 1.05
        else:
            raise ValueError(f'joint speeds stay {ratio:.2f} × over the limit')
        stride = self.config.verify_stride
        for k, state in enumerate(states):
            if search is not None:
                search.tick_sampling()
            result = self.checker.check(state, check_forces=False,
                                        check_closure=(k % stride == 0 or k == len(states) - 1))
            if not result.feasible:
                raise ValueError(f'sample {k} of {len(states)} is not feasible: {result}')
        quality = contact_triangle_quality(
            np.array([s.contact_coordinates[:, 0:2] for s in states]), self.radius)
        return PlannedPath(times, states, sample_period,
                           [(w.pose, w.alpha.copy()) for w in waypoints], 'direct', quality,
                           max_joint_speed_ratio=ratio)

    def _dense_states(self, start: GraspState, waypoints: list[_Node], segment: np.ndarray,
                      profile: 'SpeedProfile', T: float, times: np.ndarray, depth: np.ndarray,
                      extra_wrench, search: Optional[_Search] = None) -> list[GraspState]:
        """c(t_k) for every sample; the first is the start itself.

        At the knots (at most ik_stride samples and half a resolution step apart, on both sides
        of every waypoint, and the last sample) θ comes from IK warm-started from the previous
        knot, with (ψ, α_f) rolled along with the contacts (no slip, no spin about the normal)
        and η then read off the fingertip poses; between knots θ and η are interpolated (joint
        space, angles unwrapped), which meets the closure (8) to second order in the knot
        spacing (refined where it does not: _fill); g_po is
        always on the screw and F the gravity compensation of its pose.
        """
        boundaries = np.concatenate([[0.0], np.cumsum(segment)])
        total = boundaries[-1]
        tau = np.array([total * profile.fraction(t * profile.duration / T) for t in times])
        K = len(times)
        poses, alphas, segments = [], [], []
        for value in tau:
            i = int(np.clip(np.searchsorted(boundaries, value, side='right') - 1, 0,
                            len(segment) - 1))
            s = float(np.clip((value - boundaries[i]) / segment[i], 0.0, 1.0))
            a, b = waypoints[i], waypoints[i + 1]
            pose, alpha = self._interpolate(a.pose, a.alpha, b.pose, b.alpha, s)
            poses.append(pose)
            alphas.append(alpha)
            segments.append(i)
        # Knots: at most ik_stride samples and half a resolution step apart, and on both
        # sides of every waypoint (no interpolation across a corner of the path).
        knots, last = [0], 0
        for k in range(1, K):
            corner = segments[k] != segments[k - 1]
            if corner and knots[-1] != k - 1:
                knots.append(k - 1)
                last = k - 1
            if (corner or k == K - 1 or k - last >= self.config.ik_stride
                    or self._steps(poses[last], alphas[last], poses[k], alphas[k]) >= 0.5):
                knots.append(k)
                last = k
        states: list[Optional[GraspState]] = [None] * K
        states[0] = start
        for a, b in zip(knots[:-1], knots[1:], strict=True):
            states[b] = self._knot(states[a], poses[b], alphas[b], depth, extra_wrench, search)
            self._fill(states, a, b, tau, poses, alphas, depth, extra_wrench, search)
        return states

    def _knot(self, previous: GraspState, pose: pin.SE3, alpha: np.ndarray, depth: np.ndarray,
              extra_wrench, search: Optional[_Search] = None) -> GraspState:
        """The configuration at (pose, alpha) by IK from previous, the tips rolled along
        (`search`: its sampling deadline checked first)."""
        if search is not None:
            search.tick_sampling()
        eta = self._eta_target(alpha, self._rolled(previous, alpha))
        q = np.asarray(previous.joint_positions, dtype=float)
        for iterations in (3, self.config.ik_iterations, 200):
            try:
                q = self._solve_ik(pose, eta, q, depth, iterations=iterations)
                break
            except KinematicsError:
                if iterations == 200:
                    raise
        return self._state(pose, q, depth, extra_wrench)

    def _fill(self, states: list, a: int, b: int, tau: np.ndarray, poses: list, alphas: list,
              depth: np.ndarray, extra_wrench, search: Optional[_Search] = None) -> None:
        """Interpolate θ and η between the knots a and b; where the middle sample misses the
        closure (8) by more than a quarter of its tolerance, make it a knot and recurse."""
        if b - a <= 1:
            return
        qa, qb = states[a].joint_positions, states[b].joint_positions
        ea = states[a].contact_coordinates
        de = wrap_angle(states[b].contact_coordinates - ea)
        span = tau[b] - tau[a]

        def interpolated(k: int) -> GraspState:
            w = (tau[k] - tau[a]) / span if span > 0.0 else (k - a) / (b - a)
            return GraspState(poses[k], wrap_angle(ea + w * de), qa + w * (qb - qa),
                              self.checker.object_wrench(poses[k], extra_wrench), depth.copy())

        m = (a + b) // 2
        middle = interpolated(m)
        residual = self.checker.closure_residuals(middle).max(axis=0)
        cfg = self.checker.config
        if (residual[0] <= 0.25 * cfg.closure_tolerance
                and residual[1] <= 0.25 * cfg.closure_rotation_tolerance):
            for k in range(a + 1, b):
                states[k] = middle if k == m else interpolated(k)
            return
        states[m] = self._knot(states[a], poses[m], alphas[m], depth, extra_wrench, search)
        self._fill(states, a, m, tau, poses, alphas, depth, extra_wrench, search)
        self._fill(states, m, b, tau, poses, alphas, depth, extra_wrench, search)

    def _rolled(self, state: GraspState, alpha: np.ndarray) -> np.ndarray:
        """η of the tips rolled (no slip, no spin about the normal) from state's contacts to
        the contacts alpha (k, 2): the tip turns relative to the object by ω = n × Δp / r,
        Δp the tip centre's displacement on the object (Montana's rolling, first order)."""
        hand, radius = self.hand, self.radius
        rolled = np.array(state.contact_coordinates, dtype=float)
        tips = fingertip_poses(hand, state.joint_positions)
        for i, tip in enumerate(tips):
            T_of = state.object_pose.actInv(tip)
            distance = np.linalg.norm(T_of.translation)
            p_new = distance * sphere_direction(alpha[i])
            middle = T_of.translation + p_new
            norm = np.linalg.norm(middle)
            if norm < 1e-12:
                continue
            omega = np.cross(middle / norm, p_new - T_of.translation) / hand.tip_radius[i]
            T_new = pin.SE3(pin.exp3(omega) @ T_of.rotation, p_new)
            rolled[i] = contact_coordinates(pin.SE3.Identity(), T_new, radius,
                                            hand.tip_radius[i])
        rolled[:, 0:2] = alpha
        return rolled

    def _joint_speed_ratio(self, states: list[GraspState], times: np.ndarray) -> float:
        """Largest |Δθ| / (Δt θ̇_max) between consecutive samples [-]."""
        q = np.array([s.joint_positions for s in states])
        if len(q) < 2:
            return 0.0
        dt = np.diff(times)[:, None]
        return float(np.max(np.abs(np.diff(q, axis=0)) / (dt * self.joint_speed_limit)))

    def hold_path(self, state: GraspState, sample_period: float) -> PlannedPath:
        """A path of one configuration: hold the object where it is (cancel, replanning)."""
        alpha = np.asarray(state.contact_coordinates)[:, 0:2]
        quality = np.array([contact_triangle_quality(alpha, self.radius)])
        return PlannedPath(np.zeros(1), [state], sample_period,
                           [(state.object_pose, alpha.copy())], 'hold', quality)

    def first_infeasible(self, states: Sequence[GraspState], start_index: int = 0,
                         stride: int = 1, check_forces: bool = False,
                         ) -> Optional[tuple[int, FeasibilityResult]]:
        """The first sample from start_index on (every stride-th, and the last) that fails
        Definition 1 (without the grasp forces unless check_forces), or None."""
        last = len(states) - 1
        indices = list(range(max(0, start_index), last + 1, max(1, stride)))
        if indices and indices[-1] != last:
            indices.append(last)
        for k in indices:
            result = self.checker.check(states[k], check_forces=check_forces)
            if not result.feasible:
                return k, result
        return None


class _ExhaustedError(Exception):
    def __init__(self, message: str, iterations: int):
        super().__init__(message)
        self.iterations = iterations


class SpeedProfile:
    """A rest-to-rest time scaling of a path of length L (in seconds at full speed).

    The speed rises from 0 to its peak along a raised cosine in ramp time, cruises, and falls
    the same way: peak 1 (full speed) when L ≥ acceleration_time, else lower (same
    acceleration). fraction(t) ∈ [0, 1] is the share of the path done at t ∈ [0, duration] [s].
    """

    def __init__(self, length: float, acceleration_time: float):
        self.length = max(float(length), 0.0)
        ta = max(float(acceleration_time), 0.0)
        if ta == 0.0 or self.length >= ta:
            self.ramp, self.peak = ta, 1.0
        else:
            self.ramp = math.sqrt(self.length * ta)
            self.peak = self.ramp / ta
        cruise = self.length / self.peak - self.ramp if self.peak > 0 else 0.0
        self.cruise = max(cruise, 0.0)
        self.duration = max(2.0 * self.ramp + self.cruise, 1e-9) if self.length > 0 else 1e-9

    def _distance(self, t: float) -> float:
        """Path length done at t [s-at-full-speed]."""
        r, c, v = self.ramp, self.cruise, self.peak
        if t <= 0.0:
            return 0.0
        if r > 0.0 and t < r:
            return v * (0.5 * t - r / (2.0 * math.pi) * math.sin(math.pi * t / r))
        ramp_length = 0.5 * v * r
        if t < r + c:
            return ramp_length + v * (t - r)
        if r > 0.0 and t < 2.0 * r + c:
            u = t - r - c
            return ramp_length + v * c + v * (0.5 * u + r / (2.0 * math.pi) * math.sin(
                math.pi * u / r))
        return self.length

    def fraction(self, t: float) -> float:
        if self.length <= 0.0:
            return 1.0
        return min(max(self._distance(t) / self.length, 0.0), 1.0)


def _branch(tree: list[_Node], index: int) -> list[_Node]:
    """Nodes from the tree's root to node index."""
    nodes = []
    while index >= 0:
        nodes.append(tree[index])
        index = tree[index].parent
    return nodes[::-1]


def _finger_of(error: KinematicsError) -> str:
    """The finger a KinematicsError of grasp_configuration names (its message starts so)."""
    word = str(error).split(' ', 1)[0]
    return word if word.startswith('finger') else 'grasp'


def measured_state(checker: FeasibilityChecker, T_world_object: pin.SE3, q: np.ndarray,
                   extra_wrench: Optional[np.ndarray] = None) -> GraspState:
    """The configuration c⁰ of a measured object pose and joint positions: η from the
    fingertip poses (closure (8) then holds with the measured squeeze depth as penetration),
    F the gravity compensation. q [rad]; T_world_object: g_po (world frame)."""
    hand = checker.hand
    radius = checker.config.ball_radius
    q = np.asarray(q, dtype=float)
    tips = fingertip_poses(hand, q)
    eta = np.array([contact_coordinates(T_world_object, tip, radius, hand.tip_radius[i])
                    for i, tip in enumerate(tips)])
    depth = np.array([-contact_gap(T_world_object, tip, radius, hand.tip_radius[i])
                      for i, tip in enumerate(tips)])
    return GraspState(T_world_object, eta, q, checker.object_wrench(T_world_object, extra_wrench),
                      depth)
