"""Tests of the FTODG controller math (tsigl.control.ftodg)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tsigl.control import ftodg as fg
from tsigl.control.ftodg import FTODGConfig, HandState

# joints per finger in the canonical order th, ff, mf, rf, lf; padded to 5
N_JOINTS = {"th": 5, "ff": 4, "mf": 4, "rf": 4, "lf": 5}


def rot(axis: np.ndarray, theta: float) -> np.ndarray:
    """Rodrigues rotation matrix."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def angle_between(R1: np.ndarray, R2: np.ndarray) -> np.ndarray:
    """(N,) rotation angle of R1ᵀ R2."""
    tr = np.einsum("nij,nij->n", R1, R2)
    return np.arccos(np.clip((tr - 1) / 2, -1, 1))


def grasp_tips(n_env: int, fingers: tuple[str, ...], rng: np.random.Generator, noise: float = 0.004):
    """Realistic fingertip layouts (m) around a grasp centre, palm facing +z.

    The thumb opposes the fingers: fingers on a row at y = +r, the thumb at y = −r; tips a bit above
    the palm. Each env gets a random rigid rotation about z, a random offset and tip noise.
    """
    base = {
        "th": np.array([0.000, -0.022, 0.000]),
        "ff": np.array([-0.022, 0.016, 0.003]),
        "mf": np.array([0.000, 0.020, 0.000]),
        "rf": np.array([0.021, 0.016, -0.003]),
        "lf": np.array([0.038, 0.008, -0.006]),
    }
    P = np.stack([base[f] for f in fingers])
    out = []
    for _ in range(n_env):
        R = rot(np.array([0, 0, 1.0]) + 0.2 * rng.normal(size=3), rng.uniform(-np.pi, np.pi))
        out.append(P @ R.T + np.array([0.97, 0.82, 0.2]) + noise * rng.normal(size=P.shape))
    return np.array(out)


def random_state(n_env: int, fingers: tuple[str, ...], rng, **kw) -> HandState:
    F, n = len(fingers), 5
    mask = np.zeros((F, n), bool)
    for i, f in enumerate(fingers):
        mask[i, : N_JOINTS[f]] = True
    J = rng.normal(scale=0.05, size=(n_env, F, 3, n)) * mask[None, :, None, :]
    qd = rng.normal(size=(n_env, F, n)) * mask
    return HandState(grasp_tips(n_env, fingers, rng), J, qd, mask, **kw)


# --------------------------------------------------------------------------------------------------
# (1)-(2)
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("F", [3, 4, 5])
def test_equilibrium_forces_zero_net_force_and_moment(F):
    rng = np.random.default_rng(F)
    tips = rng.normal(scale=0.05, size=(50, F, 3))
    f_d = rng.uniform(5, 400, size=(50, F))
    x_vf = fg.virtual_frame_position(tips, f_d)
    forces = fg.stable_tip_forces(tips, f_d)
    assert np.abs(forces.sum(axis=1)).max() < 1e-12 * 400
    moment = np.cross(tips - x_vf[:, None], forces).sum(axis=1)
    assert np.abs(moment).max() < 1e-12 * 400
    # the forces are not trivially zero and point at X_VF
    assert np.all(np.einsum("nfk,nfk->nf", forces, x_vf[:, None] - tips) > 0)


def test_virtual_frame_is_weighted_centroid():
    tips = np.array([[[0.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0]]])
    np.testing.assert_allclose(fg.virtual_frame_position(tips, [2.0, 1.0, 1.0]), [[0.25, 0.25, 0]])
    np.testing.assert_allclose(fg.virtual_frame_position(tips, 7.0), [[1 / 3, 1 / 3, 0]])


