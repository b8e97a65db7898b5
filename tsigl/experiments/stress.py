"""Adversarial stress test of a method's action space: does *any* action sequence keep the object in hand?

The paper's claim is that every action of the filtered gain space keeps the object grasped, so a policy with
nothing learnt must not drop it either. :func:`stress` runs a task under a method's filter with a policy
chosen to probe that space (uniform random, bang-bang, the constant corners K_max / mid / 0, or a trained run,
deterministic or sampled as PPO samples it in training), with the physics randomization on, for a fixed number
of control steps per object, and counts drops, env-steps and the goal success rate. With ``forensics`` on (the
default) every drop is replayed from the recorded physics and classified by
:mod:`tsigl.experiments.forensics`; ``out`` keeps each object's summary as it finishes
(:mod:`tsigl.runfolder`, resumable) and writes the per-drop evidence as JSON lines.
"""

from __future__ import annotations

import json
import zlib
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from tsigl import jsonio
from tsigl.experiments.counterfactual import VARIANTS
from tsigl.experiments.forensics import CAUSES, DEFAULT_WINDOW, DropRecorder
from tsigl.objects import ALL_OBJECTS, object_label
from tsigl.rl.snapshot import SPEED_ONLY_FIELDS
from tsigl.rl.vecenv import EpisodeStats
from tsigl.runfolder import ResultsFolder
from tsigl.tasks.base import END_TO_END_METHODS
from tsigl.tasks.config import hand_settings
from tsigl.tasks.grasp_screen import cached_grasp_index
from tsigl.tasks.methods import method_revision
from tsigl.tasks.preflight import check_objects
from tsigl.tasks.registry import check_task_method, default_config, make_task, task_config

#: The constant policies and their action (every element): +1 = K_max, 0 = mid-range gains, -1 = all 0.
CONSTANT_ACTIONS: dict[str, float] = {"kmax": 1.0, "mid": 0.0, "zero": -1.0}
POLICIES: tuple[str, ...] = ("random", "bang-bang", *CONSTANT_ACTIONS, "run:PATH", "sample:PATH")
#: The kinds of policy spec ``KIND:PATH`` naming a trained run, and whether its actions are sampled from its
#: distribution (else its deterministic policy).
RUN_KINDS: dict[str, bool] = {"run": False, "sample": True}
#: Per-element, per-control-step probability that the bang-bang policy flips an action element: a mean
#: dwell of 10 control steps (0.5 s), longer than the action filter's settling (2-3 steps), so the gains
#: do reach both ends, and short enough that a 4 s goal sees several switches of every element.
BANG_BANG_SWITCH_P: float = 0.1


class ConstantPolicy:
    """The same action ``value`` in every element at every step."""

    def __init__(self, n_envs: int, n_actions: int, value: float):
        self.actions = np.full((n_envs, n_actions), float(value))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.actions.copy()


class RandomPolicy:
    """Uniform in [-1, 1], redrawn every control step."""

    def __init__(self, n_envs: int, n_actions: int, rng: np.random.Generator):
        self.shape, self.rng = (n_envs, n_actions), rng

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, self.shape)


class BangBangPolicy:
    """Each element sits at -1 or +1 and flips with probability ``switch_p`` per control step."""

    def __init__(self, n_envs: int, n_actions: int, rng: np.random.Generator, switch_p: float = BANG_BANG_SWITCH_P):
        if not 0.0 < switch_p <= 1.0:
            raise ValueError(f"switch_p must lie in (0, 1], got {switch_p}")
        self.rng, self.switch_p = rng, switch_p
        self.actions = rng.choice([-1.0, 1.0], size=(n_envs, n_actions))

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        flip = self.rng.random(self.actions.shape) < self.switch_p
        self.actions = np.where(flip, -self.actions, self.actions)
        return self.actions.copy()


class RunPolicy:
    """A trained run's policy (its newest checkpoint), on the task's observations: its deterministic actions,
    or with ``stochastic`` actions sampled from its distribution, the actions training steps the envs with
    (seeded by ``seed``)."""

    def __init__(self, run_dir: Path, task, stochastic: bool = False, seed: int = 0):
        import torch
        from tensordict import TensorDict

        from tsigl.rl.train import load_policy
        from tsigl.rl.vecenv import TsiglVecEnv

        self._torch, self._td = torch, TensorDict
        self.n = task.n
        self.stochastic = bool(stochastic)
        # rsl_rl builds the networks and samples from torch's global generator: the policy keeps its own
        # state of it, so its samples repeat per seed and the caller's generator is left as it was
        with torch.random.fork_rng():
            self.policy = load_policy(run_dir, TsiglVecEnv(task))  # the adapter resets the task; stress resets again
            torch.manual_seed(seed)
            self._rng_state = torch.get_rng_state()

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        torch = self._torch
        td = self._td({"policy": torch.as_tensor(obs, dtype=torch.float32)}, batch_size=[self.n])
        with torch.inference_mode(), torch.random.fork_rng():
            torch.set_rng_state(self._rng_state)
            a = self.policy(td, stochastic_output=self.stochastic)
            self._rng_state = torch.get_rng_state()
        return a.numpy().astype(np.float64)


