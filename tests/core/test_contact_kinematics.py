"""Contact kinematics of a sphere on a sphere: η ↔ poses, Montana's equations, eq. (8), (9)."""

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pinocchio as pin
import pytest

from cosam_core.contact_kinematics import (
    closure_residual,
    contact_coordinates,
    contact_gap,
    contact_point_and_normal,
    contact_rates,
    contact_velocity_map,
    fingertip_twist,
    montana_contact_rates,
    relative_pose,
    relative_pose_jacobian,
    rolling_contact_rates,
    sphere_gauss_frame,
    tip_pose_from_contact,
    wrap_angle,
)
from cosam_core.exceptions import InvalidInputError

R, r = 0.035, 0.01
H = 1e-6
latitude = st.floats(-1.4, 1.4)
angle = st.floats(-np.pi, np.pi)
etas = st.tuples(latitude, angle, angle, latitude, angle).map(np.array)


def _random_eta(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform([-1.3, -np.pi, -np.pi, -1.3, -np.pi], [1.3, np.pi, np.pi, 1.3, np.pi])


def test_paper_eta_is_an_upright_tip_aimed_at_the_centre() -> None:
    # η = (0, 170°, 180°, 0, 0) on an upright ball: tip z up, tip x at the ball centre.
    eta = np.deg2rad([0.0, 170.0, 180.0, 0.0, 0.0])
    ball = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.09]))
    tip = tip_pose_from_contact(ball, eta, R, r)
    radial = np.array([np.cos(np.deg2rad(170.0)), np.sin(np.deg2rad(170.0)), 0.0])
    np.testing.assert_allclose(tip.translation, ball.translation + (R + r) * radial, atol=1e-15)
    np.testing.assert_allclose(tip.rotation[:, 2], [0.0, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(tip.rotation[:, 0], -radial, atol=1e-15)
    point, normal = contact_point_and_normal(ball, tip, R, r)
    np.testing.assert_allclose(point, ball.translation + R * radial, atol=1e-15)
    np.testing.assert_allclose(normal, -radial, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(eta=etas, gap=st.floats(-0.003, 0.02))
def test_round_trip_eta_to_poses_to_eta(eta: np.ndarray, gap: float) -> None:
    ball = pin.SE3(pin.utils.rpyToMatrix(0.3, -0.2, 1.0), np.array([0.01, -0.02, 0.1]))
    tip = tip_pose_from_contact(ball, eta, R, r, gap)
    back = contact_coordinates(ball, tip, R, r)
    if abs(abs(eta[3]) - np.pi / 2) > 1e-3:
        np.testing.assert_allclose(wrap_angle(back - eta), 0.0, atol=1e-9)
    assert contact_gap(ball, tip, R, r) == pytest.approx(gap, abs=1e-12)
    np.testing.assert_allclose(closure_residual(ball, tip, eta, R, r, gap), 0.0, atol=1e-12)


def test_closure_residual_measures_the_error() -> None:
    ball = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.1]))
    eta = np.deg2rad([10.0, 30.0, 170.0, -5.0, 20.0])
    tip = tip_pose_from_contact(ball, eta, R, r)
    shifted = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.002])) * ball
    residual = closure_residual(shifted, tip, eta, R, r)
    assert np.linalg.norm(residual[:3]) == pytest.approx(0.002, rel=1e-9)


