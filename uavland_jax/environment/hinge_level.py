"""The Section IV episode at the hinge level in an `Environment`: moving deck, wind, limits, sensing,
and the controllers' base-motion compensation and disturbance observer.

The episode is `uavland_jax.episode`'s event mode (switching rule, statuses, freezing after a
failure, metrics), as for `uavland_jax.rollout`; this module gives it a hinge level whose `act`
adds, inside each 1 kHz step:

- Deck: the pivot's world acceleration is the commanded one plus the acceleration of the deck
  point that carries it, `deck.point_motion` at the nominal lever arm, evaluated at the step's
  midpoint and held over the step (the arm's own motion relative to the deck does not change the
  lever arm or add Coriolis terms at this level: its excursion is a few decimetres against a
  lever of tens of metres). The pivot starts at rest on the deck (its world velocity is the deck
  point's). The metric `peak_excursion` is the largest distance of the pivot from where its start
  point has moved with the deck: the arm's reach for the scenario's moves plus, with compensation,
  for absorbing the deck motion.
- Wind: the air velocity (mean + Dryden + gusts) is held over the step (mean and turbulence ramp in
  with the deck over `Environment.ramp`, so that the UAV is not hit by a step of the mean wind at
  t = 0); the drag force at the CM
  and the torque about it are evaluated in every RK4 stage (they depend on the UAV's velocity and
  attitude) and enter the hinged dynamics exactly as the torque they exert about the pivot,
  c x R^T F + tau_cm with c = (0, 0, l): a force at the CM changes the rotational equation of
  hinge.py by that torque and passes its remainder to the hinge (the pivot is driven).
- Limits: the attitude torque tau_att = (7) + d_tau_att is clipped per body axis in every RK4
  stage. The collective thrust (m g, the paper's assumption) is clipped to its range too, but at
  this level it does not move the UAV (hinge.py), so thrust saturation is reported, not flown.
  Per rollout: fraction of running steps with each actuator saturated, and the peak of the demand
  beyond its limit. Joint limits belong to the MJX level.
- Sensing: the controller sees the tracked point's position and velocity, the Euler angles and the
  body rates of `latency` ticks ago, each with Gaussian noise; with sensing on, the controller's
  integral states integrate what it sees (held over the step) instead of the true state.
- Base-motion compensation (`Augment.base_compensation`): the measured deck acceleration is
  subtracted from the commanded pivot acceleration, so that the world-frame pivot acceleration is
  the designed law's: without latency this cancels the deck exactly.
- Disturbance observer (`Augment.observer`): an extended-state observer of the body rates with the
  unknown torque about the pivot as its extra state,

      w_hat' = w_dot_model(measured state, known inputs) + d_hat / J_p + 2 w_o (w - w_hat),
      d_hat' = w_o^2 J_p (w - w_hat),

  (error dynamics (s + w_o)^2 per axis for a constant torque; J_p the pivot inertia; Euler steps
  at the control rate), fed forward through the torque channel: d_tau_att -= d_hat. It estimates
  what the model does not know: the wind's torque, and the deck's when it is not compensated. This
  gives the model-free and coupled controllers a torque command they do not have as printed. The
  bandwidth w_o [rad/s] (`ObserverGains`) is a design parameter. The observer's model takes the
  commanded torque, so a saturated torque shows up in d_hat as a disturbance (no anti-windup).

With `Environment()` and no augmentation the level performs exactly the arithmetic of
`rollout.hinge_level` (tested equal to `rollout.rollout`). Saturation fractions are
`episode.Applied.means` (mean over the sampled window), the excess, excursion and wind-force peaks
`episode.Applied.peaks`.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from uavland_jax import episode, hinge
from uavland_jax.controllers import Feedback, control
from uavland_jax.environment import deck as deck_mod
from uavland_jax.environment import sensing as sensing_mod
from uavland_jax.environment import wind as wind_mod
from uavland_jax.environment.limits import saturate
from uavland_jax.environment.model import Environment
from uavland_jax.plant import Plant
from uavland_jax.rollout import Loop, Sim, Trajectory, _check_controller, _resolve, hinge_level, hinge_path, tracked
from uavland_jax.scenario import Scenario


@dataclasses.dataclass(frozen=True)
class Augment:
    """Controller additions (static; module docstring)."""

    base_compensation: bool = False
    observer: bool = False

    @property
    def name(self) -> str:
        """'as printed', 'base', 'observer' or 'base+observer'."""
        parts = [n for n, on in (("base", self.base_compensation), ("observer", self.observer)) if on]
        return "+".join(parts) or "as printed"


AUGMENTS = (Augment(), Augment(base_compensation=True), Augment(base_compensation=True, observer=True))
"""The variants `uavland paper --environment` compares: as printed, compensated, compensated + observer."""


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ObserverGains:
    """Design parameters of the disturbance observer.

    Attributes:
      bandwidth: (...) [rad/s] w_o, the double pole of the observer's error dynamics.
    """

    bandwidth: jax.Array

    @classmethod
    def default(cls) -> ObserverGains:
        """w_o = 20 rad/s: above the paper's closed loops (|lam| <= 9.7) and far below the 1 kHz rate."""
        return cls(bandwidth=jnp.asarray(20.0))


