"""The "training" kind, and the training runs of every kind: train or resume a run, its summary, the
learning curves over seeds and the method comparison's tables.

A run is finished when its final checkpoint (``model_<iterations-1>.pt``) exists; finished runs are
skipped, unfinished ones continue with ``train(..., resume=True)`` from their newest checkpoint.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np

from tsigl import jsonio
from tsigl.experiments import paper
from tsigl.experiments.catalog import METHOD_LABELS, ExperimentConfig, Log, _task_overrides
from tsigl.experiments.files import _write_csv, _write_json
from tsigl.experiments.plan import (
    Plan,
    TrainJob,
    _check_run_dir,
    _existing_iterations,
    _measured_speed,
    _run_seeds,
    _training_job,
)
from tsigl.experiments.tables import _budget_notes, _fmt, _hms, _join_sources, _mean_std

WINDOW = 50
"""Iterations averaged in the "last 50 iterations" figures: the EMA moves only at episode ends, so one
iteration's value (the final one, say) swings by several successes from one iteration to the next."""


def _run_summary(job: TrainJob) -> dict[str, Any]:
    rows = jsonio.read_jsonl(job.dir / "metrics.jsonl", missing_ok=True)
    if not rows:
        raise FileNotFoundError(f"{job.dir}/metrics.jsonl has no rows")
    last = rows[-1]
    emas = [r["consecutive_successes_ema"] for r in rows if r.get("consecutive_successes_ema") is not None]
    return {"key": job.key, "task": job.task, "method": job.method, "seed": job.seed, "envs": job.envs,
            "steps_per_env": last["steps_per_env"], "env_steps": last["env_steps"], "iterations": len(rows),
            "consecutive_successes_ema": last["consecutive_successes_ema"], "max_ema": max(emas) if emas else None,
            "drops_total": last["drops_total"], "steps_per_s_median": _measured_speed(job.dir), "reused": job.reused,
            "dir": str(job.dir)}


def _ensure_run_summary(job: TrainJob) -> None:
    """Write a finished run's run_summary.json if an earlier call did not (a run trained outside the experiment)."""
    if not (job.dir / "run_summary.json").exists():
        _write_json(job.dir / "run_summary.json", {**_run_summary(job), "finished": True})


def _train_job(job: TrainJob, cfg: ExperimentConfig, log: Log) -> bool:
    """Train (or resume) ``job`` unless finished. Returns whether training ran."""
    from tsigl.rl.train import train

    summary_path = job.dir / "run_summary.json"
    if job.reused or job.final_checkpoint.exists():
        if not job.reused:
            _ensure_run_summary(job)
        return False
    done = _existing_iterations(job.dir)
    log(f"{'resuming' if done else 'training'} {job.key}: {job.task}/{job.method} seed {job.seed}, "
        f"iteration {done}/{job.iterations}")
    t0 = time.time()
    train(task=job.task, method=job.method, envs=job.envs, steps=job.steps, seed=job.seed, out=job.dir,
          resume=True, ppo=job.ppo, progress=cfg.progress, **_task_overrides(cfg))
    if not job.final_checkpoint.exists():
        raise RuntimeError(f"training {job.key} ended without its final checkpoint {job.final_checkpoint}")
    _write_json(summary_path, {**_run_summary(job), "finished": True, "wall_s_last_session": time.time() - t0})
    return True


