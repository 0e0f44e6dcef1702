"""The hinge level in an environment against theory: off by default, deck motion through the
closed-loop linear model (exact linearisation, ZOH discretisation), perfect base-motion
compensation, constant wind (integral action, settled tilt), the disturbance observer, latency,
saturation."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import linalg

import uavland_jax as ul
import uavland_jax.environment as env
from uavland_jax.environment import hinge_level as hl
from uavland_jax.linearize import _to_hinge_state, paper_coordinate_dynamics
from uavland_jax.rollout import Sim, rollout, tracked

PLANT = ul.Plant.ardrone()
R0 = (0.6, 0.0, 0.5)
# hover at the start, no moves (four equal set-points: the default scenario's shapes, one compile)
HOLD = ul.Scenario.create(r0=R0, setpoints=[R0] * 4, timeout=1e3)
SIM = Sim(t_final=20.0)  # one horizon for every test: each (controller, environment structure) compiles once
LEVER = np.array([-40.0, 0.0, 6.0])
CASES = {"model_free": "paper", "coupled": "exact", "decoupling": "paper"}  # designs stable on the hinge


def _design(controller):
    return ul.design(PLANT, controller, model=CASES[controller])


def _deck(amplitude, w, ramp=0.0):
    return env.Environment(deck=env.DeckSine(amplitude=jnp.asarray(amplitude), w=jnp.asarray(w),
                                             phase=jnp.zeros(6), lever=jnp.asarray(LEVER)), ramp=jnp.asarray(ramp))


@pytest.mark.parametrize("controller", ["decoupling"])
def test_environment_off_is_the_rollout(controller):
    d = _design(controller)
    tr, m = rollout(PLANT, d.K, ul.Scenario.default(), controller, SIM)
    tr2, m2 = hl.rollout_env(PLANT, d.K, ul.Scenario.default(), controller, None, SIM)
    for a, b in zip(jax.tree.leaves((tr, m)), jax.tree.leaves((tr2.base, m2.base)), strict=True):
        np.testing.assert_array_equal(a, b)  # the same arithmetic, bit for bit


# ----------------------------------------------------------------------------- linear reference


@functools.cache  # several tests linearise the same controller (eager jacobians, read-only results)
def _closed_loop_parts(controller):
    """Open loop (plant + integrators) A_o (18, 18), B_o (18, 6) and the law u = F s, at hover."""
    d = _design(controller)
    track_ee = controller == "model_free"
    z0 = jnp.concatenate([jnp.asarray(R0), jnp.zeros(9)])
    x_h = _to_hinge_state(PLANT, z0)
    track0 = tracked(PLANT, x_h, track_ee)[0]

    def f(s, u):
        z = z0 + s[:12]
        x = _to_hinge_state(PLANT, z)
        return jnp.concatenate([paper_coordinate_dynamics(PLANT, z, u), track0 - tracked(PLANT, x, track_ee)[0],
                                -ul.hinge.euler_zyx(x.q)])

    def law(s):
        z = z0 + s[:12]
        x = _to_hinge_state(PLANT, z)
        r, r_dot = tracked(PLANT, x, track_ee)
        fb = ul.Feedback(r_dot=r_dot, r_rel=r - track0, w=x.w, euler=ul.hinge.euler_zyx(x.q), int_r=s[12:15],
                         int_euler=s[15:18])
        c = ul.control(d.K, controller, fb)
        return jnp.concatenate([c.a_EE, c.d_tau_att])

    s0, u0 = jnp.zeros(18), jnp.zeros(6)
    A = np.asarray(jax.jacfwd(f, 0)(s0, u0))
    B = np.asarray(jax.jacfwd(f, 1)(s0, u0))
    F = np.asarray(jax.jacfwd(law)(s0))
    for x in (A, B, F):
        x.setflags(write=False)
    return A, B, F


def _zoh(A, B, dt):
    n, p = B.shape
    E = linalg.expm(np.block([[A, B], [np.zeros((p, n + p))]]) * dt)
    return E[:n, :n], E[:n, n:]


def _deck_input(amplitude, w):
    """Complex amplitude of the deck point's linearised acceleration for q = amplitude sin(w t)."""
    J = np.zeros((3, 6))
    J[:, :3] = np.eye(3)
    for j in range(3):
        J[:, 3 + j] = np.cross(np.eye(3)[j], LEVER)  # d(R lever)/d(angle_j) at rest
    Q = -1j * np.asarray(amplitude)  # sin(w t) = Re(-i e^{i w t})
    return -(w**2) * (J @ Q)


