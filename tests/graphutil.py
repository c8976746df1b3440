"""Start nodes of the graph as processes and talk to them from a test, on simulated time."""

from collections.abc import Iterator, Mapping
import contextlib
import functools
from pathlib import Path
import sys
import time
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message

from cosam_core.contact_models import cone_margin
from cosam_core.hand_model import load_hand_model
from cosam_core.model import load_model
from cosam_core.screws import screw_trajectory
from cosam_msgs.msg import (
    ContactArray,
    GraspConfiguration,
    GraspForces,
    GraspPath,
    ManipulationStatus,
)
from cosam_ros import topics
from cosam_ros.cdr import CdrCursor
from cosam_ros.conversions import (
    array3,
    nanoseconds,
    pose_from_se3,
    se3_from_pose,
    time_from_sample,
)
from cosam_sim.diagnostics import lockstep_timeouts_of
from rosutil import REPO, isolated_env, managed_process, next_domain_id

T0_NS = 2_000_000
MODEL = load_model()  # the shared model the nodes load by default
HAND_GRAVITY = load_hand_model().gravity  # [m/s²] the hand MJCF's, world frame
JOINTS = [f'finger{i}_{j}' for i in (1, 2, 3) for j in ('abduction', 'proximal', 'distal', 'spin')]

CONFIG_DIRS = {
    'cosam_sim': REPO / 'ros_ws' / 'src' / 'cosam_sim' / 'config',
    'cosam_controller': REPO / 'ros_ws' / 'src' / 'cosam_controller' / 'config',
}
CONTROLLER_NODES = (
    'object_motion_generator',
    'contact_motion_generator',
    'grasp_force_optimizer',
    'compliant_motion_control',
)


def simulator_node(**overrides) -> tuple:
    """(name, command) of the simulator with its config and `overrides`."""
    params = CONFIG_DIRS['cosam_sim'] / 'simulator.yaml'
    return ('simulator', node_command('cosam_sim', 'simulator_node', params, overrides))


def controller_nodes(**overrides) -> list:
    """(name, command) of the four controller nodes, each with `overrides`."""
    params = CONFIG_DIRS['cosam_controller'] / 'controller.yaml'
    return [
        (name, node_command('cosam_controller', name, params, overrides))
        for name in CONTROLLER_NODES
    ]


def composed_controller(**overrides) -> tuple:
    """(name, command) of the four controller nodes composed in one process, each node with
    `overrides` (cosam_controller.composed)."""
    params = CONFIG_DIRS['cosam_controller'] / 'controller.yaml'
    command = node_command('cosam_controller', 'composed', params, {})
    for name in CONTROLLER_NODES:
        command += parameter_args(name, overrides)
    return ('controller', command)


def node_command(
    package: str, module: str, params_file: Path, overrides: dict, node_name: str = None
) -> list:
    """Command line of a node: `python -m package.module --ros-args --params-file ... -p ...`.

    Overrides name the node (`-p node:name:=value`): rcl ranks a node's own section of the
    parameter file above a plain `-p name:=value`.
    """
    # The nodes are named after their modules, less a '_node' suffix (simulator_node: simulator).
    node_name = node_name or module.removesuffix('_node')
    return [
        sys.executable,
        '-m',
        f'{package}.{module}',
        '--ros-args',
        '--params-file',
        str(params_file),
        *parameter_args(node_name, overrides),
    ]


def parameter_args(node_name: str, overrides: dict) -> list:
    """`-p node_name:name:=value ...` for each override."""
    args = []
    for name, value in overrides.items():
        if isinstance(value, bool):
            value = 'true' if value else 'false'
        elif isinstance(value, (list, tuple)):
            value = '[' + ','.join(repr(float(v)) for v in value) + ']'
        args += ['-p', f'{node_name}:{name}:={value}']
    return args


@contextlib.contextmanager
def simulator_in_process(**overrides) -> Iterator:
    """A SimulatorNode in this process on a private context and domain, with simulator.yaml and
    `overrides` ({parameter: value}); never spun: the test drives it through its callbacks.
    More nodes join it with `rclpy.create_node(..., context=node.context)`."""
    from cosam_sim.simulator_node import SimulatorNode  # (MuJoCo only for the tests that use it)

    args = [
        '--ros-args',
        '--params-file',
        str(CONFIG_DIRS['cosam_sim'] / 'simulator.yaml'),
        *parameter_args('simulator', overrides),
    ]
    context = Context()
    rclpy.init(args=args, context=context, domain_id=next_domain_id())
    node = None
    try:
        node = SimulatorNode(context=context)
        yield node
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown(context=context)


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
                managed_process(command, env, tmp_path / f'{name}.log')
            )
        ctx = TestContext(domain_id)
        stack.callback(ctx.close)
        yield ctx, procs


