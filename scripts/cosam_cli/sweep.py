"""`cosam sweep`: a scenario repeated over levels of uncertainty and seeds, as a table.

A sweep file (`scripts/sweeps/*.yaml`, see `uncertainty.yaml`) names a scenario, the goal's
duration, the seeds, the success tolerances and the levels: parameter overrides of the
simulator (the world: sensor noise, losses, latency, and a model error as `true_friction` /
`true_object_mass`, the world differing from the shared model every node uses) and of the four
controller nodes. The scenario's `model:` section is kept. Each (level, seed) is one
lockstep run of the run script in its own run folder (`OUT/<level>/seed<N>/`, with the
scenario as run, logs, recording and `summary.json`). The table gives per level the success
rate, the final errors, the largest slip and friction use of any contact (ground truth), the
object state estimate's error against the ground truth (median and max), and every failure by
name: the goal's reason, a drop, or the run's own error. Nothing hangs: every
run has the run script's ready timeout and a simulated-time cap.
"""

import argparse
import contextlib
from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import re
import shutil
import signal
import statistics
import subprocess
import sys
from typing import Optional

import numpy as np
import yaml

from . import recording as rec
from .graph import CliError
from .scenario import (
    CONTROLLER_NODES,
    MODEL_FILE,
    MODEL_VALUES,
    REPO,
    finite_list,
    scenario_path,
)

SWEEP_DIR = REPO / 'scripts' / 'sweeps'
DEFAULT_SWEEP = 'uncertainty'
RUN_CAP_MARGIN = 20.0  # [s] simulated after the goal's duration before a run is cut off
RUN_WALL_LIMIT = 1800.0  # [s] wall: a hang guard per run (the run script has its own)
RUN_STOP_TIMEOUT = 30.0  # [s] wall for a stopped run script to stop its nodes
DOCS_BEGIN = '<!-- sweep table: begin (cosam sweep --write-docs) -->'
DOCS_END = '<!-- sweep table: end -->'


@dataclass
class Level:
    name: str
    simulator: dict = field(default_factory=dict)
    controller: dict = field(default_factory=dict)


@dataclass
class Sweep:
    path: Path
    description: str
    scenario: str
    goal_duration: float
    goal_position: Optional[list]  # [m] relative; None: the scenario's
    seeds: list
    position_tolerance: float  # [m]
    orientation_tolerance: float  # [rad]
    levels: list
    ci_seeds: list
    ci_levels: list
    ci_goal_position: Optional[list]


@dataclass
class Outcome:
    """One run: success, errors [m, rad], slip [m], friction use [-], the failure's name."""

    level: str
    seed: int
    success: bool
    position_error: Optional[float]
    orientation_error: Optional[float]
    slip: Optional[float]
    friction_use: Optional[float]
    failure: str = ''
    # The object state estimate against the ground truth (EstimateErrors.summary: median and
    # max position [m] and orientation [rad] error); None without an estimate recorded.
    estimate_error: Optional[dict] = None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        '--sweep',
        default=DEFAULT_SWEEP,
        metavar='NAME',
        help='sweep file: a name in scripts/sweeps/ or a path (default: %(default)s)',
    )
    parser.add_argument(
        '--ci',
        action='store_true',
        help="the sweep file's small CI size (its `ci` levels and seeds)",
    )
    parser.add_argument(
        '--levels',
        nargs='+',
        metavar='NAME',
        help='run only these levels (names as in the sweep file)',
    )
    parser.add_argument(
        '--seeds',
        type=int,
        nargs='+',
        metavar='N',
        help="simulator seeds (default: the sweep file's)",
    )
    parser.add_argument(
        '--goal-position',
        type=float,
        nargs=3,
        metavar=('X', 'Y', 'Z'),
        help="the goal's relative position [m] (default: the sweep file's, else the scenario's)",
    )
    parser.add_argument(
        '--composed',
        action='store_true',
        help='run the controller nodes composed in one process (scripts/run '
        '--composed): the same results, faster',
    )
    parser.add_argument(
        '--out', type=Path, metavar='DIR', help='folder of the runs (default: runs/sweep-<name>)'
    )
    parser.add_argument(
        '--resume',
        action='store_true',
        help='keep the runs already in --out that succeeded with the same scenario (judged '
        'from their summary and recording as a new run is); run the others',
    )
    parser.add_argument(
        '--write-docs',
        type=Path,
        metavar='MD',
        nargs='?',
        const=REPO / 'docs' / 'robustness.md',
        help='replace the table between the sweep markers of MD (default docs/robustness.md)',
    )


