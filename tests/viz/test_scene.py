"""The scene as marker descriptions (cosam_viz.scene), without ROS: the hand's markers where
MuJoCo puts its geoms, arrows as long as force × scale pushing at the contacts, cones of the
model's friction coloured by friction use, the path and goal, and ids that stay the same."""

import math

import mujoco
import numpy as np
import pytest

from cosam_core.exceptions import InvalidInputError
from cosam_core.grasp_map import contact_frame
from cosam_core.model import load_model
from cosam_description import HAND_MJCF, scene_path
from cosam_viz import scene
from cosam_viz.scene import (
    ContactState,
    HandGeometry,
    PathState,
    SceneBuilder,
    SceneState,
    SceneStyle,
    StatusState,
)
from models import SHAPE_GRASPS

MODEL = load_model()
TOLERANCE = 1e-4  # [m] 0.1 mm
STYLE = SceneStyle()


@pytest.fixture(scope='module')
def builder() -> SceneBuilder:
    return SceneBuilder(MODEL, STYLE, HandGeometry())


def home_joints() -> tuple:
    """(names, positions [rad]) of the scene's home keyframe (the §5 grasp)."""
    model = mujoco.MjModel.from_xml_path(str(scene_path('scene')))
    names = tuple(
        model.joint(j).name
        for j in range(model.njnt)
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
    )
    return names, np.array(model.key('home').qpos[: len(names)])


def some_configuration(seed: int) -> tuple:
    """(names, positions [rad]) drawn inside the hand's joint ranges."""
    model = mujoco.MjModel.from_xml_path(str(HAND_MJCF))
    rng = np.random.default_rng(seed)
    names = tuple(model.joint(j).name for j in range(model.njnt))
    low, high = model.jnt_range[:, 0], model.jnt_range[:, 1]
    return names, rng.uniform(low, high)


def reference_poses(names: tuple, positions: np.ndarray) -> tuple:
    """MuJoCo's own model, data (mj_forward) and spec of hand.xml at the joint positions."""
    spec = mujoco.MjSpec.from_file(str(HAND_MJCF))
    model = spec.compile()
    data = mujoco.MjData(model)
    for name, value in zip(names, positions, strict=True):
        data.qpos[model.joint(name).qposadr[0]] = value
    mujoco.mj_forward(model, data)
    return model, data, spec


def rotation(q_xyzw) -> np.ndarray:
    x, y, z, w = q_xyzw
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, np.array([w, x, y, z]))
    return R.reshape(3, 3)


def by_key(markers: list) -> dict:
    return {(m.ns, m.id): m for m in markers}


def contact(finger: int, point, normal, force, touching: bool = True) -> ContactState:
    return ContactState(
        finger,
        touching,
        np.asarray(point, dtype=float),
        np.asarray(normal, dtype=float),
        np.asarray(force, dtype=float),
    )


def ball_contacts(centre=(0.0, 0.0, 0.09), force=(0.2, -0.1, 1.5)) -> tuple:
    """Three contacts on the equator of the model's ball at longitudes 170, -70, 50 deg."""
    centre = np.asarray(centre, dtype=float)
    out = []
    for finger, longitude in zip((1, 2, 3), np.deg2rad([170.0, -70.0, 50.0]), strict=True):
        outward = np.array([math.cos(longitude), math.sin(longitude), 0.0])
        out.append(contact(finger, centre + MODEL.object.radius * outward, -outward, force))
    return tuple(out)


