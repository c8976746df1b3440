"""The hand's tips on the object's surface, all fingers at once (cosam_core.tip_contacts): the
ball's closed forms equal the general surface kinematics; any shape's contacts are recovered
from the tip poses, warm-started and across seams; eq. (9) moves the tips with the object."""

import numpy as np
import pinocchio as pin
import pytest

from cosam_core import surface_kinematics as sk
from cosam_core.contact_kinematics import wrap_angle
from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_core.surfaces import Capsule, Ellipsoid, Sphere
from cosam_core.tip_contacts import (
    TipContacts,
    closed_form,
    fingertip_twists,
    measure_tip_contacts,
    rolling_rates,
    tip_surface,
)
import models

R = models.MODEL.object.radius
RADII = np.array([0.01, 0.011, 0.012])  # [m], one per tip
SHAPES = {
    name: models.MODEL.with_overrides({'object': values}).object
    for name, (values, _, _) in models.SHAPE_GRASPS.items()
}
T_WORLD_OBJECT = pin.SE3(pin.rpy.rpyToMatrix(0.1, -0.2, 0.3), np.array([0.01, -0.02, 0.09]))


def tips_at(surface, eta, patches, gaps) -> tuple[np.ndarray, np.ndarray]:
    """(R_world_tips (k, 3, 3), p_world_tips (k, 3)) of tips that make the contacts η on
    surface's patches with the gaps [m] (closure (8))."""
    poses = [
        sk.tip_pose_from_contact(
            T_WORLD_OBJECT, e, surface.patches[p], tip_surface(r).patches[0], g
        )
        for e, p, r, g in zip(eta, patches, RADII, gaps, strict=True)
    ]
    return np.array([T.rotation for T in poses]), np.array([T.translation for T in poses])


def assert_same_contacts(actual: np.ndarray, expected: np.ndarray, atol: float) -> None:
    """η (k, 5) equal within atol, ψ modulo 2π."""
    difference = np.asarray(actual) - expected
    difference[:, 2] = wrap_angle(difference[:, 2])
    np.testing.assert_allclose(difference, 0.0, atol=atol)


def random_eta(rng: np.random.Generator) -> np.ndarray:
    return rng.uniform(
        [-1.2, -np.pi, -np.pi, -1.2, -np.pi], [1.2, np.pi, np.pi, 1.2, np.pi], (3, 5)
    )


def test_the_balls_closed_forms_are_the_general_kinematics() -> None:
    """On the ball every result equals surface_kinematics contact by contact (1e-12)."""
    rng = np.random.default_rng(3)
    ball = Sphere(R)
    assert closed_form(ball) and not closed_form(Sphere(R, [0.0, 0.0, 1e-3]))
    for _ in range(10):
        eta, gaps = random_eta(rng), rng.uniform(-1e-3, 1e-3, 3)
        rotations, positions = tips_at(ball, eta, (0, 0, 0), gaps)
        contacts, points, normals = measure_tip_contacts(
            T_WORLD_OBJECT, rotations, positions, ball, RADII
        )
        assert contacts.closed_form and contacts.object_patches == (0, 0, 0)
        V_po, eta_rates = rng.normal(size=6) * 0.1, rng.normal(size=(3, 5))
        alpha_rates = rng.normal(size=(3, 2))
        twists = fingertip_twists(contacts, V_po, eta_rates)
        rolling = rolling_rates(contacts, alpha_rates, 0.3)
        for i in range(3):
            T_world_tip = pin.SE3(rotations[i], positions[i])
            general = sk.contact_coordinates(
                T_WORLD_OBJECT, T_world_tip, ball, tip_surface(RADII[i])
            )
            np.testing.assert_allclose(contacts.eta[i], general.eta, atol=1e-12)
            np.testing.assert_allclose(contacts.eta[i], eta[i], atol=1e-12)
            assert contacts.gaps[i] == pytest.approx(gaps[i], abs=1e-12)
            point, normal = sk.contact_point_and_normal(
                T_WORLD_OBJECT, eta[i], ball.patches[0], gaps[i]
            )
            np.testing.assert_allclose(points[i], point, atol=1e-12)
            np.testing.assert_allclose(normals[i], normal, atol=1e-12)
            patches = contacts.patches(i)
            np.testing.assert_allclose(
                twists[i],
                sk.fingertip_twist(eta[i], V_po, eta_rates[i], *patches, gaps[i]),
                rtol=1e-10,
                atol=1e-12,
            )
            np.testing.assert_allclose(
                rolling[i],
                sk.rolling_contact_rates(eta[i], alpha_rates[i], 0.3, *patches),
                rtol=1e-10,
                atol=1e-12,
            )


