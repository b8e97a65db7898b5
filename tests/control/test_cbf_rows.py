"""Tests of the CBF barrier rows and the gain filter (tsigl.control.cbf)."""

from __future__ import annotations

import dataclasses
import importlib.util

import numpy as np
import pytest

from tsigl.control import cbf
from tsigl.control import ftodg as fg
from tsigl.control.cbf import CBFConfig, CBFFilter
from tsigl.control.ftodg import FTODGConfig, HandState

from .test_ftodg import N_JOINTS, grasp_tips, rot

METHODS = ["exact"] + (["reference"] if importlib.util.find_spec("daqp") else [])


def make_state(n_env, fingers, rng, rank_deficient=False, qd_scale=1.0):
    F, n = len(fingers), 5
    mask = np.zeros((F, n), bool)
    for i, f in enumerate(fingers):
        mask[i, : N_JOINTS[f]] = True
    J = rng.normal(scale=0.05, size=(n_env, F, 3, n)) * mask[None, :, None, :]
    if rank_deficient:  # finger 1 of env 0 has a rank-2 Jacobian (e.g. a straightened finger)
        J[0, 1, 2] = 0.7 * J[0, 1, 0] - 0.2 * J[0, 1, 1]
    qd = qd_scale * rng.normal(size=(n_env, F, n)) * mask
    return HandState(grasp_tips(n_env, fingers, rng), J, qd, mask)


def setup(skill, n_env=16, seed=0, goal_offset=0.01, **kw):
    rng = np.random.default_rng(seed)
    fingers = ("th", "ff", "mf") if skill == "reposition" else ("th", "ff", "mf", "rf")
    st = make_state(n_env, fingers, rng, **kw)
    cfg = FTODGConfig(fingers=fingers, sense_object_orientation=False)
    x_vf = fg.virtual_frame_position(st.tips, cfg.f_d_array)
    x_d = x_vf + rng.normal(scale=goal_offset, size=x_vf.shape)
    R_vf = fg.vf_orientation(st.tips, cfg.frame_idx)
    R_d = np.stack([rot(rng.normal(size=3), rng.uniform(0.1, 1.0)) @ R for R in R_vf])
    terms = fg.ftodg_terms(st, cfg, x_d, R_d)
    return rng, st, cfg, terms


def gains_to_kwargs(skill, K):
    if skill == "reposition":
        return {"P": K}
    O_n, O_t = cbf.split_reorient_gains(K)
    return {"O_n": O_n, "O_t": O_t}


def projected_forces(st, terms, skill, K):
    """d_i · pinv(J_iᵀ) u_i, with u from the FTODG torques at gains K."""
    u = fg.ftodg_apply(st, terms, **gains_to_kwargs(skill, K)).u
    Fi = cbf.static_tip_forces(st.J, u)
    return np.einsum("nfk,nfk->nf", terms.l_n, Fi)


# --------------------------------------------------------------------------------------------------
# rows
# --------------------------------------------------------------------------------------------------
def test_static_tip_forces_inverts_jacobian_transpose():
    rng = np.random.default_rng(1)
    st = make_state(8, ("th", "ff", "mf", "rf"), rng)
    F0 = rng.normal(size=(8, 4, 3))
    u = fg.tip_forces_to_torques(st.J, F0)
    np.testing.assert_allclose(cbf.static_tip_forces(st.J, u), F0, atol=1e-10)


def test_force_pinv_matches_svd_pinv_including_singular_fingers():
    rng = np.random.default_rng(11)
    st = make_state(6, ("th", "ff", "mf", "rf"), rng, rank_deficient=True)
    J = st.J.copy()
    J[2, 3] = 0.0  # a finger with an all-zero Jacobian
    expect = np.linalg.pinv(np.swapaxes(J, -1, -2))
    np.testing.assert_allclose(cbf.force_pinv(J), expect, atol=1e-9)
    _, bad = cbf._inv3_sym(J)
    assert bad[0, 1] and bad[2, 3] and bad.sum() == 2


@pytest.mark.parametrize("skill", ["reposition", "reorient"])
@pytest.mark.parametrize("rank_deficient", [False, True])
def test_rows_match_direct_force_projection(skill, rank_deficient):
    rng, st, cfg, terms = setup(skill, seed=2, rank_deficient=rank_deficient)
    a, b = cbf.grasp_force_rows(st, terms, cfg, skill)
    G = cbf.GAINS_PER_FINGER[skill]
    assert a.shape == (16, st.num_fingers, G) and b.shape == (16, st.num_fingers)
    for _ in range(5):
        K = rng.uniform(0, 1, size=a.shape) * cbf.DEFAULT_K_MAX[skill]
        direct = projected_forces(st, terms, skill, K)
        np.testing.assert_allclose(np.einsum("nfg,nfg->nf", a, K) + b, direct, atol=1e-9, rtol=0)
    # b is the projected force of u_stable alone
    np.testing.assert_allclose(b, projected_forces(st, terms, skill, np.zeros(a.shape)), atol=1e-9)


