r"""A CBF gain filter that keeps each commanded tip force feasible for the contact it acts through.

The paper's filter (:class:`tsigl.control.cbf.CBFFilter`) bounds only the projection ``p_i = d_i · F_i`` of
each finger's commanded force on the tip-to-VF direction ``d_i``. Measured drops under it (docs/findings/
drop-forensics.md) come from a goal step: the reposition term ``P_i e_pos`` shifts every finger's force by
5-15 N in one direction, ``p_i`` stays in the band, but about the *real* contact normal ``n_i``, 19-44°
from ``d_i``, the force leaves the friction cone and the contact slides off within a few physics steps.

This filter solves the same QP on the same gains, with more rows per finger on the full commanded force
``F_i = F0_i + C_i k_i`` (:func:`tsigl.control.cbf.grasp_force_model`) about the measured normal ``n_i``
(fingertip contact sensing, passed in as data; where a finger reports no contact, ``d_i`` stands in):

* **friction** (``faces`` rows): for ``m`` unit directions ``t_k`` spread evenly over the tangent plane of
  ``n_i``, ``w_k · F_i ≥ l_k`` with ``w_k = μ n_i − t_k``. All ``m`` rows together say the tangential part
  lies in a regular polygon of inradius ``μ (n_i · F_i)``, which lies inside the cone of
  ``μ / cos(π/m)``;
* **normal floor** (one row): ``n_i · F_i ≥ l_n``.

Targets and the margin for the static model (14)'s error: the real force differs from the commanded one by
an unknown ``e`` with ``|e| ≤ Δ`` (``model_margin``); the rows hold for every such ``e`` when
``w_k · F ≥ Δ ‖w_k‖`` and ``n · F ≥ f_floor + Δ``. A row whose target the stable grasp itself misses
(``k = 0``, the force ``F0_i`` of FTODG's grasp term, which the policy cannot change) is held at what the
stable grasp gives, ``l = min(target, row · F0_i)``: the gains may not make it worse. So ``k = 0`` satisfies
every new row and the new rows never make the QP infeasible on their own; ε > 0 still comes only from
the band and the gain box, as in the paper's filter.

**Slack decay** (``decay`` γ < 1, our addition for gain ranges wider than the paper's): a discrete-time CBF
condition on the rows in the gains. Each row's slack ``s(k) = rows·k − lower`` may fall per control step
to no less than ``(1 − γ)`` times its slack at the gains applied before, ``s(k_prev)`` (at the current
state): ``s(k) ≥ (1 − γ) max(s(k_prev), 0)``. Equivalently, the row holds at the gains extrapolated past
the change, ``k + α (k − k_prev)`` with ``α = (1 − γ)/γ``: the real force of a stiff, suddenly changed
command overshoots it, and measured, the drops outside the paper's range come with changing gains, not
with stiff ones. Held gains keep their slack and see no tighter row; γ = 1 is the plain rows. Only the
lower bounds change (same row vectors), but ``k = 0`` no longer always satisfies them: ε > 0 may follow.

**Torque rows** (``torque_fraction`` φ, our addition, off by default): the motors clip commanded torques
to their limits ``τ_max``, and a clipped torque no longer produces the force the rows above were written
for. FTODG's torques are affine in the gains too, ``τ_i = u_stable,i + J_iᵀ C_i k_i`` (the same ``C_i`` as
the force model), so two rows per joint, ``−φ τ_max ≤ τ_ij ≤ φ τ_max``, keep them in range at the filter's
state. Like the other rows their bound is capped at what ``k = 0`` gives, and the slack decay covers them.

All rows share the paper's slack ε and go to the DAQP path of :func:`tsigl.control.cbf_qp.solve_cbf_qp`
(``method="reference"``), which solves the stacked QP exactly; environments whose K_RL already satisfies
every row skip the solver (K_RL is then the unique minimiser).

This module does not import MuJoCo: the simulator layer reads the contacts
(:meth:`tsigl.sim.batch.BatchSim.tip_contacts`) and the task passes them in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tsigl.control.cbf import CHANGED_TOL, CBFConfig, CBFFilter, CBFResult, Solver, grasp_force_model
from tsigl.control.ftodg import FTODGConfig, FTODGTerms, HandState, cross3


@dataclass(frozen=True)
class ContactRowsConfig:
    """The friction and normal-force rows about the measured contact normal (see the module docstring)."""

    mu: float = 0.5
    """Friction coefficient of the rows: the polygon's inradius is ``μ n·F``. Below the lowest friction the
    simulator draws (1.0 ± 0.1, so 0.7 at 3σ), with room for the polygon's corners (``μ / cos(π/m)``)."""
    faces: int = 8
    """Number m of friction rows per finger (≥ 3): the polygon's corners reach ``1/cos(π/m)`` of μ
    (1.08 for 8 faces; the 4-face pyramid of ``friction_mu`` reaches √2)."""
    normal_floor: float = 1.0
    """Lowest commanded force along the measured normal, N (before the model margin)."""
    model_margin: float = 0.0
    """Δ, N: the rows hold for every real force within Δ of the commanded one (the static model's error)."""
    decay: float = 1.0
    """γ in (0, 1] of the slack decay (1 = off): ``s(k) ≥ (1 − γ) max(s(k_prev), 0)`` per row (see the
    module docstring); below 1 the filter needs the gains applied before, ``k_prev``."""
    torque_fraction: float | None = None
    """Torque rows (None = off): each finger joint's commanded torque ``u_stable + Jᵀ C k`` stays within
    this fraction, in (0, 1], of its motor limit (see the module docstring); the filter then needs the
    limits, ``torque_limit``."""

    def __post_init__(self) -> None:
        for name in ("mu", "normal_floor", "model_margin", "decay"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"{name} must be a finite number, got {v!r}")
        tf = self.torque_fraction
        if tf is not None and not (isinstance(tf, (int, float)) and not isinstance(tf, bool) and math.isfinite(tf)
                                   and 0 < tf <= 1):
            raise ValueError(f"torque_fraction must be None (off) or in (0, 1], got {tf!r}")
        if not self.mu > 0:
            raise ValueError(f"mu must be > 0, got {self.mu}")
        if self.normal_floor < 0 or self.model_margin < 0:
            raise ValueError(f"normal_floor and model_margin must be >= 0, got {self.normal_floor}, "
                             f"{self.model_margin}")
        if not 0 < self.decay <= 1:
            raise ValueError(f"decay must be in (0, 1] (1 = off), got {self.decay}")
        if not (isinstance(self.faces, int) and not isinstance(self.faces, bool) and self.faces >= 3):
            raise ValueError(f"faces must be an integer >= 3, got {self.faces!r}")

    @property
    def rows_per_finger(self) -> int:
        return self.faces + 1


def tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal ``(t1, t2)`` (each (..., 3)) spanning the plane normal to the unit vectors ``n``."""
    helper = np.zeros_like(n)
    near_x = np.abs(n[..., 0]) > 0.9  # a helper axis far from n, then Gram-Schmidt
    helper[..., 0] = np.where(near_x, 0.0, 1.0)
    helper[..., 1] = np.where(near_x, 1.0, 0.0)
    t1 = helper - np.sum(helper * n, axis=-1, keepdims=True) * n
    t1 /= np.linalg.norm(t1, axis=-1, keepdims=True)
    return t1, cross3(n, t1)


def contact_row_normals(n: np.ndarray, mu: float, faces: int) -> np.ndarray:
    """(..., faces + 1, 3): the friction rows ``μ n − t_k`` (k = 0 … faces − 1), then the normal row ``n``.

    ``t_k = cos(2πk/m) t1 + sin(2πk/m) t2``; ``w_k · F ≥ 0`` for every k means ``t_k · F ≤ μ n·F``.
    """
    t1, t2 = tangent_basis(n)
    ang = 2.0 * np.pi * np.arange(faces) / faces
    t = np.cos(ang)[:, None] * t1[..., None, :] + np.sin(ang)[:, None] * t2[..., None, :]
    return np.concatenate((mu * n[..., None, :] - t, n[..., None, :]), axis=-2)


def contact_normals(d: np.ndarray, touching: np.ndarray | None, normal: np.ndarray | None) -> np.ndarray:
    """The normal each finger's rows use: the measured one where the finger touches, ``d`` elsewhere.

    d (N, F, 3) the grasp directions; touching (N, F) bool and normal (N, F, 3), or both None (no sensing:
    ``d`` everywhere). A measured normal is renormalised; a zero one counts as no contact.
    """
    if touching is None and normal is None:
        return d
    if touching is None or normal is None:
        raise ValueError("give both touching and normal, or neither")
    touching, normal = np.asarray(touching, dtype=bool), np.asarray(normal, dtype=float)
    if touching.shape != d.shape[:2] or normal.shape != d.shape:
        raise ValueError(f"touching must have shape {d.shape[:2]} and normal {d.shape}, got {touching.shape} "
                         f"and {normal.shape}")
    if not np.isfinite(normal).all():
        raise ValueError("normal contains NaN or inf")
    norm = np.linalg.norm(normal, axis=-1)
    use = touching & (norm > 0.5)  # sensor normals are unit vectors; anything else is no reading
    return np.where(use[..., None], normal / np.where(use, norm, 1.0)[..., None], d)


def contact_rows(F0: np.ndarray, Cm: np.ndarray, n: np.ndarray, rows_cfg: ContactRowsConfig,
                 k_prev: np.ndarray | None = None, torque: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The extra QP rows ``rows · k + ε ≥ lower`` of every finger, (N, F, R, G) and (N, F, R).

    F0 (N, F, 3) and Cm (N, F, 3, G): the commanded force ``F = F0 + Cm k``; n (N, F, 3) unit normals
    (:func:`contact_normals`). Row r of finger i is ``W_r · (F0 + Cm k) ≥ target_r`` rewritten in k, with
    ``target_r`` capped at what ``k = 0`` gives (``W_r · F0``). With ``rows_cfg.torque_fraction`` set,
    ``torque`` = (J (N, F, 3, n), u_stable (N, F, n), limits (F, n)) adds the torque rows after them, upper
    bounds first. With ``rows_cfg.decay`` γ < 1, ``k_prev`` (N, F, G) raises each lower bound by
    ``(1 − γ) max(s(k_prev), 0)``, ``s`` the row's slack.
    """
    W = contact_row_normals(n, rows_cfg.mu, rows_cfg.faces)  # (N, F, R, 3)
    delta = rows_cfg.model_margin
    target = np.empty(W.shape[:3])
    target[..., :-1] = delta * np.linalg.norm(W[..., :-1, :], axis=-1)
    target[..., -1] = rows_cfg.normal_floor + delta
    at_zero = np.einsum("nfrk,nfk->nfr", W, F0)
    rows = np.einsum("nfrk,nfkg->nfrg", W, Cm)
    if rows_cfg.torque_fraction is not None:
        if torque is None:
            raise ValueError("the torque rows (torque_fraction set) need J, u_stable and the torque limits")
        J, u0, limit = torque
        JtC = np.einsum("nfkj,nfkg->nfjg", J, Cm)  # dτ/dk, (N, F, n, G)
        bound = np.broadcast_to(-rows_cfg.torque_fraction * np.asarray(limit, dtype=float), u0.shape)
        rows = np.concatenate((rows, -JtC, JtC), axis=2)  # -τ ≥ -φ τ_max, then τ ≥ -φ τ_max
        at_zero = np.concatenate((at_zero, -u0, u0), axis=2)
        target = np.concatenate((target, bound, bound), axis=2)
    lower = np.minimum(target, at_zero) - at_zero  # rows·k ≥ lower - ε
    if rows_cfg.decay == 1:
        return rows, lower
    if k_prev is None:
        raise ValueError("the slack decay (decay < 1) needs k_prev, the gains applied before")
    slack_prev = np.einsum("nfrg,nfg->nfr", rows, k_prev) - lower
    return rows, lower + (1.0 - rows_cfg.decay) * np.maximum(slack_prev, 0.0)


