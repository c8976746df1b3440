"""The simulated hand, ball and sensors over MuJoCo, free of ROS.

`HandSimulation` owns one MuJoCo model compiled from a scene of cosam_description (the same
hand MJCF that Pinocchio loads), with the object's shape, sizes, mass, inertia and friction set
from the configuration (the scene's ball by default; `object_geoms` for the other shapes). It
advances physics under joint position targets (the hand's servos) and reads what a real
hand's sensors would give: joint states, the object pose (as vision sees it, with
optional noise) and tactile contacts (point, normal, force in the contact frame, contact
coordinates η of eq. (8)–(9), friction use and slip), with optional noise. For a shape other
than the ball the contact is the object's point nearest the tip centre and η is in the
object's chart (`cosam_core.surface_kinematics.contact_coordinates`, patch `object_patch`).

Everything random comes from one seeded generator, so equal seeds and commands give equal
states, bit for bit.
"""

from dataclasses import dataclass, field
import hashlib
import math
from typing import Optional

import mujoco
import numpy as np
import pinocchio as pin

from cosam_core.contact_kinematics import contact_coordinates_of_tips
from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_core.grasp_map import contact_frame_rotations
from cosam_core.hand_model import HandModel, load_hand_model
from cosam_core.inverse_kinematics import grasp_configuration
from cosam_core.model import ObjectModel, load_model
from cosam_core.object_pieces import object_pieces
from cosam_core.solid_inertia import solid_inertia
from cosam_core.surface_kinematics import contact_coordinates as surface_contact_coordinates
from cosam_core.surfaces import Sphere
from cosam_description import HAND_MJCF, scene_path

FINGERS = (1, 2, 3)
JOINTS_PER_FINGER = ('abduction', 'proximal', 'distal', 'spin')
BALL_BODY = 'ball'
BALL_GEOM = 'ball_geom'
BALL_JOINT = 'ball_joint'
_XYZW = np.array([1, 2, 3, 0])  # a quaternion (w, x, y, z) reordered (x, y, z, w)

# The paper's §5 initial grasp: η_i = (α_o (lat, lon), ψ, α_f (lat, lon)) [rad].
PAPER_INITIAL_CONTACTS = np.array(
    [
        [0.0, np.deg2rad(170.0), np.pi, 0.0, 0.0],
        [0.0, np.deg2rad(-50.0), np.pi, 0.0, 0.0],
        [0.0, np.deg2rad(20.0), np.pi, 0.0, 0.0],
    ]
)


@dataclass(frozen=True)
class SimulationConfig:
    """What the simulated world is made of; every field in SI units."""

    scene: str = 'scene'  # scene MJCF in cosam_description (without .xml)
    timestep: float = 0.001  # physics step [s]
    # The simulated object (cosam_core.model): its shape and sizes, mass [kg] and friction μ
    # [-], by default the shared model's. The ball (shape sphere) is the scene's own geom; the
    # node may simulate a mass and friction that differ from the model (model error).
    object: ObjectModel = field(default_factory=lambda: load_model().object)
    lock_spin_joints: bool = False  # hold the distal spin joints fixed (3-joint fingers)
    seed: int = 0  # seed of every noise source
    vision_position_noise: float = 0.0  # σ of the object position seen by vision [m]
    vision_orientation_noise: float = 0.0  # σ of the object rotation seen by vision [rad]
    tactile_force_noise: float = 0.0  # σ of tactile force, relative to its magnitude [-]
    tactile_position_noise: float = 0.0  # σ of the tactile contact point [m]
    contact_force_threshold: float = 1e-3  # normal force above which a tip is in contact [N]

    def validate(self) -> None:
        """Raise InvalidInputError naming the first value out of its physical range (the
        object's sizes, mass and friction are checked by its ObjectModel)."""
        if not isinstance(self.object, ObjectModel):
            raise InvalidInputError(
                'simulation parameter object must be a cosam_core.model.ObjectModel',
                self.object,
            )
        checks = [
            ('timestep', 1e-5 <= self.timestep <= 1e-2),
            ('vision_position_noise', 0.0 <= self.vision_position_noise <= 0.1),
            ('vision_orientation_noise', 0.0 <= self.vision_orientation_noise <= 1.0),
            ('tactile_force_noise', 0.0 <= self.tactile_force_noise <= 1.0),
            ('tactile_position_noise', 0.0 <= self.tactile_position_noise <= 0.01),
            ('contact_force_threshold', 0.0 <= self.contact_force_threshold <= 1.0),
        ]
        for name, ok in checks:
            value = getattr(self, name)
            if not (ok and np.isfinite(value)):
                raise InvalidInputError(
                    f'simulation parameter {name}={value!r} is out of range', value
                )


