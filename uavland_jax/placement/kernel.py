"""Ackermann's formula and the placement diagnostics as one fused Pallas kernel per design block.

One kernel per signature (n states, p inputs, K given or not): `placement_pallas_many` puts the
problems of one signature on the lanes of one kernel, so a design compiles one kernel per distinct
axis shape, not one per axis (`controllers.design`: model-free 1, coupled 2, decoupling 2; with the
exact model decoupling x, y stay on XLA and z, psi share 1). A signature in `SPLIT` (decoupling
x, y) runs as two kernels: its controllability measure, then the placement, which reads it
(fewer live values per kernel; on an H100 7% slower than one kernel but compiled in 49 s against
85 s, docs/performance.md).

Why: the XLA path (`acker`, `diagnose`) is written on `(..., n, n)` arrays; on a GPU XLA runs it
as tens of kernels (each small product, elimination step and reduction its own), each reading and
writing the whole batch of matrices, so the coupled design reached ~1.9e7 designs/s on an H100
(docs/performance.md) where its arithmetic allows orders of magnitude more. Here every design is
a lane of a `(BLOCK,)` vector and every matrix entry its own vector, unrolled over the static
sizes; one kernel reads the model entries and poles and writes the gain and diagnostics, with no
intermediate in memory. (The same unrolled code handed to XLA compiled for minutes on the GPU,
see docs/performance.md; Triton compiles one kernel.)

Same algorithms as `placement.acker` / `placement.diagnose` (Ackermann with Gauss-Jordan and
partial pivoting, the achieved polynomial from the open loop's (Householder-Hessenberg and La
Budde, `stability.charpoly`) and the Markov parameters K A^j B, or of the formed A - B K where
||A - B K|| < ||A|| (`stability.closed_loop_charpoly`, the very same lane functions), the
equilibrated controllability measure, Routh-Hurwitz with a geometric-then-arithmetic bisection of
the decay rate), so the results agree to rounding (tested against the XLA path and
python-control). One difference in the order of operations: K = q^T phi(A) is evaluated by Horner
on the row vector q^T (n vector-matrix products) rather than on the matrix phi(A).

On the CPU the kernel runs in Pallas' interpreter (what the tests check); `backend="xla"` stays the
CPU default (`controllers.design`).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
from jax.experimental import pallas as pl
from jax.experimental.pallas import triton as pltriton

from uavland_jax.placement.diagnostics import Placement, Reason, classify
from uavland_jax.stability import ITERATIONS, LANES_MAX, closed_loop_charpoly_lanes, hurwitz_columns

BLOCK = 128  # designs per kernel instance (one per GPU thread with 4 warps)
BISECTION = ITERATIONS  # as `stability.hurwitz`'s default
# Signatures (n, p, K given) whose controllability measure runs as a kernel of its own
# (`placement_pallas_many`'s `split`): the 6-state one of decoupling x, y. On an H100
# (docs/performance.md) the split ran 3.06e8 lanes/s against 3.28e8 fused, and
# compiled in 49 s against 85 s; the decoupling design with it: 1.49e8 designs/s, 51 s compile.
SPLIT: frozenset[tuple[int, int, bool]] = frozenset({(6, 2, True)})

Vec = jax.Array  # (BLOCK,) one scalar per design
Mat = list[list[Vec]]


# ---------------------------------------------------------------- unrolled algorithms on lanes


def _max(xs: list[Vec]) -> Vec:
    return functools.reduce(jnp.maximum, xs)


def _all(xs: list[Vec]) -> Vec:
    return functools.reduce(jnp.logical_and, xs)


def _matvec(A: Mat, x: list[Vec]) -> list[Vec]:
    return [sum(A[i][k] * x[k] for k in range(len(x))) for i in range(len(A))]


def _matmul(A: Mat, B: Mat) -> Mat:
    inner = len(B)
    return [[sum(A[i][k] * B[k][j] for k in range(inner)) for j in range(len(B[0]))] for i in range(len(A))]


def _solve(M: Mat, R: Mat) -> Mat:
    """Gauss-Jordan with partial pivoting on [M | R], as `linalg.solve` (first maximal pivot); the
    pivot row is scaled by the pivot's reciprocal (one division per pivot)."""
    n = len(M)
    W = [list(M[i]) + list(R[i]) for i in range(n)]
    for j in range(n):
        p = jnp.full_like(W[j][j], j, dtype=jnp.int32)
        best = jnp.abs(W[j][j])
        for r in range(j + 1, n):
            better = jnp.abs(W[r][j]) > best
            p = jnp.where(better, r, p)
            best = jnp.where(better, jnp.abs(W[r][j]), best)
        row_j = W[j]
        row_p = list(row_j)
        for r in range(j + 1, n):
            is_r = p == r
            row_p = [jnp.where(is_r, a, b) for a, b in zip(W[r], row_p, strict=True)]
            W[r] = [jnp.where(is_r, a, b) for a, b in zip(row_j, W[r], strict=True)]
        inv = 1.0 / row_p[j]  # one division per pivot, not per entry
        pivot = [x * inv for x in row_p]
        W = [pivot if r == j else [a - W[r][j] * b for a, b in zip(W[r], pivot, strict=True)] for r in range(n)]
    return [row[n:] for row in W]


