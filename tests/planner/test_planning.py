"""Problem 3: the direct screw path, the path around the obstacle, unreachable and bad goals,
the budgets (iterations decide, the wall-time safety cap only aborts), the rolled tips."""

import dataclasses
import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from cosam_core.contact_kinematics import (
    contact_coordinates,
    rolling_contact_rates,
    sphere_direction,
    wrap_angle,
)
from cosam_core.grasp_quality import contact_triangle_quality
from cosam_core.hand_model import fingertip_poses
from cosam_core.inverse_kinematics import grasp_configuration
from cosam_core.screws import sample_times
from cosam_planner.feasibility import CollisionScene, FeasibilityChecker, GraspState, Obstacle
from cosam_planner.planning import (
    PLANNED,
    SAMPLING_BUDGETS,
    STOPPED,
    UNREACHABLE,
    ManipulationPlanner,
    PlannerConfig,
    SpeedProfile,
    check_goal,
    measured_state,
)
from cosam_planner.timing import rolled_contact_coordinates
import models

RADIUS = 0.035
# Coarser samples than the graph's 2 ms keep the every-sample checks short.
T0 = 0.02
LIFT_GOAL = models.ball_pose(models.SECTION5_BALL_START + [0.0, 0.0, models.SECTION5_LIFT])
# The wall-time safety cap of the tests' plans [s]: far out of reach, so the iteration budgets
# decide (the tests of the cap itself run on a FakeClock).
TEST_TIME_CAP = 600.0


class FakeClock:
    """A wall clock for the planner's safety cap: `step` [s] later at every reading."""

    def __init__(self, step: float = 0.0):
        self.now = 0.0
        self.step = step

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def make_planner(scene: str = 'scene', obstacles=(), clock=None, **config) -> ManipulationPlanner:
    checker = FeasibilityChecker(models.hand(), CollisionScene(scene, RADIUS, obstacles))
    config.setdefault('verify_stride', 1)
    config.setdefault('time_budget', TEST_TIME_CAP)
    if clock is None:
        return ManipulationPlanner(checker, PlannerConfig(**config))
    return ManipulationPlanner(checker, PlannerConfig(**config), clock=clock)


def home_state(planner: ManipulationPlanner, eta=models.SECTION5_INITIAL_ETA):
    pose = models.ball_pose(models.SECTION5_BALL_START)
    q = grasp_configuration(planner.hand, pose, RADIUS, eta)
    return measured_state(planner.checker, pose, q)


def assert_every_sample_feasible(planner: ManipulationPlanner, path, force_stride: int = 1):
    """Definition 1 on every sample (the grasp forces on every force_stride-th one)."""
    for k, state in enumerate(path.states):
        result = planner.checker.check(state, check_forces=k % force_stride == 0)
        assert result.feasible, f'sample {k}: {result}'


def assert_within_limits(planner: ManipulationPlanner, path):
    """Velocity limits (7): object speed, contact speed and joint speeds between samples."""
    cfg = planner.config
    dt = np.diff(path.times)
    p = np.array([s.object_pose.translation for s in path.states])
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / dt
    assert speed.max() <= cfg.max_linear_speed * 1.001
    alpha = np.array([s.contact_coordinates[:, 0:2] for s in path.states])
    contact_rate = np.abs(np.diff(alpha, axis=0)).max(axis=(1, 2)) / dt
    assert contact_rate.max() <= cfg.max_contact_speed * 1.001
    q = np.array([s.joint_positions for s in path.states])
    joint_rate = np.abs(np.diff(q, axis=0)) / dt[:, None]
    assert np.all(joint_rate <= planner.joint_speed_limit * 1.001)


