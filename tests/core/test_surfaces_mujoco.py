"""The general contact kinematics against MuJoCo: a fingertip sphere rolled over each object
shape in the simulator stays where Montana's equations (`surface_kinematics`) put it.

The object (`cosam_sim.simulation.object_geoms`, the simulator's own geoms) is fixed; a free
sphere of the hand's tip radius, with the scene's contact parameters, is set rolling on it
under a gravity pressing it onto the surface, along a path that crosses the shape's seams
(capsule side to cap, rounded box over an edge onto a face). Each physics step,
MuJoCo's angular velocity of the tip drives `montana_contact_rates` with no sliding (rolling);
η is integrated (continued across seams) and the contact point it predicts on the object is
compared with the one of MuJoCo's poses (`contact_coordinates`). The drift is that distance.
"""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from cosam_core.model import load_model
from cosam_core.surface_kinematics import (
    SurfaceContact,
    contact_coordinates,
    continue_across_seams,
    montana_contact_rates,
)
from cosam_core.surfaces import Sphere
from cosam_description import scene_path
from cosam_sim.simulation import BALL_BODY, BALL_GEOM, object_geoms

TIMESTEP = 0.0005  # [s]
ROLL_TIME = 0.5  # [s]
GRAVITY = 1.0  # [m/s²] pressing the tip on, along minus the normal at the roll's top point
SPEED = 0.08  # initial speed of the tip centre [m/s], enough to roll over the top
LEAD = 0.01  # [m] the roll starts this far before its top point (the rounded box: BOX_LEAD)
# The rounded box's roll starts on the edge, 0.5 mm before its top, fast enough to roll over
# it and down onto face +y.
BOX_LEAD, BOX_SPEED = 0.0075, 0.095  # [m], [m/s]
TIP_MASS = 0.02  # [kg]
FRICTION = 2.0  # μ: enough that the tip rolls without slipping on every path
DRIFT_BOUND = 0.15e-3  # [m] largest accepted drift of the contact point over the roll
MIN_PATH = 0.015  # [m] the contact travels at least this far on the object
SEPARATION = 1e-6  # [m] a gap this wide ends the roll: the tip has left the surface
START_DEPTH = 5e-6  # [m] the tip starts this far in (about its resting depth under GRAVITY)

# Each shape: its sizes, the top of the roll (the surface point nearest this direction, where
# gravity is along minus the normal) and the heading of the contact there (object frame).
ROLLS = {
    'sphere': ({'shape': 'sphere', 'radius': 0.035}, [1, 0, 0.2], [0, 1, 0.5]),
    'ellipsoid': (
        {'shape': 'ellipsoid', 'semi_axes': [0.03, 0.03, 0.042]},
        [1, 0.2, 0.3],
        [0, 1, 1],
    ),
    # Up the side and over the seam onto the top cap.
    'capsule': (
        {'shape': 'capsule', 'radius': 0.025, 'half_length': 0.03},
        [1, 0, 0.1],
        [0, 0.2, 1],
    ),
    # Over the vertical edge (+x, +y) and down onto face +y.
    'rounded_box': (
        {'shape': 'rounded_box', 'half_extents': [0.03, 0.025, 0.035], 'edge_radius': 0.008},
        [1, 1, 0],
        [-1, 1, 0.05],
    ),
}


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _world(obj, tip_radius: float, gravity: np.ndarray) -> mujoco.MjModel:
    scene = mujoco.MjSpec.from_file(str(scene_path('scene')))
    ball, tip = scene.geom(BALL_GEOM), scene.geom('finger1_tip_collision')
    spec = mujoco.MjSpec()
    spec.option.timestep = TIMESTEP
    spec.option.gravity = GRAVITY * gravity
    body = spec.worldbody.add_body(name=BALL_BODY)
    geom = body.add_geom(name=BALL_GEOM, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.035, 0, 0])
    for name in ('condim', 'solref', 'solimp'):
        setattr(geom, name, getattr(ball, name))
    object_geoms(spec, obj)
    for piece in body.geoms:
        piece.friction[0] = FRICTION
    finger = spec.worldbody.add_body(name='tip')
    finger.add_freejoint()
    sphere = finger.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[tip_radius, 0, 0])
    for name in ('condim', 'solref', 'solimp'):
        setattr(sphere, name, getattr(tip, name))
    sphere.friction[0] = FRICTION
    sphere.mass = TIP_MASS
    return spec.compile()


