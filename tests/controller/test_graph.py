"""The simulator and the four controller nodes in lockstep: hold, track a screw, drop inputs."""

import numpy as np
import pytest

from cosam_msgs.msg import ManipulationStatus
from graphutil import check_forces_in_cones, log_text, nearest, running_graph, screw_path

pytestmark = [pytest.mark.ros, pytest.mark.graph]

# The controllers on the camera pose alone, and the simulator told so.
CAMERA_ONLY = {'object_pose_source': 'camera'}
CAMERA_ONLY_SIM = {'commands_need_camera': True}


def test_graph_holds_and_tracks_a_screw_along_z(tmp_path):
    with running_graph(tmp_path) as (observer, procs):
        k0 = observer.latest_sample() + 25
        observer.path_pub.publish(screw_path(observer, k0, [0.0, 0.0, 0.01], 2.0, 3.0))
        k_end = k0 + 2500
        assert observer.wait_for_sample(k_end), log_text(tmp_path, 'compliant_motion_control')
    start = observer.position(k0)
    end = observer.position(k_end)
    np.testing.assert_allclose(end - start, [0.0, 0.0, 0.01], atol=1e-3)
    assert observer.status[k_end].state == ManipulationStatus.SUCCEEDED
    assert observer.status[k_end].path_id == 1
    # Never dropped: the ball stayed between the fingertips throughout.
    heights = [observer.position(k)[2] for k in range(k0, k_end + 1) if k in observer.truth]
    assert min(heights) > start[2] - 1e-3
    assert all(
        c.in_contact
        for k in range(k0, k_end + 1)
        if k in observer.contacts
        for c in observer.contacts[k].contacts
    )
    check_forces_in_cones(observer)
    # The measured normal forces follow the desired ones at the end.
    desired = np.asarray(observer.forces[k_end].contact_forces).reshape(3, 3)[:, 2]
    measured = np.array([c.force_contact.z for c in observer.contacts[k_end].contacts])
    np.testing.assert_allclose(measured, desired, atol=0.1)


def test_graph_holds_through_a_vision_blackout_and_recovers(tmp_path):
    # 40 ms without camera frames from t = 3 s, the controllers on the camera pose alone:
    # no sample can be combined, the controller does not answer them, and the simulator steps
    # through them holding the last joint command (at once: it knows no command can come).
    # It starts 3 s in: the simulator publishes the ground truth only once it has matched the
    # observer's readers, which took up to 1.4 s of simulated time (710 samples) when the
    # machine was loaded.
    blackout = (3.0, 0.04)
    sim = {'vision_blackout': list(blackout), **CAMERA_ONLY_SIM}
    with running_graph(tmp_path, sim=sim, controller=CAMERA_ONLY) as (observer, procs):
        k_blackout = int(blackout[0] / 0.002)
        k_after = k_blackout + int(blackout[1] / 0.002)
        assert observer.wait_for_sample(k_after + 250)
        assert min(observer.truth) < k_blackout - 1, 'the observer heard no sample before it'
        k0 = observer.latest_sample() + 25
        observer.path_pub.publish(screw_path(observer, k0, [0.0, 0.0, 0.005], 1.0, 0.5))
        k_end = k0 + 750
        assert observer.wait_for_sample(k_end)
    missed = [k for k in range(k_blackout, k_after) if k in observer.status]
    assert missed == [], 'the controller answered samples it had no camera frame for'
    assert k_after + 5 in observer.status, 'the controller did not resume after the blackout'
    before = observer.position(k_blackout - 1)
    held = [observer.position(k) for k in range(k_blackout, k_after + 100) if k in observer.truth]
    assert max(np.linalg.norm(p - before) for p in held) < 5e-4
    assert f'sample {k_blackout}: its camera frame was lost, no command expected' in log_text(
        tmp_path, 'simulator'
    )
    np.testing.assert_allclose(
        observer.position(k_end) - observer.position(k0), [0.0, 0.0, 0.005], atol=1e-3
    )
    assert observer.status[k_end].state == ManipulationStatus.SUCCEEDED


def test_lost_camera_frames_and_commands_are_held_through_and_the_path_still_succeeds(tmp_path):
    # 10% of the camera frames and 10% of the joint commands lost at random (seeded), the
    # controllers on the camera pose alone.
    losses = {'vision_loss': 0.1, 'command_loss': 0.1, 'seed': 3, **CAMERA_ONLY_SIM}
    with running_graph(tmp_path, sim=losses, controller=CAMERA_ONLY) as (observer, procs):
        k0 = observer.latest_sample() + 25
        observer.path_pub.publish(screw_path(observer, k0, [0.0, 0.0, 0.01], 1.0, 0.5))
        k_end = k0 + 750
        assert observer.wait_for_sample(k_end)
    answered = sum(1 for k in range(k0, k_end + 1) if k in observer.status)
    # About 10% of the samples had no frame, so no answer (binomial, 751 samples: ±4σ).
    assert 0.03 < 1.0 - answered / (k_end - k0 + 1) < 0.17
    assert 'its camera frame was lost, no command expected' in log_text(tmp_path, 'simulator')
    assert all(
        c.in_contact
        for k in range(k0, k_end + 1)
        if k in observer.contacts
        for c in observer.contacts[k].contacts
    )
    np.testing.assert_allclose(
        observer.position(k_end) - observer.position(k0), [0.0, 0.0, 0.01], atol=1e-3
    )
    assert nearest(observer.status, k_end).state == ManipulationStatus.SUCCEEDED
