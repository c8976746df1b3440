"""Surfaces with charts: geometry against finite differences, inverse charts, closest points,
support points, seams (continuity, and paths that cross them)."""

import math

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from cosam_core.contact_kinematics import sphere_coordinates, sphere_gauss_frame, wrap_angle
from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_core.surfaces import (
    Capsule,
    Cylinder,
    CylinderPatch,
    Ellipsoid,
    EllipsoidPatch,
    Plane,
    PlanePatch,
    RoundedBox,
    Sphere,
    SpherePatch,
    StereographicSpherePatch,
    Surface,
    SurfacePatch,
)

H = 1e-6
SURFACES = {
    'sphere': Sphere(0.035),
    'ellipsoid': Ellipsoid([0.05, 0.035, 0.025]),
    'plane': Plane(),
    'cylinder': Cylinder(0.02),
    'capsule': Capsule(0.02, 0.04),
    'rounded box': RoundedBox([0.05, 0.04, 0.03], 0.01),
}
CLOSED = ('sphere', 'ellipsoid', 'capsule', 'rounded box')
PATCHES = [
    (f'{name}: {patch.name}', surface, patch)
    for name, surface in SURFACES.items()
    for patch in surface.patches
]
unit = st.floats(0.0, 1.0)


def chart_box(patch: SurfacePatch, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A box of chart coordinates covering the patch's domain (bounded to ±0.06 m), widened
    by `margin` [chart units] beyond it."""
    if isinstance(patch, (SpherePatch, EllipsoidPatch)):
        lo, hi = np.array([-1.45, -np.pi]), np.array([1.45, np.pi])
    elif isinstance(patch, StereographicSpherePatch):
        radius = 1.0 if len(patch.half_spaces) == 1 else 0.6
        lo, hi = -radius * np.ones(2), radius * np.ones(2)
    elif isinstance(patch, CylinderPatch):
        angles = patch.angle_range or (-np.pi, np.pi)
        lo = np.array([max(patch.height_range[0], -0.06), angles[0]])
        hi = np.array([min(patch.height_range[1], 0.06), angles[1]])
    else:
        lo, hi = np.maximum(patch.lower, -0.06), np.minimum(patch.upper, 0.06)
    return lo - margin, hi + margin


def chart_point(patch: SurfacePatch, w: tuple[float, float], margin: float = 0.0) -> np.ndarray:
    lo, hi = chart_box(patch, margin)
    return lo + np.asarray(w) * (hi - lo)


def domain_samples(patch: SurfacePatch, rng: np.random.Generator, n: int) -> list[np.ndarray]:
    samples = []
    while len(samples) < n:
        alpha = chart_point(patch, rng.uniform(size=2))
        if patch.contains(alpha):
            samples.append(alpha)
    return samples


def surface_samples(surface: Surface, n_per_patch: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    return np.array(
        [
            patch.point(a)
            for patch in surface.patches
            for a in domain_samples(patch, rng, n_per_patch)
        ]
    )


def finite_difference_geometry(patch: SurfacePatch, alpha: np.ndarray):
    """(∂c/∂α (3, 2), [∂E/∂u, ∂E/∂v]) by central differences."""
    steps = H * np.eye(2)
    dc = np.column_stack(
        [(patch.point(alpha + d) - patch.point(alpha - d)) / (2 * H) for d in steps]
    )
    dE = [(patch.frame(alpha + d) - patch.frame(alpha - d)) / (2 * H) for d in steps]
    return dc, dE


def test_sphere_patch_is_todays_chart() -> None:
    rng = np.random.default_rng(1)
    patch = Sphere(0.035).patches[0]
    for _ in range(50):
        alpha = rng.uniform([-1.5, -np.pi], [1.5, np.pi])
        g = patch.geometry(alpha)
        np.testing.assert_array_equal(g.frame, sphere_gauss_frame(alpha))
        np.testing.assert_array_equal(g.point, 0.035 * sphere_gauss_frame(alpha)[:, 2])
        np.testing.assert_array_equal(patch.coordinates(g.point), sphere_coordinates(g.point))


@pytest.mark.parametrize('label,surface,patch', PATCHES, ids=[p[0] for p in PATCHES])
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(w=st.tuples(unit, unit))
def test_chart_geometry_matches_finite_differences(
    label: str, surface: Surface, patch: SurfacePatch, w: tuple[float, float]
) -> None:
    alpha = chart_point(patch, w)
    assume(patch.contains(alpha))
    g = patch.geometry(alpha)
    E = g.frame
    np.testing.assert_allclose(E.T @ E, np.eye(3), atol=1e-14)
    assert np.linalg.det(E) == pytest.approx(1.0, abs=1e-14)
    dc, dE = finite_difference_geometry(patch, alpha)
    # x along c_v, the normal orthogonal to both tangents.
    np.testing.assert_allclose(E[:, 0], dc[:, 1] / np.linalg.norm(dc[:, 1]), atol=1e-8)
    np.testing.assert_allclose(E[:, 2] @ dc, 0.0, atol=1e-8)
    # M = [x y]ᵀ ∂c/∂α.
    np.testing.assert_allclose(g.metric, E[:, 0:2].T @ dc, atol=1e-8)
    M_inv = np.linalg.inv(g.metric)
    # K = [x y]ᵀ ∂n/∂α M⁻¹ (symmetric), T = yᵀ ∂x/∂α M⁻¹.
    dn = np.column_stack([d[:, 2] for d in dE])
    np.testing.assert_allclose(g.curvature, E[:, 0:2].T @ dn @ M_inv, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(g.curvature, g.curvature.T, atol=1e-12)
    dx_y = np.array([E[:, 1] @ d[:, 0] for d in dE])
    np.testing.assert_allclose(g.torsion, dx_y @ M_inv, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize('label,surface,patch', PATCHES, ids=[p[0] for p in PATCHES])
def test_inverse_chart_round_trip_and_outward_normal(
    label: str, surface: Surface, patch: SurfacePatch
) -> None:
    rng = np.random.default_rng(2)
    for alpha in domain_samples(patch, rng, 20):
        g = patch.geometry(alpha)
        np.testing.assert_allclose(patch.coordinates(g.point), patch.wrap(alpha), atol=1e-12)
        # Off the surface along the normal (inside: less than the least radius of curvature).
        kappa = float(np.abs(np.linalg.eigvalsh(g.curvature)).max())
        depth = 0.5 / kappa if kappa > 0.0 else 0.01
        for d in (-depth, 0.01):
            np.testing.assert_allclose(
                patch.coordinates(g.point + d * g.frame[:, 2]), patch.wrap(alpha), atol=1e-9
            )
        # The normal points out: the signed distance grows along it.
        for d in (-1e-4, 1e-4):
            assert surface.signed_distance(g.point + d * g.frame[:, 2]) == pytest.approx(
                d, abs=1e-12
            )


def test_ellipsoid_chart_is_not_orthogonal_and_reduces_to_the_sphere() -> None:
    patch = Ellipsoid([0.05, 0.035, 0.025]).patches[0]
    alpha = np.array([0.4, 0.7])
    dc, _ = finite_difference_geometry(patch, alpha)
    assert abs(dc[:, 0] @ dc[:, 1]) > 1e-4
    assert abs(patch.metric(alpha)[0, 0]) > 1e-3
    round_patch, sphere = Ellipsoid([0.03, 0.03, 0.03]).patches[0], Sphere(0.03).patches[0]
    rng = np.random.default_rng(3)
    for _ in range(30):
        alpha = rng.uniform([-1.5, -np.pi], [1.5, np.pi])
        for a, b in zip(round_patch.geometry(alpha), sphere.geometry(alpha), strict=True):
            np.testing.assert_allclose(a, b, atol=1e-14)


@pytest.mark.parametrize('name', SURFACES)
def test_closest_point_is_on_the_surface_along_the_normal_and_nearest(name: str) -> None:
    surface = SURFACES[name]
    samples = surface_samples(surface, 4000 if name != 'rounded box' else 400)
    rng = np.random.default_rng(4)
    for _ in range(40):
        p = rng.uniform(-0.08, 0.08, 3)
        if name in ('cylinder', 'plane'):
            p[2] *= 0.5
        result = surface.closest_point(p)
        patch = surface.patches[result.patch]
        assert patch.contains(result.alpha, 1e-12)
        np.testing.assert_allclose(patch.point(result.alpha), result.point, atol=1e-12)
        np.testing.assert_allclose(patch.normal(result.alpha), result.normal, atol=1e-12)
        np.testing.assert_allclose(result.point + result.distance * result.normal, p, atol=1e-12)
        assert surface.signed_distance(p) == result.distance
        # No surface sample is nearer.
        if name in CLOSED:
            nearest = np.linalg.norm(samples - p, axis=1).min()
            assert abs(result.distance) <= nearest + 1e-12


def test_the_nearest_point_of_a_spheroid_to_a_point_on_its_axis_is_on_a_circle() -> None:
    """A point inside the egg (30, 30, 42 mm) on its z axis: the nearest points are a circle
    round the axis (z = a₃² p_z / (a₃² − a₁²)), not the pole 41 mm away (the two equal axes'
    zero components are one family); about where a point a hair off the axis has its nearest
    point (that root is ill-conditioned: within 1 µm)."""
    a1, a3, p_z = 0.03, 0.042, 0.001
    egg = Ellipsoid([a1, a1, a3])
    on_axis = egg.closest_point(np.array([0.0, 0.0, p_z]))
    z = a3**2 * p_z / (a3**2 - a1**2)
    ring = np.array([a1 * math.sqrt(1.0 - (z / a3) ** 2), 0.0, z])
    np.testing.assert_allclose(on_axis.point, ring, atol=1e-12)
    assert on_axis.distance == pytest.approx(-np.linalg.norm(ring - [0.0, 0.0, p_z]), abs=1e-12)
    off_axis = egg.closest_point(np.array([1e-12, 0.0, p_z]))
    np.testing.assert_allclose(on_axis.point, off_axis.point, atol=1e-6)


def test_signed_distance_is_negative_inside() -> None:
    rng = np.random.default_rng(5)
    inside = {
        'sphere': lambda p: np.linalg.norm(p) < 0.035,
        'ellipsoid': lambda p: ((p / [0.05, 0.035, 0.025]) ** 2).sum() < 1.0,
        'capsule': lambda p: math.hypot(p[0], p[1], abs(p[2]) - min(abs(p[2]), 0.04)) < 0.02,
        'rounded box': lambda p: (
            np.linalg.norm(p - np.clip(p, -np.array([0.04, 0.03, 0.02]), [0.04, 0.03, 0.02]))
            < 0.01
        ),
    }
    for name, is_inside in inside.items():
        for _ in range(200):
            p = rng.uniform(-0.06, 0.06, 3)
            assert (SURFACES[name].signed_distance(p) < 0.0) == is_inside(p), (name, p)


@pytest.mark.parametrize('name', CLOSED)
def test_support_point_is_farthest_along_the_direction(name: str) -> None:
    surface = SURFACES[name]
    samples = surface_samples(surface, 1000 if name != 'rounded box' else 100)
    rng = np.random.default_rng(6)
    for _ in range(30):
        d = rng.normal(size=3)
        s = surface.support(d)
        assert abs(surface.signed_distance(s)) < 1e-12
        assert s @ d >= (samples @ d).max() - 1e-12
        np.testing.assert_allclose(
            surface.closest_point(s + 1e-3 * d).normal, d / np.linalg.norm(d), atol=1e-9
        )


@pytest.mark.parametrize('name', ('capsule', 'rounded box'))
def test_seams_are_c1_and_a_contact_beyond_one_continues_on_the_neighbour(name: str) -> None:
    surface = SURFACES[name]
    rng = np.random.default_rng(7)
    checked = 0
    for i, patch in enumerate(surface.patches):
        for _ in range(40):
            far = chart_point(patch, rng.uniform(size=2), margin=0.3)
            if patch.contains(far):
                continue
            seam = patch.clamp(far)
            direction = (far - seam) / np.linalg.norm(far - seam)
            for eps in (1e-8, 1e-5):
                alpha = seam + eps * direction
                old = patch.geometry(alpha)
                crossing = surface.continue_contact(i, alpha)
                assert crossing.patch != i
                new = surface.patches[crossing.patch].geometry(crossing.alpha)
                assert surface.patches[crossing.patch].contains(crossing.alpha)
                overshoot = np.linalg.norm(patch.metric(seam) @ (alpha - seam))
                # Same point to second order, same normal and turned frame to first order.
                assert np.linalg.norm(new.point - old.point) <= 2 * overshoot**2 / 0.01 + 1e-12
                assert np.linalg.norm(new.frame[:, 2] - old.frame[:, 2]) <= (
                    2 * overshoot / 0.01 + 1e-9
                )
                c, s = math.cos(crossing.frame_turn), math.sin(crossing.frame_turn)
                turned_x = c * old.frame[:, 0] + s * old.frame[:, 1]
                assert np.linalg.norm(new.frame[:, 0] - turned_x) <= 2 * overshoot / 0.01 + 1e-9
                checked += 1
    assert checked > 10 * len(surface.patches)


def walk_plane_section(
    surface: Surface,
    patch: int,
    alpha: np.ndarray,
    plane_normal: np.ndarray,
    step: float,
    n_steps: int,
) -> tuple[list[int], np.ndarray]:
    """Follow the section of the surface by a plane (normal m) in steps of `step` [m]:
    direction n × m, midpoint steps in chart coordinates, seams crossed by continue_contact."""

    def rate(p: SurfacePatch, a: np.ndarray) -> np.ndarray:
        g = p.geometry(a)
        t = np.cross(g.frame[:, 2], plane_normal)
        return np.linalg.solve(g.metric, g.frame[:, 0:2].T @ (t / np.linalg.norm(t)))

    visited, points = [patch], [surface.patches[patch].point(alpha)]
    for _ in range(n_steps):
        p = surface.patches[patch]
        half = alpha + 0.5 * step * rate(p, alpha)
        crossing = surface.continue_contact(patch, alpha + step * rate(p, half))
        patch, alpha = crossing.patch, crossing.alpha
        if patch != visited[-1]:
            visited.append(patch)
        points.append(surface.patches[patch].point(alpha))
    return visited, np.array(points)


def test_capsule_meridian_crosses_both_seams_and_the_pole() -> None:
    capsule = SURFACES['capsule']
    rho, h, phi, step = 0.02, 0.04, 0.3, 1e-4
    east = np.array([-math.sin(phi), math.cos(phi), 0.0])
    radial = np.array([math.cos(phi), math.sin(phi), 0.0])
    length = h + math.pi * rho + 0.03
    visited, points = walk_plane_section(
        capsule, Capsule.SIDE, np.array([0.0, phi]), east, step, round(length / step)
    )
    assert visited == [Capsule.SIDE, Capsule.TOP, Capsule.SIDE]
    # No jump: a step across a seam errs by O(step² κ) only (first-order continuation).
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    np.testing.assert_allclose(steps, step, atol=step**2 / rho)
    np.testing.assert_allclose(points @ east, 0.0, atol=1e-9)
    # Up the side, over the end, and down the far side.
    down = (len(points) - 1) * step - h - math.pi * rho
    # Each seam crossing errs by O(step² κ).
    np.testing.assert_allclose(
        points[-1], -rho * radial + [0.0, 0.0, h - down], atol=2 * step**2 / rho
    )


def test_rounded_box_section_goes_round_faces_edges_and_corners() -> None:
    box = SURFACES['rounded box']
    b, rho, step = np.array([0.04, 0.03, 0.02]), 0.01, 1e-4
    # Round the box at z = 0.005: four faces and four edges, back to the start.
    perimeter = 4 * (b[0] + b[1]) + 2 * math.pi * rho
    start = box.patch_index({0: 1})
    visited, points = walk_plane_section(
        box,
        start,
        np.array([0.005, 0.0]),
        np.array([0.0, 0.0, -1.0]),
        step,
        round(perimeter / step),
    )
    names = [box.patches[i].name for i in visited]
    assert names == [
        'face +x',
        'edge +x+y',
        'face +y',
        'edge -x+y',
        'face -x',
        'edge -x-y',
        'face -y',
        'edge +x-y',
        'face +x',
    ]
    np.testing.assert_allclose(points[:, 2], 0.005, atol=1e-12)
    n_steps = len(points) - 1
    np.testing.assert_allclose(
        points[-1], points[0] + [0.0, n_steps * step - perimeter, 0.0], atol=1e-9
    )
    # The section by the plane through e_z and the corners' centres ±b: a rectangle of
    # 2|b_xy| × 2 b_z rounded by ρ, through edges, four corners and two faces.
    m = np.array([0.6, -0.8, 0.0])
    perimeter = 4 * (math.hypot(b[0], b[1]) + b[2]) + 2 * math.pi * rho
    on_edge = box.closest_point(np.array([0.08, 0.06, 0.0]))
    visited, points = walk_plane_section(
        box, on_edge.patch, on_edge.alpha, m, step, round(perimeter / step)
    )
    names = [box.patches[i].name for i in visited]
    assert names == [
        'edge +x+y',
        'corner +x+y-z',
        'face -z',
        'corner -x-y-z',
        'edge -x-y',
        'corner -x-y+z',
        'face +z',
        'corner +x+y+z',
        'edge +x+y',
    ]
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    np.testing.assert_allclose(steps, step, atol=step**2 / rho)
    np.testing.assert_allclose(points @ m, 0.0, atol=step**2 / rho)
    assert max(abs(box.signed_distance(p)) for p in points) < 1e-12
    n_steps = len(points) - 1
    np.testing.assert_allclose(
        points[-1], points[0] + [0.0, 0.0, perimeter - n_steps * step], atol=8 * step**2 / rho
    )


def test_a_chart_without_a_neighbour_is_an_error() -> None:
    sphere = SURFACES['sphere']
    with pytest.raises(KinematicsError):
        sphere.continue_contact(0, np.array([np.pi / 2, 0.0]))
    crossing = sphere.continue_contact(0, np.array([0.3, 3 * np.pi]))
    assert crossing.patch == 0 and crossing.frame_turn == 0.0
    np.testing.assert_allclose(crossing.alpha, [0.3, float(wrap_angle(3 * np.pi))])


def test_bad_inputs_are_rejected() -> None:
    with pytest.raises(InvalidInputError):
        Sphere(-0.01)
    with pytest.raises(InvalidInputError):
        RoundedBox([0.05, 0.04, 0.03], 0.03)
    with pytest.raises(InvalidInputError):
        Ellipsoid([0.05, 0.0, 0.03])
    with pytest.raises(InvalidInputError):
        PlanePatch(rotation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(InvalidInputError):
        SURFACES['sphere'].patches[0].geometry(np.array([np.pi / 2, 0.0]))
    with pytest.raises(InvalidInputError):
        SURFACES['ellipsoid'].patches[0].geometry(np.array([np.nan, 0.0]))
    with pytest.raises(InvalidInputError):
        SURFACES['capsule'].patches[0].geometry(np.zeros(3))
    with pytest.raises(InvalidInputError):
        SURFACES['sphere'].closest_point(np.zeros(3))
    with pytest.raises(InvalidInputError):
        SURFACES['plane'].support(np.array([0.0, 0.0, 1.0]))
    with pytest.raises(InvalidInputError):
        SURFACES['capsule'].continue_contact(3, np.zeros(2))
    with pytest.raises(InvalidInputError):
        SURFACES['rounded box'].patch_index({0: 1, 3: 1})
