"""The best fixed gain, ``best-fixed``: the strongest policy with nothing learnt, chosen on the training objects.

A learnt gain schedule is only worth something if it beats every constant one. The paper compares TSIGL
with mid-range gains only; with every gain at K_max our FTODG already matches TSIGL on most evaluation
objects. So the deploy experiment searches a grid of uniform gain levels, K = ℓ · K_max for ℓ = 0, 1/8,
…, 1 (actions a = 2ℓ − 1 ∈ [-1, 1], :func:`levels`), through the same filter as the trained runs, on the
task's **training** objects, and deploys the best level on the evaluation objects beside mid gains and
K_max. The evaluation objects never pick the level, so the baseline is as honest as the learnt policy.

Each level is one deploy evaluation (:class:`~tsigl.experiments.plan.EvalJob` on the training objects,
cached like the others, a task of its own on a cluster). :func:`pick_best` ranks them by the per-goal
success rate averaged over the training objects, then by the mean consecutive successes: the success
rate uses every goal that ended (hundreds per object at 16 envs × 400 steps), where the consecutive
successes of 16 envs carry a standard error of about 4. Drops count against a level through both.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from tsigl.objects import object_label
from tsigl.runfolder import ResultsFolder

#: Levels of the search grid (fractions of K_max, evenly spaced from 0 to 1).
DEFAULT_LEVELS = 9


def levels(n: int = DEFAULT_LEVELS) -> tuple[float, ...]:
    """The ``n`` actions of the grid, evenly spaced in [-1, 1] (gains 0 … K_max), rounded to 1e-6."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 2:
        raise ValueError(f"the best-fixed grid needs at least 2 levels, got {n!r}")
    return tuple(round(float(a), 6) for a in np.linspace(-1.0, 1.0, n))


def score(objects: Mapping[str, Mapping[str, Any]]) -> tuple[float, float]:
    """(mean per-goal success rate, mean consecutive successes) over the objects of one evaluation."""
    if not objects:
        raise ValueError("an evaluation without objects has no score")
    # an object on which no goal ended within the evaluation's steps counts as rate 0: that level never
    # reached a goal in time there (a too-short search ranks by the consecutive successes alone)
    rates = [o["goal_success_rate"] or 0.0 for o in objects.values()]
    return float(np.mean(rates)), float(np.mean([o["mean_consecutive_successes"] for o in objects.values()]))


def pick_best(results: Mapping[float, Mapping[str, Mapping[str, Any]]]) -> float:
    """The action whose evaluation scores highest (:func:`score`); the lower gain wins an exact tie."""
    if not results:
        raise ValueError("no evaluations to pick the best fixed gain from")
    return max(sorted(results), key=lambda a: (*score(results[a]), -a))


def _rate(r: float | None) -> str:
    return "–" if r is None else f"{r:.3f}"


def search_table(results: Mapping[float, Mapping[str, Mapping[str, Any]]], k_max: float,
                 best: float) -> dict[str, Any]:
    """The search as a table: per level its gain, the success rate and consecutive successes per
    training object, their means and the drops; the chosen level marked."""
    objs = list(next(iter(results.values())))
    rows = []
    for a in sorted(results):
        r = results[a]
        rate, mcs = score(r)
        rows.append([f"{a:+.2f}" + (" (best)" if a == best else ""), f"{(a + 1) / 2 * k_max:g}",
                     *(f"{_rate(r[o]['goal_success_rate'])} / {r[o]['mean_consecutive_successes']:.1f}" for o in objs),
                     f"{rate:.3f} / {mcs:.1f}", str(sum(int(r[o]["drops"]) for o in objs))])
    return {"columns": ["action", "gain (K_max · (a + 1) / 2)", *objs, "mean", "drops"], "rows": rows}


