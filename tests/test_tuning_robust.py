"""Robust tuning in an environment: CVaR against a direct computation, the Monte Carlo seeds of
training and of the fresh re-evaluation, the `[environment]` table of tuning configs, and the
objective over seeds reduced by the risk measure."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax.tuning import ConfigError, cvar, evaluate, load_config, parse_config, risk, seed_ranges


def _cvar_rockafellar_uryasev(x: np.ndarray, alpha: float) -> float:
    """min_t t + E[(x - t)+] / (1 - alpha) (Rockafellar and Uryasev 2000): the objective is convex
    and piecewise linear in t with its kinks at the samples, so the minimum is at one of them."""
    return min(t + np.mean(np.maximum(x - t, 0.0)) / (1.0 - alpha) for t in x)


# k = (1 - alpha) n whole (8, 0.5), fractional (13, 0.8: 2.6 samples), below one sample (9, 0.99)
@pytest.mark.parametrize("n, alpha", [(1, 0.0), (8, 0.5), (13, 0.8), (50, 0.95), (9, 0.99)])
def test_cvar_against_the_minimisation_form(n, alpha):
    x = np.random.default_rng(n).normal(size=(3, n)) * 2.0 + 1.0
    got = np.asarray(cvar(jnp.asarray(x), alpha))
    want = [_cvar_rockafellar_uryasev(row, alpha) for row in x]
    # both are exact for the discrete distribution; they differ by the rounding of a few sums
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(risk(jnp.asarray(x), "mean_cvar", alpha, 0.5)),
                               x.mean(axis=1) + 0.5 * np.asarray(want), rtol=1e-12)


def test_cvar_limits_and_gradient():
    x = jnp.asarray([3.0, -1.0, 2.0, 7.0, 0.5])
    np.testing.assert_allclose(cvar(x, 0.0), np.mean(np.asarray(x)), rtol=1e-15)  # alpha = 0: the mean
    np.testing.assert_allclose(cvar(x, 0.8), 7.0, rtol=1e-15)  # the worst 1/5: the maximum
    # the worst 40 % of 5 samples: the two largest; the gradient weighs them 1/2 each, the others 0
    np.testing.assert_allclose(jax.grad(lambda v: cvar(v, 0.6))(x), [0.5, 0, 0, 0.5, 0], atol=1e-15)
    with pytest.raises(ValueError, match="alpha"):
        cvar(x, 1.0)


def test_fresh_seeds_are_disjoint_from_the_training_seeds():
    cfg = load_config("tunes/robust_moderate.toml")
    train, fresh = np.asarray(cfg.train_seeds()), np.asarray(cfg.fresh_seeds())
    assert len(train) == cfg.environment.seeds and len(fresh) == cfg.environment.fresh_seeds
    assert not set(train.tolist()) & set(fresh.tolist())
    assert train[0] == cfg.environment.config().seed  # the environment's seed starts the range
    for base, n, m in [(0, 1, 1), (5, 8, 16), (2**20, 3, 100)]:
        a, b = seed_ranges(base, n, m)
        assert len(np.unique(np.r_[a, b])) == n + m and a.min() == base


def test_environment_table_of_a_tuning_config():
    cfg = load_config("tunes/robust_moderate.toml")
    env_cfg = cfg.environment.config()
    assert env_cfg.deck.sea.Hs == 1.9 and env_cfg.wind.speed == 8.0  # environments/moderate.toml
    # 10 ticks of latency at eval.dt = 1 ms are one tick of the objective's 10 ms step
    assert cfg.build_environment(cfg.objective.dt).sensing.latency == 1
    assert cfg.build_environment(cfg.eval.dt).sensing.latency == 10
    base = {"name": "x", "controller": "model_free", "environment": {"wind": {"speed": 4.0}, "seeds": 4}}
    inline = parse_config(base)
    assert inline.environment.config().wind.speed == 4.0 and inline.problem().risk == "mean"
    swept = parse_config({**base, "environment": {"wind": {"speed": {"values": [2.0, 6.0]}}}})
    assert swept.swept() and list(swept.space_points()["env.wind.speed"]) == [2.0, 6.0]
    with pytest.raises(ConfigError, match="wind"):
        parse_config({**base, "environment": {"wind": {"sped": 4.0}}})
    with pytest.raises(ConfigError, match="risk"):
        parse_config({**base, "objective": {"risk": "worst"}})


def test_objective_over_seeds_is_the_risk_of_the_per_seed_objectives():
    """Three seeds of measurement noise (the cheapest random part to compile: no deck, no wind),
    forward only: the seeds realise different noise, and the value is the risk measure of the
    per-seed outcomes."""
    cfg = parse_config({
        "name": "x", "controller": "model_free", "seed": 0,
        "scenario": {"setpoints": [[0.75, 0.05, 0.55]]},
        "environment": {"seeds": 3, "sensing": {"noise": {"position": 0.002, "angle_deg": 0.2}}},
        "objective": {"segment_time": 1.0, "dt": 0.01, "risk": "cvar", "cvar_alpha": 0.5},
        "optimizer": {"strategy": "starts"}})
    problem = cfg.problem()
    plant = cfg.nominal_plant()
    env = cfg.build_environment(cfg.objective.dt)
    ev = evaluate(problem, problem.param.paper_theta(), plant, jax.tree.map(lambda a: a[None], plant),
                  cfg.make_scenario(), env, cfg.train_seeds())
    outcomes = np.asarray(ev.outcomes)[0]
    assert outcomes.shape == (3,) and np.ptp(outcomes) > 0
    np.testing.assert_allclose(float(ev.value), _cvar_rockafellar_uryasev(outcomes, 0.5), rtol=1e-12)
