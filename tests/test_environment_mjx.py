"""The MJX level in an environment: the moving base's kinematics in closed form, MJX against the
MuJoCo C reference with a moving deck, wind, limits and sensing, how exactly the base follows the
deck, the deck at rest against the fixed base, and the hinge level against the MJX level.

MJX on the CPU compiles slowly, so every MJX run here is one member of ONE lax.map batch (one
program: moving base, wind, limits, sensing, observer), flown once per pytest process over a short horizon.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import uavland_jax as ul
from uavland_jax import hinge
from uavland_jax.arm import model as arm_model
from uavland_jax.arm.control import from_design
from uavland_jax.arm.reference import rollout_c
from uavland_jax.environment import deck as deck_mod
from uavland_jax.environment import hinge_level as hl
from uavland_jax.environment import mjx_level as ml
from uavland_jax.environment import wind as wind_mod
from uavland_jax.environment.limits import LWR4_POSITION_MAX_DEG, Limits
from uavland_jax.environment.mjx_reference import rollout_c_env
from uavland_jax.environment.model import Environment
from uavland_jax.environment.sensing import Sensing
from uavland_jax.rollout import Sim
from uavland_jax.scenario import DEFAULT_R0, Scenario

PLANT = ul.Plant.ardrone()
HORIZON = 0.6  # s: 600 ticks, ~2 s of MJX per member on a 2-core CPU once compiled
# One move whose set-point is not reached in the horizon (tol 1 mm): every member flies the same
# targets, so differences between members are the environment's alone.
SCENARIO = Scenario.create(r0=DEFAULT_R0, setpoints=np.asarray(DEFAULT_R0) + [[0.0, 0.0, 0.0], [0.04, 0.04, 0.0]],
                           tol=0.001, timeout=10.0)
LEVER = (-4.0, 1.0, 1.5)  # m: pitch and roll move the base by decimetres, not metres, in 0.6 s
_DESIGN = ul.design(PLANT, "decoupling")
OUTER = from_design("decoupling", _DESIGN)

# Same model, Euler step and control arithmetic in float64 in both engines: they differ in the order
# of floating-point operations only (the fixed-base tests measure ~1e-15 in qpos), and the deck's
# pose, the air velocity and the noise are the same input signals. The tolerances of
# tests/test_arm_mjx.py: 1e-9 in qpos, 1e-6 N m in the actuator commands.
_QPOS_ATOL = 1e-9
_CTRL_ATOL = 1e-6


def _env(deck_amp, *, wind=True, limits="tight", latency=0, noise=0.0, seed=0, ramp=0.0):
    """One member's environment; every member has the same structure (deck, wind, limits, sensing)."""
    drag = wind_mod.Drag.ardrone() if wind else wind_mod.Drag.ardrone(CdA=(0.0, 0.0, 0.0))
    w = wind_mod.Wind.create(speed=5.0 if wind else 0.0, direction=0.3, sigma=(1.0, 1.0, 0.5),
                             length=(50.0, 25.0, 5.0), gusts=(((3.0, -1.0, 0.0), 3.0, 0.2),), drag=drag)
    home = arm_model.Q_HOME
    if limits == "tight":  # joint 4 within home +- 2 mrad (the move leaves it), joint 2 to 140 deg, tau_att 0.1 N m
        upper = np.radians([170, 140, 170, 120, 170, 120, 170])
        lower = -upper
        lower[3], upper[3] = home[3] - 0.002, home[3] + 0.002
        lim = Limits.create(thrust_min=0.0, thrust_max=2 * 0.48 * 9.81, torque_max=(0.1, 0.1, 0.05),
                            joint_torque=(176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0), joint_lower=lower,
                            joint_upper=upper)
    else:
        lim = Limits.none()
    deck = deck_mod.DeckSine.create(deck_amp, 4.0, (0.0, 0.0, 0.0, 0.3, 0.1, 0.0), LEVER)
    return Environment(deck=deck, wind=w, limits=lim,
                       sensing=Sensing.create(latency=latency, noise_position=noise, noise_rate=noise, buffer=4),
                       seed=jnp.asarray(seed, jnp.int32), ramp=jnp.asarray(ramp))


