"""`cosam record`: record topics to MCAP as rosbag2's MCAP storage does.

The messages are written as they were received, CDR bytes (raw subscriptions), never deserialised.
They are not spun: the subscriptions are in a callback group no executor runs
(`cosam_ros.on_demand.OnDemandGroup`), and every TAKE_PERIOD of wall time the recorder takes every
message waiting in each reader, in one pass, and hands them to the MCAP writer. An executor per
message would cost more than the writing: rclpy's rebuilds its wait set (every subscription, timer
and service of the node) at each wake-up, about 11 times a control sample with `--all`. The readers
keep RECORD_DEPTH messages, so a pass that comes late loses none. Every SERVE_PERIOD the executor
runs what is ready (the discovery and flush timers, the node's services) without waiting."""

import argparse
from functools import partial
from pathlib import Path
import sys
import time
from typing import Optional

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidHandle
from rclpy.executors import SingleThreadedExecutor, TimeoutException
from rclpy.node import Node
from rclpy.parameter import Parameter

from cosam_ros.main import quiet_interrupt, until_shutdown
from cosam_ros.on_demand import OnDemandGroup, unused

from .graph import (
    CliError,
    adapted_qos,
    full_topic_name,
    is_hidden,
    message_class,
    qos_to_rosbag2,
)
from .mcap_storage import COMPRESSIONS, DEFAULT_CHUNK_SIZE, McapStorage, StorageError
from .ros2msg import DefinitionError, full_definition

FLUSH_PERIOD = 1.0  # [s] wall time between chunk flushes: what a SIGKILL can lose
DISCOVERY_PERIOD = 0.5  # [s] wall time between looks at the graph for new topics
TAKE_PERIOD = 0.02  # [s] wall time between passes over the readers
SERVE_PERIOD = 0.1  # [s] wall time between turns of the executor (timers, services)
MAX_CALLBACKS = 100  # callbacks run in one turn at most (a bound, not a budget)
# Messages each reader keeps between passes: the publishers' depth (cosam_ros.topics), 0.2 s
# at 500 Hz, ten passes.
RECORD_DEPTH = 100


def take_raw(subscription) -> Optional[tuple]:
    """(CDR bytes, message info) of the oldest message waiting in the reader of a raw
    `subscription`, or None."""
    try:
        with subscription.handle:
            return subscription.handle.take_message(subscription.msg_type, True)
    except InvalidHandle:  # destroyed meanwhile
        return None