def _fit(t, y, w):
    """Complex amplitude Y of y ~ c + Re(Y e^{i w t}) by least squares."""
    M = np.stack([np.ones_like(t), np.cos(w * t), np.sin(w * t)], 1)
    coef = np.linalg.lstsq(M, y, rcond=None)[0]
    return coef[1] - 1j * coef[2]


FREQS = (0.7, 2.0)  # rad/s, ship-motion band
DOFS = {"heave": (0, 0, 0.01, 0, 0, 0), "pitch": (0, 0, 0, 0, 1e-4, 0)}  # 1 cm heave, 0.1 mrad pitch (4 mm)
T_FIT = 10.0  # s at the end of the 20 s run


# one controller keeps the CI time down (each compiles its own program); the model-free and coupled
# closed loops are checked against the same linear model in the constant-wind test
@pytest.mark.parametrize("controller", ["decoupling"])
def test_deck_response_equals_the_linear_model(controller):
    """Small sinusoidal heave and pitch, no compensation: the steady-state amplitude and phase of
    the CM position and the tilt equal the closed-loop linear model's (exact linearisation at hover,
    the law held over each step and the deck acceleration at the step's midpoint: the rollout's
    discretisation, so the ZOH is not an error term)."""
    d = _design(controller)
    sim = SIM
    cases = [(dof, w) for dof in DOFS for w in FREQS]
    trs = [hl.rollout_env(PLANT, d.K, HOLD, controller, _deck(DOFS[dof], w), sim)[0] for dof, w in cases]
    tr = jax.tree.map(lambda *a: jnp.stack(a), *trs)
    A, B, F = _closed_loop_parts(controller)
    Phi, Gam = _zoh(A, B, sim.dt)
    cm0 = np.asarray(R0)
    for n, (dof, w) in enumerate(cases):
        t = np.asarray(tr.base.t[n])
        sel = t > sim.t_final - T_FIT
        a_hat = _deck_input(DOFS[dof], w)
        rhs = Gam[:, :3] @ a_hat * np.exp(1j * w * sim.dt / 2)
        S = np.linalg.solve(np.exp(1j * w * sim.dt) * np.eye(18) - (Phi + Gam @ F), rhs)
        sim_amp = np.array([_fit(t[sel], np.asarray(tr.base.r_cm[n, sel, i]) - cm0[i], w) for i in range(3)]
                           + [_fit(t[sel], np.asarray(tr.base.euler[n, sel, 1]), w)])
        lin_amp = np.array([S[0], S[1], S[2], S[7]])
        scale = np.max(np.abs(lin_amp))
        # left over: nonlinear terms relative to the 1e-3-size deviations (~1e-4 relative), the
        # transient of the slowest closed-loop pole (>= 2.5 1/s) after 10 s (< 1e-9) and RK4 (~1e-10): 1e-3 of the
        # largest response component, or 1e-3 rad in phase; the response itself is O(1e-3 m).
        assert scale > 1e-6
        np.testing.assert_allclose(sim_amp, lin_amp, atol=1e-3 * scale, err_msg=f"{controller} {dof} w={w}")