class EnvMetrics(NamedTuple):
    """`episode.Metrics` plus the disturbance and saturation metrics of one rollout (sampled window)."""

    base: episode.Metrics
    sat_thrust: jax.Array  # fraction of sampled steps with the thrust demand outside its range
    sat_torque: jax.Array  # (3,) fraction of sampled steps with |tau_att,i| demand beyond its limit
    excess_thrust: jax.Array  # N, peak demand beyond the thrust range
    excess_torque: jax.Array  # (3,) N m, peak demand beyond each torque limit
    peak_excursion: jax.Array  # m, largest pivot distance from its deck point
    peak_wind_force: jax.Array  # N, largest drag force on the UAV


class EnvTrajectory(NamedTuple):
    """`rollout.Trajectory` plus the environment's series (same sampling)."""

    base: Trajectory
    deck: jax.Array  # (T, 3) m, displacement of the pivot's deck point
    v_air: jax.Array  # (T, 3) m/s, air velocity at the UAV
    tau_att: jax.Array  # (T, 3) N m, attitude torque applied (after saturation), at the step start
    d_hat: jax.Array  # (T, 3) N m, observer's torque estimate (zero without observer)


class EnvLoop(NamedTuple):
    """State of the level: the hinge level's `Loop`, the tick counter and the environment's states
    (each None where its part is off): Dryden filter (5,), measurement ring buffer (B, 15),
    observer estimates w_hat (3,) [rad/s] and d_hat (3,) [N m]."""

    loop: Loop
    tick: jax.Array
    turb: Any = None
    buf: Any = None
    w_hat: Any = None
    d_hat: Any = None


_PEAKS = ("excess_thrust", "excess_torque", "peak_excursion", "peak_wind_force")
_MEANS = ("sat_thrust", "sat_torque")


