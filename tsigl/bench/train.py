"""``tsigl bench train``: PPO training iterations at the reference settings and at today's defaults.

Both trainers live in one process and run their iterations interleaved (reference, defaults, reference,
...), so load from other processes on a shared machine hits both alike; the median iteration of each is
reported. An iteration is what :func:`tsigl.rl.train.train` does: a rollout of
``num_steps_per_env`` control steps of every env, then the PPO update.

:data:`REFERENCE` freezes the settings every run before 2026-12-17 trained with (physics at 2 ms with
noslip 10, Isaac Lab's [512, 512, 256, 128] MLPs, the update on one torch thread): ``speedup`` is the
defaults' env-steps/s over the reference's. ``physics_to_rollout`` compares the physics steps/s inside
the defaults' rollouts with raw ``mujoco.rollout`` on the same scene, states and torques, measured in
the same run: what the Python around the physics (controller hook, filter, observations, policy) costs.

Each trainer's iteration is split into ``physics_s`` (MuJoCo's batch calls), ``hook_s`` (the controller
hook between physics steps), ``other_s`` (the rest of the rollout: filter, observations, noise, policy,
storage) and ``update_s`` (the PPO update), and projected to the paper's budget for the task
(``paper_budget_h``). ``physics_floor_h`` is that budget's physics at ``mujoco.rollout``'s rate: what no
change around the physics can go below at these physics settings on this machine.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from dataclasses import dataclass, field
from typing import Any



@dataclass(frozen=True)
class TrainingSettings:
    """What a speed comparison varies: task physics fields, PPO fields and the update's torch threads."""

    name: str
    task: dict[str, Any] = field(default_factory=dict)
    """TaskConfig overrides, e.g. ``{"physics_dt": 0.002}``; empty = the task's defaults."""
    ppo: dict[str, Any] = field(default_factory=dict)
    """PPOConfig overrides; empty = the defaults."""
    update_threads: int | None = None
    """Torch threads of the PPO update; None = training's default, the simulator's threads
    (:class:`tsigl.rl.threads.UpdateThreads`)."""


#: The settings of every training run up to 2026-12-17 (the runs shipped under ``reference-results/``).
REFERENCE = TrainingSettings(
    name="reference-2026-12",
    task={"physics_dt": 0.002, "noslip_iterations": 10},
    ppo={"hidden_dims": (512, 512, 256, 128)},
    update_threads=1,
)
#: Today's defaults of the task and of PPOConfig.
DEFAULTS = TrainingSettings(name="defaults")


class _Trainer:
    """A task, its rsl_rl runner and the current observation: one PPO iteration per :meth:`iteration`."""

    def __init__(self, task: str, settings: TrainingSettings, envs: int, threads: int, seed: int):
        import torch

        from tsigl.rl.threads import UpdateThreads
        from tsigl.rl.train import PPOConfig, make_runner
        from tsigl.rl.vecenv import TsiglVecEnv
        from tsigl.tasks.registry import make_task, task_config

        self.settings = settings
        self.ppo = PPOConfig(**settings.ppo)
        self.tcfg = task_config(task, method="tsigl", n_envs=envs, seed=seed, threads=threads, **settings.task)
        torch.manual_seed(seed)
        self.env = TsiglVecEnv(make_task(task, config=self.tcfg))
        self.runner = make_runner(self.env, self.ppo)
        self.runner.alg.train_mode()
        self.obs = self.env.get_observations()
        # None: what training does by default, the simulator's threads with the fall-back under contention
        self.update_threads = (UpdateThreads(self.env.task.sim.config.n_threads) if settings.update_threads is None
                               else UpdateThreads(settings.update_threads, slow_factor=math.inf))
        self.collect: list[float] = []
        self.update: list[float] = []
        self.physics: list[float] = []
        self.hook: list[float] = []

    def iteration(self) -> None:
        from tsigl.rl.train import ppo_iteration

        sec = self.env.task.sim.seconds
        p0, h0 = sec["physics"], sec["hook"]
        self.obs, _, c, u = ppo_iteration(self.runner.alg, self.env, self.obs, self.ppo.num_steps_per_env,
                                          self.update_threads.n)
        self.update_threads.record(u)
        self.collect.append(c)
        self.update.append(u)
        self.physics.append(sec["physics"] - p0)
        self.hook.append(sec["hook"] - h0)

    def clear(self) -> None:
        for times in (self.collect, self.update, self.physics, self.hook):
            times.clear()

    def figures(self, paper_steps: int | None = None) -> dict[str, Any]:
        steps = self.ppo.num_steps_per_env * self.env.num_envs
        c, u = statistics.median(self.collect), statistics.median(self.update)
        p, h = statistics.median(self.physics), statistics.median(self.hook)
        out = {"physics_dt": self.tcfg.physics.physics_dt, "substeps": self.tcfg.substeps,
               "noslip_iterations": self.tcfg.physics.noslip_iterations, "hidden_dims": list(self.ppo.hidden_dims),
               "update_threads": self.update_threads.n, "env_steps_per_iteration": steps,
               "env_steps_per_s": round(steps / (c + u), 1), "collect_s": round(c, 4), "update_s": round(u, 4),
               "collect_share": round(c / (c + u), 3),
               # medians of each part, so they need not add up to collect_s exactly
               "physics_s": round(p, 4), "hook_s": round(h, 4), "other_s": round(max(c - p - h, 0.0), 4)}
        if paper_steps:
            iterations = math.ceil(paper_steps / self.ppo.num_steps_per_env)
            out["paper_budget_h"] = round(iterations * (c + u) / 3600, 3)
        return out