A_FULL = (0.01, 0.01, 0.02, 0.004, 0.006, 0.003)  # m, rad: all six coordinates
HEAVE = (0.0, 0.0, 0.01, 0.0, 0.0, 0.0)
RAMP = 0.3  # s: the heave starts at rest (both levels start the UAV with the deck's velocity)
ZERO = (0.0,) * 6
# name: (environment, compensation (bias, feedforward, observer))
MEMBERS = {
    "compensated": (_env(A_FULL, latency=3, noise=1e-3, seed=1), (1.0, 1.0, 1.0)),
    "as_printed": (_env(A_FULL), (0.0, 0.0, 0.0)),
    "rest": (_env(ZERO, wind=False, limits=None), (0.0, 0.0, 0.0)),
    "heave_carried": (_env(HEAVE, wind=False, limits=None, ramp=RAMP), (1.0, 0.0, 0.0)),
    "heave_compensated": (_env(HEAVE, wind=False, limits=None, ramp=RAMP), (1.0, 1.0, 0.0)),
}
NAMES = list(MEMBERS)


def _stack(trees):
    return jax.tree.map(lambda *a: jnp.stack(a), *trees)


@pytest.fixture(scope="module")
def mjx_batch():
    envs = _stack([e for e, _ in MEMBERS.values()])
    comp = ml.Compensation(*(jnp.asarray(v) for v in np.asarray([c for _, c in MEMBERS.values()]).T))
    return ml.rollout_env_mjx(PLANT, OUTER, envs, comp, scenario=SCENARIO, t_max=HORIZON, batch="map", record=True,
                              env_batched=True)


def _member(tree, k):
    return jax.tree.map(lambda a: np.asarray(a[k]), tree)


@pytest.fixture(scope="module")
def signals():
    """Every member's exogenous signals (deck, air velocity, noise), the input of both engines:
    one jitted, vmapped call (eagerly each takes longer than the compile)."""
    envs = _stack([e for e, _ in MEMBERS.values()])
    n = int(round(HORIZON / 1e-3))
    return jax.jit(jax.vmap(lambda e: ml.signals(e, 1e-3, n)))(envs)


def _c_run(name, signals):
    env, comp = MEMBERS[name]
    return rollout_c_env(PLANT, OUTER, env, ml.Compensation.create(*comp), HORIZON, scenario=SCENARIO,
                         signals=_member(signals, NAMES.index(name)))


# ----------------------------------------------------------------------------- closed forms (no MJX)


def test_base_motion_against_the_deck_point_kinematics():
    """base_motion's angular velocity and acceleration (closed form over the ZYX rates) give the
    acceleration of any deck point as `deck.point_motion` does by forward-mode derivatives
    (an independent chain rule of d(q) = T + (R - I) lever), to rounding (1e-12 m/s^2)."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, qd, qdd = (jnp.asarray(rng.normal(0, s, 6)) for s in (0.3, 0.5, 0.7))
        lever = jnp.asarray(rng.normal(0, 5.0, 3))
        C = jnp.asarray(rng.normal(0, 1.0, 3))
        pm = deck_mod.point_motion(deck_mod.DeckPose(q, qd, qdd), lever)
        r = C + lever + pm.d  # where that deck point is now
        a = ml.coincident_acceleration(ml.base_motion(q, qd, qdd), C, r)
        np.testing.assert_allclose(a, pm.d_ddot, rtol=0, atol=1e-12)


def test_base_origin_and_deck_joints_against_mujoco():
    """The deck body's six joints put the arm's base where `base_origin` says and the pivot where
    the hinge level's deck point is (MuJoCo C kinematics, 1e-12 m)."""
    m = arm_model.build(moving_base=True)
    m_fixed = arm_model.build()
    d_fixed = mujoco.MjData(m_fixed)
    d_fixed.qpos[:] = arm_model.home_qpos(m_fixed)
    mujoco.mj_kinematics(m_fixed, d_fixed)
    r_pivot = d_fixed.site_xpos[arm_model.ids(m_fixed).ee_site].copy()
    arm_model.set_deck_c(m, r_pivot, np.asarray(LEVER))
    i = arm_model.ids(m)
    d = mujoco.MjData(m)
    d.qpos[:] = arm_model.home_qpos(m)
    q = np.array([0.2, -0.1, 0.3, 0.05, -0.04, 0.3])
    d.qpos[:6] = q[list(arm_model.DECK_FROM_POSE)]
    mujoco.mj_kinematics(m, d)
    C, off = arm_model.deck_frame(r_pivot, np.asarray(LEVER), np)
    np.testing.assert_allclose(d.xpos[i.base_body], ml.base_origin(d.qpos[:6], C, off, np), rtol=0, atol=1e-12)
    d_point = deck_mod.point_displacement(jnp.asarray(q), jnp.asarray(LEVER))
    np.testing.assert_allclose(d.site_xpos[i.ee_site], r_pivot + np.asarray(d_point), rtol=0, atol=1e-12)


