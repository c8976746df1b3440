"""The planner's CPU while it waits and while a path runs, without a graph.

Starts the planner node as a process on an isolated domain; this process plays the simulator
and the controller: /clock, /hand/joint_states, /hand/contacts, /object/pose and
/object/pose_estimate at `--rate` (500 Hz: T0 = 2 ms in real time), the hand holding the ball
still (the §5 grasp), and /cosam/status of the running path at the same rate; each sample
advances simulated time by `--sim-step` (0.5 ms: a quarter of real time, as a lockstep run).
Phases: `idle` (`--seconds`, no goal), `plan` (the §5 goal, 100 mm up: from sending it to its
path), `running` (`--seconds` of that path being followed: EXECUTING statuses). For each it
prints the planner's CPU (from /proc/<pid>/stat, all threads) in % of a core and by thread
name (/proc/<pid>/task/*/comm: `main` runs the executor's waits, `python` the executor's
worker threads, which run the goal, its plan included; dds.* Fast DDS's reception), and the
rate this process reached.

Run: `source scripts/env.sh && python benchmarks/bench_planner_idle.py` (about a minute; one
node process, no graph lock needed).
"""

import argparse
import collections
import os
from pathlib import Path
import sys
import time
from typing import Optional

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
import numpy as np
from rclpy.action import ActionClient
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

REPO = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(REPO / 'tests'), str(REPO / 'scripts')]  # rosutil uses cosam_cli

from cosam_core.inverse_kinematics import grasp_configuration  # noqa: E402
from cosam_msgs.action import Manipulate  # noqa: E402
from cosam_msgs.msg import Contact, ContactArray, GraspPath, ManipulationStatus  # noqa: E402
from cosam_ros import topics  # noqa: E402
from cosam_ros.conversions import pose_from_se3  # noqa: E402
from graphutil import node_command, running_nodes  # noqa: E402
import models  # noqa: E402

PARAMS = REPO / 'ros_ws' / 'src' / 'cosam_planner' / 'config' / 'planner.yaml'
CLOCK_TICKS = os.sysconf('SC_CLK_TCK')
RADIUS = 0.035


def thread_ticks(pid: int) -> dict:
    """{thread name: utime + stime [ticks]} of the threads of `pid` (names summed; the main
    thread as 'main')."""
    ticks = collections.Counter()
    for task in Path(f'/proc/{pid}/task').iterdir():
        try:
            name = (task / 'comm').read_text().strip()
            fields = (task / 'stat').read_text().rsplit(')', 1)[1].split()
        except (FileNotFoundError, ProcessLookupError):
            continue
        if task.name == str(pid):
            name = 'main'
        elif name.startswith('dds.'):
            name = name.rsplit('.', 1)[0] if name[-1].isdigit() else name
        ticks[name] += int(fields[11]) + int(fields[12])
    return ticks


class World:
    """The sensors of a hand holding the ball still and the controller's statuses, stamped as
    consecutive samples of T0 = 1 / rate."""

    def __init__(self, node, sim_step: float):
        hand = models.hand()
        self.node = node
        self.period_ns = round(1e9 * sim_step)
        self.k = 0
        pose = models.ball_pose(models.SECTION5_BALL_START)
        q = grasp_configuration(hand, pose, RADIUS, models.SECTION5_FINAL_ETA)
        self.joints = JointState(
            name=list(hand.joint_names),
            position=q.tolist(),
            velocity=[0.0] * len(q),
            effort=[0.0] * len(q),
        )
        self.contacts = ContactArray(
            contacts=[Contact(finger=i, in_contact=True) for i in (1, 2, 3)]
        )
        self.camera = PoseStamped(pose=pose_from_se3(pose))
        self.estimate = PoseWithCovarianceStamped()
        self.estimate.pose.pose = pose_from_se3(pose)
        self.estimate.pose.covariance = (1e-8 * np.eye(6)).ravel()
        self.status = ManipulationStatus(state=ManipulationStatus.EXECUTING, reason='following')
        self.path_id = 0
        make = node.create_publisher
        self.publishers = [
            (make(JointState, topics.JOINT_STATES, topics.SENSOR_QOS), self.joints),
            (make(ContactArray, topics.CONTACTS, topics.SENSOR_QOS), self.contacts),
            (make(PoseStamped, topics.OBJECT_POSE, topics.SENSOR_QOS), self.camera),
            (
                make(PoseWithCovarianceStamped, topics.OBJECT_POSE_ESTIMATE, topics.SENSOR_QOS),
                self.estimate,
            ),
        ]
        self.clock_pub = make(Clock, topics.CLOCK, topics.CLOCK_QOS)
        self.status_pub = make(ManipulationStatus, topics.STATUS, topics.SENSOR_QOS)
        self.paths = []
        node.create_subscription(GraspPath, topics.PATH, self.paths.append, topics.LATCHED_QOS)

    def publish(self) -> None:
        """One sample: the clock, the sensors, and the status of the path (if one runs)."""
        self.k += 1
        ns = 10**9 + self.k * self.period_ns
        stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        self.clock_pub.publish(Clock(clock=stamp))
        for publisher, msg in self.publishers:
            msg.header.stamp, msg.header.frame_id = stamp, 'world'
            publisher.publish(msg)
        status = self.status
        status.header.stamp, status.header.frame_id = stamp, 'world'
        status.path_id, status.sample = self.path_id, self.k
        status.state = ManipulationStatus.EXECUTING if self.path_id else ManipulationStatus.IDLE
        status.progress = 0.0
        self.status_pub.publish(status)