def _rollout_ratio(trainer: _Trainer, control_steps: int, collect_s: float) -> dict[str, float]:
    """Physics steps/s inside the trainer's rollouts against ``mujoco.rollout`` from its current states,
    replaying the torques the controller commands from there (recorded first, so both simulate the same
    grasps)."""
    from tsigl.bench.physics import measure_rollout, record_torques

    sim = trainer.env.task.sim
    nstep = control_steps * trainer.tcfg.substeps
    state0 = sim.full_state()
    recorded = record_torques(sim, sim.control_fn, nstep)
    rollout_sps = measure_rollout(sim, state0, nstep, sim.config.n_threads, 3, control=recorded)
    inside = trainer.ppo.num_steps_per_env * sim.n * trainer.tcfg.substeps / collect_s
    return {"physics_sps_in_training": round(inside, 1), "rollout_sps": round(rollout_sps, 1),
            "physics_to_rollout": round(inside / rollout_sps, 3)}


def _physics_floor_h(trainer: _Trainer, paper_steps: int, rollout_sps: float) -> float:
    """Hours of the paper budget's physics steps at ``mujoco.rollout``'s rate on the same scene."""
    return round(paper_steps * trainer.env.num_envs * trainer.tcfg.substeps / rollout_sps / 3600, 3)


def compare(task: str, envs: int, iterations: int, threads: int | None, seed: int,
            settings: list[TrainingSettings]) -> tuple[dict[str, dict[str, Any]], _Trainer, float]:
    """Median figures of ``iterations`` interleaved PPO iterations for each of ``settings`` (one warm-up
    iteration each first), by name; also the last trainer, still open, and the timed wall time."""
    from tsigl.tasks.registry import PAPER_BUDGET, default_config

    if not (isinstance(envs, int) and envs >= 1 and isinstance(iterations, int) and iterations >= 1):
        raise ValueError(f"envs and iterations must be positive integers, got {envs} and {iterations}")
    if default_config(task).gains_per_finger == 0:
        raise ValueError(f"task {task!r} has no RL gains to train")
    names = [s.name for s in settings]
    if len(set(names)) != len(names):
        raise ValueError(f"settings need distinct names, got {names}")
    threads = threads or os.cpu_count() or 1
    trainers = [_Trainer(task, s, envs, threads, seed) for s in settings]
    try:
        for t in trainers:  # warm-up: first-call costs (thread pools, allocations) out of the timing
            t.iteration()
            t.clear()
        t0 = time.perf_counter()
        for _ in range(iterations):
            for t in trainers:
                t.iteration()
        wall = time.perf_counter() - t0
    finally:
        for t in trainers[:-1]:
            t.env.close()
    paper_steps = PAPER_BUDGET.get(task)
    return {t.settings.name: t.figures(paper_steps) for t in trainers}, trainers[-1], wall