def _inv_upper(R: Mat, inv_diag: list[Vec]) -> Mat:
    """Inverse of an upper-triangular R by back substitution (its upper triangle; n^3 / 6 products),
    given the reciprocals of its diagonal. R's Gauss-Jordan solve with partial pivoting (`_solve`,
    as the XLA path) never swaps rows of a triangle with a non-zero diagonal, so this is the same
    inverse, in another order of rounding."""
    n = len(R)
    X: dict[tuple[int, int], Vec] = {}
    for j in range(n):
        X[j, j] = inv_diag[j]
        for i in range(j - 1, -1, -1):
            X[i, j] = -sum(R[i][k] * X[k, j] for k in range(i + 1, j + 1)) * inv_diag[i]
    return [[X[i, j] for j in range(i, n)] for i in range(n)]


def _poly_from_roots(re: list[Vec], im: list[Vec]) -> tuple[list[Vec], Vec]:
    """Real monic coefficients of prod (s - lam_i) and the conjugation asymmetry, as `real_poly_from_roots`."""
    zero = jnp.zeros_like(re[0])
    cr, ci = [zero + 1.0], [zero]
    for lr, li in zip(re, im, strict=True):
        nr, ni = [], []
        for k in range(len(cr) + 1):
            ar, ai = (cr[k], ci[k]) if k < len(cr) else (zero, zero)
            br, bi = (cr[k - 1] * lr - ci[k - 1] * li, cr[k - 1] * li + ci[k - 1] * lr) if k else (zero, zero)
            nr.append(ar - br)
            ni.append(ai - bi)
        cr, ci = nr, ni
    asym = _max([jnp.abs(x) for x in ci]) / _max([jnp.sqrt(a * a + b * b) for a, b in zip(cr, ci, strict=True)])
    return cr, asym


def _ctrb_measure(A: Mat, B: Mat) -> Vec:
    """As `diagnostics.ctrb_measure`: 1 / cond_F of the row-normalised controllability matrix."""
    n, p = len(B), len(B[0])
    cols = [[B[i][j] for i in range(n)] for j in range(p)]
    for _ in range(n - 1):
        cols += [_matvec(A, col) for col in cols[-p:]]
    # columns, then rows to unit norm, as `diagnostics.ctrb_measure`
    col_norms = [jnp.sqrt(sum(x * x for x in col)) for col in cols]
    inv_cols = [1.0 / jnp.where(c > 0, c, 1.0) for c in col_norms]
    C = [[col[i] * ic for col, ic in zip(cols, inv_cols, strict=True)] for i in range(n)]
    rows = [jnp.sqrt(sum(x * x for x in row)) for row in C]
    inv_rows = [1.0 / jnp.where(r > 0, r, 1.0) for r in rows]  # a reciprocal per row, not per entry
    Cn = [[x * ir for x in row] for row, ir in zip(C, inv_rows, strict=True)]
    zero = jnp.zeros_like(rows[0])

    def frob(X):
        return jnp.sqrt(sum(x * x for row in X for x in row))

    if p == 1:
        eye = [[zero + 1.0 if i == j else zero for j in range(n)] for i in range(n)]
        inv_norm = frob(_solve(Cn, eye))
    else:  # modified Gram-Schmidt on the rows: C^T = Q R, as `diagnostics._gram_schmidt_R`
        R = [[zero] * n for _ in range(n)]
        q, inv_diag = [], []
        for i in range(n):
            v = Cn[i]
            for j in range(i):
                R[j][i] = sum(a * b for a, b in zip(q[j], v, strict=True))
                v = [b - R[j][i] * a for a, b in zip(q[j], v, strict=True)]
            R[i][i] = jnp.sqrt(sum(x * x for x in v))
            inv_diag.append(1.0 / R[i][i])
            q.append([x * inv_diag[i] for x in v])
        inv_norm = frob(_inv_upper(R, inv_diag))
    cond = math.sqrt(n) * inv_norm
    measure = 1.0 / cond
    return jnp.where(jnp.isfinite(measure) & _all([r > 0 for r in rows]), measure, 0.0)


