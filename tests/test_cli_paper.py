"""`uavland paper` end to end at the hinge and MJX levels (typer's runner, in process)."""

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from uavland_jax.arm.scenario import moves
from uavland_jax.cli import app
from uavland_jax.scenario import Scenario


def test_paper_writes_table_and_figures(tmp_path):
    out = tmp_path / "paper"
    res = CliRunner().invoke(app, ["paper", "--out", str(out)])
    assert res.exit_code == 0, res.output
    table = pd.read_parquet(out / "comparison.parquet").set_index("controller")
    # docs/models.md, "The coupled y instability": the paper's coupled y design diverges on the true dynamics
    assert table.loc["coupled", "status_name"] == "diverged"
    assert table.loc["model_free", "status_name"] == "completed"
    assert table.loc["decoupling", "status_name"] == "completed"
    for name in ("comparison.md", "timeseries.parquet", "fig_model_free.png", "fig_coupled.png",
                 "fig_decoupling.png", "fig_path.png"):
        assert (out / name).stat().st_size > 0


def test_paper_rejects_unknown_level(tmp_path):
    res = CliRunner().invoke(app, ["paper", "--level", "warp", "--out", str(tmp_path)])
    assert res.exit_code != 0 and "expected 'hinge' or 'mjx'" in res.output


# MJX on a 2-core CPU: ~20 s to compile the three-controller rollout, then ~20,000 steps/s, so a 0.5 s
# horizon keeps the test well under a minute; it checks the files and the mapping of the records.
_MJX_T_MAX = 0.5


@pytest.mark.slow
@pytest.mark.usefixtures("quick_compiles_test")  # its time is compiling the MJX program (conftest.py)
def test_paper_mjx_writes_the_hinge_levels_table_and_figures(tmp_path):
    out = tmp_path / "paper_mjx"
    res = CliRunner().invoke(app, ["paper", "--level", "mjx", "--t-max", str(_MJX_T_MAX), "--out", str(out)])
    assert res.exit_code == 0, res.output
    for name in ("comparison.md", "comparison.parquet", "timeseries.parquet", "fig_model_free.png",
                 "fig_coupled.png", "fig_decoupling.png", "fig_path.png", "fig_torques.png"):
        assert (out / name).stat().st_size > 0, name
    table = pd.read_parquet(out / "comparison.parquet").set_index("controller")
    assert list(table.index) == ["model_free", "coupled", "decoupling"] and set(table["level"]) == {"mjx"}
    assert (table["tau_peak"] > 1.0).all() and "peak tau_j [N m]" in (out / "comparison.md").read_text()
    series = pd.read_parquet(out / "timeseries.parquet")
    # the hinge level's series columns plus the joint torques, at 100 Hz
    hinge_cols = {f"{q}_{a}" for q in ("r_cm", "r_ee", "euler", "w", "a_EE", "d_tau_att", "setpoint") for a in "xyz"}
    assert hinge_cols | {"controller", "t", "segment"} | {f"tau_{j}" for j in range(1, 8)} <= set(series.columns)
    for c, rows in series.groupby("controller"):
        assert len(rows) == round(_MJX_T_MAX / 0.01) and np.isfinite(rows.drop(columns="controller")).all().all()
        # set-points are moves from the start of the tracked point (EE for model-free, CM otherwise;
        # the first, the start itself, is reached at t = 0): the C kinematics of the recorded state
        # give back MJX's own tracked point
        point = "r_ee" if c == "model_free" else "r_cm"
        first = rows.iloc[0]
        move = moves(Scenario.default())[int(first["segment"])]
        np.testing.assert_allclose([first[f"setpoint_{a}"] for a in "xyz"] - move,
                                   [first[f"{point}_{a}"] for a in "xyz"], atol=1e-12)
        # only the decoupling law commands an attitude torque offset (34)-(35)
        dtau = np.abs(rows[[f"d_tau_att_{a}" for a in "xyz"]].to_numpy()).max()
        assert (dtau > 1e-4) if c == "decoupling" else (dtau == 0.0)
    # the report of this folder draws the same figures and the torques, with the MJX captions
    res = CliRunner().invoke(app, ["report", str(out), "--out", str(out / "report")])
    assert res.exit_code == 0, res.output
    page = (out / "report" / "index.html").read_text()
    for name in ("timeseries_model_free.png", "timeseries_coupled.png", "timeseries_decoupling.png", "path.png",
                 "torques.png"):
        assert f"src='{name}'" in page
    assert "on the full system in MJX" in page and "not drawn" not in page


