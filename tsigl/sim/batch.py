"""N hands in parallel: per-env MjModel, one C++-threaded batch, randomized physics.

Each environment owns a copy of the compiled model, so its physics (fingertip friction, joint
friction/stiffness/damping, object mass) can be randomized independently. The envs are the
simulations of one persistent :class:`mujoco.batch.Batch`: a physics step of all of them is a single
call into MuJoCo's thread pool, which ends by computing positions and velocities of the new state
(``mjSTAGE_VEL``). A controller called between steps (:attr:`BatchSim.control_fn`) therefore sees
current tip positions and Jacobians, read as batched (N, ...) arrays with no Python loop over envs.
"""

from __future__ import annotations

import copy
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from tsigl.hand import constants as C
from tsigl.hand.description import HandDescription
from tsigl.hand.hands import DEFAULT_HAND, hand_description
from tsigl.hand.model import TIP_CONTACT_SENSOR
from tsigl.rotations import quat_to_mat

_STAGE_NONE = int(mujoco.mjtStage.mjSTAGE_NONE)
_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)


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


@dataclass
class TipContacts:
    """Fingertip contact sensing of the fingers ``fingers`` (F of them), as tactile tips report it.

    ``touching`` (N, F) bool: the finger touches the object; ``normal`` (N, F, 3): the unit normal of its
    deepest contact, world frame, from the finger into the object (zero where it does not touch). Read
    from the scene's contact sensors (:func:`tsigl.hand.model.add_tip_contact_sensors`) for the current
    state.
    """

    fingers: tuple[str, ...]
    touching: np.ndarray
    normal: np.ndarray


@dataclass(frozen=True)
class _ReadoutPlan:
    """Precomputed gather indices of one finger set (see :meth:`BatchSim.readout`)."""

    fingers: tuple[str, ...]
    tip_sites: np.ndarray  # (F,) site ids
    jnt: np.ndarray  # (F, n) model joint ids, padding -> the zero row
    mask: np.ndarray  # (F, n) real joints
    qadr: np.ndarray  # (F, n) qpos addresses (padding -> any valid address, masked)
    dadr: np.ndarray  # (F, n) dof addresses
    actuators: np.ndarray  # (real joints,) actuator ids in mask order


