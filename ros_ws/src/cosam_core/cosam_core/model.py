"""The model every node shares: the grasped object and the limits of the grasp's forces.

One YAML file describes it (`cosam_description/config/model.yaml` by default); the simulator,
the planner, the four controller blocks and the tools all read it through `load_model`, so a
change of the object is one change. The hand itself is the MJCF (`cosam_core.hand_model`).

    object:   shape and its sizes [m] (`OBJECT_SHAPES`), mass [kg], friction μ [-]
    grasp:    min_normal_force [N], max_normal_force [N], effort_margin [-],
              friction_margin [-], friction_use_limit [-]

The grasp limits are the controller's; the planner's Definition 1 uses the same ones, so a path
it accepts is one the force optimiser can realise. Desired forces are kept inside cones of the
design friction μ (1 − friction_margin) (`GraspLimits.design_friction`), strictly inside the
grasp monitor's safe-hold threshold friction_use_limit · μ, so that friction up to
friction_margin lower than modelled does not make a planned force slip.
"""

from dataclasses import asdict, dataclass, field, fields
import hashlib
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional

import numpy as np
import yaml

from cosam_core.exceptions import InvalidInputError
from cosam_core.solid_inertia import solid_inertia

if TYPE_CHECKING:
    from cosam_core.surfaces import Surface

# Each shape and the size fields it takes (every other size field must be absent):
#   sphere:      radius R [m]
#   ellipsoid:   semi_axes (a₁, a₂, a₃) along the body x, y, z [m]
#   capsule:     radius ρ [m] and half_length h [m] of its cylinder, axis z (length 2(h + ρ))
#   rounded_box: half_extents (a₁, a₂, a₃) [m] and edge_radius ρ [m] < every aᵢ
OBJECT_SHAPES = {
    'sphere': ('radius',),
    'ellipsoid': ('semi_axes',),
    'capsule': ('radius', 'half_length'),
    'rounded_box': ('half_extents', 'edge_radius'),
}
SIZE_FIELDS = ('radius', 'semi_axes', 'half_length', 'half_extents', 'edge_radius')
_TRIPLES = ('semi_axes', 'half_extents')
MAX_SIZE = 1.0  # largest object size field [m]


def _default_model_file() -> Path:
    # Imported lazily: cosam_core does not need cosam_description when a path is given.
    from cosam_description import MODEL_FILE

    return MODEL_FILE


def _positive(
    owner: str, name: str, value: Any, upper: Optional[float] = None, closed_upper: bool = True
) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidInputError(f'{owner}.{name} must be a number, got {value!r}', value)
    value = float(value)
    if not (value > 0.0 and value < float('inf')):
        raise InvalidInputError(
            f'{owner}.{name} must be positive and finite, got {value!r}', value
        )
    if upper is not None and (value > upper or (not closed_upper and value >= upper)):
        bound = '<=' if closed_upper else '<'
        raise InvalidInputError(f'{owner}.{name} must be {bound} {upper:g}, got {value!r}', value)
    return value


def _positive_triple(owner: str, name: str, value: Any, upper: float) -> tuple:
    if isinstance(value, (str, bytes, dict)) or not hasattr(value, '__len__') or len(value) != 3:
        raise InvalidInputError(f'{owner}.{name} must be three numbers, got {value!r}', value)
    return tuple(_positive(owner, f'{name}[{i}]', v, upper) for i, v in enumerate(value))


