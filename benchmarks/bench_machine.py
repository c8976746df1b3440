"""What a message and a wake-up cost on this machine, apart from CoSAM²'s code; prints a table.

The graph's per-sample cost is its Python computation plus, for every message a sample sends,
rclpy and Fast DDS on both sides. This measures the two machine figures under them:

1. **Publishing**: the time of one `Publisher.publish` of a /cosam/status message
   (cosam_msgs/ManipulationStatus, reliable, as compliant_motion_control publishes it) with
   0, 1 and 3 subscribers in other processes, once back to back and once with `--gap` [s]
   between publishes (a control loop publishes once a sample, after waiting). The
   subscribers are plain rclpy nodes that take and drop every message.
2. **Computing after a wait**: the time of the same small numpy work (50 products of
   9-vectors) back to back and after sleeping 0.5 ms and `--gap`: what a node's first
   computation after it waited for a message costs against the same computation warm.

Only this process and its subscriber processes run; nothing else should (they take the graph
lock, `--lock`, as the other benchmarks). Each figure is the median of `--count` calls.

Run: `source scripts/env.sh && python benchmarks/bench_machine.py [--count 2000] [--gap 0.002]`
"""

import argparse
import contextlib
import fcntl
import os
from pathlib import Path
import subprocess
import sys
import time

from bench_main_job import LOCK  # the graph lock (a sibling script)
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'scripts'))
from cosam_cli.discovery import domain_in_use  # noqa: E402

SUBSCRIBER_COUNTS = (0, 1, 3)
MATCH_TIMEOUT = 30.0  # [s] wall for the subscribers to be matched
SETTLE = 1.0  # [s] after matching, before timing
SUBSCRIBER = """
import rclpy
from rclpy.executors import ExternalShutdownException
from cosam_msgs.msg import ManipulationStatus
from cosam_ros import topics
rclpy.init()
node = rclpy.create_node('bench_machine_subscriber')
node.create_subscription(ManipulationStatus, topics.STATUS, lambda msg: None, topics.SENSOR_QOS)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def median_us(samples: list) -> float:
    """The median of `samples` [s] in µs."""
    return 1e6 * float(np.median(samples))


@contextlib.contextmanager
def subscribers(count: int):
    """`count` subscriber processes of /cosam/status (on this process's domain), stopped on
    exit (also on failure)."""
    procs = []
    try:
        for _ in range(count):
            procs.append(subprocess.Popen([sys.executable, '-c', SUBSCRIBER]))
        yield procs
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            try:
                proc.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def publish_times(publisher, count: int, gap: float) -> float:
    """Median time [µs] of `publisher` publishing one status, `gap` [s] apart (0: back to
    back)."""
    from cosam_msgs.msg import ManipulationStatus
    from cosam_ros import topics

    msg = ManipulationStatus(reason='following the path', state=ManipulationStatus.EXECUTING)
    msg.header.frame_id = topics.WORLD_FRAME
    times = []
    for k in range(count):
        msg.sample = k
        start = time.perf_counter()
        publisher.publish(msg)
        times.append(time.perf_counter() - start)
        if gap:
            time.sleep(gap)
    return median_us(times)


def wait_for_subscribers(publisher, procs: list) -> None:
    """Until `publisher` has matched exactly the subscriber processes `procs` (RuntimeError if
    one exits, or after the timeout), then SETTLE."""
    deadline = time.monotonic() + MATCH_TIMEOUT
    while publisher.get_subscription_count() != len(procs):
        failed = [proc.returncode for proc in procs if proc.poll() is not None]
        if failed:
            raise RuntimeError(f'a subscriber process exited with {failed[0]}')
        if time.monotonic() > deadline:
            raise RuntimeError(
                f'{publisher.get_subscription_count()} subscriber(s) matched in '
                f'{MATCH_TIMEOUT:g} s, {len(procs)} wanted'
            )
        time.sleep(0.05)
    time.sleep(SETTLE)


def compute_times(count: int, gaps: tuple) -> dict:
    """{gap [s]: median time [µs] of the small numpy work after sleeping `gap`}."""
    vector = np.ones(9)

    def work() -> float:
        total = 0.0
        for _ in range(50):
            total += float(vector @ vector)
        return total

    result = {}
    for gap in gaps:
        times = []
        for _ in range(count):
            start = time.perf_counter()
            work()
            times.append(time.perf_counter() - start)
            if gap:
                time.sleep(gap)
        result[gap] = median_us(times)
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--count', type=int, default=2000, help='calls per figure')
    parser.add_argument('--gap', type=float, default=0.002, help='[s] between calls: T0')
    parser.add_argument('--domain-id', type=int, default=79)
    parser.add_argument('--lock', default=LOCK, help='the graph lock file (flock)')
    args = parser.parse_args()
    if args.count < 1 or not args.gap > 0.0:
        parser.error('--count must be at least 1 and --gap positive')
    if domain_in_use(args.domain_id):
        parser.error(f'ROS domain {args.domain_id} is in use on this host: --domain-id N')
    # This process and its subscribers (which inherit it) on their own domain, localhost only.
    os.environ.update(ROS_DOMAIN_ID=str(args.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    import rclpy

    with open(args.lock, 'w') as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        load = os.getloadavg()[0]
        from cosam_msgs.msg import ManipulationStatus
        from cosam_ros import topics

        rclpy.init()
        node = rclpy.create_node('bench_machine')
        rows = []
        try:
            for count in SUBSCRIBER_COUNTS:
                # A publisher a round: it matches only this round's subscribers.
                publisher = node.create_publisher(
                    ManipulationStatus, topics.STATUS, topics.SENSOR_QOS
                )
                with subscribers(count) as procs:
                    wait_for_subscribers(publisher, procs)
                    warm = publish_times(publisher, args.count, 0.0)
                    spaced = publish_times(publisher, args.count, args.gap)
                node.destroy_publisher(publisher)
                rows.append((count, warm, spaced))
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
        compute = compute_times(args.count, (0.0, 0.0005, args.gap))
    gap_ms = f'{1e3 * args.gap:g} ms'
    print(f'Machine: {os.cpu_count()} cores, load average {load:.2f} at the start')
    print()
    print(f'| publish of a /cosam/status | back to back | {gap_ms} apart |')
    print('| --- | --- | --- |')
    for count, warm, spaced in rows:
        readers = f'{count} subscriber process' + ('' if count == 1 else 'es')
        print(f'| {readers} | {warm:.1f} µs | {spaced:.1f} µs |')
    print()
    print(
        f'| 50 small numpy products | back to back | after 0.5 ms asleep | after {gap_ms} asleep |'
    )
    print('| --- | --- | --- | --- |')
    print(
        '| median | ' + ' | '.join(f'{compute[g]:.1f} µs' for g in (0.0, 0.0005, args.gap)) + ' |'
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())
