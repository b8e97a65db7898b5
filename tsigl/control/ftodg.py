r"""FTODG: fingers-thumb opposability-based dynamic grasping (paper §3.1), as pure batched numpy.

Every function works on a batch of ``N`` environments with ``F`` fingers in contact. Per-finger joint
arrays are zero-padded to ``n`` columns (the finger with the most joints; 5 on the Shadow Hand), so one
array holds all fingers:

- ``tips``  (N, F, 3)    fingertip positions :math:`X_i`, world frame, m;
- ``J``     (N, F, 3, n) translational Jacobian of tip ``i`` w.r.t. finger ``i``'s own joints (m/rad),
  padded columns zero;
- ``qd``    (N, F, n)    joint velocities, rad/s, padded entries ignored;
- torques   (N, F, n)    N·m, padded entries exactly 0.

The controller (equation numbers are the paper's):

.. math::

    X_{VF} &= \sum_i f_{d,i} X_i / \sum_i f_{d,i}                                          \quad (1)\\
    u_{stable,i} &= f_{d,i} J_i^T (X_{VF} - X_i) - \mathrm{diag}(C_i)\,\dot q_i              \quad (2)\\
    u_i &= u_{stable,i} + u_{pos,i} + u_{ori,i}                                              \quad (3)\\
    e_{pos} &= X_d + [X_{VF} - X_{obj}] - X_{VF}                                             \quad (4)\\
    u_{pos,i} &= J_i^T \mathrm{diag}(P_i)\, e_{pos}                                          \quad (5)\\
    [r_{dx}\ r_{dy}\ r_{dz}] &= R_d\,[R_{obj}^{-1} R_{VF}]                                   \quad (6)\\
    \omega = e_{ori}\hat\omega &= \textstyle\sum_k r_{VF,k} \times r_{d,k}
        = \omega_n + \omega_t                                                                \quad (7)\\
    l_{n,i} &= (X_{VF} - X_i)/\lVert X_{VF} - X_i\rVert                                      \quad (8)\\
    l_{t,i} &= s\,(l_{n,i}\cdot s)/\lVert s\rVert^2,\quad s = r_z \times \omega_t            \quad (9)\\
    u_{ori,i} &= J_i^T [\mathrm{diag}(O_{n,i})(l_{n,i}\times\omega_n)
                 + \mathrm{diag}(O_{t,i})(l_{t,i}\times\omega_t)]                            \quad (10)

Bracketed terms are used only when the object pose is sensed (else 0 / the identity).

(9) is not the paper's ``l_t = [ω̂_n×] ω̂_t`` (one direction shared by all fingers, which cannot make a
moment about ω̂_t); it is the per-finger moment arm of the EPFL LASA implementation of Tahara's
attitude control (Li, Yin, Tahara and Billard, ICRA 2014; ``AllegroHandObjImpController.cpp``). With it,
the tangential fingertip forces are
``F_t,i = -O e_t (l_n,i·ŝ) r_z``: fingers on the two sides of the axis ω̂_t push in opposite
directions along the VF normal, and the net moment about X_VF has a positive component along ω_t (it
is exactly parallel to ω_t for a symmetric grasp, approximately otherwise).

R_VF follows the same LASA code: with ``x1, x2, x3`` the tips of ``vf_frame_fingers`` (default ff, mf,
th), ``r_x = (x3 − x1)/‖·‖``, ``r_z = normalize((x2 − x1) × r_x)`` flipped to point away from the palm,
``r_y = r_z × r_x``.

The orientation error (7) equals ``2 sin θ · a`` in world coordinates when the target VF orientation is
``Rot(a, θ) R_VF``; rotating the VF by a small step about +ω reduces it.

The orientation terms (6)-(10) are in :mod:`tsigl.control.ftodg_orientation` and the shape checks in
:mod:`tsigl.control._batch`; this module re-exports their names.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from tsigl.control._batch import (  # noqa: F401  (re-exported: cross3 and tip_forces_to_torques are public)
    _check_J,
    _check_tips,
    _finger_weights,
    _gain_batch,
    _rot_batch,
    _vec3_batch,
    cross3,
    tip_forces_to_torques,
)
from tsigl.control.ftodg_orientation import (  # noqa: F401  (re-exported: equations (6)-(10))
    TANGENT_EPS,
    TINY_LENGTH,
    NormalTangentSplit,
    _split,
    _tangent_arms,
    _unit_arms,
    _vex_asym,
    _vf_orientation,
    moment_arms,
    normal_moment_arms,
    orientation_error,
    orientation_tip_forces,
    split_normal_tangent,
    u_ori,
    vf_orientation,
)
from tsigl.control._xp import namespace
from tsigl.hand.constants import FINGERS  # noqa: F401  (re-exported: the Shadow Hand's names, tsigl's defaults)


# --------------------------------------------------------------------------------------------------
# (1)-(2): virtual frame and stable grasp
# --------------------------------------------------------------------------------------------------
def virtual_frame_position(tips: np.ndarray, f_d: float | np.ndarray) -> np.ndarray:
    """Eq. (1): ``X_VF = Σ f_d,i X_i / Σ f_d,i``.

    tips (N, F, 3) m; f_d scalar, (F,) or (N, F) N/m, positive. Returns (N, 3) m.
    """
    xp = namespace(tips, f_d)
    tips = _check_tips(tips, xp=xp)
    N, F, _ = tips.shape
    w = _finger_weights(f_d, N, F, xp=xp)
    return xp.einsum("nf,nfk->nk", w, tips) / w.sum(axis=1)[:, None]


def stable_tip_forces(
    tips: np.ndarray, f_d: float | np.ndarray, x_vf: np.ndarray | None = None
) -> np.ndarray:
    """Force/torque-equilibrium fingertip forces ``f_d,i (X_VF − X_i)`` (first term of eq. 2).

    tips (N, F, 3) m; f_d scalar, (F,) or (N, F) N/m; x_vf (N, 3) m, computed by eq. (1) if None.
    Returns (N, F, 3) N. Their sum over fingers is 0 and so is their moment about X_VF.
    """
    xp = namespace(tips, f_d, x_vf)
    tips = _check_tips(tips, xp=xp)
    N, F, _ = tips.shape
    w = _finger_weights(f_d, N, F, xp=xp)
    if x_vf is None:
        x_vf = xp.einsum("nf,nfk->nk", w, tips) / w.sum(axis=1)[:, None]
    else:
        x_vf = _vec3_batch(x_vf, N, "x_vf", xp=xp)
    return w[..., None] * (x_vf[:, None, :] - tips)


def damping_torques(
    qd: np.ndarray, damping: float | np.ndarray, joint_mask: np.ndarray | None = None
) -> np.ndarray:
    """``diag(C_i) q̇_i`` (second term of eq. 2, without its minus sign), padded joints zeroed.

    qd (N, F, n) rad/s; damping N·m·s/rad: scalar, (F,) per finger, (F, n) or (N, F, n) per joint
    (a 1-D array always means per finger); joint_mask (F, n) bool, True for real joints.
    Returns (N, F, n) N·m.
    """
    xp = namespace(qd, damping, joint_mask)
    qd = xp.asarray(qd, dtype=float)
    if qd.ndim != 3:
        raise ValueError(f"qd must have shape (N, F, n), got {qd.shape}")
    N, F, n = qd.shape
    C = xp.asarray(damping, dtype=float)
    if C.shape == (F,):
        C = C[:, None]
    elif not (C.ndim == 0 or C.shape == (F, n) or C.shape == (N, F, n)):
        raise ValueError(
            f"damping must be a scalar, (F,), (F, n) or (N, F, n) for qd {qd.shape}, got {C.shape}"
        )
    out = C * qd
    if joint_mask is not None:
        mask = xp.asarray(joint_mask, dtype=bool)
        if mask.shape != (F, n):
            raise ValueError(f"joint_mask must have shape (F, n) = ({F}, {n}), got {mask.shape}")
        out = xp.where(mask, out, 0.0)
    return out


def u_stable(
    J: np.ndarray,
    tips: np.ndarray,
    qd: np.ndarray,
    f_d: float | np.ndarray,
    damping: float | np.ndarray,
    joint_mask: np.ndarray | None = None,
) -> np.ndarray:
    """Eq. (2): ``u_stable,i = f_d,i J_iᵀ (X_VF − X_i) − diag(C_i) q̇_i``.

    J (N, F, 3, n) m/rad; tips (N, F, 3) m; qd (N, F, n) rad/s; f_d scalar/(F,)/(N, F) N/m;
    damping N·m·s/rad (see :func:`damping_torques`); joint_mask (F, n) bool or None (all joints real).
    Returns (N, F, n) N·m.
    """
    xp = namespace(J, tips, qd)
    tips = _check_tips(tips, xp=xp)
    N, F, _ = tips.shape
    J = _check_J(J, N, F, xp=xp)
    qd = xp.asarray(qd, dtype=float)
    if qd.shape != (N, F, J.shape[-1]):
        raise ValueError(f"qd must have shape (N, F, n) = {(N, F, J.shape[-1])}, got {qd.shape}")
    return tip_forces_to_torques(J, stable_tip_forces(tips, f_d)) - damping_torques(qd, damping, joint_mask)


# --------------------------------------------------------------------------------------------------
# (4)-(5): reposition
# --------------------------------------------------------------------------------------------------
def position_error(x_d: np.ndarray, x_vf: np.ndarray, x_obj: np.ndarray | None = None) -> np.ndarray:
    """Eq. (4): ``e_pos = X_d + (X_VF − X_obj) − X_VF``, the bracket only when ``x_obj`` is given.

    x_d (3,) or (N, 3) m; x_vf (N, 3) m; x_obj (N, 3) m or None (sensorless: ``e_pos = X_d − X_VF``).
    Returns (N, 3) m.
    """
    xp = namespace(x_vf, x_d, x_obj)
    x_vf = xp.asarray(x_vf, dtype=float)
    if x_vf.ndim != 2 or x_vf.shape[1] != 3:
        raise ValueError(f"x_vf must have shape (N, 3), got {x_vf.shape}")
    N = x_vf.shape[0]
    x_d = _vec3_batch(x_d, N, "x_d", xp=xp)
    if x_obj is None:
        return x_d - x_vf
    x_obj = _vec3_batch(x_obj, N, "x_obj", xp=xp)
    return x_d + (x_vf - x_obj) - x_vf


def position_tip_forces(P: np.ndarray, e_pos: np.ndarray) -> np.ndarray:
    """Reposition fingertip forces ``diag(P_i) e_pos``: P (N, F, 3) N/m, e_pos (N, 3) m -> (N, F, 3) N."""
    xp = namespace(P, e_pos)
    e_pos = xp.asarray(e_pos, dtype=float)
    if e_pos.ndim != 2 or e_pos.shape[1] != 3:
        raise ValueError(f"e_pos must have shape (N, 3), got {e_pos.shape}")
    N = e_pos.shape[0]
    P = xp.asarray(P, dtype=float)
    if P.ndim != 3 or P.shape[0] != N or P.shape[2] != 3:
        raise ValueError(f"P must have shape (N, F, 3) with N = {N}, got {P.shape}")
    return P * e_pos[:, None, :]


def u_pos(J: np.ndarray, P: np.ndarray, e_pos: np.ndarray) -> np.ndarray:
    """Eq. (5): ``u_pos,i = J_iᵀ diag(P_i) e_pos``.

    J (N, F, 3, n) m/rad; P (N, F, 3) N/m; e_pos (N, 3) m. Returns (N, F, n) N·m.
    """
    forces = position_tip_forces(P, e_pos)
    J = _check_J(J, *forces.shape[:2], xp=namespace(J, P, e_pos))
    return tip_forces_to_torques(J, forces)



# --------------------------------------------------------------------------------------------------
# state, config and the whole controller
# --------------------------------------------------------------------------------------------------
def _finite_array(name: str, x: np.ndarray, xp=None) -> np.ndarray:
    xp = xp or namespace(x)
    x = xp.asarray(x, dtype=float)
    if not xp.all(xp.isfinite(x)):
        raise ValueError(f"{name} contains NaN or inf")
    return x


@dataclass(frozen=True)
class HandState:
    """Hand (and optionally object) readouts of N environments for F fingers in contact.

    Arrays are converted to float64 (joint_mask to bool) and validated on construction. Given a torch
    tensor among tips, J and qd, every array becomes a float64 tensor on that tensor's device, and the
    controller and the filter then compute in torch there; numpy arrays stay numpy.
    """

    tips: np.ndarray
    """(N, F, 3) fingertip positions X_i, world frame, m."""
    J: np.ndarray
    """(N, F, 3, n) translational tip Jacobians w.r.t. each finger's own joints, m/rad; columns of
    padded (absent) joints must be zero."""
    qd: np.ndarray
    """(N, F, n) joint velocities, rad/s (padded entries are ignored)."""
    joint_mask: np.ndarray | None = None
    """(F, n) bool, True for real joints, False for padding; None means all True."""
    obj_pos: np.ndarray | None = None
    """(N, 3) object position, world frame, m; only read when position sensing is on."""
    obj_rot: np.ndarray | None = None
    """(N, 3, 3) object rotation matrix (world from object); only read when orientation sensing is on."""

    def __post_init__(self) -> None:
        xp = namespace(self.tips, self.J, self.qd)
        tips = _finite_array("tips", self.tips, xp)
        if tips.ndim != 3 or tips.shape[-1] != 3:
            raise ValueError(f"tips must have shape (N, F, 3), got {tips.shape}")
        N, F, _ = tips.shape
        J = _finite_array("J", self.J, xp)
        if J.ndim != 4 or J.shape[:3] != (N, F, 3):
            raise ValueError(f"J must have shape (N, F, 3, n) = ({N}, {F}, 3, n), got {J.shape}")
        n = J.shape[3]
        qd = _finite_array("qd", self.qd, xp)
        if qd.shape != (N, F, n):
            raise ValueError(f"qd must have shape (N, F, n) = ({N}, {F}, {n}), got {qd.shape}")
        if self.joint_mask is None:
            mask = xp.ones((F, n), dtype=bool)
        else:
            raw = self.joint_mask if hasattr(self.joint_mask, "dtype") else np.asarray(self.joint_mask)
            if str(raw.dtype) not in ("bool", "torch.bool") or tuple(raw.shape) != (F, n):
                raise ValueError(
                    f"joint_mask must be a bool array of shape (F, n) = ({F}, {n}), "
                    f"got {raw.dtype} {tuple(raw.shape)}"
                )
            mask = xp.asarray(raw, dtype=bool)
            if xp.any(xp.swapaxes(J, 2, 3)[:, ~mask] != 0.0):
                raise ValueError("J has nonzero columns for joints that joint_mask marks as padding")
        object.__setattr__(self, "tips", tips)
        object.__setattr__(self, "J", J)
        object.__setattr__(self, "qd", qd)
        object.__setattr__(self, "joint_mask", mask)
        if self.obj_pos is not None:
            p = _finite_array("obj_pos", self.obj_pos, xp)
            if p.shape != (N, 3):
                raise ValueError(f"obj_pos must have shape (N, 3) = ({N}, 3), got {p.shape}")
            object.__setattr__(self, "obj_pos", p)
        if self.obj_rot is not None:
            R = _finite_array("obj_rot", self.obj_rot, xp)
            if R.shape != (N, 3, 3):
                raise ValueError(f"obj_rot must have shape (N, 3, 3) = ({N}, 3, 3), got {R.shape}")
            object.__setattr__(self, "obj_rot", R)

    @classmethod
    def trusted(cls, tips, J, qd, joint_mask, obj_pos=None, obj_rot=None) -> HandState:
        """Build without validation, for readouts that are correct by construction (the simulator's,
        float64 with the right shapes) in loops that run at every physics step, where the checks would
        cost as much as the controller. User-facing code should use the validating constructor."""
        self = object.__new__(cls)
        for name, value in (("tips", tips), ("J", J), ("qd", qd), ("joint_mask", joint_mask),
                            ("obj_pos", obj_pos), ("obj_rot", obj_rot)):
            object.__setattr__(self, name, value)
        return self

    @property
    def num_envs(self) -> int:
        """N."""
        return self.tips.shape[0]

    @property
    def num_fingers(self) -> int:
        """F."""
        return self.tips.shape[1]

    @property
    def num_joints(self) -> int:
        """n, the padded joints per finger."""
        return self.J.shape[3]


def _per_finger(name: str, value: float | tuple[float, ...], F: int) -> tuple[float, ...]:
    vals = tuple(float(v) for v in value) if isinstance(value, (tuple, list)) else (float(value),) * F
    if len(vals) != F:
        raise ValueError(f"{name} must be a scalar or have one value per finger ({F}), got {len(vals)}")
    if not all(np.isfinite(vals)):
        raise ValueError(f"{name} must be finite, got {value}")
    return vals


def _finger_names(names, what: str) -> tuple[str, ...]:
    """``names`` as a tuple of distinct non-empty strings, else a one-line ValueError naming ``what``."""
    if isinstance(names, str):
        raise ValueError(f"{what} must be a sequence of finger names, got the string {names!r}")
    names = tuple(names)
    if not all(isinstance(n, str) and n for n in names):
        raise ValueError(f"{what} must be non-empty strings, got {names}")
    if len(set(names)) != len(names):
        raise ValueError(f"repeated finger names in {what} {names}")
    return names


@dataclass(frozen=True)
class FTODGConfig:
    """Configuration of the FTODG controller (paper §3.1). Make variants with ``dataclasses.replace``."""

    fingers: tuple[str, ...] = ("th", "ff", "mf")
    """Fingers in contact, the set I (≥ 3 distinct names), in the order of the finger axis of every
    array. The names are labels only: tsigl's tasks use the Shadow Hand's (th, ff, mf, rf, lf; skills
    1-2 (th, ff, mf), skill 3 (th, ff, mf, rf)); another hand may name its fingers as it likes, and then
    names its :attr:`vf_frame_fingers` too."""
    f_d: float | tuple[float, ...] = 200.0
    """Stable-grasp stiffness f_d,i, N/m (scalar or one per finger), > 0. Also the weights of X_VF.
    Our choice (unpublished): 200 N/m held a 4.6 N, 0.67 s pulse in all six directions and 6.5-8.3 N
    ramps sideways on the gymnasium-robotics hand (a 50 g cylinder); torque limits do not bind up to ~400."""
    damping: float | tuple[float, ...] = 0.02
    """Joint damping C_i of eq. (2), N·m·s/rad (scalar or one per finger, same for all its joints), ≥ 0.
    Our choice (unpublished): 0.02, the value the first grasp measurements on this hand used; up to 0.3 was
    stable there and cut the sinking under gravity about threefold."""
    sense_object_position: bool = False
    """Use the sensed object position in e_pos (eq. 4); False = sensorless (VF only)."""
    sense_object_orientation: bool = False
    """Use the sensed object orientation in the orientation error (eq. 6); False = VF only."""
    vf_frame_fingers: tuple[str, str, str] = ("ff", "mf", "th")
    """The fingers (x1, x2, x3) whose tips define R_VF (LASA: ff, mf, th). Our choice for four fingers
    is the same triple: the ff-mf-th triangle is the widest and best-conditioned one that the
    three-finger skills also use, so R_VF means the same thing in every skill."""
    palm_normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """Direction the palm faces (palm -> object), world frame, unit-less; r_z of R_VF points along it.
    (0, 0, 1) for the gymnasium-robotics hand."""

    def __post_init__(self) -> None:
        fingers = _finger_names(self.fingers, "fingers")
        if len(fingers) < 3:
            raise ValueError(f"FTODG needs at least 3 fingers in contact, got {fingers}")
        object.__setattr__(self, "fingers", fingers)
        F = len(fingers)
        f_d = _per_finger("f_d", self.f_d, F)
        if min(f_d) <= 0.0:
            raise ValueError(f"f_d must be > 0 N/m, got {self.f_d}")
        damping = _per_finger("damping", self.damping, F)
        if min(damping) < 0.0:
            raise ValueError(f"damping must be >= 0 N·m·s/rad, got {self.damping}")
        frame = _finger_names(self.vf_frame_fingers, "vf_frame_fingers")
        if len(frame) != 3:
            raise ValueError(f"vf_frame_fingers must name 3 distinct fingers, got {frame}")
        missing = [f for f in frame if f not in fingers]
        if missing:
            raise ValueError(f"vf_frame_fingers {missing} are not in fingers {fingers}; name the three fingers "
                             f"whose tips define R_VF (x1, x2, x3), e.g. vf_frame_fingers={fingers[1:3] + fingers[:1]}")
        object.__setattr__(self, "vf_frame_fingers", frame)
        pn = tuple(float(v) for v in self.palm_normal)
        if len(pn) != 3 or not np.all(np.isfinite(pn)) or np.linalg.norm(pn) == 0.0:
            raise ValueError(f"palm_normal must be a finite nonzero 3-vector, got {self.palm_normal}")
        object.__setattr__(self, "palm_normal", pn)
        if isinstance(self.f_d, list):
            object.__setattr__(self, "f_d", tuple(self.f_d))
        if isinstance(self.damping, list):
            object.__setattr__(self, "damping", tuple(self.damping))

    @property
    def num_fingers(self) -> int:
        """F = len(fingers)."""
        return len(self.fingers)

    @cached_property
    def f_d_array(self) -> np.ndarray:
        """(F,) f_d per finger, N/m."""
        return np.array(_per_finger("f_d", self.f_d, self.num_fingers))

    @cached_property
    def damping_array(self) -> np.ndarray:
        """(F,) damping per finger, N·m·s/rad."""
        return np.array(_per_finger("damping", self.damping, self.num_fingers))

    @cached_property
    def palm_normal_array(self) -> np.ndarray:
        """(3,) palm_normal as an array."""
        return np.array(self.palm_normal)

    @cached_property
    def frame_idx(self) -> tuple[int, int, int]:
        """Indices of vf_frame_fingers in fingers."""
        return tuple(self.fingers.index(f) for f in self.vf_frame_fingers)  # type: ignore[return-value]


@dataclass(frozen=True)
class FTODGTerms:
    """Everything of FTODG that does not depend on the RL gains, for one control step.

    Computed once by :func:`ftodg_terms`; reused by the CBF rows and by :func:`ftodg_apply`.
    """

    x_vf: np.ndarray  #: (N, 3) X_VF, m
    l_n: np.ndarray  #: (N, F, 3) unit normal moment arms (X_VF − X_i)/‖·‖, eq. (8)
    f_stable: np.ndarray  #: (N, F, 3) equilibrium tip forces f_d,i (X_VF − X_i), N
    u_stable: np.ndarray  #: (N, F, n) eq. (2), N·m
    e_pos: np.ndarray | None = None  #: (N, 3) eq. (4), m; None without x_d
    #: (N, 3, 3) R_VF = [r_x r_y r_z]; None without R_d. Only reorientation needs the frame, and
    #: reposition must keep working when the frame tips happen to line up (R_VF is undefined there).
    R_vf: np.ndarray | None = None
    omega: np.ndarray | None = None  #: (N, 3) eq. (7); None without R_d
    omega_n: np.ndarray | None = None  #: (N, 3) normal part of omega
    omega_t: np.ndarray | None = None  #: (N, 3) tangential part of omega
    e_n: np.ndarray | None = None  #: (N,) ‖omega_n‖
    e_t: np.ndarray | None = None  #: (N,) ‖omega_t‖
    l_t: np.ndarray | None = None  #: (N, F, 3) tangential moment arms, eq. (9)


@dataclass(frozen=True)
class FTODGResult:
    """Torques of one control step and their parts; ``terms`` holds the intermediates."""

    u: np.ndarray  #: (N, F, n) total torques, eq. (3), N·m
    u_stable: np.ndarray  #: (N, F, n)
    u_pos: np.ndarray | None  #: (N, F, n) or None when no reposition gains were given
    u_ori: np.ndarray | None  #: (N, F, n) or None when no reorientation gains were given
    terms: FTODGTerms

    @property
    def x_vf(self) -> np.ndarray:
        return self.terms.x_vf

    @property
    def R_vf(self) -> np.ndarray | None:
        return self.terms.R_vf

    @property
    def e_pos(self) -> np.ndarray | None:
        return self.terms.e_pos

    @property
    def omega(self) -> np.ndarray | None:
        return self.terms.omega

    @property
    def omega_n(self) -> np.ndarray | None:
        return self.terms.omega_n

    @property
    def omega_t(self) -> np.ndarray | None:
        return self.terms.omega_t

    @property
    def l_n(self) -> np.ndarray:
        return self.terms.l_n

    @property
    def l_t(self) -> np.ndarray | None:
        return self.terms.l_t


def ftodg_terms(
    state: HandState, cfg: FTODGConfig, x_d: np.ndarray | None = None, R_d: np.ndarray | None = None
) -> FTODGTerms:
    """The gain-free part of FTODG: X_VF, l_n, u_stable, and the errors for the given goals.

    x_d (3,) or (N, 3) m goal position (gives e_pos); R_d (3, 3) or (N, 3, 3) goal orientation (gives
    R_VF, omega, its split and l_t; collinear frame tips then raise ValueError). Sensing follows
    ``cfg``; a sensing flag without the matching field in ``state`` raises ValueError.
    """
    if state.num_fingers != cfg.num_fingers:
        raise ValueError(f"state has {state.num_fingers} fingers but cfg.fingers = {cfg.fingers}")
    tips = state.tips
    xp = namespace(tips)
    w = cfg.f_d_array if xp is np else xp.asarray(cfg.f_d_array)
    x_vf = xp.einsum("f,nfk->nk", w / w.sum(), tips)
    d = x_vf[:, None, :] - tips
    f_stable = w[:, None] * d
    C = (cfg.damping_array if xp is np else xp.asarray(cfg.damping_array))[:, None] * state.joint_mask  # (F, n)
    u_st = xp.einsum("nfkj,nfk->nfj", state.J, f_stable) - C * state.qd
    l_n = _unit_arms(d)
    e_pos = None
    if x_d is not None:
        x_obj = None
        if cfg.sense_object_position:
            if state.obj_pos is None:
                raise ValueError("cfg.sense_object_position is on but state.obj_pos is None")
            x_obj = state.obj_pos
        e_pos = position_error(x_d, x_vf, x_obj)
    if R_d is None:
        return FTODGTerms(x_vf, l_n, f_stable, u_st, e_pos)
    i1, i2, i3 = cfg.frame_idx
    R_vf = _vf_orientation(tips[:, i1], tips[:, i2], tips[:, i3], cfg.palm_normal_array)
    R_obj = None
    if cfg.sense_object_orientation:
        if state.obj_rot is None:
            raise ValueError("cfg.sense_object_orientation is on but state.obj_rot is None")
        R_obj = state.obj_rot
    omega = orientation_error(R_vf, R_d, R_obj)
    r_z = R_vf[:, :, 2]
    omega_n, omega_t, e_n, e_t = _split(omega, r_z)
    l_t = _tangent_arms(l_n, r_z, omega_t)
    return FTODGTerms(x_vf, l_n, f_stable, u_st, e_pos, R_vf, omega, omega_n, omega_t, e_n, e_t, l_t)


def ftodg_apply(
    state: HandState,
    terms: FTODGTerms,
    P: np.ndarray | None = None,
    O_n: np.ndarray | None = None,
    O_t: np.ndarray | None = None,
) -> FTODGResult:
    """Eq. (3) from precomputed terms: ``u = u_stable + u_pos (P given) + u_ori (O_n, O_t given)``.

    P, O_n, O_t: (N, F, 3) or (F, 3) gains (N/m for P, N for O). P needs ``terms.e_pos`` and O needs
    ``terms.omega`` (pass x_d / R_d to :func:`ftodg_terms`); O_n and O_t go together.
    """
    N, F = state.num_envs, state.num_fingers
    xp = namespace(state.tips)
    u = terms.u_stable
    up = uo = None
    if P is not None:
        if terms.e_pos is None:
            raise ValueError("reposition gains P given but no goal x_d: terms.e_pos is None")
        up = tip_forces_to_torques(state.J, _gain_batch(P, N, F, "P", xp=xp) * terms.e_pos[:, None, :])
        u = u + up
    if (O_n is None) != (O_t is None):
        raise ValueError("O_n and O_t must be given together")
    if O_n is not None:
        if terms.omega is None:
            raise ValueError("reorientation gains O_n, O_t given but no goal R_d: terms.omega is None")
        f_n, f_t = orientation_tip_forces(_gain_batch(O_n, N, F, "O_n", xp=xp), _gain_batch(O_t, N, F, "O_t", xp=xp),
                                          terms.l_n, terms.l_t, terms.omega_n, terms.omega_t)
        uo = tip_forces_to_torques(state.J, f_n + f_t)
        u = u + uo
    return FTODGResult(u, terms.u_stable, up, uo, terms)


def ftodg_torques(
    state: HandState,
    cfg: FTODGConfig,
    P: np.ndarray | None = None,
    O_n: np.ndarray | None = None,
    O_t: np.ndarray | None = None,
    x_d: np.ndarray | None = None,
    R_d: np.ndarray | None = None,
) -> FTODGResult:
    """FTODG torques, eq. (3): :func:`ftodg_terms` then :func:`ftodg_apply`. See those for shapes."""
    if P is not None and x_d is None:
        raise ValueError("reposition gains P given without a goal position x_d")
    if (O_n is not None or O_t is not None) and R_d is None:
        raise ValueError("reorientation gains O_n/O_t given without a goal orientation R_d")
    return ftodg_apply(state, ftodg_terms(state, cfg, x_d, R_d), P, O_n, O_t)


__all__ = [
    "FINGERS",
    "TANGENT_EPS",
    "TINY_LENGTH",
    "FTODGConfig",
    "FTODGResult",
    "FTODGTerms",
    "HandState",
    "NormalTangentSplit",
    "cross3",
    "damping_torques",
    "ftodg_apply",
    "ftodg_terms",
    "ftodg_torques",
    "moment_arms",
    "normal_moment_arms",
    "orientation_error",
    "orientation_tip_forces",
    "position_error",
    "position_tip_forces",
    "split_normal_tangent",
    "stable_tip_forces",
    "tip_forces_to_torques",
    "u_ori",
    "u_pos",
    "u_stable",
    "vf_orientation",
    "virtual_frame_position",
]
