"""Tests of the CBF rows about the measured contact normal (tsigl.control.cbf_contact, the "tsigl-safe" filter)."""

from __future__ import annotations

import numpy as np
import pytest

from tsigl.control import cbf
from tsigl.control import cbf_contact as cc
from tsigl.control import ftodg as fg
from tsigl.control.cbf import CBFConfig, CBFFilter
from tsigl.control.cbf_qp import solve_cbf_qp_reference
from tsigl.control.ftodg import FTODGTerms, HandState

from .test_cbf_friction import _enumerate_qp
from .test_cbf_rows import gains_to_kwargs, setup

pytest.importorskip("daqp")

K_TOP = {"reposition": 2000.0, "reorient": 10.0}


def _normals(rng, d, max_angle=np.radians(45)):
    """Unit normals within ``max_angle`` of ``d`` (the measured contact normals are 19-44° from d_i)."""
    t1, t2 = cc.tangent_basis(d)
    ang = rng.uniform(0, max_angle, d.shape[:2])[..., None]
    phi = rng.uniform(0, 2 * np.pi, d.shape[:2])[..., None]
    return np.cos(ang) * d + np.sin(ang) * (np.cos(phi) * t1 + np.sin(phi) * t2)


def _config(skill):
    return CBFConfig(skill=skill, f_min=1.0, f_max=8.0, method="reference")


def _assert_daqp_solution(res, k_rl, st, terms, cfg, skill, rows, lower):
    """The filter's K and ε are DAQP's on the band, the box and the given rows."""
    a, b = cbf.grasp_force_rows(st, terms, cfg, skill)
    ccfg = _config(skill)
    k, eps = solve_cbf_qp_reference(k_rl, a, b, 1.0, 8.0, 0.0, ccfg.k_upper, ccfg.weights, ccfg.c_eps,
                                    rows=rows, lower=lower)
    np.testing.assert_allclose(res.K / K_TOP[skill], k / K_TOP[skill], atol=1e-7)
    np.testing.assert_allclose(res.eps, eps, atol=1e-7)


def _rows_by_loops(F0, Cm, n, mu, faces, floor, delta):
    """The rows of every finger built one at a time from their definition (an independent construction):
    a tangent basis by rotating the axis least aligned with n, then W_k·(F0 + C k) ≥ min(target, W_k·F0)."""
    N, F, G = Cm.shape[0], Cm.shape[1], Cm.shape[3]
    rows, lower = np.zeros((N, F, faces + 1, G)), np.zeros((N, F, faces + 1))
    for e in range(N):
        for i in range(F):
            nn = n[e, i]
            axis = np.eye(3)[np.argmin(np.abs(nn))]
            t1 = np.cross(nn, axis)
            t1 /= np.linalg.norm(t1)
            t2 = np.cross(nn, t1)
            for k in range(faces):
                # any rotation of the polygon is the same set of rows only for its own basis: use the module's
                # basis angle so that row k matches row k; the geometry (unit t ⊥ n) is checked separately
                b1, b2 = cc.tangent_basis(nn[None])
                t = np.cos(2 * np.pi * k / faces) * b1[0] + np.sin(2 * np.pi * k / faces) * b2[0]
                assert abs(t @ nn) < 1e-12 and abs(np.linalg.norm(t) - 1) < 1e-12
                assert abs(np.linalg.norm(np.cross(t1, t2)) - 1) < 1e-12
                w = mu * nn - t
                target = delta * np.linalg.norm(w)
                rows[e, i, k] = w @ Cm[e, i]
                lower[e, i, k] = min(target, w @ F0[e, i]) - w @ F0[e, i]
            rows[e, i, faces] = nn @ Cm[e, i]
            lower[e, i, faces] = min(floor + delta, nn @ F0[e, i]) - nn @ F0[e, i]
    return rows, lower


