"""`scripts/run` (= `cosam run`): start the node graph of a scenario, send its goal, watch it,
record it, stop it, summarise it.

Each node is a child process (`python -m pkg.module --ros-args --params-file ... -p ...`) in
its own process group, its output prefixed with its name and kept in `RUN_DIR/logs/`. The run
is ready when the graph is up (graphcheck); a child that dies ends the run with an error
naming it (unless it may be restarted); Ctrl-C or SIGTERM stops every child (SIGINT, then
SIGKILL after --stop-timeout) and the run exits 0.
"""

import argparse
import collections
import ctypes
import datetime
import json
import math
import os
from pathlib import Path
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from typing import Optional

from geometry_msgs.msg import PoseStamped
import numpy as np
from rcl_interfaces.srv import ListParameters
import rclpy
from rclpy.action import ActionClient
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
import yaml

from cosam_msgs.action import Manipulate
from cosam_msgs.msg import ContactArray, ManipulationStatus

from . import goal as goal_tool
from .graph import CliError
from .graphcheck import missing_conditions
from .metrics import DEFAULT_BALL_RADIUS, grasp_quality
from .scenario import (
    COMPOSED_MODULE,
    COMPOSED_PROCESS,
    CONTROLLER_NODES,
    DEFAULT_SCENARIO,
    REPO,
    RESULT_NAMES,
    Scenario,
    available_scenarios,
    load_scenario,
)

