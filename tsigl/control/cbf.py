r"""CBF gain filter (paper §3.2-3.3): keep every fingertip's grasp force inside ``[F_min, F_max]``.

Static force model (14), with the pseudo-inverse of ``J_iᵀ`` (n×3):

.. math::  F_i = (J_i^T)^+ u_i(K)

Its scalar projection on the grasp direction ``d_i = (X_VF − X_i)/‖X_VF − X_i‖`` is affine in finger
``i``'s own gains ``k_i`` (G per finger):

.. math::  p_i = d_i \cdot F_i = a_i \cdot k_i + b_i,\qquad
           b_i = d_i\cdot (J_i^T)^+ u_{stable,i},\qquad
           a_{ij} = (M_i^T d_i)_j\, v_{ij},\quad M_i = (J_i^T)^+ J_i^T

with ``v_i = e_pos`` for reposition (``k_i = P_i``, G = 3) and
``v_i = [l_n,i × ω_n, l_t,i × ω_t]`` for reorientation (``k_i = [O_n,i, O_t,i]``, G = 6).
``M_i = I`` when J_i has rank 3; keeping it makes the rows exact for rank-deficient Jacobians too.

Barriers (11)-(12): ``h_min,i = p_i − F_min,i``, ``h_max,i = F_max,i − p_i``. The QP (16), with the
``ε ≥ 0`` we add (without it the linear slack cost drives ε negative, and the filter pulls every force to
the middle of the band)::

    min_{K, ε}  Σ h (K − K_RL)² + C_ε ε
    s.t.        F_min,i − ε ≤ a_i·k_i + b_i ≤ F_max,i + ε,   K_min ≤ K ≤ K_max,   ε ≥ 0

is solved by :func:`tsigl.control.cbf_qp.solve_cbf_qp`.

Our addition, off by default (``CBFConfig.friction_mu``): the band bounds each finger's normal force only,
and a grasp can slip while every band holds. With ``friction_mu = μ`` the filter also keeps the full
commanded force (:func:`grasp_force_model`, ``F_i = F0_i + C_i k_i``) inside a 4-face friction pyramid about
``d_i`` (:func:`friction_faces`): ``(μ d_i ± t_{1,2})·F_i ≥ −ε``, four more affine rows per finger, solved by
DAQP since they break the exact solver's two-rows-per-finger structure.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from tsigl.control._xp import is_torch, namespace
from tsigl.control.ftodg import FTODGConfig, FTODGTerms, HandState, cross3

#: Skill name -> gains per finger G.
GAINS_PER_FINGER: dict[str, int] = {"reposition": 3, "reorient": 6}
#: Skill name -> default upper gain limit K_max (our choice, unpublished; the tasks' default too,
#: :attr:`tsigl.tasks.settings.FilterSettings.k_max`, where the measurement behind it is): reposition P in N/m,
#: reorientation O in N per unit of ω (ω ≈ 2 sin θ). At 300 N/m and 5 N, the values first chosen here,
#: fixed-gain FTODG closed only ~40 % of a 1 cm goal error and reached 0.1 rad on some goals only.
DEFAULT_K_MAX: dict[str, float] = {"reposition": 2000.0, "reorient": 10.0}
SOLVER_METHODS: tuple[str, ...] = ("exact", "reference")
#: |K_CBF| above which the filter counts a gain as changed.
CHANGED_TOL: float = 1e-9


def _check_skill(skill: str) -> str:
    if skill not in GAINS_PER_FINGER:
        raise ValueError(f"unknown skill {skill!r}; valid skills: {', '.join(GAINS_PER_FINGER)}")
    return skill


#: Relative determinant ``det(J Jᵀ)/(tr(J Jᵀ)/3)³`` below which :func:`force_pinv` uses the SVD
#: pseudo-inverse instead of ``(J Jᵀ)⁻¹ J`` (about ``1/cond(J Jᵀ)``).
SINGULAR_REL_DET: float = 1e-10


def _inv3_sym(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(J Jᵀ)⁻¹`` in closed form, J (N, F, 3, n) -> ((N, F, 3, 3), bad (N, F) bool).

    ``bad`` marks (nearly) singular ``J Jᵀ`` (see :data:`SINGULAR_REL_DET`); their inverse is garbage.
    """
    xp = namespace(J)
    A = xp.matmul(J, xp.ascontiguousarray(xp.swapaxes(J, -1, -2)))
    r0, r1, r2 = A[..., 0, :], A[..., 1, :], A[..., 2, :]
    c12 = cross3(r1, r2)
    det = xp.einsum("nfk,nfk->nf", r0, c12)
    tr3 = (A[..., 0, 0] + A[..., 1, 1] + A[..., 2, 2]) / 3.0
    bad = ~(det > SINGULAR_REL_DET * tr3**3)
    # A is symmetric, so its inverse is [r1×r2, r2×r0, r0×r1] / det (rows or columns alike)
    inv = xp.stack((c12, cross3(r2, r0), cross3(r0, r1)), axis=-2) / xp.where(bad, 1.0, det)[..., None, None]
    return inv, bad


