"""Contact models of the paper §2.1: wrench bases B_i and friction sets F_i, eq. (3)-(4).

Contact frame convention (shared by the whole of cosam_core): origin at the contact point,
z axis along the inward normal, pointing INTO the object, x and y tangent to the surface. A
finger pushes with a positive normal component x_i3 (the third force component). Wrenches are
ordered [force; torque] like Pinocchio's `Force`.

Contact force components x_i [N, N·m] per model:

- frictionless point: x_i = (f_n,), m_i = 1, friction set f_n >= 0;
- point contact with friction (PCWF): x_i = (f_t1, f_t2, f_n), m_i = 3, friction set eq. (3)
  ``f_n >= 0, (f_t1² + f_t2²) / mu² <= f_n²``;
- soft finger: x_i = (f_t1, f_t2, f_n, tau_n), m_i = 4, friction set eq. (3) for the force
  and the torsional limit ``|tau_n| <= gamma f_n`` (Murray, Li & Sastry, §5.2, the paper's [24]),
  gamma [m] the torsional friction coefficient.

The friction margin of a force is its signed Euclidean distance to the boundary of the friction
set: positive inside, negative outside. It is the largest perturbation of the contact force the
contact tolerates without slipping, which is why the 'max_margin' objective of
`cosam_core.grasp_forces` maximises it.
"""

import enum
import math

import numpy as np

from cosam_core.exceptions import InvalidInputError


class ContactModel(enum.Enum):
    """The contact models of the paper (§2.1): which wrenches a contact can transmit."""

    FRICTIONLESS = 'frictionless'
    PCWF = 'pcwf'
    SOFT_FINGER = 'soft_finger'

    @property
    def force_dimension(self) -> int:
        """m_i, the number of contact force components of this model."""
        return _FORCE_DIMENSION[self]

    @property
    def wrench_basis(self) -> np.ndarray:
        """B_i (6 × m_i): contact force components to the wrench [f; tau] in the contact frame."""
        return _WRENCH_BASIS[self].copy()

    @property
    def normal_index(self) -> int:
        """Index of the normal force component x_i3 within x_i."""
        return 0 if self is ContactModel.FRICTIONLESS else 2

    @classmethod
    def from_name(cls, name: str) -> 'ContactModel':
        """Parse 'frictionless', 'pcwf' or 'soft_finger' (case-insensitive)."""
        if isinstance(name, ContactModel):
            return name
        if not isinstance(name, str):
            raise InvalidInputError(f'contact model must be a string, got {name!r}', name)
        try:
            return cls(name.strip().lower())
        except ValueError:
            names = ', '.join(model.value for model in cls)
            raise InvalidInputError(
                f'unknown contact model {name!r} (expected one of: {names})', name
            ) from None


_FORCE_DIMENSION = {
    ContactModel.FRICTIONLESS: 1,
    ContactModel.PCWF: 3,
    ContactModel.SOFT_FINGER: 4,
}

_WRENCH_BASIS = {
    # Normal force only: the z force row.
    ContactModel.FRICTIONLESS: np.array([[0.0], [0.0], [1.0], [0.0], [0.0], [0.0]]),
    # All three forces, no torque.
    ContactModel.PCWF: np.vstack([np.eye(3), np.zeros((3, 3))]),
    # Three forces and the torque about the normal.
    ContactModel.SOFT_FINGER: np.array(
        [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    ),
}
for _basis in _WRENCH_BASIS.values():
    _basis.setflags(write=False)


def cone_margin(force: np.ndarray, mu: float) -> float:
    """Signed distance [N] of a force (f_t1, f_t2, f_n) to the boundary of the cone eq. (3).

    Inside the cone it is (mu f_n - ||f_t||) / sqrt(1 + mu²), the distance to the cone
    surface; outside it is minus the distance to the cone (to its apex when the force lies in
    the polar cone, mu ||f_t|| + f_n <= 0).

    force: (3,) contact force [N], contact frame; mu: Coulomb friction coefficient (> 0).
    """
    tangential = math.hypot(float(force[0]), float(force[1]))
    normal = float(force[2])
    norm = math.sqrt(1.0 + mu * mu)
    if mu * tangential + normal <= 0.0 and tangential > mu * normal:
        return -math.hypot(tangential, normal)
    return (mu * normal - tangential) / norm


def _wedge_margin(normal: float, value: float, coefficient: float) -> float:
    """Signed distance in the (f_n, value / coefficient) plane to the wedge |value| <= c f_n."""
    scaled = abs(value) / coefficient
    if scaled + normal <= 0.0 and scaled > normal:
        return -math.hypot(scaled, normal)
    return (normal - scaled) / math.sqrt(2.0)


def friction_margin(
    model: ContactModel, force: np.ndarray, mu: float, torsional_friction: float = 0.0
) -> float:
    """Signed distance [N] of a contact force x_i to the boundary of its friction set F_i.

    Frictionless: f_n. PCWF: `cone_margin` (eq. (3)), exact. Soft finger: the smaller of the
    eq. (3) cone margin and the torsional margin, which is the distance to the wedge
    |tau_n| <= gamma f_n measured with the torque scaled to a force, tau_n / gamma [N]; inside
    the set this is the exact distance to its boundary in those coordinates, outside it is the
    largest single-constraint violation (a lower bound of the distance to the set).

    model: contact model; force: (m_i,) contact force [N, N·m], contact frame;
    mu: Coulomb friction coefficient; torsional_friction: gamma [m], soft finger only.
    """
    force = np.asarray(force, dtype=float)
    if force.shape != (model.force_dimension,):
        raise InvalidInputError(
            f'{model.value} contact force must have shape ({model.force_dimension},), '
            f'got {force.shape}',
            force,
        )
    if model is ContactModel.FRICTIONLESS:
        return float(force[0])
    margin = cone_margin(force[:3], mu)
    if model is ContactModel.SOFT_FINGER:
        margin = min(margin, _wedge_margin(float(force[2]), float(force[3]), torsional_friction))
    return margin


def in_friction_set(
    model: ContactModel,
    force: np.ndarray,
    mu: float,
    torsional_friction: float = 0.0,
    relative_tolerance: float = 1e-9,
) -> bool:
    """Exact membership of x_i in F_i (eq. (3)), up to `relative_tolerance` × ||x_i||.

    model: contact model; force: (m_i,) contact force [N, N·m], contact frame;
    mu: Coulomb friction coefficient; torsional_friction: gamma [m], soft finger only.
    """
    margin = friction_margin(model, force, mu, torsional_friction)
    return margin >= -relative_tolerance * float(np.linalg.norm(force))


def check_friction_coefficients(
    models: list[ContactModel], mu: np.ndarray, torsional_friction: np.ndarray
) -> None:
    """Raise InvalidInputError unless mu > 0 (PCWF, soft finger) and gamma > 0 (soft finger)."""
    for index, model in enumerate(models):
        if model is ContactModel.FRICTIONLESS:
            continue
        if not (math.isfinite(mu[index]) and mu[index] > 0.0):
            raise InvalidInputError(
                f'contact {index}: friction coefficient mu must be finite and > 0, '
                f'got {mu[index]}',
                mu,
            )
        if model is ContactModel.SOFT_FINGER and not (
            math.isfinite(torsional_friction[index]) and torsional_friction[index] > 0.0
        ):
            raise InvalidInputError(
                f'contact {index}: soft finger torsional_friction must be finite and > 0 [m], '
                f'got {torsional_friction[index]}',
                torsional_friction,
            )
