"""Time parametrisation of a found path and its sampling at T0 (paper §3, eq. (7), (11)).

- `SpeedProfile`: the rest-to-rest time scaling (raised-cosine ramps).
- `PathTiming` (a part of `ManipulationPlanner`): each segment's time at full speed within the
  velocity limits (7), the dense sampling at T0 (eq. (11)) with θ by IK at knots and the tips
  rolled along, the joint-speed ratio that slows a path down, and the final check of every
  sample (Definition 1).
- `squeeze_depths`: the squeeze of every sample, from the measured start's to the path's.
- `rolled_contact_coordinates`: (ψ, α_f) of tips that roll without slip and without spin about
  the normal as the contacts move on the ball (cosam_core.contact_kinematics.
  rolling_contact_rates); `rolled_tip_contacts` the same on any surface
  (cosam_core.tip_contacts.rolling_rates), across its seams.
- `PlannedPath`: the result, a feasible path sampled at T0.
"""

from collections.abc import Callable
import contextlib
from dataclasses import dataclass
import math
from typing import TYPE_CHECKING, Optional

import numpy as np
import pinocchio as pin

from cosam_core import surface_kinematics as sk
from cosam_core.contact_kinematics import rolling_contact_rates, wrap_angle
from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_core.grasp_quality import contact_triangle_quality
from cosam_core.hand_model import HandModel
from cosam_core.screws import sample_times
from cosam_core.tip_contacts import TipContacts, rolling_rates, tip_surface
from cosam_planner.contacts import ContactSpace
from cosam_planner.feasibility import FeasibilityChecker, GraspState
from cosam_planner.search import Node, SearchBudget, interpolate_motion, resolution_steps

if TYPE_CHECKING:
    from cosam_planner.planning import PlannerConfig

# Largest contact step of one Runge–Kutta step of the rolling [rad]. The knots of a sampled path
# are at most half a contact_resolution apart, so one step is the rule.
ROLLING_STEP = 0.01
# A path whose joints are too fast is slowed down by the excess times this margin [-], at most
# SLOW_DOWN_ATTEMPTS times.
SLOW_DOWN_MARGIN = 1.05
SLOW_DOWN_ATTEMPTS = 4
# Joint speed ratio accepted as within the limits (7) [-] (rounding of the samples).
JOINT_SPEED_TOLERANCE = 1e-9
# IK iterations at a knot: a few from the previous knot first, then config.ik_iterations, then
# this many before the knot fails.
KNOT_IK_FIRST = 3
KNOT_IK_LAST = 200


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
            return (
                ramp_length
                + v * c
                + v * (0.5 * u + r / (2.0 * math.pi) * math.sin(math.pi * u / r))
            )
        return self.length

    def fraction(self, t: float) -> float:
        """Share of the path done at t [s] ∈ [0, 1]."""
        if self.length <= 0.0:
            return 1.0
        return min(max(self._distance(t) / self.length, 0.0), 1.0)


def squeeze_depths(
    start_depth: np.ndarray, path_depth: np.ndarray, progress: np.ndarray
) -> np.ndarray:
    """Squeeze depth of every sample (K, k) [m]: from the start's measured depth to the
    path's depth along the path's progress (0 at the start, 1 at the goal, [-]).

    A noisy start pose measures a depth (a gap, or a squeeze past max_penetration) that the
    path's depth then corrects; spread over the path, that correction slows down with it,
    where a step at the first knot would keep the joints too fast however slow the path.
    start_depth, path_depth: (k,) [m]; progress: (K,) [-], non-decreasing.
    """
    start_depth = np.asarray(start_depth, dtype=float)
    path_depth = np.asarray(path_depth, dtype=float)
    weight = np.clip(np.asarray(progress, dtype=float), 0.0, 1.0)[:, None]
    return path_depth + (1.0 - weight) * (start_depth - path_depth)


