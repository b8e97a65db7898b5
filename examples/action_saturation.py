"""Policy diagnostic: how far a trained gain policy's mean actions lie outside the action range [-1, 1].

The task clips every action to [-1, 1] before it sets the gains, so where the policy's mean is well
outside the range its Gaussian noise is clipped away and changes nothing; PPO then has little reason to
shrink the noise. Runs a checkpoint's deterministic policy on the run's task (training objects, 32 envs,
200 control steps, seeded) and prints, per action, the learnt std, the mean and spread of the policy's
mean output, and the fraction of steps where it is outside [-1, 1], above 1 (the gain at K_max) and
below -1 (the gain at 0). ``--objects`` runs it on other objects
(names, "train", "eval"), to compare what a policy does where it generalizes and where it does not.

    MUJOCO_GL=egl .venv/bin/python examples/action_saturation.py RUN_DIR [--checkpoint PATH] [--steps 200] \
        [--objects train]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from tsigl.objects import resolve_objects
from tsigl.rl.train import latest_checkpoint, load_policy, ppo_from_dict
from tsigl.rl.vecenv import TsiglVecEnv
from tsigl.tasks.registry import make_task, task_config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="run folder (config.json + model_*.pt)")
    ap.add_argument("--checkpoint", default=None, help="default: the newest in RUN")
    ap.add_argument("--steps", type=int, default=200, help="control steps (default 200)")
    ap.add_argument("--objects", default="train", help="objects: names, 'train' or 'eval' (default train)")
    args = ap.parse_args()
    try:
        objects = resolve_objects(args.objects)
    except (KeyError, ValueError) as e:
        ap.error(str(e))
    run = Path(args.run)
    if not (run / "config.json").exists():
        ap.error(f"no trained run at {run} (config.json missing)")
    if args.steps < 1:
        ap.error(f"--steps must be >= 1, got {args.steps}")
    ck = Path(args.checkpoint) if args.checkpoint else latest_checkpoint(run)
    if ck is None or not ck.exists():
        ap.error(f"no checkpoint {ck or 'model_*.pt in ' + str(run)}")
    c = json.loads((run / "config.json").read_text())
    dist = ppo_from_dict(c["ppo"]).distribution  # runs older than the field have its default
    if dist != "gaussian":
        ap.error(f"{run} trained a {dist} policy, whose mean lies inside [-1, 1] by "
                 "construction; this diagnostic is for the Gaussian")
    env = TsiglVecEnv(make_task(c["task"], config=task_config(c["task"], method=c["method"], n_envs=32, seed=5,
                                                         objects=objects)))
    pol = load_policy(run, env, checkpoint=ck)
    obs = env.get_observations()
    means = []
    for _ in range(args.steps):
        with torch.inference_mode():
            a = pol(obs)
        means.append(a.numpy().copy())
        obs, _, _, _ = env.step(a)
    m = np.concatenate(means)
    std = pol.distribution.std_param.detach().numpy()
    print(f"{ck}: {m.shape[0]} env-steps on {c['task']}, objects {', '.join(objects)}")
    print("action  learnt std  mean of mu  spread of mu  |mu| > 1  mu > 1  mu < -1")
    for i in range(m.shape[1]):
        print(f"{i:6d}  {std[i]:10.3f}  {m[:, i].mean():10.2f}  {m[:, i].std():12.2f}  "
              f"{(np.abs(m[:, i]) > 1).mean():8.2f}  {(m[:, i] > 1).mean():6.2f}  {(m[:, i] < -1).mean():7.2f}")
    print(f"all     {std.mean():10.3f}  {m.mean():10.2f}  {m.std():12.2f}  {(np.abs(m) > 1).mean():8.2f}  "
          f"{(m > 1).mean():6.2f}  {(m < -1).mean():7.2f}")
    env.close()


if __name__ == "__main__":
    main()