READY_TIMEOUT = 120.0    # [s] wall: hang guard for the graph to come up
STOP_TIMEOUT = 10.0      # [s] wall: SIGINT to SIGKILL
GRAPH_PERIOD = 0.5       # [s] wall between readiness checks
TICK = 0.1               # [s] wall between status updates
STATUS_LINE_PERIOD = 5.0  # [s] wall between status lines when not on a terminal
LAST_LINES = 15          # log lines kept per node for the death report
PARAMETER_RETRY = 3.0    # [s, wall] before a parameter listing is asked for again
MAX_RESTARTS = 3         # per node, with --restart / --respawn
DOMAIN_IDS = range(1, 102)  # valid ROS domain ids with the default ports
PR_SET_PDEATHSIG = 1


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `cosam run` / `scripts/run`."""
    parser.add_argument('--scenario', default=DEFAULT_SCENARIO, metavar='NAME',
                        help='scenario in scripts/scenarios/ or a YAML path '
                             '(default: %(default)s)')
    parser.add_argument('--list', action='store_true', help='list the scenarios and exit')
    parser.add_argument('--clock', choices=('realtime', 'lockstep'),
                        help="the simulator's clock mode (default: the scenario's)")
    parser.add_argument('--record', action=argparse.BooleanOptionalAction, default=True,
                        help='record every topic to RUN_DIR/recording.mcap (default: on)')
    parser.add_argument('--plot', action=argparse.BooleanOptionalAction, default=True,
                        help='plot the recording into RUN_DIR at the end (default: on)')
    parser.add_argument('--headless', action='store_true', help='no live status line')
    parser.add_argument('--domain-id', type=int, metavar='N',
                        help='ROS domain id (default: ROS_DOMAIN_ID, else a free one)')
    parser.add_argument('--run-dir', type=Path, metavar='DIR',
                        help='where logs, recording, plots go (default: '
                             'runs/<timestamp>-<scenario>/)')
    parser.add_argument('--duration', type=float, metavar='S',
                        help="stop after S simulated seconds (default: the scenario's; "
                             "otherwise at the goal's result or Ctrl-C)")
    parser.add_argument('--restart', nargs='+', default=[], metavar='NODE',
                        help=f'restart these nodes when they die (at most {MAX_RESTARTS} '
                             'times each) instead of ending the run')
    parser.add_argument('--composed', action='store_true',
                        help='run the four controller nodes in one process, intra-process '
                             '(cosam_controller.composed): two DDS hops a sample instead of '
                             'four processes in series')
    parser.add_argument('--respawn', action='store_true',
                        help='restart any dead node but the simulator (as --restart)')
    parser.add_argument('--ready-timeout', type=float, default=READY_TIMEOUT, metavar='S',
                        help='give up if the graph is not up after S s (default: %(default)s)')
    parser.add_argument('--stop-timeout', type=float, default=STOP_TIMEOUT, metavar='S',
                        help='SIGKILL nodes still running S s after SIGINT '
                             '(default: %(default)s)')


# -- output ------------------------------------------------------------------------------


class Output:
    """Thread-safe printing of log lines below a live status line (on a terminal)."""

    def __init__(self, live: bool):
        self._lock = threading.Lock()
        self._live = live
        self._status = ''

    def line(self, text: str, stream=None) -> None:
        stream = stream or sys.stdout
        with self._lock:
            if self._live and self._status:
                sys.stdout.write('\r\033[K')
                sys.stdout.flush()
            stream.write(text + '\n')
            stream.flush()
            if self._live and self._status:
                sys.stdout.write(self._status)
                sys.stdout.flush()

    def status(self, text: str) -> None:
        if not self._live:
            return
        with self._lock:
            self._status = text
            sys.stdout.write('\r' + text + '\033[K')
            sys.stdout.flush()

    def end_status(self) -> None:
        with self._lock:
            if self._live and self._status:
                sys.stdout.write('\n')
                sys.stdout.flush()
            self._status = ''


def error_line(out: Output, text: str) -> None:
    out.line(f'cosam run: error: {text}', sys.stderr)


# -- child processes ---------------------------------------------------------------------


def _die_with_parent() -> None:
    """In the child: get SIGKILL when the run script dies (Linux), so no node is orphaned.
    SIGKILL, not SIGTERM: a node that ignores signals must not outlive the run either (the
    run script itself stops its nodes gently, SIGINT first)."""
    try:
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except OSError:
        pass


def exit_description(code: int) -> str:
    """`exit code N` or `killed by SIGNAME`."""
    if code < 0:
        try:
            return f'killed by {signal.Signals(-code).name}'
        except ValueError:
            return f'killed by signal {-code}'
    return f'exit code {code}'


class Child:
    """One node (or the recorder) as a child process whose output is prefixed and logged."""

    def __init__(self, name: str, command: list, env: dict, log_path: Path, out: Output,
                 width: int):
        self.name = name
        self.command = command
        self.env = env
        self.log_path = log_path
        self.out = out
        self.prefix = f'[{name}]'.ljust(width + 3)
        self.last_lines = collections.deque(maxlen=LAST_LINES)
        self.restarts = 0
        self.proc: Optional[subprocess.Popen] = None
        self._reader: Optional[threading.Thread] = None
        self.echo = True
        self.killed = False   # SIGKILLed by the run script while stopping

    def start(self) -> None:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self.proc = subprocess.Popen(
            self.command, env=self.env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=_die_with_parent)
        self._reader = threading.Thread(target=self._read, args=(self.proc,), daemon=True)
        self._reader.start()
        self.out.line(f'started: {self.name} (pid {self.proc.pid}): '
                      f'{" ".join(self.command[1:])}', sys.stderr)

    def _read(self, proc: subprocess.Popen) -> None:
        with open(self.log_path, 'a', encoding='utf-8') as log:
            for raw in proc.stdout:
                text = raw.decode('utf-8', errors='replace').rstrip('\n')
                log.write(text + '\n')
                log.flush()
                self.last_lines.append(text)
                if self.echo:
                    self.out.line(f'{self.prefix}{text}')
        proc.stdout.close()

    def poll(self) -> Optional[int]:
        return None if self.proc is None else self.proc.poll()

    def signal(self, sig: int) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                pass

    def drain(self, timeout: float = 2.0) -> None:
        """Wait for the reader to take the last output (after the process ended)."""
        if self._reader is not None:
            self._reader.join(timeout)


def stop_children(children: list, timeout: float, out: Output) -> None:
    """SIGINT every running child (in the given order), SIGKILL those left after `timeout`."""
    for child in children:
        child.signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    for child in children:
        if child.proc is None:
            continue
        try:
            child.proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            out.line(f'stopping: {child.name} still running {timeout:g} s after SIGINT: '
                     'SIGKILL', sys.stderr)
            child.signal(signal.SIGKILL)
            child.killed = True
            child.proc.wait()
        child.drain()


# -- the monitor node --------------------------------------------------------------------


class Monitor(Node):
    """The run script's node: keeps the latest messages (raw, decoded when looked at), sends
    the goal, checks the nodes' parameters."""

    TOPICS = {
        'clock': ('/clock', Clock),
        'status': ('/cosam/status', ManipulationStatus),
        'contacts': ('/hand/contacts', ContactArray),
        'truth_contacts': ('/sim/ground_truth/contacts', ContactArray),
        'pose': ('/object/pose', PoseStamped),
    }

    def __init__(self, ground_truth: bool, need_pose: bool):
        """Subscribes (raw, best effort) to /clock, /cosam/status, one contact topic (the
        ground truth if `ground_truth`) and, if `need_pose`, /object/pose until released."""
        super().__init__('cosam_run')
        self._raw = {}
        self._raw_subscriptions = {}
        keys = ['clock', 'status', 'truth_contacts' if ground_truth else 'contacts']
        for key in keys + (['pose'] if need_pose else []):
            topic, cls = self.TOPICS[key]
            self._raw_subscriptions[key] = self.create_subscription(
                cls, topic, self._keeper(key), qos_profile_sensor_data, raw=True)
        self.action = ActionClient(self, Manipulate, goal_tool.ACTION)
        self.feedback: Optional[Manipulate.Feedback] = None
        self.result: Optional[Manipulate.Result] = None
        self.goal_future = None
        self.result_future = None
        self.rejected = False
        self.parameter_futures = {}
        self.parameter_clients = {}
        self.parameter_asked = {}   # node -> when it was asked [s, monotonic]

    def release(self, key: str) -> None:
        """Stop listening to `key` (TOPICS) (less work for the run script)."""
        sub = self._raw_subscriptions.pop(key, None)
        if sub is not None:
            self.destroy_subscription(sub)

    def _keeper(self, key: str):
        def keep(data: bytes) -> None:
            self._raw[key] = data
        return keep

    def latest(self, key: str):
        """The latest message of `key` (TOPICS), decoded, or None."""
        data = self._raw.get(key)
        if data is None:
            return None
        return deserialize_message(data, self.TOPICS[key][1])

    def sim_time(self) -> Optional[float]:
        """Latest /clock [s]."""
        clock = self.latest('clock')
        return None if clock is None else clock.clock.sec + 1e-9 * clock.clock.nanosec

    def send_goal(self, goal: Manipulate.Goal) -> None:
        def on_feedback(message) -> None:
            self.feedback = message.feedback

        def on_goal(future) -> None:
            handle = future.result()
            if handle is None or not handle.accepted:
                self.rejected = True
                return
            self.result_future = handle.get_result_async()
            self.result_future.add_done_callback(
                lambda f: setattr(self, 'result', f.result().result))

        self.goal_future = self.action.send_goal_async(goal, feedback_callback=on_feedback)
        self.goal_future.add_done_callback(on_goal)

    def request_parameters(self, node_name: str) -> None:
        """Ask `node_name` for its declared parameter names (answer in parameter_futures)."""
        old = self.parameter_clients.pop(node_name, None)
        if old is not None:
            self.destroy_client(old)
        client = self.create_client(ListParameters, f'/{node_name}/list_parameters')
        if client.service_is_ready():
            self.parameter_clients[node_name] = client
            self.parameter_futures[node_name] = client.call_async(ListParameters.Request())
            self.parameter_asked[node_name] = time.monotonic()
        else:
            self.destroy_client(client)

    def parameter_request_stale(self, node_name: str) -> bool:
        """No answer PARAMETER_RETRY [s, wall] after asking: right after discovery a response
        can be lost while the client's response reader is still being matched; ask again."""
        future = self.parameter_futures.get(node_name)
        return future is not None and not future.done() and \
            time.monotonic() - self.parameter_asked[node_name] > PARAMETER_RETRY


