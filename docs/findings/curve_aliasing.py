"""How much of a training curve is the episode schedule: ``python docs/findings/curve_aliasing.py RUN [RUN ...]``.

For each run folder (its ``metrics.jsonl``), over the last two thirds of training: the success EMA's
variation around its 200-iteration running mean, relative to its mean, and its dominant period; and the
same variation of q / (1 − q), the consecutive successes that the per-goal success rate q (50-iteration
mean) implies. Envs that start in step end their 50-success episodes in step, so the EMA, which samples
the episodes that end, oscillates with the schedule; the per-goal rate does not depend on it.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from tsigl import jsonio
from tsigl.experiments.kinds.training import goal_rate_curve


def _detrended(x: np.ndarray, w: int = 200) -> np.ndarray:
    return (x - np.convolve(x, np.ones(w) / w, mode="same"))[w:-w]


def main(runs: list[str]) -> None:
    if not runs:
        raise SystemExit(__doc__.strip().splitlines()[0])
    for run in runs:
        rows = jsonio.read_jsonl(Path(run) / "metrics.jsonl")
        if len(rows) < 700:
            raise SystemExit(f"{run}: {len(rows)} iterations; this needs at least 700")
        n_env = rows[0]["steps_per_env"]  # control steps per iteration
        seg = slice(len(rows) // 3, len(rows))
        ema = np.array([r["consecutive_successes_ema"] for r in rows])[seg]
        q = np.clip(np.array(goal_rate_curve(rows))[seg], 0.0, 1.0 - 1e-9)
        implied = q / (1.0 - q)
        e, g = _detrended(ema), _detrended(implied)
        spec = np.abs(np.fft.rfft(e - e.mean()))[1:]
        period = 1.0 / np.fft.rfftfreq(len(e))[1:][int(np.argmax(spec))]
        print(f"{run}: success EMA varies by {e.std() / ema.mean():.3f} of its mean, dominant period "
              f"{period:.0f} iterations ({period * n_env:.0f} control steps); the per-goal rate's q/(1-q) by "
              f"{g.std() / implied.mean():.3f}")


if __name__ == "__main__":
    main(sys.argv[1:])