def run(task: str = "skill2-reposition", envs: int = 96, iterations: int = 3, threads: int | None = None,
        seed: int = 0, reference: TrainingSettings = REFERENCE, new: TrainingSettings = DEFAULTS) -> dict[str, Any]:
    """Median env-steps/s of ``iterations`` PPO iterations at ``reference`` and at ``new``, one warm-up
    iteration each first; ``speedup`` is new over reference."""
    from tsigl.tasks.registry import PAPER_BUDGET

    figs, last, wall = compare(task, envs, iterations, threads, seed, [reference, new])
    try:
        ref, cur = figs[reference.name], figs[new.name]
        ratio = _rollout_ratio(last, last.ppo.num_steps_per_env, cur["collect_s"])
        paper_steps = PAPER_BUDGET.get(task)
        if paper_steps:
            ratio["physics_floor_h"] = _physics_floor_h(last, paper_steps, ratio["rollout_sps"])
    finally:
        last.env.close()
    return {"task": task, "envs": envs, "threads": last.tcfg.threads, "iterations": iterations,
            "reference": {"name": reference.name, **ref}, "new": {"name": new.name, **cur},
            "speedup": round(cur["env_steps_per_s"] / ref["env_steps_per_s"], 3),
            "collect_speedup": round(ref["collect_s"] / cur["collect_s"], 3),
            "update_speedup": round(ref["update_s"] / cur["update_s"], 3),
            **ratio, "wall_s": round(wall, 1)}


def _layout_worker(task: str, envs: int, threads: int, iterations: int, seed: int, start, out) -> None:
    """One trainer of a layout, in its own process: a warm-up iteration, then ``iterations`` timed ones
    that start together with the other processes' (``start``, a barrier); its wall time goes to ``out``."""
    t = _Trainer(task, DEFAULTS, envs, threads, seed)
    try:
        t.iteration()
        start.wait()
        t0 = time.perf_counter()
        for _ in range(iterations):
            t.iteration()
        out.put(time.perf_counter() - t0)
    finally:
        t.env.close()


def _run_layout(ctx, runs: int, args: tuple, worker=_layout_worker) -> list[float]:
    """The wall times of ``runs`` concurrent :func:`_layout_worker` processes; a RuntimeError naming the exit
    code if one of them dies (the others are stopped, not left waiting at the barrier)."""
    import queue

    task, envs, threads, iterations, seed = args
    start, out = ctx.Barrier(runs, timeout=900), ctx.Queue()
    procs = [ctx.Process(target=worker, args=(task, envs, threads, iterations, seed + i, start, out))
             for i in range(runs)]
    for p in procs:
        p.start()
    walls: list[float] = []
    try:
        while len(walls) < runs:
            try:
                walls.append(out.get(timeout=1.0))
            except queue.Empty:
                dead = [p.exitcode for p in procs if p.exitcode not in (None, 0)]
                if dead:
                    raise RuntimeError(f"a trainer of the {runs}-run layout died (exit code {dead[0]})") from None
    finally:
        for p in procs:
            if p.is_alive() and len(walls) < runs:
                p.terminate()
            p.join()
    return walls


def layouts(task: str = "skill2-reposition", envs: int = 96, iterations: int = 3, cores: int | None = None,
            seed: int = 0, worker=_layout_worker) -> dict[str, Any]:
    """Training throughput of the ways to share ``cores`` (default every core) among runs of a grid:
    for each divisor ``k`` of the cores, ``k`` runs side by side in their own processes, ``cores // k``
    simulator (and update) threads each, all timed over the same ``iterations``. ``best`` is the layout with
    the most env-steps/s in all. ``worker`` is what each process runs (tests give a stand-in)."""
    import multiprocessing as mp

    from tsigl.rl.train import PPOConfig
    from tsigl.tasks.registry import default_config

    cores = (os.cpu_count() or 1) if cores is None else cores
    for name, v in (("envs", envs), ("iterations", iterations), ("cores", cores)):
        if not (isinstance(v, int) and v >= 1):
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    if default_config(task).gains_per_finger == 0:
        raise ValueError(f"task {task!r} has no RL gains to train")
    ctx = mp.get_context("spawn")  # a fresh interpreter each: no torch or MuJoCo thread pools inherited
    steps = iterations * envs * PPOConfig().num_steps_per_env
    rows = []
    for runs in (k for k in range(1, cores + 1) if cores % k == 0):
        walls = _run_layout(ctx, runs, (task, envs, cores // runs, iterations, seed), worker)
        rows.append({"runs": runs, "threads": cores // runs, "wall_s": round(max(walls), 2),
                     "env_steps_per_s": round(runs * steps / max(walls), 1)})
    best = max(rows, key=lambda r: r["env_steps_per_s"])
    for r in rows:
        r["relative"] = round(r["env_steps_per_s"] / rows[0]["env_steps_per_s"], 3)
    return {"task": task, "envs": envs, "iterations": iterations, "cores": cores, "layouts": rows,
            "best": {"runs": best["runs"], "threads": best["threads"]}}
