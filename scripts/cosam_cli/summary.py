"""The summary of a run: the final report printed at the end, RUN_DIR/summary.txt (the same
text) and RUN_DIR/summary.json (for programs: SI units, null when unknown), and the exit
status (0 as expected, 1 the run failed, 3 the goal ended otherwise than the scenario expects).
"""

from dataclasses import dataclass, field
import json
import math
from pathlib import Path
import subprocess
import sys
from typing import Optional

from cosam_core.model import Model
from cosam_msgs.action import Manipulate
from cosam_msgs.msg import ManipulationStatus
from cosam_sim.command_timing import CommandTimingReport

from . import goal as goal_tool
from .graph import CliError
from .monitor import samples_text, state_name
from .scenario import RESULT_NAMES, Scenario

RENDER_NAME = 'scene'  # RUN_DIR/scene.mp4 and scene.png of `scripts/run --render`
RENDER_FRAMES = 6  # frames of the PNG strip
RENDERED = {'.mp4': 'video', '.png': 'frames'}  # the summary's word for each rendering
RENDER_TIMEOUT = 1800.0  # [s] wall: a hang guard for each rendering


@dataclass
class RunReport:
    """What a run ended with."""

    scenario: Scenario
    run_dir: Path
    clock: str  # the simulator's clock mode; '' without a simulator
    record: bool  # a recording was made (RUN_DIR/recording.mcap)
    wall: float  # [s] wall time of the run
    model: Model  # the run's model, every node's `model_file`
    model_file: Path  # RUN_DIR/model.yaml
    stop_reason: Optional[str] = None
    failure: Optional[str] = None
    result: Optional[Manipulate.Result] = None
    rejected: bool = False
    final_status: Optional[ManipulationStatus] = None
    final_quality: Optional[float] = None  # [-] of the last contacts
    final_time: Optional[float] = None  # [s] simulated
    dropped_at: Optional[float] = None  # [s] simulated
    events: list = field(default_factory=list)  # [(simulated time [s], text)]
    contact_samples_missed: int = 0  # contact samples the run script did not see
    recorder_summary: str = ''
    lockstep_timeouts: Optional[int] = None  # samples advanced without a command; None:
    lockstep_timeouts_before_ready: int = 0  # no lockstep status heard (not lockstep)
    command_timing: Optional[CommandTimingReport] = None  # real time; None: not heard
    model_nodes: list = field(default_factory=list)  # nodes heard with the run's model
    wall_to_ready: Optional[float] = None  # [s] wall from the start to ready
    wall_to_done: Optional[float] = None  # [s] wall from the start to the end of
    simulated_time_at_ready: Optional[float] = None  # the watch; [s] simulated at ready

    @property
    def recording(self) -> Path:
        return self.run_dir / 'recording.mcap'


def exit_status(report: RunReport) -> int:
    """0: as expected; 1: the run failed; 3: the goal ended otherwise than expected."""
    if report.failure:
        return 1
    g = report.scenario.goal
    if (
        g is not None
        and report.result is not None
        and RESULT_NAMES.get(report.result.code) not in g.expect
    ):
        return 3
    return 0


