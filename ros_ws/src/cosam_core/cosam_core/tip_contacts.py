"""The hand's spherical fingertips on the object's surface, all fingers at once (paper §2.2).

The controller's blocks work on k contacts of one sample together: the contact coordinates η
of each tip from the poses (the inverse of eq. (8)), the fingertip twists of eq. (9) and the
rates of pure rolling. Each tip is a `Sphere` of its radius about its tip site (the tip
hemisphere's centre); the object is any `cosam_core.surfaces.Surface` (the model's
`ObjectModel.surface()`).

One implementation of each equation, two ways to evaluate it, chosen by the object's
surface:

* a `Sphere` about the object's origin (the ball): the closed forms of
  `cosam_core.contact_kinematics`, every contact in one numpy call;
* any other surface: `cosam_core.surface_kinematics`, one contact at a time
  (`contact_coordinates` from the object's point nearest the tip's centre, which for a
  spherical tip is the contact, so Newton's method confirms it without a step: measured on
  the egg 3.5 → 1.7 ms a sample for three contacts, capsule 3.1 → 1.2, rounded box 3.5 →
  1.2 (docs/surfaces.md); `fingertip_twist`; `rolling_contact_rates`).

For a sphere both give the same result to rounding (tests/core/test_tip_contacts.py), so
nothing here depends on which way was taken. Arrays are (k, …) for k contacts; lengths [m],
η in the charts' units and ψ [rad], twists [v; ω] (body twists, as in eq. (9)).
"""

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Optional

import numpy as np
import pinocchio as pin

from cosam_core import contact_kinematics as ck
from cosam_core import surface_kinematics as sk
from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_core.surfaces import Sphere, Surface


@lru_cache(maxsize=16)
def tip_surface(radius: float) -> Sphere:
    """The fingertip's surface: a `Sphere` of `radius` [m] about the tip site (cached)."""
    return Sphere(radius)


def closed_form(object_surface: Surface) -> bool:
    """Whether contacts on `object_surface` take `contact_kinematics`' closed forms (a
    `Sphere` about the body origin)."""
    return type(object_surface) is Sphere and object_surface.centre.tolist() == [0.0, 0.0, 0.0]


@dataclass(eq=False)
class TipContacts:
    """k contacts of spherical tips on an object's surface at one sample.

    object_surface: the object's `Surface` (body frame O); tip_radii (k,) [m]; eta (k, 5):
    (α_o, ψ, α_f) per contact, α_o in the chart of `object_patches[i]`, α_f in the tip
    sphere's (latitude, longitude) [rad]; object_patches: (k,) patch indices; gaps (k,) [m]
    along the object's normal (negative: penetration). The constructor takes these as they
    are (`measure_tip_contacts` makes them); `checked` checks them first. `gauss_frames` (the
    closed forms' frames of η) are computed once, on the first call.
    """

    object_surface: Surface
    tip_radii: np.ndarray
    eta: np.ndarray
    object_patches: tuple
    gaps: np.ndarray
    _frames: Optional[ck.GaussFrames] = field(default=None, repr=False)

    @classmethod
    def checked(
        cls,
        object_surface: Surface,
        tip_radii: np.ndarray | float,
        eta: np.ndarray,
        object_patches: Optional[tuple] = None,
        gaps: Optional[np.ndarray] = None,
    ) -> 'TipContacts':
        """Contacts given η (k, 5) on object_surface (patches: each 0 unless given; gaps 0
        [m] unless given; tip_radii [m] one for all or (k,)), checked: InvalidInputError
        naming what is wrong."""
        if not isinstance(object_surface, Surface):
            raise InvalidInputError(
                f'object_surface must be a Surface (model.object.surface()), got '
                f'{type(object_surface).__name__}',
                object_surface,
            )
        eta = np.asarray(eta, dtype=float)
        k = len(eta)
        if eta.shape != (k, 5) or not np.isfinite(eta).all():
            raise InvalidInputError(f'η must be (k, 5) finite, got shape {eta.shape}', eta)
        patches = (0,) * k if object_patches is None else tuple(object_patches)
        if len(patches) != k or not all(
            isinstance(p, (int, np.integer)) and 0 <= p < len(object_surface.patches)
            for p in patches
        ):
            raise InvalidInputError(
                f'object_patches must be {k} indices below {len(object_surface.patches)}',
                object_patches,
            )
        radii = np.array(np.broadcast_to(np.asarray(tip_radii, dtype=float), (k,)))
        if not (np.isfinite(radii).all() and (radii > 0.0).all()):
            raise InvalidInputError('tip_radii must be positive lengths [m]', tip_radii)
        gaps = np.zeros(k) if gaps is None else np.asarray(gaps, dtype=float)
        if gaps.shape != (k,) or not np.isfinite(gaps).all():
            raise InvalidInputError(f'gaps must be {k} finite lengths [m]', gaps)
        return cls(object_surface, radii, eta, tuple(int(p) for p in patches), gaps)

    def __len__(self) -> int:
        return len(self.eta)

    @property
    def closed_form(self) -> bool:
        """Whether the closed forms of `contact_kinematics` serve these contacts."""
        return closed_form(self.object_surface)

    def gauss_frames(self) -> ck.GaussFrames:
        """The `contact_kinematics.GaussFrames` of η (closed forms only), computed once."""
        if self._frames is None:
            self._frames = ck.gauss_frames(self.eta)
        return self._frames

    def contact(self, i: int) -> sk.SurfaceContact:
        """Contact i as a `surface_kinematics.SurfaceContact` (the tip's one patch: 0)."""
        return sk.SurfaceContact(self.eta[i], self.object_patches[i], 0, float(self.gaps[i]))

    def patches(self, i: int) -> tuple:
        """(object patch, tip patch) of contact i."""
        return (
            self.object_surface.patches[self.object_patches[i]],
            tip_surface(float(self.tip_radii[i])).patches[0],
        )


