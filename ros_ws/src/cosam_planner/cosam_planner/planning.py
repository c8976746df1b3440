"""The dextrous manipulation planner: Problem 3 of the paper (§3), over Definition 1.

Given the current configuration c⁰ = (g_po⁰, η⁰, θ⁰, F⁰) and a goal object pose g_po¹, find a
feasible path c(t), t ∈ [0, T] (Definition 2) and sample it at T0 (eq. (11)). The task fixes
only the object pose; the contacts are free (§3), so the planner chooses them to raise the
grasp quality (footnote 1: the area of the contact triangle on the ball; on another shape the
squeeze balance, the controller's `cosam_core.contact_motion.contact_quality`).

Every object shape of the shared model is planned (`cosam_core.model.ObjectModel.surface()`):
on the ball the contacts are (latitude, longitude) and the closed forms of
`cosam_core.contact_kinematics` serve; on another shape α_o is in the chart of its patch, the
contacts move, are sampled and interpolated on the surface across its seams
(`cosam_planner.contacts.ContactSpace`), η is measured from the tip poses by
`cosam_core.tip_contacts.measure_tip_contacts` and the tips roll by its `rolling_rates`.

Planning works on the parameterisation variables (g_po, α_o): the object pose and the contact
points on the object, 2 per finger. θ follows from closure (8) by inverse kinematics, and the
rest of η (the contact angle ψ and the point on the tip α_f) from the fingertip poses, so every
configuration meets (8) exactly. Steps:

0. Goal checks (`cosam_planner.goals`): a malformed goal is invalid, one outside the
   workspace box unreachable.
1. Goal contacts: the equilateral triangle on the ball's horizontal great circle, turned to
   the finger bases (the optimum of footnote 1), or, if that is infeasible at the goal, the
   nearest blend towards the current contacts that is feasible. On another shape the
   current contacts moved up the squeeze balance (`ContactSpace.ascend`), then the blends.
2. Direct screw motion (`cosam_planner.search`): g_po along the screw of eq. (12) from g_po⁰
   to g_po¹, contacts interpolated to the goal contacts; checked at a resolution (every step
   of at most position_resolution, rotation_resolution and contact_resolution) with
   Definition 1.
3. Otherwise a bidirectional RRT (RRT-Connect) over (g_po, α_o) with Definition 1 as the
   validity test and the same edge resolution, then random shortcutting.
4. Time parametrisation (`cosam_planner.timing`) within the velocity limits (7): object linear
   and angular speed, contact speed, joint speeds (from the hand model); a smooth speed profile
   that starts and ends at rest. Then sampling at T0 (eq. (11)); θ by IK warm-started from the
   previous sample, (ψ, α_f) following the rolling of the tips as far as the spin joints allow,
   F = the gravity compensation (plus an extra wrench, if any).

The search is bounded in iterations (max_iterations, shortcut_iterations, goal_contact_samples),
so a plan is a function of its inputs and the seed, whatever the machine's speed: a goal no
path reaches is reported unreachable, naming the iteration budget. The wall clock is only a
safety cap (time_budget): reaching it aborts the plan, with a reason naming the cap.
"""

from collections.abc import Callable, Sequence
import dataclasses
from dataclasses import dataclass
import math
import time
from typing import Optional

import numpy as np
import pinocchio as pin

from cosam_core.contact_kinematics import (
    contact_coordinates,
    contact_gap,
    sphere_coordinates,
    wrap_angle,
)
from cosam_core.exceptions import CosamError, InvalidInputError, KinematicsError
from cosam_core.grasp_quality import contact_triangle_quality
from cosam_core.hand_model import fingertip_poses
from cosam_core.inverse_kinematics import grasp_configuration
from cosam_core.tip_contacts import TipContacts, measure_tip_contacts
from cosam_planner.contacts import ContactSpace
from cosam_planner.feasibility import FeasibilityChecker, FeasibilityResult, GraspState
from cosam_planner.goals import KNOWN_FRAMES, MAX_DURATION, check_goal, workspace_violation
from cosam_planner.search import (
    IterationBudgetError,
    Node,
    PathSearch,
    PlanStoppedError,
    SafetyCapError,
    SearchBudget,
)
from cosam_planner.timing import PathTiming, PlannedPath, SpeedProfile