def summary_record(report: RunReport, status: int) -> dict:
    """The summary for programs (RUN_DIR/summary.json): SI units, null when unknown."""
    result, final = report.result, report.final_status
    return {
        'scenario': report.scenario.name,
        'exit_status': status,
        'failure': report.failure,
        'stop_reason': report.stop_reason,
        'simulated_time': report.final_time,  # [s]
        'wall_time': report.wall,  # [s]
        'wall_to_ready': report.wall_to_ready,  # [s], or null
        'wall_to_done': report.wall_to_done,  # [s]: the watch ended
        'simulated_time_at_ready': report.simulated_time_at_ready,  # [s], or null
        'result': None
        if result is None
        else {
            'code': RESULT_NAMES.get(result.code, str(result.code)),
            'reason': result.reason,
            'position_error': result.position_error,  # [m]
            'orientation_error': result.orientation_error,  # [rad]
            'grasp_quality': result.grasp_quality,
        },
        'final_status': None
        if final is None
        else {
            'state': state_name(final.state),
            'reason': final.reason,
            'position_error': final.position_error,  # [m]
            'orientation_error': final.orientation_error,  # [rad]
            'friction_margin': final.friction_margin,
        },  # [N]
        'grasp_quality_from_contacts': report.final_quality,
        'dropped_at': report.dropped_at,  # [s] sim, or null
        'contact_events': [{'time': t, 'event': e} for t, e in report.events],
        'contact_samples_missed': report.contact_samples_missed,
        'lockstep_timeouts': report.lockstep_timeouts,  # samples, or null
        'lockstep_timeouts_before_ready': report.lockstep_timeouts_before_ready,
        'real_time': command_timing_summary(report.command_timing),  # or null
        'model': {
            'file': str(report.model_file),
            'fingerprint': report.model.fingerprint,
            'values': report.model.as_dict(),
            'nodes': list(report.model_nodes),
        },
    }


def command_timing_summary(timing: Optional[CommandTimingReport]) -> Optional[dict]:
    """The real-time simulator's command timing for summary.json (None: not heard)."""
    if timing is None:
        return None
    return {
        'samples': timing.samples,  # since the first command
        'samples_missed': timing.missed,  # their own command never came
        'missed_share': timing.missed_share,  # [-]
        'latency_median': timing.latency_median,  # [s] publication to command, or null
        'latency_p99': timing.latency_p99,  # [s], or null
    }


def command_timing_line(timing: Optional[CommandTimingReport]) -> Optional[str]:
    """How the commands kept up in real time (None: no real-time status heard)."""
    return None if timing is None else f'real time: {timing.describe()}'


def lockstep_line(report: RunReport) -> Optional[str]:
    """Whether every sample advanced on its command (None: no lockstep status heard)."""
    count = report.lockstep_timeouts
    if count is None:
        return None
    if count == 0:
        return 'lockstep: exact (every sample advanced on its command)'
    before = report.lockstep_timeouts_before_ready
    where = (
        ''
        if not before
        else ' (all before the graph was up)'
        if before == count
        else f' ({before} before the graph was up)'
    )
    return f'lockstep: {samples_text(count)} advanced without a command{where}'


def summary_lines(report: RunReport, plots: list, notes: list) -> list:
    sim = report.final_time
    scenario = report.scenario
    lines = [
        f'summary: scenario {scenario.name}, '
        + (f'{sim:.3f} s simulated' if sim is not None else 'no simulated time')
        + (f' ({report.clock})' if report.clock else '')
        + f', {report.wall:.1f} s wall; '
        + 'stopped: '
        + (report.stop_reason or 'error')
    ]
    if scenario.goal is not None:
        if report.rejected:
            lines.append('  result: goal rejected')
        elif report.result is not None:
            lines.append('  ' + goal_tool.result_text(report.result))
        else:
            lines.append('  result: none (stopped before the goal finished)')
    status = report.final_status
    if status is not None:
        lines.append(
            f'  final object error: {1e3 * status.position_error:.2f} mm, '
            f'{math.degrees(status.orientation_error):.2f} deg; grasp quality '
            f'{status.grasp_quality:.3f}; friction margin '
            f'{status.friction_margin:.3f} N ({state_name(status.state)}'
            + (f': {status.reason}' if status.reason else '')
            + ')'
        )
    if report.final_quality is not None:
        lines.append(
            f'  grasp quality from the contacts: {report.final_quality:.3f} of the optimum'
        )
    drops = (
        f'ball dropped at {report.dropped_at:.3f} s'
        if report.dropped_at is not None
        else 'no drop'
    )
    lost = [f'{t:.3f} s {text}' for t, text in report.events if 'dropped' not in text]
    missed = report.contact_samples_missed
    lines.append(
        f'  drops: {drops}'
        + (f'; contact events: {", ".join(lost)}' if lost else '')
        + (
            f' ({samples_text(missed)} of the contacts not seen: events in them may be missing)'
            if missed
            else ''
        )
    )
    lockstep = lockstep_line(report)
    if lockstep is not None:
        lines.append(f'  {lockstep}')
    timing = command_timing_line(report.command_timing)
    if timing is not None:
        lines.append(f'  {timing}')
    nodes = [name.lstrip('/') for name in report.model_nodes]
    lines.append(
        f'  model: {report.model_file} (fingerprint {report.model.fingerprint}); '
        + (f'the same in {", ".join(nodes)}' if nodes else 'no node published its model')
    )
    if report.record:
        lines.append(
            f'  recording: {report.recording}'
            + (f' ({report.recorder_summary})' if report.recorder_summary else '')
        )
    for path in plots:
        kind = (
            RENDERED.get(Path(path).suffix, 'plot') if Path(path).stem == RENDER_NAME else 'plot'
        )
        lines.append(f'  {kind}: {path}')
    for note in notes:
        lines.append(f'  note: {note}')
    lines.append(f'  logs: {report.run_dir / "logs"}')
    return lines


