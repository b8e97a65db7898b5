"""Per-skill goals: what a skill's goal is, how it is drawn, its error, its observation and its gains.

:class:`~tsigl.tasks.base.Task` is one mechanism for every skill; what differs between skills is held
here, one class per skill, chosen from ``TaskConfig.skill`` by :func:`goal_of`:

- :class:`HoldGoal` (skill 1, "grasp"): X_d is X_VF at reset; the policy sets no gains.
- :class:`RepositionGoal` (skill 2): X_d = X_VF at reset + U(±goal_pos_range); the actions set P_i.
- :class:`ReorientGoal` (skill 3): R_d = Rot(a, θ) R_obj at reset, θ ~ U(0, goal_rot_max); the actions set
  O_n,i and O_t,i.

A goal object holds no state and no settings: it reads them from the task it is given (the goal arrays
x_d, R_d, goal_size and the anchors, and ``task.config``). The task looks its goal up from its config rather
than storing it, so that its attributes, which the snapshot of a run's env state (tsigl.rl.snapshot) walks
and checks on resume, stay those of the checkpoints saved before this module existed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from tsigl.control.cbf import split_reorient_gains
from tsigl.rotations import axis_angle_to_mat
from tsigl.tasks.success import rotation_angle

if TYPE_CHECKING:
    from tsigl.tasks.base import Task
    from tsigl.tasks.episode import HandEpisodes
    from tsigl.tasks.config import TaskConfig


class PositionGoal:
    """A goal position X_d for the grasp's VF, drawn around X_VF at reset within ``_range`` (m)."""

    #: the controller's VF target may ramp towards X_d (TaskConfig.controller.goal_ramp_speed)
    ramps = False
    #: observation scale of the error: 1 cm
    err_scale = 1.0 / 0.01

    def _range(self, config: TaskConfig) -> np.ndarray:
        raise NotImplementedError

    def _offset(self, config: TaskConfig) -> np.ndarray | float:
        return 0.0

    def sample(self, task: HandEpisodes, idx: np.ndarray) -> None:
        """Draw new goals for envs ``idx`` (x_d, R_d, goal_size of the task)."""
        m = len(idx)
        # drawn for every skill, also where the range is zero, so that the goal stream is the same
        u = task.rng.uniform(-1, 1, (m, 3))
        task.x_d[idx] = task.anchor_pos[idx] + self._offset(task.config) + u * self._range(task.config)
        task.goal_size[idx] = self._size(u)

    def _size(self, u: np.ndarray) -> np.ndarray | float:
        raise NotImplementedError

    def rotation(self, task: Task) -> np.ndarray | None:
        """R_d for FTODG's orientation terms, or None where the goal has no orientation."""
        return None

    def errors(self, task: Task, state, terms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(error vector (N, 3) for obs, per-component |e_k| (N, K), scalar distance (N,)) of the goal."""
        e = terms.e_pos
        return e, np.abs(e), np.linalg.norm(e, axis=1)

    def error_weight(self, config: TaskConfig) -> float:
        """λ of the reward's error term, per m of |e_k|."""
        return config.reward.rew_pos_error

    def obs_terms(self, task: Task, readout) -> list[np.ndarray]:
        """The goal's part of the observation: X_d relative to the grasp centre, in 5 cm."""
        return [(task.x_d - task.grasp_centre) / 0.05]

    def set_gains(self, controller, K: np.ndarray) -> None:
        """Hand the gains K (N, F, G) to the controller's parameters that this skill's actions set."""


class HoldGoal(PositionGoal):
    """Skill 1: hold still at X_VF of the reset; no RL gains."""

    def _range(self, config: TaskConfig) -> np.ndarray:
        return np.zeros(3)

    def _size(self, u: np.ndarray) -> float:
        return 0.0


class RepositionGoal(PositionGoal):
    """Skill 2: X_d = X_VF at reset + goal_pos_offset + U(±goal_pos_range); the actions set the position gains P_i."""

    ramps = True

    def _range(self, config: TaskConfig) -> np.ndarray:
        return np.array(config.goals.goal_pos_range)

    def _offset(self, config: TaskConfig) -> np.ndarray:
        return np.array(config.goals.goal_pos_offset)

    def _size(self, u: np.ndarray) -> np.ndarray:
        return np.abs(u).max(1)

    def set_gains(self, controller, K: np.ndarray) -> None:
        controller.P = K


class ReorientGoal:
    """Skill 3: R_d = Rot(a, θ) R_obj at reset, a uniform axis (weighted by goal_rot_axis_weights), θ ~ U(0,
    goal_rot_max); X_d stays at
    X_VF of the reset. The actions set the orientation gains O_n,i and O_t,i."""

    ramps = False
    #: observation scale of the error: 0.5 rad
    err_scale = 1.0 / 0.5

    def sample(self, task: HandEpisodes, idx: np.ndarray) -> None:
        m = len(idx)
        axis = task.rng.normal(size=(m, 3)) * np.array(task.config.goals.goal_rot_axis_weights)
        axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-300)
        frac = task.rng.uniform(0.0, 1.0, m)
        task.R_d[idx] = axis_angle_to_mat(axis, frac * task.config.goals.goal_rot_max) @ task.anchor_rot[idx]
        task.x_d[idx] = task.anchor_pos[idx]
        task.goal_size[idx] = frac

    def rotation(self, task: Task) -> np.ndarray:
        return task.R_d

    def errors(self, task: Task, state, terms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        angle = rotation_angle(task.R_d, state.obj_rot)
        # ω = 2 sin(θ) ω̂ -> per-component angles for the n / t reward terms
        comp = 2 * np.arcsin(np.clip(np.stack([terms.e_n, terms.e_t], 1) / 2, 0, 1))
        return terms.omega, comp, angle

    def error_weight(self, config: TaskConfig) -> float:
        """λ of the reward's error term, per rad."""
        return config.reward.rew_rot_error

    def obs_terms(self, task: Task, readout) -> list[np.ndarray]:
        """The goal's and the object's orientation, each as the first two columns of its matrix."""
        return [task.R_d[:, :, :2].reshape(task.n, 6), readout.obj_rot[:, :, :2].reshape(task.n, 6)]

    def set_gains(self, controller, K: np.ndarray) -> None:
        controller.O_n, controller.O_t = split_reorient_gains(K)


Goal = HoldGoal | RepositionGoal | ReorientGoal

#: the goal of each skill (TaskConfig.skill); one shared object each, since goals hold no state
GOALS: dict[str, Goal] = {"grasp": HoldGoal(), "reposition": RepositionGoal(), "reorient": ReorientGoal()}


def goal_of(config: TaskConfig) -> Goal:
    """The goal of ``config.skill`` (TaskConfig has validated the name)."""
    return GOALS[config.skill]


__all__ = ["GOALS", "Goal", "HoldGoal", "PositionGoal", "ReorientGoal", "RepositionGoal", "goal_of"]
