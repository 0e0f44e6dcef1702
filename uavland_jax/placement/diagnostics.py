"""What every pole placement returns beside K: achieved vs requested polynomial and an `ok` flag."""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp

from uavland_jax import linalg
from uavland_jax.stability import (
    LANES_MAX,
    closed_loop_charpoly,
    hurwitz_columns,
    poly_from_roots,
    real_poly_from_roots,
)

# Relative error of the achieved characteristic polynomial (in root-scaled coefficients, see
# `pole_error`) above which a design is rejected. Float64 Ackermann/Roppenecker on
# well-conditioned systems reach 1e-13..1e-10; designs near a loss of controllability (k = 2 m g l,
# docs/models.md, "Where controllability is lost") miss by 1e-3 and more, so 1e-6 separates the two by orders.
POLE_TOL = 1e-6
# Controllability measure (`ctrb_measure`, a reciprocal condition number of the equilibrated
# controllability matrix) below which the pair (A, B) counts as uncontrollable. Exactly
# uncontrollable pairs measure 0 where a state is structurally unreached (a zero row) and up to
# ~2e-13 where the loss is hidden by a rounded similarity (random 5..10-state pairs T (A, B) T^-1
# with an unreachable block); controllable random pairs with ||A|| up to 30 measured >= 2e-4
# (10 states, 2 inputs) and the paper's worst axis (coupled y) ~1e-5; 1e-12 lies between.
CTRB_TOL = 1e-12
# A requested pole set whose polynomial has relative imaginary parts above this is not closed
# under complex conjugation, so no real K places it.
CONJ_TOL = 1e-9


class Reason(enum.IntEnum):
    """Why a design is not `ok` (0 where it is). Stored as the integer; `Reason(code).name` reads it.

    New members go at the end, so that stored codes keep their meaning. The checks run in the
    order given in `classify` (not the numeric order): the first failing one is reported.
    `REASON_TEXT` says what each means.
    """

    OK = 0
    NONFINITE = 1
    BAD_POLES = 2
    UNCONTROLLABLE = 3
    POLE_ERROR = 4
    UNSTABLE = 5
    COMPLEX_GAIN = 6
    INVALID_PLANT = 7


REASON_TEXT: dict[Reason, str] = {
    Reason.OK: "placed within POLE_TOL, controllable, stable, finite",
    Reason.NONFINITE: "a non-finite input (A, B or the poles) or a non-finite gain or achieved polynomial",
    Reason.BAD_POLES: "the requested poles are not closed under complex conjugation (no real K places them)",
    Reason.UNCONTROLLABLE: "(A, B) is uncontrollable or numerically so (ctrb measure below CTRB_TOL)",
    Reason.POLE_ERROR: "the achieved closed-loop polynomial misses the requested one by more than POLE_TOL",
    Reason.UNSTABLE: "placed as requested, but the closed loop is not Hurwitz (a requested pole in the "
                     "closed right half-plane)",
    Reason.COMPLEX_GAIN: "an imaginary part left in K: a conjugate pair of the requested poles is split across "
                         "the blocks the method places separately (decoupling: (lam_3, lam_4, lam_5) and "
                         "(lam_1, lam_2, lam_6) must each be closed under conjugation)",
    Reason.INVALID_PLANT: "the plant is physically invalid (non-finite, out of its range, or inertias violating "
                          "the triangle inequality); see Plant.valid",
}

def reason_message(code) -> str:
    """A sentence saying what a `Reason` code means (for reports and error messages)."""
    return REASON_TEXT[Reason(int(code))]


def reason_names(codes) -> list[str]:
    """Integer reason codes to lower-case names (for tables)."""
    return [Reason(int(c)).name.lower() for c in jnp.ravel(jnp.asarray(codes))]