def placement_lanes(A: Mat, B: Mat, re: list[Vec], im: list[Vec], K: Mat | None = None,
                    ctrb: Vec | None = None) -> dict[str, object]:
    """Ackermann (if K is None, single input) and the diagnostics, on per-entry lane vectors.

    `ctrb`, if given, is the controllability measure already computed (by a kernel of its own,
    see `placement_pallas_many`'s `split`); otherwise it is computed here.

    Returns a dict of the `Placement` fields: K as a p x n nested list, coefficient lists, and
    (BLOCK,) vectors for the scalars (`ok`, `stable` as bool, `reason` int32).
    """
    n, p = len(A), len(B[0])
    requested, asym = _poly_from_roots(re, im)
    cols = None
    if K is None:
        if p != 1:
            raise ValueError(f"Ackermann's formula needs a single input, found {p}")
        cols = [[B[i][0] for i in range(n)]]
        for _ in range(n - 1):
            cols.append(_matvec(A, cols[-1]))
        zero = jnp.zeros_like(re[0])
        # C^T q = e_n: row k of C^T is the k-th column of C
        q = [x[0] for x in _solve(cols, [[zero] for _ in range(n - 1)] + [[zero + 1.0]])]
        r = [requested[0] * x for x in q]  # Horner on the row vector: r <- r A + c_k q
        for k in range(1, n + 1):
            r = [sum(r[i] * A[i][j] for i in range(n)) + requested[k] * q[j] for j in range(n)]
        K = [r]
    # the open loop's polynomial and the Markov parameters K A^j B, or the formed A - B K where
    # that has the smaller norm, as `diagnostics.diagnose` (`stability.closed_loop_charpoly`)
    achieved = closed_loop_charpoly_lanes(A, B, K, cols=cols)
    rho = _max([jnp.sqrt(a * a + b * b) for a, b in zip(re, im, strict=True)])
    rho = jnp.where(rho > 0, rho, 1.0)
    scale, scales = jnp.ones_like(rho), []
    for _ in range(n + 1):
        scales.append(scale)
        scale = scale / rho
    err = _max([jnp.abs(a - b) * s for a, b, s in zip(achieved, requested, scales, strict=True)]) / _max(
        [jnp.abs(b) * s for b, s in zip(requested, scales, strict=True)])
    if ctrb is None:
        ctrb = _ctrb_measure(A, B)
    stable, alpha = hurwitz_columns(achieved, BISECTION)
    finite_in = _all([jnp.isfinite(x) for row in A + B for x in row] + [jnp.isfinite(x) for x in re + im])
    finite_out = _all([jnp.isfinite(x) for row in K for x in row] + [jnp.isfinite(x) for x in achieved])
    reason = classify(finite_in, asym, ctrb, jnp.zeros_like(finite_in), finite_out, err, stable)
    return dict(K=K, coeffs_requested=requested, coeffs_achieved=achieved, pole_error=err, ctrb=ctrb,
                alpha=alpha, stable=stable, reason=reason)


# ---------------------------------------------------------------- the Pallas wrapper


def n_inputs(n: int, p: int, given_K: bool) -> int:
    """Lane vectors a kernel reads: A (n x n), B (n x p), Re and Im of the poles, K (p x n) if given."""
    return n * n + n * p + 2 * n + (p * n if given_K else 0)


def n_outputs(n: int, given_K: bool) -> tuple[int, int]:
    """(float64, int32) lane vectors a kernel writes: K unless given, both polynomials, pole error,
    ctrb, alpha; stable, reason."""
    return (0 if given_K else n) + 2 * (n + 1) + 3, 2