@pytest.mark.parametrize('configuration', ['home', 'random 1', 'random 2'])
def test_hand_markers_are_where_mujoco_puts_the_geoms(builder, configuration):
    names, q = (
        home_joints()
        if configuration == 'home'
        else some_configuration(int(configuration.split()[1]))
    )
    markers = builder.hand_markers(names, q)
    model, data, spec = reference_poses(names, q)
    visual = [g for g in range(model.ngeom) if model.geom_group[g] == scene.VISUAL_GROUP]
    capsules = [g for g in visual if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE]
    assert len(markers) == len(visual) + 2 * len(capsules)
    assert [m.id for m in markers] == list(range(len(markers)))
    assert all(m.ns == 'hand' and m.action == scene.ADD for m in markers)
    shapes = iter(markers)
    for g in visual:
        marker = next(shapes)
        size, kind = model.geom_size[g], model.geom_type[g]
        np.testing.assert_allclose(marker.position, data.geom_xpos[g], atol=TOLERANCE)
        np.testing.assert_allclose(
            rotation(marker.orientation), data.geom_xmat[g].reshape(3, 3), atol=1e-6
        )
        np.testing.assert_allclose(marker.rgba, model.mat_rgba[model.geom_matid[g]])
        if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            assert marker.kind == scene.CYLINDER
            np.testing.assert_allclose(marker.scale, [2 * size[0], 2 * size[0], 2 * size[1]])
            # The two spheres sit on the capsule's ends: the MJCF's fromto points, placed by
            # the geom's body frame.
            body = model.geom_bodyid[g]
            fromto = np.array(spec.geom(model.geom(g).name).fromto)
            ends = np.array(
                [
                    data.xpos[body] + data.xmat[body].reshape(3, 3) @ fromto[i : i + 3]
                    for i in (0, 3)
                ]
            )
            spheres = [next(shapes), next(shapes)]
            assert all(s.kind == scene.SPHERE for s in spheres)
            centres = np.array([s.position for s in spheres])
            gaps = np.linalg.norm(centres[:, None] - ends[None], axis=2)  # sphere x end
            assert min(gaps[0, 0] + gaps[1, 1], gaps[0, 1] + gaps[1, 0]) < TOLERANCE, gaps
            for sphere in spheres:
                np.testing.assert_allclose(sphere.scale, np.full(3, 2 * size[0]))
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            assert marker.kind == scene.CUBE
            np.testing.assert_allclose(marker.scale, 2 * size)
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            assert marker.kind == scene.SPHERE
            np.testing.assert_allclose(marker.scale, np.full(3, 2 * size[0]))
        else:
            assert kind == mujoco.mjtGeom.mjGEOM_CYLINDER
            assert marker.kind == scene.CYLINDER
            np.testing.assert_allclose(marker.scale, [2 * size[0], 2 * size[0], 2 * size[1]])


def test_every_kind_of_hand_geom_is_there(builder):
    kinds = {m.kind for m in builder.hand_markers(*home_joints())}
    assert kinds == {scene.CYLINDER, scene.SPHERE, scene.CUBE}


def test_bad_joint_positions_are_refused(builder):
    names, q = home_joints()
    with pytest.raises(InvalidInputError, match='unknown joint'):
        builder.hand_markers(names[:-1] + ('wrist',), q)
    with pytest.raises(InvalidInputError, match='not finite'):
        builder.hand_markers(names, np.full(len(names), np.nan))
    with pytest.raises(InvalidInputError, match='names but'):
        builder.hand_markers(names, q[:-1])


def test_force_arrows_are_force_times_scale_and_push_at_the_contact():
    style = SceneStyle(force_scale=0.05)
    builder = SceneBuilder(MODEL, style, fingers=3, rgba=(1.0, 0.0, 0.0, 1.0))
    contacts = ball_contacts(force=(0.3, -0.2, 1.5))
    desired = np.array([[0.0, 0.0, 1.0], [0.1, 0.2, 2.0], [-0.4, 0.0, 1.2]])
    markers = by_key(builder.grasp_markers(contacts, desired))
    for i, c in enumerate(contacts):
        R = contact_frame(c.point, c.normal)[1]
        for ns, force in (('measured_forces', c.force), ('desired_forces', desired[i])):
            arrow = markers[(ns, i)]
            assert arrow.kind == scene.ARROW and arrow.points.shape == (2, 3)
            tail, head = arrow.points
            np.testing.assert_allclose(head, c.point, atol=1e-12)
            np.testing.assert_allclose(
                np.linalg.norm(head - tail), 0.05 * np.linalg.norm(force), rtol=1e-12
            )
            np.testing.assert_allclose(head - tail, 0.05 * (R @ force), atol=1e-12)
        # The force of the fingertip pushes into the object: along the inward normal.
        assert (
            markers[('measured_forces', i)].points[1] - markers[('measured_forces', i)].points[0]
        ) @ c.normal > 0
        np.testing.assert_allclose(markers[('contact_points', i)].position, c.point)
    assert markers[('desired_forces', 0)].scale[0] < markers[('measured_forces', 0)].scale[0]


