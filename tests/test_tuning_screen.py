"""Screen-then-refine tuning: the screen's points, its budget, the starts it picks, determinism, and
the property that the tuned result is never worse than the best screened point."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax import Plant, Scenario
from uavland_jax.tuning import (
    Bounds,
    Parametrization,
    Problem,
    Schedule,
    TunerSettings,
    best_indices,
    flatten,
    screen_points,
    tune,
)
from uavland_jax.tuning.study import value_batch

# One set-point, 0.4 s at dt 1e-2 (40 RK4 steps): the gradient path of the full experiment at a
# compile time of seconds; model-free tied x/y has 6 parameters.
PLANT = Plant.ardrone()
FLOWN = jax.tree.map(lambda a: a[None], PLANT)
SCENARIO = Scenario.default(setpoints=[[0.75, 0.05, 0.55]])
PROBLEM = Problem(param=Parametrization.create("model_free", tie_xy=True, bounds=Bounds(sigma=(1.0, 8.0))),
                  schedule=Schedule(segment_time=0.4, dt=1e-2, settle_width=5e-3, beta=5.0))
# 3 starts x 8 iterations = 24 rollouts; half of them screen (12 points), 4 iterations refine
SETTINGS = TunerSettings(learning_rate=0.2, iters=8, patience=8, strategy="screen", screen_fraction=0.5)
STARTS = 3


@functools.cache
def _tuned(seed: int):
    return tune(PROBLEM, PLANT, FLOWN, SCENARIO, SETTINGS, STARTS, jax.random.PRNGKey(seed))


@pytest.mark.parametrize("sampler", ["sobol", "uniform"])
def test_screen_points_in_the_box_and_deterministic(sampler):
    param = Parametrization.create("decoupling")
    a = screen_points(param, 64, jax.random.PRNGKey(3), sampler)
    b = screen_points(param, 64, jax.random.PRNGKey(3), sampler)
    c = screen_points(param, 64, jax.random.PRNGKey(4), sampler)
    np.testing.assert_array_equal(flatten(a), flatten(b))
    assert not np.allclose(flatten(a), flatten(c))
    assert flatten(a).shape == (64, param.size)
    b_ = param.bounds
    for ax, lam in param.poles(a).items():
        lam = np.asarray(lam)
        real = lam[..., 2:] if ax in ("x", "y") else lam  # slot 0 of x and y is the (w0, zeta) pair
        assert np.all((-real.real > b_.sigma[0]) & (-real.real < b_.sigma[1])), ax
    if sampler == "uniform":  # exactly the draws of random search
        np.testing.assert_array_equal(flatten(a), flatten(param.sample(jax.random.PRNGKey(3), (64,))))


def test_from_unit_places_each_coordinate_in_its_bounds():
    param = Parametrization.create("coupled", axes=("z",), bounds=Bounds(sigma=(0.5, 20.0)))
    u = jnp.array([[0.25, 0.5, 0.75]])
    # real slot: lam = -(lo + (hi - lo) u); logit round trip to 1e-12 relative (see test_tuning_parametrize)
    np.testing.assert_allclose(-np.asarray(param.poles(param.from_unit(u))["z"]).real,
                               [[0.5 + 19.5 * 0.25, 0.5 + 19.5 * 0.5, 0.5 + 19.5 * 0.75]], rtol=1e-12)


def test_best_indices_ranks_non_finite_last():
    np.testing.assert_array_equal(best_indices(np.array([3.0, np.nan, 1.0, np.inf, 2.0]), 4), [2, 4, 0, 1])


def test_screen_budget_counted_and_starts_from_the_best_screened():
    res = _tuned(0)
    n = SETTINGS.screen_size(STARTS)
    assert n == 12 and SETTINGS.refine_iters(STARTS) == 4
    assert res.screen_values.shape == (n,)
    h = res.history
    assert h["iter"].max() <= 3  # 8 iterations less ceil(12 / 3) = 4 spent on the screen
    adam_evals = int(h.groupby("start")["evals"].max().sum())
    assert res.evals == n + adam_evals <= STARTS * SETTINGS.iters
    first = h[h["iter"] == 0].sort_values("start")
    # start 0 is the paper's poles; starts 1, 2 the two best screened points (their first
    # evaluation is of the start point itself; value_and_grad against the vmapped forward pass:
    # the same arithmetic up to the order of operations, 1e-12 relative)
    paper = float(value_batch(PROBLEM, PLANT, FLOWN, SCENARIO,
                              jax.tree.map(lambda a: a[None], PROBLEM.param.paper_theta()))[0])
    best = np.sort(res.screen_values)[:2]
    np.testing.assert_allclose(first["value"].to_numpy(), [paper, *best], rtol=1e-12)


def test_screen_then_refine_is_deterministic_with_a_seed():
    # the second call reuses the first one's compiled update (study._tuner): also checked here
    a = _tuned(0)
    b = tune(PROBLEM, PLANT, FLOWN, SCENARIO, SETTINGS, STARTS, jax.random.PRNGKey(0))
    c = _tuned(1)
    assert b.compile_s < 0.5 * a.compile_s
    np.testing.assert_array_equal(a.screen_values, b.screen_values)
    assert a.value == b.value and a.start == b.start
    np.testing.assert_array_equal(flatten(a.theta), flatten(b.theta))
    assert not np.array_equal(a.screen_values, c.screen_values)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_never_worse_than_its_own_screen(seed):
    """By construction: the best screened point is a start and the result is the best of both
    phases (the seeds share one compiled update, so they cost a screen and a few steps each)."""
    res = _tuned(seed)
    assert res.value <= np.min(res.screen_values)
    assert np.isfinite(res.value)


def test_settings_validation():
    for kw, match in [(dict(strategy="grid"), "strategy"), (dict(screen_fraction=0.0), "screen_fraction"),
                      (dict(screen_fraction=1.0), "screen_fraction"), (dict(screen_sampler="halton"), "sampler")]:
        with pytest.raises(ValueError, match=match):
            TunerSettings(**kw)
    with pytest.raises(ValueError, match="fewer than the 4 starts"):
        TunerSettings(iters=10, screen_fraction=0.05).check_budget(4)
    with pytest.raises(ValueError, match="no iteration"):
        TunerSettings(iters=10, screen_fraction=0.95).check_budget(4)
    TunerSettings(strategy="starts", iters=1).check_budget(4)  # no screen, no budget to split
