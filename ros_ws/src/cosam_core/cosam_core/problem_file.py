"""Grasp force problems (Problems 1-2 of the paper) from YAML files, for `cosam grasp-forces`.

File format (one YAML mapping; units SI; every vector in the object frame O)::

    object_wrench: [0.0, 0.0, 1.962, 0.0, 0.0, 0.0]  # F = G x [N, N·m], eq. (1): the wrench
                                                     # the fingers exert (gravity compensation
                                                     # is +m g along +z when gravity is -z)
    contacts:                       # k >= 1 contacts
      - position: [0.0, 0.05, 0.0]  # contact point [m]
        normal: [0.0, -1.0, 0.0]    # inward normal, INTO the object (any non-zero length)
        model: pcwf                 # frictionless | pcwf | soft_finger
        mu: 0.5                     # Coulomb friction coefficient (not for frictionless)
        torsional_friction: 0.005   # gamma [m], soft_finger only
    hand:                           # optional: eq. (1) tau = J^T x + g_ext and eq. (2)
      jacobian: [[...], ...]        # J, m rows × n columns (m = Σ m_i: 1, 3 or 4 per contact)
      g_ext: [...]                  # n joint loads [N·m], default zeros
      effort_lower: [...]           # tau^L, n values [N·m], default -.inf (no limit)
      effort_upper: [...]           # tau^U, n values [N·m], default .inf
    min_normal_force: 0.0           # optional, [N], per contact (scalar or k values)
    max_normal_force: 20.0          # optional, [N], needed by objective max_margin
    force_weights: [...]            # optional, m positive weights of min_force [1/N²]
    objective: min_force            # optional: min_force (default) | max_margin
    solver: daqp-direct             # optional (default daqp-direct), see grasp_forces.SOLVERS

Each contact frame is built with `cosam_core.grasp_map.contact_frame` (z = inward normal,
deterministic tangents), so contact-frame forces in the output follow that convention.
Unknown keys are errors (a typo must not be silently ignored). Every malformed file raises
InvalidInputError naming the offending key; nothing else escapes.
"""

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import yaml

from cosam_core.contact_models import ContactModel
from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_forces import DEFAULT_SOLVER, OBJECTIVES, SOLVERS, GraspForceProblem
from cosam_core.grasp_map import contact_frame, grasp_map

TOP_LEVEL_KEYS = {
    'object_wrench',
    'contacts',
    'hand',
    'min_normal_force',
    'max_normal_force',
    'force_weights',
    'objective',
    'solver',
}
CONTACT_KEYS = {'position', 'normal', 'model', 'mu', 'torsional_friction'}
HAND_KEYS = {'jacobian', 'g_ext', 'effort_lower', 'effort_upper'}


@dataclass
class ProblemFile:
    """A loaded problem file: the validated problem plus what the output needs.

    problem: the GraspForceProblem; objective, solver: as requested (defaults applied);
    p_oc: (k, 3) contact points [m]; R_oc: (k, 3, 3) contact frames, both in O.
    """

    problem: GraspForceProblem
    objective: str
    solver: str
    p_oc: np.ndarray
    R_oc: np.ndarray


def _number(value: Any, key: str, allow_infinite: bool = False) -> float:
    # bool is an int in Python; 'yes' in YAML must not become 1.0.
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidInputError(
            f'{key}: expected a number, got {type(value).__name__} {value!r}', value
        )
    number = float(value)
    if math.isnan(number) or (math.isinf(number) and not allow_infinite):
        raise InvalidInputError(f'{key}: expected a finite number, got {value!r}', value)
    return number


def _vector(value: Any, key: str, length: int, allow_infinite: bool = False) -> np.ndarray:
    if not isinstance(value, list):
        raise InvalidInputError(
            f'{key}: expected a list of {length} numbers, got {type(value).__name__}', value
        )
    if len(value) != length:
        raise InvalidInputError(f'{key}: expected {length} numbers, got {len(value)}', value)
    return np.array(
        [_number(item, f'{key}[{index}]', allow_infinite) for index, item in enumerate(value)]
    )


def _mapping(value: Any, key: str, allowed: set) -> dict:
    if not isinstance(value, dict):
        raise InvalidInputError(f'{key}: expected a mapping, got {type(value).__name__}', value)
    for name in value:
        if not isinstance(name, str) or name not in allowed:
            raise InvalidInputError(
                f'{key}: unknown key {name!r} (allowed: {", ".join(sorted(allowed))})', name
            )
    return value


def _required(mapping: dict, name: str, key: str) -> Any:
    if name not in mapping:
        raise InvalidInputError(f'{key}: missing required key {name!r}', mapping)
    return mapping[name]


def _choice(value: Any, key: str, allowed: tuple) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise InvalidInputError(
            f'{key}: expected one of {", ".join(allowed)}, got {value!r}', value
        )
    return value


