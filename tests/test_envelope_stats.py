"""Envelope statistics and criterion without rollouts: intervals against closed forms and scipy,
the on-device cell summary against a direct count, and the first broken limit on synthetic data."""

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from scipy.stats import beta, norm

from uavland_jax.envelope import (
    Criterion,
    Reason,
    Verdict,
    cell_summary,
    clopper_pearson,
    judge,
    newcombe_paired,
    wilson,
)
from uavland_jax.envelope.criterion import LIMIT_METRICS

K = np.array([0, 1, 3, 10, 19, 20, 0, 7, 50])
N = np.array([20, 20, 20, 20, 20, 20, 1, 7, 200])


def _wilson_by_hand(k, n, level):
    # Wilson (1927) as printed: centre and half-width, written out independently of stats.wilson
    z = norm.ppf(0.5 + level / 2)
    p = k / n
    c = (2 * n * p + z * z) / (2 * (n + z * z))
    h = z * np.sqrt(z * z + 4 * n * p * (1 - p)) / (2 * (n + z * z))
    return c - h, c + h


@pytest.mark.parametrize("level", [0.9, 0.95, 0.99])
def test_wilson_equals_the_closed_form(level):
    lo, hi = wilson(K, N, level)
    rlo, rhi = _wilson_by_hand(K.astype(float), N.astype(float), level)
    # the same formula rearranged: rounding only
    np.testing.assert_allclose(lo, np.clip(rlo, 0, 1), atol=1e-12)
    np.testing.assert_allclose(hi, np.clip(rhi, 0, 1), atol=1e-12)


@pytest.mark.parametrize("level", [0.9, 0.95])
def test_clopper_pearson_equals_scipy_beta(level):
    lo, hi = clopper_pearson(K, N, level)
    a = 1 - level
    rlo = np.where(K > 0, beta.ppf(a / 2, np.maximum(K, 1), N - K + 1), 0.0)
    rhi = np.where(K < N, beta.ppf(1 - a / 2, K + 1, np.maximum(N - K, 1)), 1.0)
    # 60 bisection halvings of betainc: ~1e-15 in p, plus betainc's own ~1e-13
    np.testing.assert_allclose(lo, rlo, atol=1e-10)
    np.testing.assert_allclose(hi, rhi, atol=1e-10)


def test_newcombe_paired_reduces_to_the_unpaired_hybrid_score_when_uncorrelated():
    # phi = 0 exactly when a d = b c: then method 10 is the unpaired hybrid score interval,
    # D -+ sqrt((p1 - l1)^2 + (u2 - p2)^2) / sqrt((u1 - p1)^2 + (p2 - l2)^2)
    a, b, c, d = 12, 6, 4, 2  # a d = b c = 24
    n = a + b + c + d
    D, lo, hi = newcombe_paired(a, b, c, d)
    p1, p2 = (a + b) / n, (a + c) / n
    l1, u1 = _wilson_by_hand(a + b, n, 0.95)
    l2, u2 = _wilson_by_hand(a + c, n, 0.95)
    assert D == pytest.approx((b - c) / n, abs=1e-15)
    assert lo == pytest.approx(p1 - p2 - np.hypot(p1 - l1, u2 - p2), abs=1e-12)
    assert hi == pytest.approx(p1 - p2 + np.hypot(u1 - p1, p2 - l2), abs=1e-12)


def test_newcombe_paired_covers_the_difference():
    # Monte Carlo coverage on correlated pairs (common random numbers): 2000 tables of n = 60 pairs;
    # method 10's coverage is ~0.95 (Newcombe 1998); 3 sigma of 2000 draws is 0.015
    rng = np.random.default_rng(0)
    n, reps = 60, 2000
    u = rng.random((reps, n))
    sa, sb = u < 0.7, u < 0.55  # strongly correlated, p_A - p_B = 0.15
    a = np.sum(sa & sb, 1)
    b = np.sum(sa & ~sb, 1)
    c = np.sum(~sa & sb, 1)
    d = np.sum(~sa & ~sb, 1)
    _, lo, hi = newcombe_paired(a, b, c, d)
    cover = np.mean((lo <= 0.15) & (0.15 <= hi))
    assert cover > 0.93
    # and the pairing narrows the interval against phi = 0 (the unpaired form)
    _, lo0, hi0 = newcombe_paired(a + 0.0, b, c, d)
    assert np.all(hi - lo <= hi0 - lo0 + 1e-12)


def _synthetic(rng, C, S):
    status = rng.choice([0, 0, 0, 1, 2], (C, S)).astype(np.int32)
    reason = np.where(status > 0, status, rng.choice([0, 0, 4, 5, 6, 7, 8], (C, S))).astype(np.int32)
    f = {name: rng.random((C, S)) for name in Verdict._fields}
    f["rel_speed"] = np.where(rng.random((C, S)) < 0.2, np.nan, f["rel_speed"])
    f["success"] = reason == 0
    f["reason"] = reason
    f["status"] = status
    f["t_fail"] = np.where(reason == 0, np.nan, f["t_fail"])
    return Verdict(**{k: jnp.asarray(v) for k, v in f.items()}), f


