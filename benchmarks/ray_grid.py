"""Wall time of a 2-run grid run sequentially in-process against the same grid side by side in two processes
(``--parallel 2``) and on a 2-CPU local Ray, in one run.

    MUJOCO_GL=egl .venv/bin/python benchmarks/ray_grid.py [--steps 64] [--envs 8]

The grid: ``ablation-skill2``, TSIGL seeds 1 and 2, ``--threads 1`` (one simulator and torch thread per run),
on the cube, the tiny network of the tests. Sequential: :func:`tsigl.experiments.runner.run_experiment` in
this process, one run after the other. Side by side: the same call with ``parallel=2``, each run in a process
of its own that imports tsigl and builds its env (:mod:`tsigl.experiments.side_by_side`). Ray:
``ray.init(num_cpus=2)`` (timed apart), then :func:`tsigl.experiments.cluster.run_experiment_on_ray` into a
fresh folder: both runs at once, each in its own worker process, which imports tsigl and builds its env. The
folders' metrics are compared too.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=64, help="control steps per env of each run (16 per iteration)")
    ap.add_argument("--envs", type=int, default=8, help="envs per run")
    args = ap.parse_args()

    from tsigl.experiments import cluster
    from tsigl.experiments.runner import ExperimentConfig, run_experiment
    from tsigl.rl.train import PPOConfig

    def cfg(out: Path, parallel: int | None = None) -> ExperimentConfig:
        return ExperimentConfig("ablation-skill2", seeds=(1, 2), methods=("tsigl",), steps=args.steps, envs=args.envs,
                                out=str(out), threads=1, progress=False, ppo=PPOConfig(hidden_dims=(16, 16)),
                                task_overrides=(("objects", ("cube",)),), parallel=parallel)

    def rows(out: Path, key: str) -> list[dict]:
        drop = ("collect_time", "learn_time", "steps_per_s", "resumed", "resumed_episodes")
        return [{k: v for k, v in json.loads(ln).items() if k not in drop}
                for ln in (out / "runs" / key / "metrics.jsonl").read_text().splitlines()]

    quiet = lambda msg: None  # noqa: E731
    with tempfile.TemporaryDirectory() as tmp:
        seq_out, sbs_out, ray_out = Path(tmp) / "sequential", Path(tmp) / "side-by-side", Path(tmp) / "ray"
        t0 = time.perf_counter()
        run_experiment(cfg(seq_out), log=quiet)
        seq = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_experiment(cfg(sbs_out, parallel=2), log=quiet)
        sbs = time.perf_counter() - t0

        import ray

        t0 = time.perf_counter()
        ray.init(address="local", num_cpus=2, log_to_driver=False, include_dashboard=False)
        init = time.perf_counter() - t0
        try:
            t0 = time.perf_counter()
            cluster.run_experiment_on_ray(cfg(ray_out), log=quiet)
            on_ray = time.perf_counter() - t0
        finally:
            ray.shutdown()
        same = all(rows(seq_out, k) == rows(d, k) for k in ("tsigl-s1", "tsigl-s2") for d in (sbs_out, ray_out))
    it = -(-args.steps // 16)
    print(f"grid: ablation-skill2, tsigl seeds 1,2, {args.envs} envs x {args.steps} steps/env ({it} iterations) each, "
          f"--threads 1; {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at the end")
    print(f"sequential, in-process:      {seq:6.1f} s")
    print(f"side by side (--parallel 2): {sbs:6.1f} s  (speedup {seq / sbs:.2f}x)")
    print(f"2-CPU local Ray:             {on_ray:6.1f} s  (+ {init:.1f} s for ray.init)")
    print(f"speedup (sequential / Ray):  {seq / on_ray:6.2f}x  (with ray.init: {seq / (on_ray + init):.2f}x)")
    print(f"same metrics in all three folders: {same}")


if __name__ == "__main__":
    main()
