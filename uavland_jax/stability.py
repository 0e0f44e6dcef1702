"""Stability analysis on the batch axis without eigenvalue routines, eqs. (10)-(14).

The batched path uses characteristic polynomials (Faddeev-LeVerrier) and the Routh-Hurwitz
test: on an H100, `jnp.linalg.eigvals` handled ~2.4e3 6x6 matrices/s against ~6e7/s for a fused
characteristic polynomial (CONVENTIONS.md). Eigenvalue routines are kept for the CPU
(`poles_numpy`), for reports and tests.

Polynomials are coefficient arrays in descending powers, `(..., n + 1)`, as `numpy.poly`.
"""

from __future__ import annotations

import functools
import itertools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax.linalg import matmul
from uavland_jax.models import MODELS, _check
from uavland_jax.plant import Plant

# Up to this many states the characteristic polynomials run as unrolled per-entry code (the lane
# functions, shared with the Pallas kernel); above it as loops over arrays (`charpoly_loops`),
# whose program does not grow with n: the unrolled closed-loop form compiled in 3.5 s at 7 states,
# 13 s at 8 and 43 s at 10 on a 2-core CPU (docs/numerics.md, "More states than the paper's").
LANES_MAX = 6


def faddeev_leverrier(A: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Characteristic polynomial and adjugate polynomial of a batch of square matrices.

    det(sI - A) = sum_k c[k] s^(n-k) and adj(sI - A) = sum_{k=1..n} M[k-1] s^(n-k).

    Args:
      A: (..., n, n), real or complex.

    Returns:
      c: (..., n + 1) with c[..., 0] = 1; M: (..., n, n, n), M[..., k, :, :] the coefficient
      of s^(n-1-k) of the adjugate.
    """
    n = A.shape[-1]
    eye = jnp.broadcast_to(jnp.eye(n, dtype=A.dtype), A.shape)
    coeffs = [jnp.ones(A.shape[:-2], dtype=A.dtype)]
    Ms = []
    M = jnp.zeros_like(A)
    for k in range(1, n + 1):
        M = matmul(A, M) + coeffs[-1][..., None, None] * eye
        Ms.append(M)
        # trace(A M) = sum_ij A_ij M_ji, without forming the product
        coeffs.append(-jnp.sum(A * jnp.swapaxes(M, -1, -2), axis=(-2, -1)) / k)
    return jnp.stack(coeffs, axis=-1), jnp.stack(Ms, axis=-3)


def charpoly(A: jax.Array) -> jax.Array:
    """Characteristic polynomial det(sI - A) of a batch of square matrices, eigenvalue-free.

    Householder reduction to upper Hessenberg form H = Q^T A Q, then La Budde's recursion on the
    leading principal submatrices of H (`hessenberg_charpoly_lanes`). The reduction is backward
    stable (H is the exact Hessenberg form of A + E, ||E|| ~ eps ||A||), and La Budde's recursion
    involves only products of entries of H, no cancelling power sums, so each coefficient is good
    to about eps times the same coefficient of the polynomial of |H|: as `numpy.poly` of the
    eigenvalues (LAPACK's QR iteration has the same backward error), and unlike Faddeev-LeVerrier
    (`faddeev_leverrier`), whose error grows like eps (||A|| / rho)^n through Newton's identities.
    See docs/numerics.md, "Placement checks and stability verdicts".

    For a closed loop A - B K, `closed_loop_charpoly(A, B, K)` is more accurate still: where K is
    large it does not form A - B K, whose rounding alone can hide the placed polynomial.

    Up to `LANES_MAX` states the code is unrolled per entry (shared with the Pallas kernel); above
    it the same algorithm runs as loops over arrays (`charpoly_loops`), which compile in seconds
    at any size.

    Args:
      A: (..., n, n) real, n >= 1 (static). float32 in, float32 out (the result dtype is A's,
        integers become float64): compute in float64 where the answer matters.

    Returns:
      (..., n + 1) coefficients in descending powers, leading 1 (as `numpy.poly(A)`).
    """
    return _charpoly(_square(A, "charpoly", "A"))


@jax.jit
def _charpoly(A: jax.Array) -> jax.Array:
    # jitted: unrolled per-entry code is hundreds of small operations, slow to dispatch one by one
    n = A.shape[-1]
    if n > LANES_MAX:
        return charpoly_loops(A)
    lanes = [[A[..., i, j] for j in range(n)] for i in range(n)]
    return jnp.stack(hessenberg_charpoly_lanes(lanes), axis=-1)


def closed_loop_charpoly(A: jax.Array, B: jax.Array, K: jax.Array) -> jax.Array:
    """det(sI - A + B K) from the open loop and its Markov parameters, or from the formed A - B K.

    det(sI - A + B K) = a(s) det(I_p + K (sI - A)^-1 B) (Sylvester's determinant identity), with
    a = `charpoly(A)` and K (sI - A)^-1 B = sum_j H_j s^-(j+1), H_j = K A^j B (p x p). The
    determinant is expanded as a power series in 1/s to order n and multiplied by a(s); the product
    is exactly the polynomial (its terms of negative degree vanish). For one input this is the
    residual of Ackermann's formula in the controllable canonical coordinates: c = a + T(a) (K C)^T
    with C = [B, A B, ..] and T(a) the lower-triangular Toeplitz matrix of a.

    Why: forming A - B K rounds every entry to eps ||B K||; near a loss of controllability ||K||
    is orders above the placed poles rho, and the coefficients of det(sI - A + B K) of the rounded
    matrix then miss by up to eps ||B K||^k (products of rounded entries of the rank-p B K that
    cancel in exact arithmetic). Here the error of c_k is about eps sum_j |a_(k-1-j)| |K| |A^j B|,
    linear in K (for p = 1): the AR.Drone coupled design at cond(ctrb) ~ 1e10 comes out right to
    1e-9 where the rounded A - B K has lost its c_3 at 5e-6 (docs/numerics.md).

    The Markov form has its own weakness: where the open loop is much faster than the closed loop
    (||A|| >> rho), the open-loop coefficients a_k ~ ||A||^k cancel against the K terms down to
    ~rho^k. Its error bound is about eps C(n,k) ||A||^(k-1) (||A|| + k ||B K||), that of
    `charpoly(A - B K)` about eps C(n,k) ||A - B K||^(k-1) (||A - B K|| + k (||A|| + ||B K||));
    so both are computed and, lane by lane, the Markov form is returned where
    ||A||_F <= ||A - B K||_F and the formed one elsewhere (the smaller bound for every k).

    Args:
      A: (..., n, n), B: (..., n, p), K: (..., p, n), real; batch dims broadcast. The result has
        the dtype of the inputs (float32 in, float32 out).

    Returns:
      (..., n + 1) descending powers, leading 1.
    """
    A = _square(A, "closed_loop_charpoly", "A")
    n = A.shape[-1]
    B, K = jnp.asarray(B), jnp.asarray(K)
    if B.ndim < 2 or B.shape[-2] != n or K.ndim < 2 or K.shape[-1] != n or K.shape[-2] != B.shape[-1]:
        raise ValueError(f"closed_loop_charpoly: expected A (..., {n}, {n}), B (..., {n}, p), K (..., p, {n}); "
                         f"found A {A.shape}, B {B.shape}, K {K.shape}")
    _real("closed_loop_charpoly", B=B, K=K)
    jnp.broadcast_shapes(A.shape[:-2], B.shape[:-2], K.shape[:-2])
    return _closed_loop_charpoly(A, B, K)


@jax.jit
def _closed_loop_charpoly(A: jax.Array, B: jax.Array, K: jax.Array) -> jax.Array:
    batch = jnp.broadcast_shapes(A.shape[:-2], B.shape[:-2], K.shape[:-2])
    dtype = jnp.result_type(A, B, K)
    if not jnp.issubdtype(dtype, jnp.floating):
        dtype = jnp.float64
    if A.shape[-1] > LANES_MAX:
        return closed_loop_charpoly_loops(A.astype(dtype), B.astype(dtype), K.astype(dtype))

    def lanes(X):
        X = jnp.broadcast_to(X.astype(dtype), (*batch, *X.shape[-2:]))
        return [[X[..., i, j] for j in range(X.shape[-1])] for i in range(X.shape[-2])]

    return jnp.stack(closed_loop_charpoly_lanes(lanes(A), lanes(B), lanes(K)), axis=-1)


# ---------------------------------------------------------------- on per-entry arrays ("lanes")
# The matrices below are nested lists of (...,) arrays, one per entry, unrolled over the static
# size: elementwise code that serves the batched XLA path and the lanes of the Pallas placement
# kernel (`placement.kernel`) alike, so the two agree to the last bit of the same operations.

Mat = list[list[jax.Array]]


def hessenberg_lanes(A: Mat) -> Mat:
    """Upper Hessenberg form Q^T A Q by Householder reflections (n - 2 of them), on lanes.

    Each reflector costs one square root and one division per lane; a column that is already
    zero below the subdiagonal is left alone (reflector scale 0). Entries beyond ~1e150 overflow
    the column norm.
    """
    n = len(A)
    H = [list(row) for row in A]
    for k in range(n - 2):
        x = [H[i][k] for i in range(k + 1, n)]
        sigma = jnp.sqrt(sum(xi * xi for xi in x))
        sign = jnp.where(x[0] >= 0, 1.0, -1.0).astype(sigma.dtype)
        v = [x[0] + sign * sigma] + x[1:]
        vtv = 2.0 * sigma * (sigma + jnp.abs(x[0]))  # = ||v||^2
        beta = jnp.where(vtv > 0, 2.0 / jnp.where(vtv > 0, vtv, 1.0), 0.0)
        rows = range(k + 1, n)
        # left: H <- (I - beta v v^T) H on rows k+1.., columns k+1.. (column k is set below)
        for j in range(k + 1, n):
            w = beta * sum(vi * H[i][j] for vi, i in zip(v, rows, strict=True))
            for vi, i in zip(v, rows, strict=True):
                H[i][j] = H[i][j] - vi * w
        # column k: the reflector maps x to -sign sigma e_1 exactly (no rounding left below it)
        zero = jnp.zeros_like(sigma)
        H[k + 1][k] = jnp.where(vtv > 0, -sign * sigma, x[0])
        for i in range(k + 2, n):
            H[i][k] = jnp.where(vtv > 0, zero, H[i][k])
        # right: H <- H (I - beta v v^T) on every row, columns k+1..
        for i in range(n):
            u = beta * sum(H[i][j] * vj for vj, j in zip(v, rows, strict=True))
            for vj, j in zip(v, rows, strict=True):
                H[i][j] = H[i][j] - u * vj
    return H


def labudde_lanes(H: Mat) -> list[jax.Array]:
    """Characteristic polynomial of an upper Hessenberg matrix by La Budde's recursion, on lanes.

    p_0 = 1, p_(i+1)(s) = (s - h_ii) p_i(s) - sum_(m=1..i) h_(i-m,i) (h_(i,i-1) .. h_(i-m+1,i-m)) p_(i-m)(s)
    (0-based), p_i the characteristic polynomial of the leading i x i block; O(n^3) products.
    Reference: Rehman & Ipsen, "La Budde's method for computing characteristic polynomials" (2011).
    """
    n = len(H)
    one = jnp.ones_like(H[0][0])
    p = [[one]]  # descending coefficients of p_0, p_1, ...
    for i in range(n):
        prev = p[-1]
        nxt = prev + [jnp.zeros_like(one)]
        for k in range(1, i + 2):
            nxt[k] = nxt[k] - H[i][i] * prev[k - 1]
        prod = one
        for m in range(1, i + 1):
            prod = prod * H[i - m + 1][i - m]
            coef = H[i - m][i] * prod
            q = p[i - m]  # degree i - m, aligned to the low end of nxt (degree i + 1)
            off = (i + 1) - (i - m)
            for k, qk in enumerate(q):
                nxt[off + k] = nxt[off + k] - coef * qk
        p.append(nxt)
    return p[-1]


def hessenberg_charpoly_lanes(A: Mat) -> list[jax.Array]:
    """`charpoly` on lanes: Householder Hessenberg reduction, then La Budde."""
    return labudde_lanes(hessenberg_lanes(A))


def markov_lanes(A: Mat, B: Mat, K: Mat, cols: list[list[jax.Array]] | None = None) -> list[Mat]:
    """H_j = K A^j B (p x p) for j = 0 .. n-1, on lanes; `cols` the columns of [B, A B, ..] if known."""
    n, p = len(A), len(B[0])
    if cols is None:
        cols = [[B[i][u] for i in range(n)] for u in range(p)]
        for _ in range(n - 1):
            cols += [[sum(A[i][k] * col[k] for k in range(n)) for i in range(n)] for col in cols[-p:]]
    return [[[sum(K[r][k] * cols[j * p + u][k] for k in range(n)) for u in range(p)] for r in range(p)]
            for j in range(n)]


def _signed_permutations(p: int) -> list[tuple[float, tuple[int, ...]]]:
    """(sign, permutation) of range(p), for a Leibniz expansion of a p x p determinant."""
    return [((-1.0) ** sum(perm[i] > perm[j] for i in range(p) for j in range(i + 1, p)), perm)
            for perm in itertools.permutations(range(p))]


def _series_det(E: list[list[list[jax.Array]]], order: int) -> list[jax.Array]:
    """det of a p x p matrix of power series (coefficient lists), truncated to `order` + 1 terms
    (Leibniz expansion: p! products; p <= 3 here)."""
    p = len(E)

    def mul(x, y):
        return [sum(x[i] * y[k - i] for i in range(k + 1) if i < len(x) and k - i < len(y))
                for k in range(order + 1)]

    total = None
    for sign, perm in _signed_permutations(p):
        term = E[0][perm[0]]
        for r in range(1, p):
            term = mul(term, E[r][perm[r]])
        term = [sign * t for t in term]
        total = term if total is None else [a + b for a, b in zip(total, term, strict=True)]
    return total


def closed_loop_charpoly_lanes(A: Mat, B: Mat, K: Mat, a: list[jax.Array] | None = None,
                               cols: list[list[jax.Array]] | None = None) -> list[jax.Array]:
    """`closed_loop_charpoly` on lanes; `a` the open-loop polynomial and `cols` the columns of the
    controllability matrix, where the caller has them already."""
    n, p = len(A), len(B[0])
    if a is None:
        a = hessenberg_charpoly_lanes(A)
    Hs = markov_lanes(A, B, K, cols)
    zero = jnp.zeros_like(a[0])
    # I_p + sum_j H_j s^-(j+1) as series in 1/s: entry (r, u) = [delta_ru, H_0[r][u], H_1[r][u], ..]
    E = [[[zero + (1.0 if r == u else 0.0)] + [Hs[j][r][u] for j in range(n)] for u in range(p)]
         for r in range(p)]
    d = _series_det(E, n)
    markov = [sum(a[k - j] * d[j] for j in range(k + 1)) for k in range(n + 1)]
    # The Markov form's error in c_k is about eps C(n,k) ||A||^(k-1) (||A|| + k ||B K||) (the open
    # loop's coefficients, cancelled by the K terms), the formed matrix's about
    # eps C(n,k) ||A - B K||^(k-1) (||A - B K|| + k (||A|| + ||B K||)) (its rounded entries): with
    # ||B K|| common to both, the smaller of ||A|| and ||A - B K|| picks the smaller bound for every k
    Acl = [[A[i][j] - sum(B[i][u] * K[u][j] for u in range(p)) for j in range(n)] for i in range(n)]
    formed = hessenberg_charpoly_lanes(Acl)
    use_markov = _frob2(A) <= _frob2(Acl)
    return [jnp.where(use_markov, x, y) for x, y in zip(markov, formed, strict=True)]


# ---------------------------------------------------------------- looped array form (large n)
# The same algorithms on (..., n, n) arrays in `lax.fori_loop`s: the program does not grow with n,
# where the unrolled lane code's compile time grows steeply with it. Used by `charpoly` and
# `closed_loop_charpoly` above LANES_MAX states; agrees with the lane code to rounding (the sums
# run in another order).


def hessenberg_loops(A: jax.Array) -> jax.Array:
    """`hessenberg_lanes` on a (..., n, n) array, one Householder reflector per loop step."""
    A = _floating(A)
    n = A.shape[-1]
    idx = jnp.arange(n)

    def step(k, H):
        col = jnp.take(H, k, axis=-1)  # (..., n), column k
        x = jnp.where(idx > k, col, 0.0)
        x0 = jnp.take(col, k + 1, axis=-1)
        sigma = jnp.sqrt(jnp.sum(x * x, axis=-1))
        sign = jnp.where(x0 >= 0, 1.0, -1.0).astype(sigma.dtype)
        v = x + jnp.where(idx == k + 1, (sign * sigma)[..., None], 0.0)
        vtv = 2.0 * sigma * (sigma + jnp.abs(x0))  # = ||v||^2
        beta = jnp.where(vtv > 0, 2.0 / jnp.where(vtv > 0, vtv, 1.0), 0.0)
        # left, on columns k+1..: H <- (I - beta v v^T) H
        w = beta[..., None] * jnp.sum(v[..., :, None] * H, axis=-2)
        H = H - jnp.where(idx > k, v[..., :, None] * w[..., None, :], 0.0)
        # column k: the reflector maps x to -sign sigma e_1 exactly
        newcol = jnp.where(idx == k + 1, (-sign * sigma)[..., None], jnp.where(idx > k + 1, 0.0, col))
        H = jnp.where((idx == k) & (vtv > 0)[..., None, None], newcol[..., :, None], H)
        # right, every row: H <- H (I - beta v v^T)
        u = beta[..., None] * jnp.sum(H * v[..., None, :], axis=-1)
        return H - u[..., :, None] * v[..., None, :]

    return jax.lax.fori_loop(0, max(n - 2, 0), step, A)


def labudde_loops(H: jax.Array) -> jax.Array:
    """`labudde_lanes` on a (..., n, n) upper Hessenberg array: (..., n + 1) descending coefficients.

    P[..., r, k] holds the coefficient of s^k of p_r (ascending, zero above degree r); step i
    forms p_(i+1) = (s - h_ii) p_i - sum_(r < i) h_(r,i) (h_(r+1,r) .. h_(i,i-1)) p_r.
    """
    n = H.shape[-1]
    batch = H.shape[:-2]
    idx = jnp.arange(n + 1)
    r_idx = jnp.arange(n)
    sub = jnp.concatenate([jnp.diagonal(H, offset=-1, axis1=-2, axis2=-1),
                           jnp.ones((*batch, 1), H.dtype)], axis=-1)  # h_(t+1,t), t = 0 .. n-1 (last: pad)
    P = jnp.zeros((*batch, n + 1, n + 1), H.dtype).at[..., 0, 0].set(1.0)

    def step(i, P):
        p_i = jnp.take(P, i, axis=-2)  # (..., n + 1)
        h_col = jnp.take(H, i, axis=-1)  # h_(r,i)
        h_ii = jnp.take(h_col, i, axis=-1)
        # prod_(t = r .. i-1) h_(t+1,t) for r < i: suffix products of the subdiagonal below i
        s = jnp.where(r_idx < i, sub, 1.0)
        suffix = jnp.flip(jnp.cumprod(jnp.flip(s, -1), axis=-1), -1)  # prod_(t >= r) s_t
        coef = jnp.where(r_idx < i, h_col * suffix, 0.0)  # (..., n)
        nxt = (jnp.concatenate([jnp.zeros((*batch, 1), H.dtype), p_i[..., :-1]], axis=-1)
               - h_ii[..., None] * p_i - jnp.sum(coef[..., :, None] * P[..., :n, :], axis=-2))
        return jnp.where((idx == i + 1)[:, None], nxt[..., None, :], P)

    P = jax.lax.fori_loop(0, n, step, P)
    return jnp.flip(P[..., n, :], axis=-1)


def charpoly_loops(A: jax.Array) -> jax.Array:
    """`hessenberg_charpoly_lanes` on a (..., n, n) array, looped: (..., n + 1) descending."""
    return labudde_loops(hessenberg_loops(A))


def _series_mul(x: jax.Array, y: jax.Array) -> jax.Array:
    """Product of two power series (..., N) truncated to N terms (a lower-triangular Toeplitz product)."""
    N = x.shape[-1]
    k, i = np.arange(N)[:, None], np.arange(N)[None, :]
    T = jnp.where(jnp.asarray(k >= i), jnp.take(y, jnp.asarray(np.clip(k - i, 0, N - 1)), axis=-1), 0.0)
    return jnp.sum(T * x[..., None, :], axis=-1)


def closed_loop_charpoly_loops(A: jax.Array, B: jax.Array, K: jax.Array) -> jax.Array:
    """`closed_loop_charpoly_lanes` on arrays (batch dims broadcast to one shape), looped."""
    batch = jnp.broadcast_shapes(A.shape[:-2], B.shape[:-2], K.shape[:-2])
    A, B, K = (jnp.broadcast_to(X, (*batch, *X.shape[-2:])) for X in (A, B, K))
    n, p = A.shape[-1], B.shape[-1]
    a = charpoly_loops(A)

    def power(X, _):  # X = A^j B -> (A^(j+1) B, H_j = K A^j B)
        return matmul(A, X), matmul(K, X)

    _, Hs = jax.lax.scan(power, B, None, length=n)  # (n, ..., p, p)
    Hs = jnp.moveaxis(Hs, 0, -1)  # (..., p, p, n)
    eye = jnp.eye(p, dtype=A.dtype)[..., None]
    E = jnp.concatenate([jnp.broadcast_to(eye, (*Hs.shape[:-1], 1)), Hs], axis=-1)  # series in 1/s, n + 1 terms
    d = None
    for sign, perm in _signed_permutations(p):  # Leibniz, as `_series_det`
        term = E[..., 0, perm[0], :]
        for r in range(1, p):
            term = _series_mul(term, E[..., r, perm[r], :])
        d = sign * term if d is None else d + sign * term
    markov = _series_mul(d, a)
    Acl = A - matmul(B, K)
    formed = charpoly_loops(Acl)
    use_markov = jnp.sum(A * A, axis=(-2, -1)) <= jnp.sum(Acl * Acl, axis=(-2, -1))
    return jnp.where(use_markov[..., None], markov, formed)


def _frob2(A: Mat) -> jax.Array:
    """Squared Frobenius norm of a lanes matrix."""
    return sum(x * x for row in A for x in row)


def _square(A, fn: str, name: str) -> jax.Array:
    """A as a real (..., n, n) array with n >= 1, or a ValueError naming what was found."""
    A = jnp.asarray(A)
    if A.ndim < 2 or A.shape[-1] != A.shape[-2] or A.shape[-1] < 1:
        raise ValueError(f"{fn}: expected {name} of shape (..., n, n) with n >= 1, found shape {A.shape}")
    _real(fn, **{name: A})
    return _floating(A)


def _floating(x) -> jax.Array:
    """x as an array, integer and boolean input cast to float64 (floating input keeps its dtype)."""
    x = jnp.asarray(x)
    return x if jnp.issubdtype(x.dtype, jnp.floating) else x.astype(jnp.float64)


def _real(fn: str, **arrays) -> None:
    for name, x in arrays.items():
        if jnp.iscomplexobj(x):
            raise ValueError(f"{fn}: expected real {name}, found dtype {jnp.asarray(x).dtype}")


def poly_from_roots(roots: jax.Array) -> jax.Array:
    """Monic polynomial with the given roots, batched: `numpy.poly` on the last axis.

    Args:
      roots: (..., n), complex or real. Sets closed under conjugation give real coefficients
        (the imaginary part is dropped by `real_poly_from_roots`).

    Returns:
      (..., n + 1) coefficients in descending powers.
    """
    roots = jnp.asarray(roots)
    c = jnp.ones((*roots.shape[:-1], 1), dtype=jnp.result_type(roots, jnp.float64))
    for i in range(roots.shape[-1]):
        r = roots[..., i : i + 1]
        c = jnp.concatenate([c, jnp.zeros_like(c[..., :1])], axis=-1) - jnp.concatenate(
            [jnp.zeros_like(c[..., :1]), c * r], axis=-1
        )
    return c


def real_poly_from_roots(roots: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Real monic polynomial of a root set, and how far the set is from conjugate-closed.

    Returns:
      (coeffs (..., n + 1) real, asym (...,)): asym = max |Im c| / max |c|, zero for a set closed
      under conjugation.
    """
    c = poly_from_roots(roots)
    if not jnp.iscomplexobj(c):
        return c, jnp.zeros(c.shape[:-1], dtype=c.dtype)
    asym = jnp.max(jnp.abs(c.imag), axis=-1) / jnp.max(jnp.abs(c), axis=-1)
    return c.real, asym


def polyval_matrix(coeffs: jax.Array, A: jax.Array) -> jax.Array:
    """p(A) for a batch of polynomials (..., n + 1) and matrices (..., n, n), by Horner."""
    n = A.shape[-1]
    eye = jnp.eye(n, dtype=A.dtype)
    P = coeffs[..., 0, None, None] * jnp.broadcast_to(eye, A.shape)
    for k in range(1, coeffs.shape[-1]):
        P = matmul(A, P) + coeffs[..., k, None, None] * eye
    return P


def taylor_shift(coeffs: jax.Array, a: jax.Array) -> jax.Array:
    """Coefficients of q(s) = p(s - a): the roots of q are the roots of p plus a.

    Args:
      coeffs: (..., n + 1) descending powers. a: (...,) shift.
    """
    return jnp.stack(_taylor_shift_columns(list(jnp.moveaxis(coeffs, -1, 0)), a), axis=-1)


def _taylor_shift_columns(c: list[jax.Array], a: jax.Array) -> list[jax.Array]:
    """`taylor_shift` on the coefficients as a list of (...,) columns (elementwise only)."""
    # repeated synthetic division by (s + a) (Horner's scheme for the Taylor shift)
    c = list(c)
    n = len(c) - 1
    a = -jnp.asarray(a)
    for i in range(n):
        for j in range(1, n + 1 - i):
            c[j] = c[j] + a * c[j - 1]
    return c


def routh_column(coeffs: jax.Array) -> jax.Array:
    """First column of the Routh array, normalised so the leading entry is +1.

    Args:
      coeffs: (..., n + 1) real, descending powers.

    Returns:
      (..., n + 1). A zero or non-finite entry marks the singular cases (roots on or
      symmetric about the imaginary axis), which are not strictly stable.
    """
    return jnp.stack(_routh_columns(list(jnp.moveaxis(coeffs, -1, 0))), axis=-1)


def _routh_columns(c: list[jax.Array]) -> list[jax.Array]:
    """`routh_column` on the coefficients as a list of (...,) columns.

    Written on per-coefficient arrays (no slicing or stacking of a trailing axis), so that inside
    the bisection loop of `hurwitz` the whole test is one elementwise expression that XLA fuses.
    """
    n = len(c) - 1
    c = [ck / c[0] for ck in c]
    width = n // 2 + 1
    zero = jnp.zeros_like(c[0])
    c = c + [zero] * (2 * width - len(c))
    prev, cur = c[0::2], c[1::2]  # the first two rows of the array, `width` entries each
    column = [prev[0], cur[0]]
    for _ in range(n - 1):
        nxt = [(cur[0] * p - prev[0] * q) / cur[0] for p, q in zip(prev[1:] + [zero], cur[1:] + [zero], strict=True)]
        prev, cur = cur, nxt
        column.append(cur[0])
    return column[: n + 1]


def _is_hurwitz_monic(c: list[jax.Array]) -> jax.Array:
    """Routh-Hurwitz on finite coefficients with c[0] = 1: True where the first column is positive.

    The bisection's test (`hurwitz_columns`), with a third of the work of `_routh_columns`: no
    normalisation (the Taylor shift keeps c[0] = 1), one division per row (entry k of the next row
    is p_k - (prev_0 / cur_0) q_k, in exact arithmetic (cur_0 p_k - prev_0 q_k) / cur_0), and only
    the structurally non-zero entries of each row. A division costs several FP64 operations on a
    GPU, and the test runs once per bisection step.
    """
    prev, cur = c[0::2], c[1::2]  # rows of length n // 2 + 1 and (n + 1) // 2
    ok = cur[0] > 0
    for _ in range(len(c) - 2):
        r = prev[0] / cur[0]
        nxt = [prev[k] - r * cur[k] if k < len(cur) else prev[k] for k in range(1, len(prev))]
        prev, cur = cur, nxt
        ok = ok & (cur[0] > 0)
    return ok


def _monic_columns(c: list[jax.Array]) -> tuple[jax.Array, jax.Array, list[jax.Array]]:
    """(finite, R, monic columns): whether every coefficient and Fujiwara's root bound R
    (`root_bound`) are finite, R (1 where not), and c / c[0] (ones where not finite)."""
    monic = [ck / c[0] for ck in c]
    R = _fujiwara(monic)
    finite = functools.reduce(jnp.logical_and, [jnp.isfinite(ck) for ck in c]) & jnp.isfinite(R)
    return finite, jnp.where(finite, R, 1.0), [jnp.where(finite, mk, 1.0) for mk in monic]


def _root(x: jax.Array, k: int) -> jax.Array:
    """x^(1/k) for x >= 0 (square roots where k is a power of two: cheaper than exp/log)."""
    if k == 1:
        return x
    if k & (k - 1) == 0:
        return _root(jnp.sqrt(x), k // 2)
    return jnp.where(x > 0, jnp.exp(jnp.log(jnp.where(x > 0, x, 1.0)) / k), 0.0)


def _fujiwara(monic: list[jax.Array]) -> jax.Array:
    """Fujiwara's bound 2 max(|c_1|, |c_2|^(1/2), .., |c_(n-1)|^(1/(n-1)), |c_n / 2|^(1/n)) on the
    root moduli of a monic polynomial; at most 2 n max|s_i| (as |c_k| <= C(n, k) max|s_i|^k), so
    unlike Cauchy's 1 + max|c_k| it scales with the roots."""
    n = len(monic) - 1
    terms = [_root(jnp.abs(monic[k]), k) for k in range(1, n)] + [_root(0.5 * jnp.abs(monic[n]), n)]
    return 2.0 * functools.reduce(jnp.maximum, terms)


def _stable_columns(c: list[jax.Array]) -> jax.Array:
    finite, _, columns = _monic_columns(c)
    return finite & _is_hurwitz_monic(columns)


def is_hurwitz(coeffs: jax.Array) -> jax.Array:
    """Routh-Hurwitz: True where every root has a strictly negative real part.

    The test of `hurwitz` (one division per Routh row on the monic coefficients), so that the two
    agree; unlike the normalised first column (`routh_column`), whose cross products under- or
    overflow, it holds for roots from ~1e-50 to ~1e70 (checked for degree 3 and 6).

    Args:
      coeffs: (..., n + 1) real, descending powers, n >= 1, leading coefficient non-zero (see
        `hurwitz` for what is raised). Returns (...,) bool.
    """
    coeffs = _coefficients(coeffs, "is_hurwitz")
    return _stable_columns(list(jnp.moveaxis(coeffs, -1, 0)))


class Hurwitz(NamedTuple):
    """Result of `hurwitz`.

    Attributes:
      stable: (...,) bool, all roots strictly in the left half-plane (Routh-Hurwitz).
      alpha: (...,) [1/s] decay rate -max Re(root), positive exactly where `stable` (the bisection
        starts from a bracket on the verdict's side of 0), NaN where a coefficient is not finite
        or the leading one is 0; relative accuracy in `hurwitz`. Same float dtype as the
        coefficients (float32 in, float32 out).
    """

    stable: jax.Array
    alpha: jax.Array


def root_bound(coeffs: jax.Array) -> jax.Array:
    """Fujiwara's bound on the root moduli (see `_fujiwara`), batched over (..., n + 1)."""
    coeffs = _coefficients(coeffs, "root_bound")
    c = list(jnp.moveaxis(coeffs, -1, 0))
    return _fujiwara([ck / c[0] for ck in c])


# Bisection schedule of `hurwitz`: the bracket's far end is GEOMETRIC_SPAN binary orders below
# its near end; the first GEOMETRIC steps bisect geometrically (mid = sqrt(lo hi)), which brings
# the ratio of the ends from 2^100 to 2^(100 / 128) < 1.72; the remaining steps bisect
# arithmetically, halving the relative width each time.
GEOMETRIC_SPAN = 100
GEOMETRIC = 7
ITERATIONS = 52  # 7 geometric + 45 arithmetic: bracket relative width < 0.72 * 2^-45 = 2e-14
# Stated relative accuracy of alpha for simple roots with moduli in 1e-4..1e4 (tested against
# 50-digit roots of the same coefficients): the bracket's 2e-14 plus the Routh test's own rounding
# near the boundary (measured up to ~1e-11 for roots 1e8 apart).
ALPHA_RTOL = 1e-9


def hurwitz(coeffs: jax.Array, iterations: int = ITERATIONS) -> Hurwitz:
    """Routh-Hurwitz stability test with a numeric margin, batched, no root finding.

    The margin is the decay rate alpha = -max Re(s_i): the largest shift a for which p(s - a) is
    still Hurwitz, found by bisection on the Routh test of the shifted polynomial. The bracket
    is [m 2^-100, m] where p is stable, with m = c_1 / (n c_0) = -mean(Re s_i) >= alpha, and
    [-2 R, min(m, -R 2^-100)] where it is not, R Fujiwara's root bound (within 2 n of the
    largest root modulus). Its first `GEOMETRIC` steps are geometric, the others arithmetic, so
    that alpha comes out to a relative accuracy (`ALPHA_RTOL`, tested for simple roots of moduli
    1e-4..1e4), not only to R times 2^-iterations as a plain bisection of [-R, 0] (which gave
    -2.2e8 for a true -100 beside roots at -1e3..-7e3). |alpha| below ~1e-30 R reads as that.
    For repeated roots the Routh test near the boundary is ill-conditioned and alpha is good to
    ~eps^(1/k) relative, k the multiplicity (tests state the tolerance).

    Args:
      coeffs: (..., n + 1) real, descending powers, n >= 1. A leading coefficient of exactly 0
        (a polynomial of lower degree written with a leading zero) is rejected with a ValueError
        where the values are concrete (strip it, e.g. `numpy.trim_zeros(c, "f")`, to lower the
        degree); under tracing it gives stable False and alpha NaN. float32 coefficients give a
        float32 alpha (integers float64).
      iterations: bisection steps (static), at least `GEOMETRIC`.

    Returns:
      Hurwitz(stable, alpha).
    """
    coeffs = _coefficients(coeffs, "hurwitz")
    if iterations < GEOMETRIC:
        raise ValueError(f"hurwitz: expected iterations >= {GEOMETRIC}, found {iterations}")
    return _hurwitz(coeffs, iterations)


@functools.partial(jax.jit, static_argnums=1)
def _hurwitz(coeffs: jax.Array, iterations: int) -> Hurwitz:
    stable, alpha = hurwitz_columns(list(jnp.moveaxis(coeffs, -1, 0)), iterations)
    return Hurwitz(stable=stable, alpha=alpha)


def _coefficients(coeffs, fn: str) -> jax.Array:
    """coeffs as a real floating (..., n + 1) array, n >= 1, leading entry non-zero where concrete."""
    coeffs = jnp.asarray(coeffs)
    if coeffs.ndim < 1 or coeffs.shape[-1] < 2:
        raise ValueError(f"{fn}: expected coefficients of shape (..., n + 1) with n >= 1 (descending powers), "
                         f"found shape {coeffs.shape}")
    _real(fn, coeffs=coeffs)
    coeffs = _floating(coeffs)
    if not isinstance(coeffs, jax.core.Tracer):
        lead = np.asarray(coeffs[..., 0])
        if np.any(lead == 0):
            where = np.argwhere(np.atleast_1d(lead == 0))[0].tolist()
            raise ValueError(f"{fn}: expected a non-zero leading coefficient coeffs[..., 0], found 0"
                             + (f" at batch index {tuple(where)}" if lead.ndim else "")
                             + "; strip leading zeros to lower the degree (numpy.trim_zeros(c, 'f'))")
    return coeffs


def hurwitz_columns(c: list[jax.Array], iterations: int = ITERATIONS) -> tuple[jax.Array, jax.Array]:
    """`hurwitz` on the coefficients as a list of (...,) columns: (stable, alpha).

    Elementwise only, so it serves the batched arrays here and the per-lane vectors of the Pallas
    placement kernel (`placement.kernel`) alike.
    """
    n = len(c) - 1
    # monic, per-coefficient arrays: the loop body stays elementwise
    finite, R, columns = _monic_columns(c)
    stable = finite & _is_hurwitz_monic(columns)
    mean = columns[1] / n  # alpha <= -mean(Re s_i) = c_1 / (n c_0)
    tiny = 2.0 ** -GEOMETRIC_SPAN
    # invariant: p(s - lo) Hurwitz, p(s - hi) not; lo and hi of one sign (geometric steps)
    lo = jnp.where(stable, tiny * mean, -2.0 * R)
    hi = jnp.where(stable, mean, jnp.minimum(mean, -tiny * R))
    sign = jnp.where(stable, 1.0, -1.0).astype(lo.dtype)

    def bisect(mid_of):
        def step(_, bounds):
            lo, hi = bounds
            mid = mid_of(lo, hi)
            ok = _is_hurwitz_monic(_taylor_shift_columns(columns, mid))
            return jnp.where(ok, mid, lo), jnp.where(ok, hi, mid)
        return step

    bounds = jax.lax.fori_loop(0, GEOMETRIC, bisect(lambda lo, hi: sign * jnp.sqrt(lo * hi)), (lo, hi))
    lo, hi = jax.lax.fori_loop(0, iterations - GEOMETRIC, bisect(lambda lo, hi: 0.5 * (lo + hi)), bounds)
    return stable, jnp.where(finite, 0.5 * (lo + hi), jnp.nan)


class AttitudeCriterion(NamedTuple):
    """Criterion (12) per axis: True where the hinged hover state is stable.

    Attributes:
      x: k_phi > m g l and k_wx > 0.   y: k_theta > m g l and k_wy > 0.
      z: k_psi > 0 and k_wz > 0.       All (...,) bool.
    """

    x: jax.Array
    y: jax.Array
    z: jax.Array


def attitude_criterion(plant: Plant) -> AttitudeCriterion:
    """Criterion (12) on the attitude gains, per axis (from the coefficients of (10)-(11))."""
    mgl = plant.mgl
    return AttitudeCriterion(
        x=(plant.k_phi > mgl) & (plant.k_wx > 0),
        y=(plant.k_theta > mgl) & (plant.k_wy > 0),
        z=(plant.k_psi > 0) & (plant.k_wz > 0),
    )


class Mode(NamedTuple):
    """Eigenfrequency and damping of one attitude axis, eqs. (13)-(14).

    Attributes:
      w0: (...,) [rad/s] undamped eigenfrequency sqrt(k_eff / J).
      zeta: (...,) [-] damping ratio k_w / (2 sqrt(J k_eff)).
      stable: (...,) bool, criterion (12) for this axis.

    Where the stiffness k_eff = k - m g l is <= 0 (criterion (12) fails: no oscillation, a real
    root at s >= 0), the result is defined as w0 = 0 and zeta = +inf, with stable False. Where a
    gain, mass, length or inertia is NaN, w0 and zeta are NaN and stable False. Float dtype of
    the plant's fields (float64 from `Plant`'s constructors).
    """

    w0: jax.Array
    zeta: jax.Array
    stable: jax.Array


class Modes(NamedTuple):
    """`Mode` of the x (phi), y (theta) and z (psi) attitude axes."""

    x: Mode
    y: Mode
    z: Mode


def _mode(k_eff: jax.Array, k_w: jax.Array, J: jax.Array) -> Mode:
    positive = k_eff > 0
    safe = jnp.where(positive, k_eff, 1.0)
    w0 = jnp.where(positive, jnp.sqrt(safe / J), 0.0)
    zeta = jnp.where(positive, k_w / (2.0 * jnp.sqrt(J * safe)), jnp.inf)
    # a NaN anywhere is unknown, not "no oscillation" (k_eff > 0 is False for NaN)
    unknown = jnp.isnan(k_eff) | jnp.isnan(k_w) | jnp.isnan(J)
    return Mode(w0=jnp.where(unknown, jnp.nan, w0), zeta=jnp.where(unknown, jnp.nan, zeta),
                stable=positive & (k_w > 0) & ~unknown)


def eigfreq_damping(plant: Plant, model: str = "paper") -> Modes:
    """w0 and zeta of the attitude modes per axis, eqs. (13)-(14) (and (11) for z).

    Args:
      plant: the UAV (fields scalar or batched).
      model: "paper" uses J about the CM as (8) does; "exact" the pivot inertia J + m l^2 of the
        hinged body (docs/models.md, "Paper model vs hinged dynamics"). The stiffness k - m g l is the same in both.

    Returns:
      Modes(x, y, z), each a Mode(w0, zeta, stable); see `Mode` for k <= m g l.
    """
    _check("model", model, MODELS)
    extra = plant.m * plant.l**2 if model == "exact" else 0.0
    mgl = plant.mgl
    return Modes(
        x=_mode(plant.k_phi - mgl, plant.k_wx, plant.J_xx + extra),
        y=_mode(plant.k_theta - mgl, plant.k_wy, plant.J_yy + extra),
        z=_mode(plant.k_psi, plant.k_wz, plant.J_zz),
    )


def poles_numpy(A: np.ndarray) -> np.ndarray:
    """Eigenvalues of a (batch of) matrices on the CPU, sorted by real then imaginary part.

    For reports and tests only; the batched sweep path uses `charpoly` and `hurwitz`.
    """
    lam = np.linalg.eigvals(np.asarray(A))
    order = np.lexsort((lam.imag, lam.real), axis=-1)
    return np.take_along_axis(lam, order, axis=-1)


__all__ = [
    "AttitudeCriterion",
    "Hurwitz",
    "Mode",
    "Modes",
    "attitude_criterion",
    "charpoly",
    "eigfreq_damping",
    "faddeev_leverrier",
    "hurwitz",
    "is_hurwitz",
    "poles_numpy",
    "poly_from_roots",
    "polyval_matrix",
    "real_poly_from_roots",
    "root_bound",
    "routh_column",
    "taylor_shift",
]
