"""The main job as users run it: `scripts/run` (the §5 scenario, paper_s5) in both process
layouts, recording on and off, without the scene node (`--no-viz`; it runs in all the others),
and once as it is by default (with the plots).

For each configuration it starts the real `scripts/run`, reads its output as it comes, and
prints:

- wall time from `ready:` to the end of the watch (`stopping:` line: the goal's result), from
  the start to `ready:`, and the whole run (start to exit: start-up, stop, plots and summary
  included);
- simulated time from ready to done and the real-time factor (simulated / wall);
- CPU seconds of each child process (from /proc/<pid>/stat, utime + stime, all threads) and
  of the run script itself between ready and done, per lockstep sample (T0 = 2 ms) and in
  total; the children's pids from the run script's `started: NAME (pid N)` lines;
- the summary's lockstep exactness (summary.json: samples advanced without a command);
- in real time (`--clock realtime`, the simulator paced by the wall clock), the simulator's own
  count as the run's summary has it (summary.json `real_time`, `cosam_sim.command_timing`):
  the samples published from the loop's first command to the end of the run, the share of them
  whose own command never came (missed), and the latency from the simulator's publication of a
  sample to its receipt of the command stamped k, through every controller node (median, p99).

Only one node graph may run at a time on this machine: each run takes the lock `--lock`
(flock(2), as flock(1) takes it; do not wrap this script in `flock` on the same file, it would
wait for itself) and the load average at its start is printed. Numbers from a shared machine
are noisy: one run per configuration by default (`--runs N` for more).

Run: `source scripts/env.sh && python benchmarks/bench_main_job.py [--write]`; `--write` fills
the bench_main_job section of docs/benchmarks.md, the lockstep table and the real-time table
each from the runs of its kind, if any (`--json FILE` keeps the results, `--from-json FILE
--write` writes them later).
"""

import argparse
import datetime
import fcntl
import json
import os
from pathlib import Path
import platform
import re
import subprocess
import sys
import tempfile
import threading
import time
from typing import Optional

REPO = Path(__file__).resolve().parents[1]
RUN = REPO / 'scripts' / 'run'
DOC = REPO / 'docs' / 'benchmarks.md'
BEGIN = '<!-- bench_main_job: begin (benchmarks/bench_main_job.py --write replaces this) -->'
END = '<!-- bench_main_job: end -->'
BEGIN_REALTIME = (
    '<!-- bench_main_job realtime: begin (benchmarks/bench_main_job.py --write replaces this) -->'
)
END_REALTIME = '<!-- bench_main_job realtime: end -->'
LOCK = '/tmp/cosam-graph.lock'
T0 = 0.002  # [s] the simulator's control period (simulator.yaml)
CLOCK_TICKS = os.sysconf('SC_CLK_TCK')
HANG_GUARD = 1800.0  # [s] wall per run
# name -> extra arguments of scripts/run (always --scenario paper_s5)
CONFIGURATIONS = {
    'default': [],  # exactly `scripts/run`: plots too
    'separate': ['--no-plot'],
    'separate-norec': ['--no-record', '--no-plot'],
    'composed': ['--composed', '--no-plot'],
    'composed-norec': ['--composed', '--no-record', '--no-plot'],
    # The viewer pair: the scene node (on by default in all the above) left out.
    'separate-noviz': ['--no-plot', '--no-viz'],
    'composed-noviz': ['--composed', '--no-plot', '--no-viz'],
    # In real time: the simulator paced by the wall clock (missed samples and latency).
    'realtime': ['--clock', 'realtime', '--no-plot'],
    'composed-realtime': ['--composed', '--clock', 'realtime', '--no-plot'],
}
REALTIME = ('realtime', 'composed-realtime')
DESCRIPTIONS = {
    'default': 'separate, recording, plots',
    'separate': 'separate, recording',
    'separate-norec': 'separate, no recording',
    'composed': 'composed, recording',
    'composed-norec': 'composed, no recording',
    'separate-noviz': 'separate, recording, no scene node',
    'composed-noviz': 'composed, recording, no scene node',
    'realtime': 'separate, recording, real time',
    'composed-realtime': 'composed, recording, real time',
}
STARTED = re.compile(r'^started: (\S+) \(pid (\d+)\)')
STOPPING = re.compile(r'^stopping: ')


