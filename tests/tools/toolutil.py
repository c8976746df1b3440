"""Helpers of the command-line tool tests: run `cosam`, start the publisher peer, read MCAP
files back with independent readers and compare what they decode with what was published."""

from collections.abc import Iterator
import contextlib
import os
from pathlib import Path
import struct
import subprocess

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message

from cosam_cli.mcap_storage import McapStorage
from cosam_cli.ros2msg import full_definition
from rosutil import REPO, isolated_env, managed_process, python_args, wait_for

SCRIPTS = REPO / 'scripts'
COSAM = SCRIPTS / 'cosam'
PEER = Path(__file__).with_name('publisher_peer.py')
TIMEOUT = 60.0  # [s] wall; a hang guard for discovery on a loaded machine, not a speed test


def tool_env(domain_id: int) -> dict:
    """Environment of a `cosam` or peer process on its own domain; set-up already done
    (scripts/test ran it), tests/ on the path for msgfill."""
    path = os.pathsep.join(
        p for p in (str(SCRIPTS), str(REPO / 'tests'), os.environ.get('PYTHONPATH', '')) if p
    )
    return isolated_env(domain_id, COSAM_NO_SETUP='1', PYTHONPATH=path)


def run_cosam(
    args: list, env: dict, timeout: float = TIMEOUT, cwd: Path = None
) -> subprocess.CompletedProcess:
    """Run `scripts/cosam ARGS` to completion (text output; `timeout` [s] a hang guard)."""
    return subprocess.run(
        [str(COSAM), *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        start_new_session=True,
        cwd=cwd,
    )


@contextlib.contextmanager
def publisher_peer(env: dict, log_path: Path, *args: str) -> Iterator:
    """The publisher peer, running until the block ends (stopped also on failure)."""
    with managed_process(python_args(PEER, *args), env, log_path) as proc:
        assert wait_for(lambda: 'peer ready' in log_path.read_text(), TIMEOUT), (
            log_path.read_text()
        )
        yield proc


def log_text(path: Path) -> str:
    """A process log (empty before the process wrote anything)."""
    return path.read_text() if path.exists() else ''


def read_records(path: Path) -> tuple:
    """`(records, complete)`: every record a streaming reader gets from `path` (chunks
    unpacked) until the end or the first incomplete record; `complete` is False if it
    stopped at an error (a truncated file)."""
    records = []
    try:
        with open(path, 'rb') as f:
            for record in StreamReader(f, skip_magic=False).records:
                records.append(record)
    except (McapError, EOFError, ValueError, IndexError, struct.error):  # truncated tail
        return records, False
    return records, True


def messages_by_topic(records: list) -> dict:
    """`{topic: [(schema, channel, message), ...]}` of the records of one MCAP file."""
    schemas, channels, out = {}, {}, {}
    for record in records:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            channel = channels[record.channel_id]
            out.setdefault(channel.topic, []).append((schemas[channel.schema_id], channel, record))
    return out


def decode_with_mcap_ros2(schema: Schema, message: Message) -> object:
    """A message decoded by mcap_ros2 from the schema text in the file."""
    return DecoderFactory().decoder_for('cdr', schema)(message.data)


def assert_same(expected: object, actual: object, path: str = 'msg') -> None:
    """Every field of the rclpy message `expected` equals the same field of `actual`, a
    message decoded by another library (mcap_ros2 or rosbags)."""
    if hasattr(expected, 'get_fields_and_field_types'):
        for name in expected.get_fields_and_field_types():
            assert hasattr(actual, name), f'{path}.{name} missing'
            assert_same(getattr(expected, name), getattr(actual, name), f'{path}.{name}')
    elif isinstance(expected, (str, bool, int, float)):
        assert actual == expected, f'{path}: {actual!r} != {expected!r}'
    else:
        expected_items, actual_items = list(expected), list(actual)
        assert len(actual_items) == len(expected_items), f'{path}: length differs'
        for i, (e, a) in enumerate(zip(expected_items, actual_items, strict=True)):
            assert_same(e, a, f'{path}[{i}]')


class RecordingWriter:
    """An MCAP recording written as the recorder writes it (cosam_cli.mcap_storage), one
    channel per topic made on its first message: `write(topic, type_name, msg, stamp_ns)`
    serialises a ROS message with rclpy and logs it at stamp_ns [ns]; `close()` ends the
    file. chunk_size [bytes]: the storage's (None: its default)."""

    def __init__(self, path: Path, chunk_size=None):
        self.storage = (
            McapStorage(path) if chunk_size is None else McapStorage(path, chunk_size=chunk_size)
        )
        self.channels: dict = {}

    def write(self, topic: str, type_name: str, msg, stamp_ns: int) -> None:
        if topic not in self.channels:
            self.channels[topic] = self.storage.add_topic(
                topic, type_name, full_definition(type_name)
            )
        self.storage.write(self.channels[topic], serialize_message(msg), stamp_ns, stamp_ns)

    def close(self) -> None:
        self.storage.close()
