"""Tests of examples/own_hand.py: FTODG + the CBF filter on a made-up 3-finger hand, numpy only."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tsigl.control.cbf import CBFFilter, grasp_force_rows
from tsigl.control.cbf_qp import solve_cbf_qp_reference
from tests.scripts import load_script

TOL = 1e-8


@pytest.fixture(scope="module")
def ex():
    """The example module, loaded by path (``examples/`` is not a package)."""
    return load_script("examples/own_hand.py")


@pytest.fixture(scope="module")
def out(ex):
    return ex.run(n_envs=48, seed=3)


def _projected_force(tips, J, u, f_d):
    """d_i · (J_iᵀ)⁻¹ u_i with d_i = unit(X_VF − X_i), for the example's square, full-rank J."""
    w = np.asarray(f_d, dtype=float) * np.ones(tips.shape[1])
    x_vf = np.einsum("f,nfk->nk", w / w.sum(), tips)
    d = x_vf[:, None, :] - tips
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    force = np.linalg.solve(np.swapaxes(J, -1, -2), u[..., None])[..., 0]
    return np.einsum("nfk,nfk->nf", d, force)


# ---- the hand's kinematics ----------------------------------------------------------------------------
def test_jacobian_matches_finite_differences(ex):
    rng = np.random.default_rng(0)
    q = rng.uniform(-1.5, 1.5, (5, 3, 3))
    J = ex.jacobian(q)
    assert J.shape == (5, 3, 3, 3)
    h = 1e-6
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        fd = (ex.forward_kinematics(q + dq) - ex.forward_kinematics(q - dq)) / (2 * h)
        np.testing.assert_allclose(J[..., j], fd, atol=1e-6, rtol=0)
        assert np.abs(fd).max() > 1e-3  # every joint moves its tip: the comparison is not vacuous


def test_tips_lie_on_the_object_and_match_the_kinematics(ex, out):
    np.testing.assert_allclose(ex.forward_kinematics(out["q"]), out["tips"], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(out["tips"] - out["x_obj"][:, None], axis=-1), ex.OBJECT_RADIUS,
                               atol=1e-12)
    np.testing.assert_array_equal(out["J"], ex.jacobian(out["q"]))
    # full rank everywhere, so the CBF's force model (J_iᵀ)⁺ is the plain inverse
    assert np.abs(np.linalg.det(out["J"])).min() > 1e-6


# ---- the filter keeps the band ------------------------------------------------------------------------
def test_filtered_forces_lie_in_the_band(ex, out):
    f_min, f_max, eps = out["f_min"], out["f_max"], out["eps"][:, None]
    before, after = out["force_before"], out["force_after"]
    # the policy's gains break the band somewhere (both sides), so the filter had work to do ...
    assert (before < f_min - 0.1).any() and (before > f_max + 0.1).any()
    assert out["cbf"].changed.sum() >= 5
    # ... and afterwards every finger is inside it, up to the slack (0 here: K = 0 is always in the band)
    assert np.all(after >= f_min - eps - TOL) and np.all(after <= f_max + eps + TOL)
    assert np.all(out["eps"] == 0.0)
    assert np.all(after >= f_min - TOL) and np.all(after <= f_max + TOL)
    # K stays in [K_min, K_max]
    assert out["K"].min() >= 0.0 and np.all(out["K"] <= out["k_max"])


def test_band_forces_agree_with_the_project_rows_and_the_torques(ex, out):
    state, terms = out["state"], out["terms"]
    a, b = grasp_force_rows(state, terms, ex.FTODG_CONFIG, "reposition")
    np.testing.assert_allclose(np.einsum("nfg,nfg->nf", a, out["K_RL"]) + b, out["force_before"], atol=1e-10)
    np.testing.assert_allclose(np.einsum("nfg,nfg->nf", a, out["K"]) + b, out["force_after"], atol=1e-10)
    # independent of the CBF code: the static tip force of the torques actually commanded
    p = _projected_force(out["tips"], ex.jacobian(out["q"]), out["torques"], ex.FTODG_CONFIG.f_d)
    np.testing.assert_allclose(p, out["force_after"], atol=1e-9)


def test_slack_bounds_the_violation_when_the_band_is_out_of_reach(ex, out):
    # a band above the ~6 N squeeze: a push along e_pos raises the force of the fingers facing it and lowers
    # the others', so in every env some finger cannot reach it within [0, K_max]; then ε > 0 and the forces
    # lie in the band widened by ε, with the worst finger on its edge (ε is the smallest slack that works)
    cfg = dataclasses.replace(ex.CBF_CONFIG, f_min=11.0, f_max=11.5)
    res = CBFFilter(cfg, ex.FTODG_CONFIG)(out["K_RL"], out["state"], out["terms"])
    assert np.all(res.eps > 1.0)
    eps = res.eps[:, None]
    assert np.all(res.h_min_after >= -eps - TOL) and np.all(res.h_max_after >= -eps - TOL)
    worst = np.maximum(-res.h_min_after, -res.h_max_after).max(axis=1)
    np.testing.assert_allclose(worst, res.eps, atol=TOL, rtol=0)