def test_ids_are_stable_across_updates(builder):
    names, q = home_joints()
    first = SceneState(
        joint_names=names,
        joint_positions=q,
        object_position=np.array([0.0, 0.0, 0.09]),
        object_quaternion=np.array([0.0, 0.0, 0.0, 1.0]),
        contacts=ball_contacts(),
        desired_forces=np.tile([0, 0, 1.0], (3, 1)),
        status=StatusState(1, 0.5, 1e-4, 1e-3, 0.9),
    )
    lost = ball_contacts()
    lost = (lost[0], contact(2, lost[1].point, lost[1].normal, (0, 0, 0), touching=False), lost[2])
    second = SceneState(
        joint_names=names,
        joint_positions=q + 0.01,
        object_position=np.array([0.0, 0.0, 0.1]),
        object_quaternion=np.array([0.0, 0.0, 0.0, 1.0]),
        contacts=lost,
    )
    a, b, empty = builder.markers(first), builder.markers(second), builder.markers(SceneState())
    keys = [(m.ns, m.id) for m in a]
    assert len(set(keys)) == len(keys)
    assert [(m.ns, m.id) for m in b] == keys == [(m.ns, m.id) for m in empty]
    assert {m.ns for m in a} == set(scene.NAMESPACES)
    b = by_key(b)
    # Finger Two lost its contact: its contact markers are deleted, the others kept.
    for ns in ('contact_points', 'measured_forces', 'desired_forces', 'friction_cones'):
        assert b[(ns, 1)].action == scene.DELETE
        assert b[(ns, 0)].action == (scene.DELETE if ns == 'desired_forces' else scene.ADD)
    # The hand moved with the joints.
    moved = [np.linalg.norm(by_key(a)[k].position - b[k].position) for k in keys if k[0] == 'hand']
    assert max(moved) > 1e-3
    assert all(m.action == scene.DELETE for m in empty if m.ns != 'status')


def test_cones_have_the_model_friction_and_go_green_to_red_with_friction_use():
    builder = SceneBuilder(MODEL, STYLE, fingers=3, rgba=(1.0, 0.0, 0.0, 1.0))
    mu = MODEL.object.friction
    colours = []
    for use in (0.0, 0.25, 0.5, 0.75, 1.0, 1.5):
        f_n = 1.5
        force = (use * mu * f_n, 0.0, f_n)
        c = contact(1, (0.035, 0.0, 0.09), (-1.0, 0.0, 0.0), force)
        cone = by_key(builder.grasp_markers((c,), None))[('friction_cones', 0)]
        assert cone.kind == scene.TRIANGLE_LIST
        colours.append(cone.rgba)
        np.testing.assert_allclose(
            cone.rgba, (min(use, 1.0), 1.0 - min(use, 1.0), 0.0, STYLE.cone_alpha), atol=1e-12
        )
    red = [c[0] for c in colours]
    green = [c[1] for c in colours]
    assert red == sorted(red) and green == sorted(green, reverse=True)
    # Shape: apex at the contact, half-angle atan(mu), opening away from the object.
    points = cone.points
    assert points.shape == (3 * STYLE.cone_sides, 3)
    np.testing.assert_allclose(points[0::3], 0.0)
    rim = np.concatenate([points[1::3], points[2::3]])
    np.testing.assert_allclose(np.hypot(rim[:, 0], rim[:, 1]) / -rim[:, 2], mu)
    np.testing.assert_allclose(rim[:, 2], -STYLE.cone_length)
    R = rotation(cone.orientation)
    np.testing.assert_allclose(R[:, 2], (-1.0, 0.0, 0.0), atol=1e-12)  # z: inward normal
    np.testing.assert_allclose(cone.position, (0.035, 0.0, 0.09))