def test_closure_residual_of_a_stack_is_each_contact_s() -> None:
    rng = np.random.default_rng(3)
    ball = pin.SE3(pin.utils.rpyToMatrix(0.3, -0.2, 1.0), np.array([0.01, -0.02, 0.1]))
    eta = np.array([_random_eta(rng) for _ in range(3)])
    radii, gaps = np.array([0.01, 0.012, 0.009]), np.array([0.0, -0.001, 0.002])
    # Tips off their contacts by a random motion each: the residuals differ per contact.
    tips = [
        pin.exp6(rng.normal(0.0, 0.01, 6)) * tip_pose_from_contact(ball, e, R, t, g)
        for e, t, g in zip(eta, radii, gaps, strict=True)
    ]
    stacked = closure_residual(ball, tips, eta, R, radii, gaps)
    assert stacked.shape == (3, 6)
    for i in range(3):
        single = closure_residual(ball, tips[i], eta[i], R, float(radii[i]), float(gaps[i]))
        np.testing.assert_allclose(stacked[i], single, rtol=0.0, atol=1e-15)
        assert np.linalg.norm(single) > 1e-3
    with pytest.raises(InvalidInputError):
        closure_residual(ball, tips[:2], eta, R, radii, gaps)
    with pytest.raises(InvalidInputError):
        closure_residual(ball, tips[0], eta, R, radii, gaps)


def test_relative_pose_jacobian_and_contact_map_match_finite_differences() -> None:
    rng = np.random.default_rng(2)
    for _ in range(30):
        eta = _random_eta(rng)
        J = relative_pose_jacobian(eta, R, r)
        T = contact_velocity_map(eta, R, r)
        for k in range(5):
            d = np.zeros(5)
            d[k] = H
            g_plus, g_minus = relative_pose(eta + d, R, r), relative_pose(eta - d, R, r)
            np.testing.assert_allclose(
                J[:, k], pin.log6(g_minus.actInv(g_plus)).vector / (2 * H), atol=1e-8
            )
            numeric_T = pin.log6(g_minus.inverse().actInv(g_plus.inverse())).vector / (2 * H)
            np.testing.assert_allclose(T[:, k], numeric_T, atol=1e-8)


def test_contact_rates_match_finite_differences_of_any_relative_motion() -> None:
    rng = np.random.default_rng(4)
    ball = pin.SE3.Identity()
    for _ in range(30):
        eta = _random_eta(rng)
        V = rng.normal(size=6) * np.array([0.05, 0.05, 0.05, 1.0, 1.0, 1.0])
        tip = tip_pose_from_contact(ball, eta, R, r)
        plus = tip * pin.exp6(pin.Motion(V * H))
        minus = tip * pin.exp6(pin.Motion(-V * H))
        numeric = wrap_angle(
            contact_coordinates(ball, plus, R, r) - contact_coordinates(ball, minus, R, r)
        ) / (2 * H)
        np.testing.assert_allclose(contact_rates(eta, V, R, r), numeric, atol=1e-6)


def test_montana_rolling_and_sliding_match_finite_differences() -> None:
    rng = np.random.default_rng(6)
    ball = pin.SE3.Identity()
    for _ in range(30):
        eta = _random_eta(rng)
        slide = rng.normal(size=2) * 0.02
        omega = rng.normal(size=3)
        for v in (np.zeros(2), slide):
            rates = montana_contact_rates(eta, v, omega, R, r)
            # The same motion built independently: the tip's material point at the contact
            # moves with v (in L_f) while the tip turns at ω (in L_f).
            tip = tip_pose_from_contact(ball, eta, R, r)
            # L_f: the tip's Gauss frame at α_f, at the contact point.
            point, _ = contact_point_and_normal(ball, tip, R, r)
            R_world_Lf = tip.rotation @ sphere_gauss_frame(eta[3:5])
            omega_w = R_world_Lf @ omega
            v_contact = R_world_Lf @ np.array([v[0], v[1], 0.0])
            v_centre = v_contact + np.cross(omega_w, tip.translation - point)
            V_world = pin.Motion(v_centre - np.cross(omega_w, tip.translation), omega_w)
            plus = pin.exp6(V_world * H) * tip
            minus = pin.exp6(V_world * -H) * tip
            numeric = wrap_angle(
                contact_coordinates(ball, plus, R, r) - contact_coordinates(ball, minus, R, r)
            ) / (2 * H)
            np.testing.assert_allclose(rates, numeric, atol=1e-6)
            # Rolling keeps the contact: the gap does not change to first order.
            assert abs(contact_gap(ball, plus, R, r) - contact_gap(ball, minus, R, r)) < 1e-12


