"""Table and figure of docs/findings/learning-study.md from the shipped short-budget runs.

    python docs/findings/learning_study.py

Each lever of the study trained skill 2 for 4000 control steps per env (250 PPO iterations of 96 envs), seed 1
(seed 2 where a row's label says so).
A lever is compared with the run that differs from it in that setting alone; where the baseline is a
paper-budget run, its first 250 iterations are the same computation as a 4000-step run of the same seed.
Prints the markdown table, writes it to reference-results/studies/learning-study.md (which the page
includes) and draws learning-study-curves.png next to this file.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from tsigl.experiments.kinds.training import goal_rate_curve
from tsigl.jsonio import read_jsonl

HERE = Path(__file__).parent
ROOT = HERE.parents[1] / "reference-results"
FIGURE = HERE / "learning-study-curves.png"
TABLE = ROOT / "studies" / "learning-study.md"

# label -> (run folder, the lever it measures, its deterministic evaluation at iteration 250 or None), under
# reference-results; a paper-budget baseline's evaluation is of its checkpoint 249, kept in studies/
S = "studies/"
RUNS: dict[str, tuple[str, str, str | None]] = {
    "paper's range, tsigl, Gaussian": ("ablation-skill2-paper/runs/tsigl-s1", "baseline (paper's PPO)", None),
    "paper's range, tsigl-safe, Gaussian": ("safety-skill2-paper/runs/tsigl-safe-s1", "baseline (recommended filter)",
                                            S + "safe-s1-iteration-249-eval-train.json"),
    "paper's range, tsigl-safe, Gaussian, tactile obs": (S + "safe-contacts-s1", "observation",
                                                         S + "safe-contacts-s1/eval-train.json"),
    "paper's range, tsigl-safe, Gaussian, λ = 0": (S + "safe-nolambda-s1", "reward terms",
                                                   S + "safe-nolambda-s1/eval-train.json"),
    "K_max 8000, tsigl, Gaussian": (S + "k8000-s1", "action range", S + "k8000-s1/eval-train.json"),
    "K_max 8000, tsigl-safe, Gaussian": (S + "safe-k8000-s1", "action range through tsigl-safe",
                                         S + "safe-k8000-s1/eval-train.json"),
    "K_max 8000, tsigl-safe, Gaussian, entropy 0": (S + "safe-k8000-noent-s1", "entropy bonus off",
                                                    S + "safe-k8000-noent-s1/eval-train.json"),
    "K_max 8000, tsigl-safe, Beta": (S + "safe-k8000-beta-s1", "bounded distribution",
                                     S + "safe-k8000-beta-s1/eval-train.json"),
    "K_max 8000, tsigl-safe, Beta, tactile obs": (S + "safe-k8000-beta-contacts-s1", "observation",
                                                  S + "safe-k8000-beta-contacts-s1/eval-train.json"),
    "K_max 8000, tsigl-safe, Beta, tactile obs, slack decay 0.5": (
        S + "safe-k8000-beta-contacts-decay05-s1", "filter: slack decay γ = 0.5",
        S + "safe-k8000-beta-contacts-decay05-s1/eval-train.json"),
    "K_max 8000, tsigl-safe, Beta, tactile obs, slack decay 0.1": (
        S + "safe-k8000-beta-contacts-decay01-s1", "filter: slack decay γ = 0.1",
        S + "safe-k8000-beta-contacts-decay01-s1/eval-train.json"),
    "K_max 8000, tsigl-safe, Beta, tactile obs, seed 2": (
        S + "safe-k8000-beta-contacts-s2", "the filter's baseline, another seed",
        S + "safe-k8000-beta-contacts-s2/eval-train.json"),
    "K_max 8000, tsigl-safe, Beta, tactile obs, slack decay 0.1, seed 2": (
        S + "safe-k8000-beta-contacts-decay01-s2", "filter: slack decay γ = 0.1, another seed",
        S + "safe-k8000-beta-contacts-decay01-s2/eval-train.json"),
}


def load(folder: Path, iterations: int) -> list[dict]:
    rows = read_jsonl(folder / "metrics.jsonl")
    if len(rows) < iterations:
        raise SystemExit(f"{folder}: {len(rows)} iterations logged, fewer than {iterations}")
    return rows[:iterations]


def eval_rate(path: Path) -> tuple[str, str]:
    """(per-object per-goal rates 'a / b / c / d', 'mean (drops)') of a shipped deterministic evaluation."""
    d = json.loads(path.read_text())
    per = d["objects"]
    rates = [per[o]["goal_success_rate"] for o in per]
    drops = sum(int(per[o]["drops"]) for o in per)
    return " / ".join(f"{r:.3f}" for r in rates), f"{np.mean(rates):.3f} ({drops})"


ITERATIONS = 250  # 4000 control steps per env of 16-step rollouts


def study() -> tuple[list[str], dict[str, dict]]:
    """The table's markdown lines and the figure's curves, from the shipped runs' first ITERATIONS iterations."""
    curves = {}
    lines = ["Skill 2, seed 1 (seed 2 where the run says so), 96 envs, the first 250 PPO iterations (4000 control "
             "steps per env) of each run "
             "(`python docs/findings/learning_study.py`):", "",
             "| run | lever | per-goal rate, iterations 201-250 | drops in training | action std, start → end "
             "| deterministic, training objects: cube / cuboid / cylinder / cone | mean (drops) |",
             "|---|---|---|---|---|---|---|"]
    for label, (rel, lever, ev) in RUNS.items():
        folder = ROOT / rel
        if not (folder / "metrics.jsonl").exists():
            lines.append(f"| {label} | {lever} | not shipped | | | | |")
            continue
        rows = load(folder, ITERATIONS)
        rate = goal_rate_curve(rows)
        drops = [r["drops_total"] for r in rows]
        std = [r["action_std"] for r in rows]
        per, mean = eval_rate(ROOT / ev) if ev and (ROOT / ev).exists() else ("", "")
        lines.append(f"| {label} | {lever} | {rate[-1]:.3f} | {drops[-1]} | {std[0]:.2f} → {std[-1]:.2f} "
                     f"| {per} | {mean} |")
        steps = [r["steps_per_env"] for r in rows]
        ema = [r["consecutive_successes_ema"] or 0.0 for r in rows]
        curves[label] = {"steps": steps, "n": 1, "ema_mean": ema, "ema_lo": ema, "ema_hi": ema,
                         "drops_mean": drops, "drops_lo": drops, "drops_hi": drops,
                         "rate_mean": rate, "rate_lo": rate, "rate_hi": rate}
    return lines, curves


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args(argv)
    lines, curves = study()
    print("\n".join(lines))
    TABLE.write_text("\n".join(lines) + "\n")
    from tsigl.viz.plots import plot_training_comparison

    plot_training_comparison(curves, FIGURE, title="skill 2, the study's short runs (seed 1 unless labelled)",
                             envs=96)
    print(f"\nwrote {TABLE.relative_to(HERE.parents[1])} and {FIGURE.relative_to(HERE.parents[1])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
