"""Grasp quality: triangle area and its gradient, optimum, σ_min(G), force closure."""

import numpy as np
import pytest

from cosam_core.contact_models import ContactModel
from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_map import contact_frame, grasp_map
from cosam_core.grasp_quality import (
    is_force_closure,
    optimal_triangle_area,
    smallest_singular_value,
    triangle_area,
    triangle_area_gradient,
)


def ball_points(longitudes_deg, radius=0.035, latitude_deg=0.0):
    lat = np.deg2rad(latitude_deg)
    return np.array(
        [
            radius * np.array([np.cos(lat) * np.cos(v), np.cos(lat) * np.sin(v), np.sin(lat)])
            for v in np.deg2rad(longitudes_deg)
        ]
    )


def test_area_of_known_triangles():
    assert triangle_area(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]])) == pytest.approx(0.5)
    R = 0.035
    assert triangle_area(ball_points([0, 120, 240], R)) == pytest.approx(
        optimal_triangle_area(R), rel=1e-12
    )
    assert optimal_triangle_area(R) == pytest.approx(3 * np.sqrt(3) / 4 * R**2)


def test_equilateral_is_the_largest_on_the_ball():
    rng = np.random.default_rng(0)
    R = 0.035
    for _ in range(200):
        lon = rng.uniform(-180, 180, 3)
        lat = rng.uniform(-60, 60)
        assert triangle_area(ball_points(lon, R, lat)) <= optimal_triangle_area(R) * (1 + 1e-12)


def test_gradient_matches_finite_differences():
    rng = np.random.default_rng(1)
    for _ in range(20):
        p = rng.normal(size=(3, 3))
        g = triangle_area_gradient(p)
        h = 1e-7
        for i in range(3):
            for j in range(3):
                dp = np.zeros((3, 3))
                dp[i, j] = h
                fd = (triangle_area(p + dp) - triangle_area(p - dp)) / (2 * h)
                assert g[i, j] == pytest.approx(fd, abs=1e-6)


def test_gradient_vanishes_at_the_optimum_along_the_circle():
    R = 0.035
    p = ball_points([170, -70, 50], R)
    g = triangle_area_gradient(p)
    # Tangent to the equator at each contact: the gradient has no component along it.
    for point, grad in zip(p, g, strict=True):
        tangent = np.cross([0, 0, 1], point)
        assert abs(grad @ tangent) < 1e-12


def test_degenerate_and_bad_input():
    with pytest.raises(InvalidInputError):
        triangle_area_gradient(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]]))
    with pytest.raises(InvalidInputError):
        triangle_area(np.full((3, 3), np.nan))


def grasp_of(longitudes_deg, radius=0.035):
    points = ball_points(longitudes_deg, radius)
    frames = [contact_frame(p, -p) for p in points]
    models = [ContactModel.PCWF] * 3
    G = grasp_map(np.array([f[0] for f in frames]), np.array([f[1] for f in frames]), models)
    return G, models


def test_force_closure_and_singular_value():
    G, models = grasp_of([0, 120, 240])
    assert smallest_singular_value(G) > 0.0
    assert is_force_closure(G, models, np.full(3, 0.5))
    # Three contacts on one side of the ball cannot squeeze it.
    G_side, _ = grasp_of([0, 20, 40])
    assert not is_force_closure(G_side, models, np.full(3, 0.5))


def test_gradient_in_coordinates_matches_finite_differences():
    """Chain rule through contact coordinates: points on the ball at (longitude, latitude)."""
    from cosam_core.grasp_quality import triangle_area_gradient_in_coordinates

    R = 0.035

    def point(eta):
        lon, lat = eta
        return R * np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])

    def jacobian(eta):
        lon, lat = eta
        return R * np.array(
            [
                [-np.cos(lat) * np.sin(lon), -np.sin(lat) * np.cos(lon)],
                [np.cos(lat) * np.cos(lon), -np.sin(lat) * np.sin(lon)],
                [0.0, np.cos(lat)],
            ]
        )

    eta = np.array([0.1, 0.2, 2.0, -0.3, 4.0, 0.1])
    pairs = eta.reshape(3, 2)
    gradient = triangle_area_gradient_in_coordinates(
        np.array([point(e) for e in pairs]), [jacobian(e) for e in pairs]
    )
    step = 1e-7
    for j in range(6):
        up, down = eta.copy(), eta.copy()
        up[j] += step
        down[j] -= step
        numeric = (
            triangle_area(np.array([point(e) for e in up.reshape(3, 2)]))
            - triangle_area(np.array([point(e) for e in down.reshape(3, 2)]))
        ) / (2 * step)
        assert gradient[j] == pytest.approx(numeric, rel=1e-6, abs=1e-12)
    with pytest.raises(InvalidInputError):
        triangle_area_gradient_in_coordinates(
            np.array([point(e) for e in pairs]), [jacobian(pairs[0])] * 2
        )


