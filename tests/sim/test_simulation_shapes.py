"""The simulated object made from the model's shape: MuJoCo geoms of the right surface, the
mass and inertia of `cosam_core.solid_inertia`, each shape's scene stepped without warnings,
the ball's scene exactly the MJCF's, and each shape's initial grasp placed and held in its
own chart."""

from dataclasses import replace

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from cosam_core.exceptions import InvalidInputError, KinematicsError
from cosam_core.model import load_model
from cosam_core.solid_inertia import solid_inertia
from cosam_core.surface_kinematics import tip_pose_from_contact
from cosam_core.surfaces import Sphere
from cosam_description import scene_path
from cosam_sim.simulation import (
    BALL_BODY,
    BALL_GEOM,
    HandSimulation,
    SimulationConfig,
    object_geoms,
)
import models

BALL = load_model()
# Shapes whose equator is the ball's (semi-axes / radius 35 mm at z = 0), so the scene's home
# grasp of the ball holds them too; the rounded box is not reached by it and falls.
HELD = {
    'sphere': {'shape': 'sphere', 'radius': 0.035},
    'ellipsoid': {'shape': 'ellipsoid', 'semi_axes': [0.035, 0.035, 0.045]},
    'capsule': {'shape': 'capsule', 'radius': 0.035, 'half_length': 0.012},
}
BOX = {'shape': 'rounded_box', 'half_extents': [0.03, 0.03, 0.04], 'edge_radius': 0.008}
SHAPES = {**HELD, 'rounded_box': BOX}
STEPS = 1000  # physics steps of 1 ms from the home keyframe
HOLD_TOLERANCE = 1e-3  # [m] a held object moves less than this while settling
HOLD_TIME = 3.0  # [s] simulated, an initial grasp is held
# A settled initial grasp's tactile normal is the chart's at the commanded α_o within [rad].
NORMAL_TOLERANCE = np.deg2rad(0.5)
RAYS = 400  # rays cast at the object alone to compare MuJoCo's surface with the model's
SURFACE_TOLERANCE = 1e-9  # [m]


def shape(values: dict):
    return BALL.with_overrides({'object': values}).object


def from_home(sim: HandSimulation) -> None:
    """The home keyframe (the ball's §5 grasp, its servo targets) with the object at rest."""
    mujoco.mj_resetDataKeyframe(sim.model, sim.data, sim.model.key('home').id)
    mujoco.mj_forward(sim.model, sim.data)


def test_the_ball_scene_is_the_mjcf_unchanged() -> None:
    sim = HandSimulation(SimulationConfig())
    plain = mujoco.MjModel.from_xml_path(str(scene_path('scene')))
    for name in ('geom_type', 'geom_size', 'geom_friction', 'body_mass', 'body_inertia'):
        np.testing.assert_array_equal(getattr(sim.model, name), getattr(plain, name), name)
    data = mujoco.MjData(plain)
    mujoco.mj_resetDataKeyframe(plain, data, plain.key('home').id)
    from_home(sim)
    for _ in range(200):
        mujoco.mj_step(plain, data)
    sim.step(200)
    np.testing.assert_array_equal(sim.data.qpos, data.qpos)


def _object_alone(values: dict) -> tuple[mujoco.MjModel, mujoco.MjData]:
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name=BALL_BODY)
    body.add_geom(name=BALL_GEOM, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.035, 0, 0])
    object_geoms(spec, shape(values))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.parametrize('name', sorted(SHAPES))
