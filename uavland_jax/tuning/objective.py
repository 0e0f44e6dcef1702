"""A differentiable tuning objective: smooth rollout metrics of the Section IV experiment.

Why not `rollout.rollout`: its set-point switching is an event ("sent when the previous one is
reached within 1 cm"), and its completion time is a first-passage time. Both are piecewise
constant or jump in the gains, so their gradients are zero or undefined. The objective here flies
the same closed loop (hinged dynamics, RK4, the same control laws u = -K xi, set-point only
through the integral states) with a **fixed, time-based schedule**: set-point j is active on
[j T_seg, (j + 1) T_seg) for a fixed `segment_time` T_seg, long enough that a good design settles
(the paper's segments take ~2 s on the hinge level). Over segment j with error e = r_track - r_d,j

| metric        | formula (sums over the steps of the horizon, step dt)              | surrogate of         |
| ------------- | ------------------------------------------------------------------ | -------------------- |
| `t_settle`    | T = sum_j sum_t s((|e| - tol) / w) dt, s the logistic sigmoid [s]  | t_complete           |
| `mse_pos`     | sum_t |e|^2 dt / (3 T)  [m^2]                                      | mse_pos              |
| `mse_att`     | sum_t |Phi|^2 dt / (3 T)  [deg^2]                                  | mse_att              |
| `effort`      | sum_t (|a_EE|^2 + (|d_tau| / 0.1 N m)^2) dt / horizon [m^2/s^4]    | control effort       |
| `peak_acc`    | smooth max_t |a_EE| = logsumexp(beta x) / beta [m/s^2]             | peak_acc             |
| `peak_dtau`   | smooth max_t |d_tau_att| [N m] (same smooth max, beta / 0.1 N m)   | peak_dtau            |
| `peak_tilt`   | smooth max_t tilt [deg]                                            | peak_tilt            |
| `path_dev`    | smooth max_t dist(r_track, [r_d,j-1, r_d,j]) [m] (beta / 1 cm)     | max_path_dev         |

T is the soft time spent outside the 1 cm ball of the active set-point: for a response that
enters the ball and stays, it is the time to reach it, i.e. the event-based completion time
summed over segments; and the event rollout's MSEs are means over that same window, so dividing
the integrated errors by T mirrors them (the time-based tail inside the ball adds < tol^2 per s).
The logsumexp smooth max is an upper bound, within log(N) / beta of the true max. `path_dev`
measures, as `rollout` does, the distance from the straight segment between the previous
set-point (the start point for the first) and the active one (Fig. 6's d1, d2;
`episode.segment_distance`). The closed loop is the hinge level of `rollout` and the episode is
`episode.run_scheduled`, the time-scheduled mode of the one Section IV episode.

A run whose tilt passes `max_tilt_deg` or whose state stops being finite is frozen there, as in
`rollout` (a diverging design keeps a finite, large objective: its error stays large for the
rest of the horizon). The objective of a design is `combine` of the weighted metrics divided by
their scales (`Weights`, `Scales`), reduced over a set of plants by the mean or a smooth max
(robust tuning).

In an environment (`evaluate(..., env=, seeds=)`, `[environment]` of a tuning config) every
flown plant is flown once per Monte Carlo seed, in `environment.hinge_level`'s disturbed hinge
level (deck motion, wind, limits, sensing; the same `act` as `rollout_env`) under the same
time-based schedule (`smooth_rollout_env`); the objective of each (plant, seed) is `combine` as
above, the seeds of one plant are reduced by `Problem.risk` (the mean, or mean + CVaR_alpha:
`tuning.risk`), then the plants by `reduce`.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from uavland_jax import hinge
from uavland_jax.controllers import design
from uavland_jax.environment.hinge_level import Augment, ObserverGains, environment_level
from uavland_jax.environment.model import Environment
from uavland_jax.episode import Schedule, SmoothMetrics, run_scheduled
from uavland_jax.plant import Plant, field_names
from uavland_jax.rollout import Loop, hinge_level, hinge_path
from uavland_jax.scenario import Scenario
from uavland_jax.tuning.landing import Landing, landing_level, soft_landing
from uavland_jax.tuning.parametrize import Parametrization
from uavland_jax.tuning.risk import risk

METRICS = ("t_settle", "mse_pos", "mse_att", "effort", "peak_acc", "peak_dtau", "peak_tilt", "path_dev")
_SCHEDULE = Schedule()
_AUGMENT = Augment()


def smooth_rollout(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
                   schedule: Schedule = _SCHEDULE) -> SmoothMetrics:
    """One time-scheduled closed-loop run with smooth metrics (module docstring). Differentiable.

    The hinge level of `rollout` (`rollout.hinge_level`, every RK4 stage on the unit quaternion)
    in `episode`'s time-scheduled mode (`episode.run_scheduled`).

    Args:
      plant: one UAV (scalar fields) flown (the gains may be designed on another).
      K: axis -> gain (p, n), u = -K xi.
      scenario: one `Scenario`; its `tol` is the 1 cm of the settle indicator, `timeout` unused.
      controller: static, "model_free" (tracks the EE) or "coupled"/"decoupling" (the CM).
      schedule: static `Schedule`.

    Returns:
      `SmoothMetrics` (scalars).
    """
    x0 = hinge.hover_state(plant, scenario.r0, scenario.euler0)
    path = hinge_path(plant, scenario, controller == "model_free", x0)
    level = hinge_level(plant, K, controller, path.starts[0], schedule.dt, stage_normalize=True)

    def bounded(s: Loop) -> jax.Array:
        return (jnp.sum(s.x.w**2) < schedule.max_rate**2) & (jnp.sum(s.x.v**2) < schedule.max_speed**2)

    zero3 = jnp.zeros(3)
    return run_scheduled(level, Loop(x0, zero3, zero3), path, scenario.tol, schedule, bounded)


def smooth_rollout_env(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
                       env: Environment, schedule: Schedule = _SCHEDULE, augment: Augment = _AUGMENT,
                       observer: ObserverGains | None = None, landing: Landing | None = None) -> SmoothMetrics:
    """`smooth_rollout` in an environment: the disturbed hinge level of `rollout_env`
    (`environment.hinge_level.environment_level`: deck, wind, limits, sensing, augmentations) in
    `episode`'s time-scheduled mode. Differentiable in the gains.

    Args:
      plant, K, scenario, controller, schedule: as `smooth_rollout`.
      env: one `Environment` (scalar leaves; its `seed` is the Monte Carlo realisation). Its
        sensing latency counts steps of `schedule.dt` (`TuneConfig` converts it).
      augment: static controller additions. observer: observer gains (default
        `ObserverGains.default()`).
      landing: static; with settings, the level also emits the smooth landing signals
        (`tuning.landing.landing_level`) into `SmoothMetrics.peaks` / `means`.

    Returns:
      `SmoothMetrics` (scalars).
    """
    observer = ObserverGains.default() if observer is None else observer
    x0 = hinge.hover_state(plant, scenario.r0, scenario.euler0)
    path = hinge_path(plant, scenario, controller == "model_free", x0)
    dt = jnp.asarray(schedule.dt, jnp.result_type(x0.p))
    level, (deck_point, init) = environment_level(plant, K, controller, path.starts[0], dt, env, augment, observer,
                                                  x0.p)
    if deck_point is not None:  # at rest on the deck, as rollout_env
        x0 = x0._replace(v=x0.v + deck_point(jnp.zeros((), dt.dtype)).d_dot)

    def bounded(s) -> jax.Array:
        x = s.loop.x
        return (jnp.sum(x.w**2) < schedule.max_rate**2) & (jnp.sum(x.v**2) < schedule.max_speed**2)

    s0 = init(x0)
    if landing is not None:
        level, s0, bounded = landing_level(landing, level, s0, plant, env, path, scenario.tol, dt, deck_point,
                                           schedule)
    return run_scheduled(level, s0, path, scenario.tol, schedule, bounded, signals=landing is not None)


@dataclasses.dataclass(frozen=True)
class Weights:
    """Weight of each metric in the objective (static); 0 leaves it out.

    `path_dev` is on by default, at the weight of the paper's metrics: without it a tuned design
    trades path deviation for time (faster x than z motion bends the path; measured: 8-9 cm
    against the paper poles' 1-4 cm with the weight 0), and the paper counts the deviation against
    a controller (up to 8 cm for decoupling). Its default scale is 4 cm, the largest of the paper
    poles' own values at the hinge level, so one unit of objective is one paper-size deviation.
    """

    t_settle: float = 1.0
    mse_pos: float = 1.0
    mse_att: float = 1.0
    effort: float = 0.0
    peak_acc: float = 0.0
    peak_dtau: float = 0.0
    peak_tilt: float = 0.0
    path_dev: float = 1.0


@dataclasses.dataclass(frozen=True)
class Scales:
    """Scale of each metric (the objective uses metric / scale); defaults near the paper's hinge-level values."""

    t_settle: float = 8.0  # s
    mse_pos: float = 0.02  # m^2
    mse_att: float = 2.0  # deg^2
    effort: float = 1.0  # m^2/s^4
    peak_acc: float = 5.0  # m/s^2
    peak_dtau: float = 0.1  # N m
    peak_tilt: float = 10.0  # deg
    path_dev: float = 0.04  # m


@dataclasses.dataclass(frozen=True)
class Problem:
    """Everything static that defines a tuning objective J(theta) (hashable, so it can key jit).

    Attributes:
      param: the pole parametrisation (controller inside).
      model: "paper" or "exact", the linear model the gains are designed on.
      schedule: the smooth rollout's settings.
      weights, scales: the objective's weighted sum (`Weights`, `Scales`).
      combine: "sum" (sum_i w_i m_i / s_i) or "smooth_max" (logsumexp over the weighted ratios
        with sharpness `combine_beta`: pushes the worst metric, for "better on every metric").
      reduce: over the flown plants, "mean" or "smooth_max" (sharpness `reduce_beta`).
      fail_penalty: added per failed (diverged) flown plant.
      risk: over the Monte Carlo seeds of one flown plant in an environment, "mean", "mean_cvar"
        (mean + `cvar_weight` CVaR_`cvar_alpha`), "cvar" (`tuning.risk`), or "landing": the mean
        over the seeds of the soft failure probability 1 - p_land (`tuning.landing`, settings
        `landing`) plus `landing.tracking_weight` times the tracking objective.
      landing: the smooth landing probability's settings (`tuning.landing.Landing`; with "landing").
      augment: the controller additions flown in an environment (`environment.hinge_level.Augment`).
    """

    param: Parametrization
    model: str = "paper"
    schedule: Schedule = _SCHEDULE
    weights: Weights = Weights()
    scales: Scales = Scales()
    combine: str = "sum"
    combine_beta: float = 10.0
    reduce: str = "mean"
    reduce_beta: float = 10.0
    fail_penalty: float = 10.0
    risk: str = "mean"
    cvar_alpha: float = 0.9
    cvar_weight: float = 1.0
    augment: Augment = _AUGMENT
    landing: Landing | None = None

    @property
    def controller(self) -> str:
        return self.param.controller


def _smooth_max(x: jax.Array, beta: float, axis: int = -1) -> jax.Array:
    """log(mean(exp(beta x))) / beta: between the mean and the max, -> max as beta -> inf."""
    return (jax.nn.logsumexp(beta * x, axis=axis) - jnp.log(x.shape[axis])) / beta


def combine_metrics(problem: Problem, m: SmoothMetrics) -> jax.Array:
    """Scalar objective of one flown plant's metrics (batch dims broadcast)."""
    terms = jnp.stack([getattr(problem.weights, k) * getattr(m, k) / getattr(problem.scales, k) for k in METRICS
                       if getattr(problem.weights, k) != 0.0], axis=-1)
    if problem.combine == "sum":
        value = jnp.sum(terms, axis=-1)
    else:
        value = _smooth_max(terms, problem.combine_beta)
    return value + problem.fail_penalty * m.failed.astype(value.dtype)


class Evaluation(NamedTuple):
    """One objective evaluation: the value and what it was made of.

    Attributes:
      value: () scalar objective.
      metrics: `SmoothMetrics` with a leading axis P (flown plants); in an environment the mean
        over the seeds (`failed`: the fraction of seeds that failed).
      outcomes: (P, S) the objective of each flown plant and seed (S = 1 without environment).
      landing: (P, S) the soft probability of landing of each (`Problem.risk` "landing"), else None.

    The design's `ok` flag is not part of it: its diagnostics (Routh-Hurwitz bisection) would
    double the compile time of the gradient; `study.tune` checks the tuned design instead.
    """

    value: jax.Array
    metrics: SmoothMetrics
    outcomes: jax.Array | None = None
    landing: jax.Array | None = None


def evaluate(problem: Problem, theta: dict[str, jax.Array], design_plant: Plant, flown: Plant,
             scenario: Scenario, env: Environment | None = None, seeds: jax.Array | None = None) -> Evaluation:
    """J(theta): poles -> gains (`controllers.design`) -> smooth rollouts on the flown plants -> scalar.

    Args:
      problem: static `Problem`.
      theta: the parametrisation's unconstrained parameters (one point, no batch dims).
      design_plant: the plant the gains are designed on (scalar fields; the nominal plant).
      flown: the plants flown with those gains, fields (P,) (P = 1 for nominal tuning; sampled
        plants for robust tuning).
      scenario: one `Scenario`.
      env: None (the laboratory, `smooth_rollout`) or one `Environment` (scalar leaves) flown
        once per seed (`smooth_rollout_env`), the seeds reduced by `problem.risk`.
      seeds: (S,) int32 Monte Carlo seeds (with `env`; they replace `env.seed`).

    Returns:
      `Evaluation`; differentiable in theta (`jax.grad(lambda th: evaluate(...).value)`).
    """
    poles = problem.param.poles(theta)
    K = design(design_plant, problem.controller, poles, problem.model).K
    if env is not None:
        return _evaluate_env(problem, K, flown, scenario, env, seeds)
    fly = lambda p: smooth_rollout(p, K, scenario, problem.controller, problem.schedule)  # noqa: E731
    if flown.batch_shape == (1,):  # one plant: no vmap (it doubles the gradient's compile time)
        per = jax.tree.map(lambda a: a[None], fly(jax.tree.map(lambda a: a[0], flown)))
    else:
        per = jax.vmap(fly)(flown)
    vals = combine_metrics(problem, per)
    value = jnp.mean(vals) if problem.reduce == "mean" else _smooth_max(vals, problem.reduce_beta)
    return Evaluation(value=value, metrics=per, outcomes=vals[:, None])


def _evaluate_env(problem: Problem, K: dict[str, jax.Array], flown: Plant, scenario: Scenario, env: Environment,
                  seeds: jax.Array) -> Evaluation:
    """`evaluate` in an environment: plants x seeds rollouts, seeds reduced by the risk measure."""
    if seeds is None:
        raise ValueError("evaluate: an environment needs seeds, (S,) int32; found None")

    landing = problem.landing if problem.risk == "landing" else None
    if problem.risk == "landing" and landing is None:
        raise ValueError("evaluate: risk 'landing' needs Problem.landing (tuning.landing.Landing); found None")

    def fly(p, seed):
        return smooth_rollout_env(p, K, scenario, problem.controller, env.replace(seed=seed), problem.schedule,
                                  problem.augment, landing=landing)

    per = jax.vmap(lambda p: jax.vmap(lambda sd: fly(p, sd))(seeds))(flown)  # (P, S)
    vals = combine_metrics(problem, per)
    p_land = None
    if landing is not None:
        horizon = problem.schedule.steps_per_segment() * problem.schedule.dt * scenario.setpoints.shape[-2]
        p_land = soft_landing(landing, per, scenario.tol, horizon).success
        vals = (1.0 - p_land) + landing.tracking_weight * vals
        per = per._replace(peaks={}, means={})
    per_plant = risk(vals, problem.risk, problem.cvar_alpha, problem.cvar_weight)
    value = jnp.mean(per_plant) if problem.reduce == "mean" else _smooth_max(per_plant, problem.reduce_beta)
    metrics = jax.tree.map(lambda a: jnp.mean(a.astype(vals.dtype), axis=1), per)
    return Evaluation(value=value, metrics=metrics, outcomes=vals, landing=p_land)


def objective_fn(problem: Problem, design_plant: Plant, flown: Plant, scenario: Scenario,
                 env: Environment | None = None, seeds: jax.Array | None = None):
    """theta -> (value, Evaluation), the shape `jax.value_and_grad(..., has_aux=True)` wants."""

    def f(theta):
        ev = evaluate(problem, theta, design_plant, flown, scenario, env, seeds)
        return ev.value, ev

    return f


def sample_plants(nominal: Plant, key: jax.Array, n: int, spread: dict[str, float]) -> Plant:
    """n plants with fields uniform in nominal * (1 +- spread[field]) (robust tuning); fields (n,).

    The first plant is the nominal one, so the robust objective always flies it.
    """
    keys = jax.random.split(key, len(field_names()))
    fields = {}
    for k, f in zip(keys, field_names(), strict=True):
        v = jnp.broadcast_to(jnp.asarray(getattr(nominal, f), jnp.float64), (n,))
        s = spread.get(f, 0.0)
        if s:
            u = jax.random.uniform(k, (n,), jnp.float64, -s, s).at[0].set(0.0)
            v = v * (1.0 + u)
        fields[f] = v
    return Plant(**fields)


__all__ = ["METRICS", "Evaluation", "Problem", "Scales", "Schedule", "SmoothMetrics", "Weights", "combine_metrics",
           "evaluate", "objective_fn", "sample_plants", "smooth_rollout", "smooth_rollout_env"]
