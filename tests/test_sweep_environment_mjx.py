"""Sweeps with `[environment]` at the mjx level (`uavland_jax.sweep.levels.mjx_environment`): the rows
against `rollout_env_mjx` flown directly and against the MuJoCo C reference, common random numbers
across controllers, and the config's checks.

One MJX program for the module: the sweep's (2 designs x 2 seeds, a 0.4 s horizon, base-motion
compensation and the observer on) is the one `rollout_env_mjx` compiles for the same batch, so the
direct flight reuses it (asserted: one compilation). The C reference flies one design's two seeds
on MuJoCo's C engine (a Python loop). The module compiles with most of XLA's optimisations off
(`quick_compiles`, tests/conftest.py: the same arithmetic; the 1e-12 row check compares one program
with itself, the C check is at 1e-7). Measured in CPU seconds of the pytest process on a 2-core x86
CPU, jax 0.10.2: 133 s optimised, 84 s so.
"""

from __future__ import annotations

import numpy as np
import pytest

from uavland_jax import Plant, Scenario, design
from uavland_jax.arm import model as arm_model
from uavland_jax.arm.control import from_design
from uavland_jax.environment import parse as parse_environment
from uavland_jax.environment.hinge_level import Augment
from uavland_jax.episode import COMPLETED, DIVERGED, NONFINITE, RUNNING, TIMEOUT
from uavland_jax.scenario import DEFAULT_R0, DEFAULT_SETPOINTS
from uavland_jax.sweep import ConfigError, load, parse, run

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("quick_compiles")]  # tests/conftest.py

TIMEOUT_S = 0.1  # s per segment: a 0.4 s horizon (400 ticks); the first segment's timeout ends the window
SCALE = 0.05
DT = 1e-3
# Every part of the environment on, with random parts whose seed matters: a harmonic deck (heave and
# pitch) on a 6 m lever, mean wind with Dryden turbulence and a gust, a binding roll-torque limit and
# sensing (latency and noise). The wind speed is a sweep axis (two designs).
ENV = {
    "seed": 5,
    "seeds": 2,
    "augment": "base+observer",
    "deck": {"lever": [-6.0, 0.0, 1.0], "ramp": 0.05,
             "sine": {"amplitude": [0.0, 0.0, 0.02, 0.0, 0.01, 0.0], "w": 4.0}},
    "wind": {"speed": {"values": [2.0, 6.0]}, "direction_deg": 90.0,
             "turbulence": {"sigma": [1.0, 1.0, 0.4], "length": [20.0, 10.0, 2.0]},
             "gusts": [{"amplitude": [0.0, 2.0, 0.0], "length": 1.0, "onset": 0.02}]},
    "limits": {"torque": [0.02, 0.05, 0.05]},
    "sensing": {"latency": 2, "noise": {"position": 0.001, "angle_deg": 0.1}},
}
CONFIG = {"name": "env-mjx", "controllers": ["decoupling"], "levels": ["mjx"],
          "scenario": {"timeout": TIMEOUT_S, "scale": SCALE}, "environment": ENV}
PLANT = Plant.ardrone()


def quiet(_line: str) -> None:
    pass


def _envs(df):
    """Each (row, seed)'s environment, built from the TOML table at the row's axis value (design-major)."""
    table = {k: v for k, v in ENV.items() if k not in ("seeds", "augment")}
    out = []
    for speed in df["env_wind_speed"]:
        cfg = parse_environment({**table, "wind": {**table["wind"], "speed": float(speed)}})
        for s in range(ENV["seeds"]):
            out.append(cfg.build(m=float(PLANT.m), g=float(PLANT.g)).replace(seed=np.int32(ENV["seed"] + s)))
    return out


def _scenario():
    r0, sp = np.asarray(DEFAULT_R0), np.asarray(DEFAULT_SETPOINTS)
    return Scenario.default(timeout=TIMEOUT_S, tol=Scenario.default().tol, setpoints=r0 + SCALE * (sp - r0))


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """The sweep's rows, each (row, seed)'s environment and their exogenous signals (one jitted call)."""
    import jax

    from uavland_jax.environment import mjx_level as ml

    out = tmp_path_factory.mktemp("env_mjx") / "res"
    run(parse(CONFIG), out, log=quiet, tty=False)
    df = load(out).sort_values("design").reset_index(drop=True)
    envs = _envs(df)
    stacked = jax.tree.map(lambda *a: np.stack(a), *envs)
    n = int(round(4 * TIMEOUT_S / DT))
    sig = jax.jit(jax.vmap(lambda e: ml.signals(e, DT, n)))(stacked)
    return df, envs, stacked, jax.tree.map(np.asarray, sig)


