"""gymnasium views of the tasks: single envs (registered ids) and a batched ``VectorEnv``.

The ids ``tsigl/Skill2Reposition-v0``, ``tsigl/Skill3Reorient-v0``, ``tsigl/Skill3ReorientEasy-v0`` (and the
LEAP hand's ``tsigl/LeapSkill2Reposition-v0``) are registered by ``import tsigl`` (:mod:`tsigl.gym_ids`);
``gymnasium.make(id, **TaskConfig overrides)`` builds the env here. The single env wraps a one-env :class:`Task` without
autoreset; :class:`TsiglVectorEnv` wraps an N-env task with autoreset in SAME_STEP mode (the terminal
observation is in ``info["final_obs"]``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from tsigl.gym_ids import GYM_IDS, register
from tsigl.tasks.registry import make_task

__all__ = ["GYM_IDS", "TsiglEnv", "TsiglVectorEnv", "register"]


def _spaces(task) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    obs = gym.spaces.Box(-np.inf, np.inf, (task.obs_dim,), np.float32)
    act = gym.spaces.Box(-1.0, 1.0, (task.num_actions,), np.float32)
    return obs, act


class TsiglEnv(gym.Env):
    """One environment of a registered task (n_envs = 1, no autoreset)."""

    metadata = {"render_modes": []}

    def __init__(self, task: str = "skill2-reposition", **overrides: Any):
        overrides.setdefault("threads", 1)
        self.task = make_task(task, autoreset=False, n_envs=1, **overrides)
        self.observation_space, self.action_space = _spaces(self.task)
        self._needs_reset = True

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs = self.task.reset(seed=seed)
        self._needs_reset = False
        return obs[0], {}

    def step(self, action):
        if self._needs_reset:
            raise RuntimeError("call reset() before step() (the episode ended)")
        res = self.task.step(np.asarray(action, dtype=np.float64).reshape(1, -1))
        term, trunc = bool(res.terminated[0]), bool(res.truncated[0])
        self._needs_reset = term or trunc
        info = {"successes": int(res.info["successes"][0]), "drop": bool(res.info["drop"][0]),
                "error": float(res.info["error"][0])}
        return res.obs[0], float(res.reward[0]), term, trunc, info

    def close(self) -> None:
        self.task.close()


class TsiglVectorEnv(VectorEnv):
    """N environments of a registered task as a gymnasium VectorEnv (SAME_STEP autoreset)."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, task: str = "skill2-reposition", num_envs: int = 8, **overrides: Any):
        self.task = make_task(task, autoreset=True, n_envs=num_envs, **overrides)
        self.num_envs = num_envs
        self.single_observation_space, self.single_action_space = _spaces(self.task)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, num_envs)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        return self.task.reset(seed=seed), {}

    def step(self, actions):
        res = self.task.step(np.asarray(actions, dtype=np.float64))
        info = {"successes": res.info["successes"], "drop": res.info["drop"]}
        done = res.terminated | res.truncated
        if done.any():
            info["final_obs"] = res.info["terminal_obs"]
            info["_final_obs"] = done
        return res.obs, res.reward, res.terminated, res.truncated, info

    def close_extras(self, **kwargs: Any) -> None:
        self.task.close()
