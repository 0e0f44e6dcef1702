"""Envelope rollouts: one episode of a level in an environment, judged by a `Criterion` on the device.

A level enters through an adapter, `prepare(plant, K, scenario, controller, environment, sim,
augment, observer) -> Prepared`: its `episode.Level`, start state, route, step settings and a
`signals` function that names, for each step, what the criterion needs and only the level knows
(the attitude-torque demand and its limit, the UAV's velocity relative to the deck). `ADAPTERS`
maps level names to adapters; the criterion, the wrapper and the summaries are level-free:

- "hinge": `environment.hinge_level` (`prepare_hinge`), checked after each RK4 step.
- "mjx": `environment.mjx_level`, the 7-DoF arm on the prescribed-motion deck in MJX
  (`prepare_mjx`), checked on the state the controller sees before each tick (the episode's
  order "before"). The controller's gains enter as the outer loop (`arm.control.from_K`), the
  variant as `mjx_level.Compensation.of(augment)`, `ArmGains.paper()` inside, one MuJoCo step of
  `sim.dt` per tick. The MJX model is a constant of the traced program (closed over, never a jit
  argument: on the CPU a model argument costs ~0.85 s per call).

Batching (`batch_mode`): the hinge level is vmapped everywhere; the MJX level is vmapped on a GPU
and mapped sequentially (`lax.map`) elsewhere, where vmapped MJX was measured ~1000x slower
(`sweep.levels.mjx`). The same seed gives the same deck motion, turbulence and sensor noise at
both levels (`mjx_level.signals` draws them from the environment's keys as the hinge level does).

`wrap` turns a level into one that also emits, as `episode.Applied.peaks` (so the episode gates
them by its metrics window, start to end event): the peak torque fraction, the running count of
saturated steps per axis, the relative speed at the completing step, and, per user limit, the
first time it is broken, encoded as T_big - t (the episode's peaks are running maxima from 0;
T_big exceeds the horizon, so 0 means never). The signals are taken on the state the episode
checks: after the step (order "after") or the one the step starts from ("before"), so the breach
times and the metrics share the episode's window. `rollout_judged` runs it and `criterion.judge`
decides; `evaluate_seeds` is its jitted batch over seeds (the entry point for robust tuning).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax import episode, hinge
from uavland_jax.envelope.criterion import LIMIT_FIELDS, Criterion, Verdict, judge
from uavland_jax.environment.hinge_level import Augment, ObserverGains, setup
from uavland_jax.environment.limits import ARDRONE_TORQUE_MAX
from uavland_jax.environment.model import Environment
from uavland_jax.plant import Plant
from uavland_jax.rollout import Sim, _check_controller, _resolve
from uavland_jax.scenario import Scenario


class Signals(NamedTuple):
    """What the criterion needs of one step that only the level knows.

    Attributes:
      torque_demand: (3,) [N m] attitude torque demanded (before saturation), at the step start.
      torque_max: (3,) [N m] its limit per body axis.
      v_rel: (3,) [m/s] UAV (CM) velocity relative to the deck point, after the step.
    """

    torque_demand: Any
    torque_max: Any
    v_rel: Any


class Prepared(NamedTuple):
    """A level ready for `episode.run` (module docstring): `signals(x, x1, t, applied) -> Signals`
    for the step from x to x1, t [s] the time of the state the episode checks (x1 at the step's end
    for order "after", x at its start for "before")."""

    level: episode.Level
    x0: Any
    path: episode.Route
    signals: Callable[[Any, Any, Any, episode.Applied], Signals]
    tol: Any
    timeout: Any
    dt: Any
    n_steps: int
    limits: episode.Limits
    order: str
    horizon: float  # [s] n_steps * dt, static


def prepare_hinge(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
                  environment: Environment, sim: Sim, augment: Augment, observer: ObserverGains) -> Prepared:
    """The hinge level in an environment (`environment.hinge_level`), as `rollout_env` builds it."""
    plant, scenario, env, path, x0, dt, level, deck_point, init = setup(plant, K, scenario, controller, environment,
                                                                         sim, augment, observer)
    dtype = jnp.dtype(sim.dtype)
    torque_max = env.limits.torque_max if env.limits is not None else jnp.asarray(ARDRONE_TORQUE_MAX, dtype)

    def signals(s: Any, s1: Any, t1: Any, ap: episode.Applied) -> Signals:
        x, x1 = s.loop.x, s1.loop.x
        demand = hinge.attitude_torque(plant, hinge.euler_zyx(x.q), x.w) + ap.dtau
        v_deck = deck_point(t1).d_dot if deck_point is not None else jnp.zeros(3, dtype)
        return Signals(demand, torque_max, hinge.cm_velocity(plant, x1) - v_deck)

    return Prepared(level=level, x0=init(x0), path=path, signals=signals, tol=scenario.tol, timeout=scenario.timeout,
                    dt=dt, n_steps=sim.n_steps(scenario), limits=sim.limits, order="after",
                    horizon=sim.n_steps(scenario) * float(sim.dt))


def prepare_mjx(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
                environment: Environment, sim: Sim, augment: Augment, observer: ObserverGains) -> Prepared:
    """The MJX level in an environment (`environment.mjx_level.setup_env`), as `rollout_env_mjx`
    flies one configuration (module docstring). The scenario must start upright (`check_mjx`)."""
    from uavland_jax.arm.control import ArmGains, from_K
    from uavland_jax.arm.model import N_ARM
    from uavland_jax.arm.rollout import _cast
    from uavland_jax.environment import deck as deck_mod
    from uavland_jax.environment import mjx_level

    dtype = jnp.dtype(sim.dtype)
    _, mx, ids, d0, r_pivot = mjx_level.system_env(float(sim.dt), dtype.name, environment.deck is not None)
    cast = lambda t: _cast(t, dtype)  # noqa: E731
    plant, env, scenario = cast(plant), cast(environment), cast(scenario)
    outer = cast(from_K(controller, K))
    comp = cast(mjx_level.Compensation.of(augment))
    obs = cast(observer) if augment.observer else None
    mv = jnp.asarray(scenario.setpoints, dtype) - jnp.asarray(scenario.r0, dtype)
    n_steps = sim.n_steps(scenario)
    with jax.default_matmul_precision("highest"):
        su = mjx_level.setup_env(mx, d0, ids, r_pivot, plant, cast(ArmGains.paper()), outer, env, comp, obs, mv,
                                 n_ticks=n_steps)
    torque_max = env.limits.torque_max if env.limits is not None else jnp.asarray(ARDRONE_TORQUE_MAX, dtype)
    deck_at = deck_mod.prepare(env.deck, env.keys()["sea"], env.ramp) if env.deck is not None else None

    def signals(x: Any, x1: Any, t: Any, ap: episode.Applied) -> Signals:
        aux, v_cm = ap.aux  # (the level's aux, the CM velocity of the state the step starts from)
        demand = aux[1][N_ARM + 1:]  # the attitude torques' demand, before the limits
        v_deck = deck_mod.point_motion(deck_at(t), env.deck.lever).d_dot if deck_at is not None else \
            jnp.zeros(3, dtype)
        return Signals(demand, torque_max, v_cm - v_deck)

    def observe(x: Any) -> episode.Observation:
        with jax.default_matmul_precision("highest"):
            return su.level.observe(x)

    def act(x: Any, o: episode.Observation, target: Any, inputs: Any) -> tuple[Any, episode.Applied]:
        with jax.default_matmul_precision("highest"):
            x1, ap = su.level.act(x, o, target, inputs)
        return x1, ap._replace(aux=(ap.aux, o.sensed[1].v_CM))  # the checked state's (order "before")

    dt = jnp.asarray(sim.dt, dtype)
    return Prepared(level=episode.Level(observe=observe, act=act), x0=su.x0, path=su.path, signals=signals,
                    tol=scenario.tol, timeout=scenario.timeout, dt=dt, n_steps=n_steps, limits=sim.limits,
                    order="before", horizon=n_steps * float(sim.dt))


def check_mjx(scenario: Scenario) -> None:
    """Raise ValueError unless `scenario` starts upright, as the MJX level in an environment does."""
    if np.any(np.asarray(scenario.euler0) != 0):
        raise ValueError(f"scenario.euler0: the MJX level in an environment starts upright, found {scenario.euler0}")


ADAPTERS: dict[str, Callable[..., Prepared]] = {"hinge": prepare_hinge, "mjx": prepare_mjx}
"""Level name -> adapter (module docstring)."""

CHECKS: dict[str, Callable[[Scenario], None]] = {"mjx": check_mjx}
"""Level name -> the host-side check of a concrete scenario before tracing (none for the hinge level)."""

BATCH: dict[str, str] = {"hinge": "vmap", "mjx": "auto"}
"""Level name -> "vmap", or "auto": vmap on a GPU, `lax.map` elsewhere (module docstring)."""


def batch_mode(level: str, backend: str | None = None) -> str:
    """"vmap" or "map": how `level` batches rollouts on `backend` (default: JAX's default backend)."""
    mode = BATCH.get(level, "vmap")  # an adapter registered without an entry is vmapped
    if mode == "auto":
        mode = "vmap" if (backend or jax.default_backend()) == "gpu" else "map"
    return mode


def batched(f: Callable[[Any], Any], mode: str) -> Callable[[Any], Any]:
    """f over the leading axis of its (pytree) argument: `jax.vmap` or a sequential `lax.map`."""
    if mode == "vmap":
        return jax.vmap(f)
    return lambda xs: jax.lax.map(f, xs)


class _Wrapped(NamedTuple):
    inner: Any
    tick: jax.Array
    sat_count: jax.Array  # (3,) saturated steps per axis since the start


_KEYS = ("_torque_frac", "_sat_count", "_rel_speed", "_breach")


def wrap(p: Prepared, criterion: Criterion) -> tuple[episode.Level, Any, float]:
    """The level of `p` emitting the criterion's signals as peaks (module docstring).

    Returns (level, its start state, T_big [s]).
    """
    dtype = jnp.result_type(p.path.targets)
    dt = p.dt
    t_big = p.horizon + 1.0
    limit = criterion.stacked().astype(dtype)
    S = p.path.targets.shape[0]

    def observe(s: _Wrapped) -> episode.Observation:
        return p.level.observe(s.inner)

    def act(s: _Wrapped, obs: episode.Observation, target: Any, inputs: Any) -> tuple[_Wrapped, episode.Applied]:
        x1, ap = p.level.act(s.inner, obs, target, inputs)
        if p.order == "after":  # what the episode checks: the state after the step, at its end
            t_seen, seen = (s.tick + 1).astype(dtype) * dt, p.level.observe(x1)
        else:  # the state the step starts from, at its start
            t_seen, seen = s.tick.astype(dtype) * dt, obs
        sig = p.signals(s.inner, x1, t_seen, ap)
        count = s.sat_count + (jnp.abs(sig.torque_demand) > sig.torque_max).astype(dtype)
        k = jnp.argmin(jnp.sum((p.path.targets - target) ** 2, axis=-1))
        dev = episode.segment_distance(seen.r, p.path.starts[k], target)
        completing = (k == S - 1) & (jnp.linalg.norm(seen.r - target) < p.tol)
        v_rel = jnp.linalg.norm(sig.v_rel)
        frac = jnp.max(jnp.abs(sig.torque_demand) / sig.torque_max)
        now = jnp.stack([jnp.degrees(seen.tilt), dev, frac, jnp.max(count) * dt, jnp.where(completing, v_rel, 0.0)])
        breached = (now > limit).at[4].set(completing & (v_rel > limit[4]))
        peaks = {**ap.peaks, "_torque_frac": frac, "_sat_count": count,
                 "_rel_speed": jnp.where(completing, v_rel, 0.0), "_breach": jnp.where(breached, t_big - t_seen, 0.0)}
        return _Wrapped(x1, s.tick + 1, count), ap._replace(peaks=peaks)

    x0 = _Wrapped(p.x0, jnp.zeros((), jnp.int32), jnp.zeros(3, dtype))
    return episode.Level(observe=observe, act=act), x0, t_big


def _rollout_judged(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
                    environment: Environment, criterion: Criterion, sim: Sim, augment: Augment,
                    observer: ObserverGains, level: str = "hinge") -> Verdict:
    p = ADAPTERS[level](plant, K, scenario, controller, environment, sim, augment, observer)
    lvl, x0, t_big = wrap(p, criterion)
    out, _ = episode.run(lvl, x0, p.path, p.tol, p.timeout, n_steps=p.n_steps, dt=p.dt, limits=p.limits,
                         order=p.order)
    m, pk = out.metrics, out.peaks
    completed = m.status == episode.COMPLETED
    torque_frac = pk["_torque_frac"]
    sat_time = jnp.max(pk["_sat_count"]) * p.dt
    rel_speed = jnp.where(completed, pk["_rel_speed"], jnp.nan)
    t_breach = jnp.where(pk["_breach"] > 0, t_big - pk["_breach"], jnp.inf)
    metrics = jnp.stack([m.peak_tilt, m.max_path_dev, torque_frac, sat_time, rel_speed])
    success, reason, t_fail = judge(m.status, m.t_end, metrics, t_breach, criterion)
    zero = jnp.zeros((), m.t_end.dtype)
    return Verdict(success=success, reason=reason, t_fail=t_fail, status=m.status, t_complete=m.t_complete,
                   t_end=m.t_end, peak_tilt=m.peak_tilt, max_path_dev=m.max_path_dev, torque_frac=torque_frac,
                   sat_time=sat_time, rel_speed=rel_speed, mse_pos=m.mse_pos, mse_att=m.mse_att, peak_acc=m.peak_acc,
                   peak_excursion=pk.get("peak_excursion", zero), peak_wind_force=pk.get("peak_wind_force", zero))


_STATIC = ("controller", "sim", "augment", "level")
rollout_judged_jit = jax.jit(_rollout_judged, static_argnames=_STATIC)


def rollout_judged(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
                   environment: Environment, criterion: Criterion, sim: Sim | None = None,
                   augment: Augment | None = None, observer: ObserverGains | None = None,
                   level: str = "hinge") -> Verdict:
    """One rollout in an environment, judged by `criterion` (module docstring).

    Args:
      plant: one UAV (scalar fields). K: axis -> gain (p, n), u = -K xi (`controllers.design`).
      scenario: one `Scenario`. controller: "model_free", "coupled" or "decoupling" (static).
      environment: one `Environment` (its `seed` picks the realisation).
      criterion: the limits (`Criterion`). sim: static settings (`rollout.Sim`; `record` is ignored).
      augment: base-motion compensation / observer (static; default as printed). observer: its gains.
      level: a key of `ADAPTERS` (static).

    Returns:
      `Verdict` (scalars). Jit- and vmap-compatible (`rollout_judged_jit`).
    """
    _check(controller, level, scenario)
    sim = dataclasses.replace(_resolve(Sim() if sim is None else sim, scenario), record=False)
    observer = ObserverGains.default() if observer is None else observer
    augment = Augment() if augment is None else augment
    return rollout_judged_jit(plant, K, scenario, controller, environment, criterion, sim, augment, observer, level)


def _check(controller: str, level: str, scenario: Scenario) -> None:
    _check_controller(controller)
    if level not in ADAPTERS:
        raise ValueError(f"level: expected one of {sorted(ADAPTERS)}, found {level!r}")
    CHECKS.get(level, lambda sc: None)(scenario)


def _evaluate_seeds(plant, K, scenario, controller, environment, seeds, criterion, sim, augment, observer, level):
    def one(seed):
        return _rollout_judged(plant, K, scenario, controller, environment.replace(seed=seed), criterion, sim,
                               augment, observer, level)

    return batched(one, batch_mode(level))(seeds)


evaluate_seeds_jit = jax.jit(_evaluate_seeds, static_argnames=_STATIC)


def evaluate_seeds(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
                   environment: Environment, seeds: Any, criterion: Criterion | None = None,
                   sim: Sim | None = None, augment: Augment | None = None, observer: ObserverGains | None = None,
                   level: str = "hinge") -> Verdict:
    """The criterion and metrics of one design over a batch of seeds (common random numbers).

    The same seeds give the same deck motion, turbulence and sensor noise for every controller,
    variant and design (the disturbances depend on the environment and the seed only), so two
    designs evaluated on one seed array are compared on identical conditions. Differentiable in
    `K`, `plant` and `observer` where the metrics are (the verdict's booleans are not): robust
    tuning may take `Verdict` fields (means, quantiles, CVaR over the seed axis) as its objective.

    Args:
      as `rollout_judged`; seeds: (N,) int32 realisations; criterion: default no limits.

    Returns:
      `Verdict` with a leading axis N (vmapped or mapped by `batch_mode(level)`).
    """
    _check(controller, level, scenario)
    sim = dataclasses.replace(_resolve(Sim() if sim is None else sim, scenario), record=False)
    observer = ObserverGains.default() if observer is None else observer
    criterion = Criterion() if criterion is None else criterion
    augment = Augment() if augment is None else augment
    return evaluate_seeds_jit(plant, K, scenario, controller, environment, jnp.asarray(seeds, jnp.int32), criterion,
                              sim, augment, observer, level)


__all__ = ["ADAPTERS", "BATCH", "CHECKS", "LIMIT_FIELDS", "Prepared", "Signals", "batch_mode", "batched",
           "check_mjx", "evaluate_seeds", "evaluate_seeds_jit", "prepare_hinge", "prepare_mjx", "rollout_judged",
           "rollout_judged_jit", "wrap"]
