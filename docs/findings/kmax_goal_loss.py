"""Where K_max through a method's filter loses its goals: per cached grasp and per goal size (safe-filter.md).

    python docs/findings/kmax_goal_loss.py --task skill2-reposition --object spam_can --method tsigl-safe \
        [--set KEY=VALUE ...] [--envs 48] [--steps 870] [--seed 1]

It runs the stress test's K_max case on one object (:func:`tsigl.experiments.stress.stress`, as ``tsigl
stress --policy kmax`` does) and prints one JSON line: the per-goal rate, of each cached grasp (each env
keeps its grasp) and of each quarter of the goal size (the goal's distance from the reset pose as a fraction
of the task's goal range), with the counts behind them. ``--set`` may change the settings the method fixes
(the goal ramp, the contact rows' μ, faces and floor): this is a study of those settings, which ``tsigl
stress`` does not allow.
"""

from __future__ import annotations

import argparse
import json
import sys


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
    """The K_max stress run of ``obj`` through ``method``'s filter, with ``overrides`` of any task setting: its
    per-goal rate, split by goal size and by cached grasp (:func:`tsigl.experiments.stress.stress`)."""
    from tsigl.experiments.stress import stress

    res = stress(task=task, method=method, policy="kmax", objects=(obj,), envs=envs, steps=steps, seed=seed,
                 threads=1, forensics=False, **overrides)
    o = res["objects"][obj]
    return {"task": task, "object": obj, "method": method, "settings": res["task_overrides"], "envs": envs,
            "steps": steps,
            "seed": seed, "rate": round(o["goal_success_rate"], 4), "goals_ended": o["goals_ended"],
            "drops": o["drops"], "goal_success_by_size": o["goal_success_by_size"],
            "goal_success_by_grasp": o["goal_success_by_grasp"]}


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
