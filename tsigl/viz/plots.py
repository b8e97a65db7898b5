"""Matplotlib figures in the style of the paper's plots."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from tsigl.tasks.methods import METHOD_RECORDS
from tsigl.jsonio import read_jsonl


def _subplots(*args, figsize=None, **kw):
    """``pyplot.subplots`` without pyplot: a figure that no backend manages, saved by ``savefig`` alone, so
    that importing or calling this module neither switches the caller's matplotlib backend nor needs a
    display."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kw)


def plot_pulse_traces(results: dict, cfg, path: str) -> None:
    """Skill 1 (paper Fig. 5b): object displacement under the external force pulse, per direction."""
    names = list(results)
    fig, axes = _subplots(1, len(names), figsize=(4.2 * len(names), 3.2), squeeze=False)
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


def plot_learning_curve(metrics_jsonl: str | Path, path: str | Path) -> None:
    """Consecutive-success EMA and cumulative drops against env steps, from a run's metrics.jsonl."""
    rows = read_jsonl(metrics_jsonl)
    if not rows:
        raise ValueError(f"{metrics_jsonl} has no metrics rows")
    x = [r["env_steps"] for r in rows]
    fig, (a, b) = _subplots(1, 2, figsize=(9, 3.2))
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


# ---- experiment figures (tsigl experiment NAME) ---------------------------------------------------
#: Colours and line styles of the methods (their records' ``style``, after the paper's figures) and of fixed gains.
METHOD_STYLES: dict[str, dict] = {**{n: dict(m.style) for n, m in METHOD_RECORDS.items() if m.style},
                                   "ftodg": {"color": "#495057", "ls": "--"}}


#: Line styles of the k-th unnamed curve, one per pass through the ten default colours, so that up to forty
#: curves on one axis each look different.
CYCLE_LINESTYLES: tuple[str, ...] = ("-", "--", "-.", ":")