def search(task: str, method: str | None = None, n_levels: int = DEFAULT_LEVELS, envs: int = 16,
           max_steps: int = 400, seed: int = 1000, progress: bool = False, out: str | Path | None = None,
           resume: bool = False, **task_overrides: Any) -> dict[str, Any]:
    """Run the grid on ``task``'s training objects (``objects=`` may name others) through ``method``'s
    filter (default: the paper's, "tsigl"): per action its evaluation (:func:`tsigl.rl.evaluate.evaluate`
    output), the best action and the table. The deploy experiment runs the same levels as jobs of its own.

    Every object is checked before the first level runs (:func:`tsigl.tasks.preflight.check_objects`).
    Each (level, object) is one evaluation, kept as it finishes in ``out``
    (:class:`tsigl.runfolder.ResultsFolder`); ``resume`` skips those it holds, so a resumed search may add
    levels or objects. Until every one has finished there is no best level: a result with ``errors`` holds
    the finished ``levels`` only, and a Ctrl-C raises :class:`~tsigl.runfolder.Interrupted` with them."""
    from tqdm import tqdm

    from tsigl.rl.evaluate import evaluate
    from tsigl.rl.snapshot import SPEED_ONLY_FIELDS
    from tsigl.tasks.methods import END_TO_END_METHODS
    from tsigl.tasks.preflight import check_objects
    from tsigl.tasks.registry import task_config

    grid = levels(n_levels)
    chosen = task_overrides.pop("objects", None)
    tcfg = task_config(task, **({"method": method} if method else {}), **task_overrides)  # validates
    if tcfg.method in END_TO_END_METHODS or tcfg.gains_per_finger == 0:
        raise ValueError(f"best-fixed searches FTODG's RL gains; task {task!r} with method {tcfg.method!r} has none")
    for name, v in (("envs", envs), ("max_steps", max_steps)):
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    method_kw = {"method": method} if method else {}
    # an evaluation depends on these, not on the other levels or objects (the thread count changes only the speed)
    settings = {"task": task, "method": tcfg.method, "envs": envs, "max_steps": max_steps, "seed": seed,
                "task_overrides": {k: v for k, v in task_overrides.items() if k not in SPEED_ONLY_FIELDS}}
    folder = ResultsFolder(out, "best-fixed", settings, resume=resume)
    objects = check_objects(task, tcfg.object_names if chosen is None else chosen, progress=progress, **method_kw,
                            **task_overrides)
    folder.start()
    units = {f"{a:+.3f} {obj}": (a, obj) for a in grid for obj in objects}
    bar = tqdm(total=len(units), desc=f"best-fixed {task}", unit="evaluation", disable=not progress)

    def one(key: str) -> dict[str, Any]:
        a, obj = units[key]
        bar.set_description(f"best-fixed {a:+.2f} {object_label(obj)}")
        res = evaluate(None, policy="ftodg", task=task, objects=(obj,), envs=envs, seed=seed, max_steps=max_steps,
                       ftodg_action=a, **method_kw, **task_overrides)
        bar.update()
        return res["objects"][obj]

    with bar:
        done = folder.run(units, one, skipped=lambda key: bar.update())
    results: dict[float, dict[str, Any]] = {}
    for key, (a, obj) in units.items():
        if key in done:
            results.setdefault(a, {})[obj] = done[key]
    res: dict[str, Any] = {"task": task, "method": tcfg.method, "objects": list(objects), "envs": envs,
                           "max_steps": max_steps, "seed": seed, "task_overrides": dict(task_overrides),
                           "k_max": tcfg.k_upper}
    if len(done) < len(units):  # a level without every object has no score to rank by
        res["levels"] = {f"{a:+.3f}": r for a, r in results.items()}
        return folder.finish(res)
    best = pick_best(results)
    res.update({"best_action": best, "best_gain": (best + 1) / 2 * tcfg.k_upper,
                "levels": {f"{a:+.3f}": results[a] for a in grid}, "table": search_table(results, tcfg.k_upper, best)})
    return folder.finish(res)


def markdown(res: dict[str, Any]) -> str:
    """A :func:`search` result as a markdown table, with its settings and the chosen level."""
    t = res["table"]
    lines = [f"Per-goal success rate / mean consecutive successes of each uniform gain level, {res['task']} "
             f"through the `{res['method']}` filter, {res['envs']} envs × at most {res['max_steps']} control steps "
             f"per object, seed {res['seed']}:", "",
             "| " + " | ".join(t["columns"]) + " |", "|" + "---|" * len(t["columns"])]
    lines += ["| " + " | ".join(r) + " |" for r in t["rows"]]
    lines += ["", f"Best: action {res['best_action']:+.2f}, gain {res['best_gain']:g} (K_max {res['k_max']:g})."]
    return "\n".join(lines) + "\n"


__all__ = ["DEFAULT_LEVELS", "markdown", "search", "levels", "pick_best", "score", "search_table"]