def test_section5_lift_is_the_direct_screw_with_contacts_to_the_optimum():
    planner = make_planner()
    start = home_state(planner)
    result = planner.plan(start, LIFT_GOAL, T0)
    assert result.status == PLANNED, result.reason
    path = result.path
    assert path.method == 'direct'
    # Eq. (11): samples at k T0 up to T; the first is the start itself, the last the goal.
    np.testing.assert_allclose(path.times, sample_times(path.duration, T0))
    assert path.states[0] is start
    assert np.allclose(path.states[-1].object_pose.homogeneous, LIFT_GOAL.homogeneous, atol=1e-12)
    # Straight up along the screw (no lateral motion).
    p = np.array([s.object_pose.translation for s in path.states])
    assert np.abs(p[:, 0:2]).max() < 1e-12
    assert np.all(np.diff(p[:, 2]) >= -1e-12)
    # Grasp quality rises from the §5 start to the equilateral optimum (footnote 1).
    assert path.quality[0] == pytest.approx(0.8015, abs=1e-3)
    assert path.quality[-1] == pytest.approx(1.0, abs=1e-6)
    assert np.all(np.diff(path.quality) >= -1e-9)
    final = path.states[-1].contact_coordinates
    np.testing.assert_allclose(np.rad2deg(final[:, 1]), [170.0, -70.0, 50.0], atol=1e-4)
    np.testing.assert_allclose(final[:, 0], 0.0, atol=1e-9)
    # F is the gravity compensation all along.
    for state in path.states:
        np.testing.assert_allclose(state.object_wrench, [0, 0, 0.08 * 9.81, 0, 0, 0], atol=1e-12)
    assert_every_sample_feasible(planner, path, force_stride=4)
    assert_within_limits(planner, path)
    # The spin joints roll the tips: finger Three's contact moved 30° along the equator.
    spin = planner.hand.spin_indices[2]
    assert abs(path.states[-1].joint_positions[spin] - start.joint_positions[spin]) > 1.0


def test_a_start_pose_off_by_camera_noise_is_planned_at_the_graphs_sample_period():
    """Camera noise on the start pose (0.7 mm, 0.3°) makes the measured squeeze a gap on one
    finger and a deeper squeeze on another; the path takes the squeeze to its own along the
    way (squeeze_depths), so at T0 = 2 ms the joints stay within their limits. A step to the
    path's depth at the first knot kept them 4.6× over the limit however slow the path."""
    planner = make_planner(verify_stride=4)
    home = models.ball_pose(models.SECTION5_BALL_START)
    noisy = pin.SE3(
        home.rotation @ pin.exp3(np.array([0.004, -0.003, 0.002])),
        home.translation + np.array([0.5e-3, 0.4e-3, -0.3e-3]),
    )
    start = measured_state(planner.checker, noisy, home_state(planner).joint_positions)
    assert start.penetration.min() < 0.0  # a gap, clipped to 0 for the path
    result = planner.plan(start, LIFT_GOAL, 0.002)
    assert result.status == PLANNED, result.reason
    path = result.path
    assert path.states[0] is start
    assert path.max_joint_speed_ratio <= 1.0
    assert_within_limits(planner, path)
    depths = np.array([s.penetration for s in path.states])
    np.testing.assert_allclose(depths[-1], np.clip(start.penetration, 0.0, None), atol=1e-12)
    # Monotonic from the measured depth to the path's.
    step = np.diff(depths, axis=0) * np.sign(depths[-1] - depths[0])
    assert np.all(step >= -1e-15)


class StopAfter:
    """A stop hook that says `reason` from its (n + 1)-th question on."""

    def __init__(self, n: int, reason: str):
        self.n, self.reason, self.asked = n, reason, 0

    def __call__(self) -> str:
        self.asked += 1
        return self.reason if self.asked > self.n else ''


def test_a_plan_asked_to_stop_ends_stopped_with_the_reason_at_the_next_check():
    """The node's stop hook (a cancel, a shutdown): asked between configurations, in the
    search and in the sampling alike; the plan ends STOPPED with the hook's reason."""
    planner = make_planner(verify_stride=4)
    start = home_state(planner)
    count = StopAfter(10**9, '')
    assert planner.plan(start, LIFT_GOAL, T0, stop=count).status == PLANNED
    # At the first question (the goal's contacts) and at the last (sampling the path).
    for asked_after in (0, count.asked - 1):
        stop = StopAfter(asked_after, 'canceled while planning')
        result = planner.plan(start, LIFT_GOAL, T0, stop=stop)
        assert result.status == STOPPED and result.reason == 'canceled while planning'
        assert result.path is None
        assert stop.asked == asked_after + 1