def environment_level(plant: Plant, K: dict[str, jax.Array], controller: str, r0: jax.Array, dt: Any,
                      env: Environment, augment: Augment, observer: ObserverGains,
                      p_rest: jax.Array) -> tuple[episode.Level, Any]:
    """The hinge level in an environment (module docstring): `episode.Level` over `EnvLoop`.

    Args:
      plant, K, controller, r0, dt: as `rollout.hinge_level` (scalar leaves, one dtype).
      env: one `Environment`; augment: static additions; observer: its gains.
      p_rest: (3,) [m] the pivot's start, from which its deck point moves.

    Returns:
      (level, deck_point): deck_point(t) -> `deck.PointMotion` of the pivot's deck point, or None.
    """
    track_ee = controller == "model_free"
    base = hinge_level(plant, K, controller, r0, dt)
    dtype = jnp.result_type(r0)
    zero, zero3 = jnp.zeros((), dtype), jnp.zeros(3, dtype)
    keys = env.keys()
    c_vec = jnp.stack([zero, zero, plant.l])
    J_p = hinge.pivot_inertia(plant)
    deck_point = None
    if env.deck is not None:
        deck_at = deck_mod.prepare(env.deck, keys["sea"], env.ramp)

        def deck_point(t):
            return deck_mod.point_motion(deck_at(t), env.deck.lever)

    if env.wind is not None:
        filters = wind_mod.turbulence_filters(env.wind, dt)
        v_mean = wind_mod.mean_velocity(env.wind)

    def measure(x: hinge.HingeState) -> jax.Array:
        r, r_dot = tracked(plant, x, track_ee)
        return jnp.concatenate([r, r_dot, hinge.euler_zyx(x.q), x.w])

    def observe(s: EnvLoop) -> episode.Observation:
        return base.observe(s.loop)._replace(finite=episode.all_finite(s))

    def act(s: EnvLoop, obs: episode.Observation, target: jax.Array, inputs: Any) -> tuple[EnvLoop, episode.Applied]:
        x = s.loop.x
        t_mid = (s.tick.astype(dtype) + 0.5) * dt
        a_deck = deck_point(t_mid).d_ddot if deck_point is not None else zero3
        y = measure(x)
        buf, a_deck_seen = s.buf, a_deck
        if env.sensing is not None:
            noise = sensing_mod.noise_std(env.sensing, dtype) * jax.random.normal(
                jax.random.fold_in(keys["noise"], s.tick), (12,), dtype)
            buf = sensing_mod.buffer_push(buf, s.tick, jnp.concatenate([y + noise, a_deck]))
            seen = sensing_mod.buffer_read(buf, s.tick, env.sensing.latency)
            y, a_deck_seen = seen[:12], seen[12:]
        fb = Feedback(r_dot=y[3:6], r_rel=y[0:3] - r0, w=y[9:12], euler=y[6:9], int_r=s.loop.int_r,
                      int_euler=s.loop.int_euler)
        cmd = control(K, controller, fb)
        a_cmd, dtau_cmd = cmd.a_EE, cmd.d_tau_att
        if augment.base_compensation:
            a_cmd = a_cmd - a_deck_seen
        if augment.observer:
            dtau_cmd = dtau_cmd - s.d_hat
        a_pivot = a_cmd + a_deck if deck_point is not None else a_cmd
        v_air = zero3
        if env.wind is not None:
            ramp_s, _, _ = deck_mod._smoothstep(t_mid, env.ramp)  # the wind ramps in with the deck
            v_air = ramp_s * (v_mean + wind_mod.turbulence_velocity(env.wind, filters, s.turb)) + \
                wind_mod.gust_velocity(env.wind, t_mid)

        def dtau_in(x: hinge.HingeState) -> jax.Array:
            """d_tau_att as applied (after saturation) plus the wind's torque about the pivot, in state x."""
            dtau = dtau_cmd
            if env.limits is not None:
                tau_pd = hinge.attitude_torque(plant, hinge.euler_zyx(x.q), x.w)
                lim = env.limits.torque_max
                dtau = jnp.clip(tau_pd + dtau_cmd, -lim, lim) - tau_pd
            if env.wind is not None:
                F, tau_cm = wind_mod.air_load(env.wind.drag, x.q, v_air, hinge.cm_velocity(plant, x))
                dtau = dtau + jnp.cross(c_vec, hinge.rotate_inverse(x.q, F)) + tau_cm
            return dtau

        def f(ls: Loop) -> Loop:
            u = hinge.HingeInput(a=a_pivot, dtau=dtau_in(ls.x))
            if env.sensing is not None:  # the controller integrates what it sees, held over the step
                return Loop(hinge.dynamics(plant, ls.x, u), target - y[0:3], -y[6:9])
            return Loop(hinge.dynamics(plant, ls.x, u), target - tracked(plant, ls.x, track_ee)[0],
                        -hinge.euler_zyx(ls.x.q))

        loop1 = hinge.rk4(f, s.loop, dt)
        loop1 = loop1._replace(x=hinge.normalize(loop1.x))

        # saturation and disturbance signals, demands at the step start
        tau_pd0 = hinge.attitude_torque(plant, hinge.euler_zyx(x.q), x.w)
        tau_applied = tau_pd0 + dtau_cmd
        peaks = {"excess_thrust": zero, "excess_torque": zero3, "peak_excursion": zero, "peak_wind_force": zero}
        means = {"sat_thrust": zero, "sat_torque": zero3}
        if env.limits is not None:
            lim = env.limits
            _, s_thr, e_thr = saturate(plant.m * plant.g, lim.thrust_min, lim.thrust_max)
            tau_applied, s_tau, e_tau = saturate(tau_pd0 + dtau_cmd, -lim.torque_max, lim.torque_max)
            peaks.update(excess_thrust=e_thr, excess_torque=e_tau)
            means.update(sat_thrust=s_thr.astype(dtype), sat_torque=s_tau.astype(dtype))
        deck_d = zero3
        if deck_point is not None:
            deck_d = deck_point(t_mid).d
            peaks["peak_excursion"] = jnp.linalg.norm(x.p - p_rest - deck_d)
        if env.wind is not None:
            F0, _ = wind_mod.air_load(env.wind.drag, x.q, v_air, hinge.cm_velocity(plant, x))
            peaks["peak_wind_force"] = jnp.linalg.norm(F0)

        # observer: one Euler step from what the controller saw at the step start
        w_hat, d_hat = s.w_hat, s.d_hat
        if augment.observer:
            x_seen = hinge.HingeState(p=zero3, v=zero3, q=hinge.quat_from_euler(y[6:9]), w=y[9:12])
            a_known = a_cmd + a_deck_seen if augment.base_compensation else a_cmd
            w_dot_model, _ = hinge.accelerations(plant, x_seen, hinge.HingeInput(a=a_known, dtau=dtau_cmd))
            wo = observer.bandwidth
            e = y[9:12] - w_hat
            w_hat = w_hat + dt * (w_dot_model + d_hat / J_p + 2 * wo * e)
            d_hat = d_hat + dt * wo**2 * J_p * e
        turb = s.turb
        if env.wind is not None:
            turb = wind_mod.turbulence_step(filters, turb, jax.random.fold_in(keys["turbulence"], s.tick))
        s1 = EnvLoop(loop=loop1, tick=s.tick + 1, turb=turb, buf=buf, w_hat=w_hat, d_hat=d_hat)
        aux = (deck_d, v_air, tau_applied, d_hat if d_hat is not None else zero3)
        return s1, episode.Applied(a=a_cmd, dtau=dtau_cmd, peaks=peaks, means=means, aux=aux)

    def init(x0: hinge.HingeState) -> EnvLoop:
        turb0 = wind_mod.turbulence_init(filters, keys["turb0"]) if env.wind is not None else None
        buf0 = None
        if env.sensing is not None:
            a0 = deck_point(0.5 * dt).d_ddot if deck_point is not None else zero3
            buf0 = sensing_mod.buffer_init(jnp.concatenate([measure(x0), a0]), env.sensing.buffer)
        return EnvLoop(loop=Loop(x0, zero3, zero3), tick=jnp.zeros((), jnp.int32), turb=turb0, buf=buf0,
                       w_hat=x0.w if augment.observer else None, d_hat=zero3 if augment.observer else None)

    return episode.Level(observe=observe, act=act), (deck_point, init)