def test_mujocos_object_is_the_models_surface(name: str) -> None:
    """Rays from 0.2 m away towards the centre meet MuJoCo's geoms on the model's surface."""
    model, data = _object_alone(SHAPES[name])
    surface = shape(SHAPES[name]).surface()
    rng = np.random.default_rng(7)
    directions = rng.normal(size=(RAYS, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    geom = np.zeros(1, dtype=np.int32)
    errors = []
    for d in directions:
        start = 0.2 * d
        distance = mujoco.mj_ray(model, data, start, -d, None, 1, -1, geom)
        errors.append(abs(surface.signed_distance(start - distance * d)))
    assert max(errors) < SURFACE_TOLERANCE


@pytest.mark.parametrize('name', sorted(SHAPES))
def test_the_object_has_the_models_mass_and_inertia(name: str) -> None:
    obj = shape(SHAPES[name])
    sim = HandSimulation(SimulationConfig(object=replace(obj, mass=0.1)))
    body = sim.model.body(BALL_BODY).id
    assert sim.model.body_mass[body] == 0.1
    np.testing.assert_array_equal(sim.model.body_ipos[body], 0.0)
    np.testing.assert_array_equal(sim.model.body_iquat[body], [1.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(
        sim.model.body_inertia[body], solid_inertia(obj.shape, obj.sizes, 0.1), rtol=1e-12
    )


@pytest.mark.parametrize('name', sorted(HELD))
def test_a_shape_on_the_balls_equator_is_held_from_home(name: str) -> None:
    sim = HandSimulation(SimulationConfig(object=shape(HELD[name])))
    from_home(sim)
    start, _ = sim.object_pose(noisy=False)
    sim.step(STEPS)
    end, _ = sim.object_pose(noisy=False)
    assert sim.warnings() == {}
    assert np.linalg.norm(end - start) < HOLD_TOLERANCE
    assert not sim.ball_dropped() and sim.non_tip_ball_contacts() == []
    contacts = sim.contacts(noisy=False)
    assert all(c.in_contact and c.force_contact[2] > 0.3 for c in contacts)
    # η is in the object's chart: eq. (8) from it puts each tip where MuJoCo has it, to the
    # tips' penetration (sub-millimetre).
    position, quat = sim.object_pose(noisy=False)
    T_world_object = pin.XYZQUATToSE3(np.concatenate([position, quat]))
    surface, tip_surface = shape(HELD[name]).surface(), Sphere(sim.tip_radius)
    for i, c in enumerate(contacts):
        predicted = tip_pose_from_contact(
            T_world_object,
            c.contact_coordinates,
            surface.patches[c.object_patch],
            tip_surface.patches[0],
        )
        tip_centre = sim.data.site_xpos[sim.model.site(f'finger{i + 1}_tip').id]
        assert np.linalg.norm(predicted.translation - tip_centre) < HOLD_TOLERANCE


def test_the_rounded_box_falls_and_rests_on_a_face_without_warnings() -> None:
    sim = HandSimulation(SimulationConfig(object=shape(BOX)))
    from_home(sim)
    sim.step(3 * STEPS)
    position, quat = sim.object_pose(noisy=False)
    assert sim.warnings() == {}
    # On the palm (its top at z = 0), upright, its half-height above it (less its penetration).
    assert position[2] == pytest.approx(BOX['half_extents'][2], abs=1e-5)
    assert abs(quat[0]) < 1e-5 and abs(quat[1]) < 1e-5
    assert sim.ball_dropped()


@pytest.fixture(scope='module', params=sorted(models.SHAPE_GRASPS))
def grasped(request) -> tuple:
    """(name, simulation, the object's surface, η, patches, the object's pose) just after the
    initial grasp in the object's own chart was placed and settled."""
    values, eta, patches = models.SHAPE_GRASPS[request.param]
    obj = shape(values)
    sim = HandSimulation(SimulationConfig(object=obj))
    sim.reset_grasp(eta, object_patches=patches)
    return request.param, sim, obj.surface(), eta, patches, sim.object_pose(noisy=False)


def _check_contacts_on_the_chart(sim, surface, eta, patches) -> None:
    """Each tactile contact is on the commanded patch, its α_o within
    SHAPE_GRASP_CHART_TOLERANCE of the commanded one on the surface, its normal the chart's
    there within NORMAL_TOLERANCE."""
    position, quat = sim.object_pose(noisy=False)
    T_world_object = pin.XYZQUATToSE3(np.concatenate([position, quat]))
    for i, c in enumerate(sim.contacts(noisy=False)):
        assert c.in_contact and c.object_patch == patches[i]
        commanded = surface.patches[patches[i]].geometry(eta[i, 0:2])
        read = surface.patches[c.object_patch].point(c.contact_coordinates[0:2])
        assert np.linalg.norm(read - commanded.point) < models.SHAPE_GRASP_CHART_TOLERANCE
        inward = -(T_world_object.rotation @ commanded.frame[:, 2])
        assert np.arccos(min(1.0, inward @ c.normal_world)) < NORMAL_TOLERANCE


def test_the_initial_grasp_of_each_shape_is_where_its_chart_says(grasped) -> None:
    _, sim, surface, eta, patches, _ = grasped
    assert sim.warnings() == {} and sim.non_tip_ball_contacts() == []
    _check_contacts_on_the_chart(sim, surface, eta, patches)


def test_each_shape_is_held_in_its_initial_grasp(grasped) -> None:
    """The fingers servo at the IK targets with the initial squeeze: the object stays put for
    HOLD_TIME, in contact with every tip and no other part of the hand, on its chart."""
    _, sim, surface, eta, patches, (start, _) = grasped
    sim.step(int(round(HOLD_TIME / sim.config.timestep)))
    end, _ = sim.object_pose(noisy=False)
    assert np.linalg.norm(end - start) < HOLD_TOLERANCE
    assert not sim.ball_dropped() and sim.warnings() == {} and sim.non_tip_ball_contacts() == []
    _check_contacts_on_the_chart(sim, surface, eta, patches)


def test_bad_initial_grasps_of_a_shape_are_refused_in_one_line() -> None:
    values, eta, patches = models.SHAPE_GRASPS['rounded_box']
    sim = HandSimulation(SimulationConfig(object=shape(values)))
    off = eta.copy()
    off[0, 1] = 0.04  # 40 mm along face −x: past its flat part
    with pytest.raises(InvalidInputError, match=r'contact 1: α_o .* is off the face -x'):
        sim.reset_grasp(off, object_patches=patches)
    with pytest.raises(InvalidInputError, match='contact 2: object patch 30 is unknown'):
        sim.reset_grasp(eta, object_patches=(1, 30, 14))
    with pytest.raises(KinematicsError, match='cannot reach its grasp point'):
        sim.reset_grasp(eta, np.array([0.0, 0.0, 0.4]), object_patches=patches)


def test_the_object_must_be_a_model_object() -> None:
    with pytest.raises(InvalidInputError, match='simulation parameter object must be'):
        HandSimulation(SimulationConfig(object={'shape': 'sphere', 'radius': 0.035}))


def test_a_tip_on_a_seam_of_the_rounded_box_reads_the_sum_of_its_contacts() -> None:
    """Finger 1 at the end of face −x's flat part touches the face's box and an edge's
    capsule: its force is the sum of the two contacts' (in MuJoCo's order), each turned to
    the world frame from MuJoCo's contact frame, as the tactile sensor reads it."""
    values, eta, patches = models.SHAPE_GRASPS['rounded_box']
    seam = eta.copy()
    seam[0, 1] = 0.017  # the face's half-width less the edge radius [m]
    sim = HandSimulation(SimulationConfig(object=shape(values)))
    sim.reset_grasp(seam, object_patches=patches)
    expected = [np.zeros(3) for _ in sim._tip_geoms]
    touches = [0 for _ in sim._tip_geoms]
    wrench = np.zeros(6)
    for c in range(sim.data.ncon):
        contact = sim.data.contact[c]
        geom1, geom2 = int(contact.geom1), int(contact.geom2)
        object1 = geom1 in sim._object_geoms
        if not (object1 or geom2 in sim._object_geoms):
            continue
        tip = geom2 if object1 else geom1
        if tip not in sim._tip_geoms:
            continue
        mujoco.mj_contactForce(sim.model, sim.data, c, wrench)
        force = contact.frame.reshape(3, 3).T @ wrench[:3]  # of geom1 on geom2
        expected[sim._tip_geoms.index(tip)] += -force if object1 else force
        touches[sim._tip_geoms.index(tip)] += 1
    assert touches[0] == 2, touches
    for got, want in zip(sim.ball_contact_forces_world(), expected, strict=True):
        np.testing.assert_array_equal(got, want)
    assert all(c.in_contact for c in sim.contacts(noisy=False))
