"""Rotation conversions on batched arrays (leading axes are free): quaternions in MuJoCo's w, x, y, z
order, rotation matrices, and axis-angle. Shared by the simulator, the tasks, the experiments and the
videos, so that each conversion exists once."""

from __future__ import annotations

import numpy as np


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from unit quaternions (..., 4) in MuJoCo's w, x, y, z order."""
    quat = np.asarray(quat, dtype=float)
    w, x, y, z = (quat[..., k] for k in range(4))
    out = np.empty(quat.shape[:-1] + (3, 3))
    xx, yy, zz, xy, xz, yz, wx, wy, wz = x * x, y * y, z * z, x * y, x * z, y * z, w * x, w * y, w * z
    out[..., 0, 0] = 1 - 2 * (yy + zz)
    out[..., 0, 1] = 2 * (xy - wz)
    out[..., 0, 2] = 2 * (xz + wy)
    out[..., 1, 0] = 2 * (xy + wz)
    out[..., 1, 1] = 1 - 2 * (xx + zz)
    out[..., 1, 2] = 2 * (yz - wx)
    out[..., 2, 0] = 2 * (xz - wy)
    out[..., 2, 1] = 2 * (yz + wx)
    out[..., 2, 2] = 1 - 2 * (xx + yy)
    return out


def mat_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) as w, x, y, z with w >= 0 of rotation matrices (..., 3, 3) (Shepperd's method)."""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    # 4 w², 4 x², 4 y², 4 z²; dividing by the largest avoids the cancellation near 180° rotations
    sq = np.stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    k = np.argmax(sq, -1)
    s = np.sqrt(np.maximum(np.take_along_axis(sq, k[..., None], -1)[..., 0], 1e-12))  # 2 |q_k|
    d21, d02, d10 = R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]
    s01, s02, s12 = R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1]
    cand = np.stack([
        np.stack([s * s, d21, d02, d10], -1),
        np.stack([d21, s * s, s01, s02], -1),
        np.stack([d02, s01, s * s, s12], -1),
        np.stack([d10, s02, s12, s * s], -1),
    ], -2)  # (..., 4 cases, 4), each row = 2 s q
    q = np.take_along_axis(cand, k[..., None, None], -2)[..., 0, :] / (2 * s[..., None])
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def axis_angle_to_mat(axis: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Rodrigues: axes (..., 3) (normalized here) and angles (...) rad -> rotation matrices (..., 3, 3)."""
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    zero = np.zeros_like(x)
    K = np.stack([np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2)
    angle = np.asarray(angle, dtype=float)
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


__all__ = ["axis_angle_to_mat", "mat_to_quat", "quat_to_mat"]
