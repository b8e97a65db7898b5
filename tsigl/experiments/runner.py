"""The paper's studies as one command each: ``tsigl experiment NAME --out results/NAME``.

============================ ========================================================= ===============
experiment                   what it runs                                              paper
============================ ========================================================= ===============
``grasp-force``              Skill 1 (ramp to slip, 4.6 N pulse) on every object       §4.2.1, Fig. 4
``ablation-skill2``          tsigl vs soft1, soft2, soft3 trained on skill2-reposition §4.2.2, Fig. 5
``e2e-skill3``               tsigl vs e2e, e2e-nograv trained on skill3-reorient       §4.2.3, Fig. 7b
``e2e-skill3-easy``          the same on skill3-reorient-easy (δ 0.4 rad, T 5 s)       §4.2.3, Fig. 7c
``deploy``                   trained TSIGL vs fixed-gain FTODG (mid gains and K_max),   §4.2.4, Fig. 8
                             skills 2 and 3, on the four evaluation objects
``step-response``            one orientation step on the tuna can, TSIGL vs FTODG      §4.2.4, Fig. 9
============================ ========================================================= ===============

Every experiment folder holds:

- ``meta.json``: the command (and argv when run from the CLI), start/end times and wall time of every
  session, package versions, the plan and the time estimate;
- ``summary.json``: our numbers, the paper's beside them (from :mod:`tsigl.experiments.paper`, with
  sources), the tables, and the list of figures and data files (what ``tsigl report`` reads);
- ``table.md``: the tables of ``summary.json`` in markdown;
- ``*.png``: figures in the style of the paper's plots;
- ``data/``: raw data as CSV/JSON (per-run metrics converted from ``metrics.jsonl``, curves aggregated
  over seeds, evaluation results, traces);
- ``runs/<method>-s<seed>/`` (``runs/<skill>-<method>-s<seed>/`` for deploy and step-response, which
  train two or one skills): the training runs, as written by :func:`tsigl.rl.train.train`.

Resume: a run is finished when its final checkpoint (``model_<iterations-1>.pt``) exists; finished runs
are skipped, unfinished ones continue with ``train(..., resume=True)`` from their newest checkpoint.
Evaluations, step responses and Skill 1 results are cached in ``data/`` with the settings (and the
checkpoint) that produced them, and redone only when those change.

Time estimates come from :data:`SPEED_TABLE`, env-steps/s we measured on this 2-core machine (see its
docstring), unless the run itself, or else other seeds of its method in the same folder, already logged
a speed (then their median is used), or ``calibrate=True`` asks for a short timed training run per task
first. Each estimate says its source.

This module runs an experiment (:func:`run_experiment`) and gathers the package's parts under one name:
:mod:`~tsigl.experiments.catalog` (the experiments, :class:`ExperimentConfig`),
:mod:`~tsigl.experiments.plan` (the typed jobs of a call), :mod:`~tsigl.experiments.estimate` (time
estimates), :mod:`~tsigl.experiments.provenance` (``meta.json``, versions, CPU),
:mod:`~tsigl.experiments.tables` and :mod:`tsigl.experiments.kinds` (each kind's jobs and summary).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import time
from collections.abc import Callable
from typing import Any

from tsigl.experiments.catalog import (  # noqa: F401  (re-exported)
    DEPLOY_TASKS,
    EXPERIMENTS,
    METHOD_LABELS,
    Experiment,
    ExperimentConfig,
    Log,
    _check_name,
    _task_overrides,
    parse_runs,
    parse_seeds,
)
from tsigl.experiments.estimate import (  # noqa: F401  (re-exported)
    GRASP_WALL_PER_SIM_S,
    METHOD_SPEED_FACTOR,
    SPEED_TABLE,
    _hms,
    _sibling_speed,
    calibrate,
    describe,
    estimate,
    measured_layout,
)
from tsigl.experiments.files import _jsonable, _write_csv, _write_json  # noqa: F401  (re-exported)
from tsigl.experiments.kinds.deploy import (  # noqa: F401  (re-exported)
    _eval_cached,
    _eval_label,
    _eval_settings,
    _other_ftodg_action,
    _run_eval,
    _summarize_deploy,
)
from tsigl.experiments.kinds.grasp import _do_grasp, _grasp_cached, _grasp_file  # noqa: F401  (re-exported)
from tsigl.experiments.kinds.step import (  # noqa: F401  (re-exported)
    _run_step,
    _step_cached,
    _step_settings,
    _summarize_step,
    step_response,
)
from tsigl.experiments.kinds.training import (  # noqa: F401  (re-exported)
    WINDOW,
    _at_step,
    _curve_table,
    _curves,
    _earlier_finished_runs,
    _ensure_run_summary,
    _run_summary,
    _summarize_training,
    _table_command,
    _train_job,
    _training_table,
    _window_mean,
)
from tsigl.experiments.plan import (  # noqa: F401  (re-exported)
    EvalJob,
    Plan,
    RunJob,
    StepJob,
    TrainJob,
    _check_run_dir,
    _existing_iterations,
    _measured_speed,
    _methods_available,
    _ppo_for,
    _reused_job,
    _run_seeds,
    _training_job,
    plan,
)
from tsigl.experiments.provenance import (  # noqa: F401  (re-exported)
    SIMD_FLAGS,
    _now,
    _update_meta,
    cpu_model,
    finish_meta,
    versions,
)
from tsigl.experiments.tables import _budget_notes, _fmt, _join_sources, _mean_std, markdown_tables  # noqa: F401
from tsigl.runfolder import holding


def _progress(total: int, desc: str, enabled: bool):
    if not enabled:
        return contextlib.nullcontext(None)
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="job", dynamic_ncols=True, position=0, leave=True)


def local_layout(cfg: ExperimentConfig, p: Plan, log: Log) -> ExperimentConfig:
    """``cfg`` with its runs' layout on this machine settled: with ``calibrate`` and neither ``parallel`` nor
    ``threads`` given, the measured best (:func:`measured_layout`); runs side by side without ``threads``
    share the cores."""
    if cfg.calibrate and cfg.parallel is None and cfg.threads is None:
        best = measured_layout(p, log)
        if best is not None:
            cfg = dataclasses.replace(cfg, parallel=best["runs"], threads=best["threads"])
    if (cfg.parallel or 1) > 1 and cfg.threads is None:
        cfg = dataclasses.replace(cfg, threads=max(1, (os.cpu_count() or 1) // cfg.parallel))
    return cfg


def run_experiment(cfg: ExperimentConfig, argv: list[str] | None = None, log: Log = print,
                   execute: Callable[[Plan, Log, Callable[[str], None]], tuple[list[str], list[str]]] | None = None,
                   ) -> dict[str, Any]:
    """Plan, estimate, print, run (skipping what is finished) and write the experiment folder.

    Returns the summary plus ``trained`` / ``skipped`` (run keys) and ``wall_s`` of this call.
    ``execute(plan, log, done)``, if given, runs the plan's training runs, evaluations and step responses
    instead of this process (calling ``done(name)`` as each ends) and returns (trained, skipped) run keys:
    :class:`tsigl.experiments.cluster.RayExecutor` runs them on a Ray cluster.
    """
    p = plan(cfg)  # validates everything before any work
    # load what writes the tables now, not hours later when the runs end: a package updated in between
    # would give a new plot module on top of old modules loaded at the start, which may not fit it
    import tsigl.viz.plots  # noqa: F401
    out = p.out
    # one writer per experiment folder: the same experiment started twice on it is refused while one runs
    with holding(out, f"tsigl experiment {cfg.name}"):
        laid_out = local_layout(cfg, p, log) if execute is None else cfg
        if laid_out is not cfg:  # the plan of the settled layout (its estimate and command)
            cfg, p = laid_out, plan(laid_out)
        calibrated = calibrate(p, log) if cfg.calibrate and any(not j.reused for j in p.runs) else None
        est = estimate(p, calibrated)
        log(describe(p, est))
        start, t0 = _now(), time.time()
        # each call keeps its own versions: a folder trained over several sittings may span machines, and runs
        # repeat bit for bit only on the same CPU and libraries
        session = {"start": start, "command": cfg.command(), "argv": argv, "estimate_s": round(est["total_s"], 1),
                   "versions": versions()}

        def started(old: dict[str, Any]) -> dict[str, Any]:
            if old and old.get("experiment") != cfg.name:
                raise ValueError(f"{out} holds experiment {old.get('experiment')!r}, not {cfg.name!r}; use another --out")
            return {"experiment": cfg.name, "title": cfg.experiment.title, "command": cfg.command(), "argv": argv,
                    "api_overrides": cfg.api_overrides(), "status": "running", "start": old.get("start", start),
                    "versions": session["versions"], "estimate": est, "sessions": old.get("sessions", []) + [session]}

        meta = _update_meta(out, started)

        trained, skipped = [], []
        n_jobs = len(p.objects) + len(p.runs) + len(p.evals) + len(p.steps)
        with _progress(n_jobs, cfg.name, cfg.progress) as bar:
            def say(msg: str) -> None:  # keep the progress bar intact around log lines
                if bar is not None:
                    bar.clear()
                log(msg)
                if bar is not None:
                    bar.refresh()

            def step_done(desc: str) -> None:
                if bar is not None:
                    bar.set_description(f"{cfg.name}: {desc}")
                    bar.update(1)

            summary: dict[str, Any]
            if p.objects:
                _, summary = _do_grasp(p, bar)
            if execute is not None:  # elsewhere (a cluster), as its tasks end
                trained, skipped = execute(p, say, step_done)
            else:
                if (cfg.parallel or 1) > 1:  # on this machine, each run in a process of its own
                    from tsigl.experiments.side_by_side import train_side_by_side

                    trained, skipped = train_side_by_side(p.runs, cfg, say, step_done)
                else:
                    for job in p.runs:
                        if bar is not None:
                            bar.set_description(f"{cfg.name}: {job.key}")
                        (trained if _train_job(job, cfg, say) else skipped).append(job.key)
                        step_done(job.key)
                for ev in p.evals:
                    _run_eval(ev, cfg)
                    step_done(f"eval {ev.skill} {_eval_label(ev)}")
                for st in p.steps:
                    _run_step(st, cfg)
                    step_done(f"step {st.run.key if st.run else 'ftodg'}")

        kind = cfg.experiment.kind
        if kind == "training":
            summary = _summarize_training(p)
        elif kind == "deploy":
            summary = _summarize_deploy(p)
        elif kind == "step":
            summary = _summarize_step(p)
        exp = cfg.experiment
        # a training table also holds runs that earlier calls finished: name the command that gives all of them
        command = summary.pop("command", None) or cfg.command()
        summary = {"experiment": cfg.name, "title": exp.title, "description": exp.description,
                   "paper_figure": exp.paper_figure, "command": command, **summary}
        summary.setdefault("notes", [])
        _write_json(out / "summary.json", summary)
        (out / "table.md").write_text(markdown_tables(summary))
        end = _now()
        session.update(end=end, wall_s=round(time.time() - t0, 1), trained=trained, skipped=skipped)
        meta = finish_meta(out, meta, session)
        log(f"done in {_hms(session['wall_s'])}: {out}/table.md, summary.json, {len(summary['figures'])} figures")
        return {**summary, "trained": trained, "skipped": skipped, "wall_s": session["wall_s"]}


