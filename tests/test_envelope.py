"""Envelope studies at the hinge level: the runner's cells against a direct count on its stored rows,
monotonicity of success in the sea state where the physics makes it exact, a reason per failed
rollout, and common random numbers (the same seed, the same disturbance for every controller)."""

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

import uavland_jax as ul
from uavland_jax.envelope import REASON_NAMES, load_envelope, parse, run_envelope, wilson
from uavland_jax.envelope.criterion import LIMIT_FIELDS, LIMIT_METRICS
from uavland_jax.envelope.stats import clopper_pearson
from uavland_jax.environment import deck as deck_mod
from uavland_jax.environment.config import parse as parse_env
from uavland_jax.environment.hinge_level import Augment, ObserverGains, environment_level
from uavland_jax.errors import ConfigError
from uavland_jax.rollout import hinge_path
from uavland_jax.scenario import DEFAULT_R0

HS = [0.0, 1.0, 2.0, 4.0, 8.0]
SEEDS = 4
PATH_LIMIT = 0.02  # m

# One 10 cm move along x, heave-only deck (lever 0: the deck point's displacement is (0, 0, heave),
# linear in Hs). The model-free law (18) feeds back only the pivot's own states, and at the hinge
# level the pivot's acceleration is the commanded one plus the deck's, so the pivot is an exactly
# linear system driven by Hs * b(t): its x motion is independent of Hs, its z offset is Hs * b_z(t).
# The distance from the x segment is sqrt(o(t)^2 + Hs^2 b_z(t)^2) (o: the Hs-free overshoot along
# x), non-decreasing in Hs at every t; the distance to the set-point likewise, so the completion
# time (the first time it is below tol) is non-decreasing in Hs and the window [0, T] only grows.
# Hence, per seed, the peak path deviation is non-decreasing in Hs and success under a path
# deviation limit (and the timeout) is non-increasing: a calmer sea never lowers success.
CONFIG = {
    "name": "test_envelope", "controllers": ["model_free"], "variants": ["as printed"], "seeds": SEEDS, "seed": 3,
    "t_max": 3.0,
    "environment": {"deck": {"lever": [0.0, 0.0, 0.0], "ramp": 0.5,
                             "sea": {"Hs": 1.0, "Tp": 6.0, "n_waves": 16}}},
    "axes": {"Hs": {"values": HS}},
    "criterion": {"max_path_dev": PATH_LIMIT},
    "output": {"rows": True, "quantiles": [0.5, 0.9], "chunk": 8},
    "report": {"worst": []},
}


def _scenario():
    r0 = np.asarray(DEFAULT_R0)
    return ul.Scenario.create(r0=r0, setpoints=[r0 + [0.1, 0.0, 0.0]], timeout=2.5)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("envelope")
    run_envelope(parse(CONFIG), out, scenario=_scenario())
    return load_envelope(out)


def test_cells_equal_a_direct_count_on_the_rows(study):
    manifest, cells, _, rows, _ = study
    assert manifest["rollouts"] == len(rows) == len(HS) * SEEDS
    k = np.asarray([int(rows.loc[rows["cell"] == c, "success"].sum()) for c in cells["cell"]])
    n = np.asarray([int((rows["cell"] == c).sum()) for c in cells["cell"]])
    np.testing.assert_array_equal(cells["k"], k)
    np.testing.assert_array_equal(cells["n"], n)
    for col, ref in zip(("wilson_lo", "wilson_hi", "cp_lo", "cp_hi"), (*wilson(k, n), *clopper_pearson(k, n)),
                        strict=True):
        np.testing.assert_allclose(cells[col], ref, atol=1e-12)
    for _, c in cells.iterrows():
        r = rows[rows["cell"] == c["cell"]]
        for code, name in REASON_NAMES.items():
            assert c[f"n_{name}"] == int((r["reason"] == code).sum())
        assert c["mean_max_path_dev"] == pytest.approx(r["max_path_dev"].mean(), rel=1e-12)
        assert c["q90_max_path_dev"] == pytest.approx(np.quantile(r["max_path_dev"], 0.9), rel=1e-12)
    assert list(rows["seed"].unique()) == [3, 4, 5, 6]


def test_success_is_monotone_in_the_sea_state(study):
    _, cells, _, rows, _ = study
    dev = rows.pivot(index="seed", columns="Hs", values="max_path_dev")[HS].to_numpy()
    # non-decreasing per seed (module comment); 1e-12 m of rounding
    assert np.all(np.diff(dev, axis=1) >= -1e-12), dev
    ok = rows.pivot(index="seed", columns="Hs", values="success")[HS].to_numpy()
    assert np.all(np.diff(ok.astype(int), axis=1) <= 0)
    p = cells.sort_values("Hs")["p"].to_numpy()
    assert np.all(np.diff(p) <= 0)
    # the case is not trivial: calm water succeeds for every seed, the roughest sea fails some
    assert ok[:, 0].all() and not ok[:, -1].all() and p[-1] < p[0], (dev, ok)


