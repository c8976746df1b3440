"""The object's shape in the shared model: every shape's sizes checked with one line naming the
field, carried through the fingerprint, the differences and a file round trip, and turned into
its `Surface` in one place (`ObjectModel.surface`)."""

import mujoco
import numpy as np
import pytest

from cosam_core import surfaces
from cosam_core.exceptions import InvalidInputError
from cosam_core.model import OBJECT_SHAPES, dump_model, load_model, model_from_dict

BALL = load_model()
# One object of each shape (sizes [m]); the egg is the 30 × 30 × 42 mm ellipsoid.
SHAPES = {
    'sphere': {'shape': 'sphere', 'radius': 0.035},
    'ellipsoid': {'shape': 'ellipsoid', 'semi_axes': [0.03, 0.03, 0.042]},
    'capsule': {'shape': 'capsule', 'radius': 0.025, 'half_length': 0.03},
    'rounded_box': {
        'shape': 'rounded_box',
        'half_extents': [0.03, 0.025, 0.035],
        'edge_radius': 0.008,
    },
}
SURFACE_TYPES = {
    'sphere': surfaces.Sphere,
    'ellipsoid': surfaces.Ellipsoid,
    'capsule': surfaces.Capsule,
    'rounded_box': surfaces.RoundedBox,
}


def shaped(name: str):
    return BALL.with_overrides({'object': SHAPES[name]})


def test_every_shape_is_exercised() -> None:
    assert set(SHAPES) == set(OBJECT_SHAPES) == set(SURFACE_TYPES)


def test_the_default_model_is_the_ball_unchanged() -> None:
    assert BALL.as_dict()['object'] == {
        'shape': 'sphere',
        'radius': 0.035,
        'mass': 0.08,
        'friction': 0.9,
    }
    # The digest the nodes compare is the one of the model before shapes were added.
    assert BALL.fingerprint == 'dd1340a155c46aa8'


@pytest.mark.parametrize('name', sorted(SHAPES))
def test_a_shape_round_trips_through_its_file(name: str, tmp_path) -> None:
    model = shaped(name)
    again = load_model(dump_model(model, tmp_path / f'{name}.yaml'))
    assert again == model and again.fingerprint == model.fingerprint
    sizes = {k: v for k, v in SHAPES[name].items() if k != 'shape'}
    assert again.object.sizes == sizes
    assert set(again.as_dict()['object']) == {'shape', 'mass', 'friction', *sizes}


@pytest.mark.parametrize('name', sorted(SHAPES))
def test_the_surface_comes_from_the_model(name: str) -> None:
    obj = shaped(name).object
    surface = obj.surface()
    assert type(surface) is SURFACE_TYPES[name]
    assert obj.surface() is surface  # built once per model
    # Its extent along each body axis is the one the sizes give.
    extent = {
        'sphere': [0.035] * 3,
        'ellipsoid': [0.03, 0.03, 0.042],
        'capsule': [0.025, 0.025, 0.055],
        'rounded_box': [0.03, 0.025, 0.035],
    }[name]
    for axis in range(3):
        direction = np.eye(3)[axis]
        assert surface.support(direction) @ direction == pytest.approx(extent[axis], abs=1e-12)


def test_shapes_differ_by_name_and_by_size() -> None:
    names = {shaped(n).fingerprint for n in SHAPES}
    assert len(names) == len(SHAPES)
    assert shaped('sphere') == BALL
    egg = shaped('ellipsoid')
    assert egg.differences(BALL) == [
        "object.shape 'ellipsoid' vs 'sphere'",
        'object.semi_axes [0.03, 0.03, 0.042] vs None',
        'object.radius None vs 0.035',
    ]
    taller = egg.with_overrides({'object': {'semi_axes': [0.03, 0.03, 0.045]}})
    assert taller.differences(egg) == [
        'object.semi_axes [0.03, 0.03, 0.045] vs [0.03, 0.03, 0.042]'
    ]


def test_a_new_shape_does_not_inherit_the_old_sizes() -> None:
    capsule = shaped('capsule')
    assert capsule.object.radius == 0.025 and capsule.object.semi_axes is None
    box = capsule.with_overrides({'object': SHAPES['rounded_box']})
    assert box.object.radius is None and box.object.half_length is None


def _object(**values) -> dict:
    return {'object': {'mass': 0.08, 'friction': 0.9, **values}, 'grasp': BALL.as_dict()['grasp']}


@pytest.mark.parametrize(
    'values, message',
    [
        ({'shape': 'cube', 'radius': 0.03}, "object.shape 'cube' is unknown"),
        ({'shape': ['sphere'], 'radius': 0.03}, 'object.shape'),
        ({'shape': 'sphere'}, 'object.radius is missing'),
        ({'shape': 'sphere', 'radius': 0.0}, 'object.radius must be positive'),
        ({'shape': 'sphere', 'radius': 0.03, 'half_length': 0.02}, 'object.half_length does'),
        ({'shape': 'ellipsoid', 'semi_axes': [0.03, 0.03]}, 'object.semi_axes must be three'),
        ({'shape': 'ellipsoid', 'semi_axes': 0.03}, 'object.semi_axes must be three'),
        ({'shape': 'ellipsoid', 'semi_axes': [0.03, -0.03, 0.04]}, r'object.semi_axes\[1\]'),
        ({'shape': 'ellipsoid', 'semi_axes': [0.03, 'x', 0.04]}, r'object.semi_axes\[1\]'),
        ({'shape': 'capsule', 'radius': 0.02}, 'object.half_length is missing'),
        ({'shape': 'capsule', 'radius': 0.02, 'half_length': -1.0}, 'object.half_length'),
        (
            {'shape': 'rounded_box', 'half_extents': [0.03, 0.03, 0.03], 'edge_radius': 0.03},
            'object.edge_radius 0.03 must be below every object.half_extents',
        ),
        (
            {'shape': 'rounded_box', 'half_extents': [0.03, 0.03, 2.0], 'edge_radius': 0.01},
            r'object.half_extents\[2\] must be <= 1',
        ),
        ({'shape': 'rounded_box', 'half_extents': [0.03] * 3}, 'object.edge_radius is missing'),
    ],
)
def test_a_bad_shape_is_refused_naming_the_field(values: dict, message: str) -> None:
    with pytest.raises(InvalidInputError, match=message) as error:
        model_from_dict(_object(**values), 'model file m.yaml')
    assert str(error.value).startswith('model file m.yaml: ') and '\n' not in str(error.value)


