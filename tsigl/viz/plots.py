"""Matplotlib figures in the style of the paper's plots."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


def plot_pulse_traces(results: dict, cfg, path: str) -> None:
    """Skill 1 (paper Fig. 5b): object displacement under the external force pulse, per direction."""
    names = list(results)
    fig, axes = plt.subplots(1, len(names), figsize=(4.2 * len(names), 3.2), squeeze=False)
    for ax, name in zip(axes[0], names):
        tr = results[name]["trace"]
        for d, ys in tr["displacement_mm"].items():
            ax.plot(tr["t"], ys, label=d, lw=1.2)
        ax.axvspan(cfg.pulse_start, cfg.pulse_end, color="0.85", label=f"{cfg.pulse_n} N")
        ax.set_title(name)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("displacement (mm)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_learning_curve(metrics_jsonl: str | Path, path: str | Path) -> None:
    """Consecutive-success EMA and cumulative drops against env steps, from a run's metrics.jsonl."""
    import json

    rows = [json.loads(line) for line in Path(metrics_jsonl).read_text().splitlines() if line.strip()]
    if not rows:
        raise ValueError(f"{metrics_jsonl} has no metrics rows")
    x = [r["env_steps"] for r in rows]
    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.2))
    a.plot(x, [r["consecutive_successes_ema"] for r in rows], color="tab:red", label="TSIGL")
    a.set_xlabel("env steps")
    a.set_ylabel("consecutive successes (EMA)")
    a.grid(alpha=0.3)
    b.plot(x, [r["drops_total"] for r in rows], color="tab:red")
    b.set_xlabel("env steps")
    b.set_ylabel("object drops (cumulative)")
    b.grid(alpha=0.3)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