def test_drag_load_is_the_hinge_levels():
    """drag_load (rotation matrix, world torque) equals wind.air_load (quaternion, body torque)."""
    rng = np.random.default_rng(4)
    quat = jnp.asarray(rng.normal(size=4))
    quat = quat / jnp.linalg.norm(quat)
    R = jnp.stack([hinge.rotate(quat, e) for e in jnp.eye(3)], axis=1)  # columns: the body axes
    drag = wind_mod.Drag.ardrone(c_lin=(0.1, 0.2, 0.3))
    v_air, v_cm = jnp.asarray(rng.normal(0, 5, 3)), jnp.asarray(rng.normal(0, 1, 3))
    F, tau_w = ml.drag_load(drag, R, v_air, v_cm)
    F_ref, tau_b = wind_mod.air_load(drag, quat, v_air, v_cm)
    np.testing.assert_allclose(F, F_ref, rtol=0, atol=1e-14)
    np.testing.assert_allclose(tau_w, R @ tau_b, rtol=0, atol=1e-14)


# ----------------------------------------------------------------------------- MJX against MuJoCo C


@pytest.mark.slow
@pytest.mark.parametrize("name", ["compensated", "as_printed"])
def test_mjx_matches_mujoco_c_in_an_environment(mjx_batch, signals, name):
    """Moving deck (all six coordinates), mean wind, Dryden turbulence and a gust, tight limits
    (attitude torque and joint 4's range), and for the compensated member latency, noise and the
    observer: MJX equals MuJoCo C within the fixed-base tolerances, and its saturation and
    joint-range metrics are those of the C run's demands and joint angles."""
    metrics, rec = mjx_batch
    k = NAMES.index(name)
    mr, mm = _member(rec, k), _member(metrics, k)
    tr = _c_run(name, signals)
    assert tr.qpos.shape == mr.qpos.shape
    np.testing.assert_allclose(mr.qpos, tr.qpos, rtol=0, atol=_QPOS_ATOL)
    np.testing.assert_allclose(mr.ctrl, tr.ctrl, rtol=0, atol=_CTRL_ATOL)
    np.testing.assert_allclose(mr.demand, tr.demand, rtol=0, atol=_CTRL_ATOL)
    np.testing.assert_array_equal(mr.idx, tr.idx)
    lim = MEMBERS[name][0].limits
    sat = np.abs(tr.demand[:, 8:11]) > np.asarray(lim.torque_max)
    assert sat.any() and not sat.all()  # the attitude torque limit binds part of the time
    np.testing.assert_allclose(mm.sat_torque, sat.mean(axis=0), rtol=0, atol=1e-12)
    excess = np.max(np.maximum(np.abs(tr.demand[:, 8:11]) - np.asarray(lim.torque_max), 0), axis=0)
    np.testing.assert_allclose(mm.excess_torque, excess, rtol=0, atol=_CTRL_ATOL)
    q_a = tr.qpos[:, 6:13]
    out = np.max(np.maximum(np.maximum(q_a - np.asarray(lim.joint_upper), np.asarray(lim.joint_lower) - q_a), 0),
                 axis=0)
    assert out[3] > 0 and mm.joint_status == 1  # joint 4 leaves its (tight) range: the run says so
    np.testing.assert_allclose(mm.joint_excess, out, rtol=0, atol=_QPOS_ATOL)
    assert mm.peak_wind_force > 0.5  # N: the wind is felt
    np.testing.assert_allclose(mm.base_follow, tr.base_follow.max(), rtol=1e-6, atol=1e-15)


