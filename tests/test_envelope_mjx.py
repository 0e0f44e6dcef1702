"""The envelope at the MJX level: its cells and rows against a direct evaluation of every rollout
(the MJX level's closed loop flown on MuJoCo's C engine, `mjx_reference.rollout_c_env`, recorded and
judged here in numpy), the same disturbance for the same seed at the hinge and the MJX level, and the
worst rollout rendered as a GIF with MuJoCo.

MJX on the CPU compiles slowly (minutes per program with XLA's optimisations), so the study is tiny
(2 cells x 2 seeds x 0.6 s), it is the module's only MJX program (no worst series; the reference and
the animation's re-flight run on MuJoCo C), and the module compiles with
`jax_disable_most_optimizations` (the same arithmetic, less optimised code, a fraction of the
compile time).
"""

import mujoco
import numpy as np
import pytest

import uavland_jax as ul
from uavland_jax.arm.control import from_K
from uavland_jax.envelope import REASON_NAMES, cell_environments, load_envelope, parse, run_envelope
from uavland_jax.envelope.animate import animate, pick
from uavland_jax.envelope.criterion import LIMIT_FIELDS, LIMIT_REASONS
from uavland_jax.envelope.levels import batch_mode
from uavland_jax.environment import mjx_level as ml
from uavland_jax.environment.hinge_level import rollout_env
from uavland_jax.episode import COMPLETED, DIVERGED, NONFINITE, RUNNING, STATUS_NAMES, TIMEOUT
from uavland_jax.rollout import Sim
from uavland_jax.scenario import DEFAULT_R0, Scenario

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("quick_compiles")]  # tests/conftest.py

PLANT = ul.Plant.ardrone()
T_MAX = 0.6  # s: 600 ticks
DT = 1e-3
CASE = "decoupling/as printed"
# one 3 mm move with a 2 mm radius: reached within the horizon in calm water, so that the relative
# speed at touchdown is judged too; a ship's deck (Hs 2 m at 40 m lever) carries the arm away from it
SCENARIO = Scenario.create(r0=DEFAULT_R0, setpoints=[np.asarray(DEFAULT_R0) + [0.003, 0.0, 0.0]], tol=0.002,
                           timeout=0.5)
LIMITS = {"max_tilt_deg": 3.0, "max_path_dev": 0.004, "max_torque_frac": 0.6, "max_sat_time": 0.01,
          "max_rel_speed": 0.02}
CONFIG = {
    "name": "test_envelope_mjx", "level": "mjx", "controllers": ["decoupling"], "variants": ["as printed"],
    "seeds": 2, "seed": 11, "t_max": T_MAX,
    "environment": {"deck": {"lever": [-40.0, 0.0, 6.0], "ramp": 0.2, "sea": {"Hs": 1.0, "Tp": 6.0, "n_waves": 8}},
                    "wind": {"speed": 4.0, "turbulence": {"sigma": [1.0, 1.0, 0.5], "length": [50.0, 25.0, 5.0]}},
                    "limits": {}},
    "axes": {"Hs": {"values": [0.0, 2.0]}},
    "criterion": LIMITS,
    "output": {"rows": True, "quantiles": [0.5]},
    "report": {"worst": []},
}
SEEDS = (11, 12)
OUTER = from_K("decoupling", ul.design(PLANT, "decoupling").K)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("envelope_mjx")
    run_envelope(parse(CONFIG), out, scenario=SCENARIO)
    return out, load_envelope(out)


@pytest.fixture(scope="module")
def cell_envs():
    envs, _ = cell_environments(parse(CONFIG), dt=DT)
    return envs


def _env(envs, cell, seed):
    import jax
    import jax.numpy as jnp

    return jax.tree.map(lambda a: a[cell], envs).replace(seed=jnp.asarray(seed, jnp.int32))


KEYS = [(cell, seed) for cell in range(2) for seed in SEEDS]


@pytest.fixture(scope="module")
def signals(cell_envs):
    """Each (cell, seed)'s deck motion, air velocity and noise (`mjx_level.signals`), one jitted call."""
    import jax

    envs = jax.tree.map(lambda *a: np.stack(a), *[_env(cell_envs, c, s) for c, s in KEYS])
    sig = jax.jit(jax.vmap(lambda e: ml.signals(e, DT, int(round(T_MAX / DT)))))(envs)
    return {key: jax.tree.map(lambda a, k=k: np.asarray(a[k]), sig) for k, key in enumerate(KEYS)}


