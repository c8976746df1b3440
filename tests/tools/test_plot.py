"""`cosam plot` on a recording made here: the run script with the simulator alone, driven in
lockstep by a synthetic controller that also publishes grasp forces and status, stopped by
--duration; the figures are real images with the expected curves; damaged files are handled.
The object radius of the grasp quality is the recorded model's, else --model FILE's, else the
default model file's."""

import re

from matplotlib import image
from mcap.reader import make_reader
import numpy as np
import pytest
from runutil import run_script, wait_ready
from toolutil import PEER, TIMEOUT, log_text, run_cosam, tool_env

from cosam_cli import recording as rec
from cosam_cli.plot import EXIT_BAD_MODEL, plot_recording
from cosam_core.model import dump_model, load_model
from rosutil import managed_process, next_domain_id, python_args

CONTROLLER = PEER.with_name('synthetic_controller.py')
DURATION = '0.4'  # [s] simulated
FIGURES = (
    'fig4_top_view.png',
    'fig7_contact_trajectories.png',
    'fig8_grasp_forces.png',
    'contact_paths.png',
    'grasp_quality.png',
    'tracking_error.png',
)
FINGER_RGB = {'tab:blue': (31, 119, 180), 'tab:orange': (255, 127, 14), 'tab:green': (44, 160, 44)}
RED_RGB = (214, 39, 40)  # tab:red: the /cosam/status curves
ENV = tool_env(next_domain_id())  # cosam plot talks to no graph


@pytest.fixture(scope='module')
def recorded_run(tmp_path_factory):
    """(run dir, run log) of a sim-only run with the synthetic controller, ended by
    --duration after DURATION simulated seconds."""
    tmp_path = tmp_path_factory.mktemp('plot')
    with run_script(tmp_path, '--scenario', 'sim_only', '--duration', DURATION, '--no-viz') as (
        proc,
        log,
        env,
        run_dir,
    ):
        wait_ready(proc, log)
        with managed_process(python_args(CONTROLLER), env, tmp_path / 'controller.log'):
            assert proc.wait(timeout=TIMEOUT * 3) == 0, log_text(log)
    return run_dir, log


def pixels(path) -> np.ndarray:
    """The RGB pixels of a PNG as integers 0..255, shape (H, W, 3)."""
    data = image.imread(str(path))
    assert data.ndim == 3 and data.shape[0] > 100 and data.shape[1] > 100
    return (np.asarray(data[:, :, :3]) * 255).round().astype(int)


def colour_fraction(rgb: np.ndarray, colour: tuple, tolerance: int = 12) -> float:
    """Fraction of pixels within `tolerance` of `colour` in every channel."""
    return float(np.mean(np.all(np.abs(rgb - np.array(colour)) <= tolerance, axis=-1)))


def test_the_run_stops_itself_and_plots(recorded_run):
    run_dir, log = recorded_run
    text = log_text(log)
    assert f'stopped: {DURATION} s simulated' in text, text
    for name in FIGURES:
        assert f'plot: {run_dir / name}' in text, text
        assert (run_dir / name).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    match = re.search(r'grasp quality from the contacts: ([0-9.]+)', text)
    assert match, text
    assert float(match.group(1)) == pytest.approx(0.80, abs=0.01)  # the §5 grasp: 0.80