@pytest.mark.parametrize('name', sorted(SHAPES))
def test_any_shapes_contacts_are_recovered_from_the_tip_poses(name: str) -> None:
    """The initial grasp of each shape (η in its own chart, its patches) with gaps: η, the
    patches and the gaps are recovered from the default start and from a warm start; the
    points lie midway along the normal, which points into the object."""
    obj = SHAPES[name]
    surface = obj.surface()
    _, eta, patches = models.SHAPE_GRASPS[name]
    gaps = np.array([-1e-4, 0.0, 2e-4])
    rotations, positions = tips_at(surface, eta, patches, gaps)
    cold, points, normals = measure_tip_contacts(
        T_WORLD_OBJECT, rotations, positions, surface, RADII
    )
    assert not cold.closed_form and cold.object_patches == tuple(patches)
    assert_same_contacts(cold.eta, eta, 1e-10)
    np.testing.assert_allclose(cold.gaps, gaps, atol=1e-12)
    for i in range(3):
        g = surface.patches[patches[i]].geometry(eta[i, 0:2])
        np.testing.assert_allclose(
            points[i], T_WORLD_OBJECT.act(g.point + 0.5 * gaps[i] * g.frame[:, 2]), atol=1e-12
        )
        np.testing.assert_allclose(
            normals[i], -(T_WORLD_OBJECT.rotation @ g.frame[:, 2]), atol=1e-12
        )
    # Warm-started from a nearby contact (the last sample's): the same contacts.
    moved = cold.eta + 1e-3
    near = TipContacts.checked(surface, RADII, moved, patches, gaps)
    warm, _, _ = measure_tip_contacts(T_WORLD_OBJECT, rotations, positions, surface, RADII, near)
    assert_same_contacts(warm.eta, eta, 1e-10)
    assert warm.object_patches == tuple(patches)


def test_a_tip_followed_over_a_seam_changes_patch() -> None:
    """A tip moved up a capsule's side over its seam onto the top cap, 0.1 mm off the surface,
    warm-started sample by sample: the patch changes from the side (0) to the top cap (1),
    the gap is kept."""
    rho, h, r, gap = 0.025, 0.03, 0.01, 1e-4
    capsule = Capsule(rho, h)
    radial = np.array([np.cos(0.3), np.sin(0.3), 0.0])
    contacts, seen = None, []
    for s in np.linspace(-0.005, 0.005, 11):  # arc length from the seam [m]
        if s <= 0.0:
            point, normal = rho * radial + [0.0, 0.0, h + s], radial
        else:
            theta = s / rho
            normal = np.cos(theta) * radial + [0.0, 0.0, np.sin(theta)]
            point = [0.0, 0.0, h] + rho * normal
        centre = T_WORLD_OBJECT.act(point + (r + gap) * normal)
        contacts, _, _ = measure_tip_contacts(
            T_WORLD_OBJECT, np.eye(3)[None], centre[None], capsule, [r], contacts
        )
        seen.append(contacts.object_patches[0])
        assert contacts.gaps[0] == pytest.approx(gap, abs=1e-12)
    assert seen[0] == 0 and seen[-1] == 1