# -- the run -----------------------------------------------------------------------------


def free_domain_id() -> int:
    """A domain id whose first DDS participant port (7410 + 250 d) is free on this host."""
    start = os.getpid() % len(DOMAIN_IDS)
    for i in range(len(DOMAIN_IDS)):
        domain = DOMAIN_IDS[(start + i) % len(DOMAIN_IDS)]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            try:
                sock.bind(('', 7410 + 250 * domain))
            except OSError:
                continue
        return domain
    raise CliError('no free ROS domain id found; pass --domain-id')


def check_nodes_available(scenario: Scenario) -> None:
    """Every node's module (composed: the controller process's) is importable and its
    parameter file exists; CliError naming the first that is not."""
    import importlib.util
    for spec in scenario.nodes:
        module = f'{spec.kind.package}.{spec.kind.module}'
        if scenario.process_of(spec.name) == COMPOSED_PROCESS:
            module = f'{spec.kind.package}.{COMPOSED_MODULE}'
        try:
            found = importlib.util.find_spec(module) is not None
        except ModuleNotFoundError:
            found = False
        if not found:
            raise CliError(f'node {spec.name} is not available: module {module} is not '
                           f'installed (is {spec.kind.package} built? scripts/setup builds '
                           'the workspace)')
        if not spec.config.is_file():
            raise CliError(f'node {spec.name}: parameter file {spec.config} not found')


