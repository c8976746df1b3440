"""The object's shape in the shared model: every shape's sizes checked with one line naming the
field, carried through the fingerprint, the differences and a file round trip, and turned into
its `Surface` in one place (`ObjectModel.surface`)."""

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
