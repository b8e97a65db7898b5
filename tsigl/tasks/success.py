"""Goal bookkeeping of a task (pure logic, no physics): the rotation error and :class:`SuccessTracker`."""

from __future__ import annotations

import numpy as np


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle (N,) rad of the rotation between (N, 3, 3) matrices ``R_a`` and ``R_b``."""
    tr = np.einsum("nij,nij->n", R_a, R_b)
    return np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))



class SuccessTracker:
    """Per-env goal bookkeeping (pure logic, no physics).

    ``update(within)`` with a (N,) bool "error within δ this step" returns ``(success, timeout)``:
    success when the error has been within δ for ``hold_steps`` consecutive steps (the hold counter
    and the goal timer then restart); timeout when a goal's timer reaches ``goal_steps`` without one.
    ``successes`` counts consecutive successes of the current episode.
    """

    def __init__(self, n_envs: int, hold_steps: int, goal_steps: int):
        if hold_steps < 1 or goal_steps < 1:
            raise ValueError(f"hold_steps and goal_steps must be >= 1, got {hold_steps}, {goal_steps}")
        self.hold_steps, self.goal_steps = hold_steps, goal_steps
        self.held = np.zeros(n_envs, dtype=int)
        self.goal_timer = np.zeros(n_envs, dtype=int)
        self.successes = np.zeros(n_envs, dtype=int)

    def reset(self, idx: np.ndarray) -> None:
        self.held[idx] = 0
        self.goal_timer[idx] = 0
        self.successes[idx] = 0

    def update(self, within: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        within = np.asarray(within, dtype=bool)
        self.held = np.where(within, self.held + 1, 0)
        self.goal_timer += 1
        success = self.held >= self.hold_steps
        self.successes += success
        self.held[success] = 0
        self.goal_timer[success] = 0
        timeout = ~success & (self.goal_timer >= self.goal_steps)
        return success, timeout

