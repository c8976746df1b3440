"""The contact motion generator's mathematics: eq. (13) and the climb of the grasp quality.

Contacts are α_o on the object's surface, in the chart of each contact's patch (the controlled
coordinates η̃; on the ball (latitude, longitude) [rad]); the other contact coordinates follow
from pure rolling (`cosam_core.tip_contacts.rolling_rates`). Arrays are (k, 2) for k contacts.
"""

import numpy as np

from cosam_core.contact_kinematics import wrap_angle
from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_quality import (
    contact_triangle_quality,
    contact_triangle_quality_gradient,
    squeeze_balance_in_coordinates,
)
from cosam_core.surfaces import Surface
from cosam_core.tip_contacts import closed_form


def contact_rate_command(
    alpha_desired: np.ndarray,
    alpha_desired_next: np.ndarray,
    alpha_measured: np.ndarray,
    T0: float,
    time_constant: float,
) -> np.ndarray:
    """Eq. (13): η̃̇^d(k) = (η̃^d(k+1) − η̃^m(k)) / T0, as the generator runs it [rad/s].

    Split, like eq. (12), into the feed-forward (η̃^d(k+1) − η̃^d(k)) / T0 and the correction
    (η̃^d(k) − η̃^m(k)) / T_c with time_constant T_c ≥ T0 [s] (T_c = T0 is eq. (13) exactly);
    differences wrapped to (−π, π] (angles; a chart's lengths [m] are far below π, so kept).
    alpha_*: (k, 2) [chart units]; T0 [s].
    """
    if not (np.isfinite(T0) and T0 > 0.0 and np.isfinite(time_constant)):
        raise InvalidInputError(f'T0 must be a positive time [s], got {T0!r}', T0)
    feed_forward = wrap_angle(np.asarray(alpha_desired_next) - alpha_desired) / T0
    correction = wrap_angle(np.asarray(alpha_desired) - alpha_measured) / max(time_constant, T0)
    return feed_forward + correction


def contact_quality(
    object_surface: Surface, patches: tuple, alpha_o: np.ndarray, object_length: float
) -> float:
    """The grasp quality the generator climbs [-] (`quality_ascent_rate`) of contacts α_o
    (k, 2) on the patches of object_surface: on the ball footnote 1's triangle area over its
    optimum (`contact_triangle_quality`), on any other shape the squeeze balance
    (`squeeze_balance_in_coordinates`, object_length ℓ [m])."""
    if closed_form(object_surface):
        return float(contact_triangle_quality(alpha_o, object_surface.radius))
    contacts = list(zip(patches, alpha_o, strict=True))
    return squeeze_balance_in_coordinates(object_surface, contacts, object_length)[0]


def quality_ascent_rate(
    object_surface: Surface,
    patches: tuple,
    alpha_o: np.ndarray,
    object_length: float,
    gain: float,
    max_rate: float,
    latitudes: bool,
) -> np.ndarray:
    """α̇_o (k, 2) [chart units/s] up the gradient of the grasp quality, gain · ∂q/∂α_o, at the
    contacts α_o (k, 2) on the patches (k indices) of object_surface; with latitudes=False the
    first coordinates are not moved. gain [1/s]; max_rate [rad/s].

    On the ball (`cosam_core.tip_contacts.closed_form`) q is footnote 1's contact triangle area
    (`contact_triangle_quality_gradient`), scaled down so that no rate exceeds max_rate. On any
    other surface q is the squeeze balance (`squeeze_balance_in_coordinates`, the object's
    length object_length [m]), scaled down so that no contact moves faster on the surface than
    max_rate · object_length [m/s] (‖M α̇‖, M the patch's metric).
    """
    if closed_form(object_surface):
        rate = gain * contact_triangle_quality_gradient(alpha_o, object_surface.radius)
        if not latitudes:
            rate[:, 0] = 0.0
        peak = np.maximum.reduce(np.abs(rate), axis=None)
        if peak > max_rate:
            rate *= max_rate / peak
        return rate
    surface = object_surface
    _, gradient = squeeze_balance_in_coordinates(
        surface, list(zip(patches, alpha_o, strict=True)), object_length
    )
    rate = gain * gradient
    if not latitudes:
        rate[:, 0] = 0.0
    speeds = [
        float(np.linalg.norm(surface.patches[p].metric(a) @ r))
        for p, a, r in zip(patches, alpha_o, rate, strict=True)
    ]
    peak = max(speeds)
    if peak > max_rate * object_length:
        rate *= max_rate * object_length / peak
    return rate
