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
set-point (the start point for the first) and the active one (Fig. 6's d1, d2).

A run whose tilt passes `max_tilt_deg` or whose state stops being finite is frozen there, as in
`rollout` (a diverging design keeps a finite, large objective: its error stays large for the
rest of the horizon). The objective of a design is `combine` of the weighted metrics divided by
their scales (`Weights`, `Scales`), reduced over a set of plants by the mean or a smooth max
(robust tuning).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax import hinge
from uavland_jax.controllers import Feedback, control, design
from uavland_jax.plant import Plant
from uavland_jax.scenario import Scenario
from uavland_jax.tuning.parametrize import Parametrization

METRICS = ("t_settle", "mse_pos", "mse_att", "effort", "peak_acc", "peak_dtau", "peak_tilt", "path_dev")
_DTAU_UNIT = 0.1  # N m; makes |d_tau_att| comparable with |a_EE| in m/s^2 in `effort`
# m; the smooth max of the path deviation is taken per cm, so that beta = 20 resolves it to
# log(N) / beta = 0.4 cm at worst (N = 2400 steps; a peaked signal is resolved much better)
_PATH_UNIT = 0.01


class SmoothMetrics(NamedTuple):
    """Smooth metrics of one time-scheduled rollout (module table); scalars, batch dims in front."""

    t_settle: jax.Array  # s
    mse_pos: jax.Array  # m^2
    mse_att: jax.Array  # deg^2
    effort: jax.Array  # m^2/s^4
    peak_acc: jax.Array  # m/s^2
    peak_dtau: jax.Array  # N m
    peak_tilt: jax.Array  # deg
    path_dev: jax.Array  # m
    failed: jax.Array  # bool, diverged or non-finite within the horizon


@dataclasses.dataclass(frozen=True)
class Schedule:
    """Static settings of the smooth rollout (hashable).

    Attributes:
      segment_time: [s] T_seg, the time each set-point is held.
      dt: [s] RK4 and control step (1e-2 .. 1e-3; 5e-3 keeps lam dt < 0.1 for |lam| < 20 1/s).
      settle_width: [m] w, width of the soft indicator of |e| > tol.
      beta: [1/(m/s^2)] sharpness of the smooth max of |a_EE| (and of tilt in 1/deg, of
        |d_tau| per 0.1 N m).
      max_tilt_deg: [deg] tilt beyond which the run is frozen as diverged.
      max_error: [m] tracked-point distance from the active set-point beyond which it is frozen
        as diverged (as `rollout.Sim.max_error`).
      max_rate, max_speed: [rad/s], [m/s] body rate |w| and pivot speed |v| beyond which it is
        frozen as diverged. Not in `rollout`: they bound the state every step starts from, so that
        a step cannot overflow (a spinning UAV's tilt can stay below `max_tilt_deg` while |w|
        grows without bound), which keeps the gradient of a diverging design finite. The paper's
        designs stay below ~3 rad/s and ~0.5 m/s.
      remat: checkpoint each segment's scan (memory O(S + steps per segment) instead of O(steps)).
    """

    segment_time: float = 4.0
    dt: float = 5e-3
    settle_width: float = 2e-3
    beta: float = 20.0
    max_tilt_deg: float = 75.0
    max_error: float = 5.0
    max_rate: float = 100.0
    max_speed: float = 20.0
    remat: bool = True

    def steps_per_segment(self) -> int:
        return int(round(self.segment_time / self.dt))


def _path_distance(p: jax.Array, a: jax.Array, b: jax.Array) -> jax.Array:
    """Distance [m] of p from the segment [a, b] (as `rollout._segment_distance`), with a 1e-6 m floor
    under the square root: the run starts on the segment, where the norm's gradient is 0 / 0."""
    ab = b - a
    s = jnp.clip(jnp.dot(p - a, ab) / jnp.maximum(jnp.dot(ab, ab), 1e-30), 0.0, 1.0)
    d = p - (a + s * ab)
    return jnp.sqrt(jnp.dot(d, d) + 1e-12)


def smooth_rollout(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
                   schedule: Schedule = Schedule()) -> SmoothMetrics:
    """One time-scheduled closed-loop run with smooth metrics (module docstring). Differentiable.

    Args:
      plant: one UAV (scalar fields) flown (the gains may be designed on another).
      K: axis -> gain (p, n), u = -K xi.
      scenario: one `Scenario`; its `tol` is the 1 cm of the settle indicator, `timeout` unused.
      controller: static, "model_free" (tracks the EE) or "coupled"/"decoupling" (the CM).
      schedule: static `Schedule`.

    Returns:
      `SmoothMetrics` (scalars).
    """
    track_ee = controller == "model_free"
    dt = schedule.dt
    x0 = hinge.hover_state(plant, scenario.r0, scenario.euler0)

    def tracked(x):
        if track_ee:
            return x.p, x.v
        return hinge.cm_position(plant, x), hinge.cm_velocity(plant, x)

    track0, _ = tracked(x0)
    offset = jnp.stack([0.0, 0.0, plant.l]) if track_ee else jnp.zeros(3)
    targets = scenario.setpoints - offset
    max_tilt = np.radians(schedule.max_tilt_deg)
    deg = 180.0 / np.pi
    w = schedule.settle_width
    beta = schedule.beta

    def one_step(carry, seg):
        r_start, r_d = seg
        x_frozen, ir_frozen, ie_frozen, failed, acc = carry
        # After a failure the step is taken from the start state instead of the frozen one and its
        # result is thrown away: a frozen, diverged state can overflow in the step, and even a
        # discarded overflow poisons the adjoint (jnp.where's cotangent 0 * inf = NaN), which made
        # the gradient of every diverging design non-finite.
        x, ir, ie = jax.tree.map(lambda a, b: jnp.where(failed, b, a), (x_frozen, ir_frozen, ie_frozen),
                                 (x0, jnp.zeros(3), jnp.zeros(3)))
        r, r_dot = tracked(x)
        fb = Feedback(r_dot=r_dot, r_rel=r - track0, w=x.w, euler=hinge.euler_zyx(x.q), int_r=ir, int_euler=ie)
        cmd = control(K, controller, fb)
        u = hinge.HingeInput(a=cmd.a_EE, dtau=cmd.d_tau_att)

        def f(s):
            # RK4 stages on the unit quaternion: the same RK4 of the same ODE (f agrees on the unit
            # sphere, where the exact flow stays), but an unnormalised stage quaternion of a fast-
            # spinning, diverging UAV makes hinge.euler_zyx's arcsin(clip(s)) see |s| > 1, whose
            # gradient is inf * 0 = NaN, and that NaN reached the adjoint even from a discarded step
            xs = hinge.normalize(s[0])
            return hinge.dynamics(plant, xs, u), r_d - tracked(xs)[0], -hinge.euler_zyx(xs.q)

        x1, ir1, ie1 = hinge.rk4(f, (x, ir, ie), dt)
        x1 = hinge.normalize(x1)
        tilt = hinge.tilt(x1.q)
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(a)) for a in jax.tree.leaves((x1, ir1, ie1))]))
        r_new, _ = tracked(x1)
        far = ~(jnp.sum((r_new - r_d) ** 2) < schedule.max_error**2)
        fast = ~((jnp.sum(x1.w**2) < schedule.max_rate**2) & (jnp.sum(x1.v**2) < schedule.max_speed**2))
        failed1 = failed | ~finite | (tilt > max_tilt) | far | fast
        # freeze after a failure; the where on the inputs of later steps keeps NaNs out of the adjoint
        x1, ir1, ie1 = jax.tree.map(lambda a, b: jnp.where(failed1, b, a), (x1, ir1, ie1),
                                    (x_frozen, ir_frozen, ie_frozen))
        r1, _ = tracked(x1)
        e2 = jnp.sum((r1 - r_d) ** 2)
        e = jnp.sqrt(e2 + 1e-12)
        euler1 = hinge.euler_zyx(x1.q)
        # tilt = 2 asin |(q_x, q_y)|, smoothed at 0 (arccos of R_33 has an infinite slope upright)
        tilt1 = 2.0 * jnp.arcsin(jnp.minimum(jnp.sqrt(x1.q[1] ** 2 + x1.q[2] ** 2 + 1e-12), 1.0))
        a_n = jnp.sqrt(jnp.sum(cmd.a_EE**2) + 1e-12)
        tau_n = jnp.sqrt(jnp.sum(cmd.d_tau_att**2) + 1e-12)
        s_e2, s_att, s_out, s_eff, m_acc, m_tau, m_tilt, m_path = acc
        # after a failure the frozen state's errors keep counting (the run never settles) but its
        # commands do not: they are what the frozen gains would command, not what was flown
        live = ~failed
        acc1 = (
            s_e2 + e2 * dt,
            s_att + jnp.sum(euler1**2) * deg**2 * dt,
            s_out + jax.nn.sigmoid((e - scenario.tol) / w) * dt,
            s_eff + jnp.where(live, a_n**2 + (tau_n / _DTAU_UNIT) ** 2, 0.0) * dt,
            jnp.where(live, jnp.logaddexp(m_acc, beta * a_n), m_acc),
            jnp.where(live, jnp.logaddexp(m_tau, beta * tau_n / _DTAU_UNIT), m_tau),
            jnp.logaddexp(m_tilt, beta * tilt1 * deg),
            jnp.logaddexp(m_path, beta * _path_distance(r1, r_start, r_d) / _PATH_UNIT),
        )
        return (x1, ir1, ie1, failed1, acc1), None

    n = schedule.steps_per_segment()

    def segment(carry, seg):
        carry, _ = jax.lax.scan(lambda c, _: one_step(c, seg), carry, None, length=n)
        return carry, None

    if schedule.remat:
        segment = jax.checkpoint(segment)
    zero = jnp.zeros(())
    low = jnp.asarray(-1e30)  # logaddexp's start; -inf would make its gradient inf - inf = NaN
    acc0 = (zero, zero, zero, zero, low, low, low, low)
    carry0 = (x0, jnp.zeros(3), jnp.zeros(3), jnp.asarray(False), acc0)
    starts = jnp.concatenate([track0[None], targets[:-1]], axis=0)  # segment start points, as `rollout`
    (_, _, _, failed, acc), _ = jax.lax.scan(segment, carry0, (starts, targets))
    s_e2, s_att, s_out, s_eff, m_acc, m_tau, m_tilt, m_path = acc
    horizon = n * dt * targets.shape[0]
    T = jnp.maximum(s_out, dt)
    return SmoothMetrics(
        t_settle=s_out,
        mse_pos=s_e2 / (3.0 * T),
        mse_att=s_att / (3.0 * T),
        effort=s_eff / horizon,
        peak_acc=m_acc / beta,
        peak_dtau=m_tau / beta * _DTAU_UNIT,
        peak_tilt=m_tilt / beta,
        path_dev=m_path / beta * _PATH_UNIT,
        failed=failed,
    )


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
    """

    param: Parametrization
    model: str = "paper"
    schedule: Schedule = Schedule()
    weights: Weights = Weights()
    scales: Scales = Scales()
    combine: str = "sum"
    combine_beta: float = 10.0
    reduce: str = "mean"
    reduce_beta: float = 10.0
    fail_penalty: float = 10.0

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
      metrics: `SmoothMetrics` with a leading axis P (flown plants).

    The design's `ok` flag is not part of it: its diagnostics (Routh-Hurwitz bisection) would
    double the compile time of the gradient; `study.tune` checks the tuned design instead.
    """

    value: jax.Array
    metrics: SmoothMetrics


