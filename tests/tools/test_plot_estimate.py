"""`cosam plot`'s object state estimate figure on a recording written with the project's MCAP
writer: the estimate 1 mm off the ground truth along x with σ 2 mm, the camera 3 mm off; the
figure shows the estimate's error curve inside its ±2σ band, and the camera's error."""

import math

from geometry_msgs.msg import PoseStamped, PoseWithCovarianceStamped
from matplotlib import image
import numpy as np
from pytest import approx
from toolutil import RecordingWriter

from cosam_cli.plot import plot_recording
from cosam_ros import topics
from cosam_ros.conversions import time_from_sample

PERIOD_NS = 10_000_000  # [ns] between recorded samples
SAMPLES = 50
BLUE = (31, 119, 180)  # tab:blue, the x curve


def write_recording(path, estimate: bool = True) -> None:
    storage = RecordingWriter(path)

    def write(topic: str, type_name: str, msg, k: int) -> None:
        storage.write(topic, type_name, msg, k * PERIOD_NS)

    for k in range(SAMPLES):
        stamp = time_from_sample(k, PERIOD_NS)
        centre = np.array([0.0, 0.0, 0.1 + 1e-3 * k])
        for topic, offset in ((topics.GROUND_TRUTH_OBJECT_POSE, 0.0), (topics.OBJECT_POSE, 3e-3)):
            msg = PoseStamped()
            msg.header.stamp, msg.header.frame_id = stamp, topics.WORLD_FRAME
            msg.pose.position.x, msg.pose.position.z = offset, float(centre[2])
            msg.pose.orientation.w = 1.0
            write(topic, 'geometry_msgs/msg/PoseStamped', msg, k)
        if estimate:
            msg = PoseWithCovarianceStamped()
            msg.header.stamp, msg.header.frame_id = stamp, topics.WORLD_FRAME
            msg.pose.pose.position.x, msg.pose.pose.position.z = 1e-3, float(centre[2])
            msg.pose.pose.orientation.w = 1.0
            msg.pose.covariance = np.diag([4e-6] * 3 + [math.radians(1.0) ** 2] * 3).reshape(-1)
            write(
                topics.OBJECT_POSE_ESTIMATE, 'geometry_msgs/msg/PoseWithCovarianceStamped', msg, k
            )
    storage.close()


def test_the_estimate_figure_shows_its_error_and_band(tmp_path):
    recording = tmp_path / 'estimate.mcap'
    write_recording(recording)
    written, notes = plot_recording(recording, tmp_path)
    figure = tmp_path / 'object_estimate.png'
    assert figure in written, notes
    rgb = (image.imread(figure)[:, :, :3] * 255).astype(int)
    blue = np.all(np.abs(rgb - np.array(BLUE)) <= 12, axis=2)
    assert blue.mean() > 1e-3  # the x error curve is drawn
    # The ±2σ bands (±4 mm, ±2° here, each axis's tint laid over the others): a tinted area
    # of a large share of the figure, neither white nor grey.
    tinted = (rgb.min(axis=2) > 120) & (rgb.max(axis=2) < 240) & (np.ptp(rgb, axis=2) > 10)
    assert tinted.mean() > 0.3


def test_without_an_estimate_the_figure_is_skipped_with_a_note(tmp_path):
    recording = tmp_path / 'camera.mcap'
    write_recording(recording, estimate=False)
    written, notes = plot_recording(recording, tmp_path)
    assert tmp_path / 'object_estimate.png' not in written
    assert any('estimate error skipped' in note for note in notes)


def test_the_sweep_reads_the_estimate_error_of_a_recording(tmp_path):
    """`cosam sweep`'s per-run metrics: the estimate's error size against the ground truth
    (1 mm along x at every sample, no rotation), and no slip without ground-truth contacts."""
    from cosam_cli.sweep import recording_metrics

    path = tmp_path / 'recording.mcap'
    write_recording(path)
    slip, friction_use, estimate = recording_metrics(path)
    assert slip is None and friction_use is None
    assert estimate['position_median'] == estimate['position_max'] == approx(1e-3, abs=1e-12)
    assert estimate['orientation_max'] == approx(0.0, abs=1e-9)
    without = tmp_path / 'without.mcap'
    write_recording(without, estimate=False)
    assert recording_metrics(without)[2] is None
