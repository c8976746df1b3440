"""Contact kinematics of any two surfaces (paper §2.2, eq. (8), (9)), after Montana (1988) and
Murray–Li–Sastry ch. 5.

Contact coordinates η = (α_o, ψ, α_f) (5,): α_o on a patch of the object's surface (object
frame O), α_f on a patch of the tip's (tip frame F), each in its chart's units
(`cosam_core.surfaces`), ψ [rad] as in `cosam_core.contact_kinematics`: in contact
z_f = −z_o and R_{L_o L_f} = R_ψ = [[cos ψ, −sin ψ, 0], [−sin ψ, −cos ψ, 0], [0, 0, −1]]
(Murray–Li–Sastry §5.2), L_o and L_f the Gauss frames of the two patches. The gap [m] is the
distance between the surfaces along z_o (negative: penetration). For two `Sphere`s each
function here that has a namesake in contact_kinematics equals it to rounding
(tests/core/test_surface_kinematics.py).

Eq. (8), the relative pose (`relative_pose`):
    g_of(η) = g_{O L_o}(α_o) · g_{L_o L_f}(ψ, gap) · g_{F L_f}(α_f)⁻¹,
    g_{O L_o} = (E_o(α_o), c_o(α_o)), g_{L_o L_f} = (R_ψ, gap e_z), g_{F L_f} = (E_f, c_f).

Its velocity (`relative_pose_jacobian`): the body twist of g_of (tip relative to object, in F)
    V = Ad_{g_{F L_f}} (Ad_{g_{L_o L_f}}⁻¹ W_o α̇_o + [−ġ e_z; ψ̇ e_z] − W_f α̇_f),
where W α̇ = [M α̇; 0; −(K M α̇)_y; (K M α̇)_x; T M α̇] is the body twist of a Gauss frame that
moves with the contact point (the definitions of M, K and T make it so).

Montana's contact equations (`montana_contact_rates`), in contact (gap 0), for the relative
motion of the tip with respect to the object at the contact, in L_f: sliding velocity
(v_x, v_y) (v_z = 0) and angular velocity (ω_x, ω_y, ω_z):
    α̇_f = M_f⁻¹ (K_f + K̃_o)⁻¹ ([−ω_y, ω_x]ᵀ − K̃_o [v_x, v_y]ᵀ)
    α̇_o = M_o⁻¹ R_ψ (K_f + K̃_o)⁻¹ ([−ω_y, ω_x]ᵀ + K_f [v_x, v_y]ᵀ)
    ψ̇ = ω_z + T_f M_f α̇_f + T_o M_o α̇_o,
with R_ψ = [[cos ψ, −sin ψ], [−sin ψ, −cos ψ]] and K̃_o = R_ψ K_o R_ψ: Montana's equations as
in Murray–Li–Sastry ch. 5, where M = diag(‖c_u‖, ‖c_v‖); here M is the general metric of the
interface, so non-orthogonal charts need no change. They are the tangential rows of the
velocity equation above solved for η̇ (v_xy = R_ψ M_o α̇_o − M_f α̇_f and the normal's turn).
K_f + K̃_o must be invertible: two flat patches (or a cylinder on a plane along its axis)
touch along a region, and the contact point is not determined by the motion.

Pure rolling (`rolling_contact_rates`, the controller's case v = 0): α̇_f = M_f⁻¹ R_ψ M_o α̇_o,
ψ̇ = ω_z + T_f M_f α̇_f + T_o M_o α̇_o, the angular velocity (ω_x, ω_y) then following from
Montana's first two equations.

Twists are [v; ω] (Pinocchio's order); V_po, V_pf are body twists, as in contact_kinematics.
One contact per call.
"""

from dataclasses import dataclass
import math

import numpy as np
import pinocchio as pin

from cosam_core.contact_kinematics import wrap_angle
from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_core.surfaces import PatchGeometry, Sphere, Surface, SurfacePatch
from cosam_core.surfaces.base import checked_vector

