"""Peer: the coupled and decoupling gain designs with their diagnostics in numba, float64, one
design per iteration of a `prange` over every host core.

The same algorithms as `uavland_jax.controllers.design` (paper model): Ackermann's formula
(`placement.acker`: C^T q = e_n, K = q^T phi(A) by Horner) for coupled x, y, z and decoupling z,
psi; the closed form (38) for decoupling x, y; and the diagnosis of every axis
(`placement.diagnose`): the requested polynomial and its asymmetry, the achieved polynomial by
Faddeev-LeVerrier, the root-scaled pole error, the controllability measure (column- then row-normalised
controllability matrix; through the R of modified Gram-Schmidt for two inputs), the Routh-Hurwitz
verdict and the decay rate alpha by 60 bisection steps on the Taylor-shifted polynomial, and the
`Reason` of the first failing check. Small systems are solved by Gaussian elimination with
partial pivoting (the package uses Gauss-Jordan), so results agree to rounding, not bit for bit.

The linear models A, B are built by the package (`models.coupled_model`, `decoupling_model`)
before timing: they are a few assignments per design (0.6% of the XLA design's time in its profile).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

POLE_TOL, CTRB_TOL, CONJ_TOL = 1e-6, 1e-12, 1e-9  # placement.diagnostics
ITERATIONS = 60  # stability.hurwitz
NMAX = 8


@njit(cache=True, nogil=True, error_model="numpy")
def _mm(A, B):
    """A @ B for small C-contiguous matrices (loops: one instantiation, quick to compile)."""
    n, k = A.shape
    m = B.shape[1]
    C = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for r in range(k):
                acc += A[i, r] * B[r, j]
            C[i, j] = acc
    return C


@njit(cache=True, nogil=True, error_model="numpy")
def _solve(A, B):
    """A^-1 B by Gaussian elimination with partial pivoting."""
    n = A.shape[0]
    LU = A.copy()
    X = B.copy()
    m = X.shape[1]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(LU[r, c]) > abs(LU[p, c]):
                p = r
        if p != c:
            for j in range(n):
                LU[c, j], LU[p, j] = LU[p, j], LU[c, j]
            for j in range(m):
                X[c, j], X[p, j] = X[p, j], X[c, j]
        for r in range(c + 1, n):
            f = LU[r, c] / LU[c, c]
            for j in range(c + 1, n):
                LU[r, j] -= f * LU[c, j]
            for j in range(m):
                X[r, j] -= f * X[c, j]
    for c in range(n - 1, -1, -1):
        for j in range(m):
            acc = X[c, j]
            for r in range(c + 1, n):
                acc -= LU[c, r] * X[r, j]
            X[c, j] = acc / LU[c, c]
    return X


@njit(cache=True, nogil=True, error_model="numpy")
def real_poly(roots):
    """(real monic coefficients (n + 1), asym): `stability.real_poly_from_roots`."""
    n = roots.shape[0]
    c = np.zeros(n + 1, np.complex128)
    c[0] = 1.0
    for i in range(n):
        r = roots[i]
        for j in range(i + 1, 0, -1):
            c[j] = c[j] - c[j - 1] * r
    im = 0.0
    mag = 0.0
    for j in range(n + 1):
        im = max(im, abs(c[j].imag))
        mag = max(mag, abs(c[j]))
    return c.real.copy(), im / mag


@njit(cache=True, nogil=True, error_model="numpy")
def charpoly(A):
    """det(sI - A) by Faddeev-LeVerrier (`stability.faddeev_leverrier`)."""
    n = A.shape[0]
    c = np.zeros(n + 1)
    c[0] = 1.0
    M = np.zeros((n, n))
    for k in range(1, n + 1):
        M = _mm(A, M)
        for i in range(n):
            M[i, i] += c[k - 1]
        tr = 0.0
        for i in range(n):
            for j in range(n):
                tr += A[i, j] * M[j, i]
        c[k] = -tr / k
    return c


@njit(cache=True, nogil=True, error_model="numpy")
def _is_hurwitz_monic(c, n, prev, cur, nxt):
    """Routh test with one division per row (`stability._is_hurwitz_monic`); prev, cur, nxt are
    scratch of NMAX entries (no allocation inside the bisection)."""
    lp = (n + 2) // 2  # len(c[0::2]) for len(c) = n + 1
    lc = (n + 1) // 2
    for k in range(lp):
        prev[k] = c[2 * k]
    for k in range(lc):
        cur[k] = c[2 * k + 1]
    ok = cur[0] > 0
    for _ in range(n - 1):
        r = prev[0] / cur[0]
        ln = lp - 1
        for k in range(1, lp):
            nxt[k - 1] = prev[k] - r * cur[k] if k < lc else prev[k]
        for k in range(lc):
            prev[k] = cur[k]
        lp = lc
        for k in range(ln):
            cur[k] = nxt[k]
        lc = ln
        ok = ok and (cur[0] > 0)
    return ok


@njit(cache=True, nogil=True, error_model="numpy")
def hurwitz(c):
    """(stable, alpha) by `stability.hurwitz_columns` (60 bisection steps)."""
    n = c.shape[0] - 1
    monic = c / c[0]
    R = 0.0
    for k in range(1, n + 1):
        R = max(R, abs(monic[k]))
    R = 1.0 + R
    finite = np.isfinite(R)
    for k in range(n + 1):
        finite = finite and np.isfinite(c[k])
    if not finite:
        return False, np.nan
    prev, cur, nxt = np.empty(NMAX), np.empty(NMAX), np.empty(NMAX)
    stable = _is_hurwitz_monic(monic, n, prev, cur, nxt)
    mean = monic[1] / n
    lo = 0.0 if stable else -R
    hi = mean if stable else min(0.0, mean)
    shifted = np.empty(n + 1)
    for _ in range(ITERATIONS):
        mid = 0.5 * (lo + hi)
        shifted[:] = monic
        a = -mid
        for i in range(n):
            for j in range(1, n + 1 - i):
                shifted[j] = shifted[j] + a * shifted[j - 1]
        if _is_hurwitz_monic(shifted, n, prev, cur, nxt):
            lo = mid
        else:
            hi = mid
    return stable, 0.5 * (lo + hi)


@njit(cache=True, nogil=True, error_model="numpy")
def ctrb_matrix(A, B):
    n, p = B.shape
    C = np.empty((n, n * p))
    blk = B.copy()
    for k in range(n):
        C[:, k * p:(k + 1) * p] = blk
        blk = _mm(A, blk)
    return C


@njit(cache=True, nogil=True, error_model="numpy")
def ctrb_measure(A, B):
    """`placement.diagnostics.ctrb_measure`."""
    C = ctrb_matrix(A, B).copy()
    n, w = C.shape
    for j in range(w):  # each column to unit norm first, then each row
        s = 0.0
        for i in range(n):
            s += C[i, j] ** 2
        c = np.sqrt(s)
        for i in range(n):
            C[i, j] = C[i, j] / (c if c > 0 else 1.0)
    Cn = np.empty((n, w))
    rows_ok = True
    for i in range(n):
        s = 0.0
        for j in range(w):
            s += C[i, j] ** 2
        r = np.sqrt(s)
        rows_ok = rows_ok and r > 0
        for j in range(w):
            Cn[i, j] = C[i, j] / (r if r > 0 else 1.0)
    if w == n:
        T = Cn
    else:  # C^T = Q R by modified Gram-Schmidt on the rows of Cn
        T = np.zeros((n, n))
        Q = np.zeros((n, w))
        for i in range(n):
            v = Cn[i].copy()
            for j in range(i):
                rji = 0.0
                for k in range(w):
                    rji += Q[j, k] * v[k]
                T[j, i] = rji
                for k in range(w):
                    v[k] -= rji * Q[j, k]
            rii = np.sqrt(np.sum(v * v))
            T[i, i] = rii
            for k in range(w):
                Q[i, k] = v[k] / rii
    inv = _solve(T, np.eye(n))
    measure = 1.0 / (np.sqrt(n) * np.sqrt(np.sum(inv * inv)))
    return measure if (np.isfinite(measure) and rows_ok) else 0.0


@njit(cache=True, nogil=True, error_model="numpy")
def diagnose(A, B, K, poles):
    """(achieved (n + 1), pole_error, ctrb, alpha, stable, reason): `placement.diagnose`."""
    n = A.shape[0]
    req, asym = real_poly(poles)
    Acl = A - _mm(B, K)
    ach = charpoly(Acl)
    rho = 0.0
    for i in range(n):
        rho = max(rho, abs(poles[i]))
    rho = rho if rho > 0 else 1.0
    num = 0.0
    den = 0.0
    for k in range(n + 1):
        s = rho ** (-k)
        num = max(num, abs(ach[k] - req[k]) * s)
        den = max(den, abs(req[k]) * s)
    err = num / den
    ctrb = ctrb_measure(A, B)
    stable, alpha = hurwitz(ach)
    finite = np.all(np.isfinite(K)) and np.all(np.isfinite(ach))
    if not finite:
        reason = 1
    elif asym > CONJ_TOL:
        reason = 2
    elif ctrb < CTRB_TOL:
        reason = 3
    elif not (err < POLE_TOL):
        reason = 4
    elif not stable:
        reason = 5
    else:
        reason = 0
    return ach, err, ctrb, alpha, stable, reason


@njit(cache=True, nogil=True, error_model="numpy")
def acker(A, B, poles):
    """K (1, n) = e_n^T C^-1 phi(A) (`placement.acker`)."""
    n = A.shape[0]
    c, _ = real_poly(poles)
    C = ctrb_matrix(A, B)
    e = np.zeros((n, 1))
    e[n - 1, 0] = 1.0
    q = _solve(np.ascontiguousarray(C.T), e)
    P = c[0] * np.eye(n)
    for k in range(1, n + 1):
        P = _mm(A, P)
        for i in range(n):
            P[i, i] += c[k]
    return _mm(np.ascontiguousarray(q.T), P)


@njit(cache=True, nogil=True, error_model="numpy")
def decoupling_K(lam, m, l, g, J, k_w, k, s):
    """K (2, 6) by eq. (38) (`placement.decoupling.decoupling_K`); s = +1 for x, -1 for y."""
    l1, l2, l3, l4, l5, l6 = lam[0], lam[1], lam[2], lam[3], lam[4], lam[5]
    a = (l3 + l4 + l5).real
    b = (l3 * l4 + l3 * l5 + l4 * l5).real
    c = (l3 * l4 * l5).real
    d = (l1 + l2 + l6).real
    e = (l1 * l2 + l1 * l6 + l2 * l6).real
    f = (l1 * l2 * l6).real
    ml, mgl = m * l, m * g * l
    K = np.zeros((2, 6))
    K[0, 0], K[0, 1], K[0, 3], K[0, 4] = -a, b, s * g, c
    K[1, 0], K[1, 1], K[1, 2] = -s * ml * a, s * ml * b, -k_w - J * d
    K[1, 3], K[1, 4], K[1, 5] = -k + 2.0 * mgl + J * e, s * ml * c, J * f
    return K


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def acker_batch(A, B, poles, K, ach, err, ctrb, alpha, reason):
    """Ackermann + diagnosis of every design b: A (N, n, n), B (N, n, 1), poles (N, n) complex."""
    for b in prange(A.shape[0]):
        Kb = acker(A[b], B[b], poles[b])
        K[b] = Kb
        ach[b], err[b], ctrb[b], alpha[b], _, reason[b] = diagnose(A[b], B[b], Kb, poles[b])


@njit(cache=True, nogil=True, parallel=True, error_model="numpy")
def decoupling_batch(A, B, poles, P, s, K, ach, err, ctrb, alpha, reason):
    """(38) + diagnosis: P (N, 6) = m, l, g, J, k_w, k of the axis."""
    for b in prange(A.shape[0]):
        Kb = decoupling_K(poles[b], P[b, 0], P[b, 1], P[b, 2], P[b, 3], P[b, 4], P[b, 5], s)
        K[b] = Kb
        ach[b], err[b], ctrb[b], alpha[b], _, reason[b] = diagnose(A[b], B[b], Kb, poles[b])


def _outputs(N: int, n: int, p: int) -> dict[str, np.ndarray]:
    return dict(K=np.empty((N, p, n)), ach=np.empty((N, n + 1)), err=np.empty(N), ctrb=np.empty(N),
                alpha=np.empty(N), reason=np.empty(N, np.int64))


def models(plant, controller: str) -> dict:
    """axis -> (A, B, poles (N, n) complex, plant columns or None) as numpy arrays, from the package."""
    from uavland_jax.controllers import PAPER_POLES
    from uavland_jax.models import coupled_model, decoupling_model

    N = plant.batch_shape[0]
    out = {}
    build = coupled_model if controller == "coupled" else decoupling_model
    for ax, poles in PAPER_POLES[controller].items():
        A, B = (np.ascontiguousarray(np.asarray(x, np.float64)) for x in build(plant, ax))
        lam = np.ascontiguousarray(np.broadcast_to(np.asarray(poles, np.complex128), (N, len(poles))))
        cols = None
        if controller == "decoupling" and ax in ("x", "y"):
            J, k_w, k = (plant.J_yy, plant.k_wy, plant.k_theta) if ax == "x" else (plant.J_xx, plant.k_wx, plant.k_phi)
            cols = np.stack([np.broadcast_to(np.asarray(v, np.float64), (N,))
                             for v in (plant.m, plant.l, plant.g, J, k_w, k)], -1)
        out[ax] = (A, B, lam, cols)
    return out


def design(problems: dict) -> dict[str, dict[str, np.ndarray]]:
    """Every axis of `models(...)`: axis -> K, ach, err, ctrb, alpha, reason."""
    res = {}
    for ax, (A, B, lam, cols) in problems.items():
        N, n, p = B.shape
        o = _outputs(N, n, p)
        if cols is None:
            acker_batch(A, B, lam, o["K"], o["ach"], o["err"], o["ctrb"], o["alpha"], o["reason"])
        else:
            decoupling_batch(A, B, lam, np.ascontiguousarray(cols), 1.0 if ax == "x" else -1.0,
                             o["K"], o["ach"], o["err"], o["ctrb"], o["alpha"], o["reason"])
        res[ax] = o
    return res


def compare(ours, peer: dict) -> dict[str, float]:
    """Agreement of a JAX `Design` with `design(...)`: K relative (designs ok in both, scaled by
    the design's largest |K|), share of (design, axis) pairs whose reason differs, alpha and ctrb
    relative (designs ok in both)."""
    worst_K = worst_a = worst_c = 0.0
    flips = total = 0
    for ax, pl in ours.placements.items():
        o = peer[ax]
        ok = (np.asarray(pl.reason) == 0) & (o["reason"] == 0)
        Ko = np.asarray(pl.K).reshape(ok.size, -1)[ok]
        Kp = o["K"].reshape(ok.size, -1)[ok]
        if Ko.size:
            scale = np.max(np.abs(Ko), axis=1, keepdims=True)
            worst_K = max(worst_K, float(np.max(np.abs(Ko - Kp) / scale)))
            a = np.asarray(pl.alpha)[ok]
            worst_a = max(worst_a, float(np.max(np.abs(a - o["alpha"][ok]) / np.maximum(np.abs(a), 1e-300))))
            c = np.asarray(pl.ctrb)[ok]
            worst_c = max(worst_c, float(np.max(np.abs(c - o["ctrb"][ok]) / c)))
        flips += int(np.sum(np.asarray(pl.reason) != o["reason"]))
        total += ok.size
    return dict(K_rel=worst_K, reason_flips=flips / max(total, 1), alpha_rel=worst_a, ctrb_rel=worst_c)
