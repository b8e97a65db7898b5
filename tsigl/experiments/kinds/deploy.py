"""The "deploy" kind: trained TSIGL (or another gain method) against fixed-gain FTODG (mid gains, K_max and the
best fixed gain) through the same filter, on the evaluation objects.

Each evaluation (:class:`~tsigl.experiments.plan.EvalJob`) is cached in ``data/eval/`` with the settings
that produced it (the policy's weights by digest, not the file's time), and redone only when they change.
"""

from __future__ import annotations

import dataclasses
import json
import time
from typing import Any

import numpy as np

from tsigl.experiments import paper
from tsigl.experiments.best_fixed import search_table
from tsigl.experiments.catalog import DEPLOY_TASKS, METHOD_LABELS, ExperimentConfig, _task_overrides
from tsigl.experiments.files import _jsonable, _write_csv, _write_json
from tsigl.experiments.kinds.training import _curves
from tsigl.experiments.plan import EvalJob, Plan, StepJob, deploy_method
from tsigl.experiments.tables import _budget_notes, _fmt, _mean_std


def _eval_settings(ev: EvalJob | StepJob, cfg: ExperimentConfig) -> dict[str, Any]:
    from tsigl.rl.train import latest_checkpoint, policy_digest

    run = ev.run
    ck = latest_checkpoint(run.dir) if run is not None and run.dir.exists() else None
    search = isinstance(ev, EvalJob) and ev.is_search
    objects = ev.objects if search else paper.DEPLOY_OBJECTS
    # the policy's weights, not the file's mtime: a clone, a copy or an archived (policy-only) checkpoint
    # of the same policy keeps its evaluations valid, and a retrained one does not
    s = {"task": ev.task, "policy": ev.policy, "run": None if run is None else str(run.dir),
         "checkpoint": None if ck is None else ck.name, "policy_sha256": None if ck is None else policy_digest(ck),
         "objects": list(objects), "envs": cfg.search_envs if search else (cfg.eval_envs or cfg.envs),
         "max_steps": cfg.search_max_steps if search else cfg.eval_max_steps, "seed": cfg.eval_seed,
         "task_overrides": _task_overrides(cfg, objects=False),
         # only where it is not the default, so the files of mid-gain evaluations made before stay valid
         **({} if (a := _other_ftodg_action(ev)) is None else {"ftodg_action": a}),
         # only where it is not the paper's filter, so the files made before methods were a choice stay valid
         **({} if getattr(ev, "method", "tsigl") == "tsigl" else {"method": ev.method})}
    if isinstance(ev, EvalJob) and ev.best_of:
        s["ftodg_action"] = best_fixed_action(ev)
        s["chosen_on"] = list(ev.best_of[0].objects)
    return s


def best_fixed_action(ev: EvalJob) -> float:
    """The action that the best-fixed evaluation ``ev`` deploys: the best of its search levels' results."""
    from tsigl.experiments.best_fixed import pick_best

    missing = [str(j.file) for j in ev.best_of if not j.file.exists()]
    if missing:
        raise RuntimeError(f"the best-fixed search of {ev.skill} has not run yet: {missing[0]} is missing")
    results = {float(j.ftodg_action): json.loads(j.file.read_text())["result"]["objects"] for j in ev.best_of}
    return pick_best(results)


def _other_ftodg_action(ev: EvalJob | StepJob) -> float | None:
    """The fixed action of an "ftodg" evaluation where it is not the mid-gain baseline's; None for that."""
    from tsigl.tasks.base import FTODG_BASELINE_ACTION

    a = getattr(ev, "ftodg_action", None)  # a step response has none: the baseline's
    a = FTODG_BASELINE_ACTION if a is None else a
    return None if a == FTODG_BASELINE_ACTION else a


def _eval_label(ev: EvalJob) -> str:
    """"ftodg", "ftodg-kmax", "ftodg-best", "search<action>" (a best-fixed level) or the trained run's key."""
    if ev.run is not None:
        return ev.run.key
    if ev.is_search:
        return f"search{ev.ftodg_action:+.3f}"
    if ev.best_of:
        return "ftodg-best"
    return "ftodg" if _other_ftodg_action(ev) is None else "ftodg-kmax"