@pytest.fixture(scope="module")
def direct(cell_envs, signals):
    """Each (cell, seed) flown on MuJoCo C (`rollout_c_env`, the MJX level's reference: the same
    closed loop, equal to 1e-9 in qpos, tests/test_environment_mjx.py), recorded per tick."""
    from uavland_jax.environment.mjx_reference import rollout_c_env

    out = {}
    for key in KEYS:
        tr = rollout_c_env(PLANT, OUTER, _env(cell_envs, *key), ml.Compensation.create(), T_MAX, scenario=SCENARIO,
                           signals=signals[key])
        r = {f: np.asarray(getattr(tr, f)) for f in ("t", "qpos", "qvel", "r", "Phi", "idx", "status", "demand")}
        r["deck"] = signals[key].d_mid[: len(r["t"])]
        out[key] = r
    return out


def _cm_velocity(qpos, qvel, env):
    """UAV CM velocity (3,) from MuJoCo C: the body's translational Jacobian at its CM times qvel."""
    from uavland_jax.arm import model as am

    m = am.set_plant_c(am.build(DT, True), PLANT)
    am.set_deck_c(m, ml.system_env(DT, "float64", True)[4], np.asarray(env.deck.lever))
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(m, d)
    uav = am.ids(m).uav_body
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jacp, None, d.xipos[uav], uav)
    return jacp @ qvel


def _judge(r, env):
    """The criterion in numpy on a recorded rollout (docs/envelope.md): window, metrics, first reason."""
    status, t = r["status"], r["t"]
    ended = np.flatnonzero(status != RUNNING)  # the episode's end: its first decided check
    final = int(status[ended[0]]) if len(ended) else TIMEOUT
    t_end = float(t[ended[0]]) if len(ended) else len(t) * DT
    prev = np.r_[RUNNING, status[:-1]]  # the status before each tick's check
    sampled = (prev == RUNNING) & ~np.isin(status, [DIVERGED, NONFINITE])
    phi, theta = r["Phi"][:, 0], r["Phi"][:, 1]
    tilt = np.degrees(np.arccos(np.clip(np.cos(phi) * np.cos(theta), -1.0, 1.0)))
    r0 = r["r"][0]
    targets = r0 + (np.asarray(SCENARIO.setpoints) - np.asarray(SCENARIO.r0))
    starts = np.vstack([r0, targets[:-1]])
    a, b = starts[r["idx"]], targets[r["idx"]]
    s = np.clip(np.sum((r["r"] - a) * (b - a), 1) / np.sum((b - a) ** 2, 1), 0.0, 1.0)
    dev = np.linalg.norm(r["r"] - (a + s[:, None] * (b - a)), axis=1)
    tmax = np.asarray(env.limits.torque_max)
    demand = np.abs(r["demand"][:, 8:11])
    frac = np.max(demand / tmax, axis=1)
    sat = np.max(np.cumsum(demand > tmax, axis=0), axis=1) * DT
    rel = np.full(len(t), np.nan)
    done = np.flatnonzero(sampled & (status == COMPLETED))
    for i in done:  # the deck point's velocity at t_i: central difference of its midpoint displacements
        v_deck = (r["deck"][i] - r["deck"][i - 1]) / DT
        rel[i] = np.linalg.norm(_cm_velocity(r["qpos"][i], r["qvel"][i], env) - v_deck)
    series = [tilt, dev, frac, sat, rel]
    peaks = [np.max(np.where(sampled, x, 0.0)) for x in series[:4]] + [rel[done[0]] if len(done) else np.nan]
    limits = [LIMITS[k] for k in LIMIT_FIELDS]
    t_breach = [t[np.flatnonzero(sampled & (x > lim))[0]] if np.any(sampled & (x > lim)) else np.inf
                for x, lim in zip(series, limits, strict=True)]
    times = t_breach + [np.inf if final == COMPLETED else t_end]
    first = int(np.argmin(times))  # ties: the limits in their order, then the status
    success = final == COMPLETED and not np.any(np.isfinite(t_breach))
    reason = 0 if success else (int(LIMIT_REASONS[first]) if first < 5 else final)
    return {"success": success, "reason": reason, "t_fail": np.nan if success else times[first],
            "peak_tilt": peaks[0], "max_path_dev": peaks[1], "torque_frac": peaks[2], "sat_time": peaks[3],
            "rel_speed": peaks[4], "status": final, "t_end": t_end}


