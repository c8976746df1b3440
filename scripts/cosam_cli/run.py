"""`scripts/run` (= `cosam run`): start the node graph of a scenario, send its goal, watch it,
record it, stop it, summarise it.

The run's model (`--model FILE`, else cosam_description's model file, with the scenario's
`model:` values) is written to RUN_DIR/model.yaml and every node gets `model_file:=` that
file; a bad model is one line and exit status 2, before anything starts. Each node is a child
process (`python -m pkg.module --ros-args --params-file ... -p ...`, `supervision`). The run is
ready when the graph is up (graphcheck) and the simulator's /clock is heard; then the goal is
sent and the live status line shows the latest status (`monitor`). A child that dies ends the
run with an error naming it (unless it may be restarted), and so does a node that publishes
another model than the run's on /cosam/model; Ctrl-C or SIGTERM stops every child (SIGINT,
then SIGKILL after --stop-timeout) and the run exits 0. At the end: plots and the summary
(`summary`).
"""

import argparse
import datetime
import math
import os
from pathlib import Path
import shutil
import signal
import sys
import time
from typing import Optional

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
import yaml

from cosam_core.exceptions import InvalidInputError
from cosam_core.model import Model, dump_model
from cosam_description import MODEL_FILE as DEFAULT_MODEL_FILE
from cosam_ros import topics

from . import goal as goal_tool
from .discovery import DOMAIN_IDS, domain_in_use
from .graph import CliError
from .graphcheck import missing_conditions
from .monitor import Monitor, Watch
from .record import serve_ready
from .scenario import (
    COMPOSED_PROCESS,
    DEFAULT_SCENARIO,
    REPO,
    Scenario,
    available_scenarios,
    load_scenario,
)
from .summary import RunReport, plot_run, render_run, write_summary
from .supervision import (
    MAX_RESTARTS,
    Output,
    Supervisor,
    check_nodes_available,
    error_line,
)

