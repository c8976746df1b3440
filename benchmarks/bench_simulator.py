"""Benchmark of the simulator: physics, physics with sensors, the node on ROS; prints figures.

1. physics: mj_step of the hand-and-ball scene holding the §5 grasp [steps/s];
2. physics + sensors: one control period (T0 = 2 ms = 2 steps) plus what the node reads each
   sample (joint states, tactile contacts noisy and ground truth, vision pose) [samples/s];
3. the node's sample path in-process: a SimulatorNode in this process (the shipped
   simulator.yaml) with every per-sample topic subscribed by a second node (so the ground
   truth is made too), driven by calling its command callback with the serialised command of
   the current sample (what the executor calls after taking it): command handling, the two
   physics steps, the sensors and the six messages [ms CPU a sample, thread_time, the least
   of 5 blocks; the physics alone beside it];
4. the node in real time (clock_mode realtime, T0 = 2 ms): simulated seconds per wall second
   over `--seconds`, counted from /clock by a subscriber in this process (real-time factor);
5. the node in lockstep answered by this process (hold commands): samples per wall second,
   and the simulator process's CPU a sample (utime + stime of /proc over the answered span:
   executor, DDS threads and all).

Run (it starts nodes; nothing else should be running; the tests' lock if they may):
  source scripts/env.sh && flock /tmp/cosam-graph.lock python benchmarks/bench_simulator.py \
      [--seconds S]
"""

import argparse
import os
import subprocess
import sys
import time

from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from cosam_msgs.msg import ContactArray
from cosam_ros import topics
from cosam_ros.conversions import nanoseconds, time_from_sample
from cosam_sim.simulation import HandSimulation, SimulationConfig

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(REPO, 'ros_ws', 'src', 'cosam_sim', 'config', 'simulator.yaml')


def physics_rate(steps: int) -> float:
    sim = HandSimulation(SimulationConfig())
    sim.reset_grasp()
    start = time.perf_counter()
    sim.step(steps)
    return steps / (time.perf_counter() - start)


def sensor_sample_rate(samples: int) -> float:
    sim = HandSimulation(SimulationConfig(vision_position_noise=1e-3, tactile_force_noise=0.05))
    sim.reset_grasp()
    start = time.perf_counter()
    for _ in range(samples):
        sim.step(2)
        sim.joint_state()
        sim.contact_arrays()  # tactile (noisy) and ground truth, one geometry pass
        sim.object_pose(noisy=True)
        sim.object_pose(noisy=False)
    return samples / (time.perf_counter() - start)