def test_duration_and_speed_requests():
    planner = make_planner()
    # From the equilateral contacts: only the object moves, so its speed limit decides.
    start = home_state(planner, models.SECTION5_FINAL_ETA)
    goal = models.ball_pose(models.SECTION5_BALL_START + [0.0, 0.0, 0.01])
    fast = planner.plan(start, goal, T0).path
    assert fast.duration == pytest.approx(0.01 / 0.01 + planner.config.acceleration_time)
    slow = planner.plan(start, goal, T0, duration=3.0 * fast.duration).path
    assert slow.duration == pytest.approx(3.0 * fast.duration)
    # A duration below the limits' minimum is stretched to it.
    short = planner.plan(start, goal, T0, duration=0.1).path
    assert short.duration == pytest.approx(fast.duration)
    # A lower speed limit in the goal applies.
    limited = planner.plan(start, goal, T0, max_linear_speed=0.002).path
    p = np.array([s.object_pose.translation for s in limited.states])
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(limited.times)
    assert speed.max() <= 0.002 * 1.001
    assert limited.duration > fast.duration


def test_rotation_goal():
    planner = make_planner()
    start = home_state(planner)
    goal = pin.SE3(
        pin.exp3(np.array([0.0, 0.0, 0.2])), models.SECTION5_BALL_START + [0.0, 0.0, 0.02]
    )
    result = planner.plan(start, goal, T0)
    assert result.status == PLANNED, result.reason
    path = result.path
    assert np.allclose(path.states[-1].object_pose.homogeneous, goal.homogeneous, atol=1e-12)
    # The goal contacts are the equilateral triangle in the world, so 0.2 rad less in the
    # rotated object frame.
    final = np.rad2deg(path.states[-1].contact_coordinates[:, 1])
    np.testing.assert_allclose(final, np.array([170.0, -70.0, 50.0]) - np.rad2deg(0.2), atol=1e-4)
    assert_every_sample_feasible(planner, path, force_stride=3)
    assert_within_limits(planner, path)


def test_obstacle_blocks_the_screw_and_the_planner_goes_around():
    planner = make_planner('scene_obstacle')
    start = home_state(planner)
    # The straight screw is blocked: some configuration along it collides with the obstacle.
    blocked = [
        planner.evaluate(
            models.ball_pose(models.SECTION5_BALL_START + [0, 0, dz]),
            models.SECTION5_INITIAL_ETA[:, 0:2],
            None,
            np.zeros(3),
        )[1]
        for dz in np.linspace(0.0, models.SECTION5_LIFT, 11)
    ]
    assert any(r.violated == 'collision: ball_geom-obstacle' for r in blocked)
    result = planner.plan(start, LIFT_GOAL, T0)
    assert result.status == PLANNED, result.reason
    path = result.path
    assert path.method == 'rrt'
    assert len(path.waypoints) >= 3
    assert np.allclose(path.states[-1].object_pose.homogeneous, LIFT_GOAL.homogeneous, atol=1e-12)
    assert_every_sample_feasible(planner, path)
    assert_within_limits(planner, path)
    # Independently of the checker: MuJoCo's distance from the obstacle to the ball and to
    # every hand collision geom stays positive at every sample.
    model = models.scene_model('scene_obstacle')
    data = mujoco.MjData(model)
    obstacle = model.geom('obstacle').id
    others = [
        g
        for g in range(model.ngeom)
        if model.geom(g).name.endswith('_collision')
        and model.geom_bodyid[g] != 0
        and model.geom(g).name != 'palm_collision'
    ]
    others.append(model.geom('ball_geom').id)
    fromto = np.zeros(6)
    closest = math.inf
    for state in path.states:
        data.qpos[:12] = state.joint_positions
        data.qpos[12:15] = state.object_pose.translation
        data.qpos[15:19] = pin.Quaternion(state.object_pose.rotation).coeffs()[[3, 0, 1, 2]]
        mujoco.mj_kinematics(model, data)
        for g in others:
            closest = min(closest, mujoco.mj_geomDistance(model, data, obstacle, g, 0.05, fromto))
    assert closest > 0.0
    assert path.quality[-1] == pytest.approx(1.0, abs=1e-6)


