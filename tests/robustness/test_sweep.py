"""`cosam sweep`: the sweep file is checked, outcomes are named, and the CI size runs the §5
task in lockstep over its levels and seeds with every run accounted for."""

import json
import math
from pathlib import Path
import signal

import pytest
from toolutil import COSAM, log_text, run_cosam, tool_env
import yaml

from cosam_cli import sweep
from cosam_cli.graph import CliError
from cosam_core.model import load_model
from rosutil import managed_process, next_domain_id, wait_for

HANG_GUARD = 3600.0  # [s] wall for the whole CI-size sweep: a hang guard only
UNCERTAINTY = sweep.SWEEP_DIR / 'uncertainty.yaml'


def sweep_file(tmp_path: Path, **changes) -> Path:
    data = yaml.safe_load(UNCERTAINTY.read_text())
    data.update(changes)
    path = tmp_path / 'sweep.yaml'
    path.write_text(yaml.safe_dump(data, allow_unicode=True))
    return path


def test_the_uncertainty_sweep_covers_every_factor():
    loaded = sweep.load_sweep('uncertainty')

    def largest(name: str) -> float:
        return max(lv.simulator.get(name, 0.0) for lv in loaded.levels)

    assert largest('vision_position_noise') == pytest.approx(0.005)  # 5 mm
    assert largest('vision_orientation_noise') == pytest.approx(math.radians(3.0), 1e-3)
    assert largest('tactile_force_noise') == pytest.approx(0.1)  # 10%
    # Model error: the simulated world ±30% from the shared model the nodes believe.
    model = load_model()
    frictions = [
        lv.simulator['true_friction'] for lv in loaded.levels if 'true_friction' in lv.simulator
    ]
    masses = [
        lv.simulator['true_object_mass']
        for lv in loaded.levels
        if 'true_object_mass' in lv.simulator
    ]
    friction, mass = model.object.friction, model.object.mass
    assert (min(frictions), max(frictions)) == pytest.approx((0.7 * friction, 1.3 * friction))
    assert (min(masses), max(masses)) == pytest.approx((0.7 * mass, 1.3 * mass))
    assert largest('vision_loss') == 0.3 and largest('command_loss') == 0.1
    assert largest('vision_latency') == pytest.approx(0.05)
    blackouts = [
        lv.simulator['vision_blackout']
        for lv in loaded.levels
        if 'vision_blackout' in lv.simulator
    ]
    assert [1.0, 100000.0] == sorted(duration for _, duration in blackouts)  # 1 s; the rest
    latency = [lv for lv in loaded.levels if 'vision_latency' in lv.simulator]
    assert latency and all(
        lv.controller['vision_latency'] == lv.simulator['vision_latency'] for lv in latency
    )
    assert loaded.levels[0].name == 'nominal' and not loaded.levels[0].simulator
    assert len(loaded.ci_seeds) >= 2 and 'nominal' in loaded.ci_levels


@pytest.mark.parametrize(
    'changes, message',
    [
        ({'goal_duration': -1.0}, 'goal_duration'),
        ({'goal_duration': 'long'}, 'goal_duration'),
        ({'scenario': 'no_such_scenario'}, 'unknown scenario'),
        ({'seeds': []}, 'seeds'),
        ({'seeds': [1, -2]}, 'seeds'),
        ({'levels': [{'name': 'a'}, {'name': 'a'}]}, 'distinct names'),
        ({'levels': [{'name': 'a', 'simulator': [1, 2]}]}, 'mappings'),
        ({'levels': [{'simulator': {}}]}, 'needs a name'),
        ({'goal_position': [0.0, float('nan'), 0.1]}, 'goal_position'),
        ({'ci': {'levels': ['missing']}}, 'ci levels'),
        ({'levels': [{'name': 'a', 'simulator': {'friction': 0.5}}]}, 'true_friction'),
        ({'levels': [{'name': 'a', 'controller': {'model_file': 'm.yaml'}}]}, 'shared model'),
        ({'colour': 'red'}, 'unknown keys'),
    ],
)
def test_a_malformed_sweep_file_is_one_clear_error(tmp_path, changes, message):
    with pytest.raises(CliError, match=message):
        sweep.load_sweep(str(sweep_file(tmp_path, **changes)))


def test_outcomes_name_the_failure(tmp_path):
    loaded = sweep.load_sweep('uncertainty')
    level = loaded.levels[0]
    ok = {
        'result': {
            'code': 'SUCCEEDED',
            'reason': 'goal reached',
            'position_error': 1e-5,
            'orientation_error': 1e-4,
        },
        'dropped_at': None,
        'failure': None,
    }
    cases = [
        (ok, ''),
        ({**ok, 'dropped_at': 2.5}, 'ball dropped at 2.500 s'),
        ({**ok, 'failure': 'the graph is not up'}, 'run failed: the graph is not up'),
        (
            {
                **ok,
                'result': {
                    **ok['result'],
                    'code': 'ABORTED',
                    'reason': 'safe hold: finger 2 lost contact',
                },
            },
            'ABORTED: safe hold: finger 2 lost contact',
        ),
        ({**ok, 'result': {**ok['result'], 'position_error': 0.004}}, 'position error 4.00 mm'),
        (
            {**ok, 'result': None, 'stop_reason': '14 s simulated'},
            'no goal result (14 s simulated)',
        ),
    ]
    for summary, failure in cases:
        result = sweep.outcome(loaded, level, 1, summary, tmp_path)
        assert result.failure == failure and result.success == (failure == '')
    rows = sweep.table(
        [sweep.outcome(loaded, level, s, c[0], tmp_path) for s, c in enumerate(cases)], [level]
    )
    assert rows[2].startswith('| nominal | 1/6 | ')
    assert 'seed 1: ball dropped at 2.500 s' in rows[2]