class Run:
    """One run of a scenario (see the module docstring)."""

    def __init__(self, args: argparse.Namespace, scenario: Scenario, run_dir: Path,
                 domain_id: int):
        self.args = args
        self.scenario = scenario
        self.run_dir = run_dir
        self.domain_id = domain_id
        self.out = Output(live=not args.headless and sys.stdout.isatty())
        self.stop_reason: Optional[str] = None
        self.failure: Optional[str] = None
        self.children: list = []
        self.recorder: Optional[Child] = None
        self.restartable = {scenario.process_of(n) for n in args.restart}
        if args.respawn:
            self.restartable |= {scenario.process_of(n.name) for n in scenario.nodes
                                 if n.name != 'simulator'}
        self.duration = args.duration if args.duration is not None else scenario.duration
        self.ready_at: Optional[float] = None
        self.events: list = []           # (sim time, text) of contact losses and drops
        self.in_contact: dict = {}
        self.dropped_at: Optional[float] = None
        self.recorder_summary = ''
        self.radius = float(scenario.node('simulator').parameters.get(
            'ball_radius', _yaml_ball_radius(scenario))) if scenario.node('simulator') \
            else DEFAULT_BALL_RADIUS

    # signals -------------------------------------------------------------------------

    def on_signal(self, signum: int, frame: object) -> None:
        if self.stop_reason is None:
            self.stop_reason = f'{signal.Signals(signum).name} received'
        else:  # a second Ctrl-C: do not wait for the nodes
            for child in self.children:
                child.signal(signal.SIGKILL)

    # children ------------------------------------------------------------------------

    def child_env(self) -> dict:
        env = dict(os.environ)
        env['ROS_DOMAIN_ID'] = str(self.domain_id)
        env['PYTHONUNBUFFERED'] = '1'
        env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
        env.setdefault('RCUTILS_CONSOLE_OUTPUT_FORMAT', '[{severity}] {message}')
        return env

    def start_children(self) -> None:
        env = self.child_env()
        logs = self.run_dir / 'logs'
        processes = self.scenario.processes(sys.executable)
        width = max(len(name) for name, _ in processes)
        width = max(width, len('recorder')) if self.args.record else width
        if self.args.record:
            command = [sys.executable, '-m', 'cosam_cli', 'record', '--all', '-o',
                       str(self.run_dir / 'recording.mcap')]
            self.recorder = Child('recorder', command, env, logs / 'recorder.log', self.out,
                                  width)
            self.recorder.start()
            self.children.append(self.recorder)
        for name, command in processes:
            child = Child(name, command, env, logs / f'{name}.log', self.out, width)
            child.start()
            self.children.append(child)

    def node_children(self) -> list:
        return [c for c in self.children if c is not self.recorder]

    def check_children(self) -> bool:
        """Restart or report dead children; False when the run must end with an error."""
        for child in self.children:
            code = child.poll()
            if code is None:
                continue
            child.drain()
            if child.name in self.restartable and child.restarts < MAX_RESTARTS:
                child.restarts += 1
                self.out.line(f'restarting: {child.name} died ({exit_description(code)}); '
                              f'restart {child.restarts} of {MAX_RESTARTS}', sys.stderr)
                child.start()
                continue
            tail = '\n'.join(f'  {line}' for line in child.last_lines) or '  (no output)'
            what = 'the recorder' if child is self.recorder else f'node {child.name}'
            self.failure = (f'{what} died ({exit_description(code)}); its last log lines '
                            f'({child.log_path}):\n{tail}')
            return False
        return True

    def stop(self) -> None:
        nodes = self.node_children()
        controllers = set(CONTROLLER_NODES) | {COMPOSED_PROCESS}
        order = [c for c in nodes if c.name in controllers] + \
                [c for c in nodes if c.name not in controllers and c.name != 'simulator'] \
                + [c for c in nodes if c.name == 'simulator']
        stop_children(order, self.args.stop_timeout, self.out)
        for child in order:
            code = child.poll()
            if code not in (0, None, -signal.SIGINT) and not child.killed:
                self.out.line(f'stopping: {child.name} ended with {exit_description(code)}',
                              sys.stderr)
        if self.recorder is not None:
            stop_children([self.recorder], self.args.stop_timeout, self.out)
            lines = [ln for ln in self.recorder.last_lines if ln.startswith('recorded ')]
            self.recorder_summary = lines[-1].split(':', 1)[0].removesuffix(
                f' to {self.run_dir / "recording.mcap"}') if lines else ''

    # watching ------------------------------------------------------------------------

    def watch_contacts(self, monitor: Monitor) -> None:
        contacts = monitor.latest('truth_contacts') or monitor.latest('contacts')
        if contacts is None:
            return None
        t = contacts.header.stamp.sec + 1e-9 * contacts.header.stamp.nanosec
        touching = 0
        for contact in contacts.contacts:
            touching += bool(contact.in_contact)
            before = self.in_contact.get(contact.finger)
            if before and not contact.in_contact:
                self.events.append((t, f'finger {contact.finger} lost contact'))
            elif before is False and contact.in_contact:
                self.events.append((t, f'finger {contact.finger} touched again'))
            self.in_contact[contact.finger] = bool(contact.in_contact)
        if touching < 2 and self.dropped_at is None and contacts.contacts:
            self.dropped_at = t
            self.events.append((t, f'ball dropped ({touching} finger(s) in contact)'))

    def quality_from_contacts(self, monitor: Monitor) -> Optional[float]:
        contacts = monitor.latest('truth_contacts') or monitor.latest('contacts')
        if contacts is None or len(contacts.contacts) != 3:
            return None
        points = np.array([[c.point_world.x, c.point_world.y, c.point_world.z]
                           for c in contacts.contacts])
        return grasp_quality(points, self.radius)

    def status_text(self, monitor: Monitor) -> str:
        t = monitor.sim_time()
        parts = [f't {t:8.3f} s' if t is not None else 't -']
        status = monitor.latest('status')
        if status is not None:
            parts += [f'object error {1e3 * status.position_error:6.2f} mm '
                      f'{math.degrees(status.orientation_error):5.2f} deg',
                      f'quality {status.grasp_quality:.3f}',
                      f'margin {status.friction_margin:.3f} N',
                      f'{_state_name(status.state)} {100 * status.progress:3.0f}%']
        else:
            quality = self.quality_from_contacts(monitor)
            parts.append('quality ' + (f'{quality:.3f} (contacts)' if quality is not None
                                       else '-'))
            parts.append('no /cosam/status')
        if self.dropped_at is not None:
            parts.append(f'DROPPED at {self.dropped_at:.3f} s')
        return ' | '.join(parts)

    # the main loop -------------------------------------------------------------------

    def execute(self) -> int:
        """Start, wait for ready, send the goal, watch, stop, summarise; the exit status."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / 'scenario.yaml').write_text(_scenario_yaml(self.scenario, self.args))
        os.environ['ROS_DOMAIN_ID'] = str(self.domain_id)
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        previous = {s: signal.signal(s, self.on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        simulator = self.scenario.node('simulator')
        ground_truth = simulator is not None and simulator.parameters.get(
            'publish_ground_truth', True) is not False
        goal = self.scenario.goal
        monitor = Monitor(ground_truth, goal is not None and goal.relative)
        started = time.monotonic()
        self.out.line(f'run: scenario {self.scenario.name} on ROS domain {self.domain_id} '
                      f'(export ROS_DOMAIN_ID={self.domain_id} to talk to it); run folder '
                      f'{self.run_dir}', sys.stderr)
        try:
            self.start_children()
            self.loop(monitor, started)
        finally:
            self.out.end_status()
            self.stop()
            monitor.destroy_node()
            rclpy.try_shutdown()
            for s, handler in previous.items():
                signal.signal(s, handler)
        return self.finish(time.monotonic() - started)

    def loop(self, monitor: Monitor, started: float) -> None:
        next_graph = 0.0
        next_line = time.monotonic() + STATUS_LINE_PERIOD
        checked_parameters = set()
        goal_sent = False
        while self.stop_reason is None and self.failure is None:
            rclpy.spin_once(monitor, timeout_sec=TICK)
            now = time.monotonic()
            if not self.check_children():
                break
            if self.ready_at is None:
                if now < next_graph:
                    continue
                next_graph = now + GRAPH_PERIOD
                self.check_parameters(monitor, checked_parameters)
                missing = missing_conditions(monitor, self.scenario, self.args.record)
                if self.scenario.node('simulator') is not None and monitor.sim_time() is None:
                    # Data must flow too: the summary's simulated time starts here.
                    missing.append('no /clock heard from the simulator yet')
                if missing:
                    if now - started > self.args.ready_timeout:
                        self.failure = (f'the graph is not up after '
                                        f'{self.args.ready_timeout:g} s: ' + '; '.join(missing))
                    continue
                if self.scenario.goal is not None and not monitor.action.server_is_ready():
                    continue
                self.ready_at = now
                names = ', '.join(n.name for n in self.scenario.nodes)
                self.out.line(f'ready: {len(self.scenario.nodes)} node(s) up ({names}) in '
                              f'{now - started:.1f} s', sys.stderr)
            if not goal_sent and self.scenario.goal is not None:
                goal_sent = self.send_goal(monitor)
                continue
            self.watch_contacts(monitor)
            text = self.status_text(monitor)
            self.out.status(text)
            if not self.args.headless and not sys.stdout.isatty() and now >= next_line:
                next_line = now + STATUS_LINE_PERIOD
                self.out.line(f'status: {text}')
            t = monitor.sim_time()
            if self.duration is not None and t is not None and t >= self.duration:
                self.stop_reason = f'{self.duration:g} s simulated'
            if monitor.rejected:
                self.stop_reason = 'goal rejected'
            elif monitor.result is not None:
                self.stop_reason = 'goal finished'
        self.final_status = monitor.latest('status')
        self.final_quality = self.quality_from_contacts(monitor)
        self.final_time = monitor.sim_time()
        self.result = monitor.result
        self.rejected = monitor.rejected

    def check_parameters(self, monitor: Monitor, checked: set) -> None:
        """Every parameter override of the scenario is declared by its node (a misspelt
        one would be ignored silently by rclpy)."""
        for spec in self.scenario.nodes:
            if spec.name in checked or not spec.parameters:
                continue
            future = monitor.parameter_futures.get(spec.name)
            if future is None or monitor.parameter_request_stale(spec.name):
                monitor.request_parameters(spec.name)
                continue
            if not future.done():
                continue
            checked.add(spec.name)
            declared = set(future.result().result.names) if future.result() else set()
            unknown = sorted(set(spec.parameters) - declared)
            if unknown:
                self.failure = (f'scenario {self.scenario.name}: node {spec.name} has no '
                                f'parameter {", ".join(unknown)} (it declares: '
                                f'{", ".join(sorted(declared))})')

    def send_goal(self, monitor: Monitor) -> bool:
        """Send the scenario's goal once the pose it is relative to is known."""
        g = self.scenario.goal
        current = None
        if g.relative:
            current = monitor.latest('pose')
            if current is None:
                if time.monotonic() - self.ready_at > self.args.ready_timeout:
                    self.failure = 'no object pose on /object/pose to place the goal'
                return False
        goal = goal_tool.make_goal(g.position, g.rpy, g.duration, g.frame, current)
        monitor.release('pose')
        self.out.line(f'goal: {goal_tool.target_text(goal)}', sys.stderr)
        monitor.send_goal(goal)
        self.goal = goal
        return True

    # the end -------------------------------------------------------------------------

    def finish(self, wall: float) -> int:
        """Plots, summary (printed and in RUN_DIR/summary.txt); the exit status."""
        if self.failure:
            error_line(self.out, self.failure)
        plots, notes = [], []
        recording = self.run_dir / 'recording.mcap'
        if self.args.record and self.args.plot and self.ready_at is not None \
                and recording.exists():
            from .plot import plot_recording
            try:
                plots, notes = plot_recording(recording, self.run_dir)
            except CliError as exc:
                notes = [f'plots failed: {exc}']
        lines = self.summary_lines(wall, recording, plots, notes)
        text = '\n'.join(lines)
        print(text, flush=True)
        with open(self.run_dir / 'summary.txt', 'w', encoding='utf-8') as f:
            f.write(text + '\n')
        status = self.exit_status()
        with open(self.run_dir / 'summary.json', 'w', encoding='utf-8') as f:
            json.dump(self.summary_record(wall, status), f, indent=2)
            f.write('\n')
        return status

    def exit_status(self) -> int:
        """0: as expected; 1: the run failed; 3: the goal ended otherwise than expected."""
        if self.failure:
            return 1
        g = self.scenario.goal
        if g is not None and self.result is not None and \
                RESULT_NAMES.get(self.result.code) not in g.expect:
            return 3
        return 0

    def summary_record(self, wall: float, status: int) -> dict:
        """The summary for programs (RUN_DIR/summary.json): SI units, null when unknown."""
        result = getattr(self, 'result', None)
        final = getattr(self, 'final_status', None)
        return {
            'scenario': self.scenario.name,
            'exit_status': status,
            'failure': self.failure,
            'stop_reason': self.stop_reason,
            'simulated_time': getattr(self, 'final_time', None),     # [s]
            'wall_time': wall,                                         # [s]
            'result': None if result is None else {
                'code': RESULT_NAMES.get(result.code, str(result.code)),
                'reason': result.reason,
                'position_error': result.position_error,               # [m]
                'orientation_error': result.orientation_error,         # [rad]
                'grasp_quality': result.grasp_quality},
            'final_status': None if final is None else {
                'state': _state_name(final.state), 'reason': final.reason,
                'position_error': final.position_error,                # [m]
                'orientation_error': final.orientation_error,          # [rad]
                'friction_margin': final.friction_margin},             # [N]
            'grasp_quality_from_contacts': getattr(self, 'final_quality', None),
            'dropped_at': self.dropped_at,                             # [s] sim, or null
            'contact_events': [{'time': t, 'event': e} for t, e in self.events],
        }

    def summary_lines(self, wall: float, recording: Path, plots: list, notes: list) -> list:
        sim = getattr(self, 'final_time', None)
        mode = self.args.clock or self.scenario.node('simulator').parameters.get(
            'clock_mode', '') if self.scenario.node('simulator') else ''
        lines = [f'summary: scenario {self.scenario.name}, '
                 + (f'{sim:.3f} s simulated' if sim is not None else 'no simulated time')
                 + (f' ({mode})' if mode else '') + f', {wall:.1f} s wall; stopped: '
                 + (self.stop_reason or 'error')]
        if self.scenario.goal is not None:
            if getattr(self, 'rejected', False):
                lines.append('  result: goal rejected')
            elif getattr(self, 'result', None) is not None:
                lines.append('  ' + goal_tool.result_text(self.result))
            else:
                lines.append('  result: none (stopped before the goal finished)')
        status = getattr(self, 'final_status', None)
        if status is not None:
            lines.append(f'  final object error: {1e3 * status.position_error:.2f} mm, '
                         f'{math.degrees(status.orientation_error):.2f} deg; grasp quality '
                         f'{status.grasp_quality:.3f}; friction margin '
                         f'{status.friction_margin:.3f} N ({_state_name(status.state)}'
                         + (f': {status.reason}' if status.reason else '') + ')')
        quality = getattr(self, 'final_quality', None)
        if quality is not None:
            lines.append(f'  grasp quality from the contacts: {quality:.3f} of the optimum')
        drops = f'ball dropped at {self.dropped_at:.3f} s' \
            if self.dropped_at is not None else 'no drop'
        lost = [f'{t:.3f} s {text}' for t, text in self.events if 'dropped' not in text]
        lines.append(f'  drops: {drops}' + (f'; contact events: {", ".join(lost)}'
                                            if lost else ''))
        if self.args.record:
            lines.append(f'  recording: {recording}'
                         + (f' ({self.recorder_summary})' if self.recorder_summary else ''))
        for path in plots:
            lines.append(f'  plot: {path}')
        for note in notes:
            lines.append(f'  note: {note}')
        lines.append(f'  logs: {self.run_dir / "logs"}')
        return lines


