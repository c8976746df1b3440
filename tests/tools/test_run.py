"""The run script (`scripts/run`) with the simulator-only scenario in lockstep on an isolated
domain: ready, recording, clean stop on SIGINT; a killed node ends the run with an error naming
it, or is restarted with --restart; bad scenarios and options are one-line errors."""

import argparse
import json
import os
import signal

from mcap_ros2.reader import read_ros2_messages
import pytest
from rosbags.highlevel import AnyReader
from runutil import child_pid, run_script, wait_ready
from toolutil import TIMEOUT, log_text, messages_by_topic, read_records
import yaml

from cosam_cli.graph import CliError
from cosam_cli.main import main
from cosam_cli.run import add_arguments, prepare
from cosam_cli.scenario import (
    COMPOSED_PROCESS,
    CONTROLLER_NODES,
    NODES,
    available_scenarios,
    load_scenario,
)
from rosutil import wait_for

SIM_TOPICS = ['/clock', '/hand/contacts', '/hand/joint_states', '/object/pose',
              '/sim/ground_truth/contacts', '/sim/ground_truth/object_pose']


def test_every_scenario_file_parses():
    names = available_scenarios()
    for required in ('paper_s5', 'example1_baseline', 'example1_cosam', 'spin_locked', 'hold',
                     'sim_only'):
        assert required in names
    for name in names:
        scenario = load_scenario(name)
        assert scenario.nodes and all(n.name in NODES for n in scenario.nodes), name
        if scenario.goal is not None:
            assert scenario.node('planner') is not None, name
    s5 = load_scenario('paper_s5')
    assert s5.goal.position == (0.0, 0.0, 0.1) and s5.goal.relative
    assert [n.name for n in s5.nodes] == list(NODES)


