"""The episodes every hand task runs, whatever its action space: :class:`HandEpisodes` and :class:`StepResult`.

A batch of N grasped objects in one :class:`~tsigl.sim.batch.BatchSim`, with goals, success/drop/time-out
logic and autoreset. Both action spaces build on it: :class:`~tsigl.tasks.base.Task` (the policy's actions
are FTODG gains, CBF-filtered) and :class:`~tsigl.tasks.e2e.E2ETask` (joint-position targets for a joint
PD). :class:`HandEpisodes` itself has no controller and no filter; it holds what the two share:

- the grasp pool: every env gets a fixed (object, cached grasp), objects evenly spread, and each reset puts
  it back into that grasp with its physics redrawn (:class:`~tsigl.sim.batch.RandomizationConfig`). The
  pool is resolved before the task is built and handed to it (``grasps``, one
  :class:`~tsigl.tasks.grasps.GraspSet` per object): which grasps a config starts from, screened or not, is
  :func:`tsigl.tasks.grasp_screen.grasp_pool`'s, and the screen itself builds and runs a task, so a task
  that looked its grasps up would import the module that imports it back;
- the observation and action :class:`~tsigl.sim.noise.DelayLine` (latency and noise), and their random
  streams, reseeded together by :meth:`HandEpisodes.seed`;
- the goals (:mod:`tsigl.tasks.goals`, one per skill, drawn around the pose at reset), the
  :class:`~tsigl.tasks.success.SuccessTracker`, the drop criterion, the time-outs and autoreset.

Episode logic (the paper's, with the per-goal timer of Isaac Lab's in-hand env): a goal counts as reached
when the error stays within δ for ``hold_time`` (:class:`SuccessTracker`), then a new goal is drawn and the
per-goal timer ``goal_time`` restarts. An episode ends at ``max_successes`` consecutive successes
(terminated), at a drop (terminated) or when a goal's timer runs out (truncated, a time-out: PPO
bootstraps it). Drop: the object is out of reach of a finger, i.e. some fingertip is farther than the
object's largest half extent plus ``drop_margin`` (2 cm) from the object's centre.

With :attr:`TaskConfig.goals.stagger_starts` each env's first episode is cut (truncated, ``info["cut"]``) after a
random number of successes, so that the envs' episodes do not end in step.

A subclass adds its action path (see :class:`HandEpisodes`). The attributes stay flat on the task object,
and the two subclasses keep the names they had when E2ETask still derived from Task: the snapshot of a
run's env state (:mod:`tsigl.rl.snapshot`) walks them, and checkpoints saved before must still fit
(an attribute added since is named in ``SNAPSHOT_ADDED``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tsigl.hand.model import set_step_settings
from tsigl.sim.batch import BatchSim, RandomizationConfig, SimConfig
from tsigl.sim.noise import DelayLine
from tsigl.tasks.config import TaskConfig
from tsigl.tasks.goals import Goal, goal_of
from tsigl.tasks.grasps import GraspSet
from tsigl.tasks.success import SuccessTracker


@dataclass
class StepResult:
    """What a task's ``step`` returns: obs (N, D) float32, reward (N,), terminated/truncated (N,) bool,
    and info (per-step metrics: ``reward/<name>`` (N,), ``successes_at_reset``, drop and CBF counts)."""

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)


class HandEpisodes:
    """Batched episodes of a grasped object. ``reset()`` -> obs (N, D); ``step(actions (N, d))`` -> :class:`StepResult`.

    With ``autoreset`` (the default, for RL), envs that finish are reset inside ``step`` and the returned
    obs is that of the new episode; ``info["final_successes"]`` holds the finished episodes' counts.

    ``grasps`` is the grasp pool: each of ``config.object_names`` mapped to the grasps its envs start from
    (:func:`tsigl.tasks.grasp_screen.grasp_pool` resolves it for a config; :func:`tsigl.tasks.registry.make_task`
    does so before building the task). It is read while the task is built and not kept.

    A subclass supplies the action path: :meth:`_build_action_path` (its controller hook on
    ``sim.control_fn`` and its state), :meth:`_goal_anchor`, :meth:`_reset_action_path`, :meth:`_raw_obs`
    and ``step``, which runs :meth:`_delayed_actions`, the physics, :meth:`_track` and :meth:`_finish_step`.
    """

    #: state newer than some saved snapshots: a restore from those keeps it as built (no stagger: every
    #: episode's cap is max_successes, what those runs had)
    SNAPSHOT_ADDED: frozenset[str] = frozenset({"episode_cap", "_cut"})

    def __init__(self, config: TaskConfig, autoreset: bool = True, *, grasps: Mapping[str, GraspSet] | None = None):
        if not isinstance(config, TaskConfig):
            raise TypeError(f"config must be a TaskConfig, got {type(config).__name__}")
        check_grasp_pool(grasps, config)
        self.config = cfg = config
        self.autoreset = autoreset
        self.n = cfg.n_envs
        self.fingers = cfg.fingers
        self.F = len(cfg.fingers)
        self._build_sim(grasps)
        self.tracker = SuccessTracker(self.n, cfg.hold_steps, cfg.goal_steps)
        self.num_actions = cfg.num_actions
        self.x_d = np.zeros((self.n, 3))
        self.R_d = np.tile(np.eye(3), (self.n, 1, 1))
        self.anchor_pos = np.zeros((self.n, 3))
        self.anchor_rot = np.tile(np.eye(3), (self.n, 1, 1))
        #: size of each env's current goal as a fraction of the task's goal range, in [0, 1]: angle /
        #: goal_rot_max (reorient) or max_k |offset_k| / goal_pos_range_k (reposition); 0 for skill 1
        self.goal_size = np.zeros(self.n)
        self._ended_goal_size = self.goal_size.copy()
        self._cut = np.zeros(self.n, dtype=bool)  # envs whose (first) episode was cut this step
        self.episode_length = np.zeros(self.n, dtype=int)
        self.drops_total = 0
        self._build_action_path()
        self.obs_dim = self._raw_obs().shape[1]
        self.seed(cfg.seed)

    @property
    def grasp_centre(self) -> np.ndarray:
        """The hand's grasp centre (world, m), the origin of the positions in the observation; from the config,
        not stored, for the reason :attr:`goal` gives."""
        return np.array(self.config.hand_description.grasp_centre)

    @property
    def goal(self) -> Goal:
        """What differs between the skills: the goal's sampling, error, observation terms and gains.

        Looked up from the (frozen) config, not stored: the snapshot of a run's env state walks the task's
        attributes, and a new one would no longer fit the checkpoints saved before."""
        return goal_of(self.config)

    # ---- construction --------------------------------------------------------------------------
    def _build_sim(self, grasps: Mapping[str, GraspSet]) -> None:
        cfg = self.config
        pool = []  # (object name, grasp qpos, model, half extent max, spring rest posture)
        for name in cfg.object_names:  # the config's order (a name listed twice counts twice), as it always was
            gs = grasps[name]
            for k, model in enumerate(gs.models()):
                pool.append((name, gs.qpos[k], model, float(np.max(gs.objects[k].half_extents)), gs.spring_ref[k]))
        # every env gets a fixed (object, grasp) from the pool, objects evenly spread
        order = np.random.default_rng(cfg.seed).permutation(len(pool))
        by_obj: dict[str, list[int]] = {}
        for j in order:
            by_obj.setdefault(pool[j][0], []).append(int(j))
        names = list(cfg.object_names)
        assign = [by_obj[names[i % len(names)]][(i // len(names)) % len(by_obj[names[i % len(names)]])]
                  for i in range(self.n)]
        self.env_object = np.array([pool[j][0] for j in assign])
        self.grasp_qpos = np.stack([pool[j][1] for j in assign])
        self.obj_reach = np.array([pool[j][3] for j in assign]) + cfg.physics.drop_margin
        models = []
        for j in assign:
            m = pool[j][2]
            set_step_settings(m, cfg.physics.physics_dt, cfg.physics.noslip_iterations)
            models.append(m)
        rand = RandomizationConfig(enabled=cfg.physics.randomize)
        self.sim = BatchSim(models, SimConfig(n_envs=self.n, threads=cfg.threads, seed=cfg.seed,
                                              joint_stiffness=cfg.controller.joint_stiffness, randomization=rand),
                            hand=cfg.hand)
        self.grasp_hand_q = np.stack([pool[j][4] for j in assign])

    def _build_action_path(self) -> None:
        """Set ``sim.control_fn`` and the action path's own state (called before the first observation)."""
        raise NotImplementedError

    def seed(self, seed: int) -> None:
        """Reseed every random stream (goals, physics, noise, latency)."""
        cfg = self.config
        root = np.random.SeedSequence(seed)
        g_goal, g_sim, g_obs, g_act, g_lat = (np.random.default_rng(s) for s in root.spawn(5))
        # successes that end each env's current episode; a sixth stream, so the five above stay as they were
        self.episode_cap = np.full(self.n, cfg.goals.max_successes)
        if cfg.goals.stagger_starts:
            self.episode_cap[:] = np.random.default_rng(root.spawn(1)[0]).integers(1, cfg.goals.max_successes + 1, self.n)
        self.rng = g_goal
        self.sim.rng = g_sim
        self._lat_rng = g_lat
        self.obs_line = DelayLine(self.n, self.obs_dim, cfg.noise.obs_latency_max, cfg.noise.obs_noise_std, g_obs)
        self.act_line = DelayLine(self.n, self.num_actions, cfg.noise.action_latency_max, cfg.noise.action_noise_std, g_act)

    # ---- goals ---------------------------------------------------------------------------------
    def _sample_goals(self, idx: np.ndarray) -> None:
        self.goal.sample(self, idx)

    def _goal_anchor(self) -> tuple[np.ndarray, np.ndarray]:
        """The pose (positions (N, 3), rotations (N, 3, 3)) of the current state that goals are drawn around."""
        raise NotImplementedError

    # ---- reset ---------------------------------------------------------------------------------
    def reset(self, idx: np.ndarray | None = None, seed: int | None = None) -> np.ndarray:
        """Reset envs ``idx`` (all by default; ``seed`` reseeds first) and return the obs of all envs."""
        if seed is not None:
            self.seed(seed)
        idx = np.arange(self.n) if idx is None else np.atleast_1d(np.asarray(idx, dtype=int))
        if idx.size:
            self._reset_envs(idx)
        raw = self._raw_obs()
        if idx.size:
            self.obs_line.reset(idx, raw[idx])
        self._obs = self.obs_line.push(raw) if idx.size == self.n else self._obs
        if idx.size != self.n:
            self._obs = self._obs.copy()
            self._obs[idx] = raw[idx]
        return self._obs.astype(np.float32)

    def _reset_envs(self, idx: np.ndarray) -> None:
        """New episodes in envs ``idx``: the grasp with redrawn physics, goals around its pose, the timers,
        the action path's state, and new latencies."""
        cfg = self.config
        self.sim.set_state(idx, self.grasp_qpos[idx], randomize=True)
        self.sim.set_spring_reference(idx, self.grasp_hand_q[idx])
        pos, rot = self._goal_anchor()
        self.anchor_pos[idx] = pos[idx]
        self.anchor_rot[idx] = rot[idx]
        self._sample_goals(idx)
        self.tracker.reset(idx)
        self.episode_length[idx] = 0
        # a delayed first action is the action path's resting one, so the latency line holds no stale action
        self.act_line.reset(idx, self._reset_action_path(idx))
        self.obs_line.latency[idx] = self._lat_rng.integers(0, cfg.noise.obs_latency_max + 1, len(idx))
        self.act_line.latency[idx] = self._lat_rng.integers(0, cfg.noise.action_latency_max + 1, len(idx))

    def _reset_action_path(self, idx: np.ndarray) -> np.ndarray:
        """Reset the action path's state of envs ``idx`` (after the goals); return their resting actions."""
        raise NotImplementedError

    # ---- observation ---------------------------------------------------------------------------
    def _raw_obs(self) -> np.ndarray:
        """The observation (N, D) before latency and noise."""
        raise NotImplementedError

    # ---- step ----------------------------------------------------------------------------------
    def _delayed_actions(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Check a step's actions (N, d); return them clipped to [-1, 1] and as the action line delays them."""
        actions = np.asarray(actions, dtype=float)
        if actions.shape != (self.n, self.num_actions):
            raise ValueError(f"actions must have shape {(self.n, self.num_actions)}, got {actions.shape}")
        if not np.isfinite(actions).all():
            raise ValueError("actions contain NaN or inf")
        policy = np.clip(actions, -1, 1)
        return policy, np.clip(self.act_line.push(policy), -1, 1)

    def _track(self, within: np.ndarray, tips: np.ndarray, obj_pos: np.ndarray):
        """Goal bookkeeping of a step: successes (new goals drawn), drops, terminated and truncated (N,)."""
        success, timeout = self.tracker.update(within)
        self._ended_goal_size = self.goal_size.copy()  # before new goals replace the reached ones
        if success.any():
            self._sample_goals(np.flatnonzero(success))
        reach = np.linalg.norm(tips - obj_pos[:, None, :], axis=-1).max(1)
        drop = reach > self.obj_reach
        terminated = drop | (self.tracker.successes >= self.config.goals.max_successes)
        self._cut = ~terminated & ~timeout & (self.tracker.successes >= self.episode_cap)
        return success, drop, terminated, (timeout | self._cut) & ~terminated

    def _finish_step(self, rew: dict[str, np.ndarray], info: dict[str, Any], success: np.ndarray, drop: np.ndarray,
                     terminated: np.ndarray, truncated: np.ndarray) -> StepResult:
        """Shared end of a step: sum the named reward terms, count drops, push the obs, autoreset."""
        reward = sum(rew.values())
        done = terminated | truncated
        self.drops_total += int(drop.sum())
        info.update({f"reward/{k}": v for k, v in rew.items()})
        cut = self._cut
        info.update(
            success=success, drop=drop, timeout=truncated & ~cut, cut=cut, goal_size=self._ended_goal_size,
            successes=self.tracker.successes.copy(),
            final_successes=np.where(done, self.tracker.successes, -1),
        )
        # the obs of this step (before resets), through latency and noise
        raw = self._raw_obs()
        obs = self.obs_line.push(raw)
        if self.autoreset and done.any():
            idx = np.flatnonzero(done)
            self.episode_cap[idx] = self.config.goals.max_successes  # only first episodes are cut
            info["terminal_obs"] = obs.astype(np.float32)
            self._reset_envs(idx)
            raw = self._raw_obs()
            self.obs_line.reset(idx, raw[idx])
            obs = obs.copy()
            obs[idx] = raw[idx]
        self._obs = obs
        return StepResult(obs.astype(np.float32), reward.astype(np.float64), terminated, truncated, info)

    def close(self) -> None:
        self.sim.close()


def check_grasp_pool(grasps: Mapping[str, GraspSet] | None, config: TaskConfig) -> None:
    """Raise a one-line ``ValueError`` unless ``grasps`` maps each of ``config.object_names`` (and nothing
    else) to a non-empty :class:`~tsigl.tasks.grasps.GraspSet` of that object for ``config.fingers``."""
    if not isinstance(config, TaskConfig):
        raise ValueError(f"config must be a TaskConfig, got {type(config).__name__}")
    if not isinstance(grasps, Mapping):
        raise ValueError("a task needs its grasp pool, grasps={object: GraspSet}: build it with "
                         f"tsigl.tasks.registry.make_task, or pass tsigl.tasks.grasp_screen.grasp_pool(config); "
                         f"got {type(grasps).__name__}")
    names = config.object_names
    missing = [n for n in dict.fromkeys(names) if n not in grasps]
    extra = sorted(set(grasps) - set(names))
    if missing or extra:
        raise ValueError(f"grasps must have exactly the task's objects {', '.join(names)}; missing "
                         f"{', '.join(missing) or 'none'}, not the task's {', '.join(map(str, extra)) or 'none'}")
    for name in names:
        gs = grasps[name]
        if not isinstance(gs, GraspSet):
            raise ValueError(f"grasps[{name!r}] must be a GraspSet, got {type(gs).__name__}")
        if gs.object_name != name or tuple(gs.fingers) != tuple(config.fingers) or not len(gs):
            raise ValueError(f"grasps[{name!r}] must hold grasps of {name!r} for fingers {config.fingers}, got "
                             f"{len(gs)} of {gs.object_name!r} for {tuple(gs.fingers)}")


__all__ = ["HandEpisodes", "StepResult", "check_grasp_pool"]