def _check_J4(J: np.ndarray) -> np.ndarray:
    J = namespace(J).asarray(J, dtype=float)
    if J.ndim != 4 or J.shape[2] != 3:
        raise ValueError(f"J must have shape (N, F, 3, n), got {J.shape}")
    return J


def force_pinv(J: np.ndarray) -> np.ndarray:
    """``(J_iᵀ)^+`` for every finger: J (N, F, 3, n) -> (N, F, 3, n).

    ``(J Jᵀ)⁻¹ J`` with a closed-form 3×3 inverse (zero-padded columns drop out); fingers whose
    ``J Jᵀ`` is (nearly) singular, see :data:`SINGULAR_REL_DET`, get the SVD pseudo-inverse instead.
    """
    J = _check_J4(J)
    inv, bad = _inv3_sym(J)
    out = inv @ J
    if bad.any():
        xp = namespace(J)
        out[bad] = xp.linalg.pinv(xp.swapaxes(J[bad], -1, -2))
    return out


def static_tip_forces(J: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Eq. (14): ``F_i = (J_iᵀ)^+ u_i``. J (N, F, 3, n) m/rad, u (N, F, n) N·m -> (N, F, 3) N."""
    xp = namespace(J, u)
    J = xp.asarray(J, dtype=float)
    u = xp.asarray(u, dtype=float)
    if J.ndim != 4 or tuple(u.shape) != tuple(J.shape[:2]) + tuple(J.shape[3:]):
        raise ValueError(f"u must have shape (N, F, n) matching J {tuple(J.shape)}, got {tuple(u.shape)}")
    return xp.matmul(force_pinv(J), u[..., None])[..., 0]


def _force_parts(state: HandState, terms: FTODGTerms, cfg: FTODGConfig | None, skill: str):
    """``(F0, M, v)`` of the commanded tip force ``F_i = F0_i + M_i (v_i ⊙ k_i)`` (gain j on axis j mod 3).

    F0 (N, F, 3) = (J_iᵀ)⁺ u_stable,i; M (N, F, 3, 3) the projector (J_iᵀ)⁺ J_iᵀ, or None when every finger
    has rank 3 (M = I); v (N, F, G) the gains' direction factors (e_pos, or [l_n × ω_n, l_t × ω_t]).
    """
    _check_skill(skill)
    N, F = state.num_envs, state.num_fingers
    if cfg is not None and cfg.num_fingers != F:
        raise ValueError(f"state has {F} fingers but cfg.fingers = {cfg.fingers}")
    if terms.u_stable.shape != state.qd.shape:
        raise ValueError(f"terms.u_stable {terms.u_stable.shape} does not match state.qd {state.qd.shape}")
    J, u_st = state.J, terms.u_stable
    xp = namespace(J)
    # rank-3 J: (J^T)^+ = A^-1 J with A = J J^T symmetric, and M = I
    inv, bad = _inv3_sym(J)
    F0 = xp.einsum("nfkl,nfl->nfk", inv, xp.einsum("nfkj,nfj->nfk", J, u_st))
    M = None
    if bad.any():  # (nearly) singular fingers: the SVD pseudo-inverse and its projector M
        Jb = J[bad]
        pinv = xp.linalg.pinv(xp.swapaxes(Jb, -1, -2))  # (m, 3, n)
        F0[bad] = xp.einsum("mkj,mj->mk", pinv, u_st[bad])
        M = xp.copy(xp.broadcast_to(xp.eye(3), (N, F, 3, 3)))
        M[bad] = pinv @ xp.swapaxes(Jb, -1, -2)
    if skill == "reposition":
        if terms.e_pos is None:
            raise ValueError("skill 'reposition' needs terms.e_pos: pass x_d to ftodg_terms")
        v = xp.broadcast_to(terms.e_pos[:, None, :], (N, F, 3))
    else:
        if terms.omega is None or terms.l_t is None:
            raise ValueError("skill 'reorient' needs terms.omega: pass R_d to ftodg_terms")
        v = xp.concatenate((cross3(terms.l_n, terms.omega_n[:, None, :]),
                            cross3(terms.l_t, terms.omega_t[:, None, :])), axis=-1)
    assert v.shape == (N, F, GAINS_PER_FINGER[skill])
    return F0, M, v


def grasp_force_rows(
    state: HandState, terms: FTODGTerms, cfg: FTODGConfig | None, skill: str
) -> tuple[np.ndarray, np.ndarray]:
    """The affine model ``p_i = a_i·k_i + b_i`` of each finger's projected grasp force, in N.

    state, terms: the hand state and :func:`tsigl.control.ftodg.ftodg_terms` of this step (terms needs
    e_pos for "reposition", omega for "reorient"); cfg: the FTODG config, used to check the finger
    count (may be None); skill: "reposition" (k_i = P_i, G = 3) or "reorient" (k_i = [O_n,i, O_t,i],
    G = 6). Returns a (N, F, G) (N per gain unit) and b (N, F) N.
    """
    F0, M, v = _force_parts(state, terms, cfg, skill)
    xp = namespace(F0)
    d = terms.l_n  # (N, F, 3)
    c = d if M is None else xp.einsum("nfkl,nfk->nfl", M, d)  # M^T d
    a = c[..., xp.arange(v.shape[-1]) % 3] * v
    return a, xp.einsum("nfk,nfk->nf", d, F0)


def grasp_force_model(
    state: HandState, terms: FTODGTerms, cfg: FTODGConfig | None, skill: str
) -> tuple[np.ndarray, np.ndarray]:
    """The full commanded tip force as an affine function of the gains: ``F_i = F0_i + C_i k_i``, N.

    Arguments as :func:`grasp_force_rows`. Returns F0 (N, F, 3) and C (N, F, 3, G); ``d_i · F_i`` is
    :func:`grasp_force_rows`' ``p_i``.
    """
    F0, M, v = _force_parts(state, terms, cfg, skill)
    xp = namespace(F0)
    axis = xp.arange(v.shape[-1]) % 3
    N, F = v.shape[:2]
    cols = xp.broadcast_to(xp.eye(3)[:, axis], (N, F, 3, len(axis))) if M is None else M[..., axis]
    return F0, cols * v[:, :, None, :]


def friction_faces(d: np.ndarray, mu: float) -> np.ndarray:
    """(N, F, 4, 3) inward normals ``μ d ± t`` of a 4-face friction pyramid about the unit directions d.

    ``w · F ≥ 0`` for all four faces means ``|t_1·F|, |t_2·F| ≤ μ d·F``, with ``t_1, t_2`` an orthonormal
    basis of the plane normal to ``d``; such a force lies inside the friction cone of ``√2 μ``.
    """
    xp = namespace(d)
    d = xp.asarray(d, dtype=float)
    # a helper axis far from d, then Gram-Schmidt: t1 ⊥ d, t2 = d × t1
    helper = xp.zeros_like(d)
    helper[..., 0] = 1.0
    near_x = xp.abs(d[..., 0]) > 0.9
    helper[near_x] = xp.asarray((0.0, 1.0, 0.0))
    t1 = helper - xp.sum(helper * d, axis=-1, keepdims=True) * d
    t1 /= xp.linalg.norm(t1, axis=-1, keepdims=True)
    t2 = cross3(d, t1)
    md = mu * d
    return xp.stack((md + t1, md - t1, md + t2, md - t2), axis=-2)


def split_reorient_gains(K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, F, 6) reorientation gains -> (O_n, O_t), (N, F, 3) each."""
    K = K if is_torch(K) else np.asarray(K)
    if K.ndim != 3 or K.shape[-1] != 6:
        raise ValueError(f"reorientation gains must have shape (N, F, 6), got {K.shape}")
    return K[..., :3], K[..., 3:]


def _tuple_or_float(value: float | tuple[float, ...] | list[float]) -> float | tuple[float, ...]:
    if isinstance(value, (tuple, list)):
        return tuple(float(v) for v in value)
    return float(value)


@dataclass(frozen=True)
class CBFConfig:
    """Configuration of the CBF gain filter (paper eq. 16). Make variants with ``dataclasses.replace``."""

    skill: str = "reposition"
    """Which gains are filtered: "reposition" (P_i, 3 per finger) or "reorient" (O_n,i, O_t,i, 6)."""
    f_min: float | tuple[float, ...] = 1.0
    """Lowest projected grasp force F_min,i, N (scalar or one per finger). Our choice (unpublished):
    1 N, under the ~1.3 N contacts that held at f_d = 50 N/m and well under the ~4-6 N at 200 N/m."""
    f_max: float | tuple[float, ...] = 8.0
    """Highest projected grasp force F_max,i, N (scalar or one per finger). Our choice: 8 N, about what
    a finger's 0.72-0.9 N·m joints give at a 0.1 m lever."""
    k_min: float = 0.0
    """Lower gain limit K_min (same unit as the gains), ≥ 0. The paper's 0 keeps the QP feasible."""
    k_max: float | tuple[float, ...] | None = None
    """Upper gain limit K_max (scalar or one per gain of a finger, length G), > k_min; None means
    :data:`DEFAULT_K_MAX` of the skill (N/m for P, N for O)."""
    h: float | tuple[float, ...] | None = None
    """Diagonal QP weights H (scalar or one per gain, length G), > 0, in 1/(gain unit)²; None means
    1/K_max², so the cost is the squared change relative to the gain range and C_eps = 1e3 stays an
    exact penalty (multipliers are then O(1) per N of force)."""
    c_eps: float = 1e3
    """Slack cost C_ε, per N of barrier violation; large enough to act as an exact penalty."""
    method: str = "exact"
    """QP solver of :func:`tsigl.control.cbf_qp.solve_cbf_qp`: "exact" (structured) or "reference"."""
    friction_mu: float | None = None
    """Our addition, not the paper's; None (the paper's filter) turns it off. Also keep every commanded
    tip force inside a 4-face friction pyramid of this coefficient about the grasp direction d_i
    (:func:`friction_faces`), ``|t·F_i| ≤ μ d_i·F_i`` with the same slack ε. The band alone bounds the
    normal force only, and measured drops under the paper's filter came with tangential/normal ratios
    above the tip friction. These rows break the per-finger two-row structure of the exact solver, so
    they need ``method="reference"`` (DAQP)."""

    def __post_init__(self) -> None:
        _check_skill(self.skill)
        G = GAINS_PER_FINGER[self.skill]
        for name in ("f_min", "f_max", "k_max", "h"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _tuple_or_float(v))
        fmin, fmax = np.atleast_1d(self.f_min), np.atleast_1d(self.f_max)
        if not (np.all(np.isfinite(fmin)) and np.all(np.isfinite(fmax))):
            raise ValueError(f"f_min and f_max must be finite, got {self.f_min}, {self.f_max}")
        if fmin.size > 1 and fmax.size > 1 and fmin.size != fmax.size:
            raise ValueError(f"f_min and f_max have different lengths: {self.f_min}, {self.f_max}")
        if np.any(fmin >= fmax):
            raise ValueError(f"need f_min < f_max, got f_min = {self.f_min}, f_max = {self.f_max} N")
        if not (np.isfinite(self.k_min) and self.k_min >= 0.0):
            raise ValueError(f"k_min must be finite and >= 0, got {self.k_min}")
        for name in ("k_max", "h"):
            v = getattr(self, name)
            if isinstance(v, tuple) and len(v) != G:
                raise ValueError(
                    f"{name} must be a scalar or have G = {G} values for skill {self.skill!r}, got {len(v)}"
                )
        if not (np.all(np.isfinite(self.k_upper)) and np.all(self.k_upper > self.k_min)):
            raise ValueError(f"k_max must be finite and > k_min = {self.k_min}, got {self.k_max}")
        if not (np.all(np.isfinite(self.weights)) and np.all(self.weights > 0.0)):
            raise ValueError(f"h must be finite and > 0, got {self.h}")
        if not (np.isfinite(self.c_eps) and self.c_eps > 0.0):
            raise ValueError(f"c_eps must be finite and > 0, got {self.c_eps}")
        if self.method not in SOLVER_METHODS:
            raise ValueError(f"unknown method {self.method!r}; valid methods: {', '.join(SOLVER_METHODS)}")
        if self.friction_mu is not None:
            if not (isinstance(self.friction_mu, (int, float)) and math.isfinite(self.friction_mu)
                    and self.friction_mu > 0):
                raise ValueError(f"friction_mu must be a finite number > 0 or None, got {self.friction_mu!r}")
            if self.method != "reference":
                raise ValueError("friction_mu needs method='reference' (DAQP): the exact solver covers the "
                                 "two band rows per finger only")

    @property
    def num_gains(self) -> int:
        """G, gains per finger."""
        return GAINS_PER_FINGER[self.skill]

    @cached_property
    def k_upper(self) -> np.ndarray:
        """(G,) resolved K_max."""
        v = DEFAULT_K_MAX[self.skill] if self.k_max is None else self.k_max
        return np.broadcast_to(np.asarray(v, dtype=float), (self.num_gains,)).copy()

    @cached_property
    def weights(self) -> np.ndarray:
        """(G,) resolved diagonal H."""
        if self.h is None:
            return 1.0 / self.k_upper**2
        return np.broadcast_to(np.asarray(self.h, dtype=float), (self.num_gains,)).copy()

    def force_bounds(self, F: int) -> tuple[np.ndarray, np.ndarray]:
        """(F,) F_min and F_max, N; raises ValueError if a per-finger tuple has another length."""
        out = []
        for name in ("f_min", "f_max"):
            v = np.asarray(getattr(self, name), dtype=float)
            if v.ndim == 1 and v.size != F:
                raise ValueError(f"{name} has {v.size} values but there are {F} fingers")
            out.append(np.broadcast_to(v, (F,)))
        return out[0], out[1]


@dataclass(frozen=True)
class CBFResult:
    """Output of one :class:`CBFFilter` call (all forces in N)."""

    K: np.ndarray  #: (N, F, G) filtered gains
    K_CBF: np.ndarray  #: (N, F, G) K − K_RL
    eps: np.ndarray  #: (N,) slack ε ≥ 0, N
    h_min_before: np.ndarray  #: (N, F) p_i(K_RL) − F_min,i
    h_max_before: np.ndarray  #: (N, F) F_max,i − p_i(K_RL)
    h_min_after: np.ndarray  #: (N, F) p_i(K) − F_min,i
    h_max_after: np.ndarray  #: (N, F) F_max,i − p_i(K)
    changed: np.ndarray  #: (N,) bool, any |K_CBF| > CHANGED_TOL
    a: np.ndarray  #: (N, F, G) rows of the force model
    b: np.ndarray  #: (N, F) offsets of the force model
    friction_before: np.ndarray | None = None  #: (N, F) min over pyramid faces of w·F(K_RL), N; None if off
    friction_after: np.ndarray | None = None  #: (N, F) the same at K (≥ −ε when the QP is solved)

    @property
    def force_before(self) -> np.ndarray:
        """(N, F) predicted grip force of each finger at K_RL, p_i = a_i·k_RL,i + b_i, N."""
        return namespace(self.a).einsum("nfg,nfg->nf", self.a, self.K - self.K_CBF) + self.b

    @property
    def force_after(self) -> np.ndarray:
        """(N, F) predicted grip force of each finger at the filtered K, N (in the band up to ε)."""
        return namespace(self.a).einsum("nfg,nfg->nf", self.a, self.K) + self.b


Solver = Callable[..., tuple[np.ndarray, np.ndarray]]


class CBFFilter:
    """Minimal correction of the RL gains so each projected grasp force stays in [F_min, F_max].

    ``CBFFilter(config)(k_rl, state, terms)``: k_rl (N, F, G) gains from the policy; state the
    :class:`HandState`; terms :func:`ftodg_terms` of the same step. ``solver`` replaces
    :func:`tsigl.control.cbf_qp.solve_cbf_qp` (same signature), e.g. in tests.
    """

    def __init__(
        self, config: CBFConfig, ftodg_config: FTODGConfig | None = None, solver: Solver | None = None
    ) -> None:
        if not isinstance(config, CBFConfig):
            raise TypeError(f"config must be a CBFConfig, got {type(config).__name__}")
        self.config = config
        self.ftodg_config = ftodg_config
        self._solver = solver

    @property
    def solver(self) -> Solver:
        if self._solver is None:
            from tsigl.control.cbf_qp import solve_cbf_qp

            self._solver = solve_cbf_qp
        return self._solver

    def __call__(self, k_rl: np.ndarray, state: HandState, terms: FTODGTerms) -> CBFResult:
        return self.filter(k_rl, state, terms)

    def filter(self, k_rl: np.ndarray, state: HandState, terms: FTODGTerms) -> CBFResult:
        """Solve the QP (16) per environment; see :class:`CBFResult`."""
        cfg = self.config
        N, F, G = state.num_envs, state.num_fingers, cfg.num_gains
        xp = namespace(state.tips)  # the state's arrays decide: numpy, or torch on their device
        k_rl = xp.asarray(k_rl, dtype=float)
        if k_rl.shape != (N, F, G):
            raise ValueError(
                f"k_rl must have shape (N, F, G) = ({N}, {F}, {G}) for skill {cfg.skill!r}, got {tuple(k_rl.shape)}"
            )
        if not xp.all(xp.isfinite(k_rl)):
            raise ValueError("k_rl contains NaN or inf")
        f_min, f_max = cfg.force_bounds(F)
        k_upper, weights = cfg.k_upper, cfg.weights
        if xp is not np:
            f_min, f_max, k_upper, weights = (xp.asarray(v) for v in (f_min, f_max, k_upper, weights))
        extra: dict[str, np.ndarray] = {}
        if cfg.friction_mu is None:
            a, b = grasp_force_rows(state, terms, self.ftodg_config, cfg.skill)
        else:
            F0, Cm = grasp_force_model(state, terms, self.ftodg_config, cfg.skill)
            d = terms.l_n
            a, b = xp.einsum("nfk,nfkg->nfg", d, Cm), xp.einsum("nfk,nfk->nf", d, F0)
            W = friction_faces(d, cfg.friction_mu)  # (N, F, 4, 3)
            rows, r0 = xp.einsum("nfrk,nfkg->nfrg", W, Cm), xp.einsum("nfrk,nfk->nfr", W, F0)
            extra = {"rows": rows, "lower": -r0}
        p_before = xp.einsum("nfg,nfg->nf", a, k_rl) + b
        fric_before = xp.amin(xp.einsum("nfrg,nfg->nfr", rows, k_rl) + r0, axis=-1) if extra else None
        # Where K_RL already satisfies every row with ε = 0 it is the QP's unique minimiser (the cost is
        # 0 there and > 0 anywhere else), so only the other environments go to the solver. Policies
        # rarely leave the band, which makes the DAQP path (extra rows, the physics-rate filter) cheap.
        infeasible = xp.any((k_rl < cfg.k_min) | (k_rl > k_upper), axis=(1, 2))
        infeasible |= xp.any((p_before < f_min) | (p_before > f_max), axis=1)
        if extra:
            infeasible |= xp.any(fric_before < 0, axis=1)
        k, eps = xp.copy(k_rl), xp.zeros((N,))
        if infeasible.any():
            idx = xp.flatnonzero(infeasible)
            sub = {name: v[idx] for name, v in extra.items()}
            # the exact solver computes in torch on the tensors' device too; DAQP ("reference", and the
            # friction rows) is a C library, so that path alone copies the instances to the host and back
            k_s, eps_s = self.solver(k_rl[idx], a[idx], b[idx], f_min, f_max, cfg.k_min, k_upper, weights,
                                     cfg.c_eps, method=cfg.method, **sub)
            k[idx], eps[idx] = xp.asarray(k_s, dtype=float), xp.asarray(eps_s, dtype=float)
        fric = {}
        if extra:
            fric = {"friction_before": fric_before,
                    "friction_after": xp.amin(xp.einsum("nfrg,nfg->nfr", rows, k) + r0, axis=-1)}
        p_after = xp.einsum("nfg,nfg->nf", a, k) + b
        dk = k - k_rl
        return CBFResult(
            K=k,
            K_CBF=dk,
            eps=eps,
            h_min_before=p_before - f_min,
            h_max_before=f_max - p_before,
            h_min_after=p_after - f_min,
            h_max_after=f_max - p_after,
            changed=xp.any(xp.abs(dk) > CHANGED_TOL, axis=(1, 2)),
            a=a,
            b=b,
            **fric,
        )


__all__ = [
    "CHANGED_TOL",
    "DEFAULT_K_MAX",
    "GAINS_PER_FINGER",
    "SOLVER_METHODS",
    "CBFConfig",
    "CBFFilter",
    "CBFResult",
    "force_pinv",
    "friction_faces",
    "grasp_force_model",
    "grasp_force_rows",
    "split_reorient_gains",
    "static_tip_forces",
]
