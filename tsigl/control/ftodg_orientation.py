r"""FTODG's orientation terms, equations (6)-(10) of :mod:`tsigl.control.ftodg` (whose docstring derives
them): the virtual frame's orientation R_VF, the orientation error ω, its split into ω_n and ω_t about the
VF normal, the fingers' moment arms l_n and l_t, and the orientation tip forces and torques u_ori.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from tsigl.control._batch import (
    _check_J,
    _check_tips,
    _gain_batch,
    _rot_batch,
    _vec3_batch,
    cross3,
    tip_forces_to_torques,
)
from tsigl.control._xp import namespace

#: Distances (m) below which a fingertip geometry is degenerate (coincident or collinear tips).
TINY_LENGTH: float = 1e-9
#: ``‖ω_t‖`` (dimensionless, ≈ 2 sin θ) below which the tangential moment arm l_t is set to 0,
#: and below which the unit vectors of :func:`split_normal_tangent` are set to 0.
TANGENT_EPS: float = 1e-9


# --------------------------------------------------------------------------------------------------
# (6)-(10): reorientation
# --------------------------------------------------------------------------------------------------
def vf_orientation(
    tips: np.ndarray,
    frame_idx: tuple[int, int, int] = (1, 2, 0),
    palm_normal: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0),
) -> np.ndarray:
    """VF orientation ``R_VF = [r_x r_y r_z]`` (columns) from three fingertips (as the LASA code).

    tips (N, F, 3) m; frame_idx = indices (i1, i2, i3) into the finger axis of the tips x1, x2, x3
    (default (1, 2, 0) = ff, mf, th for the finger order th, ff, mf, ...); palm_normal (3,), the
    direction the palm faces (from the palm toward the object). Returns (N, 3, 3), det = +1.

    ``r_x = (x3 − x1)/‖x3 − x1‖``, ``r_z = normalize((x2 − x1) × r_x)``, with r_z negated where
    ``r_z · palm_normal < 0``, then ``r_y = r_z × r_x`` (so the frame stays right-handed).
    Raises ValueError for coincident or collinear frame tips.
    """
    xp = namespace(tips)
    tips = _check_tips(tips, xp=xp)
    F = tips.shape[1]
    i1, i2, i3 = (int(i) for i in frame_idx)
    if len({i1, i2, i3}) != 3 or not all(0 <= i < F for i in (i1, i2, i3)):
        raise ValueError(f"frame_idx must be 3 distinct finger indices in [0, {F}), got {frame_idx}")
    pn = np.asarray(palm_normal, dtype=float)
    if pn.shape != (3,) or not np.all(np.isfinite(pn)) or np.linalg.norm(pn) < TINY_LENGTH:
        raise ValueError(f"palm_normal must be a finite nonzero 3-vector, got {palm_normal}")
    return _vf_orientation(tips[:, i1], tips[:, i2], tips[:, i3], pn)


def _vf_orientation(x1: np.ndarray, x2: np.ndarray, x3: np.ndarray, pn: np.ndarray) -> np.ndarray:
    """Kernel of :func:`vf_orientation` on (N, 3) frame tips, without argument checks."""
    xp = namespace(x1)
    pn = xp.asarray(pn, dtype=float)
    rx = x3 - x1
    nx = xp.sqrt(xp.einsum("nk,nk->n", rx, rx))
    if nx.min() < TINY_LENGTH:
        raise ValueError(f"VF frame tips x1 and x3 coincide in envs {_first(xp, nx < TINY_LENGTH)}")
    rx /= nx[:, None]
    rz = cross3(x2 - x1, rx)
    nz = xp.sqrt(xp.einsum("nk,nk->n", rz, rz))
    if nz.min() < TINY_LENGTH:
        raise ValueError(f"VF frame tips are collinear in envs {_first(xp, nz < TINY_LENGTH)}")
    nz[rz @ pn < 0.0] *= -1.0
    rz /= nz[:, None]
    return xp.stack((rx, cross3(rz, rx), rz), axis=-1)


def _first(xp, mask, k: int = 10) -> list[int]:
    """The first ``k`` indices where the 1-D ``mask`` is True, as a list (for error messages)."""
    return [int(i) for i in xp.flatnonzero(mask)[:k]]


def orientation_error(R_vf: np.ndarray, R_d: np.ndarray, R_obj: np.ndarray | None = None) -> np.ndarray:
    """Eqs. (6)-(7): ``ω = e_ori ω̂ = Σ_k r_VF,k × r_d,k`` (world frame, dimensionless).

    ``[r_dx r_dy r_dz] = R_d R_objᵀ R_VF`` when R_obj is given (object orientation sensed), else
    ``R_d``. R_vf (N, 3, 3); R_d (3, 3) or (N, 3, 3); R_obj (N, 3, 3) or None. Returns (N, 3).

    If the target is ``Rot(a, θ) R_VF`` then ``ω = 2 sin θ · a``. Computed as ``vex(M − Mᵀ)`` with
    ``M = R_target R_VFᵀ``, which equals the sum of cross products.
    """
    xp = namespace(R_vf, R_d, R_obj)
    R_vf = xp.asarray(R_vf, dtype=float)
    if R_vf.ndim != 3 or R_vf.shape[1:] != (3, 3):
        raise ValueError(f"R_vf must have shape (N, 3, 3), got {R_vf.shape}")
    N = R_vf.shape[0]
    R_t = _rot_batch(R_d, N, "R_d", xp=xp)
    if R_obj is not None:
        R_obj = _rot_batch(R_obj, N, "R_obj", xp=xp)
        R_t = R_t @ xp.swapaxes(R_obj, -1, -2) @ R_vf
    return _vex_asym(R_t, R_vf)


def _vex_asym(R_t: np.ndarray, R_vf: np.ndarray) -> np.ndarray:
    """``Σ_k R_vf[:, :, k] × R_t[:, :, k]`` as ``vex(M − Mᵀ)``, ``M = R_t R_vfᵀ``: (N, 3, 3) x2 -> (N, 3)."""
    M = namespace(R_t, R_vf).einsum("nik,njk->nij", R_t, R_vf).reshape(-1, 9)
    return M[:, [7, 2, 3]] - M[:, [5, 6, 1]]


class NormalTangentSplit(NamedTuple):
    """ω split into the VF normal part and the in-plane part (all world frame)."""

    omega_n: np.ndarray  #: (N, 3) ``r_z r_zᵀ ω``
    omega_t: np.ndarray  #: (N, 3) ``ω − ω_n``
    e_n: np.ndarray  #: (N,) ``‖ω_n‖``
    e_t: np.ndarray  #: (N,) ``‖ω_t‖``
    omega_n_hat: np.ndarray  #: (N, 3) ``ω_n/e_n``, 0 where e_n < TANGENT_EPS
    omega_t_hat: np.ndarray  #: (N, 3) ``ω_t/e_t``, 0 where e_t < TANGENT_EPS


def split_normal_tangent(omega: np.ndarray, r_z: np.ndarray) -> NormalTangentSplit:
    """Split ω (N, 3) with the unit VF normal r_z (N, 3): ``ω_n = r_z r_zᵀ ω``, ``ω_t = ω − ω_n``."""
    xp = namespace(omega, r_z)
    omega = xp.asarray(omega, dtype=float)
    r_z = xp.asarray(r_z, dtype=float)
    if omega.ndim != 2 or omega.shape[1] != 3 or r_z.shape != omega.shape:
        raise ValueError(f"omega and r_z must both have shape (N, 3), got {omega.shape} and {r_z.shape}")
    omega_n, omega_t, e_n, e_t = _split(omega, r_z)
    n_hat = xp.where((e_n >= TANGENT_EPS)[:, None], omega_n / xp.maximum(e_n, TANGENT_EPS)[:, None], 0.0)
    t_hat = xp.where((e_t >= TANGENT_EPS)[:, None], omega_t / xp.maximum(e_t, TANGENT_EPS)[:, None], 0.0)
    return NormalTangentSplit(omega_n, omega_t, e_n, e_t, n_hat, t_hat)


def _split(omega: np.ndarray, r_z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Kernel of :func:`split_normal_tangent`: (omega_n, omega_t, e_n, e_t), no unit vectors."""
    xp = namespace(omega, r_z)
    c = xp.einsum("nk,nk->n", r_z, omega)
    omega_n = r_z * c[:, None]
    omega_t = omega - omega_n
    e_t = xp.sqrt(xp.einsum("nk,nk->n", omega_t, omega_t))
    return omega_n, omega_t, xp.abs(c), e_t