def parse_policy(spec: str) -> tuple[str, Path | None]:
    """``spec`` -> (kind, run folder or None); kind "run" or "sample" for a trained run. A one-line
    ValueError for an unknown policy or a missing run."""
    if not isinstance(spec, str):
        raise ValueError(f"policy must be a string, got {spec!r}")
    kind, sep, folder = spec.partition(":")
    if sep and kind in RUN_KINDS:
        if not folder or not (Path(folder) / "config.json").is_file():
            raise FileNotFoundError(f"no trained run at {folder!r} (config.json missing)")
        return kind, Path(folder)
    if spec not in ("random", "bang-bang", *CONSTANT_ACTIONS):
        raise ValueError(f"unknown policy {spec!r}; valid policies: {', '.join(POLICIES)}")
    return spec, None


def make_policy(spec: str, task, seed: int = 0):
    """The policy ``spec`` (see :data:`POLICIES`) for ``task``'s envs and actions, seeded by ``seed``."""
    kind, path = parse_policy(spec)
    n, d = task.n, task.num_actions
    if kind in CONSTANT_ACTIONS:
        return ConstantPolicy(n, d, CONSTANT_ACTIONS[kind])
    if kind == "random":
        return RandomPolicy(n, d, np.random.default_rng(seed))
    if kind == "bang-bang":
        return BangBangPolicy(n, d, np.random.default_rng(seed))
    return RunPolicy(path, task, stochastic=RUN_KINDS[kind], seed=seed)


def _check_run(path: Path, task: str, method: str) -> None:
    """A run's policy must see the task's observations and act in the method's action space."""
    cfg = json.loads((path / "config.json").read_text())
    run_task, run_method = cfg.get("task"), cfg.get("method", "tsigl")
    a, b = default_config(task), default_config(run_task)
    if (a.skill, a.fingers) != (b.skill, b.fingers):
        raise ValueError(f"run {str(path)!r} was trained on {run_task!r}, whose observations do not fit task "
                         f"{task!r}")
    if (method in END_TO_END_METHODS) != (run_method in END_TO_END_METHODS):
        raise ValueError(f"method {method!r} does not act as the run's method {run_method!r} does "
                         f"(FTODG gains vs joint targets)")


