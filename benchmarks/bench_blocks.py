"""The controller's per-sample computation in-process: the four blocks following a §5 lift.

The four blocks of cosam_controller.blocks (and the measured grasp they share) run against the
simulated hand (cosam_sim.simulation.HandSimulation, no ROS) in a closed loop that follows the
paper's §5 task: a screw lift of the ball by 100 mm in 10 s with free contacts (the contact
motion generator climbs the contact triangle's area, the contacts roll). Each sample does what
the composed controller process does for it, in dataflow order: the measured grasp from joint
states, camera pose and tactile contacts, the object motion generator (eq. (12)), the contact
motion generator (eq. (13)), the grasp force optimiser (Problem 2, the planned wrench carried
into the measured object frame as grasp_force_optimizer does) and compliant motion control with
the IK (eq. (9), (14), (15)); then two physics steps (T0 = 2 ms). Only the blocks are timed.

Prints the median and p90 compute time per sample (CPU time of this thread, which other
processes on a loaded machine do not inflate; --wall: wall-clock time) of each block and of the
whole sample, and how the lift went (the object's height error, the grasp quality). --profile
runs cProfile over the blocks alone (not the simulator) and prints its top entries. --record /
--compare save and compare the commanded joint targets of every sample (a check that a change
kept the numbers).

--nodes runs the same loop through the four controller nodes composed in one process
(cosam_controller.composed, its intra-process bus) instead of the bare blocks: the simulated
hand's joint states, tactile contacts and camera frame of each sample are made as the
simulator node makes them, serialised, and handed to the process's subscriptions as rclpy's
take does (deserialised, or as bytes to a raw subscription), and the joint command the
process publishes goes back to the hand. It times all the composed process does for a sample
except waiting for and taking the messages:
the conversions, the sample synchroniser, the bus, the blocks, the output messages and the two
DDS publishes (joint command and status; nothing subscribes).

Run: source /tmp/devenv.sh && python benchmarks/bench_blocks.py [--samples 3000] [--nodes]
     [--profile] [--sort tottime] [--top 30] [--record FILE.npy] [--compare FILE.npy]
"""

import argparse
import cProfile
import os
import pathlib
import pstats
import sys
import time

import numpy as np

from cosam_core.contact_motion import contact_quality

# The closed loop of the blocks is the tests' (tests/block_loop.py).
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'tests'))

from block_loop import T0, BlockLoop, pose_of  # noqa: E402

BLOCKS = (
    'measured grasp',
    'object motion generator',
    'contact motion generator',
    'grasp force optimiser',
    'compliant motion control + IK',
)