def normal_moment_arms(tips: np.ndarray, x_vf: np.ndarray) -> np.ndarray:
    """Eq. (8): ``l_n,i = (X_VF − X_i)/‖X_VF − X_i‖``. tips (N, F, 3), x_vf (N, 3) -> (N, F, 3) unit.

    Raises ValueError where a tip coincides with X_VF.
    """
    xp = namespace(tips, x_vf)
    tips = _check_tips(tips, xp=xp)
    x_vf = _vec3_batch(x_vf, tips.shape[0], "x_vf", xp=xp)
    return _unit_arms(x_vf[:, None, :] - tips)


def _unit_arms(d: np.ndarray) -> np.ndarray:
    """(N, F, 3) X_VF − X_i -> unit l_n; ValueError where a tip coincides with X_VF."""
    xp = namespace(d)
    dist = xp.sqrt(xp.einsum("nfk,nfk->nf", d, d))
    if dist.min() < TINY_LENGTH:
        raise ValueError(f"a fingertip coincides with X_VF in envs {_first(xp, xp.any(dist < TINY_LENGTH, axis=1))}")
    return d / dist[..., None]


def moment_arms(
    tips: np.ndarray, x_vf: np.ndarray, r_z: np.ndarray, omega_t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (8)-(9) with the per-finger tangential arm of the LASA code. Returns ``(l_n, l_t)``, (N, F, 3) each.

    tips (N, F, 3) m; x_vf (N, 3) m; r_z (N, 3) unit VF normal; omega_t (N, 3).
    ``s = r_z × ω_t``, ``l_t,i = s (l_n,i · s)/‖s‖²``; ``l_t = 0`` where ``‖s‖ < TANGENT_EPS``
    (``‖s‖ = ‖ω_t‖`` for ω_t ⊥ r_z).
    """
    l_n = normal_moment_arms(tips, x_vf)
    N, xp = l_n.shape[0], namespace(l_n)
    return l_n, _tangent_arms(l_n, _vec3_batch(r_z, N, "r_z", xp=xp), _vec3_batch(omega_t, N, "omega_t", xp=xp))


def _tangent_arms(l_n: np.ndarray, r_z: np.ndarray, omega_t: np.ndarray) -> np.ndarray:
    """Eq. (9) in the LASA code's per-finger form: l_n (N, F, 3), r_z (N, 3), omega_t (N, 3) -> l_t (N, F, 3)."""
    xp = namespace(l_n, r_z, omega_t)
    s = cross3(r_z, omega_t)
    s2 = xp.einsum("nk,nk->n", s, s)
    ok = s2 >= TANGENT_EPS**2
    scale = xp.where(ok, 1.0 / xp.where(ok, s2, 1.0), 0.0)
    return s[:, None, :] * (xp.einsum("nfk,nk->nf", l_n, s) * scale[:, None])[..., None]


def orientation_tip_forces(
    O_n: np.ndarray,
    O_t: np.ndarray,
    l_n: np.ndarray,
    l_t: np.ndarray,
    omega_n: np.ndarray,
    omega_t: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Reorientation fingertip forces of eq. (10), returned as ``(F_n, F_t)``, (N, F, 3) N each.

    ``F_n,i = diag(O_n,i)(l_n,i × ω_n)`` and ``F_t,i = diag(O_t,i)(l_t,i × ω_t)``
    (``e_n ω̂_n = ω_n``). O_n, O_t (N, F, 3) N; l_n, l_t (N, F, 3); omega_n, omega_t (N, 3).
    """
    xp = namespace(O_n, O_t, l_n, l_t, omega_n, omega_t)
    l_n = xp.asarray(l_n, dtype=float)
    l_t = xp.asarray(l_t, dtype=float)
    if l_n.ndim != 3 or l_n.shape[2] != 3 or l_t.shape != l_n.shape:
        raise ValueError(f"l_n and l_t must both have shape (N, F, 3), got {l_n.shape} and {l_t.shape}")
    N, F, _ = l_n.shape
    O_n = _gain_batch(O_n, N, F, "O_n", xp=xp)
    O_t = _gain_batch(O_t, N, F, "O_t", xp=xp)
    omega_n = _vec3_batch(omega_n, N, "omega_n", xp=xp)
    omega_t = _vec3_batch(omega_t, N, "omega_t", xp=xp)
    return O_n * cross3(l_n, omega_n[:, None, :]), O_t * cross3(l_t, omega_t[:, None, :])


def u_ori(
    J: np.ndarray,
    O_n: np.ndarray,
    O_t: np.ndarray,
    l_n: np.ndarray,
    l_t: np.ndarray,
    omega_n: np.ndarray,
    omega_t: np.ndarray,
) -> np.ndarray:
    """Eq. (10): ``u_ori,i = J_iᵀ [diag(O_n,i)(l_n,i × ω_n) + diag(O_t,i)(l_t,i × ω_t)]``.

    J (N, F, 3, n) m/rad; other arguments as :func:`orientation_tip_forces`. Returns (N, F, n) N·m.
    """
    f_n, f_t = orientation_tip_forces(O_n, O_t, l_n, l_t, omega_n, omega_t)
    J = _check_J(J, *f_n.shape[:2], xp=namespace(f_n, J))
    return tip_forces_to_torques(J, f_n + f_t)