@pytest.fixture(scope="module")
def direct(study):
    """`rollout_env_mjx` on the same 4 configurations (2 designs x 2 seeds), and how many programs
    the sweep's and this flight compiled together."""
    import jax
    import jax.numpy as jnp

    from uavland_jax.environment import mjx_level as ml

    df, _, stacked, _ = study
    plant = Plant(**{f: jnp.full(4, float(getattr(PLANT, f))) for f in PLANT.__dataclass_fields__})
    outer = from_design("decoupling", design(plant, "decoupling"))
    comp = ml.Compensation.of(Augment(base_compensation=True, observer=True))
    comp = ml.Compensation(*(jnp.full(4, float(v)) for v in (comp.bias, comp.feedforward, comp.observer)))
    # `rollout_env_mjx`'s function and arguments, placed as the sweep places its own (on its one
    # device, committed) so that the two share one compilation (a placement is part of jit's key)
    fn, args, _, shape = ml.prepare_env(plant, outer, stacked, comp, scenario=_scenario(), t_max=4 * TIMEOUT_S,
                                        batch="map", env_batched=True)
    assert shape == (4,) and fn is ml._compiled(DT, "float64", 400, False, "map", True, True)
    metrics, _ = fn(*jax.device_put(args, jax.sharding.SingleDeviceSharding(jax.devices()[0])))
    return metrics, fn._cache_size()


def _seed_columns(m, k):
    """The sweep's per-seed metrics of configuration k of `mjx_level.EnvMetrics` (batched), by column."""
    b = m.base
    out = {name: float(np.asarray(getattr(b, name))[k]) for name in
           ("t_end", "mse_pos", "mse_att", "max_path_dev", "peak_acc", "peak_dtau", "peak_tilt", "tau_peak")}
    for name in ("sat_thrust", "excess_thrust", "peak_excursion", "peak_wind_force", "base_follow"):
        out[name] = float(np.asarray(getattr(m, name))[k])
    for i, a in enumerate("xyz"):
        out[f"sat_torque_{a}"] = float(np.asarray(m.sat_torque)[k, i])
        out[f"excess_torque_{a}"] = float(np.asarray(m.excess_torque)[k, i])
    for j in range(7):
        out[f"tau_peak_{j + 1}"] = float(np.asarray(b.tau_peak_j)[k, j])
        out[f"joint_excess_{j + 1}"] = float(np.asarray(m.joint_excess)[k, j])
    for name in ("sat_joint", "excess_joint", "joint_excess"):
        out[name] = float(np.max(np.asarray(getattr(m, name))[k]))
    return out


def test_rows_equal_rollout_env_mjx(study, direct):
    """Each row's aggregates are those of `rollout_env_mjx` flown directly on the row's plant, gains,
    scenario, environment (the TOML table at the row's wind speed) and seeds, with the compensation
    and observer of `augment` built here. Tolerance 1e-12: the same program (one compilation for both,
    asserted) on inputs assembled independently; only how the inputs were computed may round."""
    from uavland_jax.sweep.levels.environment import FLOAT_METRICS
    from uavland_jax.sweep.levels.mjx_environment import MJX_METRICS

    df, _, _, _ = study
    metrics, n_programs = direct
    assert n_programs == 1  # the sweep's program served the direct flight: the model closed over, shared
    assert len(df) == 2 and set(df["level"]) == {"mjx"}
    status = np.asarray(metrics.base.status).reshape(2, 2)
    joint = np.asarray(metrics.joint_status).reshape(2, 2)
    for r, row in df.iterrows():
        per = [_seed_columns(metrics, 2 * r + s) for s in range(2)]
        assert row["rollout_status"] == status[r].max() and row["landed"] == np.mean(status[r] == COMPLETED)
        assert row["joint_status"] == (1 if (joint[r] == 1).any() else 2 if (joint[r] == 2).any() else 0)
        assert row["joint_left"] == np.mean(joint[r] == 1)
        for name in (*FLOAT_METRICS, *MJX_METRICS):
            v = np.array([p[name] for p in per])
            np.testing.assert_allclose(row[name], v.mean(), rtol=1e-12, atol=1e-15, err_msg=name)
            np.testing.assert_allclose(row[f"{name}_worst"], v.max(), rtol=1e-12, atol=1e-15, err_msg=name)
    # the comparison sees something: the limit binds (in the windier design), the seeds differ, the
    # axis reaches the rows
    assert df["sat_torque_x"].iloc[1] > 0 and (df["mse_att_worst"] > df["mse_att"]).all()
    assert df["peak_wind_force"].iloc[1] > df["peak_wind_force"].iloc[0] and (df["tau_peak"] > 0).all()
    assert (df["peak_excursion"] > 0.005).all()  # the deck moves the pivot (compensated by the law)