class SampleTable(Mapping):
    """Messages of one stamped topic keyed by sample k (the first one of each k), kept as
    their CDR bytes and deserialised when read: an observer in the test's process that
    deserialised every message as it came fell behind a fast lockstep graph, and a reliable
    publisher's keep-last history then dropped messages for it."""

    def __init__(self, msg_type: type):
        self.msg_type = msg_type
        self._raw: dict = {}
        self._read: dict = {}

    def add(self, data: bytes) -> Optional[int]:
        """Keep `data`; its sample k if it is the first message of k, else None."""
        k = CdrCursor(data).stamp_ns() // T0_NS  # header.stamp, the message's first field
        if k in self._raw:
            return None
        self._raw[k] = data
        return k

    def __getitem__(self, k: int):
        msg = self._read.get(k)
        if msg is None:
            msg = self._read[k] = deserialize_message(self._raw[k], self.msg_type)
        return msg

    def __contains__(self, k) -> bool:
        return k in self._raw

    def __iter__(self):
        return iter(self._raw)

    def __len__(self) -> int:
        return len(self._raw)


class GraphObserver:
    """Records what the graph publishes, keyed by sample k (`SampleTable`s), and the
    simulator's lockstep status: `lockstep` [(sample k, samples advanced without a command so
    far)], from /diagnostics (latched: an observer that subscribes late gets the latest).

    Each message costs it O(1): `latest_sample`, checked after every callback while a test
    waits, is kept as messages come. Computed over the whole tables instead, it slowed the
    observer below the graph's rate on long runs, and the subscriptions' keep-last history
    then dropped samples before they were taken."""

    def __init__(self, ctx, depth: int = 1000):
        self.ctx = ctx
        self.truth = SampleTable(PoseStamped)
        self.contacts = SampleTable(ContactArray)
        self.forces = SampleTable(GraspForces)
        self.status = SampleTable(ManipulationStatus)
        self.lockstep = []
        self._latest_common = -1
        self._complete = (self.status, self.truth, self.contacts)  # what latest_sample needs
        node = ctx.node
        node.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics, topics.LATCHED_MANY_QOS
        )
        for table, topic in (
            (self.truth, topics.GROUND_TRUTH_OBJECT_POSE),
            (self.contacts, topics.GROUND_TRUTH_CONTACTS),
            (self.forces, topics.GRASP_FORCES),
            (self.status, topics.STATUS),
        ):
            node.create_subscription(
                table.msg_type, topic, functools.partial(self._add, table), depth, raw=True
            )
        self.path_pub = node.create_publisher(GraspPath, topics.PATH, topics.LATCHED_QOS)

    def _add(self, table: SampleTable, data: bytes) -> None:
        k = table.add(data)
        if k is not None and k > self._latest_common and all(k in t for t in self._complete):
            self._latest_common = k

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            timeouts = lockstep_timeouts_of(status)
            if timeouts is not None:
                self.lockstep.append((nanoseconds(msg.header.stamp) // T0_NS, timeouts))

    def latest_sample(self) -> int:
        """Newest sample of which status, ground-truth pose and contacts all arrived."""
        return self._latest_common

    def wait_for_sample(self, k: int, timeout: float = 600.0) -> bool:
        return self.ctx.spin_until(lambda: self.latest_sample() >= k, timeout)

    def position(self, k: int) -> np.ndarray:
        """Ground-truth object position [m] at sample k (or the nearest one received)."""
        return array3(nearest(self.truth, k).pose.position)


def nearest(table: dict, k: int):
    """The message of sample k in `table`, or of the nearest sample received."""
    if k in table:
        return table[k]
    return table[min(table, key=lambda j: abs(j - k))]


def screw_path(
    observer,
    k_start: int,
    displacement,
    duration: float,
    hold: float,
    contacts_free: bool = False,
    path_id: int = 1,
    mass: Optional[float] = None,
) -> GraspPath:
    """A path moving the object by `displacement` [m] along a screw in `duration` [s], then
    holding `hold` [s]; contacts as measured now (free: the contact motion generator moves
    them); F^d = gravity compensation of `mass` [kg] (default: the shared model's object), the
    hand MJCF's gravity. Starts at sample `k_start`."""
    k_now = max(k for k in observer.truth if k in observer.contacts)
    start = se3_from_pose(observer.truth[k_now].pose)
    eta = [v for c in observer.contacts[k_now].contacts for v in c.contact_coordinates]
    distance = float(np.linalg.norm(displacement))
    twist = np.concatenate([np.asarray(displacement) / distance, np.zeros(3)])
    _, poses = screw_trajectory(start, twist, distance, duration, T0_NS * 1e-9)
    poses = list(poses) + [poses[-1]] * int(round(hold / (T0_NS * 1e-9)))
    msg = GraspPath(
        path_id=path_id,
        sample_period=T0_NS * 1e-9,
        contacts_free=contacts_free,
        joint_names=JOINTS,
    )
    msg.header.frame_id = topics.WORLD_FRAME
    msg.start_time = time_from_sample(k_start, T0_NS)
    mass = MODEL.object.mass if mass is None else mass
    weight = -mass * HAND_GRAVITY[2]
    for pose in poses:
        c = GraspConfiguration(
            object_pose=pose_from_se3(pose), contact_coordinates=eta, joint_positions=[0.0] * 12
        )
        c.object_wrench.force.z = weight  # upright ball: object frame = world orientation
        msg.configurations.append(c)
    return msg


def check_lockstep_exact(observer, k_start: int = 0, timeout: float = 60.0) -> None:
    """The lockstep was exact from sample `k_start` on: the simulator's lockstep status was
    heard (within `timeout` [s] wall, a hang guard) and no sample from k_start on was advanced
    without its command (after `lockstep_timeout`; each such sample is a WARN stamped with
    it). Samples before k_start (the graph starting up) are not checked."""
    assert observer.ctx.spin_until(lambda: bool(observer.lockstep), timeout), (
        'no lockstep status of the simulator on /diagnostics'
    )
    before = max((count for k, count in observer.lockstep if k < k_start), default=0)
    late = [(k, count) for k, count in observer.lockstep if k >= k_start and count > before]
    assert not late, (
        f'the lockstep was not exact: {late[-1][1] - before} sample(s) from '
        f'sample {k_start} on advanced without a command, the first at sample '
        f'{late[0][0]}'
    )


def check_forces_in_cones(observer, mu: Optional[float] = None):
    """Every desired contact force of the run is inside the exact friction cone (3) of `mu`
    (default: the shared model's design friction μ (1 − friction_margin), the cones the
    optimiser plans in, inside the model's μ)."""
    mu = MODEL.design_friction if mu is None else mu
    worst = min(
        cone_margin(np.asarray(m.contact_forces[3 * i : 3 * i + 3]), mu)
        for m in observer.forces.values()
        for i in range(3)
    )
    assert worst >= -1e-9, f'a desired force left its cone by {-worst} N'
    assert all(m.feasible for m in observer.forces.values())


@contextlib.contextmanager
def running_graph(
    tmp_path: Path,
    sim: dict = None,
    controller: dict = None,
    ready_timeout: float = 120.0,
    composed: bool = True,
) -> Iterator[tuple]:
    """The simulator and the four controller nodes in lockstep on an isolated domain; yields
    (GraphObserver, procs) once the graph closes the loop, and checks no node died.

    `composed` (the default): the four nodes in one process (cosam_controller.composed), which
    closes the loop about twice as fast and commands the same joint positions sample for sample
    as four processes (tests/controller/test_composed.py); `composed=False` for the separate
    processes, where the layout is what a test tests."""
    sim = {'lockstep_timeout': 2.0, 'lockstep_wait_for_ground_truth': True, **(sim or {})}
    controllers = (
        [composed_controller(**(controller or {}))]
        if composed
        else controller_nodes(**(controller or {}))
    )
    domain_id = next_domain_id()
    env = isolated_env(domain_id)
    tmp_path.mkdir(parents=True, exist_ok=True)
    with contextlib.ExitStack() as stack:
        # The observer subscribes first and the loop starts with the simulator, last: once
        # the controller's status publisher is in the observer's graph (the status then
        # comes from the first samples on), and once the simulator has matched the observer's
        # ground-truth readers (it holds sample 0 until then, lockstep_wait_for_ground_truth),
        # so the observer hears the ground truth of every sample: without the hold it came
        # 495 and 710 samples in on a loaded machine.
        ctx = TestContext(domain_id)
        stack.callback(ctx.close)
        observer = GraphObserver(ctx)
        procs = {}
        for name, command in controllers:
            procs[name] = stack.enter_context(
                managed_process(command, env, tmp_path / f'{name}.log')
            )
        logs = lambda: {n: log_text(tmp_path, n)[-2000:] for n in procs}  # noqa: E731
        assert ctx.spin_until(
            lambda: ctx.node.count_publishers(topics.STATUS) >= 1, ready_timeout
        ), logs()
        name, command = simulator_node(**sim)
        procs[name] = stack.enter_context(managed_process(command, env, tmp_path / f'{name}.log'))
        assert observer.wait_for_sample(10, timeout=ready_timeout), logs()
        yield observer, procs
        for name, proc in procs.items():
            assert proc.poll() is None, f'{name} died:\n{log_text(tmp_path, name)[-3000:]}'


def log_text(tmp_path: Path, name: str) -> str:
    """The log of process `name`; a controller node's is the composed process's when the four
    ran in one."""
    path = tmp_path / f'{name}.log'
    if not path.exists() and name in CONTROLLER_NODES:
        path = tmp_path / 'controller.log'
    return path.read_text(errors='replace') if path.exists() else ''
