"""Deployment evaluation as the paper's Fig. 8: mean consecutive successes at the first reset of each of N envs.

``evaluate(run_dir, policy, task, objects, envs)``: ``policy="trained"`` runs the run's newest checkpoint
deterministically (the run's task and method unless ``task`` is given); ``policy="ftodg"`` is the
fixed-gain FTODG baseline: every action 0, i.e. mid-range gains K_max/2 (1000 N/m for P_i, 5 N for
O_n,i / O_t,i), still through the task's CBF filter when its method uses one. Each object gets its own
N-env task (all envs hold that object); the run stops when every env has reset once or after
``max_steps`` control steps (unfinished envs then count their current successes). ``goal_success_rate``
counts every goal that ended before the stop, after first resets too; ``goal_success_by_size`` splits it
by the goal's size as a fraction of the task's goal range (4 bins; reorient: the angle / goal_rot_max,
reposition: the largest |offset_k| / goal_pos_range_k).

A trained run is evaluated under the task settings it trained with where they differ from the defaults
(``--set k_max=8000`` in training, say; the result names them as ``task_settings_of_the_run``), except its
envs, seed, objects and training-only settings; explicit ``task_overrides`` win.

``checkpoint`` picks one of the run's checkpoints instead of the newest; the result names it by path and
by ``policy_sha256`` (:func:`tsigl.rl.train.policy_digest`), equal for a run's checkpoint and its archived
copy. ``stochastic=True`` samples the trained policy's actions from its distribution, as training does
(seeded by ``seed``): the gap between that and the deterministic figure is what the exploration noise
costs the training-time success curve.
"""

from __future__ import annotations

import json
from pathlib import Path
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from tsigl.rl.snapshot import SPEED_ONLY_FIELDS
from tsigl.rl.threads import torch_threads
from tsigl.rl.vecenv import TsiglVecEnv
from tsigl.runfolder import ResultsFolder
from tsigl.tasks.base import END_TO_END_METHODS, FTODG_BASELINE_ACTION
from tsigl.tasks.preflight import check_objects
from tsigl.tasks.registry import check_task_method, make_task, task_config

POLICIES: tuple[str, ...] = ("trained", "ftodg")


