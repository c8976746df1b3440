"""The simulator's statuses on /diagnostics (diagnostic_msgs/DiagnosticStatus), written and read
here only, so that the simulator and whoever reads it (the run script, tests) agree:

- the lockstep's (`LOCKSTEP`): OK while every sample advanced on its command, WARN with the
  count of samples advanced after `lockstep_timeout` without one (`LOCKSTEP_TIMEOUTS_KEY`);
- the real-time loop's (`REALTIME`): how the commands keep up (cosam_sim.command_timing):
  samples since the first command, those without their own command, and the latency from a
  sample's publication to its command (median and p99 [s], empty before a sample is answered);
  WARN above `realtime_missed_share_warn` of the samples missed.

The simulator publishes them in a DiagnosticArray stamped with its current sample, latched:
the newest holds the counts so far.
"""

from typing import Optional

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from cosam_sim.command_timing import CommandTimingReport

LOCKSTEP = 'simulator: lockstep'  # the lockstep's status name
LOCKSTEP_TIMEOUTS_KEY = 'lockstep_timeouts'  # samples advanced without a command
REALTIME = 'simulator: real time'  # the real-time loop's status name
SAMPLES_KEY = 'samples'
MISSED_KEY = 'samples_missed'
LATENCY_MEDIAN_KEY = 'latency_median'  # [s]
LATENCY_P99_KEY = 'latency_p99'  # [s]


def lockstep_status(timeouts: int, hardware_id: str) -> DiagnosticStatus:
    """The lockstep's status after `timeouts` samples advanced without a command."""
    return DiagnosticStatus(
        level=DiagnosticStatus.WARN if timeouts else DiagnosticStatus.OK,
        name=LOCKSTEP,
        hardware_id=hardware_id,
        message=(
            f'{timeouts} sample(s) advanced without a command so far'
            if timeouts
            else 'every sample advanced on its command'
        ),
        values=[KeyValue(key=LOCKSTEP_TIMEOUTS_KEY, value=str(timeouts))],
    )


def lockstep_timeouts_of(status: DiagnosticStatus) -> Optional[int]:
    """The samples advanced without a command of a lockstep status; None for another status
    or one whose count does not read."""
    if status.name != LOCKSTEP:
        return None
    values = _values(status)
    try:
        return int(values[LOCKSTEP_TIMEOUTS_KEY])
    except (KeyError, ValueError):
        return None


def realtime_status(
    report: CommandTimingReport, missed_share_warn: float, hardware_id: str
) -> DiagnosticStatus:
    """The real-time loop's status of `report`: WARN above `missed_share_warn` [-] missed."""
    values = {
        SAMPLES_KEY: report.samples,
        MISSED_KEY: report.missed,
        LATENCY_MEDIAN_KEY: report.latency_median,
        LATENCY_P99_KEY: report.latency_p99,
    }
    return DiagnosticStatus(
        level=(
            DiagnosticStatus.WARN
            if report.missed_share > missed_share_warn
            else DiagnosticStatus.OK
        ),
        name=REALTIME,
        hardware_id=hardware_id,
        message=report.describe() if report.samples else 'no sample answered yet',
        values=[
            KeyValue(key=key, value='' if value is None else str(value))
            for key, value in values.items()
        ],
    )


def command_timing_of(status: DiagnosticStatus) -> Optional[CommandTimingReport]:
    """The command timing of a real-time status; None for another status or one that does not
    read."""
    if status.name != REALTIME:
        return None
    values = _values(status)

    def seconds(key: str) -> Optional[float]:
        text = values[key]
        return float(text) if text else None

    try:
        return CommandTimingReport(
            int(values[SAMPLES_KEY]),
            int(values[MISSED_KEY]),
            seconds(LATENCY_MEDIAN_KEY),
            seconds(LATENCY_P99_KEY),
        )
    except (KeyError, ValueError):
        return None


def _values(status: DiagnosticStatus) -> dict:
    return {v.key: v.value for v in status.values}