def test_designs_that_cannot_fly_are_nonfinite_rows(direct):
    """A design whose gains are not finite (a failed placement) flies zero gains (`levels.mjx`) and
    its row comes back nonfinite with NaN metrics; the other design's row is untouched."""
    import jax
    import jax.numpy as jnp

    from uavland_jax.rollout import Status
    from uavland_jax.sweep.levels.environment import by_seed
    from uavland_jax.sweep.levels.mjx_environment import aggregate, grounded
    from uavland_jax.sweep.status import Status as SweepStatus

    m = by_seed(direct[0], (2,), 2)
    all_fly = aggregate(m)
    cols = aggregate(grounded(m, jnp.asarray([True, False])))
    assert int(cols["rollout_status"][1]) == Status.NONFINITE
    assert int(cols["status_code"][1]) == SweepStatus.ROLLOUT_NONFINITE
    assert int(cols["segments"][1]) == 0 and float(cols["landed"][1]) == 0.0 and int(cols["joint_status"][1]) == 0
    for name, v in cols.items():
        np.testing.assert_array_equal(np.asarray(v)[0], np.asarray(all_fly[name])[0], err_msg=name)
        if jnp.issubdtype(v.dtype, jnp.floating) and name not in ("landed", "joint_left"):
            assert np.isnan(float(v[1])), name
    assert jax.tree.structure(cols) == jax.tree.structure(all_fly)


def _c_metrics(tr, env, sig_mv):
    """The episode's metrics in numpy from a MuJoCo C trajectory (`episode.run`, order "before": each
    tick's check on the state before the step, its peaks and means over the sampled ticks)."""
    status, t = tr.status, tr.t
    ended = np.flatnonzero(status != RUNNING)
    final = int(status[ended[0]]) if len(ended) else TIMEOUT
    prev = np.r_[RUNNING, status[:-1]]
    sampled = (prev == RUNNING) & ~np.isin(status, [DIVERGED, NONFINITE])
    n = sampled.sum()
    phi, theta = tr.Phi[:, 0], tr.Phi[:, 1]
    tilt = np.degrees(np.arccos(np.clip(np.cos(phi) * np.cos(theta), -1.0, 1.0)))
    r0 = tr.r[0]
    targets = r0 + sig_mv
    starts = np.vstack([r0, targets[:-1]])
    a, b = starts[tr.idx], targets[tr.idx]
    s = np.clip(np.sum((tr.r - a) * (b - a), 1) / np.sum((b - a) ** 2, 1), 0.0, 1.0)
    dev = np.linalg.norm(tr.r - (a + s[:, None] * (b - a)), axis=1)
    lim = env.limits
    tmax = np.asarray(lim.torque_max)
    att = np.abs(tr.demand[:, 8:11])
    q = tr.qpos[:, arm_model.N_DECK:arm_model.N_DECK + 7]  # the arm's joints after the deck's six
    excess_q = np.maximum(np.maximum(q - np.asarray(lim.joint_upper), np.asarray(lim.joint_lower) - q), 0.0)
    w = sampled[:, None]
    out = {"status": final, "t_end": float(t[ended[0]]) if len(ended) else len(t) * DT,
           "peak_tilt": tilt[sampled].max(), "max_path_dev": dev[sampled].max(),
           "mse_att": np.sum(np.where(w, tr.Phi**2, 0.0)) * np.degrees(1.0) ** 2 / (3 * n),
           "mse_pos": np.sum(np.where(w, (tr.r - b) ** 2, 0.0)) / (3 * n)}
    for i, ax in enumerate("xyz"):
        out[f"sat_torque_{ax}"] = np.mean(att[sampled, i] > tmax[i])
        out[f"excess_torque_{ax}"] = np.max(np.maximum(att[sampled, i] - tmax[i], 0.0))
    for j in range(7):
        out[f"tau_peak_{j + 1}"] = np.abs(tr.ctrl[sampled, j]).max()
        out[f"joint_excess_{j + 1}"] = excess_q[sampled, j].max()
    return out