def test_eq_9_moves_the_tips_with_the_object_on_an_egg() -> None:
    """With η̇ = 0 the tips' twists from eq. (9) are the object's rigid motion: the tip frames
    moved by V_pf dt are the tip frames carried along by the object moved by V_po dt."""
    egg = Ellipsoid([0.03, 0.03, 0.042])
    _, eta, patches = models.SHAPE_GRASPS['egg']
    rotations, positions = tips_at(egg, eta, patches, np.zeros(3))
    contacts, _, _ = measure_tip_contacts(T_WORLD_OBJECT, rotations, positions, egg, RADII)
    V_po = np.array([0.01, -0.02, 0.03, 0.2, -0.1, 0.3])
    twists = fingertip_twists(contacts, V_po, np.zeros((3, 5)))
    dt = 1e-3
    moved_object = T_WORLD_OBJECT * pin.exp6(V_po * dt)
    for i in range(3):
        T_world_tip = pin.SE3(rotations[i], positions[i])
        carried = moved_object * T_WORLD_OBJECT.actInv(T_world_tip)
        moved_tip = T_world_tip * pin.exp6(twists[i] * dt)
        assert np.linalg.norm(pin.log6(carried.actInv(moved_tip)).vector) < 1e-12
    # Rolling at α̇_o keeps the tip's contact point still relative to the object (no slip).
    alpha_rates = np.array([[0.0, 0.1], [0.05, -0.1], [0.0, 0.2]])
    rolling = rolling_rates(contacts, alpha_rates)
    for i in range(3):
        J = sk.relative_pose_jacobian(contacts.eta[i], *contacts.patches(i))
        V = J @ rolling[i]
        contact_in_tip = RADII[i] * tip_surface(RADII[i]).patches[0].normal(contacts.eta[i, 3:5])
        np.testing.assert_allclose(V[:3] + np.cross(V[3:], contact_in_tip), 0.0, atol=1e-12)


def test_bad_contacts_are_refused_in_one_line() -> None:
    eta = models.SECTION5_INITIAL_ETA
    with pytest.raises(InvalidInputError, match='must be a Surface'):
        TipContacts.checked(R, RADII, eta)
    with pytest.raises(InvalidInputError, match='object_patches must be 3 indices below 1'):
        TipContacts.checked(Sphere(R), RADII, eta, (0, 1, 0))
    with pytest.raises(InvalidInputError, match='η must be'):
        TipContacts.checked(Sphere(R), RADII, eta[:, 0:4])
    with pytest.raises(InvalidInputError, match='tip_radii'):
        TipContacts.checked(Sphere(R), -0.01, eta)
    contacts = TipContacts.checked(SHAPES['egg'].surface(), RADII, eta)
    with pytest.raises(InvalidInputError, match='eta_rates must be'):
        fingertip_twists(contacts, np.zeros(6), np.zeros((2, 5)))
    with pytest.raises(InvalidInputError, match='alpha_o_rate must be'):
        rolling_rates(contacts, np.zeros(3))


def test_the_default_start_that_fails_falls_back_to_the_last_contact(monkeypatch) -> None:
    """Each tip's contact is found from the object's point nearest the tip's centre, which for
    a spherical tip is the contact (Newton's method takes no step); when that fails
    (KinematicsError), from the last contact."""
    egg = SHAPES['egg'].surface()
    _, eta, patches = models.SHAPE_GRASPS['egg']
    rotations, positions = tips_at(egg, eta, patches, np.zeros(3))
    solve, starts, steps = sk.contact_coordinates, [], []

    def counted(*args, **kwargs):
        contact = solve(*args, **kwargs)
        steps.append(contact.iterations)
        return contact

    monkeypatch.setattr(sk, 'contact_coordinates', counted)
    measure_tip_contacts(T_WORLD_OBJECT, rotations, positions, egg, RADII)
    assert steps == [0, 0, 0]

    def failing_when_cold(*args, **kwargs):
        warm = len(args) > 4 and args[4] is not None
        starts.append(warm)
        if not warm:
            raise KinematicsError('did not converge', args[1])
        return solve(*args, **kwargs)

    monkeypatch.setattr(sk, 'contact_coordinates', failing_when_cold)
    last = TipContacts.checked(egg, RADII, eta, patches)
    contacts, _, _ = measure_tip_contacts(T_WORLD_OBJECT, rotations, positions, egg, RADII, last)
    assert starts == [False, True] * 3
    assert_same_contacts(contacts.eta, eta, 1e-10)
