"""How much motion a task's goals ask for: :func:`goal_statistics`, sampled from the task's own goal sampler.

Why: a goal already within the success tolerance δ of where the object is when it is drawn is met before
the hand moves, so a goal range close to δ measures holding rather than moving (issue 39). These figures
say how far the goals lie from each other and from the reset pose, for any settings of a task, without
physics.

The draws go through the skill's goal object (:mod:`tsigl.tasks.goals`, the code an episode calls) on a
stand-in for the task that holds only what the sampler reads: the goal arrays, the anchors (the pose at
reset) and the random stream. Both skills draw every goal of an episode around the anchor of its reset,
so a distance between two goals does not depend on the anchor; it is the origin (reposition) and the
identity (reorient) here. An episode is ``goals_per_episode`` draws (default the task's
``max_successes``: an episode that reaches the cap):

- ``median_step``: median distance between consecutive goals of an episode, m (reposition, ‖ΔX_d‖) or rad
  (reorient, the angle between consecutive R_d), and ``step_quartiles``, its quartiles;
- ``inside_delta_of_reset``: share of goals within δ of the reset pose;
- ``inside_delta_of_previous``: share of an episode's later goals within δ of the goal before, where the
  object is, to within δ, when a success draws the next goal;
- ``inside_delta_at_draw``: both together, as episodes draw them: the first goal of an episode against
  the reset pose, every later one against the goal before.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np

from tsigl.tasks.config import TaskConfig
from tsigl.tasks.goals import goal_of
from tsigl.tasks.success import rotation_angle

#: goals sampled by default: the shares then have a standard error below 0.002
DEFAULT_DRAWS = 100_000


def _goal_draws(config: TaskConfig, episodes: int, per_episode: int, seed: int) -> np.ndarray:
    """Goals of ``episodes`` episodes, ``per_episode`` each, from the skill's sampler: positions
    (per_episode, episodes, 3) or rotations (per_episode, episodes, 3, 3)."""
    goal = goal_of(config)
    stub = SimpleNamespace(config=config, rng=np.random.default_rng(seed), n=episodes,
                           x_d=np.zeros((episodes, 3)), R_d=np.tile(np.eye(3), (episodes, 1, 1)),
                           anchor_pos=np.zeros((episodes, 3)), anchor_rot=np.tile(np.eye(3), (episodes, 1, 1)),
                           goal_size=np.zeros(episodes))
    idx = np.arange(episodes)
    out = []
    for _ in range(per_episode):  # one goal of every episode per call, as a success in every env would
        goal.sample(stub, idx)
        out.append((stub.R_d if config.skill == "reorient" else stub.x_d).copy())
    return np.stack(out)


def _distance(config: TaskConfig, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The task's error measure between goals (or a goal and the reset pose): m or rad."""
    if config.skill == "reorient":
        return rotation_angle(a.reshape(-1, 3, 3), b.reshape(-1, 3, 3)).reshape(a.shape[:-2])
    return np.linalg.norm(a - b, axis=-1)


def goal_statistics(config: TaskConfig, draws: int = DEFAULT_DRAWS, seed: int = 0,
                    goals_per_episode: int | None = None) -> dict[str, Any]:
    """The goal distribution's statistics for ``config`` (see the module docstring), from ``draws`` goals
    (rounded up to whole episodes) drawn with ``seed``. Units: m for reposition and grasp, rad for reorient.
    With one goal per episode there are no consecutive goals: the step figures are None."""
    if not isinstance(config, TaskConfig):
        raise TypeError(f"config must be a TaskConfig, got {type(config).__name__}")
    if not isinstance(draws, int) or draws < 2:
        raise ValueError(f"draws must be an integer >= 2, got {draws!r}")
    per = config.goals.max_successes if goals_per_episode is None else goals_per_episode
    if not isinstance(per, int) or per < 1:
        raise ValueError(f"goals_per_episode must be a positive integer, got {per!r}")
    episodes = -(-draws // per)
    goals = _goal_draws(config, episodes, per, seed)
    reset = np.eye(3) if config.skill == "reorient" else np.zeros(3)
    from_reset = _distance(config, goals, np.broadcast_to(reset, goals.shape))  # (per, episodes)
    steps = _distance(config, goals[1:], goals[:-1]) if per > 1 else np.zeros((0, episodes))
    d = config.goals.delta
    at_draw = np.concatenate([from_reset[0], steps.ravel()])
    out: dict[str, Any] = {
        "skill": config.skill,
        "unit": "rad" if config.skill == "reorient" else "m",
        "delta": d,
        "median_step": float(np.median(steps)) if steps.size else None,
        "step_quartiles": [float(q) for q in np.quantile(steps, (0.25, 0.5, 0.75))] if steps.size else None,
        "median_step_over_delta": float(np.median(steps) / d) if steps.size else None,
        "median_from_reset": float(np.median(from_reset)),
        "inside_delta_at_draw": float((at_draw <= d).mean()),
        "inside_delta_of_reset": float((from_reset <= d).mean()),
        "inside_delta_of_previous": float((steps <= d).mean()) if steps.size else None,
        "goals_per_episode": per,
        "draws": int(goals.shape[0] * goals.shape[1]),
        "seed": seed,
    }
    if config.skill == "reorient":
        out["goal_rot_max"] = config.goals.goal_rot_max
    elif config.skill == "reposition":  # skill 1's goal is the reset pose, whatever the range says
        out["goal_pos_range"] = list(config.goals.goal_pos_range)
        out["goal_pos_offset"] = list(config.goals.goal_pos_offset)
    return out


__all__ = ["DEFAULT_DRAWS", "goal_statistics"]
