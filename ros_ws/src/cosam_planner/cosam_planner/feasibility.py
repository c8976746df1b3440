"""Feasible configurations of the manipulation system: Definition 1 of the paper (§3).

A configuration c = (g_po, η, θ, F) is feasible when

* the system is collision free: no hand link, palm, object or scene obstacle closer than a
  clearance to another (the fingertip spheres touching the object are the grasp itself),
  checked with MuJoCo on the same scene MJCF the simulator runs, the object's geoms those of
  the simulator (`cosam_sim.simulation.object_geoms`, the model's shape), plus obstacles
  added at run time;
* (g_po, η, θ) satisfy the closure constraints (8) within tolerance (closure_residual; on
  another shape than the ball `surface_kinematics.closure_residual` on the patch of each
  contact);
* θ and η are within the limits (7): joint position limits, contact latitude on the ball (on
  another shape: each α_o on its patch of the surface), contact on the tip's hemispherical cap;
* a grasp force exists for F (Problem 1): eq. (1) F = G x, τ = Jᵀx + g_ext, the effort
  limits (2) and the exact friction cones (4), built by cosam_core.grasp_model.grasp_force_problem
  with the shared model's grasp limits: the very problem the controller's force optimiser
  solves, so a configuration the planner accepts is one the controller can hold.

A failed check names the constraint it violates, e.g. 'collision: finger2_distal_collision-
obstacle', 'joint_limit: finger3_abduction', 'closure: finger1', 'grasp_force: infeasible ...'.

Frames: world = palm frame (z up); the object frame has its origin at the object's centre.
Units: SI, angles in radians (α_o in the units of its patch's chart).
"""

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
import threading
from typing import Optional

import mujoco
import numpy as np
import pinocchio as pin

from cosam_core import surface_kinematics as sk
from cosam_core.contact_kinematics import closure_residual, contact_point_and_normal
from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_core.grasp_forces import GraspForceProblem, GraspForceResult, solve_grasp_forces
from cosam_core.grasp_model import contact_rotations, grasp_force_problem, object_weight_wrench
from cosam_core.hand_model import HandModel, fingertip_poses
from cosam_core.model import Model, ObjectModel, load_model
from cosam_core.surfaces import SEAM_TOLERANCE
from cosam_core.tip_contacts import TipContacts, measure_tip_contacts, tip_surface
from cosam_description import scene_path
from cosam_sim.simulation import object_geoms

BALL_GEOM = 'ball_geom'
BALL_BODY = 'ball'
BALL_JOINT = 'ball_joint'
OBSTACLE_SHAPES = ('box', 'sphere', 'cylinder', 'ellipsoid')
_SHAPE_TYPES = {
    'box': mujoco.mjtGeom.mjGEOM_BOX,
    'sphere': mujoco.mjtGeom.mjGEOM_SPHERE,
    'cylinder': mujoco.mjtGeom.mjGEOM_CYLINDER,
    'ellipsoid': mujoco.mjtGeom.mjGEOM_ELLIPSOID,
}
_SIZE_LENGTHS = {'box': 3, 'sphere': 1, 'cylinder': 2, 'ellipsoid': 3}


@dataclass(frozen=True)
class Obstacle:
    """A static obstacle added at run time (world frame).

    name: unique name (the planner node uses 'marker:<ns>/<id>'); shape: one of OBSTACLE_SHAPES;
    size: MuJoCo geom size [m]: box half extents (3), sphere radius (1), cylinder (radius,
    half height) (2), ellipsoid semi-axes (3); pose: the shape's frame in the world frame
    (cylinder axis along its z).
    """

    name: str
    shape: str
    size: tuple
    pose: pin.SE3

    def __post_init__(self) -> None:
        if self.shape not in OBSTACLE_SHAPES:
            raise InvalidInputError(
                f'obstacle {self.name!r}: unknown shape {self.shape!r} (one of {OBSTACLE_SHAPES})',
                self.shape,
            )
        size = np.asarray(self.size, dtype=float)
        if (
            size.shape != (_SIZE_LENGTHS[self.shape],)
            or not np.all(np.isfinite(size))
            or (np.any(size <= 0.0))
        ):
            raise InvalidInputError(
                f'obstacle {self.name!r}: a {self.shape} needs '
                f'{_SIZE_LENGTHS[self.shape]} positive finite sizes [m], '
                f'got {self.size!r}',
                self.size,
            )
        if not np.all(np.isfinite(self.pose.homogeneous)):
            raise InvalidInputError(f'obstacle {self.name!r}: pose is not finite', self.pose)
        object.__setattr__(self, 'size', tuple(float(s) for s in size))


