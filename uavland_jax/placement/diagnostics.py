"""What every pole placement returns beside K: achieved vs requested polynomial and an `ok` flag."""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp

from uavland_jax import linalg
from uavland_jax.stability import charpoly, hurwitz, real_poly_from_roots

# Relative error of the achieved characteristic polynomial (in root-scaled coefficients, see
# `pole_error`) above which a design is rejected. Float64 Ackermann/Roppenecker on
# well-conditioned systems reach 1e-13..1e-10; designs near a loss of controllability (k = 2 m g l,
# PAPER_NOTES.md finding 1) miss by 1e-3 and more, so 1e-6 separates the two by orders.
POLE_TOL = 1e-6
# Controllability measure (`ctrb_measure`, a reciprocal condition number) below which the pair
# (A, B) counts as uncontrollable. The paper's worst axis (coupled y, cond(ctrb) ~ 7e5) measures
# ~1e-6; an exactly uncontrollable pair measures ~1e-16 in float64 (or 0 where the inverse
# overflows), so 1e-12 leaves four orders of margin on both sides.
CTRB_TOL = 1e-12
# A requested pole set whose polynomial has relative imaginary parts above this is not closed
# under complex conjugation, so no real K places it.
CONJ_TOL = 1e-9


class Reason(enum.IntEnum):
    """Why a design is not `ok` (0 where it is). Stored as the integer; `Reason(code).name` reads it."""

    OK = 0
    NONFINITE = 1
    BAD_POLES = 2
    UNCONTROLLABLE = 3
    POLE_ERROR = 4
    UNSTABLE = 5


def reason_names(codes) -> list[str]:
    """Integer reason codes to lower-case names (for tables)."""
    return [Reason(int(c)).name.lower() for c in jnp.ravel(jnp.asarray(codes))]


class Placement(NamedTuple):
    """A placed gain with its diagnostics (all arrays with the design's batch shape `...`).

    Attributes:
      K: (..., p, n) gain for u = -K xi, closed loop A - B K.
      coeffs_requested: (..., n + 1) real monic polynomial of the requested poles.
      coeffs_achieved: (..., n + 1) characteristic polynomial of A - B K.
      pole_error: (...,) max_k |c_a,k - c_r,k| rho^-k / max_k |c_r,k| rho^-k with rho the largest
        requested pole modulus: a scale-free relative error of the achieved polynomial.
      ctrb: (...,) controllability measure in [0, 1/n] (0 = uncontrollable): 1 / cond_F of the
        controllability matrix C with its rows normalised (so invariant to scaling of the states),
        cond_F(C) = ||C||_F ||C^+||_F; for several inputs through the triangular factor of
        C^T = Q R (`ctrb_measure`).
      alpha: (...,) [1/s] decay rate of the achieved closed loop, -max Re(lam), by Routh-Hurwitz.
      stable: (...,) bool, achieved closed loop Hurwitz.
      ok: (...,) bool, placed within `POLE_TOL`, controllable, stable, finite.
      reason: (...,) int32 `Reason` code, the first failing check in the order of `Reason`.
    """

    K: jax.Array
    coeffs_requested: jax.Array
    coeffs_achieved: jax.Array
    pole_error: jax.Array
    ctrb: jax.Array
    alpha: jax.Array
    stable: jax.Array
    ok: jax.Array
    reason: jax.Array


def ctrb_matrix(A: jax.Array, B: jax.Array) -> jax.Array:
    """Controllability matrix [B, AB, ..., A^(n-1) B], shape (..., n, n p)."""
    blocks = [B]
    for _ in range(A.shape[-1] - 1):
        blocks.append(linalg.matmul(A, blocks[-1]))
    return jnp.concatenate(blocks, axis=-1)


