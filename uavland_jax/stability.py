"""Stability analysis on the batch axis without eigenvalue routines, eqs. (10)-(14).

The batched path uses characteristic polynomials (Faddeev-LeVerrier) and the Routh-Hurwitz
test: on an H100, `jnp.linalg.eigvals` handled ~2.4e3 6x6 matrices/s against ~6e7/s for a fused
characteristic polynomial (CONVENTIONS.md). Eigenvalue routines are kept for the CPU
(`poles_numpy`), for reports and tests.

Polynomials are coefficient arrays in descending powers, `(..., n + 1)`, as `numpy.poly`.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax.linalg import matmul
from uavland_jax.models import MODELS, _check
from uavland_jax.plant import Plant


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
    """Characteristic polynomial det(sI - A) of a batch of square matrices.

    Args:
      A: (..., n, n).

    Returns:
      (..., n + 1) coefficients in descending powers, leading 1 (as `numpy.poly(A)`).
    """
    return faddeev_leverrier(A)[0]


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
    """(finite, R, monic columns): whether every coefficient and the Cauchy root bound R
    (`root_bound`) are finite, R (1 where not), and c / c[0] (ones where not finite)."""
    monic = [ck / c[0] for ck in c]
    R = 1.0 + functools.reduce(jnp.maximum, [jnp.abs(mk) for mk in monic[1:]])  # `root_bound`
    finite = functools.reduce(jnp.logical_and, [jnp.isfinite(ck) for ck in c]) & jnp.isfinite(R)
    return finite, jnp.where(finite, R, 1.0), [jnp.where(finite, mk, 1.0) for mk in monic]


def _stable_columns(c: list[jax.Array]) -> jax.Array:
    finite, _, columns = _monic_columns(c)
    return finite & _is_hurwitz_monic(columns)


def is_hurwitz(coeffs: jax.Array) -> jax.Array:
    """Routh-Hurwitz: True where every root has a strictly negative real part.

    The test of `hurwitz` (one division per Routh row on the monic coefficients), so that the two
    agree; unlike the normalised first column (`routh_column`), whose cross products under- or
    overflow, it holds for roots from ~1e-50 to ~1e70 (checked for degree 3 and 6).
    """
    return _stable_columns(list(jnp.moveaxis(jnp.asarray(coeffs), -1, 0)))


class Hurwitz(NamedTuple):
    """Result of `hurwitz`.

    Attributes:
      stable: (...,) bool, all roots strictly in the left half-plane (Routh-Hurwitz).
      alpha: (...,) [1/s] decay rate -max Re(root), positive exactly where `stable` (the bisection
        starts from a bracket on the verdict's side of 0); found by bisection on the Routh test of
        the shifted polynomial, to W 2^-iterations with W the bracket's width (see `hurwitz`).
    """

    stable: jax.Array
    alpha: jax.Array


def root_bound(coeffs: jax.Array) -> jax.Array:
    """Cauchy's bound: every root satisfies |s| <= 1 + max_k |c_k / c_0|."""
    return 1.0 + jnp.max(jnp.abs(coeffs[..., 1:] / coeffs[..., :1]), axis=-1)


def hurwitz(coeffs: jax.Array, iterations: int = 60) -> Hurwitz:
    """Routh-Hurwitz stability test with a numeric margin, batched, no root finding.

    The margin is the decay rate alpha = -max Re(s_i): the largest shift a for which p(s - a) is
    still Hurwitz, found by `iterations` bisection steps. The bracket is [0, m] where p is stable
    and [-R, min(0, m)] where it is not, with m = c_1 / (n c_0) = -mean(Re s_i) >= alpha and R
    the Cauchy root bound. Its width W is at most R, so the absolute resolution is W 2^-iterations.
    The Routh test resolves alpha finer than R eps: with 52 steps instead of 60, the median
    relative error on random 6x6 systems (against eigenvalues) was 100x larger. For repeated
    roots the Routh test near the boundary is ill-conditioned and alpha is good to ~eps^(1/k)
    relative, k the multiplicity (tests state the tolerance).

    Args:
      coeffs: (..., n + 1) real, descending powers.
      iterations: bisection steps (static).

    Returns:
      Hurwitz(stable, alpha).
    """
    coeffs = jnp.asarray(coeffs)
    stable, alpha = hurwitz_columns(list(jnp.moveaxis(coeffs, -1, 0)), iterations)
    return Hurwitz(stable=stable, alpha=alpha)


def hurwitz_columns(c: list[jax.Array], iterations: int = 60) -> tuple[jax.Array, jax.Array]:
    """`hurwitz` on the coefficients as a list of (...,) columns: (stable, alpha).

    Elementwise only, so it serves the batched arrays here and the per-lane vectors of the Pallas
    placement kernel (`placement.kernel`) alike.
    """
    n = len(c) - 1
    # monic, per-coefficient arrays: the loop body stays elementwise
    finite, R, columns = _monic_columns(c)
    stable = finite & _is_hurwitz_monic(columns)
    mean = columns[1] / n  # alpha <= -mean(Re s_i) = c_1 / (n c_0)
    lo = jnp.where(stable, 0.0, -R)
    hi = jnp.where(stable, mean, jnp.minimum(0.0, mean))

    def step(_, bounds):
        lo, hi = bounds  # invariant: p(s - lo) Hurwitz, p(s - hi) not
        mid = 0.5 * (lo + hi)
        ok = _is_hurwitz_monic(_taylor_shift_columns(columns, mid))
        return jnp.where(ok, mid, lo), jnp.where(ok, hi, mid)

    lo, hi = jax.lax.fori_loop(0, iterations, step, (lo, hi))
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
    root at s >= 0), the result is defined as w0 = 0 and zeta = +inf, with stable False.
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
    return Mode(w0=w0, zeta=zeta, stable=positive & (k_w > 0))


def eigfreq_damping(plant: Plant, model: str = "paper") -> Modes:
    """w0 and zeta of the attitude modes per axis, eqs. (13)-(14) (and (11) for z).

    Args:
      plant: the UAV (fields scalar or batched).
      model: "paper" uses J about the CM as (8) does; "exact" the pivot inertia J + m l^2 of the
        hinged body (PAPER_NOTES.md finding 2). The stiffness k - m g l is the same in both.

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
