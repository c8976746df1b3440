"""Mass properties of a homogeneous solid of the model's shapes (`cosam_core.model.OBJECT_SHAPES`).

Every shape is centred at its body origin with its sizes along the body axes, so the centre of
mass is the origin and the inertia tensor about it is diagonal, I = diag(I_xx, I_yy, I_zz)
[kg m²], from the second moments S_k = ∫ x_k² dm: I_xx = S_y + S_z and cyclically.

    sphere R:                  I = 2/5 m R² (each axis)
    ellipsoid a₁, a₂, a₃:      I_xx = m/5 (a₂² + a₃²), cyclically
    capsule ρ, h (axis z):     cylinder m_c = m V_c/V, V_c = 2π ρ² h; caps m_s = m − m_c:
                               I_zz = m_c ρ²/2 + 2/5 m_s ρ²,
                               I_xx = I_yy = m_c (ρ²/4 + h²/3) + m_s (2/5 ρ² + h² + 3/4 h ρ)
    rounded box a, ρ:          inner box b = a − ρ grown by ρ: the core box, the six face slabs
                               (boxes), twelve quarter cylinders along the edges and eight
                               sphere octants at the corners, each integrated exactly.

MuJoCo's inertia of its sphere, ellipsoid and capsule geoms is the same (tests/core/
test_surfaces_model.py compares them); for the rounded box against MuJoCo's inertia of a fine
mesh of it and its limits (ρ → 0: MuJoCo's box).
"""

import math

import numpy as np

# ∫ over a quarter disc of radius ρ (u, w ≥ 0) of 1, u, u²: π ρ²/4, ρ³/3, π ρ⁴/16;
# over a sphere octant: π ρ³/6, π ρ⁴/16, π ρ⁵/30.


def _box_moments(low: np.ndarray, high: np.ndarray) -> tuple[float, np.ndarray]:
    """(volume, (∫x², ∫y², ∫z²)) of the box [low, high] [m³, m⁵]."""
    lengths = high - low
    volume = float(np.prod(lengths))
    second = (high**3 - low**3) / 3.0
    return volume, np.array([second[k] * volume / lengths[k] for k in range(3)])


def _rounded_box_moments(half_extents: np.ndarray, rho: float) -> tuple[float, np.ndarray]:
    """(volume, second moments S_k) of the points within ρ of the box of half-extents
    `half_extents` − ρ (exact)."""
    b = np.asarray(half_extents, dtype=float) - rho
    volume, moments = _box_moments(-b, b)
    for k in range(3):  # the two face slabs normal to axis k: boxes ρ thick
        for start in (b[k], -b[k] - rho):
            low, size = -b.copy(), 2.0 * b
            low[k], size[k] = start, rho
            v, s = _box_moments(low, low + size)
            volume, moments = volume + v, moments + s
    area, first, second = math.pi * rho**2 / 4.0, rho**3 / 3.0, math.pi * rho**4 / 16.0
    for k in range(3):  # four quarter cylinders along axis k, at (±b_i, ±b_j)
        i, j = (k + 1) % 3, (k + 2) % 3
        length = 2.0 * b[k]
        volume += 4.0 * area * length
        moments[k] += 4.0 * area * length**3 / 12.0
        for m in (i, j):
            moments[m] += 4.0 * length * (b[m] ** 2 * area + 2.0 * b[m] * first + second)
    octant = math.pi * rho**3 / 6.0
    first, second = math.pi * rho**4 / 16.0, math.pi * rho**5 / 30.0
    volume += 8.0 * octant
    moments += 8.0 * (b**2 * octant + 2.0 * b * first + second)
    return volume, moments


def _diagonal(moments: np.ndarray) -> np.ndarray:
    return np.array([moments[1] + moments[2], moments[0] + moments[2], moments[0] + moments[1]])


def solid_volume(shape: str, sizes: dict) -> float:
    """Volume [m³] of the solid of `shape` with `sizes` (an `ObjectModel.sizes`)."""
    if shape == 'sphere':
        return 4.0 / 3.0 * math.pi * sizes['radius'] ** 3
    if shape == 'ellipsoid':
        return 4.0 / 3.0 * math.pi * float(np.prod(sizes['semi_axes']))
    if shape == 'capsule':
        rho, h = sizes['radius'], sizes['half_length']
        return 2.0 * math.pi * rho**2 * h + 4.0 / 3.0 * math.pi * rho**3
    if shape == 'rounded_box':
        return _rounded_box_moments(np.asarray(sizes['half_extents']), sizes['edge_radius'])[0]
    raise ValueError(f'unknown shape {shape!r}')


def solid_inertia(shape: str, sizes: dict, mass: float) -> np.ndarray:
    """Principal moments (I_xx, I_yy, I_zz) [kg m²] about the centre of a homogeneous solid of
    `shape`, `sizes` (an `ObjectModel.sizes`) and `mass` [kg]; the formulas of the module."""
    if shape == 'sphere':
        return np.full(3, 0.4 * mass * sizes['radius'] ** 2)
    if shape == 'ellipsoid':
        a2 = np.asarray(sizes['semi_axes'], dtype=float) ** 2
        return mass / 5.0 * np.array([a2[1] + a2[2], a2[0] + a2[2], a2[0] + a2[1]])
    if shape == 'capsule':
        rho, h = sizes['radius'], sizes['half_length']
        m_c = mass * 2.0 * math.pi * rho**2 * h / solid_volume(shape, sizes)
        m_s = mass - m_c
        axial = m_c * rho**2 / 2.0 + 0.4 * m_s * rho**2
        across = m_c * (rho**2 / 4.0 + h**2 / 3.0) + m_s * (0.4 * rho**2 + h**2 + 0.75 * h * rho)
        return np.array([across, across, axial])
    if shape == 'rounded_box':
        volume, moments = _rounded_box_moments(
            np.asarray(sizes['half_extents']), sizes['edge_radius']
        )
        return _diagonal(moments) * mass / volume
    raise ValueError(f'unknown shape {shape!r}')
