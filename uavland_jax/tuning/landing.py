"""A smooth probability of landing: the landing criterion (`envelope.criterion`) as a tuning objective.

The criterion judges an event-based rollout: it lands when it completes the scenario within its
timeouts and every metric stays within its limit (peak tilt, path deviation, torque fraction,
time saturated, relative speed at completion). Each of those is a step function of the gains:
its gradient is zero almost everywhere. Tuning differentiates the time-scheduled episode
(`episode.run_scheduled`, `tuning.objective`), so here every part of the verdict is replaced
by a smooth one over the scheduled run, with one relative temperature tau (`Landing.temperature`):

| part of the verdict             | smooth over the scheduled run (per seed)                                     |
| ------------------------------- | ---------------------------------------------------------------------------- |
| metric m_i <= limit L_i         | s((1 - m_i / L_i) / tau), s the logistic sigmoid                              |
| peak tilt, path dev, torque frac| m_i = smooth max over the steps, logsumexp(beta_i x_t) / beta_i              |
| time saturated (worst axis)     | smooth max over axes of sum_t s((|tau_dem| / tau_max - 1) / (k tau)) dt       |
| set-point j reached             | s((1 - e_j / tol) / tau), e_j = smooth min over segment j of |r - r_d,j|      |
| relative speed at completion    | |v_CM - v_deck| weighted by the smooth first entry into the last tol ball     |
| diverged / non-finite           | 0                                                                            |

with beta_i = 1 / (k tau L_i) (k = `SHARPNESS`: the smooth max overestimates by at most
k tau L_i log N, N steps) and the soft first entry w_t = q_t r_t, r_t = s((1 - |e_t| / tol) /
(k tau)) the soft "inside", q_{t+1} = q_t (1 - r_t) the soft "not yet entered" (both on the last
segment only). As the hard criterion's metrics cover the window from the start to completion,
every step's contribution to the peaks and to the time saturated is weighted by q_t (log q_t
added to the smooth maxima's arguments): a step after the soft completion drops out. The soft
success is the product of the parts: the soft probability that every limit holds and every
set-point is reached. As tau -> 0 each sigmoid tends to the indicator of
its hard test and each smooth max / min to the max / min (`tests/test_tuning_landing.py` checks
the indicator layer `soft_success_of` against `envelope.criterion.judge`).

One difference from the hard criterion remains at any temperature: the scheduled run holds each
set-point for `segment_time` (reaching it later than that counts as not reached, where the event
rollout waits up to `timeout`, and the next set-point is sent at the segment's end, not on
arrival), so the disturbances meet the UAV at other points of its path than in the event rollout.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax import episode, hinge
from uavland_jax.envelope.criterion import LIMIT_FIELDS, Criterion
from uavland_jax.environment.limits import ARDRONE_TORQUE_MAX

SHARPNESS = 0.1  # k: inner sigmoid widths and smooth-max sharpness, relative to tau (module table)


@dataclasses.dataclass(frozen=True)
class Landing:
    """Static settings of the smooth landing probability (hashable: it keys the objective's jit).

    Attributes:
      limits: the criterion's limits in `envelope.criterion.LIMIT_FIELDS` order (max_tilt_deg [deg],
        max_path_dev [m], max_torque_frac [-], max_sat_time [s], max_rel_speed [m/s]); inf: off.
      temperature: tau, the relative width of each soft indicator (module table).
      tracking_weight: weight of the tracking objective (`objective.combine_metrics`) added to the
        soft failure probability of each seed; 0: landing only.
    """

    limits: tuple[float, ...]
    temperature: float = 0.1
    tracking_weight: float = 0.0

    @classmethod
    def from_criterion(cls, criterion: Criterion, temperature: float = 0.1, tracking_weight: float = 0.0) -> Landing:
        """From an `envelope.criterion.Criterion` with scalar limits."""
        limits = tuple(float(np.asarray(getattr(criterion, k))) for k in LIMIT_FIELDS)
        if not temperature > 0 or not math.isfinite(temperature):
            raise ValueError(f"temperature: expected a finite number > 0, found {temperature}")
        return cls(limits=limits, temperature=float(temperature), tracking_weight=float(tracking_weight))

    def criterion(self) -> Criterion:
        """The hard criterion of the same limits (`envelope.criterion.Criterion`)."""
        return Criterion.create(**{k: v for k, v in zip(LIMIT_FIELDS, self.limits, strict=True) if math.isfinite(v)})


class _Landed(NamedTuple):
    inner: Any  # the environment level's state (`environment.hinge_level.EnvLoop`)
    log_q: Any  # () log of the soft probability that the last set-point's tol ball was not entered yet


def _sig(x):
    return jax.nn.sigmoid(x)


def landing_level(landing: Landing, level: episode.Level, x0: Any, plant: Any, env: Any, path: episode.Route,
                  tol: Any, dt: Any, deck_point: Any, schedule: episode.Schedule) -> tuple[episode.Level, Any, Any]:
    """The environment level emitting the smooth landing signals (module table) as `Applied.peaks` /
    `means` for `episode.run_scheduled(..., signals=True)`.

    Args:
      landing: static settings. level, x0: `environment_level`'s level and its start state.
      plant, env: the flown plant and `Environment`. path: the route. tol: [m] switching radius.
      dt: [s] control step. deck_point: t -> the pivot's deck motion, or None. schedule: the episode's.

    Returns:
      (level, its start state, bounded): the wrapped level and the state bound of `run_scheduled`.
    """
    tau = landing.temperature
    kt = SHARPNESS * tau
    L = landing.limits
    dtype = jnp.result_type(path.targets)
    S = path.targets.shape[0]
    torque_max = env.limits.torque_max if env.limits is not None else jnp.asarray(ARDRONE_TORQUE_MAX, dtype)
    low = jnp.asarray(-1e30, dtype)  # logaddexp's start (-inf would give NaN gradients)

    def beta(i):  # smooth-max sharpness of limit i (a limit that is off gets a unit scale)
        return 1.0 / (kt * (L[i] if math.isfinite(L[i]) else 1.0))

    def observe(s: _Landed) -> episode.Observation:
        return level.observe(s.inner)

    def act(s: _Landed, obs: episode.Observation, target: Any, inputs: Any) -> tuple[_Landed, episode.Applied]:
        x = s.inner.loop.x
        x1, ap = level.act(s.inner, obs, target, inputs)
        obs1 = level.observe(x1)
        k = jnp.argmin(jnp.sum((path.targets - target) ** 2, axis=-1))
        e = jnp.sqrt(jnp.sum((obs1.r - target) ** 2) + 1e-12)
        tilt = obs1.tilt if obs1.tilt_smooth is None else obs1.tilt_smooth
        dev = episode.segment_distance(obs1.r, path.starts[k], target, floor=1e-6)
        demand = hinge.attitude_torque(plant, hinge.euler_zyx(x.q), x.w) + ap.dtau  # as envelope.levels
        ratio = jnp.sqrt(demand**2 + 1e-18) / torque_max
        t1 = x1.tick.astype(dtype) * dt
        v_deck = deck_point(t1).d_dot if deck_point is not None else jnp.zeros(3, dtype)
        v_rel = jnp.sqrt(jnp.sum((hinge.cm_velocity(plant, x1.loop.x) - v_deck) ** 2) + 1e-12)
        last = (k == S - 1).astype(dtype)
        z = (1.0 - e / tol) / kt
        q = jnp.exp(s.log_q)  # this step is inside the metrics window (start to completion) with weight q
        w = q * last * _sig(z)
        onehot = jnp.arange(S) == k
        # the window's weight enters the smooth maxima as log q (a step after completion drops out)
        peaks = {"tilt": beta(0) * jnp.degrees(tilt) + s.log_q, "path_dev": beta(1) * dev + s.log_q,
                 "torque_frac": jax.nn.logsumexp(beta(2) * ratio) + s.log_q,
                 "reach": jnp.where(onehot, -e / (kt * tol), low)}
        means = {"sat": q * _sig((ratio - 1.0) / kt), "w": w, "wv": w * v_rel}
        # log(1 - last s(z)) = -last softplus(z): no log of a vanishing q, so no NaN in the adjoint
        return _Landed(x1, s.log_q - last * jax.nn.softplus(z)), ap._replace(peaks=peaks, means=means)

    def bounded(s: _Landed) -> jax.Array:
        xs = s.inner.loop.x
        return (jnp.sum(xs.w**2) < schedule.max_rate**2) & (jnp.sum(xs.v**2) < schedule.max_speed**2)

    return episode.Level(observe=observe, act=act), _Landed(x0, jnp.zeros((), dtype)), bounded


class SoftLanding(NamedTuple):
    """The smooth verdict of one scheduled run (module table); scalars, batch dims in front.

    Attributes:
      success: soft probability of landing. reached: (S,) soft set-point reached.
      metrics: (5,) smooth criterion metrics in `LIMIT_FIELDS` order (peak tilt [deg], path dev [m],
        torque frac [-], sat time [s], rel speed [m/s]).
    """

    success: jax.Array
    reached: jax.Array
    metrics: jax.Array


def soft_success_of(metrics: jax.Array, reached: jax.Array, failed: jax.Array, limits: tuple[float, ...],
                    temperature: float | jax.Array) -> jax.Array:
    """The soft success from metrics: prod_j reached_j prod_i s((1 - m_i / L_i) / tau) (1 - failed).

    Args:
      metrics: (..., 5) criterion metrics in `LIMIT_FIELDS` order (NaN rel_speed: not judged, as
        the hard criterion does for a run that did not complete). reached: (..., S) in [0, 1].
      failed: (...) bool or [0, 1]. limits: static (5,) limits, inf off. temperature: tau > 0.

    Returns:
      (...) soft success in [0, 1].
    """
    p = jnp.prod(reached, axis=-1) * (1.0 - jnp.asarray(failed, reached.dtype))
    for i, lim in enumerate(limits):
        if math.isfinite(lim):
            m = metrics[..., i]
            p = p * jnp.where(jnp.isnan(m), 1.0, _sig((1.0 - jnp.nan_to_num(m) / lim) / temperature))
    return p


def soft_landing(landing: Landing, m: episode.SmoothMetrics, tol: Any, horizon: float) -> SoftLanding:
    """The soft verdict of a scheduled run of `landing_level` (its `SmoothMetrics.peaks` / `means`).

    Args:
      landing: the settings the run was flown with. m: its `SmoothMetrics` (batch dims in front).
      tol: [m] the switching radius. horizon: [s] the scheduled horizon (S segment_time), which
        turns the mean of the saturation indicator back into a time.
    """
    kt = SHARPNESS * landing.temperature
    scale = [v if math.isfinite(v) else 1.0 for v in landing.limits]
    pk, mn = m.peaks, m.means
    tilt, dev, frac = (pk[name] * kt * scale[i] for i, name in enumerate(("tilt", "path_dev", "torque_frac")))
    sat_axes = mn["sat"] * horizon  # (..., 3) [s] soft time saturated per axis
    sat = jax.nn.logsumexp(sat_axes / (kt * scale[3]), axis=-1) * (kt * scale[3])
    rel = mn["wv"] / jnp.maximum(mn["w"], 1e-12)
    e_min = -kt * tol * pk["reach"]  # (..., S) smooth min over each segment of |r - r_d,j| [m]
    reached = _sig((1.0 - e_min / tol) / landing.temperature)
    metrics = jnp.stack([tilt, dev, frac, sat, rel], axis=-1)
    return SoftLanding(success=soft_success_of(metrics, reached, m.failed, landing.limits, landing.temperature),
                       reached=reached, metrics=metrics)


__all__ = ["SHARPNESS", "Landing", "SoftLanding", "landing_level", "soft_landing", "soft_success_of"]
