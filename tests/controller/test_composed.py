"""The composed controller (tier 2, one process): the simulator and the four controller nodes on
one executor in lockstep, once as four nodes talking over DDS and once composed on an
intra-process bus. Both must send the simulator the same joint commands, sample for sample,
and publish the blocks' outputs to an outside subscriber alike."""

import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState

from cosam_controller.composed import NODE_CLASSES, composed_nodes
from cosam_msgs.msg import GraspForces
from cosam_ros import topics
from cosam_ros.conversions import nanoseconds
from cosam_sim.simulator_node import SimulatorNode
from rosutil import next_domain_id

pytestmark = pytest.mark.ros

SAMPLES = 60  # lockstep samples compared
HANG_GUARD = 120.0  # [s] wall, only against a hang


# Parameters for every node of the process (each takes those it declares).
CAMERA = [
    'vision_rate:=250.0',
    'vision_period:=0.004',
    'vision_latency:=0.004',
    'vision_filter_time_constant:=0.05',
    'object_pose_source:=camera',
    'commands_need_camera:=true',
]  # the camera pose alone: a frame every 2 samples, 2 late, filtered


def lockstep_run(composed: bool, parameters: list) -> tuple:
    """Joint commands {k: positions [rad]} and grasp forces {k: contact forces [N]} of the
    first SAMPLES, with `parameters` (`name:=value`) for all nodes."""
    args = ['--ros-args'] + [a for p in parameters for a in ('-p', p)]
    rclpy.init(args=args, domain_id=next_domain_id())
    nodes = []
    executor = SingleThreadedExecutor()
    try:
        nodes.append(SimulatorNode())
        nodes += composed_nodes() if composed else [cls() for cls in NODE_CLASSES]
        watcher = rclpy.create_node('watcher')
        nodes.append(watcher)
        period_ns = nodes[1].period_ns
        commands, forces = {}, {}
        watcher.create_subscription(
            JointState,
            topics.JOINT_COMMANDS,
            lambda m: commands.setdefault(
                nanoseconds(m.header.stamp) // period_ns, np.array(m.position)
            ),
            topics.INPUT_QOS,
        )
        watcher.create_subscription(
            GraspForces,
            topics.GRASP_FORCES,
            lambda m: forces.setdefault(m.sample, np.array(m.contact_forces)),
            topics.INPUT_QOS,
        )
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + HANG_GUARD
        while len(commands) < SAMPLES and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        return commands, forces
    finally:
        executor.shutdown()
        for node in reversed(nodes):
            node.destroy_node()
        rclpy.try_shutdown()


@pytest.mark.parametrize('parameters', [[], CAMERA], ids=['defaults', 'slow_late_filtered_camera'])
def test_composed_and_separate_nodes_command_the_same_sample_for_sample(parameters):
    separate_commands, separate_forces = lockstep_run(False, parameters)
    composed_commands, composed_forces = lockstep_run(True, parameters)
    assert len(separate_commands) >= SAMPLES and len(composed_commands) >= SAMPLES
    common = sorted(set(separate_commands) & set(composed_commands))[:SAMPLES]
    assert len(common) == SAMPLES and common == list(range(common[0], common[0] + SAMPLES))
    for k in common:
        np.testing.assert_array_equal(composed_commands[k], separate_commands[k], err_msg=f'k={k}')
    # Not a vacuous comparison: the commands move (the servos track the squeeze).
    assert np.ptp(np.array([composed_commands[k] for k in common]), axis=0).max() > 1e-6
    # The blocks' outputs still reach an outside subscriber from the composed process.
    shared = sorted(set(separate_forces) & set(composed_forces))
    assert len(shared) >= SAMPLES - 5
    for k in shared:
        np.testing.assert_array_equal(composed_forces[k], separate_forces[k], err_msg=f'k={k}')
