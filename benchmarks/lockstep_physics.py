"""What stepping every env in lockstep costs: one physics step per batch call against long calls.

    python benchmarks/lockstep_physics.py [--steps 200] [--repeats 3] [--threads 1]

Training steps all envs one physics step per ``mujoco.batch`` call, since the FTODG hook runs between
every two steps; ``mujoco.rollout`` and ``Batch.rollout`` step each env through many steps per call. From
the same skill-2 grasps (cube, 3 control steps in) and with the torques the hook commands there, recorded
first so that both hold the same grasps, this times both ways at 4 to 96 envs in one batch, and the same
96 envs once more in one batch that shares a single model and gives each simulation only the fields its
model differs in (``Batch.expand``) instead of a deep copy of the model per env (``set_models``, what
:class:`tsigl.sim.batch.BatchSim` does), checking that both compute the same states bit for bit. Best of
``--repeats`` rounds; on one thread the figures are CPU seconds per env-physics-step, the other core's load
aside.
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np
from mujoco import batch as mjb


def main() -> None:
    from tsigl.bench.physics import record_torques
    from tsigl.tasks.registry import make_task, task_config

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    if min(a.steps, a.repeats, a.threads) < 1:
        raise SystemExit("error: --steps, --repeats and --threads must be positive")
    cfg = task_config("skill2-reposition", method="tsigl", n_envs=96, seed=0, threads=a.threads, objects=("cube",))
    task = make_task("skill2-reposition", config=cfg)
    sim = task.sim
    for _ in range(3):
        task.step(np.zeros((96, task.num_actions)))
    rec = record_torques(sim, sim.control_fn, a.steps)
    rows0 = sim.layout_groups()[0]
    assert len(rows0) == 96, "the cube's envs should share one MjData layout"
    state = sim._groups[0].batch.state.copy()
    ctrl_spec = int(mujoco.mjtState.mjSTATE_CTRL)

    def batch(n: int, shared: bool):
        b = mjb.Batch(sim.models[0], n, nthread=a.threads, persistent=True)
        if shared:
            for f in mjb.MODEL_FIELDS:
                if f.startswith("opt."):
                    continue
                vals = [getattr(m, f) for m in sim.models[:n]]
                if all(np.array_equal(v, vals[0]) for v in vals[1:]):
                    continue
                arr = b.expand(f)
                k = arr.shape[1]  # bvh_aabb expands only the bodies' part, which precedes the meshes'
                if not all(np.array_equal(v[k:], vals[0][k:]) for v in vals):
                    raise SystemExit(f"error: field {f} differs beyond its per-simulation part")
                arr[...] = np.stack([v[:k] for v in vals])
        else:
            b.set_models(sim.models[:n])
        for f in ("site_xpos", "xaxis", "xanchor", "sensordata"):
            b.bind(f)  # the outputs training reads after every step
        return b

    def best(b, n: int, lockstep: bool) -> tuple[float, np.ndarray]:
        ctrl, t_best = b.bind("ctrl"), np.inf
        for _ in range(a.repeats):
            b.state[...] = state[:n]
            b.forward(stage=2)
            t0 = time.perf_counter()
            if lockstep:
                for k in range(a.steps):
                    ctrl[...] = rec[:n, k]
                    b.step(nstep=1, stage=2)
            else:
                b.rollout(a.steps, control=rec[:n], control_spec=ctrl_spec, record=("qpos",))
            t_best = min(t_best, time.perf_counter() - t0)
        return t_best, b.bind("qpos").copy()

    out = []
    for n in (4, 16, 48, 96):
        b = batch(n, shared=False)
        lock, _ = best(b, n, True)
        long, _ = best(b, n, False)
        out.append({"envs": n, "model": "copies", "lockstep_us": round(lock / a.steps / n * 1e6 * a.threads, 1),
                    "long_us": round(long / a.steps / n * 1e6 * a.threads, 1), "lockstep_over_long": round(lock / long, 3)})
    copies, shared = batch(96, False), batch(96, True)
    t_c, q_c = best(copies, 96, True)
    t_s, q_s = best(shared, 96, True)
    res = {"steps": a.steps, "threads": a.threads, "by_envs": out,
           "shared_model": {"lockstep_copies_s": round(t_c, 4), "lockstep_shared_s": round(t_s, 4),
                            "speedup": round(t_c / t_s, 3), "bit_identical": bool(np.array_equal(q_c, q_s))}}
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