# Largest condition number of K_f + K̃_o (or of the 6×6 closure Jacobian) treated as regular.
MAX_CONDITION = 1e12
# Default closure tolerance of contact_coordinates: ‖log6(g_of(η)⁻¹ g)‖ [m, rad].
CLOSURE_TOLERANCE = 1e-12
# Newton iterations of contact_coordinates, and step halvings within one.
MAX_NEWTON_ITERATIONS = 50
MAX_STEP_HALVINGS = 30
# Alternations between the two surfaces for contact_coordinates' first guess.
INITIAL_ALTERNATIONS = 3

_E_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class SurfaceContact:
    """A contact on two surfaces: η (5,) = (α_o, ψ, α_f) [chart units, rad], the patch
    indices on the object's and the tip's surface, the gap [m], and the Newton iterations
    `contact_coordinates` took to find it (0 for a contact made otherwise)."""

    eta: np.ndarray
    object_patch: int = 0
    tip_patch: int = 0
    gap: float = 0.0
    iterations: int = 0


def _checked_patches(object_patch: SurfacePatch, tip_patch: SurfacePatch) -> None:
    for name, patch in (('object_patch', object_patch), ('tip_patch', tip_patch)):
        if not isinstance(patch, SurfacePatch):
            raise InvalidInputError(
                f'{name} must be a SurfacePatch (e.g. surface.patches[i]), got {patch!r}', patch
            )


def _checked_gap(gap: float) -> float:
    if not math.isfinite(gap):
        raise InvalidInputError(f'gap must be a finite length [m], got {gap!r}', gap)
    return float(gap)


