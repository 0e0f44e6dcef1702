"""Risk measures over a batch of Monte Carlo seeds: the mean and the conditional value at risk.

For N equally likely outcomes x_1..x_N of a cost (one per disturbance seed) and a level alpha in
[0, 1), CVaR_alpha is the mean of the worst (1 - alpha) fraction of them (Rockafellar and Uryasev,
"Optimization of conditional value-at-risk", J. Risk 2(3), 2000, eq. (10) for a discrete
distribution):

    CVaR_alpha(x) = min_t  t + sum_i max(x_i - t, 0) / ((1 - alpha) N)
                  = (1 / k) (y_1 + ... + y_floor(k) + (k - floor(k)) y_(floor(k)+1)),

with k = (1 - alpha) N and y the outcomes sorted worst first (the second form is the sorted tail
mean, computed here; the tests check it against the first). It is piecewise linear in x, so its
gradient (through `jnp.sort`) weights the tail outcomes and is zero on the others: robust tuning
pushes on the worst seeds.

| measure       | value                                          |
| ------------- | ---------------------------------------------- |
| "mean"        | mean_i x_i                                     |
| "mean_cvar"   | mean_i x_i + weight CVaR_alpha(x)              |
| "cvar"        | CVaR_alpha(x)                                  |
| "landing"     | mean_i x_i, x_i the soft failure probability of seed i (`tuning.landing`) |
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

RISKS = ("mean", "mean_cvar", "cvar", "landing")


def tail_weights(n: int, alpha: float) -> jax.Array:
    """(n,) weights of the outcomes sorted worst first whose dot product is CVaR_alpha (they sum to 1)."""
    if not 0.0 <= alpha < 1.0:
        raise ValueError(f"alpha: expected 0 <= alpha < 1, found {alpha}")
    k = (1.0 - alpha) * n
    i = jnp.arange(n, dtype=jnp.float64)
    return jnp.clip(k - i, 0.0, 1.0) / k


def cvar(x: jax.Array, alpha: float, axis: int = -1) -> jax.Array:
    """CVaR_alpha of the outcomes along `axis` (module docstring): the mean of the worst 1 - alpha.

    Args:
      x: (..., N, ...) costs, larger is worse.
      alpha: level in [0, 1); 0 gives the mean, (N - 1) / N the maximum.
      axis: the outcome axis.

    Returns:
      x with `axis` reduced.
    """
    x = jnp.moveaxis(x, axis, -1)
    worst_first = -jnp.sort(-x, axis=-1)
    return worst_first @ tail_weights(x.shape[-1], alpha).astype(x.dtype)


def risk(x: jax.Array, measure: str = "mean", alpha: float = 0.9, weight: float = 1.0, axis: int = -1) -> jax.Array:
    """The risk `measure` of the outcomes along `axis` (module table)."""
    if measure in ("mean", "landing"):
        return jnp.mean(x, axis=axis)
    if measure == "mean_cvar":
        return jnp.mean(x, axis=axis) + weight * cvar(x, alpha, axis)
    if measure == "cvar":
        return cvar(x, alpha, axis)
    raise ValueError(f"risk: expected one of {RISKS}, found {measure!r}")


__all__ = ["RISKS", "cvar", "risk", "tail_weights"]
