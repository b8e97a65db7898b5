"""The paper's end-to-end baseline (skill 3 vs end-to-end, Fig. 7): the policy outputs joint-position targets.

Isaac Lab / OpenAI style on the same torque-controlled hand, with no FTODG and no CBF. One control step::

    a ∈ [-1,1]^22 ─► action DelayLine (latency + noise) ─► scale to the joint limits [lo, hi]
      ─► moving average of the targets ─► joint PD torques at every physics step, clipped to the motor limits
      ─► readout ─► obs, reward, done

:class:`E2ETask` builds on :class:`~tsigl.tasks.episode.HandEpisodes`, as the FTODG task
(:class:`~tsigl.tasks.base.Task`) does, and shares with it only that: the grasp pool, physics
randomization, observation/action noise and latency, skill 3's goals (R_d = Rot(a, θ) R_obj at reset), the
:class:`~tsigl.tasks.success.SuccessTracker`, the drop criterion, time-outs and autoreset. Its own are the
action path (:class:`JointPDController` on ``sim.control_fn``), the observation and the reward; it has no
FTODG controller, no CBF filter and none of their state. Two methods (:data:`tsigl.tasks.base.METHODS`) use it:

- ``e2e``: the scene's gravity (+9.81 z, away from the palm);
- ``e2e-nograv``: every env model's gravity set to zero, the paper's gravity curriculum held at 0. The
  initial grasps were cached under gravity, so these episodes start from a grasp that sagged a little.

Choices, after Isaac Lab's ``ShadowHandEnvCfg`` / ``ShadowHandOpenAIEnvCfg`` and ``inhand_manipulation_env``:

- targets ``q* = lo + (a + 1)/2 (hi − lo)`` per joint (Isaac Lab's ``scale``), then the moving average
  ``q* ← α q*_new + (1 − α) q*``, clipped to [lo, hi]. α is :attr:`TaskConfig.controller.action_filter` (0.5), the
  weight the TSIGL tasks use on their gains, so that the two methods differ in the action space only
  (Isaac Lab: 1.0; its OpenAI variant: 0.3). At reset ``q*`` is the joint posture (Isaac Lab's
  ``prev_targets = dof_pos``), and the action latency line is filled with the action of that posture.
- PD torques ``u = clip(K_p (q* − q) − K_d q̇, ±limit)`` on all 22 joints (gains in :class:`E2EConfig`).
  The hand keeps its passive joint springs and finger gravity compensation: they are hand physics.
- reward terms (named, logged as ``reward/<name>``): ``dist`` −10 × ‖p_obj − p_goal‖ (m), with p_goal the
  object's position at reset (Isaac Lab's ``in_hand_pos``); ``rot`` 1/(|θ| + 0.1) with θ the rotation
  error; ``action`` −2e-4 × Σa²; ``success`` 250 per success (counted by the SuccessTracker, as in skill 3);
  ``drop`` :attr:`TaskConfig.reward.r_drop` at a drop.
- observation (Isaac Lab's "full" obs, in the skill tasks' units so the observation noise means the same):
  joint positions scaled to [-1, 1]; 0.2 × joint velocities; object position, quaternion, linear velocity
  and 0.2 × angular velocity; goal position and quaternion; the relative rotation R_obj R_dᵀ as a
  quaternion; the five fingertip positions and linear velocities; the last actions.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from tsigl.rotations import mat_to_quat
from tsigl.sim.batch import BatchSim
from tsigl.tasks.config import TaskConfig
from tsigl.tasks.episode import HandEpisodes, StepResult
from tsigl.tasks.grasps import GraspSet
from tsigl.tasks.methods import END_TO_END_METHODS, check_method
from tsigl.tasks.success import rotation_angle

#: End-to-end methods run with zero gravity in every env model.
ZERO_GRAVITY_METHODS: tuple[str, ...] = ("e2e-nograv",)

#: Position and velocity scales of the observation, those of the skill tasks' observation.
_POS_SCALE = 0.05  # m
_LIN_VEL_SCALE = 0.1  # m/s


@dataclass(frozen=True)
class E2EConfig:
    """Joint PD, reward scales and velocity scale of the end-to-end task (Isaac Lab's Shadow Hand values)."""

    kp: float = 1.0
    """PD stiffness on every hand joint, N·m/rad. Isaac Lab's Shadow Hand actuators use 1.0, as do the
    gymnasium-robotics model's original position actuators: a 1 rad error asks for 1 N·m, about the motors'
    0.72-0.99 N·m finger limits, so targets across a joint's range span its torque range."""
    kd: float = 0.1
    """PD damping, N·m·s/rad (Isaac Lab's 0.1). Joint inertia is about 1e-3 kg·m² (armature 1e-3 plus light
    links), so K_d·dt/I ≈ 0.2 at dt = 2 ms keeps the explicit PD stable, and K_d above the critical
    2√(K_p I) ≈ 0.06 keeps it from ringing."""
    rew_dist: float = -10.0
    """Per m of object-to-goal position distance (Isaac Lab ``dist_reward_scale``)."""
    rew_rot: float = 1.0
    """Scale of 1/(|θ| + rot_eps), θ the rotation error in rad (Isaac Lab ``rot_reward_scale``)."""
    rot_eps: float = 0.1
    """rad, Isaac Lab ``rot_eps``."""
    rew_action: float = -2e-4
    """Per unit of Σa² over the 22 actions (Isaac Lab ``action_penalty_scale``)."""
    rew_success: float = 250.0
    """Bonus per success (Isaac Lab ``reach_goal_bonus``)."""
    vel_obs_scale: float = 0.2
    """Factor on joint and object angular velocities (rad/s) in the observation (Isaac Lab ``vel_obs_scale``)."""

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "rot_eps", "vel_obs_scale"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        for name in ("rew_dist", "rew_rot", "rew_action", "rew_success"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")


def pd_torques(q: np.ndarray, qd: np.ndarray, target: np.ndarray, kp: float, kd: float,
               limit: np.ndarray) -> np.ndarray:
    """Joint PD ``clip(kp (target − q) − kd qd, −limit, limit)``: q, qd, target (N, J) rad, rad/s; limit (J,) N·m."""
    return np.clip(kp * (target - q) - kd * qd, -limit, limit)


class JointPDController:
    """Control hook ``controller(sim) -> (N, nu)`` torques: a PD on all 22 hand joints towards :attr:`target`.

    ``target`` (N, 22) rad, in :data:`tsigl.hand.constants.HAND_JOINTS` order, is set by the task between
    control steps; the hook runs before every physics step, so the PD acts at the physics rate.
    """

    def __init__(self, sim: BatchSim, kp: float, kd: float):
        self.sim, self.kp, self.kd = sim, kp, kd
        self.target = sim.qpos[:, sim.hand_qpos_adr].copy()
        self.last_torques = np.zeros((sim.n, len(sim.hand.joints)))

    def torques(self) -> np.ndarray:
        """PD torques (N, 22) N·m of the current state, clipped to the motor limits."""
        s = self.sim
        return pd_torques(s.qpos[:, s.hand_qpos_adr], s.qvel[:, s.hand_dof_adr], self.target, self.kp, self.kd,
                          s.torque_limit)

    def __call__(self, sim: BatchSim) -> np.ndarray:
        u = self.torques()
        self.last_torques = u
        ctrl = np.zeros((sim.n, sim.nu))
        ctrl[:, sim.actuator_ids] = u
        return ctrl


class E2ETask(HandEpisodes):
    """Skill 3 (reorientation) with joint-position-target actions for all 22 hand joints; see the module doc.

    Same interface and ``info`` keys as :class:`~tsigl.tasks.base.Task`; ``cbf_changed``, ``cbf_eps`` and
    ``band_violation`` are all False / zero (there is no CBF and no force band).
    """

    #: No gain filter. Code written for either task reads ``task.cbf is None`` as "unfiltered"; a class
    #: attribute, so that it is no episode state.
    cbf = None

    #: Attributes that env snapshots saved while E2ETask derived from Task hold and this class no longer
    #: has: Task's gain and FTODG state, which the e2e task carried unused. A restore skips them, so that
    #: those checkpoints still resume (tsigl.rl.snapshot).
    SNAPSHOT_RETIRED: ClassVar[frozenset[str]] = frozenset({
        "K", "_jhi", "_jlo", "_jmask", "_k_rl", "_substep_eps", "a_filt", "cbf", "controller", "err", "err_prev",
        "x_ref"})

    def __init__(self, config: TaskConfig, autoreset: bool = True, e2e: E2EConfig = E2EConfig(), *,
                 grasps: Mapping[str, GraspSet] | None = None):
        if not isinstance(config, TaskConfig):
            raise TypeError(f"config must be a TaskConfig, got {type(config).__name__}")
        if config.method not in END_TO_END_METHODS:
            raise ValueError(f"E2ETask needs an end-to-end method ({', '.join(END_TO_END_METHODS)}), "
                             f"got {config.method!r}")
        check_method(config.method, config.skill)
        if config.obs_contacts:
            raise ValueError("obs_contacts adds to the FTODG tasks' observation; the end-to-end task's is Isaac Lab's")
        if not isinstance(e2e, E2EConfig):
            raise TypeError(f"e2e must be an E2EConfig, got {type(e2e).__name__}")
        self.e2e = e2e
        super().__init__(config, autoreset=autoreset, grasps=grasps)

    @property
    def controller(self) -> JointPDController:
        """The hook that drives the motors, here the joint PD (the name :class:`~tsigl.tasks.base.Task`'s
        FTODG hook has). A property: the PD is :attr:`pd`, and snapshots save it once under that name."""
        return self.pd

    # ---- construction --------------------------------------------------------------------------
    def _build_sim(self, grasps: Mapping[str, GraspSet]) -> None:
        super()._build_sim(grasps)
        if self.config.method in ZERO_GRAVITY_METHODS:
            # the batch re-reads every env model before each step, so this holds from the first step on
            for m in (*self.sim.models, *self.sim.base_models):
                m.opt.gravity[:] = 0.0

    def _build_action_path(self) -> None:
        # no FTODG and no CBF: the joint PD drives every motor
        s = self.sim
        self._lo, self._hi = s.jnt_range[:, 0].copy(), s.jnt_range[:, 1].copy()  # (22,) HAND_JOINTS order
        self.pd = JointPDController(s, self.e2e.kp, self.e2e.kd)
        s.control_fn = self.pd
        self.last_action = np.zeros((self.n, len(self.sim.hand.joints)))

    # ---- actions -------------------------------------------------------------------------------
    def targets_from_actions(self, actions: np.ndarray) -> np.ndarray:
        """Actions (N, 22) in [-1, 1] -> joint targets (N, 22) in [lo, hi] rad (no filter)."""
        return self._lo + (np.clip(actions, -1, 1) + 1.0) / 2.0 * (self._hi - self._lo)

    def actions_from_targets(self, targets: np.ndarray) -> np.ndarray:
        """The inverse map, joint targets (N, 22) rad -> actions (N, 22) clipped to [-1, 1]."""
        return np.clip(2.0 * (targets - self._lo) / (self._hi - self._lo) - 1.0, -1.0, 1.0)

    # ---- reset ---------------------------------------------------------------------------------
    def _goal_anchor(self) -> tuple[np.ndarray, np.ndarray]:
        # the goal position is the object's position at reset (Isaac Lab's in_hand_pos); the goal rotation
        # is drawn around the object's orientation at reset, as in skill 3
        r = self.sim.readout(self.fingers)
        return r.obj_pos, r.obj_rot

    def _reset_action_path(self, idx: np.ndarray) -> np.ndarray:
        """The targets at the joint posture (Isaac Lab's ``prev_targets = dof_pos``); its actions are the
        resting ones, so that a delayed first action holds the posture too."""
        q = np.clip(self.sim.qpos[np.ix_(idx, self.sim.hand_qpos_adr)], self._lo, self._hi)
        self.pd.target[idx] = q
        a0 = self.actions_from_targets(q)
        self.last_action[idx] = a0
        return a0

    # ---- observation ---------------------------------------------------------------------------
    def _raw_obs(self) -> np.ndarray:
        s, e, n = self.sim, self.e2e, self.n
        q, qd = s.qpos[:, s.hand_qpos_adr], s.qvel[:, s.hand_dof_adr]
        r = s.readout()
        centre = self.grasp_centre
        tipv = np.einsum("nfkj,nfj->nfk", r.J, r.qd)
        if s.obj_body >= 0:
            v = s.qvel[:, s.obj_dof_adr:s.obj_dof_adr + 6]
            # a free joint's qvel is the linear velocity in world axes and the angular velocity in body axes
            lin, ang = v[:, :3], np.einsum("nij,nj->ni", r.obj_rot, v[:, 3:])
        else:
            lin = ang = np.zeros((n, 3))
        parts = [
            2 * (q - self._lo) / (self._hi - self._lo) - 1,
            e.vel_obs_scale * qd,
            (r.obj_pos - centre) / _POS_SCALE,
            r.obj_quat,
            lin / _LIN_VEL_SCALE,
            e.vel_obs_scale * ang,
            (self.x_d - centre) / _POS_SCALE,
            mat_to_quat(self.R_d),
            mat_to_quat(r.obj_rot @ np.swapaxes(self.R_d, 1, 2)),
            ((r.tips - centre) / _POS_SCALE).reshape(n, -1),
            (tipv / _LIN_VEL_SCALE).reshape(n, -1),
            self.last_action,
        ]
        return np.concatenate(parts, axis=1)

    # ---- step ----------------------------------------------------------------------------------
    def step(self, actions: np.ndarray) -> StepResult:
        cfg, e = self.config, self.e2e
        policy_a, a = self._delayed_actions(actions)
        alpha = cfg.controller.action_filter
        self.pd.target = np.clip(alpha * self.targets_from_actions(a) + (1 - alpha) * self.pd.target,
                                 self._lo, self._hi)
        self.last_action = policy_a
        self.sim.step(cfg.substeps)
        self.episode_length += 1

        # the shared goal bookkeeping, with success on the object's rotation error
        r = self.sim.readout(self.fingers)
        angle = rotation_angle(self.R_d, r.obj_rot)
        dist = np.linalg.norm(r.obj_pos - self.x_d, axis=1)
        success, drop, terminated, truncated = self._track(angle <= cfg.goals.delta, r.tips, r.obj_pos)

        # Isaac Lab's in-hand reward as named terms (already multiplied by their scales)
        rew = {
            "dist": e.rew_dist * dist,
            "rot": e.rew_rot / (angle + e.rot_eps),
            "action": e.rew_action * (policy_a ** 2).sum(1),
            "success": e.rew_success * success,
            "drop": cfg.reward.r_drop * drop,
        }
        info = {"error": angle, "cbf_changed": np.zeros(self.n, dtype=bool), "cbf_eps": np.zeros(self.n),
                "band_violation": np.zeros(self.n)}
        return self._finish_step(rew, info, success, drop, terminated, truncated)


def make_e2e_task(config: TaskConfig, autoreset: bool = True, *,
                  grasps: Mapping[str, GraspSet] | None = None) -> E2ETask:
    """Factory of the end-to-end methods (the registry uses it when ``config.method`` is one of them);
    ``grasps`` is the task's grasp pool (see :class:`~tsigl.tasks.episode.HandEpisodes`)."""
    return E2ETask(config, autoreset=autoreset, grasps=grasps)


__all__ = ["ZERO_GRAVITY_METHODS", "E2EConfig", "E2ETask", "JointPDController", "make_e2e_task", "pd_torques"]