class BatchSim:
    """N environments of one scene (the hand with an object), stepped in parallel threads.

    ``control_fn(sim) -> (N, nu)`` torques, if set, is called before every physics step; otherwise
    :meth:`step` holds the given control over all its substeps.

    ``qpos``, ``qvel``, ``ctrl`` and ``time`` are live (N, ...) views of the batch's state rows; use
    :meth:`set_state` to change the state, so that the derived quantities follow.
    """

    def __init__(self, model: mujoco.MjModel | list[mujoco.MjModel], config: SimConfig = SimConfig(),
                 hand: str | HandDescription = DEFAULT_HAND):
        models = list(model) if isinstance(model, (list, tuple)) else [model] * config.n_envs
        if len(models) != config.n_envs:
            raise ValueError(f"got {len(models)} models for {config.n_envs} envs; pass one, or one per env")
        for m in models:
            if not isinstance(m, mujoco.MjModel):
                raise TypeError(f"model must be a mujoco.MjModel, got {type(m).__name__}")
            if (m.nq, m.nv, m.nu) != (models[0].nq, models[0].nv, models[0].nu):
                raise ValueError("all env models must have the same nq, nv and nu")
        model = models[0]
        #: the hand in the scene (its description names the joints, tips and motors read here)
        self.hand = hand_description(hand)
        self.config = config
        self.n = config.n_envs
        self.base_model = model
        #: the un-randomized model of each env (envs may hold different objects)
        self.base_models = models
        #: each env's own model; edits take effect at the next step/set_state call
        self.models = [copy.deepcopy(m) for m in models]
        self.nq, self.nv, self.nu = model.nq, model.nv, model.nu
        self.dt = model.opt.timestep
        self.rng = np.random.default_rng(config.seed)
        self.control_fn: Callable[[BatchSim], np.ndarray] | None = None
        #: wall seconds spent in MuJoCo's batch calls ("physics") and in :attr:`control_fn` ("hook") since
        #: construction, for the training benchmark's split of a rollout (two clock reads per call)
        self.seconds: dict[str, float] = {"physics": 0.0, "hook": 0.0}
        # One persistent MjData per env, stepped by MuJoCo's C++ thread pool: a physics step of all envs
        # is one call per group, so no Python runs per env and the GIL is not handed back and forth.
        self._groups = _layout_groups(models, config.n_threads)
        self._group_of = np.zeros(self.n, dtype=int)
        for k, g in enumerate(self._groups):
            self._group_of[g.ids] = k
        self._index_model(model)
        self.qpos = np.zeros((self.n, self.nq))
        self.qvel = np.zeros((self.n, self.nv))
        self.ctrl = np.zeros((self.n, self.nu))
        self.time = np.zeros(self.n)
        self._site_xpos = np.zeros((self.n, model.nsite, 3))
        self._sensordata = np.zeros((self.n, model.nsensordata))
        # one extra all-zero row (index njnt) that padded finger joints gather from
        self._zero_row = model.njnt
        self._xaxis = np.zeros((self.n, model.njnt + 1, 3))
        self._xanchor = np.zeros((self.n, model.njnt + 1, 3))
        self._plans: dict[tuple[str, ...], _ReadoutPlan] = {}
        self.randomize(np.arange(self.n))
        for g in self._groups:
            g.batch.set_models([self.models[i] for i in g.ids])
            g.batch.reset()
            self._pull(g)

    # ---- model indexing -------------------------------------------------------------------------
    def _index_model(self, m: mujoco.MjModel) -> None:
        hand = self.hand
        nf, nj = len(hand.fingers), hand.max_finger_joints
        self._jnt_ids = np.array([m.joint(hand.joint_name(j)).id for j in hand.joints])
        self.hand_qpos_adr = m.jnt_qposadr[self._jnt_ids]
        self.hand_dof_adr = m.jnt_dofadr[self._jnt_ids]
        self.actuator_ids = np.array([m.actuator(hand.actuator_name(j)).id for j in hand.joints])
        if self.nu != len(hand.joints):
            raise ValueError(f"scene has {self.nu} actuators, expected {len(hand.joints)} hand motors")
        self.torque_limit = m.actuator_ctrlrange[self.actuator_ids, 1].copy()
        # finger_joint_index[f, k] indexes HAND_JOINTS (or -1 for padding)
        self.finger_joint_index = -np.ones((nf, nj), dtype=int)
        for fi, f in enumerate(hand.fingers):
            for k, j in enumerate(hand.finger_joints[f]):
                self.finger_joint_index[fi, k] = hand.joints.index(j)
        self.joint_mask_all = self.finger_joint_index >= 0
        self._tip_site_ids = np.array([m.site(hand.tip_sites[f]).id for f in hand.fingers])
        self.obj_body = m.body(C.OBJECT_BODY).id if _has(m.body, C.OBJECT_BODY) else -1
        if self.obj_body >= 0:
            jid = m.joint(C.OBJECT_JOINT).id
            self.obj_qpos_adr = int(m.jnt_qposadr[jid])
            self.obj_dof_adr = int(m.jnt_dofadr[jid])
            self.obj_geom = m.geom(C.OBJECT_GEOM).id
        self.jnt_range = m.jnt_range[self._jnt_ids].copy()
        # sensordata address of each finger's contact sensor (found, then the normal), -1 if the scene has none
        self._contact_adr = np.full(len(hand.fingers), -1, dtype=int)
        for fi, f in enumerate(hand.fingers):
            name = TIP_CONTACT_SENSOR.format(finger=f)
            if _has(m.sensor, name):
                self._contact_adr[fi] = m.sensor(name).adr[0]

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
        """Rest posture (len(idx), hand joints) of the passive joint springs of envs ``idx``."""
        idx = self._check_idx(idx)
        hand_q = np.asarray(hand_q, dtype=float).reshape(len(idx), len(self.hand.joints))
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
        self._sync_models()
        for g, rows, local in self._split(idx):
            g.batch.reset(local, stage=_STAGE_NONE)
            g.qpos[local] = qpos[rows]
            g.qvel[local] = qvel[rows]
            g.ctrl[local] = 0.0
            g.batch.forward(local)
            self._pull(g)
        self.ctrl[idx] = 0.0

    #: the model fields that :meth:`randomize` and :meth:`set_spring_reference` write per env: what a
    #: snapshot carries besides the simulations' state rows
    PER_ENV_MODEL_FIELDS: tuple[str, ...] = ("dof_frictionloss", "dof_damping", "jnt_stiffness", "geom_friction",
                                             "body_mass", "body_inertia", "qpos_spring")

    def state_dict(self) -> dict[str, Any]:
        """Copies of everything that changes while the envs run: each simulation's mjSTATE_INTEGRATION row
        (the solver's warm start included), the per-env model fields (:attr:`PER_ENV_MODEL_FIELDS`), the
        held controls and the randomization stream. :meth:`load_state_dict` of it continues bit for bit."""
        return {
            "rows": [g.batch.state.copy() for g in self._groups],
            "models": {f: np.stack([getattr(m, f).copy() for m in self.models]) for f in self.PER_ENV_MODEL_FIELDS},
            "ctrl": self.ctrl.copy(),
            "rng": copy.deepcopy(self.rng.bit_generator.state),
        }

    def check_state_dict(self, state: dict[str, Any]) -> None:
        """Raise ValueError, naming the first mismatch, unless ``state`` is a :meth:`state_dict` of these envs."""
        if not isinstance(state, dict) or set(state) != {"rows", "models", "ctrl", "rng"}:
            raise ValueError("not a BatchSim state: it needs exactly the keys rows, models, ctrl, rng")
        rows = state["rows"]
        if len(rows) != len(self._groups) or any(np.shape(r) != g.batch.state.shape for r, g in zip(rows, self._groups)):
            raise ValueError(f"the state's simulation rows {[np.shape(r) for r in rows]} do not fit these envs' "
                             f"{[g.batch.state.shape for g in self._groups]}")
        if set(state["models"]) != set(self.PER_ENV_MODEL_FIELDS):
            raise ValueError(f"the state's model fields {sorted(state['models'])} are not "
                             f"{sorted(self.PER_ENV_MODEL_FIELDS)}")
        for f, v in state["models"].items():
            if np.shape(v) != (self.n,) + getattr(self.models[0], f).shape:
                raise ValueError(f"the state's model field {f} has shape {np.shape(v)}, these envs need "
                                 f"{(self.n,) + getattr(self.models[0], f).shape}")
        if np.shape(state["ctrl"]) != self.ctrl.shape:
            raise ValueError(f"the state's ctrl has shape {np.shape(state['ctrl'])}, not {self.ctrl.shape}")

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Put every env back in a :meth:`state_dict`'s state, with the kinematics the readouts use."""
        self.check_state_dict(state)
        for f, v in state["models"].items():
            for m, row in zip(self.models, v):
                getattr(m, f)[...] = row
        self._sync_models()
        for g, rows in zip(self._groups, state["rows"]):
            g.batch.state[...] = rows
            # the stages a step ends with (mjSTAGE_VEL), from which a persistent batch's next step goes on
            g.batch.forward(stage=_STAGE_VEL)
            self._pull(g)
        self.ctrl[...] = state["ctrl"]
        self.rng.bit_generator.state = copy.deepcopy(state["rng"])

    def get_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of qpos (N, nq) and qvel (N, nv)."""
        return self.qpos.copy(), self.qvel.copy()

    def full_state(self) -> np.ndarray:
        """Full physics state (N, nstate) in MuJoCo's mjSTATE_FULLPHYSICS layout (for mujoco.rollout)."""
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        size = mujoco.mj_stateSize(self.base_model, spec)
        out = np.zeros((self.n, size))
        for i in range(self.n):
            mujoco.mj_getState(self.models[i], self.data(i), out[i], spec)
        return out

    def layout_groups(self) -> list[np.ndarray]:
        """The env ids of each group of envs whose models give MjData one layout (stepped together)."""
        return [g.ids.copy() for g in self._groups]

    def data(self, i: int) -> mujoco.MjData:
        """A copy of env ``i``'s MjData after its last step: state, kinematics, contacts."""
        i = int(self._check_idx(i)[0])
        g = self._groups[self._group_of[i]]
        return g.batch.get_data(int(np.searchsorted(g.ids, i)))

    def set_object_force(self, force: np.ndarray) -> None:
        """External force (N, 3) in newtons on the object's centre of mass, held until changed."""
        force = np.asarray(force, dtype=float)
        if force.shape != (self.n, 3) or not np.isfinite(force).all():
            raise ValueError(f"object force must be finite with shape ({self.n}, 3), got {force.shape}")
        for g in self._groups:
            g.xfrc[:, self.obj_body, :3] = force[g.ids]

    # ---- stepping -------------------------------------------------------------------------------
    def _sync_models(self) -> None:
        # the batch reads each env's MjModel; setting them again picks up edits made since (~40 µs)
        for g in self._groups:
            g.batch.set_models([self.models[i] for i in g.ids])

    def _split(self, idx: np.ndarray):
        """(group, rows of idx, the group's local indices) for every group that ``idx`` touches."""
        which = self._group_of[idx]
        for k in np.unique(which):
            rows = np.flatnonzero(which == k)
            g = self._groups[k]
            yield g, rows, np.searchsorted(g.ids, idx[rows])

    def _pull(self, g: _Group) -> None:
        """Copy a group's state and the kinematics the readouts use into the (N, ...) arrays."""
        self.qpos[g.ids] = g.qpos
        self.qvel[g.ids] = g.qvel
        self.time[g.ids] = g.time
        self._site_xpos[g.ids] = g.site_xpos
        if g.sensordata is not None:
            self._sensordata[g.ids] = g.sensordata
        self._xaxis[g.ids, : self._zero_row] = g.xaxis
        self._xanchor[g.ids, : self._zero_row] = g.xanchor

    def _advance(self, nsteps: int) -> None:
        t0 = time.perf_counter()
        for g in self._groups:
            g.ctrl[:] = self.ctrl[g.ids]
            # stage VEL: kinematics of the new state, for readouts and hooks; a persistent batch starts
            # its next step from these stages, so this costs nothing extra.
            g.batch.step(nstep=nsteps, stage=_STAGE_VEL)
            self._pull(g)
        self.seconds["physics"] += time.perf_counter() - t0

    def step(self, nsteps: int = 1, ctrl: np.ndarray | None = None) -> None:
        """Advance every env by ``nsteps`` physics steps.

        With :attr:`control_fn` set, it is called before each physics step and its torques (clipped to
        the motor limits) are applied; ``ctrl`` must then be None. Otherwise ``ctrl`` (N, nu) torques,
        or the previous control, are held over all substeps.
        """
        if not isinstance(nsteps, (int, np.integer)) or nsteps < 1:
            raise ValueError(f"nsteps must be a positive integer, got {nsteps}")
        self._sync_models()
        if self.control_fn is not None:
            if ctrl is not None:
                raise ValueError("pass ctrl or set control_fn, not both")
            for _ in range(nsteps):
                t0 = time.perf_counter()
                u = self.control_fn(self)
                self.seconds["hook"] += time.perf_counter() - t0
                self.set_ctrl(u)
                self._advance(1)
            return
        if ctrl is not None:
            self.set_ctrl(ctrl)
        self._advance(int(nsteps))

    def set_ctrl(self, ctrl: np.ndarray) -> None:
        """Motor torques (N, nu) in N·m, clipped to the motor limits; NaN is an error."""
        ctrl = np.asarray(ctrl, dtype=float)
        if ctrl.shape != (self.n, self.nu):
            raise ValueError(f"ctrl must have shape ({self.n}, {self.nu}), got {ctrl.shape}")
        if not np.isfinite(ctrl).all():
            raise ValueError("ctrl contains NaN or inf")
        self.ctrl[:] = np.clip(ctrl, -self.torque_limit, self.torque_limit)

    # ---- readouts -------------------------------------------------------------------------------
    def finger_indices(self, fingers: tuple[str, ...]) -> np.ndarray:
        fingers = self.hand.check_fingers(fingers)
        return np.array([self.hand.fingers.index(f) for f in fingers])

    def finger_torque_limits(self, fingers: tuple[str, ...]) -> np.ndarray:
        """(F, n) motor torque limits of each finger's joints, N·m, in :meth:`readout`'s padded joint layout
        (0 for padding): the bound the simulator clips commanded torques to."""
        p = self._plan(tuple(fingers))
        jidx = self.finger_joint_index[self.finger_indices(fingers)]
        return np.where(p.mask, self.torque_limit[np.where(p.mask, jidx, 0)], 0.0)

    def _plan(self, fingers: tuple[str, ...]) -> _ReadoutPlan:
        """Gather indices of a finger set, computed once: readouts run at every physics step."""
        plan = self._plans.get(fingers)
        if plan is None:
            fi = self.finger_indices(fingers)
            jidx = self.finger_joint_index[fi]  # (F, n)
            mask = jidx >= 0
            safe = np.where(mask, jidx, 0)
            # padded joints point at the extra all-zero row of the kinematics arrays: their Jacobian
            # columns come out exactly zero with no mask multiply
            jnt = np.where(mask, self._jnt_ids[safe], self._zero_row)
            plan = _ReadoutPlan(tuple(fingers), self._tip_site_ids[fi], jnt, mask, self.hand_qpos_adr[safe],
                                self.hand_dof_adr[safe], self.actuator_ids[jidx[mask]])
            self._plans[plan.fingers] = plan
        return plan

    def readout(self, fingers: tuple[str, ...] | None = None) -> HandReadout:
        """Tip positions, Jacobians, joint states and object pose of the current state of all envs, for
        ``fingers`` (default: every finger of the hand)."""
        p = self._plan(self.hand.fingers if fingers is None else tuple(fingers))
        tips = self._site_xpos[:, p.tip_sites]  # (N, F, 3)
        axis = self._xaxis[:, p.jnt]  # (N, F, n, 3)
        r = tips[:, :, None, :] - self._xanchor[:, p.jnt]
        # hinge joint: dX_tip/dq = axis x (X_tip - anchor), exactly what mj_jacSite computes
        J = np.empty(axis.shape[:3] + (3,))
        a0, a1, a2 = axis[..., 0], axis[..., 1], axis[..., 2]
        r0, r1, r2 = r[..., 0], r[..., 1], r[..., 2]
        np.subtract(a1 * r2, a2 * r1, out=J[..., 0])
        np.subtract(a2 * r0, a0 * r2, out=J[..., 1])
        np.subtract(a0 * r1, a1 * r0, out=J[..., 2])
        J = np.swapaxes(J, -1, -2)  # (N, F, 3, n)
        q = self.qpos[:, p.qadr] * p.mask
        qd = self.qvel[:, p.dadr] * p.mask
        if self.obj_body >= 0:
            obj_pos = self.qpos[:, self.obj_qpos_adr:self.obj_qpos_adr + 3].copy()
            obj_quat = self.qpos[:, self.obj_qpos_adr + 3:self.obj_qpos_adr + 7].copy()
        else:
            obj_pos, obj_quat = np.zeros((self.n, 3)), np.tile([1.0, 0, 0, 0], (self.n, 1))
        return HandReadout(p.fingers, q, qd, tips, J, p.mask, obj_pos, obj_quat, quat_to_mat(obj_quat))

    @property
    def has_tip_contacts(self) -> bool:
        """Whether the scene has the fingertip contact sensors that :meth:`tip_contacts` reads."""
        return bool((self._contact_adr >= 0).all())

    def tip_contacts(self, fingers: tuple[str, ...] | None = None) -> TipContacts:
        """Fingertip contact sensing of the current state of all envs (one gather, no loop over envs).

        Raises ValueError for a scene built without the sensors (:func:`tsigl.objects.build_scene` adds them).
        """
        fingers = self.hand.fingers if fingers is None else tuple(fingers)
        fi = self.finger_indices(fingers)
        adr = self._contact_adr[fi]
        if (adr < 0).any():
            raise ValueError("this scene has no fingertip contact sensors; build it with tsigl.objects.build_scene")
        found = self._sensordata[:, adr] > 0  # (N, F)
        normal = self._sensordata[:, adr[:, None] + np.arange(1, 4)]  # (N, F, 3)
        return TipContacts(tuple(fingers), found, np.where(found[..., None], normal, 0.0))

    def torques_to_ctrl(self, fingers: tuple[str, ...], u: np.ndarray) -> np.ndarray:
        """Scatter per-finger torques (N, F, n) into the actuator vector (N, nu); other joints get 0."""
        p = self._plan(tuple(fingers))
        out = np.zeros((self.n, self.nu))
        out[:, p.actuators] = u[:, p.mask]
        return out

    def close(self) -> None:
        """Release the thread pools and the per-env data."""
        self._groups = []