@dataclass(frozen=True)
class Collision:
    """Two geoms closer than the clearance: names and signed distance [m] (< 0: overlap)."""

    geom1: str
    geom2: str
    distance: float

    def __str__(self) -> str:
        return f'{self.geom1}-{self.geom2}'


class CollisionScene:
    """The scene MJCF compiled by MuJoCo with the object's shape and run-time obstacles.

    Immutable once built (with_obstacles returns a new scene), so a planner thread can keep
    using the scene it started with while obstacles change. One scratch MjData per thread.

    scene: name of a cosam_description scene ('scene', 'scene_obstacle') or an MJCF path;
    ball_radius [m]: a ball of that radius (the scene's ball geom resized); object_model: else
    the object of this shape (`cosam_core.model.ObjectModel`; its geoms the simulator's,
    `cosam_sim.simulation.object_geoms`); neither: the shared model's object; obstacles:
    run-time obstacles; clearance: smallest accepted distance between two geoms [m] (MuJoCo
    reports every pair closer than the geom margin, set to it);
    ignored_geoms: environment geoms never checked (the floor under the palm touches the posts).
    """

    def __init__(
        self,
        scene: str | Path = 'scene',
        ball_radius: Optional[float] = None,
        obstacles: Sequence[Obstacle] = (),
        clearance: float = 0.002,
        ignored_geoms: Sequence[str] = ('floor',),
        object_model: Optional[ObjectModel] = None,
    ):
        if ball_radius is None:
            if object_model is None:
                object_model = load_model().object
            if not isinstance(object_model, ObjectModel):
                raise InvalidInputError(
                    f'object_model must be a cosam_core.model.ObjectModel, got {object_model!r}'
                )
            if object_model.is_ball:
                ball_radius = object_model.radius
        if ball_radius is not None:
            if not (np.isfinite(ball_radius) and ball_radius > 0.0):
                raise InvalidInputError(f'ball_radius must be positive [m], got {ball_radius}')
            object_model = None
        if not (np.isfinite(clearance) and clearance >= 0.0):
            raise InvalidInputError(f'clearance must be >= 0 [m], got {clearance}')
        self.scene = scene
        # The ball's radius [m], or None for another shape (object_model).
        self.ball_radius = None if ball_radius is None else float(ball_radius)
        self.object_model = object_model
        self.clearance = float(clearance)
        self.ignored_geoms = tuple(ignored_geoms)
        self.obstacles = tuple(obstacles)
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            raise InvalidInputError(f'obstacle names must be unique, got {names}', names)
        path = Path(scene) if str(scene).endswith('.xml') else scene_path(str(scene))
        spec = mujoco.MjSpec.from_file(str(path))
        if object_model is None:
            spec.geom(BALL_GEOM).size[0] = self.ball_radius
        else:
            object_geoms(spec, object_model)
        for obstacle in self.obstacles:
            geom = spec.worldbody.add_geom()
            geom.name = obstacle.name
            geom.type = _SHAPE_TYPES[obstacle.shape]
            size = list(obstacle.size) + [0.0] * (3 - len(obstacle.size))
            geom.size = size
            geom.pos = obstacle.pose.translation
            q = pin.Quaternion(obstacle.pose.rotation)
            geom.quat = [q.w, q.x, q.y, q.z]
        self.model = spec.compile()
        # Contacts are reported for pairs closer than the margin: the clearance.
        self.model.geom_margin[:] = self.clearance
        self.model.geom_gap[:] = 0.0
        m = self.model
        self.ball_geom = m.geom(BALL_GEOM).id
        ball_body = int(m.geom_bodyid[self.ball_geom])
        # Every geom of the object (the rounded box is several; the ball one).
        self.object_geoms = frozenset(
            g for g in range(m.ngeom) if int(m.geom_bodyid[g]) == ball_body
        )
        ball_joint = m.joint(BALL_JOINT)
        self._ball_qpos = int(ball_joint.qposadr[0])
        self._hand_qpos = None
        self.tip_geoms = frozenset(
            g for g in range(m.ngeom) if m.geom(g).name.endswith('_tip_collision')
        )
        ignored = set()
        for name in self.ignored_geoms:
            gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
            if gid >= 0:
                ignored.add(gid)
        self._ignored = frozenset(ignored)
        self._ball_body = m.body(BALL_BODY).id
        # Geoms of the environment (world body and bodies welded to it), which the ball and
        # the moving links must clear.
        self.static_geoms = frozenset(
            g
            for g in range(m.ngeom)
            if m.body_weldid[m.geom_bodyid[g]] == 0 and m.geom_contype[g] | m.geom_conaffinity[g]
        )
        self._local = threading.local()

    def with_obstacles(self, obstacles: Sequence[Obstacle]) -> 'CollisionScene':
        """A new scene: the same MJCF, object and settings with these run-time obstacles."""
        return CollisionScene(
            self.scene,
            self.ball_radius,
            obstacles,
            self.clearance,
            self.ignored_geoms,
            object_model=self.object_model,
        )

    def holds(self, obj: ObjectModel) -> bool:
        """Whether this scene's object is `obj`'s shape and sizes."""
        if self.object_model is None:
            return obj.is_ball and abs(self.ball_radius - obj.radius) <= 1e-12
        return (self.object_model.shape, self.object_model.sizes) == (obj.shape, obj.sizes)

    def _data(self) -> mujoco.MjData:
        data = getattr(self._local, 'data', None)
        if data is None:
            data = mujoco.MjData(self.model)
            self._local.data = data
        return data

    def set_hand_joints(self, joint_names: Sequence[str]) -> None:
        """Map the hand's joint order (HandModel.joint_names) to MuJoCo qpos addresses."""
        self._hand_qpos = np.array([self.model.joint(n).qposadr[0] for n in joint_names])

    def _place(self, q: Optional[np.ndarray], T_world_object: pin.SE3) -> mujoco.MjData:
        data = self._data()
        m = self.model
        if q is not None:
            if self._hand_qpos is None:
                raise InvalidInputError('set_hand_joints must be called before placing q')
            data.qpos[self._hand_qpos] = q
        p = T_world_object.translation
        quat = pin.Quaternion(T_world_object.rotation)
        data.qpos[self._ball_qpos : self._ball_qpos + 3] = p
        data.qpos[self._ball_qpos + 3 : self._ball_qpos + 7] = [quat.w, quat.x, quat.y, quat.z]
        mujoco.mj_kinematics(m, data)
        mujoco.mj_collision(m, data)
        return data

    def collisions(self, q: np.ndarray, T_world_object: pin.SE3) -> list[Collision]:
        """Pairs closer than the clearance, closest first, with the hand at q [rad] and the
        object at T_world_object; the fingertip spheres touching the object are allowed.
        """
        data = self._place(q, T_world_object)
        return self._report(data, hand=True)

    def object_collisions(self, T_world_object: pin.SE3) -> list[Collision]:
        """Pairs of the object with the environment (palm, scene and run-time obstacles)
        closer than the clearance, wherever the hand is: a pose the object itself cannot take.
        """
        data = self._place(None, T_world_object)
        return self._report(data, hand=False)

    def _report(self, data: mujoco.MjData, hand: bool) -> list[Collision]:
        if data.ncon == 0:
            return []
        geoms = data.contact.geom[: data.ncon]
        dist = data.contact.dist[: data.ncon]
        m = self.model
        found = []
        for (g1, g2), distance in zip(geoms.tolist(), dist.tolist(), strict=True):
            if distance >= self.clearance or g1 in self._ignored or g2 in self._ignored:
                continue
            if g1 in self.object_geoms or g2 in self.object_geoms:
                other = g2 if g1 in self.object_geoms else g1
                if other in self.tip_geoms:
                    continue  # the grasp itself
                if not hand and other not in self.static_geoms:
                    continue
            elif not hand:
                continue
            if g1 in self.static_geoms and g2 not in self.static_geoms:
                g1, g2 = g2, g1  # the moving geom first: 'finger2_distal_collision-obstacle'
            found.append(Collision(m.geom(g1).name, m.geom(g2).name, distance))
        found.sort(key=lambda c: c.distance)
        return found

    def geom_distance(
        self, q: np.ndarray, T_world_object: pin.SE3, geom1: str, geom2: str, distmax: float = 0.1
    ) -> float:
        """Signed distance [m] between two named geoms (mj_geomDistance, up to distmax)."""
        data = self._place(q, T_world_object)
        return float(
            mujoco.mj_geomDistance(
                self.model,
                data,
                self.model.geom(geom1).id,
                self.model.geom(geom2).id,
                distmax,
                None,
            )
        )


