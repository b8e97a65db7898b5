"""N Shadow Hands in parallel: per-env MjModel/MjData, threaded stepping, randomized physics.

Each environment owns a copy of the compiled model, so its physics (fingertip friction, joint
friction/stiffness/damping, object mass) can be randomized independently. Stepping is split as
``mj_step2`` (integrate with the current control) followed by ``mj_step1`` (positions and velocities
of the new state), so after every physics step the kinematics match the state: a controller called
between steps (:attr:`BatchSim.control_fn`) sees fresh tip positions and Jacobians. MuJoCo releases
the GIL inside these calls, so threads over contiguous chunks of environments run in parallel.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import mujoco
import numpy as np

from tsigl.hand import constants as C


@dataclass(frozen=True)
class RandomizationConfig:
    """Per-environment physics randomization, drawn at every reset of that environment."""

    enabled: bool = True
    """Master switch; False gives every env the nominal physics."""
    tip_friction_std: float = 0.1
    """Std of the Gaussian added to the object's nominal friction (MuJoCo has one Coulomb coefficient,
    so static and kinetic friction are the same number); the result is clipped to >= 0.3."""
    joint_friction_scale: tuple[float, float] = (0.5, 2.0)
    """Uniform range of the factor on each joint's frictionloss (nominal 0.001 N·m)."""
    joint_damping_scale: tuple[float, float] = (0.5, 2.0)
    """Log-uniform range of the factor on each joint's damping (nominal 0.1 N·m·s/rad)."""
    joint_stiffness_scale: tuple[float, float] = (0.75, 1.25)
    """Uniform range of the factor on the nominal joint stiffness (:attr:`SimConfig.joint_stiffness`)."""
    object_mass_scale: tuple[float, float] = (0.8, 1.2)
    """Uniform range of the factor on the object's mass (inertia scaled alike)."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tip_friction_std) and self.tip_friction_std >= 0):
            raise ValueError(f"tip_friction_std must be >= 0, got {self.tip_friction_std}")
        for name in ("joint_friction_scale", "joint_damping_scale", "joint_stiffness_scale", "object_mass_scale"):
            lo, hi = getattr(self, name)
            if not (0 < lo <= hi and math.isfinite(hi)):
                raise ValueError(f"{name} must be a range 0 < low <= high, got {(lo, hi)}")


@dataclass(frozen=True)
class SimConfig:
    """How many environments, how they are stepped, and their nominal passive joint properties."""

    n_envs: int = 96
    """Number of parallel environments."""
    threads: int | None = None
    """Worker threads; None uses every core."""
    seed: int = 0
    """Seed of the randomization generator."""
    joint_stiffness: float = 0.0
    """Nominal passive spring on every hand joint (N·m/rad), at a per-env reference posture set with
    :meth:`BatchSim.set_spring_reference`. The paper's simulated joints have stiffness (§4.1.1)."""
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)

    def __post_init__(self) -> None:
        if not isinstance(self.n_envs, int) or self.n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {self.n_envs}")
        if self.threads is not None and (not isinstance(self.threads, int) or self.threads < 1):
            raise ValueError(f"threads must be a positive integer or None, got {self.threads}")
        if not (math.isfinite(self.joint_stiffness) and self.joint_stiffness >= 0):
            raise ValueError(f"joint_stiffness must be >= 0, got {self.joint_stiffness}")

    @property
    def n_threads(self) -> int:
        return min(self.n_envs, self.threads or os.cpu_count() or 1)


