"""A training change against the shipped reference runs over the first N iterations (default 500 = 8k steps).

``python benchmarks/learning_vs_reference.py RUN [RUN ...] [--ref REF ...] [--iterations 500]`` prints, for
each run folder (its ``metrics.jsonl``), the figures of the learning table in
``docs/findings/training-speed.md``: the success EMA averaged over the last 50 of the first N iterations,
the per-goal success rate (the iterations' ``goal_success_rate``, averaged) over those 50 and over all N,
the drops in the N iterations, and the median env-steps/s. The reference runs default to the shipped
skill-2 TSIGL runs of the paper-budget ablation.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tsigl import jsonio  # noqa: E402

REFERENCE = [ROOT / f"reference-results/ablation-skill2-paper/runs/tsigl-s{s}" for s in (1, 2)]


def figures(run: Path, iterations: int) -> dict:
    rows = [r for r in jsonio.read_jsonl(run / "metrics.jsonl") if r["iteration"] < iterations]
    if len(rows) < iterations:
        raise SystemExit(f"error: {run} has {len(rows)} of the {iterations} iterations asked for")
    tail = rows[-50:]
    rate = [r["goal_success_rate"] for r in rows if r.get("goal_success_rate") is not None]
    rate_tail = [r["goal_success_rate"] for r in tail if r.get("goal_success_rate") is not None]
    return {"run": str(run.relative_to(ROOT) if run.is_relative_to(ROOT) else run),
            "success_ema_last50": round(statistics.fmean(r["consecutive_successes_ema"] for r in tail), 2),
            "goal_rate_last50": round(statistics.fmean(rate_tail), 3), "goal_rate_all": round(statistics.fmean(rate), 3),
            "drops": int(rows[-1]["drops_total"]),
            "env_steps_per_s": round(statistics.median(r["steps_per_s"] for r in rows), 1),
            "update_s": round(statistics.median(r["learn_time"] for r in rows), 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--ref", nargs="*", type=Path, default=REFERENCE)
    ap.add_argument("--iterations", type=int, default=500)
    a = ap.parse_args()
    if a.iterations < 50:
        raise SystemExit("error: --iterations must be >= 50 (the figures average the last 50)")
    for run in [*a.ref, *a.runs]:
        if not (run / "metrics.jsonl").is_file():
            raise SystemExit(f"error: no metrics.jsonl in {run}")
    print("| run | success EMA, last 50 | per-goal rate, last 50 | per-goal rate, all | drops | env-steps/s | update s |")
    print("|---|---|---|---|---|---|---|")
    for run in [*a.ref, *a.runs]:
        f = figures(run, a.iterations)
        print(f"| {f['run']} | {f['success_ema_last50']} | {f['goal_rate_last50']} | {f['goal_rate_all']} | "
              f"{f['drops']} | {f['env_steps_per_s']} | {f['update_s']} |")


if __name__ == "__main__":
    main()