def _state_name(state: int) -> str:
    names = {ManipulationStatus.IDLE: 'IDLE', ManipulationStatus.EXECUTING: 'EXECUTING',
             ManipulationStatus.SAFE_HOLD: 'SAFE_HOLD',
             ManipulationStatus.SUCCEEDED: 'SUCCEEDED', ManipulationStatus.ABORTED: 'ABORTED'}
    return names.get(state, f'state {state}')


def _yaml_ball_radius(scenario: Scenario) -> float:
    try:
        data = yaml.safe_load(scenario.node('simulator').config.read_text())
        return float(data['simulator']['ros__parameters']['ball_radius'])
    except (OSError, KeyError, TypeError, ValueError, yaml.YAMLError):
        return DEFAULT_BALL_RADIUS


def _scenario_yaml(scenario: Scenario, args: argparse.Namespace) -> str:
    """The scenario as run (overrides of the command line applied), for the run folder."""
    data = {'scenario': scenario.name, 'source': str(scenario.path),
            'description': scenario.description,
            'nodes': {n.name: {'command': ' '.join(n.command('python')),
                               'parameters': n.parameters} for n in scenario.nodes}}
    if scenario.composed:
        data['composed'] = {'process': COMPOSED_PROCESS,
                            'command': ' '.join(scenario.composed_command('python'))}
    if scenario.goal is not None:
        g = scenario.goal
        data['goal'] = {'position': list(g.position), 'rpy': list(g.rpy),
                        'relative': g.relative, 'duration': g.duration, 'frame': g.frame,
                        'expect': list(g.expect)}
    duration = args.duration if args.duration is not None else scenario.duration
    if duration is not None:
        data['duration'] = duration
    return yaml.safe_dump(data, sort_keys=False)


