"""The behaviour fingerprint of every task and method: observations, rewards and dones over seeded steps.

A restructure (the hand description, a nested TaskConfig, a method record) must leave the Shadow Hand's
tasks as they were. ``python -m tests.fingerprint`` records, for each registered task and each method that
fits it, 2 envs (cube and cone) stepped 12 control steps with seeded uniform random actions, at the
default settings (float32 observations), into ``tests/data/fingerprints.npz``; ``tests/test_fingerprint.py`` replays them and
compares. Record again only for a change that is meant to change behaviour, and say so in its commit.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

FILE = Path(__file__).parent / "data" / "fingerprints.npz"
ENVS, STEPS, OBJECTS, SEED = 2, 12, ("cube", "cone"), 7


def cases() -> list[tuple[str, str]]:
    """Every task with the paper's method, every other method on the first task it fits, and ours
    (``tsigl-safe``) on skill 3 too."""
    from tsigl.tasks.registry import methods_for_task, task_names

    out = [(t, "tsigl") for t in task_names()]
    for m in dict.fromkeys(m for t in task_names() for m in methods_for_task(t)):
        if m != "tsigl":
            out.append((next(t for t in task_names() if m in methods_for_task(t)), m))
    return [*out, ("skill3-reorient", "tsigl-safe")]


def rollout(task: str, method: str) -> dict[str, np.ndarray]:
    """obs (STEPS + 1, N, D) from the reset on, reward (STEPS, N), done (STEPS, N) of one case."""
    from tsigl.tasks.registry import make_task, task_config

    cfg = task_config(task, method=method, n_envs=ENVS, seed=SEED, objects=OBJECTS, threads=1)
    env = make_task(task, config=cfg)
    try:
        rng = np.random.default_rng(SEED)
        obs, rew, done = [env.reset()], [], []
        for _ in range(STEPS):
            r = env.step(rng.uniform(-1.0, 1.0, (ENVS, env.num_actions)))
            obs.append(r.obs)
            rew.append(r.reward)
            done.append(r.terminated | r.truncated)
        return {"obs": np.array(obs, np.float32), "reward": np.array(rew, np.float64), "done": np.array(done)}
    finally:
        env.close()


def record(path: Path = FILE) -> None:
    arrays = {}
    for task, method in cases():
        for k, v in rollout(task, method).items():
            arrays[f"{task}/{method}/{k}"] = v
        print(f"recorded {task} {method}", file=sys.stderr)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)


if __name__ == "__main__":
    record()
