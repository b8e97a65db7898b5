"""rsl_rl ``VecEnv`` adapter around a batched task (:class:`tsigl.tasks.base.Task` or :class:`tsigl.tasks.e2e.E2ETask`).

Observations are a TensorDict ``{"policy": (N, D)}``, used by actor and critic alike (as in Isaac Lab's Shadow Hand config,
``obs_groups = {"actor": ["policy"], "critic": ["policy"]}``). ``dones = terminated | truncated``;
``extras["time_outs"]`` marks the truncations (per-goal time-outs) so PPO bootstraps them.
``extras["log"]`` carries per-step metrics (``/reward/<name>``, ``/successes_at_reset``, drops, CBF);
:attr:`stats` accumulates them between :meth:`pop_stats` calls for the training loop.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from tsigl.tasks.episode import HandEpisodes


class EpisodeStats:
    """Counters over a rollout: success EMA (factor 0.1 at resets, Isaac Lab), drops, per-goal outcomes,
    CBF activity.

    Given ``groups`` (each env's object name), it keeps one EMA per object as well. The overall EMA moves
    at every step where some env resets, so envs that fail early, and reset often, weigh more in it; the
    per-object EMAs show which object holds it down.
    """

    #: bins of the goal size (a fraction of the goal range, Task.goal_size) in :attr:`goal_success_by_size`
    SIZE_BINS: int = 4

    def __init__(self, ema_factor: float = 0.1, groups: np.ndarray | None = None):
        self.ema_factor = ema_factor
        self.success_ema = 0.0
        self.groups = None if groups is None else np.asarray(groups)
        self.group_ema: dict[str, float] = {} if groups is None else {str(g): 0.0 for g in np.unique(groups)}
        self.drops_total = 0
        self.clear()

    def clear(self) -> None:
        self.steps = 0
        self.cbf_changed = 0
        self.eps_positive = 0
        self.drops = 0
        self.goals_reached = 0
        self.goals_timed_out = 0
        self.reached_by_size = np.zeros(self.SIZE_BINS, dtype=int)
        self.ended_by_size = np.zeros(self.SIZE_BINS, dtype=int)
        self.episodes = 0
        self.successes_at_reset: list[float] = []
        self.reward_sums: dict[str, float] = {}

    def update(self, info: dict, done: np.ndarray) -> None:
        n = len(done)
        self.steps += n
        self.cbf_changed += int(np.sum(info["cbf_changed"]))
        self.eps_positive += int(np.sum(info["cbf_eps"] > 1e-9))
        d = int(np.sum(info["drop"]))
        self.drops += d
        self.goals_reached += int(np.sum(info["success"]))
        self.goals_timed_out += int(np.sum(info["timeout"]))
        self.drops_total += d
        if "goal_size" in info:
            k = self.SIZE_BINS
            b = np.minimum((np.asarray(info["goal_size"]) * k).astype(int), k - 1)
            self.reached_by_size += np.bincount(b[info["success"]], minlength=k)
            for ended in (info["success"], info["timeout"], info["drop"]):  # counted as goals_ended counts
                self.ended_by_size += np.bincount(b[ended], minlength=k)
        for k, v in info.items():
            if k.startswith("reward/"):
                self.reward_sums[k] = self.reward_sums.get(k, 0.0) + float(np.sum(v))
        # an episode cut short to stagger the envs (TaskConfig.goals.stagger_starts) is no outcome of the policy
        done = done & ~np.asarray(info.get("cut", False))
        if done.any():
            s = info["final_successes"][done]
            self.episodes += int(done.sum())
            self.successes_at_reset.extend(s.tolist())
            f = self.ema_factor
            self.success_ema = (1 - f) * self.success_ema + f * float(np.mean(s))
            if self.groups is not None:
                for g in np.unique(self.groups[done]):
                    sg = info["final_successes"][done & (self.groups == g)]
                    self.group_ema[str(g)] = (1 - f) * self.group_ema[str(g)] + f * float(np.mean(sg))

    @property
    def goals_ended(self) -> int:
        """Goals that ended since :meth:`clear`: reached, timed out or dropped."""
        return self.goals_reached + self.goals_timed_out + self.drops

    @property
    def goal_success_rate(self) -> float:
        """Goals reached / :attr:`goals_ended`; NaN before any goal ended. The consecutive-success count is
        about q / (1 − q) for a per-goal success rate q, so q near 1 matters."""
        return self.goals_reached / self.goals_ended if self.goals_ended else float("nan")

    @property
    def goal_success_by_size(self) -> list[dict[str, Any]]:
        """Per bin of the goal's size (fraction of the task's goal range): the goals that ended and the
        fraction reached. Shows where in the range a controller stops reaching its goals."""
        k = self.SIZE_BINS
        return [{"size": [i / k, (i + 1) / k], "goals": int(self.ended_by_size[i]),
                 "rate": float(self.reached_by_size[i] / self.ended_by_size[i]) if self.ended_by_size[i] else None}
                for i in range(k)]

    def summary(self) -> dict[str, float]:
        steps = max(self.steps, 1)
        out = {
            "consecutive_successes_ema": self.success_ema,
            "successes_at_reset_mean": float(np.mean(self.successes_at_reset)) if self.successes_at_reset else float("nan"),
            "episodes": self.episodes,
            "drops": self.drops,
            "drops_total": self.drops_total,
            "cbf_changed_fraction": self.cbf_changed / steps,
            "cbf_eps_positive": self.eps_positive,
            "goal_success_rate": self.goal_success_rate,
        }
        out.update({f"consecutive_successes_ema/{g}": v for g, v in self.group_ema.items()})
        out.update({k: v / steps for k, v in self.reward_sums.items()})
        return out


class TsiglVecEnv(VecEnv):
    """rsl_rl view of a task (autoreset on). Actions (N, d) torch; everything on CPU."""

    def __init__(self, task: HandEpisodes, device: str = "cpu"):
        if not task.autoreset:
            raise ValueError("TsiglVecEnv needs a Task with autoreset=True")
        self.task = task
        self.num_envs = task.n
        self.num_actions = task.num_actions
        self.device = device
        cfg = task.config
        self.max_episode_length = cfg.goal_steps * cfg.goals.max_successes
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long)
        self.cfg = cfg.to_dict()
        self.stats = EpisodeStats(groups=getattr(task, "env_object", None))
        self._obs = self._wrap(task.reset())

    def _wrap(self, obs: np.ndarray) -> TensorDict:
        return TensorDict({"policy": torch.as_tensor(obs, dtype=torch.float32, device=self.device)},
                          batch_size=[self.num_envs], device=self.device)

    def get_observations(self) -> TensorDict:
        return self._obs

    def reset(self) -> TensorDict:
        self._obs = self._wrap(self.task.reset())
        self.episode_length_buf.zero_()
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        res = self.task.step(actions.detach().cpu().numpy().astype(np.float64))
        done = res.terminated | res.truncated
        self.stats.update(res.info, done)
        self.episode_length_buf += 1
        self.episode_length_buf[torch.as_tensor(done)] = 0
        self._obs = self._wrap(res.obs)
        log = {f"/{k}": torch.as_tensor(float(np.mean(v))) for k, v in res.info.items() if k.startswith("reward/")}
        log["/cbf_changed_fraction"] = torch.as_tensor(float(np.mean(res.info["cbf_changed"])))
        log["/drops"] = torch.as_tensor(float(np.sum(res.info["drop"])))
        counted = done & ~res.info["cut"]  # a staggered first episode is no outcome of the policy
        if counted.any():
            log["/successes_at_reset"] = torch.as_tensor(res.info["final_successes"][counted], dtype=torch.float32)
        extras = {"time_outs": torch.as_tensor(res.truncated & ~res.terminated, device=self.device), "log": log}
        return (self._obs, torch.as_tensor(res.reward, dtype=torch.float32, device=self.device),
                torch.as_tensor(done, device=self.device).long(), extras)

    def close(self) -> None:
        self.task.close()