def test_u_stable_matches_formula_and_masks_padding():
    rng = np.random.default_rng(0)
    st = random_state(7, ("th", "ff", "mf", "rf"), rng)
    f_d = np.array([100.0, 200.0, 150.0, 120.0])
    u = fg.u_stable(st.J, st.tips, st.qd, f_d, 0.05, st.joint_mask)
    x_vf = (f_d[None, :, None] * st.tips).sum(1) / f_d.sum()
    for n in range(7):
        for i in range(4):
            expect = f_d[i] * st.J[n, i].T @ (x_vf[n] - st.tips[n, i]) - 0.05 * st.qd[n, i]
            expect[~st.joint_mask[i]] = 0.0
            np.testing.assert_allclose(u[n, i], expect, atol=1e-14)
    # padded qd entries must not leak into torques even if nonzero
    qd = st.qd + 1.0
    u2 = fg.u_stable(st.J, st.tips, qd, f_d, 0.05, st.joint_mask)
    assert np.all(u2[:, ~st.joint_mask] == 0.0)


def test_ftodg_torques_matches_pieces():
    rng = np.random.default_rng(1)
    fingers = ("th", "ff", "mf", "rf")
    st = random_state(5, fingers, rng)
    cfg = FTODGConfig(fingers=fingers, f_d=(150.0, 200.0, 200.0, 100.0), damping=(0.03, 0.02, 0.02, 0.01))
    P = rng.uniform(0, 300, size=(5, 4, 3))
    O_n = rng.uniform(0, 5, size=(5, 4, 3))
    O_t = rng.uniform(0, 5, size=(5, 4, 3))
    x_d = np.array([0.98, 0.81, 0.21])
    R_d = rot([0.3, -0.2, 1.0], 0.4)
    res = fg.ftodg_torques(st, cfg, P=P, O_n=O_n, O_t=O_t, x_d=x_d, R_d=R_d)
    C = np.array(cfg.damping)[:, None] * np.ones(5)
    us = fg.u_stable(st.J, st.tips, st.qd, cfg.f_d_array, C, st.joint_mask)
    up = fg.u_pos(st.J, P, fg.position_error(x_d, res.x_vf))
    R_vf = fg.vf_orientation(st.tips, cfg.frame_idx, cfg.palm_normal)
    sp = fg.split_normal_tangent(fg.orientation_error(R_vf, R_d), R_vf[:, :, 2])
    l_n, l_t = fg.moment_arms(st.tips, res.x_vf, R_vf[:, :, 2], sp.omega_t)
    uo = fg.u_ori(st.J, O_n, O_t, l_n, l_t, sp.omega_n, sp.omega_t)
    np.testing.assert_allclose(res.u, us + up + uo, atol=1e-13)
    np.testing.assert_allclose(res.u_stable, us, atol=1e-13)
    np.testing.assert_allclose(res.R_vf, R_vf)
    np.testing.assert_allclose(res.l_t, l_t)
    # padded qd entries are ignored: torques there are exactly 0 and real joints unchanged
    st_pad = dataclasses.replace(st, qd=st.qd + 3.0 * ~st.joint_mask)
    res_pad = fg.ftodg_torques(st_pad, cfg, P=P, O_n=O_n, O_t=O_t, x_d=x_d, R_d=R_d)
    assert np.all(res_pad.u[:, ~st.joint_mask] == 0.0)
    np.testing.assert_allclose(res_pad.u, res.u, atol=1e-15)
    # without gains: only u_stable
    res0 = fg.ftodg_torques(st, cfg)
    np.testing.assert_allclose(res0.u, us, atol=1e-13)
    assert res0.e_pos is None and res0.omega is None and res0.u_pos is None