def test_force_closure_with_soft_fingers():
    points = ball_points([90, 210, 330], 0.05)
    frames = [contact_frame(p, -p) for p in points]
    G = grasp_map(
        np.array([f[0] for f in frames]),
        np.array([f[1] for f in frames]),
        [ContactModel.SOFT_FINGER] * 3,
    )
    assert is_force_closure(
        G, [ContactModel.SOFT_FINGER] * 3, np.full(3, 0.5), torsional_friction=np.full(3, 0.01)
    )


# -- squeeze balance: the quality for any object shape ----------------------------------------

from cosam_core.grasp_forces import GraspForceProblem, solve_grasp_forces  # noqa: E402
from cosam_core.grasp_quality import (  # noqa: E402
    contact_triangle_quality,
    squeeze_balance,
    squeeze_balance_in_coordinates,
    triangle_quality,
)
from cosam_core.model import load_model  # noqa: E402

BALL_MODEL = load_model()
OBJECTS = {
    'sphere': {'shape': 'sphere', 'radius': 0.035},
    'ellipsoid': {'shape': 'ellipsoid', 'semi_axes': [0.03, 0.026, 0.042]},
    'capsule': {'shape': 'capsule', 'radius': 0.025, 'half_length': 0.03},
    'rounded_box': {
        'shape': 'rounded_box',
        'half_extents': [0.03, 0.025, 0.035],
        'edge_radius': 0.008,
    },
}
ASCENT_STEPS = 400  # gradient ascent steps towards the best grasp
ASCENT_STEP = 3e-4  # [m²] step h of the metric gradient ascent, Δα = h (MᵀM)⁻¹ ∂q/∂α
MU, F_MAX = 0.6, 2.0  # friction coefficient [-] and normal force cap [N] of the Problem 2 check


def model_object(name: str):
    return BALL_MODEL.with_overrides({'object': OBJECTS[name]}).object


def contacts_towards(surface, directions) -> list:
    """(patch, α) of the surface points nearest 1 m along each direction."""
    out = []
    for d in directions:
        nearest = surface.closest_point(np.asarray(d, float) / np.linalg.norm(d))
        out.append((nearest.patch, nearest.alpha))
    return out


def ascend(surface, contacts: list, length: float) -> tuple[float, list]:
    """Metric gradient ascent of the squeeze balance, contacts continued across seams."""
    for _ in range(ASCENT_STEPS):
        q, gradient = squeeze_balance_in_coordinates(surface, contacts, length)
        moved = []
        for (patch, alpha), g in zip(contacts, gradient, strict=True):
            M = surface.patches[patch].geometry(alpha).metric
            step = ASCENT_STEP * np.linalg.solve(M.T @ M, g)
            crossing = surface.continue_contact(patch, alpha + step)
            moved.append((crossing.patch, crossing.alpha))
        contacts = moved
    return squeeze_balance_in_coordinates(surface, contacts, length)[0], contacts


def test_squeeze_balance_on_the_ball_is_the_centroid_at_the_centre():
    R = 0.035
    rng = np.random.default_rng(3)
    for _ in range(100):
        p = rng.normal(size=(3, 3))
        p = R * p / np.linalg.norm(p, axis=1)[:, None]
        centroid = p.mean(axis=0)
        q = squeeze_balance(p, -p / R, R)
        assert q == pytest.approx(1.0 - centroid @ centroid / R**2, abs=1e-12)
        assert q <= 1.0
    for points in (ball_points([0, 120, 240], R), ball_points([30, 150, 270], R)):
        assert squeeze_balance(points, -points / R, R) == pytest.approx(1.0, abs=1e-12)
    tilted = ball_points([0, 120, 240], R) @ pin_rotation_x(0.7).T
    assert squeeze_balance(tilted, -tilted / R, R) == pytest.approx(1.0, abs=1e-12)
    # Not equilateral, or off a great circle: below 1.
    for points in (ball_points([0, 100, 240], R), ball_points([0, 120, 240], R, 20.0)):
        assert squeeze_balance(points, -points / R, R) < 1.0 - 1e-3