def _stat_cpu(path: str) -> Optional[float]:
    """utime + stime [s] of a /proc/.../stat file, None once it is gone."""
    try:
        with open(path) as f:
            fields = f.read().rsplit(')', 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def cpu_seconds(pid: int) -> Optional[tuple]:
    """(all threads, main thread) CPU of process `pid` [s], None once it is gone. The main
    thread runs the node's Python (executor, callbacks); the others are DDS's and rclpy's."""
    total = _stat_cpu(f'/proc/{pid}/stat')
    main = _stat_cpu(f'/proc/{pid}/task/{pid}/stat')
    return None if total is None or main is None else (total, main)


def _ms(seconds: Optional[float]) -> Optional[float]:
    return None if seconds is None else 1e3 * seconds


class Watcher:
    """Reads the run script's merged output line by line; notes the child pids and the wall
    times of `ready:` and `stopping:`, and the CPU of every process at both."""

    def __init__(self, proc: subprocess.Popen, log: Path):
        self.proc = proc
        self.log = log
        self.pids = {'run script': proc.pid}
        self.ready_at = self.done_at = None
        self.cpu_ready: dict = {}
        self.cpu_done: dict = {}
        self.lines: list = []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _sample(self) -> dict:
        return {name: cpu_seconds(pid) for name, pid in self.pids.items()}

    def _read(self) -> None:
        with open(self.log, 'w', encoding='utf-8') as log:
            for raw in self.proc.stdout:
                line = raw.decode('utf-8', errors='replace').rstrip('\n')
                now = time.monotonic()
                log.write(line + '\n')
                log.flush()
                self.lines.append(line)
                started = STARTED.match(line)
                if started:
                    self.pids[started.group(1)] = int(started.group(2))
                elif line.startswith('ready:') and self.ready_at is None:
                    self.ready_at = now
                    self.cpu_ready = self._sample()
                elif STOPPING.match(line) and self.done_at is None:
                    self.done_at = now
                    self.cpu_done = self._sample()


def run_once(name: str, args: list, out_dir: Path, lock: str) -> dict:
    """One `scripts/run` of configuration `name`; its figures."""
    run_dir = out_dir / name
    out_dir.mkdir(parents=True, exist_ok=True)
    command = [str(RUN), '--scenario', 'paper_s5', '--run-dir', str(run_dir), *args]
    lock_file = open(lock, 'a') if lock else None  # noqa: SIM115 (held for the run)
    try:
        if lock_file is not None:
            waited = time.monotonic()
            fcntl.flock(lock_file, fcntl.LOCK_EX)
            waited = time.monotonic() - waited
        else:
            waited = 0.0
        load = os.getloadavg()
        started = time.monotonic()
        proc = subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        watcher = Watcher(proc, out_dir / f'{name}.log')
        try:
            code = proc.wait(timeout=HANG_GUARD)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            code = proc.wait()
        finally:
            watcher.thread.join(10.0)
        ended = time.monotonic()
        load_end = os.getloadavg()
    finally:
        if lock_file is not None:
            lock_file.close()
    summary_path = run_dir / 'summary.json'
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    result = {
        'name': name,
        'command': ' '.join(['scripts/run', *command[1:3], *args]),
        'exit': code,
        'lock_wait': waited,
        'load': load[0],
        'load_end': load_end[0],
        'wall_total': ended - started,
        'summary': summary,
        'cpu': {},
    }
    if watcher.ready_at is None or watcher.done_at is None:
        result['error'] = f'no ready/stopping line (exit {code}); see {watcher.log}'
        return result
    result['wall'] = watcher.done_at - watcher.ready_at
    timing = summary.get('real_time')
    if timing is not None:
        # The simulator's own count (cosam_sim.command_timing), as the run's summary has it.
        result['realtime'] = {
            'published': timing['samples'],
            'missed': timing['missed_share'],
            'latency_median_ms': _ms(timing['latency_median']),
            'latency_p99_ms': _ms(timing['latency_p99']),
        }
    result['after_done'] = ended - watcher.done_at
    sim_end = summary.get('simulated_time')
    sim_ready = summary.get('simulated_time_at_ready') or 0.0
    result['simulated'] = None if sim_end is None else sim_end - sim_ready
    samples = None if result['simulated'] is None else result['simulated'] / T0
    result['samples'] = samples
    for process, before in watcher.cpu_ready.items():
        after = watcher.cpu_done.get(process)
        if before is None or after is None:
            continue
        cpu, main = after[0] - before[0], after[1] - before[1]
        result['cpu'][process] = {
            'seconds': cpu,
            'main_thread': main,
            'per_sample': cpu / samples if samples else None,
        }
    return result


def lockstep_text(summary: dict) -> str:
    total = summary.get('lockstep_timeouts')
    if total is None:
        return 'not heard'
    after = total - summary.get('lockstep_timeouts_before_ready', 0)
    if total == 0:
        return 'exact'
    if after == 0:
        return f'exact from ready ({total} before)'
    return f'{after} sample{"" if after == 1 else "s"} without a command after ready'


def result_text(summary: dict) -> str:
    result = summary.get('result') or {}
    return result.get('code', 'none')


def realtime_tables(results: list) -> str:
    """The real-time runs: wall and simulated time, missed samples, latency; the CPU table."""
    lines = [
        '| configuration | wall ready → done | simulated | real-time factor | samples from the '
        'first command | missed (no command of their own) | latency median / p99 | result | '
        'load at start |',
        '| --- | --- | --- | --- | --- | --- | --- | --- | --- |',
    ]
    for r in results:
        if 'error' in r:
            lines.append(
                f'| {DESCRIPTIONS[r["name"]]} | failed: {r["error"]} | | | | | | | '
                f'{r["load"]:.2f} |'
            )
            continue
        sim, rt = r['simulated'], r.get('realtime', {})
        rtf = sim / r['wall'] if sim else float('nan')
        command = ' '.join(['scripts/run', *CONFIGURATIONS[r['name']]])
        if rt.get('published'):
            missed = f'{100 * rt["missed"]:.1f} %'
            latency = (
                '—'
                if rt['latency_median_ms'] is None
                else f'{rt["latency_median_ms"]:.2f} / {rt["latency_p99_ms"]:.2f} ms'
            )
        else:
            missed = latency = 'not heard'
        lines.append(
            f'| {DESCRIPTIONS[r["name"]]}: `{command}` | {r["wall"]:.1f} s | {sim:.2f} s | '
            f'{rtf:.3f}× | {rt.get("published", 0)} | {missed} | {latency} | '
            f'{result_text(r["summary"])} | {r["load"]:.2f} |'
        )
    return '\n'.join(lines) + '\n\n' + cpu_table(results)


def tables(results: list) -> str:
    lines = [
        '| configuration | wall ready → done | simulated | real-time factor | '
        'samples / s | whole run (start → exit) | start → ready | after done (stop, plots, '
        'summary) | result | lockstep | load at start |',
        '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |',
    ]
    for r in results:
        if 'error' in r:
            lines.append(
                f'| {DESCRIPTIONS[r["name"]]} | failed: {r["error"]} | | | | | | | | | '
                f'{r["load"]:.2f} |'
            )
            continue
        to_ready = r['wall_total'] - r['wall'] - r['after_done']  # start → ready
        sim = r['simulated']
        rtf = sim / r['wall'] if sim else float('nan')
        command = ' '.join(['scripts/run', *CONFIGURATIONS[r['name']]])
        lines.append(
            f'| {DESCRIPTIONS[r["name"]]}: `{command}` | {r["wall"]:.1f} s | {sim:.2f} s | '
            f'{rtf:.3f}× | '
            f'{r["samples"] / r["wall"]:.0f} | {r["wall_total"]:.1f} s | {to_ready:.1f} s | '
            f'{r["after_done"]:.1f} s | {result_text(r["summary"])} | '
            f'{lockstep_text(r["summary"])} | {r["load"]:.2f} |'
        )
    return '\n'.join(lines) + '\n\n' + cpu_table(results)


def cpu_table(results: list) -> str:
    """CPU per sample of each process in the window from ready to done, per configuration."""
    processes = []
    for r in results:
        for p in r['cpu']:
            if p not in processes:
                processes.append(p)
    done = [r for r in results if 'error' not in r]
    lines = [
        '| process: CPU per sample (total, share of the main thread) | '
        + ' | '.join(DESCRIPTIONS[r['name']] for r in done)
        + ' |',
        '| --- |' + ' --- |' * len(done),
    ]
    for p in processes:
        cells = []
        for r in done:
            c = r['cpu'].get(p)
            cells.append(
                '—'
                if c is None
                else f'{1e3 * c["per_sample"]:.2f} ms ({c["seconds"]:.1f} s, main thread '
                f'{100 * c["main_thread"] / max(c["seconds"], 1e-9):.0f} %)'
            )
        lines.append(f'| {p} | ' + ' | '.join(cells) + ' |')
    cells = []
    for r in done:
        cpu = sum(c['seconds'] for c in r['cpu'].values())
        cells.append(
            f'{1e3 * cpu / r["samples"]:.2f} ms ({cpu:.1f} s; {cpu / r["wall"]:.2f} cores)'
        )
    lines.append('| all | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def write_doc(text: str, begin: str = BEGIN, end: str = END) -> None:
    """Replace the text between the markers `begin` and `end` of docs/benchmarks.md (after the
    lockstep table for the real-time markers, or at the end, the first time)."""
    doc = DOC.read_text()
    section = f'{begin}\n{text}\n{end}'
    if begin in doc and end in doc:
        head, rest = doc.split(begin, 1)
        doc = head + section + rest.split(end, 1)[1]
    elif begin != BEGIN and END in doc:
        head, rest = doc.split(END, 1)
        doc = head + END + '\n\n' + section + rest
    else:
        doc = (
            doc.rstrip('\n')
            + '\n\n## The main job (benchmarks/bench_main_job.py)\n\n'
            + section
            + '\n'
        )
    DOC.write_text(doc)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        '--configurations',
        nargs='+',
        default=list(CONFIGURATIONS),
        choices=list(CONFIGURATIONS),
        metavar='NAME',
        help=f'which to run (default: all: {", ".join(CONFIGURATIONS)})',
    )
    parser.add_argument('--runs', type=int, default=1, help='runs per configuration')
    parser.add_argument(
        '--lock', default=LOCK, help="flock'ed around each run (default: %(default)s; '' for none)"
    )
    parser.add_argument('--keep', type=Path, help='keep the run folders here')
    parser.add_argument('--json', type=Path, help='also write the results as JSON here')
    parser.add_argument(
        '--write',
        action='store_true',
        help='fill the bench_main_job section of docs/benchmarks.md',
    )
    parser.add_argument(
        '--from-json',
        type=Path,
        metavar='FILE',
        help='print (and --write) the results of an earlier --json instead of running',
    )
    args = parser.parse_args()
    if args.from_json:
        saved = json.loads(args.from_json.read_text())
        return report(
            saved['results'],
            datetime.datetime.fromisoformat(saved['when']),
            saved['lock'],
            args.write,
        )
    out_dir = args.keep or Path(tempfile.mkdtemp(prefix='bench_main_job-'))
    out_dir.mkdir(parents=True, exist_ok=True)
    when = datetime.datetime.now(datetime.timezone.utc)
    results = []
    for i in range(args.runs):
        for name in args.configurations:
            tag = name if args.runs == 1 else f'{name}-{i + 1}'
            print(
                f'bench_main_job: {tag}: waiting for the lock, then scripts/run '
                f'{" ".join(CONFIGURATIONS[name])}',
                file=sys.stderr,
                flush=True,
            )
            r = run_once(name, CONFIGURATIONS[name], out_dir / f'run{i + 1}', args.lock)
            results.append(r)
            print(
                f'bench_main_job: {tag}: '
                + (
                    r.get('error')
                    or f'{r["wall"]:.1f} s ready → done, {r["simulated"]:.2f} s simulated, '
                    f'load {r["load"]:.2f}'
                ),
                file=sys.stderr,
                flush=True,
            )
    if args.json:
        args.json.write_text(
            json.dumps(
                {'when': when.isoformat(), 'lock': args.lock, 'results': results},
                indent=2,
                default=str,
            )
        )
    return report(results, when, args.lock, args.write)


def report(results: list, when: datetime.datetime, lock: str, write: bool) -> int:
    """Print the tables (and write them into docs/benchmarks.md); the exit status."""
    for kind, chosen, markers, make in (
        ('lockstep', [r for r in results if r['name'] not in REALTIME], (BEGIN, END), tables),
        (
            'real time',
            [r for r in results if r['name'] in REALTIME],
            (BEGIN_REALTIME, END_REALTIME),
            realtime_tables,
        ),
    ):
        if not chosen:
            continue
        runs = sorted({r['name'] for r in chosen})
        per = 'one run' if len(chosen) == len(runs) else f'{len(chosen) // len(runs)} runs'
        text = (
            f'Measured {when:%Y-%m-%d %H:%M} UTC on a {os.cpu_count()}-core '
            f'{platform.machine()} machine, {per} per configuration, each `scripts/run '
            f'--scenario paper_s5 ...` (the §5 task, {kind}) under `flock {lock}`; the '
            'machine shared with other sessions (load average at the start of each run in the '
            'table).\n\n' + make(chosen)
        )
        print(text + '\n')
        if write:
            write_doc(text, *markers)
    return 0 if all('error' not in r and r['exit'] == 0 for r in results) else 1


if __name__ == '__main__':
    sys.exit(main())
