"""Batched skill tasks: N grasped objects, goals, success/drop/time-out logic, observations and rewards.

One control step (docs/architecture.md has the package's data flow)::

    a ∈ [-1,1]^d ─► action DelayLine (latency + noise) ─► moving average ─► scale to K_RL ∈ [0, K_max]
      ─► CBF filter (tsigl) ─► FTODG gains, held for ``substeps`` physics steps ─► readout ─► obs, reward, done

Every array has the environment as its leading axis; per-env Python runs only in resets.

Episode logic (the paper's, with the per-goal timer of Isaac Lab's in-hand env): a goal counts as reached
when the error stays within δ for ``hold_time``
(:class:`SuccessTracker`), then a new goal is drawn and the per-goal timer ``goal_time`` restarts. An
episode ends at ``max_successes`` consecutive successes (terminated), at a drop (terminated) or when a
goal's timer runs out (truncated, a time-out: PPO bootstraps it).

Drop: the object is out of reach of a finger, i.e. some fingertip is farther than the object's largest
half extent plus ``drop_margin`` (2 cm) from the object's centre.

The parts a task is made of have their own modules, whose names this one re-exports:
:mod:`tsigl.tasks.methods` (:data:`METHODS` and the method helpers), :mod:`tsigl.tasks.config`
(:class:`TaskConfig`) and :mod:`tsigl.tasks.success` (:class:`SuccessTracker`, :func:`rotation_angle`).
What differs between the skills (the goal's sampling, error, observation terms and the gains the actions
set) is one goal object per skill in :mod:`tsigl.tasks.goals`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tsigl.control.cbf import CBFFilter, grasp_force_rows
from tsigl.control.cbf_contact import ContactCBFFilter
from tsigl.control.ftodg import ftodg_terms
from tsigl.hand.model import set_step_settings
from tsigl.objects import EVALUATION_OBJECTS, TRAINING_OBJECTS
from tsigl.sim.batch import BatchSim, RandomizationConfig, SimConfig
from tsigl.sim.noise import DelayLine
from tsigl.tasks.config import TaskConfig
from tsigl.tasks.controller import ControllerConfig, FTODGController
from tsigl.tasks.goals import Goal, goal_of
from tsigl.tasks.grasps import GRASP_CENTRE, load_or_make_grasps
from tsigl.tasks.methods import (  # noqa: F401  (re-exported)
    E2E_R_DROP,
    END_TO_END_METHODS,
    FRICTION_MU,
    FTODG_BASELINE_ACTION,
    METHOD_SKILLS,
    METHODS,
    SAFE_CONTACT,
    SKILLS,
    SOFT_BAND_PENALTY,
    SOFT_R_DROP,
    check_method,
    methods_for_skill,
    with_method,
)
from tsigl.tasks.success import SuccessTracker, rotation_angle


@dataclass
class StepResult:
    """What :meth:`Task.step` returns: obs (N, D) float32, reward (N,), terminated/truncated (N,) bool,
    and info (per-step metrics: ``reward/<name>`` (N,), ``successes_at_reset``, drop and CBF counts)."""

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)


class Task:
    """A batched skill task. ``reset()`` -> obs (N, D); ``step(actions (N, d))`` -> :class:`StepResult`.

    With ``autoreset`` (the default, for RL), envs that finish are reset inside ``step`` and the returned
    obs is that of the new episode; ``info["final_successes"]`` holds the finished episodes' counts.
    """

    def __init__(self, config: TaskConfig, autoreset: bool = True):
        if not isinstance(config, TaskConfig):
            raise TypeError(f"config must be a TaskConfig, got {type(config).__name__}")
        self.config = cfg = config
        self.autoreset = autoreset
        self.n = cfg.n_envs
        self.fingers = cfg.fingers
        self.F = len(cfg.fingers)
        self._build_sim()
        self.controller = FTODGController(self.sim, ControllerConfig(ftodg=cfg.ftodg))
        self.sim.control_fn = self.controller
        self.cbf = None
        if cfg.cbf is not None and cfg.use_cbf:
            self.cbf = (CBFFilter(cfg.cbf, cfg.ftodg) if cfg.contact_rows is None
                        else ContactCBFFilter(cfg.cbf, cfg.contact_rows, cfg.ftodg))
        self.tracker = SuccessTracker(self.n, cfg.hold_steps, cfg.goal_steps)
        self.num_actions = cfg.num_actions
        r = self.sim.readout(self.fingers)
        self._jmask = r.joint_mask  # (F, n)
        fi = self.sim.finger_indices(self.fingers)
        jidx = self.sim.finger_joint_index[fi][self._jmask]
        self._jlo, self._jhi = self.sim.jnt_range[jidx, 0], self.sim.jnt_range[jidx, 1]
        self.x_d = np.zeros((self.n, 3))
        self.x_ref = np.zeros((self.n, 3))  # the controller's VF target: x_d, or on its way there (goal_ramp_speed)
        self.R_d = np.tile(np.eye(3), (self.n, 1, 1))
        self.anchor_pos = np.zeros((self.n, 3))
        self.anchor_rot = np.tile(np.eye(3), (self.n, 1, 1))
        #: size of each env's current goal as a fraction of the task's goal range, in [0, 1]: angle /
        #: goal_rot_max (reorient) or max_k |offset_k| / goal_pos_range_k (reposition); 0 for skill 1
        self.goal_size = np.zeros(self.n)
        self._ended_goal_size = self.goal_size.copy()
        self.a_filt = -np.ones((self.n, self.num_actions))
        self.K = np.zeros((self.n, self.F, max(cfg.gains_per_finger, 1)))
        self._k_rl = self.K.copy()  # the policy's gains of the current control period (unfiltered)
        self._substep_eps = np.zeros(self.n)
        if self.cbf is not None and cfg.cbf_rate == "physics":
            self.controller.gain_filter = self._filter_at_physics_step
        self.err = np.zeros((self.n, 3))
        self.err_prev = np.zeros((self.n, 3))
        self.episode_length = np.zeros(self.n, dtype=int)
        self.drops_total = 0
        self.obs_dim = self._raw_obs().shape[1]
        self.seed(cfg.seed)

    @property
    def goal(self) -> Goal:
        """What differs between the skills: the goal's sampling, error, observation terms and gains.

        Looked up from the (frozen) config, not stored: the snapshot of a run's env state walks the task's
        attributes, and a new one would no longer fit the checkpoints saved before."""
        return goal_of(self.config)

    # ---- construction --------------------------------------------------------------------------
    def _build_sim(self) -> None:
        cfg = self.config
        pool = []  # (object name, grasp qpos, model, half extent max, spring rest posture)
        for name in cfg.object_names:
            gs = load_or_make_grasps(name, cfg.fingers)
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
        self.obj_reach = np.array([pool[j][3] for j in assign]) + cfg.drop_margin
        models = []
        for j in assign:
            m = pool[j][2]
            set_step_settings(m, cfg.physics_dt, cfg.noslip_iterations)
            models.append(m)
        rand = RandomizationConfig(enabled=cfg.randomize)
        self.sim = BatchSim(models, SimConfig(n_envs=self.n, threads=cfg.threads, seed=cfg.seed,
                                              joint_stiffness=cfg.joint_stiffness, randomization=rand))
        self.grasp_hand_q = np.stack([pool[j][4] for j in assign])

    def seed(self, seed: int) -> None:
        """Reseed every random stream (goals, physics, noise, latency)."""
        cfg = self.config
        root = np.random.SeedSequence(seed)
        g_goal, g_sim, g_obs, g_act, g_lat = (np.random.default_rng(s) for s in root.spawn(5))
        self.rng = g_goal
        self.sim.rng = g_sim
        self._lat_rng = g_lat
        self.obs_line = DelayLine(self.n, self.obs_dim, cfg.obs_latency_max, cfg.obs_noise_std, g_obs)
        self.act_line = DelayLine(self.n, self.num_actions, cfg.action_latency_max, cfg.action_noise_std, g_act)

    # ---- goals and errors ----------------------------------------------------------------------
    def _sample_goals(self, idx: np.ndarray) -> None:
        self.goal.sample(self, idx)

    def _terms(self, x_d: np.ndarray | None = None):
        state = self.controller.hand_state()
        R_d = self.goal.rotation(self)
        return state, ftodg_terms(state, self.config.ftodg, self.x_d if x_d is None else x_d, R_d)

    def _move_target(self, idx: np.ndarray | None = None) -> None:
        """The controller's VF target one control step further towards the goal (all of the way when the
        ramp is off or for ``idx``, the envs just reset: they start from their own VF, then ramp)."""
        speed = self.config.goal_ramp_speed
        if speed <= 0 or not self.goal.ramps:
            self.x_ref = self.x_d
            return
        if self.x_ref is self.x_d:
            self.x_ref = self.x_d.copy()
        if idx is not None:
            self.x_ref[idx] = self.anchor_pos[idx]
            return
        gap = self.x_d - self.x_ref
        dist = np.linalg.norm(gap, axis=1, keepdims=True)
        step = speed * self.config.control_dt
        self.x_ref += np.where(dist > step, gap * (step / np.maximum(dist, 1e-300)), gap)

    def _errors(self, state, terms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(error vector (N, 3) for obs, per-component |e_k| (N, K), scalar distance (N,)) of the goal."""
        return self.goal.errors(self, state, terms)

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
        cfg = self.config
        self.sim.set_state(idx, self.grasp_qpos[idx], randomize=True)
        self.sim.set_spring_reference(idx, self.grasp_hand_q[idx])
        state = self.controller.hand_state()
        terms = ftodg_terms(state, cfg.ftodg)
        self.anchor_pos[idx] = terms.x_vf[idx]
        self.anchor_rot[idx] = state.obj_rot[idx]
        self._sample_goals(idx)
        self.tracker.reset(idx)
        self.episode_length[idx] = 0
        self.a_filt[idx] = -1.0
        self.K[idx] = 0.0
        self._move_target(idx)
        self.act_line.reset(idx, -np.ones((len(idx), self.num_actions)))
        lat = self._lat_rng.integers(0, cfg.obs_latency_max + 1, len(idx))
        self.obs_line.latency[idx] = lat
        self.act_line.latency[idx] = self._lat_rng.integers(0, cfg.action_latency_max + 1, len(idx))
        self._apply_gains()
        state, terms = self._terms()
        e, _, _ = self._errors(state, terms)
        self.err[idx] = e[idx]
        self.err_prev[idx] = e[idx]

    # ---- gains ---------------------------------------------------------------------------------
    def _apply_gains(self, K: np.ndarray | None = None) -> None:
        c = self.controller
        c.x_d = self.x_ref
        c.R_d = self.goal.rotation(self)
        self.goal.set_gains(c, self.K if K is None else K)

    def _filter_at_physics_step(self, state, terms) -> None:
        """The controller's gain_filter with ``cbf_rate="physics"``: re-filter K_RL for this physics step."""
        res = self._filter(self._k_rl, state, terms)
        np.maximum(self._substep_eps, res.eps, out=self._substep_eps)
        self._apply_gains(res.K)

    def _filter(self, k_rl: np.ndarray, state, terms):
        """The CBF on K_RL for this state; the contact rows also get the fingertips' contact sensing."""
        if isinstance(self.cbf, ContactCBFFilter):
            tc = self.sim.tip_contacts(self.fingers)
            return self.cbf(k_rl, state, terms, tc.touching, tc.normal)
        return self.cbf(k_rl, state, terms)

    def gains_from_actions(self, actions: np.ndarray) -> np.ndarray:
        """Actions (N, d) in [-1, 1] -> K_RL (N, F, G) in [0, K_max] (no filter)."""
        G = self.config.gains_per_finger
        k = (np.clip(actions, -1, 1) + 1.0) / 2.0 * self.config.k_upper
        return k.reshape(self.n, self.F, G)

    # ---- observation ---------------------------------------------------------------------------
    def _raw_obs(self) -> np.ndarray:
        r = self.sim.readout(self.fingers)
        q = r.q[:, self._jmask]
        qd = r.qd[:, self._jmask]
        tipv = np.einsum("nfkj,nfj->nfk", r.J, r.qd)
        cfg = self.config
        err_scale = self.goal.err_scale
        parts = [
            2 * (q - self._jlo) / (self._jhi - self._jlo) - 1,
            qd / 5.0,
            ((r.tips - GRASP_CENTRE) / 0.05).reshape(self.n, -1),
            (tipv / 0.1).reshape(self.n, -1),
            self.err * err_scale,
            (self.err - self.err_prev) / cfg.control_dt * err_scale * 0.1,
        ]
        parts += self.goal.obs_terms(self, r)
        k_up = cfg.k_upper if cfg.k_upper > 0 else 1.0
        parts.append((2 * self.K.reshape(self.n, -1) / k_up - 1) if cfg.gains_per_finger else np.zeros((self.n, 1)))
        return np.concatenate(parts, axis=1)

    # ---- step ----------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> StepResult:
        cfg = self.config
        actions = np.asarray(actions, dtype=float)
        if actions.shape != (self.n, self.num_actions):
            raise ValueError(f"actions must have shape {(self.n, self.num_actions)}, got {actions.shape}")
        if not np.isfinite(actions).all():
            raise ValueError("actions contain NaN or inf")
        a = np.clip(self.act_line.push(np.clip(actions, -1, 1)), -1, 1)
        self.a_filt = cfg.action_filter * a + (1 - cfg.action_filter) * self.a_filt
        info: dict[str, Any] = {}
        band_violation = np.zeros(self.n)
        cbf_changed = np.zeros(self.n, dtype=bool)
        eps = np.zeros(self.n)
        if cfg.gains_per_finger:
            k_rl = self._k_rl = self.gains_from_actions(self.a_filt)
            self._move_target()
            state, terms = self._terms(self.x_ref)
            if self.cbf is not None:
                res = self._filter(k_rl, state, terms)
                self.K = res.K
                cbf_changed, eps = res.changed, res.eps
                h_min, h_max = res.h_min_before, res.h_max_before
            else:
                self.K = k_rl
                a_rows, b_rows = grasp_force_rows(state, terms, cfg.ftodg, cfg.skill)
                p = np.einsum("nfg,nfg->nf", a_rows, k_rl) + b_rows
                h_min, h_max = p - cfg.f_min, cfg.f_max - p
            band_violation = (np.maximum(0, -h_min) + np.maximum(0, -h_max)).sum(1)
        self._apply_gains()
        self._substep_eps[:] = 0.0
        self.sim.step(cfg.substeps)
        if self.controller.gain_filter is not None:  # ε > 0 at any physics step of the period counts
            eps = np.maximum(eps, self._substep_eps)
        self.episode_length += 1

        state, terms = self._terms()
        self.err_prev = self.err
        e, comp, dist = self._errors(state, terms)
        self.err = e
        success, drop, terminated, truncated = self._track(dist <= cfg.delta, state.tips, state.obj_pos)

        # reward: a dict of named terms (already multiplied by their scales)
        lam = self.goal.error_weight(cfg)
        rew = {
            "error": lam * comp.sum(1),
            "maintain": cfg.rew_maintain * (comp <= cfg.delta).sum(1),
            "success": cfg.rew_success * success,
            "drop": cfg.r_drop * drop,
            "band": -cfg.band_penalty * band_violation,
        }
        info.update(error=dist, cbf_changed=cbf_changed, cbf_eps=eps, band_violation=band_violation)
        return self._finish_step(rew, info, success, drop, terminated, truncated)

    def _track(self, within: np.ndarray, tips: np.ndarray, obj_pos: np.ndarray):
        """Goal bookkeeping of a step: successes (new goals drawn), drops, terminated and truncated (N,)."""
        success, timeout = self.tracker.update(within)
        self._ended_goal_size = self.goal_size.copy()  # before new goals replace the reached ones
        if success.any():
            self._sample_goals(np.flatnonzero(success))
        reach = np.linalg.norm(tips - obj_pos[:, None, :], axis=-1).max(1)
        drop = reach > self.obj_reach
        terminated = drop | (self.tracker.successes >= self.config.max_successes)
        return success, drop, terminated, timeout & ~terminated

    def _finish_step(self, rew: dict[str, np.ndarray], info: dict[str, Any], success: np.ndarray, drop: np.ndarray,
                     terminated: np.ndarray, truncated: np.ndarray) -> StepResult:
        """Shared end of a step: sum the named reward terms, count drops, push the obs, autoreset."""
        reward = sum(rew.values())
        done = terminated | truncated
        self.drops_total += int(drop.sum())
        info.update({f"reward/{k}": v for k, v in rew.items()})
        info.update(
            success=success, drop=drop, timeout=truncated, goal_size=self._ended_goal_size,
            successes=self.tracker.successes.copy(),
            final_successes=np.where(done, self.tracker.successes, -1),
        )
        # the obs of this step (before resets), through latency and noise
        raw = self._raw_obs()
        obs = self.obs_line.push(raw)
        if self.autoreset and done.any():
            idx = np.flatnonzero(done)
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


__all__ = [
    "END_TO_END_METHODS",
    "EVALUATION_OBJECTS",
    "FTODG_BASELINE_ACTION",
    "METHODS",
    "METHOD_SKILLS",
    "SKILLS",
    "TRAINING_OBJECTS",
    "StepResult",
    "SuccessTracker",
    "Task",
    "TaskConfig",
    "check_method",
    "methods_for_skill",
    "rotation_angle",
    "with_method",
]