def evaluate(problem: Problem, theta: dict[str, jax.Array], design_plant: Plant, flown: Plant,
             scenario: Scenario) -> Evaluation:
    """J(theta): poles -> gains (`controllers.design`) -> smooth rollouts on the flown plants -> scalar.

    Args:
      problem: static `Problem`.
      theta: the parametrisation's unconstrained parameters (one point, no batch dims).
      design_plant: the plant the gains are designed on (scalar fields; the nominal plant).
      flown: the plants flown with those gains, fields (P,) (P = 1 for nominal tuning; sampled
        plants for robust tuning).
      scenario: one `Scenario`.

    Returns:
      `Evaluation`; differentiable in theta (`jax.grad(lambda th: evaluate(...).value)`).
    """
    poles = problem.param.poles(theta)
    K = design(design_plant, problem.controller, poles, problem.model).K
    fly = lambda p: smooth_rollout(p, K, scenario, problem.controller, problem.schedule)  # noqa: E731
    if flown.batch_shape == (1,):  # one plant: no vmap (it doubles the gradient's compile time)
        per = jax.tree.map(lambda a: a[None], fly(jax.tree.map(lambda a: a[0], flown)))
    else:
        per = jax.vmap(fly)(flown)
    vals = combine_metrics(problem, per)
    value = jnp.mean(vals) if problem.reduce == "mean" else _smooth_max(vals, problem.reduce_beta)
    return Evaluation(value=value, metrics=per)


def objective_fn(problem: Problem, design_plant: Plant, flown: Plant, scenario: Scenario):
    """theta -> (value, Evaluation), the shape `jax.value_and_grad(..., has_aux=True)` wants."""

    def f(theta):
        ev = evaluate(problem, theta, design_plant, flown, scenario)
        return ev.value, ev

    return f


def sample_plants(nominal: Plant, key: jax.Array, n: int, spread: dict[str, float]) -> Plant:
    """n plants with fields uniform in nominal * (1 +- spread[field]) (robust tuning); fields (n,).

    The first plant is the nominal one, so the robust objective always flies it.
    """
    from uavland_jax.plant import field_names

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
           "evaluate", "objective_fn", "sample_plants", "smooth_rollout"]