def run_phase(ctx, world: World, pid: int, seconds: float, rate: float) -> tuple:
    """Publish at `rate` for `seconds`; returns (ticks by thread, wall [s], samples)."""
    before, k0, t0 = thread_ticks(pid), world.k, time.monotonic()
    period = 1.0 / rate
    deadline = t0
    while time.monotonic() - t0 < seconds:
        deadline += period
        world.publish()
        ctx.executor.spin_once(timeout_sec=0.0)
        lag = deadline - time.monotonic()
        if lag > 0:
            time.sleep(lag)
        elif lag < -0.1:
            deadline = time.monotonic()  # fallen behind: do not burst
    wall = time.monotonic() - t0
    after = thread_ticks(pid)
    return {name: after[name] - before.get(name, 0) for name in after}, wall, world.k - k0


def spin_publishing(ctx, world: World, done, timeout: float) -> bool:
    """Publish samples (at most 500 Hz) until `done()` or `timeout` [s, wall]."""
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        world.publish()
        ctx.executor.spin_once(timeout_sec=0.002)
    return bool(done())


def report(phase: str, ticks: dict, wall: float, samples: Optional[int] = None) -> None:
    """Print the planner's CPU in a phase: all, per sample (if `samples`), by thread."""
    total = sum(ticks.values()) / CLOCK_TICKS
    parts = ', '.join(
        f'{name} {100 * t / CLOCK_TICKS / wall:.1f} %'
        for name, t in sorted(ticks.items(), key=lambda item: -item[1])
        if t
    )
    rate = (
        f', {1000 * total / samples:.3f} ms a sample; {samples / wall:.0f} samples/s published'
        if samples
        else ''
    )
    print(
        f'{phase}: planner {100 * total / wall:.1f} % of a core ({total:.2f} s CPU in '
        f'{wall:.1f} s{rate}; by thread: {parts})',
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rate', type=float, default=500.0, help='samples a second [Hz]')
    parser.add_argument('--seconds', type=float, default=20.0, help='length of a phase [s]')
    parser.add_argument(
        '--sim-step', type=float, default=0.0005, help='simulated time a sample [s]'
    )
    parser.add_argument('--source', default='estimate', choices=topics.OBJECT_POSE_SOURCES)
    parser.add_argument('--log', default='/tmp/bench_planner_idle.log', help='planner log')
    args = parser.parse_args()
    command = node_command(
        'cosam_planner',
        'planner_node',
        PARAMS,
        {
            'object_pose_source': args.source,
            'controller_silence_timeout': 3600.0,
        },
    )
    log = Path(args.log)
    with running_nodes(log.parent, [(log.stem, command)]) as (ctx, procs):
        pid = procs[log.stem].pid
        world = World(ctx.node, args.sim_step)
        client = ActionClient(ctx.node, Manipulate, topics.MANIPULATE_ACTION)
        assert spin_publishing(ctx, world, client.server_is_ready, 60.0), log.read_text()
        spin_publishing(ctx, world, lambda: False, 2.0)  # discovery settles
        report('idle', *run_phase(ctx, world, pid, args.seconds, args.rate))
        goal = Manipulate.Goal()
        goal.target_pose.header.frame_id = 'world'
        goal.target_pose.pose = pose_from_se3(
            models.ball_pose(models.SECTION5_BALL_START + [0.0, 0.0, models.SECTION5_LIFT])
        )
        before, t0 = thread_ticks(pid), time.monotonic()
        future = client.send_goal_async(goal)
        assert spin_publishing(ctx, world, lambda: world.paths, 120.0), log.read_text()
        after = thread_ticks(pid)
        ticks = {name: after[name] - before.get(name, 0) for name in after}
        report('plan', ticks, time.monotonic() - t0)
        world.path_id = world.paths[-1].path_id
        spin_publishing(ctx, world, lambda: False, 2.0)  # the goal settles into its loop
        report('running', *run_phase(ctx, world, pid, args.seconds, args.rate))
        handle = future.result()
        cancel = handle.cancel_goal_async()
        spin_publishing(ctx, world, cancel.done, 30.0)
        spin_publishing(ctx, world, lambda: False, 2.0)
        assert procs[log.stem].poll() is None, log.read_text()


if __name__ == '__main__':
    main()
