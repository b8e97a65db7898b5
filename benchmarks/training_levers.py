"""PPO iterations of skill 2 under each training-speed lever, in one process, interleaved.

    python benchmarks/training_levers.py [--envs 96] [--iterations 3] [--threads 0]

Each row is a :class:`tsigl.bench.train.TrainingSettings`: the reference (every run shipped before
2026-12-17), one lever changed at a time (``--only NAME ...`` for some), and today's defaults. Reported:
the median iteration's env-steps/s, its collection (physics, hook, other) and update seconds, the paper
budget's hours at that rate, and the ratio to the reference measured in the same run.
"""

from __future__ import annotations

import argparse
import json

from tsigl.bench.train import DEFAULTS, REFERENCE, TrainingSettings, compare

REF_TASK, REF_PPO = REFERENCE.task, REFERENCE.ppo
LEVERS = [
    REFERENCE,
    TrainingSettings("noslip 0", task={**REF_TASK, "noslip_iterations": 0}, ppo=REF_PPO, update_threads=1),
    TrainingSettings("5 ms", task={**REF_TASK, "physics_dt": 0.005}, ppo=REF_PPO, update_threads=1),
    TrainingSettings("5 ms, noslip 0", task={"physics_dt": 0.005, "noslip_iterations": 0}, ppo=REF_PPO,
                     update_threads=1),
    TrainingSettings("update on 2 threads", task=REF_TASK, ppo=REF_PPO, update_threads=2),
    TrainingSettings("MLP [256, 256, 128]", task=REF_TASK, ppo={"hidden_dims": (256, 256, 128)}, update_threads=1),
    TrainingSettings("MLP [256, 128, 64]", task=REF_TASK, ppo={"hidden_dims": (256, 128, 64)}, update_threads=1),
    TrainingSettings("MLP [256, 128, 64], update on 2 threads", task=REF_TASK, ppo={"hidden_dims": (256, 128, 64)},
                     update_threads=2),
    DEFAULTS,
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=96)
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0, help="simulator threads (0: all cores)")
    ap.add_argument("--only", nargs="*", default=None, help="lever names to time (the reference always runs)")
    args = ap.parse_args()
    names = {s.name for s in LEVERS}
    unknown = sorted(set(args.only or ()) - names)
    if unknown:
        raise SystemExit(f"error: unknown lever(s) {', '.join(map(repr, unknown))}; levers: {', '.join(sorted(names))}")
    levers = [s for s in LEVERS if args.only is None or s.name in args.only or s is REFERENCE]
    figs, last, wall = compare("skill2-reposition", args.envs, args.iterations, args.threads or None, 0, levers)
    last.env.close()
    ref = figs[REFERENCE.name]["env_steps_per_s"]
    for f in figs.values():
        f["speedup"] = round(f["env_steps_per_s"] / ref, 2)
    print(json.dumps({"envs": args.envs, "iterations": args.iterations, "wall_s": round(wall, 1), "levers": figs},
                     indent=2))


if __name__ == "__main__":
    main()
