"""Tuning for landing (`tuning.landing`): the soft success against the hard landing criterion of
`envelope.criterion` as the temperature goes to zero, its gradient through the scheduled rollout
against a central finite difference, and the `risk = "landing"` config."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax.envelope.criterion import LIMIT_FIELDS, Criterion, judge
from uavland_jax.tuning import ConfigError, evaluate, parse_config
from uavland_jax.tuning.landing import Landing, soft_success_of

# Stored rollouts: the paper's model-free poles in environments/moderate.toml, fresh seeds 8..15
# of tunes/robust_landing_moderate.toml, event rollout at 1 kHz (envelope.levels.evaluate_seeds,
# no limits), rounded as printed. Columns: status, peak_tilt [deg], max_path_dev [m],
# torque_frac [-], sat_time [s], rel_speed [m/s] (NaN: did not complete).
STORED = np.array([
    [0, 34.774, 0.02, 1.839, 0.416, 0.311],
    [2, 74.821, 0.02, 4.115, 0.891, np.nan],
    [0, 14.265, 0.02, 0.666, 0.000, 0.185],
    [0, 11.423, 0.02, 0.498, 0.000, 0.275],
    [0, 38.678, 0.02, 2.125, 0.469, 0.420],
    [0, 19.666, 0.02, 0.871, 0.000, 0.412],
    [2, 74.999, 0.02, 4.190, 0.581, np.nan],
    [0, 22.309, 0.02, 1.019, 0.243, 0.077],
])

# limit sets that split the stored rollouts by different first failures (tilt, saturation time,
# torque fraction, relative speed) and one that every completed rollout passes
CRITERIA = [
    {"max_tilt_deg": 25.0, "max_path_dev": 0.1, "max_torque_frac": 1.5, "max_sat_time": 0.2, "max_rel_speed": 0.5},
    {"max_tilt_deg": 40.0, "max_torque_frac": 0.9, "max_rel_speed": 0.3},
    {"max_sat_time": 0.45},
    {"max_tilt_deg": 80.0},
]


@pytest.mark.parametrize("limits", CRITERIA)
def test_soft_success_tends_to_the_criterions_verdict(limits):
    """As tau -> 0 the soft success of each stored rollout is the hard criterion's verdict
    (`envelope.criterion.judge`), and it gets closer as tau falls."""
    criterion = Criterion.create(**limits)
    landing = Landing.from_criterion(criterion)
    status = jnp.asarray(STORED[:, 0], jnp.int32)
    metrics = jnp.asarray(STORED[:, 1:])
    hard = np.array([bool(judge(status[i], jnp.asarray(10.0), metrics[i], jnp.full(5, jnp.inf), criterion)[0])
                     for i in range(len(STORED))])
    assert 0 < hard.sum() < len(hard)  # each case lands some stored rollouts and fails others
    completed = (STORED[:, 0] == 0).astype(float)[:, None]  # one set-point reached, or not
    errors = []
    for tau in (0.3, 0.03, 1e-3):
        soft = np.asarray(soft_success_of(metrics, jnp.asarray(completed), jnp.zeros(len(STORED)), landing.limits, tau))
        assert np.all((soft >= 0) & (soft <= 1))
        errors.append(np.max(np.abs(soft - hard)))
    # the smallest relative margin of any stored metric to these limits is 0.032 (torque 0.871 vs
    # 0.9), so at tau = 1e-3 every sigmoid is within exp(-32) ~ 1e-14 of its indicator
    assert errors[-1] < 1e-12, errors
    assert errors[0] >= errors[1] >= errors[2]


def test_landing_settings_keep_the_criterions_limits():
    c = Criterion.create(max_tilt_deg=12.0, max_rel_speed=0.4)
    landing = Landing.from_criterion(c, temperature=0.05)
    assert landing.limits == (12.0, np.inf, np.inf, np.inf, 0.4)
    back = landing.criterion()
    assert [float(np.asarray(getattr(back, k))) for k in LIMIT_FIELDS] == list(landing.limits)
    hash(landing)  # static: it keys the objective's jit
    with pytest.raises(ValueError, match="temperature"):
        Landing.from_criterion(c, temperature=0.0)


BASE = {"name": "x", "controller": "model_free", "seed": 0,
        "scenario": {"setpoints": [[0.75, 0.05, 0.55]], "tol": 0.02},
        "environment": {"seeds": 2, "limits": {}, "sensing": {"noise": {"position": 0.002, "angle_deg": 0.2}}},
        "objective": {"segment_time": 1.0, "dt": 0.02, "risk": "landing", "landing_temperature": 0.5,
                      "remat": False},
        "criterion": {"max_tilt_deg": 3.0, "max_torque_frac": 0.5, "max_rel_speed": 0.3},
        "poles": {"tie_xy": True}, "optimizer": {"strategy": "starts"}}


def test_landing_gradient_matches_a_central_difference():
    """The soft failure probability over two noise seeds (one set-point, 1 s at 20 ms, actuator
    limits: the cheapest case with every signal of the proxy), its gradient in one pole parameter
    against a central difference."""
    cfg = parse_config(BASE)
    problem = cfg.problem()
    plant = cfg.nominal_plant()
    flown = jax.tree.map(lambda a: a[None], plant)
    env = cfg.build_environment(cfg.objective.dt)
    seeds = cfg.train_seeds()
    sc = cfg.make_scenario()
    theta = problem.param.paper_theta()
    ax = sorted(theta)[0]

    def f(t):
        th = {**theta, ax: theta[ax].at[0].add(t)}
        return evaluate(problem, th, plant, flown, sc, env, seeds).value

    vg = jax.jit(jax.value_and_grad(f))  # one compile: the differences use its values
    value, g = vg(0.0)
    h = 1e-5
    fd = (vg(h)[0] - vg(-h)[0]) / (2 * h)
    assert np.isfinite(float(g)) and 0.0 < float(value) < 1.0, (value, g)
    # central difference error O(h^2 f''') ~ 1e-10 plus rounding ~ eps |f| / h ~ 1e-11: far below 1e-6
    np.testing.assert_allclose(float(g), float(fd), rtol=1e-5, atol=1e-8)
    assert abs(float(g)) > 1e-6  # the proxy is not flat here


@pytest.mark.parametrize("change, match", [
    ({"objective": {**BASE["objective"], "risk": "land"}}, "objective.risk"),
    ({"criterion": None}, "criterion"),
    ({"criterion": {"max_tilt": 10.0}}, "max_tilt"),
    ({"environment": None, "criterion": None}, "environment"),
    ({"objective": {**BASE["objective"], "landing_temperature": 0.0}}, "landing_temperature"),
])
def test_landing_config_errors(change, match):
    raw = {k: v for k, v in {**BASE, **change}.items() if v is not None}
    with pytest.raises(ConfigError, match=match):
        parse_config(raw)


def test_kept_landing_config():
    from uavland_jax.tuning import load_config

    cfg = load_config("tunes/robust_landing_moderate.toml")
    problem = cfg.problem()
    assert problem.risk == "landing" and problem.landing.limits == (25.0, 0.1, 1.5, 0.2, 0.5)
    assert float(np.asarray(cfg.build_criterion().max_tilt_deg)) == 25.0


def test_fresh_seed_summary_counts_and_intervals():
    """The fresh-seed row of a design from per-seed verdicts: landed k/n and its intervals are the
    direct count's (`envelope.stats`), the paired 2x2 table is the direct count of the two designs'
    outcomes on the same seeds, and the most frequent first failure is named."""
    import pandas as pd

    from uavland_jax.envelope.stats import clopper_pearson, newcombe_paired, wilson
    from uavland_jax.tuning import paired_difference, summarize_judged

    ok = np.array([1, 1, 0, 0, 1, 0, 1, 0, 0, 0], bool)
    frame = pd.DataFrame({"success": ok, "status": np.where(ok | (np.arange(10) < 6), 0, 1),
                          "t_complete": np.linspace(6.0, 7.0, 10), "max_path_dev": np.full(10, 0.02),
                          "peak_tilt": np.linspace(10.0, 40.0, 10), "sat_time": np.zeros(10),
                          "reason_name": ["ok", "ok", "tilt", "tilt", "ok", "saturation_time", "ok", "tilt",
                                          "saturation_time", "tilt"]})
    row = summarize_judged(frame, alpha=0.5, horizon=40.0)
    assert (row["landed"], row["n"]) == (4, 10)
    np.testing.assert_allclose([row["wilson_lo"], row["wilson_hi"]], np.ravel(wilson(4, 10)), rtol=1e-15)
    np.testing.assert_allclose([row["cp_lo"], row["cp_hi"]], np.ravel(clopper_pearson(4, 10)), rtol=1e-15)
    assert row["dominant_reason"] == "tilt"  # 4 of the 6 failures, against 2
    ref = np.array([1, 0, 0, 1, 1, 0, 0, 0, 1, 0], bool)
    d = paired_difference(ok, ref)
    a, b, c, dd = 2, 2, 2, 4  # both: seeds 0, 4; only ok: 1, 6; only ref: 3, 8; neither: the other four
    assert (d["only_design"], d["only_paper"]) == (b, c)
    D, lo, hi = newcombe_paired(a, b, c, dd)
    np.testing.assert_allclose([d["diff_vs_paper"], d["diff_lo"], d["diff_hi"]], [D, lo, hi], rtol=1e-15)
    assert d["diff_vs_paper"] == 0.0 and d["diff_lo"] < 0 < d["diff_hi"]
