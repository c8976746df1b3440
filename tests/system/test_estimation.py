"""The §5 lift on the object state estimate (object_pose_source estimate, the default), in
lockstep: with a camera of σ 2 mm / 1°, and with no camera at all once the grasp is
established (touch and encoders only). Each run: the goal SUCCEEDED within 1 mm and 2° of
the truth, every sample on its command, the ball never dropped, and the published estimate
(/object/pose_estimate) within a stated bound of the ground truth at every sample of the task.
"""

import math

from geometry_msgs.msg import PoseWithCovarianceStamped
import numpy as np
import pinocchio as pin
import pytest

from cosam_msgs.msg import ManipulationStatus
from cosam_ros import topics
from cosam_ros.conversions import nanoseconds, se3_from_pose
from graphutil import check_lockstep_exact, log_text, nearest, running_graph, screw_path

pytestmark = [pytest.mark.ros, pytest.mark.graph]

T0 = 0.002
LIFT = [0.0, 0.0, 0.1]  # [m] the §5 lift
DURATION, HOLD = 10.0, 1.0  # [s]
SETTLE = 25  # [samples] waited past the path's end
LOCKSTEP_TIMEOUT = 30.0  # [s] wall: a loaded machine's stall is not taken for a lost command
NOISY_CAMERA = {'vision_position_noise': 0.002, 'vision_orientation_noise': math.radians(1.0)}
# No frame from 0.1 s of simulated time on (the estimator starts on the first frames).
NO_CAMERA = {'vision_blackout': [0.1, 1e5]}
# The estimate's largest error against the ground truth over the task.
ESTIMATE_POSITION_BOUND = 1e-3  # [m]
ESTIMATE_ORIENTATION_BOUND = math.radians(2.0)  # [rad]


@pytest.mark.parametrize(
    'camera', [NOISY_CAMERA, NO_CAMERA], ids=['vision σ 2 mm, 1°', 'no camera after the grasp']
)
def test_section5_lift_on_the_estimate(tmp_path, camera):
    sim = {'lockstep_timeout': LOCKSTEP_TIMEOUT, 'seed': 1, **camera}
    estimates = {}
    with running_graph(tmp_path, sim=sim) as (observer, procs):
        observer.ctx.node.create_subscription(
            PoseWithCovarianceStamped,
            topics.OBJECT_POSE_ESTIMATE,
            lambda m: estimates.setdefault(nanoseconds(m.header.stamp) // 2_000_000, m),
            1000,
        )
        k0 = observer.latest_sample() + 25
        observer.path_pub.publish(
            screw_path(observer, k0, LIFT, DURATION, HOLD, contacts_free=True)
        )
        k_end = k0 + int(round((DURATION + HOLD) / T0))
        # A few samples past the path's end: the statuses of its last samples all received.
        done = observer.wait_for_sample(k_end + SETTLE, timeout=1200.0)
        assert done, log_text(tmp_path, 'controller')[-3000:]
        check_lockstep_exact(observer, k0)
    status = observer.status[max(k for k in observer.status if k <= k_end + SETTLE)]
    assert status.state == ManipulationStatus.SUCCEEDED, status.reason
    error = observer.position(k_end) - observer.position(k0) - np.array(LIFT)
    assert np.linalg.norm(error) < 1e-3
    turned = pin.log3(
        se3_from_pose(nearest(observer.truth, k0).pose).rotation.T
        @ se3_from_pose(nearest(observer.truth, k_end).pose).rotation
    )
    assert np.linalg.norm(turned) < math.radians(2.0)
    assert all(
        c.in_contact
        for k in range(k0, k_end + 1)
        if k in observer.contacts
        for c in observer.contacts[k].contacts
    )
    # The estimate against the truth at every sample of the task that both reached.
    samples = [k for k in range(k0, k_end + 1) if k in estimates and k in observer.truth]
    assert len(samples) > 0.9 * (k_end - k0 + 1)
    position_errors, orientation_errors = [], []
    for k in samples:
        estimate = se3_from_pose(estimates[k].pose.pose)
        truth = se3_from_pose(observer.truth[k].pose)
        assert estimates[k].header.frame_id == topics.WORLD_FRAME
        position_errors.append(np.linalg.norm(estimate.translation - truth.translation))
        orientation_errors.append(np.linalg.norm(pin.log3(estimate.rotation.T @ truth.rotation)))
    print(
        f'estimate error over {len(samples)} samples: position median '
        f'{1e3 * np.median(position_errors):.3f} mm, max {1e3 * max(position_errors):.3f} mm; '
        f'orientation median {math.degrees(np.median(orientation_errors)):.3f}°, '
        f'max {math.degrees(max(orientation_errors)):.3f}°'
    )
    assert max(position_errors) < ESTIMATE_POSITION_BOUND
    assert max(orientation_errors) < ESTIMATE_ORIENTATION_BOUND
