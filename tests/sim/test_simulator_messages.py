"""The simulator node's messages are those rclpy would build from the simulation.

The node writes every per-sample message as CDR bytes (cosam_ros.conversions' writers) from the
simulation's contact arrays and reads the controller's commands straight from their bytes. This
test drives a node in this process with serialised commands and compares every message it
publishes, deserialised by rclpy, field for field (floats bit for bit) with the messages built
the plain way (rosidl messages from HandSimulation's joint state, TactileContact lists and
poses) by a second HandSimulation run alongside with the same configuration, seed and
commands, with the node's sensor faults mirrored: tactile noise, vision noise, lost camera
frames, lost commands and a tactile dropout.
"""

from dataclasses import replace

from geometry_msgs.msg import PoseStamped
import numpy as np
import pinocchio as pin
import pytest
import rclpy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from cosam_msgs.msg import ContactArray
from cosam_ros import topics
from cosam_ros.cdr_writers import ContactArrayWriter
from cosam_ros.conversions import pose_stamped, time_from_sample
from cosam_sim.simulation import HandSimulation, SimulationConfig
from graphutil import simulator_in_process
from rosutil import wait_for

pytestmark = pytest.mark.ros

SAMPLES = 200
SEED = 11
DROPOUT = (2, 40, 70)  # finger, first and last sample + 1
FAULTS = {
    'seed': SEED,
    'vision_position_noise': 1e-3,
    'vision_orientation_noise': 0.01,
    'tactile_force_noise': 0.05,
    'tactile_position_noise': 1e-4,
    'vision_loss': 0.2,
    'command_loss': 0.2,
    'tactile_dropout': [float(DROPOUT[0]), DROPOUT[1] * 0.002, (DROPOUT[2] - DROPOUT[1]) * 0.002],
    'lockstep_timeout': 0.0,
}


def _commands(targets: np.ndarray) -> list:
    """Joint targets [rad] of each sample: a motion that makes and breaks contacts."""
    return [targets + 2e-2 * np.sin(0.03 * k) for k in range(SAMPLES)]


def _node_messages() -> tuple:
    """({topic: [deserialised messages in publishing order]}, the node's writers' `exact`)
    of a SimulatorNode driven in this process through SAMPLES samples, every topic
    subscribed."""
    with simulator_in_process(**FAULTS) as node:
        peer = rclpy.create_node('message_test_peer', context=node.context)
        try:
            return _drive(node, peer)
        finally:
            peer.destroy_node()


def _drive(node, peer) -> tuple:
    """`_node_messages` of `node`, with `peer` on its context."""
    for msg_type, topic in (
        (PoseStamped, topics.GROUND_TRUTH_OBJECT_POSE),
        (ContactArray, topics.GROUND_TRUTH_CONTACTS),
    ):
        peer.create_subscription(msg_type, topic, lambda msg: None, topics.SENSOR_QOS)
    assert wait_for(lambda: not node.unsubscribed_ground_truth(), 10.0)
    published = {}
    for name in dir(node):
        if not name.endswith('_pub'):
            continue
        publisher = getattr(node, name)

        def record(msg, publish=publisher.publish, publisher=publisher):
            if isinstance(msg, bytes):
                msg = deserialize_message(msg, publisher.msg_type)
            published.setdefault(publisher.topic_name, []).append(msg)
            publish(msg)

        publisher.publish = record
    command = JointState(name=list(node.sim.joint_names))
    for k, targets in enumerate(_commands(node.sim.targets.copy())):
        assert node.sample == k
        command.header.stamp = time_from_sample(k, node.period_ns)
        command.position = targets.tolist()
        node._on_command_data(serialize_message(command))
    writers = {
        name: getattr(node, name).exact
        for name in ('_contacts_writer', '_joint_writer', '_pose_writer', '_command_reader')
    }
    return published, writers


def _reference_messages() -> dict:
    """The same run's messages built the plain way: {topic: [messages]}."""
    defaults = SimulationConfig()
    config = replace(
        defaults,
        seed=SEED,
        vision_position_noise=FAULTS['vision_position_noise'],
        vision_orientation_noise=FAULTS['vision_orientation_noise'],
        tactile_force_noise=FAULTS['tactile_force_noise'],
        tactile_position_noise=FAULTS['tactile_position_noise'],
    )
    sim = HandSimulation(config)
    sim.reset_grasp(object_patches=np.array([0, 0, 0]))  # (the node's defaults)
    loss_rng = np.random.default_rng([SEED, 1])  # the node's loss stream
    contacts = ContactArrayWriter(topics.WORLD_FRAME)
    world = topics.WORLD_FRAME
    messages = {}

    def add(topic, msg):
        messages.setdefault(topic, []).append(msg)

    commands = _commands(sim.targets.copy())
    for k in range(SAMPLES + 1):
        stamp = time_from_sample(k, 2_000_000)
        q, v, tau = sim.joint_state()
        joint_state = JointState(
            name=sim.joint_names, position=q.tolist(), velocity=v.tolist(), effort=tau.tolist()
        )
        joint_state.header.stamp = stamp
        joint_state.header.frame_id = world
        readings, truth = sim.contact_readings()
        if DROPOUT[1] <= k < DROPOUT[2]:
            lost = readings[DROPOUT[0] - 1]
            lost.in_contact, lost.force_contact, lost.friction_use = False, np.zeros(3), 0.0
        frame_lost = bool(loss_rng.random() < FAULTS['vision_loss'])
        pose = None if frame_lost else sim.object_pose(noisy=True)
        if k > 0:  # (sample 0 is published before the test records)
            add(topics.CLOCK, Clock(clock=stamp))
            add(topics.JOINT_STATES, joint_state)
            add(topics.CONTACTS, contacts.message(readings, k, stamp))
            if pose is not None:
                add(topics.OBJECT_POSE, pose_stamped(_se3(*pose), stamp, world))
            add(
                topics.GROUND_TRUTH_OBJECT_POSE,
                pose_stamped(_se3(*sim.object_pose(False)), stamp, world),
            )
            add(topics.GROUND_TRUTH_CONTACTS, contacts.message(truth, k, stamp))
        if k == SAMPLES:
            break
        if not loss_rng.random() < FAULTS['command_loss']:
            sim.set_joint_targets(commands[k])
        sim.step(2)
    return messages


def _se3(position: np.ndarray, quat_xyzw: np.ndarray) -> pin.SE3:
    x, y, z, w = quat_xyzw
    return pin.SE3(pin.Quaternion(w, x, y, z).toRotationMatrix(), position)


def test_published_messages_are_those_built_from_the_simulation() -> None:
    published, writers = _node_messages()
    assert all(writers.values()), writers  # every message was written (read) as bytes
    reference = _reference_messages()
    assert sorted(published) == sorted(reference)
    for topic, expected in reference.items():
        got = published[topic]
        assert len(got) == len(expected), topic
        for n, (a, b) in enumerate(zip(got, expected, strict=True)):
            assert a == b, f'{topic} message {n} differs:\n{a}\n{b}'
    # The faults happened: frames and commands lost, a finger dropped out, contacts broken.
    assert len(published[topics.OBJECT_POSE]) < SAMPLES
    contacts = published[topics.CONTACTS]
    assert not any(m.contacts[DROPOUT[0] - 1].in_contact for m in contacts[DROPOUT[1] : 60])
    assert any(
        not c.in_contact for m in published[topics.GROUND_TRUTH_CONTACTS] for c in m.contacts
    )
