"""The controller's four blocks hold and lift an object of every shape (in-process closed loop).

`block_loop.BlockLoop` (the blocks against the simulated hand, no ROS) with the shared model's
object replaced by each shape of `models.SHAPE_GRASPS`, grasped in its own chart: the blocks
measure the grasp on the object's surface (eq. (8) inverted, warm-started, patches tracked),
run eq. (9), rolling and compliant motion on it, and the force optimiser on its contacts. The
ball is the reference. Budgets are in samples (T0 = 2 ms); the simulation is deterministic.
"""

from block_loop import BlockLoop, pose_of
import numpy as np
import pinocchio as pin
import pytest

import models

HOLD_SAMPLES = 500  # 1 s held where it is, then the lift
LIFT_SAMPLES = 500  # 10 mm in 1 s along the palm's z
SETTLE_SAMPLES = 100  # the last pose held for 0.2 s
LIFT_HEIGHT = 0.01  # [m]
# About 3x the largest measured (0.023 mm held; 0.164 mm and 0.088 deg off the path).
HOLD_TOLERANCE = 0.1e-3  # [m] the object moves less than this while held
PATH_TOLERANCE = 0.5e-3  # [m] from the desired position of every sample during the lift
TURN_TOLERANCE = np.radians(0.25)  # [rad] from the desired orientation, every sample


@pytest.fixture(scope='module', params=['ball', *sorted(models.SHAPE_GRASPS)])
def run(request) -> dict:
    """The hold and the lift of one shape: the true object positions (world) and the desired
    ones per sample, whether every tip was in tactile contact, and the loop at its end."""
    shape = None if request.param == 'ball' else request.param
    loop = BlockLoop(
        contacts_free=False,
        duration=LIFT_SAMPLES * 0.002,
        shape=shape,
        height=LIFT_HEIGHT,
        start_sample=HOLD_SAMPLES,
    )
    positions, desired, turns, kept = [], [], [], True
    for _ in range(HOLD_SAMPLES + LIFT_SAMPLES + SETTLE_SAMPLES):
        loop.step()
        kept = kept and bool(loop.in_contact.all())
        true, wanted = pose_of(loop.sim, noisy=False), loop.path.poses[loop.path.index(loop.k)]
        positions.append(true.translation)
        desired.append(wanted.translation)
        turns.append(np.linalg.norm(pin.log3(wanted.rotation.T @ true.rotation)))
    return {
        'name': request.param,
        'positions': np.array(positions),
        'desired': np.array(desired),
        'turns': np.array(turns),
        'kept': kept,
        'loop': loop,
    }


def test_the_blocks_hold_the_object_where_it_is(run) -> None:
    held = run['positions'][:HOLD_SAMPLES]
    moved = np.linalg.norm(held - held[0], axis=1).max()
    assert moved < HOLD_TOLERANCE, f'{run["name"]} moved {1e3 * moved:.3f} mm while held'


def test_the_blocks_lift_the_object_along_the_straight_path(run) -> None:
    """10 mm up within PATH_TOLERANCE and TURN_TOLERANCE of the desired pose at every sample,
    every tip in contact throughout, no other part of the hand touching it and no MuJoCo
    warning."""
    error = np.linalg.norm(run['positions'] - run['desired'], axis=1)
    print(
        f'{run["name"]}: {1e3 * error.max():.3f} mm, '
        f'{np.degrees(run["turns"].max()):.3f} deg off the desired pose'
    )
    assert error.max() < PATH_TOLERANCE, f'{run["name"]}: {1e3 * error.max():.3f} mm off'
    assert run['turns'].max() < TURN_TOLERANCE, f'{run["name"]}: turned off the path'
    rise = run['positions'][-1, 2] - run['positions'][0, 2]
    assert rise == pytest.approx(LIFT_HEIGHT, abs=PATH_TOLERANCE)
    assert run['kept'], f'{run["name"]}: a tip lost contact'
    sim = run['loop'].sim
    assert not sim.ball_dropped() and sim.warnings() == {} and sim.non_tip_ball_contacts() == []