# --------------------------------------------------------------------------------------------------
# VF orientation and orientation error
# --------------------------------------------------------------------------------------------------
def test_vf_orientation_is_right_handed_and_faces_away_from_palm():
    rng = np.random.default_rng(2)
    tips = rng.normal(scale=0.03, size=(200, 3, 3))
    pn = np.array([0.2, -0.3, 1.0])
    R = fg.vf_orientation(tips, (1, 2, 0), pn)
    np.testing.assert_allclose(R.transpose(0, 2, 1) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    assert np.all(R[:, :, 2] @ pn > 0)
    # r_x points from x1 (ff) to x3 (th); r_z is normal to the tip plane
    rx = tips[:, 0] - tips[:, 1]
    np.testing.assert_allclose(R[:, :, 0], rx / np.linalg.norm(rx, axis=1, keepdims=True), atol=1e-12)
    assert np.abs(np.einsum("nk,nk->n", R[:, :, 2], tips[:, 2] - tips[:, 1])).max() < 1e-12
    # flipping the palm normal flips r_z and r_y but keeps r_x, det stays +1
    R2 = fg.vf_orientation(tips, (1, 2, 0), -pn)
    np.testing.assert_allclose(R2[:, :, 0], R[:, :, 0])
    np.testing.assert_allclose(R2[:, :, 1:], -R[:, :, 1:])
    np.testing.assert_allclose(np.linalg.det(R2), 1.0, atol=1e-12)


def test_vf_orientation_known_frame():
    # ff at origin, th on +x, mf on +y-ish -> (mf−ff) × r_x = -z, flipped to +z by the palm normal
    tips = np.array([[[1.0, 0, 0], [0.0, 0, 0], [0.3, 1.0, 0]]])  # th, ff, mf
    R = fg.vf_orientation(tips)
    np.testing.assert_allclose(R[0], np.eye(3), atol=1e-12)
    # palm facing −z: r_z = −z, r_y = −y
    np.testing.assert_allclose(
        fg.vf_orientation(tips, palm_normal=(0, 0, -1))[0], np.diag([1.0, -1, -1]), atol=1e-12
    )


def test_orientation_error_is_two_sin_theta_axis():
    rng = np.random.default_rng(3)
    for _ in range(20):
        R_vf = np.stack([rot(rng.normal(size=3), rng.uniform(0, np.pi)) for _ in range(4)])
        axes = rng.normal(size=(4, 3))
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        th = rng.uniform(0.01, np.pi / 2 - 0.01, size=4)
        R_d = np.stack([rot(a, t) @ R for a, t, R in zip(axes, th, R_vf)])
        omega = fg.orientation_error(R_vf, R_d)
        np.testing.assert_allclose(omega, 2 * np.sin(th)[:, None] * axes, atol=1e-12)
        # equals the literal sum of cross products
        lit = sum(np.cross(R_vf[:, :, k], R_d[:, :, k]) for k in range(3))
        np.testing.assert_allclose(omega, lit, atol=1e-12)
        # a small rotation of R_VF about +omega reduces the angle to R_d
        stepped = np.stack([rot(w, 0.01) @ R for w, R in zip(omega, R_vf)])
        assert np.all(angle_between(stepped, R_d) < angle_between(R_vf, R_d))


def test_orientation_error_with_object_sensing():
    rng = np.random.default_rng(4)
    R_vf = np.stack([rot(rng.normal(size=3), 1.0) for _ in range(3)])
    offset = rot([1, 2, 3], 0.7)  # object is rigidly attached to the VF: R_obj = R_vf @ offset
    R_obj = R_vf @ offset
    axis, th = np.array([0.0, 0.6, 0.8]), 0.5
    R_d = rot(axis, th) @ R_obj  # the object goal is a rotation of the current object pose
    omega = fg.orientation_error(R_vf, R_d, R_obj)
    np.testing.assert_allclose(omega, np.broadcast_to(2 * np.sin(th) * axis, (3, 3)), atol=1e-12)


def test_split_normal_tangent():
    rng = np.random.default_rng(5)
    omega = rng.normal(size=(10, 3))
    rz = rng.normal(size=(10, 3))
    rz /= np.linalg.norm(rz, axis=1, keepdims=True)
    sp = fg.split_normal_tangent(omega, rz)
    np.testing.assert_allclose(sp.omega_n + sp.omega_t, omega)
    np.testing.assert_allclose(np.cross(sp.omega_n, rz), 0, atol=1e-14)
    np.testing.assert_allclose(np.einsum("nk,nk->n", sp.omega_t, rz), 0, atol=1e-14)
    np.testing.assert_allclose(sp.e_n[:, None] * sp.omega_n_hat, sp.omega_n, atol=1e-14)
    np.testing.assert_allclose(sp.e_t[:, None] * sp.omega_t_hat, sp.omega_t, atol=1e-14)
    # zero error -> zero unit vectors, no NaN
    sp0 = fg.split_normal_tangent(np.zeros((2, 3)), rz[:2])
    assert np.all(sp0.omega_t_hat == 0) and np.all(sp0.omega_n_hat == 0)


def test_moment_arms_tangent_zero_when_omega_t_tiny():
    rng = np.random.default_rng(6)
    tips = grasp_tips(3, ("th", "ff", "mf"), rng)
    x_vf = tips.mean(1)
    R = fg.vf_orientation(tips)
    l_n, l_t = fg.moment_arms(tips, x_vf, R[:, :, 2], 1e-12 * R[:, :, 0])
    assert np.all(l_t == 0.0)
    np.testing.assert_allclose(np.linalg.norm(l_n, axis=-1), 1.0)


# --------------------------------------------------------------------------------------------------
# reorientation moments and closed-loop direction checks
# --------------------------------------------------------------------------------------------------
def _ori_setup(fingers, seed, n_env=40):
    rng = np.random.default_rng(seed)
    tips = grasp_tips(n_env, fingers, rng)
    f_d = np.full(len(fingers), 200.0)
    x_vf = fg.virtual_frame_position(tips, f_d)
    idx = tuple(fingers.index(f) for f in ("ff", "mf", "th"))
    R_vf = fg.vf_orientation(tips, idx)
    axes = rng.normal(size=(n_env, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    th = rng.uniform(0.05, 1.2, size=n_env)
    R_d = np.stack([rot(a, t) @ R for a, t, R in zip(axes, th, R_vf)])
    omega = fg.orientation_error(R_vf, R_d)
    sp = fg.split_normal_tangent(omega, R_vf[:, :, 2])
    l_n, l_t = fg.moment_arms(tips, x_vf, R_vf[:, :, 2], sp.omega_t)
    return tips, f_d, x_vf, idx, R_vf, R_d, sp, l_n, l_t


@pytest.mark.parametrize("fingers", [("th", "ff", "mf"), ("th", "ff", "mf", "rf")])
def test_orientation_forces_make_moments_along_omega(fingers):
    tips, _, x_vf, _, _, _, sp, l_n, l_t = _ori_setup(fingers, 7)
    ones = np.ones(tips.shape)
    f_n, f_t = fg.orientation_tip_forces(ones, ones, l_n, l_t, sp.omega_n, sp.omega_t)
    r = tips - x_vf[:, None]
    m_n = np.cross(r, f_n).sum(1)
    m_t = np.cross(r, f_t).sum(1)

    def cos(a, b):
        return np.einsum("nk,nk->n", a, b) / (np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1))

    # normal: exactly parallel for 3 fingers (tips and X_VF lie in the VF plane), nearly for 4
    assert np.all(cos(m_n, sp.omega_n) > (1 - 1e-9 if len(fingers) == 3 else 0.95))
    # tangential: a positive component along omega_t; parallel only up to the grasp's asymmetry
    # (the LASA arm l_t gives the moment Σ|r_i|(r̂_i·ŝ)[(r̂_i·ŝ) ω̂_t − (r̂_i·ω̂_t) ŝ], see the symmetric test)
    c_t = cos(m_t, sp.omega_t)
    assert np.all(c_t > 0.5), c_t.min()
    assert np.median(c_t) > 0.9
    # different isotropic gains per finger: the components along ω_n and ω_t stay positive
    rng = np.random.default_rng(70)
    g_n = rng.uniform(0.1, 5, size=tips.shape[:2] + (1,)) * np.ones(3)
    g_t = rng.uniform(0.1, 5, size=tips.shape[:2] + (1,)) * np.ones(3)
    f_n, f_t = fg.orientation_tip_forces(g_n, g_t, l_n, l_t, sp.omega_n, sp.omega_t)
    assert np.all(cos(np.cross(r, f_n).sum(1), sp.omega_n) > 0.9)
    assert np.all(cos(np.cross(r, f_t).sum(1), sp.omega_t) > 0)


def test_tangential_moment_exactly_parallel_for_symmetric_grasp():
    # equilateral triangle, equal f_d: Σ r rᵀ is isotropic in the plane, so the moment is ∥ ω_t
    ang = np.array([90, 210, 330]) * np.pi / 180
    tips = 0.02 * np.stack([np.cos(ang), np.sin(ang), 0 * ang], -1)[None]  # th, ff, mf
    x_vf = fg.virtual_frame_position(tips, 1.0)
    R = fg.vf_orientation(tips)
    for w in ([1.0, 0.3, 0.2], [-0.4, 1.0, -0.5], [0.1, -0.7, 0.9]):
        sp = fg.split_normal_tangent(np.array([w]), R[:, :, 2])
        l_n, l_t = fg.moment_arms(tips, x_vf, R[:, :, 2], sp.omega_t)
        ones = np.ones((1, 3, 3))
        _, f_t = fg.orientation_tip_forces(ones, ones, l_n, l_t, sp.omega_n, sp.omega_t)
        m = np.cross(tips - x_vf[:, None], f_t).sum(1)
        np.testing.assert_allclose(np.cross(m, sp.omega_t), 0, atol=1e-15)
        assert float(m[0] @ sp.omega_t[0]) > 0


@pytest.mark.parametrize("fingers", [("th", "ff", "mf"), ("th", "ff", "mf", "rf")])
def test_orientation_step_rotates_vf_toward_goal(fingers):
    tips, _, _, idx, R_vf, R_d, sp, l_n, l_t = _ori_setup(fingers, 8)
    # equal gains for all fingers and axes (per env). Unequal gains keep the net moment's component
    # along ω positive (tested above) but may tilt the kinematic VF triangle the other way.
    rng = np.random.default_rng(9)
    O_n = rng.uniform(1, 5, size=(len(tips), 1, 1)) * np.ones(tips.shape)
    O_t = rng.uniform(1, 5, size=(len(tips), 1, 1)) * np.ones(tips.shape)
    f_n, f_t = fg.orientation_tip_forces(O_n, O_t, l_n, l_t, sp.omega_n, sp.omega_t)
    before = angle_between(R_vf, R_d)
    for forces in (f_n + f_t, f_n, f_t):
        stepped = fg.vf_orientation(tips + 1e-5 * forces, idx)
        moved = np.linalg.norm(forces, axis=(1, 2)) > 1e-9
        assert np.all(angle_between(stepped, R_d)[moved] < before[moved])


def test_position_step_moves_vf_toward_goal():
    rng = np.random.default_rng(10)
    tips = grasp_tips(50, ("th", "ff", "mf", "rf"), rng)
    f_d = rng.uniform(50, 300, size=4)
    x_vf = fg.virtual_frame_position(tips, f_d)
    x_d = x_vf + rng.normal(scale=0.01, size=x_vf.shape)
    e = fg.position_error(x_d, x_vf)
    P = rng.uniform(10, 300, size=(50, 4, 3))
    forces = fg.position_tip_forces(P, e)
    assert np.all(np.einsum("nfk,nk->n", forces, e) > 0)
    x_new = fg.virtual_frame_position(tips + 1e-5 * forces, f_d)
    assert np.all(np.linalg.norm(x_new - x_d, axis=1) < np.linalg.norm(x_vf - x_d, axis=1))


# --------------------------------------------------------------------------------------------------
# sensing modes
# --------------------------------------------------------------------------------------------------
def test_sensing_off_ignores_object_and_on_uses_it():
    rng = np.random.default_rng(11)
    fingers = ("th", "ff", "mf")
    st_a = random_state(
        4,
        fingers,
        rng,
        obj_pos=rng.normal(size=(4, 3)),
        obj_rot=np.stack([rot(rng.normal(size=3), 0.3) for _ in range(4)]),
    )
    st_b = dataclasses.replace(
        st_a, obj_pos=st_a.obj_pos + 0.01, obj_rot=np.stack([rot([1, 0, 0], 0.2) @ R for R in st_a.obj_rot])
    )
    x_d, R_d = np.array([0.97, 0.82, 0.21]), rot([0, 0, 1], 0.3)
    off = FTODGConfig(fingers=fingers)
    on = dataclasses.replace(off, sense_object_position=True, sense_object_orientation=True)
    ta, tb = fg.ftodg_terms(st_a, off, x_d, R_d), fg.ftodg_terms(st_b, off, x_d, R_d)
    np.testing.assert_array_equal(ta.e_pos, tb.e_pos)
    np.testing.assert_array_equal(ta.omega, tb.omega)
    np.testing.assert_allclose(ta.e_pos, x_d - ta.x_vf)
    ta, tb = fg.ftodg_terms(st_a, on, x_d, R_d), fg.ftodg_terms(st_b, on, x_d, R_d)
    np.testing.assert_allclose(ta.e_pos, x_d - st_a.obj_pos, atol=1e-15)
    assert np.all(np.abs(ta.e_pos - tb.e_pos) > 1e-3)
    assert np.all(np.linalg.norm(ta.omega - tb.omega, axis=1) > 1e-3)
    with pytest.raises(ValueError, match="obj_pos"):
        fg.ftodg_terms(dataclasses.replace(st_a, obj_pos=None), on, x_d, R_d)
    with pytest.raises(ValueError, match="obj_rot"):
        fg.ftodg_terms(dataclasses.replace(st_a, obj_rot=None), on, None, R_d)


# --------------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------------
def test_hand_state_validation():
    rng = np.random.default_rng(12)
    st = random_state(2, ("th", "ff", "mf"), rng)
    tips, J, qd, mask = st.tips, st.J, st.qd, st.joint_mask
    with pytest.raises(ValueError, match="tips"):
        HandState(tips[..., :2], J, qd, mask)
    bad = tips.copy()
    bad[0, 1, 2] = np.nan
    with pytest.raises(ValueError, match="tips contains NaN"):
        HandState(bad, J, qd, mask)
    with pytest.raises(ValueError, match="J must"):
        HandState(tips, J[:, :2], qd, mask)
    with pytest.raises(ValueError, match="qd"):
        HandState(tips, J, qd[..., :4], mask)
    with pytest.raises(ValueError, match="joint_mask"):
        HandState(tips, J, qd, mask[:2])
    J2 = J.copy()
    J2[0, 1, 0, 4] = 1.0  # ff has 4 joints: column 4 is padding
    with pytest.raises(ValueError, match="padding"):
        HandState(tips, J2, qd, mask)
    with pytest.raises(ValueError, match="obj_pos"):
        HandState(tips, J, qd, mask, obj_pos=np.zeros((3, 3)))
    with pytest.raises(ValueError, match="obj_rot"):
        HandState(tips, J, qd, mask, obj_rot=np.zeros((2, 3)))
    assert HandState(tips, J, qd).joint_mask.all()


def test_config_validation():
    # another hand's names are labels like the Shadow Hand's; its R_VF fingers must then be named too
    with pytest.raises(ValueError, match=r"\['mf'\] are not in fingers .*vf_frame_fingers=\('ff', 'index', 'th'\)"):
        FTODGConfig(fingers=("th", "ff", "index"))
    own = FTODGConfig(fingers=("thumb", "index", "middle"), vf_frame_fingers=("index", "middle", "thumb"))
    assert own.frame_idx == (1, 2, 0) == FTODGConfig().frame_idx
    with pytest.raises(ValueError, match="repeated finger names"):
        FTODGConfig(fingers=("a", "b", "a"), vf_frame_fingers=("a", "b", "a"))
    with pytest.raises(ValueError, match="non-empty strings"):
        FTODGConfig(fingers=("a", "b", 3))
    with pytest.raises(ValueError, match="a sequence of finger names, got the string"):
        FTODGConfig(fingers="thf")
    with pytest.raises(ValueError, match="at least 3"):
        FTODGConfig(fingers=("th", "ff"))
    with pytest.raises(ValueError, match="f_d"):
        FTODGConfig(f_d=0.0)
    with pytest.raises(ValueError, match="f_d"):
        FTODGConfig(f_d=(1.0, 2.0))
    with pytest.raises(ValueError, match="damping"):
        FTODGConfig(damping=-0.1)
    with pytest.raises(ValueError, match="vf_frame_fingers"):
        FTODGConfig(fingers=("th", "ff", "rf"))
    with pytest.raises(ValueError, match="palm_normal"):
        FTODGConfig(palm_normal=(0.0, 0.0, 0.0))
    cfg = FTODGConfig(fingers=["th", "ff", "mf", "rf"], f_d=[1.0, 2.0, 3.0, 4.0])
    assert cfg.fingers == ("th", "ff", "mf", "rf") and cfg.frame_idx == (1, 2, 0)
    hash(cfg)


def test_function_shape_errors():
    rng = np.random.default_rng(13)
    st = random_state(3, ("th", "ff", "mf"), rng)
    with pytest.raises(ValueError, match="f_d"):
        fg.virtual_frame_position(st.tips, np.ones(4))
    with pytest.raises(ValueError, match="J must"):
        fg.u_stable(st.J[:, :2], st.tips, st.qd, 1.0, 0.0)
    with pytest.raises(ValueError, match="qd"):
        fg.u_stable(st.J, st.tips, st.qd[:2], 1.0, 0.0)
    with pytest.raises(ValueError, match="x_d"):
        fg.position_error(np.zeros(2), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="P must"):
        fg.u_pos(st.J, np.ones((3, 3)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="R_d"):
        fg.orientation_error(np.broadcast_to(np.eye(3), (3, 3, 3)), np.eye(2))
    with pytest.raises(ValueError, match="collinear"):
        line = np.zeros((1, 3, 3))
        line[0, :, 0] = [0.0, 1.0, 2.0]
        fg.vf_orientation(line)
    with pytest.raises(ValueError, match="coincides"):
        fg.normal_moment_arms(np.zeros((1, 3, 3)), np.zeros((1, 3)))
    cfg = FTODGConfig(fingers=("th", "ff", "mf", "rf"))
    with pytest.raises(ValueError, match="fingers"):
        fg.ftodg_terms(st, cfg)
    with pytest.raises(ValueError, match="x_d"):
        fg.ftodg_torques(st, FTODGConfig(), P=np.ones((3, 3, 3)))
    with pytest.raises(ValueError, match="together"):
        fg.ftodg_apply(st, fg.ftodg_terms(st, FTODGConfig(), R_d=np.eye(3)), O_n=np.ones((3, 3, 3)))


def test_reposition_does_not_need_the_vf_frame():
    """Collinear frame tips leave R_VF undefined: reposition still gives eq. (3) torques, reorient raises."""
    rng = np.random.default_rng(7)
    fingers = ("th", "ff", "mf")
    st = random_state(4, fingers, rng)
    # th, ff and mf on one line through the grasp: the frame's r_z = (x2 - x1) × r_x is zero
    line = np.array([0.01, 0.02, -0.005])
    tips = st.tips[:, :1] + np.array([0.0, 1.0, 2.5])[None, :, None] * line
    st = dataclasses.replace(st, tips=tips)
    cfg = FTODGConfig(fingers=fingers, f_d=(200.0, 150.0, 150.0))
    P = rng.uniform(0, 300, size=(4, 3, 3))
    x_d = tips.mean(axis=1) + 0.01
    res = fg.ftodg_torques(st, cfg, P=P, x_d=x_d)
    assert res.R_vf is None and res.omega is None
    C = cfg.damping_array[:, None] * np.ones(5)
    us = fg.u_stable(st.J, tips, st.qd, cfg.f_d_array, C, st.joint_mask)
    up = fg.u_pos(st.J, P, fg.position_error(x_d, res.x_vf))
    np.testing.assert_allclose(res.u, us + up, atol=1e-13)
    assert np.abs(up).max() > 1e-3  # the reposition term is really there
    with pytest.raises(ValueError, match="collinear"):
        fg.ftodg_torques(st, cfg, P=P, x_d=x_d, R_d=np.eye(3))
