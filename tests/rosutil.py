"""Helpers for tests that start ROS processes: isolated domains and guaranteed clean-up."""

from collections.abc import Iterator
import contextlib
import itertools
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Optional

from cosam_cli.discovery import DOMAIN_IDS, domain_in_use

REPO = Path(__file__).resolve().parents[1]

# Domain ids 0..101 are valid with the default ports; each test takes its own.
_domain_ids = itertools.count(int(os.environ.get('ROS_DOMAIN_ID', '30')))


def next_domain_id() -> int:
    """A domain id [1, 101] no other test of this session uses and no DDS participant on
    this host holds (a graph running beside the tests, e.g. a user's `scripts/run`)."""
    for _ in range(len(DOMAIN_IDS)):
        domain = 1 + next(_domain_ids) % 100
        if not domain_in_use(domain):
            return domain
    raise RuntimeError('every ROS domain id is in use on this host')


def isolated_env(domain_id: int, **extra: str) -> dict:
    """Environment for a child process on its own domain with localhost-only discovery."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env.update(extra)
    return env


@contextlib.contextmanager
def managed_process(
    args: list,
    env: dict,
    log_path: Optional[Path] = None,
    stop_timeout: float = 10.0,
) -> Iterator[subprocess.Popen]:
    """Start `args` in its own process group; on exit (also on failure) stop the whole group.

    SIGINT first (rclpy shuts down cleanly), then SIGKILL after `stop_timeout` [s].
    """
    out = open(log_path, 'wb') if log_path else subprocess.DEVNULL
    proc = subprocess.Popen(
        args, env=env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True
    )
    try:
        yield proc
    finally:
        stop_process_group(proc, stop_timeout)
        if log_path:
            out.close()


def stop_process_group(proc: subprocess.Popen, timeout: float = 10.0) -> None:
    """SIGINT the process group of `proc`, then SIGKILL it if still alive after `timeout` [s]."""
    try:
        os.killpg(proc.pid, signal.SIGINT)
    except ProcessLookupError:
        pass
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def python_args(script: Path, *args: str) -> list:
    """Command line running `script` with this interpreter."""
    return [sys.executable, str(script), *args]


def wait_for(predicate, timeout: float, step: float = 0.05) -> bool:
    """Poll `predicate` until true or `timeout` [s] of wall time passed (a hang guard only)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return predicate()
