"""``tsigl bench cbf``: the exact batched CBF-QP solver against a per-instance DAQP loop.

Both solve the same random instances (F = 3 fingers, G gains each, ``c_eps = 1e3``, which acts as an
exact penalty on these problems;
k_rl often outside the box, some bands unreachable at eps = 0, negative and zero force coefficients).
The exact solver is timed on the whole batch of N; the DAQP loop, whose cost is linear in N, is timed on
the first ``min(N, 500)`` instances and reported per instance, and the answers are compared on those.
Times are the best of several repeats with ``time.perf_counter`` and include input validation.
"""

from __future__ import annotations

import time

import numpy as np

from tsigl.control.cbf_qp import solve_cbf_qp, solve_cbf_qp_reference

N_FINGERS = 3
C_EPS = 1e3
DAQP_SUBSAMPLE = 500


def make_instances(rng: np.random.Generator, n: int, f: int, g: int, c_eps: float = C_EPS) -> tuple:
    """Random CBF-QP batch ``(k_rl, a, b, f_min, f_max, k_min, k_max, h, c_eps)`` with shapes (n, f, g)."""
    a = rng.choice([-1.0, 1.0], (n, f, g)) * rng.uniform(0.2, 2.5, (n, f, g))
    a *= rng.choice([0.5, 1.0, 2.0], (n, f, 1))
    a[rng.random((n, f, g)) < 0.15] = 0.0
    lo = rng.uniform(-1.0, 0.5, (n, f, g))
    hi = lo + rng.uniform(0.0, 2.0, (n, f, g))
    kr = rng.uniform(-2.0, 3.0, (n, f, g))
    b = rng.normal(0.0, 2.0, (n, f))
    fmin = rng.normal(0.0, 2.0, (n, f))
    fmax = fmin + rng.exponential(1.0, (n, f))
    h = rng.uniform(0.1, 3.0, (n, f, g))
    return kr, a, b, fmin, fmax, lo, hi, h, c_eps


def _best(fn, args: tuple, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args)
        best = min(best, time.perf_counter() - t0)
    return best


def run(ns=(96, 1024, 4096), gs=(3, 6), seed=0) -> dict:
    """Time both solvers for every (N, G); returns a JSON-ready dict with one row per pair."""
    if not ns or not gs or min(ns) < 1 or min(gs) < 1:
        raise ValueError("ns and gs must be non-empty lists of positive integers")
    rng = np.random.default_rng(seed)
    rows = []
    for g in gs:
        for n in ns:
            args = make_instances(rng, int(n), N_FINGERS, int(g))
            m = min(int(n), DAQP_SUBSAMPLE)
            sub = tuple(x[:m] if isinstance(x, np.ndarray) else x for x in args)
            solve_cbf_qp(*args)                                    # warm-up
            reps = 20 if n <= 256 else (7 if n <= 2048 else 5)
            t_exact = _best(solve_cbf_qp, args, reps)
            t_daqp = _best(solve_cbf_qp_reference, sub, 3)
            k, e = solve_cbf_qp(*args)
            k_ref, e_ref = solve_cbf_qp_reference(*sub)
            diff = max(float(np.abs(k[:m] - k_ref).max()), float(np.abs(e[:m] - e_ref).max()))
            us_exact = t_exact / n * 1e6
            us_daqp = t_daqp / m * 1e6
            rows.append({
                "n": int(n),
                "g": int(g),
                "f": N_FINGERS,
                "us_per_instance_exact": round(us_exact, 3),
                "us_per_instance_daqp": round(us_daqp, 3),
                "daqp_instances_timed": m,
                "speedup": round(us_daqp / us_exact, 2),
                "max_abs_diff": diff,
                "eps_positive_fraction": round(float((e > 0).mean()), 3),
            })
    return {
        "benchmark": "cbf_qp",
        "what": "exact vectorised CBF-QP (numpy, float64) vs per-instance DAQP loop, same instances",
        "f": N_FINGERS,
        "c_eps": C_EPS,
        "seed": seed,
        "daqp_subsample": f"DAQP timed and compared on the first min(N, {DAQP_SUBSAMPLE}) instances",
        "timing": "best of repeats, time.perf_counter, whole call incl. validation; speedup = daqp/exact",
        "max_abs_diff": "max over compared instances of |k - k_ref| and |eps - eps_ref|",
        "targets": {"speedup_at_n96": 3.0, "max_abs_diff": 1e-8},
        "rows": rows,
    }