@dataclass
class TactileContact:
    """One fingertip's contact as its tactile sensor reports it (all in SI units).

    The contact frame has z along the inward normal (into the object) and x, y tangent, built
    by cosam_core.grasp_map.contact_frame from the world-frame normal.
    """

    finger: int
    in_contact: bool
    point_world: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m]
    normal_world: np.ndarray = field(default_factory=lambda: np.zeros(3))  # unit, inward
    point_fingertip: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [m], tip frame
    normal_fingertip: np.ndarray = field(default_factory=lambda: np.zeros(3))  # unit, tip frame
    force_contact: np.ndarray = field(default_factory=lambda: np.zeros(3))  # [N], contact fr.
    contact_coordinates: np.ndarray = field(default_factory=lambda: np.zeros(5))  # η [rad]
    friction_use: float = 0.0  # ||f_t|| / (μ f_n) [-]
    object_patch: int = 0  # patch of the object's surface that α_o is on (0 on the ball)
    slip_speed: float = 0.0  # tangential speed of tip over object at the contact [m/s]


@dataclass
class ContactArrays:
    """The fingertips' tactile contacts as arrays, row i finger FINGERS[i]: the fields of
    `TactileContact` stacked (what the simulator computes each sample, all fingers at once)."""

    in_contact: np.ndarray  # (3,) bool
    point_world: np.ndarray  # (3, 3) [m]
    normal_world: np.ndarray  # (3, 3) unit, inward
    point_fingertip: np.ndarray  # (3, 3) [m], tip frames
    normal_fingertip: np.ndarray  # (3, 3) unit, tip frames
    force_contact: np.ndarray  # (3, 3) [N], contact frames
    contact_coordinates: np.ndarray  # (3, 5) η [rad]
    friction_use: np.ndarray  # (3,) ||f_t|| / (μ f_n) [-]
    object_patch: np.ndarray  # (3,) int
    slip_speed: np.ndarray  # (3,) [m/s]

    def contacts(self) -> list:
        """The rows as TactileContact, in finger order."""
        return [
            TactileContact(
                finger=finger,
                in_contact=bool(self.in_contact[i]),
                point_world=self.point_world[i].copy(),
                normal_world=self.normal_world[i].copy(),
                point_fingertip=self.point_fingertip[i].copy(),
                normal_fingertip=self.normal_fingertip[i].copy(),
                force_contact=self.force_contact[i].copy(),
                contact_coordinates=self.contact_coordinates[i].copy(),
                friction_use=float(self.friction_use[i]),
                object_patch=int(self.object_patch[i]),
                slip_speed=float(self.slip_speed[i]),
            )
            for i, finger in enumerate(FINGERS)
        ]