def test_a_row_against_mujoco_c(study):
    """The windier design's row against its two seeds flown on MuJoCo's C engine (`mjx_reference.
    rollout_c_env`: the same closed loop, the same deck, air velocity and noise as input) and judged
    here in numpy. Tolerance 1e-7 relative: the two engines agree to ~1e-9 in qpos over such runs
    (tests/test_environment_mjx.py, which also compares rollout_env_mjx with it tick by tick), which
    the metrics carry at ~1e-9 relative; the saturation fractions count the same ticks."""
    import jax

    from uavland_jax.environment import mjx_level as ml
    from uavland_jax.environment.mjx_reference import rollout_c_env

    df, envs, _, sig = study
    outer = from_design("decoupling", design(PLANT, "decoupling"))
    comp = ml.Compensation.of(Augment(base_compensation=True, observer=True))
    scenario = _scenario()
    mv = np.asarray(scenario.setpoints) - np.asarray(scenario.r0)
    ref = []
    for k in (2, 3):  # design 1 (6 m/s), seeds 0 and 1 (design-major)
        tr = rollout_c_env(PLANT, outer, envs[k], comp, 4 * TIMEOUT_S, scenario=scenario,
                           signals=jax.tree.map(lambda a, k=k: a[k], sig))
        ref.append(_c_metrics(tr, envs[k], mv))
    row = df.iloc[1]
    assert row["rollout_status"] == max(r["status"] for r in ref)
    for name in ref[0]:
        if name == "status":
            continue
        v = np.array([r[name] for r in ref])
        np.testing.assert_allclose(row[name], v.mean(), rtol=1e-7, atol=1e-10, err_msg=name)
        np.testing.assert_allclose(row[f"{name}_worst"], v.max(), rtol=1e-7, atol=1e-10, err_msg=name)
    assert ref[0]["sat_torque_x"] > 0 and ref[0]["mse_att"] != ref[1]["mse_att"]


def test_the_same_seed_gives_two_controllers_the_same_disturbance(study):
    """Common random numbers: the environments the mjx level flies for two controllers of one sweep
    are leaf for leaf the same (so are the deck motion, air velocity and noise drawn from them);
    another seed is another realisation. No MJX program: the inputs and the signals only."""
    import jax
    import jax.numpy as jnp

    from uavland_jax.sweep.cases import cases
    from uavland_jax.sweep.evaluate import design_chunk
    from uavland_jax.sweep.levels.mjx_environment import sweep_inputs
    from uavland_jax.sweep.sampling import DesignSpace

    _, _, _, sig = study
    space = DesignSpace(parse({**CONFIG, "controllers": ["decoupling", "model_free"]}))
    params = space.params(jnp.arange(space.size))
    envs = []
    for case in cases(space.config):
        args, flyable = sweep_inputs(space, case, params, design_chunk(space, case, params))
        assert bool(np.all(flyable))
        envs.append(args[3])
    assert jax.tree.structure(envs[0]) == jax.tree.structure(envs[1])
    for a, b in zip(jax.tree.leaves(envs[0]), jax.tree.leaves(envs[1]), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(np.asarray(envs[0].seed), [5, 6, 5, 6])  # design-major, seed + [0, 2)
    # the signals the study flew (environments built from the TOML table here): seeds differ, the
    # two designs' deck motion (not swept) is the same at the same seed
    assert np.max(np.abs(sig.v_air[0] - sig.v_air[1])) > 1e-2 and np.max(np.abs(sig.noise[0] - sig.noise[1])) > 0
    np.testing.assert_array_equal(sig.noise[0], sig.noise[2])
    np.testing.assert_array_equal(sig.q[0], sig.q[3])


def test_config_checks():
    """The mjx level takes `[environment]` (with or without the hinge level); an environment needs a
    rollout level; an initial attitude is refused with the mjx level (its environment episode
    starts upright), not at the hinge level."""
    assert parse(CONFIG).environment.augment == "base+observer"
    assert parse({**CONFIG, "levels": ["linear", "hinge", "mjx"]}).levels == ["linear", "hinge", "mjx"]
    with pytest.raises(ConfigError, match="environment: used by the rollout levels, expected levels with 'hinge' "
                                          r"or 'mjx', found \['linear'\]"):
        parse({**CONFIG, "levels": ["linear"]})
    tilted = {**CONFIG, "scenario": {**CONFIG["scenario"], "psi0_deg": {"values": [0.0, 5.0]}}}
    with pytest.raises(ConfigError, match=r"the mjx level flies an environment from the upright start, expected no "
                                          r"initial attitude in \[scenario\] \(or 0\), found \['psi0_deg'\]"):
        parse(tilted)
    assert parse({**tilted, "levels": ["hinge"]}).levels == ["hinge"]
    assert parse({**CONFIG, "scenario": {**CONFIG["scenario"], "phi0_deg": 0.0}}).levels == ["mjx"]