def _style(key: str, k: int) -> dict:
    return METHOD_STYLES.get(key, {"color": f"C{k % 10}", "ls": CYCLE_LINESTYLES[(k // 10) % len(CYCLE_LINESTYLES)]})


def _save(fig, path: str | Path) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def plot_training_comparison(curves: dict, path: str | Path, labels: dict[str, str] | None = None,
                             title: str = "", envs: int | None = None,
                             paper_marks: dict[str, list[tuple[float, float]]] | None = None) -> None:
    """Paper Fig. 5(b, c) / 7(b, c): success EMA and cumulative drops against training steps.

    ``curves[method]`` holds equal-length sequences ``steps`` (control steps per env), ``ema_mean``,
    ``ema_lo``, ``ema_hi``, ``drops_mean``, ``drops_lo``, ``drops_hi`` (the band is min-max over seeds)
    and ``n`` (seeds). ``paper_marks[method]`` are (step, successes) points from the paper, drawn as
    stars where they fall inside our step range. The top axis gives total env steps when ``envs`` is set.
    """
    labels = labels or {}
    rates = all("rate_mean" in c for c in curves.values()) and bool(curves)
    if rates:  # the per-goal success rate as a third panel: the curve that does not alias with the episodes
        fig, (a, b, r_ax) = _subplots(1, 3, figsize=(14, 3.6))
    else:
        fig, (a, b) = _subplots(1, 2, figsize=(10, 3.6))
    xmax = max((max(c["steps"]) for c in curves.values() if len(c["steps"])), default=1)
    marked = False
    for k, (m, c) in enumerate(curves.items()):
        st = _style(m, k)
        lab = f"{labels.get(m, m)} (n={c['n']})"
        x = [0, *c["steps"]]  # training starts at 0 successes (EMA) and 0 drops
        for ax, key in ((a, "ema"), (b, "drops")):
            ax.plot(x, [0.0, *c[f"{key}_mean"]], color=st["color"], ls=st["ls"], lw=1.6, label=lab)
            ax.fill_between(x, [0.0, *c[f"{key}_lo"]], [0.0, *c[f"{key}_hi"]], color=st["color"], alpha=0.18, lw=0)
        if rates:
            r_ax.plot(c["steps"], c["rate_mean"], color=st["color"], ls=st["ls"], lw=1.6, label=lab)
            r_ax.fill_between(c["steps"], c["rate_lo"], c["rate_hi"], color=st["color"], alpha=0.18, lw=0)
        for sx, sy in (paper_marks or {}).get(m, []):
            if sx <= 1.05 * xmax:
                a.plot([sx], [sy], marker="*", ms=11, color=st["color"], mec="k", mew=0.6, ls="none")
                marked = True
    if marked:
        a.plot([], [], marker="*", ms=9, color="0.5", mec="k", ls="none", label="paper")
    a.set_ylabel("consecutive successes (EMA 0.1)")
    b.set_ylabel("object drops (cumulative)")
    axes = (a, b)
    if rates:
        r_ax.set_ylabel("per-goal success rate (50-iteration mean)")
        axes = (a, b, r_ax)
    for ax in axes:
        ax.set_xlabel("control steps per env")
        ax.grid(alpha=0.3)
        lo, hi = ax.get_ylim()
        ax.set_ylim(0, hi if hi > 0 else 1)
        ax.set_xlim(left=0)
        if envs:
            top = ax.secondary_xaxis("top", functions=(lambda x, n=envs: x * n, lambda x, n=envs: x / n))
            top.set_xlabel(f"env steps ({envs} envs)", fontsize=8)
            top.tick_params(labelsize=7)
    if rates:  # the rates that matter lie near 1: start the axis just below the lowest
        lows = [v for c in curves.values() for v in c["rate_lo"] if v == v]
        r_ax.set_ylim(max(0.0, min(lows, default=0.0) - 0.02), 1.0)
    a.legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title, fontsize=10)
    _save(fig, path)


def plot_deploy_bars(table: dict, path: str | Path, title: str = "") -> None:
    """Paper Fig. 8 as bars: per skill, per object, FTODG and TSIGL (ours, ±std) with the paper's values.

    ``table[skill][object]`` = {"ftodg": (mean, err), "tsigl": (mean, err), "paper_ftodg": v,
    "paper_tsigl": v}; missing entries are skipped.
    """
    skills = list(table)
    fig, axes = _subplots(1, len(skills), figsize=(5.2 * len(skills), 3.6), squeeze=False)
    for ax, skill in zip(axes[0], skills):
        objs = list(table[skill])
        x = range(len(objs))
        for j, pol in enumerate(("ftodg", "tsigl")):
            st = _style(pol, j)
            xs = [i + (j - 0.5) * 0.38 for i in x]
            means = [table[skill][o].get(pol, (float("nan"), 0))[0] for o in objs]
            errs = [table[skill][o].get(pol, (0, 0))[1] for o in objs]
            ax.bar(xs, means, width=0.36, yerr=errs, color=st["color"], alpha=0.85, capsize=3,
                   label=f"{'FTODG' if pol == 'ftodg' else 'TSIGL'} (ours)")
            paper = [table[skill][o].get(f"paper_{pol}") for o in objs]
            ax.plot(xs, [float("nan") if p is None else p for p in paper], ls="none", marker="_", ms=22, mew=2.5,
                    color="k" if pol == "tsigl" else "0.45", label=f"{'FTODG' if pol == 'ftodg' else 'TSIGL'} (paper)")
        ax.set_xticks(list(x))
        ax.set_xticklabels([o.replace("_", "\n") for o in objs], fontsize=8)
        ax.set_ylabel("consecutive successes at first reset")
        ax.set_title(skill.replace("skill", "Skill "))
        ax.set_ylim(0, 64)
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].legend(fontsize=7, loc="upper center", ncol=2)
    if title:
        fig.suptitle(title, fontsize=10)
    _save(fig, path)


def plot_step_response(series: dict, path: str | Path, delta: float | None = None, title: str = "") -> None:
    """Paper Fig. 9: orientation error after one goal rotation.

    ``series[label]`` = {"t", "mean", "lo", "hi"} and optionally "style" (a :data:`METHOD_STYLES` key).
    """
    fig, ax = _subplots(figsize=(6, 3.4))
    for k, (lab, s) in enumerate(series.items()):
        st = _style(s.get("style", lab), k)
        ax.plot(s["t"], s["mean"], color=st["color"], ls=st["ls"], lw=1.6, label=lab)
        ax.fill_between(s["t"], s["lo"], s["hi"], color=st["color"], alpha=0.15, lw=0)
    if delta is not None:
        ax.axhline(delta, color="0.4", lw=0.8, ls=":", label=f"δ = {delta} rad")
    ax.set_xlabel("time after the goal step (s)")
    ax.set_ylabel("orientation error (rad)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    _save(fig, path)


def plot_slip_forces(results: dict, path: str | Path, paper_n: float | None = None, ramp_max_n: float | None = None) -> None:
    """Paper Fig. 4(a): the external force each object's grasp withstands, worst and best of ±x, ±y, ±z."""
    names = list(results)
    fig, ax = _subplots(figsize=(max(5.0, 1.1 * len(names) + 2), 3.4))
    x = list(range(len(names)))
    worst = [results[n]["max_force_n"] for n in names]
    best = [results[n]["max_force_best_direction_n"] for n in names]
    ax.bar([i - 0.2 for i in x], worst, width=0.38, color="#e8590c", label="worst direction (ours)")
    ax.bar([i + 0.2 for i in x], best, width=0.38, color="#f3a683", label="best direction (ours)")
    if paper_n is not None:
        ax.axhline(paper_n, color="k", ls="--", lw=1.0, label=f"paper: held up to {paper_n} N")
    if ramp_max_n is not None:
        ax.axhline(ramp_max_n, color="0.6", ls=":", lw=0.8, label=f"ramp end {ramp_max_n} N (held)")
    ax.set_xticks(x)
    ax.set_xticklabels([n.replace("_", "\n") for n in names], fontsize=8)
    ax.set_ylabel("slip force (N)")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7)
    _save(fig, path)


def plot_pulse_grid(results: dict, cfg, path: str | Path, ncols: int = 4) -> None:
    """Paper Fig. 4(b) for every object: displacement under the external force pulse, per direction."""
    names = list(results)
    ncols = min(ncols, len(names))
    nrows = (len(names) + ncols - 1) // ncols
    fig, axes = _subplots(nrows, ncols, figsize=(3.6 * ncols, 2.8 * nrows), squeeze=False)
    for k, ax in enumerate(axes.flat):
        if k >= len(names):
            ax.axis("off")
            continue
        tr = results[names[k]]["trace"]
        for d, ys in tr["displacement_mm"].items():
            ax.plot(tr["t"], ys, label=d, lw=1.1)
        ax.axvspan(cfg.pulse_start, cfg.pulse_end, color="0.88")
        ax.set_title(names[k], fontsize=9)
        ax.set_xlabel("time (s)", fontsize=8)
        ax.set_ylabel("displacement (mm)", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=6, ncol=2, title=f"{cfg.pulse_n} N pulse", title_fontsize=6)
    _save(fig, path)