@pytest.mark.parametrize(
    'force, inside',
    [
        ((0.5, 0.3, 1.5), True),
        ((1.3, 0.0, 1.5), True),
        ((1.0, 1.0, 1.0), False),
        ((0.0, 0.0, -1.0), False),
    ],
)
def test_an_arrow_lies_in_its_cone_exactly_when_the_force_is_in_the_friction_cone(force, inside):
    builder = SceneBuilder(MODEL, STYLE, fingers=3, rgba=(1.0, 0.0, 0.0, 1.0))
    c = contact(3, (0.0, 0.035, 0.1), (0.0, -1.0, 0.0), force)
    markers = by_key(builder.grasp_markers((c,), None))
    tail = markers[('measured_forces', 2)].points[0]
    cone = markers[('friction_cones', 2)]
    local = rotation(cone.orientation).T @ (tail - cone.position)  # in the cone's frame
    in_drawn_cone = (
        local[2] < 0 and math.hypot(local[0], local[1]) <= -MODEL.object.friction * local[2]
    )
    assert in_drawn_cone == inside
    assert (scene.friction_use(force, MODEL.object.friction) <= 1.0) == inside


def test_friction_use_of_forces():
    assert scene.friction_use((0.0, 0.0, 0.0), 0.9) == 0.0
    assert scene.friction_use((0.3, 0.4, 1.0), 0.5) == pytest.approx(1.0)
    assert scene.friction_use((0.1, 0.0, -1.0), 0.9) == math.inf
    assert scene.friction_use_rgba(math.inf, 0.5) == (1.0, 0.0, 0.0, 0.5)


def test_a_contact_that_is_not_finite_or_unknown_is_not_drawn():
    builder = SceneBuilder(MODEL, STYLE, fingers=3, rgba=(1.0, 0.0, 0.0, 1.0))
    good = ball_contacts()
    bad = (
        contact(1, good[0].point, good[0].normal, (np.nan, 0.0, 1.0)),
        contact(2, good[1].point, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
        contact(7, good[2].point, good[2].normal, (0.0, 0.0, 1.0)),
    )
    markers = builder.grasp_markers(bad, np.zeros((3, 3)))
    assert len(markers) == 12 and all(m.action == scene.DELETE for m in markers)


def test_desired_force_vectors_of_each_contact_model():
    x = [1.0, 0.1, 0.2, 2.0, 0.3, 0.4, 3.0, 0.01]
    np.testing.assert_allclose(
        scene.contact_force_vectors([0, 1, 2], x), [[0, 0, 1.0], [0.1, 0.2, 2.0], [0.3, 0.4, 3.0]]
    )
    np.testing.assert_allclose(
        scene.contact_force_vectors([], [0, 0, 1.0, 0, 0, 2.0]), [[0, 0, 1.0], [0, 0, 2.0]]
    )
    with pytest.raises(InvalidInputError, match='contact forces for'):
        scene.contact_force_vectors([1, 1], x)
    with pytest.raises(InvalidInputError, match='unknown contact model'):
        scene.contact_force_vectors([5], [1.0])


def test_path_and_goal():
    builder = SceneBuilder(
        MODEL, SceneStyle(path_points=50), fingers=3, rgba=(0.85, 0.35, 0.2, 1.0)
    )
    positions = np.column_stack([np.zeros(1001), np.zeros(1001), np.linspace(0.09, 0.19, 1001)])
    half_turn = np.array([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)])  # 90° about z
    path = PathState(positions, positions[-1], half_turn)
    markers = by_key(builder.path_markers(path))
    line = markers[('path', 0)]
    assert line.kind == scene.LINE_STRIP and len(line.points) <= 50
    np.testing.assert_allclose(line.points[[0, -1]], positions[[0, -1]])
    goal = markers[('goal', 0)]
    np.testing.assert_allclose(goal.position, positions[-1])
    np.testing.assert_allclose(goal.scale, np.full(3, 2 * MODEL.object.radius))
    assert goal.rgba[:3] == (0.85, 0.35, 0.2) and goal.rgba[3] < 1.0
    x_axis = markers[('goal', 1)].points
    np.testing.assert_allclose(
        (x_axis[1] - x_axis[0]) / np.linalg.norm(x_axis[1] - x_axis[0]),
        (0.0, 1.0, 0.0),
        atol=1e-12,
    )  # x turned onto y
    assert builder.path_markers(path) is builder.path_markers(path)  # made once per path


