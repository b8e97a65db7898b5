"""``tsigl bench filters``: control steps of the skill-2 task under each gain filter, as ratios to TSIGL's.

Each method gets its own 96-env ``skill2-reposition`` task (same seed, training objects, randomization on)
and the same fixed random actions. The methods are timed in interleaved rounds of ``steps`` control steps
(25 physics steps each), so load changes on a shared machine hit all of them alike; the best round of
each is reported, with its env-steps/s and the ratio to ``tsigl`` (the paper's filter, once per control
step, exact solver). ``soft1`` (no filter) bounds what any filter costs.
"""

from __future__ import annotations

import time

import numpy as np

from tsigl.tasks.methods import METHOD_RECORDS

#: The methods whose filters are timed (their records' ``benched``).
METHODS: tuple[str, ...] = tuple(n for n, m in METHOD_RECORDS.items() if m.benched)


def run(n_envs: int = 96, nstep: int = 10, threads: int | None = None, repeats: int = 3,
        methods: tuple[str, ...] = METHODS) -> dict:
    """Best env-steps/s of each method's task and its ratio to the first method's."""
    from tsigl.tasks.registry import make_task, task_config

    if not methods:
        raise ValueError("give at least one method")
    tasks = {m: make_task("skill2-reposition", config=task_config("skill2-reposition", method=m, n_envs=n_envs,
                                                                   seed=0, threads=threads)) for m in methods}
    rng = np.random.default_rng(0)
    acts = [np.clip(rng.normal(0.0, 1.0, (n_envs, tasks[methods[0]].num_actions)), -1, 1) for _ in range(nstep)]
    best = {m: np.inf for m in methods}
    try:
        for t in tasks.values():
            t.reset()
            t.step(acts[0])  # warm-up: first-call costs out of the timing
        for _ in range(repeats):
            for m, t in tasks.items():
                t0 = time.perf_counter()
                for a in acts:
                    t.step(a)
                best[m] = min(best[m], time.perf_counter() - t0)
    finally:
        for t in tasks.values():
            t.close()
    base = methods[0]
    out: dict = {"n_envs": n_envs, "control_steps": nstep, "repeats": repeats, "baseline": base}
    for m in methods:
        out[f"{m}_sps"] = round(n_envs * nstep / best[m], 1)
        out[f"{m}_ratio"] = round(best[base] / best[m], 3)
    return out