def test_deck_response_with_latency_equals_the_delayed_linear_model():
    """With sensing on (20 ticks of latency, no noise) the controller acts on the state of 20 ms ago
    and integrates what it saw: the discrete linear model with the feedback delayed by 20 steps."""
    controller, L = "decoupling", 20
    d = _design(controller)
    sim = SIM
    sensing = env.Sensing.create(latency=L, buffer=32)
    w = 2.0
    e = dataclasses.replace(_deck(DOFS["heave"], w), sensing=sensing)
    tr, _ = hl.rollout_env(PLANT, d.K, HOLD, controller, e, sim)
    A, B, F = _closed_loop_parts(controller)
    # plant-only discretisation; the integrators are the controller's Euler sums of what it saw
    Phi, Gam = _zoh(A[:12, :12], B[:12], sim.dt)
    E = A[12:, :12]  # d/dt int = E z (the tracked-point and angle errors)
    Fz, Fi = F[:, :12], F[:, 12:]
    zk, lag = np.exp(1j * w * sim.dt), np.exp(-1j * w * L * sim.dt)
    M = np.block([[zk * np.eye(12) - Phi - Gam @ Fz * lag, -Gam @ Fi],
                  [-sim.dt * E * lag, (zk - 1) * np.eye(6)]])
    rhs = np.concatenate([Gam[:, :3] @ _deck_input(DOFS["heave"], w) * np.exp(1j * w * sim.dt / 2), np.zeros(6)])
    S = np.linalg.solve(M, rhs)
    t = np.asarray(tr.base.t)
    sel = t > sim.t_final - T_FIT
    sim_amp = np.array([_fit(t[sel], np.asarray(tr.base.r_cm[sel, i]) - R0[i], w) for i in (0, 2)])
    lin_amp = np.array([S[0], S[2]])
    np.testing.assert_allclose(sim_amp, lin_amp, atol=1e-3 * np.max(np.abs(lin_amp)))
    # and the latency matters: without it the response differs by more than the tolerance
    S0 = np.linalg.solve(M + np.block([[Gam @ Fz * (lag - 1), np.zeros((12, 6))],
                                       [sim.dt * E * (lag - 1), np.zeros((6, 6))]]), rhs)
    assert np.max(np.abs(np.array([S0[0], S0[2]]) - lin_amp)) > 1e-2 * np.max(np.abs(lin_amp))


@pytest.mark.parametrize("controller", ["decoupling"])
def test_perfect_base_compensation_cancels_the_deck(controller):
    """Measured deck acceleration subtracted from the command (no latency): the world-frame pivot
    acceleration is the designed law's, so the run equals the fixed-base run to rounding, while
    without compensation the same deck moves the UAV by centimetres."""
    d = _design(controller)
    amp = [0.0, 0.0, 0.3, 0.01, 0.02, 0.0]  # 0.3 m heave, 0.01 rad roll, 0.02 rad pitch at 0.9 rad/s
    scenario = ul.Scenario.default()
    comp = hl.rollout_env(PLANT, d.K, scenario, controller, _deck(amp, 0.9, ramp=2.0), SIM,
                          hl.Augment(base_compensation=True))[0]
    ref = rollout(PLANT, d.K, scenario, controller, SIM)[0]
    # rounding of (a - a_deck) + a_deck, O(1e-16) m/s^2 per step, through the closed loop
    np.testing.assert_allclose(comp.base.r_cm, ref.r_cm, atol=1e-10)
    np.testing.assert_allclose(comp.base.euler, ref.euler, atol=1e-10)
    # the arm absorbed the deck, and without compensation the same deck moves the UAV
    free = hl.rollout_env(PLANT, d.K, scenario, controller, _deck(amp, 0.9, ramp=2.0), SIM)[0]
    assert np.max(np.abs(np.asarray(free.base.r_cm - ref.r_cm))) > 0.01


# ----------------------------------------------------------------------------- constant wind

U = 3.0  # m/s towards +x


def _wind_env(**limits):
    e = env.Environment(wind=env.Wind.create(speed=U), ramp=jnp.asarray(2.0))
    if limits:
        base = env.Limits.none()
        e = e.replace(limits=dataclasses.replace(base, **{k: jnp.asarray(v) for k, v in limits.items()}))
    return e