def test_resume_keeps_a_succeeded_run_of_the_same_scenario_only(tmp_path):
    loaded = sweep.load_sweep('uncertainty')
    level, other = loaded.levels[0], loaded.levels[1]
    run_dir = tmp_path / 'seed1'
    run_dir.mkdir()
    scenario = sweep.level_scenario(loaded, level, 1, loaded.goal_position)
    (run_dir / 'sweep-scenario.yaml').write_text(
        yaml.safe_dump(scenario, sort_keys=False, allow_unicode=True)
    )
    succeeded = {
        'result': {'code': 'SUCCEEDED', 'position_error': 1e-5, 'orientation_error': 1e-4},
        'dropped_at': None,
        'failure': None,
    }
    summary = run_dir / 'summary.json'
    summary.write_text(json.dumps(succeeded))
    kept = sweep.kept_run(loaded, level, 1, run_dir, loaded.goal_position)
    assert kept is not None and kept.success and kept.seed == 1
    # Another seed, another level or another goal is another scenario: run again.
    assert sweep.kept_run(loaded, level, 2, run_dir, loaded.goal_position) is None
    assert sweep.kept_run(loaded, other, 1, run_dir, loaded.goal_position) is None
    assert sweep.kept_run(loaded, level, 1, run_dir, [0.0, 0.0, 0.02]) is None
    # A failed run, a damaged summary or none: run again.
    summary.write_text(json.dumps({**succeeded, 'dropped_at': 1.0}))
    assert sweep.kept_run(loaded, level, 1, run_dir, loaded.goal_position) is None
    summary.write_text('{')
    assert sweep.kept_run(loaded, level, 1, run_dir, loaded.goal_position) is None
    summary.unlink()
    assert sweep.kept_run(loaded, level, 1, run_dir, loaded.goal_position) is None


def test_write_docs_replaces_only_between_the_markers(tmp_path):
    doc = tmp_path / 'doc.md'
    doc.write_text(f'before\n{sweep.DOCS_BEGIN}\nold table\n{sweep.DOCS_END}\nafter\n')
    sweep.write_docs(doc, 'new table')
    assert doc.read_text() == f'before\n{sweep.DOCS_BEGIN}\nnew table\n{sweep.DOCS_END}\nafter\n'
    plain = tmp_path / 'plain.md'
    plain.write_text('no markers here\n')
    with pytest.raises(CliError, match='no sweep markers'):
        sweep.write_docs(plain, 'x')
    assert plain.read_text() == 'no markers here\n'


@pytest.mark.ros
@pytest.mark.graph
@pytest.mark.timeout(HANG_GUARD)  # six full §5 runs: beyond pytest.ini's 600 s per test
def test_the_ci_size_sweep_runs_every_level_and_seed_and_names_every_failure(tmp_path):
    out = tmp_path / 'sweep'
    result = run_cosam(
        ['sweep', '--ci', '--composed', '--out', str(out)],
        tool_env(next_domain_id()),
        timeout=HANG_GUARD,
    )
    assert result.returncode == 0, result.stderr[-4000:]
    loaded = sweep.load_sweep('uncertainty')
    outcomes = json.loads((out / 'outcomes.json').read_text())
    assert [(o['level'], o['seed']) for o in outcomes] == [
        (level, seed) for level in loaded.ci_levels for seed in loaded.ci_seeds
    ]
    for o in outcomes:
        assert o['success'] or o['failure'], o  # a failure always has a name
        run_dir = out / sweep.slug(o['level']) / f'seed{o["seed"]}'
        summary = json.loads((run_dir / 'summary.json').read_text())
        assert summary['failure'] is None, log_text(run_dir / 'run.log')[-3000:]
        assert o['slip'] is not None and o['friction_use'] is not None
    # The nominal §5 task always succeeds (the other levels: success or a named failure).
    for o in outcomes:
        if o['level'] == 'nominal':
            assert o['success'], o
            assert o['position_error'] < 1e-3
    table = (out / 'table.md').read_text()
    assert all(f'| {level} | ' in table for level in loaded.ci_levels)
    assert table in result.stdout


def processes_on_domain(domain_id: int) -> list:
    """Command lines of the processes whose environment has ROS_DOMAIN_ID=domain_id."""
    found = []
    for proc in Path('/proc').iterdir():
        try:
            environ = (proc / 'environ').read_bytes().split(b'\0')
            if f'ROS_DOMAIN_ID={domain_id}'.encode() in environ:
                found.append((proc / 'cmdline').read_bytes().replace(b'\0', b' ').decode())
        except (OSError, ValueError):
            continue
    return found


@pytest.mark.ros
@pytest.mark.graph
def test_sigterm_stops_the_sweep_and_the_run_it_was_doing(tmp_path):
    domain_id = next_domain_id()
    out = tmp_path / 'sweep'
    log = tmp_path / 'sweep.log'
    command = [
        str(COSAM),
        'sweep',
        '--ci',
        '--levels',
        'nominal',
        '--seeds',
        '1',
        '--composed',
        '--out',
        str(out),
    ]
    with managed_process(command, tool_env(domain_id), log) as proc:
        run_log = out / 'nominal' / 'seed1' / 'run.log'
        assert wait_for(lambda: run_log.exists() and 'goal:' in run_log.read_text(), 300.0), (
            log.read_text()[-3000:]
        )
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=120.0) == 128 + signal.SIGTERM, log.read_text()[-3000:]
    # Every process of the run (the run script, its nodes, the recorder) has ended with it.
    assert wait_for(lambda: not processes_on_domain(domain_id), 10.0), processes_on_domain(
        domain_id
    )
    assert 'stopped: SIGINT received' in run_log.read_text(), run_log.read_text()[-3000:]
