"""FTODG in the simulator: a control hook that computes torques for all envs at every physics step.

The hook reads tip positions, their per-finger Jacobians and joint velocities from
:meth:`BatchSim.readout` (one batched pass, no per-env Python), evaluates FTODG
(:mod:`tsigl.control.ftodg`) and scatters the torques to the motors, clipped to their limits.
Fingers not in the grasp are held curled, out of the way, by a joint PD.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from tsigl.control.ftodg import FTODGConfig, FTODGTerms, HandState, ftodg_apply, ftodg_terms
from tsigl.hand.description import HandDescription
from tsigl.hand.hands import SHADOW
from tsigl.sim.batch import BatchSim

#: The Shadow Hand's idle posture (:data:`tsigl.hand.constants.IDLE_POSTURE`); another hand's is in its description.
IDLE_POSTURE = SHADOW.idle_posture


@dataclass(frozen=True)
class ControllerConfig:
    """The FTODG controller in the simulator, plus our optional additions (off by default)."""

    ftodg: FTODGConfig = FTODGConfig()
    idle_kp: float = 0.5
    """PD stiffness holding the fingers outside the grasp at their idle posture (the hand description's), N·m/rad."""
    idle_kd: float = 0.01
    """PD damping of the idle fingers, N·m·s/rad."""
    idle_posture: tuple[tuple[str, tuple[float, ...]], ...] = ()
    """Per finger outside the grasp, (finger, posture) where it differs from :data:`IDLE_POSTURE` (a grasp
    layout's, :attr:`tsigl.tasks.grasps.GraspLayout.idle_posture`)."""
    weight_feedforward: bool = False
    """Our addition, not the paper's: add J_iᵀ(−m g/|I|) so the fingers carry the object's weight.
    u_stable alone has no net force, so without joint springs the grasp sinks along gravity (measured on
    this hand: 2.4 mm after 1 s and 13 mm after 7 s for 50 g at f_d = 50 N/m)."""

    def __post_init__(self) -> None:
        if self.idle_kp < 0 or self.idle_kd < 0:
            raise ValueError(f"idle_kp and idle_kd must be >= 0, got {self.idle_kp}, {self.idle_kd}")
        for f, q in self.idle_posture:
            if not isinstance(f, str) or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in q):
                raise ValueError(f"an idle posture is (finger, joint angles), got {(f, q)!r}")

    def idle_q(self, finger: str, hand: HandDescription = SHADOW) -> tuple[float, ...]:
        """The posture finger ``finger`` of ``hand`` holds while it is outside the grasp: this config's where
        it names one, else the hand's."""
        q = dict(self.idle_posture).get(finger, hand.idle_posture.get(finger))
        n = len(hand.finger_joints.get(finger, ()))
        if q is None or len(q) != n:
            raise ValueError(f"idle posture of {finger!r} on hand {hand.name!r} must be {n} joint angles, got {q!r}")
        return tuple(q)


class FTODGController:
    """Callable hook ``controller(sim) -> (N, nu)`` torques; set as ``sim.control_fn``.

    Gains and goals are attributes the task sets between control steps: ``P`` (N, F, 3) with ``x_d``
    (N, 3); ``O_n``, ``O_t`` (N, F, 3) with ``R_d`` (N, 3, 3). None means that term is off.
    """

    def __init__(self, sim: BatchSim, config: ControllerConfig = ControllerConfig()):
        self.sim, self.config = sim, config
        self.fingers = config.ftodg.fingers
        self.P = self.O_n = self.O_t = self.x_d = self.R_d = None
        #: optional ``gain_filter(state, terms)`` called at every physics step before FTODG, to re-filter
        #: the gains for the current state (the task's CBF at the physics rate); it sets P / O_n / O_t
        self.gain_filter: Callable[[HandState, FTODGTerms], None] | None = None
        self.last = None  # FTODGResult of the latest physics step, for logging and the CBF rows
        hand = sim.hand
        idle = [f for f in hand.fingers if f not in self.fingers]
        idle_joints = [hand.joints.index(j) for f in idle for j in hand.finger_joints[f]]
        self._idle_act = np.array([sim.actuator_ids[k] for k in idle_joints], dtype=int)
        self._idle_q = np.array([q for f in idle for q in config.idle_q(f, hand)])
        self._idle_qadr = np.array([sim.hand_qpos_adr[k] for k in idle_joints], dtype=int)
        self._idle_vadr = np.array([sim.hand_dof_adr[k] for k in idle_joints], dtype=int)
        self._object_mass = np.array([m.body_mass[sim.obj_body] for m in sim.models]) if sim.obj_body >= 0 else None
        self._gravity = np.array(sim.base_model.opt.gravity)

    def hand_state(self) -> HandState:
        r = self.sim.readout(self.fingers)
        # the simulator's readouts are well-formed by construction; NaN from the physics is caught by
        # BatchSim.set_ctrl, which rejects non-finite torques
        return HandState.trusted(r.tips, r.J, r.qd, r.joint_mask, r.obj_pos, r.obj_rot)

    def __call__(self, sim: BatchSim) -> np.ndarray:
        state = self.hand_state()
        terms = ftodg_terms(state, self.config.ftodg, self.x_d, self.R_d)
        if self.gain_filter is not None:
            self.gain_filter(state, terms)
        res = ftodg_apply(state, terms, self.P, self.O_n, self.O_t)
        self.last = res
        u = res.u
        if self.config.weight_feedforward and self._object_mass is not None:
            f_ff = -(self._object_mass[:, None] * self._gravity[None, :]) / len(self.fingers)  # (N, 3)
            u = u + np.einsum("nfkj,nk->nfj", state.J, f_ff)
        ctrl = sim.torques_to_ctrl(self.fingers, u)
        if self._idle_act.size:
            q = sim.qpos[:, self._idle_qadr]
            qd = sim.qvel[:, self._idle_vadr]
            ctrl[:, self._idle_act] = self.config.idle_kp * (self._idle_q - q) - self.config.idle_kd * qd
        return ctrl
