"""The contacts the planner chooses: α_o (k, 2) on the object's surface with their patches.

On the ball (`cosam_core.tip_contacts.closed_form`) the contacts are (latitude, longitude)
[rad] on its one chart, and the planner works on them as numbers: a contact change is the
largest |Δα|, a motion interpolates α linearly, a sample spreads α by a normal deviate.

On any other shape (`cosam_core.model.ObjectModel.surface()`: ellipsoid, capsule, rounded box)
α_o is in the chart of its patch (`cosam_core.surfaces`), whose units may be metres, and the
patch may change along a path (a seam). Changes, interpolation and sampling are therefore on
the surface itself: a contact change is the chord between the two contact points over the
object's length ℓ (`ObjectModel.bounding_radius`), so its unit is that of the ball's
(a radian of arc on the ball of radius ℓ); a motion goes along the chord, each point taken to
the surface along the ray from the object's centre (`radial`: continuous on these convex
shapes, where the nearest surface point of a point inside jumps between faces), its patch and
α on it from `Surface.closest_point`; a sample moves the point in the tangent plane by σ ℓ and
back onto the surface to its nearest point (from outside, that is continuous).

The quality is the controller's (`cosam_core.contact_motion.contact_quality`): footnote 1's
triangle on the ball, the squeeze balance on other shapes; `ascend` climbs it as the
controller's contact motion generator does (`contact_motion.quality_ascent_rate`), across
seams (`Surface.continue_contact`).
"""

from typing import Optional

import numpy as np

from cosam_core.contact_motion import contact_quality, quality_ascent_rate
from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_core.model import ObjectModel
from cosam_core.tip_contacts import closed_form

# Radial projection onto the surface: Newton steps on the signed distance along the ray, to
# this distance [m].
RADIAL_TOLERANCE = 1e-12
RADIAL_ITERATIONS = 50
# Quality ascent of the goal contacts on another shape: the step of each contact on the
# surface [ℓ] (halved when the quality falls, down to ASCENT_SMALLEST), at most ASCENT_STEPS.
ASCENT_STEP = 0.02
ASCENT_SMALLEST = 1e-4
ASCENT_STEPS = 400