def test_reposition_rows_reduce_to_d_times_e_pos_for_full_rank():
    _, st, cfg, terms = setup("reposition", seed=3)
    a, _ = cbf.grasp_force_rows(st, terms, cfg, "reposition")
    np.testing.assert_allclose(a, terms.l_n * terms.e_pos[:, None, :], atol=1e-12)
    # with qd = 0, b is the equilibrium force magnitude f_d |X_VF − X_i|
    st0 = dataclasses.replace(st, qd=np.zeros_like(st.qd))
    t0 = fg.ftodg_terms(st0, cfg, terms.x_vf + terms.e_pos)
    _, b0 = cbf.grasp_force_rows(st0, t0, cfg, "reposition")
    np.testing.assert_allclose(b0, np.linalg.norm(t0.f_stable, axis=-1), atol=1e-10)


def test_reorient_rows_structure():
    """Isotropic orientation gains barely load the grasp direction d_i = l_n,i (full-rank J):
    l_n × ω_n ⊥ l_n exactly, and l_t × ω_t ∥ r_z ⊥ l_n for tips in the VF plane (3 fingers).
    So the rows sum to ~0 over each 3-gain block; only unequal per-axis gains change the force."""
    _, st, cfg, terms = setup("reorient", seed=9)
    a, _ = cbf.grasp_force_rows(st, terms, cfg, "reorient")
    assert np.abs(a[..., :3].sum(-1)).max() < 1e-12  # O_n = o·(1, 1, 1) leaves the force unchanged
    assert np.abs(a[..., :3]).max() > 1e-3  # per-axis O_n do change it
    assert np.abs(a[..., 3:].sum(-1)).max() > 1e-6  # O_t: through rf's offset from the ff-mf-th plane
    st3 = dataclasses.replace(
        st, tips=st.tips[:, :3], J=st.J[:, :3], qd=st.qd[:, :3], joint_mask=st.joint_mask[:3]
    )
    cfg3 = FTODGConfig()
    t3 = fg.ftodg_terms(st3, cfg3, terms.x_vf, np.eye(3))
    a3, _ = cbf.grasp_force_rows(st3, t3, cfg3, "reorient")
    assert np.abs(a3.reshape(*a3.shape[:2], 2, 3).sum(-1)).max() < 1e-12


def test_rows_errors():
    _, st, cfg, terms = setup("reposition", seed=4)
    with pytest.raises(ValueError, match="unknown skill 'spin'.*reposition, reorient"):
        cbf.grasp_force_rows(st, terms, cfg, "spin")
    no_goal = fg.ftodg_terms(st, cfg)
    with pytest.raises(ValueError, match="e_pos"):
        cbf.grasp_force_rows(st, no_goal, cfg, "reposition")
    with pytest.raises(ValueError, match="omega"):
        cbf.grasp_force_rows(st, no_goal, cfg, "reorient")
    with pytest.raises(ValueError, match="fingers"):
        cbf.grasp_force_rows(st, terms, FTODGConfig(fingers=("th", "ff", "mf", "rf")), "reposition")


# --------------------------------------------------------------------------------------------------
# filter
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("skill", ["reposition", "reorient"])
def test_filter_keeps_forces_in_band_with_huge_gains(skill, method):
    _, st, cfg, terms = setup(skill, n_env=24, seed=5, goal_offset=0.03, qd_scale=0.1)
    f_min, f_max = 1.0, 8.0
    ccfg = CBFConfig(skill=skill, f_min=f_min, f_max=f_max, method=method)
    # requested gains 3x over the box: the filter must also enforce the box
    k_rl = 3.0 * np.broadcast_to(ccfg.k_upper, (24, st.num_fingers, ccfg.num_gains))
    res = CBFFilter(ccfg, cfg)(k_rl, st, terms)
    p = projected_forces(st, terms, skill, res.K)  # independent of the rows
    tol = 1e-7
    assert np.all(p >= f_min - res.eps[:, None] - tol) and np.all(p <= f_max + res.eps[:, None] + tol)
    assert np.all(res.K >= -tol) and np.all(res.K <= ccfg.k_upper + tol)
    assert np.all(res.eps >= 0)
    # the stable grasp alone is inside the band here, so K = 0 is feasible and eps must be 0
    assert np.all((res.b > f_min) & (res.b < f_max))
    np.testing.assert_allclose(res.eps, 0.0, atol=1e-9)
    # huge gains did violate the band before filtering in most envs and were changed there
    violated = np.any((res.h_min_before < 0) | (res.h_max_before < 0), axis=1)
    # (reorientation forces are nearly orthogonal to the grasp direction, see the test below, so
    # fewer envs violate the band in the reorient skill)
    assert violated.sum() >= (12 if skill == "reposition" else 2)
    assert np.all(res.changed[violated])
    np.testing.assert_allclose(res.K_CBF, res.K - k_rl)
    np.testing.assert_allclose(res.h_min_after, p - f_min, atol=1e-8)
    np.testing.assert_allclose(res.h_max_after, f_max - p, atol=1e-8)
    assert np.all(res.h_min_after >= -1e-7) and np.all(res.h_max_after >= -1e-7)
    # the predicted forces, as the result gives them: the independent projection, before and after
    np.testing.assert_allclose(res.force_after, p, atol=1e-8)
    np.testing.assert_allclose(res.force_before, projected_forces(st, terms, skill, k_rl), atol=1e-6)