def assert_same_plan(first, second):
    """Two plan() results are the same path, bit for bit (statuses, waypoints, every sample)."""
    assert first.status == second.status == PLANNED, (first.reason, second.reason)
    a, b = first.path, second.path
    assert (a.method, a.iterations, a.max_joint_speed_ratio) == (
        b.method,
        b.iterations,
        b.max_joint_speed_ratio,
    )
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_array_equal(a.quality, b.quality)
    assert len(a.waypoints) == len(b.waypoints)
    for (pose_a, alpha_a), (pose_b, alpha_b) in zip(a.waypoints, b.waypoints, strict=True):
        np.testing.assert_array_equal(pose_a.homogeneous, pose_b.homogeneous)
        np.testing.assert_array_equal(alpha_a, alpha_b)
    assert len(a.states) == len(b.states)
    for sa, sb in zip(a.states, b.states, strict=True):
        np.testing.assert_array_equal(sa.object_pose.homogeneous, sb.object_pose.homogeneous)
        np.testing.assert_array_equal(sa.contact_coordinates, sb.contact_coordinates)
        np.testing.assert_array_equal(sa.joint_positions, sb.joint_positions)
        np.testing.assert_array_equal(sa.object_wrench, sb.object_wrench)
        np.testing.assert_array_equal(sa.penetration, sb.penetration)


def test_the_same_seed_gives_the_same_path_however_slow_the_machine():
    """The RRT path round the obstacle (with its shortcuts), planned twice with seed 3: once on
    the real clock, once on a machine that is 0.1 s slower at every clock reading (minutes pass,
    but not the safety cap): the same path."""
    fast_planner = make_planner('scene_obstacle', seed=3)
    fast = fast_planner.plan(home_state(fast_planner), LIFT_GOAL, 0.1)
    slow_clock = FakeClock(step=0.1)
    slow_planner = make_planner('scene_obstacle', seed=3, clock=slow_clock)
    slow = slow_planner.plan(home_state(slow_planner), LIFT_GOAL, 0.1)
    assert fast.path.method == 'rrt' and fast.iterations > 0
    assert slow.planning_time > 60.0  # the slow machine took minutes (by its clock)
    assert_same_plan(fast, slow)


def test_the_safety_cap_aborts_shortcutting_rather_than_shortening_the_path(monkeypatch):
    """A machine that stalls past the cap while the shortcuts run: the plan is aborted with the
    cap as its reason; it is never delivered with fewer shortcuts (a speed-dependent path)."""
    clock = FakeClock()
    planner = make_planner('scene_obstacle', seed=3, clock=clock)
    shortcut = ManipulationPlanner._shortcut

    def stalling_shortcut(self, *args, **kwargs):
        clock.now += 2.0 * TEST_TIME_CAP
        return shortcut(self, *args, **kwargs)

    monkeypatch.setattr(ManipulationPlanner, '_shortcut', stalling_shortcut)
    result = planner.plan(home_state(planner), LIFT_GOAL, 0.1)
    assert result.status == UNREACHABLE and result.path is None
    assert result.reason.startswith(
        f'planning aborted at the wall-time safety cap of {TEST_TIME_CAP:g} s (time_budget)'
    )
    assert result.iterations > 0


def lid() -> Obstacle:
    """A disc over the ball, wider than the ball can get round in a ±30 mm workspace, low
    enough that the fingers reach round it to a ball above."""
    return Obstacle(
        'lid', 'cylinder', (0.07, 0.003), pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.132]))
    )


def test_a_goal_no_path_reaches_is_unreachable_after_the_iteration_budget():
    """The lid: the goal is feasible but no path reaches it. On a clock that never advances
    (so the safety cap cannot end anything), the 20 RRT iterations end the search."""
    planner = make_planner(
        obstacles=[lid()],
        workspace_min=(-0.03, -0.03, 0.07),
        workspace_max=(0.03, 0.03, 0.23),
        max_iterations=20,
        clock=FakeClock(step=0.0),
    )
    start = home_state(planner)
    # The goal itself is feasible: there are contacts and joint angles above the lid.
    goal_node, reason = planner.goal_contacts(
        LIFT_GOAL, start.contact_coordinates[:, 0:2], np.zeros(3)
    )
    assert goal_node is not None, reason
    result = planner.plan(start, LIFT_GOAL, T0)
    assert result.status == UNREACHABLE
    assert result.path is None
    assert result.iterations == 20
    assert result.reason.startswith(
        'no feasible path found in 20 RRT iterations (the iteration budget, max_iterations;'
    )
    assert 'safety cap' not in result.reason
    assert 'lid' in result.reason or 'reach' in result.reason