class Placement(NamedTuple):
    """A placed gain with its diagnostics (all arrays with the design's batch shape `...`).

    Attributes:
      K: (..., p, n) gain for u = -K xi, closed loop A - B K.
      coeffs_requested: (..., n + 1) real monic polynomial of the requested poles.
      coeffs_achieved: (..., n + 1) characteristic polynomial of A - B K
        (`stability.closed_loop_charpoly`): from the open loop and the Markov parameters K A^j B
        where ||A|| <= ||A - B K||, from the formed A - B K where the open loop is the faster.
        Above `stability.LANES_MAX` states: `numpy.poly` of the eigenvalues of the formed A - B K.
      pole_error: (...,) max_k |c_a,k - c_r,k| rho^-k / max_k |c_r,k| rho^-k with rho the largest
        requested pole modulus: a scale-free relative error of the achieved polynomial.
      ctrb: (...,) controllability measure in [0, 1/n] (0 = uncontrollable): 1 / cond_F of the
        controllability matrix C with its columns, then its rows normalised (`ctrb_measure`),
        cond_F(C) = ||C||_F ||C^+||_F; for several inputs through the triangular factor of
        C^T = Q R.
      alpha: (...,) [1/s] decay rate of the achieved closed loop, -max Re(lam), by Routh-Hurwitz
        (above `stability.LANES_MAX` states from the eigenvalues).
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
    """Reciprocal condition number of the equilibrated controllability matrix; see `Placement.ctrb`.

    C = [B, A B, .., A^(n-1) B] with each column, then each row scaled to unit norm (so ||C||_F =
    sqrt(n) and the measure is 1 / (sqrt(n) ||C^+||_F)). The column scaling makes the measure
    independent of the scale of the inputs and of time (A -> s A scales block j by s^j): with the
    rows alone, the powers A^j B of a 10-state pair with ||A|| ~ 30 differ by 1e13 and controllable
    random pairs measured below 1e-15, where with both they measure >= 2e-4 (`CTRB_TOL`). One
    input: C is square and C^+ its inverse. Several inputs: C^T = Q R by modified Gram-Schmidt on
    the rows of C, and ||C^+||_F = ||R^-1||_F. (The Gram matrix C C^T squares the condition
    number: at a measure of ~1e-9 its inverse is rounding noise.)

    Args:
      A: (..., n, n), B: (..., n, p) real. Returns (...,) float64 in [0, 1/n] (0 also where C
      has a zero row or column, or is not finite).
    """
    C = ctrb_matrix(A, B)
    n = C.shape[-2]
    cols = jnp.linalg.norm(C, axis=-2)
    C = C / jnp.where(cols > 0, cols, 1.0)[..., None, :]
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


def classify(finite_in: jax.Array, asym: jax.Array, ctrb: jax.Array, complex_gain: jax.Array,
             finite_out: jax.Array, err: jax.Array, stable: jax.Array) -> jax.Array:
    """The `Reason` code (int32) of the first failing check; 0 where every check passes.

    Order: non-finite inputs (NONFINITE), poles not conjugate-closed (BAD_POLES),
    uncontrollable (UNCONTROLLABLE: before the non-finite gain that an exactly uncontrollable
    pair gives Ackermann's singular solve), an imaginary part left in K (COMPLEX_GAIN),
    non-finite gain or polynomial (NONFINITE), POLE_ERROR, UNSTABLE. Elementwise, shared by
    `diagnose` and the Pallas kernel (`placement.kernel`).
    """
    checks = [  # (failed, reason) in priority order
        (~finite_in, Reason.NONFINITE),
        (asym > CONJ_TOL, Reason.BAD_POLES),
        (ctrb < CTRB_TOL, Reason.UNCONTROLLABLE),
        (complex_gain, Reason.COMPLEX_GAIN),
        (~finite_out, Reason.NONFINITE),
        (~(err < POLE_TOL), Reason.POLE_ERROR),
        (~stable, Reason.UNSTABLE),
    ]
    reason = jnp.zeros(jnp.shape(err), dtype=jnp.int32)
    for failed, code in reversed(checks):
        reason = jnp.where(failed, jnp.int32(code), reason)
    return reason


def diagnose(A: jax.Array, B: jax.Array, K: jax.Array, poles: jax.Array,
             complex_gain: jax.Array | None = None) -> Placement:
    """Check a gain K against the requested poles and classify it (never raises on values).

    The achieved polynomial is `stability.closed_loop_charpoly(A, B, K)` (open loop and Markov
    parameters, or the formed A - B K where that has the smaller norm); alpha and stable are
    Routh-Hurwitz on it (`hurwitz`). Above `stability.LANES_MAX` states, where that polynomial
    loses the slow roots, both come from the eigenvalues of A - B K (`_eigen_judgement`).

    Args:
      A: (..., n, n), B: (..., n, p), K: (..., p, n) real; poles: (..., n) requested, real or
        complex. Computed in float64 whatever the input dtype (float32 in, float64 out).
      complex_gain: optional (...,) bool, where the method left an imaginary part in K (reported
        as COMPLEX_GAIN).
    """
    check_problem("diagnose", A, B, poles, K)
    A = jnp.asarray(A, dtype=jnp.float64)
    B = jnp.asarray(B, dtype=jnp.float64)
    K = jnp.asarray(K, dtype=jnp.float64)
    poles = jnp.asarray(poles)
    if complex_gain is None:
        complex_gain = jnp.zeros((), dtype=bool)
    return _diagnose(A, B, K, poles, jnp.asarray(complex_gain, dtype=bool))


@jax.jit
def _diagnose(A: jax.Array, B: jax.Array, K: jax.Array, poles: jax.Array, complex_gain: jax.Array) -> Placement:
    # jitted: the unrolled per-entry code is hundreds of small operations, slow to run one by one
    requested, asym = real_poly_from_roots(poles)
    if A.shape[-1] > LANES_MAX:
        achieved, hz = _eigen_judgement(A, B, K)
    else:
        achieved = closed_loop_charpoly(A, B, K)
        hz = hurwitz_columns(list(jnp.moveaxis(achieved, -1, 0)))
    rho = jnp.max(jnp.abs(poles), axis=-1)
    err = pole_error(achieved, requested, rho)
    ctrb = ctrb_measure(A, B)
    finite_in = (jnp.all(jnp.isfinite(A), axis=(-2, -1)) & jnp.all(jnp.isfinite(B), axis=(-2, -1))
                 & jnp.all(jnp.isfinite(poles), axis=-1))
    finite_out = jnp.all(jnp.isfinite(K), axis=(-2, -1)) & jnp.all(jnp.isfinite(achieved), axis=-1)
    reason = classify(finite_in, asym, ctrb, complex_gain, finite_out, err, hz[0])
    return Placement(
        K=K, coeffs_requested=requested, coeffs_achieved=achieved, pole_error=err, ctrb=ctrb,
        alpha=hz[1], stable=hz[0], ok=reason == Reason.OK, reason=reason,
    )


def _eigen_judgement(A: jax.Array, B: jax.Array, K: jax.Array) -> tuple[jax.Array, tuple[jax.Array, jax.Array]]:
    """(achieved polynomial, (stable, alpha)) from the eigenvalues of the formed A - B K, for more
    than `stability.LANES_MAX` states.

    There the polynomial from the Hessenberg form (`closed_loop_charpoly`) is accurate only to
    eps times the coefficients of the polynomial of |H|, which, with ten poles spread over a decade
    or more in a matrix of norm ~50 rho, is not enough: it rejected correct gains and moved a slow
    root into the right half-plane (docs/numerics.md). A backward-stable eigenvalue routine (LAPACK's
    QR iteration on the CPU) gives each eigenvalue to about eps ||A - B K|| times its condition
    number, so `numpy.poly` of the eigenvalues and -max Re(lam) are right where the polynomial is
    not. Not on the batch axis of a GPU design sweep: batched eigenvalues are slow there, and the
    paper's systems (3 to 6 states) keep the eigenvalue-free path.
    """
    Acl = A - linalg.matmul(B, K)
    finite = jnp.all(jnp.isfinite(Acl), axis=(-2, -1))
    lam = jnp.linalg.eigvals(jnp.where(finite[..., None, None], Acl, 0.0))
    achieved = jnp.where(finite[..., None], poly_from_roots(lam).real, jnp.nan)
    top = jnp.max(lam.real, axis=-1)
    return achieved, (finite & (top < 0), jnp.where(finite, -top, jnp.nan))


def check_problem(fn: str, A, B, poles, K=None, zero_states=None) -> None:
    """Raise a ValueError naming the argument, the expected and the found shape or dtype (static
    checks only: shapes and dtypes, never values, so it is safe under jit and vmap)."""
    A, B, poles = jnp.asarray(A), jnp.asarray(B), jnp.asarray(poles)
    if A.ndim < 2 or A.shape[-1] != A.shape[-2] or A.shape[-1] < 1:
        raise ValueError(f"{fn}: expected A of shape (..., n, n) with n >= 1, found shape {A.shape}")
    n = A.shape[-1]
    if B.ndim < 2 or B.shape[-2] != n or B.shape[-1] < 1:
        raise ValueError(f"{fn}: expected B of shape (..., {n}, p) with p >= 1 (A is {n} x {n}), found shape {B.shape}")
    p = B.shape[-1]
    if poles.ndim < 1 or poles.shape[-1] != n:
        raise ValueError(f"{fn}: expected {n} poles on the last axis of poles (A is {n} x {n}), "
                         f"found shape {poles.shape}")
    for name, x in (("A", A), ("B", B)) + ((("K", jnp.asarray(K)),) if K is not None else ()):
        if jnp.iscomplexobj(x):
            raise ValueError(f"{fn}: expected real {name}, found dtype {x.dtype}")
    if K is not None:
        K = jnp.asarray(K)
        if K.ndim < 2 or K.shape[-2:] != (p, n):
            raise ValueError(f"{fn}: expected K of shape (..., {p}, {n}), found shape {K.shape}")
    try:
        jnp.broadcast_shapes(A.shape[:-2], B.shape[:-2], poles.shape[:-1],
                             *(() if K is None else (jnp.shape(K)[:-2],)))
    except ValueError as err:
        raise ValueError(f"{fn}: batch shapes do not broadcast: A {A.shape[:-2]}, B {B.shape[:-2]}, "
                         f"poles {poles.shape[:-1]}" + ("" if K is None else f", K {jnp.shape(K)[:-2]}")) from err


def invalidate(placement: Placement, bad: jax.Array, reason: Reason) -> Placement:
    """The placement with `reason` (and ok False) where `bad`, whatever its own checks said
    (e.g. INVALID_PLANT for a physically invalid plant, whose model-free gains are still finite)."""
    code = jnp.where(bad, jnp.int32(reason), placement.reason)
    return placement._replace(reason=code, ok=code == Reason.OK)


def flag_complex_gain(placement: Placement, complex_gain: jax.Array) -> Placement:
    """COMPLEX_GAIN where `complex_gain` and no check of higher priority (non-finite, bad poles,
    uncontrollable; see `classify`) failed: for a gain whose method dropped an imaginary part
    after the diagnosis (the closed form (38), whose kernel diagnosis cannot see it)."""
    higher = ((placement.reason == Reason.NONFINITE) | (placement.reason == Reason.BAD_POLES)
              | (placement.reason == Reason.UNCONTROLLABLE))
    return invalidate(placement, complex_gain & ~higher, Reason.COMPLEX_GAIN)