def plot_run(report: RunReport) -> tuple:
    """(plots, notes): the figures of `cosam plot` from the run's recording into RUN_DIR,
    R from the recorded /cosam/model, else the run's model file."""
    from .plot import plot_recording

    try:
        return plot_recording(report.recording, report.run_dir, report.model_file)
    except CliError as exc:
        return [], [f'plots failed: {exc}']


def render_run(report: RunReport, env: Optional[dict] = None) -> tuple:
    """(files, notes): `cosam render` of the run's recording into RUN_DIR, a video
    (RENDER_NAME.mp4) and a strip of RENDER_FRAMES frames (RENDER_NAME.png), each in a child
    process (MuJoCo picks its OpenGL backend at import); a failure is one note, never the
    run's result (a truncated recording is rendered up to the damage, with a note)."""
    from .render import EXIT_TRUNCATED

    files, notes = [], []
    for suffix, extra in (('.mp4', []), ('.png', ['--frames', str(RENDER_FRAMES)])):
        out = report.run_dir / f'{RENDER_NAME}{suffix}'
        command = [sys.executable, '-m', 'cosam_cli', 'render', str(report.recording)]
        try:
            done = subprocess.run(
                [*command, '-o', str(out), *extra],
                env=env,
                stdin=subprocess.DEVNULL,
                capture_output=True,
                text=True,
                timeout=RENDER_TIMEOUT,
            )
        except subprocess.TimeoutExpired:
            notes.append(f'render failed: {out.name} not done after {RENDER_TIMEOUT:g} s')
            continue
        said = [  # its one-line errors and the damage (not the progress bar, nor its notes)
            line.removeprefix('cosam render: ')
            for line in done.stderr.splitlines()
            if line.startswith('cosam render: ')
        ]
        errors = [e for e in said if not e.startswith(('[', 'note: '))]
        if out.exists() and done.returncode in (0, EXIT_TRUNCATED):
            files.append(out)
            notes += [f'render: {e}' for e in errors]
        else:
            why = errors[-1] if errors else f'exit status {done.returncode}'
            notes.append(f'render failed: {why}')
    return files, notes


def write_summary(report: RunReport, plots: list, notes: list) -> int:
    """Print the summary, write RUN_DIR/summary.txt and summary.json; the exit status."""
    text = '\n'.join(summary_lines(report, plots, notes))
    print(text, flush=True)
    with open(report.run_dir / 'summary.txt', 'w', encoding='utf-8') as f:
        f.write(text + '\n')
    status = exit_status(report)
    with open(report.run_dir / 'summary.json', 'w', encoding='utf-8') as f:
        json.dump(summary_record(report, status), f, indent=2)
        f.write('\n')
    return status
