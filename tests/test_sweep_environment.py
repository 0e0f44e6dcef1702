"""Sweeps with `[environment]`: the hinge level's rows against direct `rollout_env` calls on the same
designs and seeds, an environment that changes nothing against no environment, and config errors."""

from __future__ import annotations

import numpy as np
import pytest

from uavland_jax import Plant, Scenario, design
from uavland_jax.environment import parse as parse_environment
from uavland_jax.environment.hinge_level import Augment, rollout_env
from uavland_jax.rollout import Sim
from uavland_jax.scenario import DEFAULT_R0, DEFAULT_SETPOINTS
from uavland_jax.sweep import ConfigError, load, parse, run
from uavland_jax.sweep.levels.environment import FLOAT_METRICS

# A small environment with every part on and random parts whose seeds matter: a harmonic deck (heave
# and pitch), mean wind with a gust, Dryden turbulence, a binding attitude-torque limit and sensing
# (latency and noise). The deck's frequency and the wind speed are sweep axes.
TIMEOUT = 0.3  # s per segment: a 1.2 s horizon (four segments), enough to see the disturbances
ENV = {
    "seed": 3,
    "seeds": 3,
    "deck": {"lever": [-10.0, 0.0, 2.0], "ramp": 0.2,
             "sine": {"amplitude": [0.0, 0.0, 0.05, 0.0, 0.01, 0.0], "w": {"values": [1.5, 3.0]}}},
    "wind": {"speed": {"values": [2.0, 6.0]}, "direction_deg": 90.0,
             "turbulence": {"sigma": [0.5, 0.5, 0.2], "length": [20.0, 10.0, 2.0]},
             "gusts": [{"amplitude": [1.0, 0.0, 0.0], "length": 2.0, "onset": 0.4}]},
    "limits": {"torque": [0.02, 0.02, 0.05]},
    "sensing": {"latency": 3, "noise": {"position": 0.001, "angle_deg": 0.1}},
}
BASE = {"name": "env", "controllers": ["decoupling"], "levels": ["hinge"],
        "plant": {"l": {"values": [0.05, 0.08]}}, "scenario": {"timeout": TIMEOUT, "scale": 0.05}}


def quiet(_line: str) -> None:
    pass


def rows(config: dict, path) -> object:
    run(parse(config), path, log=quiet, tty=False)
    return load(path).sort_values("design").reset_index(drop=True)


def seed_values(per_seed: list, name: str) -> np.ndarray:
    """One metric of each seed's `hinge_level.EnvMetrics`, by its sweep column name."""
    out = []
    for m in per_seed:
        if name.startswith(("sat_torque_", "excess_torque_")):
            out.append(float(getattr(m, name[:-2])["xyz".index(name[-1])]))
        else:
            out.append(float(getattr(m.base if hasattr(m.base, name) else m, name)))
    return np.array(out)


@pytest.mark.slow
def test_rows_equal_direct_rollout_env_calls(tmp_path):
    """Each row's aggregates are those of `rollout_env` flown directly, seed by seed, on the row's
    plant, gains, scenario and environment (built from the TOML table at the row's axis values)."""
    df = rows({**BASE, "environment": ENV}, tmp_path / "res")
    assert len(df) == 8  # 2 lengths x 2 deck frequencies x 2 wind speeds
    sim = Sim(t_final=4 * TIMEOUT, record=False)
    r0, sp = np.asarray(DEFAULT_R0), np.asarray(DEFAULT_SETPOINTS)  # the sweep's moves: scale 0.05
    scenario = Scenario.default(timeout=TIMEOUT, setpoints=r0 + 0.05 * (sp - r0))
    table = {k: v for k, v in ENV.items() if k != "seeds"}
    spread = []
    for _, row in df.iterrows():
        plant = Plant.ardrone(l=row["l"])
        K = design(plant, "decoupling").K
        point = {**table, "deck": {**table["deck"], "sine": {**table["deck"]["sine"], "w": row["env_deck_sine_w"]}},
                 "wind": {**table["wind"], "speed": row["env_wind_speed"]}}
        cfg = parse_environment(point)
        per_seed = []
        for s in range(ENV["seeds"]):
            env = cfg.build(m=float(plant.m), g=float(plant.g)).replace(seed=np.int32(ENV["seed"] + s))
            per_seed.append(rollout_env(plant, K, scenario, "decoupling", env, sim, Augment())[1])
        status = np.array([int(m.base.status) for m in per_seed])
        assert row["rollout_status"] == status.max()
        assert row["landed"] == np.mean(status == 0)
        assert row["segments"] == min(int(m.base.segments) for m in per_seed)


        # rtol 1e-9: the sweep vmaps the same episode over designs and seeds (one XLA program);
        # batched arithmetic may round differently, over ~1200 steps of an RK4 scan
        for name in FLOAT_METRICS:
            v = seed_values(per_seed, name)
            np.testing.assert_allclose(row[name], v.mean(), rtol=1e-9, atol=1e-12, err_msg=name)
            np.testing.assert_allclose(row[f"{name}_worst"], v.max(), rtol=1e-9, atol=1e-12, err_msg=name)
        spread.append(np.ptp(seed_values(per_seed, "mse_att")))
        assert row["sat_torque_x"] > 0  # the limit binds: saturation reaches the rows
    assert min(spread) > 0  # the seeds give different realisations (the test compares something)
    assert df["peak_wind_force"].nunique() > 1 and df["peak_excursion"].nunique() > 1  # the axes reach it