def prepare(args: argparse.Namespace) -> Scenario:
    """The scenario with the command line's overrides; CliError on bad input."""
    scenario = load_scenario(args.scenario)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f'--duration must be a positive number of seconds, got {args.duration}')
    for value, name in ((args.ready_timeout, '--ready-timeout'),
                        (args.stop_timeout, '--stop-timeout')):
        if not (math.isfinite(value) and value > 0):
            raise CliError(f'{name} must be positive, got {value}')
    if args.domain_id is not None and args.domain_id not in DOMAIN_IDS and args.domain_id != 0:
        raise CliError(f'--domain-id must be in 0..101, got {args.domain_id}')
    names = {n.name for n in scenario.nodes} | ({COMPOSED_PROCESS} if args.composed else set())
    for name in args.restart:
        if name not in names:
            raise CliError(f'--restart {name}: not a node of scenario {scenario.name} '
                           f'({", ".join(sorted(names))})')
    simulator = scenario.node('simulator')
    if args.clock:
        if simulator is None:
            raise CliError(f'--clock: scenario {scenario.name} starts no simulator')
        simulator.parameters['clock_mode'] = args.clock
    if scenario.goal is not None and scenario.node('planner') is None:
        raise CliError(f'scenario {scenario.name} sends a goal but starts no planner')
    for spec in scenario.nodes:
        if spec.name != 'simulator':
            spec.parameters.setdefault('use_sim_time', True)
    if args.composed:
        scenario.compose()
    check_nodes_available(scenario)
    return scenario