@pytest.mark.slow
def test_base_follows_the_deck(mjx_batch):
    """At every tick the base's pose and rate are the deck's (qpos, qvel of the deck's dofs against
    the generator, 1e-12); within a tick Euler's step deviates by base_follow, bounded by
    dt^2 max|q_ddot| / 2 at the base's distance from the centre of rotation (plus rounding), far
    below the 1e-4 m target."""
    metrics, rec = mjx_batch
    k = NAMES.index("compensated")
    mr, mm = _member(rec, k), _member(metrics, k)
    env = MEMBERS["compensated"][0]
    t = mr.t
    q = np.asarray(jax.vmap(lambda tt: deck_mod.pose(env.deck, tt, jax.random.key(0)).q)(jnp.asarray(t)))
    np.testing.assert_allclose(mr.qpos[:, :6], q[:, list(arm_model.DECK_FROM_POSE)], rtol=0, atol=1e-12)
    amp, w = np.asarray(A_FULL), 4.0
    reach = np.linalg.norm(np.asarray(arm_model.BASE_POS) - np.asarray(DEFAULT_R0)) + np.linalg.norm(LEVER)
    bound = 1e-3**2 * w**2 * (np.linalg.norm(amp[:3]) + reach * np.linalg.norm(amp[3:]))  # twice dt^2 |q_ddot| / 2
    assert 0 < mm.base_follow < bound + 1e-12
    assert mm.base_follow < 1e-4


@pytest.mark.slow
def test_deck_at_rest_is_the_fixed_base(mjx_batch):
    """A deck of zero amplitude without wind or limits: the arm and UAV move as on the fixed base
    (MuJoCo C, `rollout_c`): the six extra dofs at rest change nothing but rounding."""
    _, rec = mjx_batch
    mr = _member(rec, NAMES.index("rest"))
    tr = rollout_c(PLANT, OUTER, HORIZON, scenario=SCENARIO)
    np.testing.assert_array_equal(mr.qpos[:, :6], 0.0)
    np.testing.assert_allclose(mr.qpos[:, 6:], tr.qpos, rtol=0, atol=_QPOS_ATOL)
    np.testing.assert_allclose(mr.ctrl, tr.ctrl, rtol=0, atol=_CTRL_ATOL)


# ----------------------------------------------------------------------------- hinge level against MJX level


@pytest.fixture(scope="module")
def hinge_heave():
    """The hinge level's CM in the heave (as printed and compensated) and without deck (one
    compile: the amplitudes are array leaves)."""
    sim = Sim(t_final=HORIZON, record_every=1)
    amps = jnp.asarray([HEAVE, ZERO])

    def one(amp, aug):
        env = Environment(deck=deck_mod.DeckSine(amplitude=amp, w=jnp.asarray(4.0), phase=jnp.zeros(6),
                                                 lever=jnp.asarray(LEVER)), ramp=jnp.asarray(RAMP))
        return hl.rollout_env(PLANT, _DESIGN.K, SCENARIO, "decoupling", env, sim, aug)[0].base.r_cm

    out = {}
    for aug in (hl.Augment(), hl.Augment(base_compensation=True)):
        r = [np.asarray(one(a, aug)) for a in amps]
        out[aug.name] = r
    return out


