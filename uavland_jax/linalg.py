"""Small dense linear algebra for the batch axis, in plain elementwise jnp (no LAPACK calls).

Why not `jnp.linalg.solve`/`inv`: on the CPU, XLA runs the batched LAPACK custom calls of
independent branches of one program concurrently, and that deadlocked here (2 cores, jax 0.10.2):
a jitted function doing four batched 6x6 `inv`s and `solve`s on 2048 matrices hung in
`block_until_ready` within 200 calls, every time; our full decoupling design (eight such calls)
likewise. The matrices here are small (8x8 for the paper's 6-state, two-input placement, up to
14x14 where `place` is asked for 12 states), so Gauss-Jordan elimination unrolled over the static
size is cheap, fuses into elementwise kernels on the GPU (where batched getrf of tiny matrices is
slow), and never calls LAPACK.

`matmul` is the same idea for products: on the GPU a batched `A @ B` of tiny matrices is a
batched-GEMM call that XLA does not fuse with its neighbours; written as a broadcast multiply and
sum it fuses into the surrounding elementwise kernel. Measured on an H100 (jax 0.11.2, float64,
1e6 batches of 5x5, five chained products, docs/performance.md): 7.9 ms as dots, 1.6 ms
as broadcast-sums; on this project's CPU the dot is ~5x faster, so the CPU keeps it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def solve(A: jax.Array, B: jax.Array) -> jax.Array:
    """Solve A X = B by Gauss-Jordan elimination with partial pivoting, batched.

    Args:
      A: (..., n, n), real or complex, n small (static). B: (..., n, k).

    Returns:
      X: (..., n, k). A singular A gives non-finite entries (flagged by the callers), no error.
    """
    A = jnp.asarray(A)
    B = jnp.asarray(B)
    dtype = jnp.result_type(A, B)
    n = A.shape[-1]
    batch = jnp.broadcast_shapes(A.shape[:-2], B.shape[:-2])
    M = jnp.concatenate([jnp.broadcast_to(A, (*batch, n, n)).astype(dtype),
                         jnp.broadcast_to(B, (*batch, n, B.shape[-1])).astype(dtype)], axis=-1)
    rows = jnp.arange(n)
    for j in range(n):
        # partial pivoting: bring the largest |entry| of column j (rows j..n-1) to row j
        p = j + jnp.argmax(jnp.abs(M[..., j:, j]), axis=-1)
        row_j = M[..., j, :]
        is_j = (rows == j)[:, None]
        is_p = (rows == p[..., None])[..., None]
        # row p by a one-hot select-and-sum (exact: one nonzero term), not a gather, so it fuses
        row_p = jnp.sum(jnp.where(is_p, M, jnp.zeros((), M.dtype)), axis=-2)
        M = jnp.where(is_j, row_p[..., None, :], jnp.where(is_p, row_j[..., None, :], M))
        pivot_row = M[..., j, :] / M[..., j, j, None]
        M = M - M[..., :, j, None] * pivot_row[..., None, :]
        M = jnp.where(is_j, pivot_row[..., None, :], M)
    return M[..., :, n:]


SMALL = 16  # largest inner/outer size `matmul` writes as a broadcast-sum


def matmul(A: jax.Array, B: jax.Array, fused: bool | None = None) -> jax.Array:
    """A @ B for batches of small matrices (..., n, k) @ (..., k, m), backend-aware.

    Args:
      A, B: broadcastable batches of matrices.
      fused: True for the broadcast-sum `sum_k A[..., i, k] B[..., k, j]` (which XLA fuses; same
        values up to the rounding of the summation order), False for `A @ B`; None (default):
        `A @ B` on the CPU or for matrices larger than `SMALL`, the broadcast-sum elsewhere. The
        backend is read at trace time (`jax.default_backend()`).
    """
    A = jnp.asarray(A)
    B = jnp.asarray(B)
    if A.ndim < 2 or B.ndim < 2:
        return A @ B
    if fused is None:
        fused = jax.default_backend() != "cpu" and max(A.shape[-2], A.shape[-1], B.shape[-1]) <= SMALL
    if not fused:
        return A @ B
    return jnp.sum(A[..., :, :, None] * B[..., None, :, :], axis=-2)


def inv(A: jax.Array) -> jax.Array:
    """Inverse of (..., n, n) small matrices via `solve` (non-finite where singular)."""
    A = jnp.asarray(A)
    n = A.shape[-1]
    return solve(A, jnp.broadcast_to(jnp.eye(n, dtype=A.dtype), A.shape))


__all__ = ["inv", "matmul", "solve"]
