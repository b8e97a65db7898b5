"""Tests of the exact CBF gain-filter QP solver (tsigl.control.cbf_qp) against DAQP, KKT and properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tsigl.control.cbf_qp import METHODS, solve_cbf_qp, solve_cbf_qp_reference

torch = pytest.importorskip("torch")


# --------------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------------
def random_instances(rng, n, f, g, c):
    """Random batch: negative, zero and whole-finger-zero a; k_rl often outside the box; degenerate
    boxes; bands that are often unreachable inside the box at eps = 0."""
    a = rng.choice([-1.0, 1.0], (n, f, g)) * rng.uniform(0.2, 2.5, (n, f, g))
    a *= rng.choice([0.5, 1.0, 2.0], (n, f, 1))
    a[rng.random((n, f, g)) < 0.15] = 0.0
    a[rng.random((n, f)) < 0.05] = 0.0
    lo = rng.uniform(-1.0, 0.5, (n, f, g))
    hi = lo + rng.uniform(0.0, 2.0, (n, f, g))
    flat = rng.random((n, f, g)) < 0.05
    hi[flat] = lo[flat]
    kr = rng.uniform(-2.0, 3.0, (n, f, g))
    b = rng.normal(0.0, 2.0, (n, f))
    fmin = rng.normal(0.0, 2.0, (n, f))
    fmax = fmin + rng.exponential(1.0, (n, f))
    h = rng.uniform(0.1, 3.0, (n, f, g))
    return kr, a, b, fmin, fmax, lo, hi, h, c


def reachable_at_zero(a, b, fmin, fmax, lo, hi):
    """(N, F) bool: can finger i's band be met inside the box with eps = 0?"""
    pmax = np.where(a > 0, a * hi, a * lo).sum(-1) + b
    pmin = np.where(a > 0, a * lo, a * hi).sum(-1) + b
    return (pmax >= fmin) & (pmin <= fmax)