def measure_tip_contacts(
    T_world_object: pin.SE3,
    R_world_tips: np.ndarray,
    p_world_tips: np.ndarray,
    object_surface: Surface,
    tip_radii: np.ndarray,
    previous: Optional[TipContacts] = None,
) -> tuple:
    """(contacts `TipContacts`, points (k, 3) [m], inward normals (k, 3)) of tips near the
    object: the inverse of eq. (8) for each tip, from the object pose and the tip site frames
    R_world_tips (k, 3, 3), p_world_tips (k, 3) [m] (world frame), tip_radii (k,) [m].

    The contact is the pair of surface points joined along the common normal (for convex
    shapes the closest points, the deepest ones when they overlap); its point, midway between
    the surfaces along the normal (MuJoCo's convention), and the normal from the tip into the
    object are in the world frame. On the ball: `contact_kinematics.contact_points_of_tips`
    and `contact_coordinates_of_tips`. Otherwise `surface_kinematics.contact_coordinates`
    per tip from its default start, the object's point nearest the tip's centre (for a
    spherical tip the contact itself: Newton's method confirms it without a step), and, if
    that fails, from `previous` (the last sample's contacts, e.g.) when given;
    KinematicsError if both fail.
    """
    tip_radii = np.asarray(tip_radii, dtype=float)
    if closed_form(object_surface):
        radius = object_surface.radius
        points, normals, gaps = ck.contact_points_of_tips(
            T_world_object.translation, p_world_tips, radius, tip_radii
        )
        eta = ck.contact_coordinates_of_tips(
            T_world_object, R_world_tips, p_world_tips, radius, tip_radii
        )
        contacts = TipContacts(object_surface, tip_radii, eta, (0,) * len(eta), gaps)
        return contacts, points, normals
    k = len(p_world_tips)
    tip_radii = np.array(np.broadcast_to(tip_radii, (k,)))
    if previous is not None and (
        previous.object_surface is not object_surface or len(previous) != k
    ):
        previous = None
    eta, patches, gaps = np.empty((k, 5)), [], np.empty(k)
    points, normals = np.empty((k, 3)), np.empty((k, 3))
    for i in range(k):
        tip = tip_surface(float(tip_radii[i]))
        T_world_tip = pin.SE3(np.asarray(R_world_tips[i]), np.asarray(p_world_tips[i]))
        try:
            # From the object's point nearest the tip's centre: for a spherical tip that is
            # the contact, so Newton's method only confirms it.
            contact = sk.contact_coordinates(T_world_object, T_world_tip, object_surface, tip)
        except KinematicsError:
            if previous is None:
                raise
            contact = sk.contact_coordinates(
                T_world_object, T_world_tip, object_surface, tip, previous.contact(i)
            )
        eta[i], gaps[i] = contact.eta, contact.gap
        patches.append(contact.object_patch)
        points[i], normals[i] = sk.contact_point_and_normal(
            T_world_object, contact.eta, object_surface.patches[contact.object_patch], contact.gap
        )
    return TipContacts(object_surface, tip_radii, eta, tuple(patches), gaps), points, normals


def fingertip_twists(contacts: TipContacts, V_po: np.ndarray, eta_rates: np.ndarray) -> np.ndarray:
    """Eq. (9) solved for each fingertip: V_pf = Ad_{g_fo} V_po + J(η) η̇, (k, 6), each tip's
    body twist in its own frame [m/s, rad/s], for the object's body twist V_po (6,) and the
    contact rates η̇ (k, 5); the gaps of `contacts` are kept."""
    if contacts.closed_form:
        return ck.fingertip_twist(
            contacts.gauss_frames(),
            V_po,
            eta_rates,
            contacts.object_surface.radius,
            contacts.tip_radii,
            contacts.gaps,
        )
    eta_rates = np.asarray(eta_rates, dtype=float)
    if eta_rates.shape != contacts.eta.shape:
        raise InvalidInputError('eta_rates must be (k, 5), one row per contact', eta_rates)
    return np.array(
        [
            sk.fingertip_twist(
                contacts.eta[i], V_po, eta_rates[i], *contacts.patches(i), contacts.gaps[i]
            )
            for i in range(len(contacts))
        ]
    )


def rolling_rates(
    contacts: TipContacts, alpha_o_rate: np.ndarray, normal_spin_rate: float = 0.0
) -> np.ndarray:
    """η̇ (k, 5) of pure rolling that moves each contact on the object at α̇_o (k, 2) [chart
    units/s], with the spin ω_z [rad/s] about the normal (`rolling_contact_rates`)."""
    if contacts.closed_form:
        return ck.rolling_contact_rates(
            contacts.gauss_frames(),
            alpha_o_rate,
            normal_spin_rate,
            contacts.object_surface.radius,
            contacts.tip_radii,
        )
    alpha_o_rate = np.asarray(alpha_o_rate, dtype=float)
    if alpha_o_rate.shape != (len(contacts), 2):
        raise InvalidInputError('alpha_o_rate must be (k, 2), one row per contact', alpha_o_rate)
    return np.array(
        [
            sk.rolling_contact_rates(
                contacts.eta[i], alpha_o_rate[i], normal_spin_rate, *contacts.patches(i)
            )
            for i in range(len(contacts))
        ]
    )