@pytest.mark.parametrize("value", ["-1", "0", "nan"])
def test_paper_rejects_bad_horizon(tmp_path, value):
    res = CliRunner().invoke(app, ["paper", "--t-max", value, "--out", str(tmp_path)])
    assert res.exit_code != 0 and "expected a positive finite horizon" in res.output


# `uavland paper --environment FILE --level mjx`: an environment without a deck (fixed base: the
# cheaper MJX program) with mean wind and the default limits, over 0.1 s. One compilation of the
# nine-member program (three controllers x three variants); the direct call below reuses it.
_ENV_TOML = """
[environment]
description = "tiny: wind and limits"
[environment.wind]
speed = 3.0
direction_deg = 90.0
[environment.limits]
"""


@pytest.mark.slow
@pytest.mark.usefixtures("quick_compiles_test")  # its time is compiling the MJX program (conftest.py)
def test_paper_environment_mjx_writes_table_series_and_figures(tmp_path):
    import math

    from uavland_jax.arm.model import Q_HOME
    from uavland_jax.environment import load_environment
    from uavland_jax.environment.limits import LWR4_POSITION_MAX_DEG
    from uavland_jax.environment.paper import run_paper_environment_mjx

    env_file = tmp_path / "tiny.toml"
    env_file.write_text(_ENV_TOML)
    out = tmp_path / "paper_env_mjx"
    t_max = 0.1
    res = CliRunner().invoke(app, ["paper", "--environment", str(env_file), "--level", "mjx", "--t-max", str(t_max),
                                   "--out", str(out)])
    assert res.exit_code == 0, res.output
    for name in ("comparison.md", "comparison.parquet", "timeseries.parquet", "fig_environment.png",
                 "fig_decoupling_as_printed.png", "fig_model_free_base_observer.png"):
        assert (out / name).stat().st_size > 0, name
    table = pd.read_parquet(out / "comparison.parquet")
    assert list(zip(table["controller"], table["variant"], strict=True)) == [
        (c, v) for c in ("model_free", "coupled", "decoupling") for v in ("as printed", "base", "base+observer")]
    assert set(table["level"]) == {"mjx"} and (table["environment"] == "tiny: wind and limits").all()
    # the home posture's joint 2 is outside the LWR's +-120 deg from the start (closed form from
    # Q_HOME); in 0.1 s no other joint leaves its range, so the status says "outside from the start"
    excess = math.radians(abs(math.degrees(Q_HOME[1])) - LWR4_POSITION_MAX_DEG[1])
    np.testing.assert_allclose(table["joint_excess_start_2"], excess, rtol=1e-12)
    assert (table["joint_status"] == 2).all() and "outside from the start: q2" in (out / "comparison.md").read_text()
    # the air velocity at the UAV is the mean wind (no deck: no ramp), 3 m/s towards +y
    series = pd.read_parquet(out / "timeseries.parquet")
    np.testing.assert_allclose(series[["v_air_x", "v_air_y", "v_air_z"]].to_numpy(), [[0.0, 3.0, 0.0]] * len(series),
                               rtol=0, atol=1e-12)
    assert (table["peak_wind_force"] > 0).all()
    # one number against a direct call of the library (the same compiled program)
    direct, _ = run_paper_environment_mjx(load_environment(env_file), t_max=t_max)
    np.testing.assert_allclose(table["mse_att"], direct["mse_att"], rtol=1e-12, atol=0)
