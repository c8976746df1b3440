"""The 3D scene of the manipulation as marker descriptions, free of ROS.

`SceneBuilder.markers(state)` turns the latest state (numpy arrays, `SceneState`) into a list of
`MarkerSpec`: visualization_msgs/Marker fields without the message type, so the scene node
converts them to a MarkerArray and `cosam render` draws the same arrows and cones into MuJoCo.

Frames and units: every position, orientation and point is in the world (palm) frame, except
the points of the friction cones, which are in their marker's frame (the contact frame);
SI units (m, N); quaternions (x, y, z, w).

Namespaces, each with ids stable from update to update:
- 'hand': the visual geoms of the hand MJCF (group `VISUAL_GROUP` of cosam_description
  hand.xml), their sizes from MuJoCo's model and their poses from its forward kinematics
  (mj_kinematics) at the joint positions; a capsule is a cylinder and two spheres.
- 'object': the model's object at the object pose, one marker per part of its solid
  (`cosam_core.object_pieces`, the simulator's collision geoms): a sphere for the ball, a scaled
  sphere for an ellipsoid, a cylinder and two spheres for a capsule, three cubes and twelve
  capsules for a rounded box.
- 'contact_points', 'measured_forces', 'desired_forces', 'friction_cones': id = finger − 1. A
  force f of the fingertip on the object is an arrow of length force_scale ‖f‖ [m] whose head
  is at the contact point (it pushes on the object): the measured one translucent cyan, the
  desired one (x^d) thinner, magenta, seen inside it. A friction cone has its apex at the
  contact point and opens away from the object with half-angle atan μ (the model's μ), so an
  arrow lies inside its cone exactly when its force lies inside the friction cone; its colour
  is the measured force's friction use u = ‖f_t‖ / (μ f_n), green at u = 0 to red at u ≥ 1.
- 'path': the planned object positions as a line strip; 'goal': the path's last pose, the
  object translucent (its first part id 0, further parts ids 4 on) and its x, y, z axes as
  arrows (ids 1-3).
- 'status': the controller's status as text.

An element without data (no joint states yet, a finger out of contact, no path) is a DELETE of
its ids, so that a viewer never keeps a stale marker.
"""

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Optional

import mujoco
import numpy as np

from cosam_core.contact_models import ContactModel
from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_map import contact_frame
from cosam_core.model import Model
from cosam_core.object_pieces import object_pieces
from cosam_core.screws import checked_quaternion
from cosam_description import HAND_MJCF, scene_path

# visualization_msgs/Marker types and actions (the same numbers).
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, TEXT_VIEW_FACING, TRIANGLE_LIST = 0, 1, 2, 3, 4, 9, 11
ADD, DELETE, DELETEALL = 0, 2, 3

VISUAL_GROUP = 2  # hand.xml: the geoms of class visual (no collision)
TIP_SITE_SUFFIX = '_tip'  # hand.xml: one site finger<i>_tip per finger
OBJECT_GEOM = 'ball_geom'  # the scene MJCF's object, whose colour the object marker takes

# cosam_msgs/GraspForces contact_models codes and cosam_msgs/ManipulationStatus states.
CONTACT_MODEL_CODES = {
    0: ContactModel.FRICTIONLESS,
    1: ContactModel.PCWF,
    2: ContactModel.SOFT_FINGER,
}
STATE_NAMES = ('IDLE', 'EXECUTING', 'SAFE_HOLD', 'SUCCEEDED', 'ABORTED')

MEASURED_RGBA = (0.0, 0.85, 0.95, 0.55)  # translucent cyan: measured (tactile) forces
DESIRED_RGBA = (0.95, 0.1, 0.9, 1.0)  # magenta: desired forces x^d
DESIRED_WIDTH = 0.6  # desired arrow diameter / measured arrow diameter [-]
CONTACT_RGBA = (1.0, 0.95, 0.2, 1.0)  # yellow: contact points
PATH_RGBA = (1.0, 1.0, 1.0, 0.8)
AXIS_RGBA = ((0.9, 0.1, 0.1, 1.0), (0.1, 0.8, 0.1, 1.0), (0.1, 0.3, 0.95, 1.0))
TEXT_RGBA = (1.0, 1.0, 1.0, 1.0)
GOAL_ALPHA = 0.3  # opacity of the object at the goal [-]
HEAD_WIDTH = 2.0  # arrow head diameter / shaft diameter [-]
HEAD_LENGTH = 3.0  # arrow head length / shaft diameter [-]
GOAL_AXIS_LENGTH = 1.5  # goal axes' length / the object's bounding radius [-]
GOAL_AXIS_IDS = (1, 2, 3)  # the goal's x, y, z arrows
IDENTITY_QUATERNION = (0.0, 0.0, 0.0, 1.0)