# -- mass and inertia: a homogeneous solid of the shape, against MuJoCo's --------------------

MASS = 0.08  # [kg]
# Directions of the rounded box's mesh vertices (Fibonacci sphere); the hull's facets sit at
# most ρ (1 − cos θ) ≈ 0.02 mm inside the surface, so its inertia agrees to a few 1e-4.
MESH_DIRECTIONS = 4000
MESH_RTOL = 1e-3


def _fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    turn = np.pi * (1.0 + 5.0**0.5) * i
    r = np.sqrt(1.0 - z * z)
    return np.column_stack([r * np.cos(turn), r * np.sin(turn), z])


def _mujoco_inertia(add_geom) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, centre, inertia tensor about it in the body frame) MuJoCo computes for a body
    with the one geom `add_geom(spec, body)` adds."""
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name='object')
    add_geom(spec, body)
    model = spec.compile()
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, model.body_iquat[1])
    rotation = rotation.reshape(3, 3)
    tensor = rotation @ np.diag(model.body_inertia[1]) @ rotation.T
    return float(model.body_mass[1]), model.body_ipos[1].copy(), tensor


def _native(shape: str, size: list):
    def add(spec, body):
        body.add_geom(type=shape, size=size + [0.0] * (3 - len(size)), mass=MASS)

    return add


def _rounded_box_mesh(half_extents: np.ndarray, rho: float):
    directions = _fibonacci_sphere(MESH_DIRECTIONS)
    vertices = (half_extents - rho) * np.sign(directions) + rho * directions

    def add(spec, body):
        mesh = spec.add_mesh(name='rounded_box', uservert=vertices.ravel().tolist())
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname='rounded_box', mass=MASS)

    return add


@pytest.mark.parametrize(
    'name, geom',
    [
        ('sphere', _native(mujoco.mjtGeom.mjGEOM_SPHERE, [0.035])),
        ('ellipsoid', _native(mujoco.mjtGeom.mjGEOM_ELLIPSOID, [0.03, 0.03, 0.042])),
        ('capsule', _native(mujoco.mjtGeom.mjGEOM_CAPSULE, [0.025, 0.03])),
    ],
)
def test_the_inertia_is_mujocos_for_its_native_geom(name: str, geom) -> None:
    obj = shaped(name).with_overrides({'object': {'mass': MASS}}).object
    mass, centre, tensor = _mujoco_inertia(geom)
    assert mass == pytest.approx(MASS)
    np.testing.assert_allclose(centre, 0.0, atol=1e-12)
    np.testing.assert_allclose(tensor, np.diag(obj.inertia()), rtol=1e-9, atol=1e-15)


def test_the_rounded_box_inertia_is_mujocos_for_a_fine_mesh_of_it() -> None:
    obj = shaped('rounded_box').with_overrides({'object': {'mass': MASS}}).object
    mass, centre, tensor = _mujoco_inertia(
        _rounded_box_mesh(np.array(obj.half_extents), obj.edge_radius)
    )
    assert mass == pytest.approx(MASS)
    np.testing.assert_allclose(centre, 0.0, atol=1e-6)
    expected = np.diag(obj.inertia())
    np.testing.assert_allclose(tensor, expected, rtol=MESH_RTOL, atol=MESH_RTOL * expected.max())
    # Without the rounding the edges add: MuJoCo's box of the same half-extents is heavier out.
    _, _, box = _mujoco_inertia(_native(mujoco.mjtGeom.mjGEOM_BOX, list(obj.half_extents)))
    assert (np.diag(box) > np.diag(expected) * (1.0 + 10.0 * MESH_RTOL)).all()


def test_the_rounded_box_tends_to_mujocos_box_and_to_the_sphere() -> None:
    extents = [0.03, 0.025, 0.035]
    sharp = BALL.with_overrides(
        {'object': {'shape': 'rounded_box', 'half_extents': extents, 'edge_radius': 1e-7}}
    ).object
    _, _, box = _mujoco_inertia(_native(mujoco.mjtGeom.mjGEOM_BOX, extents))
    np.testing.assert_allclose(np.diag(sharp.inertia()) * MASS / sharp.mass, box, rtol=1e-5)
    round_ = BALL.with_overrides(
        {
            'object': {
                'shape': 'rounded_box',
                'half_extents': [0.02 + 1e-9] * 3,
                'edge_radius': 0.02,
            }
        }
    ).object
    np.testing.assert_allclose(round_.inertia(), 0.4 * round_.mass * 0.02**2, rtol=1e-6)


@pytest.mark.parametrize('name', sorted(SHAPES))
def test_the_bounding_radius_is_the_farthest_surface_point(name: str) -> None:
    obj = shaped(name).object
    surface = obj.surface()
    directions = np.random.default_rng(2).normal(size=(2000, 3))
    farthest = max(np.linalg.norm(surface.support(d)) for d in directions)
    assert farthest <= obj.bounding_radius + 1e-12
    assert farthest == pytest.approx(obj.bounding_radius, rel=2e-2)
