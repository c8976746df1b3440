"""The hand and scene MJCF: MuJoCo holds the ball at home, Pinocchio agrees with MuJoCo, and
every scene steps with every object shape in its initial grasp without MuJoCo warnings."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from cosam_core.contact_kinematics import tip_pose_from_contact
from cosam_core.hand_model import FINGER_JOINTS, FINGER_NAMES, load_hand_model
from cosam_core.inverse_kinematics import grasp_configuration
from cosam_description import HAND_MJCF, scene_path
from cosam_sim.simulation import HandSimulation, SimulationConfig
import models

SCENES = ('scene', 'scene_obstacle')
HOLD_STEPS = 2000
# Clearance [m] every non-tip link keeps from the ball over the §5 task and Example 1.
LINK_CLEARANCE = 0.005


def _home_data(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key('home').id)
    mujoco.mj_forward(model, data)
    return data


def _ball_contacts(model: mujoco.MjModel, data: mujoco.MjData) -> list[str]:
    ball = model.geom('ball_geom').id
    names = []
    for contact in data.contact[: data.ncon]:
        if ball in (contact.geom1, contact.geom2):
            other = contact.geom2 if contact.geom1 == ball else contact.geom1
            names.append(model.geom(other).name)
    return names


@pytest.mark.parametrize('name', SCENES)
def test_home_holds_the_ball_with_the_tips_only(name: str) -> None:
    model = models.scene_model(name)
    data = _home_data(model)
    start = data.body('ball').xpos.copy()
    for _ in range(HOLD_STEPS):
        mujoco.mj_step(model, data)
    assert [w.number for w in data.warning] == [0] * len(data.warning)
    assert np.linalg.norm(data.body('ball').xpos - start) < 1e-3
    assert sorted(set(_ball_contacts(model, data))) == [
        f'{finger}_tip_collision' for finger in FINGER_NAMES
    ]
    for finger in FINGER_NAMES:
        assert data.sensor(f'{finger}_touch').data[0] > 0.1
    # The hand touches nothing but the ball.
    ball = model.geom('ball_geom').id
    assert all(ball in (c.geom1, c.geom2) for c in data.contact[: data.ncon])


def test_home_keyframe_matches_the_inverse_kinematics() -> None:
    model = models.scene_model('scene')
    hand = models.hand()
    q, ctrl = models.home_keyframe(hand, model)
    key = model.key('home')
    np.testing.assert_allclose(key.qpos[: hand.nq], q, atol=1e-9)
    np.testing.assert_allclose(key.ctrl, ctrl, atol=1e-9)
    np.testing.assert_allclose(key.qpos[hand.nq : hand.nq + 3], models.SECTION5_BALL_START)
    np.testing.assert_allclose(key.qpos[hand.nq + 3 :], [1.0, 0.0, 0.0, 0.0])
    for name in SCENES[1:]:
        other = models.scene_model(name).key('home')
        np.testing.assert_array_equal(other.qpos, key.qpos)
        np.testing.assert_array_equal(other.ctrl, key.ctrl)


def test_model_options_and_actuators() -> None:
    model = models.scene_model('scene')
    assert model.opt.timestep == pytest.approx(1e-3)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.impratio == pytest.approx(10.0)
    assert model.opt.noslip_iterations == 5
    hand = models.hand()
    assert model.nu == hand.nv
    for k, joint in enumerate(hand.joint_names):
        actuator = model.actuator(k)
        assert actuator.name == joint
        assert model.joint(actuator.trnid[0]).name == joint
        kp, kv = actuator.gainprm[0], -actuator.biasprm[2]
        assert kp > 0.0 and kv > 0.0
        np.testing.assert_allclose(actuator.ctrlrange, model.joint(joint).range)
        # The servo's force limit equals the joint's effort limit that Pinocchio reads.
        np.testing.assert_allclose(
            actuator.forcerange, [-hand.effort_limit[k], hand.effort_limit[k]]
        )
    spin = [model.joint(f'{f}_spin') for f in FINGER_NAMES]
    assert all(j.range[1] - j.range[0] >= 2 * 2.7 for j in spin)


def test_pinocchio_loads_the_hand_with_twelve_joints() -> None:
    model = pin.buildModelFromMJCF(str(HAND_MJCF))
    assert model.nq == model.nv == 12
    assert list(model.names[1:]) == [f'{f}_{j}' for f in FINGER_NAMES for j in FINGER_JOINTS]
    hand = load_hand_model(HAND_MJCF)
    assert hand.spin_indices == (3, 7, 11)
    assert all(np.isfinite(hand.v_limit)) and all(hand.v_limit > 0)


def test_pinocchio_and_mujoco_agree_on_tips_and_jacobians() -> None:
    hand = models.hand()
    model = mujoco.MjModel.from_xml_path(str(HAND_MJCF))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    jacp, jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
    for _ in range(20):
        q = rng.uniform(hand.q_lower, hand.q_upper)
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        pin.computeJointJacobians(hand.model, hand.data, q)
        pin.updateFramePlacements(hand.model, hand.data)
        for finger, fid in zip(FINGER_NAMES, hand.tip_frame_ids, strict=True):
            site = model.site(f'{finger}_tip').id
            oMf = hand.data.oMf[fid]
            np.testing.assert_allclose(oMf.translation, data.site_xpos[site], atol=1e-10)
            np.testing.assert_allclose(
                oMf.rotation, data.site_xmat[site].reshape(3, 3), atol=1e-10
            )
            mujoco.mj_jacSite(model, data, jacp, jacr, site)
            J = pin.getFrameJacobian(
                hand.model, hand.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
            )
            np.testing.assert_allclose(J[0:3], jacp, atol=1e-10)
            np.testing.assert_allclose(J[3:6], jacr, atol=1e-10)
        # Gravity torques agree too (no gravcomp: g_ext is the links' real weight).
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(
            pin.computeGeneralizedGravity(hand.model, hand.data, q), data.qfrc_bias, atol=1e-10
        )


def test_tip_sphere_is_centred_on_the_spin_axis() -> None:
    model = mujoco.MjModel.from_xml_path(str(HAND_MJCF))
    data = mujoco.MjData(model)
    hand = models.hand()
    q = 0.5 * (hand.q_lower + hand.q_upper)
    for spin in (-2.0, 0.0, 2.5):
        q[list(hand.spin_indices)] = spin
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        for finger in FINGER_NAMES:
            geom = model.geom(f'{finger}_tip_collision')
            assert geom.type == mujoco.mjtGeom.mjGEOM_SPHERE
            np.testing.assert_allclose(data.geom_xpos[geom.id], data.site(f'{finger}_tip').xpos)
            axis = data.xaxis[model.joint(f'{finger}_spin').id]
            np.testing.assert_allclose(axis, data.site(f'{finger}_tip').xmat.reshape(3, 3)[:, 2])
            tactile = model.site(f'{finger}_tactile')
            assert tactile.size[0] > geom.size[0]


def test_spin_lock_equalities_hold_the_spin_joints() -> None:
    # An own copy of the model: the simulator's way of locking writes eq_data.
    model = mujoco.MjModel.from_xml_path(str(scene_path('scene')))
    spin = list(models.hand().spin_indices)
    held = model.key('home').qpos[spin]
    eq_ids = [model.equality(f'{finger}_spin_lock').id for finger in FINGER_NAMES]
    assert not np.any(model.eq_active0[eq_ids])
    model.eq_data[eq_ids, 0] = held
    moved = {}
    for lock in (True, False):
        data = _home_data(model)
        data.eq_active[eq_ids] = int(lock)
        data.ctrl[spin] += 0.5  # the servos try to turn the tips
        for _ in range(500):
            mujoco.mj_step(model, data)
        moved[lock] = np.abs(data.qpos[spin] - held)
    assert np.all(moved[True] < 2e-3)
    assert np.all(moved[False] > 0.1)


def _hand_geoms(model: mujoco.MjModel) -> list[int]:
    return [
        g
        for g in range(model.ngeom)
        if model.geom(g).name.startswith('finger') and model.geom(g).name.endswith('_collision')
    ]


def _distances(model, data, geom: int, others: list[int]) -> np.ndarray:
    fromto = np.zeros(6)
    return np.array([mujoco.mj_geomDistance(model, data, geom, g, 0.2, fromto) for g in others])


def _place(model, data, q: np.ndarray, center: np.ndarray) -> None:
    data.qpos[:12] = q
    data.qpos[12:15] = center
    data.qpos[15:19] = [1.0, 0.0, 0.0, 0.0]
    mujoco.mj_forward(model, data)


def _task_paths() -> dict[str, list[tuple[np.ndarray, np.ndarray]]]:
    s = np.linspace(0.0, 1.0, 11)
    e0, e1 = models.SECTION5_INITIAL_ETA, models.SECTION5_FINAL_ETA
    lift = [models.SECTION5_BALL_START + [0.0, 0.0, models.SECTION5_LIFT * t] for t in s]
    # Example 1 without contact control: the prototype saw the contacts roll ~14.6° to Finger Two.
    roll = np.deg2rad(14.6) * np.array([[0, 1, 0, 0, 0], [0, 0, 0, 0, 0], [0, -1, 0, 0, 0]])
    shift = [models.EXAMPLE1_BALL_START + models.EXAMPLE1_SHIFT * t for t in s]
    return {
        'section 5': [(c, e0 + t * (e1 - e0)) for c, t in zip(lift, s, strict=True)],
        'lift only': [(c, e0) for c in lift],
        'example 1 controlled': [(c, e1) for c in shift],
        'example 1 rolled': [(c, e1 + t * roll) for c, t in zip(shift, s, strict=True)],
    }


def test_links_clear_the_ball_over_the_tasks() -> None:
    model = models.scene_model('scene')
    data = mujoco.MjData(model)
    hand = models.hand()
    radius = models.ball_radius(model)
    ball = model.geom('ball_geom').id
    links = [g for g in _hand_geoms(model) if 'tip' not in model.geom(g).name]
    for label, path in _task_paths().items():
        for center, eta in path:
            q = grasp_configuration(hand, models.ball_pose(center), radius, eta)
            _place(model, data, q, center)
            assert _distances(model, data, ball, links).min() > LINK_CLEARANCE, label


def test_obstacle_blocks_the_straight_lift_but_not_a_detour() -> None:
    model = models.scene_model('scene_obstacle')
    data = mujoco.MjData(model)
    hand = models.hand()
    radius = models.ball_radius(model)
    obstacle, ball = model.geom('obstacle').id, model.geom('ball_geom').id
    everything = _hand_geoms(model) + [ball]
    # Straight lift: the ball runs into the obstacle.
    straight = []
    for center, _ in _task_paths()['section 5']:
        _place(model, data, model.key('home').qpos[:12], center)
        straight.append(_distances(model, data, obstacle, [ball])[0])
    assert min(straight) < -0.005
    # Detour: ~15 mm away from the obstacle (towards longitude 165°) while passing it.
    away = 0.015 * np.array([np.cos(np.deg2rad(165.0)), np.sin(np.deg2rad(165.0)), 0.0])
    for center, eta in _task_paths()['section 5']:
        z = center[2]
        k = np.clip((z - 0.09) / 0.02, 0.0, 1.0) * np.clip((0.19 - z) / 0.02, 0.0, 1.0)
        center = center + k * away
        q = grasp_configuration(hand, models.ball_pose(center), radius, eta)
        _place(model, data, q, center)
        assert _distances(model, data, obstacle, everything).min() > 0.003, center


def test_tip_poses_at_home_touch_the_ball() -> None:
    model = models.scene_model('scene')
    data = _home_data(model)
    hand = models.hand()
    radius = models.ball_radius(model)
    for i, finger in enumerate(FINGER_NAMES):
        wanted = tip_pose_from_contact(
            models.ball_pose(models.SECTION5_BALL_START),
            models.SECTION5_INITIAL_ETA[i],
            radius,
            hand.tip_radius[i],
        )
        np.testing.assert_allclose(data.site(f'{finger}_tip').xpos, wanted.translation, atol=1e-9)


@pytest.mark.parametrize('name', SCENES)
def test_the_scenes_ball_is_the_default_models(name: str) -> None:
    # The scene's ball (for the home keyframe) is the default model's object; the simulator
    # sets radius, mass and friction from whichever model a run is given.
    model = models.scene_model(name)
    ball = models.MODEL.object
    assert models.ball_radius(model) == pytest.approx(ball.radius, abs=1e-12)
    assert models.ball_mass(model) == pytest.approx(ball.mass, abs=1e-12)
    assert model.geom('ball_geom').friction[0] == pytest.approx(ball.friction, abs=1e-12)
    hand = load_hand_model()
    np.testing.assert_allclose(hand.gravity, model.opt.gravity, atol=1e-12)


@pytest.mark.parametrize('shape', sorted(models.SHAPE_GRASPS))
@pytest.mark.parametrize('name', SCENES)
def test_every_scene_steps_each_shape_without_warnings(name: str, shape: str) -> None:
    """Each scene with each shape (cosam_sim's object_geoms) in its initial grasp, held
    HOLD_STEPS: no MuJoCo warning, held, and the hand touches the object with its tips only.
    In scene_obstacle the rounded box's top edges rest against the obstacle (its top is at
    125 mm, the obstacle's bottom at 120 mm); the other shapes clear it."""
    values, eta, patches = models.SHAPE_GRASPS[shape]
    sim = HandSimulation(
        SimulationConfig(scene=name, object=models.MODEL.with_overrides({'object': values}).object)
    )
    sim.reset_grasp(eta, object_patches=patches)
    sim.step(HOLD_STEPS)
    assert sim.warnings() == {}
    assert not sim.ball_dropped() and sim.non_tip_ball_contacts() == []
    model, data = sim.model, sim.data
    hand = set(_hand_geoms(model))
    touching = {
        frozenset((model.geom(c.geom1).name, model.geom(c.geom2).name))
        for c in data.contact[: data.ncon]
        if c.geom1 in hand or c.geom2 in hand
    }
    tips = {f'{finger}_tip_collision' for finger in FINGER_NAMES}
    assert all(len(pair & tips) == 1 and any('ball_geom' in g for g in pair) for pair in touching)
    assert len(touching) == len(tips)
    on_obstacle = any(
        'obstacle' in (model.geom(c.geom1).name, model.geom(c.geom2).name)
        for c in data.contact[: data.ncon]
    )
    assert on_obstacle == (name == 'scene_obstacle' and shape == 'rounded_box')
