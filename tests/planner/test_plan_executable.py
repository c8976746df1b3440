"""The planner plans only what the controller executes: at every sample of a planned path, the
controller's force optimiser (the same grasp force problem, the same model) finds forces, and
they keep the friction margin the grasp monitor needs."""

import numpy as np
import pytest

from cosam_controller.blocks import GraspForceOptimizer, MeasuredGrasp
from cosam_core.grasp_model import grasp_force_problem, slip_guard_floors
from cosam_core.inverse_kinematics import grasp_configuration
from cosam_core.model import GraspLimits
from cosam_core.surfaces import Sphere
from cosam_planner.feasibility import (
    CollisionScene,
    FeasibilityChecker,
    FeasibilityConfig,
    GraspState,
)
from cosam_planner.planning import ManipulationPlanner, PlannerConfig, measured_state
import models

T0 = 0.02  # [s] coarser than the graph's 2 ms: the every-sample check stays short
TIME_CAP = 600.0  # [s] wall: a safety cap the iteration budgets keep out of reach


def heavy_model():
    paper = models.MODEL
    return paper.with_overrides({'object': {'mass': 2.0 * paper.object.mass, 'friction': 0.5}})


@pytest.mark.parametrize('model', [models.MODEL, heavy_model()], ids=['paper', 'heavy'])
def test_every_planned_sample_is_accepted_by_the_controllers_optimiser(model):
    hand = models.hand()
    checker = FeasibilityChecker(
        hand, CollisionScene('scene', model.object.radius), FeasibilityConfig(model=model)
    )
    planner = ManipulationPlanner(checker, PlannerConfig(time_budget=TIME_CAP))
    start_pose = models.ball_pose(models.SECTION5_BALL_START)
    q = grasp_configuration(hand, start_pose, model.object.radius, models.SECTION5_INITIAL_ETA)
    start = measured_state(checker, start_pose, q)
    goal = models.ball_pose(models.SECTION5_BALL_START + [0.0, 0.0, models.SECTION5_LIFT])
    result = planner.plan(start, goal, T0)
    assert result.success, result.reason
    optimiser = GraspForceOptimizer(hand, model)
    design = model.design_friction
    worst_use = 0.0
    for state in result.path.states:
        grasp = measured_grasp(hand, state, model.object.radius)
        forces, held = optimiser.step(grasp, state.object_wrench)
        assert forces.feasible and not held
        x = forces.x.reshape(3, 3)
        worst_use = max(worst_use, np.max(np.linalg.norm(x[:, :2], axis=1) / x[:, 2]))
    # Every desired force inside the design cone, so inside the grasp monitor's limit.
    assert worst_use <= design + 1e-9
    assert design < model.grasp.friction_use_limit * model.object.friction


def measured_grasp(hand, state: GraspState, radius: float) -> MeasuredGrasp:
    """The grasp the controller would measure at a planned configuration (no tactile load)."""
    return MeasuredGrasp.from_measurements(
        hand,
        state.joint_positions,
        state.object_pose,
        Sphere(radius),
        np.zeros((3, 3)),
        np.ones(3, dtype=bool),
    )


def test_planner_and_optimiser_build_the_same_problem():
    hand = models.hand()
    checker = FeasibilityChecker(hand, CollisionScene('scene'))
    pose = models.ball_pose(models.SECTION5_BALL_START)
    q = grasp_configuration(hand, pose, models.MODEL.object.radius, models.SECTION5_INITIAL_ETA)
    state = measured_state(checker, pose, q)
    planned = checker.grasp_force_problem(state)
    grasp = measured_grasp(hand, state, models.MODEL.object.radius)
    executed = GraspForceOptimizer(hand, models.MODEL, slip_guard=False).problem(
        grasp, state.object_wrench
    )
    for name in (
        'F',
        'G',
        'J',
        'g_ext',
        'mu',
        'tau_lower',
        'tau_upper',
        'min_normal_force',
        'max_normal_force',
    ):
        np.testing.assert_allclose(
            getattr(planned, name), getattr(executed, name), atol=1e-12, err_msg=name
        )


def test_slip_guard_raises_the_squeeze_of_a_loaded_contact_only():
    limits = models.MODEL.grasp
    mu = 0.5
    measured = np.array([[0.3, 0.4, 1.0], [0.0, 0.1, 1.0], [5.0, 0.0, 1.0]])
    floors = slip_guard_floors(measured, np.array([True, True, False]), mu, limits)
    assert floors[0] == pytest.approx(0.5 / (mu * limits.slip_guard_use))  # ‖f_t‖ = 0.5 N
    # Forces on their design cone are left alone: the squeeze may fall again.
    on_design = np.array([[limits.design_friction(mu), 0.0, 1.0]] * 3)
    np.testing.assert_array_equal(
        slip_guard_floors(on_design, np.ones(3, bool), mu, limits), limits.min_normal_force
    )
    assert 1.0 - limits.friction_margin < limits.slip_guard_use < limits.friction_use_limit
    assert floors[1] == limits.min_normal_force  # light load: the base floor
    assert floors[2] == limits.min_normal_force  # out of touch: not trusted
    huge = slip_guard_floors(np.array([[50.0, 0.0, 1.0]] * 3), np.ones(3, bool), mu, limits)
    np.testing.assert_array_equal(huge, limits.max_normal_force)


def test_grasp_force_problem_takes_per_contact_floors():
    hand = models.hand()
    pose = models.ball_pose(models.SECTION5_BALL_START)
    q = grasp_configuration(hand, pose, models.MODEL.object.radius, models.SECTION5_INITIAL_ETA)
    grasp = measured_grasp(
        hand,
        measured_state(FeasibilityChecker(hand, CollisionScene()), pose, q),
        models.MODEL.object.radius,
    )
    limits = GraspLimits(
        min_normal_force=0.5,
        max_normal_force=4.0,
        effort_margin=0.8,
        friction_margin=0.3,
        friction_use_limit=0.95,
    )
    problem = grasp_force_problem(
        hand,
        grasp.q,
        pose,
        grasp.contact_points,
        grasp.contact_rotations_world(),
        np.zeros(6),
        0.9,
        limits,
        np.array([0.5, 2.0, 0.5]),
    )
    np.testing.assert_array_equal(problem.min_normal_force, [0.5, 2.0, 0.5])
    np.testing.assert_allclose(problem.mu, 0.9 * 0.7)