def stress(task: str = "skill2-reposition", method: str = "tsigl", policy: str = "kmax",
           objects: str | tuple[str, ...] = "eval", envs: int = 16, steps: int = 400, seed: int = 0,
           threads: int | None = None, out: str | Path | None = None, forensics: bool = True,
           window: int = DEFAULT_WINDOW, counterfactual: bool = False, progress: bool = False,
           resume: bool = False, **task_overrides: Any) -> dict[str, Any]:
    """Run ``policy`` through ``method``'s filter on ``task`` for ``steps`` control steps of ``envs`` envs
    per object (autoreset on, randomization on) and report, per object: drops, env-steps, goals reached and
    ended, goal success rate, and (with ``forensics``) the drops by primary cause and by flag.
    ``counterfactual`` also runs every drop again from its last goal step with the goal held and with the
    goal ramped (:mod:`tsigl.experiments.counterfactual`) and counts the drops each variant avoids.

    Every object is checked first (:func:`tsigl.tasks.preflight.check_objects`: its grasps and, where the
    method screens them, its screen), so that one that cannot run fails before any step. ``out``: the
    run's folder (:class:`tsigl.runfolder.ResultsFolder`): each object's summary kept as it finishes, one
    ``drops_<object>.jsonl`` of per-drop evidence per object, and ``result.json``; ``resume`` skips the
    objects it holds. An object that fails partway is named under ``errors``; a Ctrl-C raises
    :class:`~tsigl.runfolder.Interrupted` with the finished objects."""
    check_task_method(task, method)
    if not task_overrides.get("randomize", True):
        raise ValueError("stress runs with the physics randomization on; do not set randomize=False")
    kind, path = parse_policy(policy)
    if path is not None:
        _check_run(path, task, method)
        from tsigl.rl.train import trained_task_settings

        # the task the policy learnt (a wider gain range, say), unless the caller sets those fields
        run_cfg = json.loads((path / "config.json").read_text())
        task_overrides = {**trained_task_settings(run_cfg, task, run_cfg["method"]), **task_overrides}
    for name, v in (("envs", envs), ("steps", steps)):
        if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    res: dict[str, Any] = {"task": task, "method": method, "policy": policy, "envs": int(envs), "steps": int(steps),
                           "seed": int(seed), "forensics": bool(forensics), "counterfactual": bool(counterfactual),
                           "task_overrides": dict(task_overrides), "objects": {}}
    # which definition of the method ran; a revision-1 record (written before revisions existed) names none,
    # so it is only named from 2 on, and a folder of another revision refuses to resume under this one
    revision = method_revision(method)
    if revision != 1:
        res["method_revision"] = revision
    # what an object's result depends on; the thread count changes only the speed
    settings = {**{k: v for k, v in res.items() if k != "objects"}, "window": int(window),
                "task_overrides": {k: v for k, v in task_overrides.items() if k not in SPEED_ONLY_FIELDS}}
    if path is not None:  # the run's weights, not its path: a retrained run is another policy
        from tsigl.rl.train import latest_checkpoint, policy_digest

        ck = latest_checkpoint(path)
        settings["policy_sha256"] = None if ck is None else policy_digest(ck)
    # which task version and hand the figures are of (the defaults change; a reader of the file must not guess)
    tcfg = task_config(task, method=method, **task_overrides)
    res["grasp_version"], res["task_revision"], res["hand"] = tcfg.grasp_version, tcfg.task_revision, tcfg.hand
    # a hand's own settings come from its description file, not the overrides: an edited one is another run
    own = hand_settings(tcfg.hand, tcfg.skill, tcfg.method)
    if own:
        settings["hand_settings"] = own
    res["task_config"] = tcfg.to_dict()
    folder = ResultsFolder(out, "stress", settings, resume=resume)  # refuses another run's folder, before any work
    objs = check_objects(task, objects, method=method, progress=progress, threads=threads,
                         **{"randomize": True, **task_overrides})
    folder.start()
    bar = tqdm(total=len(objs) * envs * steps, unit="env-step", unit_scale=True, dynamic_ncols=True,
               disable=not progress)

    def one(obj: str) -> dict[str, Any]:
        bar.set_description(f"stress {obj}")
        return _stress_object(task, method, policy, obj, envs, steps, seed, threads, folder.path, forensics, window,
                              counterfactual, task_overrides, on_step=lambda: bar.update(envs))

    with bar:
        done = folder.run(objs, one, skipped=lambda obj: bar.update(envs * steps))
    res["objects"] = {obj: r["summary"] for obj, r in done.items()}
    if done:
        # the physics actually simulated: its defaults are the task's and may change between versions
        res["physics"] = next(iter(done.values()))["physics"]
    res["total"] = _total(res["objects"])
    return folder.finish(res)


def _stress_object(task: str, method: str, policy: str, obj: str, envs: int, steps: int, seed: int,
                   threads: int | None, out_dir: Path | None, forensics: bool, window: int, counterfactual: bool,
                   task_overrides: dict[str, Any], on_step=None) -> dict[str, Any]:
    """One object's stress run: ``{"summary": ..., "physics": ...}``; its drops' evidence to ``out_dir``."""
    cfg = task_config(task, method=method, n_envs=envs, seed=seed, objects=(obj,), threads=threads,
                      **{"randomize": True, **task_overrides})
    t = make_task(task, config=cfg)
    rec = None
    try:
        pol = make_policy(policy, t, seed=_policy_seed(seed, obj))
        obs = t.reset()
        rec = DropRecorder(t, window, counterfactual=counterfactual) if forensics else None
        stats = EpisodeStats()
        by_grasp = _GraspCounts(cached_grasp_index(t))
        evidence: list[dict[str, Any]] = []
        for _ in range(steps):
            r = t.step(pol(obs))
            done = r.terminated | r.truncated
            stats.update(r.info, done)
            by_grasp.update(r.info)
            if rec is not None:
                evidence.extend(rec.after_step(r.info, done))
            obs = r.obs
            if on_step is not None:
                on_step()
        physics = {"physics_dt": cfg.physics.physics_dt, "substeps": cfg.substeps,
                   "noslip_iterations": int(t.sim.models[0].opt.noslip_iterations),
                   "cone": "elliptic" if t.sim.models[0].opt.cone else "pyramidal",
                   "impratio": float(t.sim.models[0].opt.impratio)}
    finally:
        if rec is not None:
            rec.close()
        t.close()
    if out_dir is not None and forensics:
        with open(out_dir / f"drops_{object_label(obj)}.jsonl", "w") as f:  # a file object's name, not path
            for ev in evidence:
                f.write(jsonio.dumps(_rounded(ev)) + "\n")
    summary = {**_object_summary(stats, evidence, envs * steps, forensics), "goal_success_by_grasp": by_grasp.table()}
    return {"summary": summary, "physics": physics}