def load_sweep(name: str) -> Sweep:
    """Read and check a sweep file; CliError when malformed."""
    path = Path(name)
    if not (path.suffix in ('.yaml', '.yml') and path.exists()):
        path = SWEEP_DIR / f'{name}.yaml'
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise CliError(f'sweep {name}: cannot read {path}: {str(exc).splitlines()[0]}') from None
    where = f'sweep {path.name}'
    if not isinstance(data, dict):
        raise CliError(f'{where}: expected a mapping')
    unknown = set(data) - {
        'description',
        'scenario',
        'goal_duration',
        'goal_position',
        'seeds',
        'success',
        'levels',
        'ci',
    }
    if unknown:
        raise CliError(f'{where}: unknown keys {sorted(unknown)}')
    scenario_path(str(data.get('scenario', '')))  # CliError if unknown
    duration = data.get('goal_duration')
    if (
        isinstance(duration, bool)
        or not isinstance(duration, (int, float))
        or not 0 < duration < 3600
    ):
        raise CliError(f'{where}: goal_duration must be a number of seconds in (0, 3600)')
    levels = []
    for item in data.get('levels') or []:
        if (
            not isinstance(item, dict)
            or not isinstance(item.get('name'), str)
            or set(item) - {'name', 'simulator', 'controller'}
        ):
            raise CliError(
                f'{where}: each level needs a name and only simulator/controller '
                f'overrides, got {item!r}'
            )
        overrides = [item.get(k) or {} for k in ('simulator', 'controller')]
        if not all(isinstance(o, dict) for o in overrides):
            raise CliError(f'{where}: level {item["name"]}: overrides must be mappings')
        shared = sorted(set().union(*overrides) & {MODEL_FILE, *MODEL_VALUES})
        if shared:
            raise CliError(
                f'{where}: level {item["name"]}: {shared[0]} is part of the shared '
                "model every node uses; a model error is the simulator's "
                'true_friction or true_object_mass'
            )
        levels.append(Level(item['name'], *overrides))
    if not levels or len({lv.name for lv in levels}) != len(levels):
        raise CliError(f'{where}: needs levels with distinct names')
    seeds = _seeds(data.get('seeds'), where)
    success = data.get('success') or {}
    ci = data.get('ci') or {}
    ci_levels = ci.get('levels') or [lv.name for lv in levels]
    names = {lv.name for lv in levels}
    if any(n not in names for n in ci_levels):
        raise CliError(f'{where}: ci levels {sorted(set(ci_levels) - names)} are not levels')
    goal_position = _position(data.get('goal_position'), f'{where}: goal_position')
    return Sweep(
        path,
        str(data.get('description', '')),
        str(data['scenario']),
        float(duration),
        goal_position,
        seeds,
        float(success.get('position_error', 1e-3)),
        float(success.get('orientation_error', math.radians(2.0))),
        levels,
        _seeds(ci.get('seeds', seeds), where),
        list(ci_levels),
        _position(ci.get('goal_position', goal_position), f'{where}: ci goal_position'),
    )


def _position(value, what: str) -> Optional[list]:
    """A goal position [m] from the sweep file or the command line (None stays None)."""
    return None if value is None else list(finite_list(value, 3, what))


def _seeds(value, where: str) -> list:
    if (
        not isinstance(value, list)
        or not value
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value)
    ):
        raise CliError(f'{where}: seeds must be a list of integers >= 0, got {value!r}')
    return value


def slug(name: str) -> str:
    """A folder name for a level."""
    return re.sub(r'[^a-z0-9]+', '-', name.lower()).strip('-') or 'level'


