"""Start nodes of the graph as processes and talk to them from a test, on simulated time."""

from collections.abc import Iterator
import contextlib
from pathlib import Path
import sys
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from rosutil import REPO, isolated_env, managed_process, next_domain_id

CONFIG_DIRS = {
    'cosam_sim': REPO / 'ros_ws' / 'src' / 'cosam_sim' / 'config',
    'cosam_controller': REPO / 'ros_ws' / 'src' / 'cosam_controller' / 'config',
}
CONTROLLER_NODES = ('object_motion_generator', 'contact_motion_generator',
                    'grasp_force_optimizer', 'compliant_motion_control')


def simulator_node(**overrides) -> tuple:
    """(name, command) of the simulator with its config and `overrides`."""
    params = CONFIG_DIRS['cosam_sim'] / 'simulator.yaml'
    return ('simulator', node_command('cosam_sim', 'simulator_node', params, overrides))


def controller_nodes(**overrides) -> list:
    """(name, command) of the four controller nodes, each with `overrides`."""
    params = CONFIG_DIRS['cosam_controller'] / 'controller.yaml'
    return [(name, node_command('cosam_controller', name, params, overrides))
            for name in CONTROLLER_NODES]


def node_command(package: str, module: str, params_file: Path, overrides: dict) -> list:
    """Command line of a node: `python -m package.module --ros-args --params-file ... -p ...`."""
    args = [sys.executable, '-m', f'{package}.{module}', '--ros-args',
            '--params-file', str(params_file)]
    for name, value in overrides.items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        elif isinstance(value, (list, tuple)):
            value = '[' + ','.join(repr(float(v)) for v in value) + ']'
        args += ['-p', f'{name}:={value}']
    return args


class TestContext:
    """A private rclpy context with one node and an executor, on its own domain."""

    def __init__(self, domain_id: int, name: str = 'test_driver'):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, done, timeout: float = 60.0) -> bool:
        """Spin until `done()` or `timeout` [s] wall (a hang guard, not a speed assertion)."""
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return bool(done())

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@contextlib.contextmanager
def running_nodes(tmp_path: Path, nodes: list, domain_id: int = None) -> Iterator[tuple]:
    """Start `nodes` = [(name, command)] as processes on an isolated domain; yield
    (TestContext, {name: Popen}); stop everything on exit, also on failure."""
    domain_id = domain_id if domain_id is not None else next_domain_id()
    env = isolated_env(domain_id)
    tmp_path.mkdir(parents=True, exist_ok=True)
    with contextlib.ExitStack() as stack:
        procs = {}
        for name, command in nodes:
            procs[name] = stack.enter_context(
                managed_process(command, env, tmp_path / f'{name}.log'))
        ctx = TestContext(domain_id)
        stack.callback(ctx.close)
        yield ctx, procs


def log_text(tmp_path: Path, name: str) -> str:
    path = tmp_path / f'{name}.log'
    return path.read_text(errors='replace') if path.exists() else ''
