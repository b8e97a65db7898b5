"""Does any gain *schedule* beat the best constant gain? The study behind best-fixed.md's "Schedules".

    python docs/findings/gain_schedules.py [--method tsigl-safe] [--k-max 8000] [--envs 16] [--steps 400]
                                          [--seed 1000] [--objects train|eval] [--schedules A,B]
                                          [--weights] [--out FILE.json]

A learnt policy can only beat the best constant gain by varying the gains with the state. Before asking
PPO to find such a schedule, this asks whether one exists: a few hand-written, state-dependent schedules of
skill 2's per-axis gains P_i (the same for every finger), run like the best-fixed search (deterministic,
the training objects, the same envs, steps and seed), beside the best constants measured in the same run.
The schedules read the true goal error of each axis, e_k (the task's, without the observation's noise and
latency), so they are an optimistic bound on what a policy could do with the same information. Skill 2's
goals lie within 4, 4 and 2 mm of the VF per axis, and a goal is met within 2.5 mm, so the thresholds are
fractions of a millimetre to a few.

Each schedule maps |e_k| (m) to a gain in N/m:
  const G          every gain at G;
  far-near H L d   H while |e_k| > d, L within d (stiff to travel, soft to settle; or the reverse);
  linear L H d     L + (H - L) * min(1, |e_k| / d).
Any such string is a schedule (d in mm, e.g. "far-near 2000 1000 1mm"); the default list is SCHEDULES.

Each row also records the reward's terms per env-step without their weights: the summed goal error
Σ_k |e_k| (m), the count of components within δ, and the successes. The reward is linear in its weights
(λ, r_maintain, r_success), so ``--weights`` ranks the same rows under other weightings without running
them again: does any weighting make a row other than the best constant earn the most reward?
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from collections.abc import Callable

import numpy as np
import torch

from tsigl.rl.vecenv import TsiglVecEnv
from tsigl.tasks.registry import make_task, task_config

Schedule = Callable[[np.ndarray], np.ndarray]  # |e| (N, 3) in m -> per-axis gain (N, 3) in N/m


def const(g: float) -> Schedule:
    return lambda e: np.full_like(e, g)


def far_near(hi: float, lo: float, d: float) -> Schedule:
    return lambda e: np.where(e > d, hi, lo)


def linear(lo: float, hi: float, d: float) -> Schedule:
    return lambda e: lo + (hi - lo) * np.minimum(1.0, e / d)


def parse_schedule(name: str) -> Schedule:
    """'const G' | 'far-near H L Dmm' | 'linear L H Dmm' -> the schedule; ValueError names a bad string."""
    parts = name.split()
    try:
        if len(parts) == 2 and parts[0] == "const":
            return const(float(parts[1]))
        if len(parts) == 4 and parts[0] in ("far-near", "linear") and parts[3].endswith("mm"):
            a, b, d = float(parts[1]), float(parts[2]), float(parts[3][:-2]) / 1000.0
            return far_near(a, b, d) if parts[0] == "far-near" else linear(a, b, d)
    except ValueError:
        pass
    raise ValueError(f"bad schedule {name!r}: expected 'const G', 'far-near H L Dmm' or 'linear L H Dmm'")


# reward weightings that --weights ranks the rows under: (λ per m, r_maintain, r_success); the task's is -50, 0.1, 25
WEIGHTINGS = [(lam, rm, rs) for lam in (0.0, -50.0, -200.0, -1000.0) for rm in (0.0, 0.1, 1.0) for rs in (0.0, 25.0)
              if (lam, rm, rs) != (0.0, 0.0, 0.0)]


SCHEDULES: dict[str, Schedule] = {
    "const 3000": const(3000), "const 4000": const(4000), "const 5000": const(5000),
    "far-near 8000 4000 1mm": far_near(8000, 4000, 0.001),
    "far-near 8000 2000 1mm": far_near(8000, 2000, 0.001),
    "far-near 2000 8000 1mm": far_near(2000, 8000, 0.001),
    "far-near 4000 8000 0.5mm": far_near(4000, 8000, 0.0005),
    "linear 2000 8000 2mm": linear(2000, 8000, 0.002),
    "linear 8000 2000 2mm": linear(8000, 2000, 0.002),
}


def run(sched: Schedule, obj: str, method: str, k_max: float, envs: int, steps: int,
        seed: int) -> dict:
    """One schedule on one object: per-goal success rate, goals ended, drops and mean gain."""
    tcfg = task_config("skill2-reposition", method=method, n_envs=envs, seed=seed, objects=(obj,), k_max=k_max,
                       threads=1)
    env = TsiglVecEnv(make_task("skill2-reposition", config=tcfg))
    task = env.task
    fingers = task.F
    cfg = task.config
    # the logged terms carry their weights; divide them out to get the raw quantities
    weights = {"error": cfg.reward.rew_pos_error, "maintain": cfg.reward.rew_maintain, "success": cfg.reward.rew_success}
    if not all(weights.values()):
        raise ValueError(f"the task's reward weights must be nonzero to record the raw terms, got {weights}")
    raw = {k: 0.0 for k in weights}
    gains = []
    env.get_observations()
    torch.manual_seed(seed)
    for _ in range(steps):
        g = np.clip(sched(np.abs(task.err)), 0.0, k_max)  # (N, 3)
        gains.append(g.mean())
        a = 2.0 * g / k_max - 1.0
        log = env.step(torch.as_tensor(np.tile(a, (1, fingers)), dtype=torch.float32))[3]["log"]
        for k, w in weights.items():
            raw[k] += float(log[f"/reward/{k}"]) / w / steps
    out = {"goal_success_rate": env.stats.goal_success_rate, "goals_ended": env.stats.goals_ended,
           "drops": int(env.stats.drops_total), "mean_gain": float(np.mean(gains)),
           # per env-step: Σ_k |e_k| in m, components within δ, successes
           "per_step": {"abs_error_m": raw["error"], "within_delta": raw["maintain"], "successes": raw["success"]}}
    env.close()
    return out


def reward_per_step(row: dict, lam: float, r_maintain: float, r_success: float) -> float:
    """Mean reward per env-step of a result row (averaged over its objects) under the given weights."""
    per = [v["per_step"] for v in row["objects"].values()]
    return float(np.mean([lam * q["abs_error_m"] + r_maintain * q["within_delta"] + r_success * q["successes"]
                          for q in per]))


def weightings_table(res: dict) -> str:
    """Markdown: for each weighting of WEIGHTINGS, the row that earns the most reward and the best-rated row's rank."""
    rows = res["schedules"]
    best_rate = max(rows, key=lambda n: rows[n]["mean_rate"])
    lines = [f"Reward per env-step under other weightings; the best per-goal success rate is {best_rate!r}:", "",
             "| λ (per m) | r_maintain | r_success | most reward | its reward | rank of the best rate |",
             "|---|---|---|---|---|---|"]
    for lam, rm, rs in WEIGHTINGS:
        r = {n: reward_per_step(v, lam, rm, rs) for n, v in rows.items()}
        order = sorted(r, key=r.get, reverse=True)
        lines.append(f"| {lam:g} | {rm:g} | {rs:g} | {order[0]} | {r[order[0]]:.4f} | {order.index(best_rate) + 1} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--method", default="tsigl-safe")
    p.add_argument("--k-max", type=float, default=8000.0)
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=400)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--objects", default="train", help="train, eval or comma-separated names")
    p.add_argument("--schedules", default="",
                   help="comma-separated schedules: names of SCHEDULES or strings as above (default: SCHEDULES)")
    p.add_argument("--weights", action="store_true", help="rank the rows under other reward weightings")
    p.add_argument("--out", default=None, help="write the results as JSON here")
    args = p.parse_args(argv)
    names = [n.strip() for n in args.schedules.split(",") if n.strip()] or list(SCHEDULES)
    try:
        scheds = {n: SCHEDULES.get(n) or parse_schedule(n) for n in names}
    except ValueError as e:
        p.error(str(e))
    objects = task_config("skill2-reposition", objects=args.objects if args.objects in ("train", "eval")
                          else tuple(args.objects.split(","))).object_names
    res: dict[str, dict] = {"method": args.method, "objects": list(objects), "k_max": args.k_max,
                            "envs": args.envs, "steps": args.steps,
                            "seed": args.seed, "command": "python docs/findings/gain_schedules.py "
                            + shlex.join(argv if argv is not None else sys.argv[1:]), "schedules": {}}
    print("| schedule | " + " | ".join(objects) + " | mean | goals | drops | mean gain |")
    print("|---|" + "---|" * (len(objects) + 4))
    for name in names:
        sched = scheds[name]
        per = {o: run(sched, o, args.method, args.k_max, args.envs, args.steps, args.seed) for o in objects}
        rate = float(np.mean([v["goal_success_rate"] for v in per.values()]))
        res["schedules"][name] = {"objects": per, "mean_rate": rate}
        print(f"| {name} | " + " | ".join(f"{per[o]['goal_success_rate']:.3f}" for o in objects)
              + f" | {rate:.3f} | {sum(v['goals_ended'] for v in per.values())}"
              + f" | {sum(v['drops'] for v in per.values())}"
              + f" | {np.mean([v['mean_gain'] for v in per.values()]):.0f} |", flush=True)
    if args.weights:
        print()
        print(weightings_table(res))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(res, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