def pin_rotation_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def test_its_optimum_on_the_ball_is_footnote_1s_triangle():
    obj = model_object('sphere')
    surface = obj.surface()
    rng = np.random.default_rng(5)
    for _ in range(5):
        # Random contacts away from the chart's poles.
        contacts = contacts_towards(surface, rng.normal(size=(3, 3)) * [1.0, 1.0, 0.3])
        q, contacts = ascend(surface, contacts, obj.bounding_radius)
        alpha = np.array([a for _, a in contacts])
        assert q == pytest.approx(1.0, abs=1e-9)
        assert contact_triangle_quality(alpha, obj.radius) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize('name', sorted(OBJECTS))
def test_the_gradient_in_the_charts_matches_finite_differences(name: str):
    obj = model_object(name)
    surface = obj.surface()
    rng = np.random.default_rng(11)
    contacts = contacts_towards(surface, rng.normal(size=(3, 3)))
    _, gradient = squeeze_balance_in_coordinates(surface, contacts, obj.bounding_radius)
    step = 1e-7
    for i, (patch, alpha) in enumerate(contacts):
        for j in range(2):
            shifted = []
            for sign in (1.0, -1.0):
                moved = list(contacts)
                moved[i] = (patch, alpha + sign * step * np.eye(2)[j])
                shifted.append(
                    squeeze_balance_in_coordinates(surface, moved, obj.bounding_radius)[0]
                )
            numeric = (shifted[0] - shifted[1]) / (2 * step)
            assert gradient[i, j] == pytest.approx(numeric, rel=1e-5, abs=1e-7)


def _max_margin(surface, contacts) -> float:
    points, normals = [], []
    for patch, alpha in contacts:
        g = surface.patches[patch].geometry(alpha)
        points.append(g.point)
        normals.append(-g.frame[:, 2])
    frames = [contact_frame(p, n) for p, n in zip(points, normals, strict=True)]
    models = [ContactModel.PCWF] * len(contacts)
    G = grasp_map(np.array([f[0] for f in frames]), np.array([f[1] for f in frames]), models)
    problem = GraspForceProblem(
        F=np.zeros(6), G=G, models=models, mu=np.full(3, MU), max_normal_force=F_MAX
    )
    result = solve_grasp_forces(problem, objective='max_margin')
    assert result.feasible
    return float(np.min(result.margins))


@pytest.mark.parametrize('name', sorted(OBJECTS))
def test_its_optimum_is_problem_2s_best_margin_on_every_shape(name: str):
    """Climbed to 1 from three contacts round the object's waist, the grasp's max-margin
    internal force (Problem 2, F = 0) has the largest margin any grasp can have; the start's
    is smaller."""
    obj = model_object(name)
    surface = obj.surface()
    turns = np.deg2rad([10.0, 100.0, 250.0])
    start = contacts_towards(surface, np.column_stack([np.cos(turns), np.sin(turns), [0.3] * 3]))
    q_start = squeeze_balance_in_coordinates(surface, start, obj.bounding_radius)[0]
    q, best = ascend(surface, start, obj.bounding_radius)
    bound = MU * F_MAX / np.sqrt(1.0 + MU**2)
    assert q == pytest.approx(1.0, abs=1e-7) and q_start < 1.0 - 1e-2
    assert _max_margin(surface, best) == pytest.approx(bound, rel=1e-3)
    assert _max_margin(surface, start) < bound * (1.0 - 1e-2)


def test_squeeze_balance_refuses_bad_input():
    p = ball_points([0, 120, 240])
    with pytest.raises(InvalidInputError, match='unit'):
        squeeze_balance(p, -p, 0.035)
    with pytest.raises(InvalidInputError, match='length'):
        squeeze_balance(p, -p / 0.035, 0.0)
    with pytest.raises(InvalidInputError, match='k >= 2'):
        squeeze_balance(p[:1], -p[:1] / 0.035, 0.035)
    with pytest.raises(InvalidInputError, match='finite'):
        squeeze_balance(np.full((3, 3), np.nan), -p / 0.035, 0.035)
    assert triangle_quality(p, 0.035) == pytest.approx(1.0)
