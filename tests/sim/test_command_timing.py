"""How a real-time loop's commands keep up (cosam_sim.command_timing, tier 1), and the real-time
simulator's report of it on /diagnostics, the node driven by hand in this process (tier 2)."""

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
import pytest

from cosam_sim.command_timing import CommandTiming, CommandTimingReport
from cosam_sim.diagnostics import REALTIME, command_timing_of
from graphutil import simulator_in_process

pytestmark = pytest.mark.ros

RESOLUTION = 1e-4  # [s]


def timing(history: int = 4) -> CommandTiming:
    return CommandTiming(history, RESOLUTION, 1.0)


def within_a_bin(reported: float, exact: float) -> bool:
    """A quantile is the upper edge of its bin: at most one bin above the exact value."""
    return exact - 1e-12 <= reported <= exact + RESOLUTION + 1e-12


def test_samples_count_from_the_first_command_and_each_answered_one_has_its_latency():
    t = timing()
    t.published(0, 10.0)  # the controller is not up: not counted
    t.published(1, 10.002)
    t.published(2, 10.004)
    assert t.command(2, 10.0055) == pytest.approx(0.0015)
    # 0 and 1 left without their command before the first: the loop was not closed yet.
    report = t.report()
    assert (report.samples, report.missed) == (1, 0)
    assert within_a_bin(report.latency_median, 0.0015)
    assert report.latency_p99 == report.latency_median
    t.published(3, 10.006)
    t.published(4, 10.008)
    assert t.command(4, 10.009) == pytest.approx(0.001)  # 3 is missed: its command never came
    report = t.report()
    assert (report.samples, report.missed) == (3, 1)
    assert report.missed_share == pytest.approx(1 / 3)


def test_a_late_command_answers_its_sample_an_older_or_unknown_one_nothing():
    t = timing(history=4)
    t.command(0, 0.0)  # closes the loop before any sample: nothing to answer
    for k in range(1, 4):
        t.published(k, 0.002 * k)
    assert t.command(1, 0.0075) == pytest.approx(0.0055)  # late, still pending: answered
    assert t.command(1, 0.008) is None  # the same again
    assert t.command(9, 0.008) is None  # never published
    for k in range(4, 10):
        t.published(k, 0.002 * k)  # 2, 3, 4, 5 fall out of the history unanswered
    assert t.command(2, 0.02) is None
    report = t.report()
    assert (report.samples, report.missed) == (5, 4)
    assert report.latency_median == report.latency_p99
    assert within_a_bin(report.latency_median, 0.0055)


def test_median_and_p99_are_nearest_rank_quantiles_within_a_bin():
    t = timing(history=2)
    t.command(-1, 0.0)
    latencies = np.linspace(0.001, 0.1, 200)
    for k, latency in enumerate(latencies):
        t.published(k, 1.0 * k)
        t.command(k, 1.0 * k + latency)
    report = t.report()
    assert report.samples == 200 and report.missed == 0
    for q, value in ((0.5, report.latency_median), (0.99, report.latency_p99)):
        assert within_a_bin(value, np.sort(latencies)[int(np.ceil(q * 200)) - 1])


def test_a_latency_beyond_the_histogram_counts_in_its_last_bin():
    t = CommandTiming(4, 0.01, 0.1)
    t.published(0, 0.0)
    t.command(0, 5.0)
    assert t.report().latency_median == pytest.approx(0.11)


def test_a_sample_published_again_is_counted_once():
    """A reset of the grasp publishes the current sample again: not a new sample."""
    t = timing()
    t.published(0, 0.0)
    t.command(0, 0.001)
    t.published(0, 0.0015)
    assert t.command(0, 0.002) is None
    t.published(1, 0.002)
    t.published(2, 0.004)
    t.command(2, 0.005)
    report = t.report()
    assert (report.samples, report.missed) == (3, 1)


def test_no_command_no_samples_and_no_latency():
    t = timing()
    for k in range(10):
        t.published(k, 0.002 * k)
    assert t.report() == CommandTimingReport(0, 0, None, None)
    assert t.report().missed_share == 0.0


@pytest.mark.parametrize(
    'history, resolution, max_latency', [(0, 1e-4, 1.0), (4, 0.0, 1.0), (4, 0.1, 0.1)]
)
def test_a_bad_configuration_is_refused(history, resolution, max_latency):
    with pytest.raises(ValueError):
        CommandTiming(history, resolution, max_latency)


def realtime_simulator(**overrides):
    """A real-time SimulatorNode in this process (graphutil.simulator_in_process)."""
    return simulator_in_process(clock_mode='realtime', **overrides)


def test_the_realtime_simulator_reports_its_command_timing_on_diagnostics():
    """The node's own path, driven sample by sample (no timer spun: deterministic): sample 0
    answered, 1 not, 2 answered; its status says 1 of 3 missed, a WARN above 1 %; a reset of
    the grasp (sample 2 published again) counts nothing."""
    with realtime_simulator() as node:
        published = []
        node.diagnostics_pub.publish = published.append
        targets = node.sim.targets.copy()
        node._command(0, targets)  # the command of sample 0
        node._advance()
        node._advance()
        node._command(2 * node.period_ns, targets)  # sample 1 got none
        node._publish_state()  # as a reset of the grasp does
        node._command(2 * node.period_ns, targets)  # and a controller's copy of command 2
        node._publish_realtime_diagnostics()
        (status,) = published[-1].status
        report = command_timing_of(status)
        assert status.name == REALTIME and status.level == DiagnosticStatus.WARN
        assert (report.samples, report.missed) == (3, 1)
        assert 0.0 < report.latency_median <= report.latency_p99
        assert status.message.startswith(
            '1 of 3 samples since the first command without their own command (33.3 %); '
            'latency median '
        )
        assert published[-1].header.stamp.nanosec == 2 * node.period_ns


def test_a_command_lost_by_the_fault_leaves_its_sample_missed():
    """command_loss: the lost commands (seeded draws) are not counted as answers."""
    with realtime_simulator(command_loss=0.3, seed=4) as node:
        targets = node.sim.targets.copy()
        samples = 40
        for k in range(samples):
            node._command(k * node.period_ns, targets)
            node._advance()
        report = node.command_timing.report()
        assert 0 < node.lost_commands < samples
        assert report.samples - report.missed == samples - node.lost_commands