def object_geoms(spec: mujoco.MjSpec, shape: ObjectModel) -> None:
    """Make the scene's ball (body BALL_BODY, geom BALL_GEOM) the solid of `shape`, of its mass
    [kg] and the inertia `cosam_core.solid_inertia` gives (set on the body, so the geoms only
    collide), keeping the ball geom's material and contact parameters.

    The geoms are `cosam_core.object_pieces.object_pieces`: MuJoCo's own sphere, ellipsoid and
    capsule; the rounded box as three boxes and twelve capsules (its surface exactly, every
    piece a primitive with exact collision). Within about √(2 r d) of a seam (r the tip's
    radius, d its penetration) a fingertip touches two pieces, and two contacts share its load.
    """
    ball = spec.geom(BALL_GEOM)
    body = spec.body(BALL_BODY)
    for n, piece in enumerate(object_pieces(shape)):
        geom = ball if n == 0 else body.add_geom()
        if n > 0:
            geom.name = f'{BALL_GEOM}_{n}'
            for name in ('material', 'condim', 'friction', 'solref', 'solimp', 'rgba'):
                setattr(geom, name, getattr(ball, name))
        quaternion = np.zeros(4)
        mujoco.mju_mat2Quat(quaternion, np.ascontiguousarray(piece.axes).ravel())
        geom.type = getattr(mujoco.mjtGeom, f'mjGEOM_{piece.kind.upper()}')
        geom.size = list(piece.size)
        geom.pos, geom.quat = piece.centre, quaternion
    body.explicitinertial = True
    body.mass = shape.mass
    body.ipos, body.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    body.inertia = solid_inertia(shape.shape, shape.sizes, shape.mass)


