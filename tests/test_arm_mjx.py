"""MJX closed loop against the MuJoCo C reference, loop == lax.map == vmap, statuses."""

import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax import Plant
from uavland_jax.arm.control import OuterGains, paper_gains
from uavland_jax.arm.reference import rollout_c
from uavland_jax.arm.rollout import batch_mode, rollout, run_paper_mjx, system
from uavland_jax.rollout import STATUS_NAMES
from uavland_jax.scenario import DEFAULT_R0, Scenario

# its time is compiling two MJX programs (conftest.py)
pytestmark = pytest.mark.usefixtures("quick_compiles")

# Same model, same Euler step, same control arithmetic in float64: the two engines differ only in
# the order of floating-point operations. Measured max |qpos_MJX - qpos_C| ~1e-15 over 1.5 s for all
# three controllers; 1e-9 leaves room for other BLAS/XLA builds while still catching any modelling
# difference (a wrong field, a one-step lag, a missed set-point switch), which shows up >= 1e-6.
_QPOS_ATOL = 1e-9
_CTRL_ATOL = 1e-6  # N m; torques are O(40) N m and amplify qpos differences by the gains
_HORIZON = 1.5  # s
# Short sequence: the first set-point (the start) is reached at once, the second (5.7 cm away,
# 3 cm radius) within ~1 s by the stable designs; the paper-model coupled design diverges.
_SCENARIO = Scenario.create(r0=DEFAULT_R0, setpoints=np.asarray(DEFAULT_R0) + [[0.0, 0.0, 0.0], [0.04, 0.04, 0.0]],
                            tol=0.03, timeout=_HORIZON)
_NAMES = ("model_free", "coupled_exact", "decoupling", "coupled")
# A non-default UAV, so the per-configuration model fields (m, J, l) are exercised.
_PLANT = dict(m=0.6, J_xx=0.007, J_yy=0.008, J_zz=0.013, l=0.09)


@pytest.fixture(scope="module")
def mjx_run():
    g = paper_gains()
    return run_paper_mjx(Plant.ardrone(**_PLANT), {n: g[n] for n in _NAMES}, _SCENARIO, batch="map",
                         t_max=_HORIZON, return_record=True)


@pytest.mark.slow
@pytest.mark.parametrize("k,name", list(enumerate(_NAMES[:3])))
def test_mjx_matches_mujoco_c(mjx_run, k, name):
    _, rec = mjx_run
    tr = rollout_c(Plant.ardrone(**_PLANT), paper_gains()[name], _HORIZON, scenario=_SCENARIO)
    assert tr.final_status not in (2, 3)
    assert rec.qpos.shape[1] == tr.qpos.shape[0]
    np.testing.assert_allclose(rec.qpos[k], tr.qpos, rtol=0, atol=_QPOS_ATOL)
    np.testing.assert_allclose(rec.ctrl[k], tr.ctrl, rtol=0, atol=_CTRL_ATOL)
    np.testing.assert_array_equal(rec.idx[k], tr.idx)
    assert np.linalg.norm(rec.r[k, -1] - rec.r[k, 0]) > 0.02  # the point really moved


@pytest.mark.slow
def test_statuses_are_rows(mjx_run):
    """Stable designs complete; the paper-model coupled y design is unstable on the true hinged
    dynamics (docs/models.md, "The coupled y instability") and comes back as a "diverged" row, not an exception. The
    statuses agree with the C reference's."""
    df, rec = mjx_run
    assert list(df["controller"]) == list(_NAMES)
    assert list(df["status_name"]) == ["completed"] * 3 + ["diverged"]
    assert set(df["status_name"]) <= set(STATUS_NAMES.values())
    assert np.all((df["t_complete"].iloc[:3] > 0.1) & (df["t_complete"].iloc[:3] < _HORIZON))
    cols = ["mse_pos", "mse_att", "max_path_dev", "peak_tilt", "tau_peak", "tau_peak_7"]
    assert np.all(np.isfinite(df[cols].to_numpy()))
    tr = rollout_c(Plant.ardrone(**_PLANT), paper_gains()["coupled"], _HORIZON, scenario=_SCENARIO)
    assert tr.final_status == df["status"].iloc[3]
    assert abs(tr.t[-1] - df["t_end"].iloc[3]) < 1e-9