class _Group:
    """Envs whose models give MjData one layout, simulated by one persistent :class:`mujoco.batch.Batch`."""

    def __init__(self, ids: np.ndarray, model: mujoco.MjModel, threads: int):
        self.ids = ids
        self.batch = b = mjbatch.Batch(model, len(ids), nthread=min(threads, len(ids)), persistent=True)
        self.qpos, self.qvel, self.ctrl, self.time = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl"), b.bind("time")
        self.xfrc = b.bind("xfrc_applied")
        self.site_xpos, self.xaxis, self.xanchor = b.bind("site_xpos"), b.bind("xaxis"), b.bind("xanchor")
        # the fingertip contact sensors (position stage: current after every step with stage VEL)
        self.sensordata = b.bind("sensordata") if model.nsensordata else None


def _layout_groups(models: list[mujoco.MjModel], threads: int) -> list[_Group]:
    """Group envs by MjData layout: a batch needs one layout, and mesh objects change it."""
    keys: dict[tuple[int, int], list[int]] = {}
    seen: dict[int, tuple[int, int]] = {}
    for i, m in enumerate(models):
        if id(m) not in seen:
            d = mujoco.MjData(m)
            seen[id(m)] = (d.nbuffer, d.narena)
        keys.setdefault(seen[id(m)], []).append(i)
    return [_Group(np.array(ids), models[ids[0]], threads) for ids in keys.values()]


def _has(getter, name: str) -> bool:
    try:
        getter(name)
        return True
    except KeyError:
        return False