def parse_problem(document: Any) -> ProblemFile:
    """Build a ProblemFile from a parsed YAML document (see the module docstring)."""
    root = _mapping(document, 'problem file', TOP_LEVEL_KEYS)
    F = _vector(_required(root, 'object_wrench', 'problem file'), 'object_wrench', 6)
    contacts = _required(root, 'contacts', 'problem file')
    if not isinstance(contacts, list) or not contacts:
        raise InvalidInputError('contacts: expected a non-empty list of contacts', contacts)
    models, mu, gamma, points, rotations = [], [], [], [], []
    for index, entry in enumerate(contacts):
        key = f'contacts[{index}]'
        contact = _mapping(entry, key, CONTACT_KEYS)
        position = _vector(_required(contact, 'position', key), f'{key}.position', 3)
        normal = _vector(_required(contact, 'normal', key), f'{key}.normal', 3)
        if np.linalg.norm(normal) < 1e-12:
            raise InvalidInputError(f'{key}.normal: must be non-zero', normal)
        name = _required(contact, 'model', key)
        model = ContactModel.from_name(
            _choice(name, f'{key}.model', tuple(m.value for m in ContactModel))
        )
        if model is ContactModel.FRICTIONLESS:
            friction = _number(contact.get('mu', 0.0), f'{key}.mu')
        else:
            friction = _number(_required(contact, 'mu', key), f'{key}.mu')
            if friction <= 0.0:
                raise InvalidInputError(f'{key}.mu: must be > 0, got {friction}', friction)
        if model is ContactModel.SOFT_FINGER:
            torsion = _number(
                _required(contact, 'torsional_friction', key), f'{key}.torsional_friction'
            )
            if torsion <= 0.0:
                raise InvalidInputError(f'{key}.torsional_friction: must be > 0 [m]', torsion)
        else:
            torsion = _number(contact.get('torsional_friction', 0.0), f'{key}.torsional_friction')
        p_oc, R_oc = contact_frame(position, normal)
        models.append(model)
        mu.append(friction)
        gamma.append(torsion)
        points.append(p_oc)
        rotations.append(R_oc)
    p_oc, R_oc = np.array(points), np.array(rotations)
    G = grasp_map(p_oc, R_oc, models)
    m = G.shape[1]
    options: dict = {}
    if 'hand' in root:
        hand = _mapping(root['hand'], 'hand', HAND_KEYS)
        rows = _required(hand, 'jacobian', 'hand')
        if not isinstance(rows, list) or len(rows) != m:
            raise InvalidInputError(
                f'hand.jacobian: expected {m} rows (one per contact force '
                f'component), got '
                f'{len(rows) if isinstance(rows, list) else rows!r}',
                rows,
            )
        if not isinstance(rows[0], list) or not rows[0]:
            raise InvalidInputError(
                'hand.jacobian[0]: expected a non-empty list of numbers', rows[0]
            )
        n = len(rows[0])
        J = np.array([_vector(row, f'hand.jacobian[{i}]', n) for i, row in enumerate(rows)])
        options['J'] = J
        if 'g_ext' in hand:
            options['g_ext'] = _vector(hand['g_ext'], 'hand.g_ext', n)
        if 'effort_lower' in hand:
            options['tau_lower'] = _vector(
                hand['effort_lower'], 'hand.effort_lower', n, allow_infinite=True
            )
        if 'effort_upper' in hand:
            options['tau_upper'] = _vector(
                hand['effort_upper'], 'hand.effort_upper', n, allow_infinite=True
            )
        lower = options.get('tau_lower', np.full(n, -np.inf))
        upper = options.get('tau_upper', np.full(n, np.inf))
        if np.any(lower > upper):
            raise InvalidInputError('hand.effort_lower: must be <= hand.effort_upper', lower)
    if 'min_normal_force' in root:
        value = root['min_normal_force']
        minimum = (
            _vector(value, 'min_normal_force', len(models))
            if isinstance(value, list)
            else np.full(len(models), _number(value, 'min_normal_force'))
        )
        if np.any(minimum < 0.0):
            raise InvalidInputError('min_normal_force: must be >= 0 [N]', minimum)
        options['min_normal_force'] = minimum
    if 'max_normal_force' in root:
        maximum = _number(root['max_normal_force'], 'max_normal_force')
        if maximum <= 0.0:
            raise InvalidInputError('max_normal_force: must be > 0 [N]', maximum)
        options['max_normal_force'] = maximum
    if 'force_weights' in root:
        weights = _vector(root['force_weights'], 'force_weights', m)
        if np.any(weights <= 0.0):
            raise InvalidInputError('force_weights: must all be > 0', weights)
        options['force_weights'] = weights
    objective = _choice(root.get('objective', 'min_force'), 'objective', OBJECTIVES)
    solver = _choice(root.get('solver', DEFAULT_SOLVER), 'solver', SOLVERS)
    if objective == 'max_margin' and 'max_normal_force' not in options:
        raise InvalidInputError('max_normal_force: required by objective max_margin', root)
    try:
        problem = GraspForceProblem(
            F=F, G=G, models=models, mu=np.array(mu), torsional_friction=np.array(gamma), **options
        )
    except InvalidInputError as error:
        raise InvalidInputError(f'problem file: {error}', error.value) from None
    return ProblemFile(problem=problem, objective=objective, solver=solver, p_oc=p_oc, R_oc=R_oc)


def parse_problem_text(text: str) -> ProblemFile:
    """Parse YAML text into a ProblemFile; any YAML or content error is InvalidInputError."""
    if not isinstance(text, str):
        raise InvalidInputError('problem file: expected text', text)
    try:
        document = yaml.safe_load(text)
    except yaml.YAMLError as error:
        summary = ' '.join(str(error).split())
        raise InvalidInputError(f'problem file: YAML syntax error: {summary}', text) from None
    except (ValueError, TypeError, RecursionError, OverflowError) as error:
        raise InvalidInputError(f'problem file: unreadable YAML: {error}', text) from None
    return parse_problem(document)


def load_problem_file(path: str) -> ProblemFile:
    """Read and parse a problem file [YAML]; unreadable files are InvalidInputError too."""
    try:
        with open(path, encoding='utf-8') as stream:
            text = stream.read()
    except (OSError, UnicodeDecodeError) as error:
        raise InvalidInputError(f'{path}: cannot read: {error}', path) from None
    try:
        return parse_problem_text(text)
    except InvalidInputError as error:
        raise InvalidInputError(f'{path}: {error}', error.value) from None