def test_the_safety_cap_aborts_a_search_without_an_iteration_budget():
    """No iteration budget to speak of (10⁹) and a clock 50 ms on at every reading: the
    search is aborted at the 5 s cap, the reason naming the cap and what was searched."""
    planner = make_planner(
        obstacles=[lid()],
        workspace_min=(-0.03, -0.03, 0.07),
        workspace_max=(0.03, 0.03, 0.23),
        max_iterations=10**9,
        time_budget=5.0,
        clock=FakeClock(step=0.05),
    )
    result = planner.plan(home_state(planner), LIFT_GOAL, T0)
    assert result.status == UNREACHABLE and result.path is None
    assert result.reason.startswith(
        'planning aborted at the wall-time safety cap of 5 s '
        '(time_budget) before the iteration budget ended the search'
    )
    assert 'configurations checked' in result.reason
    assert 0 < result.iterations < 10**9


def test_sampling_a_path_keeps_to_its_safety_cap(monkeypatch):
    """Sampling (IK at every knot, the check of every sample) has a safety cap too
    (SAMPLING_BUDGETS × time_budget): a machine that stalls past it once the §5 path is being
    sampled ends the plan as UNREACHABLE, naming that cap."""
    clock = FakeClock()
    planner = make_planner(clock=clock)
    sampling = []
    real_sample = ManipulationPlanner._sample

    def stalling_sample(self, *args, **kwargs):
        sampling.append(kwargs.get('budget'))
        clock.now += 2.0 * SAMPLING_BUDGETS * TEST_TIME_CAP
        return real_sample(self, *args, **kwargs)

    monkeypatch.setattr(ManipulationPlanner, '_sample', stalling_sample)
    result = planner.plan(home_state(planner), LIFT_GOAL, T0)
    assert sampling and sampling[0] is not None  # sampling got the plan's budget
    assert result.status == UNREACHABLE and result.path is None
    assert result.reason.startswith(
        'planning aborted at the wall-time safety cap of '
        f'{SAMPLING_BUDGETS * TEST_TIME_CAP:g} s for sampling'
    )


@pytest.mark.parametrize(
    'position, quaternion, frame, duration, expected',
    [
        ([np.nan, 0.0, 0.1], [0, 0, 0, 1], 'world', 0.0, 'not 3 finite'),
        ([0.0, np.inf, 0.1], [0, 0, 0, 1], 'world', 0.0, 'not 3 finite'),
        ([0.0, 0.0, 0.1], [0, 0, 0, 0], 'world', 0.0, 'norm 0'),
        ([0.0, 0.0, 0.1], [0, 0, 0, 1.5], 'world', 0.0, 'norm 1.5'),
        ([0.0, 0.0, 0.1], [np.nan, 0, 0, 1], 'world', 0.0, 'not a finite quaternion'),
        ([0.0, 0.0, 0.1], [0, 0, 0, 1], 'map', 0.0, "unknown goal frame 'map'"),
        ([0.0, 0.0, 0.1], [0, 0, 0, 1], '', 0.0, "unknown goal frame ''"),
        ([0.0, 0.0, 0.1], [0, 0, 0, 1], 'world', -1.0, 'duration -1.0'),
        ([0.0, 0.0, 0.1], [0, 0, 0, 1], 'world', 7200.0, 'duration 7200.0'),
        ([0.0, 0.0, 0.1], [0, 0, 0, 1], 'world', np.nan, 'duration nan'),
    ],
)
def test_malformed_goals_are_invalid(position, quaternion, frame, duration, expected):
    pose, reason = check_goal(
        np.array(position), np.array(quaternion, dtype=float), frame, duration
    )
    assert pose is None
    assert expected in reason


def test_goal_checks_accept_and_normalise():
    pose, reason = check_goal(
        np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, 0.0, 1.0005]), 'world', 0.0
    )
    assert reason == ''
    np.testing.assert_allclose(pose.rotation, np.eye(3), atol=1e-12)
    pose, reason = check_goal(np.zeros(3), np.array([0, 0, 0, 1.0]), 'world', 1.0, -0.1)
    assert pose is None and 'max_linear_speed' in reason


