"""The planner's paths of every shape, executed by the controller's blocks (in-process, no ROS).

`block_loop.BlockLoop` (the controller's four blocks against the simulated hand) holds the
object of each shape of `models.SHAPE_GRASPS` for a while; the planner then plans from the
measured grasp (the simulator's pose and joint positions, η by `measure_tip_contacts`) to a
goal 20 mm higher (the egg also turned 10° about z), sampled at the loop's T0 = 2 ms, and the
blocks follow it as a DesiredPath with its contacts (contacts_free false, the path's patches).
The object must end at the goal, every tip in contact, nothing else touching it.
"""

from block_loop import T0, BlockLoop, pose_of
import numpy as np
import pinocchio as pin
import pytest

from cosam_controller.blocks import DesiredPath
from cosam_planner.feasibility import CollisionScene, FeasibilityChecker, FeasibilityConfig
from cosam_planner.planning import ManipulationPlanner, PlannerConfig, measured_state

HOLD_SAMPLES = 100  # settled under the blocks before the plan
SETTLE_SAMPLES = 100  # the last configuration held after the path
# The goal relative to the settled pose: a lift [m] and a turn about the world z [rad].
MOTIONS = {'egg': (0.02, np.radians(10.0)), 'capsule': (0.02, 0.0), 'rounded_box': (0.02, 0.0)}
# About 3x the largest measured end errors (0.05 mm, 0.21 deg: the rounded box).
END_POSITION_TOLERANCE = 0.5e-3  # [m]
END_TURN_TOLERANCE = np.radians(0.6)  # [rad]


@pytest.fixture(scope='module', params=sorted(MOTIONS))
def run(request) -> dict:
    shape = request.param
    loop = BlockLoop(contacts_free=False, hold=True, shape=shape)
    for _ in range(HOLD_SAMPLES):
        loop.step()
    model = loop.model
    checker = FeasibilityChecker(
        loop.hand, CollisionScene('scene', object_model=model.object), FeasibilityConfig(model)
    )
    planner = ManipulationPlanner(checker, PlannerConfig(time_budget=600.0))
    start_pose = pose_of(loop.sim, noisy=False)
    start = measured_state(checker, start_pose, loop.sim.joint_positions())
    lift, turn = MOTIONS[shape]
    goal = pin.SE3(
        pin.exp3(np.array([0.0, 0.0, turn])) @ start_pose.rotation,
        start_pose.translation + [0.0, 0.0, lift],
    )
    result = planner.plan(start, goal, T0)
    assert result.success, result.reason
    path = result.path
    patches = path.states[0].patches()
    assert all(s.patches() == patches for s in path.states)
    loop.path = DesiredPath(
        2,
        loop.k,
        [s.object_pose for s in path.states],
        np.array([s.contact_coordinates for s in path.states]),
        np.array([s.joint_positions for s in path.states]),
        np.array([s.object_wrench for s in path.states]),
        contacts_free=False,
        object_patches=patches,
    )
    kept = True
    for _ in range(len(path.states) + SETTLE_SAMPLES):
        loop.step()
        kept = kept and bool(loop.in_contact.all())
    return {'shape': shape, 'loop': loop, 'goal': goal, 'path': path, 'kept': kept}


def test_the_blocks_take_the_object_to_the_planned_goal(run):
    end = pose_of(run['loop'].sim, noisy=False)
    goal = run['goal']
    position = np.linalg.norm(end.translation - goal.translation)
    turn = np.linalg.norm(pin.log3(goal.rotation.T @ end.rotation))
    path = run['path']
    print(
        f'{run["shape"]}: {len(path.states)} samples, quality {path.quality[0]:.4f} -> '
        f'{path.quality[-1]:.4f}; end error {position * 1e3:.3f} mm, {np.degrees(turn):.3f} deg'
    )
    assert position < END_POSITION_TOLERANCE
    assert turn < END_TURN_TOLERANCE
    sim = run['loop'].sim
    assert run['kept'], f'{run["shape"]}: a tip lost contact'
    assert not sim.ball_dropped() and sim.non_tip_ball_contacts() == [] and sim.warnings() == {}