class Setup(NamedTuple):
    """An environment episode's parts, cast to the simulation dtype (`setup`)."""

    plant: Plant
    scenario: Scenario
    env: Environment
    path: Any  # `rollout.hinge_path`
    x0: Any  # hinge state at rest on the deck
    dt: jax.Array
    level: episode.Level
    deck_point: Any  # t -> the deck point's motion, or None
    init: Any  # x0 -> the level's start state


def setup(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str, environment: Environment,
          sim: Sim, augment: Augment, observer: ObserverGains) -> Setup:
    """The hinge level in an environment as `rollout_env` flies it: inputs cast to `sim.dtype`, the
    hover start (moving with the deck), the path and `environment_level` (also `envelope.levels`)."""
    dtype = jnp.dtype(sim.dtype)
    cast = lambda t: jax.tree.map(  # noqa: E731
        lambda a: jnp.asarray(a, dtype) if jnp.issubdtype(jnp.asarray(a).dtype, jnp.floating) else a, t)
    plant, K, scenario, env, obs = cast(plant), cast(K), cast(scenario), cast(environment), cast(observer)
    track_ee = controller == "model_free"
    x0 = hinge.hover_state(plant, scenario.r0, scenario.euler0, dtype=dtype)
    path = hinge_path(plant, scenario, track_ee, x0)
    dt = jnp.asarray(sim.dt, dtype)
    level, (deck_point, init) = environment_level(plant, K, controller, path.starts[0], dt, env, augment, obs, x0.p)
    if deck_point is not None:
        x0 = x0._replace(v=x0.v + deck_point(jnp.zeros((), dtype)).d_dot)  # at rest on the deck
    return Setup(plant, scenario, env, path, x0, dt, level, deck_point, init)