def test_cosam_plot_draws_the_expected_curves(recorded_run, tmp_path):
    run_dir, _ = recorded_run
    out = tmp_path / 'plots'
    result = run_cosam(['plot', str(run_dir / 'recording.mcap'), '-o', str(out)], env=ENV)
    assert result.returncode == 0, result.stderr
    assert sorted(result.stdout.split()) == sorted(str(out / n) for n in FIGURES)
    for name in FIGURES:
        rgb = pixels(out / name)
        not_white = float(np.mean(np.any(rgb < 245, axis=-1)))
        assert 0.01 < not_white < 0.9, (name, not_white)
        assert len(np.unique(rgb.reshape(-1, 3) // 16, axis=0)) > 8, name
    # One curve per finger (its colour) in figures 4, 7 and 8.
    for name in ('fig4_top_view.png', 'fig7_contact_trajectories.png', 'fig8_grasp_forces.png'):
        rgb = pixels(out / name)
        for colour, value in FINGER_RGB.items():
            assert colour_fraction(rgb, value) > 1e-4, (name, colour)
    # Figure 8: the desired forces (black dashes) drawn too.
    assert colour_fraction(pixels(out / 'fig8_grasp_forces.png'), (0, 0, 0), 30) > 1e-3
    # Quality and tracking: the synthetic controller's /cosam/status curve.
    for name in ('grasp_quality.png', 'tracking_error.png'):
        assert colour_fraction(pixels(out / name), RED_RGB) > 1e-4, name


def test_truncated_recording_plots_what_it_can(recorded_run, tmp_path):
    run_dir, _ = recorded_run
    data = (run_dir / 'recording.mcap').read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[: int(len(data) * 0.6)])
    result = run_cosam(['plot', str(cut), '-o', str(tmp_path / 'cut')], env=ENV)
    assert result.returncode == 0, result.stderr
    assert 'is truncated or damaged' in result.stderr and 'Traceback' not in result.stderr
    assert (tmp_path / 'cut' / 'fig7_contact_trajectories.png').exists()


@pytest.mark.parametrize(
    'content, message',
    [
        (b'', 'is not an MCAP file'),
        (b'this is not a recording at all', 'is not an MCAP file'),
        (b'\x89MCAP0\r\n\x01\xff\xff\xff', 'nothing readable'),
    ],
)
def test_corrupt_recordings_are_one_line_errors(tmp_path, content, message):
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(content)
    result = run_cosam(['plot', str(bad)], env=ENV)
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and 'Traceback' not in result.stderr, (
        result.stderr
    )


def test_missing_file_and_topics(tmp_path, recorded_run):
    result = run_cosam(['plot', str(tmp_path / 'none.mcap')], env=ENV)
    assert result.returncode == 1 and 'no such file' in result.stderr
    run_dir, _ = recorded_run
    # The compressed bytes of the middle chunk zeroed: the file reads up to that chunk.
    recording = run_dir / 'recording.mcap'
    with open(recording, 'rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 3, 'the recording should span several chunks'
    chunk = chunks[len(chunks) // 2]
    data = bytearray(recording.read_bytes())
    start = chunk.chunk_start_offset + chunk.chunk_length - chunk.compressed_size
    data[start : start + 64] = bytes(64)
    damaged = tmp_path / 'damaged.mcap'
    damaged.write_bytes(bytes(data))
    result = run_cosam(['plot', str(damaged), '-o', str(tmp_path / 'd')], env=ENV)
    assert result.returncode == 0, result.stderr
    assert 'Traceback' not in result.stderr and 'truncated or damaged' in result.stderr, (
        result.stderr
    )


def test_recording_without_controller_topics_skips_with_notes(recorded_run, tmp_path):
    """Only the simulator's topics: figure 8 from the measured forces alone, tracking error
    skipped, each with a note."""
    run_dir, _ = recorded_run
    written, notes = plot_recording(
        run_dir / 'recording.mcap', tmp_path, topics=(rec.CONTACTS, rec.TRUTH_POSE)
    )
    assert sorted(p.name for p in written) == sorted(set(FIGURES) - {'tracking_error.png'})
    assert any('measured forces only' in n for n in notes), notes
    assert any(n.startswith('tracking error skipped') for n in notes), notes


def test_the_radius_is_the_recorded_model_s_else_the_model_file_s(recorded_run, tmp_path):
    run_dir, _ = recorded_run
    mcap = run_dir / 'recording.mcap'
    raw = rec.read_raw(mcap, (rec.MODEL,))
    nodes = [
        name
        for name, _ in rec.recorded_models(rec.Decoded(raw.messages[rec.MODEL], [], rec.MODEL), [])
    ]
    assert {'/cosam_run', '/simulator'} <= set(nodes), nodes
    smaller = dump_model(
        load_model().with_overrides({'object': {'radius': 0.03}}), tmp_path / 'smaller.yaml'
    )
    # Recorded: the recording's model; a --model FILE that differs is named as not used.
    _, notes = plot_recording(mcap, tmp_path / 'a')
    assert not [n for n in notes if 'model' in n], notes
    _, notes = plot_recording(mcap, tmp_path / 'b', smaller)
    assert f'{smaller} not used: the recording carries its model (/cosam/model' in ' '.join(
        notes
    ), notes
    # Not recorded (a recording made before the nodes published it): the file's, or the
    # default model file's, and a note says which.
    without = (rec.CONTACTS, rec.TRUTH_POSE)
    _, notes = plot_recording(mcap, tmp_path / 'c', topics=without)
    assert 'no /cosam/model in the recording: R = 35 mm from the default model file' in notes
    _, notes = plot_recording(mcap, tmp_path / 'd', smaller, topics=without)
    assert f'no /cosam/model in the recording: R = 30 mm from {smaller}' in notes


def test_a_bad_model_file_is_exit_2(recorded_run, tmp_path):
    run_dir, _ = recorded_run
    bad = tmp_path / 'bad.yaml'
    bad.write_text(dump_model(load_model(), bad).read_text().replace('sphere', 'cube'))
    result = run_cosam(
        ['plot', str(run_dir / 'recording.mcap'), '--model', str(bad), '-o', str(tmp_path)],
        env=ENV,
    )
    assert result.returncode == EXIT_BAD_MODEL
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "object.shape 'cube' is unknown" in lines[0], result.stderr
    assert not list(tmp_path.glob('*.png'))