READY_TIMEOUT = 120.0  # [s] wall: hang guard for the graph to come up
STOP_TIMEOUT = 10.0  # [s] wall: SIGINT to SIGKILL
GRAPH_PERIOD = 0.5  # [s] wall between readiness checks
TICK = 0.1  # [s] wall between status updates (and takes of the samples)
STATUS_LINE_PERIOD = 5.0  # [s] wall between status lines when not on a terminal
EXIT_BAD_MODEL = 2  # the exit status of a bad model (scenario model: or --model FILE)
MODEL_FILE_NAME = 'model.yaml'  # the run's model, in the run folder


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `cosam run` / `scripts/run`."""
    parser.add_argument(
        '--scenario',
        default=DEFAULT_SCENARIO,
        metavar='NAME',
        help='scenario in scripts/scenarios/ or a YAML path (default: %(default)s)',
    )
    parser.add_argument('--list', action='store_true', help='list the scenarios and exit')
    parser.add_argument(
        '--model',
        type=Path,
        metavar='FILE',
        help="model file (object, grasp limits) the scenario's model: values "
        "apply to (default: cosam_description's config/model.yaml)",
    )
    parser.add_argument(
        '--clock',
        choices=('realtime', 'lockstep'),
        help="the simulator's clock mode (default: the scenario's)",
    )
    parser.add_argument(
        '--record',
        action=argparse.BooleanOptionalAction,
        default=True,
        help='record every topic to RUN_DIR/recording.mcap (default: on)',
    )
    parser.add_argument(
        '--plot',
        action=argparse.BooleanOptionalAction,
        default=True,
        help='plot the recording into RUN_DIR at the end (default: on)',
    )
    parser.add_argument(
        '--viz',
        action=argparse.BooleanOptionalAction,
        default=True,
        help='start the scene node (cosam_viz: /cosam/scene, the 3D scene, recorded) with a '
        'simulator (default: on)',
    )
    parser.add_argument(
        '--render',
        action='store_true',
        help='at the end, render the recording into RUN_DIR/scene.mp4 and a frame strip '
        'RUN_DIR/scene.png (cosam render; default: off)',
    )
    parser.add_argument('--headless', action='store_true', help='no live status line')
    parser.add_argument(
        '--domain-id',
        type=int,
        metavar='N',
        help='ROS domain id (default: ROS_DOMAIN_ID, else a free one)',
    )
    parser.add_argument(
        '--run-dir',
        type=Path,
        metavar='DIR',
        help='where logs, recording, plots go (default: runs/<timestamp>-<scenario>/)',
    )
    parser.add_argument(
        '--duration',
        type=float,
        metavar='S',
        help="stop after S simulated seconds (default: the scenario's; "
        "otherwise at the goal's result or Ctrl-C)",
    )
    parser.add_argument(
        '--restart',
        nargs='+',
        default=[],
        metavar='NODE',
        help=f'restart these nodes when they die (at most {MAX_RESTARTS} '
        'times each) instead of ending the run',
    )
    parser.add_argument(
        '--composed',
        action='store_true',
        help='run the four controller nodes in one process, intra-process '
        '(cosam_controller.composed): two DDS hops a sample instead of '
        'four processes in series',
    )
    parser.add_argument(
        '--respawn',
        action='store_true',
        help='restart any dead node but the simulator (as --restart)',
    )
    parser.add_argument(
        '--ready-timeout',
        type=float,
        default=READY_TIMEOUT,
        metavar='S',
        help='give up if the graph is not up after S s (default: %(default)s)',
    )
    parser.add_argument(
        '--stop-timeout',
        type=float,
        default=STOP_TIMEOUT,
        metavar='S',
        help='SIGKILL nodes still running S s after SIGINT (default: %(default)s)',
    )


def free_domain_id() -> int:
    """A domain id no DDS participant on this host holds (`discovery.domain_in_use`)."""
    start = os.getpid() % len(DOMAIN_IDS)
    for i in range(len(DOMAIN_IDS)):
        domain = DOMAIN_IDS[(start + i) % len(DOMAIN_IDS)]
        if not domain_in_use(domain):
            return domain
    raise CliError('no free ROS domain id found; pass --domain-id')


class Run:
    """One run of a scenario (see the module docstring)."""

    def __init__(
        self,
        args: argparse.Namespace,
        scenario: Scenario,
        run_dir: Path,
        domain_id: int,
        model: Model,
    ):
        self.args = args
        self.scenario = scenario
        self.run_dir = run_dir
        self.domain_id = domain_id
        self.model = model
        self.out = Output(live=not args.headless and sys.stdout.isatty())
        self.stop_reason: Optional[str] = None
        self.failure: Optional[str] = None
        restartable = {scenario.process_of(n) for n in args.restart}
        if args.respawn:
            restartable |= {
                scenario.process_of(n.name) for n in scenario.nodes if n.name != 'simulator'
            }
        self.supervisor = Supervisor(run_dir, domain_id, self.out, restartable, args.stop_timeout)
        self.duration = args.duration if args.duration is not None else scenario.duration
        self.started: Optional[float] = None  # [s, monotonic] the run's start
        self.ready_at: Optional[float] = None  # [s, monotonic]
        self.done_at: Optional[float] = None  # [s, monotonic] the watch loop ended
        self.sim_at_ready: Optional[float] = None  # [s] simulated, at ready
        self.timeouts_at_ready = 0  # lockstep samples advanced without a command by then
        self.watch = Watch(model.object)
        self.goal = None

    def on_signal(self, signum: int, frame: object) -> None:
        if self.stop_reason is None:
            self.stop_reason = f'{signal.Signals(signum).name} received'
        else:  # a second Ctrl-C: do not wait for the nodes
            self.supervisor.kill()

    def execute(self) -> int:
        """Start, wait for ready, send the goal, watch, stop, summarise; the exit status."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        # An absolute path: the nodes may resolve a relative one elsewhere.
        self.scenario.model_file = dump_model(self.model, self.run_dir / MODEL_FILE_NAME).resolve()
        (self.run_dir / 'scenario.yaml').write_text(
            _scenario_yaml(self.scenario, self.args, self.model)
        )
        os.environ['ROS_DOMAIN_ID'] = str(self.domain_id)
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        previous = {s: signal.signal(s, self.on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        simulator = self.scenario.node('simulator')
        ground_truth = (
            simulator is not None
            and simulator.parameters.get('publish_ground_truth', True) is not False
        )
        goal = self.scenario.goal
        monitor = Monitor(ground_truth, goal is not None and goal.relative, self.model)
        executor = SingleThreadedExecutor()
        executor.add_node(monitor)
        started = self.started = time.monotonic()
        self.out.line(
            f'run: scenario {self.scenario.name} on ROS domain {self.domain_id} '
            f'(export ROS_DOMAIN_ID={self.domain_id} to talk to it); run folder '
            f'{self.run_dir}',
            sys.stderr,
        )
        try:
            self.supervisor.start(self.scenario.processes(sys.executable), self.args.record)
            self.loop(monitor, executor, started)
            self.done_at = time.monotonic()
            self.take(monitor)
            self.watch.watch_contacts(monitor)
            self.stopping_line(monitor)
            report = self.report(monitor)
        finally:
            self.out.end_status()
            self.supervisor.stop()
            executor.shutdown()
            monitor.destroy_node()
            rclpy.try_shutdown()
            for s, handler in previous.items():
                signal.signal(s, handler)
        report.recorder_summary = self.supervisor.recorder_summary
        report.wall = time.monotonic() - started
        return self.finish(report)

    def loop(self, monitor: Monitor, executor: SingleThreadedExecutor, started: float) -> None:
        """Every TICK: `executor` runs what is ready (the action's answers, the parameter
        clients, the latched topics), the samples are taken, the children checked, the graph
        until ready, then the watch and the status line."""
        next_graph = 0.0
        next_line = time.monotonic() + STATUS_LINE_PERIOD
        next_tick = time.monotonic()
        checked_parameters = set()
        goal_sent = False
        while self.stop_reason is None and self.failure is None:
            time.sleep(max(0.0, next_tick - time.monotonic()))
            now = time.monotonic()
            next_tick = max(next_tick + TICK, now)
            serve_ready(executor)
            self.take(monitor)
            failure = self.supervisor.check() or monitor.model_mismatch()
            if failure:
                self.failure = failure
                break
            if self.ready_at is None:
                if now < next_graph:
                    continue
                next_graph = now + GRAPH_PERIOD
                self.check_parameters(monitor, checked_parameters)
                missing = missing_conditions(
                    monitor, self.scenario, self.args.record, (topics.MODEL,)
                )
                if self.scenario.node('simulator') is not None and monitor.sim_time() is None:
                    # Data must flow too: the summary's simulated time starts here.
                    missing.append('no /clock heard from the simulator yet')
                controlled = any(
                    self.scenario.node(name) is not None
                    for name in ('compliant_motion_control', 'controller')
                )
                if (
                    controlled
                    and self.scenario.node('simulator') is not None
                    and monitor.latest('status') is None
                ):
                    # The loop is closed only once the controller answered a sample: before,
                    # a lockstep simulator may still advance sample 0 on its timeout.
                    missing.append('no /cosam/status heard from the controller yet')
                if missing:
                    if now - started > self.args.ready_timeout:
                        self.failure = (
                            f'the graph is not up after '
                            f'{self.args.ready_timeout:g} s: ' + '; '.join(missing)
                        )
                    continue
                if self.scenario.goal is not None and not monitor.action.server_is_ready():
                    continue
                self.ready_at = now
                self.sim_at_ready = monitor.sim_time()
                self.timeouts_at_ready = monitor.lockstep.total
                names = ', '.join(n.name for n in self.scenario.nodes)
                self.out.line(
                    f'ready: {len(self.scenario.nodes)} node(s) up ({names}) in '
                    f'{now - started:.1f} s',
                    sys.stderr,
                )
            if not goal_sent and self.scenario.goal is not None:
                goal_sent = self.send_goal(monitor)
                continue
            self.watch.watch_contacts(monitor)
            text = self.watch.status_text(monitor)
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

    def take(self, monitor: Monitor) -> None:
        """The samples since the last tick; contact events are watched from ready on."""
        monitor.take()
        if self.ready_at is None:
            monitor.contact_samples.clear()

    def stopping_line(self, monitor: Monitor) -> None:
        """`stopping: <why> at <t> s simulated, <w> s after ready`: the watch loop's end."""
        t = monitor.sim_time()
        why = self.stop_reason or ('error' if self.failure else 'done')
        where = f' at {t:.3f} s simulated' if t is not None else ''
        after = (
            f', {self.done_at - self.ready_at:.1f} s after ready'
            if self.ready_at is not None
            else ''
        )
        self.out.line(f'stopping: {why}{where}{after}', sys.stderr)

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
            monitor.parameters_answered(spec.name)
            declared = set(future.result().result.names) if future.result() else set()
            unknown = sorted(set(spec.parameters) - declared)
            if unknown:
                self.failure = (
                    f'scenario {self.scenario.name}: node {spec.name} has no '
                    f'parameter {", ".join(unknown)} (it declares: '
                    f'{", ".join(sorted(declared))})'
                )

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

    def report(self, monitor: Monitor) -> RunReport:
        """What the run ended with, as the monitor last saw it (the recorder's summary and
        the wall time are added once the children are stopped)."""
        simulator = self.scenario.node('simulator')
        mode = (
            self.args.clock or simulator.parameters.get('clock_mode', '')
            if simulator is not None
            else ''
        )
        lockstep = monitor.lockstep
        return RunReport(
            scenario=self.scenario,
            run_dir=self.run_dir,
            clock=mode,
            record=self.args.record,
            wall=0.0,
            model=self.model,
            model_file=self.scenario.model_file,
            stop_reason=self.stop_reason,
            failure=self.failure,
            result=monitor.result,
            rejected=monitor.rejected,
            final_status=monitor.latest('status'),
            final_quality=self.watch.quality_from_contacts(monitor),
            final_time=monitor.sim_time(),
            dropped_at=self.watch.dropped_at,
            events=list(self.watch.events),
            contact_samples_missed=self.watch.samples_missed,
            lockstep_timeouts=lockstep.total if lockstep.heard else None,
            lockstep_timeouts_before_ready=self.timeouts_at_ready
            if self.ready_at is not None
            else lockstep.total,
            command_timing=monitor.command_timing,
            model_nodes=sorted(n for n, d in monitor.model_differences.items() if not d),
            wall_to_ready=None if self.ready_at is None else self.ready_at - self.started,
            wall_to_done=None if self.done_at is None else self.done_at - self.started,
            simulated_time_at_ready=self.sim_at_ready,
        )

    def finish(self, report: RunReport) -> int:
        """Plots, summary (printed and in RUN_DIR/summary.txt, .json); the exit status."""
        if report.failure:
            error_line(self.out, report.failure)
        plots, notes = [], []
        if (
            self.args.record
            and self.args.plot
            and self.ready_at is not None
            and report.recording.exists()
        ):
            plots, notes = plot_run(report)
        if self.args.record and self.args.render and report.recording.exists():
            self.out.line(f'render: {report.recording}', sys.stderr)
            videos, render_notes = render_run(report)
            plots, notes = plots + videos, notes + render_notes
        return write_summary(report, plots, notes)


def _scenario_yaml(scenario: Scenario, args: argparse.Namespace, model: Model) -> str:
    """The scenario as run (overrides of the command line applied), for the run folder."""
    data = {
        'scenario': scenario.name,
        'source': str(scenario.path),
        'description': scenario.description,
        'nodes': {
            n.name: {
                'command': ' '.join(n.command('python', scenario.model_file)),
                'parameters': n.parameters,
            }
            for n in scenario.nodes
        },
    }
    if scenario.composed:
        data['composed'] = {
            'process': COMPOSED_PROCESS,
            'command': ' '.join(scenario.composed_command('python')),
        }
    data['model'] = {
        'file': str(scenario.model_file),
        'base': str(args.model or DEFAULT_MODEL_FILE),
        'overrides': scenario.model or {},
        'fingerprint': model.fingerprint,
    }
    if scenario.goal is not None:
        g = scenario.goal
        data['goal'] = {
            'position': list(g.position),
            'rpy': list(g.rpy),
            'relative': g.relative,
            'duration': g.duration,
            'frame': g.frame,
            'expect': list(g.expect),
        }
    duration = args.duration if args.duration is not None else scenario.duration
    if duration is not None:
        data['duration'] = duration
    return yaml.safe_dump(data, sort_keys=False)


def prepare(args: argparse.Namespace) -> Scenario:
    """The scenario with the command line's overrides; CliError on bad input."""
    scenario = load_scenario(args.scenario)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise CliError(f'--duration must be a positive number of seconds, got {args.duration}')
    for value, name in (
        (args.ready_timeout, '--ready-timeout'),
        (args.stop_timeout, '--stop-timeout'),
    ):
        if not (math.isfinite(value) and value > 0):
            raise CliError(f'{name} must be positive, got {value}')
    if args.domain_id is not None and args.domain_id not in DOMAIN_IDS and args.domain_id != 0:
        raise CliError(f'--domain-id must be in 0..101, got {args.domain_id}')
    names = {n.name for n in scenario.nodes} | ({COMPOSED_PROCESS} if args.composed else set())
    for name in args.restart:
        if name not in names:
            raise CliError(
                f'--restart {name}: not a node of scenario {scenario.name} '
                f'({", ".join(sorted(names))})'
            )
    simulator = scenario.node('simulator')
    if args.clock:
        if simulator is None:
            raise CliError(f'--clock: scenario {scenario.name} starts no simulator')
        simulator.parameters['clock_mode'] = args.clock
    if scenario.goal is not None and scenario.node('planner') is None:
        raise CliError(f'scenario {scenario.name} sends a goal but starts no planner')
    if args.render and not args.record:
        raise CliError('--render renders the recording: it needs --record')
    for spec in scenario.nodes:
        if spec.name != 'simulator':
            spec.parameters.setdefault('use_sim_time', True)
    scenario.match_pose_sources()
    if args.composed:
        scenario.compose()
    scenario.set_viewer(args.viz)
    check_nodes_available(scenario)
    return scenario


def run(args: argparse.Namespace) -> int:
    """`cosam run`: the exit status (0 ok, 1 error or a node died, 2 a bad model, 3 an
    unexpected result)."""
    if args.list:
        for name in available_scenarios():
            print(f'{name}: {load_scenario(name).description}')
        return 0
    scenario = prepare(args)
    try:
        model = scenario.build_model(args.model)
    except InvalidInputError as error:
        print(f'cosam run: error: {error}', file=sys.stderr)
        return EXIT_BAD_MODEL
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
    return Run(args, scenario, run_dir, domain_id, model).execute()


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