def lanes_of(n: int, p: int, given_K: bool, vals: list[Vec], ctrb: Vec | None = None) -> dict[str, object]:
    """`placement_lanes` on the flat list of `n_inputs` lane vectors, in `placement_pallas`'s order."""
    it = iter(vals)
    A = [[next(it) for _ in range(n)] for _ in range(n)]
    B = [[next(it) for _ in range(p)] for _ in range(n)]
    re = [next(it) for _ in range(n)]
    im = [next(it) for _ in range(n)]
    K = [[next(it) for _ in range(n)] for _ in range(p)] if given_K else None
    return placement_lanes(A, B, re, im, K, ctrb)


def _ctrb_kernel(n: int, p: int, *refs):
    """The controllability measure alone (the first kernel of a split signature): reads A and B."""
    ins, (out,) = refs[:-1], refs[-1:]
    it = iter([r[...] for r in ins])
    A = [[next(it) for _ in range(n)] for _ in range(n)]
    B = [[next(it) for _ in range(p)] for _ in range(n)]
    out[...] = _ctrb_measure(A, B)


def _kernel(n: int, p: int, given_K: bool, split: bool, *refs):
    n_in = n_inputs(n, p, given_K) + split  # a split kernel also reads the measure
    ins, outs = refs[:n_in], refs[n_in:]
    vals = [r[...] for r in ins]
    res = lanes_of(n, p, given_K, vals[:n_in - split], vals[-1] if split else None)
    flat = [x for row in res["K"] for x in row] if not given_K else []
    flat += res["coeffs_requested"] + res["coeffs_achieved"]
    flat += [res["pole_error"], res["ctrb"], res["alpha"]]
    flat += [res["stable"].astype(jnp.int32), res["reason"]]
    for ref, val in zip(outs, flat, strict=True):
        ref[...] = val


def _lanes(x: jax.Array, batch: tuple[int, ...], trailing: int) -> list[jax.Array]:
    """Entries of (..., *trailing) as flat (prod(batch),) arrays, C order of the trailing axes."""
    x = jnp.broadcast_to(x, (*batch, *x.shape[x.ndim - trailing:]))
    x = x.reshape(math.prod(batch), -1)
    return [x[:, k] for k in range(x.shape[1])]


Problem = tuple[jax.Array, jax.Array, jax.Array, jax.Array | None]  # A, B, poles, K or None