__all__ = [
    'INVALID_GOAL',
    'KNOWN_FRAMES',
    'MAX_DURATION',
    'PLANNED',
    'SAMPLING_BUDGETS',
    'UNREACHABLE',
    'ManipulationPlanner',
    'PlanResult',
    'PlannedPath',
    'PlannerConfig',
    'SpeedProfile',
    'check_goal',
    'measured_state',
]

INVALID_GOAL = 'invalid_goal'
UNREACHABLE = 'unreachable'
PLANNED = 'planned'
STOPPED = 'stopped'  # asked to stop while planning (a canceled goal, a shutdown)


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the planner (SI units, angles in radians).

    max_linear_speed [m/s], max_angular_speed [rad/s]: object speed limits; max_contact_speed:
    of each contact coordinate on the object [rad/s]; joint_speed_fraction: share of the
    hand's joint speed limits (MJCF) the path may use [-]; acceleration_time: time to reach full
    speed from rest [s]; position_resolution [m], rotation_resolution [rad],
    contact_resolution [rad]: largest step between two configurations checked along a motion;
    time_budget: wall-time safety cap of the search [s] (the iteration budgets bound it; the
    cap only aborts a pathological plan, and sampling a found path may go on to
    SAMPLING_BUDGETS × time_budget); max_iterations: RRT iterations of a plan, over all its
    attempts (the search's budget); rrt_step: longest RRT extension, in resolution steps [-];
    shortcut_iterations: random shortcut attempts; workspace_min, workspace_max: box of the
    object centre [m], world;
    sampling_margin: the RRT samples the object centre within this distance of the straight
    path [m]; max_orientation_deviation: of a sample from the start-goal rotation [rad];
    contact_sampling_sigma: spread of sampled contacts around the interpolated ones [rad]
    (on another shape than the ball σ ℓ [m] on the surface, ℓ its bounding radius);
    max_contact_latitude_sample: largest |latitude| of a sampled contact on the ball [rad];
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
    time_budget: float = 60.0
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
    ik_stride: int = 20
    verify_stride: int = 4
    max_penetration: float = 0.002
    seed: int = 0

    def __post_init__(self) -> None:
        positive = (
            'max_linear_speed',
            'max_angular_speed',
            'max_contact_speed',
            'joint_speed_fraction',
            'position_resolution',
            'rotation_resolution',
            'contact_resolution',
            'time_budget',
            'rrt_step',
            'ik_tolerance',
            'max_orientation_deviation',
            'contact_sampling_sigma',
            'max_contact_latitude_sample',
        )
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
        for name in (
            'max_iterations',
            'shortcut_iterations',
            'goal_contact_samples',
            'ik_iterations',
            'ik_stride',
            'verify_stride',
        ):
            if getattr(self, name) < (
                0 if name in ('shortcut_iterations', 'goal_contact_samples') else 1
            ):
                raise InvalidInputError(f'planner {name} is out of range')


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


# Sampling a found path may go on until this many safety caps (time_budget) after the start of
# plan() (IK at every knot is slow on a loaded machine; a pathological path must still end).
SAMPLING_BUDGETS = 3.0
# IK iterations of the cold-start retry when the warm-started IK of a configuration fails.
IK_RETRY_ITERATIONS = 200
# Blends from the optimal goal contacts (1) towards the current ones (0) tried first [-].
GOAL_CONTACT_BLENDS = (1.0, 0.75, 0.5, 0.25, 0.0)


class ManipulationPlanner(PathSearch, PathTiming):
    """Problem 3 for one hand and scene (see the module docstring).

    checker: Definition 1 (its scene may be swapped when obstacles change); config: settings;
    clock: the wall clock of the safety cap [s] (time.perf_counter). The search is in
    PathSearch (cosam_planner.search), the time parametrisation and sampling in PathTiming
    (cosam_planner.timing).
    Not thread-safe (IK and the checker use scratch data): one planner per thread.
    """

    def __init__(
        self,
        checker: FeasibilityChecker,
        config: PlannerConfig = PlannerConfig(),
        clock: Callable[[], float] = time.perf_counter,
    ):
        self.checker = checker
        self.hand = checker.hand
        self.config = config
        self.clock = clock
        self.radius = checker.config.ball_radius
        self.contacts = ContactSpace(checker.model.object)
        self.surface = self.contacts.surface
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
        return np.clip(
            np.asarray(start.penetration, dtype=float), 0.0, self.config.max_penetration
        )

    def _eta_target(self, alpha: np.ndarray, reference: Optional[np.ndarray]) -> np.ndarray:
        """η (k, 5) with the contacts alpha and (ψ, α_f) of reference (default: π, (0, 0))."""
        eta = np.zeros((self.hand.num_fingers, 5))
        eta[:, 2] = math.pi
        if reference is not None:
            eta[:, 2:5] = reference[:, 2:5]
        eta[:, 0:2] = alpha
        return eta

    def _solve_ik(
        self,
        pose: pin.SE3,
        eta: np.ndarray,
        q_init: Optional[np.ndarray],
        depth: np.ndarray,
        iterations: Optional[int] = None,
        patches: Optional[tuple] = None,
    ) -> np.ndarray:
        """θ by IK (grasp_configuration) at g_po with the tips at η (on patches, another shape
        than the ball) squeezed by depth [m]; KinematicsError where it fails; an α_o off its
        patch is an InvalidInputError."""
        if self.contacts.ball:
            surface, kwargs = self.radius, {}
        else:
            surface, kwargs = self.surface, {'object_patches': np.asarray(patches, dtype=int)}
        return grasp_configuration(
            self.hand,
            pose,
            surface,
            eta,
            penetration=depth,
            q_init=q_init,
            tol=self.config.ik_tolerance,
            max_iterations=iterations or self.config.ik_iterations,
            **kwargs,
        )

    def _state(
        self,
        pose: pin.SE3,
        q: np.ndarray,
        depth: np.ndarray,
        extra_wrench: Optional[np.ndarray],
        guess: Optional[tuple] = None,
    ) -> GraspState:
        """c at (g_po, θ): η of the tip poses (on the ball its closed form; else
        measure_tip_contacts from guess = (η, patches), the contacts IK aimed at)."""
        tips = fingertip_poses(self.hand, q)
        wrench = self.checker.object_wrench(pose, extra_wrench)
        if self.contacts.ball:
            eta = np.array(
                [
                    contact_coordinates(pose, tip, self.radius, self.hand.tip_radius[i])
                    for i, tip in enumerate(tips)
                ]
            )
            return GraspState(pose, eta, q, wrench, depth.copy())
        previous = None
        if guess is not None:
            previous = TipContacts.checked(
                self.surface, self.hand.tip_radius, guess[0], guess[1], -np.asarray(depth)
            )
        contacts, _, _ = measure_tip_contacts(
            pose,
            np.array([tip.rotation for tip in tips]),
            np.array([tip.translation for tip in tips]),
            self.surface,
            self.hand.tip_radius,
            previous,
        )
        return GraspState(pose, contacts.eta, q, wrench, depth.copy(), contacts.object_patches)

    def evaluate(
        self,
        pose: pin.SE3,
        alpha: np.ndarray,
        q_init: Optional[np.ndarray],
        depth: np.ndarray,
        extra_wrench: Optional[np.ndarray] = None,
        warm_start=None,
        reference_eta: Optional[np.ndarray] = None,
        patches: Optional[tuple] = None,
    ) -> tuple[Optional[GraspState], FeasibilityResult]:
        """The configuration at (g_po, α_o) and its Definition 1 check.

        The object alone is checked against the environment first (no IK needed), then θ
        from IK (q_init: warm start; a failure is 'reach: <finger>', no θ within the limits
        (7) meets the closure (8)), then the whole of Definition 1. patches: of α_o (another
        shape than the ball). Returns (state or None, result).
        """
        blocked = self.checker.scene.object_collisions(pose)
        if blocked:
            what = 'the ball' if self.contacts.ball else 'the object'
            return None, FeasibilityResult(
                False,
                f'collision: {blocked[0]}',
                f'{what} alone: distance {blocked[0].distance * 1e3:.2f} mm',
                collisions=tuple(blocked),
            )
        if self.contacts.ball and np.any(
            np.abs(alpha[:, 0]) > self.checker.config.max_contact_latitude
        ):
            return None, FeasibilityResult(
                False, 'contact_limit: latitude', f'{np.abs(alpha[:, 0]).max():.3f} rad'
            )
        eta = self._eta_target(alpha, reference_eta)
        try:
            q = self._solve_ik(pose, eta, q_init, depth, patches=patches)
        except KinematicsError as error:
            if q_init is None:
                return None, FeasibilityResult(False, f'reach: {_finger_of(error)}', str(error))
            try:
                q = self._solve_ik(
                    pose, eta, None, depth, iterations=IK_RETRY_ITERATIONS, patches=patches
                )
            except KinematicsError as error2:
                return None, FeasibilityResult(False, f'reach: {_finger_of(error2)}', str(error2))
        except InvalidInputError as error:  # another shape: α_o off its patch
            return None, FeasibilityResult(False, 'contact_limit: off the surface', str(error))
        if self.contacts.ball:
            state = self._state(pose, q, depth, extra_wrench)
        else:
            try:
                state = self._state(pose, q, depth, extra_wrench, guess=(eta, patches))
            except KinematicsError as error:
                return None, FeasibilityResult(False, 'closure: contacts', str(error))
        return state, self.checker.check(state, warm_start=warm_start)

    # -- goal contacts -----------------------------------------------------------------------

    def goal_contacts(
        self,
        goal: pin.SE3,
        start_alpha: np.ndarray,
        depth: np.ndarray,
        extra_wrench: Optional[np.ndarray] = None,
        budget: Optional[SearchBudget] = None,
        rng: Optional[np.random.Generator] = None,
        start_patches: Optional[tuple] = None,
    ) -> tuple[Optional[Node], str]:
        """The best-quality feasible contacts at the goal: the equilateral optimum, else blends
        towards the current contacts, else goal_contact_samples random sets around them.
        Returns (node, reason). On another shape than the ball the optimum is the current
        contacts moved up the squeeze balance (`ContactSpace.ascend`), the blends and samples
        on the surface (`_other_goal_contacts`).

        start_alpha: current contacts (k, 2) [rad, chart units] (on start_patches, another
        shape); depth: squeeze per finger [m]; budget / rng: the budget and random numbers of
        a plan (default: fresh ones).
        """
        budget = budget or SearchBudget(self.config.time_budget, clock=self.clock)
        rng = rng or np.random.default_rng(self.config.seed)
        if not self.contacts.ball:
            return self._other_goal_contacts(
                goal, start_alpha, start_patches, depth, extra_wrench, budget, rng
            )
        target = self.equilateral_contacts(goal)
        target[:, 1] = start_alpha[:, 1] + wrap_angle(target[:, 1] - start_alpha[:, 1])
        first_failure = ''
        for blend in GOAL_CONTACT_BLENDS:
            budget.tick()
            alpha = start_alpha + blend * (target - start_alpha)
            state, result = self.evaluate(goal, alpha, None, depth, extra_wrench)
            if result.feasible:
                return Node(goal, alpha, state.joint_positions, forces=result.grasp_forces), ''
            if result.kind == 'collision' and state is None:
                return None, f'the goal pose is in collision: {result}'
            first_failure = first_failure or str(result)
        best, best_quality = None, -1.0
        sigma = self.config.contact_sampling_sigma
        for _ in range(self.config.goal_contact_samples):
            budget.tick()
            alpha = target + rng.normal(0.0, sigma, target.shape)
            alpha[:, 0] = np.clip(
                alpha[:, 0],
                -self.config.max_contact_latitude_sample,
                self.config.max_contact_latitude_sample,
            )
            state, result = self.evaluate(goal, alpha, None, depth, extra_wrench)
            if result.feasible:
                quality = contact_triangle_quality(alpha, self.radius)
                if quality > best_quality:
                    best = Node(goal, alpha, state.joint_positions, forces=result.grasp_forces)
                    best_quality = quality
        if best is not None:
            return best, ''
        return None, f'no feasible grasp at the goal pose: {first_failure}'

    def _other_goal_contacts(
        self,
        goal: pin.SE3,
        start_alpha: np.ndarray,
        start_patches: Optional[tuple],
        depth: np.ndarray,
        extra_wrench: Optional[np.ndarray],
        budget: SearchBudget,
        rng: np.random.Generator,
    ) -> tuple[Optional[Node], str]:
        """goal_contacts on another shape than the ball: the current contacts moved up the
        quality (`ContactSpace.ascend`), else the blends of GOAL_CONTACT_BLENDS from there
        towards the current contacts on the surface (the last the current ones), else
        goal_contact_samples sets spread about the optimum; the first feasible blend, or the
        best-quality feasible sample."""
        space = self.contacts
        start_patches = space.patches_of(start_patches, len(start_alpha))
        target, target_patches = space.ascend(start_alpha, start_patches)
        first_failure = ''
        for blend in GOAL_CONTACT_BLENDS:
            budget.tick()
            alpha, patches = space.interpolate(
                start_alpha, start_patches, target, target_patches, blend
            )
            state, result = self.evaluate(goal, alpha, None, depth, extra_wrench, patches=patches)
            if result.feasible:
                node = Node(goal, alpha, state.joint_positions, forces=result.grasp_forces)
                node.patches = patches
                return node, ''
            if result.kind == 'collision' and state is None:
                return None, f'the goal pose is in collision: {result}'
            first_failure = first_failure or str(result)
        best, best_quality = None, -np.inf
        for _ in range(self.config.goal_contact_samples):
            budget.tick()
            alpha, patches = space.perturbed(
                target,
                target_patches,
                rng,
                self.config.contact_sampling_sigma,
                self.config.max_contact_latitude_sample,
            )
            state, result = self.evaluate(goal, alpha, None, depth, extra_wrench, patches=patches)
            if result.feasible:
                quality = space.quality(alpha, patches)
                if quality > best_quality:
                    best = Node(goal, alpha, state.joint_positions, forces=result.grasp_forces)
                    best.patches = patches
                    best_quality = quality
        if best is not None:
            return best, ''
        return None, f'no feasible grasp at the goal pose: {first_failure}'

    # -- the planner ---------------------------------------------------------------------------

    def plan(
        self,
        start: GraspState,
        goal: pin.SE3,
        sample_period: float,
        duration: float = 0.0,
        max_linear_speed: float = 0.0,
        max_angular_speed: float = 0.0,
        extra_wrench: Optional[np.ndarray] = None,
        time_budget: Optional[float] = None,
        stop: Optional[Callable[[], str]] = None,
    ) -> PlanResult:
        """Problem 3 from c⁰ = start to the goal object pose, sampled at T0 = sample_period.

        start: the current (measured) configuration, the first sample of the path; goal: g_po¹
        (world frame); duration: T [s], 0 for the fastest within the limits (a shorter one is
        stretched to that); max_linear_speed [m/s], max_angular_speed [rad/s]: 0 for the
        configured limits, else the smaller one applies; extra_wrench: added to F along the
        path, object frame [N, N·m]; time_budget: the wall-time safety cap [s] (default
        config.time_budget). The path depends only on the inputs and config.seed; reaching the
        cap aborts the plan (UNREACHABLE, the reason naming the cap). stop: asked throughout the
        search and the sampling, '' to go on, else why to stop: the plan ends STOPPED with that
        reason.
        """
        cfg = self.config
        cap = cfg.time_budget if time_budget is None else float(time_budget)
        budget = SearchBudget(cap, SAMPLING_BUDGETS * cap, clock=self.clock)
        if stop is not None:
            budget.stop = stop
        rng = np.random.default_rng(cfg.seed)
        if not (math.isfinite(sample_period) and sample_period > 0.0):
            raise InvalidInputError(f'sample_period must be positive [s], got {sample_period}')
        outside = workspace_violation(goal, cfg.workspace_min, cfg.workspace_max)
        if outside:
            return PlanResult(UNREACHABLE, outside)
        depth = self._penetration(start)
        start_alpha = np.asarray(start.contact_coordinates, dtype=float)[:, 0:2].copy()
        start_patches = None if self.contacts.ball else start.patches()
        start_check = self.checker.check(start)
        if not start_check.feasible:
            return PlanResult(
                UNREACHABLE, f'the start configuration is not feasible: {start_check}'
            )
        root = Node(
            start.object_pose,
            start_alpha,
            np.asarray(start.joint_positions, float),
            forces=start_check.grasp_forces,
            patches=start_patches,
        )
        sampling = (
            start,
            depth,
            sample_period,
            duration,
            max_linear_speed,
            max_angular_speed,
            extra_wrench,
        )
        path = None
        try:
            goal_node, reason = self.goal_contacts(
                goal, start_alpha, depth, extra_wrench, budget, rng, start_patches
            )
            if goal_node is None:
                return PlanResult(UNREACHABLE, reason, planning_time=budget.elapsed())
            waypoints = self._direct(root, goal_node, start_alpha, depth, extra_wrench, budget)
            if waypoints is not None:
                path = self._try_sample(waypoints, 'direct', budget, *sampling)
            while path is None:
                # A sampled path can still fail (the rolling tips reach a limit the search
                # did not see): search again, with the random numbers going on.
                waypoints = self._rrt(root, goal_node, depth, extra_wrench, budget, rng)
                waypoints = self._shortcut(waypoints, depth, extra_wrench, budget, rng)
                path = self._try_sample(waypoints, 'rrt', budget, *sampling)
        except PlanStoppedError as error:
            return PlanResult(STOPPED, str(error), planning_time=budget.elapsed())
        except (SafetyCapError, IterationBudgetError) as error:
            return PlanResult(
                UNREACHABLE,
                str(error),
                planning_time=budget.elapsed(),
                iterations=budget.iterations,
            )
        elapsed = budget.elapsed()
        path = dataclasses.replace(
            path,
            planning_time=elapsed,
            iterations=budget.iterations,
            sampling_time=budget.sampling_time,
        )
        return PlanResult(
            PLANNED,
            f'{path.method} path of {path.duration:.2f} s, '
            f'{len(path.states)} samples, planned in {elapsed:.2f} s',
            path,
            elapsed,
            budget.iterations,
        )

    def _try_sample(
        self,
        waypoints: list[Node],
        method: str,
        budget: SearchBudget,
        *sampling,
    ) -> Optional[PlannedPath]:
        """_sample, or None (the failure recorded in budget) if a sample is infeasible."""
        t0 = self.clock()
        try:
            path = self._sample(*sampling[:2], waypoints, *sampling[2:], budget=budget)
        except (CosamError, ValueError) as error:
            budget.last_failure = f'sampling the {method} path: {error}'
            budget.failures['sampling'] = budget.failures.get('sampling', 0) + 1
            return None
        finally:
            budget.sampling_time += self.clock() - t0
        return dataclasses.replace(path, method=method)

    def hold_path(self, state: GraspState, sample_period: float) -> PlannedPath:
        """A path of one configuration: hold the object where it is (cancel, replanning)."""
        alpha = np.asarray(state.contact_coordinates)[:, 0:2]
        if self.contacts.ball:
            quality = np.array([contact_triangle_quality(alpha, self.radius)])
        else:
            quality = np.array([self.contacts.quality(alpha, state.patches())])
        return PlannedPath(
            np.zeros(1),
            [state],
            sample_period,
            [(state.object_pose, alpha.copy())],
            'hold',
            quality,
        )

    def first_infeasible(
        self,
        states: Sequence[GraspState],
        start_index: int = 0,
        stride: int = 1,
        check_forces: bool = False,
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


def _finger_of(error: KinematicsError) -> str:
    """The finger a KinematicsError of grasp_configuration names (its message starts so)."""
    word = str(error).split(' ', 1)[0]
    return word if word.startswith('finger') else 'grasp'


def measured_state(
    checker: FeasibilityChecker,
    T_world_object: pin.SE3,
    q: np.ndarray,
    extra_wrench: Optional[np.ndarray] = None,
    previous: Optional[TipContacts] = None,
) -> GraspState:
    """The configuration c⁰ of a measured object pose and joint positions: η from the
    fingertip poses (closure (8) then holds with the measured squeeze depth as penetration),
    F the gravity compensation. q [rad]; T_world_object: g_po (world frame). On another
    shape than the ball η, the patches and the depth are `measure_tip_contacts`' (from
    previous, a `TipContacts` of a nearby configuration, when given)."""
    hand = checker.hand
    radius = checker.config.ball_radius
    q = np.asarray(q, dtype=float)
    tips = fingertip_poses(hand, q)
    if not checker.is_ball:
        contacts, _, _ = measure_tip_contacts(
            T_world_object,
            np.array([tip.rotation for tip in tips]),
            np.array([tip.translation for tip in tips]),
            checker.surface,
            hand.tip_radius,
            previous,
        )
        return GraspState(
            T_world_object,
            contacts.eta,
            q,
            checker.object_wrench(T_world_object, extra_wrench),
            -contacts.gaps,
            contacts.object_patches,
        )
    eta = np.array(
        [
            contact_coordinates(T_world_object, tip, radius, hand.tip_radius[i])
            for i, tip in enumerate(tips)
        ]
    )
    depth = np.array(
        [
            -contact_gap(T_world_object, tip, radius, hand.tip_radius[i])
            for i, tip in enumerate(tips)
        ]
    )
    return GraspState(
        T_world_object, eta, q, checker.object_wrench(T_world_object, extra_wrench), depth
    )
