r"""Exact batched solver for the CBF gain-filter QP (paper eq. 16, with the slack kept ε ≥ 0).

Problem
-------
For every environment ``n`` independently (``F`` fingers, ``G`` gains per finger)::

    minimize_{k, eps}   sum_{i,j} h[i,j] (k[i,j] - k_rl[i,j])^2  +  c_eps * eps
    subject to          f_min[i] - eps <= p_i(k) := sum_j a[i,j] k[i,j] + b[i] <= f_max[i] + eps
                        k_min <= k <= k_max,   eps >= 0.

The problem is always feasible (``eps`` can grow until every finger's band meets the range of forces that
the box allows) and strictly convex in ``k``; ``eps`` is unique as well because ``c_eps > 0``.

Inner problem (fixed ``eps``)
-----------------------------
For fixed ``eps`` the problem separates per finger.  With the Lagrangian multiplier
``lambda_i = mu_lo,i - mu_hi,i`` of finger ``i``'s two band rows, stationarity gives::

    k_ij(lambda) = clip(k_rl_ij + lambda * a_ij / (2 h_ij), k_min_ij, k_max_ij),

and ``P_i(lambda) = a_i . k_i(lambda) + b_i`` is continuous, non-decreasing and piecewise linear in
``lambda``.  Let ``p0_i = P_i(0)`` (the force at ``k = clip(k_rl)``).  Then

* ``f_min_i <= p0_i <= f_max_i``: the finger is inactive, ``lambda_i = 0`` for every ``eps >= 0``;
* ``p0_i < f_min_i`` (violation ``d_i = f_min_i - p0_i``): ``lambda_i >= 0`` solves ``P_i = f_min_i - eps``;
* ``p0_i > f_max_i`` (violation ``d_i = p0_i - f_max_i``): ``lambda_i <= 0`` solves ``P_i = f_max_i + eps``.

Flipping the sign of ``a_i`` in the last case (``sigma_i = -1``) turns it into the first, so each finger is
described by ``lambda >= 0``, the increments ``R_i(lambda) = sigma_i (P_i(lambda) - p0_i)`` and the
requirement ``R_i(lambda_i) = d_i - eps``.  Gain ``j`` moves linearly on ``[alpha_j, beta_j]`` (clamped
to ``lambda >= 0``) with slope ``w_j = a_j^2 / (2 h_j)``, so ``R_i`` has the ``2G + 1`` breakpoints
``tau = sort({0} U {alpha_j} U {beta_j})``; on each piece ``[tau_k, tau_{k+1}]`` its slope is
``S_k = sum_{j active} w_j``.  Inverting the sorted table ``(R(tau_k), tau_k)`` is exact: a piece with
``S_k > 0`` maps linearly, a flat piece (``S_k = 0``) is a jump of ``lambda``.  The finger's band is
reachable iff ``eps >= eps_i^min = max(0, d_i - R_i(inf))``.

Outer problem (``eps``)
-----------------------
The optimal value ``V(eps) = sum_i phi_i(eps) + c_eps eps`` is convex for
``eps >= eps_0 = max_i eps_i^min`` with (right) derivative ``c_eps - g(eps)``, where
``g(eps) = sum_i |lambda_i(eps)|`` is non-increasing, right-continuous and piecewise linear with the
``F (2G + 1)`` knots ``e_ik = d_i - R_i(tau_ik)`` (``|lambda_i(e_ik)| = tau_ik``).  Sorting all knots
(plus ``eps_0``) and counting, for each sorted position, how many knots of each finger lie above it gives
every finger's piece there, hence ``g`` at every knot with one gather.  The optimum is the smallest
``eps >= eps_0`` with ``g(eps) <= c_eps``: if ``g(eps_0) <= c_eps`` it is ``eps_0`` (the smallest
feasible slack), otherwise it lies on the piece just before the first knot where ``g <= c_eps`` and
solves the linear equation ``sum_i lambda_i(eps) = c_eps`` on that piece (clamped to it, which covers a
jump of ``g``).  The inner problem is then read off the same pieces.  Every step is closed form, so the
result is exact up to rounding (about 1e-12 on random instances), and all of it is vectorised over
environments.

KKT (used by the tests): ``2 h (k - k_rl) = lambda a + z`` with box multipliers ``z``,
``c_eps = sum_i |lambda_i| + nu`` with ``nu >= 0`` and ``nu eps = 0``, and ``lambda_i != 0`` only on an
active band side.

The algorithm is written once against numpy's names (:mod:`tsigl.control._xp`: numpy itself, or the same
calls as torch ops), so numpy arrays and torch tensors (any device, computed in float64 with torch ops
only) are both accepted; the output has the input's type.
``solve_cbf_qp_reference`` solves each instance with DAQP (for tests and benchmarks).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from tsigl.control._xp import is_torch, namespace

__all__ = ["METHODS", "solve_cbf_qp", "solve_cbf_qp_reference"]

METHODS = ("exact", "reference")
_BIG = 1e30  # DAQP's notion of an absent bound
# H is singular in eps, so DAQP runs proximal-point outer iterations.  Measured on 100k random instances:
# the defaults (and eps_prox=-1 alone) stop early on flat instances (errors up to 1e-6); a tight proximal
# tolerance eta_prox=1e-12 with eps_prox=-1e-2 agreed with the exact solver to 2e-11 and never failed.
_DAQP_SETTINGS = {"eps_prox": -1e-2, "eta_prox": 1e-12}
_DAQP_FALLBACK = {"eps_prox": -1.0}


# --------------------------------------------------------------------------------------------------
# arrays of either backend
# --------------------------------------------------------------------------------------------------
def _host(x: Any) -> np.ndarray:
    """A float64 numpy array; a torch tensor is copied to the host (DAQP and the numpy path need one)."""
    if is_torch(x):
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)


def _as_float(xp: Any, x: Any) -> Any:
    """``x`` as a float64 array of backend ``xp``. Tensors are detached: the filter is no differentiable
    layer, and its output carries no graph."""
    if xp is np:
        return _host(x)
    return xp.asarray(x.detach() if is_torch(x) else x)


def _like(x: Any, like: Any) -> Any:
    """Cast a float64 result to ``like``'s floating dtype (float64 otherwise)."""
    if is_torch(x):
        return x.to(like.dtype) if is_torch(like) and like.is_floating_point() else x
    dt = like.dtype if isinstance(like, np.ndarray) and np.issubdtype(like.dtype, np.floating) else None
    return x if dt is None or dt == np.float64 else x.astype(dt)


