"""The scene node alone, on a private rclpy context, fed by this test as the simulator and the
controller would feed it: a lone DELETEALL first, then, on its timer of simulated time, the
scene in frame world with stable ids: the changed markers, and the whole scene every
refresh_period."""

import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
import mujoco
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from cosam_core.grasp_map import contact_frame
from cosam_core.model import load_model
from cosam_description import scene_path
from cosam_msgs.msg import (
    Contact,
    ContactArray,
    GraspConfiguration,
    GraspForces,
    GraspPath,
    ManipulationStatus,
)
from cosam_ros import topics
from cosam_ros.conversions import point, vector3
from cosam_viz import scene
from cosam_viz.scene_node import SceneNode

pytestmark = pytest.mark.ros

MODEL = load_model()
RATE = 20.0  # [Hz] of simulated time
REFRESH_PERIOD = 0.2  # [s] of simulated time
FORCE_SCALE = 0.05  # [m/N]
CLOCK_STEP = 0.01  # [s] of simulated time per /clock message
SPIN_BUDGET = 400  # spin_once calls of 0.05 s at most before a test gives up
# Every array the scene publishes, also one published before this test's subscriber matched.
SCENE_SUBSCRIPTION_QOS = QoSProfile(
    depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)
MEASURED = np.array([0.3, -0.2, 1.5])  # [N] contact frame
DESIRED = np.array([0.0, 0.1, 1.2])  # [N] contact frame


