"""Tests of the friction-pyramid rows of the CBF filter (our addition; tsigl.control.cbf / cbf_qp)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tsigl.control import cbf
from tsigl.control import ftodg as fg
from tsigl.control.cbf import CBFConfig, CBFFilter
from tsigl.control.cbf_qp import solve_cbf_qp

from .test_cbf_rows import gains_to_kwargs, setup

pytest.importorskip("daqp")


@pytest.mark.parametrize("skill", ["reposition", "reorient"])
@pytest.mark.parametrize("rank_deficient", [False, True])
def test_force_model_is_the_controllers_commanded_tip_force(skill, rank_deficient):
    rng, st, cfg, terms = setup(skill, n_env=12, seed=3, rank_deficient=rank_deficient)
    F0, Cm = cbf.grasp_force_model(st, terms, cfg, skill)
    G = cbf.GAINS_PER_FINGER[skill]
    for _ in range(3):
        K = rng.uniform(0, 2000 if skill == "reposition" else 10, (12, st.num_fingers, G))
        u = fg.ftodg_apply(st, terms, **gains_to_kwargs(skill, K)).u
        expect = cbf.static_tip_forces(st.J, u)  # (J^T)^+ u of the actual FTODG torques
        np.testing.assert_allclose(F0 + np.einsum("nfkg,nfg->nfk", Cm, K), expect, atol=1e-8)
    # its projection on the grasp direction is the band's row
    a, b = cbf.grasp_force_rows(st, terms, cfg, skill)
    np.testing.assert_allclose(np.einsum("nfk,nfkg->nfg", terms.l_n, Cm), a, atol=1e-10)
    np.testing.assert_allclose(np.einsum("nfk,nfk->nf", terms.l_n, F0), b, atol=1e-10)


def test_friction_faces_bound_each_tangential_component():
    rng = np.random.default_rng(0)
    d = rng.normal(size=(200, 3, 3))
    d[0, 0] = (1.0, 0.0, 0.0)  # the helper-axis switch
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    mu = 0.5
    W = cbf.friction_faces(d, mu)
    assert W.shape == (200, 3, 4, 3)
    # each face is mu d ± t with |t| = 1, t ⊥ d, and the two tangents orthogonal
    t = W - mu * d[..., None, :]
    np.testing.assert_allclose(np.linalg.norm(t, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nfrk,nfk->nfr", t, d), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("nfk,nfk->nf", t[..., 0, :], t[..., 2, :]), 0.0, atol=1e-12)
    F = rng.normal(size=(200, 3, 3)) * 3
    p = np.einsum("nfk,nfk->nf", F, d)
    tang = F - p[..., None] * d
    inside = np.all(np.einsum("nfrk,nfk->nfr", W, F) >= 0, axis=-1)
    t1, t2 = t[..., 0, :], t[..., 2, :]
    expect = (np.abs(np.einsum("nfk,nfk->nf", tang, t1)) <= mu * p) & (np.abs(np.einsum("nfk,nfk->nf", tang, t2)) <= mu * p)
    np.testing.assert_array_equal(inside, expect)
    assert 0 < inside.sum() < inside.size
    # a force inside the pyramid is inside the cone of sqrt(2) mu
    assert np.all(np.linalg.norm(tang, axis=-1)[inside] <= np.sqrt(2) * mu * p[inside] + 1e-12)


def _enumerate_qp(kr, h, c, A, lo_rows, klo, khi):
    """Exact minimiser of sum h (k - kr)^2 + c eps s.t. A [k; eps] >= lo_rows, klo <= k <= khi, eps >= 0,
    by trying every active set of at most n constraints (tiny instances only): an independent check."""
    n = kr.size + 1
    eye = np.eye(n)
    # all constraints as g x >= r
    g = np.vstack([A, eye[:-1], -eye[:-1], eye[-1:]])
    r = np.concatenate([lo_rows, klo, -khi, [0.0]])
    Hq = np.diag(np.concatenate([2 * h, [0.0]]))
    q = np.concatenate([-2 * h * kr, [c]])
    best, best_x = np.inf, None
    for size in range(1, n + 1):
        for act in itertools.combinations(range(len(r)), size):
            ga = g[list(act)]
            kkt = np.block([[Hq, -ga.T], [ga, np.zeros((size, size))]])
            rhs = np.concatenate([-q, r[list(act)]])
            try:
                sol = np.linalg.solve(kkt, rhs)
            except np.linalg.LinAlgError:
                continue
            x = sol[:n]
            if np.all(g @ x >= r - 1e-9):
                val = 0.5 * x @ Hq @ x + q @ x
                if val < best - 1e-12:
                    best, best_x = val, x
    return best_x


def test_solver_with_extra_rows_matches_active_set_enumeration():
    rng = np.random.default_rng(4)
    checked_active = 0
    for _ in range(12):
        G, R = 3, 4
        kr = rng.uniform(-0.5, 1.5, (1, 1, G))
        a = rng.normal(size=(1, 1, G))
        b = rng.normal(size=(1, 1))
        rows = rng.normal(size=(1, 1, R, G))
        lower = rng.normal(size=(1, 1, R)) - 0.3
        h = rng.uniform(0.5, 2.0, (1, 1, G))
        fmin, fmax = -0.4, 0.6
        c = 5.0
        k, eps = solve_cbf_qp(kr, a, b, fmin, fmax, 0.0, 1.0, h, c, method="reference", rows=rows, lower=lower)
        # the same problem as generic rows A [k; eps] >= lo
        A = np.vstack([np.append(a[0, 0], 1.0), np.append(-a[0, 0], 1.0),
                       np.hstack([rows[0, 0], np.ones((R, 1))])])
        lo = np.concatenate([[fmin - b[0, 0], b[0, 0] - fmax], lower[0, 0]])
        x = _enumerate_qp(kr.ravel(), h.ravel(), c, A, lo, np.zeros(G), np.ones(G))
        np.testing.assert_allclose(k.ravel(), x[:G], atol=1e-6)
        np.testing.assert_allclose(eps[0], x[G], atol=1e-6)
        if np.any(rows[0, 0] @ k.ravel() + eps[0] - lower[0, 0] < 1e-7):
            checked_active += 1
    assert checked_active >= 3  # the extra rows were binding in several instances


@pytest.mark.parametrize("skill", ["reposition", "reorient"])
def test_filter_keeps_commanded_forces_in_the_pyramid_and_band(skill):
    rng, st, cfg, terms = setup(skill, n_env=24, seed=5, goal_offset=0.03, qd_scale=0.1)
    mu = 0.5
    ccfg = CBFConfig(skill=skill, f_min=1.0, f_max=8.0, friction_mu=mu, method="reference")
    k_rl = rng.uniform(0, 1, (24, st.num_fingers, ccfg.num_gains)) * ccfg.k_upper
    res = CBFFilter(ccfg, cfg)(k_rl, st, terms)
    u = fg.ftodg_apply(st, terms, **gains_to_kwargs(skill, res.K)).u
    Fi = cbf.static_tip_forces(st.J, u)  # independent of the rows: the torques the controller applies
    W = cbf.friction_faces(terms.l_n, mu)
    margin = np.einsum("nfrk,nfk->nfr", W, Fi).min(-1)
    tol = 1e-6
    assert np.all(margin >= -res.eps[:, None] - tol)
    np.testing.assert_allclose(res.friction_after, margin, atol=1e-8)
    p = np.einsum("nfk,nfk->nf", terms.l_n, Fi)
    assert np.all(p >= 1.0 - res.eps[:, None] - tol) and np.all(p <= 8.0 + res.eps[:, None] + tol)
    # the rows bind: some requested gains left the pyramid and were changed
    assert np.any(res.friction_before < -1e-6) and np.all(res.changed[np.any(res.friction_before < -1e-3, axis=1)])
    # a pyramid too wide to bind gives the band-only filter's answer
    wide = CBFFilter(CBFConfig(skill=skill, f_min=1.0, f_max=8.0, friction_mu=1e6, method="reference"), cfg)
    band = CBFFilter(CBFConfig(skill=skill, f_min=1.0, f_max=8.0), cfg)
    np.testing.assert_allclose(wide(k_rl, st, terms).K, band(k_rl, st, terms).K, atol=1e-6 * ccfg.k_upper.max())
    assert band(k_rl, st, terms).friction_after is None


def test_friction_config_and_row_errors():
    with pytest.raises(ValueError, match="friction_mu needs method='reference'"):
        CBFConfig(friction_mu=0.5)
    for bad in (0.0, -1.0, float("nan"), "x"):
        with pytest.raises(ValueError, match="friction_mu must be a finite number > 0"):
            CBFConfig(friction_mu=bad, method="reference")
    k = np.zeros((2, 3, 3))
    args = (k, np.ones((2, 3, 3)), np.ones((2, 3)), 0.0, 1.0, 0.0, 1.0, 1.0, 10.0)
    with pytest.raises(ValueError, match="extra rows need method='reference'"):
        solve_cbf_qp(*args, rows=np.zeros((2, 3, 4, 3)), lower=np.zeros((2, 3, 4)))
    with pytest.raises(ValueError, match="give both rows and lower"):
        solve_cbf_qp(*args, method="reference", rows=np.zeros((2, 3, 4, 3)))
    with pytest.raises(ValueError, match=r"rows must have shape \(N, F, R, G\) = \(2, 3, R, 3\)"):
        solve_cbf_qp(*args, method="reference", rows=np.zeros((2, 3, 4)), lower=np.zeros((2, 3, 4)))
    with pytest.raises(ValueError, match=r"lower must have shape \(2, 3, 4\)"):
        solve_cbf_qp(*args, method="reference", rows=np.zeros((2, 3, 4, 3)), lower=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="rows or lower contain NaN"):
        solve_cbf_qp(*args, method="reference", rows=np.full((2, 3, 4, 3), np.nan), lower=np.zeros((2, 3, 4)))


@pytest.mark.parametrize("mu,method", [(None, "exact"), (None, "reference"), (0.5, "reference")])
def test_filter_solves_only_infeasible_envs_with_the_answer_of_solving_all(mu, method):
    """Envs whose K_RL meets every row pass unchanged without a solve; the rest match a solve of all."""
    rng, st, cfg, terms = setup("reposition", n_env=40, seed=7, goal_offset=0.03, qd_scale=0.1)
    ccfg = CBFConfig(skill="reposition", f_min=1.0, f_max=8.0, friction_mu=mu, method=method)
    k_rl = rng.uniform(0, 1, (40, st.num_fingers, ccfg.num_gains)) * ccfg.k_upper
    k_rl[:20] *= 1e-3  # near-zero gains: the static force alone, inside the band for many envs
    seen = []

    def counting_solver(*args, **kw):
        seen.append(args[0].shape[0])
        return solve_cbf_qp(*args, **kw)

    res = CBFFilter(ccfg, cfg, solver=counting_solver)(k_rl, st, terms)
    # the same instances solved all at once, with no shortcut
    f_min, f_max = ccfg.force_bounds(st.num_fingers)
    if mu is None:
        a, b = cbf.grasp_force_rows(st, terms, cfg, "reposition")
        extra = {}
    else:
        F0, Cm = cbf.grasp_force_model(st, terms, cfg, "reposition")
        a, b = np.einsum("nfk,nfkg->nfg", terms.l_n, Cm), np.einsum("nfk,nfk->nf", terms.l_n, F0)
        W = cbf.friction_faces(terms.l_n, mu)
        extra = {"rows": np.einsum("nfrk,nfkg->nfrg", W, Cm), "lower": -np.einsum("nfrk,nfk->nfr", W, F0)}
    k_all, eps_all = solve_cbf_qp(k_rl, a, b, f_min, f_max, ccfg.k_min, ccfg.k_upper, ccfg.weights, ccfg.c_eps,
                                  method=method, **extra)
    np.testing.assert_allclose(res.K, k_all, atol=1e-6 * ccfg.k_upper.max())
    np.testing.assert_allclose(res.eps, eps_all, atol=1e-6)
    feasible = (res.h_min_before >= 0).all(1) & (res.h_max_before >= 0).all(1)
    if mu is not None:
        feasible &= (res.friction_before >= 0).all(1)
    assert 0 < feasible.sum() < 40  # both kinds are present
    assert seen == [40 - feasible.sum()]
    np.testing.assert_array_equal(res.K[feasible], k_rl[feasible])
    assert not res.changed[feasible].any() and np.all(res.eps[feasible] == 0)