class _GraspCounts:
    """Goals reached and ended, and drops, per cached grasp of the object (each env keeps its grasp)."""

    def __init__(self, grasp: np.ndarray):
        self.grasp = grasp
        self.reached, self.ended, self.drops = (np.zeros(int(grasp.max()) + 1, dtype=int) for _ in range(3))

    def update(self, info: dict) -> None:
        np.add.at(self.reached, self.grasp, info["success"])
        np.add.at(self.ended, self.grasp, info["success"] | info["timeout"] | info["drop"])  # as goals_ended
        np.add.at(self.drops, self.grasp, info["drop"])

    def table(self) -> list[dict[str, Any]]:
        """One entry per grasp some env holds: its number in the cache, envs, goals ended, rate, drops."""
        envs = np.bincount(self.grasp, minlength=len(self.ended))
        return [{"grasp": int(k), "envs": int(envs[k]), "goals": int(self.ended[k]),
                 "rate": float(self.reached[k] / self.ended[k]) if self.ended[k] else None, "drops": int(self.drops[k])}
                for k in np.flatnonzero(envs)]


def _policy_seed(seed: int, obj: str) -> int:
    """One policy stream per object, fixed by the object's name: an object's result is the same whichever
    other objects run beside it (catalog objects by their catalog index, object files by a hash of the object's
    name, so that the same file gives the same result wherever it lies)."""
    key = ALL_OBJECTS.index(obj) if obj in ALL_OBJECTS else zlib.crc32(object_label(obj).encode())
    return int(np.random.SeedSequence([seed, key]).generate_state(1)[0])


def _object_summary(stats: EpisodeStats, evidence: list[dict[str, Any]], env_steps: int,
                    forensics: bool) -> dict[str, Any]:
    out: dict[str, Any] = {"drops": int(stats.drops), "env_steps": int(env_steps),
                           "goals_reached": int(stats.goals_reached), "goals_ended": int(stats.goals_ended),
                           "goal_success_rate": stats.goal_success_rate,
                           # where in the goal range the goals are lost (quarters of the goal's size)
                           "goal_success_by_size": stats.goal_success_by_size}
    if forensics:
        cls = [ev["classification"] for ev in evidence]
        out["drops_by_cause"] = dict(Counter(c["primary"] for c in cls).most_common())
        out["drops_with_flag"] = {c: n for c in CAUSES if (n := sum(c in x["flags"] for x in cls))}
        out["replay_failed"] = sum(not ev["reproduces_drop"] for ev in evidence)
        out["steps_since_goal"] = dict(sorted(Counter(ev["steps_since_goal"] for ev in evidence).items()))
        cf = [ev["counterfactual"] for ev in evidence if ev.get("counterfactual")]
        if cf:  # of the drops with a goal step in their window: how many each variant drops again
            out["counterfactual"] = {"drops": len(cf), **{v: sum(c[v]["dropped"] for c in cf) for v in VARIANTS}}
    return out


def _total(objects: dict[str, dict[str, Any]]) -> dict[str, Any]:
    tot: dict[str, Any] = {k: sum(v[k] for v in objects.values())
                           for k in ("drops", "env_steps", "goals_reached", "goals_ended")}
    tot["goal_success_rate"] = tot["goals_reached"] / tot["goals_ended"] if tot["goals_ended"] else float("nan")
    for key in ("drops_by_cause", "drops_with_flag"):
        if all(key in v for v in objects.values()):
            c: Counter = Counter()
            for v in objects.values():
                c.update(v[key])
            tot[key] = dict(c.most_common())
    return tot


def _rounded(x: Any) -> Any:
    """Evidence with floats to 5 significant digits: a drop's record shrinks about threefold."""
    if isinstance(x, float):
        return float(f"{x:.5g}")
    if isinstance(x, list):
        return [_rounded(v) for v in x]
    if isinstance(x, dict):
        return {k: _rounded(v) for k, v in x.items()}
    return x


__all__ = ["BANG_BANG_SWITCH_P", "CONSTANT_ACTIONS", "POLICIES", "BangBangPolicy", "ConstantPolicy", "RandomPolicy",
           "RunPolicy", "make_policy", "parse_policy", "stress"]
