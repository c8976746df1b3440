"""The hand model read from the MJCF: structure, limits, forward kinematics, g_ext."""

import numpy as np
import pinocchio as pin
import pytest

from cosam_core.exceptions import InvalidInputError
from cosam_core.hand_model import (
    FINGER_NAMES,
    fingertip_jacobians,
    fingertip_poses,
    gravity_torques,
    integrate_configuration,
    load_hand_model,
    spin_joint_names,
)
import models


def test_structure_and_limits_come_from_the_mjcf() -> None:
    hand = models.hand()
    assert hand.nq == hand.nv == 12 and hand.num_fingers == 3
    assert spin_joint_names(hand) == tuple(f'{f}_spin' for f in FINGER_NAMES)
    assert [hand.joint_names[s] for s in hand.finger_q] == [
        (f'{f}_abduction', f'{f}_proximal', f'{f}_distal', f'{f}_spin') for f in FINGER_NAMES
    ]
    assert np.all(hand.q_lower < hand.q_upper)
    # Spin joints: room for the 2.7 rad a 30° relocation needs, either way from home.
    home_spin = models.home_keyframe(hand, models.scene_model())[0][list(hand.spin_indices)]
    assert np.all(hand.q_upper[list(hand.spin_indices)] - home_spin >= 2.7)
    assert np.all(home_spin - hand.q_lower[list(hand.spin_indices)] >= 2.7)
    assert np.all(hand.effort_limit > 0) and np.all(hand.v_limit > 0)
    assert hand.tip_radius == pytest.approx((0.01, 0.01, 0.01))


def test_fingertip_poses_match_pinocchio_frames_and_bases() -> None:
    hand = models.hand()
    poses = fingertip_poses(hand, np.zeros(12))
    for i, pose in enumerate(poses):
        # Each finger lies in the vertical plane through its base at zero abduction.
        jid = hand.model.getJointId(f'{FINGER_NAMES[i]}_abduction')
        base = hand.model.jointPlacements[jid]
        p_local = base.actInv(pose.translation)
        assert abs(p_local[1]) < 1e-12
        assert pose.translation[2] > 0.1


def test_fingertip_jacobians_match_finite_differences() -> None:
    hand = models.hand()
    rng = np.random.default_rng(11)
    q = rng.uniform(hand.q_lower, hand.q_upper)
    J = fingertip_jacobians(hand, q, pin.ReferenceFrame.LOCAL)
    h = 1e-6
    for k in range(hand.nv):
        dq = np.zeros(hand.nv)
        dq[k] = h
        plus = fingertip_poses(hand, pin.integrate(hand.model, q, dq))
        minus = fingertip_poses(hand, pin.integrate(hand.model, q, -dq))
        for i in range(3):
            numeric = pin.log6(minus[i].actInv(plus[i])).vector / (2 * h)
            np.testing.assert_allclose(J[i][:, k], numeric, atol=1e-8)


def test_gravity_torques_are_the_potential_energy_gradient() -> None:
    hand = models.hand()
    rng = np.random.default_rng(5)
    q = rng.uniform(hand.q_lower, hand.q_upper)
    g = gravity_torques(hand, q)
    h = 1e-6

    def potential(qq: np.ndarray) -> float:
        return float(pin.computePotentialEnergy(hand.model, hand.data, qq))

    numeric = [(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(hand.nv)]
    np.testing.assert_allclose(g, numeric, atol=1e-8)
    # Spin joints turn about their own tip's centre of mass: no gravity torque.
    np.testing.assert_allclose(g[list(hand.spin_indices)], 0.0, atol=1e-12)


def test_integrate_configuration_clips_to_limits_and_rejects_nan() -> None:
    hand = models.hand()
    q = np.zeros(12)
    v = np.zeros(12)
    v[1] = 100.0
    q_next = integrate_configuration(hand, q, v, 1.0)
    assert q_next[1] == hand.q_upper[1]
    with pytest.raises(InvalidInputError):
        integrate_configuration(hand, q, np.full(12, np.nan), 0.01)
    with pytest.raises(InvalidInputError):
        fingertip_poses(hand, np.zeros(11))
    with pytest.raises(InvalidInputError):
        fingertip_poses(hand, np.full(12, np.inf))


def test_missing_files_and_elements_are_clear_errors(tmp_path) -> None:
    with pytest.raises(InvalidInputError):
        load_hand_model(tmp_path / 'nothing.xml')
    broken = tmp_path / 'hand.xml'
    text = models.hand().mjcf_path.read_text()
    broken.write_text(text.replace('finger2_tip" class="tip"', 'finger2_point" class="tip"'))
    with pytest.raises(InvalidInputError, match='finger2_tip'):
        load_hand_model(broken)
    no_limit = tmp_path / 'hand_no_limit.xml'
    no_limit.write_text(text.replace('finger3_spin_velocity_limit', 'finger3_spin_speed'))
    with pytest.raises(InvalidInputError, match='velocity_limit'):
        load_hand_model(no_limit)