def rolled_contact_coordinates(
    eta: np.ndarray,
    alpha_o: np.ndarray,
    penetration: np.ndarray,
    object_radius: float,
    tip_radius: np.ndarray,
) -> np.ndarray:
    """η (k, 5) [rad] of tips rolled, without slip and without spin about the contact normal,
    from the contact coordinates eta (k, 5) [rad] to the contacts alpha_o (k, 2) on the object.

    Montana's rolling rates (cosam_core.contact_kinematics.rolling_contact_rates, eq. (9) for a
    pure roll) integrated along the straight line from eta's contacts to alpha_o by classical
    Runge–Kutta steps of at most ROLLING_STEP. penetration: squeeze depth of each tip (k,) [m]:
    the tip centre stays at R + r − depth from the ball centre, so it rolls on the ball shrunk
    by that depth; object_radius R [m]; tip_radius r (k,) [m]. A finger at a pole of the tip's
    chart (its longitude undefined) keeps its (ψ, α_f). The result's contacts are alpha_o.
    """
    eta = np.asarray(eta, dtype=float)
    alpha_o = np.asarray(alpha_o, dtype=float)
    steps = wrap_angle(alpha_o - eta[:, 0:2])
    radii = object_radius - np.asarray(penetration, dtype=float)
    tip_radius = np.asarray(tip_radius, dtype=float)
    # All fingers in one integration, with as many steps as the largest roll needs (more steps
    # for the others only make them more exact); a finger at a pole goes alone, as it fails.
    try:
        rolled = _rolled_along(eta, steps, radii, tip_radius)
    except InvalidInputError:
        rolled = eta.copy()
        for i in range(len(eta)):
            with contextlib.suppress(InvalidInputError):
                rolled[i] = _rolled_along(
                    eta[i : i + 1], steps[i : i + 1], radii[i : i + 1], tip_radius[i : i + 1]
                )[0]
    rolled[:, 0:2] = alpha_o
    return rolled


def _rolled_along(
    eta: np.ndarray, steps: np.ndarray, radii: np.ndarray, tip_radius: np.ndarray
) -> np.ndarray:
    """η (k, 5) rolled from eta by the contact steps (k, 2) [rad]: classical Runge–Kutta steps
    of at most ROLLING_STEP on rolling_contact_rates; radii: the shrunk ball's (k,) [m];
    raises InvalidInputError where a rate is undefined (a chart pole)."""
    n = max(1, math.ceil(float(np.max(np.abs(steps), initial=0.0)) / ROLLING_STEP))

    def rate(e: np.ndarray) -> np.ndarray:
        return rolling_contact_rates(e, steps, 0.0, radii, tip_radius)

    e, h = eta.copy(), 1.0 / n
    for _ in range(n):
        k1 = rate(e)
        k2 = rate(e + 0.5 * h * k1)
        k3 = rate(e + 0.5 * h * k2)
        k4 = rate(e + h * k3)
        e = e + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return wrap_angle(e)


