"""YAML grasp force problem files: the example, every malformed case, and fuzzing."""

import copy
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import yaml

from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_forces import solve_grasp_forces
from cosam_core.problem_file import load_problem_file, parse_problem, parse_problem_text
from problems import GRAVITY

EXAMPLE = Path(__file__).parents[2] / 'ros_ws/src/cosam_core/examples/ball_three_fingers.yaml'


def example_document() -> dict:
    return yaml.safe_load(EXAMPLE.read_text())


def test_example_file_gives_the_analytic_ball_answer():
    loaded = load_problem_file(str(EXAMPLE))
    assert loaded.objective == 'min_force' and loaded.solver == 'daqp'
    assert loaded.problem.J.shape == (9, 9)
    result = solve_grasp_forces(loaded.problem, loaded.objective, loaded.solver)
    assert result.feasible
    np.testing.assert_allclose(result.x.reshape(3, 3)[:, 2], 0.2 * GRAVITY / 1.5, rtol=1e-6)
    np.testing.assert_allclose(loaded.R_oc[:, :, 2], -loaded.p_oc / 0.05, atol=1e-6)


def test_defaults_and_options():
    document = example_document()
    del document['hand'], document['objective'], document['solver']
    document['min_normal_force'] = [0.0, 0.5, 1.0]
    document['force_weights'] = [1.0] * 9
    loaded = parse_problem(document)
    assert loaded.problem.J is None
    np.testing.assert_array_equal(loaded.problem.min_normal_force, [0.0, 0.5, 1.0])
    document['contacts'][0] = {
        'position': [0, 0.05, 0],
        'normal': [0, -1, 0],
        'model': 'soft_finger',
        'mu': 0.4,
        'torsional_friction': 0.01,
    }
    document['contacts'][1] = {
        'position': [0, 0.05, 0],
        'normal': [0, -1, 0],
        'model': 'frictionless',
    }
    document['force_weights'] = [1.0] * 8
    loaded = parse_problem(document)
    assert loaded.problem.G.shape == (6, 8)
    document['hand'] = {'jacobian': [[0.1] * 2] * 8, 'effort_upper': ['.inf', 1.0]}
    with pytest.raises(InvalidInputError, match=r'hand.effort_upper\[0\]'):
        parse_problem(document)
    document['hand'] = {'jacobian': [[0.1] * 2] * 8, 'effort_upper': [float('inf'), 1.0]}
    assert np.isinf(parse_problem(document).problem.tau_upper[0])


def _set(document, path, value):
    target = document
    for key in path[:-1]:
        target = target[key]
    if value is _DELETE:
        del target[path[-1]]
    else:
        target[path[-1]] = value


_DELETE = object()
MALFORMED = [
    (('object_wrench',), _DELETE, 'object_wrench'),
    (('object_wrench',), [0, 0, 1], 'object_wrench'),
    (('object_wrench',), [0, 0, float('nan'), 0, 0, 0], r'object_wrench\[2\]'),
    (('object_wrench',), [0, 0, 'up', 0, 0, 0], r'object_wrench\[2\]'),
    (('object_wrench',), [0, 0, True, 0, 0, 0], r'object_wrench\[2\]'),
    (('object_wrench',), 'heavy', 'object_wrench'),
    (('contacts',), [], 'contacts'),
    (('contacts',), {'a': 1}, 'contacts'),
    (('contacts', 0), 'finger', r'contacts\[0\]'),
    (('contacts', 1, 'position'), _DELETE, r'contacts\[1\]'),
    (('contacts', 1, 'normal'), [0, 0, 0], r'contacts\[1\].normal'),
    (('contacts', 2, 'model'), 'velcro', r'contacts\[2\].model'),
    (('contacts', 2, 'mu'), -0.5, r'contacts\[2\].mu'),
    (('contacts', 2, 'mu'), _DELETE, r'contacts\[2\]'),
    (('contacts', 2, 'colour'), 'red', 'colour'),
    (('hand', 'jacobian'), [[0.06] * 9] * 8, 'hand.jacobian'),
    (('hand', 'jacobian'), [[0.06] * 9] * 8 + [[0.06] * 8], r'hand.jacobian\[8\]'),
    (('hand', 'jacobian'), 'identity', 'hand.jacobian'),
    (('hand', 'g_ext'), [0.0] * 8, 'hand.g_ext'),
    (('hand', 'effort_lower'), [1.0] * 9, 'effort_lower'),
    (('hand', 'gear_ratio'), 3, 'gear_ratio'),
    (('hand',), [1, 2], 'hand'),
    (('max_normal_force',), 0.0, 'max_normal_force'),
    (('max_normal_force',), '10 N', 'max_normal_force'),
    (('min_normal_force',), -1.0, 'min_normal_force'),
    (('force_weights',), [1.0] * 8, 'force_weights'),
    (('objective',), 'max_fun', 'objective'),
    (('solver',), 'gurobi', 'solver'),
    (('solver',), 3, 'solver'),
    (('colour',), 'red', 'colour'),
]


@pytest.mark.parametrize('path, value, key', MALFORMED)
def test_malformed_documents_name_the_key(path, value, key):
    document = example_document()
    _set(document, path, value)
    with pytest.raises(InvalidInputError, match=key):
        parse_problem(document)


def test_max_margin_needs_a_normal_force_cap():
    document = example_document()
    document['objective'] = 'max_margin'
    del document['max_normal_force']
    with pytest.raises(InvalidInputError, match='max_normal_force'):
        parse_problem(document)


@pytest.mark.parametrize(
    'text',
    [
        '',
        '[1, 2]',
        '42',
        'contacts: [1',
        ': :',
        '{a: 1}',
        '\t- x',
        'object_wrench: !!python/object:os.system {}',
    ],
)
def test_bad_text(text):
    with pytest.raises(InvalidInputError):
        parse_problem_text(text)


def test_unreadable_file(tmp_path):
    with pytest.raises(InvalidInputError, match='cannot read'):
        load_problem_file(str(tmp_path / 'missing.yaml'))
    binary = tmp_path / 'binary.yaml'
    binary.write_bytes(b'\xff\xfe\x00garbage')
    with pytest.raises(InvalidInputError):
        load_problem_file(str(binary))


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=200))
def test_garbage_text_only_raises_invalid_input(text):
    try:
        parse_problem_text(text)
    except InvalidInputError:
        pass


yaml_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-5, 5)
    | st.floats(allow_nan=True)
    | st.text(max_size=5),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4)
    ),
    max_leaves=12,
)


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_mutated_documents_only_raise_invalid_input(data):
    """Replace one random entry of the valid example by a random YAML value."""
    document = example_document()
    paths = []

    def walk(node, path):
        paths.append(path)
        if isinstance(node, dict):
            for key, child in node.items():
                walk(child, (*path, key))
        elif isinstance(node, list):
            for index, child in enumerate(node):
                walk(child, (*path, index))

    walk(document, ())
    path = data.draw(st.sampled_from(paths[1:]))
    mutated = copy.deepcopy(document)
    _set(mutated, path, data.draw(yaml_values))
    text = yaml.safe_dump(mutated)
    try:
        loaded = parse_problem_text(text)
    except InvalidInputError:
        return
    result = solve_grasp_forces(loaded.problem, loaded.objective, loaded.solver)
    assert isinstance(result.feasible, bool)
