"""`cosam grasp-forces`: JSON output, exit codes, one-line errors."""

import argparse
import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from cosam_core import grasp_forces_cli
from problems import GRAVITY

ROOT = Path(__file__).parents[2]
EXAMPLE = ROOT / 'ros_ws/src/cosam_core/examples/ball_three_fingers.yaml'


def test_example_prints_the_forces(capsys):
    assert grasp_forces_cli.main([str(EXAMPLE)]) == 0
    output = json.loads(capsys.readouterr().out)
    assert output['feasible'] is True and output['status'] == 'optimal'
    assert len(output['contacts']) == 3
    for contact in output['contacts']:
        force = np.array(contact['force_contact_frame'])
        assert force[2] == pytest.approx(0.2 * GRAVITY / 1.5, rel=1e-6)  # normal push
        object_force = np.array(contact['force_object_frame_N'])
        assert object_force[2] == pytest.approx(0.2 * GRAVITY / 3, rel=1e-6)  # lift share
        assert np.linalg.norm(object_force) == pytest.approx(np.linalg.norm(force))
        assert len(contact['wrench_object_frame']) == 6
    np.testing.assert_allclose(output['wrench'], [0, 0, 0.2 * GRAVITY, 0, 0, 0], atol=1e-9)
    assert len(output['tau']) == 9
    assert output['solve_time_s'] > 0.0


def test_overrides(capsys):
    assert (
        grasp_forces_cli.main([str(EXAMPLE), '--objective', 'max_margin', '--solver', 'quadprog'])
        == 0
    )
    output = json.loads(capsys.readouterr().out)
    assert output['objective'] == 'max_margin' and output['solver'] == 'quadprog'
    assert output['smallest_friction_margin_N'] > 0.5


def test_infeasible_problem_exits_1(tmp_path, capsys):
    text = EXAMPLE.read_text().replace('[-0.3, -0.3, -0.3', '[-0.001, -0.3, -0.3')
    text = text.replace('[0.3, 0.3, 0.3', '[0.001, 0.3, 0.3')
    problem = tmp_path / 'weak.yaml'
    problem.write_text(text.replace('0.3', '0.01'))
    assert grasp_forces_cli.main([str(problem)]) == 1
    output = json.loads(capsys.readouterr().out)
    assert output['feasible'] is False
    assert output['status'].startswith('infeasible')
    assert output['objective_value'] is None


@pytest.mark.parametrize(
    'text',
    [
        'contacts: [1',
        'object_wrench: [1, 2]',
        '- 1',
        '',
        'object_wrench: [0,0,1,0,0,0]\ncontacts: [{}]',
    ],
)
def test_bad_files_exit_2_with_one_line(tmp_path, capsys, text):
    problem = tmp_path / 'bad.yaml'
    problem.write_text(text)
    assert grasp_forces_cli.main([str(problem)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('cosam grasp-forces: error:')
    assert 'Traceback' not in captured.err


def test_missing_file_exits_2(tmp_path, capsys):
    assert grasp_forces_cli.main([str(tmp_path / 'nope.yaml')]) == 2
    assert 'cannot read' in capsys.readouterr().err


def test_sub_command_interface(capsys):
    parser = argparse.ArgumentParser(prog='cosam')
    commands = parser.add_subparsers(dest='command', required=True)
    grasp = commands.add_parser('grasp-forces')
    grasp_forces_cli.add_arguments(grasp)
    args = parser.parse_args(['grasp-forces', str(EXAMPLE), '--indent', '0'])
    assert grasp_forces_cli.run(args) == 0
    assert json.loads(capsys.readouterr().out)['feasible'] is True


def test_module_runs_stand_alone():
    completed = subprocess.run(
        [sys.executable, '-m', 'cosam_core.grasp_forces_cli', str(EXAMPLE)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
        env={'PYTHONPATH': str(ROOT / 'ros_ws/src/cosam_core'), 'PATH': '/usr/bin:/bin'},
    )
    assert completed.returncode == 0, completed.stderr
    assert json.loads(completed.stdout)['feasible'] is True