@dataclass(frozen=True)
class GraspState:
    """A configuration c = (g_po, η, θ, F) of the manipulation system (paper §3).

    object_pose: g_po, object frame in the world (palm) frame; contact_coordinates: η, (k, 5)
    [rad]; joint_positions: θ, (nq,) [rad]; object_wrench: F, (6,) [N, N·m], the wrench the
    fingers apply to the object, object frame (eq. (1)); penetration: depth of each tip sphere
    into the object [m], (k,) (the squeeze under position servos; 0 for touching);
    object_patches: the patch of the object's surface each α_o is in the chart of (k,)
    (None: patch 0 for all, as on the ball).
    """

    object_pose: pin.SE3
    contact_coordinates: np.ndarray
    joint_positions: np.ndarray
    object_wrench: np.ndarray
    penetration: np.ndarray = field(default_factory=lambda: np.zeros(3))
    object_patches: Optional[tuple] = None

    def patches(self) -> tuple:
        """The patch of each contact (object_patches, or 0 for all)."""
        if self.object_patches is None:
            return (0,) * len(self.contact_coordinates)
        return tuple(self.object_patches)


@dataclass(frozen=True)
class FeasibilityConfig:
    """Limits and tolerances of Definition 1 (SI units, angles in radians).

    model: the shared model (cosam_core.model): the object's shape, mass and friction, and the
    grasp limits of Problem 1 (the controller's); closure_tolerance: accepted position part of
    the closure residual (8) [m]; closure_rotation_tolerance: accepted rotation part [rad];
    joint_limit_tolerance: accepted excess over a position limit (7) [rad];
    max_contact_latitude: largest |latitude| of a contact on the ball [rad] (like the
    controller's latitude band, the ball's only: another shape's contacts need only be on
    their patches, within contact_patch_tolerance [m]);
    max_tip_contact_angle: largest angle between a contact's tip normal and the distal link's
    axis (the hemispherical cap is ≤ π/2) [rad]; check_rotation_closure: also check the rotation
    part of (8) (off when η's contact angle and tip coordinates are not tracked).
    """

    model: Model = field(default_factory=load_model)
    closure_tolerance: float = 1e-5
    closure_rotation_tolerance: float = 1e-4
    joint_limit_tolerance: float = 1e-9
    max_contact_latitude: float = 1.0
    max_tip_contact_angle: float = 2.4
    check_rotation_closure: bool = True
    contact_patch_tolerance: float = 1e-6

    def __post_init__(self) -> None:
        positive = (
            'closure_tolerance',
            'closure_rotation_tolerance',
            'max_contact_latitude',
            'max_tip_contact_angle',
        )
        for name in positive:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0.0):
                raise InvalidInputError(f'{name} must be positive and finite, got {value!r}')
        if not isinstance(self.model, Model):
            raise InvalidInputError(f'model must be a cosam_core.model.Model, got {self.model!r}')
        value = self.joint_limit_tolerance
        if not (np.isfinite(value) and value >= 0.0):
            raise InvalidInputError(
                f'joint_limit_tolerance must be >= 0 and finite, got {value!r}'
            )

    @property
    def ball_radius(self) -> float:
        """The object's radius R [m] (the shared model's; a ball's, None for an ellipsoid or
        a rounded box)."""
        return self.model.object.radius

    @property
    def is_ball(self) -> bool:
        """Whether the object is the ball (contacts in its closed forms)."""
        return self.model.object.is_ball