NAMESPACES = (
    'hand',
    'object',
    'contact_points',
    'measured_forces',
    'desired_forces',
    'friction_cones',
    'path',
    'goal',
    'status',
)


@dataclass(frozen=True)
class SceneStyle:
    """How the scene is drawn: force_scale [m/N] (arrow length per newton), arrow_width [m]
    (shaft diameter; also the path's line width), point_size [m] (contact point diameter),
    cone_length [m] (height of a friction cone), cone_sides [-], cone_alpha [-] (opacity),
    path_points [-] (most points of the path's line strip), text_height [m], text_position
    (3,) [m] (world, of the status text)."""

    force_scale: float = 0.04
    arrow_width: float = 0.004
    point_size: float = 0.006
    cone_length: float = 0.04
    cone_sides: int = 12
    cone_alpha: float = 0.35
    path_points: int = 200
    text_height: float = 0.012
    text_position: tuple = (0.0, 0.0, 0.28)


@dataclass(frozen=True)
class MarkerSpec:
    """One marker: the fields of visualization_msgs/Marker that the scene sets. position (3,)
    [m] and orientation (4,) xyzw: the marker's pose in the world; scale (3,) [m]; rgba in
    [0, 1]; points (n, 3) [m] in the marker's frame (arrows: tail and head)."""

    ns: str
    id: int
    kind: int = SPHERE
    action: int = ADD
    position: np.ndarray = field(default_factory=lambda: np.zeros(3))
    orientation: np.ndarray = field(default_factory=lambda: np.array(IDENTITY_QUATERNION))
    scale: np.ndarray = field(default_factory=lambda: np.ones(3))
    rgba: tuple = (1.0, 1.0, 1.0, 1.0)
    points: Optional[np.ndarray] = None
    text: str = ''


@dataclass(frozen=True)
class ContactState:
    """One tactile contact: finger (1-based), point [m] and unit inward normal (world), force of
    the fingertip on the object [N] in the contact frame of `cosam_core.grasp_map.contact_frame`
    (x, y tangential, z normal)."""

    finger: int
    in_contact: bool
    point: np.ndarray
    normal: np.ndarray
    force: np.ndarray


@dataclass(frozen=True)
class StatusState:
    """cosam_msgs/ManipulationStatus: state (`STATE_NAMES` index), progress [0, 1],
    position_error [m], orientation_error [rad], grasp_quality [-], reason."""

    state: int
    progress: float
    position_error: float
    orientation_error: float
    grasp_quality: float
    reason: str = ''


@dataclass(frozen=True)
class PathState:
    """A planned path: object positions (n, 3) [m], world; the goal (its last pose)."""

    positions: np.ndarray
    goal_position: np.ndarray
    goal_quaternion: np.ndarray  # xyzw


@dataclass(frozen=True)
class SceneState:
    """The latest of everything the scene shows; None (or empty) where nothing is known.
    joint_positions [rad] by joint_names; object pose: position [m], quaternion xyzw (world);
    desired_forces (k, 3) [N]: x^d per contact of `contacts`, in the same contact frames; note:
    a line added to the status text."""

    joint_names: Optional[tuple] = None
    joint_positions: Optional[np.ndarray] = None
    object_position: Optional[np.ndarray] = None
    object_quaternion: Optional[np.ndarray] = None
    contacts: tuple = ()
    desired_forces: Optional[np.ndarray] = None
    path: Optional[PathState] = None
    status: Optional[StatusState] = None
    note: str = ''


# -- geometry -----------------------------------------------------------------------------


def quaternion_from_matrix(R: np.ndarray) -> np.ndarray:
    """(4,) xyzw of a rotation matrix (3, 3)."""
    wxyz = np.empty(4)
    mujoco.mju_mat2Quat(wxyz, np.ascontiguousarray(R, dtype=float).ravel())
    return np.array([wxyz[1], wxyz[2], wxyz[3], wxyz[0]])


