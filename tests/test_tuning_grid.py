"""A design space tuned at once (`tuning.grid`, `uavland tune` with swept `[plant]` axes): every
plant gets the poles `tuning.tune` gives it alone, the space's points and configs, the maps."""

import json
import os

import jax
import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from uavland_jax.cli import app
from uavland_jax.plant import Plant
from uavland_jax.sweep.config import Linspace, LogUniform, Uniform, Values
from uavland_jax.tuning import ConfigError, load_config, parse_config, sample_plants, space_points, tune
from uavland_jax.tuning.config import TuneConfig

# 3 plants (l x m) x 2 starts x 5 iterations (a 2-point screen, then 4 Adam iterations), the
# cheapest gradient to compile (model-free) on two short segments at 10 ms
TINY_GRID = """
name = "tiny-grid"
controller = "model_free"
model = "paper"
seed = 2
[plant]
l = { values = [0.12, 0.2, 0.16] }
m = { values = [0.45] }
k_phi = 0.3
[scenario]
setpoints = [[0.75, 0.05, 0.55], [0.7, 0.1, 0.5]]
[poles]
tie_xy = true
sigma = [1.0, 8.0]
[objective]
segment_time = 0.8
dt = 0.01
settle_width = 0.005
remat = false              # the same values; a simpler adjoint to compile
[optimizer]
learning_rate = 0.2
iters = 5
starts = 2
strategy = "screen"
screen_fraction = 0.25
[eval]
dt = 0.01
timeout = 2.0
"""


@pytest.fixture(scope="module")
def grid_run(tmp_path_factory):
    """`uavland tune` of the tiny space (one grid compile), then each plant tuned alone by `tune`."""
    folder = tmp_path_factory.mktemp("grid")
    path = folder / "tiny.toml"
    path.write_text(TINY_GRID)
    out = folder / "out"
    result = CliRunner().invoke(app, ["tune", str(path), "--out", str(out)])
    assert result.exit_code == 0, result.output
    cfg = load_config(path)
    key = jax.random.PRNGKey(cfg.seed)
    k_start, k_plants = jax.random.split(key)
    alone = []
    for l_ in cfg.space_points()["l"]:
        plant = Plant.ardrone(l=float(l_), m=0.45, k_phi=0.3)
        flown = sample_plants(plant, k_plants, cfg.robust.n, cfg.robust.spread)
        alone.append(tune(cfg.problem(), plant, flown, cfg.make_scenario(), cfg.settings(), cfg.optimizer.starts,
                          k_start, cfg.optimizer.include_paper))
    return out, pd.read_parquet(out / "grid.parquet"), alone


def test_batch_equals_each_plant_tuned_alone(grid_run):
    """Same problem, settings, key and starts: the batch of plants and each plant alone run the same
    arithmetic, vmapped over one more axis. XLA may fuse and order the float64 reductions of the
    batched program differently, a few ulp per evaluation, and 4 Adam steps (normalised, clipped)
    carry that on without amplifying it much: measured differences ~1e-14; 1e-9 leaves room and
    still fails on any mix-up of plants or starts (their values differ at 1e-2 and more)."""
    _, table, alone = grid_run
    assert len(table) == 3
    for g, res in enumerate(alone):
        row = table.iloc[g]
        np.testing.assert_allclose(row["objective_tuned"], res.value, rtol=1e-9)
        assert int(row["best_start"]) == res.start
        assert int(row["evals"]) == res.evals
        for ax, lam in res.poles.items():
            for k, z in enumerate(np.asarray(lam)):
                np.testing.assert_allclose(row[f"lam_{ax}_{k + 1}_re"], z.real, rtol=1e-9, atol=1e-12)
                np.testing.assert_allclose(row[f"lam_{ax}_{k + 1}_im"], z.imag, rtol=1e-9, atol=1e-12)
    # the plants differ, so does what tuning found for them (the test is not of identical problems)
    assert np.ptp(table["objective_tuned"]) > 1e-3


def test_grid_outputs(grid_run):
    out, table, _ = grid_run
    for name in ("grid.parquet", "grid.md", "tuned.json", "lines.png"):
        assert os.path.getsize(out / name) > 0, name
    summary = json.loads((out / "tuned.json").read_text())
    assert summary["points"] == 3 and summary["axes"] == ["l", "m"]
    np.testing.assert_allclose(table["l"], [0.12, 0.2, 0.16])
    # the gain over the paper's poles is their objective ratio, and tuning never ends above the
    # paper's poles (start 0 is the paper's poles, and the best point is kept)
    np.testing.assert_allclose(table["tuning_gain"], table["objective_paper"] / table["objective_tuned"], rtol=1e-12)
    assert np.all(table["objective_tuned"] <= table["objective_paper"] * (1 + 1e-12))
    assert set(table["paper_status_name"]) <= {"completed", "timeout", "diverged", "nonfinite"}


def test_maps_from_the_stored_table(grid_run):
    """The l x m maps drawn from a stored table: one panel per tuned pole column and one of the gain."""
    import matplotlib

    matplotlib.use("Agg")
    from uavland_jax.plots import tuned_maps, tuned_pole_columns

    _, table, _ = grid_run
    two_d = pd.concat([table.assign(m=0.45), table.assign(m=0.5)], ignore_index=True)
    cols = tuned_pole_columns(two_d)
    assert cols and all(c.startswith("lam_") for c in cols)
    assert not any(c.startswith("lam_y") for c in cols)  # tie_xy: y repeats x
    drawn = tuned_maps(two_d, "l", "m")
    assert len(drawn["maps"]) == len(cols) + 1
    assert drawn["maps"][-1]["n"] == len(two_d)


def test_space_points_product_and_samples():
    grid = space_points({"l": Values(values=[0.1, 0.2]), "m": Linspace(linspace=(0.4, 0.6, 3))})
    assert list(grid["l"]) == [0.1] * 3 + [0.2] * 3  # the first axis varies slowest
    np.testing.assert_allclose(grid["m"], [0.4, 0.5, 0.6] * 2)
    mixed = space_points({"l": Values(values=[0.1, 0.2]), "J_xx": Uniform(uniform=(0.003, 0.005)),
                          "m": LogUniform(log_uniform=(0.4, 0.6))}, n=4, method="sobol", seed=1)
    assert len(mixed["l"]) == 8
    assert np.all((mixed["J_xx"] >= 0.003) & (mixed["J_xx"] <= 0.005))
    assert np.all((mixed["m"] >= 0.4) & (mixed["m"] <= 0.6))
    np.testing.assert_array_equal(mixed["J_xx"][:4], mixed["J_xx"][4:])  # every grid point meets every draw


def test_grid_configs():
    cfg = load_config("tunes/grid_l_m.toml")
    assert isinstance(cfg, TuneConfig) and cfg.swept()
    pts = cfg.space_points()
    assert len(pts["l"]) == 12 and set(np.round(pts["m"], 6)) == {0.4, 0.48, 0.56}
    assert cfg.nominal_plant() == Plant.ardrone()  # swept fields keep the AR.Drone's values there
    base = {"name": "x", "controller": "coupled"}
    with pytest.raises(ConfigError, match="plant.l"):
        parse_config({**base, "plant": {"l": {"linspace": [0.1, 0.2]}}})
    with pytest.raises(ConfigError, match="sampling.n"):
        parse_config({**base, "plant": {"l": {"uniform": [0.1, 0.2]}}})
    with pytest.raises(ConfigError, match="plant.m"):
        parse_config({**base, "plant": {"m": "heavy"}})
    assert not parse_config({**base, "plant": {"l": 0.2}}).swept()
