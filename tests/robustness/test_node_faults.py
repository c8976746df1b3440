"""Controller nodes failing mid-task, through the run script and the planner's action.

Killed (SIGKILL) and restarted by the run script (`--respawn`), one node or the composed
controller process with all four: the simulator holds the last command while no commands
come, the restarted node picks up the latched path at the current sample, and the ball is
never dropped; the goal ends either reached or aborted with its reason, never silently. Hung
(SIGSTOP): the planner hears no status, holds and aborts the goal naming it; the ball stays
held, and the node resumes (SIGCONT) into the hold."""

import os
from pathlib import Path
import re
import signal

from mcap_ros2.reader import read_ros2_messages
import numpy as np
import pytest
from runutil import child_pid, run_script, wait_ready
from toolutil import COSAM, log_text

from rosutil import managed_process, wait_for

pytestmark = [pytest.mark.ros, pytest.mark.graph]

HANG_GUARD = 600.0  # [s] wall: hang guards only, never speed assertions
LIFT = 0.03  # [m] the goal: 30 mm up in GOAL_DURATION
GOAL_DURATION = 2.0  # [s] simulated
KILL_AT = 0.3  # progress of the goal when the node is killed [-]
EXIT_FAILED = 2  # `cosam goal`: the goal did not succeed
GOAL_TOLERANCE = 1e-3  # [m]


def progress(goal_log: Path) -> float:
    """The newest progress `cosam goal` printed [0, 1]."""
    found = re.findall(r'(\d+)%', log_text(goal_log))
    return int(found[-1]) / 100.0 if found else 0.0


def contacts_held(mcap: Path) -> tuple:
    """(every ground-truth contact message has all three fingers in contact with a positive
    normal force, number of such messages, the ball's (first, last) position [m])."""
    held, count, positions = True, 0, []
    for m in read_ros2_messages(
        str(mcap), topics=['/sim/ground_truth/contacts', '/sim/ground_truth/object_pose']
    ):
        if m.channel.topic == '/sim/ground_truth/contacts':
            count += 1
            held &= len(m.ros_msg.contacts) == 3 and all(
                c.in_contact and c.force_contact.z > 0.0 for c in m.ros_msg.contacts
            )
        else:
            p = m.ros_msg.pose.position
            positions.append((p.x, p.y, p.z))
    return held, count, (np.array(positions[0]), np.array(positions[-1]))


def send_goal(env: dict, goal_log: Path):
    """`cosam goal` of LIFT in GOAL_DURATION, as a managed background process."""
    return managed_process(
        [
            str(COSAM),
            'goal',
            '0',
            '0',
            str(LIFT),
            '--relative',
            '--duration',
            str(GOAL_DURATION),
            '--wait',
            '120',
        ],
        env,
        goal_log,
    )


def wait_progress(goal, goal_log: Path) -> None:
    """Until the goal reached KILL_AT (a hang guard); it must still be running."""
    assert wait_for(
        lambda: progress(goal_log) >= KILL_AT or goal.poll() is not None, HANG_GUARD
    ), log_text(goal_log)
    assert goal.poll() is None, 'the goal ended before the fault: ' + log_text(goal_log)


@pytest.mark.parametrize(
    'node, layout',
    [
        ('grasp_force_optimizer', []),
        ('compliant_motion_control', []),
        # The node that runs the object state estimator for the four: it starts again from
        # the next camera frame, and the other three follow the new estimate.
        ('object_motion_generator', []),
        ('controller', ['--composed']),  # the four nodes in one process: all four die
    ],
    ids=[
        'grasp_force_optimizer',
        'compliant_motion_control',
        'object_motion_generator',
        'composed_controller',
    ],
)
def test_a_controller_node_killed_mid_task_is_restarted_and_the_ball_stays_held(
    tmp_path, node, layout
):
    with run_script(
        tmp_path,
        '--scenario',
        'interactive',
        '--clock',
        'lockstep',
        '--record',
        '--no-plot',
        '--respawn',
        '--duration',
        '120',
        '--ready-timeout',
        '300',
        *layout,
    ) as (proc, log, env, run_dir):
        wait_ready(proc, log)
        goal_log = tmp_path / 'goal.log'
        with send_goal(env, goal_log) as goal:
            wait_progress(goal, goal_log)
            os.kill(child_pid(log, node), signal.SIGKILL)
            assert wait_for(
                lambda: f'restarting: {node} died (killed by SIGKILL)' in log_text(log), HANG_GUARD
            ), log_text(log)
            assert goal.wait(timeout=HANG_GUARD) in (0, EXIT_FAILED), log_text(goal_log)
        result = log_text(goal_log)
        assert proc.poll() is None, log_text(log)
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=HANG_GUARD) == 0, log_text(log)
    text = log_text(log)
    # The restarted node came back into the loop: a second start, no further death.
    assert len(re.findall(rf'^started: {node} ', text, re.MULTILINE)) == 2, text
    assert 'restart 2 of' not in text, text
    held, count, (first, last) = contacts_held(run_dir / 'recording.mcap')
    assert count > 0 and held, 'a contact was lost while the node was down or restarting'
    if re.search(r'^result: SUCCEEDED', result, re.MULTILINE):
        assert abs(last[2] - first[2] - LIFT) < GOAL_TOLERANCE, (first, last)
    else:  # aborted: with its reason, and the ball was not let go
        assert re.search(r'^result: (ABORTED|SAFE_HOLD)[^:]*: \S', result, re.MULTILINE), result
        assert last[2] > first[2] - GOAL_TOLERANCE, (first, last)


def test_a_hung_controller_node_aborts_the_goal_with_the_reason_and_the_ball_stays_held(tmp_path):
    node = 'grasp_force_optimizer'
    with run_script(
        tmp_path,
        '--scenario',
        'interactive',
        '--clock',
        'lockstep',
        '--record',
        '--no-plot',
        '--duration',
        '120',
        '--ready-timeout',
        '300',
    ) as (proc, log, env, run_dir):
        wait_ready(proc, log)
        goal_log = tmp_path / 'goal.log'
        pid = child_pid(log, node)
        try:
            with send_goal(env, goal_log) as goal:
                wait_progress(goal, goal_log)
                os.kill(pid, signal.SIGSTOP)
                assert goal.wait(timeout=HANG_GUARD) == EXIT_FAILED, log_text(goal_log)
        finally:
            os.kill(pid, signal.SIGCONT)
        result = log_text(goal_log)
        assert re.search(
            r'^result: ABORTED \(code \d+\): the controller stopped answering',
            result,
            re.MULTILINE,
        ), result
        # Resumed, the node takes up the planner's hold path (path 2) and the loop runs on.
        resumed = re.compile(rf'^\[{node}\] +\[INFO\] following path 2 ', re.MULTILINE)
        assert wait_for(lambda: resumed.search(log_text(log)), HANG_GUARD), log_text(log)
        assert proc.poll() is None, log_text(log)
        os.killpg(proc.pid, signal.SIGINT)
        assert proc.wait(timeout=HANG_GUARD) == 0, log_text(log)
    held, count, (first, last) = contacts_held(run_dir / 'recording.mcap')
    assert count > 0 and held, 'a contact was lost while the node was hung'
    assert first[2] - GOAL_TOLERANCE < last[2] < first[2] + LIFT, (first, last)
