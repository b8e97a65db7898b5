"""Torch's thread count around a rollout, and the PPO update's threads for a training run.

Torch's intra-op threads spin while they wait for work; beside MuJoCo's threads stepping the envs, they
slow both. Training and evaluation therefore run the policy on one thread during rollouts, and training
gives the PPO update the cores while the simulator is idle (:func:`tsigl.rl.train.ppo_iteration`).
Nothing is set at import: the caller's setting is restored on exit.

The update gets the simulator's threads (the run's ``threads`` setting), since the simulator is idle then,
and falls back to one thread as soon as an update runs far slower than the ones before it
(:class:`UpdateThreads`). Both matter on a small machine: alone on 2 cores, two threads make the update
about 1.5 times faster; with another busy process beside it, two threads made it 15 times slower, since
torch's threads wait on each other when one of them is descheduled. The count is a setting of the run,
not a reading of the machine's load, so that a rerun of the same command computes the same numbers.
"""

from __future__ import annotations

import contextlib
import statistics
from collections.abc import Iterator

import torch


@contextlib.contextmanager
def torch_threads(n: int) -> Iterator[None]:
    """Run the body with ``torch.set_num_threads(n)``, then restore the previous count."""
    if not (isinstance(n, int) and n >= 1):
        raise ValueError(f"torch threads must be a positive integer, got {n!r}")
    prev = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(prev)


class UpdateThreads:
    """The PPO update's torch threads for one training run: ``n`` now, and :meth:`record` of every
    update's wall time, which drops ``n`` to 1 for the rest of the run when an update takes more than
    ``slow_factor`` times the median of the previous ones at the same count, and at least ``min_excess_s``
    more (a core was taken; the floor keeps the millisecond updates of small networks from tripping it)."""

    def __init__(self, n: int, slow_factor: float = 3.0, min_excess_s: float = 1.0):
        if not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
            raise ValueError(f"update threads must be a positive integer, got {n!r}")
        if not slow_factor > 1:
            raise ValueError(f"slow_factor must be > 1, got {slow_factor!r}")
        if not min_excess_s >= 0:
            raise ValueError(f"min_excess_s must be >= 0 seconds, got {min_excess_s!r}")
        self.n, self.slow_factor, self.min_excess_s = n, float(slow_factor), float(min_excess_s)
        self.why = ""
        self._seconds: list[float] = []

    def record(self, seconds: float) -> None:
        """Note one update's wall time; fall back to one thread if it was far slower than usual."""
        if self.n > 1 and len(self._seconds) >= 3:
            usual = statistics.median(self._seconds)
            if seconds > self.slow_factor * usual and seconds - usual >= self.min_excess_s:
                self.n, self.why = 1, (f"an update took {seconds:.2f} s against a median of {usual:.2f} s: "
                                       "another process took a core")
                self._seconds = []
                return
        self._seconds = (self._seconds + [float(seconds)])[-20:]
