"""The contacts on the object's own surface, for every shape: where each recorded contact lies
in the object's frame and charts (`cosam_core.surfaces`), the figure of its paths (a chart
view, one panel per patch the contacts visit, and a 3D view on the surface) and the squeeze
balance (`grasp_quality.squeeze_balance`) of the contacts over time.

The contact points are the recorded ones in the world frame, taken into the object frame with
the object pose recorded at or before each sample; the chart coordinates are those of the
surface point nearest each (`Surface.closest_point`), so they come from the model's shape and
not from the message's contact coordinates.
"""

from dataclasses import dataclass
import math

import numpy as np

from cosam_core.grasp_quality import squeeze_balance
from cosam_core.surfaces import Surface

from .recording import index_at_or_before

MAX_PATH_SAMPLES = 600  # samples of a recording whose contacts are charted, evenly spaced
MAX_CHART_PANELS = 4  # the patches most visited get a chart panel each
GRID_LATITUDES, GRID_LONGITUDES = 13, 25  # the 3D view's wireframe: rays of directions
NEWTON_STEPS = 12  # at most, along each wireframe ray
RAY_TOLERANCE = 1e-10  # [m] |signed distance| at which a ray's point is taken
# Chart units as plotted: radians in degrees, metres in millimetres.
UNIT_SCALE = {'rad': (math.degrees(1.0), 'deg'), 'm': (1e3, 'mm'), '1': (1.0, '-')}


@dataclass
class SurfacePaths:
    """The contacts of a recording on the object's surface, fingers in message order."""

    times: np.ndarray  # (N,) [s]
    points: np.ndarray  # (N, F, 3) recorded contact points, object frame [m]
    patches: np.ndarray  # (N, F) patch index of the surface point nearest each
    alpha: np.ndarray  # (N, F, 2) its chart coordinates [patch units]
    normals: np.ndarray  # (N, F, 3) the surface's inward unit normal there, object frame
    touching: np.ndarray  # (N, F) bool: in contact


def poses_at(
    pose_times: np.ndarray, positions: np.ndarray, quaternions: np.ndarray, times: np.ndarray
) -> tuple:
    """(centres (N, 3) [m], rotations R_world_object (N, 3, 3)) of the pose recorded at or
    before each of times [s] (the first pose before it); quaternions xyzw, normalised here."""
    import pinocchio as pin

    index = index_at_or_before(pose_times, times)
    rotations = np.array(
        [pin.Quaternion(w, x, y, z).normalized().matrix() for x, y, z, w in quaternions[index]]
    )
    return positions[index], rotations


def surface_paths(
    surface: Surface,
    times: np.ndarray,
    points_world: np.ndarray,
    touching: np.ndarray,
    pose: tuple,
    max_samples: int = MAX_PATH_SAMPLES,
) -> SurfacePaths:
    """The contacts (times (N,) [s], points_world (N, F, 3) [m], touching (N, F)) on `surface`,
    the object posed by `pose` = (times, positions (M, 3) [m], quaternions (M, 4) xyzw) at or
    before each sample; at most `max_samples` samples, evenly spaced, first and last kept."""
    keep = np.unique(np.linspace(0, len(times) - 1, min(len(times), max_samples)).astype(int))
    times, points_world, touching = times[keep], points_world[keep], touching[keep]
    centres, rotations = poses_at(*pose, times)
    # p_O = R_world_objectᵀ (p_W − c): rows of points times R.
    points = np.einsum('nfi,nij->nfj', points_world - centres[:, None, :], rotations)
    n, fingers = points.shape[:2]
    patches = np.zeros((n, fingers), dtype=int)
    alpha = np.zeros((n, fingers, 2))
    normals = np.zeros((n, fingers, 3))
    for k in range(n):
        for i in range(fingers):
            nearest = surface.closest_point(points[k, i])
            patches[k, i], alpha[k, i] = nearest.patch, nearest.alpha
            normals[k, i] = -nearest.normal
    return SurfacePaths(times, points, patches, alpha, normals, np.asarray(touching, dtype=bool))


def squeeze_balance_series(paths: SurfacePaths, length: float) -> np.ndarray:
    """`grasp_quality.squeeze_balance` [-] of the contacts at each sample (length ℓ [m]: the
    object's `bounding_radius`); NaN where fewer than two fingers touch."""
    quality = np.full(len(paths.times), np.nan)
    for k in range(len(paths.times)):
        touching = paths.touching[k]
        if touching.sum() >= 2:
            quality[k] = squeeze_balance(
                paths.points[k, touching], paths.normals[k, touching], length
            )
    return quality