@pytest.mark.slow
def test_an_environment_that_changes_nothing_gives_the_plain_rows(tmp_path):
    """A config without `[environment]` keeps today's rows and hash (no environment columns); one
    whose environment changes nothing (limits that never bind, no deck, wind or sensing; two seeds
    of nothing random) gives the same values in every column the plain rows have."""
    assert "environment" not in parse(BASE).canonical()
    hinge = rows(BASE, tmp_path / "plain")
    assert not any(c.endswith("_worst") or c.startswith("env_") or c == "landed" for c in hinge.columns)
    calm = rows({**BASE, "environment": {"seeds": 2, "limits": {"torque": [50.0, 50.0, 50.0]}}}, tmp_path / "calm")
    assert len(hinge) == len(calm) == 2
    np.testing.assert_array_equal(calm["landed"], (hinge["rollout_status"] == 0).astype(float))
    for col in hinge.columns:
        x, y = hinge[col].to_numpy(), calm[col].to_numpy()
        if np.issubdtype(x.dtype, np.floating):
            # 1e-12: the clipped torque is applied as clip(tau_pd + d_tau, -lim, lim) - tau_pd, which
            # rounds differently from d_tau itself; nothing else differs
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-15, err_msg=col)
        else:
            np.testing.assert_array_equal(x, y, err_msg=col)
    # the worst over two identical seeds is the mean
    np.testing.assert_array_equal(calm["mse_att_worst"], calm["mse_att"])


BAD = [
    ({"wind": {"sped": 3.0}}, "environment.wind.sped: unknown key; expected one of ['direction_deg', 'drag', "
                              "'gusts', 'speed', 'turbulence']"),
    ({"deck": {"sea": {"Hs": 1.0, "Tp": 6.0, "n_waves": {"values": [8, 16]}}}},
     "environment.deck.sea.n_waves: expected a fixed value here"),
    ({"wind": {"speed": {"linspace": [-2.0, 4.0, 3]}}},
     "environment.wind.speed = -2 (an end of its axis): environment.wind.speed: Input should be greater than or "
     "equal to 0"),
    ({"sensing": {"latency": {"values": [1.0, 2.5]}}}, "environment.sensing.latency: expected a grid of whole "
                                                       "control ticks"),
    ({"wind": {"speed": "2 * l"}}, "environment.wind.speed: Input should be a valid number"),
    ({"seeds": 0}, "environment.seeds: expected: greater than or equal to 1, found 0"),
    ({"augment": "both"}, "environment.augment: expected 'as printed', 'base', 'base+observer' or 'observer', "
                          "found 'both'"),
    ({"file": "no_such_file.toml"}, "expected an existing environment file"),
]


@pytest.mark.parametrize("table, message", BAD, ids=[str(i) for i in range(len(BAD))])
def test_bad_environment_tables_name_what_was_expected(table, message):
    with pytest.raises(ConfigError) as err:
        parse({**BASE, "environment": table})
    assert message in str(err.value)


def test_environment_needs_a_rollout_level():
    # the mjx level flies it too (tests/test_sweep_environment_mjx.py)
    with pytest.raises(ConfigError, match="environment: used by the rollout levels, expected levels with 'hinge' "
                                          "or 'mjx'"):
        parse({**BASE, "levels": ["linear"], "environment": {"seeds": 2}})
    assert parse({**BASE, "levels": ["hinge", "mjx"], "environment": {"seeds": 2}}).levels == ["hinge", "mjx"]


def test_example_config_loads_and_hashes_its_environment_by_content(tmp_path):
    """sweeps/paper_moderate.toml loads (its file relative to the config), its canonical form parses
    back to the same config, and the hash follows the environment's content, not its file's name
    or folder."""
    import shutil
    from pathlib import Path

    from uavland_jax.sweep import load_config

    root = Path(__file__).resolve().parents[1]
    config = load_config(root / "sweeps" / "paper_moderate.toml")
    assert config.environment.seeds == 8 and list(config.environment.columns()) == ["env_wind_speed"]
    assert config.environment.config().sensing.latency == 10  # the file's table, merged
    again = parse(config.canonical())
    assert again == config and again.hash() == config.hash()
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "envs").mkdir()
    shutil.copy(root / "environments" / "moderate.toml", tmp_path / "envs" / "other_name.toml")
    text = (root / "sweeps" / "paper_moderate.toml").read_text()
    moved = text.replace("../environments/moderate.toml", "../envs/other_name.toml")
    (tmp_path / "sweeps" / "c.toml").write_text(moved)
    assert load_config(tmp_path / "sweeps" / "c.toml").hash() == config.hash()
    (tmp_path / "sweeps" / "d.toml").write_text(text.replace("seeds = 8", "seeds = 9"))
    (tmp_path / "environments").mkdir()
    shutil.copy(root / "environments" / "moderate.toml", tmp_path / "environments" / "moderate.toml")
    assert load_config(tmp_path / "sweeps" / "d.toml").hash() != config.hash()
