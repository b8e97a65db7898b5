"""Where learning can matter, measured before training: searches over gain policies with no PPO.

A learnt gain schedule is worth something only if it beats every simpler policy a search can find. The
best-fixed search (:mod:`tsigl.experiments.best_fixed`) looks at uniform constants, one gain level for
every finger and axis. This module searches two richer families through the same filter, on the task's
training objects, and says whether either beats the best uniform constant by a margin the noise cannot
explain:

- :class:`ConstantGains`: a constant level per finger and per gain (skill 2: P_i per axis; skill 3: O_n,i
  and O_t,i per axis), searched by the cross-entropy method from the best uniform level;
- :class:`ScheduledGains`: a state-dependent policy, the same for every finger: the gain on axis k is
  ``near + (far − near) · σ((|e_k| / δ − d0) / width)``, a smooth switch from one level near the goal to
  another far from it, where ``e_k`` is the goal error along that axis (skill 2: position, skill 3: the
  rotation error ω) and δ the task's success tolerance. Four numbers, searched by the cross-entropy method.

Levels are fractions of K_max (action 2ℓ − 1). Candidates are scored as best-fixed scores its levels, by the
per-goal success rate averaged over the training objects (drops end goals unmet, so they count against it).
The search's scores pick a winner among many noisy candidates and so flatter it; the verdict is therefore
taken afresh (:func:`verdict`): the best uniform level and each family's winner are evaluated on new seeds,
the same seeds for all, and a winner beats the uniform constant when the mean of its paired per-seed
differences is at least two standard errors above zero.

:func:`study` runs the three searches and the verdict for one task, each evaluation kept as it finishes in
``out`` (:class:`tsigl.runfolder.ResultsFolder`), so a stopped study resumes where it stopped
(``tsigl gain-search``).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tsigl.runfolder import ResultsFolder

#: Cross-entropy defaults: candidates per generation, generations, elites kept.
DEFAULT_POPULATION, DEFAULT_GENERATIONS, DEFAULT_ELITES = 10, 3, 3
#: The verdict's margin, in standard errors of the paired difference.
MARGIN_SE = 2.0


@dataclass(frozen=True)
class ConstantGains:
    """A constant gain level per finger and per gain: ``levels`` (F, G) in [0, 1], fractions of K_max."""

    levels: tuple[tuple[float, ...], ...]

    @classmethod
    def uniform(cls, level: float, fingers: int, gains: int) -> ConstantGains:
        return cls(tuple((float(level),) * gains for _ in range(fingers)))

    @classmethod
    def from_vector(cls, x: np.ndarray, fingers: int, gains: int) -> ConstantGains:
        x = np.clip(np.asarray(x, float), 0.0, 1.0).reshape(fingers, gains)
        return cls(tuple(tuple(round(float(v), 4) for v in row) for row in x))

    def vector(self) -> np.ndarray:
        return np.asarray(self.levels, float).ravel()

    def describe(self) -> str:
        return "constant " + " / ".join(",".join(f"{v:.3f}" for v in row) for row in self.levels)

    def make_act(self, env) -> Callable[[torch.Tensor], torch.Tensor]:
        n, (f, g) = env.num_envs, np.shape(self.levels)
        if f * g != env.num_actions:
            raise ValueError(f"the policy has {f} x {g} levels; the task has {env.num_actions} gains")
        a = torch.as_tensor(2.0 * np.asarray(self.levels, float).ravel() - 1.0, dtype=torch.float32)
        return lambda obs: a.expand(n, -1)


@dataclass(frozen=True)
class ScheduledGains:
    """Gain level ``near + (far - near) · σ((|e_k|/δ - d0) / width)`` on each axis k, every finger alike."""

    near: float
    far: float
    d0: float
    width: float

    #: the box the search draws from: levels in [0, 1], the switch at 0-4 δ, its width 0.1-2 δ
    LOWER = np.array([0.0, 0.0, 0.0, 0.1])
    UPPER = np.array([1.0, 1.0, 4.0, 2.0])

    def __post_init__(self):
        x = np.array([self.near, self.far, self.d0, self.width], float)
        if not np.all(np.isfinite(x)) or np.any(x < self.LOWER) or np.any(x > self.UPPER):
            raise ValueError(f"scheduled gains need near, far in [0, 1], d0 in [0, 4] and width in [0.1, 2], "
                             f"got {tuple(x)}")

    @classmethod
    def from_vector(cls, x: np.ndarray) -> ScheduledGains:
        x = np.clip(np.asarray(x, float), cls.LOWER, cls.UPPER)
        return cls(*(round(float(v), 4) for v in x))

    def vector(self) -> np.ndarray:
        return np.array([self.near, self.far, self.d0, self.width], float)

    def describe(self) -> str:
        return f"scheduled near {self.near:.3f} far {self.far:.3f} at {self.d0:.2f} delta, width {self.width:.2f}"

    def levels_at(self, err: np.ndarray, delta: float) -> np.ndarray:
        """The level per env and axis (N, 3) for the goal errors ``err`` (N, 3)."""
        z = (np.abs(err) / delta - self.d0) / self.width
        return self.near + (self.far - self.near) / (1.0 + np.exp(-np.clip(z, -50, 50)))

    def make_act(self, env) -> Callable[[torch.Tensor], torch.Tensor]:
        task = env.task
        cfg = task.config
        g = cfg.gains_per_finger
        f = env.num_actions // g
        axis = np.arange(g) % 3  # skill 2: P on x, y, z; skill 3: O_n on x, y, z, then O_t on x, y, z

        def act(obs: torch.Tensor) -> torch.Tensor:
            lv = self.levels_at(task.err, cfg.goals.delta)[:, axis]  # (N, G)
            return torch.as_tensor(np.tile(2.0 * lv - 1.0, (1, f)), dtype=torch.float32)

        return act


Policy = ConstantGains | ScheduledGains


def policy_key(p: Policy) -> str:
    """A short stable name of a candidate, for the results folder."""
    return hashlib.sha256(p.describe().encode()).hexdigest()[:12]


def score(objects: dict[str, dict[str, Any]]) -> float:
    """The mean per-goal success rate over the objects of one evaluation (an object where no goal ended: 0)."""
    return float(np.mean([o["goal_success_rate"] or 0.0 for o in objects.values()]))


def cross_entropy(evaluate: Callable[[np.ndarray], float], mean: np.ndarray, std: np.ndarray, lower: np.ndarray,
                  upper: np.ndarray, population: int, generations: int, elites: int, rng: np.random.Generator,
                  keep_mean: bool = True) -> list[tuple[np.ndarray, float]]:
    """The cross-entropy method on the box [lower, upper]: each generation draws ``population`` points from a
    diagonal Gaussian (clipped to the box), scores them, and refits the Gaussian to the ``elites`` best.
    ``keep_mean`` makes the first candidate of each generation the current mean itself, so the search never
    loses its starting point. Returns every (point, score), in the order evaluated."""
    if population < 2 or generations < 1 or not 1 <= elites <= population:
        raise ValueError(f"the cross-entropy method needs population >= 2, generations >= 1 and 1 <= elites <= "
                         f"population, got {population}, {generations}, {elites}")
    mean, std = np.asarray(mean, float).copy(), np.asarray(std, float).copy()
    history: list[tuple[np.ndarray, float]] = []
    for _ in range(generations):
        pts = np.clip(mean + std * rng.standard_normal((population, mean.size)), lower, upper)
        if keep_mean:
            pts[0] = np.clip(mean, lower, upper)
        scores = np.array([evaluate(x) for x in pts])
        history += list(zip(pts, scores, strict=True))
        best = pts[np.argsort(-scores, kind="stable")[:elites]]
        mean, std = best.mean(0), np.maximum(best.std(0), 0.02 * (upper - lower))
    return history


def paired_verdict(candidate: list[float], baseline: list[float]) -> dict[str, Any]:
    """Mean and standard error of the per-seed differences candidate − baseline, and whether the mean is at
    least :data:`MARGIN_SE` standard errors above zero."""
    c, b = np.asarray(candidate, float), np.asarray(baseline, float)
    if c.shape != b.shape or c.size < 2:
        raise ValueError(f"a paired verdict needs the same seeds for both, at least 2; got {c.size} and {b.size}")
    d = c - b
    se = float(d.std(ddof=1) / np.sqrt(d.size))
    mean = float(d.mean())
    return {"mean_difference": mean, "se": se, "beats": bool(mean > 0 and mean >= MARGIN_SE * se),
            "candidate_mean": float(c.mean()), "baseline_mean": float(b.mean())}


def study(task: str, method: str = "tsigl", envs: int = 8, max_steps: int = 400, seed: int = 1000,
          levels: int = 9, population: int = DEFAULT_POPULATION, generations: int = DEFAULT_GENERATIONS,
          elites: int = DEFAULT_ELITES, verdict_seeds: int = 4, verdict_envs: int = 16, out: str | Path | None = None,
          resume: bool = False, progress: bool = False, **task_overrides: Any) -> dict[str, Any]:
    """The three searches on ``task``'s training objects through ``method``'s filter, then the verdict.

    1. the uniform grid: ``levels`` levels from 0 to K_max (best-fixed's grid);
    2. per-finger and per-gain constants, cross-entropy from the best uniform level;
    3. the error schedule of :class:`ScheduledGains`, cross-entropy from a flat schedule at the best level.

    Search evaluations use ``envs`` envs per object, at most ``max_steps`` control steps, seed ``seed``. The
    verdict evaluates the best uniform level and each family's best on ``verdict_seeds`` fresh seeds (seed +
    1 + i) at ``verdict_envs`` envs, the same seeds for each, and compares them pairwise
    (:func:`paired_verdict`)."""
    from tqdm import tqdm

    from tsigl.rl.evaluate import evaluate_gain_policy
    from tsigl.rl.snapshot import SPEED_ONLY_FIELDS
    from tsigl.tasks.methods import END_TO_END_METHODS
    from tsigl.tasks.preflight import check_objects
    from tsigl.tasks.registry import task_config

    cfg = task_config(task, method=method, **task_overrides)  # validates the task, method and settings
    if cfg.method in END_TO_END_METHODS or cfg.gains_per_finger == 0:
        raise ValueError(f"gain-search searches FTODG's RL gains; task {task!r} with method {cfg.method!r} has none")
    for name, v, least in (("envs", envs, 1), ("max_steps", max_steps, 1), ("seed", seed, 0), ("levels", levels, 2),
                           ("verdict_seeds", verdict_seeds, 2), ("verdict_envs", verdict_envs, 1)):
        if not isinstance(v, int) or isinstance(v, bool) or v < least:
            raise ValueError(f"{name} must be an integer >= {least}, got {v!r}")
    fingers, gains = len(cfg.fingers), cfg.gains_per_finger
    objects = check_objects(task, cfg.object_names, method=method, progress=progress, **task_overrides)
    settings = {"task": task, "method": cfg.method, "objects": list(objects), "envs": envs, "max_steps": max_steps,
                "seed": seed, "verdict_envs": verdict_envs,
                "task_overrides": {k: v for k, v in task_overrides.items() if k not in SPEED_ONLY_FIELDS}}
    folder = ResultsFolder(out, "gain-search", settings, resume=resume)
    folder.start()
    total = levels + 2 * population * generations + 3 * verdict_seeds
    bar = tqdm(total=total, desc=f"gain-search {task}", unit="policy", disable=not progress)

    def run(p: Policy, s: int, n: int) -> dict[str, dict[str, Any]]:
        key = f"{policy_key(p)} seed {s} envs {n}"
        done = folder.run([key], lambda _k: evaluate_gain_policy(p.make_act, task, objects, envs=n, seed=s,
                                                                  max_steps=max_steps, method=method,
                                                                  **task_overrides))
        bar.update()
        if key not in done:  # a failed or interrupted evaluation: the search cannot go on without its score
            raise _Stopped
        return done[key]

    try:
        with bar:
            return folder.finish(_search(run, task, cfg, objects, fingers, gains, envs, max_steps, seed, levels,
                                         population, generations, elites, verdict_seeds, verdict_envs, task_overrides))
    except _Stopped:  # finish() names the failed evaluation (exit 2 in the CLI), or raises Interrupted
        return folder.finish({"task": task, "method": cfg.method, "finished": len(folder.finished)})


class _Stopped(Exception):
    """An evaluation of the study failed or was interrupted (its folder holds why)."""


def _search(run, task, cfg, objects, fingers, gains, envs, max_steps, seed, levels, population, generations,
            elites, verdict_seeds, verdict_envs, task_overrides) -> dict[str, Any]:
    """The body of :func:`study`: ``run(policy, seed, envs)`` evaluates one candidate on the objects."""
    from tsigl.experiments.best_fixed import levels as grid_levels

    uniform_scores = {}
    for a in grid_levels(levels):
        lv = round((a + 1) / 2, 6)
        uniform_scores[lv] = score(run(ConstantGains.uniform(lv, fingers, gains), seed, envs))
    best_level = max(sorted(uniform_scores), key=lambda lv: (uniform_scores[lv], -lv))
    rng = np.random.default_rng(seed)
    const_hist = cross_entropy(
        lambda x: score(run(ConstantGains.from_vector(x, fingers, gains), seed, envs)),
        np.full(fingers * gains, best_level), np.full(fingers * gains, 0.25), np.zeros(fingers * gains),
        np.ones(fingers * gains), population, generations, elites, rng)
    sched_hist = cross_entropy(
        lambda x: score(run(ScheduledGains.from_vector(x), seed, envs)),
        np.array([best_level, best_level, 1.0, 0.5]), np.array([0.3, 0.3, 1.0, 0.5]), ScheduledGains.LOWER,
        ScheduledGains.UPPER, population, generations, elites, rng)

    def best_of(hist, make) -> Policy:
        i = max(range(len(hist)), key=lambda j: (hist[j][1], -j))
        return make(hist[i][0])

    finalists: dict[str, Policy] = {
        "uniform": ConstantGains.uniform(best_level, fingers, gains),
        "per-finger constants": best_of(const_hist, lambda x: ConstantGains.from_vector(x, fingers, gains)),
        "error schedule": best_of(sched_hist, ScheduledGains.from_vector),
    }
    fresh = [seed + 1 + i for i in range(verdict_seeds)]
    finals = {name: [run(p, s, verdict_envs) for s in fresh] for name, p in finalists.items()}

    per_seed = {name: [score(r) for r in rs] for name, rs in finals.items()}
    drops = {name: int(sum(o["drops"] for r in rs for o in r.values())) for name, rs in finals.items()}
    verdicts = {name: paired_verdict(per_seed[name], per_seed["uniform"]) for name in finalists if name != "uniform"}
    res = {
        "task": task, "method": cfg.method, "objects": list(objects), "k_max": cfg.k_upper,
        "search": {"envs": envs, "max_steps": max_steps, "seed": seed, "population": population,
                   "generations": generations, "elites": elites},
        "uniform_grid": {f"{lv:.4f}": s for lv, s in uniform_scores.items()}, "best_uniform_level": best_level,
        "per_finger_search": [[list(map(float, x)), s] for x, s in const_hist],
        "schedule_search": [[list(map(float, x)), s] for x, s in sched_hist],
        "finalists": {name: p.describe() for name, p in finalists.items()},
        "verdict_seeds": fresh, "verdict_envs": verdict_envs,
        "verdict_scores": per_seed, "verdict_drops": drops, "verdicts": verdicts,
        "anything_beats_uniform": any(v["beats"] for v in verdicts.values()),
        "task_overrides": dict(task_overrides),
    }
    return res


def markdown(res: dict[str, Any]) -> str:
    """A :func:`study` result as a short report: the finalists, their fresh-seed scores and the verdict."""
    s = res["search"]
    lines = [f"{res['task']} through the `{res['method']}` filter, training objects "
             f"{', '.join(res['objects'])}; search at {s['envs']} envs × at most {s['max_steps']} control steps "
             f"per object (seed {s['seed']}), cross-entropy {s['population']} × {s['generations']} generations; "
             f"verdict on seeds {', '.join(map(str, res['verdict_seeds']))} at {res['verdict_envs']} envs:", "",
             "| policy | finalist | search score | fresh seeds: mean per-goal rate | drops | "
             "difference to uniform (± SE) | beats by ≥ 2 SE |", "|---|---|---|---|---|---|---|"]
    search_best = {"uniform": res["uniform_grid"][f"{res['best_uniform_level']:.4f}"],
                   "per-finger constants": max(x[1] for x in res["per_finger_search"]),
                   "error schedule": max(x[1] for x in res["schedule_search"])}
    for name, desc in res["finalists"].items():
        sc = np.mean(res["verdict_scores"][name])
        v = res["verdicts"].get(name)
        diff = "–" if v is None else f"{v['mean_difference']:+.4f} ± {v['se']:.4f}"
        beats = "–" if v is None else ("**yes**" if v["beats"] else "no")
        lines.append(f"| {name} | {desc} | {search_best[name]:.3f} | {sc:.4f} | {res['verdict_drops'][name]} | "
                     f"{diff} | {beats} |")
    lines += ["", "Verdict: " + ("a richer policy beats the best uniform constant." if res["anything_beats_uniform"]
                                 else "nothing beats the best uniform constant by 2 standard errors.")]
    return "\n".join(lines) + "\n"


def load(path: str | Path) -> dict[str, Any]:
    """A study's ``result.json`` (or the folder holding it)."""
    p = Path(path)
    p = p / "result.json" if p.is_dir() else p
    if not p.is_file():
        raise FileNotFoundError(f"no gain-search result at {str(path)!r}")
    return json.loads(p.read_text())


__all__ = ["ConstantGains", "MARGIN_SE", "ScheduledGains", "cross_entropy", "load", "markdown", "paired_verdict",
           "policy_key", "score", "study"]