class Feeder:
    """The test's node: publishes the node's inputs and /clock, keeps every scene array."""

    def __init__(self, context):
        self.node = Node('scene_feeder', context=context)
        self.arrays: list = []
        self.node.create_subscription(
            MarkerArray, topics.SCENE, self.arrays.append, SCENE_SUBSCRIPTION_QOS
        )
        self.clock = self.node.create_publisher(Clock, topics.CLOCK, topics.CLOCK_QOS)
        self.pubs = {
            topic: self.node.create_publisher(kind, topic, qos)
            for topic, kind, qos in (
                (topics.JOINT_STATES, JointState, topics.SENSOR_QOS),
                (topics.CONTACTS, ContactArray, topics.SENSOR_QOS),
                (topics.GROUND_TRUTH_OBJECT_POSE, PoseStamped, topics.SENSOR_QOS),
                (topics.GRASP_FORCES, GraspForces, topics.COMMAND_QOS),
                (topics.STATUS, ManipulationStatus, topics.SENSOR_QOS),
                (topics.PATH, GraspPath, topics.LATCHED_QOS),
            )
        }
        self.time = 0.0

    def tick(self) -> None:
        """/clock one CLOCK_STEP later."""
        self.time += CLOCK_STEP
        nanoseconds = int(round(self.time * 1e9))
        self.clock.publish(
            Clock(clock=Time(sec=nanoseconds // 10**9, nanosec=nanoseconds % 10**9))
        )


def spin_until(context, nodes, condition, step=None, budget: int = SPIN_BUDGET) -> bool:
    executor = SingleThreadedExecutor(context=context)
    for node in nodes:
        executor.add_node(node)
    try:
        for _ in range(budget):
            if condition():
                return True
            if step is not None:
                step()
            executor.spin_once(timeout_sec=0.05)
        return condition()
    finally:
        executor.shutdown()


def home_joints() -> JointState:
    model = mujoco.MjModel.from_xml_path(str(scene_path('scene')))
    names = [
        model.joint(j).name
        for j in range(model.njnt)
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
    ]
    return JointState(name=names, position=list(model.key('home').qpos[: len(names)]))


def contacts(centre: np.ndarray, touching=(True, True, False)) -> ContactArray:
    msg = ContactArray()
    msg.header.frame_id = topics.WORLD_FRAME
    for finger, longitude, on in zip(
        (1, 2, 3), np.deg2rad([170.0, -50.0, 20.0]), touching, strict=True
    ):
        outward = np.array([math.cos(longitude), math.sin(longitude), 0.0])
        msg.contacts.append(
            Contact(
                finger=finger,
                in_contact=on,
                point_world=point(centre + MODEL.object.radius * outward),
                normal_world=vector3(-outward),
                force_contact=vector3(MEASURED if on else np.zeros(3)),
            )
        )
    return msg


def pose(centre: np.ndarray) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = topics.WORLD_FRAME
    msg.pose.position = point(centre)
    msg.pose.orientation.w = 1.0
    return msg


def path(start: np.ndarray, lift: float, samples: int) -> GraspPath:
    msg = GraspPath(path_id=1, sample_period=0.002)
    msg.header.frame_id = topics.WORLD_FRAME
    for z in np.linspace(0.0, lift, samples):
        configuration = GraspConfiguration()
        configuration.object_pose.position = point(start + [0.0, 0.0, z])
        configuration.object_pose.orientation.w = 1.0
        msg.configurations.append(configuration)
    return msg


@pytest.fixture
def running(context):
    """(feeder, scene node) on the private context; destroyed at the end."""
    feeder = Feeder(context)
    node = SceneNode(
        context=context,
        parameter_overrides=[
            Parameter('use_sim_time', value=True),
            Parameter('rate', value=RATE),
            Parameter('force_scale', value=FORCE_SCALE),
            Parameter('refresh_period', value=REFRESH_PERIOD),
        ],
    )
    try:
        yield feeder, node
    finally:
        node.destroy_node()
        feeder.node.destroy_node()


def markers_by_key(array: MarkerArray) -> dict:
    return {(m.ns, m.id): m for m in array.markers}


def viewer(arrays: list) -> dict:
    """What a viewer shows after `arrays`: (ns, id) -> the marker last sent (DELETEALL clears)."""
    shown = {}
    for array in arrays:
        for marker in array.markers:
            if marker.action == Marker.DELETEALL:
                shown.clear()
            else:
                shown[(marker.ns, marker.id)] = marker
    return shown


def test_deleteall_first_then_the_scene_on_simulated_time(context, running):
    feeder, node = running
    nodes = [feeder.node, node]
    assert spin_until(context, nodes, lambda: feeder.arrays), 'no DELETEALL'
    first = feeder.arrays[0]
    assert [(m.action, m.ns, m.id) for m in first.markers] == [(Marker.DELETEALL, '', 0)]
    assert first.markers[0].header.frame_id == topics.WORLD_FRAME
    # Without /clock the timer of simulated time does not fire.
    spin_until(context, nodes, lambda: False, budget=10)
    assert len(feeder.arrays) == 1
    assert spin_until(
        context, nodes, lambda: feeder.node.count_subscribers(topics.OBJECT_POSE) == 1
    )
    centre = np.array([0.0, 0.0, 0.09])
    feeder.pubs[topics.PATH].publish(path(centre, 0.1, 501))
    forces = GraspForces(
        contact_models=[GraspForces.CONTACT_POINT_WITH_FRICTION] * 3,
        contact_forces=np.tile(DESIRED, 3).tolist(),
    )
    status = ManipulationStatus(
        state=ManipulationStatus.EXECUTING,
        progress=0.25,
        grasp_quality=0.9,
        reason='following path 1',
    )
    joints = home_joints()
    spin = joints.name.index('finger1_spin')

    def feed():
        joints.position[spin] += 0.01  # Finger One's tip turns: its markers move
        feeder.pubs[topics.JOINT_STATES].publish(joints)
        feeder.pubs[topics.CONTACTS].publish(contacts(centre))
        feeder.pubs[topics.GROUND_TRUTH_OBJECT_POSE].publish(pose(centre))
        feeder.pubs[topics.GRASP_FORCES].publish(forces)
        feeder.pubs[topics.STATUS].publish(status)
        feeder.tick()

    def shown(key):
        marker = viewer(feeder.arrays).get(key)
        return marker is not None and marker.action == Marker.ADD

    def complete():
        return (
            all(
                shown(k)
                for k in (
                    ('hand', 0),
                    ('object', 0),
                    ('path', 0),
                    ('measured_forces', 0),
                    ('desired_forces', 0),
                )
            )
            and 'EXECUTING' in viewer(feeder.arrays)[('status', 0)].text
            and feeder.time > 5 * REFRESH_PERIOD
        )

    assert spin_until(context, nodes, complete, step=feed), len(feeder.arrays)
    # The ground truth is heard: the camera's pose is not subscribed any more.
    assert spin_until(
        context, nodes, lambda: feeder.node.count_subscribers(topics.OBJECT_POSE) == 0
    )
    arrays = feeder.arrays[1:]
    assert all(m.action != Marker.DELETEALL for a in arrays for m in a.markers)
    # The whole scene: every stable id once, the same in every whole array; the others hold
    # some of those ids: what changed (the turning tip), not the palm nor the path (once
    # every input has been heard: the next to last whole scene on).
    keys = [(m.ns, m.id) for m in arrays[0].markers]
    assert len(keys) == len(set(keys))
    assert {ns for ns, _ in keys} == set(scene.NAMESPACES)
    whole_at = [i for i, a in enumerate(arrays) if [(m.ns, m.id) for m in a.markers] == keys]
    partial = [a for i, a in enumerate(arrays) if i > whole_at[-2] and i not in whole_at]
    assert len(whole_at) >= 3 and partial
    assert all({(m.ns, m.id) for m in a.markers} < set(keys) for a in partial)
    assert not any(
        ('hand', 0) in markers_by_key(a) or ('path', 0) in markers_by_key(a) for a in partial
    )
    assert all(any(k[0] == 'hand' for k in markers_by_key(a)) for a in partial)
    got = viewer(feeder.arrays)
    assert all(m.header.frame_id == topics.WORLD_FRAME for m in got.values())
    # The hand: one marker per visual geom, capsules three.
    model = mujoco.MjModel.from_xml_path(str(scene_path('scene')))
    visual = [g for g in range(model.ngeom) if model.geom_group[g] == scene.VISUAL_GROUP]
    capsules = sum(model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE for g in visual)
    assert sum(ns == 'hand' for ns, _ in keys) == len(visual) + 2 * capsules
    # The object at the pose, of the model's radius.
    ball = got[('object', 0)]
    assert ball.type == Marker.SPHERE
    np.testing.assert_allclose(
        [ball.pose.position.x, ball.pose.position.y, ball.pose.position.z], centre
    )
    assert ball.scale.x == pytest.approx(2 * MODEL.object.radius)
    # Forces: arrows of length force_scale |f| ending at the contact point; Finger Three is
    # out of contact, so its contact markers are deleted.
    sent = contacts(centre)
    for i, c in enumerate(sent.contacts[:2]):
        p = np.array([c.point_world.x, c.point_world.y, c.point_world.z])
        n = np.array([c.normal_world.x, c.normal_world.y, c.normal_world.z])
        R = contact_frame(p, n)[1]
        for ns, force in (('measured_forces', MEASURED), ('desired_forces', DESIRED)):
            arrow = got[(ns, i)]
            assert arrow.type == Marker.ARROW and len(arrow.points) == 2
            tail, head = (np.array([q.x, q.y, q.z]) for q in arrow.points)
            np.testing.assert_allclose(head, p, atol=1e-9)
            np.testing.assert_allclose(head - tail, FORCE_SCALE * (R @ force), atol=1e-9)
        cone = got[('friction_cones', i)]
        assert cone.type == Marker.TRIANGLE_LIST and len(cone.points) % 3 == 0
        use = math.hypot(*MEASURED[:2]) / (MODEL.object.friction * MEASURED[2])
        assert (cone.color.r, cone.color.g) == pytest.approx((use, 1.0 - use))
    for ns in ('contact_points', 'measured_forces', 'desired_forces', 'friction_cones'):
        assert got[(ns, 2)].action == Marker.DELETE
    # The path as a line strip, the goal at its last pose.
    line = got[('path', 0)]
    assert line.type == Marker.LINE_STRIP and 2 <= len(line.points) <= 200
    assert line.points[-1].z == pytest.approx(0.19)
    assert got[('goal', 0)].pose.position.z == pytest.approx(0.19)
    text = got[('status', 0)].text
    assert text.splitlines()[:2] == ['EXECUTING  25 %', 'error 0.00 mm  0.00 deg']
    assert 'following path 1' in text


def test_bad_inputs_are_not_drawn_and_do_not_stop_the_node(context, running):
    feeder, node = running
    nodes = [feeder.node, node]
    bad_joints = home_joints()
    bad_joints.name[0] = 'wrist'
    bad_pose = pose(np.array([0.0, 0.0, 0.09]))
    bad_pose.pose.orientation.w = 0.0  # a zero quaternion
    bad_forces = GraspForces(contact_models=[1, 1], contact_forces=[0.0] * 9)

    def feed():
        feeder.pubs[topics.JOINT_STATES].publish(bad_joints)
        feeder.pubs[topics.GROUND_TRUTH_OBJECT_POSE].publish(bad_pose)
        feeder.pubs[topics.CONTACTS].publish(contacts(np.array([0.0, 0.0, 0.09])))
        feeder.pubs[topics.GRASP_FORCES].publish(bad_forces)
        feeder.tick()

    def scene_with_contacts():
        marker = viewer(feeder.arrays).get(('measured_forces', 0))
        return marker is not None and marker.action == Marker.ADD

    assert spin_until(context, nodes, scene_with_contacts, step=feed)
    got = viewer(feeder.arrays)
    assert got[('hand', 0)].action == Marker.DELETE
    assert got[('object', 0)].action == Marker.DELETE
    assert got[('desired_forces', 0)].action == Marker.DELETE
    assert 'no status' in got[('status', 0)].text


def test_the_marker_numbers_are_the_messages():
    for name in (
        'ARROW',
        'CUBE',
        'SPHERE',
        'CYLINDER',
        'LINE_STRIP',
        'TEXT_VIEW_FACING',
        'TRIANGLE_LIST',
        'ADD',
        'DELETE',
        'DELETEALL',
    ):
        assert getattr(scene, name) == getattr(Marker, name), name
    assert [getattr(ManipulationStatus, n) for n in scene.STATE_NAMES] == list(
        range(len(scene.STATE_NAMES))
    )
    assert {
        GraspForces.CONTACT_FRICTIONLESS: 'FRICTIONLESS',
        GraspForces.CONTACT_POINT_WITH_FRICTION: 'PCWF',
        GraspForces.CONTACT_SOFT_FINGER: 'SOFT_FINGER',
    } == {code: model.name for code, model in scene.CONTACT_MODEL_CODES.items()}