def roll(name: str) -> tuple[float, float]:
    """(largest drift [m], path length of the contact on the object [m], the object's patches
    the contact visited) of one roll."""
    values, top_direction, heading = ROLLS[name]
    lead, speed = (BOX_LEAD, BOX_SPEED) if name == 'rounded_box' else (LEAD, SPEED)
    obj = load_model().with_overrides({'object': values}).object
    surface = obj.surface()
    tip_radius = float(
        mujoco.MjSpec.from_file(str(scene_path('scene'))).geom('finger1_tip_collision').size[0]
    )
    tip_surface = Sphere(tip_radius)
    top = surface.closest_point(_unit(top_direction))
    model = _world(obj, tip_radius, -top.normal)
    data = mujoco.MjData(model)
    # The tip touching the surface LEAD before the top, rolling towards it, its frame's z along
    # the rolling axis (so the contact runs along the tip chart's equator, off its poles).
    along = _unit(np.asarray(heading, float) - (np.asarray(heading) @ top.normal) * top.normal)
    on = surface.closest_point(top.point - lead * along)
    normal = on.normal
    along = _unit(along - (along @ normal) * normal)
    axis = np.cross(normal, along)  # ω of rolling towards `along`
    helper = [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0]
    x = _unit(np.cross(axis, helper))
    rotation = np.column_stack([x, np.cross(axis, x), axis])
    centre = on.point + (tip_radius - START_DEPTH) * normal
    quaternion = np.zeros(4)
    mujoco.mju_mat2Quat(quaternion, rotation.ravel())
    data.qpos[0:3], data.qpos[3:7] = centre, quaternion
    omega = speed / tip_radius * axis
    data.qvel[0:3] = np.cross(omega, centre - on.point)
    data.qvel[3:6] = rotation.T @ omega  # MuJoCo's free-joint angular velocity: body frame
    mujoco.mj_forward(model, data)
    T_object = pin.SE3.Identity()

    def tip_pose() -> pin.SE3:
        return pin.SE3(data.xmat[2].reshape(3, 3).copy(), data.xpos[2].copy())

    measured = contact_coordinates(T_object, tip_pose(), surface, tip_surface)
    predicted = SurfaceContact(measured.eta.copy(), measured.object_patch, measured.tip_patch)
    first = surface.patches[measured.object_patch].point(measured.eta[0:2])
    drift, path, previous, patches = 0.0, 0.0, first, {measured.object_patch}
    for _ in range(int(round(ROLL_TIME / TIMESTEP))):
        # ω of the tip relative to the (fixed) object, in L_f, before the step.
        omega_tip = data.qvel[3:6].copy()  # body frame of the tip
        E_f = tip_surface.patches[predicted.tip_patch].frame(predicted.eta[3:5])
        rates = montana_contact_rates(
            predicted.eta,
            np.zeros(2),
            E_f.T @ omega_tip,
            surface.patches[predicted.object_patch],
            tip_surface.patches[predicted.tip_patch],
        )
        mujoco.mj_step(model, data)
        predicted = continue_across_seams(
            SurfaceContact(
                predicted.eta + TIMESTEP * rates, predicted.object_patch, predicted.tip_patch
            ),
            surface,
            tip_surface,
        )
        measured = contact_coordinates(T_object, tip_pose(), surface, tip_surface, measured)
        if measured.gap > SEPARATION:
            break  # the tip left the surface
        patches.add(measured.object_patch)
        if data.ncon == 0:
            continue  # a moment in the air: nothing rolls
        here = surface.patches[measured.object_patch].point(measured.eta[0:2])
        there = surface.patches[predicted.object_patch].point(predicted.eta[0:2])
        drift = max(drift, float(np.linalg.norm(here - there)))
        path += float(np.linalg.norm(here - previous))
        previous = here
    return drift, path, patches


# The object's patches each roll crosses: the capsule's side and top cap; the rounded box's
# edge +x+y and face +y.
PATCHES = {'sphere': {0}, 'ellipsoid': {0}, 'capsule': {0, 1}, 'rounded_box': {14, 2}}


@pytest.mark.parametrize('name', sorted(ROLLS))
def test_a_tip_rolled_over_the_shape_in_mujoco_stays_where_the_kinematics_put_it(name: str):
    drift, path, patches = roll(name)
    assert patches == PATCHES[name]
    assert path > MIN_PATH
    assert drift < DRIFT_BOUND
