"""Contact models: wrench bases, force dimensions, exact friction margins eq. (3)."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from cosam_core.contact_models import (
    ContactModel,
    cone_margin,
    friction_margin,
    in_friction_set,
)
from cosam_core.exceptions import InvalidInputError


def test_dimensions_and_bases():
    assert [model.force_dimension for model in ContactModel] == [1, 3, 4]
    np.testing.assert_array_equal(ContactModel.FRICTIONLESS.wrench_basis[:, 0], [0, 0, 1, 0, 0, 0])
    np.testing.assert_array_equal(ContactModel.PCWF.wrench_basis[:3], np.eye(3))
    np.testing.assert_array_equal(ContactModel.PCWF.wrench_basis[3:], np.zeros((3, 3)))
    soft = ContactModel.SOFT_FINGER.wrench_basis
    assert soft.shape == (6, 4)
    np.testing.assert_array_equal(soft[:3, :3], np.eye(3))
    np.testing.assert_array_equal(soft[:, 3], [0, 0, 0, 0, 0, 1])  # torque about the normal
    for model in ContactModel:
        assert np.linalg.matrix_rank(model.wrench_basis) == model.force_dimension


def test_basis_is_a_copy():
    basis = ContactModel.PCWF.wrench_basis
    basis[0, 0] = 7.0
    assert ContactModel.PCWF.wrench_basis[0, 0] == 1.0


def test_names():
    assert ContactModel.from_name('PCWF') is ContactModel.PCWF
    assert ContactModel.from_name(' soft_finger ') is ContactModel.SOFT_FINGER
    with pytest.raises(InvalidInputError, match='unknown contact model'):
        ContactModel.from_name('sticky')
    with pytest.raises(InvalidInputError):
        ContactModel.from_name(3)


def test_cone_margin_known_values():
    mu = 0.5
    # On the axis: distance to the surface is f_n sin(atan mu) = f_n mu / sqrt(1 + mu²).
    assert cone_margin([0, 0, 2.0], mu) == pytest.approx(2 * mu / math.sqrt(1 + mu**2))
    assert cone_margin([0.5, 0, 1.0], mu) == pytest.approx(0.0, abs=1e-15)  # on the surface
    # Outside, beyond the surface: distance to the surface line.
    assert cone_margin([1.0, 0, 1.0], mu) == pytest.approx(-(1.0 - mu) / math.sqrt(1 + mu**2))
    # In the polar cone: distance to the apex.
    assert cone_margin([0.0, 0.0, -3.0], mu) == pytest.approx(-3.0)
    assert cone_margin([0.3, -0.4, -1.0], mu) == pytest.approx(-math.hypot(0.5, 1.0))


def _distance_to_cone_boundary(point, mu, samples=4000):
    """Brute force: smallest distance to points sampled on the cone surface (and apex)."""
    rng = np.random.default_rng(0)
    heights = np.concatenate([[0.0], rng.uniform(0, 3 * np.linalg.norm(point) + 1, samples)])
    angles = rng.uniform(0, 2 * np.pi, heights.size)
    surface = np.column_stack(
        [mu * heights * np.cos(angles), mu * heights * np.sin(angles), heights]
    )
    return np.min(np.linalg.norm(surface - point, axis=1))


@settings(max_examples=40, deadline=None)
@given(
    st.floats(-2, 2),
    st.floats(-2, 2),
    st.floats(-2, 2),
    st.floats(0.1, 1.5),
)
def test_cone_margin_is_the_signed_distance(x1, x2, x3, mu):
    point = np.array([x1, x2, x3])
    margin = cone_margin(point, mu)
    inside = math.hypot(x1, x2) <= mu * x3
    assert (margin >= 0) == inside or abs(margin) < 1e-12
    # The brute-force distance over sampled surface points is an upper bound, and close.
    brute = _distance_to_cone_boundary(point, mu)
    assert abs(margin) <= brute + 1e-9
    assert abs(margin) >= brute - 0.05 * (np.linalg.norm(point) + 1)


def test_friction_margin_per_model():
    assert friction_margin(ContactModel.FRICTIONLESS, [2.0], 0.0) == 2.0
    assert friction_margin(ContactModel.FRICTIONLESS, [-1.0], 0.0) == -1.0
    soft = ContactModel.SOFT_FINGER
    # Torsion far from its limit: the cone margin decides.
    assert friction_margin(soft, [0, 0, 1.0, 0.0], 0.5, 0.01) == pytest.approx(
        min(cone_margin([0, 0, 1.0], 0.5), 1.0 / math.sqrt(2))
    )
    # Torsion at its limit |tau| = gamma f_n: margin 0.
    assert friction_margin(soft, [0, 0, 1.0, 0.01], 0.5, 0.01) == pytest.approx(0.0, abs=1e-15)
    assert friction_margin(soft, [0, 0, 1.0, 0.02], 0.5, 0.01) < 0.0
    with pytest.raises(InvalidInputError, match='shape'):
        friction_margin(ContactModel.PCWF, [1.0, 2.0], 0.5)


def test_membership_tolerance():
    mu = 0.5
    on_surface = np.array([mu * math.cos(0.3), mu * math.sin(0.3), 1.0])
    assert in_friction_set(ContactModel.PCWF, on_surface, mu)
    assert in_friction_set(ContactModel.PCWF, on_surface * [1 + 1e-12, 1 + 1e-12, 1], mu)
    assert not in_friction_set(ContactModel.PCWF, on_surface * [1 + 1e-6, 1 + 1e-6, 1], mu)
