"""Matplotlib figures in the style of the paper's plots."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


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