class ContactSpace:
    """The contacts of one object (see the module docstring). obj: the model's object."""

    def __init__(self, obj: ObjectModel):
        self.object = obj
        self.surface = obj.surface()
        self.ball = closed_form(self.surface)
        self.length = float(obj.bounding_radius)

    def patches_of(self, patches: Optional[tuple], k: int) -> tuple:
        """patches, or patch 0 for each of k contacts when None."""
        return (0,) * k if patches is None else tuple(int(p) for p in patches)

    def points(self, alpha: np.ndarray, patches: Optional[tuple]) -> np.ndarray:
        """Contact points (k, 3) [m] in the object frame."""
        patches = self.patches_of(patches, len(alpha))
        return np.array(
            [self.surface.patches[p].point(a) for p, a in zip(patches, alpha, strict=True)]
        )

    def change(self, a_alpha, a_patches, b_alpha, b_patches) -> float:
        """Largest change of a contact from a to b [rad]: max |Δα| on the ball, else the
        longest chord over ℓ."""
        if self.ball:
            return float(np.max(np.abs(b_alpha - a_alpha)))
        chords = self.points(b_alpha, b_patches) - self.points(a_alpha, a_patches)
        return float(np.max(np.linalg.norm(chords, axis=1))) / self.length

    def distance(self, a_alpha, a_patches, b_alpha, b_patches) -> float:
        """Euclidean norm of the contacts' changes a to b [rad] (nearest-neighbour metric)."""
        if self.ball:
            return float(np.linalg.norm(b_alpha - a_alpha))
        chords = self.points(b_alpha, b_patches) - self.points(a_alpha, a_patches)
        return float(np.linalg.norm(chords)) / self.length

    def on_surface(self, points: np.ndarray) -> tuple[np.ndarray, tuple]:
        """(α (k, 2), patches) of the surface points nearest points (k, 3) [m]."""
        nearest = [self.surface.closest_point(p) for p in points]
        return np.array([n.alpha for n in nearest]), tuple(int(n.patch) for n in nearest)

    def radial(self, points: np.ndarray) -> tuple[np.ndarray, tuple]:
        """(α (k, 2), patches) of the surface points on the rays from the object's centre
        through points (k, 3) [m] (none at the centre): the zero of the signed distance along
        each ray by Newton's method (the ray meets a convex surface about its centre once)."""
        found = []
        for p in np.asarray(points, dtype=float):
            length = float(np.linalg.norm(p))
            if length == 0.0:
                raise InvalidInputError('a contact way through the object centre', points)
            direction, t = p / length, length
            for _ in range(RADIAL_ITERATIONS):
                nearest = self.surface.closest_point(t * direction)
                if abs(nearest.distance) <= RADIAL_TOLERANCE:
                    break
                t -= nearest.distance / max(float(nearest.normal @ direction), 0.1)
            found.append(self.surface.closest_point(t * direction))
        return np.array([n.alpha for n in found]), tuple(int(n.patch) for n in found)

    def interpolate(self, a_alpha, a_patches, b_alpha, b_patches, s: float) -> tuple:
        """(α, patches) at s ∈ [0, 1] of the way from contacts a to b: α linear on the ball,
        else along the chords, onto the surface radially (exactly a at 0, b at 1)."""
        if self.ball:
            return a_alpha + s * (b_alpha - a_alpha), a_patches
        if s <= 0.0:
            return np.array(a_alpha, dtype=float), self.patches_of(a_patches, len(a_alpha))
        if s >= 1.0:
            return np.array(b_alpha, dtype=float), self.patches_of(b_patches, len(b_alpha))
        a, b = self.points(a_alpha, a_patches), self.points(b_alpha, b_patches)
        return self.radial(a + s * (b - a))

    def perturbed(
        self,
        alpha: np.ndarray,
        patches: Optional[tuple],
        rng: np.random.Generator,
        sigma: float,
        max_latitude: float,
    ) -> tuple:
        """(α, patches) spread about the contacts: on the ball α + N(0, σ²), latitudes
        clipped to ±max_latitude [rad]; else each point moved in its tangent plane by
        N(0, (σ ℓ)²) per axis and taken back onto the surface."""
        if self.ball:
            alpha = alpha + rng.normal(0.0, sigma, alpha.shape)
            alpha[:, 0] = np.clip(alpha[:, 0], -max_latitude, max_latitude)
            return alpha, patches
        patches = self.patches_of(patches, len(alpha))
        moved = []
        for p, a in zip(patches, alpha, strict=True):
            frame = self.surface.patches[p].frame(a)
            step = rng.normal(0.0, sigma * self.length, 2)
            moved.append(self.surface.patches[p].point(a) + frame[:, 0:2] @ step)
        return self.on_surface(np.array(moved))

    def quality(self, alpha: np.ndarray, patches: Optional[tuple]) -> float:
        """The grasp quality of the contacts [-] (`contact_motion.contact_quality`)."""
        return contact_quality(
            self.surface, self.patches_of(patches, len(alpha)), alpha, self.length
        )

    def ascend(self, alpha: np.ndarray, patches: Optional[tuple]) -> tuple:
        """(α, patches) of contacts moved up the quality from the given ones (another shape
        than the ball): steps of at most ASCENT_STEP ℓ on the surface along
        `quality_ascent_rate`, continued across seams, halved when the quality falls, until
        they are below ASCENT_SMALLEST ℓ or after ASCENT_STEPS. The result's quality is at
        least the start's."""
        if self.ball:
            raise InvalidInputError('ascend is for shapes other than the ball; see equilateral')
        patches = self.patches_of(patches, len(alpha))
        best = (np.array(alpha, dtype=float), patches)
        best_quality = self.quality(*best)
        step = ASCENT_STEP
        for _ in range(ASCENT_STEPS):
            if step < ASCENT_SMALLEST:
                break
            rate = quality_ascent_rate(
                self.surface, best[1], best[0], self.length, 1e6, step, True
            )
            try:
                moved = [
                    self.surface.continue_contact(p, a + r)
                    for p, a, r in zip(best[1], best[0], rate, strict=True)
                ]
                trial = (np.array([m.alpha for m in moved]), tuple(m.patch for m in moved))
                quality = self.quality(*trial)
            except (InvalidInputError, KinematicsError):
                step *= 0.5
                continue
            if quality > best_quality:
                best, best_quality = trial, quality
            else:
                step *= 0.5
        return best