# ---- the filter is the project's QP -------------------------------------------------------------------
def test_filtered_gains_match_the_reference_solver(ex, out):
    ref = CBFFilter(dataclasses.replace(ex.CBF_CONFIG, method="reference"), ex.FTODG_CONFIG)
    res = ref(out["K_RL"], out["state"], out["terms"])
    np.testing.assert_allclose(res.K, out["K"], atol=TOL, rtol=0)
    np.testing.assert_allclose(res.eps, out["eps"], atol=TOL, rtol=0)
    # DAQP on every env, also those the filter passes through untouched
    cfg, cbf = ex.CBF_CONFIG, out["cbf"]
    k, eps = solve_cbf_qp_reference(out["K_RL"], cbf.a, cbf.b, out["f_min"], out["f_max"], cfg.k_min, cfg.k_upper,
                                    cfg.weights, cfg.c_eps)
    np.testing.assert_allclose(k, out["K"], atol=TOL, rtol=0)
    np.testing.assert_allclose(eps, out["eps"], atol=TOL, rtol=0)


def test_safe_gains_are_left_unchanged(ex, out):
    f_min, f_max, before = out["f_min"], out["f_max"], out["force_before"]
    safe = np.all((before >= f_min) & (before <= f_max), axis=1)
    assert 5 <= safe.sum() < len(safe)
    np.testing.assert_array_equal(out["K"][safe], out["K_RL"][safe])
    assert not out["cbf"].changed[safe].any() and out["cbf"].changed[~safe].all()
    filt = CBFFilter(ex.CBF_CONFIG, ex.FTODG_CONFIG)
    # zero gains (the bare stable grasp, ~6 N per finger) are safe, and so are the filtered gains themselves
    zero = np.zeros_like(out["K_RL"])
    np.testing.assert_array_equal(filt(zero, out["state"], out["terms"]).K, zero)
    again = filt(out["K"], out["state"], out["terms"])
    np.testing.assert_allclose(again.K, out["K"], atol=1e-9, rtol=0)
    assert np.all(again.eps == 0.0)


# ---- the torques are FTODG's --------------------------------------------------------------------------
def test_torques_are_jacobian_transpose_of_the_commanded_tip_force(ex, out):
    cfg = ex.FTODG_CONFIG
    tips, qd, K = out["tips"], out["qd"], out["K"]
    J = ex.jacobian(out["q"])
    f_d = cfg.f_d_array  # (F,), equal here
    x_vf = np.einsum("f,nfk->nk", f_d / f_d.sum(), tips)  # eq. (1)
    e_pos = out["x_d"] - out["x_obj"]  # eq. (4) with the object position sensed
    np.testing.assert_allclose(out["terms"].x_vf, x_vf, atol=1e-15)
    np.testing.assert_allclose(out["terms"].e_pos, e_pos, atol=1e-15)
    tip_force = f_d[:, None] * (x_vf[:, None] - tips) + K * e_pos[:, None]  # eqs. (2) and (5)
    expected = np.einsum("nfkj,nfk->nfj", J, tip_force) - cfg.damping_array[:, None] * qd
    np.testing.assert_allclose(out["torques"], expected, atol=1e-12, rtol=0)
    res = out["ftodg"]
    np.testing.assert_allclose(res.u, res.u_stable + res.u_pos, atol=1e-15)
    assert out["torques"].shape == (48, 3, 3) and np.abs(out["torques"]).max() > 0.1


# ---- input checks -------------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs", [{"n_envs": 0}, {"n_envs": -3}, {"n_envs": 2.5}, {"n_envs": True}, {"seed": -1},
                                    {"seed": "1"}])
def test_bad_input_raises_a_one_line_value_error(ex, kwargs):
    with pytest.raises(ValueError, match=r"must be an integer >= \d") as info:
        ex.run(**kwargs)
    assert "\n" not in str(info.value)


def test_main_prints_a_summary_and_rejects_bad_arguments(ex, capsys):
    ex.main(["--envs", "2", "--seed", "1"])
    text = capsys.readouterr().out
    assert "band [2, 10] N" in text and len(text.splitlines()) == 3 + 2 * 3
    with pytest.raises(SystemExit) as info:
        ex.main(["--envs", "0"])
    assert str(info.value) == "own_hand.py: error: n_envs must be an integer >= 1, got 0"