def test_every_failed_rollout_has_its_reason(study):
    _, _, _, rows, _ = study
    failed = rows[~rows["success"]]
    assert (rows.loc[rows["success"], "reason"] == 0).all()
    assert (failed["reason"] > 0).all() and len(failed) > 0
    for _, r in failed.iterrows():
        name = REASON_NAMES[int(r["reason"])]
        if name in ("timeout", "diverged", "nonfinite"):
            assert REASON_NAMES[int(r["status"])] == name
            assert r["t_fail"] == pytest.approx(r["t_end"])
        else:  # the limit named was broken, and no later than the end of the window
            i = [n for n in LIMIT_FIELDS].index({"path_deviation": "max_path_dev"}.get(name, name))
            assert r[LIMIT_METRICS[i]] > PATH_LIMIT
            assert 0 < r["t_fail"] <= r["t_end"]


@pytest.mark.slow
def test_the_same_seed_gives_the_same_disturbance_to_every_controller():
    # deck motion and turbulence depend on the environment and the seed only: over 40 ticks of two
    # controllers (one with base-motion compensation and the observer) the deck displacement and the
    # air velocity they see are identical bit for bit, while their UAVs move differently, and
    # another seed gives another realisation. Compiled at XLA's lowest optimisation level (the
    # same arithmetic; a third of the compile time on a CPU).
    env_cfg = {"deck": {"lever": [-40.0, 0.0, 6.0], "ramp": 0.01, "sea": {"Hs": 2.0, "Tp": 8.0, "n_waves": 8}},
               "wind": {"speed": 8.0, "turbulence": {"sigma": [1.0, 1.0, 0.5], "length": [200.0, 100.0, 5.0]}}}
    plant, sc = ul.Plant.ardrone(), ul.Scenario.default()
    env = parse_env(env_cfg).build()

    def series(controller, augment):
        K = ul.design(plant, controller).K

        def run(seed):
            x0 = ul.hinge.hover_state(plant, sc.r0, sc.euler0)
            path = hinge_path(plant, sc, controller == "model_free", x0)
            level, (deck_point, init) = environment_level(plant, K, controller, path.starts[0], jnp.asarray(1e-3),
                                                          env.replace(seed=seed), augment, ObserverGains.default(),
                                                          x0.p)
            s = init(x0._replace(v=x0.v + deck_point(jnp.zeros(())).d_dot))

            def step(s, _):
                s, ap = level.act(s, level.observe(s), path.targets[0], None)
                return s, jnp.concatenate([ap.aux[0], ap.aux[1]])

            s, out = jax.lax.scan(step, s, None, length=40)
            return out, s.loop.x.p

        seed = jnp.asarray(7, jnp.int32)
        f = jax.jit(run).lower(seed).compile({"xla_backend_optimization_level": 0,
                                               "xla_llvm_disable_expensive_passes": True})
        return [tuple(np.asarray(a) for a in f(jnp.asarray(k, jnp.int32))) for k in (7, 8)]

    (ref, p_ref), (other, _) = series("model_free", Augment())
    (got, p), _ = series("decoupling", Augment(base_compensation=True, observer=True))
    # the same arithmetic on the same inputs, in two programs that XLA fuses differently (one
    # controller's loop is larger): equal to rounding, 1e-12 of the signal's scale, where another
    # seed differs by more than 1e-3
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
    assert not np.array_equal(p, p_ref)  # while the UAVs themselves move differently
    assert np.max(np.abs(other - ref)) > 1e-3


def test_pure_scale_premise_heave_only_deck_is_linear_in_Hs():
    # the monotonicity argument needs the deck point's motion to scale with Hs at fixed seed and Tp
    def accel(Hs):
        env = parse_env({"deck": {"lever": [0.0, 0.0, 0.0], "ramp": 0.5,
                                  "sea": {"Hs": Hs, "Tp": 6.0, "n_waves": 16}}}).build()
        at = deck_mod.prepare(env.deck, env.replace(seed=jnp.asarray(3, jnp.int32)).keys()["sea"], env.ramp)
        t = jnp.linspace(0.0, 3.0, 31)
        return np.asarray(jax.jit(jax.vmap(lambda tt: deck_mod.point_motion(at(tt), env.deck.lever).d_ddot))(t))

    a1, a2 = accel(1.0), accel(2.0)
    np.testing.assert_allclose(a2, 2.0 * a1, rtol=1e-12, atol=1e-15)
    assert np.all(a1[:, :2] == 0) and np.max(np.abs(a1[:, 2])) > 0.01


@pytest.mark.parametrize("change, message", [
    ({"axes": {"Hs": {"uniform": [0.0, 2.0]}}}, "axes.Hs: expected a grid"),
    ({"axes": {"wave": {"values": [1.0]}}}, "axes.wave: expected one of"),
    ({"axes": {"wind_speed": {"values": [1.0]}}}, "need [environment.wind]"),
    ({"compare": {"reference": "decoupling/base"}}, "compare.reference: expected one of"),
    ({"criterion": {"max_tilt_deg": -1.0}}, "criterion.max_tilt_deg"),
    ({"seeds": 0}, "seeds"),
    ({"bogus": 1}, "bogus"),
])
def test_config_errors_name_the_key(change, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        parse({**CONFIG, **change})


def test_rows_frame_is_a_dataframe(study):
    assert isinstance(study[3], pd.DataFrame)