def _receive_time(entry: tuple) -> int:
    return entry[0]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `cosam record`."""
    parser.add_argument(
        'topics',
        nargs='*',
        metavar='TOPIC',
        help='topics to record (subscribed to as soon as they appear)',
    )
    parser.add_argument(
        '-a', '--all', action='store_true', help='record every topic, also those that appear later'
    )
    parser.add_argument(
        '-o',
        '--output',
        required=True,
        type=Path,
        metavar='PATH',
        help='FILE.mcap for a bare MCAP file, or DIR for a rosbag2 directory '
        '(DIR/DIR_0.mcap + DIR/metadata.yaml); must not exist',
    )
    parser.add_argument(
        '--include-hidden',
        action='store_true',
        help='with --all, also hidden topics (a name part starting with _)',
    )
    parser.add_argument(
        '--compression',
        choices=sorted(COMPRESSIONS),
        default='zstd',
        help='chunk compression (default: %(default)s)',
    )
    parser.add_argument(
        '--chunk-size',
        type=int,
        default=DEFAULT_CHUNK_SIZE,
        metavar='BYTES',
        help='uncompressed bytes per chunk (default: %(default)s)',
    )
    parser.add_argument(
        '--flush-period',
        type=float,
        default=FLUSH_PERIOD,
        metavar='S',
        help='close the current chunk and flush it to disk every S seconds '
        'of wall time; bounds what a crash loses (default: %(default)s)',
    )
    parser.add_argument(
        '--use-sim-time',
        action='store_true',
        help='log time from /clock instead of the receive time (wall clock)',
    )


class Recorder(Node):
    """Subscribes (raw CDR) to the selected topics as they appear and writes each message."""

    def __init__(
        self,
        storage: McapStorage,
        topics: list,
        record_all: bool,
        include_hidden: bool,
        flush_period: float,
        use_sim_time: bool,
    ):
        """`flush_period`: wall time between flushes [s]."""
        super().__init__(
            'cosam_recorder',
            parameter_overrides=[Parameter('use_sim_time', Parameter.Type.BOOL, use_sim_time)],
        )
        self._storage = storage
        self._wanted = list(topics)
        self._record_all = record_all
        self._include_hidden = include_hidden
        self._use_sim_time = use_sim_time
        self._recorded = {}
        self._channels = []  # [(subscription, channel id)]
        self._by_hand = OnDemandGroup()
        self._skipped = set()
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(DISCOVERY_PERIOD, self._discover, clock=wall)
        self.create_timer(flush_period, storage.flush, clock=wall)
        self._discover()

    @property
    def use_sim_time(self) -> bool:
        """Log times from /clock: each message is written by a callback as it arrives."""
        return self._use_sim_time

    @property
    def missing(self) -> list:
        """Requested topics that never appeared with a publisher."""
        return [t for t in self._wanted if t not in self._recorded]

    def _selected(self, topic: str) -> bool:
        if topic in self._wanted:
            return True
        return self._record_all and (self._include_hidden or not is_hidden(topic))

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or topic in self._skipped or not self._selected(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # subscribed once someone publishes: QoS is adapted to the offers
            try:
                self._subscribe(topic, types[0], publishers)
            except (CliError, DefinitionError) as exc:
                self._skipped.add(topic)
                print(f'cosam record: warning: not recording {topic}: {exc}', file=sys.stderr)
            if len(types) > 1:
                print(
                    f'cosam record: warning: {topic} has several types {types}; '
                    f'recording {types[0]}',
                    file=sys.stderr,
                )

    def _subscribe(self, topic: str, type_name: str, publishers: list) -> None:
        msg_class = message_class(type_name)
        definition = full_definition(type_name)
        offers = [qos_to_rosbag2(p.qos_profile) for p in publishers if p.topic_type == type_name]
        type_hash = next(
            (str(p.topic_type_hash) for p in publishers if p.topic_type == type_name), ''
        )
        channel_id = self._storage.add_topic(topic, type_name, definition, offers, type_hash)
        qos = adapted_qos(self, topic)
        qos.depth = RECORD_DEPTH
        if self._use_sim_time:  # log time = /clock as each arrives: taken as they come
            subscription = self.create_subscription(
                msg_class, topic, partial(self._on_message, channel_id), qos, raw=True
            )
        else:
            subscription = self.create_subscription(
                msg_class, topic, unused, qos, callback_group=self._by_hand, raw=True
            )
        self._recorded[topic] = subscription
        if not self._use_sim_time:
            self._channels.append((subscription, channel_id))
        print(f'cosam record: subscribed {topic} [{type_name}]', file=sys.stderr, flush=True)

    def take(self) -> int:
        """Write every message waiting in the readers, in the order they were received: the
        CDR bytes, log time = receive time, publish time = the sender's source timestamp
        [ns]; the number written."""
        batch = []
        for subscription, channel_id in self._channels:
            while True:
                taken = take_raw(subscription)
                if taken is None:
                    break
                data, info = taken
                log_time = info.get('received_timestamp') or time.time_ns()
                batch.append(
                    (
                        log_time,
                        channel_id,
                        data,
                        info.get('source_timestamp') or log_time,
                        info.get('publication_sequence_number') or 0,
                    )
                )
        batch.sort(key=_receive_time)
        write = self._storage.write
        for log_time, channel_id, data, publish_time, sequence in batch:
            write(channel_id, data, log_time, publish_time, sequence)
        return len(batch)

    def _on_message(self, channel_id: int, data: bytes, info: dict) -> None:
        """With use_sim_time: write the message now, log time = /clock [ns]."""
        log_time = self.get_clock().now().nanoseconds
        self._storage.write(
            channel_id,
            data,
            log_time,
            info.get('source_timestamp') or log_time,
            info.get('publication_sequence_number') or 0,
        )


def serve_ready(executor) -> int:
    """Run the callbacks `executor` finds ready now, without waiting (as its spin_once does,
    until none is left; at most MAX_CALLBACKS); the number run."""
    for count in range(MAX_CALLBACKS):
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except TimeoutException:
            return count
        handler()
        if handler.exception() is not None:
            raise handler.exception()
    return MAX_CALLBACKS


def spin(
    node: Recorder, take_period: float = TAKE_PERIOD, serve_period: float = SERVE_PERIOD
) -> None:
    """Until shutdown: a pass over the readers every `take_period` [s, wall], and every
    `serve_period` the executor's ready callbacks (the timers, the node's services). The
    executor never waits: each turn of rclpy's rebuilds its wait set in Python. With
    use_sim_time the executor spins instead."""
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        if node.use_sim_time:  # a callback per message, as it arrives (see Recorder)
            executor.spin()
            return
        next_take = next_serve = time.monotonic()
        while node.context.ok():
            now = time.monotonic()
            if now >= next_serve:
                next_serve = now + serve_period
                serve_ready(executor)
            node.take()
            next_take = max(next_take + take_period, now)
            time.sleep(max(0.0, next_take - time.monotonic()))
    finally:
        executor.shutdown()


def summary_line(path: Path, counts: dict) -> str:
    """One line: messages per topic and where they went."""
    total = sum(counts.values())
    per_topic = ', '.join(f'{topic} {n}' for topic, n in counts.items()) or 'no topics'
    return f'recorded {total} messages on {len(counts)} topics to {path}: {per_topic}'


def run(args: argparse.Namespace) -> int:
    """Record until SIGINT/SIGTERM; prints the summary; 0 on success."""
    if not args.topics and not args.all:
        raise CliError('name the topics to record, or pass --all')
    if args.chunk_size <= 0 or not args.flush_period > 0:
        raise CliError('--chunk-size and --flush-period must be positive')
    topics = [full_topic_name(t) for t in args.topics]
    try:
        storage = McapStorage(
            args.output, compression=args.compression, chunk_size=args.chunk_size
        )
    except StorageError as exc:
        raise CliError(str(exc)) from None
    what = 'all topics' if args.all else ', '.join(topics)
    print(
        f'cosam record: recording {what} to {args.output} (Ctrl-C to stop)',
        file=sys.stderr,
        flush=True,
    )
    with quiet_interrupt():
        rclpy.init()
        node = None
        failure = None
        try:
            with until_shutdown():
                node = Recorder(
                    storage,
                    topics,
                    args.all,
                    args.include_hidden,
                    args.flush_period,
                    args.use_sim_time,
                )
                spin(node)
        except OSError as exc:  # e.g. the disk is full: stop, keep what was written
            failure = f'writing {args.output} failed: {exc.strerror or exc}'
        finally:
            # The file is finished whatever happens to the node.
            try:
                missing = node.missing if node is not None else topics
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown()
            finally:
                try:
                    storage.close()
                except OSError as exc:
                    failure = failure or f'finishing {args.output} failed: {exc.strerror or exc}'
    for topic in missing:
        print(f'cosam record: warning: {topic} never appeared; nothing recorded', file=sys.stderr)
    print(summary_line(args.output, storage.topics), flush=True)
    if failure:
        raise CliError(failure)
    return 0
