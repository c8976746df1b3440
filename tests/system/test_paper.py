"""The paper's experiments on the running graph, in lockstep.

- §5, figures 6–8: the ball grasped at the paper's initial contacts, lifted 100 mm along z by
  a screw while the contact motion generator climbs the grasp quality: the contacts end as
  an equilateral triangle, the forces are optimised (inside the exact cones) throughout.
- The same task with the spin joints locked: the contact motion is refused, the ball is not
  dropped.
- Example 1, figure 4: the 120° grasp translated along y away from Finger Two, by eq. (10)
  alone (quality falls as the fingers cluster) and by CoSAM² (quality stays).

The §5 lift runs in both process layouts (four controller processes, and the four composed in
one); the other experiments in the composed layout, the faster one.
"""

import numpy as np
import pytest

from cosam_core.contact_kinematics import wrap_angle
from cosam_msgs.msg import ManipulationStatus
from graphutil import (
    check_forces_in_cones,
    check_lockstep_exact,
    log_text,
    nearest,
    running_graph,
    screw_path,
)

pytestmark = [pytest.mark.ros, pytest.mark.graph]

T0 = 0.002
RADIUS = 0.035
EQUILATERAL_120 = np.deg2rad(
    [0.0, 170.0, 180.0, 0.0, 0.0, 0.0, -70.0, 180.0, 0.0, 0.0, 0.0, 50.0, 180.0, 0.0, 0.0]
).tolist()


def contact_longitudes(observer, k) -> np.ndarray:
    return np.array([c.contact_coordinates[1] for c in nearest(observer.contacts, k).contacts])


def spacing_errors(longitudes: np.ndarray) -> np.ndarray:
    """|gap − 120°| of the three contacts around the ball [rad]."""
    ordered = np.sort(np.mod(longitudes, 2 * np.pi))
    gaps = np.diff(np.concatenate([ordered, [ordered[0] + 2 * np.pi]]))
    return np.abs(gaps - 2 * np.pi / 3)


def never_dropped(observer, k0, k_end) -> bool:
    return all(
        c.in_contact
        for k in range(k0, k_end + 1)
        if k in observer.contacts
        for c in observer.contacts[k].contacts
    )


LOCKSTEP_TIMEOUT = 30.0  # [s] wall


def run_task(
    tmp_path,
    displacement,
    duration,
    hold,
    contacts_free,
    sim=None,
    controller=None,
    composed=True,
):
    # The lockstep check below fails on any sample advanced without its command; the long
    # timeout keeps a slow machine's stall from being taken for one (a dead node still is).
    sim = {'lockstep_timeout': LOCKSTEP_TIMEOUT, **(sim or {})}
    with running_graph(tmp_path, sim=sim, controller=controller, composed=composed) as (
        observer,
        procs,
    ):
        k0 = observer.latest_sample() + 25
        observer.path_pub.publish(
            screw_path(observer, k0, displacement, duration, hold, contacts_free=contacts_free)
        )
        k_end = k0 + int(round((duration + hold) / T0))
        log = 'controller' if composed else 'compliant_motion_control'
        assert observer.wait_for_sample(k_end, timeout=1200.0), log_text(tmp_path, log)[-3000:]
        # Every sample of the task advanced on its command (none after lockstep_timeout).
        check_lockstep_exact(observer, k0)
    return observer, k0, k_end


@pytest.mark.parametrize('composed', [False, True], ids=['separate', 'composed'])
def test_section5_lift_with_contacts_to_the_equilateral_triangle(tmp_path, composed):
    observer, k0, k_end = run_task(
        tmp_path, [0.0, 0.0, 0.1], 10.0, 1.0, contacts_free=True, composed=composed
    )
    status = nearest(observer.status, k_end)
    # Object within 1 mm of the goal, never dropped.
    error = observer.position(k_end) - observer.position(k0) - np.array([0.0, 0.0, 0.1])
    assert np.linalg.norm(error) < 1e-3
    assert never_dropped(observer, k0, k_end)
    assert status.state == ManipulationStatus.SUCCEEDED
    # Contacts 120° apart (within 2°) and the triangle at least 99% of the optimum.
    assert np.max(spacing_errors(contact_longitudes(observer, k_end))) < np.deg2rad(2.0)
    assert status.grasp_quality >= 0.99
    assert nearest(observer.status, k0).grasp_quality < 0.85  # it started at the paper's 0.80
    # Forces optimised throughout: inside the exact cones; measured ones track them.
    check_forces_in_cones(observer)
    errors = []
    for k in range(k0, k_end + 1, 50):
        if k in observer.forces and k in observer.contacts:
            desired = np.asarray(observer.forces[k].contact_forces).reshape(3, 3)[:, 2]
            measured = np.array([c.force_contact.z for c in observer.contacts[k].contacts])
            errors.append(np.abs(measured - desired))
    assert np.sqrt(np.mean(np.square(errors))) < 0.15  # [N], on 1 N desired


def test_section5_with_spin_joints_locked_refuses_contact_motion(tmp_path):
    locked = {'lock_spin_joints': True}
    observer, k0, k_end = run_task(
        tmp_path, [0.0, 0.0, 0.1], 10.0, 1.0, contacts_free=True, sim=locked, controller=locked
    )
    assert never_dropped(observer, k0, k_end)
    # The contacts were not moved (they cannot roll), and the status says why.
    moved = wrap_angle(contact_longitudes(observer, k_end) - contact_longitudes(observer, k0))
    assert np.max(np.abs(moved)) < np.deg2rad(3.0)
    assert 'spin joints locked' in nearest(observer.status, k_end).reason
    assert nearest(observer.status, k_end).state in (
        ManipulationStatus.SUCCEEDED,
        ManipulationStatus.EXECUTING,
        ManipulationStatus.ABORTED,
    )
    check_forces_in_cones(observer)


def test_example1_baseline_degrades_and_cosam_keeps_the_grasp(tmp_path):
    start = {
        'initial_contact_coordinates': EQUILATERAL_120,
        'initial_object_position': [0.0, 0.0, 0.14],
    }
    shift = [0.0, 0.06, 0.0]
    baseline, b0, b_end = run_task(
        tmp_path / 'baseline', shift, 12.0, 0.5, False, sim=start, controller={'baseline': True}
    )
    cosam, c0, c_end = run_task(tmp_path / 'cosam', shift, 12.0, 0.5, False, sim=start)
    q_baseline = nearest(baseline.status, b_end).grasp_quality
    q_cosam = nearest(cosam.status, c_end).grasp_quality
    print(
        f'Example 1 after 60 mm: grasp quality eq. (10) alone {q_baseline:.3f}, '
        f'CoSAM² {q_cosam:.3f}'
    )
    # Eq. (10) alone: two contacts roll towards Finger Two and the triangle shrinks.
    assert q_baseline < 0.96
    moved = wrap_angle(contact_longitudes(baseline, b_end) - contact_longitudes(baseline, b0))
    assert moved[0] > np.deg2rad(5.0) and moved[2] < -np.deg2rad(5.0)
    # CoSAM² keeps the contacts and the quality (≥ 95% of the optimum; it stays near 100%).
    assert q_cosam >= 0.95
    assert q_cosam > q_baseline + 0.03
    for observer, k0, k_end in ((baseline, b0, b_end), (cosam, c0, c_end)):
        assert never_dropped(observer, k0, k_end)
        np.testing.assert_allclose(
            observer.position(k_end) - observer.position(k0), shift, atol=1e-3
        )