class HandSimulation:
    """MuJoCo hand-and-object world driven by joint position targets."""

    def __init__(self, config: SimulationConfig, hand: Optional[HandModel] = None):
        config.validate()
        self.config = config
        self.hand = hand if hand is not None else load_hand_model(HAND_MJCF)
        self.model = self._compile(config)
        self.data = mujoco.MjData(self.model)
        self._rng = np.random.default_rng(config.seed)
        self.joint_names = [f'finger{i}_{j}' for i in FINGERS for j in JOINTS_PER_FINGER]
        self._qpos_adr = np.array([self.model.joint(n).qposadr[0] for n in self.joint_names])
        self._qvel_adr = np.array([self.model.joint(n).dofadr[0] for n in self.joint_names])
        self._actuator_ids = np.array([self.model.actuator(n).id for n in self.joint_names])
        self.ctrl_range = self.model.actuator_ctrlrange[self._actuator_ids].copy()
        ball_joint = self.model.joint(BALL_JOINT)
        self._ball_qpos = int(ball_joint.qposadr[0])
        self._ball_qvel = int(ball_joint.dofadr[0])
        self._ball_body = self.model.body(BALL_BODY).id
        self._ball_geom = self.model.geom(BALL_GEOM).id
        # Every geom of the object (the rounded box is several; the ball one).
        self._object_geoms = frozenset(
            g for g in range(self.model.ngeom) if int(self.model.geom_bodyid[g]) == self._ball_body
        )
        self._tip_geoms = [self.model.geom(f'finger{i}_tip_collision').id for i in FINGERS]
        self._tip_of_geom = {g: i for i, g in enumerate(self._tip_geoms)}  # finger index
        self._tip_bodies = [int(self.model.geom_bodyid[g]) for g in self._tip_geoms]
        self._tip_sites = [self.model.site(f'finger{i}_tip').id for i in FINGERS]
        self._tip_site_rows = np.array(self._tip_sites)  # (rows of MuJoCo's site arrays)
        self._finger_bodies = [self._bodies_of_finger(i) for i in FINGERS]
        self._spin_locks = [self.model.equality(f'finger{i}_spin_lock').id for i in FINGERS]
        self.tip_radius = float(self.model.geom_size[self._tip_geoms[0], 0])
        # The object's and a tip's surface for the contact geometry of a shape other than the
        # ball (None: the ball's closed-form geometry).
        shape = config.object
        self._surfaces = None if shape.is_ball else (shape.surface(), Sphere(self.tip_radius))
        # mj_jac's outputs: per finger, the tip's and the ball's at the contact point.
        self._jacp = np.zeros((2, len(FINGERS), 3, self.model.nv))
        self.targets = self.joint_positions().copy()
        self._apply_spin_locks()
        mujoco.mj_forward(self.model, self.data)

    # -- construction --------------------------------------------------------------------

    @staticmethod
    def _compile(config: SimulationConfig) -> mujoco.MjModel:
        spec = mujoco.MjSpec.from_file(str(scene_path(config.scene)))
        spec.option.timestep = config.timestep
        ball, shape = spec.geom(BALL_GEOM), config.object
        if shape.is_ball:
            ball.size[0] = shape.radius
            ball.mass = shape.mass
        else:
            object_geoms(spec, shape)
        for geom in spec.body(BALL_BODY).geoms:
            geom.friction[0] = shape.friction
        for i in FINGERS:
            spec.geom(f'finger{i}_tip_collision').friction[0] = shape.friction
        return spec.compile()

    def _bodies_of_finger(self, finger: int) -> set:
        prefix = f'finger{finger}_'
        return {b for b in range(self.model.nbody) if self.model.body(b).name.startswith(prefix)}

    # -- commanding and stepping ---------------------------------------------------------

    @property
    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.data.time)

    def set_joint_targets(self, q_target: np.ndarray) -> np.ndarray:
        """Set the servo targets [rad] (joint order `joint_names`), clipped to their ranges.

        Returns the targets actually applied. Non-finite targets are rejected, keeping the
        previous ones (a servo never receives NaN).
        """
        q_target = np.asarray(q_target, dtype=float)
        if q_target.shape != (len(self.joint_names),) or not np.all(np.isfinite(q_target)):
            raise InvalidInputError(
                f'joint targets must be {len(self.joint_names)} finite values [rad]', q_target
            )
        self.targets = np.clip(q_target, self.ctrl_range[:, 0], self.ctrl_range[:, 1])
        self.data.ctrl[self._actuator_ids] = self.targets
        return self.targets

    def step(self, n_steps: int = 1) -> None:
        """Advance physics by `n_steps` timesteps under the current targets."""
        for _ in range(n_steps):
            mujoco.mj_step(self.model, self.data)

    def _apply_spin_locks(self) -> None:
        """Activate the spin-lock equalities (mj_resetData restores their default, off)."""
        for lock in self._spin_locks:
            self.data.eq_active[lock] = int(self.config.lock_spin_joints)

    # -- initial grasp -------------------------------------------------------------------

    def reset_grasp(
        self,
        contact_coordinates: np.ndarray = PAPER_INITIAL_CONTACTS,
        ball_center: Optional[np.ndarray] = None,
        normal_force: float = 1.5,
        settle_time: float = 0.3,
        object_patches: Optional[np.ndarray] = None,
    ) -> np.ndarray:
        """Place the hand in a grasp of the object at contact coordinates η and squeeze.

        contact_coordinates: (3, 5) η per finger, α_o in the chart of the object's surface
        (`ObjectModel.surface()`, the patch `object_patches` names) [chart units], ψ and α_f
        on the tip [rad]; object_patches: (3,) patch indices (default 0: the ball's one
        patch); ball_center: (3,) object centre [m], world frame, the object upright (default:
        the scene's keyframe `home`); normal_force: squeeze per contact [N], realised by
        aiming each servo target a depth f_n / k_n inside the object, with k_n the tip's
        stiffness along the normal from the servo gains; settle_time: physics run holding the
        targets before returning [s]. Returns the joint targets [rad].
        Raises InvalidInputError for an unknown patch or an α_o off its patch and
        KinematicsError when the grasp is out of reach.
        """
        eta = np.asarray(contact_coordinates, dtype=float).reshape(len(FINGERS), 5)
        if not np.all(np.isfinite(eta)):
            raise InvalidInputError('contact coordinates must be finite', eta)
        if not (0.0 < normal_force <= 20.0):
            raise InvalidInputError(f'normal force {normal_force} N out of (0, 20]', normal_force)
        key = self.model.key('home').id
        mujoco.mj_resetDataKeyframe(self.model, self.data, key)
        if ball_center is None:
            ball_center = self.data.qpos[self._ball_qpos : self._ball_qpos + 3].copy()
        ball_center = np.asarray(ball_center, dtype=float)
        if ball_center.shape != (3,) or not np.all(np.isfinite(ball_center)):
            raise InvalidInputError('object centre must be 3 finite values [m]', ball_center)
        surface = self.config.object.surface()
        T_world_object = pin.SE3(np.eye(3), ball_center)
        q_touch = grasp_configuration(
            self.hand, T_world_object, surface, eta, 0.0, object_patches=object_patches
        )
        depth = self._squeeze_depth(q_touch, T_world_object, normal_force)
        q_target = grasp_configuration(
            self.hand,
            T_world_object,
            surface,
            eta,
            penetration=depth,
            q_init=q_touch,
            object_patches=object_patches,
        )
        self.data.qpos[self._qpos_adr] = q_touch
        self.data.qvel[:] = 0.0
        self.data.qpos[self._ball_qpos : self._ball_qpos + 3] = ball_center
        self.data.qpos[self._ball_qpos + 3 : self._ball_qpos + 7] = [1.0, 0.0, 0.0, 0.0]
        for i, lock in enumerate(self._spin_locks):
            self.model.eq_data[lock, 0] = q_touch[4 * i + 3]
        self._apply_spin_locks()
        self.set_joint_targets(q_target)
        mujoco.mj_forward(self.model, self.data)
        self.step(int(round(settle_time / self.config.timestep)))
        if not all(self._true_contacts()[0].in_contact):
            raise KinematicsError(
                f'a fingertip lost the {self.config.object.shape} while settling the initial '
                'grasp',
                eta,
            )
        return self.targets.copy()

    def _squeeze_depth(self, q: np.ndarray, T_world_object: pin.SE3, force: float) -> float:
        """Depth [m] to aim inside the object so that each servo pushes about `force` [N].

        The tip's stiffness along the inward normal n (at the object's point nearest the tip
        centre) is k = 1 / (nᵀ J K_p⁻¹ Jᵀ n), with J the tip-centre Jacobian of the finger
        and K_p the servo gains [N·m/rad]; the smallest k over the fingers decides, so no
        finger pushes more than asked.
        """
        kp = self.model.actuator_gainprm[self._actuator_ids, 0]
        surface = self.config.object.surface()
        depths = []
        data = mujoco.MjData(self.model)
        data.qpos[self._qpos_adr] = q
        mujoco.mj_forward(self.model, data)
        for i, site in enumerate(self._tip_sites):
            jacp = np.zeros((3, self.model.nv))
            mujoco.mj_jacSite(self.model, data, jacp, None, site)
            J = jacp[:, self._qvel_adr[4 * i : 4 * i + 4]]
            nearest = surface.closest_point(T_world_object.actInv(data.site_xpos[site]))
            n = -(T_world_object.rotation @ nearest.normal)
            compliance = n @ J @ np.diag(1.0 / kp[4 * i : 4 * i + 4]) @ J.T @ n
            depths.append(force * compliance)
        return float(max(depths))

    # -- sensors -------------------------------------------------------------------------

    def joint_positions(self) -> np.ndarray:
        """Joint angles [rad], order `joint_names`."""
        return self.data.qpos[self._qpos_adr].copy()

    def joint_state(self) -> tuple:
        """(positions [rad], velocities [rad/s], efforts [N·m]) of the twelve joints."""
        q = self.data.qpos[self._qpos_adr].copy()
        v = self.data.qvel[self._qvel_adr].copy()
        tau = self.data.actuator_force[self._actuator_ids].copy()
        return q, v, tau

    def object_pose(self, noisy: bool = True) -> tuple:
        """Ball pose (position [m], quaternion (x, y, z, w)) in the world frame.

        With noisy=True, Gaussian vision noise of the configured σ is added (the rotation noise
        as a random rotation vector of σ per axis).
        """
        p = self.data.xpos[self._ball_body].copy()
        quat_wxyz = self.data.xquat[self._ball_body].copy()
        if noisy and self.config.vision_position_noise > 0.0:
            p = p + self._rng.normal(0.0, self.config.vision_position_noise, 3)
        if noisy and self.config.vision_orientation_noise > 0.0:
            rotvec = self._rng.normal(0.0, self.config.vision_orientation_noise, 3)
            mujoco.mju_quatIntegrate(quat_wxyz, rotvec, 1.0)
        quat_wxyz /= math.sqrt(quat_wxyz @ quat_wxyz)
        return p, quat_wxyz[_XYZW]

    def object_velocity(self) -> np.ndarray:
        """Ball velocity (linear [m/s], angular [rad/s]) of its centre, world frame."""
        v = self.data.qvel[self._ball_qvel : self._ball_qvel + 6]
        return np.concatenate([v[:3], v[3:]]).copy()

    def ball_contact_forces_world(self) -> list:
        """Per finger, the total force its tip applies to the ball [N], world frame."""
        return list(self._tip_forces_world())

    def _tip_forces_world(self) -> np.ndarray:
        """(3, 3): per finger, the total force its tip applies to the object [N], world frame
        (the sum over the tip's contacts with the object's geoms, in MuJoCo's order)."""
        forces = np.zeros((len(FINGERS), 3))
        contact = self.data.contact
        selected, fingers, flip = [], [], []
        for c, (geom1, geom2) in enumerate(contact.geom.tolist()):
            if geom1 in self._object_geoms:
                finger = self._tip_of_geom.get(geom2)
            elif geom2 in self._object_geoms:
                finger = self._tip_of_geom.get(geom1)
            else:
                continue
            if finger is not None:
                selected.append(c)
                fingers.append(finger)
                flip.append(geom1 in self._object_geoms)
        if not selected:
            return forces
        wrenches = np.empty((len(selected), 6))
        for n, c in enumerate(selected):
            mujoco.mj_contactForce(self.model, self.data, c, wrenches[n])
        # Force of geom1 on geom2, in the contact frame (normal from geom1 to geom2).
        frames = contact.frame[selected].reshape(-1, 3, 3)
        f_world = np.matvec(frames.mT, wrenches[:, :3])
        if any(flip):
            f_world[flip] *= -1.0
        if len(set(fingers)) == len(fingers):
            forces[fingers] = 0.0 + f_world  # (0.0 + : the sum's zero, never -0.0)
        else:
            np.add.at(forces, fingers, f_world)
        return forces

    def non_tip_ball_contacts(self) -> list:
        """Names of hand geoms other than the tip hemispheres that touch the ball."""
        names = []
        for c in range(self.data.ncon):
            contact = self.data.contact[c]
            pair = (int(contact.geom1), int(contact.geom2))
            if not self._object_geoms.intersection(pair):
                continue
            other = pair[1] if pair[0] in self._object_geoms else pair[0]
            if other not in self._tip_geoms and int(self.model.geom_bodyid[other]) != 0:
                names.append(self.model.geom(other).name)
        return names

    def contacts(self, noisy: bool = True) -> list:
        """The three fingertips' tactile contacts (TactileContact), in finger order: as the
        sensors read them (`noisy`), or the ground truth."""
        truth, frames = self._true_contacts()
        return (self._read(truth, *frames) if noisy else truth).contacts()

    def contact_readings(self) -> tuple[list, list]:
        """(tactile readings with noise, ground truth) from one evaluation of the contact
        geometry, as lists of TactileContact."""
        readings, truth = self.contact_arrays()
        return readings.contacts(), truth.contacts()

    def contact_arrays(self) -> tuple[ContactArrays, ContactArrays]:
        """(tactile readings with noise, ground truth) from one evaluation of the contact
        geometry, as ContactArrays (what the simulator publishes every sample). The readings'
        in_contact, point_world, point_fingertip, force_contact and friction_use are their
        own arrays (a sensor fault may overwrite them); the rest are the truth's."""
        truth, frames = self._true_contacts()
        return self._read(truth, *frames), truth

    def _true_contacts(self) -> tuple[ContactArrays, tuple]:
        """Noise-free contacts, and the fingertips' (R_world_tip (3, 3, 3), tip centres
        (3, 3) [m]); the geometry of the three tips in one array evaluation."""
        forces = self._tip_forces_world()
        R = self.config.object.radius
        r = self.tip_radius
        ball_center = self.data.xpos[self._ball_body].copy()
        T_world_object = pin.SE3(self.data.xmat[self._ball_body].reshape(3, 3).copy(), ball_center)
        tip_centers = self.data.site_xpos[self._tip_site_rows]  # (3, 3), copies
        R_world_tips = self.data.site_xmat[self._tip_site_rows].reshape(len(FINGERS), 3, 3)
        if self._surfaces is None:
            normals = ball_center - tip_centers
            normals /= np.sqrt(np.vecdot(normals, normals))[:, None]
            etas = contact_coordinates_of_tips(T_world_object, R_world_tips, tip_centers, R, r)
            patches = np.zeros(len(FINGERS), dtype=int)
        else:
            normals, etas, patches = self._shape_contacts(
                T_world_object, R_world_tips, tip_centers
            )
        # Where a sphere touches a convex surface: along the normal, r from the tip centre.
        points = tip_centers + r * normals
        R_world_contacts = contact_frame_rotations(normals)
        f_contacts = np.matvec(R_world_contacts.mT, forces)
        normals_tip = np.matvec(R_world_tips.mT, normals)
        in_contact = f_contacts[:, 2] > self.config.contact_force_threshold
        f_contacts[~in_contact] = 0.0
        truth = ContactArrays(
            in_contact=in_contact,
            point_world=points,
            normal_world=normals,
            point_fingertip=r * normals_tip,  # R_world_tip^T (point - tip centre)
            normal_fingertip=normals_tip,
            force_contact=f_contacts,
            contact_coordinates=etas,
            friction_use=self._friction_use(f_contacts),
            object_patch=patches,
            slip_speed=self._slip_speeds(points, normals),
        )
        return truth, (R_world_tips, tip_centers)

    def _shape_contacts(
        self, T_world_object: pin.SE3, R_world_tips: np.ndarray, tip_centers: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(inward normals (3, 3), η (3, 5), object patches (3,)) of the tips on a shape other
        than the ball: the normal at the object's point nearest each tip centre (the contact
        of a sphere on a convex surface), η the inverse of eq. (8) for the object's and the
        tip's surfaces."""
        object_surface, tip_surface = self._surfaces
        normals, etas, patches = np.zeros((3, 3)), np.zeros((3, 5)), np.zeros(3, dtype=int)
        for i in range(len(FINGERS)):
            nearest = object_surface.closest_point(T_world_object.actInv(tip_centers[i]))
            normals[i] = -(T_world_object.rotation @ nearest.normal)
            contact = surface_contact_coordinates(
                T_world_object,
                pin.SE3(R_world_tips[i].copy(), tip_centers[i].copy()),
                object_surface,
                tip_surface,
            )
            etas[i], patches[i] = contact.eta, contact.object_patch
        return normals, etas, patches

    def _friction_use(self, f_contacts: np.ndarray) -> np.ndarray:
        """||f_t|| / (μ f_n) of contact forces (3, 3) [-] (0 without a normal force)."""
        f_n = f_contacts[:, 2]
        pushing = f_n > 1e-9
        tangential = np.sqrt(np.vecdot(f_contacts[:, :2], f_contacts[:, :2]))
        use = np.zeros(len(f_n))
        use[pushing] = tangential[pushing] / (self.config.object.friction * f_n[pushing])
        return use

    def _read(
        self, truth: ContactArrays, R_world_tips: np.ndarray, tip_centers: np.ndarray
    ) -> ContactArrays:
        """What the tactile sensors report of `truth`: relative force noise and point noise
        (tactile_force_noise, tactile_position_noise), drawn finger by finger (force, then
        point) from the simulation's generator."""
        force_noise = self.config.tactile_force_noise
        position_noise = self.config.tactile_position_noise
        reading = ContactArrays(
            in_contact=truth.in_contact.copy(),
            point_world=truth.point_world.copy(),
            normal_world=truth.normal_world,
            point_fingertip=truth.point_fingertip.copy(),
            normal_fingertip=truth.normal_fingertip,
            force_contact=truth.force_contact.copy(),
            contact_coordinates=truth.contact_coordinates,
            friction_use=truth.friction_use.copy(),
            object_patch=truth.object_patch,
            slip_speed=truth.slip_speed,
        )
        draws = 3 * (force_noise > 0.0) + 3 * (position_noise > 0.0)
        if not draws:
            return reading
        # Per finger: 3 force draws, then 3 point draws (the generator's stream as one
        # normal(0, σ, 3) call for each).
        z = self._rng.standard_normal((len(FINGERS), draws))
        if force_noise > 0.0:
            forces = truth.force_contact
            sigma = force_noise * np.sqrt(np.vecdot(forces, forces))
            noisy = forces + (0.0 + sigma[:, None] * z[:, :3])
            touching = truth.in_contact
            reading.force_contact[touching] = noisy[touching]
            reading.friction_use[touching] = self._friction_use(noisy)[touching]
        if position_noise > 0.0:
            reading.point_world = truth.point_world + (0.0 + position_noise * z[:, draws - 3 :])
            reading.point_fingertip = np.matvec(R_world_tips.mT, reading.point_world - tip_centers)
        return reading

    def _slip_speeds(self, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """(3,): per finger, the tangential speed [m/s] of the tip's material point at
        `points[i]` over the ball's (normals[i] the contact normal)."""
        jacp = self._jacp
        for i, tip_body in enumerate(self._tip_bodies):
            mujoco.mj_jac(self.model, self.data, jacp[0, i], None, points[i], tip_body)
            mujoco.mj_jac(self.model, self.data, jacp[1, i], None, points[i], self._ball_body)
        relative = np.matvec(jacp[0] - jacp[1], self.data.qvel)
        tangential = relative - np.vecdot(relative, normals)[:, None] * normals
        return np.sqrt(np.vecdot(tangential, tangential))

    # -- checks --------------------------------------------------------------------------

    def ball_dropped(self, height_below_tips: float = 0.0) -> bool:
        """True when the object has fallen below every fingertip centre or lies on the palm."""
        z_ball = self.data.xpos[self._ball_body][2]
        z_tips = min(self.data.site_xpos[s][2] for s in self._tip_sites)
        if self._surfaces is not None:
            # The object's highest and lowest points: its surface's support along ±z.
            up = self.data.xmat[self._ball_body].reshape(3, 3).T @ np.array([0.0, 0.0, 1.0])
            highest = z_ball + float(self._surfaces[0].support(up) @ up)
            lowest = z_ball + float(self._surfaces[0].support(-up) @ up)
            return bool(highest < z_tips - height_below_tips or lowest < 1e-3)
        radius = self.config.object.radius
        return bool(z_ball < z_tips - height_below_tips - radius or z_ball < radius + 1e-3)

    def state_digest(self) -> str:
        """SHA-256 of the full physical state (time, qpos, qvel, act): equal iff bit-equal."""
        h = hashlib.sha256()
        for array in (
            np.array([self.data.time]),
            self.data.qpos,
            self.data.qvel,
            self.data.act,
            self.data.ctrl,
        ):
            h.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
        return h.hexdigest()

    def warnings(self) -> dict:
        """MuJoCo warnings raised so far: {name: count}, only non-zero ones."""
        return {
            name: int(self.data.warning[int(value)].number)
            for name, value in mujoco.mjtWarning.__members__.items()
            if int(value) < len(self.data.warning) and self.data.warning[int(value)].number > 0
        }
