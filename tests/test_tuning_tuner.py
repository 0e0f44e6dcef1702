"""The tuner: init/update on closed-form problems, loop == vmap == jit, early stopping, and the
whole `uavland tune` pipeline decreasing the real objective on a small problem."""

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from uavland_jax.cli import app
from uavland_jax.tuning import TunerSettings, make_tuner, run


def _quadratic(theta):
    x = theta["x"]
    value = jnp.sum((x - jnp.array([1.0, -2.0])) ** 2 * jnp.array([1.0, 10.0]))
    return value, {"x0": x[0]}


@pytest.mark.parametrize("optimizer", ["adam", "lbfgs"])
def test_tuner_minimises_a_quadratic(optimizer):
    settings = TunerSettings(optimizer=optimizer, learning_rate=0.1 if optimizer == "adam" else None,
                             iters=300, patience=300)
    tuner = make_tuner(_quadratic, settings)
    theta0 = {"x": jnp.array([[0.0, 0.0], [3.0, 3.0]])}
    state, logs = run(tuner, theta0, settings.iters)
    # Adam at lr 0.1 reaches ~1e-3 of the minimiser in 300 steps; L-BFGS is exact to round-off
    tol = 2e-2 if optimizer == "adam" else 1e-6
    np.testing.assert_allclose(state.best_theta["x"], [[1.0, -2.0]] * 2, atol=tol)
    best = np.stack([lg.best_value for lg in logs])
    assert np.all(np.diff(best, axis=0) <= 0)  # the best value never gets worse
    if optimizer == "lbfgs":
        assert np.all(state.evals > len(logs))  # line-search evaluations are counted


def test_update_loop_equals_vmap_equals_jit():
    tuner = make_tuner(_quadratic, TunerSettings(iters=5))
    theta0 = {"x": jnp.array([[0.0, 0.0], [3.0, 3.0], [-1.0, 2.0]])}
    sv = jax.vmap(tuner.init)(theta0)
    sj = jax.jit(jax.vmap(tuner.init))(theta0)
    loop = [tuner.init({"x": theta0["x"][i]}) for i in range(3)]
    for _ in range(2):
        sv, _ = jax.vmap(tuner.update)(sv)
        sj, _ = jax.jit(jax.vmap(tuner.update))(sj)
        loop = [tuner.update(s)[0] for s in loop]
    stacked = jnp.stack([s.theta["x"] for s in loop])
    np.testing.assert_allclose(sv.theta["x"], stacked, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(sj.theta["x"], stacked, rtol=1e-14, atol=1e-15)


def test_non_finite_gradients_are_skipped_then_stop():
    def fun(theta):
        x = theta["x"]
        return jnp.where(x[0] > 0.5, jnp.nan, jnp.sum(x**2 - x)), {}  # NaN value, finite gradient

    settings = TunerSettings(learning_rate=1.0, clip_norm=1e3, iters=50, patience=50, max_consecutive_errors=3)
    state, logs = run(make_tuner(fun, settings), {"x": jnp.array([[0.4, 0.0]])}, 50)
    assert np.isfinite(state.best_value).all()
    assert not all(bool(lg.finite[0]) for lg in logs)
    assert len(logs) < 50 and bool(logs[-1].done[0])  # stopped after 3 non-finite steps in a row


def test_early_stopping_by_patience():
    settings = TunerSettings(learning_rate=1e-12, iters=100, patience=4)
    state, logs = run(make_tuner(_quadratic, settings), {"x": jnp.array([[0.0, 0.0]])}, 100)
    assert len(logs) == 5  # first evaluation improves on inf, then 4 stalls
    assert int(state.step[0]) == 5


TINY = """
name = "tiny"
controller = "model_free"
model = "paper"
seed = 1
[scenario]
setpoints = [[0.75, 0.05, 0.55], [0.7, 0.1, 0.5]]
[poles]
sigma = [1.0, 8.0]
[objective]
segment_time = 0.8
dt = 0.01
settle_width = 0.005
[optimizer]
learning_rate = 0.2
iters = 8
starts = 2
strategy = "screen"
screen_fraction = 0.25      # 4 screened points of the 2 x 8 budget; 6 iterations refine
[eval]
dt = 0.01
timeout = 2.0
"""


def test_cli_tune_decreases_the_objective(tmp_path):
    """Model-free (the cheapest gradient to compile), the paper's poles and the best screened point."""
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "out"
    result = CliRunner().invoke(app, ["tune", str(cfg), "--out", str(out)])
    assert result.exit_code == 0, result.output
    for name in ("tuned.json", "history.parquet", "evaluation.parquet", "evaluation.md", "convergence.png"):
        assert os.path.getsize(out / name) > 0, name
    h = pd.read_parquet(out / "history.parquet")
    assert set(h["start"]) == {0, 1} and h["iter"].max() == 5
    for r, g in h.groupby("start"):
        g = g.sort_values("iter")
        assert g["best_value"].iloc[-1] < g["value"].iloc[0], f"start {r} did not decrease"
    summary = json.loads((out / "tuned.json").read_text())
    assert summary["objective_tuned"] < summary["objective_paper"]
    assert summary["screen_evals"] == 4 and summary["evals"] <= 2 * 8
    assert summary["objective_tuned"] <= summary["objective_best_screened"]
    assert set(summary["tuned_poles"]) == {"x", "y", "z"}
    ev = pd.read_parquet(out / "evaluation.parquet")
    assert list(ev["poles"]) == ["paper", "tuned"]


def test_cli_tune_rejects_a_bad_config(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('name = "x"\ncontroller = "coupled"\nbogus = 1\n')
    result = CliRunner().invoke(app, ["tune", str(cfg)])
    assert result.exit_code == 2
    assert "bogus" in result.output
