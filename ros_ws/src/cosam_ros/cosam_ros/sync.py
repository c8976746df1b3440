"""Combine the inputs of one control sample k, and only of the same k (eq. (11) stamps).

Each controller node registers the inputs it needs for a sample. Every input is stored under
the sample index of its own stamp; for sample k the synchronizer looks input `name` up at
`key(k)` (k itself for data sampled every period; the newest camera frame for vision, see
`vision_sample`). When all inputs of sample k are there, the callback runs once for k. A
sample still incomplete when a later one completes is dropped (its inputs are stale): the
node holds, it does not guess.
"""

from collections.abc import Callable
from typing import Any, Optional


def vision_sample(k: int, frame_period: int, latency: int) -> int:
    """Sample index of the newest camera frame available at sample k.

    frame_period: samples between frames (≥ 1); latency: samples from capture to delivery.
    Frames are captured at multiples of `frame_period` and stamped with their capture time.
    """
    seen = k - latency
    return -1 if seen < 0 else seen - seen % frame_period


PRUNE_FRACTION = 0.1  # old inputs are forgotten in steps of this share of the history


class SampleSynchronizer:
    """Calls `callback(k, inputs)` once per control sample k whose required inputs all came.

    tick: the input that exists at every sample (e.g. joint states); others: {name: key}
    with key(k) the sample index under which that input of sample k is stored (None: k);
    history: how many samples of inputs are kept; on_repeat: called with k when the tick of
    the last sample done comes again (re-sent: in lockstep the simulator re-sends the sample
    it waits for), None: ignored like other re-sent ticks.
    """

    def __init__(
        self,
        tick: str,
        others: dict,
        callback: Callable[[int, dict], Any],
        history: int = 200,
        on_repeat: Optional[Callable[[int], Any]] = None,
    ):
        self.tick = tick
        self.keys: dict = {name: (key or (lambda k: k)) for name, key in others.items()}
        self.callback = callback
        self.on_repeat = on_repeat
        self.history = history
        self.store: dict = {tick: {}, **{name: {} for name in others}}
        self.last_done = -1
        self.dropped = 0
        self._pruned_below = -history
        self._prune_step = max(1, int(history * PRUNE_FRACTION))
        # (name, table, key) per other input; key None: stored under k itself.
        self._others = [(name, self.store[name], key) for name, key in others.items()]

    def _complete(self, k: int) -> bool:
        for _, table, key in self._others:
            if (k if key is None else key(k)) not in table:
                return False
        return True

    def add(self, name: str, sample: int, msg: Any) -> None:
        """Store input `name` stamped at sample `sample`; run the callback if that completes
        a sample (the newest complete one; older incomplete ones are dropped)."""
        if sample < 0 or (name == self.tick and sample <= self.last_done):
            # Not a sample instant, or a sample done already (re-sent).
            if sample == self.last_done >= 0 and name == self.tick and self.on_repeat:
                self.on_repeat(sample)
            return
        self.store[name].setdefault(sample, msg)
        ticks = self.store[self.tick]
        complete: Optional[int] = None
        for k in sorted(ticks, reverse=True) if len(ticks) > 1 else ticks:
            if k <= self.last_done:
                break
            if self._complete(k):
                complete = k
                break
        if complete is None:
            self._prune(sample)
            return
        inputs = {self.tick: ticks[complete]}
        for other, table, key in self._others:
            inputs[other] = table[complete if key is None else key(complete)]
        if len(ticks) > 1:
            self.dropped += sum(1 for j in ticks if self.last_done < j < complete)
            for k in [k for k in ticks if k <= complete]:
                del ticks[k]
        else:
            ticks.clear()
        self.last_done = complete
        self._prune(complete)
        self.callback(complete, inputs)

    def _prune(self, newest: int) -> None:
        """Forget inputs older than `history` samples; amortised: every PRUNE_FRACTION of
        the history (so up to history · (1 + PRUNE_FRACTION) samples are kept)."""
        oldest = min(newest, self.last_done) - self.history
        if oldest - self._pruned_below < self._prune_step:
            return
        for table in self.store.values():
            for k in [k for k in table if k < oldest]:
                del table[k]
        self._pruned_below = oldest