class NodeLoop:
    """The four controller nodes composed in one process on the §5 lift, fed the simulated
    hand's messages directly (see the module docstring); after rclpy.init."""

    def __init__(self, contacts_free: bool = True, hold: bool = False):
        from cosam_controller.composed import composed_nodes  # noqa: PLC0415 (rclpy only here)

        self.blocks = BlockLoop(contacts_free, hold=hold)
        self.sim, self.hand, self.path = self.blocks.sim, self.blocks.hand, self.blocks.path
        self.nodes = composed_nodes()
        self.bus = self.nodes[0].bus
        self.period_ns = self.nodes[0].period_ns
        for node in self.nodes:
            node.path = self.path
            node.on_new_path(self.path)
        self.commands = []
        control = self.nodes[-1]
        publish = control.command_publisher.publish

        def capture(msg):
            self.commands.append(msg)
            publish(msg)

        control.command_publisher.publish = capture
        self.k = 0
        self.last_grasp = None
        for node in self.nodes:  # whichever node computes the shared grasp, keep it
            node.measured_grasp = self._keeping(node.measured_grasp)

    def _keeping(self, measured_grasp):
        def keep(inputs):
            self.last_grasp = measured_grasp(inputs)
            return self.last_grasp

        return keep

    def messages(self) -> list:
        """[(topic, message type, serialised message)] of sample k, as the simulator sends
        them (joint states, contacts, camera frame)."""
        from rclpy.serialization import serialize_message  # noqa: PLC0415
        from sensor_msgs.msg import JointState  # noqa: PLC0415

        from cosam_msgs.msg import ContactArray  # noqa: PLC0415
        from cosam_ros import topics  # noqa: PLC0415
        from cosam_ros.conversions import (  # noqa: PLC0415
            contact_message,
            pose_stamped,
            time_from_sample,
        )

        stamp = time_from_sample(self.k, self.period_ns)
        q, v, tau = self.sim.joint_state()
        joint_state = JointState(
            name=self.sim.joint_names,
            position=q.tolist(),
            velocity=v.tolist(),
            effort=tau.tolist(),
        )
        joint_state.header.stamp = stamp
        joint_state.header.frame_id = topics.WORLD_FRAME
        contacts = ContactArray(
            sample=self.k, contacts=[contact_message(c) for c in self.sim.contacts()]
        )
        contacts.header.stamp = stamp
        contacts.header.frame_id = topics.WORLD_FRAME
        pose = pose_stamped(pose_of(self.sim), stamp, topics.WORLD_FRAME)
        return [
            (topics.JOINT_STATES, JointState, serialize_message(joint_state)),
            (topics.CONTACTS, ContactArray, serialize_message(contacts)),
            (topics.OBJECT_POSE, type(pose), serialize_message(pose)),
        ]

    def step(self, profile=None, clock=time.thread_time) -> tuple:
        from rclpy.serialization import deserialize_message  # noqa: PLC0415
        from sensor_msgs.msg import JointState  # noqa: PLC0415

        messages = self.messages()
        if profile is not None:
            profile.enable()
        start = clock()
        for topic, msg_type, data in messages:
            # What rclpy's take hands the process's one subscription of the topic: the bytes
            # (raw subscription) or the message deserialised.
            subscription = self.bus._subscriptions[topic]
            subscription.callback(
                data if subscription.raw else deserialize_message(data, msg_type)
            )
        elapsed = clock() - start
        if profile is not None:
            profile.disable()
        command = self.commands[-1] if self.commands else None
        if isinstance(command, bytes):  # written as CDR bytes
            command = deserialize_message(command, JointState)
        if (
            command is None
            or (command.header.stamp.sec * 1_000_000_000 + command.header.stamp.nanosec)
            != self.k * self.period_ns
        ):
            raise RuntimeError(f'the composed nodes sent no command for sample {self.k}')
        target = np.array(command.position)
        self.sim.set_joint_targets(target)
        self.sim.step(int(round(T0 / self.sim.config.timestep)))
        self.k += 1
        return target, (elapsed, 0.0, 0.0, 0.0, 0.0)

    def close(self) -> None:
        for node in reversed(self.nodes):
            node.destroy_node()


def run(
    samples: int,
    profile=None,
    contacts_free: bool = True,
    clock=time.thread_time,
    nodes: bool = False,
    hold: bool = False,
) -> tuple:
    """(times (samples, 5) [s], targets (samples, 12) [rad], loop) over `samples` samples;
    clock: time.thread_time (CPU time of this thread, default) or time.perf_counter (wall);
    nodes: through the composed controller nodes (`NodeLoop`, times in the first column);
    hold: a one-configuration path holding the object (no lift)."""
    if nodes:
        return _run_nodes(samples, profile, contacts_free, clock, hold)
    loop = BlockLoop(contacts_free, hold=hold)
    start_height = loop.path.poses[0].translation[2]
    times = np.zeros((samples, len(BLOCKS)))
    targets = np.zeros((samples, loop.hand.nq))
    for k in range(samples):
        targets[k], times[k] = loop.step(profile, clock)
    return _finish(loop, start_height, times, targets)


def _run_nodes(samples: int, profile, contacts_free: bool, clock, hold: bool) -> tuple:
    import rclpy  # noqa: PLC0415 (ROS only for --nodes)

    # A domain of its own, on this machine only: the nodes publish on DDS (no one listens).
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    rclpy.init(domain_id=91 + os.getpid() % 9)
    try:
        loop = NodeLoop(contacts_free, hold)
        try:
            start_height = loop.path.poses[0].translation[2]
            times = np.zeros((samples, len(BLOCKS)))
            targets = np.zeros((samples, loop.hand.nq))
            for k in range(samples):
                targets[k], times[k] = loop.step(profile, clock)
            return _finish(loop, start_height, times, targets)
        finally:
            loop.close()
    finally:
        rclpy.try_shutdown()


def _finish(loop, start_height: float, times: np.ndarray, targets: np.ndarray) -> tuple:
    loop.height_error = (
        pose_of(loop.sim).translation[2]
        - start_height
        - (loop.path.poses[loop.path.index(loop.k)].translation[2] - start_height)
    )
    return times, targets, loop


