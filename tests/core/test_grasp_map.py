"""The grasp map eq. (1) against Pinocchio and textbook grasps; contact frames."""

import math

import numpy as np
import pinocchio as pin
import pytest

from cosam_core.contact_models import ContactModel
from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_map import contact_frame, contact_frames, grasp_map, wrench_transform


def test_wrench_transform_matches_pinocchio():
    rng = np.random.default_rng(1)
    for _ in range(20):
        placement = pin.SE3.Random()
        wrench = rng.normal(size=6)
        expected = placement.act(pin.Force(wrench[:3], wrench[3:])).vector
        np.testing.assert_allclose(
            wrench_transform(placement.rotation, placement.translation) @ wrench,
            expected,
            atol=1e-12,
        )


def test_textbook_two_finger_grasp():
    # Murray, Li & Sastry Example 5.2 style: two PCWF contacts on opposite sides of a box of
    # half-width r along x, normals pointing in.
    r = 0.04
    points = np.array([[-r, 0, 0], [r, 0, 0]])
    p_oc, R_oc = contact_frames(points, -np.sign(points[:, :1]) * np.array([[1, 0, 0]]))
    G = grasp_map(p_oc, R_oc, [ContactModel.PCWF] * 2)
    assert G.shape == (6, 6)
    # Pushing along both normals: no net wrench (an internal force).
    x = np.array([0, 0, 1.0, 0, 0, 1.0])
    np.testing.assert_allclose(G @ x, 0.0, atol=1e-15)
    # Each column is a unit force at the contact point: torque = p × f.
    for i in range(2):
        for j in range(3):
            column = G[:, 3 * i + j]
            np.testing.assert_allclose(column[3:], np.cross(points[i], column[:3]), atol=1e-15)
    assert np.linalg.matrix_rank(G) == 5  # no torque about the line joining the contacts


def test_three_finger_ball_holds_gravity():
    radius = 0.05
    azimuth = np.radians([90, 210, 330])
    direction = np.column_stack([np.cos(azimuth), np.sin(azimuth), np.zeros(3)])
    p_oc, R_oc = contact_frames(radius * direction, -direction)
    G = grasp_map(p_oc, R_oc, ['pcwf'] * 3)
    assert np.linalg.matrix_rank(G) == 6
    # Vertical tangential forces of m g / 3 each, equal normal squeeze: pure lift.
    x = []
    for R in R_oc:
        tangential_up = R.T @ np.array([0, 0, 1.0])  # e_z in the contact frame
        assert tangential_up[2] == pytest.approx(0.0, abs=1e-15)
        x.append(tangential_up + np.array([0, 0, 2.0]))
    np.testing.assert_allclose(G @ np.concatenate(x), [0, 0, 3.0, 0, 0, 0], atol=1e-14)


def test_models_select_columns():
    p_oc, R_oc = contact_frames(np.array([[0.05, 0, 0], [-0.05, 0, 0]]), [[-1, 0, 0], [1, 0, 0]])
    G = grasp_map(p_oc, R_oc, [ContactModel.FRICTIONLESS, ContactModel.SOFT_FINGER])
    assert G.shape == (6, 5)
    np.testing.assert_allclose(G[:, 0], [-1, 0, 0, 0, 0, 0], atol=1e-15)  # pushes along -x
    np.testing.assert_allclose(G[:, 4], [0, 0, 0, 1, 0, 0], atol=1e-15)  # torque about +x


def test_contact_frame_convention():
    rng = np.random.default_rng(2)
    for normal in [*rng.normal(size=(50, 3)), [0, 0, 1.0], [0, 0, -2.0], [1e-3, 0, 1]]:
        p, R = contact_frame(np.array([1.0, 2.0, 3.0]), normal)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R[:, 2], np.asarray(normal) / np.linalg.norm(normal))
        np.testing.assert_array_equal(p, [1.0, 2.0, 3.0])
    # Deterministic: same input, same frame; the equator tangent x is horizontal.
    _, R = contact_frame(np.zeros(3), [-1.0, 0.0, 0.0])
    assert R[2, 0] == pytest.approx(0.0)
    np.testing.assert_array_equal(R, contact_frame(np.zeros(3), [-1.0, 0.0, 0.0])[1])


@pytest.mark.parametrize(
    'args',
    [
        (np.zeros((2, 3)), np.tile(np.eye(3), (3, 1, 1)), ['pcwf'] * 3),
        (np.full((1, 3), math.nan), np.eye(3)[None], ['pcwf']),
        (np.zeros((1, 3)), 2 * np.eye(3)[None], ['pcwf']),
        (np.zeros((1, 3)), np.diag([1.0, 1.0, -1.0])[None], ['pcwf']),
        (np.zeros((0, 3)), np.zeros((0, 3, 3)), []),
        (np.zeros((1, 3)), np.eye(3)[None], ['glue']),
    ],
)
def test_bad_input(args):
    with pytest.raises(InvalidInputError):
        grasp_map(*args)


def test_bad_frames():
    with pytest.raises(InvalidInputError, match='non-zero'):
        contact_frame(np.zeros(3), np.zeros(3))
    with pytest.raises(InvalidInputError):
        contact_frame(np.zeros(3), [math.nan, 0, 1])
    with pytest.raises(InvalidInputError):
        contact_frames(np.zeros((2, 3)), np.zeros((3, 3)))
