"""Confidence intervals of a success probability and of a paired difference, from counts.

The device reduces each cell to counts (`envelope.summary`); these closed forms turn counts into
intervals on the host (vectorised over cells; scipy is not a runtime dependency, so the normal
and beta quantiles come from `jax.scipy.special`):

- Wilson score interval (Wilson 1927; Newcombe 1998a, method 3) of k successes in n:
      (p + z^2 / 2n -+ z sqrt(p (1 - p) / n + z^2 / 4n^2)) / (1 + z^2 / n),  p = k / n,
  z = Phi^-1(1 - alpha / 2). Good coverage near p = 0 and 1, where the Wald interval collapses.
- Clopper-Pearson (1934) exact interval: lo = B^-1(alpha/2; k, n - k + 1) (0 if k = 0),
  hi = B^-1(1 - alpha/2; k + 1, n - k) (1 if k = n), with B^-1 the beta quantile, found by
  bisection of the regularised incomplete beta function `jax.scipy.special.betainc` (60 halvings:
  below 1e-15 in p). Conservative: coverage >= 1 - alpha.
- Difference of two success probabilities on the same seeds (common random numbers make the
  outcomes paired): Newcombe's method 10 for paired data (Newcombe, Stat. Med. 17 (1998) 2635-2650),
  from the 2x2 table a (both succeed), b (A only), c (B only), d (neither), n = a + b + c + d:
      D = (b - c) / n,  (l2, u2), (l3, u3) the Wilson intervals of p_A = (a + b)/n, p_B = (a + c)/n,
      phi = (a d - b c) / sqrt((a + b)(c + d)(a + c)(b + d))  (0 where a margin is empty),
      lo = D - sqrt((p_A - l2)^2 - 2 phi (p_A - l2)(u3 - p_B) + (u3 - p_B)^2),
      hi = D + sqrt((u2 - p_A)^2 - 2 phi (u2 - p_A)(p_B - l3) + (p_B - l3)^2).
  With phi = 0 it is Newcombe's unpaired hybrid score interval (method 10 of 1998a); the positive
  correlation that common random numbers induce (phi > 0) narrows it.
"""

from __future__ import annotations

import numpy as np


def z_value(level: float) -> float:
    """z = Phi^-1(1 - alpha / 2) for a two-sided interval of confidence `level` (0 < level < 1)."""
    from jax.scipy.special import ndtri

    if not 0.0 < level < 1.0:
        raise ValueError(f"level: expected 0 < level < 1, found {level}")
    return float(ndtri(0.5 + 0.5 * level))


def wilson(k, n, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval (module docstring) of k successes in n trials, elementwise; NaN where n = 0."""
    k, n = np.asarray(k, np.float64), np.asarray(n, np.float64)
    z = z_value(level)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        den = 1.0 + z**2 / n
        mid = (p + z**2 / (2 * n)) / den
        half = z * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / den
    return np.clip(mid - half, 0.0, 1.0), np.clip(mid + half, 0.0, 1.0)


def beta_quantile(q, a, b, iterations: int = 60) -> np.ndarray:
    """x with I_x(a, b) = q (the Beta(a, b) quantile), by bisection of `jax.scipy.special.betainc`."""
    import jax.numpy as jnp

    # float64 where x64 is on (the package's default, `uavland_jax.runtime`), else float32 (~1e-7)
    q, a, b = (jnp.asarray(np.asarray(v, np.float64)) for v in (q, a, b))
    q, a, b = jnp.broadcast_arrays(q, a, b)
    return np.asarray(_bisect(q, a, b, iterations), np.float64)


def _bisect_impl(q, a, b, iterations):
    import jax
    import jax.numpy as jnp
    from jax.scipy.special import betainc

    def body(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        below = betainc(a, b, mid) < q
        return jnp.where(below, mid, lo), jnp.where(below, hi, mid)

    lo, hi = jax.lax.fori_loop(0, iterations, body, (jnp.zeros_like(q), jnp.ones_like(q)))
    return 0.5 * (lo + hi)


def _bisect(q, a, b, iterations):
    """The jitted bisection (one compile per shape, cached)."""
    import jax

    global _BISECT_JIT
    if _BISECT_JIT is None:
        _BISECT_JIT = jax.jit(_bisect_impl, static_argnums=3)
    return _BISECT_JIT(q, a, b, iterations)


_BISECT_JIT = None


def clopper_pearson(k, n, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Clopper-Pearson exact interval (module docstring), elementwise; NaN where n = 0."""
    k, n = np.asarray(k, np.float64), np.asarray(n, np.float64)
    k, n = np.broadcast_arrays(k, n)
    alpha = 1.0 - level
    safe = n > 0
    kk, nn = np.where(safe, k, 0.0), np.where(safe, n, 1.0)
    lo = np.where(kk > 0, beta_quantile(alpha / 2, np.maximum(kk, 1e-300), nn - kk + 1), 0.0)
    hi = np.where(kk < nn, beta_quantile(1 - alpha / 2, kk + 1, np.maximum(nn - kk, 1e-300)), 1.0)
    return np.where(safe, lo, np.nan), np.where(safe, hi, np.nan)


def newcombe_paired(a, b, c, d, level: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(D, lo, hi): the paired difference p_A - p_B and Newcombe's method-10 interval (module docstring)."""
    a, b, c, d = (np.asarray(v, np.float64) for v in (a, b, c, d))
    n = a + b + c + d
    with np.errstate(invalid="ignore", divide="ignore"):
        pa, pb = (a + b) / n, (a + c) / n
        l2, u2 = wilson(a + b, n, level)
        l3, u3 = wilson(a + c, n, level)
        den = np.sqrt((a + b) * (c + d) * (a + c) * (b + d))
        phi = np.where(den > 0, (a * d - b * c) / np.where(den > 0, den, 1.0), 0.0)
        D = (b - c) / n
        lo = D - np.sqrt(np.maximum((pa - l2) ** 2 - 2 * phi * (pa - l2) * (u3 - pb) + (u3 - pb) ** 2, 0.0))
        hi = D + np.sqrt(np.maximum((u2 - pa) ** 2 - 2 * phi * (u2 - pa) * (pb - l3) + (pb - l3) ** 2, 0.0))
    return D, np.clip(lo, -1.0, 1.0), np.clip(hi, -1.0, 1.0)


__all__ = ["beta_quantile", "clopper_pearson", "newcombe_paired", "wilson", "z_value"]