@pytest.mark.slow
def test_initial_attitude_matches_mujoco_c():
    """Scenario.euler0 at the MJX level: the ball joint starts turned so that the UAV has that
    world attitude (arm at home), in MJX and in the C reference alike, and the runs agree.

    Flown by the fixture's compiled program (its batch of four, horizon and set-point count; the
    scenario, plant and gains are arguments), so no MJX program is compiled for it: the four
    controllers on the default UAV hold the start (the same set-point twice), decoupling's run is
    checked against C over the whole 1.5 s."""
    eu = np.array([0.05, -0.04, 0.2])
    sc = Scenario.create(r0=DEFAULT_R0, setpoints=[DEFAULT_R0, DEFAULT_R0], tol=0.03, timeout=_HORIZON, euler0=eu)
    g = paper_gains()
    outer = OuterGains(K=jnp.stack([g[n].K for n in _NAMES]), use_cm=jnp.stack([g[n].use_cm for n in _NAMES]))
    _, rec = rollout(Plant.ardrone(), outer, scenario=sc, batch="map", t_max=_HORIZON, record=True)
    k = _NAMES.index("decoupling")
    tr = rollout_c(Plant.ardrone(), g["decoupling"], _HORIZON, scenario=sc)
    np.testing.assert_allclose(np.asarray(rec.Phi[k, 0]), eu, atol=1e-3)  # after the first 1 ms step
    np.testing.assert_allclose(tr.Phi[0], eu, atol=1e-3)
    np.testing.assert_allclose(np.asarray(rec.qpos[k]), tr.qpos, rtol=0, atol=_QPOS_ATOL)
    np.testing.assert_allclose(np.asarray(rec.ctrl[k]), tr.ctrl, rtol=0, atol=_CTRL_ATOL)
    assert np.max(np.abs(np.asarray(rec.Phi[k, -1]))) < np.max(np.abs(eu))  # the PD law brings it back


@pytest.mark.slow
def test_vmap_matches_mujoco_c():
    """vmap (the GPU path) == MuJoCo C over two ticks (vmapped MJX is ~0.5 s a tick on the CPU);
    lax.map is checked against C above, so loop == map == vmap."""
    g = paper_gains()
    plant = Plant.ardrone(l=jnp.array([0.06, 0.1]))
    outer = OuterGains(K=jnp.stack([g["model_free"].K, g["decoupling"].K]),
                       use_cm=jnp.stack([g["model_free"].use_cm, g["decoupling"].use_cm]))
    _, rec = rollout(plant, outer, batch="vmap", t_max=0.002, record=True)
    for k in range(2):
        tr = rollout_c(Plant.ardrone(l=float(plant.l[k])), OuterGains(outer.K[k], outer.use_cm[k]), 0.002)
        np.testing.assert_allclose(np.asarray(rec.qpos[k]), tr.qpos, rtol=0, atol=_QPOS_ATOL)
        np.testing.assert_allclose(np.asarray(rec.ctrl[k]), tr.ctrl, rtol=0, atol=_CTRL_ATOL)


def test_importing_the_mjx_levels_prints_nothing():
    """MJX's notice that its optional Warp backend is absent stays out of the package's output."""
    code = "import uavland_jax.arm.rollout, uavland_jax.environment.mjx_level, uavland_jax.cli"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout == "", out.stdout


def test_system_is_built_once_and_batch_mode_is_checked():
    """`system` is cached per (dt_sim, dtype): every rollout of a process closes over the same MJX
    model, so jit's caches (keyed on it) are not missed by a rebuilt copy."""
    assert system(1e-3, "float64") is system(1e-3, "float64")
    assert batch_mode("map") == "map" and batch_mode("vmap") == "vmap" and batch_mode() == "map"  # CPU
    with pytest.raises(ValueError, match="batch: expected"):
        batch_mode("pmap")