def rolled_tip_contacts(
    contacts: ContactSpace,
    eta: np.ndarray,
    patches: tuple,
    alpha_o: np.ndarray,
    target_patches: tuple,
    tip_radius: np.ndarray,
) -> tuple[np.ndarray, tuple]:
    """(η (k, 5), patches) of tips rolled, without slip and without spin about the contact
    normal, from η on `patches` to the contacts alpha_o on target_patches, on any surface
    (`rolled_contact_coordinates` on the ball's closed forms).

    The pure-rolling rates of eq. (9) (`cosam_core.tip_contacts.rolling_rates`, Montana's
    equations with v = 0) integrated by classical Runge–Kutta steps, each towards the next
    point of the contacts' way on the surface (`ContactSpace.interpolate`, at most ROLLING_STEP
    of change a step), that point's α in the chart of the contact's current patch; after every
    step the contacts continue across seams (`surface_kinematics.continue_across_seams`). If
    the rates fail anywhere on the way (a chart singularity), every contact keeps its (ψ, α_f).
    The rates are those of touching surfaces (gap 0; the ball's closed forms take the state's
    penetration). The result's contacts are alpha_o on target_patches. tip_radius (k,) [m].
    """
    surface = contacts.surface
    eta = np.asarray(eta, dtype=float)
    radii = np.asarray(tip_radius, dtype=float)
    patches = contacts.patches_of(patches, len(eta))
    start_alpha = eta[:, 0:2].copy()
    change = contacts.change(start_alpha, patches, alpha_o, target_patches)
    n = max(1, math.ceil(change / ROLLING_STEP))
    e, current = eta.copy(), patches
    try:
        for j in range(1, n + 1):
            way, way_patches = contacts.interpolate(
                start_alpha, patches, alpha_o, target_patches, j / n
            )
            aim = np.array(
                [
                    w if p == c else surface.patches[c].coordinates(surface.patches[p].point(w))
                    for w, p, c in zip(way, way_patches, current, strict=True)
                ]
            )
            step = aim - e[:, 0:2]

            def rate(x: np.ndarray, step=step, current=current) -> np.ndarray:
                tips = TipContacts(surface, radii, x, current, np.zeros(len(x)))
                return rolling_rates(tips, step)

            k1 = rate(e)
            k2 = rate(e + 0.5 * k1)
            k3 = rate(e + 0.5 * k2)
            k4 = rate(e + k3)
            e = e + (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
            moved = [
                sk.continue_across_seams(
                    sk.SurfaceContact(e[i], current[i]), surface, tip_surface(float(radii[i]))
                )
                for i in range(len(e))
            ]
            e = np.array([m.eta for m in moved])
            current = tuple(int(m.object_patch) for m in moved)
    except (InvalidInputError, KinematicsError):
        e = eta.copy()
    rolled = e.copy()
    rolled[:, 2:5] = wrap_angle(rolled[:, 2:5])
    rolled[:, 0:2] = alpha_o
    return rolled, contacts.patches_of(target_patches, len(eta))


class ContactWay:
    """The contacts (α_o, patches) of every sample of a path on another shape than the ball,
    each computed when first asked for (at the knots: most samples interpolate θ and η).

    interpolate: PathSearch._interpolate; waypoints: the path's Nodes; segments, fractions:
    each sample's segment and its fraction s ∈ [0, 1] of it. Between two samples of a
    segment the contacts change by the chord fraction times the segment's change
    (`ContactSpace.change`: the chords; their radial images on the surface a little more).
    """

    def __init__(self, interpolate, waypoints: list, segments: list, fractions: list):
        self._interpolate = interpolate
        self._waypoints = waypoints
        self._segments = segments
        self._fractions = fractions
        self._cache: dict = {}

    def __call__(self, k: int) -> tuple:
        """(α_o (k, 2), patches) of sample k."""
        if k not in self._cache:
            i = self._segments[k]
            a, b = self._waypoints[i], self._waypoints[i + 1]
            _, alpha, on = self._interpolate(
                a.pose, a.alpha, a.patches, b.pose, b.alpha, b.patches, self._fractions[k]
            )
            self._cache[k] = (alpha, on)
        return self._cache[k]

    def column(self, index: int) -> '_Column':
        """The α_o (index 0) or the patches (1) of every sample, indexed by sample."""
        return _Column(self, index)


class _Column:
    def __init__(self, way: ContactWay, index: int):
        self._way, self._index = way, index

    def __getitem__(self, k: int):
        return self._way(k)[self._index]


class PathTiming:
    """Time parametrisation within the velocity limits (7) and sampling at T0 (eq. (11)).

    A part of ManipulationPlanner: uses its `config` (PlannerConfig), `checker`, `hand`,
    `radius` (R [m]), `contacts` (ContactSpace), `joint_speed_limit` [rad/s], its motions
    `_steps` and `_interpolate` (PathSearch) and its configuration builders `_eta_target`,
    `_solve_ik` and `_state`. budget: the plan's SearchBudget (its sampling cap is checked at
    every IK knot and verified sample), or None.
    """

    config: 'PlannerConfig'
    checker: FeasibilityChecker
    hand: HandModel
    radius: float
    contacts: ContactSpace
    joint_speed_limit: np.ndarray
    _steps: Callable[..., float]
    _interpolate: Callable[..., tuple]
    _eta_target: Callable[..., np.ndarray]
    _solve_ik: Callable[..., np.ndarray]
    _state: Callable[..., GraspState]

    def _segment_times(
        self, waypoints: list[Node], linear_speed: float, angular_speed: float
    ) -> np.ndarray:
        """Time [s] of each segment at full speed within the object and contact limits."""
        times = []
        for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
            linear = np.linalg.norm(b.pose.translation - a.pose.translation)
            angle = np.linalg.norm(pin.log3(a.pose.rotation.T @ b.pose.rotation))
            contacts = self.contacts.change(a.alpha, a.patches, b.alpha, b.patches)
            joints = float(np.max(np.abs(b.q - a.q) / self.joint_speed_limit))
            times.append(
                max(
                    linear / linear_speed,
                    angle / angular_speed,
                    contacts / self.config.max_contact_speed,
                    joints,
                    1e-9,
                )
            )
        return np.array(times)

    def _sample(
        self,
        start: GraspState,
        depth: np.ndarray,
        waypoints: list[Node],
        sample_period: float,
        duration: float,
        max_linear_speed: float,
        max_angular_speed: float,
        extra_wrench,
        budget: Optional[SearchBudget] = None,
    ) -> PlannedPath:
        """Time-parametrise the waypoints and sample them at T0 (eq. (11)).

        sample_period: T0 [s]; duration: requested T [s] (0: the fastest); speed limits
        [m/s, rad/s] (0: the configured ones); raises ValueError (or a CosamError) if the
        joints stay too fast or a sample is infeasible.
        """
        cfg = self.config
        linear = min(cfg.max_linear_speed, max_linear_speed or math.inf)
        angular = min(cfg.max_angular_speed, max_angular_speed or math.inf)
        segment = self._segment_times(waypoints, linear, angular)
        stretch = 1.0
        for _ in range(SLOW_DOWN_ATTEMPTS):
            profile = SpeedProfile(float(np.sum(segment)) * stretch, cfg.acceleration_time)
            T = max(profile.duration, duration)
            times = sample_times(T, sample_period)
            states = self._dense_states(
                start, waypoints, segment, profile, T, times, depth, extra_wrench, budget
            )
            ratio = self._joint_speed_ratio(states, times)
            if ratio <= 1.0 + JOINT_SPEED_TOLERANCE:
                break
            # Joints faster than allowed between the waypoints' own samples: slow down.
            stretch *= ratio * SLOW_DOWN_MARGIN
        else:
            raise ValueError(f'joint speeds stay {ratio:.2f} × over the limit')
        found = self.checker.first_infeasible_sample(
            states,
            self.config.verify_stride,
            budget.tick_sampling if budget is not None else None,
        )
        if found is not None:
            k, result = found
            raise ValueError(f'sample {k} of {len(states)} is not feasible: {result}')
        if self.contacts.ball:
            quality = contact_triangle_quality(
                np.array([s.contact_coordinates[:, 0:2] for s in states]), self.radius
            )
        else:
            quality = np.array(
                [self.contacts.quality(s.contact_coordinates[:, 0:2], s.patches()) for s in states]
            )
        return PlannedPath(
            times,
            states,
            sample_period,
            [(w.pose, w.alpha.copy()) for w in waypoints],
            'direct',
            quality,
            max_joint_speed_ratio=ratio,
        )

    def _dense_states(
        self,
        start: GraspState,
        waypoints: list[Node],
        segment: np.ndarray,
        profile: SpeedProfile,
        T: float,
        times: np.ndarray,
        depth: np.ndarray,
        extra_wrench,
        budget: Optional[SearchBudget] = None,
    ) -> list[GraspState]:
        """c(t_k) for every sample; the first is the start itself.

        At the knots (at most ik_stride samples and half a resolution step apart, on both sides
        of every waypoint, and the last sample) θ comes from IK warm-started from the previous
        knot, with (ψ, α_f) rolled along with the contacts (no slip, no spin about the normal)
        and η then read off the fingertip poses; between knots θ and η are interpolated (joint
        space, angles unwrapped), which meets the closure (8) to second order in the knot
        spacing (refined where it does not: _fill); g_po is always on the screw and F the
        gravity compensation of its pose; the squeeze goes from the start's measured depth to
        `depth` along the path (squeeze_depths).
        """
        boundaries = np.concatenate([[0.0], np.cumsum(segment)])
        total = boundaries[-1]
        tau = np.array([total * profile.fraction(t * profile.duration / T) for t in times])
        K = len(times)
        ball = self.contacts.ball
        poses, alphas, patches, segments, fractions = [], [], [], [], []
        for value in tau:
            i = int(
                np.clip(np.searchsorted(boundaries, value, side='right') - 1, 0, len(segment) - 1)
            )
            s = float(np.clip((value - boundaries[i]) / segment[i], 0.0, 1.0))
            a, b = waypoints[i], waypoints[i + 1]
            if ball:
                pose, alpha, on = self._interpolate(
                    a.pose, a.alpha, a.patches, b.pose, b.alpha, b.patches, s
                )
                alphas.append(alpha)
                patches.append(on)
            else:
                pose, _ = interpolate_motion(a.pose, a.alpha, b.pose, b.alpha, s)
            poses.append(pose)
            segments.append(i)
            fractions.append(s)
        if not ball:
            # The contacts on the surface only where asked (the knots): ContactWay.
            way = ContactWay(self._interpolate, waypoints, segments, fractions)
            alphas, patches = way.column(0), way.column(1)
            chords = [
                self.contacts.change(a.alpha, a.patches, b.alpha, b.patches)
                for a, b in zip(waypoints[:-1], waypoints[1:], strict=True)
            ]

        def steps(last: int, k: int) -> float:
            """Resolution steps from sample last to k (one segment): on another shape the
            contacts' chord fraction (ContactWay)."""
            if ball:
                return self._steps(
                    poses[last], alphas[last], patches[last], poses[k], alphas[k], patches[k]
                )
            change = abs(fractions[k] - fractions[last]) * chords[segments[k]]
            return resolution_steps(self.config, poses[last], None, poses[k], None, change)

        # Knots: at most ik_stride samples and half a resolution step apart, and on both
        # sides of every waypoint (no interpolation across a corner of the path).
        knots, last = [0], 0
        for k in range(1, K):
            corner = segments[k] != segments[k - 1]
            if corner and knots[-1] != k - 1:
                knots.append(k - 1)
                last = k - 1
            if corner or k == K - 1 or k - last >= self.config.ik_stride or steps(last, k) >= 0.5:
                knots.append(k)
                last = k
        depths = squeeze_depths(start.penetration, depth, tau / total if total > 0.0 else tau)
        states: list[Optional[GraspState]] = [None] * K
        states[0] = start
        way = (poses, alphas, patches)
        for a, b in zip(knots[:-1], knots[1:], strict=True):
            states[b] = self._knot(
                states[a], poses[b], alphas[b], depths[b], extra_wrench, budget, patches[b]
            )
            self._fill(states, a, b, tau, way, depths, extra_wrench, budget)
        return states

    def _knot(
        self,
        previous: GraspState,
        pose: pin.SE3,
        alpha: np.ndarray,
        depth: np.ndarray,
        extra_wrench,
        budget: Optional[SearchBudget] = None,
        patches: Optional[tuple] = None,
    ) -> GraspState:
        """The configuration at (pose, alpha, patches) by IK from previous, the tips rolled
        along."""
        if budget is not None:
            budget.tick_sampling()
        eta = self._eta_target(alpha, self._rolled(previous, alpha, patches))
        q = np.asarray(previous.joint_positions, dtype=float)
        kwargs = {} if self.contacts.ball else {'patches': patches}
        for iterations in (KNOT_IK_FIRST, self.config.ik_iterations, KNOT_IK_LAST):
            try:
                q = self._solve_ik(pose, eta, q, depth, iterations=iterations, **kwargs)
                break
            except KinematicsError:
                if iterations == KNOT_IK_LAST:
                    raise
        if self.contacts.ball:
            return self._state(pose, q, depth, extra_wrench)
        return self._state(pose, q, depth, extra_wrench, guess=(eta, patches))

    def _fill(
        self,
        states: list,
        a: int,
        b: int,
        tau: np.ndarray,
        way: tuple,
        depths: np.ndarray,
        extra_wrench,
        budget: Optional[SearchBudget] = None,
    ) -> None:
        """Interpolate θ and η between the knots a and b; where the middle sample misses the
        closure (8) by more than a quarter of its tolerance, or (another shape than the ball)
        the knots' contacts are on different patches, make it a knot and recurse.
        way: (poses, α_o, patches) of every sample; depths: (K, k) squeeze depth of every
        sample [m] (squeeze_depths)."""
        if b - a <= 1:
            return
        poses, alphas, patches = way
        qa, qb = states[a].joint_positions, states[b].joint_positions
        ea = states[a].contact_coordinates
        de = wrap_angle(states[b].contact_coordinates - ea)
        span = tau[b] - tau[a]

        on = states[a].object_patches

        def interpolated(k: int) -> GraspState:
            w = (tau[k] - tau[a]) / span if span > 0.0 else (k - a) / (b - a)
            return GraspState(
                poses[k],
                wrap_angle(ea + w * de),
                qa + w * (qb - qa),
                self.checker.object_wrench(poses[k], extra_wrench),
                depths[k].copy(),
                on,
            )

        m = (a + b) // 2
        cfg = self.checker.config
        if self.contacts.ball or states[a].patches() == states[b].patches():
            middle = interpolated(m)
            residual = self.checker.closure_residuals(middle).max(axis=0)
            if (
                residual[0] <= 0.25 * cfg.closure_tolerance
                and residual[1] <= 0.25 * cfg.closure_rotation_tolerance
            ):
                for k in range(a + 1, b):
                    states[k] = middle if k == m else interpolated(k)
                return
        states[m] = self._knot(
            states[a], poses[m], alphas[m], depths[m], extra_wrench, budget, patches[m]
        )
        self._fill(states, a, m, tau, way, depths, extra_wrench, budget)
        self._fill(states, m, b, tau, way, depths, extra_wrench, budget)

    def _rolled(
        self, state: GraspState, alpha: np.ndarray, patches: Optional[tuple] = None
    ) -> np.ndarray:
        """η of state's tips rolled to the contacts alpha (k, 2) [rad] (on patches, another
        shape than the ball): rolled_contact_coordinates with the state's squeeze depths on
        the ball, rolled_tip_contacts on another shape."""
        if self.contacts.ball:
            return rolled_contact_coordinates(
                state.contact_coordinates,
                alpha,
                state.penetration,
                self.radius,
                self.hand.tip_radius,
            )
        rolled, _ = rolled_tip_contacts(
            self.contacts,
            state.contact_coordinates,
            state.patches(),
            alpha,
            patches,
            self.hand.tip_radius,
        )
        return rolled

    def _joint_speed_ratio(self, states: list[GraspState], times: np.ndarray) -> float:
        """Largest |Δθ| / (Δt θ̇_max) between consecutive samples [-]."""
        q = np.array([s.joint_positions for s in states])
        if len(q) < 2:
            return 0.0
        dt = np.diff(times)[:, None]
        return float(np.max(np.abs(np.diff(q, axis=0)) / (dt * self.joint_speed_limit)))
