"""The run script (`scripts/run`) with the simulator-only scenario in lockstep on an isolated
domain: ready, recording, clean stop on SIGINT; a killed node ends the run with an error naming
it, or is restarted with --restart; bad scenarios and options are one-line errors. The run's
model: built from the scenario's `model:` values, written to the run folder, handed to every
node in both process layouts, recorded; a bad model is exit 2 before anything starts; a node
with another model ends the run. The lockstep check: samples the simulator advanced without a
command are counted in the summary."""

import argparse
import json
import os
from pathlib import Path
import signal

from mcap_ros2.reader import read_ros2_messages
import pytest
from rosbags.highlevel import AnyReader
from runutil import child_pid, run_script, wait_ready
from std_msgs.msg import String
from toolutil import TIMEOUT, log_text, messages_by_topic, read_records
import yaml

from cosam_cli.graph import CliError
from cosam_cli.main import main
from cosam_cli.monitor import LockstepCount, Watch
from cosam_cli.run import EXIT_BAD_MODEL, add_arguments, prepare
from cosam_cli.scenario import (
    COMPOSED_PROCESS,
    CONTROLLER_NODES,
    MODEL_FILE,
    NODES,
    VIEWER,
    available_scenarios,
    load_scenario,
)
from cosam_cli.summary import (
    RunReport,
    command_timing_line,
    command_timing_summary,
    lockstep_line,
)
from cosam_core.model import dump_model, load_model
from cosam_ros import topics
from cosam_ros.model import model_message, parse_model_message
from cosam_sim.command_timing import CommandTimingReport
import graphutil
from rosutil import wait_for

SIM_TOPICS = [
    '/clock',
    '/hand/contacts',
    '/hand/joint_states',
    '/object/pose',
    '/sim/ground_truth/contacts',
    '/sim/ground_truth/object_pose',
]


def test_every_scenario_file_parses():
    names = available_scenarios()
    for required in (
        'paper_s5',
        'example1_baseline',
        'example1_cosam',
        'spin_locked',
        'hold',
        'sim_only',
        'egg',
        'capsule',
        'rounded_box',
    ):
        assert required in names
    for name in names:
        scenario = load_scenario(name)
        assert scenario.nodes and all(n.name in NODES for n in scenario.nodes), name
        if scenario.goal is not None:
            assert scenario.node('planner') is not None, name
        assert scenario.build_model().object.bounding_radius > 0.0, name  # model: values check
    s5 = load_scenario('paper_s5')
    assert s5.goal.position == (0.0, 0.0, 0.1) and s5.goal.relative
    assert [n.name for n in s5.nodes] == [n for n in NODES if n != VIEWER]


@pytest.mark.parametrize('composed', [[], ['--composed']], ids=['separate', 'composed'])
def test_the_scene_node_runs_with_a_simulator_unless_no_viz(tmp_path, composed):
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    scenario = prepare(parser.parse_args(composed))
    scenario.model_file = tmp_path / 'model.yaml'
    processes = dict(scenario.processes('python'))
    command = processes[VIEWER]
    assert command[:3] == ['python', '-m', 'cosam_viz.scene_node']
    assert f'{VIEWER}:{MODEL_FILE}:={scenario.model_file}' in command
    assert f'{VIEWER}:use_sim_time:=true' in command
    assert VIEWER not in dict(prepare(parser.parse_args([*composed, '--no-viz'])).processes('p'))
    bare = tmp_path / 'planner_only.yaml'
    bare.write_text('nodes:\n  planner:\n')
    assert prepare(parser.parse_args(['--scenario', str(bare)])).node(VIEWER) is None
    with pytest.raises(CliError, match='--render renders the recording: it needs --record'):
        prepare(parser.parse_args(['--render', '--no-record']))


def pose_source_scenario(tmp_path, source: str, simulator: str = '', planner: str = '') -> Path:
    """paper_s5's nodes with every controller node on `source`; `simulator`, `planner` their
    overrides."""
    nodes = [f'  {n}: {{object_pose_source: {source}}}' for n in CONTROLLER_NODES]
    nodes += [f'  simulator: {{{simulator}}}', f'  planner: {{{planner}}}']
    path = tmp_path / f'{source}.yaml'
    path.write_text('nodes:\n' + '\n'.join(nodes) + '\n')
    return path


