"""PPO diagnostic: how rsl_rl's adaptive learning rate moves within one update of a trained run.

Collects one rollout (the run's PPO settings, 96 envs) with a checkpoint's policy, then replays the
update's minibatches twice from the same start: once with the adaptive rule (lr x1.5 while a minibatch's
KL < desired/2, /1.5 while > 2 x desired, floor 1e-5) and once at a fixed 1e-5. Prints the learning rate
before each minibatch step and the KL of the whole rollout batch to the rollout policy after 1, 5, 10
and 20 steps. The metrics' ``learning_rate`` is the value after the last minibatch only.

    MUJOCO_GL=egl .venv/bin/python docs/findings/ppo_kl_probe.py RUN_DIR [--checkpoint PATH]
"""

from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import torch

from tsigl.rl.train import collect_rollout, latest_checkpoint, make_runner, ppo_from_dict
from tsigl.rl.vecenv import TsiglVecEnv
from tsigl.tasks.registry import make_task, task_config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="run folder (config.json + model_*.pt)")
    ap.add_argument("--checkpoint", default=None, help="default: the newest in RUN")
    args = ap.parse_args()
    run = Path(args.run)
    if not (run / "config.json").exists():
        ap.error(f"no trained run at {run} (config.json missing)")
    ck = Path(args.checkpoint) if args.checkpoint else latest_checkpoint(run)
    if ck is None or not ck.exists():
        ap.error(f"no checkpoint {ck or 'model_*.pt in ' + str(run)}")
    torch.manual_seed(0)  # the minibatch order, and with it the printout, is the same on every call
    c = json.loads((run / "config.json").read_text())
    ppo = ppo_from_dict(c["ppo"])
    env = TsiglVecEnv(make_task(c["task"], config=task_config(c["task"], method=c["method"], n_envs=96, seed=77)))
    runner = make_runner(env, ppo)
    runner.load(str(ck))
    alg = runner.alg
    alg.train_mode()
    collect_rollout(alg, env, env.get_observations(), ppo.num_steps_per_env)
    start = [copy.deepcopy(m.state_dict()) for m in (alg.actor, alg.critic, alg.optimizer)]
    batch_obs = alg.storage.observations.flatten(0, 1)
    with torch.no_grad():
        alg.actor(batch_obs, stochastic_output=True)
        p0 = tuple(x.clone() for x in alg.actor.output_distribution_params)
    print(f"{ck}: action std {float(alg.actor.output_std.mean()):.3f}, batch {batch_obs.batch_size[0]}")
    for adaptive in (True, False):
        for m, s in zip((alg.actor, alg.critic, alg.optimizer), start):
            m.load_state_dict(s)
        lr, lrs, kls = 1e-5, [], []
        for b in alg.storage.mini_batch_generator(ppo.num_mini_batches, ppo.num_learning_epochs):
            alg.actor(b.observations, stochastic_output=True)
            logp = alg.actor.get_output_log_prob(b.actions)
            if adaptive:
                with torch.no_grad():
                    kl = float(alg.actor.get_kl_divergence(b.old_distribution_params,
                                                           alg.actor.output_distribution_params).mean())
                if kl > 2 * ppo.desired_kl:
                    lr = max(1e-5, lr / 1.5)
                elif 0 < kl < ppo.desired_kl / 2:
                    lr = min(1e-2, lr * 1.5)
            for g in alg.optimizer.param_groups:
                g["lr"] = lr
            lrs.append(lr)
            ratio = torch.exp(logp - b.old_actions_log_prob.squeeze())
            adv = b.advantages.squeeze()
            surrogate = torch.max(-adv * ratio, -adv * ratio.clamp(1 - ppo.clip_param, 1 + ppo.clip_param)).mean()
            value = (b.returns - alg.critic(b.observations)).pow(2).mean()
            loss = surrogate + ppo.value_loss_coef * value - ppo.entropy_coef * alg.actor.output_entropy.mean()
            alg.optimizer.zero_grad()
            loss.backward()
            for m in (alg.actor, alg.critic):
                torch.nn.utils.clip_grad_norm_(m.parameters(), ppo.max_grad_norm)
            alg.optimizer.step()
            with torch.no_grad():
                alg.actor(batch_obs, stochastic_output=True)
                kls.append(float(alg.actor.get_kl_divergence(p0, alg.actor.output_distribution_params).mean()))
        name = "adaptive" if adaptive else "fixed 1e-5"
        print(f"{name}: lr per minibatch " + " ".join(f"{x:.1e}" for x in lrs))
        print(f"{name}: KL to the rollout policy after 1, 5, 10, 20 steps: "
              + ", ".join(f"{kls[i]:.4f}" for i in (0, 4, 9, len(kls) - 1)))
    env.close()


if __name__ == "__main__":
    main()