@dataclass(frozen=True)
class ObjectModel:
    """The grasped object: shape (a key of `OBJECT_SHAPES`) with its size fields [m] (the
    others None), mass [kg] (a homogeneous solid), friction μ [-] (Coulomb, the same at every
    contact; eq. (3)). Its surface is `surface()`, its inertia `inertia()`."""

    shape: str
    mass: float
    friction: float
    radius: Optional[float] = None
    semi_axes: Optional[tuple] = None
    half_length: Optional[float] = None
    half_extents: Optional[tuple] = None
    edge_radius: Optional[float] = None
    _surface: Any = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.shape, str) or self.shape not in OBJECT_SHAPES:
            raise InvalidInputError(
                f'object.shape {self.shape!r} is unknown (known: {", ".join(OBJECT_SHAPES)})',
                self.shape,
            )
        sizes = OBJECT_SHAPES[self.shape]
        for name in SIZE_FIELDS:
            value = getattr(self, name)
            if name not in sizes:
                if value is not None:
                    raise InvalidInputError(
                        f'object.{name} does not apply to shape {self.shape} '
                        f'(its sizes: {", ".join(sizes)})',
                        value,
                    )
                continue
            if value is None:
                raise InvalidInputError(f'object.{name} is missing (shape {self.shape})', name)
            checked = (
                _positive_triple('object', name, value, MAX_SIZE)
                if name in _TRIPLES
                else _positive('object', name, value, MAX_SIZE)
            )
            object.__setattr__(self, name, checked)
        if self.shape == 'rounded_box' and self.edge_radius >= min(self.half_extents):
            raise InvalidInputError(
                f'object.edge_radius {self.edge_radius!r} must be below every '
                f'object.half_extents {list(self.half_extents)!r}',
                self.edge_radius,
            )
        object.__setattr__(self, 'mass', _positive('object', 'mass', self.mass, 100.0))
        object.__setattr__(self, 'friction', _positive('object', 'friction', self.friction, 10.0))

    @property
    def sizes(self) -> dict:
        """The shape's size fields {name: value} (triples as lists)."""
        return {
            name: list(getattr(self, name)) if name in _TRIPLES else getattr(self, name)
            for name in OBJECT_SHAPES[self.shape]
        }

    def as_dict(self) -> dict:
        """{shape, its sizes, mass, friction}: what the model file holds (the ball's keys are
        shape, radius, mass, friction)."""
        return {'shape': self.shape, **self.sizes, 'mass': self.mass, 'friction': self.friction}

    @property
    def is_ball(self) -> bool:
        """Whether the object is the paper's ball (shape sphere): the shape of footnote 1's
        triangle quality and of the planner."""
        return self.shape == 'sphere'

    @property
    def bounding_radius(self) -> float:
        """Radius [m] of the smallest ball about the centre that holds the object: the length
        that turns the object's torques into forces (e.g. in `grasp_quality.squeeze_balance`)."""
        if self.shape == 'sphere':
            return self.radius
        if self.shape == 'ellipsoid':
            return max(self.semi_axes)
        if self.shape == 'capsule':
            return self.radius + self.half_length
        inner = np.asarray(self.half_extents) - self.edge_radius
        return float(np.linalg.norm(inner)) + self.edge_radius

    def inertia(self) -> np.ndarray:
        """Principal moments (I_xx, I_yy, I_zz) [kg m²] about the centre (the body origin) of
        the homogeneous solid of this shape and mass (`cosam_core.solid_inertia`)."""
        return solid_inertia(self.shape, self.sizes, self.mass)

    def surface(self) -> 'Surface':
        """The object's `cosam_core.surfaces.Surface` in its body frame (centred at the body
        origin, the axes of its sizes along the body axes): the one place a model's shape
        becomes a surface; every user calls this (built once per model)."""
        if self._surface is None:
            from cosam_core import surfaces

            if self.shape == 'sphere':
                surface = surfaces.Sphere(self.radius)
            elif self.shape == 'ellipsoid':
                surface = surfaces.Ellipsoid(self.semi_axes)
            elif self.shape == 'capsule':
                surface = surfaces.Capsule(self.radius, self.half_length)
            else:
                surface = surfaces.RoundedBox(self.half_extents, self.edge_radius)
            object.__setattr__(self, '_surface', surface)
        return self._surface


@dataclass(frozen=True)
class GraspLimits:
    """Limits of a desired grasp force, shared by the planner (Definition 1) and the controller.

    min_normal_force: least normal force at each contact [N]; max_normal_force: the largest,
    for the max-margin objective of Problem 2 [N]; effort_margin: share of each joint's effort
    limit (2) a grasp force may use [-]; friction_margin: relative friction uncertainty the
    desired forces keep clear of: they lie in cones of μ (1 − friction_margin) [-];
    friction_use_limit: ‖f_t‖ / (μ f_n) at which the grasp monitor declares a finger slipping
    and holds [-]; it must exceed 1 − friction_margin.
    """

    min_normal_force: float
    max_normal_force: float
    effort_margin: float
    friction_margin: float
    friction_use_limit: float

    def __post_init__(self) -> None:
        for name, upper, closed in (
            ('min_normal_force', None, True),
            ('max_normal_force', None, True),
            ('effort_margin', 1.0, True),
            ('friction_margin', 1.0, False),
            ('friction_use_limit', 1.0, True),
        ):
            object.__setattr__(
                self, name, _positive('grasp', name, getattr(self, name), upper, closed)
            )
        if self.max_normal_force <= self.min_normal_force:
            raise InvalidInputError(
                'grasp.max_normal_force must exceed grasp.min_normal_force, '
                f'got {self.max_normal_force} <= {self.min_normal_force}'
            )
        if 1.0 - self.friction_margin >= self.friction_use_limit:
            raise InvalidInputError(
                f'grasp.friction_margin {self.friction_margin} leaves desired forces at '
                f"{1.0 - self.friction_margin:.3g} of the cone, not inside the monitor's "
                f'grasp.friction_use_limit {self.friction_use_limit}'
            )

    def design_friction(self, friction: float) -> float:
        """μ (1 − friction_margin): the friction coefficient desired forces are planned with."""
        return friction * (1.0 - self.friction_margin)

    @property
    def slip_guard_use(self) -> float:
        """‖f_t‖ / (μ f_n) above which a measured contact makes the optimiser squeeze harder
        [-]: midway between the design cone, 1 − friction_margin, and the monitor's
        friction_use_limit, so the guard acts before the monitor holds and never binds on
        forces that track their design."""
        return 0.5 * (1.0 - self.friction_margin + self.friction_use_limit)