def _psi_rotation(psi: float) -> np.ndarray:
    """R_{L_o L_f}(ψ) (3×3)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [-s, -c, 0.0], [0.0, 0.0, -1.0]])


def _geometries(
    eta: np.ndarray, object_patch: SurfacePatch, tip_patch: SurfacePatch
) -> tuple[PatchGeometry, PatchGeometry, np.ndarray]:
    """(object geometry at α_o, tip geometry at α_f, R_ψ) of η (5,)."""
    _checked_patches(object_patch, tip_patch)
    eta = checked_vector(eta, 5, 'η')
    return object_patch.geometry(eta[0:2]), tip_patch.geometry(eta[3:5]), _psi_rotation(eta[2])


def _relative_pose(go: PatchGeometry, gf: PatchGeometry, R_psi: np.ndarray, gap: float) -> pin.SE3:
    R_o_f = go.frame @ R_psi @ gf.frame.T
    return pin.SE3(R_o_f, go.point + gap * go.frame[:, 2] - R_o_f @ gf.point)


def _frame_twists(g: PatchGeometry) -> np.ndarray:
    """W (6×2): body twist [v; ω] of the Gauss frame (in itself) per unit α̇ (see module)."""
    KM = g.curvature @ g.metric
    W = np.zeros((6, 2))
    W[0:2] = g.metric
    W[3] = -KM[1]
    W[4] = KM[0]
    W[5] = g.torsion @ g.metric
    return W


def _extended_jacobian(
    go: PatchGeometry, gf: PatchGeometry, R_psi: np.ndarray, gap: float
) -> np.ndarray:
    """6×6 body Jacobian of g_of in (α_o, ψ, α_f, gap): tip twist in F per unit rate."""
    W_o = _frame_twists(go)
    J = np.zeros((6, 6))
    omega_o = R_psi @ W_o[3:6]
    # Ad of g_{L_o L_f}⁻¹ = (R_ψ, gap e_z)⁻¹: R_ψ is symmetric and R_ψ e_z = −e_z.
    J[0:3, 0:2] = R_psi @ W_o[0:3] + gap * np.array([-omega_o[1], omega_o[0], [0.0, 0.0]])
    J[3:6, 0:2] = omega_o
    J[5, 2] = 1.0
    J[:, 3:5] = -_frame_twists(gf)
    J[2, 5] = -1.0
    # Ad of g_{F L_f} = (E_f, c_f): from L_f at the tip's contact point to F.
    E_f = gf.frame
    omega = E_f @ J[3:6]
    linear = E_f @ J[0:3] + pin.skew(gf.point) @ omega
    return np.vstack([linear, omega])


def _checked_solve(A: np.ndarray, b: np.ndarray, what: str) -> np.ndarray:
    if not np.isfinite(A).all() or np.linalg.cond(A) > MAX_CONDITION:
        raise KinematicsError(f'{what} is singular: the contact point is not determined', A)
    return np.linalg.solve(A, b)


def relative_pose(
    eta: np.ndarray, object_patch: SurfacePatch, tip_patch: SurfacePatch, gap: float = 0.0
) -> pin.SE3:
    """Eq. (8): g_of(η) = T_object_tip, the tip frame in the object frame.

    eta: (α_o, ψ, α_f) [chart units, rad]; object_patch, tip_patch: the charts of α_o and
    α_f; gap: distance between the surfaces along the object's normal [m]. g_fo is its inverse.
    """
    go, gf, R_psi = _geometries(eta, object_patch, tip_patch)
    return _relative_pose(go, gf, R_psi, _checked_gap(gap))


def tip_pose_from_contact(
    T_world_object: pin.SE3,
    eta: np.ndarray,
    object_patch: SurfacePatch,
    tip_patch: SurfacePatch,
    gap: float = 0.0,
) -> pin.SE3:
    """T_world_tip = g_po · g_of(η) (closure (8) solved for the tip). gap [m]."""
    return T_world_object * relative_pose(eta, object_patch, tip_patch, gap)


def contact_point_and_normal(
    T_world_object: pin.SE3, eta: np.ndarray, object_patch: SurfacePatch, gap: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """(point, inward normal), both (3,) in the world frame: the point midway between the
    surfaces along the object's normal at α_o (MuJoCo's convention when they overlap), the
    normal from the tip into the object, as `contact_kinematics.contact_point_and_normal`."""
    g = object_patch.geometry(checked_vector(eta, 5, 'η')[0:2])
    normal = g.frame[:, 2]
    point = T_world_object.act(g.point + 0.5 * _checked_gap(gap) * normal)
    return point, -(T_world_object.rotation @ normal)


def relative_pose_jacobian(
    eta: np.ndarray, object_patch: SurfacePatch, tip_patch: SurfacePatch, gap: float = 0.0
) -> np.ndarray:
    """6×5 body Jacobian of g_of(η): the tip's body twist relative to the object is J·η̇.

    Twist [v; ω] in the tip frame [m/s, rad/s] per unit rate of each coordinate of η (the
    velocity equation in the module docstring); gap [m].
    """
    go, gf, R_psi = _geometries(eta, object_patch, tip_patch)
    return _extended_jacobian(go, gf, R_psi, _checked_gap(gap))[:, 0:5]


def contact_velocity_map(
    eta: np.ndarray, object_patch: SurfacePatch, tip_patch: SurfacePatch, gap: float = 0.0
) -> np.ndarray:
    """T(η) of eq. (9): 6×5 map from η̇ to V_fo, the body twist of g_fo = g_of⁻¹.

    Uses V_{g⁻¹} = −Ad_g V_g for body twists; gap [m].
    """
    T_o_f = relative_pose(eta, object_patch, tip_patch, gap)
    return -T_o_f.action @ relative_pose_jacobian(eta, object_patch, tip_patch, gap)


def contact_rates(
    eta: np.ndarray,
    V_of_tip: np.ndarray,
    object_patch: SurfacePatch,
    tip_patch: SurfacePatch,
    gap: float = 0.0,
) -> np.ndarray:
    """η̇ for a relative motion of the tip with respect to the object (rolling or sliding).

    V_of_tip: body twist [v; ω] of the tip relative to the object, in the tip frame
    [m/s, rad/s] (g_of⁻¹ ġ_of). Solves the velocity equation of (8) with the gap rate as the
    sixth unknown (the normal motion only changes the gap); at gap 0 this is Montana's
    equations (`montana_contact_rates`). Returns η̇ [chart units/s, rad/s]; KinematicsError
    where K_f + K̃_o is singular.
    """
    V = checked_vector(V_of_tip, 6, 'V_of_tip')
    go, gf, R_psi = _geometries(eta, object_patch, tip_patch)
    J = _extended_jacobian(go, gf, R_psi, _checked_gap(gap))
    return _checked_solve(J, V, 'the closure Jacobian (relative curvature K_f + K̃_o)')[0:5]


def montana_contact_rates(
    eta: np.ndarray,
    sliding_velocity: np.ndarray,
    angular_velocity: np.ndarray,
    object_patch: SurfacePatch,
    tip_patch: SurfacePatch,
) -> np.ndarray:
    """Montana's contact equations (module docstring): η̇ from the relative motion at contact.

    sliding_velocity: (v_x, v_y) [m/s], velocity of the tip's material point at the contact
    relative to the object's, in L_f (zero for rolling); angular_velocity: (ω_x, ω_y, ω_z)
    [rad/s] of the tip relative to the object, in L_f. Surfaces in contact (gap 0, v_z = 0).
    Returns η̇ [chart units/s, rad/s]; KinematicsError where K_f + K̃_o is singular.
    """
    v = checked_vector(sliding_velocity, 2, 'sliding_velocity')
    omega = checked_vector(angular_velocity, 3, 'angular_velocity')
    go, gf, R_psi = _geometries(eta, object_patch, tip_patch)
    R = R_psi[0:2, 0:2]
    K_o_tilde = R @ go.curvature @ R
    relative_curvature = gf.curvature + K_o_tilde
    turn = np.array([-omega[1], omega[0]])
    what = 'the relative curvature K_f + K̃_o'
    tip_velocity = _checked_solve(relative_curvature, turn - K_o_tilde @ v, what)
    object_velocity = R @ _checked_solve(relative_curvature, turn + gf.curvature @ v, what)
    alpha_f_rate = np.linalg.solve(gf.metric, tip_velocity)
    alpha_o_rate = np.linalg.solve(go.metric, object_velocity)
    psi_rate = omega[2] + gf.torsion @ tip_velocity + go.torsion @ object_velocity
    return np.concatenate([alpha_o_rate, [psi_rate], alpha_f_rate])


def rolling_contact_rates(
    eta: np.ndarray,
    alpha_o_rate: np.ndarray,
    normal_spin_rate: float,
    object_patch: SurfacePatch,
    tip_patch: SurfacePatch,
) -> np.ndarray:
    """η̇ of pure rolling (no slip) that moves the contact on the object at α̇_o.

    alpha_o_rate: α̇_o [chart units/s]; normal_spin_rate: ω_z [rad/s], the tip's spin about
    the contact normal relative to the object (free under a point contact). Rolling equates
    the contact point's velocities on both surfaces: M_f α̇_f = R_ψ M_o α̇_o; ψ̇ = ω_z +
    T_f M_f α̇_f + T_o M_o α̇_o (Montana's equations with v = 0). Surfaces in contact.
    """
    rate = checked_vector(alpha_o_rate, 2, 'alpha_o_rate')
    if not math.isfinite(normal_spin_rate):
        raise InvalidInputError('normal_spin_rate must be finite [rad/s]', normal_spin_rate)
    go, gf, R_psi = _geometries(eta, object_patch, tip_patch)
    object_velocity = go.metric @ rate
    tip_velocity = R_psi[0:2, 0:2] @ object_velocity
    alpha_f_rate = np.linalg.solve(gf.metric, tip_velocity)
    psi_rate = normal_spin_rate + gf.torsion @ tip_velocity + go.torsion @ object_velocity
    return np.concatenate([rate, [psi_rate], alpha_f_rate])


def fingertip_twist(
    eta: np.ndarray,
    V_po: np.ndarray,
    eta_rate: np.ndarray,
    object_patch: SurfacePatch,
    tip_patch: SurfacePatch,
    gap: float = 0.0,
) -> np.ndarray:
    """Eq. (9) solved for the fingertip: V_pf = Ad_{g_fo} (V_po − T(η) η̇) = Ad_{g_fo} V_po + J η̇.

    V_po: object body twist [m/s, rad/s] (object frame); eta_rate: desired η̇ [chart units/s,
    rad/s]; gap [m]. Returns the tip body twist V_pf (tip frame) that realises both.
    """
    V_po = checked_vector(V_po, 6, 'V_po')
    eta_rate = checked_vector(eta_rate, 5, 'eta_rate')
    go, gf, R_psi = _geometries(eta, object_patch, tip_patch)
    gap = _checked_gap(gap)
    T_o_f = _relative_pose(go, gf, R_psi, gap)
    J = _extended_jacobian(go, gf, R_psi, gap)[:, 0:5]
    return T_o_f.inverse().action @ V_po + J @ eta_rate


def closure_residual(
    T_world_object: pin.SE3,
    T_world_tip: pin.SE3,
    eta: np.ndarray,
    object_patch: SurfacePatch,
    tip_patch: SurfacePatch,
    gap: float = 0.0,
) -> np.ndarray:
    """Closure constraint (8) as a residual: log6((g_pf g_fo(η))⁻¹ g_po) [m, rad], zero when met.

    T_world_object = g_po, T_world_tip = g_pf (palm = world frame); gap [m].
    """
    T_object_tip = relative_pose(eta, object_patch, tip_patch, gap)
    predicted = T_world_tip * T_object_tip.inverse()
    return pin.log6(predicted.actInv(T_world_object)).vector


def continue_across_seams(
    contact: SurfaceContact, object_surface: Surface, tip_surface: Surface
) -> SurfaceContact:
    """The same contact with each α moved onto the patch that owns it (`continue_contact`).

    A contact whose α_o or α_f has left its patch (after an integration step over a seam)
    continues on the neighbour patch; ψ gains both frames' turns, so the relative pose is kept
    (exactly at a seam point, to first order in the step beyond it).
    """
    eta = checked_vector(contact.eta, 5, 'η')
    on_object = object_surface.continue_contact(contact.object_patch, eta[0:2])
    on_tip = tip_surface.continue_contact(contact.tip_patch, eta[3:5])
    psi = float(wrap_angle(eta[2] + on_object.frame_turn + on_tip.frame_turn))
    return SurfaceContact(
        np.concatenate([on_object.alpha, [psi], on_tip.alpha]),
        on_object.patch,
        on_tip.patch,
        contact.gap,
        contact.iterations,
    )


def _centred_sphere(surface: Surface) -> bool:
    """Whether `surface` is a `Sphere` about its body frame's origin (a fingertip's)."""
    return type(surface) is Sphere and not surface.centre.any()


def _initial_contact(
    T_o_f: pin.SE3, object_surface: Surface, tip_surface: Surface
) -> SurfaceContact:
    """First guess of contact_coordinates: from the object's point nearest the tip frame's
    origin (the centre of a spherical tip), alternate the tip's point whose normal opposes
    the object's (its support point along −n_o; the nearest point for an unbounded tip) and
    the object's point nearest that."""
    on_object = object_surface.closest_point(T_o_f.translation)
    # A sphere about the tip frame's origin: its point opposing the object's nearest point
    # lies on that point's normal through the centre, so the first pair is the contact.
    sphere_tip = _centred_sphere(tip_surface)
    for _ in range(1 if sphere_tip else INITIAL_ALTERNATIONS):
        try:
            opposite = tip_surface.support(-(T_o_f.rotation.T @ on_object.normal))
        except InvalidInputError:
            opposite = T_o_f.actInv(on_object.point)
        on_tip = tip_surface.closest_point(opposite)
        if not sphere_tip:
            on_object = object_surface.closest_point(T_o_f.act(on_tip.point))
    E_o = object_surface.patches[on_object.patch].frame(on_object.alpha)
    E_f = tip_surface.patches[on_tip.patch].frame(on_tip.alpha)
    x_f = T_o_f.rotation @ E_f[:, 0]
    psi = math.atan2(-float(x_f @ E_o[:, 1]), float(x_f @ E_o[:, 0]))
    gap = float(E_o[:, 2] @ (T_o_f.act(on_tip.point) - on_object.point))
    eta = np.concatenate([on_object.alpha, [psi], on_tip.alpha])
    return SurfaceContact(eta, on_object.patch, on_tip.patch, gap)