def test_rolling_along_the_equator_needs_spin_at_the_gear_ratio() -> None:
    # Known answer: rolling a tip at longitude rate φ̇ on the equator turns it about the
    # vertical at (R + r) φ̇ / r relative to the ball, and moves α_f at −R/r φ̇.
    eta = np.deg2rad([0.0, 170.0, 180.0, 0.0, 0.0])
    rates = rolling_contact_rates(eta, np.array([0.0, 1.0]), 0.0, R, r)
    np.testing.assert_allclose(rates, [0.0, 1.0, 0.0, 0.0, -R / r], atol=1e-12)
    V = relative_pose_jacobian(eta, R, r) @ rates
    np.testing.assert_allclose(V[3:], [0.0, 0.0, (R + r) / r], atol=1e-12)
    # Sliding the same way without turning moves only α_o and α_f by the tip's translation.
    tip_turn = montana_contact_rates(eta, np.array([-(R + r), 0.0]), np.zeros(3), R, r)
    np.testing.assert_allclose(tip_turn, [0.0, 1.0, 0.0, 0.0, 1.0], atol=1e-12)


def test_rolling_rates_have_no_slip() -> None:
    rng = np.random.default_rng(8)
    for _ in range(20):
        eta = _random_eta(rng)
        rates = rolling_contact_rates(eta, rng.normal(size=2), rng.normal(), R, r)
        V = relative_pose_jacobian(eta, R, r) @ rates
        # Velocity of the tip's material point at the contact, relative to the object: zero.
        contact_in_tip = r * np.array(
            [np.cos(eta[3]) * np.cos(eta[4]), np.cos(eta[3]) * np.sin(eta[4]), np.sin(eta[3])]
        )
        np.testing.assert_allclose(V[:3] + np.cross(V[3:], contact_in_tip), 0.0, atol=1e-12)


def test_velocity_closure_eq9_is_consistent() -> None:
    rng = np.random.default_rng(9)
    for _ in range(20):
        eta = _random_eta(rng)
        g_po = pin.SE3.Random()
        g_of = relative_pose(eta, R, r)
        V_po = rng.normal(size=6) * 0.1
        eta_rate = rng.normal(size=5)
        V_pf = fingertip_twist(eta, V_po, eta_rate, R, r)
        # Move the object by V_po, the tip by V_pf and η by η̇ for a short time: (8) still holds.
        g_po_next = g_po * pin.exp6(pin.Motion(V_po * H))
        g_pf_next = g_po * g_of * pin.exp6(pin.Motion(V_pf * H))
        residual = closure_residual(g_po_next, g_pf_next, eta + eta_rate * H, R, r)
        assert np.linalg.norm(residual) < 1e-10
        # And eq. (9) itself: V_po = Ad_{g_fo⁻¹} V_pf + T(η) η̇.
        T = contact_velocity_map(eta, R, r)
        np.testing.assert_allclose(
            g_of.inverse().actInv(pin.Motion(V_pf)).vector + T @ eta_rate, V_po, atol=1e-12
        )


def test_bad_inputs_are_rejected() -> None:
    with pytest.raises(InvalidInputError):
        relative_pose(np.array([0.0, 0.0, 0.0, np.nan, 0.0]), R, r)
    with pytest.raises(InvalidInputError):
        relative_pose(np.zeros(4), R, r)
    with pytest.raises(InvalidInputError):
        relative_pose(np.array([np.pi / 2, 0, 0, 0, 0]), R, r)
    with pytest.raises(InvalidInputError):
        relative_pose(np.zeros(5), -R, r)
    with pytest.raises(InvalidInputError):
        contact_coordinates(pin.SE3.Identity(), pin.SE3.Identity(), R, r)