def test_cell_summary_equals_a_direct_count():
    rng = np.random.default_rng(1)
    v, f = _synthetic(rng, 5, 37)
    q = (0.05, 0.5, 0.95)
    s = jax.jit(lambda v: cell_summary(v, Criterion.create(max_tilt_deg=0.5), q))(v)
    np.testing.assert_array_equal(np.asarray(s["k"]), f["success"].sum(1))
    for r in range(9):
        np.testing.assert_array_equal(np.asarray(s["reasons"])[:, r], (f["reason"] == r).sum(1))
    for c in range(5):
        fails = f["reason"][c][f["reason"][c] > 0]
        counts = np.bincount(fails, minlength=9)
        assert int(s["dominant"][c]) == (int(np.argmax(counts)) if len(fails) else 0)
    x = f["rel_speed"]
    np.testing.assert_allclose(np.asarray(s["mean_rel_speed"]), np.nanmean(x, 1), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(s["q_rel_speed"]), np.nanquantile(x, q, axis=1).T, rtol=1e-12)
    np.testing.assert_array_equal(np.asarray(s["count_rel_speed"]), np.isfinite(x).sum(1))


def _j(status, t_end, metrics, t_breach, **limits):
    out = judge(jnp.asarray(status, jnp.int32), jnp.asarray(t_end), jnp.asarray(metrics, jnp.float64),
                jnp.asarray(t_breach, jnp.float64), Criterion.create(**limits))
    return bool(out[0]), int(out[1]), float(out[2])


INF = np.inf


@pytest.mark.parametrize("status, metrics, t_breach, limits, expected", [
    # completed inside every limit
    (0, [5, 0.1, 0.5, 0.0, 0.2], [INF] * 5, dict(max_tilt_deg=10, max_path_dev=0.2), (True, 0, np.nan)),
    # two limits broken: the earlier one is the reason
    (0, [12, 0.3, 0.5, 0.0, 0.2], [3.0, 2.0, INF, INF, INF], dict(max_tilt_deg=10, max_path_dev=0.2),
     (False, int(Reason.PATH_DEVIATION), 2.0)),
    # a limit broken before a timeout wins; after it (not in the window) it is not broken
    (1, [12, 0.1, 0.5, 0.0, np.nan], [3.0, INF, INF, INF, INF], dict(max_tilt_deg=10), (False, 4, 3.0)),
    (1, [5, 0.1, 0.5, 0.0, np.nan], [INF] * 5, dict(max_tilt_deg=10), (False, 1, 8.0)),
    # a tie at the same step goes to the user limit; rel_speed is judged at completion
    (0, [5, 0.1, 0.5, 0.0, 0.7], [INF, INF, INF, INF, 8.0], dict(max_rel_speed=0.5), (False, 8, 8.0)),
    (2, [80, 0.1, 0.5, 0.0, np.nan], [INF] * 5, dict(max_rel_speed=0.5), (False, 2, 8.0)),
])
def test_judge_reports_the_first_broken_limit(status, metrics, t_breach, limits, expected):
    ok, reason, t = _j(status, 8.0, metrics, t_breach, **limits)
    assert (ok, reason) == expected[:2]
    assert (np.isnan(t) and np.isnan(expected[2])) or t == expected[2]


def test_criterion_rejects_bad_limits():
    with pytest.raises(ValueError, match="max_tilt_deg: expected a limit > 0"):
        Criterion.create(max_tilt_deg=0.0)
    with pytest.raises(ValueError, match="expected fields among"):
        Criterion.create(tilt=1.0)
    assert len(LIMIT_METRICS) == 5


def test_the_finding_names_every_case_that_ties_for_the_largest_envelope():
    from uavland_jax.report.envelope import finding

    def table(counts):
        return pd.DataFrame({"case": [f"c{i}" for i in range(len(counts))], "success": [0.5] * len(counts),
                             "cells p>=0.8": [f"{k} / 4" for k in counts]})

    assert finding(table([1, 3, 2]), 0.8).startswith("largest envelope at p >= 0.8: c1 (3 / 4 cells);")
    assert finding(table([3, 1, 3]), 0.8).startswith("largest envelope at p >= 0.8, tied: c0, c2 (3 / 4 cells each);")
    assert finding(table([2, 2]), 0.8).startswith("every case has the same number of cells at p >= 0.8 (2 / 4);")
    assert "c1 50 % (2 / 4 cells)" in finding(table([2, 2]), 0.8)