def test_status_text():
    text = scene.status_text(
        StatusState(3, 1.0, 2.5e-4, math.radians(0.5), 0.992, 'done'), 'model mismatch: ...'
    )
    assert text.splitlines() == [
        'SUCCEEDED  100 %',
        'error 0.25 mm  0.50 deg',
        'grasp quality 0.992',
        'done',
        'model mismatch: ...',
    ]
    assert scene.status_text(None) == 'no status'


def test_the_object_has_the_model_radius_and_the_scene_colour():
    builder = SceneBuilder(MODEL, STYLE, fingers=3)
    marker = builder.object_markers(np.array([0.0, 0.0, 0.1]), np.array([0.0, 0.0, 0.0, 1.0]))[0]
    np.testing.assert_allclose(marker.scale, np.full(3, 2 * MODEL.object.radius))
    model = mujoco.MjModel.from_xml_path(str(scene_path('scene')))
    np.testing.assert_allclose(marker.rgba, model.mat_rgba[model.material('ball').id])


def _part_distance(spec, point: np.ndarray) -> float:
    """Signed distance [m] of `point` (world) from the solid a CUBE, CYLINDER or equal-scaled
    SPHERE marker draws."""
    R = scene.matrix_from_quaternion(spec.orientation)
    p = R.T @ (point - spec.position)
    half = 0.5 * np.asarray(spec.scale)
    if spec.kind == scene.SPHERE:
        assert half[0] == half[1] == half[2]
        return float(np.linalg.norm(p) - half[0])
    if spec.kind == scene.CUBE:
        q = np.abs(p) - half
        return float(np.linalg.norm(np.maximum(q, 0.0)) + min(q.max(), 0.0))
    assert spec.kind == scene.CYLINDER
    q = np.array([np.hypot(p[0], p[1]) - half[0], abs(p[2]) - half[2]])
    return float(np.linalg.norm(np.maximum(q, 0.0)) + min(q.max(), 0.0))


@pytest.mark.parametrize('name', ['capsule', 'rounded_box'])
def test_an_object_of_several_parts_is_drawn_as_its_surface(name):
    model = MODEL.with_overrides({'object': SHAPE_GRASPS[name][0]})
    builder = SceneBuilder(model, STYLE, fingers=3)
    position = np.array([0.01, -0.02, 0.1])
    turn = math.radians(30.0) / 2  # 30° about (1, 1, 1)/√3
    quaternion = np.array([*(math.sin(turn) * np.ones(3) / math.sqrt(3)), math.cos(turn)])
    markers = builder.object_markers(position, quaternion)
    assert [m.id for m in markers] == list(range({'capsule': 3, 'rounded_box': 39}[name]))
    # The union of the parts is the model's surface: every surface point is on a part's
    # boundary (distance 0) and inside none of them.
    R = scene.matrix_from_quaternion(quaternion)
    surface = model.object.surface()
    directions = np.random.default_rng(3).normal(size=(300, 3))
    for d in directions:
        p = surface.closest_point(0.2 * d / np.linalg.norm(d)).point
        assert min(_part_distance(m, position + R @ p) for m in markers) == pytest.approx(
            0.0, abs=1e-9
        )
    deletes = builder.object_markers(None, None)
    assert [(m.id, m.action) for m in deletes] == [(m.id, scene.DELETE) for m in markers]
    # The goal: the same parts translucent (ids 0 and 4 on) and the axes (1-3).
    path = PathState(np.array([position, position]), position, quaternion)
    goal = {m.id: m for m in builder.path_markers(path) if m.ns == 'goal'}
    assert sorted(goal) == list(range(len(markers) + 3))
    assert [goal[i].kind for i in (1, 2, 3)] == [scene.ARROW] * 3
    parts = [goal[0]] + [goal[i] for i in range(4, len(markers) + 3)]
    for part, drawn in zip(parts, markers, strict=True):
        np.testing.assert_allclose(part.position, drawn.position)
        assert part.kind == drawn.kind and part.rgba[3] < drawn.rgba[3]