@pytest.mark.parametrize("skill", ["reposition", "reorient"])
def test_filter_leaves_safe_gains_alone(skill):
    rng, st, cfg, terms = setup(skill, n_env=12, seed=6, qd_scale=0.1)
    ccfg = CBFConfig(skill=skill, f_min=0.5, f_max=12.0)
    a, b = cbf.grasp_force_rows(st, terms, cfg, skill)
    # small gains keep every force well inside the band
    k_rl = rng.uniform(0, 0.05, size=a.shape) * ccfg.k_upper
    p = np.einsum("nfg,nfg->nf", a, k_rl) + b
    assert np.all((p > 0.5) & (p < 12.0))
    res = CBFFilter(ccfg)(k_rl, st, terms)
    np.testing.assert_array_equal(res.changed, False)
    np.testing.assert_allclose(res.K, k_rl, atol=1e-12)
    np.testing.assert_allclose(res.eps, 0.0, atol=1e-12)
    np.testing.assert_allclose(res.h_min_before, res.h_min_after, atol=1e-10)


def test_filter_only_touches_violating_finger():
    _, st, cfg, terms = setup("reposition", n_env=1, seed=7, qd_scale=0.0)
    a, b = cbf.grasp_force_rows(st, terms, cfg, "reposition")
    k_rl = np.full(a.shape, 1.0)
    p0 = (np.einsum("nfg,nfg->nf", a, k_rl) + b)[0]
    # a per-finger band of ±1 N around the current forces: everything starts safe
    ccfg = CBFConfig(skill="reposition", f_min=tuple(p0 - 1.0), f_max=tuple(p0 + 1.0))
    # push the gain with the largest |a| to K_max so its finger leaves the band
    i, j = np.unravel_index(np.argmax(np.abs(a[0])), a.shape[1:])
    k_rl[0, i, j] = ccfg.k_upper[j]
    p = np.einsum("nfg,nfg->nf", a, k_rl) + b
    assert abs(p[0, i] - p0[i]) > 1.0
    res = CBFFilter(ccfg)(k_rl, st, terms)
    assert abs(res.h_min_after[0, i]) < 1e-9 or abs(res.h_max_after[0, i]) < 1e-9  # on the boundary
    others = np.arange(a.shape[1]) != i
    np.testing.assert_allclose(res.K[0, others], k_rl[0, others], atol=1e-12)
    assert np.abs(res.K_CBF[0, i]).max() > 1e-3 and res.changed[0]


def test_cbf_config_defaults_and_validation():
    c = CBFConfig()
    assert c.num_gains == 3 and c.k_min == 0.0 and c.c_eps == 1e3
    np.testing.assert_allclose(c.weights, 1.0 / c.k_upper**2)
    r = CBFConfig(skill="reorient", k_max=(1, 2, 3, 4, 5, 6), h=2.0)
    assert r.num_gains == 6 and r.k_upper.tolist() == [1, 2, 3, 4, 5, 6] and np.all(r.weights == 2.0)
    with pytest.raises(ValueError, match="unknown skill"):
        CBFConfig(skill="grasp")
    with pytest.raises(ValueError, match="f_min < f_max"):
        CBFConfig(f_min=5.0, f_max=5.0)
    with pytest.raises(ValueError, match="k_max must be a scalar or have G = 3"):
        CBFConfig(k_max=(1.0, 2.0))
    with pytest.raises(ValueError, match="k_max"):
        CBFConfig(k_max=0.0)
    with pytest.raises(ValueError, match="k_min"):
        CBFConfig(k_min=-1.0)
    with pytest.raises(ValueError, match="h must"):
        CBFConfig(h=0.0)
    with pytest.raises(ValueError, match="c_eps"):
        CBFConfig(c_eps=-1.0)
    with pytest.raises(ValueError, match="unknown method 'osqp'"):
        CBFConfig(method="osqp")
    with pytest.raises(ValueError, match="f_min has 2 values but there are 3 fingers"):
        CBFConfig(f_min=(1.0, 1.0), f_max=8.0).force_bounds(3)


def test_filter_input_errors():
    _, st, _, terms = setup("reposition", n_env=4, seed=8)
    filt = CBFFilter(CBFConfig())
    with pytest.raises(ValueError, match=r"k_rl must have shape \(N, F, G\) = \(4, 3, 3\)"):
        filt(np.zeros((4, 3, 6)), st, terms)
    bad = np.zeros((4, 3, 3))
    bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="k_rl contains NaN"):
        filt(bad, st, terms)
    with pytest.raises(TypeError, match="CBFConfig"):
        CBFFilter({"skill": "reposition"})  # type: ignore[arg-type]
