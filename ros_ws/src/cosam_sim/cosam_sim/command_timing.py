"""How the commands of a real-time loop keep up with its samples (ROS-free).

The simulator (or a real hand's driver) publishes the sensors of sample k at wall time t_k and
takes the command stamped k when it comes. A sample is answered when its own command comes
while the sample is still among the last `history` published; otherwise it is missed (the hand
holds an older command through it). The latency of an answered sample is the wall time from
t_k to its command. Samples count from the first command: before it the loop is not closed
(the controller is still starting). Latencies are kept as a histogram of `resolution` bins up
to `max_latency`, so that a run of any length takes fixed memory.
"""

from collections import OrderedDict
from dataclasses import dataclass
import math
from typing import Optional

import numpy as np


@dataclass(frozen=True)
class CommandTimingReport:
    """What a `CommandTiming` saw since the loop's first command."""

    samples: int  # samples published since the first command, those still pending excluded
    missed: int  # of those, the samples whose own command never came
    latency_median: Optional[float]  # [s] of the answered samples; None: none answered
    latency_p99: Optional[float]  # [s]; None: none answered

    @property
    def missed_share(self) -> float:
        """missed / samples [-] (0 before any sample)."""
        return self.missed / self.samples if self.samples else 0.0

    def describe(self) -> str:
        """One line for a person: the samples missed and, once one was answered, the latency."""
        text = (
            f'{self.missed} of {self.samples} sample{"" if self.samples == 1 else "s"} since '
            f'the first command without their own command ({100 * self.missed_share:.1f} %)'
        )
        if self.latency_median is not None:
            text += (
                f'; latency median {1e3 * self.latency_median:.2f} ms, '
                f'p99 {1e3 * self.latency_p99:.2f} ms'
            )
        return text


class CommandTiming:
    """The answered and missed samples of a real-time loop, and the latencies of its commands.

    history: samples a command may lag behind the newest published one and still answer its
    own (≥ 1); resolution: latency histogram bin [s] (> 0); max_latency: latencies above it
    count in the last bin [s] (> resolution).
    """

    def __init__(self, history: int, resolution: float, max_latency: float):
        if history < 1:
            raise ValueError(f'history must be at least 1 sample, got {history}')
        if not (resolution > 0.0 and max_latency > resolution):
            raise ValueError(
                f'need 0 < resolution < max_latency, got {resolution} and {max_latency} s'
            )
        self.history = history
        self.resolution = resolution
        self._bins = np.zeros(int(math.ceil(max_latency / resolution)) + 1, dtype=np.int64)
        self._pending: OrderedDict = OrderedDict()  # sample -> wall time published [s]
        self._newest = None  # the newest sample published
        self._closed = False  # a command came: samples count from here
        self._missed = 0
        self._answered = 0

    def published(self, k: int, t: float) -> None:
        """Sample k was published at wall time t [s]; a sample not newer than the newest one
        published (the same sample again, e.g. after a reset of the grasp) is ignored."""
        if self._newest is not None and k <= self._newest:
            return
        self._newest = k
        self._pending[k] = t
        while len(self._pending) > self.history:
            self._settle(answered=False)

    def command(self, k: int, t: float) -> Optional[float]:
        """The command stamped k came at wall time t [s]: its latency [s], or None if k is not
        a pending sample (answered already, too old, or not published)."""
        published = self._pending.get(k)
        if published is None:
            self._closed = True
            return None
        # The samples before k were not answered by now: an older command will not come.
        while next(iter(self._pending)) != k:
            self._settle(answered=False)
        self._closed = True
        self._settle(answered=True)
        latency = max(0.0, t - published)
        self._bins[min(int(latency / self.resolution), len(self._bins) - 1)] += 1
        return latency

    def _settle(self, answered: bool) -> None:
        self._pending.popitem(last=False)
        if not self._closed:
            return
        if answered:
            self._answered += 1
        else:
            self._missed += 1

    def report(self) -> CommandTimingReport:
        """The counts so far and the median and 99th percentile latency (each the upper edge
        of its histogram bin: within `resolution` above the true value; a latency above
        `max_latency` is reported as the last bin's upper edge, max_latency + resolution)."""
        return CommandTimingReport(
            self._answered + self._missed,
            self._missed,
            self._quantile(0.5),
            self._quantile(0.99),
        )

    def _quantile(self, q: float) -> Optional[float]:
        if not self._answered:
            return None
        rank = max(1, math.ceil(q * self._answered))  # the nearest-rank quantile
        index = int(np.searchsorted(np.cumsum(self._bins), rank))
        return (index + 1) * self.resolution
