"""Rotation conversions against MuJoCo's own (mju_axisAngle2Quat, mju_quat2Mat)."""

import mujoco
import numpy as np

from tsigl.rotations import axis_angle_to_mat, mat_to_quat, quat_to_mat


def _mujoco_mat(axis, angle):
    q, R = np.zeros(4), np.zeros(9)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, float) / np.linalg.norm(axis), float(angle))
    mujoco.mju_quat2Mat(R, q)
    return R.reshape(3, 3)


def test_axis_angle_matches_mujoco_batched_and_single():
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(50, 3)) * 3.0  # not unit: the function normalizes
    angles = rng.uniform(-np.pi, np.pi, 50)
    got = axis_angle_to_mat(axes, angles)
    want = np.stack([_mujoco_mat(a, t) for a, t in zip(axes, angles)])
    np.testing.assert_allclose(got, want, atol=1e-12)
    np.testing.assert_allclose(axis_angle_to_mat(axes[0], angles[0]), want[0], atol=1e-12)


def test_quaternion_round_trip_and_mujoco_agreement():
    rng = np.random.default_rng(1)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = quat_to_mat(q)
    for qi, Ri in zip(q, R):
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, qi)
        np.testing.assert_allclose(Ri, m.reshape(3, 3), atol=1e-12)
    back = mat_to_quat(R)
    np.testing.assert_allclose(back, np.where(q[:, :1] < 0, -q, q), atol=1e-10)
