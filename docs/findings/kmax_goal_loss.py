"""Where K_max through a method's filter loses its goals: per cached grasp and per goal size (safe-filter.md).

    python docs/findings/kmax_goal_loss.py --task skill2-reposition --object spam_can --method tsigl-safe \
        [--set KEY=VALUE ...] [--envs 48] [--steps 870] [--seed 1]

It runs the stress test's K_max case (``tsigl stress --policy kmax`` on one object: the same task, seed,
randomization and policy stream) and prints one JSON line: the per-goal rate of each cached grasp (each env
keeps its grasp), and of each quarter of the goal size (the goal's distance from the reset pose as a
fraction of the task's goal range, ``goal_size``), with the counts behind them. ``--set`` may change the
settings the method fixes (the goal ramp, the contact rows' μ, faces and floor): this is a study of those
settings, which ``tsigl stress`` does not allow.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

QUARTERS = 4


def _typed(text: str):
    """A ``--set`` value: true/false, an integer, a float, or comma-separated floats (one per finger)."""
    if text in ("true", "false"):
        return text == "true"
    if "," in text:
        return tuple(float(v) for v in text.split(","))
    try:
        return int(text)
    except ValueError:
        return float(text)


def loss(task: str, obj: str, method: str, envs: int, steps: int, seed: int, overrides: dict) -> dict:
    """Goals reached and ended per grasp and per goal-size quarter of K_max through ``method``'s filter."""
    from tsigl.experiments.stress import _policy_seed, make_policy
    from tsigl.tasks.grasps import load_or_make_grasps
    from tsigl.tasks.registry import make_task, task_config

    cfg = task_config(task, method=method, n_envs=envs, seed=seed, objects=(obj,), threads=1, randomize=True,
                      **overrides)
    grasps = load_or_make_grasps(obj, cfg.fingers, version=cfg.grasp_version, description=cfg.hand)
    t = make_task(task, config=cfg)
    try:
        # which cached grasp each env holds: the pool's qpos it was given
        gid = np.array([int(np.argmin(np.abs(grasps.qpos - q).sum(axis=1))) for q in t.grasp_qpos])
        ng = len(grasps.qpos)
        reached, ended, drops = np.zeros(ng), np.zeros(ng), np.zeros(ng)
        q_reached, q_ended = np.zeros(QUARTERS), np.zeros(QUARTERS)
        pol = make_policy("kmax", t, seed=_policy_seed(seed, obj))
        obs = t.reset()
        for _ in range(steps):
            r = t.step(pol(obs))
            obs, info = r.obs, r.info
            end = info["success"] | info["timeout"] | info["drop"]
            np.add.at(reached, gid, info["success"])
            np.add.at(ended, gid, end)
            np.add.at(drops, gid, info["drop"])
            q = np.minimum((np.asarray(info["goal_size"]) * QUARTERS).astype(int), QUARTERS - 1)
            np.add.at(q_reached, q, info["success"])
            np.add.at(q_ended, q, end)
    finally:
        t.close()

    def rates(a, b):
        return [round(float(x / y), 3) if y else None for x, y in zip(a, b)]

    return {"task": task, "object": obj, "method": method, "settings": overrides, "envs": envs, "steps": steps,
            "seed": seed, "rate": round(float(reached.sum() / max(ended.sum(), 1)), 4),
            "goals_ended": int(ended.sum()), "envs_per_grasp": np.bincount(gid, minlength=ng).tolist(),
            "rate_per_grasp": rates(reached, ended), "goals_per_grasp": ended.astype(int).tolist(),
            "drops_per_grasp": drops.astype(int).tolist(), "rate_per_size_quarter": rates(q_reached, q_ended),
            "goals_per_size_quarter": q_ended.astype(int).tolist()}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--task", default="skill2-reposition")
    p.add_argument("--object", required=True)
    p.add_argument("--method", default="tsigl-safe")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--envs", type=int, default=48)
    p.add_argument("--steps", type=int, default=870)
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args(argv)
    try:
        if a.envs < 1 or a.steps < 1:
            raise ValueError("--envs and --steps must be positive")
        overrides = {}
        for kv in a.set:
            key, sep, text = kv.partition("=")
            if not sep or not text:
                raise ValueError(f"bad --set {kv!r}: write KEY=VALUE")
            overrides[key.strip()] = _typed(text.strip())
        print(json.dumps(loss(a.task, a.object, a.method, a.envs, a.steps, a.seed, overrides)))
    except (ValueError, KeyError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