@pytest.mark.parametrize("controller", ["model_free", "coupled"])
def test_constant_wind_integral_action_and_settled_tilt(controller):
    """The integral states remove the tracked point's steady error; the settled pitch equals the
    linear model's steady state under the wind's torque about the pivot (l + z_cp) F, F = rho/2
    CdA_x U^2; with the observer, its estimate converges to that torque."""
    d = _design(controller)
    sim = SIM
    drag = env.Drag.ardrone()
    F0 = 0.5 * 1.225 * float(drag.CdA[0]) * U**2
    tau = (float(PLANT.l) + float(drag.r_cp[2])) * F0
    A, B, Fm = _closed_loop_parts(controller)
    n = 15  # int Phi~ is integrated but unused by these two laws: leave its pure integrators out
    s_ss = -np.linalg.solve((A + B @ Fm)[:n, :n], (B[:, 3:] @ np.array([0.0, tau, 0.0]))[:n])
    tr, _ = hl.rollout_env(PLANT, d.K, HOLD, controller, _wind_env(), sim)
    theta = float(tr.base.euler[-1, 1])
    # nonlinear terms at a few degrees of tilt (cos theta, theta^3 / 6 relative): < 1e-3 relative
    np.testing.assert_allclose(theta, s_ss[7], rtol=3e-3, atol=1e-9)
    assert abs(theta) > 0.01  # the wind visibly tilts the UAV
    track = np.asarray(tr.base.r_ee[-1] if controller == "model_free" else tr.base.r_cm[-1])
    target = np.asarray(R0) - (np.array([0, 0, float(PLANT.l)]) if controller == "model_free" else 0)
    # after 18 s the slowest pole (>= 1.4 1/s) has decayed by e^-25: only rounding is left
    np.testing.assert_allclose(track, target, atol=1e-8)
    if controller == "coupled":
        tr_o, _ = hl.rollout_env(PLANT, d.K, HOLD, controller, _wind_env(), sim, hl.Augment(observer=True))
        d_hat = np.asarray(tr_o.d_hat[-1])
        theta_o = float(tr_o.base.euler[-1, 1])
        # the observer's steady estimate is the torque about the pivot at the settled attitude
        np.testing.assert_allclose(d_hat[1], tau * np.cos(theta_o), rtol=1e-4)
        assert abs(theta_o) < 1e-3 * abs(theta)  # fed forward, it cancels the tilt


def test_torque_saturation_is_applied_and_measured():
    """A pitch-torque limit below what the moves and the wind need: the applied torque never exceeds
    it and the metrics count the saturated steps; infinite limits give the unlimited run exactly."""
    d = _design("coupled")
    scenario = ul.Scenario.default()  # the moves (the hold scenario's metrics window ends at once)
    free, m_free = hl.rollout_env(PLANT, d.K, scenario, "coupled", _wind_env(), SIM)
    same, m_same = hl.rollout_env(PLANT, d.K, scenario, "coupled", _wind_env(torque_max=[np.inf] * 3), SIM)
    np.testing.assert_array_equal(free.base.euler, same.base.euler)
    assert float(np.max(m_same.sat_torque)) == 0.0
    lim = 0.005  # N m, below the ~0.018 N m the PD law must hold against the wind alone
    tight, m = hl.rollout_env(PLANT, d.K, scenario, "coupled", _wind_env(torque_max=[1.0, lim, 1.0]), SIM)
    assert np.all(np.abs(np.asarray(tight.tau_att[:, 1])) <= lim + 1e-15)
    assert float(m.sat_torque[1]) > 0.1 and float(m.excess_torque[1]) > 0.0
    assert float(m.sat_torque[0]) == 0.0 and float(m.excess_torque[0]) == 0.0


def test_seed_batch_loop_equals_vmap():
    """Monte Carlo over seeds: vmap over the Environment's seed equals one call per seed, and the
    seed matters (Dryden turbulence)."""
    d = _design("coupled")
    e = _wind_env()
    e = e.replace(wind=dataclasses.replace(e.wind, sigma=jnp.asarray([0.5, 0.5, 0.3])))
    seeds = jnp.asarray([1, 2], jnp.int32)
    loop = [hl.rollout_env(PLANT, d.K, HOLD, "coupled", e.replace(seed=s), SIM)[0].base.euler for s in seeds]
    batched = jax.jit(jax.vmap(lambda s: hl.rollout_env_jit(PLANT, d.K, HOLD, "coupled", e.replace(seed=s), SIM,
                                                            hl.Augment(), hl.ObserverGains.default())[0].base.euler))
    vm = batched(seeds)
    for i in range(2):
        np.testing.assert_allclose(vm[i], loop[i], atol=1e-13)  # batched rounding only
    assert np.max(np.abs(np.asarray(loop[0] - loop[1]))) > 1e-4
