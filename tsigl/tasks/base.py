"""The skill tasks' action path: the policy's actions are FTODG gains, filtered by the CBF.

One control step (docs/architecture.md has the package's data flow)::

    a ∈ [-1,1]^d ─► action DelayLine (latency + noise) ─► moving average ─► scale to K_RL ∈ [0, K_max]
      ─► CBF filter (tsigl) ─► FTODG gains, held for ``substeps`` physics steps ─► readout ─► obs, reward, done

Every array has the environment as its leading axis; per-env Python runs only in resets.

:class:`Task` builds on :class:`~tsigl.tasks.episode.HandEpisodes`, which holds what every hand task
shares (the grasp pool and resets, physics randomization, latency and noise, goals, success, drops,
time-outs and autoreset); what Task adds is the FTODG controller, the CBF filter, the gains' moving
average, the goal error in the observation and the reward. The end-to-end baseline
(:class:`~tsigl.tasks.e2e.E2ETask`) builds on the same base with joint-position targets instead.

The parts a task is made of have their own modules, whose names this one re-exports:
:mod:`tsigl.tasks.methods` (:data:`METHODS` and the method helpers), :mod:`tsigl.tasks.config`
(:class:`TaskConfig`), :mod:`tsigl.tasks.success` (:class:`SuccessTracker`, :func:`rotation_angle`) and
:mod:`tsigl.tasks.episode` (:class:`StepResult`). What differs between the skills (the goal's sampling,
error, observation terms and the gains the actions set) is one goal object per skill in
:mod:`tsigl.tasks.goals`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tsigl.control.cbf import CBFFilter, grasp_force_rows
from tsigl.control.cbf_contact import ContactCBFFilter
from tsigl.control.ftodg import ftodg_terms
from tsigl.objects import EVALUATION_OBJECTS, TRAINING_OBJECTS
from tsigl.tasks.config import TaskConfig
from tsigl.tasks.controller import ControllerConfig, FTODGController
from tsigl.tasks.episode import HandEpisodes, StepResult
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


class Task(HandEpisodes):
    """A batched skill task whose actions are FTODG gains. ``reset()`` -> obs (N, D); ``step(actions (N, d))``
    -> :class:`StepResult`; the episodes, resets and autoreset are :class:`HandEpisodes`'.

    ``controller`` is the FTODG hook that drives the motors, ``cbf`` the gain filter (None without one).
    """

    def _build_action_path(self) -> None:
        cfg = self.config
        self.controller = FTODGController(self.sim, ControllerConfig(
            ftodg=cfg.ftodg, idle_posture=cfg.idle_posture))
        self.sim.control_fn = self.controller
        self.cbf = None
        if cfg.cbf is not None and cfg.filter.use_cbf:
            self.cbf = (CBFFilter(cfg.cbf, cfg.ftodg) if cfg.contact_rows is None
                        else ContactCBFFilter(cfg.cbf, cfg.contact_rows, cfg.ftodg))
        # the motors' limits, for the contact rows' torque rows: fixed by the model, read once
        self._torque_limits = (self.sim.finger_torque_limits(self.fingers)
                               if isinstance(self.cbf, ContactCBFFilter) and self.cbf.rows.torque_fraction is not None
                               else None)
        r = self.sim.readout(self.fingers)
        self._jmask = r.joint_mask  # (F, n)
        fi = self.sim.finger_indices(self.fingers)
        jidx = self.sim.finger_joint_index[fi][self._jmask]
        self._jlo, self._jhi = self.sim.jnt_range[jidx, 0], self.sim.jnt_range[jidx, 1]
        self.x_ref = np.zeros((self.n, 3))  # the controller's VF target: x_d, or on its way there (goal_ramp_speed)
        self.a_filt = -np.ones((self.n, self.num_actions))
        self.K = np.zeros((self.n, self.F, max(cfg.gains_per_finger, 1)))
        self._k_rl = self.K.copy()  # the policy's gains of the current control period (unfiltered)
        self._substep_eps = np.zeros(self.n)
        if self.cbf is not None and cfg.filter.cbf_rate == "physics":
            self.controller.gain_filter = self._filter_at_physics_step
        self.err = np.zeros((self.n, 3))
        self.err_prev = np.zeros((self.n, 3))

    # ---- goals and errors ----------------------------------------------------------------------
    def _terms(self, x_d: np.ndarray | None = None):
        state = self.controller.hand_state()
        R_d = self.goal.rotation(self)
        return state, ftodg_terms(state, self.config.ftodg, self.x_d if x_d is None else x_d, R_d)

    def _move_target(self, idx: np.ndarray | None = None) -> None:
        """The controller's VF target one control step further towards the goal (all of the way when the
        ramp is off or for ``idx``, the envs just reset: they start from their own VF, then ramp)."""
        speed = self.config.controller.goal_ramp_speed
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
        step = speed * self.config.physics.control_dt
        self.x_ref += np.where(dist > step, gap * (step / np.maximum(dist, 1e-300)), gap)

    def _errors(self, state, terms) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(error vector (N, 3) for obs, per-component |e_k| (N, K), scalar distance (N,)) of the goal."""
        return self.goal.errors(self, state, terms)

    def _goal_anchor(self) -> tuple[np.ndarray, np.ndarray]:
        """Goals are drawn around the virtual frame's position X_VF and the object's rotation."""
        state = self.controller.hand_state()
        return ftodg_terms(state, self.config.ftodg).x_vf, state.obj_rot

    # ---- reset ---------------------------------------------------------------------------------
    def _reset_action_path(self, idx: np.ndarray) -> np.ndarray:
        """Zero gains, the VF target at the reset pose, and the error of the new goal (also its previous
        one, so that the error's rate starts at 0); the resting action is -1, i.e. zero gains."""
        self.a_filt[idx] = -1.0
        self.K[idx] = 0.0
        self._move_target(idx)
        self._apply_gains()
        state, terms = self._terms()
        e, _, _ = self._errors(state, terms)
        self.err[idx] = e[idx]
        self.err_prev[idx] = e[idx]
        return -np.ones((len(idx), self.num_actions))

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
        """The CBF on K_RL for this state; the contact rows also get the fingertips' contact sensing, the
        gains applied until now (their slack decay) and the motors' torque limits (their torque rows)."""
        if isinstance(self.cbf, ContactCBFFilter):
            tc = self.sim.tip_contacts(self.fingers)
            return self.cbf(k_rl, state, terms, tc.touching, tc.normal, self.K, self._torque_limits)
        return self.cbf(k_rl, state, terms)

    @property
    def asked_gains(self) -> np.ndarray:
        """(N, F, G): the gains the actions of the current control period asked for, before the filter
        (:attr:`K` holds those applied)."""
        return self._k_rl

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
            ((r.tips - self.grasp_centre) / 0.05).reshape(self.n, -1),
            (tipv / 0.1).reshape(self.n, -1),
            self.err * err_scale,
            (self.err - self.err_prev) / cfg.physics.control_dt * err_scale * 0.1,
        ]
        parts += self.goal.obs_terms(self, r)
        if cfg.obs_contacts:
            tc = self.sim.tip_contacts(self.fingers)
            parts += [2.0 * tc.touching - 1.0, tc.normal.reshape(self.n, -1)]
        k_up = cfg.k_upper if cfg.k_upper > 0 else 1.0
        parts.append((2 * self.K.reshape(self.n, -1) / k_up - 1) if cfg.gains_per_finger else np.zeros((self.n, 1)))
        return np.concatenate(parts, axis=1)

    # ---- step ----------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> StepResult:
        cfg = self.config
        _, a = self._delayed_actions(actions)
        self.a_filt = cfg.controller.action_filter * a + (1 - cfg.controller.action_filter) * self.a_filt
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
                h_min, h_max = p - cfg.filter.f_min, cfg.filter.f_max - p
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
        success, drop, terminated, truncated = self._track(dist <= cfg.goals.delta, state.tips, state.obj_pos)

        # reward: a dict of named terms (already multiplied by their scales)
        lam = self.goal.error_weight(cfg)
        rew = {
            "error": lam * comp.sum(1),
            "maintain": cfg.reward.rew_maintain * (comp <= cfg.goals.delta).sum(1),
            "success": cfg.reward.rew_success * success,
            "drop": cfg.reward.r_drop * drop,
            "band": -cfg.reward.band_penalty * band_violation,
        }
        info.update(error=dist, cbf_changed=cbf_changed, cbf_eps=eps, band_violation=band_violation)
        return self._finish_step(rew, info, success, drop, terminated, truncated)


__all__ = [
    "END_TO_END_METHODS",
    "EVALUATION_OBJECTS",
    "FTODG_BASELINE_ACTION",
    "METHODS",
    "METHOD_SKILLS",
    "SKILLS",
    "TRAINING_OBJECTS",
    "HandEpisodes",
    "StepResult",
    "SuccessTracker",
    "Task",
    "TaskConfig",
    "check_method",
    "methods_for_skill",
    "rotation_angle",
    "with_method",
]