@dataclass(frozen=True)
class Model:
    """The shared model: the object and the grasp limits (the hand is the MJCF)."""

    object: ObjectModel
    grasp: GraspLimits

    def as_dict(self) -> dict:
        return {'object': self.object.as_dict(), 'grasp': asdict(self.grasp)}

    @property
    def fingerprint(self) -> str:
        """A short digest of every value: two nodes with one model have the same one."""
        text = json.dumps(self.as_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @property
    def design_friction(self) -> float:
        """μ (1 − friction_margin) of the object [-] (`GraspLimits.design_friction`)."""
        return self.grasp.design_friction(self.object.friction)

    def differences(self, other: 'Model') -> list:
        """'section.field a vs b' for every value that differs from `other`'s."""
        mine, theirs = self.as_dict(), other.as_dict()
        out = []
        for section, values in mine.items():
            names = list(values) + [n for n in theirs[section] if n not in values]
            for name in names:
                here, there = values.get(name), theirs[section].get(name)
                if here != there:
                    out.append(f'{section}.{name} {here!r} vs {there!r}')
        return out

    def with_overrides(self, overrides: dict) -> 'Model':
        """A copy with {'object': {...}, 'grasp': {...}} values replaced (checked)."""
        return model_from_dict(_merge(self.as_dict(), overrides or {}))


_SECTIONS = {'object': ObjectModel, 'grasp': GraspLimits}


def _merge(base: dict, overrides: dict) -> dict:
    if not isinstance(overrides, dict):
        raise InvalidInputError(f'model overrides must be a mapping, got {overrides!r}')
    merged = {section: dict(values) for section, values in base.items()}
    for section, values in overrides.items():
        if section not in _SECTIONS:
            raise InvalidInputError(
                f'model section {section!r} is unknown (known: {", ".join(_SECTIONS)})', section
            )
        if not isinstance(values, dict):
            raise InvalidInputError(f'model section {section!r} must be a mapping', values)
        target = merged.setdefault(section, {})
        if section == 'object' and values.get('shape', target.get('shape')) != target.get('shape'):
            # A new shape brings its own sizes: the old shape's do not carry over.
            for name in SIZE_FIELDS:
                target.pop(name, None)
        target.update(values)
    return merged


def model_from_dict(data: Any, source: str = 'model') -> Model:
    """A checked Model from {'object': {...}, 'grasp': {...}}, every field given.

    InvalidInputError names the file (`source`) and the field of an unknown key or a bad value.
    """
    if not isinstance(data, dict):
        raise InvalidInputError(
            f'{source}: a model must be a mapping with sections {", ".join(_SECTIONS)}', data
        )
    sections = {}
    for section, cls in _SECTIONS.items():
        values = data.get(section) or {}
        if not isinstance(values, dict):
            raise InvalidInputError(f'{source}: {section} must be a mapping', values)
        known = [f.name for f in fields(cls) if f.init]
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise InvalidInputError(
                f'{source}: unknown field {section}.{unknown[0]} (known: {", ".join(known)})',
                unknown,
            )
        required = [f.name for f in fields(cls) if f.init and f.name not in SIZE_FIELDS]
        if cls is ObjectModel and isinstance(values.get('shape'), str):
            required += OBJECT_SHAPES.get(values['shape'], ())
        missing = [name for name in required if name not in values]
        if missing:
            raise InvalidInputError(f'{source}: {section}.{missing[0]} is missing', missing)
        try:
            sections[section] = cls(**values)
        except InvalidInputError as error:
            raise InvalidInputError(f'{source}: {error}', error.value) from None
        except TypeError as error:
            raise InvalidInputError(f'{source}: {section}: {error}') from None
    unknown = sorted(set(data) - set(_SECTIONS))
    if unknown:
        raise InvalidInputError(
            f'{source}: unknown section {unknown[0]!r} (known: {", ".join(_SECTIONS)})', unknown
        )
    return Model(**sections)


def load_model(path: Optional[str | Path] = None) -> Model:
    """The model of a YAML file (default: cosam_description's model.yaml), checked."""
    path = Path(path) if path else _default_model_file()
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as error:
        raise InvalidInputError(f'model file {path}: {error.strerror}', str(path)) from None
    except yaml.YAMLError as error:
        raise InvalidInputError(
            f'model file {path}: not YAML ({error})'.splitlines()[0], str(path)
        ) from None
    return model_from_dict(data, f'model file {path}')


def dump_model(model: Model, path: str | Path) -> Path:
    """Write `model` as a model YAML file (what `load_model` reads back unchanged)."""
    path = Path(path)
    path.write_text(
        '# CoSAM2 model: the grasped object and the grasp limits (SI units).\n'
        + yaml.safe_dump(model.as_dict(), sort_keys=False)
    )
    return path
