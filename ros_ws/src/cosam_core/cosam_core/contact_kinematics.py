"""Contact kinematics of a spherical fingertip on a spherical object (paper §2.2, eq. (8), (9)).

Contact coordinates η = (α_o, ψ, α_f) = (u_o, v_o, ψ, u_f, v_f) [rad], after Montana:

* Both surfaces are spheres charted by latitude u (first) and longitude v (second),
  c(u, v) = ρ (cos u cos v, cos u sin v, sin u) in the body's own frame: the object frame O
  (origin at the ball centre) for α_o, the tip site frame F (origin at the centre of the tip
  hemisphere, z along the spin axis out of the finger, x the reference direction of the hand
  MJCF) for α_f. So α_f = (0, 0) is the point r·x_F on the tip's equator about its spin axis,
  and α_o = (0, 170°) the point at longitude 170° on the ball's equator.
* The Gauss frame at (u, v) is x = east (∂c/∂v normalised), y = north (∂c/∂u normalised),
  z = outward normal. L_o is the object's Gauss frame at α_o, L_f the tip's at α_f.
* In contact z_f = −z_o, and ψ is the angle from x_f to x_o measured about z_o
  (R_{L_o L_f} = [[cos ψ, −sin ψ, 0], [−sin ψ, −cos ψ, 0], [0, 0, −1]], Murray–Li–Sastry §5.2).

So the paper's η_i = (0, 170°, 180°, 0, 0) is a tip with its spin axis along the ball's local
north (vertical for an upright ball), its x axis pointing at the ball centre, touching the ball's
equator at longitude 170°.

The contact frame of the forces (grasp map, hand Jacobian, tactile readings) is not L_f: it is
built from the contact point and normal alone (`cosam_core.grasp_map.contact_frame`), as a
tactile sensor can, with z the inward normal.

Twists are [v; ω] (Pinocchio's order). V_po, V_pf and V_fo in eq. (9) are body twists (object,
tip and object-in-tip velocities expressed in their own moving frame), as in Murray–Li–Sastry.
The gap is the distance between the two surfaces [m] (negative: penetration).
"""

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
import pinocchio as pin

from cosam_core.exceptions import InvalidInputError
from cosam_core.linalg import cross as _cross

# Latitudes this close to ±90° are chart singularities (the longitude is undefined there).
POLE_MARGIN = 1e-6
E_Z = np.array([0.0, 0.0, 1.0])
E_Z.setflags(write=False)