def kkt_ok(k, e, kr, a, b, fmin, fmax, lo, hi, h, c, tol=1e-9):
    """Per instance: do multipliers exist that certify (k, e) as optimal (all conditions within tol)?

    Box multipliers z >= 0 must balance the stationarity residual 2h(k - k_rl) - lam a, which pins each
    finger's band multiplier lam to an interval; lam >= 0 needs the lower band active, lam <= 0 the upper
    one; then eps-stationarity c = sum |lam| + nu with nu >= 0, nu eps = 0 must be attainable.
    """
    N, F, G = kr.shape
    lo, hi, h = (np.broadcast_to(x, kr.shape) for x in (lo, hi, h))
    fmin, fmax = (np.broadcast_to(x, (N, F)) for x in (fmin, fmax))
    ok = (k >= lo).all((1, 2)) & (k <= hi).all((1, 2)) & (e >= 0)
    p = (a * k).sum(-1) + b
    ok &= (p >= fmin - e[:, None] - tol).all(1) & (p <= fmax + e[:, None] + tol).all(1)
    r = 2.0 * h * (k - kr)
    at_hi = k >= hi - tol
    at_lo = k <= lo + tol
    free = ~at_hi & ~at_lo
    fixed = at_hi & at_lo
    lam_lo = np.full((N, F), -np.inf)
    lam_hi = np.full((N, F), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        for j in range(G):
            aj, rj = a[..., j], r[..., j]
            nz = aj != 0
            x1, x2 = (rj - tol) / aj, (rj + tol) / aj        # interior: lam a = r (+- tol)
            m = free[..., j] & nz
            lam_lo = np.where(m, np.maximum(lam_lo, np.minimum(x1, x2)), lam_lo)
            lam_hi = np.where(m, np.minimum(lam_hi, np.maximum(x1, x2)), lam_hi)
            ok &= ~(free[..., j] & ~nz & (np.abs(rj) > tol)).any(1)
            m = at_hi[..., j] & ~fixed[..., j]                # at k_max: lam a >= r
            bnd = (rj - tol) / aj
            lam_lo = np.where(m & (aj > 0), np.maximum(lam_lo, bnd), lam_lo)
            lam_hi = np.where(m & (aj < 0), np.minimum(lam_hi, bnd), lam_hi)
            ok &= ~(m & ~nz & (rj - tol > 0)).any(1)
            m = at_lo[..., j] & ~fixed[..., j]                # at k_min: lam a <= r
            bnd = (rj + tol) / aj
            lam_hi = np.where(m & (aj > 0), np.minimum(lam_hi, bnd), lam_hi)
            lam_lo = np.where(m & (aj < 0), np.maximum(lam_lo, bnd), lam_lo)
            ok &= ~(m & ~nz & (rj + tol < 0)).any(1)
    act_lo = p <= fmin - e[:, None] + tol                    # complementary slackness of the band
    act_hi = p >= fmax + e[:, None] - tol
    lam_lo = np.where(act_hi, lam_lo, np.maximum(lam_lo, 0.0))
    lam_hi = np.where(act_lo, lam_hi, np.minimum(lam_hi, 0.0))
    ok &= (lam_lo <= lam_hi + tol).all(1)
    mag_min = np.where(lam_lo > 0, lam_lo, np.where(lam_hi < 0, -lam_hi, 0.0))
    mag_max = np.maximum(np.abs(lam_lo), np.abs(lam_hi))
    ok &= mag_min.sum(1) <= c + tol * (1 + c)                # nu = c - sum|lam| >= 0
    ok &= (e <= tol) | (mag_max.sum(1) >= c - tol * (1 + c))  # eps > 0  =>  nu = 0
    return ok


BATCHES = [(g, c) for g in (3, 6) for c in (0.1, 1.0, 10.0, 1e3)]


# --------------------------------------------------------------------------------------------------
# agreement with DAQP and KKT
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("g,c", BATCHES)
def test_agrees_with_daqp(g, c):
    rng = np.random.default_rng(1000 * g + int(c * 10))
    args = random_instances(rng, 700, 3, g, c)          # 8 batches x 700 = 5600 instances
    k, e = solve_cbf_qp(*args)
    k_ref, e_ref = solve_cbf_qp_reference(*args)
    assert k.shape == (700, 3, g) and e.shape == (700,)
    assert np.abs(k - k_ref).max() <= 1e-8
    assert np.abs(e - e_ref).max() <= 1e-8


def test_random_batches_cover_the_hard_cases():
    rng = np.random.default_rng(5)
    kr, a, b, fmin, fmax, lo, hi, _, _ = args = random_instances(rng, 700, 3, 3, 0.1)
    reach = reachable_at_zero(a, b, fmin, fmax, lo, hi)
    assert (~reach).any(1).mean() > 0.2                   # infeasible at eps = 0
    assert ((kr < lo) | (kr > hi)).any((1, 2)).mean() > 0.9
    assert (a < 0).any() and (a == 0).any() and (a == 0).all(-1).any()
    _, e = solve_cbf_qp(*args)
    assert (reach.all(1) & (e > 1e-6)).sum() > 10         # eps > 0 optimal although feasible at 0
    _, e = solve_cbf_qp(*args[:-1], 1e3)
    assert (reach.all(1) & (e > 0)).sum() == 0            # c = 1e3 acts as an exact penalty here
    assert (e > 0).mean() > 0.2


@pytest.mark.parametrize("g,c", [(3, 0.1), (6, 1.0), (3, 10.0), (6, 1e3), (4, 3.0)])
def test_kkt_conditions(g, c):
    rng = np.random.default_rng(77 + g)
    args = random_instances(rng, 500, 4, g, c)
    k, e = solve_cbf_qp(*args)
    assert kkt_ok(k, e, *args).all()


def test_kkt_checker_rejects_wrong_solutions():
    rng = np.random.default_rng(3)
    args = random_instances(rng, 300, 3, 3, 1.0)
    k, e = solve_cbf_qp(*args)
    lo, hi = args[5], args[6]
    assert not kkt_ok(k, e + 1e-3, *args).all()                               # slack too large
    k2 = np.clip(k + 1e-3 * np.random.default_rng(0).normal(size=k.shape), lo, hi)
    assert not kkt_ok(k2, e, *args).any(), "perturbed gains must violate the KKT conditions"


def test_method_reference_dispatches_to_daqp():
    rng = np.random.default_rng(11)
    args = random_instances(rng, 50, 3, 6, 10.0)
    k_ref, e_ref = solve_cbf_qp_reference(*args)
    k2, e2 = solve_cbf_qp(*args, method="reference")
    np.testing.assert_array_equal(k2, k_ref)
    np.testing.assert_array_equal(e2, e_ref)
    k, e = solve_cbf_qp(*args, method="exact")
    assert np.abs(k - k_ref).max() <= 1e-8 and np.abs(e - e_ref).max() <= 1e-8


# --------------------------------------------------------------------------------------------------
# hand-checked instances and edge cases
# --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("c,k_expect,e_expect", [(0.5, 0.25, 0.75), (1.0, 0.5, 0.5), (5.0, 1.0, 0.0)])
def test_one_gain_analytic(c, k_expect, e_expect):
    # min k^2 + c eps  s.t.  k >= 1 - eps:  k = min(c/2, 1), eps = 1 - k
    one = np.ones((1, 1, 1))
    k, e = solve_cbf_qp(0 * one, one, np.zeros((1, 1)), 1.0, 2.0, -10.0, 10.0, 1.0, c)
    assert k[0, 0, 0] == pytest.approx(k_expect, abs=1e-14)
    assert e[0] == pytest.approx(e_expect, abs=1e-14)


def test_zero_finger_and_unreachable_band():
    g = 3
    kr = np.array([[[2.0, -1.0, 0.5], [0.5, 0.5, 0.5]]])
    a = np.array([[[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]])
    b = np.array([[4.0, 0.0]])                 # finger 0: force 4 fixed; band [1, 2] -> needs eps = 2
    fmin = np.array([[1.0, 5.0]])               # finger 1: at most 3 inside [0, 1]^3 -> needs eps = 2
    fmax = np.array([[2.0, 6.0]])
    k, e = solve_cbf_qp(kr, a, b, fmin, fmax, 0.0, 1.0, 1.0, 1e3)
    assert e[0] == pytest.approx(2.0, abs=1e-13)
    np.testing.assert_array_equal(k[0, 0], np.clip(kr[0, 0], 0.0, 1.0))
    np.testing.assert_allclose(k[0, 1], np.ones(g), atol=1e-14)
    # cheap slack: finger 1 stops short of the box; DAQP agrees
    k, e = solve_cbf_qp(kr, a, b, fmin, fmax, 0.0, 1.0, 1.0, 0.1)
    k_ref, e_ref = solve_cbf_qp_reference(kr, a, b, fmin, fmax, 0.0, 1.0, 1.0, 0.1)
    assert e[0] > 2.0 + 1e-3 and (k[0, 1] < 1.0 - 1e-3).all()
    assert np.abs(k - k_ref).max() <= 1e-10 and abs(e[0] - e_ref[0]) <= 1e-10


def test_broadcast_parameters_match_full_arrays():
    rng = np.random.default_rng(8)
    kr, a, b, _, _, _, _, _, _ = random_instances(rng, 64, 3, 6, 1.0)
    lo, hi, h = 0.0, 1.5, np.array([1.0, 2.0, 0.5, 1.0, 3.0, 0.2])
    fmin, fmax = np.array([0.5, -1.0, 0.0]), 2.0
    full = (np.broadcast_to(fmin, (64, 3)), np.broadcast_to(np.float64(fmax), (64, 3)),
            np.full(kr.shape, lo), np.full(kr.shape, hi), np.broadcast_to(h, kr.shape))
    k1, e1 = solve_cbf_qp(kr, a, b, fmin, fmax, lo, hi, h, 1.0)
    k2, e2 = solve_cbf_qp(kr, a, b, *full, 1.0)
    np.testing.assert_array_equal(k1, k2)
    np.testing.assert_array_equal(e1, e2)
    k3, e3 = solve_cbf_qp_reference(kr, a, b, fmin, fmax, lo, hi, h, 1.0)
    assert np.abs(k1 - k3).max() <= 1e-8 and np.abs(e1 - e3).max() <= 1e-8


def test_empty_batch():
    z = np.zeros((0, 3, 6))
    k, e = solve_cbf_qp(z, z, np.zeros((0, 3)), 0.0, 1.0, 0.0, 1.0, 1.0, 10.0)
    assert k.shape == (0, 3, 6) and e.shape == (0,)


# --------------------------------------------------------------------------------------------------
# numpy / torch
# --------------------------------------------------------------------------------------------------
def _to_torch(args, **kw):
    return [torch.as_tensor(x, **kw) if isinstance(x, np.ndarray) else x for x in args]


@pytest.mark.parametrize("g", [3, 6])
def test_torch_matches_numpy(g):
    rng = np.random.default_rng(21 + g)
    args = random_instances(rng, 400, 3, g, 1.0)
    k, e = solve_cbf_qp(*args)
    kt, et = solve_cbf_qp(*_to_torch(args))
    assert isinstance(kt, torch.Tensor) and isinstance(et, torch.Tensor)
    assert kt.dtype == torch.float64 and kt.device == torch.device("cpu")
    assert kt.shape == (400, 3, g) and et.shape == (400,)
    np.testing.assert_allclose(kt.numpy(), k, rtol=0, atol=1e-12)
    np.testing.assert_allclose(et.numpy(), e, rtol=0, atol=1e-12)


def test_torch_keeps_dtype_and_accepts_mixed_inputs():
    rng = np.random.default_rng(4)
    args = random_instances(rng, 100, 3, 3, 10.0)
    k, e = solve_cbf_qp(*args)
    t32 = _to_torch(args, dtype=torch.float32)
    k32, e32 = solve_cbf_qp(*t32)
    assert k32.dtype == torch.float32 and e32.dtype == torch.float32
    # mixed: torch k_rl, numpy rest, torch scalar c_eps
    km, em = solve_cbf_qp(torch.as_tensor(args[0]), *args[1:-1], torch.tensor(10.0))
    assert isinstance(km, torch.Tensor) and isinstance(em, torch.Tensor)
    np.testing.assert_allclose(km.numpy(), k, atol=1e-12)
    np.testing.assert_allclose(em.numpy(), e, atol=1e-12)
    # numpy k_rl gives numpy output
    assert isinstance(e, np.ndarray) and e.dtype == np.float64


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_torch_cuda_stays_on_device():
    rng = np.random.default_rng(9)
    args = random_instances(rng, 256, 3, 6, 1.0)
    k, e = solve_cbf_qp(*args)
    kt, et = solve_cbf_qp(*_to_torch(args, device="cuda"))
    assert kt.device.type == "cuda" and et.device.type == "cuda"
    np.testing.assert_allclose(kt.cpu().numpy(), k, atol=1e-12)
    np.testing.assert_allclose(et.cpu().numpy(), e, atol=1e-12)


# --------------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------------
def _valid(n=4, f=3, g=3):
    return {"k_rl": np.zeros((n, f, g)), "a": np.ones((n, f, g)), "b": np.zeros((n, f)),
            "f_min": np.zeros((n, f)), "f_max": np.ones((n, f)), "k_min": np.zeros((n, f, g)),
            "k_max": np.ones((n, f, g)), "h": np.ones((n, f, g)), "c_eps": 10.0}


def _bad(name, value):
    kw = _valid()
    kw[name] = value
    return kw


def _with_nan(name, val=np.nan):
    kw = _valid()
    x = np.array(kw[name], dtype=float)
    x.flat[1] = val
    kw[name] = x
    return kw


VALIDATION_CASES = [
    ("k_rl", _bad("k_rl", np.zeros((4, 3)))),
    ("k_rl", _bad("k_rl", np.zeros((4, 0, 3)))),
    ("a", _bad("a", np.ones((4, 3, 2)))),
    ("b", _bad("b", np.zeros((4, 3, 1)))),
    ("f_min", _bad("f_min", np.zeros((4, 2)))),
    ("f_max", _bad("f_max", np.ones((5, 3)))),
    ("k_min", _bad("k_min", np.zeros((3, 2)))),
    ("k_max", _bad("k_max", np.ones((4, 3, 3, 1)))),
    ("h", _bad("h", np.ones(4))),
    *[(name, _with_nan(name)) for name in ("k_rl", "a", "b", "f_min", "f_max", "k_min", "k_max", "h")],
    *[(name, _with_nan(name, np.inf)) for name in ("k_rl", "a", "b", "h")],
    ("c_eps", _bad("c_eps", np.nan)),
    ("c_eps", _bad("c_eps", np.inf)),
    ("c_eps", _bad("c_eps", 0.0)),
    ("c_eps", _bad("c_eps", -1.0)),
    ("c_eps", _bad("c_eps", np.ones(3))),
    ("f_min", _bad("f_min", np.full((4, 3), 2.0))),
    ("h", _bad("h", np.zeros((4, 3, 3)))),
    ("h", _bad("h", -1.0)),
    ("k_min", _bad("k_min", 2.0)),
]


@pytest.mark.parametrize("name,kw", VALIDATION_CASES)
def test_validation_errors_name_the_argument(name, kw):
    with pytest.raises(ValueError, match=name):
        solve_cbf_qp(**kw)
    with pytest.raises(ValueError, match=name):
        solve_cbf_qp_reference(**kw)


def test_validation_torch_and_method():
    kw = _valid()
    kw["h"] = torch.as_tensor(kw["h"]) * -1
    kw["k_rl"] = torch.as_tensor(kw["k_rl"])
    with pytest.raises(ValueError, match="h"):
        solve_cbf_qp(**kw)
    with pytest.raises(ValueError, match="exact.*reference"):
        solve_cbf_qp(**_valid(), method="qp")
    assert METHODS == ("exact", "reference")


def test_valid_inputs_pass():
    k, e = solve_cbf_qp(**_valid())
    np.testing.assert_array_equal(k, 0.0)      # k_rl = 0 already meets band [0, 1] inside the box
    np.testing.assert_array_equal(e, 0.0)


# --------------------------------------------------------------------------------------------------
# hypothesis properties
# --------------------------------------------------------------------------------------------------
@st.composite
def instances(draw, reachable=False, satisfied=False):
    n = draw(st.integers(1, 4))
    f = draw(st.integers(1, 4))
    g = draw(st.sampled_from([1, 2, 3, 6]))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    zero_p = draw(st.sampled_from([0.0, 0.3]))
    a = rng.uniform(0.1, 3.0, (n, f, g)) * rng.choice([-1.0, 1.0], (n, f, g))
    a[rng.random((n, f, g)) < zero_p] = 0.0
    lo = rng.uniform(-3.0, 1.0, (n, f, g))
    hi = lo + rng.uniform(0.1, 3.0, (n, f, g))
    kr = rng.uniform(-5.0, 5.0, (n, f, g))
    h = rng.uniform(0.1, 5.0, (n, f, g))
    b = rng.uniform(-3.0, 3.0, (n, f))
    c = draw(st.sampled_from([0.01, 0.1, 1.0, 10.0, 1e3]))
    if satisfied:                    # k_rl inside the box and inside the band (with margin)
        kr = lo + (hi - lo) * rng.uniform(0.0, 1.0, (n, f, g))
        p = (a * kr).sum(-1) + b
        fmin, fmax = p - rng.uniform(0.01, 2.0, (n, f)), p + rng.uniform(0.01, 2.0, (n, f))
    elif reachable:                  # some k* strictly inside the box meets every band
        ks = lo + (hi - lo) * rng.uniform(0.05, 0.95, (n, f, g))
        p = (a * ks).sum(-1) + b
        fmin, fmax = p - rng.uniform(0.0, 1.0, (n, f)), p + rng.uniform(0.0, 1.0, (n, f))
        c = 1e6                      # exceeds any multiplier sum these ranges allow (< 2e4)
    else:
        fmin = rng.uniform(-8.0, 8.0, (n, f))
        fmax = fmin + rng.exponential(1.0, (n, f))
    return kr, a, b, fmin, fmax, lo, hi, h, c


@settings(max_examples=100, deadline=None)
@given(instances())
def test_property_feasibility(args):
    _, a, b, fmin, fmax, lo, hi, _, _ = args
    k, e = solve_cbf_qp(*args)
    assert (k >= lo).all() and (k <= hi).all()          # box exactly
    assert (e >= 0).all()
    p = (a * k).sum(-1) + b
    assert (p >= fmin - e[:, None] - 1e-9).all() and (p <= fmax + e[:, None] + 1e-9).all()
    assert kkt_ok(k, e, *args).all()


@settings(max_examples=100, deadline=None)
@given(instances(reachable=True))
def test_property_no_slack_when_reachable(args):
    k, e = solve_cbf_qp(*args)
    np.testing.assert_array_equal(e, 0.0)
    _, a, b, fmin, fmax, _, _, _, _ = args
    p = (a * k).sum(-1) + b
    assert (p >= fmin - 1e-9).all() and (p <= fmax + 1e-9).all()


@settings(max_examples=100, deadline=None)
@given(instances(satisfied=True))
def test_property_identity_when_already_safe(args):
    k, e = solve_cbf_qp(*args)
    np.testing.assert_array_equal(k, args[0])
    np.testing.assert_array_equal(e, 0.0)


@settings(max_examples=100, deadline=None)
@given(instances())
def test_property_matches_daqp(args):
    k, e = solve_cbf_qp(*args)
    k_ref, e_ref = solve_cbf_qp_reference(*args)
    assert np.abs(k - k_ref).max() <= 1e-8 and np.abs(e - e_ref).max() <= 1e-8