def test_cells_and_rows_equal_a_direct_evaluation_per_rollout(study, direct, cell_envs):
    _, (manifest, cells, _, rows, _) = study
    assert manifest["level"] == "mjx" and manifest["rollouts"] == 4 and batch_mode("mjx") == "map"
    ref = {key: _judge(r, _env(cell_envs, *key)) for key, r in direct.items()}
    for _, row in rows.iterrows():
        want = ref[int(row["cell"]), int(row["seed"])]
        assert (bool(row["success"]), int(row["reason"]), int(row["status"])) == \
            (want["success"], want["reason"], want["status"]), (row, want)
        # the same closed loop on two engines: 1e-9 in qpos (tests/test_environment_mjx.py), so 1e-7
        # relative in the metrics, and the same tick for every event
        for k in ("t_fail", "t_end", "peak_tilt", "max_path_dev", "torque_frac", "sat_time", "rel_speed"):
            np.testing.assert_allclose(row[k], want[k], rtol=1e-7, atol=1e-10, equal_nan=True, err_msg=k)
    for _, c in cells.iterrows():
        mine = [v for (cell, _), v in ref.items() if cell == c["cell"]]
        assert c["n"] == 2 and c["k"] == sum(v["success"] for v in mine)
        for code, name in REASON_NAMES.items():
            assert c[f"n_{name}"] == sum(v["reason"] == code for v in mine)
        np.testing.assert_allclose(c["mean_peak_tilt"], np.mean([v["peak_tilt"] for v in mine]), rtol=1e-7)
    # not trivial: a success, a breach of a user limit and an episode's own end among the four
    reasons = {v["reason"] for v in ref.values()}
    assert 0 in reasons and reasons & {int(x) for x in LIMIT_REASONS} and len(reasons) >= 2, ref
    assert np.isfinite([v["rel_speed"] for v in ref.values()]).any()


def test_the_same_seed_gives_the_same_disturbance_at_both_levels(signals, cell_envs):
    # the deck point's displacement and the air velocity of each tick: the hinge level's trajectory
    # against the MJX level's signals (what its episode, and the C reference above, fly) for one
    # seed: the same draws from the environment's keys, both in float64, rounding only; another
    # seed gives another realisation
    n = 200
    env = _env(cell_envs, 1, SEEDS[0])
    traj, _ = rollout_env(PLANT, ul.design(PLANT, "decoupling").K, SCENARIO, "decoupling", env,
                          Sim(t_final=n * DT, record=True, record_every=1))
    mine, other = signals[1, SEEDS[0]], signals[1, SEEDS[1]]
    np.testing.assert_allclose(np.asarray(traj.deck), mine.d_mid[:n], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(traj.v_air), mine.v_air[:n], rtol=0, atol=1e-12)
    assert np.max(np.abs(other.v_air[:n] - mine.v_air[:n])) > 1e-3
    assert np.max(np.abs(other.d_mid[:n] - mine.d_mid[:n])) > 1e-5


def test_the_worst_rollout_is_rendered_as_a_gif(study):
    from PIL import Image

    from uavland_jax.arm.render import gl_backend

    try:
        gl_backend()
    except RuntimeError as err:
        pytest.skip(str(err))
    out, (manifest, cells, _, rows, _) = study
    choice = pick(manifest, cells, rows)
    # the only case; its worst cell (the rough one); the seed that broke the dominant limit first
    bad = rows[(rows["cell"] == choice["cell"]) & ~rows["success"]]
    assert choice["case"] == CASE and choice["cell"] == int(cells.sort_values(["p", "cell"]).iloc[0]["cell"])
    if len(bad):
        first = bad[bad["reason"] == int(bad["reason"].mode().iloc[0])].sort_values(["t_fail", "seed"]).iloc[0]
        assert choice["seed"] == int(first["seed"])
    info = animate(out, out / "animation.gif", max_frames=4, width=160, height=120, scenario=SCENARIO)
    # 600 ticks every max(1 / (20 fps x 1 ms), 600 / 4) = 150 ticks: frames at ticks 0, 150, 300, 450
    assert info["frames"] == 4 and info["every"] == 150 and info["flown"] == "mjx" and info["engine"] == "c"
    # the re-flight is the study's rollout: the same end and status as its row
    row = rows[(rows["cell"] == info["cell"]) & (rows["seed"] == info["seed"])].iloc[0]
    assert info["t_end"] == pytest.approx(float(row["t_end"]), abs=1e-9)
    assert info["status"] == STATUS_NAMES[int(row["status"])]
    with Image.open(info["path"]) as gif:
        assert gif.n_frames == 4 and gif.size == (160, 120)
        frames = []
        for k in range(gif.n_frames):
            gif.seek(k)
            frames.append(np.asarray(gif.convert("RGB"), float))
    assert all(f[40:].std() > 5.0 for f in frames)  # below the label: a picture, not a blank
    assert any(np.any(f[40:] != frames[0][40:]) for f in frames[1:])  # that changes over the rollout
    from uavland_jax.report.envelope import write_envelope_report

    page = write_envelope_report(out, out / "report")
    assert "animation.gif" in page.read_text() and (out / "report" / "animation.gif").exists()


def test_animate_command_names_a_bad_choice(study):
    # the choice is checked before anything is flown or rendered
    from typer.testing import CliRunner

    from uavland_jax.cli import app

    out, _ = study
    res = CliRunner().invoke(app, ["envelope-animate", str(out), "--case", "coupled/base"])
    assert res.exit_code != 0 and "case: expected one of" in res.output
    res = CliRunner().invoke(app, ["envelope-animate", str(out), "--cell", "7"])
    assert res.exit_code != 0 and "cell: expected one of 0..1, found 7" in res.output