@dataclass
class HandReadout:
    """Named readouts of the hand for the fingers ``fingers`` (F of them, joints padded to n = 5).

    Shapes: ``q``, ``qd`` (N, F, n); ``tips`` (N, F, 3); ``J`` (N, F, 3, n) translational Jacobian of
    each tip w.r.t. its own finger's joints (zero in padded columns); ``joint_mask`` (F, n);
    ``obj_pos`` (N, 3); ``obj_quat`` (N, 4) as w, x, y, z; ``obj_rot`` (N, 3, 3).
    """

    fingers: tuple[str, ...]
    q: np.ndarray
    qd: np.ndarray
    tips: np.ndarray
    J: np.ndarray
    joint_mask: np.ndarray
    obj_pos: np.ndarray
    obj_quat: np.ndarray
    obj_rot: np.ndarray


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) in MuJoCo's w, x, y, z order."""
    w, x, y, z = np.moveaxis(np.asarray(quat, dtype=float), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


class BatchSim:
    """N environments of one scene (the hand with an object), stepped in parallel threads.

    ``control_fn(sim) -> (N, nu)`` torques, if set, is called before every physics step; otherwise
    :meth:`step` holds the given control over all its substeps.
    """

    def __init__(self, model: mujoco.MjModel | list[mujoco.MjModel], config: SimConfig = SimConfig()):
        models = list(model) if isinstance(model, (list, tuple)) else [model] * config.n_envs
        if len(models) != config.n_envs:
            raise ValueError(f"got {len(models)} models for {config.n_envs} envs; pass one, or one per env")
        for m in models:
            if not isinstance(m, mujoco.MjModel):
                raise TypeError(f"model must be a mujoco.MjModel, got {type(m).__name__}")
            if (m.nq, m.nv, m.nu) != (models[0].nq, models[0].nv, models[0].nu):
                raise ValueError("all env models must have the same nq, nv and nu")
        model = models[0]
        self.config = config
        self.n = config.n_envs
        self.base_model = model
        #: the un-randomized model of each env (envs may hold different objects)
        self.base_models = models
        self.models = [copy.deepcopy(m) for m in models]
        self.datas = [mujoco.MjData(m) for m in self.models]
        self.nq, self.nv, self.nu = model.nq, model.nv, model.nu
        self.dt = model.opt.timestep
        self.rng = np.random.default_rng(config.seed)
        self.control_fn: Callable[[BatchSim], np.ndarray] | None = None
        self._pool = ThreadPoolExecutor(config.n_threads) if config.n_threads > 1 else None
        bounds = np.linspace(0, self.n, config.n_threads + 1).astype(int)
        self._chunks = [range(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b > a]
        self._index_model(model)
        self.ctrl = np.zeros((self.n, self.nu))
        self.qpos = np.zeros((self.n, self.nq))
        self.qvel = np.zeros((self.n, self.nv))
        self.time = np.zeros(self.n)
        self._site_span = int(self._tip_site_ids.max()) + 1
        self._jnt_span = int(self._jnt_ids.max()) + 1
        self._site_raw = np.zeros((self.n, self._site_span, 3))
        self._xaxis_raw = np.zeros((self.n, self._jnt_span, 3))
        self._xanchor_raw = np.zeros((self.n, self._jnt_span, 3))
        self.randomize(np.arange(self.n))
        self._step1_done = True
        for i in range(self.n):
            mujoco.mj_step1(self.models[i], self.datas[i])
            self._gather(i)

    # ---- model indexing -------------------------------------------------------------------------
    def _index_model(self, m: mujoco.MjModel) -> None:
        nf, nj = len(C.FINGERS), C.MAX_FINGER_JOINTS
        self._jnt_ids = np.array([m.joint(C.PREFIX + j).id for j in C.HAND_JOINTS])
        self.hand_qpos_adr = m.jnt_qposadr[self._jnt_ids]
        self.hand_dof_adr = m.jnt_dofadr[self._jnt_ids]
        self.actuator_ids = np.array([m.actuator(C.actuator_name(j)).id for j in C.HAND_JOINTS])
        if self.nu != len(C.HAND_JOINTS):
            raise ValueError(f"scene has {self.nu} actuators, expected {len(C.HAND_JOINTS)} hand motors")
        self.torque_limit = m.actuator_ctrlrange[self.actuator_ids, 1].copy()
        # finger_joint_index[f, k] indexes HAND_JOINTS (or -1 for padding)
        self.finger_joint_index = -np.ones((nf, nj), dtype=int)
        for fi, f in enumerate(C.FINGERS):
            for k, j in enumerate(C.FINGER_JOINTS[f]):
                self.finger_joint_index[fi, k] = C.HAND_JOINTS.index(j)
        self.joint_mask_all = self.finger_joint_index >= 0
        self._tip_site_ids = np.array([m.site(C.TIP_SITES[f]).id for f in C.FINGERS])
        self.obj_body = m.body(C.OBJECT_BODY).id if _has(m.body, C.OBJECT_BODY) else -1
        if self.obj_body >= 0:
            jid = m.joint(C.OBJECT_JOINT).id
            self.obj_qpos_adr = int(m.jnt_qposadr[jid])
            self.obj_dof_adr = int(m.jnt_dofadr[jid])
            self.obj_geom = m.geom(C.OBJECT_GEOM).id
        self.jnt_range = m.jnt_range[self._jnt_ids].copy()

    # ---- randomization --------------------------------------------------------------------------
    def randomize(self, idx: np.ndarray) -> None:
        """Draw new physics for envs ``idx`` (nominal physics when randomization is disabled)."""
        idx = self._check_idx(idx)
        r, rng = self.config.randomization, self.rng
        dofs = self.hand_dof_adr
        for i in idx:
            m, base = self.models[i], self.base_models[i]
            k = self.config.joint_stiffness
            if r.enabled:
                m.dof_frictionloss[dofs] = base.dof_frictionloss[dofs] * rng.uniform(*r.joint_friction_scale, len(dofs))
                lo, hi = np.log(r.joint_damping_scale)
                m.dof_damping[dofs] = base.dof_damping[dofs] * np.exp(rng.uniform(lo, hi, len(dofs)))
                m.jnt_stiffness[self._jnt_ids] = k * rng.uniform(*r.joint_stiffness_scale, len(dofs))
                if self.obj_body >= 0:
                    mu = base.geom_friction[self.obj_geom, 0] + rng.normal(0.0, r.tip_friction_std)
                    m.geom_friction[self.obj_geom, 0] = max(mu, 0.3)
                    s = rng.uniform(*r.object_mass_scale)
                    m.body_mass[self.obj_body] = base.body_mass[self.obj_body] * s
                    m.body_inertia[self.obj_body] = base.body_inertia[self.obj_body] * s
            else:
                m.jnt_stiffness[self._jnt_ids] = k

    def physics_params(self) -> dict[str, np.ndarray]:
        """The randomized parameters of every env, for logging and tests."""
        dofs = self.hand_dof_adr
        out = {
            "joint_frictionloss": np.stack([m.dof_frictionloss[dofs] for m in self.models]),
            "joint_damping": np.stack([m.dof_damping[dofs] for m in self.models]),
            "joint_stiffness": np.stack([m.jnt_stiffness[self._jnt_ids] for m in self.models]),
        }
        if self.obj_body >= 0:
            out["tip_friction"] = np.array([m.geom_friction[self.obj_geom, 0] for m in self.models])
            out["object_mass"] = np.array([m.body_mass[self.obj_body] for m in self.models])
        return out

    def set_spring_reference(self, idx: np.ndarray, hand_q: np.ndarray) -> None:
        """Rest posture (len(idx), 22) of the passive joint springs of envs ``idx``."""
        idx = self._check_idx(idx)
        hand_q = np.asarray(hand_q, dtype=float).reshape(len(idx), len(C.HAND_JOINTS))
        for row, i in enumerate(idx):
            self.models[i].qpos_spring[self.hand_qpos_adr] = hand_q[row]

    # ---- state ----------------------------------------------------------------------------------
    def _check_idx(self, idx) -> np.ndarray:
        idx = np.atleast_1d(np.asarray(idx))
        if idx.dtype == bool:
            if idx.shape != (self.n,):
                raise ValueError(f"boolean env mask must have shape ({self.n},), got {idx.shape}")
            idx = np.flatnonzero(idx)
        if idx.size and (idx.dtype.kind not in "iu" or idx.min() < 0 or idx.max() >= self.n):
            raise ValueError(f"env indices must be integers in [0, {self.n}), got {idx}")
        return idx.astype(int)

    def set_state(self, idx, qpos: np.ndarray, qvel: np.ndarray | None = None, randomize: bool = False) -> None:
        """Put envs ``idx`` at ``qpos`` (len(idx), nq) and ``qvel`` (default 0); optionally redraw physics."""
        idx = self._check_idx(idx)
        qpos = np.asarray(qpos, dtype=float)
        qvel = np.zeros((len(idx), self.nv)) if qvel is None else np.asarray(qvel, dtype=float)
        if qpos.shape != (len(idx), self.nq) or qvel.shape != (len(idx), self.nv):
            raise ValueError(f"set_state expects qpos {(len(idx), self.nq)} and qvel {(len(idx), self.nv)}, "
                             f"got {qpos.shape} and {qvel.shape}")
        if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
            raise ValueError("set_state got NaN or inf in qpos/qvel")
        if randomize:
            self.randomize(idx)
        for row, i in enumerate(idx):
            m, d = self.models[i], self.datas[i]
            mujoco.mj_resetData(m, d)
            d.qpos[:] = qpos[row]
            d.qvel[:] = qvel[row]
            self.ctrl[i] = 0.0
            mujoco.mj_forward(m, d)  # includes mj_step1's work, so either stepping path may follow
            self._gather(i)

    def get_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of qpos (N, nq) and qvel (N, nv)."""
        return self.qpos.copy(), self.qvel.copy()

    def full_state(self) -> np.ndarray:
        """Full physics state (N, nstate) in MuJoCo's mjSTATE_FULLPHYSICS layout (for mujoco.rollout)."""
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        size = mujoco.mj_stateSize(self.base_model, spec)
        out = np.zeros((self.n, size))
        for i in range(self.n):
            mujoco.mj_getState(self.models[i], self.datas[i], out[i], spec)
        return out

    def set_object_force(self, force: np.ndarray) -> None:
        """External force (N, 3) in newtons on the object's centre of mass, held until changed."""
        force = np.asarray(force, dtype=float)
        if force.shape != (self.n, 3) or not np.isfinite(force).all():
            raise ValueError(f"object force must be finite with shape ({self.n}, 3), got {force.shape}")
        for i in range(self.n):
            self.datas[i].xfrc_applied[self.obj_body, :3] = force[i]

    # ---- stepping -------------------------------------------------------------------------------
    def _gather(self, i: int) -> None:
        # Runs once per env per physics step with the GIL held: contiguous slices (views, no fancy-index
        # temporaries) keep it short; readout() reorders them in one batched pass.
        d = self.datas[i]
        self.qpos[i] = d.qpos
        self.qvel[i] = d.qvel
        self.time[i] = d.time
        self._site_raw[i] = d.site_xpos[: self._site_span]
        self._xaxis_raw[i] = d.xaxis[: self._jnt_span]
        self._xanchor_raw[i] = d.xanchor[: self._jnt_span]

    def _run_chunk(self, chunk: range, nsteps: int, split: bool) -> None:
        for i in chunk:
            m, d = self.models[i], self.datas[i]
            d.ctrl[:] = self.ctrl[i]
            if split:
                # step1 already ran on this state: finish the step, then prepare the next one
                mujoco.mj_step2(m, d)
                mujoco.mj_step1(m, d)
            else:
                if self._step1_done:
                    mujoco.mj_step2(m, d)
                    nsteps_left = nsteps - 1
                else:
                    nsteps_left = nsteps
                if nsteps_left:
                    mujoco.mj_step(m, d, nsteps_left)
                # mj_step leaves kinematics one step stale; the readouts need the current state
                mujoco.mj_kinematics(m, d)
            self._gather(i)

    def _dispatch(self, nsteps: int, split: bool) -> None:
        """Run ``nsteps`` physics steps in every env. ``split``: one step, ending with mj_step1 for a hook."""
        if self._pool is None:
            self._run_chunk(range(self.n), nsteps, split)
        else:
            for fut in [self._pool.submit(self._run_chunk, c, nsteps, split) for c in self._chunks]:
                fut.result()
        self._step1_done = split

    def _ensure_step1(self) -> None:
        if not self._step1_done:
            for i in range(self.n):
                mujoco.mj_step1(self.models[i], self.datas[i])
            self._step1_done = True

    def step(self, nsteps: int = 1, ctrl: np.ndarray | None = None) -> None:
        """Advance every env by ``nsteps`` physics steps.

        With :attr:`control_fn` set, it is called before each physics step and its torques (clipped to
        the motor limits) are applied; ``ctrl`` must then be None. Otherwise ``ctrl`` (N, nu) torques,
        or the previous control, are held over all substeps.
        """
        if not isinstance(nsteps, (int, np.integer)) or nsteps < 1:
            raise ValueError(f"nsteps must be a positive integer, got {nsteps}")
        if self.control_fn is not None:
            if ctrl is not None:
                raise ValueError("pass ctrl or set control_fn, not both")
            # mj_step + mj_kinematics per physics step: the hook reads kinematics of the current state.
            # (mj_step releases the GIL; separate mj_step2/mj_step1 calls measured 1.8x slower on 2 threads.)
            for _ in range(nsteps):
                self.set_ctrl(self.control_fn(self))
                self._dispatch(1, split=False)
            return
        if ctrl is not None:
            self.set_ctrl(ctrl)
        self._dispatch(int(nsteps), split=False)

    def set_ctrl(self, ctrl: np.ndarray) -> None:
        """Motor torques (N, nu) in N·m, clipped to the motor limits; NaN is an error."""
        ctrl = np.asarray(ctrl, dtype=float)
        if ctrl.shape != (self.n, self.nu):
            raise ValueError(f"ctrl must have shape ({self.n}, {self.nu}), got {ctrl.shape}")
        if not np.isfinite(ctrl).all():
            raise ValueError("ctrl contains NaN or inf")
        np.clip(ctrl, -self.torque_limit, self.torque_limit, out=self.ctrl)

    # ---- readouts -------------------------------------------------------------------------------
    def finger_indices(self, fingers: tuple[str, ...]) -> np.ndarray:
        fingers = C.check_fingers(fingers)
        return np.array([C.FINGERS.index(f) for f in fingers])

    def readout(self, fingers: tuple[str, ...] = C.FINGERS) -> HandReadout:
        """Tip positions, Jacobians, joint states and object pose of the current state of all envs."""
        fi = self.finger_indices(fingers)
        jidx = self.finger_joint_index[fi]  # (F, n)
        mask = jidx >= 0
        safe = np.where(mask, jidx, 0)
        tips = self._site_raw[:, self._tip_site_ids[fi]]  # (N, F, 3)
        jnt = self._jnt_ids[safe]  # model joint ids (F, n)
        axis = self._xaxis_raw[:, jnt]  # (N, F, n, 3)
        anchor = self._xanchor_raw[:, jnt]
        # hinge joint: dX_tip/dq = axis x (X_tip - anchor), exactly what mj_jacSite computes
        cols = np.cross(axis, tips[:, :, None, :] - anchor) * mask[None, :, :, None]
        J = np.swapaxes(cols, -1, -2)  # (N, F, 3, n)
        hand_q = self.qpos[:, self.hand_qpos_adr]
        hand_qd = self.qvel[:, self.hand_dof_adr]
        q = hand_q[:, safe] * mask
        qd = hand_qd[:, safe] * mask
        if self.obj_body >= 0:
            obj_pos = self.qpos[:, self.obj_qpos_adr:self.obj_qpos_adr + 3].copy()
            obj_quat = self.qpos[:, self.obj_qpos_adr + 3:self.obj_qpos_adr + 7].copy()
        else:
            obj_pos, obj_quat = np.zeros((self.n, 3)), np.tile([1.0, 0, 0, 0], (self.n, 1))
        return HandReadout(tuple(fingers), q, qd, tips.copy(), J, mask, obj_pos, obj_quat, quat_to_mat(obj_quat))

    def torques_to_ctrl(self, fingers: tuple[str, ...], u: np.ndarray) -> np.ndarray:
        """Scatter per-finger torques (N, F, n) into the actuator vector (N, nu); other joints get 0."""
        fi = self.finger_indices(fingers)
        jidx = self.finger_joint_index[fi]
        mask = jidx >= 0
        out = np.zeros((self.n, self.nu))
        out[:, self.actuator_ids[jidx[mask]]] = u[:, mask]
        return out

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def _has(getter, name: str) -> bool:
    try:
        getter(name)
        return True
    except KeyError:
        return False
