"""Multi-input parametric pole placement by Roppenecker's formula, eqs. (36)-(37) [17]."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax import linalg
from uavland_jax.placement.acker import acker
from uavland_jax.placement.diagnostics import POLE_TOL, Placement, check_problem, diagnose, flag_complex_gain
from uavland_jax.stability import LANES_MAX

# Above this relative imaginary part K is not the real gain of a conjugate-closed pole set.
_IMAG_TOL = 1e-8
# Relative closeness of two poles, and of their kernel vectors, below which `_jordan_chains` calls a
# pole repeated and its eigenvector not separated (exact repeats agree to ~1e-13).
_REPEAT_TOL = 1e-6


def _normalisation_row(size: int) -> np.ndarray:
    """A fixed dense row c with c z = 1 fixing the scale of the 1-D kernel of D_i.

    Any c not orthogonal to the kernel works; deterministic, dense, irrationally spaced entries
    make that coincidence a measure-zero event, and a failure would show as a pole error.
    """
    k = np.arange(size)
    return 1.0 + 0.5 * np.cos(1.0 + k * np.sqrt(2.0))


def place(A: jax.Array, B: jax.Array, poles: jax.Array, zero_states) -> Placement:
    """Parametric pole placement, eqs. (36)-(37), for u = -K x (closed loop A - B K).

    For each eigenvalue lam_i, (w_i, p_i) spans the kernel of D_i in (37):
    (lam_i I - A) w_i + B p_i = 0 with the extra rows e_j(i)^T w_i = 0 ("lam_i does not appear in
    state j(i)"), and K = [p_1 .. p_n][w_1 .. w_n]^-1, eq. (36). The kernel is found without a
    null-space routine, so that it batches: D_i is completed by a fixed normalisation row c and
    [D_i; c^T] z = e solved by LU. That stays regular where lam_i is an open-loop eigenvalue
    (unlike w_i = (lam_i I - A)^-1 B p_i).

    Repeated poles: with one input (m = 1) K is unique and (37) has no freedom to separate the
    eigenvectors of a repeated pole (W would be singular), so `place` hands single-input problems
    to Ackermann's formula (`acker`), which allows repeated poles. With m >= 2 a repeated pole gets
    two eigenvectors where its rows of `zero_states` separate them (the paper's lam_5 = lam_6 has
    j = 4 and 2). Where they do not (equal rows, or rows equivalent on the kernel, such as the
    decoupling model's omega and angle, j = 3 and 4, for lam_3 = lam_4), the second vector is
    the next of a Jordan chain (`_jordan_chains`), so the design still places every pole, with a
    non-diagonalisable closed loop on that pole.

    Up to `stability.LANES_MAX` (6) states the program is unrolled over the poles (the paper's
    designs; 12.6-13.9 s to compile for the 6-state decoupling design on a 2-core CPU); above it
    the Jordan-chain step runs as a loop over the poles (`_jordan_chains_loop`, the same steps in
    the same order) and the checks of `diagnose` as loops or eigenvalues, so that 10 or 12 states
    compile in seconds too (docs/numerics.md).

    Args:
      A: (..., n, n). B: (..., n, m) with m >= 1, real.
      poles: (..., n) requested poles, closed under conjugation for a real K.
      zero_states: static, 0-based state indices j(i) in 0 .. n-1: shape (n,) for m = 2 or
        (n, m - 1) in general, ignored for m = 1 (the paper's j = (1, 2, 3, 4, 4, 2) is
        `PAPER_ZERO_STATES = (0, 1, 2, 3, 3, 1)`).

    Returns:
      Placement with K (..., m, n), always float64 (float32 inputs are promoted); K is the real
      part of the complex formula, and a relative imaginary part above 1e-8 (a conjugate pair of
      poles whose eigenvectors the zero states do not pair up) is reported as COMPLEX_GAIN where
      the real part does not place the poles (`pole_error >= POLE_TOL`); beside a real part that
      does, it is rounding of an ill-conditioned W and the design keeps its verdict.
    """
    check_problem("place", A, B, poles)
    n, m = jnp.shape(A)[-1], jnp.shape(B)[-1]
    if m == 1:
        return acker(A, B, poles)
    J = _zero_states(zero_states, n, m)
    A = jnp.asarray(A, dtype=jnp.float64)
    B = jnp.asarray(B, dtype=jnp.float64)
    poles = jnp.asarray(poles, dtype=jnp.complex128)
    batch = jnp.broadcast_shapes(A.shape[:-2], B.shape[:-2], poles.shape[:-1])
    size = n + m
    # D_i completed to a square matrix: rows (lam I - A | B), (e_j^T | 0), c^T
    eye = jnp.eye(n, dtype=jnp.complex128)
    top = jnp.concatenate([
        poles[..., :, None, None] * eye - A.astype(jnp.complex128)[..., None, :, :],
        jnp.broadcast_to(B.astype(jnp.complex128)[..., None, :, :], (*batch, n, n, m)),
    ], axis=-1)
    sel = np.zeros((n, m - 1, size))
    for i in range(n):
        sel[i, np.arange(m - 1), J[i]] = 1.0
    c = np.broadcast_to(_normalisation_row(size), (n, 1, size))
    bottom = jnp.asarray(np.concatenate([sel, c], axis=-2), dtype=jnp.complex128)
    D = jnp.concatenate([jnp.broadcast_to(top, (*batch, n, n, size)),
                         jnp.broadcast_to(bottom, (*batch, n, m, size))], axis=-2)
    rhs = jnp.zeros((size,), dtype=jnp.complex128).at[-1].set(1.0)
    z = linalg.solve(D, jnp.broadcast_to(rhs, (*batch, n, size))[..., None])[..., 0]
    if n > LANES_MAX:
        z = _jordan_chains_loop(D, poles, z, n)
    else:
        z = _jordan_chains(D, poles, [z[..., i, :] for i in range(n)], n)
    W = jnp.swapaxes(z[..., :n], -1, -2)  # columns w_i
    P = jnp.swapaxes(z[..., n:], -1, -2)  # columns p_i
    # K = P W^-1  <=>  W^T K^T = P^T
    K_c = jnp.swapaxes(linalg.solve(jnp.swapaxes(W, -1, -2), jnp.swapaxes(P, -1, -2)), -1, -2)
    K = K_c.real
    imag = jnp.max(jnp.abs(K_c.imag), axis=(-2, -1)) / jnp.maximum(jnp.max(jnp.abs(K), axis=(-2, -1)), 1e-300)
    # an imaginary part that rounding leaves beside a real part that places the poles (an
    # ill-conditioned W, more states) does not make the real gain wrong: COMPLEX_GAIN only where the
    # real part fails the pole check too
    placement = diagnose(A, B, K, poles)
    return flag_complex_gain(placement, (imag >= _IMAG_TOL) & ~(placement.pole_error < POLE_TOL))


def _jordan_chains(D: jax.Array, poles: jax.Array, z: list[jax.Array], n: int) -> jax.Array:
    """Replace the eigenvectors of a repeated pole that its zero states cannot separate by chain vectors.

    z[i] = (w_i, p_i) solves [D_i; c^T] z = e. The eigenvectors of one pole lie in the kernel of
    (lam I - A | B), of dimension m, so at most m of them are independent; and two zero-state rows
    may be equivalent on that kernel (a state and its derivative: angle' = omega, so
    w_omega = lam w_angle and "omega = 0" is "angle = 0"). Where z[i] lies in the span of the
    earlier eigenvectors of the same pole (W would be singular), the next vector of a Jordan chain
    is solved instead: (lam_i I - A) w' + B p' = -w_e, e_j^T w' = 0, c^T z' = 0, so that
    (A - B K) w' = lam_i w' + w_e with K w' = p', and K = P W^-1 still places every pole (the
    closed loop is not diagonalisable on that pole). w_e is the end of the shortest chain of that
    pole so far, so a pole of multiplicity r on m inputs gets m chains of about r / m vectors (the
    Jordan structure that equal controllability indices allow).
    """
    batch, size = z[0].shape[:-1], z[0].shape[-1]
    poles = jnp.broadcast_to(poles, (*batch, n))
    scale = jnp.maximum(jnp.max(jnp.abs(poles), axis=-1), 1e-300)
    out, q, is_eig, length, end = [], [], [], [], []
    for i in range(n):
        dup = [jnp.abs(poles[..., i] - poles[..., k]) <= _REPEAT_TOL * scale for k in range(i)]
        # Gram-Schmidt of z[i] against the earlier eigenvectors of the same pole
        r = z[i]
        for k in range(i):
            use = (dup[k] & is_eig[k])[..., None]
            r = r - jnp.where(use, q[k] * jnp.sum(jnp.conj(q[k]) * r, axis=-1, keepdims=True), 0.0)
        rnorm = jnp.linalg.norm(r, axis=-1)
        need = rnorm <= _REPEAT_TOL * jnp.linalg.norm(z[i], axis=-1)
        # the shortest chain of the same pole (the earliest among equals)
        best = jnp.full(batch, jnp.inf)
        head = jnp.full(batch, -1)
        start = jnp.zeros_like(z[i])
        for k in range(i):
            better = dup[k] & (length[k] < best)  # a chain vector's length is inf: never a head
            best = jnp.where(better, length[k], best)
            head = jnp.where(better, k, head)
            start = jnp.where(better[..., None], end[k], start)
        need = need & (head >= 0)
        if i > 0:
            rhs = jnp.concatenate([-start[..., :n], jnp.zeros((*batch, size - n), start.dtype)], axis=-1)
            chain = linalg.solve(D[..., i, :, :], rhs[..., None])[..., 0]
        else:
            chain = z[i]
        vec = jnp.where(need[..., None], chain, z[i])
        for k in range(i):  # the chosen chain grows by one
            grow = need & (head == k)
            length[k] = jnp.where(grow, length[k] + 1, length[k])
            end[k] = jnp.where(grow[..., None], vec, end[k])
        out.append(vec)
        is_eig.append(~need)
        q.append(r / jnp.where(rnorm > 0, rnorm, 1.0)[..., None])
        length.append(jnp.where(need, jnp.inf, 1.0))
        end.append(vec)
    return jnp.stack(out, axis=-2)


def _jordan_chains_loop(D: jax.Array, poles: jax.Array, z: jax.Array, n: int) -> jax.Array:
    """`_jordan_chains` as a loop over the poles (z (..., n, n + m), one row per pole), for large n:
    the same steps on arrays masked to the earlier poles, so that the program does not grow with n."""
    batch, size = z.shape[:-2], z.shape[-1]
    poles = jnp.broadcast_to(poles, (*batch, n))
    scale = jnp.maximum(jnp.max(jnp.abs(poles), axis=-1), 1e-300)
    ks = jnp.arange(n)

    def pole(i, carry):
        out, q, is_eig, length, end = carry
        zi = jnp.take(z, i, axis=-2)
        earlier = ks < i
        dup = earlier & (jnp.abs(jnp.take(poles, i, axis=-1)[..., None] - poles) <= _REPEAT_TOL * scale[..., None])

        def project(k, r):  # modified Gram-Schmidt against the earlier eigenvectors of the same pole
            qk = jnp.take(q, k, axis=-2)
            use = (jnp.take(dup, k, axis=-1) & jnp.take(is_eig, k, axis=-1))[..., None]
            return r - jnp.where(use, qk * jnp.sum(jnp.conj(qk) * r, axis=-1, keepdims=True), 0.0)

        r = jax.lax.fori_loop(0, i, project, zi)
        rnorm = jnp.linalg.norm(r, axis=-1)
        # the shortest chain of the same pole, the earliest among equals (a chain vector's length is inf)
        masked = jnp.where(dup, length, jnp.inf)
        head = jnp.where(jnp.min(masked, axis=-1) < jnp.inf, jnp.argmin(masked, axis=-1), -1)
        need = (rnorm <= _REPEAT_TOL * jnp.linalg.norm(zi, axis=-1)) & (head >= 0)
        start = jnp.sum(jnp.where((ks == head[..., None])[..., None], end, 0.0), axis=-2)
        rhs = jnp.concatenate([-start[..., :n], jnp.zeros((*batch, size - n), start.dtype)], axis=-1)
        chain = linalg.solve(jnp.take(D, i, axis=-3), rhs[..., None])[..., 0]
        vec = jnp.where(need[..., None], chain, zi)
        grow = need[..., None] & (ks == head[..., None])  # the chosen chain grows by one
        at_i = ks == i
        length = jnp.where(grow, length + 1, length)
        length = jnp.where(at_i, jnp.where(need, jnp.inf, 1.0)[..., None], length)
        end = jnp.where((grow | at_i)[..., None], vec[..., None, :], end)
        out = jnp.where(at_i[:, None], vec[..., None, :], out)
        q = jnp.where(at_i[:, None], (r / jnp.where(rnorm > 0, rnorm, 1.0)[..., None])[..., None, :], q)
        is_eig = jnp.where(at_i, ~need[..., None], is_eig)
        return out, q, is_eig, length, end

    init = (z, jnp.zeros_like(z), jnp.zeros((*batch, n), bool), jnp.full((*batch, n), jnp.inf), z)
    return jax.lax.fori_loop(0, n, pole, init)[0]


def _zero_states(zero_states, n: int, m: int) -> np.ndarray:
    """zero_states as an (n, m - 1) int array of indices in 0 .. n-1, or a ValueError saying why not."""
    J = np.asarray(zero_states)
    expected = f"({n},) or ({n}, 1)" if m == 2 else f"({n}, {m - 1})"
    if J.size != n * (m - 1) or (J.ndim > 1 and J.shape != (n, m - 1)) or (J.ndim == 1 and m != 2):
        raise ValueError(f"place: expected zero_states of shape {expected} (n = {n} states, m = {m} inputs), "
                         f"found shape {J.shape}")
    if not np.issubdtype(J.dtype, np.integer):
        raise ValueError(f"place: expected integer zero_states (0-based state indices), found dtype {J.dtype}")
    J = J.reshape(n, m - 1)
    if np.any((J < 0) | (J >= n)):
        raise ValueError(f"place: expected zero_states in 0 .. {n - 1} (0-based), found {J.ravel().tolist()}")
    return J


# The paper's assignment, Section III-C: lam_i must not appear in state j(i), 1-based.
PAPER_ZERO_STATES = (0, 1, 2, 3, 3, 1)