@pytest.mark.parametrize('composed', [[], ['--composed']], ids=['separate', 'composed'])
def test_the_simulator_waits_for_commands_as_the_controllers_pose_source_needs(tmp_path, composed):
    parser = argparse.ArgumentParser()
    add_arguments(parser)

    def commands_need_camera(path=None) -> bool:
        options = [*composed, *(['--scenario', str(path)] if path else [])]
        return (
            prepare(parser.parse_args(options))
            .node('simulator')
            .parameters['commands_need_camera']
        )

    assert commands_need_camera() is False  # the controllers' default: the estimate
    assert commands_need_camera(pose_source_scenario(tmp_path, 'camera')) is True
    assert commands_need_camera(pose_source_scenario(tmp_path, 'estimate')) is False
    against = pose_source_scenario(tmp_path, 'camera', 'commands_need_camera: false')
    with pytest.raises(CliError, match='simulator commands_need_camera is set from the contr'):
        commands_need_camera(against)
    planner_against = pose_source_scenario(tmp_path, 'camera', '', 'object_pose_source: estimate')
    with pytest.raises(CliError, match='planner object_pose_source is set from the contr'):
        commands_need_camera(planner_against)
    mixed = pose_source_scenario(tmp_path, 'camera')
    mixed.write_text(mixed.read_text().replace('camera}', 'estimate}', 1))
    with pytest.raises(CliError, match='must share one object_pose_source'):
        commands_need_camera(mixed)