def evaluate(run_dir: str | Path | None = None, policy: str = "trained", task: str | None = None,
             objects: str | tuple[str, ...] = "eval", envs: int = 96, seed: int = 1000,
             max_steps: int | None = None, ftodg_action: float = FTODG_BASELINE_ACTION,
             checkpoint: str | Path | None = None, stochastic: bool = False, method: str | None = None,
             progress: bool = False, out: str | Path | None = None, resume: bool = False,
             **task_overrides: Any) -> dict[str, Any]:
    """Per object: mean consecutive successes at the first reset of each env, drops, and the per-goal
    success rate over every goal that ended in the run. ``ftodg_action`` in [-1, 1] is the fixed action of
    the "ftodg" policy (0: mid-range gains, the paper's baseline; 1: K_max). ``method`` deploys the policy
    under another method's filter (e.g. a TSIGL policy with the friction rows of "tsigl-friction"); it
    must act the same way as the run's method: gains for gains, joint targets for joint targets.
    ``progress`` shows a bar (stderr) of the envs that have reached their first reset, over all objects.

    Every object is checked before the first is simulated (:func:`tsigl.tasks.preflight.check_objects`).
    ``out``: the run's folder (:class:`tsigl.runfolder.ResultsFolder`), each object's result kept as it
    finishes and ``result.json`` at the end; ``resume`` skips the objects it holds. An object that fails
    partway is named under ``errors``; a Ctrl-C raises :class:`~tsigl.runfolder.Interrupted`."""
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; valid policies: {', '.join(POLICIES)}")
    if not (isinstance(ftodg_action, (int, float)) and -1.0 <= ftodg_action <= 1.0):
        raise ValueError(f"ftodg_action must lie in [-1, 1], got {ftodg_action!r}")
    if ftodg_action != FTODG_BASELINE_ACTION and policy != "ftodg":
        raise ValueError("ftodg_action applies to policy 'ftodg' only")
    if (checkpoint is not None or stochastic) and policy != "trained":
        raise ValueError("checkpoint and stochastic apply to policy 'trained' only")
    if task_overrides.get("stagger_starts"):
        raise ValueError("stagger_starts cuts first episodes short; an evaluation counts the successes at the "
                         "first reset, so it runs without it")
    if checkpoint is not None and not Path(checkpoint).is_file():
        raise FileNotFoundError(f"no checkpoint file at {str(checkpoint)!r}")
    trained_method = "tsigl"
    if run_dir is not None:
        cfg = json.loads((Path(run_dir) / "config.json").read_text())
        task = task or cfg["task"]
        trained_method = cfg["method"]
    elif policy == "trained":
        raise ValueError("policy 'trained' needs a run_dir")
    if task is None:
        raise ValueError("give a task (or a run_dir whose config names one)")
    if method is None:
        method = trained_method
    else:
        check_task_method(task, method)
        if (method in END_TO_END_METHODS) != (trained_method in END_TO_END_METHODS):
            raise ValueError(f"method {method!r} does not act as the run's method {trained_method!r} does "
                             f"(FTODG gains vs joint targets)")
    # the caller's task settings that change the task (the thread count changes only the speed), recorded so
    # that a reader of the result can tell an evaluation at another gain range from the paper's task
    settings = {k: v for k, v in task_overrides.items() if k not in SPEED_ONLY_FIELDS}
    inherited: dict[str, Any] = {}
    if run_dir is not None:  # the task the policy learnt (e.g. a wider gain range), unless the caller overrides it
        from tsigl.rl.train import trained_task_settings

        inherited = {k: v for k, v in trained_task_settings(cfg, task, trained_method).items() if k not in task_overrides}
        task_overrides = {**inherited, **task_overrides}
    results: dict[str, Any] = {"task": task, "policy": policy, "method": method, "envs": envs, "objects": {}}
    if settings:
        results["task_overrides"] = settings
    if inherited:
        results["task_settings_of_the_run"] = inherited
    if method != trained_method and policy == "trained":
        results["trained_method"] = trained_method
    ck = None
    if policy == "ftodg":
        results["ftodg_action"] = float(ftodg_action)
    else:
        from tsigl.rl.train import latest_checkpoint, policy_digest

        ck = Path(checkpoint) if checkpoint is not None else latest_checkpoint(run_dir)
        if ck is None:
            raise FileNotFoundError(f"no model_*.pt checkpoint in {run_dir}")
        results["checkpoint"] = str(ck)
        # the weights name the policy wherever the file moves (a run folder, its archived copy)
        results["policy_sha256"] = policy_digest(ck)
        results["stochastic"] = bool(stochastic)
    # what an object's result depends on besides the header: the thread count changes only the speed
    header = {k: v for k, v in results.items() if k != "objects"}
    folder = ResultsFolder(out, "eval", {**header, "seed": seed, "max_steps": max_steps, "task_overrides": settings},
                           resume=resume)
    objs = check_objects(task, objects, method=method, progress=progress, **task_overrides)
    folder.start()
    bar = tqdm(total=len(objs) * envs, unit="env", dynamic_ncols=True, disable=not progress)

    def one(obj: str) -> dict[str, Any]:
        bar.set_description(f"eval {obj}")
        return _evaluate_object(task, method, policy, obj, envs, seed, max_steps, float(ftodg_action),
                                run_dir, ck, stochastic, task_overrides,
                                on_reset=bar.update)

    # the caller's torch RNG is left as it was (building the policy draws from it too)
    with torch.random.fork_rng(), bar, torch_threads(1):
        results["objects"] = folder.run(objs, one, skipped=lambda obj: bar.update(envs))
    return folder.finish(results)