def last_metrics_row(path: Path) -> dict[str, Any] | None:
    """The last whole line of a ``metrics.jsonl`` being written (None if it has none yet)."""
    try:
        with path.open("rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - 65536))
            lines = f.read().splitlines()
    except OSError:
        return None
    for ln in reversed(lines):
        try:
            return json.loads(ln)
        except ValueError:  # a line being written
            continue
    return None


def progress_line(job: TrainJob, state: str, row: dict[str, Any] | None) -> str:
    """One line of a grid's progress: the run's state, iteration, steps, success EMA, drops and, running, its
    ETA; ``row`` is its last metrics line (None: none yet)."""
    row = row or {}
    it = row["iteration"] + 1 if row else _existing_iterations(job.dir)
    n = job.ppo.num_steps_per_env
    line = f"  {job.key:<20} {state:<8} iteration {it}/{job.iterations}, {it * n}/{job.iterations * n} steps/env"
    if row:
        line += f", success EMA {_fmt(row.get('consecutive_successes_ema'), 2)}, {row.get('drops_total')} drops"
        if state == "running" and row.get("steps_per_s"):
            line += f", ETA {_hms((job.iterations - it) * n * job.envs / row['steps_per_s'])}"
    return line


def goal_rate_curve(rows: list[dict], window: int = WINDOW) -> list[float]:
    """Per iteration, the per-goal success rate (``goal_success_rate`` of each metric line) averaged over
    the ``window`` iterations ending there; NaN before any goal ended.

    Unlike the success EMA, which samples the episodes that end, it does not depend on when episodes end:
    envs that start in step end their 50-success episodes in step, and the EMA then oscillates with the
    schedule (in our runs with a period of about 1,500 control steps); the per-goal rate shows the policy."""
    vals = np.array([np.nan if r.get("goal_success_rate") is None else float(r["goal_success_rate"]) for r in rows])
    out = []
    for i in range(len(vals)):
        w = vals[max(0, i + 1 - window):i + 1]
        out.append(float(np.nanmean(w)) if np.isfinite(w).any() else float("nan"))
    return out


def _curves(jobs: list[TrainJob], data: Path, metrics: dict[str, list[dict]] | None = None) -> dict[str, dict[str, Any]]:
    """Per method: EMA and cumulative drops, mean and min-max over seeds; writes data/runs/*.csv, curves.csv.
    ``metrics``: each job's metric lines, by key, where the caller has read them already."""
    by_method: dict[str, list[list[dict]]] = {}
    for job in jobs:
        rows = metrics[job.key] if metrics is not None else jsonio.read_jsonl(job.dir / "metrics.jsonl", missing_ok=True)
        _write_csv(data / "runs" / f"{job.key}.csv", rows)
        by_method.setdefault(job.method, []).append(rows)
    curves, flat = {}, []
    for m, runs in by_method.items():
        n = min(len(r) for r in runs)
        steps = [runs[0][i]["steps_per_env"] for i in range(n)]
        ema = np.array([[r[i]["consecutive_successes_ema"] or 0.0 for i in range(n)] for r in runs])
        drops = np.array([[r[i]["drops_total"] for i in range(n)] for r in runs], dtype=float)
        rate = np.array([goal_rate_curve(r[:n]) for r in runs])
        c = {"steps": steps, "env_steps": [runs[0][i]["env_steps"] for i in range(n)], "n": len(runs),
             "ema_mean": ema.mean(0).tolist(), "ema_std": ema.std(0).tolist(), "ema_lo": ema.min(0).tolist(),
             "ema_hi": ema.max(0).tolist(), "drops_mean": drops.mean(0).tolist(), "drops_std": drops.std(0).tolist(),
             "drops_lo": drops.min(0).tolist(), "drops_hi": drops.max(0).tolist(),
             "rate_mean": rate.mean(0).tolist(), "rate_lo": rate.min(0).tolist(), "rate_hi": rate.max(0).tolist()}
        curves[m] = c
        for i in range(n):
            flat.append({"method": m, **{k: (v[i] if isinstance(v, list) else v) for k, v in c.items()}})
    _write_csv(data / "curves.csv", flat)
    return curves


def _at_step(job_rows: list[dict], step: int | None) -> float | None:
    if step is None:
        return None
    for r in job_rows:
        if r["steps_per_env"] >= step:
            return r["consecutive_successes_ema"]
    return None


def _window_mean(job_rows: list[dict], n: int = WINDOW) -> float | None:
    """Mean success EMA over the last ``n`` of ``job_rows`` (metric lines of one run); None if none."""
    vals = [r["consecutive_successes_ema"] for r in job_rows[-n:] if r.get("consecutive_successes_ema") is not None]
    return float(np.mean(vals)) if vals else None


def _curve_table(jobs: list[TrainJob], metrics: dict[str, list[dict]], title: str, parts: int = 5) -> dict:
    """Per run, the mean EMA over the last :data:`WINDOW` iterations and the drops so far, at the end of
    each ``1/parts`` of its iterations: the learning curve as numbers, for text that quotes it.
    ``metrics``: each job's metric lines, by key."""
    def end_row(j: TrainJob, k: int) -> int:  # index of the iteration that ends part k of j's budget
        return math.ceil(j.iterations * k / parts) - 1

    ref = jobs[0]
    cols = [f"{k}/{parts}: {(end_row(ref, k) + 1) * ref.ppo.num_steps_per_env} steps" for k in range(1, parts + 1)]
    rows = []
    for j in jobs:
        jr = metrics[j.key]
        cells = []
        for k in range(1, parts + 1):
            i = end_row(j, k)
            cells.append("—" if i >= len(jr) else f"{_window_mean(jr[:i + 1]):.1f} / {jr[i]['drops_total']}")
        rows.append([METHOD_LABELS.get(j.method, j.method), str(j.seed), *cells])
    return {"title": f"{title}: learning curve", "columns": ["method", "seed", *cols], "rows": rows,
            "notes": [f"Each cell: success EMA averaged over the {WINDOW} iterations ending at that point of the "
                      "budget (steps per env), / drops in training so far."]}


def _training_table(exp_name: str, jobs: list[TrainJob], metrics: dict[str, list[dict]],
                    title: str) -> tuple[dict, list[dict], dict]:
    """The ours-vs-paper table of a method comparison, its headline rows and the machine-readable results.
    ``metrics``: each job's metric lines, by key."""
    cols = ["method", "seeds", "steps/env", "success EMA, final", f"success EMA, last {WINDOW} iterations",
            "success EMA, best", f"per-goal success rate, last {WINDOW} iterations", "at the paper's step",
            "drops in training", "paper: successes", "paper: drops",
            "paper source"]
    rows, head, results = [], [], {}
    methods = list(dict.fromkeys(j.method for j in jobs))
    for m in methods:
        mj = [j for j in jobs if j.method == m]
        sums = [json.loads((j.dir / "run_summary.json").read_text()) for j in mj]
        rows_by = [metrics[j.key] for j in mj]
        p_succ, p_drop = paper.training_numbers(exp_name, m)
        at = p_succ.at_steps if p_succ else None
        at_vals = [_at_step(r, at) for r in rows_by]
        if at is None:
            at_cell = "—"
        elif any(v is None for v in at_vals):
            at_cell = f"not reached ({at} steps)"
        else:
            at_cell = f"{_mean_std(at_vals)} at {at}"
        final = [s["consecutive_successes_ema"] for s in sums]
        last = [_window_mean(r) for r in rows_by]
        rate = [goal_rate_curve(r)[-1] if r else float("nan") for r in rows_by]
        drops = [s["drops_total"] for s in sums]
        rows.append([METHOD_LABELS.get(m, m), ",".join(str(j.seed) for j in mj), str(sums[0]["steps_per_env"]),
                     _mean_std(final, 2), _mean_std(last, 2), _mean_std([s["max_ema"] for s in sums], 2),
                     _mean_std(rate, 3), at_cell,
                     f"{np.mean(drops):.0f} ({', '.join(str(d) for d in drops)})",
                     p_succ.cell() if p_succ else "—", p_drop.cell() if p_drop else "—",
                     _join_sources(p_succ, p_drop)])
        results[m] = {"final_ema_mean": float(np.mean(final)), "final_ema_per_seed": final,
                      f"last{WINDOW}_ema_per_seed": last,
                      "best_ema_per_seed": [s["max_ema"] for s in sums], "drops_per_seed": drops,
                      f"last{WINDOW}_goal_rate_per_seed": rate,
                      "drops_mean": float(np.mean(drops)), "steps_per_env": sums[0]["steps_per_env"],
                      "envs": sums[0]["envs"], "seeds": [j.seed for j in mj],
                      "paper_successes": p_succ.value if p_succ else None,
                      "paper_drops": p_drop.value if p_drop else None}
        head.append({"what": f"{METHOD_LABELS.get(m, m)}: success EMA (final) / drops",
                     "ours": f"{_mean_std(final, 2)} / {np.mean(drops):.0f}",
                     "paper": f"{p_succ.cell() if p_succ else '—'} / {p_drop.cell() if p_drop else '—'}",
                     "source": _join_sources(p_succ, p_drop)})
    table = {"title": title, "columns": cols, "rows": rows,
             "notes": ["Success EMA: consecutive successes at episode resets, exponential moving average (factor "
                       "0.1), mean ± std over seeds; drops: cumulative during training, mean (per seed).",
                       "The paper trains 96 envs; drop counts scale with envs x steps."]}
    return table, head, results


def _earlier_finished_runs(p: Plan) -> tuple[list[TrainJob], list[str]]:
    """Finished runs in ``p.out/runs`` of the experiment's other methods or seeds, and why others are left out.

    A comparison is often trained piecewise (``--methods e2e --seeds 1`` one day, ``--seeds 1,2`` the next);
    its table should show every run that the folder holds at the plan's budget, not just the ones named in
    the latest call. Runs under other settings (envs, task settings, steps) are named in the notes instead.
    """
    cfg, exp = p.config, p.config.experiment
    planned = {j.key for j in p.runs}
    found, skipped = [], []
    for m in exp.methods:
        for seed in _run_seeds(p.out / "runs", m):
            job = _training_job(cfg, m, seed)
            if job.key in planned:
                continue
            if not job.final_checkpoint.exists():
                if (job.dir / "config.json").exists():
                    skipped.append(f"{job.key} (unfinished: {_existing_iterations(job.dir)}/{job.iterations} iterations)")
                continue
            try:
                _check_run_dir(job, cfg)
            except ValueError as e:
                skipped.append(f"{job.key} ({e})")
                continue
            _ensure_run_summary(job)
            found.append(job)
    return found, skipped


def _summarize_training(p: Plan) -> dict[str, Any]:
    from tsigl.viz.plots import plot_training_comparison

    cfg, exp = p.config, p.config.experiment
    earlier, left_out = _earlier_finished_runs(p)
    order = {m: i for i, m in enumerate(exp.methods)}
    jobs = sorted(p.runs + earlier, key=lambda j: (order.get(j.method, len(order)), j.seed))
    # read once for figure and tables
    metrics = {j.key: jsonio.read_jsonl(j.dir / "metrics.jsonl", missing_ok=True) for j in jobs}
    curves = _curves(jobs, p.out / "data", metrics)
    marks = {}
    for m in curves:
        succ, _ = paper.training_numbers(cfg.name, m)
        pts = [(succ.at_steps, succ.value)] if succ and succ.value is not None and succ.at_steps else []
        if cfg.name == "ablation-skill2" and m == "tsigl":
            pts.append((paper.ABLATION_SKILL2_TSIGL_8K.at_steps, paper.ABLATION_SKILL2_TSIGL_8K.value))
        if pts:
            marks[m] = pts
    labels = {}
    for m in curves:
        succ, drop = paper.training_numbers(cfg.name, m)
        labels[m] = METHOD_LABELS.get(m, m) + (f" [paper: {'diverges' if succ.value is None else f'{succ.value:g}'}, "
                                               f"{drop.value:g} drops]" if succ and drop else "")
    plot_training_comparison(curves, p.out / "learning_curves.png", labels=labels, title=f"{exp.title} ({exp.task})",
                             envs=cfg.envs, paper_marks=marks)
    table, head, results = _training_table(cfg.name, jobs, metrics, f"{exp.title}: {exp.task}")
    curve = _curve_table(jobs, metrics, f"{exp.title}: {exp.task}")
    notes = _budget_notes(jobs, {exp.task: exp.default_steps})
    if earlier:
        notes.append(f"Also in this table, finished by earlier calls in this folder (meta.json lists their commands): "
                     f"{', '.join(j.key for j in earlier)}.")
    if left_out:
        notes.append(f"Not in this table: {'; '.join(left_out)}.")
    return {"command": _table_command(cfg, jobs), "tables": [table, curve], "headline": head, "results": results,
            "figures": [{"file": "learning_curves.png",
                         "caption": f"Success EMA and cumulative drops vs steps, mean over seeds with a min-max band "
                                    f"(paper {exp.paper_figure}); stars: the paper's values."}],
            "data": ["data/curves.csv"] + [f"data/runs/{j.key}.csv" for j in jobs],
            "notes": notes,
            "paper": {m: [dataclasses.asdict(x) for x in paper.training_numbers(cfg.name, m) if x] for m in curves}}


def _table_command(cfg: ExperimentConfig, jobs: list[TrainJob]) -> str:
    """The ``tsigl experiment`` command that gives every run in ``jobs``: the table's seeds and methods, which
    a call with ``--methods`` or ``--seeds`` adds to runs finished by earlier calls in the folder. When the
    methods have different seeds, no one command gives exactly these runs; this one gives them all."""
    if not jobs:
        return cfg.command()
    exp = cfg.experiment
    methods = tuple(m for m in exp.methods if any(j.method == m for j in jobs))
    seeds = tuple(sorted({j.seed for j in jobs}))
    return dataclasses.replace(cfg, seeds=seeds, methods=None if methods == tuple(exp.methods) else methods).command()