@pytest.mark.parametrize(
    'text, message',
    [
        ('nodes: {}\n', 'needs a "nodes:" mapping'),
        ('nodes: {simulatr: }\n', "unknown node 'simulatr'"),
        ('nodes: {simulator: }\ngoal: {position: [0, .nan, 0]}\n', 'finite numbers'),
        ('nodes: {simulator: }\ngoal: {position: [0, 0]}\n', 'list of 3 numbers'),
        ('nodes: {simulator: }\nduration: -1\n', 'duration must be a positive'),
        ('nodes: {simulator: {seed: [1, [2]]}}\n', 'parameter seed'),
        ('nodes: {simulator: }\ngoal: {position: [0, 0, 0], expect: [WON]}\n', 'result codes'),
    ],
)
def test_bad_scenarios_are_one_line_errors(tmp_path, capsys, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    assert main(['run', '--scenario', str(path)]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines


@pytest.mark.parametrize(
    'section, message',
    [
        ('{object: {colour: red}}', 'unknown field object.colour'),
        ('{object: {radius: -0.03}}', 'object.radius must be positive'),
        ('{grasp: {min_normal_force: 6.0}}', 'must exceed grasp.min_normal_force'),
        ('{hand: {fingers: 4}}', "model section 'hand' is unknown"),
        ('[0.03]', 'model must be a mapping'),
    ],
)
def test_a_bad_model_section_is_exit_2_before_anything_starts(tmp_path, capsys, section, message):
    path = tmp_path / 'bad_model.yaml'
    path.write_text(f'nodes: {{simulator: }}\nmodel: {section}\n')
    assert (
        main(['run', '--scenario', str(path), '--run-dir', str(tmp_path / 'run')])
        == EXIT_BAD_MODEL
    )
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('cosam run: error: ') and message in lines[0], (
        lines
    )
    assert not (tmp_path / 'run').exists()  # nothing started, no run folder


def test_model_option_takes_a_model_file_and_checks_it(tmp_path, capsys):
    assert (
        main(['run', '--scenario', 'sim_only', '--model', str(tmp_path / 'none.yaml')])
        == EXIT_BAD_MODEL
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'none.yaml' in err[0], err
    base = dump_model(
        load_model().with_overrides({'object': {'friction': 0.7}}), tmp_path / 'mine.yaml'
    )
    path = tmp_path / 'lighter.yaml'
    path.write_text('nodes: {simulator: }\nmodel: {object: {mass: 0.05}}\n')
    model = load_scenario(str(path)).build_model(base)
    assert (model.object.friction, model.object.mass) == (0.7, 0.05)
    assert model.grasp == load_model().grasp


@pytest.mark.parametrize(
    'parameter, message',
    [
        ('ball_mass', 'parameter ball_mass is a value of the shared model'),
        ('friction', 'parameter friction is a value of the shared model'),
        (MODEL_FILE, f'the run script sets {MODEL_FILE}'),
    ],
)
def test_model_values_are_not_node_parameters(tmp_path, capsys, parameter, message):
    path = tmp_path / 'old.yaml'
    path.write_text(f'nodes: {{simulator: {{{parameter}: 0.5}}}}\n')
    assert main(['run', '--scenario', str(path)]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines


@pytest.mark.parametrize('composed', [False, True], ids=['separate', 'composed'])
def test_every_node_gets_the_model_file(tmp_path, composed):
    s5 = load_scenario('paper_s5')
    if composed:
        s5.compose()
    s5.model_file = tmp_path / 'model.yaml'
    commands = dict(s5.processes('python'))
    for spec in s5.nodes:
        command = commands[s5.process_of(spec.name)]
        assert f'{spec.name}:{MODEL_FILE}:={s5.model_file}' in command, (spec.name, command)
    assert len(commands) == (3 if composed else 6)


class StubMonitor:
    """What the status line reads of the monitor: simulated time, no messages, the lockstep
    count, the real-time command timing."""

    def __init__(self):
        self.lockstep = LockstepCount()
        self.command_timing = None

    def sim_time(self) -> float:
        return 1.5

    def latest(self, key: str):
        return None


def test_samples_without_a_command_are_counted_across_a_restart_and_shown():
    monitor = StubMonitor()
    watch = Watch(load_model().object)
    assert not monitor.lockstep.heard and 'LOCKSTEP' not in watch.status_text(monitor)
    for count in (0, 1, 2, 0, 1):  # the simulator restarted after its second
        monitor.lockstep.update(count)
    assert monitor.lockstep.total == 3
    assert watch.status_text(monitor).endswith(' | LOCKSTEP: 3 samples without a command')
    run_dir = Path('run')
    report = RunReport(
        load_scenario('sim_only'),
        run_dir,
        'lockstep',
        False,
        1.0,
        load_model(),
        run_dir / 'model.yaml',
    )
    assert lockstep_line(report) is None  # no lockstep status heard
    for total, before, line in (
        (0, 0, 'lockstep: exact (every sample advanced on its command)'),
        (1, 0, 'lockstep: 1 sample advanced without a command'),
        (5, 2, 'lockstep: 5 samples advanced without a command (2 before the graph was up)'),
        (2, 2, 'lockstep: 2 samples advanced without a command (all before the graph was up)'),
    ):
        report.lockstep_timeouts, report.lockstep_timeouts_before_ready = total, before
        assert lockstep_line(report) == line


def test_the_real_time_command_timing_is_summarised():
    timing = CommandTimingReport(6500, 4400, 0.00545, 0.0221)
    assert command_timing_line(timing) == (
        'real time: 4400 of 6500 samples since the first command without their own command '
        '(67.7 %); latency median 5.45 ms, p99 22.10 ms'
    )
    assert command_timing_summary(timing) == {
        'samples': 6500,
        'samples_missed': 4400,
        'missed_share': pytest.approx(4400 / 6500),
        'latency_median': 0.00545,
        'latency_p99': 0.0221,
    }
    unanswered = CommandTimingReport(6500, 4400, None, None)
    assert command_timing_line(unanswered).endswith('without their own command (67.7 %)')
    assert command_timing_line(None) is None and command_timing_summary(None) is None
    monitor, watch = StubMonitor(), Watch(load_model().object)
    assert 'REAL TIME' not in watch.status_text(monitor)
    monitor.command_timing = timing
    assert watch.status_text(monitor).endswith(' | REAL TIME: 68% of samples missed')


def test_missing_node_is_named(tmp_path):
    """A scenario whose node is not installed fails before starting anything."""
    path = tmp_path / 'ghost.yaml'
    path.write_text(
        'nodes:\n  simulator:\n  ghost:\n    package: cosam_ghost\n'
        '    module: ghost_node\n    config: scripts/scenarios/sim_only.yaml\n'
    )
    with run_script(tmp_path, '--scenario', str(path)) as (proc, log, _, run_dir):
        assert proc.wait(timeout=TIMEOUT) == 1
    text = log_text(log)
    assert 'node ghost is not available: module cosam_ghost.ghost_node is not installed' in text, (
        text
    )
    assert 'started:' not in text and 'Traceback' not in text


def test_composed_runs_the_four_controller_nodes_as_one_process():
    s5 = load_scenario('paper_s5')
    s5.node('compliant_motion_control').parameters['damping'] = 0.001
    s5.compose()
    processes = s5.processes('python')
    assert [name for name, _ in processes] == ['simulator', 'planner', COMPOSED_PROCESS]
    command = dict(processes)[COMPOSED_PROCESS]
    assert command[:3] == ['python', '-m', 'cosam_controller.composed']
    assert '__node:=' not in ' '.join(command)  # one rename would rename all four
    assert 'compliant_motion_control:damping:=0.001' in command
    assert {s5.process_of(n) for n in CONTROLLER_NODES} == {COMPOSED_PROCESS}
    assert s5.process_of('planner') == 'planner'


def test_composed_needs_all_four_graph_nodes(tmp_path, capsys):
    path = tmp_path / 'partial.yaml'
    path.write_text('nodes:\n  simulator:\n  object_motion_generator:\n')
    assert main(['run', '--scenario', str(path), '--composed']) == 1
    assert 'must start all four controller nodes' in capsys.readouterr().err
    custom = tmp_path / 'custom.yaml'
    custom.write_text(
        'nodes:\n'
        + ''.join(f'  {n}:\n' for n in CONTROLLER_NODES[:3])
        + f'  {CONTROLLER_NODES[3]}:\n    module: my_controller\n'
    )
    assert main(['run', '--scenario', str(custom), '--composed']) == 1
    assert 'cannot be composed' in capsys.readouterr().err
    split = tmp_path / 'split_clock.yaml'
    split.write_text(
        'nodes:\n'
        + ''.join(f'  {n}:\n' for n in CONTROLLER_NODES[:3])
        + f'  {CONTROLLER_NODES[3]}: {{use_sim_time: false}}\n'
    )
    assert main(['run', '--scenario', str(split), '--composed']) == 1
    assert 'must agree on use_sim_time' in capsys.readouterr().err


def test_composed_restart_names_the_process_or_any_of_its_nodes():
    parser = argparse.ArgumentParser()
    add_arguments(parser)
    for restart in (COMPOSED_PROCESS, 'grasp_force_optimizer'):
        scenario = prepare(parser.parse_args(['--composed', '--restart', restart]))
        assert scenario.process_of(restart) == COMPOSED_PROCESS
    with pytest.raises(CliError, match=f'--restart {COMPOSED_PROCESS}: not a node'):
        prepare(parser.parse_args(['--restart', COMPOSED_PROCESS]))


def test_unknown_scenario_and_bad_options(tmp_path):
    for args, message in (
        (['--scenario', 'nope'], "unknown scenario 'nope'"),
        (['--scenario', 'sim_only', '--duration', 'nan'], '--duration'),
        (['--scenario', 'sim_only', '--restart', 'planner'], '--restart planner: not a node'),
    ):
        with run_script(tmp_path, *args) as (proc, log, _, _):
            assert proc.wait(timeout=TIMEOUT) == 1
        assert message in log_text(log), log_text(log)


@pytest.mark.ros
def test_sim_only_ready_records_and_stops_on_sigint(tmp_path):
    with run_script(
        tmp_path, '--scenario', 'sim_only', '--clock', 'lockstep', '--no-plot', '--no-viz'
    ) as (
        proc,
        log,
        env,
        run_dir,
    ):
        wait_ready(proc, log)
        mcap = run_dir / 'recording.mcap'
        # The recorder flushes a chunk every second: wait until the simulator's topics are in.
        assert wait_for(
            lambda: all(messages_by_topic(read_records(mcap)[0]).get(t) for t in SIM_TOPICS),
            TIMEOUT,
        ), log_text(log)
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=TIMEOUT) == 0, log_text(log)
    text = log_text(log)
    assert 'Traceback' not in text
    assert '[simulator]' in text and 'simulating scene in lockstep mode' in text
    assert 'summary: scenario sim_only' in text and 'stopped: SIGINT received' in text
    assert 'drops: no drop' in text
    # Finished by the recorder (summary and footer): both readers get every topic.
    records, complete = read_records(mcap)
    assert complete
    by_topic = {}
    for m in read_ros2_messages(str(mcap)):
        by_topic.setdefault(m.channel.topic, []).append(m.ros_msg)
    for topic in SIM_TOPICS:
        assert by_topic.get(topic), topic
    contacts = by_topic['/sim/ground_truth/contacts'][-1]
    assert [c.finger for c in contacts.contacts] == [1, 2, 3]
    assert all(c.in_contact for c in contacts.contacts)
    # The §5 initial grasp: longitudes 170°, -50°, 20° on the ball.
    lon = [round(float(c.contact_coordinates[1]), 2) for c in contacts.contacts]
    assert lon == [2.97, -0.87, 0.35]
    with AnyReader([mcap]) as reader:
        recorded = {c.topic for c in reader.connections}
        assert set(SIM_TOPICS) <= recorded
        connection = next(c for c in reader.connections if c.topic == '/hand/joint_states')
        _, _, raw = next(reader.messages(connections=[connection]))
        assert len(reader.deserialize(raw, connection.msgtype).name) == 12
    # The run folder: logs of each child, the scenario as run, the model, the summary.
    assert (run_dir / 'logs' / 'simulator.log').read_text().strip()
    as_run = yaml.safe_load((run_dir / 'scenario.yaml').read_text())
    assert as_run['nodes']['simulator']['parameters'] == {'clock_mode': 'lockstep'}
    model_file = (run_dir / 'model.yaml').resolve()
    assert load_model(model_file) == load_model()  # no model: section
    assert f'simulator:{MODEL_FILE}:={model_file}' in as_run['nodes']['simulator']['command']
    assert 'summary: scenario sim_only' in (run_dir / 'summary.txt').read_text()
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['scenario'] == 'sim_only' and summary['exit_status'] == 0
    assert summary['result'] is None and summary['dropped_at'] is None
    assert summary['simulated_time'] is not None and summary['simulated_time'] >= 0.0
    assert summary['model']['fingerprint'] == load_model().fingerprint
    assert summary['model']['file'] == str(model_file)
    assert isinstance(summary['lockstep_timeouts'], int)  # the simulator's status heard
    # The recording carries the run's model: the run script's and the simulator's.
    models = dict(parse_model_message(m) for m in by_topic[topics.MODEL])
    assert {'/cosam_run', '/simulator'} <= set(models), sorted(models)
    assert all(m == load_model() for m in models.values())
    assert summary['model']['nodes'] == ['/simulator']
    # Every child is gone.
    for name in ('simulator', 'recorder'):
        pid = child_pid(log, name)
        assert wait_for(lambda pid=pid: not _alive(pid), TIMEOUT)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f'/proc/{pid}/stat') as f:  # a zombie has exited
        return f.read().split()[2] != 'Z'


LOCKSTEP_TIMEOUT = 0.05  # [s] wall: the lone simulator advances by itself soon
ADVANCED = 0.01  # [s] simulated: 5 samples, each advanced without a command


@pytest.mark.ros
def test_samples_advanced_without_a_command_are_in_the_summary(tmp_path):
    """Nothing commands the simulator: every sample is advanced by the lockstep timeout, the
    summary says how many, and the run's model (the scenario's model: values) reaches it."""
    path = tmp_path / 'lone.yaml'
    path.write_text(
        f'nodes: {{simulator: {{lockstep_timeout: {LOCKSTEP_TIMEOUT}}}}}\n'
        'model: {object: {mass: 0.05}, grasp: {min_normal_force: 0.8}}\n'
    )
    with run_script(
        tmp_path, '--scenario', str(path), '--duration', str(ADVANCED), '--no-plot', '--no-viz'
    ) as (proc, log, _, run_dir):
        assert proc.wait(timeout=TIMEOUT) == 0, log_text(log)
    summary = json.loads((run_dir / 'summary.json').read_text())
    samples = round(summary['simulated_time'] / 0.002)
    # Each advance is a timeout; its count is published just before the sample's /clock.
    assert samples >= 5 and summary['lockstep_timeouts'] >= samples - 1, summary
    text = (run_dir / 'summary.txt').read_text()
    assert (
        f'lockstep: {summary["lockstep_timeouts"]} samples advanced without a command' in text
    ), text
    expected = load_model().with_overrides(
        {'object': {'mass': 0.05}, 'grasp': {'min_normal_force': 0.8}}
    )
    assert load_model(run_dir / 'model.yaml') == expected
    assert summary['model']['fingerprint'] == expected.fingerprint
    assert summary['model']['nodes'] == ['/simulator'], summary['model']
    assert 'the same in simulator' in text


@pytest.mark.ros
def test_a_node_with_another_model_ends_the_run(tmp_path):
    """A node of the run's domain that publishes another model on /cosam/model: the run ends
    with an error naming it and the differing value."""
    with run_script(tmp_path, '--scenario', 'sim_only', '--no-record', '--no-viz') as (
        proc,
        log,
        env,
        _,
    ):
        wait_ready(proc, log)
        other = graphutil.TestContext(int(env['ROS_DOMAIN_ID']), 'other_model')
        try:
            publisher = other.node.create_publisher(String, topics.MODEL, topics.LATCHED_QOS)
            heavier = load_model().with_overrides({'object': {'mass': 0.5}})
            publisher.publish(model_message('/other_model', heavier))
            assert wait_for(lambda: proc.poll() is not None, TIMEOUT), log_text(log)
        finally:
            other.close()
        assert proc.wait(timeout=TIMEOUT) == 1, log_text(log)
    text = log_text(log)
    assert (
        "cosam run: error: node other_model runs another model than the run's "
        '(object.mass 0.5 vs 0.08' in text
    ), text


@pytest.mark.ros
def test_killed_node_ends_the_run_with_its_name(tmp_path):
    with run_script(tmp_path, '--scenario', 'sim_only', '--no-record', '--no-viz') as (
        proc,
        log,
        _,
        _,
    ):
        wait_ready(proc, log)
        os.kill(child_pid(log, 'simulator'), signal.SIGKILL)
        assert proc.wait(timeout=TIMEOUT) == 1, log_text(log)
    text = log_text(log)
    assert 'cosam run: error: node simulator died (killed by SIGKILL)' in text, text
    assert 'its last log lines' in text and 'simulating scene' in text
    assert 'Traceback' not in text


@pytest.mark.ros
def test_restart_brings_a_dead_node_back(tmp_path):
    with run_script(
        tmp_path, '--scenario', 'sim_only', '--no-record', '--no-viz', '--restart', 'simulator'
    ) as (proc, log, _, _):
        wait_ready(proc, log)
        first = child_pid(log, 'simulator')
        os.kill(first, signal.SIGKILL)
        assert wait_for(lambda: log_text(log).count('simulating scene') >= 2, TIMEOUT), log_text(
            log
        )
        assert 'restarting: simulator died (killed by SIGKILL); restart 1 of 3' in log_text(log)
        assert child_pid(log, 'simulator') != first and proc.poll() is None
        os.killpg(proc.pid, signal.SIGTERM)
        assert proc.wait(timeout=TIMEOUT) == 0, log_text(log)
    assert 'stopped: SIGTERM received' in log_text(log)