def _eval_cached(ev: EvalJob, cfg: ExperimentConfig) -> bool:
    f = ev.file
    if any(not j.file.exists() for j in ev.best_of):  # its search has yet to run: its action is not known
        return False
    return f.exists() and json.loads(f.read_text()).get("settings") == _jsonable(_eval_settings(ev, cfg))


def _run_eval(ev: EvalJob, cfg: ExperimentConfig) -> bool:
    from tsigl.rl.evaluate import evaluate

    if _eval_cached(ev, cfg):
        return False
    s = _eval_settings(ev, cfg)
    t0 = time.time()
    res = evaluate(s["run"], policy=ev.policy, task=ev.task, objects=tuple(s["objects"]), envs=s["envs"],
                   seed=s["seed"], max_steps=s["max_steps"], progress=cfg.progress,
                   method=s.get("method"), **({"ftodg_action": s["ftodg_action"]} if "ftodg_action" in s else {}),
                   **_task_overrides(cfg, objects=False))
    _write_json(ev.file, {"settings": s, "result": res, "wall_s": time.time() - t0})
    return True


def _k_max(task: str, cfg: ExperimentConfig) -> float:
    from tsigl.tasks.registry import task_config

    return task_config(task, **_task_overrides(cfg)).k_upper


def _summarize_deploy(p: Plan) -> dict[str, Any]:
    from tsigl.viz.plots import plot_deploy_bars, plot_training_comparison

    cfg = p.config
    method = deploy_method(cfg)
    name = "TSIGL" if method == "tsigl" else method  # the learnt gains' column
    results: dict[str, Any] = {"method": method}
    csv_rows, tables, head, bars, figures, data = [], [], [], {}, [], ["data/deploy.csv"]
    for skill in ("skill2", "skill3"):
        evs = {_eval_label(e): e for e in p.evals if e.skill == skill}
        res = {k: json.loads(e.file.read_text())["result"]["objects"] for k, e in evs.items()}
        ft, km = res.pop("ftodg"), res.pop("ftodg-kmax")
        best = res.pop("ftodg-best")
        best_action = json.loads(evs["ftodg-best"].file.read_text())["settings"]["ftodg_action"]
        search = {float(evs[k].ftodg_action): res.pop(k) for k in list(res) if evs[k].is_search}
        tr = res
        data += [f"data/eval/{e.file.name}" for e in evs.values()]
        rows, bars[skill], results[skill] = [], {}, {}
        for obj in paper.DEPLOY_OBJECTS:
            f = ft[obj]
            ts = [tr[k][obj]["mean_consecutive_successes"] for k in tr]
            k_max, b = km[obj], best[obj]
            csv_rows.append({"skill": skill, "policy": "ftodg", "run": "", "object": obj, **f})
            csv_rows.append({"skill": skill, "policy": "ftodg-kmax", "run": "", "object": obj, **k_max})
            csv_rows.append({"skill": skill, "policy": f"ftodg-best({best_action:+.2f})", "run": "", "object": obj,
                             **b})
            for k in tr:
                csv_rows.append({"skill": skill, "policy": method, "run": k, "object": obj, **tr[k][obj]})
            pf, pt = paper.DEPLOY[(skill, "ftodg", obj)], paper.DEPLOY[(skill, "tsigl", obj)]
            t_mean = float(np.mean(ts))
            gain = 100 * (t_mean / f["mean_consecutive_successes"] - 1) if f["mean_consecutive_successes"] > 0 else None
            rows.append([obj, _fmt(f["mean_consecutive_successes"], 1), pf.cell(),
                         _fmt(k_max["mean_consecutive_successes"], 1), _fmt(b["mean_consecutive_successes"], 1),
                         _mean_std(ts, 1), pt.cell(),
                         "—" if gain is None else f"{gain:+.0f} %", f"{100 * (pt.value / pf.value - 1):+.0f} %",
                         f"{t_mean - b['mean_consecutive_successes']:+.1f}",
                         f"{f['drops']} / {k_max['drops']} / {b['drops']} / "
                         f"{', '.join(str(tr[k][obj]['drops']) for k in tr)}"])
            bars[skill][obj] = {"ftodg": (f["mean_consecutive_successes"], f["std"]),
                                "tsigl": (t_mean, float(np.std(ts)) if len(ts) > 1 else tr[next(iter(tr))][obj]["std"]),
                                "paper_ftodg": pf.value, "paper_tsigl": pt.value}
            results[skill][obj] = {"ftodg": f["mean_consecutive_successes"],
                                   "ftodg_kmax": k_max["mean_consecutive_successes"],
                                   "ftodg_best": b["mean_consecutive_successes"], "best_fixed_action": best_action,
                                   "tsigl_per_run": ts, "tsigl_mean": t_mean,
                                   "gain_percent": gain, "paper_ftodg": pf.value, "paper_tsigl": pt.value}
            head.append({"what": f"{skill.replace('skill', 'Skill ')} {obj}: FTODG / {name}",
                         "ours": f"{_fmt(f['mean_consecutive_successes'])} / {_fmt(t_mean)}",
                         "paper": f"{pf.value} / {pt.value}", "source": pt.source.split(",")[0]})
        st = search_table(search, _k_max(evs["ftodg-best"].task, cfg), best_action)
        search_tab = {"title": f"{skill.replace('skill', 'Skill ')}: the best-fixed search on the training objects "
                                f"(per-goal success rate / mean consecutive successes)", **st,
                       "notes": [f"{cfg.search_envs} envs per object, at most {cfg.search_max_steps} control steps, "
                                 f"seed {cfg.eval_seed}; ranked by the mean success rate, then the consecutive successes."]}
        results.setdefault("best_fixed", {})[skill] = {"action": best_action,
                                                       "search": {f"{a:+.3f}": v for a, v in search.items()}}
        jobs = [j for j in p.runs if j.skill == skill]
        tables.append({
            "title": f"{skill.replace('skill', 'Skill ')} ({DEPLOY_TASKS[skill][0]}): mean consecutive successes at "
                     f"the first reset of each env",
            "columns": ["object", "FTODG (ours)", "FTODG (paper)", "FTODG at K_max (ours)",
                        f"best fixed, a = {best_action:+.2f} (ours)", f"{name} (ours)", "TSIGL (paper)",
                        "gain (ours)", "gain (paper)", f"{name} − best fixed (ours)",
                        f"drops FTODG / K_max / best fixed / {name} runs (ours)"],
            "rows": rows,
            "notes": ["FTODG: fixed mid-range gains (the paper's baseline); FTODG at K_max: every gain at its "
                      "largest value, a policy with nothing learnt; best fixed: the uniform action a (gains "
                      "K_max · (a + 1) / 2) that did best on the training objects in the search below, deployed "
                      f"here, each through the {method} filter. Gains are {name} over mid-gain FTODG.",
                      f"{name}: mean ± std over {len(tr)} trained run(s) ({', '.join(tr)}); "
                      f"{cfg.eval_envs or cfg.envs} envs per object, evaluation seed {cfg.eval_seed}"
                      + (f", at most {cfg.eval_max_steps} control steps" if cfg.eval_max_steps else "") + ".",
                      f"Paper: Fig. 8 table; {paper.DEPLOY_GAIN[skill].text} ({paper.DEPLOY_GAIN[skill].source})."]})
        tables.append(search_tab)
        new = [j for j in jobs if not j.reused]
        if new:
            curves = _curves(new, p.out / "data" / skill)
            fig = f"learning_curves_{skill}.png"
            plot_training_comparison(curves, p.out / fig, labels=METHOD_LABELS, envs=cfg.envs,
                                     title=f"{name} training, {DEPLOY_TASKS[skill][0]}")
            figures.append({"file": fig, "caption": f"Training of the {skill} {name} runs that were evaluated."})
            data += [f"data/{skill}/curves.csv"] + [f"data/{skill}/runs/{j.key}.csv" for j in new]
    _write_csv(p.out / "data" / "deploy.csv", csv_rows)
    plot_deploy_bars(bars, p.out / "deploy.png", title="Deployment on the evaluation objects")
    figures.insert(0, {"file": "deploy.png", "caption": "Mean consecutive successes at the first reset per object; "
                                                        "bars ours (±std), black/grey ticks the paper's (Fig. 8)."})
    notes = _budget_notes(p.runs, {t: b for t, b in DEPLOY_TASKS.values()})
    return {"tables": tables, "headline": head, "results": results, "figures": figures, "data": data, "notes": notes,
            "paper": {f"{s}/{pol}/{o}": dataclasses.asdict(v) for (s, pol, o), v in paper.DEPLOY.items()}}

