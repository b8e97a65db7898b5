"""Counterfactuals of a drop: would the grasp have held without the goal step, or with a gentler one?

The forensics (:mod:`tsigl.experiments.forensics`) show *what* happened before a drop; this module tests
*whether the goal step caused it*. From the recorded state at the control step where a new goal took
effect, it runs the env's physics again in one ``MjData`` with the env's randomized model, closed-loop:
FTODG, the task's CBF filter and the idle fingers' PD re-implemented for that one env (checked against the
recorded torques), the policy's gains K_RL held at their value of that step. Three variants:

* ``as_recorded``: the new goal at once, as the task did (it must drop again, or the re-implementation is
  wrong);
* ``goal_held``: the old goal kept;
* ``goal_ramped_<T>s``: the goal moved from the old to the new one at constant speed over T s, for each T
  of :data:`RAMPS_S`: the simplest reference governor.

Each reports whether the object dropped within :data:`HORIZON_STEPS` control steps and after how long.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from tsigl.control.cbf import split_reorient_gains
from tsigl.control.ftodg import ftodg_apply, ftodg_terms
from tsigl.rotations import axis_angle_to_mat, mat_to_quat

#: Durations of the ramps of the ``goal_ramped_<T>s`` variants, s: 0.25 s (5 control steps) is what a
#: bounded speed of 1 mm per control step takes over a typical 4-5 mm goal step; 1 s is four times gentler.
RAMPS_S: tuple[float, ...] = (0.25, 1.0)
#: Control steps each variant runs (1.5 s): the longest ramp ends 0.5 s before the horizon, and contact
#: losses after goal steps were seen within 0.2 s.
HORIZON_STEPS: int = 30
VARIANTS: tuple[str, ...] = ("as_recorded", "goal_held", *(f"goal_ramped_{r:g}s" for r in RAMPS_S))
_INTEGRATION = mujoco.mjtState.mjSTATE_INTEGRATION


def _blend_rotation(R0: np.ndarray, R1: np.ndarray, s: float) -> np.ndarray:
    """Rotation a fraction ``s`` of the way from R0 to R1 (about the axis of R1 R0ᵀ)."""
    q = mat_to_quat((R1 @ R0.T)[None])[0]
    w = float(np.clip(abs(q[0]), -1.0, 1.0))
    angle = 2 * np.arccos(w)
    if angle < 1e-12:
        return R1.copy()
    axis = np.sign(q[0] or 1.0) * q[1:] / np.sin(angle / 2)
    return axis_angle_to_mat(axis[None], np.array([s * angle]))[0] @ R0


class _OneEnvController:
    """The task's control law for one env in a plain MjData: CBF (at the task's rate), FTODG, idle PD."""

    def __init__(self, rec, model: mujoco.MjModel, tables: dict[str, Any]):
        self.rec, self.model, self.tb = rec, model, tables
        task = rec.task
        self.cfg, self.cbf = task.config, task.cbf
        c = task.controller
        self.idle = (c._idle_act, c._idle_q, c._idle_qadr, c._idle_vadr, c.config.idle_kp, c.config.idle_kd)
        self.K = None

    def ctrl(self, d: mujoco.MjData, k_rl: np.ndarray, x_d: np.ndarray, R_d: np.ndarray | None,
             filter_now: bool) -> np.ndarray:
        state = self.rec._hand_state(self.model, d, self.tb)
        terms = ftodg_terms(state, self.cfg.ftodg, x_d[None], None if R_d is None else R_d[None])
        if filter_now or self.K is None:
            self.K = self.cbf(k_rl[None], state, terms).K if self.cbf is not None else k_rl[None]
        if self.cfg.skill == "reposition":
            res = ftodg_apply(state, terms, P=self.K)
        else:
            O_n, O_t = split_reorient_gains(self.K)
            res = ftodg_apply(state, terms, O_n=O_n, O_t=O_t)
        u = np.zeros(self.model.nu)
        m = self.tb["mask"]
        u[self.tb["act"][m]] = res.u[0][m]
        act, q0, qadr, vadr, kp, kd = self.idle
        if len(act):
            u[act] = kp * (q0 - d.qpos[qadr]) - kd * d.qvel[vadr]
        return u


def goal_step_counterfactual(rec, i: int, model: mujoco.MjModel, tables: dict[str, Any],
                             steps: list[int]) -> dict[str, Any] | None:
    """The three variants (see the module docstring) from the last goal step in env ``i``'s window
    ``steps`` (control-step indices of :class:`DropRecorder`); None without a goal step or RL gains, or
    with a controller that is not FTODG's."""
    task, cfg = rec.task, rec.task.config
    if not rec.G or not hasattr(task.controller, "_idle_act"):
        return None
    W, S = rec.W, rec.S
    goal = [c for c in steps[1:] if rec.goal_age[c % W, i] == 1]
    if not goal:
        return None
    g = goal[-1]
    x_old, x_new = rec.x_d[(g - 1) % W, i], rec.x_d[g % W, i]
    reorient = cfg.skill == "reorient"
    R_old, R_new = rec.R_d[(g - 1) % W, i], rec.R_d[g % W, i]
    k_rl = rec.k_rl[g % W, i]
    physics_rate = cfg.filter.cbf_rate == "physics"
    dt = float(model.opt.timestep)
    limits = rec.sim.torque_limit
    out: dict[str, Any] = {"goal_step": int(g - steps[0]), "horizon_s": HORIZON_STEPS * S * dt}
    variants = [("as_recorded", lambda t: 1.0), ("goal_held", lambda t: 0.0)]
    for r in RAMPS_S:
        n = max(1, int(round(r / dt)))
        variants.append((f"goal_ramped_{r:g}s", lambda t, n=n: min(1.0, (t + 1) / n)))
    for name, frac in variants:
        d = mujoco.MjData(model)
        mujoco.mj_setState(model, d, rec.start_state[g % W, i], _INTEGRATION)
        ctl = _OneEnvController(rec, model, tables)
        dropped_at, err = None, 0.0
        for t in range(HORIZON_STEPS * S):
            mujoco.mj_kinematics(model, d)
            mujoco.mj_comPos(model, d)
            obj = d.qpos[tables["obj_qadr"]:tables["obj_qadr"] + 3]
            if np.linalg.norm(d.site_xpos[tables["sites"]] - obj, axis=-1).max() > task.obj_reach[i]:
                dropped_at = t * dt
                break
            s = frac(t)
            x = x_old + s * (x_new - x_old)
            R = _blend_rotation(R_old, R_new, s) if reorient else None
            u = ctl.ctrl(d, k_rl, x, R, filter_now=physics_rate or t % S == 0)
            if name == "as_recorded" and t < S:  # the re-implemented law against the task's own torques
                err = max(err, float(np.abs(u - rec.ctrl[g % W, t, i]).max()))
            d.ctrl[:] = np.clip(u, -limits, limits)
            mujoco.mj_step(model, d)
        out[name] = {"dropped": dropped_at is not None, "drop_after_s": dropped_at}
        if name == "as_recorded":
            out["controller_error"] = err
    return out


__all__ = ["HORIZON_STEPS", "RAMPS_S", "VARIANTS", "goal_step_counterfactual"]