def _rollout_env_one(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
                     environment: Environment, sim: Sim, augment: Augment,
                     observer: ObserverGains) -> tuple[EnvTrajectory | None, EnvMetrics]:
    plant, scenario, _, path, x0, _, level, _, init = setup(plant, K, scenario, controller, environment, sim,
                                                             augment, observer)

    def record(s: EnvLoop, p: episode.Progress, tick: episode.Tick) -> EnvTrajectory:
        x = s.loop.x
        deck_d, v_air, tau_applied, d_hat = tick.applied.aux
        base = Trajectory(t=tick.t, r_cm=hinge.cm_position(plant, x), r_ee=x.p, euler=hinge.euler_zyx(x.q), w=x.w,
                          a_EE=tick.applied.a, d_tau_att=tick.applied.dtau, setpoint=path.targets[p.k], segment=p.k,
                          status=p.status)
        return EnvTrajectory(base=base, deck=deck_d, v_air=v_air, tau_att=tau_applied, d_hat=d_hat)

    out, traj = episode.run(level, init(x0), path, scenario.tol, scenario.timeout, n_steps=sim.n_steps(scenario),
                            dt=sim.dt, limits=sim.limits, order="after", record=record if sim.record else None,
                            record_every=sim.record_every)
    metrics = EnvMetrics(base=out.metrics, **{k: out.peaks[k] for k in _PEAKS}, **{k: out.means[k] for k in _MEANS})
    return traj, metrics


_rollout_env_jit = jax.jit(_rollout_env_one, static_argnames=("controller", "sim", "augment"))


def rollout_env(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
                environment: Environment | None = None, sim: Sim | None = None, augment: Augment = Augment(),
                observer: ObserverGains | None = None) -> tuple[EnvTrajectory | None, EnvMetrics]:
    """One closed-loop Section IV run at the hinge level in an environment (module docstring).

    Args:
      plant: one UAV (scalar fields). K: axis -> gain (p, n), u = -K xi.
      scenario: one `Scenario`. controller: "model_free", "coupled" or "decoupling" (static).
      environment: one `Environment` (scalar leaves; default: none, the paper's laboratory).
      sim: static settings (`rollout.Sim`, default `Sim()`). augment: static controller additions.
      observer: observer gains (used with `augment.observer`; default `ObserverGains.default()`).

    Returns:
      (trajectory or None if `sim.record` is False, metrics). Jit- and vmap-compatible: the
      jitted function is `rollout_env_jit` (batch over environments, seeds, plants with `jax.vmap`).
    """
    _check_controller(controller)
    sim = _resolve(Sim() if sim is None else sim, scenario)
    environment = Environment() if environment is None else environment
    observer = ObserverGains.default() if observer is None else observer
    return _rollout_env_jit(plant, K, scenario, controller, environment, sim, augment, observer)


rollout_env_jit = _rollout_env_jit

__all__ = ["AUGMENTS", "Augment", "EnvLoop", "EnvMetrics", "EnvTrajectory", "ObserverGains", "Setup",
           "environment_level", "rollout_env", "rollout_env_jit", "setup"]
