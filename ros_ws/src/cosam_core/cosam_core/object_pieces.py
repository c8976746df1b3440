"""The object as a union of primitive solids: what the simulator's collision geoms and the
scene's markers are made of, so that both show the model's shape from one description.

Sphere, ellipsoid and capsule (axis z) are one piece each. The rounded box is the union of
three boxes (the inner box grown by the edge radius ρ along one axis each) and twelve capsules
of radius ρ along its edges, whose caps fill the corners: the same surface exactly
(`cosam_core.surfaces.RoundedBox`), every piece a primitive that MuJoCo collides exactly and a
viewer draws exactly.
"""

from typing import NamedTuple

import numpy as np

from cosam_core.model import ObjectModel


class Piece(NamedTuple):
    """One primitive solid in the object's body frame.

    kind: 'sphere', 'ellipsoid', 'capsule' or 'box', MuJoCo's geom type names (mjGEOM_<KIND>
    in lower case, what the simulator and the viewers map them by); size (3,) [m] in MuJoCo's
    convention
    (sphere: radius, 0, 0; ellipsoid: semi-axes; capsule: radius, half-length of the
    cylinder along the piece's z, 0; box: half-extents); centre (3,) [m]; axes (3, 3): the
    piece's axes as columns, in the body frame.
    """

    kind: str
    size: np.ndarray
    centre: np.ndarray
    axes: np.ndarray


def object_pieces(obj: ObjectModel) -> list:
    """The pieces of `obj`'s shape whose union is its solid (see the module docstring)."""
    origin, identity = np.zeros(3), np.eye(3)
    if obj.shape == 'sphere':
        return [Piece('sphere', np.array([obj.radius, 0.0, 0.0]), origin, identity)]
    if obj.shape == 'ellipsoid':
        return [Piece('ellipsoid', np.array(obj.semi_axes, dtype=float), origin, identity)]
    if obj.shape == 'capsule':
        size = np.array([obj.radius, obj.half_length, 0.0])
        return [Piece('capsule', size, origin, identity)]
    rho = obj.edge_radius
    inner = np.asarray(obj.half_extents, dtype=float) - rho
    pieces = []
    for k in range(3):
        grown = inner.copy()
        grown[k] += rho
        pieces.append(Piece('box', grown, origin, identity))
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        # A capsule's axis is its z: turn z onto axis k.
        axes = np.column_stack([identity[i], identity[j], identity[k]])
        for si in (1.0, -1.0):
            for sj in (1.0, -1.0):
                centre = si * inner[i] * identity[i] + sj * inner[j] * identity[j]
                pieces.append(Piece('capsule', np.array([rho, inner[k], 0.0]), centre, axes))
    return pieces