def ctrb_measure(A: jax.Array, B: jax.Array) -> jax.Array:
    """Reciprocal condition number of the controllability matrix; see `Placement.ctrb`.

    The rows of C are normalised, so ||C||_F = sqrt(n) and the measure is 1 / (sqrt(n) ||C^+||_F).
    One input: C is square and C^+ its inverse. Several inputs: C^T = Q R by modified Gram-Schmidt
    on the rows of C, and ||C^+||_F = ||R^-1||_F. (The Gram matrix C C^T squares the condition
    number: at a measure of ~1e-9, which the decoupling model reaches on plausible plants, its
    inverse is rounding noise and came out 0 or not, at random, flagging controllable designs.)
    """
    C = ctrb_matrix(A, B)
    n = C.shape[-2]
    rows = jnp.linalg.norm(C, axis=-1)
    Cn = C / jnp.where(rows > 0, rows, 1.0)[..., None]
    if C.shape[-1] == n:
        inv_norm = jnp.linalg.norm(linalg.inv(Cn), axis=(-2, -1))
    else:
        inv_norm = jnp.linalg.norm(linalg.inv(_gram_schmidt_R(Cn)), axis=(-2, -1))
    measure = 1.0 / (jnp.sqrt(n) * inv_norm)
    return jnp.where(jnp.isfinite(measure) & jnp.all(rows > 0, axis=-1), measure, 0.0)


def _gram_schmidt_R(C: jax.Array) -> jax.Array:
    """(..., n, n) upper-triangular R with C^T = Q R (Q^T Q = I), C (..., n, m) with n <= m."""
    n = C.shape[-2]
    q = []
    R = [[jnp.zeros(C.shape[:-2], C.dtype)] * n for _ in range(n)]
    for i in range(n):
        v = C[..., i, :]
        for j in range(i):  # modified Gram-Schmidt: project the running remainder
            R[j][i] = jnp.sum(q[j] * v, axis=-1)
            v = v - R[j][i][..., None] * q[j]
        R[i][i] = jnp.linalg.norm(v, axis=-1)
        q.append(v / R[i][i][..., None])
    return jnp.stack([jnp.stack(row, axis=-1) for row in R], axis=-2)


def pole_error(achieved: jax.Array, requested: jax.Array, rho: jax.Array) -> jax.Array:
    """Root-scaled relative polynomial error, see `Placement.pole_error`."""
    n = achieved.shape[-1] - 1
    rho = jnp.where(rho > 0, rho, 1.0)
    scale = rho[..., None] ** -jnp.arange(n + 1)
    diff = jnp.max(jnp.abs(achieved - requested) * scale, axis=-1)
    return diff / jnp.max(jnp.abs(requested) * scale, axis=-1)


def classify(finite: jax.Array, asym: jax.Array, ctrb: jax.Array, err: jax.Array,
             stable: jax.Array) -> jax.Array:
    """The `Reason` code (int32) of the first failing check, in the order of `Reason`; 0 where ok.

    Elementwise, shared by `diagnose` and the Pallas kernel (`placement.kernel`).
    """
    checks = [  # (failed, reason) in priority order
        (~finite, Reason.NONFINITE),
        (asym > CONJ_TOL, Reason.BAD_POLES),
        (ctrb < CTRB_TOL, Reason.UNCONTROLLABLE),
        (~(err < POLE_TOL), Reason.POLE_ERROR),
        (~stable, Reason.UNSTABLE),
    ]
    reason = jnp.zeros(jnp.shape(err), dtype=jnp.int32)
    for failed, code in reversed(checks):
        reason = jnp.where(failed, jnp.int32(code), reason)
    return reason


def diagnose(A: jax.Array, B: jax.Array, K: jax.Array, poles: jax.Array,
             extra_bad: jax.Array | None = None) -> Placement:
    """Check a gain K against the requested poles and classify it (never raises).

    Args:
      A: (..., n, n), B: (..., n, p), K: (..., p, n), poles: (..., n) requested.
      extra_bad: optional (...,) bool, a method-specific failure counted as NONFINITE (e.g. an
        imaginary part left in K).
    """
    poles = jnp.asarray(poles)
    requested, asym = real_poly_from_roots(poles)
    achieved = charpoly(A - linalg.matmul(B, K))
    rho = jnp.max(jnp.abs(poles), axis=-1)
    err = pole_error(achieved, requested, rho)
    ctrb = ctrb_measure(A, B)
    hz = hurwitz(achieved)
    finite = jnp.all(jnp.isfinite(K), axis=(-2, -1)) & jnp.all(jnp.isfinite(achieved), axis=-1)
    if extra_bad is not None:
        finite = finite & ~extra_bad
    reason = classify(finite, asym, ctrb, err, hz.stable)
    return Placement(
        K=K, coeffs_requested=requested, coeffs_achieved=achieved, pole_error=err, ctrb=ctrb,
        alpha=hz.alpha, stable=hz.stable, ok=reason == Reason.OK, reason=reason,
    )
