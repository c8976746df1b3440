"""Shared model fixtures of the pure tests: the hand, the ball, the paper's §5 grasp.

Nothing about the hand's geometry is repeated here: it is read from the MJCF files.
"""

from functools import cache, lru_cache

import mujoco
import numpy as np
import pinocchio as pin

from cosam_core.hand_model import HandModel, load_hand_model
from cosam_core.model import load_model
from cosam_description import scene_path

# The shared model (cosam_description config/model.yaml): the ball and the grasp limits.
MODEL = load_model()

# The paper's §5 initial contact coordinates η_i = (u_o, v_o, ψ, u_f, v_f) [rad].
SECTION5_INITIAL_ETA = np.deg2rad(
    [[0.0, 170.0, 180.0, 0.0, 0.0], [0.0, -50.0, 180.0, 0.0, 0.0], [0.0, 20.0, 180.0, 0.0, 0.0]]
)
# The §5 final contacts: an equilateral triangle on the equator (the finger base longitudes).
SECTION5_FINAL_ETA = np.deg2rad(
    [[0.0, 170.0, 180.0, 0.0, 0.0], [0.0, -70.0, 180.0, 0.0, 0.0], [0.0, 50.0, 180.0, 0.0, 0.0]]
)
# Ball centre at the start of §5 [m] (palm frame), and the lift: 100 mm along z.
SECTION5_BALL_START = np.array([0.0, 0.0, 0.09])
SECTION5_LIFT = 0.1
# Example 1: the 120° grasp at mid-lift height, moved 60 mm along +y (away from Finger Two).
EXAMPLE1_BALL_START = np.array([0.0, 0.0, 0.14])
EXAMPLE1_SHIFT = np.array([0.0, 0.06, 0.0])
# Grasps of the other shapes in their own charts, the object upright at SECTION5_BALL_START:
# (the model's object section, η (3, 5), the patch of each α_o). The egg (semi-axes) and the
# capsule standing on end at the §5 longitudes (the capsule 10 mm above its middle); the
# rounded box on its faces −x (patch 1) and −y (3) and its vertical edge +x+y (14).
SHAPE_GRASPS = {
    'egg': (
        {'shape': 'ellipsoid', 'semi_axes': [0.03, 0.03, 0.042]},
        SECTION5_INITIAL_ETA,
        (0,) * 3,
    ),
    'capsule': (
        {'shape': 'capsule', 'radius': 0.025, 'half_length': 0.03},
        SECTION5_INITIAL_ETA + [0.01, 0.0, 0.0, 0.0, 0.0],
        (0,) * 3,
    ),
    'rounded_box': (
        {'shape': 'rounded_box', 'half_extents': [0.03, 0.025, 0.035], 'edge_radius': 0.008},
        np.array(
            [
                [0.0, 0.0, np.pi, 0.0, 0.0],
                [0.005, 0.0, np.pi, 0.0, 0.0],
                [0.0, 0.8, np.pi, 0.0, 0.0],
            ]
        ),
        (1, 3, 14),
    ),
}
# A settled initial grasp's tactile α_o is this near the commanded one on the surface [m]: the
# object settles ~1 mm and ~1° under the squeeze and its weight, the tips rolling with it.
SHAPE_GRASP_CHART_TOLERANCE = 0.3e-3
# The home keyframe squeezes with this total normal force [N]; friction carries the weight.
HOME_TOTAL_NORMAL_FORCE = 3.0


@lru_cache(maxsize=1)
def hand() -> HandModel:
    """The hand loaded from cosam_description's hand.xml (cached: loading takes ~10 ms)."""
    return load_hand_model()


@cache
def scene_model(name: str = 'scene') -> mujoco.MjModel:
    """A MuJoCo scene model (cached; copy data, never mutate the model)."""
    return mujoco.MjModel.from_xml_path(str(scene_path(name)))


def ball_radius(model: mujoco.MjModel) -> float:
    """Radius [m] of the geom 'ball_geom'."""
    return float(model.geom('ball_geom').size[0])


def ball_mass(model: mujoco.MjModel) -> float:
    """Mass [kg] of the body 'ball'."""
    return float(model.body('ball').mass[0])


def ball_pose(center: np.ndarray) -> pin.SE3:
    """An upright ball at `center` [m] (object frame axes = palm axes)."""
    return pin.SE3(np.eye(3), np.asarray(center, dtype=float))


def balanced_grasp_forces(
    normals_into_ball: np.ndarray, weight: float, total_normal_force: float
) -> np.ndarray:
    """Forces [N] (k, 3) of equator contacts on an upright ball that balance its weight [N].

    Horizontal normals n_i; normal magnitudes w_i with Σ w_i n_i = 0 (the smallest-norm positive
    solution of the 2×k system, scaled to total_normal_force); vertical friction shares in the
    same ratio, which also cancels the moment of the vertical forces about the centre.
    """
    N = np.asarray(normals_into_ball, dtype=float)[:, 0:2].T
    _, _, Vt = np.linalg.svd(N)
    w = Vt[-1] if Vt[-1].sum() > 0 else -Vt[-1]
    if N.shape[1] != 3 or np.any(w <= 0.0):
        raise ValueError('these contacts cannot balance horizontally')
    w = w / w.sum()
    forces = np.zeros((N.shape[1], 3))
    forces[:, 0:2] = (total_normal_force * w)[:, None] * N.T
    forces[:, 2] = weight * w
    return forces


def home_keyframe(hand_model: HandModel, model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """(q, ctrl) of the 'home' keyframe: the §5 initial grasp, held by the position servos.

    q: the IK touching configuration [rad]; ctrl: q + τ/kp with τ = Jᵀx + g_ext (eq. (1)) for
    the balanced grasp forces x, so that the servos hold the ball where it is.
    """
    from cosam_core.contact_kinematics import contact_point_and_normal
    from cosam_core.hand_model import gravity_torques
    from cosam_core.inverse_kinematics import grasp_configuration

    radius = ball_radius(model)
    T_world_object = ball_pose(SECTION5_BALL_START)
    q = grasp_configuration(hand_model, T_world_object, radius, SECTION5_INITIAL_ETA)
    pin.computeJointJacobians(hand_model.model, hand_model.data, q)
    pin.updateFramePlacements(hand_model.model, hand_model.data)
    normals, jacobians = [], []
    for i, fid in enumerate(hand_model.tip_frame_ids):
        oMf = hand_model.data.oMf[fid]
        point, normal = contact_point_and_normal(
            T_world_object, oMf, radius, hand_model.tip_radius[i]
        )
        normals.append(normal)
        J = pin.getFrameJacobian(
            hand_model.model, hand_model.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        # Linear velocity of the tip's material point at the contact.
        jacobians.append(J[0:3] - pin.skew(point - oMf.translation) @ J[3:6])
    normals = np.array(normals)
    weight = ball_mass(model) * np.linalg.norm(model.opt.gravity)
    forces = balanced_grasp_forces(normals, weight, HOME_TOTAL_NORMAL_FORCE)
    tau = gravity_torques(hand_model, q) + sum(
        J.T @ f for J, f in zip(jacobians, forces, strict=True)
    )
    kp = model.actuator_gainprm[: hand_model.nv, 0]
    return q, q + tau / kp
