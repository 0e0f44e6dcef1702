"""On-device summaries of envelope rollouts: per cell, over its seeds, counts and distributions.

A chunk of cells x seeds is judged in one call (`levels`); `cell_summary` reduces it on the device
to, per cell: the number of rollouts n, the successes k, the count of each failure `Reason`, the
dominant failure reason (most frequent among the failures; ties to the lower code; 0 if none
failed), the worst seed (a failed seed first, the earliest failure among them; else the seed
closest to a limit, by the largest metric / limit ratio), and per metric the mean, the finite
count and the quantiles over the finite values (NaN where none: rel_speed of a cell without a
completed run). `pair_counts` gives the paired 2x2 table of two cases on the same seeds. What
leaves the device is of the size of the cells, not of the rollouts.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from uavland_jax.envelope.criterion import LIMIT_METRICS, METRICS, N_REASONS, Criterion, Verdict


def cell_summary(v: Verdict, criterion: Criterion, quantiles: tuple[float, ...]) -> dict[str, jax.Array]:
    """Per-cell reductions of verdicts with leading axes (C, N) (module docstring).

    Returns name -> (C,) array, (C, R) for `reasons` and (C, Q) for `q_<metric>`.
    """
    n = v.success.shape[1]
    out = {"n": jnp.full(v.success.shape[:1], n, jnp.int32), "k": jnp.sum(v.success, axis=1).astype(jnp.int32)}
    reasons = jnp.sum(jax.nn.one_hot(v.reason, N_REASONS, dtype=jnp.int32), axis=1)
    out["reasons"] = reasons
    failures = reasons.at[:, 0].set(-1)
    out["dominant"] = jnp.where(jnp.sum(reasons[:, 1:], axis=1) > 0, jnp.argmax(failures, axis=1), 0).astype(jnp.int32)
    limit = criterion.stacked()
    ratio = jnp.stack([getattr(v, m) for m in LIMIT_METRICS], axis=-1) / limit
    closeness = jnp.max(jnp.where(jnp.isfinite(ratio), ratio, 0.0), axis=-1)
    t_fail = jnp.where(jnp.isfinite(v.t_fail), v.t_fail, 0.0)
    badness = jnp.where(v.success, closeness, 1e6 - t_fail)
    out["worst_seed"] = jnp.argmax(badness, axis=1).astype(jnp.int32)
    q = jnp.asarray(quantiles, jnp.float64) if quantiles else None
    for m in METRICS:
        x = getattr(v, m).astype(jnp.float64)
        finite = jnp.isfinite(x)
        cnt = jnp.sum(finite, axis=1)
        out[f"count_{m}"] = cnt.astype(jnp.int32)
        out[f"mean_{m}"] = jnp.where(cnt > 0, jnp.sum(jnp.where(finite, x, 0.0), axis=1) / jnp.maximum(cnt, 1), jnp.nan)
        if q is not None:
            out[f"q_{m}"] = jnp.nanquantile(jnp.where(finite, x, jnp.nan), q, axis=1).T
    return out


def pair_counts(success_a: jax.Array, success_b: jax.Array) -> dict[str, jax.Array]:
    """The paired 2x2 table per cell of two cases on the same seeds, (C, N) bools each -> (C,) counts:
    a both succeed, b only A, c only B, d neither."""
    sa, sb = success_a, success_b
    f = lambda x: jnp.sum(x, axis=1).astype(jnp.int32)  # noqa: E731
    return {"a": f(sa & sb), "b": f(sa & ~sb), "c": f(~sa & sb), "d": f(~sa & ~sb)}


__all__ = ["cell_summary", "pair_counts"]
