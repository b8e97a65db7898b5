"""Shape checks and small batched helpers shared by the FTODG equations (:mod:`tsigl.control.ftodg`)."""

from __future__ import annotations

import numpy as np

from tsigl.control._xp import namespace


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis, with broadcasting (faster than ``np.cross`` on small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return namespace(a, b).stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def _check_tips(tips: np.ndarray, name: str = "tips", xp=None) -> np.ndarray:
    tips = (xp or namespace(tips)).asarray(tips, dtype=float)
    if tips.ndim != 3 or tips.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (N, F, 3), got {tips.shape}")
    return tips


def _check_J(J: np.ndarray, N: int, F: int, xp=None) -> np.ndarray:
    J = (xp or namespace(J)).asarray(J, dtype=float)
    if J.ndim != 4 or J.shape[:3] != (N, F, 3):
        raise ValueError(f"J must have shape (N, F, 3, n) = ({N}, {F}, 3, n), got {J.shape}")
    return J


def _vec3_batch(x: np.ndarray, N: int, name: str, xp=None) -> np.ndarray:
    """``x`` of shape (3,) or (N, 3) -> (N, 3)."""
    xp = xp or namespace(x)
    x = xp.asarray(x, dtype=float)
    if x.shape == (3,):
        return xp.broadcast_to(x, (N, 3))
    if x.shape != (N, 3):
        raise ValueError(f"{name} must have shape (3,) or (N, 3) = ({N}, 3), got {x.shape}")
    return x


def _rot_batch(R: np.ndarray, N: int, name: str, xp=None) -> np.ndarray:
    """``R`` of shape (3, 3) or (N, 3, 3) -> (N, 3, 3)."""
    xp = xp or namespace(R)
    R = xp.asarray(R, dtype=float)
    if R.shape == (3, 3):
        return xp.broadcast_to(R, (N, 3, 3))
    if R.shape != (N, 3, 3):
        raise ValueError(f"{name} must have shape (3, 3) or (N, 3, 3) = ({N}, 3, 3), got {R.shape}")
    return R


def _finger_weights(f_d: float | np.ndarray, N: int, F: int, name: str = "f_d", xp=None) -> np.ndarray:
    """Scalar, (F,) or (N, F) per-finger values -> (N, F)."""
    xp = xp or namespace(f_d)
    w = xp.asarray(f_d, dtype=float)
    if w.ndim == 0 or w.shape == (F,) or w.shape == (N, F):
        return xp.broadcast_to(w, (N, F))
    raise ValueError(f"{name} must be a scalar, (F,) = ({F},) or (N, F) = ({N}, {F}), got {w.shape}")


def _gain_batch(K: np.ndarray, N: int, F: int, name: str, xp=None) -> np.ndarray:
    """Per-finger 3-vector gains, (F, 3) or (N, F, 3) -> (N, F, 3)."""
    xp = xp or namespace(K)
    K = xp.asarray(K, dtype=float)
    if K.shape == (F, 3):
        return xp.broadcast_to(K, (N, F, 3))
    if K.shape != (N, F, 3):
        raise ValueError(f"{name} must have shape (F, 3) or (N, F, 3) = ({N}, {F}, 3), got {K.shape}")
    return K


def tip_forces_to_torques(J: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """``J_iᵀ F_i`` for every finger: J (N, F, 3, n), forces (N, F, 3) -> (N, F, n)."""
    if forces.shape != J.shape[:3]:
        raise ValueError(f"forces must have shape {J.shape[:3]} to match J, got {forces.shape}")
    return namespace(J, forces).einsum("nfkj,nfk->nfj", J, forces)