# --------------------------------------------------------------------------------------------------
# geometry of the rows
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("faces", [3, 4, 8])
def test_rows_bound_the_tangential_force_inside_the_cone(faces):
    rng = np.random.default_rng(0)
    n = rng.normal(size=(400, 3, 3))
    n[0, 0] = (1.0, 0.0, 0.0)  # the helper-axis switch of the tangent basis
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    mu = 0.5
    W = cc.contact_row_normals(n, mu, faces)
    assert W.shape == (400, 3, faces + 1, 3)
    t = mu * n[..., None, :] - W[..., :-1, :]
    np.testing.assert_allclose(np.linalg.norm(t, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nfrk,nfk->nfr", t, n), 0.0, atol=1e-12)
    np.testing.assert_allclose(W[..., -1, :], n)
    F = rng.normal(size=(400, 3, 3)) * 3
    fn = np.einsum("nfk,nfk->nf", F, n)
    ft = np.linalg.norm(F - fn[..., None] * n, axis=-1)
    inside = np.all(np.einsum("nfrk,nfk->nfr", W[..., :-1, :], F) >= 0, axis=-1)
    assert 0 < inside.sum() < inside.size
    # inside the polygon: inside the cone of mu / cos(pi/m); inside the cone of mu: inside the polygon
    assert np.all(ft[inside] <= mu / np.cos(np.pi / faces) * fn[inside] + 1e-12)
    assert np.all(inside[ft <= mu * fn])


def test_contact_normals_fall_back_to_the_grasp_direction():
    rng = np.random.default_rng(1)
    d = rng.normal(size=(5, 3, 3))
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    meas = rng.normal(size=(5, 3, 3)) * 2.0  # not unit: renormalised
    touching = rng.random((5, 3)) < 0.6
    n = cc.contact_normals(d, touching, meas)
    np.testing.assert_allclose(n[touching], meas[touching] / np.linalg.norm(meas[touching], axis=-1, keepdims=True))
    np.testing.assert_array_equal(n[~touching], d[~touching])
    # a zero normal reported as touching is no reading
    meas[0, 0] = 0.0
    touching[0, 0] = True
    np.testing.assert_array_equal(cc.contact_normals(d, touching, meas)[0, 0], d[0, 0])
    np.testing.assert_array_equal(cc.contact_normals(d, None, None), d)
    with pytest.raises(ValueError, match="give both touching and normal, or neither"):
        cc.contact_normals(d, touching, None)
    with pytest.raises(ValueError, match="touching must have shape"):
        cc.contact_normals(d, touching[:2], meas)
    meas[1, 1] = np.nan
    with pytest.raises(ValueError, match="normal contains NaN or inf"):
        cc.contact_normals(d, touching, meas)


@pytest.mark.parametrize("skill", ["reposition", "reorient"])
@pytest.mark.parametrize("rank_deficient", [False, True])
def test_rows_match_finite_differences_of_the_controllers_commanded_force(skill, rank_deficient):
    """rows · e_g is the derivative of W · F(k) in gain g, F being the tip force that the actual FTODG torques
    command by the static model (14); the offsets make W · F(k) ≥ target (capped at k = 0) the row."""
    rng, st, cfg, terms = setup(skill, n_env=6, seed=2, rank_deficient=rank_deficient)
    G = cbf.GAINS_PER_FINGER[skill]
    n = _normals(rng, terms.l_n)
    rc = cc.ContactRowsConfig(mu=0.6, faces=8, normal_floor=2.0, model_margin=0.5)
    F0, Cm = cbf.grasp_force_model(st, terms, cfg, skill)
    rows, lower = cc.contact_rows(F0, Cm, n, rc)
    W = cc.contact_row_normals(n, rc.mu, rc.faces)

    def row_values(K):
        u = fg.ftodg_apply(st, terms, **gains_to_kwargs(skill, K)).u
        return np.einsum("nfrk,nfk->nfr", W, cbf.static_tip_forces(st.J, u))

    K = rng.uniform(0, K_TOP[skill], (6, st.num_fingers, G))
    h = 1e-3 * K_TOP[skill]
    for g in range(G):
        dK = np.zeros_like(K)
        dK[..., g] = h
        fd = (row_values(K + dK) - row_values(K - dK)) / (2 * h)  # affine: exact up to rounding
        np.testing.assert_allclose(fd, rows[..., g], rtol=1e-6, atol=1e-9)
    # the row in k is the row on the force: rows·k - lower = W·F(k) - min(target, W·F0)
    at0 = row_values(np.zeros_like(K))
    target = np.concatenate((0.5 * np.linalg.norm(W[..., :-1, :], axis=-1), np.full(at0.shape[:2] + (1,), 2.5)), -1)
    np.testing.assert_allclose(np.einsum("nfrg,nfg->nfr", rows, K) - lower, row_values(K) - np.minimum(target, at0),
                               atol=1e-8)
    # zero gains always satisfy the new rows (lower <= 0): they never make the QP infeasible on their own
    assert np.all(lower <= 1e-12)
    np.testing.assert_allclose(rows, _rows_by_loops(F0, Cm, n, 0.6, 8, 2.0, 0.5)[0], atol=1e-12)
    np.testing.assert_allclose(lower, _rows_by_loops(F0, Cm, n, 0.6, 8, 2.0, 0.5)[1], atol=1e-12)


@pytest.mark.parametrize("skill", ["reposition", "reorient"])
def test_slack_decay_is_the_row_at_the_gains_extrapolated_past_the_change(skill):
    """With γ = 1/(1+α), the decayed row at k is the plain row on the force the FTODG torques command at
    k + α (k − k_prev), wherever the previous gains met the row; held gains keep their slack."""
    rng, st, cfg, terms = setup(skill, n_env=6, seed=4)
    G = cbf.GAINS_PER_FINGER[skill]
    n = _normals(rng, terms.l_n)
    alpha = 1.5
    rc = cc.ContactRowsConfig(mu=0.6, faces=6, normal_floor=2.0, model_margin=0.5, decay=1 / (1 + alpha))
    plain = cc.ContactRowsConfig(mu=0.6, faces=6, normal_floor=2.0, model_margin=0.5)
    F0, Cm = cbf.grasp_force_model(st, terms, cfg, skill)
    K, K_prev = (rng.uniform(0, K_TOP[skill], (6, st.num_fingers, G)) for _ in range(2))
    rows, lower = cc.contact_rows(F0, Cm, n, rc, K_prev)
    rows0, lower0 = cc.contact_rows(F0, Cm, n, plain)
    np.testing.assert_array_equal(rows, rows0)  # same row vectors, higher bounds
    W = cc.contact_row_normals(n, rc.mu, rc.faces)

    def row_values(K):
        u = fg.ftodg_apply(st, terms, **gains_to_kwargs(skill, K)).u
        return np.einsum("nfrk,nfk->nfr", W, cbf.static_tip_forces(st.J, u))

    at0 = row_values(np.zeros_like(K))
    target = np.concatenate((0.5 * np.linalg.norm(W[..., :-1, :], axis=-1), np.full(at0.shape[:2] + (1,), 2.5)), -1)
    floor = np.minimum(target, at0)
    prev_ok = row_values(K_prev) - floor >= 0  # the previous gains met the row
    assert 0 < prev_ok.sum() < prev_ok.size
    ahead = K + alpha * (K - K_prev)  # may be negative: the force model is affine in k all the same
    slack = np.einsum("nfrg,nfg->nfr", rows, K) - lower
    # where s(k_prev) >= 0 the decayed slack is the plain slack of the extrapolated force over (1 + α)
    np.testing.assert_allclose(slack[prev_ok], ((row_values(ahead) - floor) / (1 + alpha))[prev_ok], atol=1e-7)
    np.testing.assert_allclose(lower[~prev_ok], lower0[~prev_ok])  # elsewhere the plain row
    held = np.einsum("nfrg,nfg->nfr", rows, K_prev) - lower  # k = k_prev: slack γ s(k_prev) >= 0 where it was
    assert np.all(held[prev_ok] >= -1e-9)
    with pytest.raises(ValueError, match="needs k_prev"):
        cc.contact_rows(F0, Cm, n, rc)
    np.testing.assert_array_equal(cc.contact_rows(F0, Cm, n, plain, K_prev)[1], lower0)  # γ = 1: k_prev unused


def test_decay_filter_equals_daqp_and_leaves_held_gains_as_the_plain_rows_do():
    skill = "reposition"
    rng, st, cfg, terms = setup(skill, n_env=30, seed=6, goal_offset=0.03, qd_scale=0.1)
    G = cbf.GAINS_PER_FINGER[skill]
    n = _normals(rng, terms.l_n)
    touching = np.ones(n.shape[:2], bool)
    rc = cc.ContactRowsConfig(mu=0.5, faces=8, normal_floor=1.5, decay=0.5)
    plain = cc.ContactCBFFilter(_config(skill), cc.ContactRowsConfig(mu=0.5, faces=8, normal_floor=1.5), cfg)
    filt = cc.ContactCBFFilter(_config(skill), rc, cfg)
    # gains applied before: what the plain filter let through (every row holds where its ε is 0)
    first = plain(rng.uniform(0, K_TOP[skill], (30, st.num_fingers, G)), st, terms, touching, n)
    k_prev = first.K
    k_rl = np.where(rng.random(k_prev.shape) < 0.5, 0.0, K_TOP[skill])  # bang-bang: large changes
    res = filt(k_rl, st, terms, touching, n, k_prev)
    F0, Cm = cbf.grasp_force_model(st, terms, cfg, skill)
    rows, lower = cc.contact_rows(F0, Cm, n, rc, k_prev)
    _assert_daqp_solution(res, k_rl, st, terms, cfg, skill, rows, lower)
    # the decay binds where the plain rows do not: the plain filter's gains break it in some envs, the
    # decay filter's hold it up to its ε
    res_plain = plain(k_rl, st, terms, touching, n)
    decayed_slack = lambda K: (np.einsum("nfrg,nfg->nfr", rows, K) - lower).min(axis=(1, 2))  # noqa: E731
    assert (decayed_slack(res_plain.K) < -1e-3).sum() >= 3
    assert np.all(decayed_slack(res.K) >= -res.eps - 1e-6)
    # held gains that meet the plain rows pass the decay filter unchanged too
    ok = (first.eps == 0) & ~plain(k_prev, st, terms, touching, n).changed
    assert ok.sum() >= 5
    held = filt(k_prev, st, terms, touching, n, k_prev)
    assert not held.changed[ok].any()
    np.testing.assert_allclose(held.K[ok], k_prev[ok])
    with pytest.raises(ValueError, match="needs k_prev"):
        filt(k_rl, st, terms, touching, n)
    with pytest.raises(ValueError, match="k_prev must be finite with shape"):
        filt(k_rl, st, terms, touching, n, k_prev[:2])


@pytest.mark.parametrize("skill", ["reposition", "reorient"])
def test_torque_rows_are_finite_differences_of_the_controllers_torques(skill):
    """The torque rows are ∓ the derivative of FTODG's actual torques u(k) in each gain; their slack is
    φ τ_max ∓ u(k), with the bound capped at u(0) where the stable grasp alone exceeds it; k = 0 meets them."""
    rng, st, cfg, terms = setup(skill, n_env=6, seed=3)
    G, F = cbf.GAINS_PER_FINGER[skill], st.num_fingers
    n_j = st.J.shape[-1]
    n = _normals(rng, terms.l_n)
    limit = rng.uniform(0.2, 1.0, (F, n_j))
    rc = cc.ContactRowsConfig(mu=0.6, faces=5, torque_fraction=0.8)
    F0, Cm = cbf.grasp_force_model(st, terms, cfg, skill)
    rows, lower = cc.contact_rows(F0, Cm, n, rc, torque=(st.J, terms.u_stable, limit))
    plain_rows, plain_lower = cc.contact_rows(F0, Cm, n, cc.ContactRowsConfig(mu=0.6, faces=5))
    R = plain_rows.shape[2]
    assert rows.shape == (6, F, R + 2 * n_j, G)
    np.testing.assert_array_equal(rows[:, :, :R], plain_rows)  # the contact rows first, unchanged
    np.testing.assert_array_equal(lower[:, :, :R], plain_lower)

    def torques(K):
        return fg.ftodg_apply(st, terms, **gains_to_kwargs(skill, K)).u  # (N, F, n)

    K = rng.uniform(0, K_TOP[skill], (6, F, G))
    h = 1e-3 * K_TOP[skill]
    for g in range(G):
        dK = np.zeros_like(K)
        dK[..., g] = h
        fd = (torques(K + dK) - torques(K - dK)) / (2 * h)
        np.testing.assert_allclose(rows[:, :, R:R + n_j, g], -fd, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(rows[:, :, R + n_j:, g], fd, rtol=1e-6, atol=1e-9)
    u0, uK, bound = torques(np.zeros_like(K)), torques(K), 0.8 * limit
    slack = np.einsum("nfrg,nfg->nfr", rows, K) - lower
    np.testing.assert_allclose(slack[:, :, R:R + n_j], np.maximum(bound, u0) - uK, atol=1e-9)
    np.testing.assert_allclose(slack[:, :, R + n_j:], uK + np.maximum(bound, -u0), atol=1e-9)
    assert np.all(lower <= 1e-12)
    with pytest.raises(ValueError, match="torque rows .* need J, u_stable"):
        cc.contact_rows(F0, Cm, n, rc)


def test_torque_rows_filter_equals_daqp_and_keeps_the_torques_in_range():
    skill = "reposition"
    rng, st, cfg, terms = setup(skill, n_env=30, seed=7, goal_offset=0.03, qd_scale=0.1)
    G, F, n_j = cbf.GAINS_PER_FINGER[skill], st.num_fingers, st.J.shape[-1]
    n = _normals(rng, terms.l_n)
    touching = np.ones(n.shape[:2], bool)

    def torques(K):
        return fg.ftodg_apply(st, terms, P=K).u

    k_rl = np.where(rng.random((30, F, G)) < 0.5, 0.0, K_TOP[skill])
    plain = cc.ContactCBFFilter(_config(skill), cc.ContactRowsConfig(mu=0.5, faces=8, normal_floor=1.5), cfg)
    k_plain = plain(k_rl, st, terms, touching, n).K
    # limits that the plain filter's gains break in many envs, but the stable grasp alone meets
    limit = np.maximum(0.6 * np.abs(torques(k_plain)).max(axis=0), 1.2 * np.abs(terms.u_stable).max(axis=0)) + 1e-3
    rc = cc.ContactRowsConfig(mu=0.5, faces=8, normal_floor=1.5, torque_fraction=0.9)
    filt = cc.ContactCBFFilter(_config(skill), rc, cfg)
    res = filt(k_rl, st, terms, touching, n, torque_limit=limit)
    F0, Cm = cbf.grasp_force_model(st, terms, cfg, skill)
    rows, lower = cc.contact_rows(F0, Cm, n, rc, torque=(st.J, terms.u_stable, limit))
    _assert_daqp_solution(res, k_rl, st, terms, cfg, skill, rows, lower)
    over = lambda K: (np.abs(torques(K)) - 0.9 * limit).max(axis=(1, 2))  # noqa: E731
    assert (over(k_plain) > 1e-3).sum() >= 5  # the plain rows let them through
    ok = res.eps == 0
    assert ok.sum() >= 5 and np.all(over(res.K)[ok] <= 1e-6)
    with pytest.raises(ValueError, match="need torque_limit"):
        filt(k_rl, st, terms, touching, n)
    with pytest.raises(ValueError, match=f"torque_limit must be finite and >= 0 with shape \\({F}, {n_j}\\)"):
        filt(k_rl, st, terms, touching, n, torque_limit=limit[:1])
    with pytest.raises(ValueError, match="torque_limit must be finite"):
        filt(k_rl, st, terms, touching, n, torque_limit=np.full_like(limit, np.nan))


# --------------------------------------------------------------------------------------------------
# the filter
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("skill", ["reposition", "reorient"])
def test_filter_equals_daqp_on_independently_built_rows(skill):
    rng, st, cfg, terms = setup(skill, n_env=30, seed=5, goal_offset=0.03, qd_scale=0.1)
    G = cbf.GAINS_PER_FINGER[skill]
    n = _normals(rng, terms.l_n)
    touching = rng.random(n.shape[:2]) < 0.8
    rc = cc.ContactRowsConfig(mu=0.5, faces=8, normal_floor=1.5, model_margin=0.3)
    filt = cc.ContactCBFFilter(_config(skill), rc, cfg)
    k_rl = rng.uniform(0, K_TOP[skill], (30, st.num_fingers, G))
    res = filt(k_rl, st, terms, touching, n)
    F0, Cm = cbf.grasp_force_model(st, terms, cfg, skill)
    n_used = np.where(touching[..., None], n, terms.l_n)
    rows, lower = _rows_by_loops(F0, Cm, n_used, 0.5, 8, 1.5, 0.3)
    _assert_daqp_solution(res, k_rl, st, terms, cfg, skill, rows, lower)
    assert res.changed.sum() >= 10  # the rows did bind
    # every row holds up to the shared slack
    slack = np.einsum("nfrg,nfg->nfr", rows, res.K) - lower
    assert np.all(slack >= -res.eps[:, None, None] - 1e-6)
    np.testing.assert_allclose(res.friction_after, slack.min(-1), atol=1e-9)
    assert np.all(res.h_min_after >= -res.eps[:, None] - 1e-6) and np.all(res.h_max_after >= -res.eps[:, None] - 1e-6)


def test_filter_matches_active_set_enumeration_on_tiny_instances():
    """One finger with a random Jacobian, grasp force and goal error: the filter against every active set
    of the stacked QP (no DAQP involved)."""
    rng = np.random.default_rng(9)
    rc = cc.ContactRowsConfig(mu=0.4, faces=3, normal_floor=2.0, model_margin=0.2)
    ccfg = CBFConfig(skill="reposition", f_min=1.0, f_max=8.0, method="reference", c_eps=50.0)
    s = 1000.0  # k in units of 1000 N/m keeps the enumeration's linear solves well conditioned
    changed = 0
    for _ in range(8):
        st, terms = _one_finger(F0=rng.normal(size=3) * 2 + (0, 0, 5), e=rng.normal(scale=0.004, size=3),
                                J=rng.normal(size=(3, 3)))
        n = _normals(rng, terms.l_n, np.radians(40))
        k_rl = rng.uniform(0, 2000, (1, 1, 3))
        res = cc.ContactCBFFilter(ccfg, rc)(k_rl, st, terms, np.ones((1, 1), bool), n)
        F0, Cm = cbf.grasp_force_model(st, terms, None, "reposition")
        rows, lower = cc.contact_rows(F0, Cm, n, rc)
        a, b = cbf.grasp_force_rows(st, terms, None, "reposition")
        R = rows.shape[2]
        A = np.vstack([np.append(a[0, 0], 1.0), np.append(-a[0, 0], 1.0), np.hstack([rows[0, 0], np.ones((R, 1))])])
        lo = np.concatenate([[1.0 - b[0, 0], b[0, 0] - 8.0], lower[0, 0]])
        x = _enumerate_qp(k_rl.ravel() / s, ccfg.weights * s * s, ccfg.c_eps, A * np.append(np.full(3, s), 1.0),
                          lo, np.zeros(3), np.full(3, 2000.0 / s))
        np.testing.assert_allclose(res.K.ravel() / s, x[:3], atol=1e-6)
        np.testing.assert_allclose(res.eps[0], x[3], atol=1e-6)
        changed += bool(res.changed[0])
    assert changed >= 3


def test_hand_computed_case():
    """One finger, identity Jacobian, no damping: F = F0 + P ⊙ e. With the normal along z and F0 = (0, 0, 5) N,
    a goal step e = (5, 0, 0) mm at P = 2000 N/m commands 10 N sideways: the polygon's face against +x with
    μ = 0.5 allows 0.5 × 5 = 2.5 N, so the filter lowers P_x to 500 N/m and leaves P_y, P_z alone."""
    st, terms = _one_finger(F0=(0.0, 0.0, 5.0), e=(0.005, 0.0, 0.0))
    ccfg = CBFConfig(skill="reposition", f_min=1.0, f_max=8.0, method="reference")
    # faces = 4 puts one face exactly against +x (t_0 = t1 = x for a normal along z)
    rc = cc.ContactRowsConfig(mu=0.5, faces=4, normal_floor=1.0)
    t1, _ = cc.tangent_basis(np.array([[[0.0, 0.0, 1.0]]]))
    np.testing.assert_allclose(t1[0, 0], (1.0, 0.0, 0.0))
    res = cc.ContactCBFFilter(ccfg, rc)(np.full((1, 1, 3), 2000.0), st, terms, np.ones((1, 1), bool),
                                        np.array([[[0.0, 0.0, 1.0]]]))
    np.testing.assert_allclose(res.K[0, 0], (500.0, 2000.0, 2000.0), atol=1e-6)
    assert res.eps[0] == pytest.approx(0.0, abs=1e-9)
    # the paper's filter sees only d·F = 5 N in the band and keeps K_max
    paper = CBFFilter(CBFConfig(skill="reposition", f_min=1.0, f_max=8.0))(np.full((1, 1, 3), 2000.0), st, terms)
    np.testing.assert_allclose(paper.K[0, 0], 2000.0)
    # the normal tilted 30° about y: face row -> force 10 N along x at 5 N along z is worse; the same P_x cut
    # follows from (μ n - t)·F ≥ 0 solved by hand: F = (P_x e, 0, 5), n = (sin, 0, cos), t = (cos, 0, -sin)
    th = np.radians(30)
    n = np.array([[[np.sin(th), 0.0, np.cos(th)]]])
    res = cc.ContactCBFFilter(ccfg, rc)(np.full((1, 1, 3), 2000.0), st, terms, np.ones((1, 1), bool), n)
    fx = 5.0 * (0.5 * np.cos(th) + np.sin(th)) / (np.cos(th) - 0.5 * np.sin(th))
    assert res.K[0, 0, 0] == pytest.approx(min(2000.0, fx / 0.005), rel=1e-6)
    # with the normal as the grasp direction and no contact sensed, d stands in: the z normal again
    res = cc.ContactCBFFilter(ccfg, rc)(np.full((1, 1, 3), 2000.0), st, terms)
    np.testing.assert_allclose(res.K[0, 0], (500.0, 2000.0, 2000.0), atol=1e-6)
    # a stable grasp already outside the cone is held where it is: gains may not make it worse
    st2, terms2 = _one_finger(F0=(4.0, 0.0, 5.0), e=(0.005, 0.0, 0.0))
    res = cc.ContactCBFFilter(ccfg, rc)(np.full((1, 1, 3), 2000.0), st2, terms2, np.ones((1, 1), bool),
                                        np.array([[[0.0, 0.0, 1.0]]]))
    np.testing.assert_allclose(res.K[0, 0], (0.0, 2000.0, 2000.0), atol=1e-6)


def _one_finger(F0, e, J=None):
    """One finger with a 3-joint Jacobian ``J`` (identity by default) and the grasp force ``F0``: u = Jᵀ F0."""
    Jf = np.zeros((1, 1, 3, 5))
    Jf[0, 0, :, :3] = np.eye(3) if J is None else J
    mask = np.zeros((1, 5), bool)
    mask[0, :3] = True
    st = HandState(np.zeros((1, 1, 3)), Jf, np.zeros((1, 1, 5)), mask)
    u = np.einsum("nfkj,nfk->nfj", Jf, np.asarray(F0, float)[None, None])
    d = np.array([[[0.0, 0.0, 1.0]]])
    terms = FTODGTerms(x_vf=np.zeros((1, 3)), l_n=d, f_stable=np.asarray(F0, float)[None, None], u_stable=u,
                       e_pos=np.asarray(e, float)[None])
    return st, terms


def test_where_the_papers_solution_meets_the_rows_it_is_kept():
    """Rows that the band-only optimum already satisfies change nothing: there the filter returns the exact
    solver's solution of the paper's QP; elsewhere it differs and meets the rows."""
    rng, st, cfg, terms = setup("reposition", n_env=40, seed=7, goal_offset=0.002, qd_scale=0.0)
    n = _normals(rng, terms.l_n, np.radians(10))
    k_rl = rng.uniform(0, 2000, (40, 3, 3))
    rc = cc.ContactRowsConfig(mu=2.0, normal_floor=0.0)
    res = cc.ContactCBFFilter(_config("reposition"), rc, cfg)(k_rl, st, terms, np.ones((40, 3), bool), n)
    paper = CBFFilter(CBFConfig(skill="reposition", f_min=1.0, f_max=8.0), cfg)(k_rl, st, terms)
    F0, Cm = cbf.grasp_force_model(st, terms, cfg, "reposition")
    rows, lower = cc.contact_rows(F0, Cm, n, rc)
    meets = np.all(np.einsum("nfrg,nfg->nfr", rows, paper.K) - lower >= -paper.eps[:, None, None] - 1e-9, axis=(1, 2))
    assert 5 <= meets.sum() < 40
    np.testing.assert_allclose(res.K[meets] / 2000, paper.K[meets] / 2000, atol=1e-7)
    np.testing.assert_allclose(res.eps[meets], paper.eps[meets], atol=1e-7)
    assert np.all(res.friction_after[~meets] >= -res.eps[~meets, None] - 1e-6)


def test_config_errors_are_one_line():
    for kw, msg in [({"mu": 0.0}, "mu must be > 0"), ({"mu": float("nan")}, "mu must be a finite number"),
                    ({"faces": 2}, "faces must be an integer >= 3"), ({"faces": 4.0}, "faces must be an integer"),
                    ({"normal_floor": -1.0}, "normal_floor and model_margin must be >= 0"),
                    ({"model_margin": -0.1}, "normal_floor and model_margin must be >= 0"),
                    ({"decay": 0.0}, r"decay must be in \(0, 1\]"), ({"decay": 1.5}, r"decay must be in \(0, 1\]"),
                    ({"decay": float("nan")}, "decay must be a finite number"),
                    ({"torque_fraction": 0.0}, r"torque_fraction must be None \(off\) or in \(0, 1\]"),
                    ({"torque_fraction": 1.5}, "torque_fraction must be None"),
                    ({"torque_fraction": float("nan")}, "torque_fraction must be None")]:
        with pytest.raises(ValueError, match=msg) as e:
            cc.ContactRowsConfig(**kw)
        assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match="the contact rows need method='reference'"):
        cc.ContactCBFFilter(CBFConfig())
    with pytest.raises(ValueError, match="leave config.friction_mu None"):
        cc.ContactCBFFilter(CBFConfig(friction_mu=0.5, method="reference"))
    with pytest.raises(TypeError, match="rows must be a ContactRowsConfig"):
        cc.ContactCBFFilter(_config("reposition"), rows={"mu": 0.5})