@pytest.mark.slow
def test_heave_at_both_levels(mjx_batch, hinge_heave):
    """A 1 cm heave at 4 rad/s. Physics says: with the pivot carried by the deck plus the command
    (the hinge level as printed; at the MJX level the moving-base bias without the feed-forward),
    the deck's effect on the UAV's CM, r(deck) - r(deck at rest), is the same at both levels up to
    how well the arm realises the commanded acceleration, which on a fixed base already differs
    between the levels by the UAV's swing reaching the arm through the hinge (the MJX and hinge
    CM paths of the same run). Measured on a 2-core x86 CPU: peak 3.8 mm, levels apart by 0.10 mm
    (2.7 %); tolerance 10 % of the peak. With compensation the effect vanishes at the hinge level (to
    rounding) and at the MJX level is 0.07 mm (1.8 % of the peak; the arm's tracking again);
    tolerance 5 %."""
    _, rec = mjx_batch
    r_rest = _member(rec, NAMES.index("rest"))
    r_car = _member(rec, NAMES.index("heave_carried"))
    r_comp = _member(rec, NAMES.index("heave_compensated"))
    # the MJX record is the state the controller saw at t_k; the hinge record the state after step k
    mjx_effect = r_car.r[1:] - r_rest.r[1:]
    hinge_effect = hinge_heave["as printed"][0][:-1] - hinge_heave["as printed"][1][:-1]
    peak = np.max(np.abs(hinge_effect))
    assert peak > 1e-3  # m: the deck does move the UAV
    np.testing.assert_allclose(mjx_effect, hinge_effect, rtol=0, atol=0.1 * peak)
    np.testing.assert_allclose(hinge_heave["base"][0], hinge_heave["base"][1], rtol=0, atol=1e-10)
    assert np.max(np.abs(r_comp.r - r_rest.r)) < 0.05 * peak


# ----------------------------------------------------------------------------- joint ranges at home


def test_home_posture_against_the_lwr_joint_ranges():
    """The home posture (`arm.model.Q_HOME`, zero = arm straight up, the LWR's own zero) has joint 2
    at 130.6 deg, outside the LWR 4+'s +-120 deg, and every other joint inside its range; an
    elbow-down posture with the flange up at this wrist position needs it (docs/environment.md,
    "Actuator limits"). `joint_status` reports such a joint as outside from the start (2), not as
    one that left its range (1), which is kept for a joint that started inside."""
    q = np.degrees(arm_model.Q_HOME)
    limit = np.asarray(LWR4_POSITION_MAX_DEG)
    outside = np.abs(q) > limit
    assert outside.tolist() == [False, True, False, False, False, False, False]
    assert 10.0 < abs(q[1]) - limit[1] < 11.0
    start = np.radians(np.maximum(np.abs(q) - limit, 0.0))
    assert int(ml.joint_status(jnp.asarray(start), jnp.asarray(start))) == 2  # only the home posture's excess
    left = start.copy()
    left[3] = 0.1
    assert int(ml.joint_status(jnp.asarray(start), jnp.asarray(left))) == 1  # joint 4 leaves as well
    assert int(ml.joint_status(jnp.zeros(7), jnp.zeros(7))) == 0


@pytest.mark.slow
def test_joint_excess_at_the_start_is_the_home_postures(mjx_batch):
    """`joint_excess_start` is the home posture's excursion beyond the ranges (every run starts
    there; the tight member widens joint 2 to 140 deg: none at the start, so its status is "left")."""
    metrics, _ = mjx_batch
    mm = _member(metrics, NAMES.index("as_printed"))
    lim = MEMBERS["as_printed"][0].limits
    q0 = arm_model.Q_HOME
    start = np.maximum(np.maximum(q0 - np.asarray(lim.joint_upper), np.asarray(lim.joint_lower) - q0), 0)
    np.testing.assert_allclose(mm.joint_excess_start, start, rtol=0, atol=_QPOS_ATOL)
    assert not start.any() and mm.joint_status == 1
    assert not _member(metrics, NAMES.index("rest")).joint_excess_start.any()  # no limits: nothing is outside