def node_sample_cpu(samples: int, domain: int, blocks: int = 5) -> tuple:
    """(CPU [ms] a sample of the node's sample path, of its physics alone): the least of
    `blocks` blocks of samples (the shared machine's other work only adds)."""
    from cosam_sim.simulator_node import SimulatorNode  # (after rclpy.init: it declares)

    context = Context()
    args = ['--ros-args', '--params-file', CONFIG, '-p', 'lockstep_timeout:=0.0']
    rclpy.init(args=args, context=context, domain_id=domain)
    node = peer = None
    try:
        node = SimulatorNode(context=context)
        peer = rclpy.create_node('bench_simulator_peer', context=context)
        for msg_type, topic in (
            (Clock, topics.CLOCK),
            (JointState, topics.JOINT_STATES),
            (ContactArray, topics.CONTACTS),
            (PoseStamped, topics.OBJECT_POSE),
            (PoseStamped, topics.GROUND_TRUTH_OBJECT_POSE),
            (ContactArray, topics.GROUND_TRUTH_CONTACTS),
        ):
            peer.create_subscription(msg_type, topic, lambda msg: None, topics.SENSOR_QOS)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and node.unsubscribed_ground_truth():
            time.sleep(0.05)
        command = JointState(name=list(node.sim.joint_names), position=list(node.sim.targets))

        def commands(count: int) -> list:
            """The serialised commands of the next `count` samples (as the executor takes
            them from a raw subscription)."""
            serialised = []
            for k in range(node.sample, node.sample + count):
                command.header.stamp = time_from_sample(k, node.period_ns)
                serialised.append(serialize_message(command))
            return serialised

        for data in commands(200):  # warm-up
            node._on_command_data(data)
        per_block = max(1, samples // blocks)
        path, physics = [], []
        for _ in range(blocks):
            block = commands(per_block)
            start = time.thread_time()
            for data in block:
                node._on_command_data(data)
            path.append((time.thread_time() - start) / per_block)
            start = time.thread_time()
            for _ in range(per_block):
                node.sim.step(node.physics_steps)
            physics.append((time.thread_time() - start) / per_block)
        return 1e3 * min(path), 1e3 * min(physics)
    finally:
        for n in (node, peer):
            if n is not None:
                n.destroy_node()
        rclpy.shutdown(context=context)


def process_cpu(pid: int) -> float:
    """utime + stime of a process [s] (/proc/<pid>/stat)."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rpartition(')')[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def start_node(mode: str, domain: int) -> subprocess.Popen:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    return subprocess.Popen(
        [
            sys.executable,
            '-m',
            'cosam_sim.simulator_node',
            '--ros-args',
            '--params-file',
            CONFIG,
            '-p',
            f'clock_mode:={mode}',
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )


def node_rates(seconds: float, domain: int) -> tuple:
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node('bench_simulator', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    results = []
    try:
        # Real time: how much simulated time passes per wall second.
        clocks = []
        node.create_subscription(
            Clock,
            topics.CLOCK,
            lambda m: clocks.append((time.perf_counter(), nanoseconds(m.clock))),
            100,
        )
        proc = start_node('realtime', domain)
        try:
            deadline = time.perf_counter() + seconds + 30.0
            while time.perf_counter() < deadline and (
                not clocks or clocks[-1][0] - clocks[0][0] < seconds
            ):
                executor.spin_once(timeout_sec=0.05)
        finally:
            proc.terminate()
            proc.wait()
        wall = clocks[-1][0] - clocks[0][0]
        results.append((clocks[-1][1] - clocks[0][1]) * 1e-9 / wall if wall > 0 else 0.0)
        # Lockstep: answer every sample with a hold command.
        answered = []
        pub = node.create_publisher(JointState, topics.JOINT_COMMANDS, topics.COMMAND_QOS)
        command = {}

        def on_state(msg):
            if not command:
                command['names'] = list(msg.name)
                command['targets'] = list(msg.position)
            answered.append(time.perf_counter())
            if len(answered) == 1:
                cpu.append(process_cpu(proc.pid))
            reply = JointState(name=command['names'], position=command['targets'])
            reply.header.stamp = msg.header.stamp
            pub.publish(reply)

        cpu = []
        node.create_subscription(JointState, topics.JOINT_STATES, on_state, 100)
        proc = start_node('lockstep', domain)
        try:
            deadline = time.perf_counter() + seconds + 30.0
            while time.perf_counter() < deadline and (
                len(answered) < 2 or answered[-1] - answered[0] < seconds
            ):
                executor.spin_once(timeout_sec=0.05)
            if cpu:
                cpu.append(process_cpu(proc.pid))
        finally:
            proc.terminate()
            proc.wait()
        span = answered[-1] - answered[0] if len(answered) > 1 else float('inf')
        results.append((len(answered) - 1) / span)
        results.append(1e3 * (cpu[-1] - cpu[0]) / (len(answered) - 1) if len(cpu) > 1 else 0.0)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    return tuple(results)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='wall time per node run')
    parser.add_argument('--domain-id', type=int, default=77)
    args = parser.parse_args()
    steps = physics_rate(20000)
    samples = sensor_sample_rate(2000)
    node_cpu, node_physics = node_sample_cpu(5000, args.domain_id + 1)
    realtime_factor, lockstep_rate, lockstep_cpu = node_rates(args.seconds, args.domain_id)
    print('| simulator figure | value |')
    print('| --- | --- |')
    print(
        f'| physics alone (mj_step, dt = 1 ms) | {steps:,.0f} steps/s '
        f'({steps / 1000:.0f}× real time) |'
    )
    print(
        f'| physics + sensor readout per T0 = 2 ms sample | {samples:,.0f} samples/s '
        f'({samples * 0.002:.1f}× real time) |'
    )
    print(
        f'| node sample path in-process (command, physics, sensors, six messages) | '
        f'{node_cpu:.3f} ms CPU a sample, physics {node_physics:.3f} ms of it: '
        f'{node_cpu - node_physics:.3f} ms around MuJoCo |'
    )
    print(
        f'| node, realtime mode, publishing every sample | real-time factor '
        f'{realtime_factor:.2f} |'
    )
    print(
        f'| node, lockstep, answered by one peer | {lockstep_rate:,.0f} samples/s '
        f'({lockstep_rate * 0.002:.2f}× real time); simulator process '
        f'{lockstep_cpu:.2f} ms CPU a sample |'
    )
    print(
        f'(numpy {np.__version__}; {os.cpu_count()} cores; load average '
        f'{os.getloadavg()[0]:.2f} at the end)'
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
