"""Cost of one simulated second of the skill-2 grasps under each physics setting, as ratios to the reference.

    python benchmarks/physics_levers.py [--envs 16] [--objects train] [--repeats 3]

The states are those of a 96-env-like skill-2 task after 20 control steps at K_max gains (fingertips in
contact, the object held), one MjData per env, stepped single-threaded with its controls held. Every
setting starts from the same states; the settings are timed in interleaved rounds and the best round of
each is reported. The time is the process's CPU time (``time.process_time``), which a process descheduled by
other jobs on a shared machine does not accumulate, so the figures hold with other runs beside it. ``niter``
is the mean number of solver iterations MuJoCo reports per step (noslip's included). The reference is the physics every run
shipped before 2026-12-17 simulated: 2 ms steps and noslip 10.
"""

from __future__ import annotations

import argparse
import copy
import json
import time

import mujoco
import numpy as np

SETTINGS = {
    "2 ms, noslip 10 (reference)": {"timestep": 0.002, "noslip_iterations": 10},
    "2 ms, noslip 3": {"timestep": 0.002, "noslip_iterations": 3},
    "2 ms, noslip 0": {"timestep": 0.002, "noslip_iterations": 0},
    "2 ms, noslip 10, tolerance 1e-5": {"timestep": 0.002, "noslip_iterations": 10, "tolerance": 1e-5},
    "2.5 ms, noslip 0": {"timestep": 0.0025, "noslip_iterations": 0},
    "5 ms, noslip 10": {"timestep": 0.005, "noslip_iterations": 10},
    "5 ms, noslip 0": {"timestep": 0.005, "noslip_iterations": 0},
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--objects", default="train")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=0.1, help="simulated seconds per env per round")
    args = ap.parse_args()

    from tsigl.tasks.registry import make_task, task_config

    cfg = task_config("skill2-reposition", method="tsigl", n_envs=args.envs, seed=1, threads=1, objects=args.objects)
    task = make_task("skill2-reposition", config=cfg)
    task.reset()
    kmax = np.ones((args.envs, task.num_actions))
    for _ in range(20):
        task.step(kmax)
    start = [(task.sim.models[i], task.sim.data(i), task.sim.ctrl[i].copy()) for i in range(args.envs)]
    task.close()

    best = {name: np.inf for name in SETTINGS}
    niter = {}
    for _ in range(args.repeats):
        for name, opts in SETTINGS.items():
            elapsed, iters, steps = 0.0, 0, 0
            for m0, d0, ctrl in start:
                m, d = copy.deepcopy(m0), copy.deepcopy(d0)
                for k, v in opts.items():
                    setattr(m.opt, k, v)
                d.ctrl[:] = ctrl
                n = int(round(args.seconds / m.opt.timestep))
                t0 = time.process_time()
                for _ in range(n):
                    mujoco.mj_step(m, d)
                    iters += int(d.solver_niter[0])
                elapsed += time.process_time() - t0
                steps += n
            best[name] = min(best[name], elapsed)
            niter[name] = iters / steps
    ref = best[next(iter(SETTINGS))]
    sim_seconds = args.envs * args.seconds
    print(json.dumps({"envs": args.envs, "objects": args.objects, "repeats": args.repeats, "settings": {
        name: {"us_per_simulated_ms": round(best[name] / sim_seconds * 1e3, 2), "speedup": round(ref / best[name], 2),
               "niter": round(niter[name], 1)} for name in SETTINGS}}, indent=2))


if __name__ == "__main__":
    main()