def reference_operation(clock=time.thread_time, count: int = 20000) -> float:
    """CPU time of one small numpy operation (a 3-vector sum) [s]: the unit the blocks'
    Python-level work is made of, to compare runs on a machine whose speed varies."""
    x = np.ones(3)
    start = clock()
    for _ in range(count):
        x + x  # noqa: B018
    return (clock() - start) / count


def table(times: np.ndarray, nodes: bool = False) -> str:
    if nodes:
        total = times[:, 0]
        return (
            '| composed controller nodes, in-process (per sample) | median | p90 |\n'
            '| --- | --- | --- |\n'
            f'| **all that the process does for a sample but take and wait** | '
            f'**{1e3 * np.median(total):.3f} ms** | {1e3 * np.percentile(total, 90):.3f} ms |'
        )
    rows = ['| block (in-process, per sample) | median | p90 |', '| --- | --- | --- |']
    for name, column in zip(BLOCKS, times.T, strict=True):
        rows.append(
            f'| {name} | {1e3 * np.median(column):.3f} ms | '
            f'{1e3 * np.percentile(column, 90):.3f} ms |'
        )
    total = times.sum(axis=1)
    rows.append(
        f'| **all (one sample)** | **{1e3 * np.median(total):.3f} ms** | '
        f'{1e3 * np.percentile(total, 90):.3f} ms |'
    )
    return '\n'.join(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument(
        '--samples',
        type=int,
        default=3000,
        help='control samples of the lift run (T0 = 2 ms; 5000: all of it)',
    )
    parser.add_argument(
        '--fixed-contacts',
        action='store_true',
        help='a path that fixes the contacts (default: free, as in §5)',
    )
    parser.add_argument(
        '--hold',
        action='store_true',
        help='no lift: hold the object where '
        "it is (what the nodes do without a path; the graph benchmark's case)",
    )
    parser.add_argument(
        '--nodes',
        action='store_true',
        help='through the four controller '
        'nodes composed in one process (cosam_controller.composed)',
    )
    parser.add_argument(
        '--wall',
        action='store_true',
        help='time wall-clock intervals '
        '(default: the CPU time of this thread, which other processes on a '
        'loaded machine do not inflate)',
    )
    parser.add_argument('--profile', action='store_true', help='cProfile the blocks')
    parser.add_argument('--sort', default='tottime', help='pstats sort key (--profile)')
    parser.add_argument('--top', type=int, default=35, help='pstats entries printed')
    parser.add_argument('--record', help='save the commanded joint targets (.npy)')
    parser.add_argument(
        '--compare', help='compare the commanded joint targets with a saved run (.npy)'
    )
    args = parser.parse_args()
    profile = cProfile.Profile() if args.profile else None
    times, targets, loop = run(
        args.samples,
        profile,
        not args.fixed_contacts,
        time.perf_counter if args.wall else time.thread_time,
        args.nodes,
        args.hold,
    )
    print(table(times, args.nodes))
    grasp = loop.last_grasp
    obj = (loop.blocks if args.nodes else loop).model.object
    quality = contact_quality(
        obj.surface(), grasp.contacts.object_patches, grasp.eta[:, 0:2], obj.bounding_radius
    )
    task = 'holding' if args.hold else f'{"fixed" if args.fixed_contacts else "free"} contacts'
    print(
        f'\n{args.samples} samples ({task}), '
        f'{"wall" if args.wall else "thread CPU"} time; '
        f'object height error at the end {1e3 * loop.height_error:+.3f} mm; '
        f'grasp quality {quality:.4f}; load average {os.getloadavg()[0]:.2f}, '
        f'{os.cpu_count()} cores; a small numpy operation takes '
        f'{1e6 * reference_operation():.2f} µs'
    )
    if args.record:
        np.save(args.record, targets)
    if args.compare:
        reference = np.load(args.compare)
        n = min(len(reference), len(targets))
        deviation = np.abs(reference[:n] - targets[:n])
        print(
            f'joint targets against {args.compare}: largest difference '
            f'{deviation.max():.3e} rad (first 100 samples {deviation[:100].max():.3e})'
        )
    if profile is not None:
        print()
        stats = pstats.Stats(profile)
        stats.sort_stats(args.sort).print_stats(args.top)
        calls = sum(s[1] for s in stats.stats.values())
        print(f'{calls / args.samples:.0f} function calls a sample')
    return 0


if __name__ == '__main__':
    sys.exit(main())
