"""Filter probe: does bounding how fast the policy's gains may change keep ``tsigl-safe`` from dropping?

Outside the paper's gain range (``--set k_max=8000``) ``tsigl-safe`` drops the cube under gains that switch
between 0 and K_max, and never under constant K_max (docs/findings/safe-filter.md, "Outside the paper's
gain range"). This probe clips K_RL to within ``RATE`` N/m of the applied (filtered) gains at every control
step, before the filter, and runs ``tsigl stress`` with each rate and seed. A rate of 0 is the method as it
ships. The bound is a prototype, patched into the task here, not a setting of the package.

``--set KEY=VALUE`` (repeatable) probes the filter's own settings the same way, which the CLI keeps fixed
for a method: ``--rates 0 --set contact_margin=1`` runs ``tsigl-safe`` with a 1 N model margin in its rows,
``--set cbf_rate=physics`` filters at every physics step.

    MUJOCO_GL=egl .venv/bin/python docs/findings/gain_rate_probe.py --rates 0,500,1000 --seeds 1,2,3 \
        [--object cube] [--policy bang-bang] [--k-max 8000] [--envs 16] [--steps 435] [--set KEY=VALUE ...]
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Iterator

import numpy as np

from tsigl.experiments.catalog import parse_seeds
from tsigl.experiments.stress import stress
from tsigl.overrides import parse_overrides
from tsigl.tasks import base
from tsigl.tasks.config import TaskConfig


@contextlib.contextmanager
def gain_rate_bound(rate: float) -> Iterator[None]:
    """K_RL clipped to [K − rate, K + rate] about the applied gains K while inside the block (0: off)."""
    if not (np.isfinite(rate) and rate >= 0):
        raise ValueError(f"rate must be a finite number >= 0, got {rate!r}")
    original = base.Task.gains_from_actions

    def bounded(self: base.Task, actions: np.ndarray) -> np.ndarray:
        k = original(self, actions)
        return np.clip(k, self.K - rate, self.K + rate) if rate > 0 else k

    base.Task.gains_from_actions = bounded
    try:
        yield
    finally:
        base.Task.gains_from_actions = original


def _rates(text: str) -> list[float]:
    try:
        rates = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        rates = []
    if not rates or any(not (np.isfinite(r) and r >= 0) for r in rates):
        raise SystemExit(f"--rates: give comma-separated numbers >= 0, got {text!r}")
    return rates


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", default="0,500,1000", help="gain-rate bounds, N/m per control step (0: off)")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--object", default="cube", help="an object, a list, or a set (train, eval, all)")
    ap.add_argument("--policy", default="bang-bang", help="a tsigl stress policy (random, bang-bang, kmax, ...)")
    ap.add_argument("--k-max", type=float, default=8000.0)
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--steps", type=int, default=435)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a task setting for every row, the method's own included (repeatable)")
    a = ap.parse_args()
    rates = _rates(a.rates)
    try:
        seeds = parse_seeds(a.seeds)
        fixed = {"k_max": "use --k-max", "threads": "the probe runs on one thread", "seed": "use --seeds",
                 "objects": "use --object", "n_envs": "use --envs", "method": "the probe filters with tsigl-safe",
                 "randomize": "stress runs randomized"}
        settings = parse_overrides(TaskConfig, a.set, "task", fixed=fixed)
    except ValueError as e:
        raise SystemExit(str(e)) from None
    if settings:
        print("settings: " + ", ".join(f"{k}={v}" for k, v in settings.items()))
    print("| rate (N/m per step) | seed | drops | drops per object | goal success | causes |\n|---|---|---|---|---|---|")
    for rate in rates:
        for seed in seeds:
            with gain_rate_bound(rate):
                res = stress("skill2-reposition", "tsigl-safe", a.policy, objects=a.object, envs=a.envs,
                             steps=a.steps, seed=seed, threads=1, k_max=a.k_max, progress=False, **settings)
            t = res["total"]
            per = ", ".join(f"{o} {r['drops']}" for o, r in res["objects"].items() if r["drops"]) or "–"
            causes = ", ".join(f"{k} {v}" for k, v in sorted(t["drops_by_cause"].items())) or "–"
            print(f"| {rate:g} | {seed} | {t['drops']} | {per} | {t['goal_success_rate']:.3f} | {causes} |",
                  flush=True)


if __name__ == "__main__":
    main()