# Every function below that takes η takes one contact, η (5,), or a stack of them, η (k, 5)
# (the hand's fingers at once: one numpy call for all of them instead of one per finger), with
# the other per-contact arguments stacked alike; radii and gaps are scalars or (k,). Where η
# is an argument, its `GaussFrames` (computed once, `gauss_frames`) may be given instead.


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of 3-vectors: (3,) each (`cosam_core.linalg.cross`), or stacks (..., 3) broadcast
    against each other (numpy's `cross` costs ~20 µs a call on small stacks)."""
    if a.ndim == 1 and b.ndim == 1:
        return _cross(a, b)
    # Components (1, 2, 0) and (2, 0, 1) as slices of the doubled vectors.
    aa = np.concatenate((a, a), axis=-1)
    bb = np.concatenate((b, b), axis=-1)
    return aa[..., 1:4] * bb[..., 2:5] - aa[..., 2:5] * bb[..., 1:4]


def matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x for stacks: A (..., m, n), x (..., n) broadcast against each other; (..., m)."""
    return np.matvec(A, x)


def transpose(A: np.ndarray) -> np.ndarray:
    """Aᵀ of each matrix of a stack (..., m, n): (..., n, m), a view."""
    return np.swapaxes(A, -1, -2)


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angles [rad] wrapped to (−π, π]."""
    wrapped = np.mod(np.asarray(angle, dtype=float) + np.pi, 2.0 * np.pi) - np.pi
    if np.ndim(wrapped) == 0:
        return np.asarray(wrapped + 2.0 * np.pi if wrapped <= -np.pi else wrapped)
    wrapped[wrapped <= -np.pi] += 2.0 * np.pi
    return wrapped


def sphere_direction(alpha: np.ndarray) -> np.ndarray:
    """Outward unit normal of a sphere at α = (latitude, longitude) [rad], in the body frame:
    α (..., 2) to (..., 3)."""
    alpha = np.asarray(alpha, dtype=float)
    u, v = alpha[..., 0], alpha[..., 1]
    cos_u = np.cos(u)
    direction = np.empty(alpha.shape[:-1] + (3,))
    direction[..., 0] = cos_u * np.cos(v)
    direction[..., 1] = cos_u * np.sin(v)
    direction[..., 2] = np.sin(u)
    return direction


def _gauss_axes(
    sin_u: np.ndarray, cos_u: np.ndarray, sin_v: np.ndarray, cos_v: np.ndarray
) -> np.ndarray:
    """The axes of Gauss frames as rows (east, north, outward normal), (..., 3, 3): the
    transposed frames, from the sines and cosines of the latitudes u and longitudes v (each
    (...,)); rows, so that each axis is a contiguous vector."""
    axes = np.empty(np.shape(sin_u) + (3, 3))
    axes[..., 0, 0] = -sin_v
    axes[..., 0, 1] = cos_v
    axes[..., 0, 2] = 0.0
    minus_sin_u = -sin_u
    axes[..., 1, 0] = minus_sin_u * cos_v
    axes[..., 1, 1] = minus_sin_u * sin_v
    axes[..., 1, 2] = cos_u
    axes[..., 2, 0] = cos_u * cos_v
    axes[..., 2, 1] = cos_u * sin_v
    axes[..., 2, 2] = sin_u
    return axes


def _coordinates_first(values: np.ndarray) -> np.ndarray:
    """A contiguous copy of (..., n) with the last axis first, (n, ...)."""
    if values.ndim <= 2:
        return values.T.copy()
    return np.moveaxis(values, -1, 0).copy()


def sphere_gauss_frame(alpha: np.ndarray) -> np.ndarray:
    """Gauss frame at α = (u, v) [rad]: columns east, north, outward normal (3×3 rotation);
    α (..., 2) to (..., 3, 3)."""
    angles = _coordinates_first(np.asarray(alpha, dtype=float))  # (2, ...)
    s, c = np.sin(angles), np.cos(angles)
    return _gauss_axes(s[0], c[0], s[1], c[1]).mT


def sphere_coordinates(direction: np.ndarray) -> np.ndarray:
    """(latitude, longitude) [rad] of a non-zero direction in a body frame: (..., 3) to
    (..., 2)."""
    d = np.asarray(direction, dtype=float)
    norm = np.sqrt(np.vecdot(d, d))
    if not (
        math.isfinite(np.add.reduce(norm, axis=None)) and np.minimum.reduce(norm, axis=None) > 0.0
    ):
        raise InvalidInputError('direction must be finite and non-zero', d)
    d = d / norm[..., None]
    coordinates = np.empty(d.shape[:-1] + (2,))
    coordinates[..., 0] = np.arcsin(np.minimum(np.maximum(d[..., 2], -1.0), 1.0))
    coordinates[..., 1] = np.arctan2(d[..., 1], d[..., 0])
    return coordinates


def _checked_eta(eta: np.ndarray) -> np.ndarray:
    eta = np.asarray(eta, dtype=float)
    if eta.ndim == 0 or eta.shape[-1] != 5 or not math.isfinite(np.add.reduce(eta, axis=None)):
        raise InvalidInputError(f'η must be 5 finite angles [rad], got {eta!r}', eta)
    if np.maximum.reduce(np.abs(eta[..., 0:4:3]), axis=None) > np.pi / 2 - POLE_MARGIN:
        raise InvalidInputError('contact latitude at a chart pole (±90°)', eta)
    return eta


def _checked_radii(object_radius: float, tip_radius: float | np.ndarray) -> None:
    for name, value in (('object_radius', object_radius), ('tip_radius', tip_radius)):
        if isinstance(value, (float, int)):
            valid = math.isfinite(value) and value > 0.0
        else:
            value = np.asarray(value, dtype=float)
            valid = bool(
                math.isfinite(np.add.reduce(value, axis=None))
                and np.minimum.reduce(value, axis=None) > 0.0
            )
        if not valid:
            raise InvalidInputError(f'{name} must be a positive length [m], got {value}', value)


@dataclass(frozen=True)
class GaussFrames:
    """Contact coordinates η (..., 5) [rad] with the frames the kinematics of eq. (8), (9)
    build on them, computed once (`gauss_frames`) for every function of η at one sample.

    R_o_Lo, R_f_Lf: (..., 3, 3) the Gauss frames of the object at α_o and of the tip at α_f
    (columns east, north, outward normal, in the object and tip frames); R_o_Lf = R_o_Lo R(ψ)
    and R_o_f = R_o_Lf R_f_Lfᵀ, the tip's contact frame and the tip in the object frame;
    sin, cos: (5, ...) of each coordinate of η, coordinate first.
    """

    eta: np.ndarray
    R_o_Lo: np.ndarray
    R_f_Lf: np.ndarray
    R_o_Lf: np.ndarray
    R_o_f: np.ndarray
    sin: np.ndarray
    cos: np.ndarray


def gauss_frames(eta: np.ndarray | GaussFrames) -> GaussFrames:
    """The `GaussFrames` of contact coordinates η (5,) or (k, 5) [rad] (checked: finite, off
    the chart poles); frames given are returned as they are."""
    if isinstance(eta, GaussFrames):
        return eta
    eta = _checked_eta(eta)
    angles = _coordinates_first(eta)  # (5, ...): each coordinate contiguous
    s, c = np.sin(angles), np.cos(angles)
    # Both surfaces at once: (u_o, u_f) and (v_o, v_f).
    axes = _gauss_axes(s[0:4:3], c[0:4:3], s[1:5:3], c[1:5:3])
    R_o_Lo, R_f_Lf = axes[0].mT, axes[1].mT
    # R_{L_o L_f}(ψ): the tip's contact frame in the object's (z_f = −z_o).
    psi = np.zeros(eta.shape[:-1] + (3, 3))
    psi[..., 0, 0] = c[2]
    psi[..., 0, 1] = psi[..., 1, 0] = -s[2]
    psi[..., 1, 1] = -c[2]
    psi[..., 2, 2] = -1.0
    R_o_Lf = R_o_Lo @ psi
    return GaussFrames(eta, R_o_Lo, R_f_Lf, R_o_Lf, R_o_Lf @ axes[1], s, c)


def _distance(
    frames: GaussFrames,
    object_radius: float,
    tip_radius: float | np.ndarray,
    gap: float | np.ndarray,
) -> np.ndarray:
    """The centre distance R + r + gap [m] of checked radii: (...,) or a scalar (0-d), which
    broadcasts against the contacts."""
    return np.asarray(object_radius + np.asarray(tip_radius) + gap)


def relative_poses(
    eta: np.ndarray | GaussFrames,
    object_radius: float,
    tip_radius: float | np.ndarray,
    gap: float | np.ndarray = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """g_of(η) = T_object_tip as arrays: (R_o_f (..., 3, 3), p_o_f (..., 3) [m]) for contact
    coordinates η (..., 5) [rad]; object_radius R, tip_radius r, gap: distance between the
    surfaces (negative: penetration) [m], r and gap scalars or (...,)."""
    frames = gauss_frames(eta)
    _checked_radii(object_radius, tip_radius)
    distance = _distance(frames, object_radius, tip_radius, gap)
    return frames.R_o_f, distance[..., None] * frames.R_o_Lo[..., :, 2]


def relative_pose(
    eta: np.ndarray, object_radius: float, tip_radius: float, gap: float = 0.0
) -> pin.SE3:
    """g_of(η) = T_object_tip: the tip frame in the object frame for contact coordinates η.

    eta: (u_o, v_o, ψ, u_f, v_f) [rad]; object_radius R, tip_radius r [m]; gap: distance
    between the surfaces [m] (negative: penetration). g_fo of eq. (8) is its inverse.
    """
    frames = gauss_frames(eta)
    if frames.eta.shape != (5,):
        raise InvalidInputError(f'η of one contact is 5 angles [rad], got {frames.eta.shape}', eta)
    R_o_f, p_o_f = relative_poses(frames, object_radius, tip_radius, gap)
    return pin.SE3(R_o_f, p_o_f)


def tip_pose_from_contact(
    T_world_object: pin.SE3,
    eta: np.ndarray,
    object_radius: float,
    tip_radius: float,
    gap: float = 0.0,
) -> pin.SE3:
    """T_world_tip = g_po · g_of(η) (closure (8) solved for the tip). Lengths [m], angles [rad]."""
    return T_world_object * relative_pose(eta, object_radius, tip_radius, gap)


def contact_coordinates_of_tips(
    T_world_object: pin.SE3,
    R_world_tips: np.ndarray,
    p_world_tips: np.ndarray,
    object_radius: float,
    tip_radii: float | np.ndarray,
) -> np.ndarray:
    """η (..., 5) [rad] of spherical tips near a spherical object (`contact_coordinates` for
    a stack of tips): R_world_tips (..., 3, 3) and p_world_tips (..., 3) [m] the tip site
    frames, tip_radii scalar or (...,) [m]."""
    _checked_radii(object_radius, tip_radii)
    R_world_object = T_world_object.rotation
    R_o_f = R_world_object.T @ R_world_tips
    p_o_f = (np.asarray(p_world_tips, dtype=float) - T_world_object.translation) @ R_world_object
    # The contact lies on the line of centres: the direction n_o of the tip centre from the
    # ball's gives α_o; seen from the tip, −n_o gives α_f.
    alpha_o = sphere_coordinates(p_o_f)
    n_o = p_o_f / np.sqrt(np.vecdot(p_o_f, p_o_f))[..., None]
    n_f = -matvec(R_o_f.mT, n_o)
    alpha_f = sphere_coordinates(n_f)
    # ψ from the x axes of L_o and L_f, the east directions (−sin v, cos v, 0) at α_o and α_f:
    # along (−d_y, d_x, 0) for each direction d (scaled by cos u > 0, which atan2 ignores).
    x_o = np.zeros(n_o.shape)
    x_o[..., 0] = -n_o[..., 1]
    x_o[..., 1] = n_o[..., 0]
    east_f = np.zeros(n_f.shape)
    east_f[..., 0] = -n_f[..., 1]
    east_f[..., 1] = n_f[..., 0]
    x_f = matvec(R_o_f, east_f)
    eta = np.empty(alpha_o.shape[:-1] + (5,))
    eta[..., 0:2] = alpha_o
    eta[..., 2] = np.arctan2(np.vecdot(n_o, cross(x_f, x_o)), np.vecdot(x_f, x_o))
    eta[..., 3:5] = alpha_f
    # arcsin and arctan2 are within [−π, π] already; −π is π in (−π, π].
    eta[eta == -np.pi] = np.pi
    return eta


def contact_coordinates(
    T_world_object: pin.SE3, T_world_tip: pin.SE3, object_radius: float, tip_radius: float
) -> np.ndarray:
    """η = (u_o, v_o, ψ, u_f, v_f) [rad] of a spherical tip near a spherical object.

    T_world_object: object frame (origin at the ball centre); T_world_tip: tip site frame
    (origin at the tip-hemisphere centre); radii [m]. The contact is along the line of centres,
    so η is defined whether or not the surfaces touch (see contact_gap). Angles in (−π, π].
    """
    return contact_coordinates_of_tips(
        T_world_object, T_world_tip.rotation, T_world_tip.translation, object_radius, tip_radius
    )


def contact_points_of_tips(
    p_world_object: np.ndarray,
    p_world_tips: np.ndarray,
    object_radius: float,
    tip_radii: float | np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(points (..., 3) [m], inward normals (..., 3), gaps (...) [m]) of spherical tips with
    centres p_world_tips (..., 3) [m] on the ball centred at p_world_object (3,) [m], all in
    the world frame; tip_radii scalar or (...,) [m].

    A point lies on the line of centres, midway between the two surfaces (MuJoCo's convention
    when they overlap); the normal points from the tip into the object; the gap is the signed
    distance between the surfaces (negative: penetration). The contact frame built on them is
    `cosam_core.grasp_map.contact_frame`.
    """
    _checked_radii(object_radius, tip_radii)
    outward = np.asarray(p_world_tips, dtype=float) - p_world_object
    distance = np.sqrt(np.vecdot(outward, outward))
    if not (
        math.isfinite(np.add.reduce(distance, axis=None))
        and np.minimum.reduce(distance, axis=None) > 0.0
    ):
        raise InvalidInputError('tip and object centres coincide or are not finite', distance)
    outward = outward / distance[..., None]
    gap = distance - object_radius - np.asarray(tip_radii, dtype=float)
    points = p_world_object + (object_radius + 0.5 * gap)[..., None] * outward
    return points, -outward, gap


def contact_gap(
    T_world_object: pin.SE3, T_world_tip: pin.SE3, object_radius: float, tip_radius: float
) -> float:
    """Signed distance between the ball and the tip sphere [m] (negative: penetration)."""
    return float(
        contact_points_of_tips(
            T_world_object.translation, T_world_tip.translation, object_radius, tip_radius
        )[2]
    )


def contact_point_and_normal(
    T_world_object: pin.SE3, T_world_tip: pin.SE3, object_radius: float, tip_radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """(point, inward normal), both (3,) in the world frame, of a spherical tip on the ball
    (`contact_points_of_tips` for one tip). Radii [m]."""
    point, normal, _ = contact_points_of_tips(
        T_world_object.translation, T_world_tip.translation, object_radius, tip_radius
    )
    return point, normal


def relative_pose_jacobian(
    eta: np.ndarray | GaussFrames,
    object_radius: float,
    tip_radius: float | np.ndarray,
    gap: float | np.ndarray = 0.0,
) -> np.ndarray:
    """6×5 body Jacobian of g_of(η): the tip's body twist relative to the object is J·η̇.

    Lengths [m]; twist [v; ω] in the tip frame per unit rate of each coordinate of η; η (5,)
    gives (6, 5), η (k, 5) gives (k, 6, 5).
    """
    frames = gauss_frames(eta)
    _checked_radii(object_radius, tip_radius)
    return _relative_pose_jacobian(frames, _distance(frames, object_radius, tip_radius, gap))


def _relative_pose_jacobian(frames: GaussFrames, distance: np.ndarray) -> np.ndarray:
    """relative_pose_jacobian of `GaussFrames` for the centre distance R + r + gap [m] (...,);
    (..., 6, 5) [m/rad; rad/rad]."""
    R_o_Lo = frames.R_o_Lo
    east_o = R_o_Lo[..., :, 0]
    shape = frames.eta.shape[:-1]
    # Object-frame velocities per unit rate: u_o moves the tip centre north on the sphere of
    # radius R + r + gap and turns L_o about -east; v_o moves it east and turns L_o about the
    # object's polar axis; ψ turns the tip about -z_o.
    columns = np.empty(shape + (3, 5))
    columns[..., 0] = distance[..., None] * R_o_Lo[..., :, 1]
    columns[..., 1] = (distance * frames.cos[0])[..., None] * east_o
    columns[..., 2] = -east_o
    columns[..., 3] = E_Z
    columns[..., 4] = -R_o_Lo[..., :, 2]
    in_tip = frames.R_o_f.mT @ columns
    J = np.zeros(shape + (6, 5))
    J[..., 0:3, 0:2] = in_tip[..., 0:2]
    J[..., 3:6, 0:3] = in_tip[..., 2:5]
    # α_f: the tip's own Gauss frame turns (about -east_f for u_f, the tip's z for v_f), and the
    # tip turns the opposite way relative to it.
    J[..., 3:6, 3] = frames.R_f_Lf[..., :, 0]
    J[..., 5, 4] = -1.0
    return J


def contact_velocity_map(
    eta: np.ndarray, object_radius: float, tip_radius: float, gap: float = 0.0
) -> np.ndarray:
    """T(η) of eq. (9): 6×5 map from η̇ to V_fo, the body twist of g_fo = g_of⁻¹.

    Lengths [m]. Uses V_{g⁻¹} = −Ad_g V_g for body twists.
    """
    T_o_f = relative_pose(eta, object_radius, tip_radius, gap)
    return -T_o_f.action @ relative_pose_jacobian(eta, object_radius, tip_radius, gap)


def contact_rates(
    eta: np.ndarray | GaussFrames,
    V_of_tip: np.ndarray,
    object_radius: float,
    tip_radius: float | np.ndarray,
    gap: float | np.ndarray = 0.0,
) -> np.ndarray:
    """η̇ [rad/s] for a relative motion of the tip with respect to the object (rolling or sliding).

    V_of_tip: body twist [v; ω] of the tip relative to the object, in the tip frame [m/s, rad/s]
    (g_of⁻¹ ġ_of), (6,) for η (5,) or (k, 6) for η (k, 5). Its component along the normal only
    changes the gap, not η. Closed-form inverse of relative_pose_jacobian (Montana's equations
    for two spheres).
    """
    frames = gauss_frames(eta)
    V = np.asarray(V_of_tip, dtype=float)
    if V.shape != frames.eta.shape[:-1] + (6,) or not math.isfinite(np.add.reduce(V, axis=None)):
        raise InvalidInputError('V_of_tip must be a finite twist (6,) per contact', V)
    _checked_radii(object_radius, tip_radius)
    # [v, ω] both to the object frame in one product.
    in_object = frames.R_o_f @ V.reshape(V.shape[:-1] + (2, 3)).mT
    return _contact_rates(
        frames,
        in_object[..., 0],
        in_object[..., 1],
        _distance(frames, object_radius, tip_radius, gap),
    )


def _contact_rates(
    frames: GaussFrames, p_dot: np.ndarray, omega: np.ndarray, distance: np.ndarray
) -> np.ndarray:
    """contact_rates of `GaussFrames` given the tip centre's velocity p_dot [m/s] and its
    angular velocity ω relative to the object [rad/s], both in the object frame (..., 3), and
    the centre distance R + r + gap [m] (...,); η̇ (..., 5) [rad/s]."""
    east_o = frames.R_o_Lo[..., :, 0]
    u_o_dot = np.vecdot(frames.R_o_Lo[..., :, 1], p_dot) / distance
    v_o_dot = np.vecdot(east_o, p_dot) / (distance * frames.cos[0])
    omega_Lo = v_o_dot[..., None] * E_Z - u_o_dot[..., None] * east_o
    # v_f ẑ − u_f east_f − ψ̇ n_f = R_ofᵀ (Ω_Lo − ω), read off in the tip's Gauss frame at α_f.
    a = matvec(frames.R_o_Lf.mT, omega_Lo - omega)
    rates = np.empty(frames.eta.shape)
    rates[..., 0] = u_o_dot
    rates[..., 1] = v_o_dot
    rates[..., 4] = a[..., 1] / frames.cos[3]
    rates[..., 2] = rates[..., 4] * frames.sin[3] - a[..., 2]
    rates[..., 3] = -a[..., 0]
    return rates


def montana_contact_rates(
    eta: np.ndarray,
    sliding_velocity: np.ndarray,
    angular_velocity: np.ndarray,
    object_radius: float,
    tip_radius: float,
) -> np.ndarray:
    """Montana's contact equations: η̇ [rad/s] from the relative motion at the contact.

    sliding_velocity: (v_x, v_y) [m/s], velocity of the tip's material point at the contact
    relative to the object's, in L_f (zero for rolling); angular_velocity: (ω_x, ω_y, ω_z)
    [rad/s] of the tip relative to the object, in L_f (ω_z: twist about the normal, free for a
    point contact). Surfaces in contact (v_z = 0). Radii [m].
    """
    eta = _checked_eta(eta)
    v_slide = np.asarray(sliding_velocity, dtype=float)
    omega = np.asarray(angular_velocity, dtype=float)
    if v_slide.shape != (2,) or omega.shape != (3,):
        raise InvalidInputError('sliding_velocity must be (2,), angular_velocity (3,)')
    R_f_Lf = sphere_gauss_frame(eta[3:5])
    omega_tip = R_f_Lf @ omega
    # Tip-centre velocity = contact-point velocity + ω × (−r z_f).
    v_contact = R_f_Lf @ np.array([v_slide[0], v_slide[1], 0.0])
    v_centre = v_contact + cross(omega_tip, -tip_radius * R_f_Lf[:, 2])
    return contact_rates(eta, np.concatenate([v_centre, omega_tip]), object_radius, tip_radius)


def rolling_contact_rates(
    eta: np.ndarray | GaussFrames,
    alpha_o_rate: np.ndarray,
    normal_spin_rate: float | np.ndarray,
    object_radius: float | np.ndarray,
    tip_radius: float | np.ndarray,
) -> np.ndarray:
    """η̇ [rad/s] of a pure rolling motion that moves the contact on the object at α̇_o.

    alpha_o_rate: (u̇_o, v̇_o) [rad/s]; normal_spin_rate: ω_z [rad/s], the tip's spin about the
    contact normal (free under a point contact). Rolling fixes the other rates: the relative
    angular velocity must be ω = z_o × ṗ / r for the tip centre velocity ṗ the contact motion
    needs. Radii [m]. For k contacts: η (k, 5), α̇_o (k, 2), ω_z, R and r scalars or (k,).
    """
    frames = gauss_frames(eta)
    rate = np.asarray(alpha_o_rate, dtype=float)
    spin = np.asarray(normal_spin_rate, dtype=float)
    if rate.shape != frames.eta.shape[:-1] + (2,) or not math.isfinite(
        np.add.reduce(rate, axis=None) + np.add.reduce(spin, axis=None)
    ):
        raise InvalidInputError('alpha_o_rate must be (2,) finite, normal_spin_rate finite')
    _checked_radii(object_radius, tip_radius)
    tip_radius = np.asarray(tip_radius, dtype=float)
    R_o_Lo = frames.R_o_Lo
    east_o, north_o, n_o = R_o_Lo[..., :, 0], R_o_Lo[..., :, 1], R_o_Lo[..., :, 2]
    distance = _distance(frames, object_radius, tip_radius, 0.0)
    p_dot = distance[..., None] * (
        rate[..., 0:1] * north_o + (rate[..., 1] * frames.cos[0])[..., None] * east_o
    )
    # Rolling (no slip at the contact): ṗ = r ω × n_o  ⇔  ω_tangent = n_o × ṗ / r.
    omega_o = cross(n_o, p_dot) / tip_radius[..., None] - spin[..., None] * n_o
    return _contact_rates(frames, p_dot, omega_o, distance)


def fingertip_twist(
    eta: np.ndarray | GaussFrames,
    V_po: np.ndarray,
    eta_rate: np.ndarray,
    object_radius: float,
    tip_radius: float | np.ndarray,
    gap: float | np.ndarray = 0.0,
) -> np.ndarray:
    """Eq. (9) solved for the fingertip: V_pf = Ad_{g_fo} (V_po − T(η) η̇).

    V_po: object body twist [m/s, rad/s] (object frame); eta_rate: desired η̇ [rad/s];
    radii and gap [m]. Returns the tip body twist V_pf (tip frame) that realises both.
    For k fingertips: η and η̇ (k, 5), r and gap scalars or (k,); V_pf (k, 6).
    """
    frames = gauss_frames(eta)
    V_po = np.asarray(V_po, dtype=float)
    eta_rate = np.asarray(eta_rate, dtype=float)
    if V_po.shape != (6,) or eta_rate.shape != frames.eta.shape:
        raise InvalidInputError('V_po must be (6,), eta_rate (5,) per contact')
    if not math.isfinite(np.add.reduce(V_po) + np.add.reduce(eta_rate, axis=None)):
        raise InvalidInputError('V_po and eta_rate must be finite')
    _checked_radii(object_radius, tip_radius)
    distance = _distance(frames, object_radius, tip_radius, gap)
    J = _relative_pose_jacobian(frames, distance)
    # T(η) = −Ad_{g_of} J (contact_velocity_map), so Ad_{g_fo} (V_po − T η̇) = Ad_{g_fo} V_po + J η̇,
    # with g_fo = (R_ofᵀ, p_fo), Ad_g [v; ω] = [R v + p × R ω; R ω]; the object's centre seen
    # from the tip is p_fo = (R + r + gap) n_f, along the tip's normal at α_f.
    in_tip = frames.R_o_f.mT @ V_po.reshape(2, 3).T  # [R_fo v, R_fo ω] (..., 3, 2)
    omega = in_tip[..., 1]
    twist = matvec(J, eta_rate)
    twist[..., 0:3] += in_tip[..., 0] + cross(
        distance[..., None] * frames.R_f_Lf[..., :, 2], omega
    )
    twist[..., 3:6] += omega
    return twist


def closure_residual(
    T_world_object: pin.SE3,
    T_world_tip: pin.SE3 | Sequence[pin.SE3],
    eta: np.ndarray,
    object_radius: float,
    tip_radius: float | np.ndarray,
    gap: float | np.ndarray = 0.0,
) -> np.ndarray:
    """Closure constraint (8) as a residual: log6((g_pf g_fo(η))⁻¹ g_po) [m, rad], zero when met.

    T_world_object = g_po, T_world_tip = g_pf (palm = world frame); radii and gap [m]. For k
    contacts: k tip poses, η (k, 5), r and gap scalars or (k,); the residuals (k, 6).
    """
    R_o_f, p_o_f = relative_poses(eta, object_radius, tip_radius, gap)
    one = R_o_f.ndim == 2
    tips = (T_world_tip,) if one and isinstance(T_world_tip, pin.SE3) else T_world_tip
    if isinstance(tips, pin.SE3) or len(tips) != (1 if one else len(R_o_f)):
        raise InvalidInputError('one tip pose per contact', T_world_tip)
    residuals = np.array(
        [
            pin.log6(pin.SE3(R, p) * tip.actInv(T_world_object)).vector
            for R, p, tip in zip(R_o_f.reshape(-1, 3, 3), p_o_f.reshape(-1, 3), tips, strict=True)
        ]
    )
    return residuals[0] if one else residuals
