"""The simulator's /diagnostics statuses (cosam_sim.diagnostics, tier 1): what is written reads
back, a status that does not read is None, and the levels."""

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
import pytest

from cosam_sim import diagnostics
from cosam_sim.command_timing import CommandTimingReport


def test_the_lockstep_status_reads_back_and_warns_once_a_sample_advanced_alone():
    exact = diagnostics.lockstep_status(0, 'simulator')
    assert exact.level == DiagnosticStatus.OK
    assert exact.message == 'every sample advanced on its command'
    assert diagnostics.lockstep_timeouts_of(exact) == 0
    late = diagnostics.lockstep_status(3, 'simulator')
    assert late.level == DiagnosticStatus.WARN and late.hardware_id == 'simulator'
    assert late.message == '3 sample(s) advanced without a command so far'
    assert diagnostics.lockstep_timeouts_of(late) == 3


@pytest.mark.parametrize(
    'report',
    [
        CommandTimingReport(6500, 4400, 0.00545, 0.0221),
        CommandTimingReport(10, 0, 0.0004, 0.0009),
        CommandTimingReport(4, 4, None, None),  # none answered: no latency
        CommandTimingReport(0, 0, None, None),
    ],
)
def test_the_real_time_status_reads_back_as_the_report_it_was_written_from(report):
    status = diagnostics.realtime_status(report, 0.01, 'simulator')
    assert diagnostics.command_timing_of(status) == report
    assert status.name == diagnostics.REALTIME and status.hardware_id == 'simulator'
    assert status.message == (report.describe() if report.samples else 'no sample answered yet')


def test_the_real_time_status_warns_above_the_missed_share():
    report = CommandTimingReport(1000, 10, 0.001, 0.002)  # 1 % missed
    assert diagnostics.realtime_status(report, 0.01, 's').level == DiagnosticStatus.OK
    assert diagnostics.realtime_status(report, 0.009, 's').level == DiagnosticStatus.WARN


def test_a_status_that_does_not_read_is_none():
    report = CommandTimingReport(120, 30, 0.004, 0.009)
    real_time = diagnostics.realtime_status(report, 0.01, 'simulator')
    lockstep = diagnostics.lockstep_status(2, 'simulator')
    # Each reader takes its own status only.
    assert diagnostics.command_timing_of(lockstep) is None
    assert diagnostics.lockstep_timeouts_of(real_time) is None
    unreadable = [
        DiagnosticStatus(name=diagnostics.REALTIME, values=real_time.values[:1]),
        DiagnosticStatus(
            name=diagnostics.REALTIME,
            values=[
                KeyValue(key=v.key, value='many' if v.key == diagnostics.MISSED_KEY else v.value)
                for v in real_time.values
            ],
        ),
    ]
    for status in unreadable:
        assert diagnostics.command_timing_of(status) is None
    assert diagnostics.lockstep_timeouts_of(DiagnosticStatus(name=diagnostics.LOCKSTEP)) is None
    no_count = DiagnosticStatus(
        name=diagnostics.LOCKSTEP,
        values=[KeyValue(key=diagnostics.LOCKSTEP_TIMEOUTS_KEY, value='')],
    )
    assert diagnostics.lockstep_timeouts_of(no_count) is None