def run(args: argparse.Namespace) -> int:
    """`cosam run`: the exit status (0 ok, 1 error or a node died, 3 unexpected result)."""
    if args.list:
        for name in available_scenarios():
            print(f'{name}: {load_scenario(name).description}')
        return 0
    scenario = prepare(args)
    domain_id = args.domain_id
    if domain_id is None:
        env_id = os.environ.get('ROS_DOMAIN_ID', '')
        domain_id = int(env_id) if env_id.isdigit() else free_domain_id()
    run_dir = args.run_dir
    if run_dir is None:
        stamp = datetime.datetime.now().strftime('%Y%m%d-%H%M%S')
        run_dir = REPO / 'runs' / f'{stamp}-{scenario.name}'
    if (run_dir / 'recording.mcap').exists() and args.record:
        raise CliError(f'{run_dir} already holds a recording; choose another --run-dir')
    if shutil.which(sys.executable) is None and not Path(sys.executable).exists():
        raise CliError('cannot find the Python interpreter to start the nodes')
    return Run(args, scenario, run_dir, domain_id).execute()


def main(argv: Optional[list] = None) -> int:
    """`python -m cosam_cli.run ARGS`."""
    parser = argparse.ArgumentParser(prog='cosam run', description=__doc__.splitlines()[0])
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return run(args)
    except CliError as exc:
        print(f'cosam run: error: {exc}', file=sys.stderr)
        return 1


if __name__ == '__main__':
    sys.exit(main())