class ContactCBFFilter(CBFFilter):
    """The paper's band and gain box plus :func:`contact_rows`, one QP per environment.

    ``ContactCBFFilter(config, rows, ftodg_config)(k_rl, state, terms, touching, normal, k_prev)``: arguments
    as :meth:`CBFFilter.filter`, plus the fingertip contact sensing (:func:`contact_normals`; None and None:
    the rows use ``d_i``), for the slack decay (``rows.decay < 1``) the gains applied before (N, F, G), and
    for the torque rows (``rows.torque_fraction``) the motors' limits (F, n) in the readout's joint layout.
    ``config.method`` must be "reference" (the extra rows need DAQP).
    :attr:`CBFResult.friction_before` / ``friction_after`` hold each finger's smallest row slack
    ``rows·k − lower`` at K_RL and at K (≥ −ε once solved), N.
    """

    def __init__(self, config: CBFConfig, rows: ContactRowsConfig = ContactRowsConfig(),
                 ftodg_config: FTODGConfig | None = None, solver: Solver | None = None) -> None:
        super().__init__(config, ftodg_config, solver)
        if not isinstance(rows, ContactRowsConfig):
            raise TypeError(f"rows must be a ContactRowsConfig, got {type(rows).__name__}")
        if config.friction_mu is not None:
            raise ValueError("ContactCBFFilter has its own friction rows: leave config.friction_mu None")
        if config.method != "reference":
            raise ValueError("the contact rows need method='reference' (DAQP): the exact solver covers the two "
                             "band rows per finger only")
        self.rows = rows

    def __call__(self, k_rl, state: HandState, terms: FTODGTerms, touching=None, normal=None,
                 k_prev=None, torque_limit=None) -> CBFResult:
        return self.filter(k_rl, state, terms, touching, normal, k_prev, torque_limit)

    def filter(self, k_rl, state: HandState, terms: FTODGTerms, touching=None, normal=None,
               k_prev=None, torque_limit=None) -> CBFResult:
        """Solve the QP with the band, the box and the contact rows per environment; see :class:`CBFResult`."""
        cfg = self.config
        N, F, G = state.num_envs, state.num_fingers, cfg.num_gains
        k_rl = np.asarray(k_rl, dtype=float)
        if k_rl.shape != (N, F, G):
            raise ValueError(f"k_rl must have shape (N, F, G) = ({N}, {F}, {G}) for skill {cfg.skill!r}, "
                             f"got {k_rl.shape}")
        if not np.isfinite(k_rl).all():
            raise ValueError("k_rl contains NaN or inf")
        if self.rows.decay < 1:
            if k_prev is None:
                raise ValueError("the slack decay (rows.decay < 1) needs k_prev, the gains applied before")
            k_prev = np.asarray(k_prev, dtype=float)
            if k_prev.shape != (N, F, G) or not np.isfinite(k_prev).all():
                raise ValueError(f"k_prev must be finite with shape ({N}, {F}, {G}), got {k_prev.shape}")
        torque = None
        if self.rows.torque_fraction is not None:
            n_j = state.J.shape[-1]
            if torque_limit is None:
                raise ValueError("the torque rows (rows.torque_fraction set) need torque_limit, the motors' limits")
            torque_limit = np.asarray(torque_limit, dtype=float)
            if torque_limit.shape != (F, n_j) or not np.isfinite(torque_limit).all() or (torque_limit < 0).any():
                raise ValueError(f"torque_limit must be finite and >= 0 with shape ({F}, {n_j}), got "
                                 f"{torque_limit.shape}")
            torque = (state.J, terms.u_stable, torque_limit)
        f_min, f_max = cfg.force_bounds(F)
        F0, Cm = grasp_force_model(state, terms, self.ftodg_config, cfg.skill)
        d = terms.l_n
        a, b = np.einsum("nfk,nfkg->nfg", d, Cm), np.einsum("nfk,nfk->nf", d, F0)
        rows, lower = contact_rows(F0, Cm, contact_normals(d, touching, normal), self.rows, k_prev, torque)
        p_before = np.einsum("nfg,nfg->nf", a, k_rl) + b
        slack_before = np.einsum("nfrg,nfg->nfr", rows, k_rl) - lower
        # K_RL satisfying every row with ε = 0 is the QP's unique minimiser: only the others are solved
        infeasible = ((k_rl < cfg.k_min) | (k_rl > cfg.k_upper)).any(axis=(1, 2))
        infeasible |= ((p_before < f_min) | (p_before > f_max)).any(axis=1)
        infeasible |= (slack_before < 0).any(axis=(1, 2))
        k, eps = k_rl.copy(), np.zeros(N)
        if infeasible.any():
            idx = np.flatnonzero(infeasible)
            k_s, eps_s = self.solver(k_rl[idx], a[idx], b[idx], f_min, f_max, cfg.k_min, cfg.k_upper, cfg.weights,
                                     cfg.c_eps, method=cfg.method, rows=rows[idx], lower=lower[idx])
            k[idx], eps[idx] = np.asarray(k_s, dtype=float), np.asarray(eps_s, dtype=float)
        p_after = np.einsum("nfg,nfg->nf", a, k) + b
        dk = k - k_rl
        return CBFResult(
            K=k, K_CBF=dk, eps=eps,
            h_min_before=p_before - f_min, h_max_before=f_max - p_before,
            h_min_after=p_after - f_min, h_max_after=f_max - p_after,
            changed=np.any(np.abs(dk) > CHANGED_TOL, axis=(1, 2)), a=a, b=b,
            friction_before=slack_before.min(-1),
            friction_after=(np.einsum("nfrg,nfg->nfr", rows, k) - lower).min(-1),
        )


__all__ = ["ContactCBFFilter", "ContactRowsConfig", "contact_normals", "contact_row_normals", "contact_rows",
           "tangent_basis"]
