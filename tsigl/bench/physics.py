"""``tsigl bench physics``: the batched simulator against ``mujoco.rollout`` on the same scene and states.

``mujoco.rollout`` steps N copies of a model in C++ threads with no Python in the loop; it is the
physical limit of the machine. The ratio of our simulator's steps/s to it, measured in one run, is the
figure to watch (absolute steps/s drift on a shared machine).
"""

from __future__ import annotations

import os
import time

import mujoco
import numpy as np
from mujoco import rollout

from tsigl.sim.batch import BatchSim, SimConfig


def _best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def measure_rollout(sim: BatchSim, state0: np.ndarray, nstep: int, threads: int, repeats: int,
                    control: np.ndarray | None = None) -> float:
    """Physics steps/s of ``mujoco.rollout`` from ``state0`` with ``control`` (N, nstep, nu), default 0.

    Envs whose models give MjData different layouts (mesh objects) are rolled out as separate calls, one
    per layout, as :class:`BatchSim` steps them; the figure is all envs' steps over the summed time."""
    if control is None:
        control = np.zeros((sim.n, nstep, sim.nu))
    total = 0.0
    for ids in sim.layout_groups():
        models = [sim.models[i] for i in ids]
        datas = [mujoco.MjData(models[0]) for _ in range(threads)]
        s0, ctrl = state0[ids], control[ids]
        out = np.zeros((len(ids), nstep, state0.shape[1]))

        def run(models=models, datas=datas, s0=s0, ctrl=ctrl, out=out):
            rollout.rollout(models, datas, s0, ctrl, nstep=nstep, state=out, persistent_pool=True)

        run()  # warm-up (creates the pool)
        total += _best_of(run, repeats)
    return sim.n * nstep / total


def record_torques(sim: BatchSim, control_fn, nstep: int) -> np.ndarray:
    """The torques (N, nstep, nu), clipped to the motor limits as applied, that ``control_fn`` commands over
    ``nstep`` physics steps of ``sim`` from its current state; the state (and the hook) are put back after.

    Replayed open-loop in ``mujoco.rollout`` from the same state, they make both simulate the same held
    grasps (same contacts, same solver work), not a hand that lets go."""
    recorded = np.zeros((sim.n, nstep, sim.nu))
    saved, hook, k = sim.state_dict(), sim.control_fn, [0]

    def recording(s):
        u = control_fn(s)
        recorded[:, k[0]] = np.clip(u, -s.torque_limit, s.torque_limit)
        k[0] += 1
        return u

    sim.control_fn = recording
    try:
        sim.step(nstep)
    finally:
        sim.control_fn = hook
        sim.load_state_dict(saved)
    return recorded


def measure_batchsim(sim: BatchSim, qpos0: np.ndarray, qvel0: np.ndarray, nstep: int, repeats: int,
                     substeps: int) -> float:
    """Physics steps/s of :class:`BatchSim` with zero torques, ``substeps`` physics steps per call."""
    zeros = np.zeros((sim.n, sim.nu))
    idx = np.arange(sim.n)

    def run():
        for _ in range(nstep // substeps):
            sim.step(substeps, ctrl=zeros)

    def timed():
        sim.set_state(idx, qpos0, qvel0)
        t0 = time.perf_counter()
        run()
        return time.perf_counter() - t0

    timed()
    return sim.n * nstep / min(timed() for _ in range(repeats))


def physics_scene(n_envs: int, threads: int | None, seed: int = 0):
    """A batched simulator at held-grasp states when grasps are available, else the default pose."""
    from tsigl.objects import build_scene

    sim = BatchSim(build_scene("cylinder"), SimConfig(n_envs=n_envs, threads=threads, seed=seed))
    try:
        from tsigl.tasks.grasps import load_or_make_grasps
    except ImportError:
        return sim, "default pose (object free)"
    grasps = load_or_make_grasps("cylinder", ("th", "ff", "mf"))
    q = np.tile(grasps.qpos[0], (n_envs, 1))
    sim.set_state(np.arange(n_envs), q)
    return sim, "cached th/ff/mf grasp of the cylinder"


def run(n_envs: int = 96, nstep: int = 200, threads: int | None = None, repeats: int = 5,
        substeps: int = 25) -> dict:
    """Measure both in one run and return the JSON-ready figures.

    ``substeps`` physics steps are run per call, the tasks' control period (25 x 2 ms = 50 ms, 20 Hz).
    """
    if n_envs < 1 or nstep < 1 or repeats < 1 or substeps < 1:
        raise ValueError("envs, steps, repeats and substeps must be positive")
    threads = threads or os.cpu_count() or 1
    sim, scene = physics_scene(n_envs, threads)
    qpos0, qvel0 = sim.get_state()
    state0 = sim.full_state()
    # interleaved, best of each: load from other processes then hits both alike
    rollout_sps = batch_sps = 0.0
    for _ in range(repeats):
        rollout_sps = max(rollout_sps, measure_rollout(sim, state0, nstep, threads, 1))
        batch_sps = max(batch_sps, measure_batchsim(sim, qpos0, qvel0, nstep, 1, substeps))
    sim.close()
    return {
        "envs": n_envs,
        "threads": threads,
        "nstep": nstep,
        "substeps_per_call": substeps,
        "scene": scene,
        "rollout_sps": round(rollout_sps, 1),
        "batchsim_sps": round(batch_sps, 1),
        "ratio": round(batch_sps / rollout_sps, 3),
        "target_ratio": 0.8,
    }