def level_scenario(sweep: Sweep, level: Level, seed: int, goal_position: Optional[list]) -> dict:
    """The scenario of (level, seed): the sweep's scenario with the level's simulator and
    controller settings and the seed (see `run_scenario`)."""
    base = yaml.safe_load(scenario_path(sweep.scenario).read_text())
    nodes = {name: dict(params or {}) for name, params in base['nodes'].items()}
    nodes.setdefault('simulator', {}).update({**level.simulator, 'seed': seed})
    for name in CONTROLLER_NODES:
        if name in nodes:
            nodes[name].update(level.controller)
    goal = dict(base['goal'], duration=sweep.goal_duration)
    if goal_position is not None:
        goal['position'] = goal_position
    scenario = {
        'description': f'{sweep.scenario} - sweep level {level.name}, seed {seed}',
        'nodes': nodes,
        'goal': goal,
        'duration': sweep.goal_duration + RUN_CAP_MARGIN,
    }
    if base.get('model') is not None:
        scenario['model'] = base['model']
    return scenario


def kept_run(
    sweep: Sweep, level: Level, seed: int, run_dir: Path, goal_position: Optional[list]
) -> Optional[Outcome]:
    """The Outcome of the run already in `run_dir` if it ran (level, seed)'s scenario and
    succeeded, else None (`--resume`)."""
    scenario_file, summary_file = run_dir / 'sweep-scenario.yaml', run_dir / 'summary.json'
    if not (scenario_file.exists() and summary_file.exists()):
        return None
    try:
        ran = yaml.safe_load(scenario_file.read_text())
        summary = json.loads(summary_file.read_text())
    except (OSError, ValueError, yaml.YAMLError):
        return None
    wanted = level_scenario(sweep, level, seed, goal_position)
    if ran != yaml.safe_load(yaml.safe_dump(wanted, sort_keys=False, allow_unicode=True)):
        return None
    result = outcome(sweep, level, seed, summary, run_dir)
    return result if result.success else None


def run_scenario(
    sweep: Sweep,
    level: Level,
    seed: int,
    run_dir: Path,
    goal_position: Optional[list],
    composed: bool = False,
) -> dict:
    """Write the scenario of (level, seed) and run it in lockstep; its summary.json.
    `goal_position`: the goal's (relative) position [m], None: the scenario's; `composed`:
    the controller nodes in one process."""
    scenario = level_scenario(sweep, level, seed, goal_position)
    if run_dir.exists():
        shutil.rmtree(run_dir)  # a run of an earlier sweep: never report its results
    run_dir.mkdir(parents=True)
    scenario_file = run_dir / 'sweep-scenario.yaml'
    scenario_file.write_text(yaml.safe_dump(scenario, sort_keys=False, allow_unicode=True))
    command = [
        sys.executable,
        '-m',
        'cosam_cli',
        'run',
        '--scenario',
        str(scenario_file),
        '--clock',
        'lockstep',
        '--headless',
        '--no-plot',
        '--no-viz',  # no 3D scene: a sweep reads metrics
        '--record',
        '--run-dir',
        str(run_dir),
    ] + (['--composed'] if composed else [])
    env = dict(os.environ, COSAM_NO_SETUP='1')
    with open(run_dir / 'run.log', 'w', encoding='utf-8') as log:
        # Its own session (a Ctrl-C of ours reaches it once, through us); whatever ends this
        # wait (a hang, Ctrl-C, SIGTERM) stops the run script, which stops its nodes.
        proc = None
        try:
            proc = subprocess.Popen(
                command, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
            )
            code = proc.wait(timeout=RUN_WALL_LIMIT)
        except subprocess.TimeoutExpired:
            stop_run(proc)
            return {'exit_status': None, 'failure': f'no end in {RUN_WALL_LIMIT:g} s wall'}
        except BaseException:
            if proc is not None:
                stop_run(proc)
            raise
    summary_file = run_dir / 'summary.json'
    if not summary_file.exists():
        return {
            'exit_status': code,
            'failure': f'the run script exited {code} without a summary (see run.log)',
        }
    summary = json.loads(summary_file.read_text())
    if summary.get('exit_status') != code:
        summary['failure'] = (
            f'the run script exited {code}, its summary says '
            f'{summary.get("exit_status")} (see run.log)'
        )
    return summary