@dataclass(frozen=True)
class FeasibilityResult:
    """Outcome of a Definition 1 check.

    feasible: all constraints met; violated: '' or the first violated constraint, as
    '<kind>: <what>' with kind one of 'input', 'collision', 'joint_limit', 'contact_limit',
    'closure', 'grasp_force'; details: human-readable numbers; grasp_forces: the Problem 1
    result when it was solved; collisions: every pair closer than the clearance.
    """

    feasible: bool
    violated: str = ''
    details: str = ''
    grasp_forces: Optional[GraspForceResult] = None
    collisions: tuple = ()

    @property
    def kind(self) -> str:
        """The violated constraint's kind ('' when feasible)."""
        return self.violated.split(':', 1)[0]

    def __str__(self) -> str:
        if self.feasible:
            return 'feasible'
        return f'{self.violated} ({self.details})' if self.details else self.violated


class FeasibilityChecker:
    """Definition 1 for one hand, scene and set of limits (see the module docstring).

    hand: the hand model (its scratch data makes a checker single-threaded; the planner node
    gives every thread its own); scene: the collision scene (replace it with set_scene when
    obstacles change); config: limits and tolerances.
    """

    def __init__(
        self,
        hand: HandModel,
        scene: CollisionScene,
        config: FeasibilityConfig = FeasibilityConfig(),
    ):
        if not scene.holds(config.model.object):
            raise InvalidInputError(
                'scene and config disagree on the object (the ball radius or the shape)',
                (scene.ball_radius, scene.object_model, config.model.object),
            )
        self.hand = hand
        self.config = config
        self.model = config.model
        self.surface = config.model.object.surface()
        self.is_ball = config.is_ball
        self.scene = scene
        scene.set_hand_joints(hand.joint_names)
        self._cap_axes = np.array([self._cap_axis(i) for i in range(hand.num_fingers)])

    def set_scene(self, scene: CollisionScene) -> None:
        """Use another collision scene (e.g. with new run-time obstacles)."""
        scene.set_hand_joints(self.hand.joint_names)
        self.scene = scene

    def _cap_axis(self, finger: int) -> np.ndarray:
        """Axis of the tip's hemispherical cap in the tip frame: the distal link's direction,
        from the joint before the tip body to the tip centre (read from the model)."""
        model = self.hand.model
        frame = model.frames[self.hand.tip_frame_ids[finger]]
        joint = frame.parentJoint
        placement = model.jointPlacements[joint] * frame.placement
        if np.linalg.norm(placement.translation) < 1e-9:
            # The tip frame sits on its own (spin) joint: use the parent joint's offset.
            placement = model.jointPlacements[joint]
        direction = placement.translation / np.linalg.norm(placement.translation)
        return placement.rotation.T @ direction

    def object_wrench(
        self, T_world_object: pin.SE3, extra_wrench: Optional[np.ndarray] = None
    ) -> np.ndarray:
        """F [N, N·m], object frame: the wrench that holds the object against gravity (−m g,
        from the MJCF's gravity), plus extra_wrench (object frame) if given."""
        F = object_weight_wrench(T_world_object, self.model.object.mass, self.hand.gravity)
        if extra_wrench is not None:
            extra = np.asarray(extra_wrench, dtype=float)
            if extra.shape != (6,) or not np.all(np.isfinite(extra)):
                raise InvalidInputError('extra_wrench must be 6 finite numbers [N, N·m]', extra)
            F = F + extra
        return F

    def grasp_force_problem(self, state: GraspState) -> GraspForceProblem:
        """Problem 1 at c: G, J, g_ext, effort limits (2) and the cones (4) for F = c.F, the
        controller's problem (cosam_core.grasp_model.grasp_force_problem)."""
        hand, R = self.hand, self.model.object.radius
        q = state.joint_positions
        T_wo = state.object_pose
        if self.is_ball:
            contacts = [
                contact_point_and_normal(T_wo, tip, R, hand.tip_radius[i])
                for i, tip in enumerate(fingertip_poses(hand, q))
            ]
            points = np.array([point for point, _ in contacts])
            normals = np.array([normal for _, normal in contacts])
        else:
            _, points, normals = self.tip_contacts(state)
        R_world_contact = contact_rotations(normals)
        return grasp_force_problem(
            hand,
            q,
            T_wo,
            points,
            R_world_contact,
            state.object_wrench,
            self.model.object.friction,
            self.model.grasp,
        )

    def tip_contacts(self, state: GraspState) -> tuple:
        """(`TipContacts`, points (k, 3) [m], inward normals (k, 3), world frame) of the tips
        at θ on the object's surface: `cosam_core.tip_contacts.measure_tip_contacts` (eq. (8)
        inverted: from the object's point nearest each tip's centre, the state's η and
        patches the fallback start); KinematicsError if Newton's method fails from both."""
        hand = self.hand
        tips = fingertip_poses(hand, state.joint_positions)
        previous = TipContacts.checked(
            self.surface,
            hand.tip_radius,
            state.contact_coordinates,
            state.patches(),
            -np.asarray(state.penetration, dtype=float),
        )
        return measure_tip_contacts(
            state.object_pose,
            np.array([tip.rotation for tip in tips]),
            np.array([tip.translation for tip in tips]),
            self.surface,
            hand.tip_radius,
            previous,
        )

    def closure_residuals(self, state: GraspState) -> np.ndarray:
        """Per finger, the norms of the position [m] and rotation [rad] parts of the closure
        residual (8) (closure_residual with the state's penetration; on another shape than the
        ball `surface_kinematics.closure_residual` on each contact's patch), shape (k, 2)."""
        tips = fingertip_poses(self.hand, state.joint_positions)
        eta = np.asarray(state.contact_coordinates, dtype=float)
        gaps = -np.asarray(state.penetration, dtype=float)
        if self.is_ball:
            residuals = closure_residual(
                state.object_pose, tips, eta, self.config.ball_radius, self.hand.tip_radius, gaps
            ).reshape(len(tips), 2, 3)
            return np.sqrt(np.vecdot(residuals, residuals))
        patches = state.patches()
        out = np.zeros((len(tips), 2))
        for i, tip in enumerate(tips):
            residual = sk.closure_residual(
                state.object_pose,
                tip,
                eta[i],
                self.surface.patches[patches[i]],
                tip_surface(float(self.hand.tip_radius[i])).patches[0],
                gap=float(gaps[i]),
            )
            out[i] = np.linalg.norm(residual[:3]), np.linalg.norm(residual[3:])
        return out

    def check(
        self,
        state: GraspState,
        check_forces: bool = True,
        check_collisions: bool = True,
        check_closure: bool = True,
        warm_start: Optional[GraspForceResult] = None,
    ) -> FeasibilityResult:
        """Definition 1 for c = state; cheap checks first, the grasp force problem last.

        check_forces / check_collisions / check_closure: skip those parts (e.g. where they
        were checked at the planning resolution already); warm_start: a Problem 1 result of a
        nearby configuration.
        """
        found = self._first_outside_limits([state])
        if found is not None:
            return found[1]
        found = self._closure_and_collisions(state, check_closure, check_collisions)
        if found is not None:
            return found
        # Problem 1: eq. (1), (2), (4).
        result = None
        if check_forces:
            try:
                problem = self.grasp_force_problem(state)
            except KinematicsError as error:  # another shape: the contacts not found
                return FeasibilityResult(False, 'closure: contacts', str(error))
            result = solve_grasp_forces(problem, warm_start=warm_start)
            if not result.feasible:
                limits = self.model.grasp
                return FeasibilityResult(
                    False,
                    f'grasp_force: {result.status}',
                    f'normal force {limits.min_normal_force}–{limits.max_normal_force} N, '
                    f'μ {self.model.object.friction} less {limits.friction_margin:.0%} margin, '
                    f'effort ≤ {limits.effort_margin:g} of the limits',
                    grasp_forces=result,
                )
        return FeasibilityResult(True, grasp_forces=result)

    def first_infeasible_sample(
        self,
        states: Sequence[GraspState],
        closure_stride: int = 1,
        tick: Optional[Callable[[], None]] = None,
    ) -> Optional[tuple[int, FeasibilityResult]]:
        """The first of `states` that fails Definition 1 without the grasp forces, as `check`
        would report it, and its index; None if all pass. The closure (8) is checked on every
        closure_stride-th state and the last; the limits of all states at once; tick: called
        first and before each further state's closure and collision check (a planning
        budget's: it raises to stop)."""
        if tick is not None:
            tick()
        found = self._first_outside_limits(states)
        end = found[0] if found is not None else len(states)
        last = len(states) - 1
        stride = max(1, closure_stride)
        for k in range(end):
            if tick is not None and k > 0:
                tick()
            result = self._closure_and_collisions(
                states[k], k % stride == 0 or k == last, check_collisions=True
            )
            if result is not None:
                return k, result
        return found

    def _first_outside_limits(
        self, states: Sequence[GraspState]
    ) -> Optional[tuple[int, FeasibilityResult]]:
        """The first of `states` with bad input (shapes, values not finite) or outside the
        limits (7) (joints, then the contacts on the object and on the tip cap), with what
        it violates; None if none is. The states' arrays are checked stacked."""
        hand, cfg = self.hand, self.config
        k = hand.num_fingers
        count = len(states)
        for i, state in enumerate(states):
            shapes = (
                np.shape(state.joint_positions),
                np.shape(state.contact_coordinates),
                np.shape(state.object_wrench),
                np.shape(state.penetration),
            )
            if shapes != ((hand.nq,), (k, 5), (6,), (k,)):
                count = i
                q, eta, F, depth = shapes
                shape_error = FeasibilityResult(
                    False,
                    'input: shapes',
                    f'θ {q}, η {eta}, F {F}, penetration {depth}',
                )
                break
        else:
            shape_error = None
        if count == 0:
            return (0, shape_error) if shape_error is not None else None
        states = states[:count]
        q = np.array([s.joint_positions for s in states], dtype=float)
        eta = np.array([s.contact_coordinates for s in states], dtype=float)
        finite = (
            np.isfinite(q).all(axis=1)
            & np.isfinite(eta).all(axis=(1, 2))
            & np.isfinite(np.array([s.object_wrench for s in states], dtype=float)).all(axis=1)
            & np.isfinite(np.array([s.penetration for s in states], dtype=float)).all(axis=1)
            & np.isfinite(np.array([s.object_pose.homogeneous for s in states])).all(axis=(1, 2))
        )
        tol = cfg.joint_limit_tolerance
        with np.errstate(invalid='ignore'):
            joints = (q < hand.q_lower - tol) | (q > hand.q_upper + tol)
            latitude = np.abs(eta[:, :, 0]) > cfg.max_contact_latitude
            u, v = eta[:, :, 3], eta[:, :, 4]
            tip_normals = np.stack([np.cos(u) * np.cos(v), np.cos(u) * np.sin(v), np.sin(u)], -1)
            angles = np.arccos(np.clip(np.vecdot(tip_normals, self._cap_axes), -1.0, 1.0))
            cap = angles > cfg.max_tip_contact_angle
        bad = ~finite | joints.any(axis=1) | cap.any(axis=1)
        if self.is_ball:
            bad |= latitude.any(axis=1)
        for i in np.flatnonzero(bad).tolist() if self.is_ball else range(count):
            if not finite[i]:
                return i, FeasibilityResult(False, 'input: not finite', 'NaN or infinite values')
            outside = np.flatnonzero(joints[i])
            if outside.size:
                j = int(outside[0])
                return i, FeasibilityResult(
                    False,
                    f'joint_limit: {hand.joint_names[j]}',
                    f'{q[i, j]:.4f} rad outside [{hand.q_lower[j]:.4f}, {hand.q_upper[j]:.4f}]',
                )
            if not self.is_ball:
                off = self._off_surface(eta[i], states[i].object_patches)
                if off is not None:
                    return i, off
            high = np.flatnonzero(latitude[i])
            if self.is_ball and high.size:
                f = int(high[0])
                return i, FeasibilityResult(
                    False,
                    f'contact_limit: {hand.finger_names[f]} latitude',
                    f'|{eta[i, f, 0]:.4f}| rad > {cfg.max_contact_latitude:.4f} rad',
                )
            off = np.flatnonzero(cap[i])
            if off.size:
                f = int(off[0])
                return i, FeasibilityResult(
                    False,
                    f'contact_limit: {hand.finger_names[f]} tip',
                    f'contact {angles[i, f]:.3f} rad off the cap axis > '
                    f'{cfg.max_tip_contact_angle:.3f}',
                )
        return (count, shape_error) if shape_error is not None else None

    def _closure_and_collisions(
        self, state: GraspState, check_closure: bool, check_collisions: bool
    ) -> Optional[FeasibilityResult]:
        """What state violates of the closure (8) and the clearance (collisions from the same
        MJCF), in that order; None if neither (or neither is checked)."""
        hand, cfg = self.hand, self.config
        if check_closure:
            try:
                residuals = self.closure_residuals(state)
            except InvalidInputError as error:
                return FeasibilityResult(False, 'closure: η', str(error))
            for i, (position, rotation) in enumerate(residuals):
                if position > cfg.closure_tolerance or (
                    cfg.check_rotation_closure and rotation > cfg.closure_rotation_tolerance
                ):
                    return FeasibilityResult(
                        False,
                        f'closure: {hand.finger_names[i]}',
                        f'residual {position * 1e3:.4f} mm, {rotation:.2e} rad (tolerance '
                        f'{cfg.closure_tolerance * 1e3:.4f} mm, '
                        f'{cfg.closure_rotation_tolerance:.1e} rad)',
                    )
        if check_collisions:
            found = self.scene.collisions(
                np.asarray(state.joint_positions, dtype=float), state.object_pose
            )
            if found:
                worst = found[0]
                return FeasibilityResult(
                    False,
                    f'collision: {worst}',
                    f'distance {worst.distance * 1e3:.2f} mm < clearance '
                    f'{self.scene.clearance * 1e3:.2f} mm',
                    collisions=tuple(found),
                )
        return None

    def _off_surface(
        self, eta: np.ndarray, object_patches: Optional[tuple]
    ) -> Optional[FeasibilityResult]:
        """The limit (7) of a contact on another shape than the ball: each α_o on its patch
        (an unknown patch is an input error), within contact_patch_tolerance [m]; else None."""
        hand, k = self.hand, self.hand.num_fingers
        patches = (0,) * k if object_patches is None else tuple(object_patches)
        count = len(self.surface.patches)
        if len(patches) != k or not all(
            isinstance(p, (int, np.integer)) and 0 <= p < count for p in patches
        ):
            return FeasibilityResult(
                False, 'input: object_patches', f'{patches!r}: {k} indices below {count}'
            )
        tolerance = max(self.config.contact_patch_tolerance, SEAM_TOLERANCE)
        for i, p in enumerate(patches):
            patch = self.surface.patches[p]
            try:
                excess = patch.excess(eta[i, 0:2])
            except InvalidInputError as error:  # a chart singularity
                excess, why = np.inf, str(error)
            else:
                why = f'α_o {eta[i, 0:2].round(5).tolist()} {excess * 1e3:.3g} mm off'
            if excess > tolerance:
                return FeasibilityResult(
                    False,
                    f'contact_limit: {hand.finger_names[i]} off the {patch.name}',
                    why,
                )
        return None
