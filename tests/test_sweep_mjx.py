"""The "mjx" sweep level (`uavland_jax.sweep.levels.mjx`): end to end, against `arm.rollout` called
directly, failed designs as rows, traceability, and the dry run of `sweeps/mjx_check.toml`.

Cost on the CPU: one MJX compilation of the level's program (~15 s, shared by every case and by
the example config, which has the same chunk shape and horizon), one of `arm.rollout`'s (~15 s),
and 4 s rollouts at ~1e4 ticks/s.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax import Plant, design
from uavland_jax.arm import from_design, rollout
from uavland_jax.scenario import Scenario
from uavland_jax.sweep import load, load_config, parse, run
from uavland_jax.sweep.cases import cases
from uavland_jax.sweep.evaluate import design_chunk, evaluate_chunk
from uavland_jax.sweep.levels.mjx import columns, n_ticks, program, sweep_inputs
from uavland_jax.sweep.levels.scenario import horizon, scenario_of
from uavland_jax.sweep.sampling import DesignSpace
from uavland_jax.sweep.status import Status

pytestmark = pytest.mark.slow

EXAMPLE = Path(__file__).resolve().parent.parent / "sweeps" / "mjx_check.toml"
# As the example (4 s horizon, 2 cm moves), with the UAV starting yawed by 5 deg (Scenario.euler0),
# so that the per-design scenario path carries a nonzero initial attitude.
SCENARIO = {"timeout": 1.0, "scale": 0.05, "tol": 0.01, "psi0_deg": 5.0}
# Three designs (the example's chunk shape, so both share one MJX compilation) of the model-free
# controller (its design compiles fastest). f = 0.5 puts k_theta below m g l: criterion (12) fails,
# the UAV's attitude loop is unstable, and the model-free design (which ignores the UAV) is ok
# while its rollout diverges.
CONFIG = {
    "name": "mjx-test",
    "controllers": ["model_free"],
    "levels": ["mjx"],
    "plant": {"k_theta": "f * m * g * l"},
    "params": {"f": {"values": [2.4, 0.5, 2.8]}},
    "scenario": SCENARIO,
}
ROLLOUT_COLUMNS = ["rollout_status", "t_complete", "t_end", "segments", "mse_pos", "mse_att", "max_path_dev",
                   "peak_acc", "peak_dtau", "peak_tilt", "tau_peak"] + [f"tau_peak_{j}" for j in range(1, 8)]
METRICS = ["t_complete", "t_end", "segments", "mse_pos", "mse_att", "max_path_dev", "peak_acc", "peak_dtau",
           "peak_tilt", "tau_peak"]


def quiet(_line: str) -> None:
    pass


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("mjx") / "res"
    run(parse(CONFIG), out, log=quiet, tty=False)
    return load(out).sort_values(["controller", "design"]).reset_index(drop=True)


def rows(df, controller):
    return df[df["controller"] == controller].set_index("design")


def test_mjx_level_rows(results):
    df = results
    assert len(df) == 3 and set(df["level"]) == {"mjx"} and set(df["controller"]) == {"model_free"}
    for col in ROLLOUT_COLUMNS:
        assert col in df.columns, col
    done = df.loc[[0, 2]]
    # every 5 % move reached within its 1 s
    assert done["ok"].all() and (done["status"] == "ok").all()
    assert (done["rollout_status"] == 0).all() and (done["segments"] == 4).all()
    assert ((done["t_complete"] > 0) & (done["t_complete"] < 4.0)).all() and (done["tau_peak"] > 0).all()
    np.testing.assert_array_equal(df["tau_peak"], df[[f"tau_peak_{j}" for j in range(1, 8)]].max(axis=1))
    # k_theta < m g l: the design is ok, the flight is not; a failed row, not an error
    bad = df.loc[1]
    assert not bad["criterion_y"] and bad["ok_x"] and not bad["ok"]
    assert bad["status"] == "rollout_timeout" and bad["rollout_status"] == 1 and np.isnan(bad["t_complete"])
    assert bad["peak_tilt"] > 20.0 and bad["segments"] < 4
    finite = df[[c for c in ROLLOUT_COLUMNS if c != "t_complete"]].to_numpy(float)
    assert np.isfinite(finite).all()


def test_metrics_equal_arm_rollout(results):
    """A completing and a failing design, flown by `arm.rollout` directly for the same plants,
    gains and scenario. Tolerance 1e-9: the same `simulate` arithmetic in another XLA program
    (other batch arguments) rounds differently in the last digits, which 4000 ticks of a
    closed loop amplify to ~1e-11 (peak tilt)."""
    plant = Plant.ardrone(k_theta=jnp.asarray(results["k_theta"].to_numpy()[:2]))
    outer = from_design("model_free", design(plant, "model_free"))
    r0 = np.asarray(Scenario.default().r0)
    scenario = Scenario.create(r0, r0 + 0.05 * (np.asarray(Scenario.default().setpoints) - r0), 1.0, 0.01,
                               euler0=(0.0, 0.0, np.radians(5.0)))
    metrics, _ = rollout(plant, outer, scenario=scenario, batch="map")
    for k in range(2):
        row = results.loc[k]
        assert int(metrics.status[k]) == row["rollout_status"]
        for name in METRICS:
            np.testing.assert_allclose(row[name], np.asarray(getattr(metrics, name))[k], rtol=1e-9, atol=1e-12,
                                       err_msg=f"design {k}: {name}")
        np.testing.assert_allclose(row[[f"tau_peak_{j}" for j in range(1, 8)]].to_numpy(float),
                                   np.asarray(metrics.tau_peak_j)[k], rtol=1e-9, atol=1e-12)


def chunk(config=CONFIG, controller="model_free"):
    space = DesignSpace(parse(config))
    case = next(c for c in cases(space.config) if c.controller == controller)
    params = space.params(jnp.arange(space.size))
    return space, case, params, design_chunk(space, case, params)


def test_nonfinite_gains_give_a_failed_row(results):
    """NaN gains (a failed placement) fly as zero gains and come back nonfinite with NaN metrics;
    the other designs of the chunk are untouched."""
    space, case, params, d = chunk()
    x = d.placements["x"]
    bad = dataclasses.replace(d, placements={**d.placements, "x": x._replace(K=x.K.at[1].set(jnp.nan))})
    args, flyable = sweep_inputs(space, case, params, bad)
    np.testing.assert_array_equal(flyable, [True, False, True])
    assert np.isfinite(np.asarray(args[1].K)).all()
    cols = columns(space, case, params, bad)
    assert int(cols["rollout_status"][1]) == 3 and int(cols["status_code"][1]) == Status.ROLLOUT_NONFINITE
    assert all(np.isnan(float(cols[c][1])) for c in METRICS if c != "segments") and int(cols["segments"][1]) == 0
    ref = rows(results, "model_free")
    for c in METRICS:
        # 1e-9 as above: the gains designed here, outside the sweep's jitted design program, differ
        # in the last digit, and the closed loop amplifies that to ~4e-12 (peak tilt)
        np.testing.assert_allclose(np.asarray(cols[c])[[0, 2]], ref.loc[[0, 2], c].to_numpy(), rtol=1e-9, err_msg=c)


def test_level_is_traceable():
    """The level's `columns` inside jit (abstract evaluation: tracing, not compiling), on both batch paths,
    and a program first built inside a trace (its cached MJX model must not be a leaked tracer)."""
    space, case, params, d = chunk()
    out = jax.eval_shape(lambda p, dd: evaluate_chunk(space, case, p, dd), params, d)
    assert {"ok", "status", "K_x_11", "coeffs_achieved_x_0", *ROLLOUT_COLUMNS} <= set(out)
    assert out["mse_pos"].shape == (3,) and out["status"].dtype == jnp.int8
    args, _ = sweep_inputs(space, case, params, d)
    for batch in ("map", "vmap"):  # vmap: the GPU path
        # dt_sim 2 ms: a model no other test has built, so it is first built inside this trace
        cold = jax.eval_shape(lambda *a, b=batch: program(5, dt_sim=2e-3, batch=b)(*a), *args)
        assert cold.tau_peak_j.shape == (3, 7)
    assert jax.eval_shape(program(5, dt_sim=2e-3), *args).status.shape == (3,)
    assert n_ticks(space) == 4000 and horizon(space) == 4.0
    sc = scenario_of(space, params)
    np.testing.assert_allclose(sc.setpoints[0, 0] - sc.r0[0], [0.02, 0.0, 0.0], atol=1e-15)


def test_dry_run(results, tmp_path):
    """`uavland sweep --dry-run` on an mjx config (this module's, so the programs are compiled
    already), and the plan of the example config `sweeps/mjx_check.toml`."""
    from typer.testing import CliRunner

    from uavland_jax.cli import app
    from uavland_jax.sweep import dry_run

    path = tmp_path / "mjx.toml"
    path.write_text(
        'name = "mjx-test"\ncontrollers = ["model_free"]\nlevels = ["mjx"]\n'
        '[plant]\nk_theta = "f * m * g * l"\n[params]\nf = { values = [2.4, 0.5, 2.8] }\n'
        '[scenario]\ntimeout = 1.0\nscale = 0.05\ntol = 0.01\npsi0_deg = 5.0\n'
    )
    assert load_config(path).hash() == parse(CONFIG).hash()
    prefix = ["sweep"] if len(app.registered_commands) + len(app.registered_groups) > 1 else []
    out = tmp_path / "res"
    r = CliRunner().invoke(app, [*prefix, str(path), "--dry-run", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "designs: 3" in r.output and "model_free/paper/mjx" in r.output
    assert "estimated time" in r.output and "device memory per chunk" in r.output and not out.exists()
    example = load_config(EXAMPLE)
    plan = dry_run(example, time_it=False)
    assert example.levels == ["mjx"] and "designs: 3" in plan and "rows: 9" in plan