def _exit_on_signal(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


def stop_run(proc: subprocess.Popen) -> None:
    """Stop a run script as Ctrl-C does (it stops its nodes), SIGKILL its group after
    RUN_STOP_TIMEOUT; a second Ctrl-C or SIGTERM meanwhile does not cut this short."""
    previous = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=RUN_STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def recording_metrics(mcap: Path) -> tuple:
    """From a run's recording: (largest slip distance of any contact [m], largest friction use
    [-]) from the ground-truth contacts, slip = ∫ slip_speed dt per finger (None, None without
    them); and the estimate's error summary (EstimateErrors.summary, or None)."""
    raw = rec.read_raw(mcap, (rec.TRUTH_CONTACTS, rec.TRUTH_POSE, rec.OBJECT_POSE_ESTIMATE))
    notes: list = []
    decoded = rec.DecodedTopics(raw, notes)
    contacts = decoded.get(rec.TRUTH_CONTACTS, ())
    slip = friction_use = None
    if len(contacts) >= 2:
        speeds = np.array([[c.slip_speed for c in m.contacts] for m in contacts.messages])
        uses = np.array([[c.friction_use for c in m.contacts] for m in contacts.messages])
        dt = np.diff(contacts.times)[:, None]
        slip = float(np.max(np.sum(0.5 * (speeds[1:] + speeds[:-1]) * dt, axis=0)))
        friction_use = float(np.max(uses))
    errors = rec.estimate_errors(
        rec.estimates_of(decoded, rec.OBJECT_POSE_ESTIMATE), rec.poses_of(decoded, rec.TRUTH_POSE)
    )
    return slip, friction_use, (errors.summary() if errors is not None else None)


def outcome(sweep: Sweep, level: Level, seed: int, summary: dict, run_dir: Path) -> Outcome:
    """Success and the failure's name from a run's summary and recording."""
    result = summary.get('result') or {}
    # Final errors mean something only where the object was moved (not for a refused goal).
    moved = result.get('code') in ('SUCCEEDED', 'ABORTED', 'CANCELED')
    position = result.get('position_error') if moved else None
    orientation = result.get('orientation_error') if moved else None
    slip = friction_use = estimate = None
    mcap = run_dir / 'recording.mcap'
    if mcap.exists():
        try:
            slip, friction_use, estimate = recording_metrics(mcap)
        except CliError:
            pass
    failure = ''
    if summary.get('failure'):
        failure = f'run failed: {summary["failure"]}'
    elif summary.get('dropped_at') is not None:
        failure = f'ball dropped at {summary["dropped_at"]:.3f} s'
    elif not result:
        failure = f'no goal result ({summary.get("stop_reason") or "stopped"})'
    elif result.get('code') != 'SUCCEEDED':
        failure = f'{result.get("code")}: {result.get("reason") or "no reason"}'
    elif position is None or position > sweep.position_tolerance:
        failure = f'position error {1e3 * (position or math.nan):.2f} mm'
    elif orientation is None or orientation > sweep.orientation_tolerance:
        failure = f'orientation error {math.degrees(orientation or math.nan):.2f} deg'
    return Outcome(
        level.name, seed, not failure, position, orientation, slip, friction_use, failure, estimate
    )


def _fmt(values: list, scale: float, digits: int, how=max) -> str:
    values = [v for v in values if v is not None and math.isfinite(v)]
    return f'{scale * how(values):.{digits}f}' if values else '–'


def _estimate_cell(estimates: list, quantity: str, scale: float) -> str:
    """'median / max' of the estimate's error over a level's runs: the median of the runs'
    medians, the largest of their maxima."""
    median = [e[f'{quantity}_median'] for e in estimates]
    largest = [e[f'{quantity}_max'] for e in estimates]
    return f'{_fmt(median, scale, 3, statistics.median)} / {_fmt(largest, scale, 3)}'


def table(outcomes: list, levels: list) -> list:
    """Markdown rows: one per level."""
    rows = [
        '| level | success | position error mm (mean / max) | orientation error ° (max) '
        '| largest slip mm | largest friction use '
        '| estimate error mm (median / max) | estimate error ° (median / max) | failures |',
        '| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |',
    ]
    for level in levels:
        runs = [o for o in outcomes if o.level == level.name]
        if not runs:
            continue
        ok = sum(o.success for o in runs)
        positions = [o.position_error for o in runs]
        mean = _fmt(positions, 1e3, 2, lambda v: sum(v) / len(v))
        failures = '; '.join(f'seed {o.seed}: {o.failure}' for o in runs if o.failure) or '–'
        estimates = [o.estimate_error for o in runs if o.estimate_error]
        rows.append(
            f'| {level.name} | {ok}/{len(runs)} | {mean} / {_fmt(positions, 1e3, 2)} '
            f'| {_fmt([o.orientation_error for o in runs], 180 / math.pi, 2)} '
            f'| {_fmt([o.slip for o in runs], 1e3, 2)} '
            f'| {_fmt([o.friction_use for o in runs], 1.0, 2)} '
            f'| {_estimate_cell(estimates, "position", 1e3)} '
            f'| {_estimate_cell(estimates, "orientation", 180 / math.pi)} | {failures} |'
        )
    return rows


def write_docs(path: Path, text: str) -> None:
    """Replace the part of `path` between DOCS_BEGIN and DOCS_END by `text`."""
    doc = path.read_text()
    if DOCS_BEGIN not in doc or DOCS_END not in doc:
        raise CliError(f'{path} has no sweep markers ({DOCS_BEGIN} ... {DOCS_END})')
    head, rest = doc.split(DOCS_BEGIN, 1)
    _, tail = rest.split(DOCS_END, 1)
    path.write_text(f'{head}{DOCS_BEGIN}\n{text}\n{DOCS_END}{tail}')


def run(args: argparse.Namespace) -> int:
    """Run the sweep; prints the table (and writes it to --write-docs); 0 if it ran, whatever
    the outcomes (they are the result)."""
    sweep = load_sweep(args.sweep)
    names = args.levels or (sweep.ci_levels if args.ci else [lv.name for lv in sweep.levels])
    unknown = sorted(set(names) - {lv.name for lv in sweep.levels})
    if unknown:
        raise CliError(
            f'unknown levels {unknown} (levels: {", ".join(lv.name for lv in sweep.levels)})'
        )
    levels = [lv for lv in sweep.levels if lv.name in names]
    seeds = args.seeds or (sweep.ci_seeds if args.ci else sweep.seeds)
    goal_position = sweep.ci_goal_position if args.ci else sweep.goal_position
    if args.goal_position is not None:
        goal_position = _position(list(args.goal_position), '--goal-position')
    out = args.out or REPO / 'runs' / f'sweep-{sweep.path.stem}'
    outcomes = []
    total = len(levels) * len(seeds)
    # SIGTERM ends the sweep as Ctrl-C does: the current run is stopped, not orphaned.
    previous = signal.signal(signal.SIGTERM, _exit_on_signal)
    try:
        for level in levels:
            for seed in seeds:
                run_dir = out / slug(level.name) / f'seed{seed}'
                result = (
                    kept_run(sweep, level, seed, run_dir, goal_position) if args.resume else None
                )
                kept = result is not None
                if not kept:
                    summary = run_scenario(
                        sweep, level, seed, run_dir, goal_position, args.composed
                    )
                    result = outcome(sweep, level, seed, summary, run_dir)
                outcomes.append(result)
                verdict = 'ok' if result.success else f'FAILED: {result.failure}'
                verdict += ' (kept)' if kept else ''
                print(
                    f'sweep: [{len(outcomes)}/{total}] {level.name}, seed {seed}: '
                    f'{verdict} ({run_dir})',
                    file=sys.stderr,
                    flush=True,
                )
    finally:
        signal.signal(signal.SIGTERM, previous)
    rows = table(outcomes, levels)
    size = 'CI size' if args.ci else 'size'
    target = (
        'its goal'
        if goal_position is None
        else f'goal {", ".join(f"{1e3 * v:g}" for v in goal_position)} mm relative'
    )
    text = '\n'.join(
        [
            f'Sweep `{sweep.path.name}` ({size}: {len(levels)} levels × '
            f'{len(seeds)} seeds {seeds}; scenario {sweep.scenario}, {target}, '
            f'asked in {sweep.goal_duration:g} s; success: goal SUCCEEDED, no drop, '
            f'within {1e3 * sweep.position_tolerance:g} mm and '
            f'{math.degrees(sweep.orientation_tolerance):.1f}°):',
            '',
            *rows,
        ]
    )
    print(text, flush=True)
    (out / 'table.md').write_text(text + '\n')
    with open(out / 'outcomes.json', 'w', encoding='utf-8') as f:
        json.dump([o.__dict__ for o in outcomes], f, indent=2)
    if args.write_docs:
        write_docs(args.write_docs, text)
    return 0