@pytest.mark.parametrize('text, message', [
    ('nodes: {}\n', 'needs a "nodes:" mapping'),
    ('nodes: {simulatr: }\n', "unknown node 'simulatr'"),
    ('nodes: {simulator: }\ngoal: {position: [0, .nan, 0]}\n', 'finite numbers'),
    ('nodes: {simulator: }\ngoal: {position: [0, 0]}\n', 'list of 3 numbers'),
    ('nodes: {simulator: }\nduration: -1\n', 'duration must be a positive'),
    ('nodes: {simulator: {seed: [1, [2]]}}\n', 'parameter seed'),
    ('nodes: {simulator: }\ngoal: {position: [0, 0, 0], expect: [WON]}\n', 'result codes'),
])
def test_bad_scenarios_are_one_line_errors(tmp_path, capsys, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    assert main(['run', '--scenario', str(path)]) == 1
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines


def test_missing_node_is_named(tmp_path):
    """A scenario whose node is not installed fails before starting anything."""
    path = tmp_path / 'ghost.yaml'
    path.write_text('nodes:\n  simulator:\n  ghost:\n    package: cosam_ghost\n'
                    '    module: ghost_node\n    config: scripts/scenarios/sim_only.yaml\n')
    with run_script(tmp_path, '--scenario', str(path)) as (proc, log, _, run_dir):
        assert proc.wait(timeout=TIMEOUT) == 1
    text = log_text(log)
    assert 'node ghost is not available: module cosam_ghost.ghost_node is not installed' \
        in text, text
    assert 'started:' not in text and 'Traceback' not in text


def test_composed_runs_the_four_controller_nodes_as_one_process():
    s5 = load_scenario('paper_s5')
    s5.node('compliant_motion_control').parameters['damping'] = 0.001
    s5.compose()
    processes = s5.processes('python')
    assert [name for name, _ in processes] == ['simulator', 'planner', COMPOSED_PROCESS]
    command = dict(processes)[COMPOSED_PROCESS]
    assert command[:3] == ['python', '-m', 'cosam_controller.composed']
    assert '__node:=' not in ' '.join(command)      # one rename would rename all four
    assert 'compliant_motion_control:damping:=0.001' in command
    assert {s5.process_of(n) for n in CONTROLLER_NODES} == {COMPOSED_PROCESS}
    assert s5.process_of('planner') == 'planner'


def test_composed_needs_all_four_graph_nodes(tmp_path, capsys):
    path = tmp_path / 'partial.yaml'
    path.write_text('nodes:\n  simulator:\n  object_motion_generator:\n')
    assert main(['run', '--scenario', str(path), '--composed']) == 1
    assert 'must start all four controller nodes' in capsys.readouterr().err
    custom = tmp_path / 'custom.yaml'
    custom.write_text('nodes:\n' + ''.join(f'  {n}:\n' for n in CONTROLLER_NODES[:3])
                      + f'  {CONTROLLER_NODES[3]}:\n    module: my_controller\n')
    assert main(['run', '--scenario', str(custom), '--composed']) == 1
    assert 'cannot be composed' in capsys.readouterr().err
    split = tmp_path / 'split_clock.yaml'
    split.write_text('nodes:\n' + ''.join(f'  {n}:\n' for n in CONTROLLER_NODES[:3])
                     + f'  {CONTROLLER_NODES[3]}: {{use_sim_time: false}}\n')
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
    for args, message in ((['--scenario', 'nope'], "unknown scenario 'nope'"),
                          (['--scenario', 'sim_only', '--duration', 'nan'], '--duration'),
                          (['--scenario', 'sim_only', '--restart', 'planner'],
                           '--restart planner: not a node')):
        with run_script(tmp_path, *args) as (proc, log, _, _):
            assert proc.wait(timeout=TIMEOUT) == 1
        assert message in log_text(log), log_text(log)


@pytest.mark.ros
def test_sim_only_ready_records_and_stops_on_sigint(tmp_path):
    with run_script(tmp_path, '--scenario', 'sim_only', '--clock', 'lockstep', '--no-plot') \
            as (proc, log, env, run_dir):
        wait_ready(proc, log)
        mcap = run_dir / 'recording.mcap'
        # The recorder flushes a chunk every second: wait until the simulator's topics are in.
        assert wait_for(lambda: all(messages_by_topic(read_records(mcap)[0]).get(t)
                                    for t in SIM_TOPICS), TIMEOUT), log_text(log)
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
        topics = {c.topic for c in reader.connections}
        assert set(SIM_TOPICS) <= topics
        connection = next(c for c in reader.connections if c.topic == '/hand/joint_states')
        _, _, raw = next(reader.messages(connections=[connection]))
        assert len(reader.deserialize(raw, connection.msgtype).name) == 12
    # The run folder: logs of each child, the scenario as run, the summary.
    assert (run_dir / 'logs' / 'simulator.log').read_text().strip()
    assert yaml.safe_load((run_dir / 'scenario.yaml').read_text())['nodes']['simulator'][
        'parameters'] == {'clock_mode': 'lockstep'}
    assert 'summary: scenario sim_only' in (run_dir / 'summary.txt').read_text()
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['scenario'] == 'sim_only' and summary['exit_status'] == 0
    assert summary['result'] is None and summary['dropped_at'] is None
    assert summary['simulated_time'] is not None and summary['simulated_time'] >= 0.0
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


@pytest.mark.ros
def test_killed_node_ends_the_run_with_its_name(tmp_path):
    with run_script(tmp_path, '--scenario', 'sim_only', '--no-record') \
            as (proc, log, _, _):
        wait_ready(proc, log)
        os.kill(child_pid(log, 'simulator'), signal.SIGKILL)
        assert proc.wait(timeout=TIMEOUT) == 1, log_text(log)
    text = log_text(log)
    assert 'cosam run: error: node simulator died (killed by SIGKILL)' in text, text
    assert 'its last log lines' in text and 'simulating scene' in text
    assert 'Traceback' not in text


@pytest.mark.ros
def test_restart_brings_a_dead_node_back(tmp_path):
    with run_script(tmp_path, '--scenario', 'sim_only', '--no-record', '--restart',
                    'simulator') as (proc, log, _, _):
        wait_ready(proc, log)
        first = child_pid(log, 'simulator')
        os.kill(first, signal.SIGKILL)
        assert wait_for(lambda: log_text(log).count('simulating scene') >= 2, TIMEOUT), \
            log_text(log)
        assert 'restarting: simulator died (killed by SIGKILL); restart 1 of 3' \
            in log_text(log)
        assert child_pid(log, 'simulator') != first and proc.poll() is None
        os.killpg(proc.pid, signal.SIGTERM)
        assert proc.wait(timeout=TIMEOUT) == 0, log_text(log)
    assert 'stopped: SIGTERM received' in log_text(log)
