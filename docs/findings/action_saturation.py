"""Policy diagnostic: how far a trained gain policy's mean actions lie outside the action range [-1, 1].

The task clips every action to [-1, 1] before it sets the gains, so where the policy's mean is well
outside the range its Gaussian noise is clipped away and changes nothing; PPO then has little reason to
shrink the noise. Runs a checkpoint's deterministic policy on the run's task (training objects, 32 envs,
200 control steps, seeded) and prints, per action, the learnt std, the mean and spread of the policy's
mean output, and the fraction of steps where it is outside [-1, 1], above 1 (the gain at K_max) and
below -1 (the gain at 0). ``--objects`` runs it on other objects
(names, "train", "eval"), to compare what a policy does where it generalizes and where it does not.

A Beta policy's mean lies inside [-1, 1] by construction, so for it "saturated" means within ``--edge``
(default 0.1) of a bound: the columns then count the steps with mu > 1 - edge (the gain within 5 % of the
range from K_max) and mu < -1 + edge (within 5 % of 0), and the learnt std is the Beta's, averaged over
the steps. The run's task settings (``--set k_max=8000``, ``obs_contacts``, ...) are those it trained with.

    MUJOCO_GL=egl .venv/bin/python docs/findings/action_saturation.py RUN_DIR [--checkpoint PATH] [--steps 200] \
        [--objects train] [--edge 0.1]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from tsigl.objects import resolve_objects
from tsigl.rl.train import latest_checkpoint, load_policy, ppo_from_dict, trained_task_settings
from tsigl.rl.vecenv import TsiglVecEnv
from tsigl.tasks.registry import make_task, task_config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="run folder (config.json + model_*.pt)")
    ap.add_argument("--checkpoint", default=None, help="default: the newest in RUN")
    ap.add_argument("--steps", type=int, default=200, help="control steps (default 200)")
    ap.add_argument("--objects", default="train", help="objects: names, 'train' or 'eval' (default train)")
    ap.add_argument("--edge", type=float, default=0.1,
                    help="Beta policies: how near a bound (in action units) counts as saturated (default 0.1)")
    args = ap.parse_args()
    if not 0.0 < args.edge < 1.0:
        ap.error(f"--edge must lie in (0, 1), got {args.edge}")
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
    settings = trained_task_settings(c, c["task"], c["method"])
    env = TsiglVecEnv(make_task(c["task"], config=task_config(c["task"], method=c["method"], n_envs=32, seed=5,
                                                         objects=objects, **settings)))
    pol = load_policy(run, env, checkpoint=ck)
    obs = env.get_observations()
    means, stds = [], []
    for _ in range(args.steps):
        with torch.inference_mode():
            a = pol(obs)
            if dist != "gaussian":
                stds.append(_beta_std(pol, obs))
        means.append(a.numpy().copy())
        obs, _, _, _ = env.step(a)
    m = np.concatenate(means)
    if dist == "gaussian":
        std, hi, lo, what = pol.distribution.std_param.detach().numpy(), 1.0, -1.0, "1"
    else:
        std, hi, lo = np.concatenate(stds).mean(axis=0), 1.0 - args.edge, -1.0 + args.edge
        what = f"{hi:g}"
    print(f"{ck}: {m.shape[0]} env-steps on {c['task']}, objects {', '.join(objects)}, {dist} policy"
          + (f", task settings {settings}" if settings else ""))
    print(f"action  learnt std  mean of mu  spread of mu  |mu| > {what}  mu > {what}  mu < -{what}")
    for i in range(m.shape[1]):
        print(f"{i:6d}  {std[i]:10.3f}  {m[:, i].mean():10.2f}  {m[:, i].std():12.2f}  "
              f"{((m[:, i] > hi) | (m[:, i] < lo)).mean():8.2f}  {(m[:, i] > hi).mean():6.2f}  "
              f"{(m[:, i] < lo).mean():7.2f}")
    print(f"all     {std.mean():10.3f}  {m.mean():10.2f}  {m.std():12.2f}  {((m > hi) | (m < lo)).mean():8.2f}  "
          f"{(m > hi).mean():6.2f}  {(m < lo).mean():7.2f}")
    env.close()


def _beta_std(pol, obs) -> np.ndarray:
    """Per-env std of a Beta policy's action distribution at ``obs``, in action units."""
    pol.distribution.update(pol.mlp(pol.get_latent(obs)))  # what forward(stochastic_output=True) samples from
    return pol.distribution.std.numpy().copy()


if __name__ == "__main__":
    main()