@pytest.mark.parametrize(
    'center, expected',
    [
        ([0.0, 0.0, 0.5], 'outside the workspace box'),
        ([0.0, 0.0, 0.14], 'the goal pose is in collision: collision: ball_geom-obstacle'),
        ([0.0, 0.0, 0.072], 'no feasible grasp at the goal pose: reach: finger'),
    ],
)
def test_goals_out_of_reach_or_in_collision_are_unreachable_at_once(center, expected):
    planner = make_planner('scene_obstacle')
    result = planner.plan(home_state(planner), models.ball_pose(center), T0)
    assert result.status == UNREACHABLE
    assert expected in result.reason
    assert result.iterations == 0


def test_an_infeasible_start_is_reported():
    planner = make_planner()
    start = home_state(planner)
    q = start.joint_positions.copy()
    q[0] += 0.05
    result = planner.plan(dataclasses.replace(start, joint_positions=q), LIFT_GOAL, T0)
    assert result.status == UNREACHABLE
    assert 'the start configuration is not feasible: closure: finger1' in result.reason


def test_first_infeasible_finds_a_new_obstacle_on_the_path():
    planner = make_planner()
    start = home_state(planner)
    path = planner.plan(start, LIFT_GOAL, 0.1).path
    assert planner.first_infeasible(path.states) is None
    # A box beside the ball's way up, 130-150 mm high.
    box = Obstacle(
        'marker:test/0', 'box', (0.01, 0.01, 0.01), pin.SE3(np.eye(3), np.array([0.03, 0.0, 0.14]))
    )
    planner.checker.set_scene(planner.checker.scene.with_obstacles([box]))
    k, result = planner.first_infeasible(path.states, stride=1)
    assert result.kind == 'collision' and 'marker:test/0' in result.violated
    assert 0 < k < len(path.states) - 1
    z = path.states[k].object_pose.translation[2]
    assert 0.09 < z < 0.15
    # Samples behind the current one are not re-checked.
    assert planner.first_infeasible(path.states, start_index=len(path.states) - 1) is None


def test_hold_path_is_the_state_itself():
    planner = make_planner()
    start = home_state(planner)
    hold = planner.hold_path(start, T0)
    assert hold.method == 'hold' and hold.states == [start] and hold.duration == 0.0


def test_speed_profile_starts_and_ends_at_rest_within_full_speed():
    for length in (10.0, 0.3):
        profile = SpeedProfile(length, 1.0)
        t = np.linspace(0.0, profile.duration, 20001)
        s = np.array([profile.fraction(v) for v in t]) * length
        speed = np.diff(s) / np.diff(t)
        assert s[0] == 0.0 and s[-1] == pytest.approx(length)
        assert np.all(speed >= -1e-9) and speed.max() <= 1.0 + 1e-6
        assert speed[0] < 1e-3 and speed[-1] < 1e-3
    assert SpeedProfile(10.0, 1.0).duration == pytest.approx(11.0)
    assert SpeedProfile(0.25, 1.0).duration == pytest.approx(1.0)


def test_contact_triangle_quality():
    equilateral = np.deg2rad([[0.0, 170.0], [0.0, -70.0], [0.0, 50.0]])
    assert contact_triangle_quality(equilateral, RADIUS) == pytest.approx(1.0)
    start = models.SECTION5_INITIAL_ETA[:, 0:2]
    both = contact_triangle_quality(np.array([equilateral, start]), RADIUS)
    assert both[0] == pytest.approx(1.0) and both[1] == pytest.approx(0.8015, abs=1e-3)
    assert contact_triangle_quality(np.zeros((3, 2)), RADIUS) == 0.0


def squeezed_home_state(planner: ManipulationPlanner, depth: float) -> GraspState:
    """The §5 home grasp with every tip pressed depth [m] into the ball (measured)."""
    pose = models.ball_pose(models.SECTION5_BALL_START)
    q = grasp_configuration(
        planner.hand, pose, RADIUS, models.SECTION5_INITIAL_ETA, penetration=np.full(3, depth)
    )
    return measured_state(planner.checker, pose, q)


# A contact step of the size of the knots of a sampled path (≤ half a contact_resolution) [rad].
KNOT_STEP = np.array([[0.004, -0.007], [-0.003, 0.008], [0.005, 0.006]])