# --------------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------------
def _prepare(k_rl, a, b, f_min, f_max, k_min, k_max, h, c_eps):
    """Convert to float64 arrays of the backend of ``k_rl``, check shapes/values, broadcast."""
    xp = namespace(k_rl)
    arrs = {}
    for name, val in (("k_rl", k_rl), ("a", a), ("b", b), ("f_min", f_min), ("f_max", f_max),
                      ("k_min", k_min), ("k_max", k_max), ("h", h)):
        try:
            arrs[name] = _as_float(xp, val)
        except (TypeError, ValueError, RuntimeError) as exc:
            raise ValueError(f"{name} could not be converted to a float array: {exc}") from None
    kr = arrs["k_rl"]
    if kr.ndim != 3:
        raise ValueError(f"k_rl must have shape (N, F, G), got {tuple(kr.shape)}")
    shape3 = tuple(kr.shape)
    shape2 = shape3[:2]
    if shape3[1] == 0 or shape3[2] == 0:
        raise ValueError(f"k_rl must have F >= 1 fingers and G >= 1 gains, got shape {shape3}")
    if tuple(arrs["a"].shape) != shape3:
        raise ValueError(f"a must have shape {shape3} like k_rl, got {tuple(arrs['a'].shape)}")
    if tuple(arrs["b"].shape) != shape2:
        raise ValueError(f"b must have shape {shape2} (N, F), got {tuple(arrs['b'].shape)}")
    for name, target in (("f_min", shape2), ("f_max", shape2), ("k_min", shape3), ("k_max", shape3),
                         ("h", shape3)):
        shp = tuple(arrs[name].shape)
        try:
            ok = np.broadcast_shapes(shp, target) == target
        except ValueError:
            ok = False
        if not ok:
            raise ValueError(f"{name} with shape {shp} is not broadcastable to {target}")
    for name, arr in arrs.items():
        if not xp.all(xp.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
    try:
        if is_torch(c_eps):
            if c_eps.numel() != 1:
                raise TypeError
            c = float(c_eps.item())
        else:
            if np.ndim(c_eps) != 0:
                raise TypeError
            c = float(c_eps)
    except (TypeError, ValueError):
        raise ValueError(f"c_eps must be a positive scalar, got {c_eps!r}") from None
    if not np.isfinite(c) or c <= 0.0:
        raise ValueError(f"c_eps must be a positive finite scalar, got {c}")
    if xp.any(arrs["h"] <= 0):
        raise ValueError("h must be > 0 everywhere")
    if xp.any(arrs["f_min"] > arrs["f_max"]):
        raise ValueError("f_min must be <= f_max everywhere")
    if xp.any(arrs["k_min"] > arrs["k_max"]):
        raise ValueError("k_min must be <= k_max everywhere")
    return xp, arrs, c


# --------------------------------------------------------------------------------------------------
# exact solver
# --------------------------------------------------------------------------------------------------
def _solve_exact(xp, kr, a, b, fmin, fmax, lo, hi, h, c):
    N, F, G = kr.shape
    K = 2 * G + 1
    # ---- per finger: active side, breakpoints tau, increments R(tau), inverse slopes -------------
    kc = xp.minimum(xp.maximum(kr, lo), hi)
    p0 = (a * kc).sum(-1) + b                         # (N, F) force at clip(k_rl)
    dlo = fmin - p0
    dhi = p0 - fmax
    d = xp.maximum(dlo, dhi)                          # violation (> 0) of the active side
    sigma = xp.asarray(dlo > 0, dtype=float) - xp.asarray(dhi > 0, dtype=float)
    ap = a * sigma[..., None]                         # a with the active side flipped to "lower"
    s = ap / (2.0 * h)                                # (N, F, G) direction of k per unit lambda
    w = ap * s                                        # slope weights a^2/(2h) (0 if inactive)
    pos = s > 0
    s_safe = xp.where(s == 0, np.inf, s)
    alpha = xp.maximum((xp.where(pos, lo, hi) - kr) / s_safe, 0.0)   # gain j starts moving
    beta = xp.maximum((xp.where(pos, hi, lo) - kr) / s_safe, 0.0)    # gain j saturates
    z1 = xp.zeros((N, F, 1))
    # Events of R: gain j starts (+w_j) at alpha_j and stops (-w_j) at beta_j.  The running sum is the
    # slope S of R after each event; a true S is 0 or >= the smallest weight w_min, while its rounding
    # error is ~ K ulp sum(w), so thresholding at w_min / 2 makes flat pieces exactly flat.
    ev = xp.concatenate([z1, alpha, beta], axis=-1)
    order = xp.argsort(ev, axis=-1) + (xp.arange(N * F) * K).reshape(N, F, 1)   # flat indices
    tau = ev.reshape(-1)[order]                                 # (N, F, K) breakpoints in lambda
    S = xp.cumsum(xp.concatenate([z1, w, -w], axis=-1).reshape(-1)[order], axis=-1)  # slope of R after tau_k
    wmin = xp.amin(xp.where(w > 0, w, np.inf), axis=-1)[..., None]
    S = xp.where(S > 0.5 * wmin, xp.maximum(S, wmin), 0.0)
    R = xp.concatenate([z1, xp.cumsum(S[..., :-1] * (tau[..., 1:] - tau[..., :-1]), axis=-1)], axis=-1)  # R(tau_k) >= 0
    inv_s = xp.where(S > 0, 1.0 / xp.where(S > 0, S, 1.0), 0.0)  # d lambda / d R on piece k
    e = d[..., None] - R                              # knot k of finger i in eps (non-increasing in k)
    eps0 = xp.maximum(xp.amax(e[..., -1], axis=-1), 0.0)  # smallest feasible eps, (N,)

    # ---- outer problem: g(eps) = sum_i lambda_i(eps) at all knots ---------------------------------
    # Sort all knots plus eps0.  cnt_i(r) = number of finger i's knots after sorted position r; on
    # [e_(r), e_(r+1)] finger i sits on piece cnt_i(r) - 1 (cnt 0: inactive, lambda 0), where
    # lambda_i = tau_P + (e_P - eps) / S_P.  Tables get a leading "inactive" entry: index i(K+1) + cnt,
    # flattened over (N, F, K + 1).
    M = F * K + 1
    E = xp.concatenate([e.reshape(N, F * K), eps0[:, None]], axis=-1)
    order = xp.argsort(E, axis=-1)
    Es = xp.take_along_axis(E, order, axis=-1)
    member = (order // K)[:, None, :] == xp.arange(F)[:, None]     # (N, F, M)
    L = F * (K + 1)
    base = (K + xp.arange(F) * (K + 1))[:, None] + (xp.arange(N) * L)[:, None, None]
    ixf = base - xp.cumsum(member, axis=-1)           # flat table index of the piece after position r
    Tt = xp.concatenate([z1, tau], axis=-1).reshape(-1)
    Et = xp.concatenate([z1, e], axis=-1).reshape(-1)
    It = xp.concatenate([z1, inv_s], axis=-1).reshape(-1)
    Qt = Tt + Et * It                                 # lambda_i = Q_P - eps * I_P on piece P
    g = Qt[ixf].sum(1) - Es * It[ixf].sum(1)          # g at every knot (right limit at the last tie)
    ok = (Es >= eps0[:, None]) & (g <= c)
    ok[:, M - 1] = True
    r = xp.argmax(ok, axis=-1)[:, None]               # first knot where g <= c
    e_r = xp.take_along_axis(Es, r, axis=-1)[:, 0]
    e_prev = xp.take_along_axis(Es, xp.maximum(r - 1, 0), axis=-1)[:, 0]
    lowb = xp.where(r[:, 0] > 0, xp.maximum(e_prev, eps0), eps0)
    # pieces on [e_(r-1), e_(r)]: finger i's knots at positions >= r, solved in the accurate form
    r3 = r[:, None, :]
    ixr = (xp.take_along_axis(ixf, r3, axis=-1) + xp.take_along_axis(member, r3, axis=-1))[..., 0]  # (N, F) flat
    tP = Tt[ixr]
    eP = Et[ixr]
    iP = It[ixr]
    gl = (tP + (eP - e_r[:, None]) * iP).sum(-1)     # g just left of e_(r)
    D = iP.sum(-1)
    step = xp.where(D > 0, (c - gl) / xp.where(D > 0, D, 1.0), np.inf)
    eps = xp.where(gl >= c, e_r, xp.minimum(xp.maximum(e_r - step, lowb), e_r))

    # ---- inner problem at eps*: lambda on the same pieces, then the clipped gains -------------------
    lam = xp.maximum(tP + (eP - eps[:, None]) * iP, 0.0)
    k = xp.minimum(xp.maximum(kr + lam[..., None] * s, lo), hi)
    return k, eps


def solve_cbf_qp(k_rl, a, b, f_min, f_max, k_min, k_max, h, c_eps, method: str = "exact", rows=None, lower=None):
    """Solve the CBF gain-filter QP exactly for every environment.

    Args:
        k_rl: (N, F, G) gains proposed by the policy.
        a: (N, F, G) force coefficients, ``p_i = sum_j a[n,i,j] k[n,i,j] + b[n,i]``.
        b: (N, F) force offsets.
        f_min, f_max: broadcastable to (N, F), the force band (``f_min <= f_max``).
        k_min, k_max: broadcastable to (N, F, G), the gain box (``k_min <= k_max``).
        h: broadcastable to (N, F, G), positive diagonal weights of the gain deviation.
        c_eps: positive scalar slack cost.
        method: ``"exact"`` (vectorised closed form) or ``"reference"`` (DAQP loop).
        rows, lower: optional extra per-finger rows ``rows[n,i,r] · k[n,i] + eps >= lower[n,i,r]``,
            (N, F, R, G) and (N, F, R), sharing the slack (e.g. the friction pyramid of
            :class:`tsigl.control.cbf.CBFConfig`); only the ``"reference"`` method takes them.

    Returns:
        ``(k, eps)``: k of shape (N, F, G) and eps of shape (N,), numpy arrays or torch tensors like
        ``k_rl`` (torch: same device, ``k_rl``'s floating dtype).

    Raises:
        ValueError: bad shapes, non-finite values, ``f_min > f_max``, ``k_min > k_max``, ``h <= 0``,
        ``c_eps <= 0``, an unknown method, or extra rows for the exact method (the message names the
        argument).
    """
    if method == "reference":
        return solve_cbf_qp_reference(k_rl, a, b, f_min, f_max, k_min, k_max, h, c_eps, rows=rows, lower=lower)
    if method != "exact":
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if rows is not None or lower is not None:
        raise ValueError("extra rows need method='reference': the exact solver covers the two band rows "
                         "per finger only")
    xp, v, c = _prepare(k_rl, a, b, f_min, f_max, k_min, k_max, h, c_eps)
    if v["k_rl"].shape[0] == 0:
        return _like(v["k_rl"] * 1.0, k_rl), _like(v["b"][:, 0] * 0.0, k_rl)
    k, eps = _solve_exact(xp, v["k_rl"], v["a"], v["b"], v["f_min"], v["f_max"], v["k_min"],
                          v["k_max"], v["h"], c)
    return _like(k, k_rl), _like(eps, k_rl)


# --------------------------------------------------------------------------------------------------
# DAQP reference
# --------------------------------------------------------------------------------------------------
def _check_rows(rows, lower, shape3):
    """Extra rows as float64 numpy arrays (N, F, R, G) and (N, F, R), or (None, None)."""
    if rows is None and lower is None:
        return None, None
    if rows is None or lower is None:
        raise ValueError("give both rows and lower, or neither")
    try:
        rows, lower = _host(rows), _host(lower)  # torch tensors too (DAQP needs host arrays)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"rows/lower could not be converted to float arrays: {exc}") from None
    N, F, G = shape3
    if rows.ndim != 4 or rows.shape[:2] != (N, F) or rows.shape[3] != G:
        raise ValueError(f"rows must have shape (N, F, R, G) = ({N}, {F}, R, {G}), got {rows.shape}")
    if lower.shape != rows.shape[:3]:
        raise ValueError(f"lower must have shape {rows.shape[:3]} (N, F, R), got {lower.shape}")
    if not (np.isfinite(rows).all() and np.isfinite(lower).all()):
        raise ValueError("rows or lower contain NaN or inf")
    return rows, lower


def solve_cbf_qp_reference(k_rl, a, b, f_min, f_max, k_min, k_max, h, c_eps, rows=None, lower=None):
    """Solve the same QP instance by instance with DAQP (automatic proximal regularisation of the
    singular ``eps`` direction with a tight proximal tolerance; see ``_DAQP_SETTINGS``).

    Shapes, types and errors as :func:`solve_cbf_qp`, including the optional extra rows; a Python loop
    over N, meant for tests, benchmarks and the extra rows.  Raises RuntimeError if DAQP does not
    report an optimal solution.
    """
    import daqp

    xp, v, c = _prepare(k_rl, a, b, f_min, f_max, k_min, k_max, h, c_eps)
    nv = {n: _host(x) for n, x in v.items()}
    N, F, G = nv["k_rl"].shape
    rows, lower = _check_rows(rows, lower, (N, F, G))
    R = 0 if rows is None else rows.shape[2]
    kr, av, bv = nv["k_rl"], nv["a"], nv["b"]
    fmin = np.broadcast_to(nv["f_min"], (N, F))
    fmax = np.broadcast_to(nv["f_max"], (N, F))
    lo = np.broadcast_to(nv["k_min"], (N, F, G))
    hi = np.broadcast_to(nv["k_max"], (N, F, G))
    hh = np.broadcast_to(nv["h"], (N, F, G))
    nk = F * G
    nx = nk + 1
    H = np.zeros((nx, nx))
    diag = np.arange(nk)
    f = np.zeros(nx)
    f[nk] = c
    nb = 2 * F  # band rows first, then the extra rows finger by finger
    A = np.zeros((nb + F * R, nx))
    fingers = np.arange(F)
    A[2 * fingers, nk] = 1.0
    A[2 * fingers + 1, nk] = -1.0
    A[nb:, nk] = 1.0
    bu = np.empty(nx + nb + F * R)
    bl = np.empty(nx + nb + F * R)
    bu[nk] = _BIG
    bl[nk] = 0.0
    bu[nx:nx + nb:2] = _BIG
    bl[nx + 1:nx + nb:2] = -_BIG
    bu[nx + nb:] = _BIG
    sense = np.zeros(nx + nb + F * R, dtype=np.int32)
    k_out = np.empty((N, F, G))
    e_out = np.empty(N)
    for n in range(N):
        hn = hh[n].reshape(-1)
        H[diag, diag] = 2.0 * hn
        f[:nk] = -2.0 * hn * kr[n].reshape(-1)
        for i in range(F):
            A[2 * i, i * G:(i + 1) * G] = av[n, i]
            A[2 * i + 1, i * G:(i + 1) * G] = av[n, i]
            if R:
                A[nb + i * R:nb + (i + 1) * R, i * G:(i + 1) * G] = rows[n, i]
        bu[:nk] = hi[n].reshape(-1)
        bl[:nk] = lo[n].reshape(-1)
        bl[nx:nx + nb:2] = fmin[n] - bv[n]
        bu[nx + 1:nx + nb:2] = fmax[n] - bv[n]
        if R:
            bl[nx + nb:] = lower[n].reshape(-1)
        x, _fval, flag, _info = daqp.solve(H, f, A, bu, bl, sense, **_DAQP_SETTINGS)
        if flag < 1:
            x, _fval, flag, _info = daqp.solve(H, f, A, bu, bl, sense, **_DAQP_FALLBACK)
        if flag < 1:
            raise RuntimeError(f"DAQP failed on instance {n} with exit flag {flag}")
        k_out[n] = np.clip(x[:nk].reshape(F, G), lo[n], hi[n])
        e_out[n] = max(x[nk], 0.0)
    return _like(xp.asarray(k_out), k_rl), _like(xp.asarray(e_out), k_rl)