def evaluate_gain_policy(make_act: Callable[[TsiglVecEnv], Callable[[torch.Tensor], torch.Tensor]], task: str,
                         objects: str | tuple[str, ...] = "train", envs: int = 16, seed: int = 1000,
                         max_steps: int | None = 400, method: str | None = None,
                         **task_overrides: Any) -> dict[str, dict[str, Any]]:
    """Per object, :func:`evaluate`'s figures for a policy given as code instead of a name: ``make_act(env)``
    is called once per object's env and returns ``act(obs) -> actions`` (a tensor (envs, num_actions) in
    [-1, 1]); ``act`` may read the env's task (``env.task.err``, say), which a state-dependent gain schedule
    needs. The searches of :mod:`tsigl.experiments.gain_search` run their candidates through it. Nothing is
    kept on disk; the objects are checked first, as in :func:`evaluate`."""
    if not callable(make_act):
        raise ValueError(f"make_act must be callable (env -> act), got {type(make_act).__name__}")
    for name, v in (("envs", envs), ("seed", seed)):
        if not isinstance(v, int) or isinstance(v, bool) or v < (1 if name == "envs" else 0):
            raise ValueError(f"{name} must be a {'positive' if name == 'envs' else 'non-negative'} integer, got {v!r}")
    if max_steps is not None and (not isinstance(max_steps, int) or isinstance(max_steps, bool) or max_steps < 1):
        raise ValueError(f"max_steps must be a positive integer or None, got {max_steps!r}")
    if method is not None:
        check_task_method(task, method)
    method = method or task_config(task, **task_overrides).method
    if method in END_TO_END_METHODS:
        raise ValueError(f"method {method!r} learns joint targets; a gain policy needs a method with FTODG gains")
    objs = check_objects(task, objects, method=method, **task_overrides)
    with torch.random.fork_rng(), torch_threads(1):
        return {obj: _evaluate_object(task, method, make_act, obj, envs, seed, max_steps, FTODG_BASELINE_ACTION,
                                      None, None, False, task_overrides) for obj in objs}


def _evaluate_object(task: str, method: str, policy: str | Callable, obj: str, envs: int, seed: int, max_steps: int | None,
                     ftodg_action: float, run_dir, ck: Path | None, stochastic: bool, task_overrides: dict[str, Any],
                     on_reset=None) -> dict[str, Any]:
    """One object's evaluation: its task of ``envs`` envs run until every env has reset once (or
    ``max_steps``), the successes at each first reset, drops and the per-goal success rates."""
    tcfg = task_config(task, method=method, n_envs=envs, seed=seed, objects=(obj,), **task_overrides)
    env = TsiglVecEnv(make_task(task, config=tcfg))
    try:
        pol = None
        if callable(policy):  # a policy given as code (evaluate_gain_policy): it reads the env it acts in
            act = policy(env)
        else:
            if policy == "trained":
                from tsigl.rl.train import load_policy

                pol = load_policy(run_dir, env, checkpoint=ck)

            def act(obs, n_actions=env.num_actions):
                if pol is None:
                    return torch.full((envs, n_actions), ftodg_action)
                return pol(obs, stochastic_output=stochastic)

        torch.manual_seed(seed)  # the stochastic samples are seeded like the task
        first = _run_to_first_resets(env, act, max_steps or tcfg.goal_steps * tcfg.goals.max_successes + 10,
                                     on_reset=on_reset)
        drops = env.stats.drops_total
        unfinished = first < 0
        if on_reset is not None:
            on_reset(int(unfinished.sum()))  # stopped by max_steps: these envs are done too
        first[unfinished] = env.task.tracker.successes[unfinished]
        return {"mean_consecutive_successes": float(first.mean()), "std": float(first.std()), "drops": int(drops),
                "goal_success_rate": env.stats.goal_success_rate, "goals_ended": env.stats.goals_ended,
                "goal_success_by_size": env.stats.goal_success_by_size, "unfinished_envs": int(unfinished.sum())}
    finally:
        env.close()


def _run_to_first_resets(env: TsiglVecEnv, act, limit: int, on_reset=None) -> np.ndarray:
    """Step ``env`` with ``act(obs)`` until every env has reset once or ``limit`` steps; the successes at
    each env's first reset (-1 where it has not reset). ``on_reset(n)`` is told how many envs reset for
    the first time at each step where some did."""
    first = np.full(env.num_envs, -1.0)
    obs = env.get_observations()
    for _ in range(limit):
        with torch.inference_mode():
            a = act(obs)
        obs, _, dones, extras = env.step(a)
        done = dones.numpy().astype(bool)
        new = done & (first < 0)
        if new.any():
            at_reset = np.full(env.num_envs, -1.0)
            at_reset[done] = extras["log"]["/successes_at_reset"].numpy()
            first[new] = at_reset[new]
            if on_reset is not None:
                on_reset(int(new.sum()))
        if (first >= 0).all():
            break
    return first
