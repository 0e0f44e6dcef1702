"""The MJX level's records mapped onto the hinge level's time series (`arm.replay.mjx_quantities`)."""

import jax
import mujoco
import numpy as np
import pytest
from helpers import euler_zyx_scipy

from uavland_jax import Plant
from uavland_jax.arm import model as arm_model
from uavland_jax.arm.control import ArmGains, from_design
from uavland_jax.arm.replay import REPLAY_CTRL_ATOL, mjx_quantities, mjx_series_frame
from uavland_jax.arm.rollout import run_paper_mjx
from uavland_jax.controllers import CONTROLLERS, design
from uavland_jax.episode import DIVERGED

# one MJX compile per module, with most of XLA's optimisations off (conftest.py)
pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("quick_compiles")]

# short horizon: the compile (~20 s on the CPU) dominates; 0.5 s is 500 ticks per controller
_T_MAX = 0.5
# MJX (float64) against MuJoCo C kinematics of the same recorded state: only the order of
# floating-point operations differs (the C reference test measures ~1e-15 in qpos)
_POS_ATOL = 1e-12
# Euler angles of MuJoCo C's UAV orientation by scipy (another ZYX extraction) against the MJX
# record: float64 rounding of two rotation-matrix routes, away from gimbal lock (|theta| << 90 deg)
_ANGLE_ATOL = 1e-12
# joint torques MuJoCo applies for the recorded arm command (motor actuators, gear 1, unclamped):
# the command up to the actuator's float64 gear product
_TAU_ATOL = 1e-12


def _c_replay(rec, plant, ticks):
    """MuJoCo C's UAV Euler angles and actuator joint torques at the recorded state and command."""
    m = arm_model.set_plant_c(arm_model.build(1e-3), plant)
    i = arm_model.ids(m)
    d = mujoco.MjData(m)
    euler, tau = [], []
    for k in ticks:
        d.qpos[:], d.qvel[:] = rec.qpos[k], rec.qvel[k]
        # the arm's motors only: the UAV's thrust and attitude torques also load the arm's joints
        d.ctrl[:] = 0.0
        d.ctrl[:arm_model.N_ARM] = rec.ctrl[k, :arm_model.N_ARM]
        mujoco.mj_forward(m, d)
        euler.append(euler_zyx_scipy(d.xmat[i.uav_body].reshape(3, 3)))
        tau.append(d.qfrc_actuator[:arm_model.N_ARM].copy())
    return np.array(euler), np.array(tau)


@pytest.fixture(scope="module")
def flown():
    plant = Plant.ardrone()
    designs = {c: design(plant, c) for c in CONTROLLERS}
    _, rec = run_paper_mjx(plant, designs, t_max=_T_MAX, arm=ArmGains.paper(), return_record=True)
    one = {c: jax.tree_util.tree_map(lambda x, k=k: x[k], rec) for k, c in enumerate(CONTROLLERS)}
    return plant, {c: from_design(c, d) for c, d in designs.items()}, one


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_replay_gives_back_the_recorded_state_and_commands(flown, controller):
    plant, outer, rec = flown
    q = mjx_quantities(rec[controller], plant, outer[controller])
    # the outer law on the recorded states and summed integrators reproduces the recorded torques
    assert q["ctrl_error"] < REPLAY_CTRL_ATOL
    tracked = q["r_ee"] if controller == "model_free" else q["r_cm"]
    np.testing.assert_allclose(tracked, rec[controller].r, rtol=0, atol=_POS_ATOL)
    # angles and torques against MuJoCo C at the recorded states and commands (every 50th tick)
    ticks = np.arange(0, len(q["t"]), 50)
    euler_c, tau_c = _c_replay(rec[controller], plant, ticks)
    np.testing.assert_allclose(q["euler"][ticks], euler_c, rtol=0, atol=_ANGLE_ATOL)
    np.testing.assert_allclose(q["tau"][ticks], tau_c, rtol=0, atol=_TAU_ATOL)
    # u = -K xi: at t = 0 the state is the home posture at rest, so only the set-point term acts
    assert np.abs(q["a_EE"]).max() > 0.1 and np.isfinite(q["a_EE"]).all()
    if controller != "decoupling":
        assert (q["d_tau_att"] == 0.0).all()


def test_series_frame_keeps_100_hz(flown):
    plant, outer, rec = flown
    df = mjx_series_frame("decoupling", rec["decoupling"], plant, outer["decoupling"])
    np.testing.assert_allclose(np.diff(df["t"]), 0.01, atol=1e-12)
    assert len(df) == round(_T_MAX / 0.01) and {f"tau_{j}" for j in range(1, 8)} <= set(df.columns)


def test_commands_are_held_after_a_failure(flown):
    plant, outer, rec = flown
    k_fail = 200
    status = np.asarray(rec["coupled"].status).copy()
    status[k_fail:] = DIVERGED
    failed = rec["coupled"]._replace(status=status)
    q = mjx_quantities(failed, plant, outer["coupled"])
    full = mjx_quantities(rec["coupled"], plant, outer["coupled"])
    np.testing.assert_array_equal(q["a_EE"][:k_fail + 1], full["a_EE"][:k_fail + 1])
    np.testing.assert_array_equal(q["a_EE"][k_fail:], np.broadcast_to(full["a_EE"][k_fail], q["a_EE"][k_fail:].shape))
    np.testing.assert_array_equal(q["tau"][k_fail:], np.broadcast_to(full["tau"][k_fail], q["tau"][k_fail:].shape))
    np.testing.assert_array_equal(q["t"], full["t"])