def matrix_from_quaternion(q_xyzw: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a unit quaternion xyzw."""
    x, y, z, w = (float(v) for v in q_xyzw)
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.array([w, x, y, z]))
    return R.reshape(3, 3)


def primitive_parts(kind: str, size: np.ndarray) -> list:
    """The markers of a primitive solid of MuJoCo's size convention: [(marker type, scale (3,)
    [m], offset [m] along the solid's z axis)]. A capsule is a cylinder and two spheres at ±
    its half-length; an ellipsoid a scaled sphere; a box a cube."""
    size = np.asarray(size, dtype=float)
    if kind in ('capsule', 'cylinder'):
        parts = [(CYLINDER, np.array([2 * size[0], 2 * size[0], 2 * size[1]]), 0.0)]
        if kind == 'capsule':
            parts += [(SPHERE, np.full(3, 2 * size[0]), sign * size[1]) for sign in (1.0, -1.0)]
        return parts
    if kind == 'box':
        return [(CUBE, 2.0 * size, 0.0)]
    if kind == 'sphere':
        return [(SPHERE, np.full(3, 2.0 * size[0]), 0.0)]
    if kind == 'ellipsoid':
        return [(SPHERE, 2.0 * size, 0.0)]
    raise InvalidInputError(f'no markers for a solid of kind {kind!r}', kind)


def force_arrow(point: np.ndarray, force_world: np.ndarray, scale: float) -> np.ndarray:
    """(2, 3) tail and head [m] of the arrow of `force_world` [N] pushing at `point` [m]: the
    head at the point, length scale ‖f‖ (scale [m/N])."""
    point = np.asarray(point, dtype=float)
    return np.array([point - scale * np.asarray(force_world, dtype=float), point])


def friction_use(force_contact: np.ndarray, friction: float) -> float:
    """u = ‖f_t‖ / (μ f_n) [-] of a contact-frame force [N] (z normal); 0 for no force, inf
    for a force that does not press (f_n ≤ 0)."""
    f = np.asarray(force_contact, dtype=float)
    tangential = math.hypot(f[0], f[1])
    if f[2] <= 0.0:
        return 0.0 if tangential == 0.0 and f[2] == 0.0 else math.inf
    return tangential / (friction * f[2])


def friction_use_rgba(use: float, alpha: float) -> tuple:
    """Green at friction use 0 to red at 1 (and beyond), with opacity `alpha`."""
    u = min(max(float(use), 0.0), 1.0) if math.isfinite(use) else 1.0
    return (u, 1.0 - u, 0.0, float(alpha))


def cone_triangles(friction: float, length: float, sides: int) -> np.ndarray:
    """(3 sides, 3) [m] triangle vertices of a friction cone in the contact frame: apex at the
    origin, opening along −z (away from the object) with radius μ length at z = −length;
    wound so that each face's normal points away from the axis."""
    angles = np.linspace(0.0, 2.0 * math.pi, sides + 1)
    radius = friction * length
    rim = np.column_stack(
        [radius * np.cos(angles), radius * np.sin(angles), np.full(sides + 1, -length)]
    )
    triangles = np.empty((sides, 3, 3))
    triangles[:, 0] = 0.0
    triangles[:, 1] = rim[:-1]
    triangles[:, 2] = rim[1:]
    return triangles.reshape(-1, 3)


def contact_force_vectors(codes: list, contact_forces: np.ndarray) -> np.ndarray:
    """(k, 3) [N] force vectors (contact frame) of GraspForces' stacked x per contact model
    code (`CONTACT_MODEL_CODES`; empty: point contacts with friction); a soft finger's torsion
    is left out. InvalidInputError when the sizes do not add up."""
    x = np.asarray(contact_forces, dtype=float)
    if not np.isfinite(x).all():
        raise InvalidInputError('desired contact forces are not finite', x)
    codes = list(codes) or [1] * (x.size // 3)
    try:
        models = [CONTACT_MODEL_CODES[int(c)] for c in codes]
    except KeyError:
        raise InvalidInputError(f'unknown contact model code in {codes}', codes) from None
    if sum(m.force_dimension for m in models) != x.size:
        raise InvalidInputError(f'{x.size} contact forces for contact models {codes}', codes)
    out = np.zeros((len(models), 3))
    start = 0
    for i, m in enumerate(models):
        xi = x[start : start + m.force_dimension]
        start += m.force_dimension
        if m is ContactModel.FRICTIONLESS:
            out[i, 2] = xi[0]
        else:
            out[i] = xi[:3]
    return out


def path_samples(positions: np.ndarray, most: int) -> np.ndarray:
    """At most `most` of `positions` (n, 3), evenly spread, the first and last kept."""
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    if len(positions) <= most:
        return positions
    return positions[np.unique(np.linspace(0, len(positions) - 1, most).round().astype(int))]


def status_text(status: Optional[StatusState], note: str = '') -> str:
    """Lines of the status marker: state and progress, errors [mm, deg], grasp quality, the
    reason and `note`."""
    lines = []
    if status is not None:
        name = (
            STATE_NAMES[status.state]
            if 0 <= status.state < len(STATE_NAMES)
            else f'state {status.state}'
        )
        lines.append(f'{name}  {100.0 * status.progress:.0f} %')
        lines.append(
            f'error {1e3 * status.position_error:.2f} mm  '
            f'{math.degrees(status.orientation_error):.2f} deg'
        )
        lines.append(f'grasp quality {status.grasp_quality:.3f}')
        if status.reason:
            lines.append(status.reason)
    else:
        lines.append('no status')
    if note:
        lines.append(note)
    return '\n'.join(lines)


# -- messages to state: any object with the message's fields (an rclpy message, or one that
# mcap_ros2 decoded from a recording) -------------------------------------------------------


def _vector(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z], dtype=float)


def pose_from_message(pose) -> tuple:
    """(position (3,) [m], quaternion xyzw) of a geometry_msgs/Pose; InvalidInputError on a
    non-finite position or a quaternion not near unit (`cosam_core.screws.checked_quaternion`;
    a near-unit one is normalised)."""
    position = _vector(pose.position)
    if not np.isfinite(position).all():
        raise InvalidInputError('pose position is not finite', position)
    o = pose.orientation
    return position, checked_quaternion(np.array([o.x, o.y, o.z, o.w], dtype=float))


def contacts_from_message(msg) -> tuple:
    """The `ContactState`s of a cosam_msgs/ContactArray, in message (finger) order."""
    return tuple(
        ContactState(
            int(c.finger),
            bool(c.in_contact),
            _vector(c.point_world),
            _vector(c.normal_world),
            _vector(c.force_contact),
        )
        for c in msg.contacts
    )


def desired_from_message(msg) -> np.ndarray:
    """(k, 3) [N] x^d of a cosam_msgs/GraspForces (`contact_force_vectors`)."""
    return contact_force_vectors(list(msg.contact_models), np.asarray(msg.contact_forces))


def status_from_message(msg) -> StatusState:
    """The `StatusState` of a cosam_msgs/ManipulationStatus."""
    return StatusState(
        int(msg.state),
        float(msg.progress),
        float(msg.position_error),
        float(msg.orientation_error),
        float(msg.grasp_quality),
        str(msg.reason),
    )


def path_from_message(msg) -> Optional[PathState]:
    """The object positions and goal of a cosam_msgs/GraspPath (None: no configurations)."""
    if not msg.configurations:
        return None
    poses = [pose_from_message(c.object_pose) for c in msg.configurations]
    return PathState(np.array([p for p, _ in poses]), poses[-1][0], poses[-1][1])


def fingertip_count(model: mujoco.MjModel) -> int:
    """Number of fingers of a hand model: its sites named finger<i>_tip."""
    return sum(1 for i in range(model.nsite) if model.site(i).name.endswith(TIP_SITE_SUFFIX))


def geom_rgba(model: mujoco.MjModel, geom: int) -> tuple:
    """The colour a geom is drawn with: its material's, else its own rgba."""
    material = int(model.geom_matid[geom])
    rgba = model.mat_rgba[material] if material >= 0 else model.geom_rgba[geom]
    return tuple(float(v) for v in rgba)


def object_rgba(scene: str = 'scene') -> tuple:
    """The colour of the object in the scene MJCF `scene` of cosam_description."""
    model = mujoco.MjModel.from_xml_path(str(scene_path(scene)))
    return geom_rgba(model, model.geom(OBJECT_GEOM).id)


class HandGeometry:
    """The hand's visual geoms (group `VISUAL_GROUP` of the MJCF) and MuJoCo's forward
    kinematics to place them; sizes [m] and poses come from MuJoCo's model and data."""

    def __init__(self, mjcf: Path = HAND_MJCF):
        self.model = mujoco.MjModel.from_xml_path(str(mjcf))
        self.data = mujoco.MjData(self.model)
        self.geoms = np.flatnonzero(self.model.geom_group == VISUAL_GROUP)
        self.finger_count = fingertip_count(self.model)
        self._qpos_address = {
            self.model.joint(j).name: int(self.model.jnt_qposadr[j])
            for j in range(self.model.njnt)
            if self.model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
        }
        mujoco.mj_kinematics(self.model, self.data)

    def check_joint_positions(self, names: tuple, positions: np.ndarray) -> np.ndarray:
        """`positions` [rad] as an array if they fit `names` and every name is a joint of the
        hand; else InvalidInputError naming what is wrong."""
        positions = np.asarray(positions, dtype=float).ravel()
        if len(names) != positions.size:
            raise InvalidInputError(
                f'{len(names)} joint names but {positions.size} positions', positions
            )
        if not np.isfinite(positions).all():
            raise InvalidInputError('joint positions are not finite', positions)
        unknown = [n for n in names if n not in self._qpos_address]
        if unknown:
            raise InvalidInputError(f'unknown joint {unknown[0]!r}', unknown)
        return positions

    def set_joint_positions(self, names: tuple, positions: np.ndarray) -> None:
        """Joint positions [rad] by name (others keep theirs), then mj_kinematics; bad ones
        raise InvalidInputError (`check_joint_positions`)."""
        positions = self.check_joint_positions(names, positions)
        for name, value in zip(names, positions, strict=True):
            self.data.qpos[self._qpos_address[name]] = value
        mujoco.mj_kinematics(self.model, self.data)

    def geom_poses(self) -> tuple:
        """(positions (n, 3) [m], rotations (n, 3, 3)) of the visual geoms, world frame."""
        return (
            self.data.geom_xpos[self.geoms].copy(),
            self.data.geom_xmat[self.geoms].reshape(-1, 3, 3).copy(),
        )


class SceneBuilder:
    """Marker descriptions of a `SceneState` (see the module docstring).

    model: the shared model (object radius [m], friction μ [-]); hand: the hand's geometry
    (None: no hand markers); fingers: contact slots (default: the hand's fingertips, else 3);
    rgba: the object's colour (default: the scene MJCF's).
    """

    def __init__(
        self,
        model: Model,
        style: SceneStyle = SceneStyle(),
        hand: Optional[HandGeometry] = None,
        fingers: Optional[int] = None,
        rgba: Optional[tuple] = None,
    ):
        self.style = style
        self.size = model.object.bounding_radius  # [m] the object's scale (goal axes)
        self.friction = model.object.friction
        # The object's markers in its body frame: (marker type, scale, offset (3,), axes).
        self.object_parts = [
            (marker, scale, piece.centre + offset * piece.axes[:, 2], piece.axes)
            for piece in object_pieces(model.object)
            for marker, scale, offset in primitive_parts(piece.kind, piece.size)
        ]
        self.hand = hand
        self.fingers = fingers or (hand.finger_count if hand is not None else 3)
        self.object_rgba = rgba if rgba is not None else object_rgba()
        self.cone_points = cone_triangles(self.friction, style.cone_length, style.cone_sides)
        self._hand_parts = self._hand_layout() if hand is not None else []
        self._hand_key = None
        self._hand_markers: list = []
        self._path_key = None
        self._path_markers: list = []

    # -- the whole scene --------------------------------------------------------------------

    @staticmethod
    def deleteall() -> MarkerSpec:
        """The DELETEALL marker: a viewer drops every marker it holds."""
        return MarkerSpec('', 0, action=DELETEALL)

    def markers(self, state: SceneState) -> list:
        """Every marker of the scene, each of its stable ids once (ADD or DELETE)."""
        return (
            self.hand_markers(state.joint_names, state.joint_positions)
            + self.object_markers(state.object_position, state.object_quaternion)
            + self.grasp_markers(state.contacts, state.desired_forces)
            + self.path_markers(state.path)
            + self.status_markers(state.status, state.note)
        )

    # -- hand ---------------------------------------------------------------------------------

    def _hand_layout(self) -> list:
        """The static part of each hand marker, computed once: [(geom index, marker type,
        scale (3,) [m], rgba, offset [m] along the geom's z axis)] (`primitive_parts`)."""
        model = self.hand.model
        parts = []
        for index, geom in enumerate(self.hand.geoms):
            # MuJoCo's type name is the kind (`cosam_core.object_pieces.Piece`).
            kind = mujoco.mjtGeom(int(model.geom_type[geom])).name.removeprefix('mjGEOM_')
            try:
                solid = primitive_parts(kind.lower(), model.geom_size[geom])
            except InvalidInputError:
                raise InvalidInputError(
                    f'hand geom {model.geom(geom).name!r} has a type the '
                    f'scene cannot draw ({kind})',
                    int(model.geom_type[geom]),
                ) from None
            rgba = geom_rgba(model, geom)
            parts += [(index, marker, scale, rgba, offset) for marker, scale, offset in solid]
        return parts

    def hand_markers(self, names: Optional[tuple], positions: Optional[np.ndarray]) -> list:
        """The hand's geoms at joint positions [rad] (None: DELETE); raises
        InvalidInputError for bad joint positions (`HandGeometry.set_joint_positions`)."""
        if self.hand is None:
            return []
        if names is None or positions is None:
            return [MarkerSpec('hand', i, action=DELETE) for i in range(len(self._hand_parts))]
        key = (tuple(names), np.asarray(positions, dtype=float).tobytes())
        if key == self._hand_key:
            return self._hand_markers
        self.hand.set_joint_positions(names, positions)
        xpos, xmat = self.hand.geom_poses()
        quaternions = [quaternion_from_matrix(R) for R in xmat]
        out = [
            MarkerSpec(
                'hand',
                marker_id,
                kind,
                position=xpos[index] + offset * xmat[index][:, 2] if offset else xpos[index],
                orientation=quaternions[index],
                scale=scale,
                rgba=rgba,
            )
            for marker_id, (index, kind, scale, rgba, offset) in enumerate(self._hand_parts)
        ]
        self._hand_key, self._hand_markers = key, out
        return out

    # -- object -----------------------------------------------------------------------------

    def object_markers(
        self, position: Optional[np.ndarray], quaternion: Optional[np.ndarray]
    ) -> list:
        """The object: its parts (`object_pieces`, `primitive_parts`; one sphere for the ball)
        at its pose (None: DELETE)."""
        if position is None or quaternion is None:
            return [MarkerSpec('object', i, action=DELETE) for i in range(len(self.object_parts))]
        ids = range(len(self.object_parts))
        return self._object_at('object', ids, position, quaternion, self.object_rgba)

    def _object_at(
        self, ns: str, ids, position: np.ndarray, quaternion: np.ndarray, rgba: tuple
    ) -> list:
        """The object's parts at a pose (position [m], quaternion xyzw, world), marker ids
        `ids` (one per part), colour rgba."""
        position = np.asarray(position, dtype=float)
        quaternion = np.asarray(quaternion, dtype=float)
        R = matrix_from_quaternion(quaternion)
        return [
            MarkerSpec(
                ns,
                marker_id,
                kind,
                position=position + R @ offset,
                orientation=quaternion
                if len(self.object_parts) == 1
                else quaternion_from_matrix(R @ axes),
                scale=scale,
                rgba=rgba,
            )
            for marker_id, (kind, scale, offset, axes) in zip(ids, self.object_parts, strict=True)
        ]

    # -- contacts and forces ----------------------------------------------------------------

    def grasp_markers(self, contacts: tuple, desired: Optional[np.ndarray]) -> list:
        """Contact points, measured and desired force arrows and friction cones, one slot per
        finger; `desired` (k, 3) [N] per contact of `contacts` (contact frames), or None."""
        style = self.style
        if desired is not None and len(desired) != len(contacts):
            desired = None
        slots = {}
        for i, contact in enumerate(contacts):
            slot = int(contact.finger) - 1
            if (
                not (0 <= slot < self.fingers)
                or not contact.in_contact
                or not np.isfinite(contact.force).all()
            ):
                continue
            try:
                _, R = contact_frame(contact.point, contact.normal)
            except InvalidInputError:
                continue
            slots[slot] = (contact, R, None if desired is None else desired[i])
        out = []
        arrow_scale = style.arrow_width * np.array([1.0, HEAD_WIDTH, HEAD_LENGTH])
        for slot in range(self.fingers):
            if slot not in slots:
                out += [
                    MarkerSpec(ns, slot, action=DELETE)
                    for ns in (
                        'contact_points',
                        'measured_forces',
                        'desired_forces',
                        'friction_cones',
                    )
                ]
                continue
            contact, R, wanted = slots[slot]
            point = np.asarray(contact.point, dtype=float)
            out.append(
                MarkerSpec(
                    'contact_points',
                    slot,
                    SPHERE,
                    position=point,
                    scale=np.full(3, style.point_size),
                    rgba=CONTACT_RGBA,
                )
            )
            out.append(
                MarkerSpec(
                    'measured_forces',
                    slot,
                    ARROW,
                    scale=arrow_scale,
                    rgba=MEASURED_RGBA,
                    points=force_arrow(point, R @ contact.force, style.force_scale),
                )
            )
            if wanted is None:
                out.append(MarkerSpec('desired_forces', slot, action=DELETE))
            else:
                out.append(
                    MarkerSpec(
                        'desired_forces',
                        slot,
                        ARROW,
                        scale=DESIRED_WIDTH * arrow_scale,
                        rgba=DESIRED_RGBA,
                        points=force_arrow(point, R @ wanted, style.force_scale),
                    )
                )
            use = friction_use(contact.force, self.friction)
            out.append(
                MarkerSpec(
                    'friction_cones',
                    slot,
                    TRIANGLE_LIST,
                    position=point,
                    orientation=quaternion_from_matrix(R),
                    scale=np.ones(3),
                    rgba=friction_use_rgba(use, style.cone_alpha),
                    points=self.cone_points,
                )
            )
        return out

    # -- path and goal ----------------------------------------------------------------------

    def path_markers(self, path: Optional[PathState]) -> list:
        """The path's line strip and the goal pose (None: DELETE); kept while `path` is the
        same object."""
        if path is None:
            return [MarkerSpec('path', 0, action=DELETE)] + [
                MarkerSpec('goal', i, action=DELETE) for i in self._goal_ids()
            ]
        if path is self._path_key:
            return self._path_markers
        style = self.style
        points = path_samples(path.positions, style.path_points)
        goal = np.asarray(path.goal_position, dtype=float)
        quaternion = np.asarray(path.goal_quaternion, dtype=float)
        R = matrix_from_quaternion(quaternion)
        out = [
            MarkerSpec(
                'path',
                0,
                LINE_STRIP,
                scale=np.array([style.arrow_width, 0, 0]),
                rgba=PATH_RGBA,
                points=points,
            )
            if len(points) >= 2
            else MarkerSpec('path', 0, action=DELETE)
        ]
        parts = [i for i in self._goal_ids() if i not in GOAL_AXIS_IDS]
        out += self._object_at(
            'goal', parts, goal, quaternion, self.object_rgba[:3] + (GOAL_ALPHA,)
        )
        length = GOAL_AXIS_LENGTH * self.size
        for axis in range(3):
            out.append(
                MarkerSpec(
                    'goal',
                    GOAL_AXIS_IDS[axis],
                    ARROW,
                    scale=style.arrow_width * np.array([1.0, HEAD_WIDTH, HEAD_LENGTH]),
                    rgba=AXIS_RGBA[axis],
                    points=np.array([goal, goal + length * R[:, axis]]),
                )
            )
        self._path_key, self._path_markers = path, out
        return out

    def _goal_ids(self) -> list:
        """The goal's ids: the object's first part 0, the axes 1-3, its other parts 4 on."""
        return [0, *GOAL_AXIS_IDS, *range(4, 3 + len(self.object_parts))]

    # -- status -----------------------------------------------------------------------------

    def status_markers(self, status: Optional[StatusState], note: str = '') -> list:
        """The status text at `text_position` (world)."""
        return [
            MarkerSpec(
                'status',
                0,
                TEXT_VIEW_FACING,
                position=np.asarray(self.style.text_position, dtype=float),
                scale=np.array([0.0, 0.0, self.style.text_height]),
                rgba=TEXT_RGBA,
                text=status_text(status, note),
            )
        ]