def placement_pallas_many(problems: dict[str, Problem], interpret: bool | None = None,
                          split: bool | None = None) -> dict[str, Placement]:
    """`placement_pallas` on several problems, one Pallas kernel per signature (n, p, K given).

    The problems of one signature share a kernel: their designs are concatenated along the lane
    axis (each problem's batch broadcast and flattened), and the outputs split back, so every
    result equals `placement_pallas` on that problem alone. Each kernel is named
    `placement_n{n}_p{p}`, with `_K` when K is given.

    Args:
      problems: name -> (A, B, poles, K or None), each as `placement_pallas`'s arguments; batch
        shapes may differ between problems.
      interpret: run Pallas' interpreter (default: on any backend but the GPU).
      split: compute the controllability measure in a kernel of its own, which the placement
        kernel then reads (two kernels, `placement_n{n}_p{p}[_K]_ctrb` first), for every
        signature (True), none (False), or those in `SPLIT` (None). Same results: the same
        operations on the same lanes; fewer live values per kernel (register counts in docs/performance.md).

    Returns:
      name -> Placement, in the order of `problems`.
    """
    if interpret is None:
        interpret = jax.default_backend() != "gpu"
    members: dict[tuple[int, int, bool], list[str]] = {}
    lanes, batches, gains = {}, {}, {}
    for name, (A, B, poles, K) in problems.items():
        A = jnp.asarray(A, jnp.float64)
        B = jnp.asarray(B, jnp.float64)
        poles = jnp.asarray(poles)
        K = None if K is None else jnp.asarray(K, jnp.float64)
        n, p = A.shape[-1], B.shape[-1]
        if n > LANES_MAX:
            where = f" in problem {name!r}" if name else ""
            raise ValueError(f"placement_pallas: the fused kernel serves up to {LANES_MAX} states "
                             f"(stability.LANES_MAX), found {n}{where}; use the XLA path "
                             "(`place`, `acker`, `diagnose`), which judges larger systems by their eigenvalues")
        shapes = [A.shape[:-2], B.shape[:-2], poles.shape[:-1]] + ([K.shape[:-2]] if K is not None else [])
        batch = jnp.broadcast_shapes(*shapes)
        ins = _lanes(A, batch, 2) + _lanes(B, batch, 2)
        ins += _lanes(jnp.real(poles).astype(jnp.float64), batch, 1)
        ins += _lanes(jnp.imag(poles).astype(jnp.float64), batch, 1)
        if K is not None:
            ins += _lanes(K, batch, 2)
        members.setdefault((n, p, K is not None), []).append(name)
        lanes[name], batches[name], gains[name] = ins, batch, K
    results = {}
    for (n, p, given_K), names in members.items():
        sizes = [math.prod(batches[m]) for m in names]
        N = sum(sizes)
        size = max(BLOCK, -(-N // BLOCK) * BLOCK)
        # member after member along the lanes, padded with ones to whole blocks
        ins = [jnp.pad(jnp.concatenate([lanes[m][k] for m in names]), (0, size - N), constant_values=1.0)
               for k in range(n_inputs(n, p, given_K))]
        f64 = jax.ShapeDtypeStruct((size,), jnp.float64)
        i32 = jax.ShapeDtypeStruct((size,), jnp.int32)
        n_f64, n_i32 = n_outputs(n, given_K)
        out_shape = [f64] * n_f64 + [i32] * n_i32
        spec = pl.BlockSpec((BLOCK,), lambda i: (i,))
        # Triton, not Mosaic GPU (jax's default for pallas_call on CUDA): Mosaic's copies have no float64
        params = pltriton.CompilerParams(num_warps=BLOCK // 32, num_stages=1)
        name = f"placement_n{n}_p{p}" + ("_K" if given_K else "")
        sig_split = (n, p, given_K) in SPLIT if split is None else split
        if sig_split:
            n_ab = n * n + n * p  # A and B come first among the inputs
            ctrb = pl.pallas_call(
                functools.partial(_ctrb_kernel, n, p), out_shape=f64, grid=(size // BLOCK,),
                in_specs=[spec] * n_ab, out_specs=spec, interpret=interpret, compiler_params=params,
                name=name + "_ctrb")(*ins[:n_ab])
            ins = [*ins, ctrb]
        outs = pl.pallas_call(
            functools.partial(_kernel, n, p, given_K, sig_split), out_shape=out_shape, grid=(size // BLOCK,),
            in_specs=[spec] * len(ins), out_specs=[spec] * len(out_shape), interpret=interpret,
            compiler_params=params, name=name,
        )(*ins)
        start = 0
        for m, count in zip(names, sizes, strict=True):
            results[m] = _placement(n, p, batches[m], gains[m], [o[start:start + count] for o in outs])
            start += count
    return {name: results[name] for name in problems}


def _placement(n: int, p: int, batch: tuple[int, ...], K: jax.Array | None, outs: list[jax.Array]) -> Placement:
    """One problem's `Placement` from its (prod(batch),) slices of the kernel's outputs."""
    outs = [o.reshape(batch) for o in outs]
    if K is None:
        K = jnp.stack(outs[:n], axis=-1)[..., None, :]
        outs = outs[n:]
    else:
        K = jnp.broadcast_to(K, (*batch, p, n))
    req = jnp.stack(outs[: n + 1], axis=-1)
    ach = jnp.stack(outs[n + 1: 2 * n + 2], axis=-1)
    err, ctrb, alpha, stable, reason = outs[2 * n + 2:]
    return Placement(K=K, coeffs_requested=req, coeffs_achieved=ach, pole_error=err, ctrb=ctrb,
                     alpha=alpha, stable=stable.astype(bool), ok=reason == Reason.OK, reason=reason)


def placement_pallas(A: jax.Array, B: jax.Array, poles: jax.Array, K: jax.Array | None = None,
                     interpret: bool | None = None) -> Placement:
    """`acker(A, B, poles)` (K None) or `diagnose(A, B, K, poles)` as one Pallas kernel.

    Args:
      A: (..., n, n); B: (..., n, p) (p = 1 for Ackermann); poles: (..., n) real or complex;
        K: optional (..., p, n) gain to diagnose. Batch dims broadcast.
      interpret: run Pallas' interpreter (default: on any backend but the GPU).

    Returns:
      Placement, float64, equal to the XLA path's to rounding.
    """
    return placement_pallas_many({"": (A, B, poles, K)}, interpret=interpret)[""]


__all__ = ["BLOCK", "SPLIT", "lanes_of", "n_inputs", "n_outputs", "placement_lanes", "placement_pallas",
           "placement_pallas_many"]