def contact_coordinates(
    T_world_object: pin.SE3,
    T_world_tip: pin.SE3,
    object_surface: Surface,
    tip_surface: Surface,
    initial: SurfaceContact | None = None,
    tolerance: float = CLOSURE_TOLERANCE,
    max_iterations: int = MAX_NEWTON_ITERATIONS,
) -> SurfaceContact:
    """Inverse of eq. (8): η, the patches and the gap of two poses near contact.

    Solves g_of(η, gap) = T_object_tip for the 6 unknowns (α_o, ψ, α_f, gap) by Newton's
    method on SE(3) (step J⁻¹ log6(g_of⁻¹ T_object_tip), J the 6×6 closure Jacobian, a
    least-squares step where J is singular, halved until the residual falls; α moved across
    seams after each step), from `initial` (e.g. the last contact) or else from points of
    the two surfaces with opposite normals (support and closest points, alternated). The
    result is a pair of surface points whose normals are opposite and whose connecting line
    is the normal: for convex surfaces, the closest points (or the deepest ones, when they
    overlap). Where the surfaces touch along a line or a face (K_f + K̃_o singular) it is one
    point of that set.

    T_world_object, T_world_tip: the body frames of the two surfaces; tolerance:
    ‖log6(g_of(η)⁻¹ T_object_tip)‖ accepted [m, rad]. ψ and longitudes in (−π, π].
    Raises KinematicsError (with the last contact) if Newton does not converge.
    """
    if not (math.isfinite(tolerance) and tolerance > 0.0):
        raise InvalidInputError('tolerance must be positive [m, rad]', tolerance)
    T_o_f = T_world_object.actInv(T_world_tip)
    if not (np.isfinite(T_o_f.rotation).all() and np.isfinite(T_o_f.translation).all()):
        raise InvalidInputError('poses must be finite', T_o_f)
    contact = (
        _initial_contact(T_o_f, object_surface, tip_surface)
        if initial is None
        else continue_across_seams(initial, object_surface, tip_surface)
    )

    def error(c: SurfaceContact) -> tuple[np.ndarray, tuple]:
        geometries = _geometries(
            c.eta, object_surface.patches[c.object_patch], tip_surface.patches[c.tip_patch]
        )
        residual = pin.log6(_relative_pose(*geometries, c.gap).actInv(T_o_f)).vector
        return residual, geometries

    residual, geometries = error(contact)
    for iteration in range(max_iterations + 1):
        norm = float(np.linalg.norm(residual))
        if norm <= tolerance:
            eta = contact.eta.copy()
            eta[2] = float(wrap_angle(eta[2]))
            return SurfaceContact(
                eta, contact.object_patch, contact.tip_patch, contact.gap, iteration
            )
        if iteration == max_iterations:
            break
        J = _extended_jacobian(*geometries, contact.gap)  # only when a step is needed
        if np.linalg.cond(J) <= MAX_CONDITION:
            step = np.linalg.solve(J, residual)
        else:
            # A line or face contact (K_f + K̃_o singular) on the way: least-squares step.
            step = np.linalg.lstsq(J, residual, rcond=None)[0]
        scale = 1.0
        for _ in range(MAX_STEP_HALVINGS):
            trial = SurfaceContact(
                contact.eta + scale * step[0:5],
                contact.object_patch,
                contact.tip_patch,
                contact.gap + scale * step[5],
            )
            try:
                trial = continue_across_seams(trial, object_surface, tip_surface)
                trial_residual, trial_geometries = error(trial)
            except (KinematicsError, InvalidInputError):
                scale *= 0.5
                continue
            if float(np.linalg.norm(trial_residual)) < norm:
                contact, residual, geometries = trial, trial_residual, trial_geometries
                break
            scale *= 0.5
        else:
            break
    raise KinematicsError(
        f'contact coordinates did not converge (residual {norm:.3g} > {tolerance:.3g})', contact
    )