def surface_grid(surface: Surface) -> np.ndarray:
    """Points (GRID_LATITUDES, GRID_LONGITUDES, 3) [m, body frame] of a convex surface that
    holds the body origin, on rays at latitudes −π/2…π/2 and longitudes −π…π: each ray's
    length r solves signed_distance(r d) = 0 by Newton's method from support(d)·d, an upper
    bound (along a ray from inside a convex surface the distance is convex and increasing, so
    the steps fall to the root from above)."""
    grid = np.zeros((GRID_LATITUDES, GRID_LONGITUDES, 3))
    for a, u in enumerate(np.linspace(-math.pi / 2, math.pi / 2, GRID_LATITUDES)):
        for b, v in enumerate(np.linspace(-math.pi, math.pi, GRID_LONGITUDES)):
            d = np.array([math.cos(u) * math.cos(v), math.cos(u) * math.sin(v), math.sin(u)])
            r = float(surface.support(d) @ d)
            for _ in range(NEWTON_STEPS):
                nearest = surface.closest_point(r * d)
                slope = float(nearest.normal @ d)
                if abs(nearest.distance) <= RAY_TOLERANCE or slope <= 0.0:
                    break
                r -= nearest.distance / slope
            grid[a, b] = r * d
    return grid


def _runs(patches: np.ndarray, touching: np.ndarray) -> list:
    """[(patch, start, stop)] of one finger: the spans of samples in contact on one patch."""
    runs, start = [], None
    for k in range(len(patches) + 1):
        ends = (
            k == len(patches)
            or not touching[k]
            or (start is not None and patches[k] != patches[start])
        )
        if start is not None and ends:
            runs.append((int(patches[start]), start, k))
            start = None
        if k < len(patches) and touching[k] and start is None:
            start = k
    return runs


def _chart_values(values: np.ndarray, unit: str) -> np.ndarray:
    """A chart coordinate's samples as plotted: angles unwrapped, then scaled to the unit."""
    scale = UNIT_SCALE.get(unit, (1.0, unit))[0]
    return scale * (np.unwrap(values) if unit == 'rad' else values)


def draw_surface_paths(
    fig, surface: Surface, paths: SurfacePaths, colours: tuple, labels: list, title: str
) -> None:
    """The chart view (a panel per patch most visited: α₂ across, α₁ up, in the patch's
    units) and the 3D view (the surface's wireframe and the paths, object frame, mm) of
    `paths` on `surface` into the matplotlib figure `fig`; o marks a path's start, ■ its end."""
    fingers = paths.points.shape[1]
    runs = [_runs(paths.patches[:, i], paths.touching[:, i]) for i in range(fingers)]
    visits = {}
    for finger_runs in runs:
        for patch, start, stop in finger_runs:
            visits[patch] = visits.get(patch, 0) + stop - start
    charted = sorted(visits, key=lambda p: -visits[p])[:MAX_CHART_PANELS]
    columns = max(len(charted), 1) + 1
    grid_spec = fig.add_gridspec(1, columns, width_ratios=[1] * (columns - 1) + [1.4])
    for panel, patch_index in enumerate(charted):
        ax = fig.add_subplot(grid_spec[0, panel])
        patch = surface.patches[patch_index]
        units = [UNIT_SCALE.get(u, (1.0, u))[1] for u in patch.units]
        for i, finger_runs in enumerate(runs):
            for patch_of_run, start, stop in finger_runs:
                if patch_of_run != patch_index:
                    continue
                u = _chart_values(paths.alpha[start:stop, i, 0], patch.units[0])
                v = _chart_values(paths.alpha[start:stop, i, 1], patch.units[1])
                ax.plot(v, u, color=colours[i % len(colours)], linewidth=2)
                ax.plot(v[0], u[0], 'o', color=colours[i % len(colours)], markerfacecolor='white')
                ax.plot(v[-1], u[-1], 's', color=colours[i % len(colours)])
        ax.set_title(f'chart of {patch.name}', fontsize='small')
        ax.set_xlabel(f'α₂ [{units[1]}]')
        ax.set_ylabel(f'α₁ [{units[0]}]')
        ax.grid(True, alpha=0.3)
        ax.margins(0.15)
    ax3 = fig.add_subplot(grid_spec[0, columns - 1], projection='3d')
    mesh = 1e3 * surface_grid(surface)
    ax3.plot_wireframe(mesh[..., 0], mesh[..., 1], mesh[..., 2], color='0.7', linewidth=0.5)
    for i in range(fingers):
        colour = colours[i % len(colours)]
        for _, start, stop in runs[i]:
            p = 1e3 * paths.points[start:stop, i]
            ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=colour, linewidth=2.5)
        touched = np.flatnonzero(paths.touching[:, i])
        if touched.size:
            first, last = 1e3 * paths.points[touched[0], i], 1e3 * paths.points[touched[-1], i]
            ax3.plot(*first, 'o', color=colour, markerfacecolor='white', label=labels[i])
            ax3.plot(*last, 's', color=colour)
    extent = float(np.abs(mesh).max())
    for set_limits in (ax3.set_xlim, ax3.set_ylim, ax3.set_zlim):
        set_limits(-extent, extent)
    ax3.set_box_aspect((1.0, 1.0, 1.0))
    ax3.set_xlabel('x [mm]')
    ax3.set_ylabel('y [mm]')
    ax3.set_zlabel('z [mm]')
    ax3.set_title('on the surface (object frame)', fontsize='small')
    ax3.legend(loc='upper left', fontsize='x-small')
    fig.suptitle(title)
