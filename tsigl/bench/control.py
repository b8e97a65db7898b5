"""``tsigl bench control``: physics with FTODG computed at every physics step, against ``mujoco.rollout``.

Both run from the same held-grasp states. The controller is one batched numpy pass over all envs
per physics step (tip positions and Jacobians come from the simulator's gathered kinematics), so
its cost does not grow with a Python loop over envs.
"""

from __future__ import annotations

import os
import time

import numpy as np

from tsigl.bench.physics import measure_rollout, physics_scene, record_torques
from tsigl.control.ftodg import FTODGConfig
from tsigl.tasks.controller import ControllerConfig, FTODGController


def run(n_envs: int = 96, nstep: int = 200, threads: int | None = None, repeats: int = 5) -> dict:
    if n_envs < 1 or nstep < 1 or repeats < 1:
        raise ValueError("envs, steps and repeats must be positive")
    threads = threads or os.cpu_count() or 1
    sim, scene = physics_scene(n_envs, threads)
    qpos0, qvel0 = sim.get_state()
    state0 = sim.full_state()
    ctrl = FTODGController(sim, ControllerConfig(ftodg=FTODGConfig(fingers=("th", "ff", "mf"), f_d=400.0)))
    idx = np.arange(n_envs)
    recorded = record_torques(sim, ctrl, nstep)

    def timed() -> float:
        sim.set_state(idx, qpos0, qvel0)
        sim.control_fn = ctrl
        t0 = time.perf_counter()
        sim.step(nstep)
        dt = time.perf_counter() - t0
        sim.control_fn = None
        return dt

    timed()
    # interleaved, best of each: load from other processes then hits both alike
    rollout_sps, best = 0.0, float("inf")
    for _ in range(repeats):
        rollout_sps = max(rollout_sps, measure_rollout(sim, state0, nstep, threads, 1, control=recorded))
        best = min(best, timed())
    # the controller alone, to say what limits the ratio
    t0 = time.perf_counter()
    for _ in range(50):
        ctrl(sim)
    ctrl_us = (time.perf_counter() - t0) / 50 * 1e6
    sim.close()
    control_sps = n_envs * nstep / best
    return {
        "envs": n_envs,
        "threads": threads,
        "nstep": nstep,
        "scene": scene,
        "rollout_sps": round(rollout_sps, 1),
        "control_sps": round(control_sps, 1),
        "ratio": round(control_sps / rollout_sps, 3),
        "controller_us_per_physics_step": round(ctrl_us, 1),
        # fraction of one physics step of all envs spent in the (serial) batched controller
        "controller_share_of_step": round(ctrl_us * 1e-6 / (best / nstep), 3),
        "target_ratio": 0.6,
    }