def test_rolled_tips_integrate_the_core_rolling_rates():
    """The IK target of a knot is the tips rolled without slip or spin:
    cosam_core.contact_kinematics.rolling_contact_rates integrated along the contact step (here
    by 64 midpoint steps, an independent rule), with the tip centres at the squeezed distance."""
    planner = make_planner()
    start = squeezed_home_state(planner, 0.001)
    np.testing.assert_allclose(start.penetration, 0.001, atol=1e-7)
    alpha = start.contact_coordinates[:, 0:2] + KNOT_STEP
    rolled = planner._rolled(start, alpha)
    np.testing.assert_array_equal(rolled[:, 0:2], alpha)
    steps = 64
    for i in range(3):
        squeezed_radius = RADIUS - start.penetration[i]
        tip_radius = planner.hand.tip_radius[i]

        def rate(e, i=i, squeezed_radius=squeezed_radius, tip_radius=tip_radius):
            return rolling_contact_rates(e, KNOT_STEP[i], 0.0, squeezed_radius, tip_radius)

        e = start.contact_coordinates[i].copy()
        for _ in range(steps):
            e = e + rate(e + 0.5 / steps * rate(e)) / steps
        np.testing.assert_allclose(wrap_angle(rolled[i] - e), 0.0, atol=1e-9)
    # The tips did roll: their own contact points moved.
    assert np.abs(rolled[:, 3:5] - start.contact_coordinates[:, 3:5]).max() > 1e-2


def finite_rotation_roll(planner: ManipulationPlanner, state, alpha: np.ndarray) -> np.ndarray:
    """The rolled η as a finite rotation: the tip turns relative to the ball by
    ω = n_mid × Δp / r, Δp the tip centre's chord on the object, n_mid its mid direction."""
    rolled = np.array(state.contact_coordinates, dtype=float)
    for i, tip in enumerate(fingertip_poses(planner.hand, state.joint_positions)):
        T_of = state.object_pose.actInv(tip)
        p_new = np.linalg.norm(T_of.translation) * sphere_direction(alpha[i])
        middle = T_of.translation + p_new
        omega = (
            np.cross(middle / np.linalg.norm(middle), p_new - T_of.translation)
            / (planner.hand.tip_radius[i])
        )
        T_new = pin.SE3(pin.exp3(omega) @ T_of.rotation, p_new)
        rolled[i] = contact_coordinates(
            pin.SE3.Identity(), T_new, RADIUS, planner.hand.tip_radius[i]
        )
    rolled[:, 0:2] = alpha
    return rolled


def test_rolled_tips_agree_with_the_finite_rotation_to_third_order():
    """The finite rotation ω = n_mid × Δp / r is a second-order rule for the same rolling:
    the two agree to O(Δα³) (halving the step cuts the difference ≈ 8 times), squeezed tips
    included."""
    planner = make_planner()
    start = squeezed_home_state(planner, 0.001)
    differences = []
    for scale in (1.0, 0.5, 0.25):
        alpha = start.contact_coordinates[:, 0:2] + scale * KNOT_STEP
        difference = wrap_angle(
            planner._rolled(start, alpha) - finite_rotation_roll(planner, start, alpha)
        )
        differences.append(np.abs(difference).max())
    assert differences[0] < 1e-6
    assert differences[1] < differences[0] / 6.0 and differences[2] < differences[1] / 6.0


def test_a_tip_at_its_chart_pole_keeps_its_coordinates():
    """At the pole of the tip's chart (latitude 90°) the rolling rates are undefined: that
    finger keeps (ψ, α_f) as the IK target; the others roll."""
    eta = np.array([[0.0, 0.5, math.pi, math.pi / 2, 0.0], [0.0, -0.5, math.pi, 0.0, 0.0]])
    alpha = np.array([[0.001, 0.5], [0.001, -0.5]])
    rolled = rolled_contact_coordinates(eta, alpha, np.zeros(2), RADIUS, np.full(2, 0.01))
    np.testing.assert_array_equal(rolled[0], [0.001, 0.5, math.pi, math.pi / 2, 0.0])
    np.testing.assert_array_equal(rolled[:, 0:2], alpha)
    assert abs(rolled[1, 3]) > 1e-3
