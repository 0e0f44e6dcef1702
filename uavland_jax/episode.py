"""The Section IV episode, once: set-point switching, statuses, freezing after a failure, metrics.

Every level of the tool flies the same experiment (a `Scenario`'s set-points sent one after the
other, each as soon as the tracked point is within `tol` of the active one, Section IV): the
hinged UAV (`uavland_jax.rollout`), the arm and UAV in MJX (`uavland_jax.arm.rollout`, and the
MuJoCo C reference `arm.reference` through `switch` with numpy) and the tuning objective
(`uavland_jax.tuning.objective`, the time-scheduled mode). A level enters as a `Level`, two pure
functions over its own state pytree:

    observe(x) -> Observation                     what the switching rule and the metrics see
    act(x, obs, target, inputs) -> (x1, Applied)  control law plus one step of the level's dynamics

`obs` is the observation of `x` and `target` the set-point of the tracked point active during
the step; `inputs` is the step's slice of `run`'s per-step inputs (a pytree with a leading step
axis, None without), through which time-varying disturbances enter without a new driver.
`Applied` carries the outer loop's output (a = r_ddot_EE,d, dtau = d_tau_att) for the built-in
peaks and any extra per-step signals of the level: `peaks` (running max over the sampled window,
elementwise; e.g. the arm's joint torques) and `means` (mean over the sampled window; e.g. the
fraction of steps an actuator saturates), returned by name in `Outcome`.

Event mode (`run`), the paper's rule. Status codes (`Status`), decided in this order each check:

| code | name       | meaning                                                                 |
| ---- | ---------- | ----------------------------------------------------------------------- |
| 0    | completed  | every set-point reached                                                 |
| 1    | timeout    | a segment took longer than `timeout` (or the horizon ended)             |
| 2    | diverged   | tilt > `Limits.max_tilt_deg` or tracked-point error > `Limits.max_error` |
| 3    | nonfinite  | a NaN or inf appeared in the state                                      |

The check is made on the state after the step (`order="after"`, the hinge level: the time the
RK4 step lands, accumulated t + dt) or on the state the controller sees before it (`"before"`,
the MJX level: MuJoCo's `mj_step1` state at the tick time i dt). While the failure condition holds
the state is frozen (kept from before the step), so a diverging design stays a finite row of a
batch. After completion or timeout the simulation goes on (holding the last set-point) for the
figures; the metrics cover the window from the start to the end event (`Metrics`).

Time-scheduled mode (`run_scheduled`), which tuning differentiates: set-point j is active on
[j T_seg, (j + 1) T_seg) (`Schedule`), no event, and every metric is smooth (`SmoothMetrics`).
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

MAX_TILT_DEG = 75.0  # deg, tilt beyond which a run counts as diverged
MAX_ERROR = 5.0  # m, tracked-point distance from the active set-point beyond which it diverged


class Status(enum.IntEnum):
    """Outcome of a rollout (module table). RUNNING only appears inside the scan."""

    RUNNING = -1
    COMPLETED = 0
    TIMEOUT = 1
    DIVERGED = 2
    NONFINITE = 3


STATUS_NAMES = {int(s): s.name.lower() for s in Status}
RUNNING, COMPLETED, TIMEOUT, DIVERGED, NONFINITE = (int(Status.RUNNING), int(Status.COMPLETED),
                                                     int(Status.TIMEOUT), int(Status.DIVERGED),
                                                     int(Status.NONFINITE))
ORDERS = ("after", "before")


class Observation(NamedTuple):
    """What the episode sees of a level's state.

    Attributes:
      r: (3,) [m] the tracked point (EE for the model-free law, CM otherwise).
      euler: (3,) [rad] UAV Euler angles (phi, theta, psi), ZYX.
      tilt: () [rad] angle of body z from vertical.
      finite: () bool, every leaf of the state finite.
      sensed: the level's own measurements of the state, for its `act` (None where it needs none).
      tilt_smooth: () [rad] tilt with a finite slope upright (the scheduled mode's smooth max);
        None where the level has none (then `tilt`).
    """

    r: Any
    euler: Any
    tilt: Any
    finite: Any
    sensed: Any = None
    tilt_smooth: Any = None


class Applied(NamedTuple):
    """What a step applied: the outer loop's output and the level's extra signals (module docstring).

    Attributes:
      a: (3,) [m/s^2] r_ddot_EE,d. dtau: (3,) [N m] d_tau_att.
      peaks: name -> array; running max over the sampled window (elementwise).
      means: name -> array; mean over the sampled window.
      aux: anything the level's `record` needs (not accumulated).
    """

    a: Any
    dtau: Any
    peaks: dict = {}
    means: dict = {}
    aux: Any = None


class Level(NamedTuple):
    """A level of the simulation: `observe(x)` and `act(x, obs, target, inputs)` (module docstring)."""

    observe: Callable[[Any], Observation]
    act: Callable[[Any, Observation, Any, Any], tuple[Any, Applied]]


@dataclasses.dataclass(frozen=True)
class Limits:
    """Thresholds of divergence (static).

    Attributes:
      max_tilt_deg: [deg] tilt beyond which a run counts as diverged.
      max_error: [m] tracked-point distance from the active set-point beyond which it diverged.
    """

    max_tilt_deg: float = MAX_TILT_DEG
    max_error: float = MAX_ERROR


class Route(NamedTuple):
    """The set-points of the tracked point and where each segment starts, (S, 3) each [m]."""

    targets: Any
    starts: Any


def route(start: Any, targets: Any, xp=jnp) -> Route:
    """Segments from the tracked point's start (3,) through `targets` (S, 3): the previous
    set-point (the start point for the first) to the active one (Fig. 6's d1, d2)."""
    return Route(targets=targets, starts=xp.concatenate([start[None], targets[:-1]], axis=0))


def segment_distance(p: Any, a: Any, b: Any, floor: float | None = None, xp=jnp) -> Any:
    """Distance [m] of p from the segment [a, b] (all (3,)): the path deviation.

    Args:
      floor: None for the plain norm; else sqrt(|d|^2 + floor^2), finite in slope where the
        distance is 0 (the run starts on the segment, where the norm's gradient is 0 / 0).
    """
    ab = b - a
    s = xp.clip(xp.dot(p - a, ab) / xp.maximum(xp.dot(ab, ab), 1e-30), 0.0, 1.0)
    d = p - (a + s * ab)
    if floor is None:
        return xp.linalg.norm(d)
    return xp.sqrt(xp.dot(d, d) + floor**2)


def all_finite(tree: Any) -> jax.Array:
    """Whether every leaf of a pytree of arrays is finite (a () bool)."""
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(a)) for a in jax.tree.leaves(tree)]))


def freeze(failed: Any, new: Any, old: Any) -> Any:
    """`old` where `failed`, else `new`, leaf by leaf (a failed run keeps its last state)."""
    return jax.tree.map(lambda a, b: jnp.where(failed, b, a), new, old)


class Progress(NamedTuple):
    """Progress through the sequence: k (active set-point, int32), status (`Status`, int32),
    t_seg (start of the active segment) [s], t_end (time the run ended, once status != RUNNING) [s]."""

    k: Any
    status: Any
    t_seg: Any
    t_end: Any


def progress0(dtype: Any = jnp.float64, xp=jnp) -> Progress:
    """The start: first set-point, running, at t = 0."""
    if xp is np:
        return Progress(k=0, status=RUNNING, t_seg=0.0, t_end=0.0)
    zero = jnp.zeros((), dtype)
    return Progress(k=jnp.zeros((), jnp.int32), status=jnp.asarray(RUNNING, jnp.int32), t_seg=zero, t_end=zero)


def failure(tilt: Any, err: Any, finite: Any, limits: Limits, xp=jnp) -> tuple[Any, Any]:
    """(nonfinite, diverged) flags of a check: ~finite; tilt or error beyond `limits`."""
    # a Python float, so that a float32 run compares in float32
    diverged = xp.asarray((tilt > float(np.radians(limits.max_tilt_deg))) | (err > limits.max_error))
    return ~xp.asarray(finite), diverged


def switch(p: Progress, t: Any, err: Any, n_setpoints: int, tol: Any, timeout: Any, nonfinite: Any,
           diverged: Any, xp=jnp) -> Progress:
    """The switching rule and status decision at time t [s] (module table), over `xp` (jnp or np).

    Args:
      p: progress before the check. err: distance of the tracked point from the active set-point
        [m]. n_setpoints: S (static). tol: switching radius [m]. timeout: per segment [s].
      nonfinite, diverged: the check's failure flags (`failure`).

    Returns:
      The progress after the check: the next set-point is active when this one was reached.
    """
    # xp.asarray: with numpy scalars, ~ of a Python bool would be a bitwise int not
    running = xp.asarray(p.status == RUNNING)
    nonfinite, diverged = xp.asarray(nonfinite), xp.asarray(diverged)
    reached = xp.asarray(err < tol)
    last = xp.asarray(p.k == n_setpoints - 1)
    timed_out = xp.asarray((t - p.t_seg) > timeout)
    new = xp.where(nonfinite, NONFINITE, xp.where(diverged, DIVERGED, xp.where(
        reached & last, COMPLETED, xp.where(timed_out, TIMEOUT, RUNNING))))
    status = xp.where(running, new, p.status)
    step_on = running & ~(nonfinite | diverged) & reached & ~last
    if xp is jnp:
        status = status.astype(jnp.int32)
    return Progress(
        k=xp.where(step_on, p.k + 1, p.k),
        status=status,
        t_seg=xp.where(step_on, t, p.t_seg),
        t_end=xp.where(running & (status != RUNNING), t, p.t_end),
    )


class Metrics(NamedTuple):
    """Per-rollout results of the event mode, each a scalar per run, batch dims in front; all over
    the window from the start to the end event, sampled every step.

    Attributes:
      status: int32 `Status`.
      t_complete: [s] time the last set-point was reached (NaN unless completed).
      t_end: [s] end of the metrics window. segments: int32, set-points reached.
      mse_pos: [m^2] mean over samples and the three components of (r_track - r_d,active)^2.
      mse_att: [deg^2] mean over samples and the three angles of (phi, theta, psi)^2 against zero
        (the paper's units are not stated; degrees squared fit its 1.81 .. 3.77).
      max_path_dev: [m] largest `segment_distance` of r_track from the active segment.
      peak_acc: [m/s^2] max |r_ddot_EE,d|; peak_dtau: [N m] max |d_tau_att| (both up to and with
        the step that failed); peak_tilt: [deg] max tilt of body z from vertical.
    """

    status: jax.Array
    t_complete: jax.Array
    t_end: jax.Array
    segments: jax.Array
    mse_pos: jax.Array
    mse_att: jax.Array
    max_path_dev: jax.Array
    peak_acc: jax.Array
    peak_dtau: jax.Array
    peak_tilt: jax.Array


class Outcome(NamedTuple):
    """The event mode's result: `Metrics` and the level's extra `peaks` and `means` by name."""

    metrics: Metrics
    peaks: dict
    means: dict


class _Acc(NamedTuple):
    sum_e2: jax.Array
    sum_att2: jax.Array
    n: jax.Array
    max_dev: jax.Array
    peak_acc: jax.Array
    peak_dtau: jax.Array
    peak_tilt: jax.Array
    peaks: dict
    means: dict


class _Carry(NamedTuple):
    x: Any
    obs: Observation
    t: jax.Array
    i: jax.Array
    p: Progress
    acc: _Acc


class Tick(NamedTuple):
    """One step as `run`'s `record` sees it: t [s] and obs of the checked state (after the step
    for order "after", before it for "before"), the target active during the step, what it applied."""

    t: Any
    obs: Observation
    target: Any
    applied: Applied


_DEG2 = (180.0 / np.pi) ** 2


def _accumulate(acc: _Acc, running: Any, sample: Any, obs: Observation, target: Any, start: Any,
                ap: Applied) -> _Acc:
    zero = jnp.zeros((), acc.sum_e2.dtype)
    hold = lambda gate, new, old: jnp.where(gate, jnp.maximum(old, new), old)  # noqa: E731
    return _Acc(
        sum_e2=acc.sum_e2 + jnp.where(sample, jnp.sum((obs.r - target) ** 2), zero),
        sum_att2=acc.sum_att2 + jnp.where(sample, jnp.sum(obs.euler**2) * _DEG2, zero),
        n=acc.n + jnp.where(sample, 1, 0),
        max_dev=hold(sample, segment_distance(obs.r, start, target), acc.max_dev),
        peak_acc=hold(running, jnp.linalg.norm(ap.a), acc.peak_acc),
        peak_dtau=hold(running, jnp.linalg.norm(ap.dtau), acc.peak_dtau),
        peak_tilt=hold(sample, obs.tilt, acc.peak_tilt),
        peaks={k: hold(sample, v, acc.peaks[k]) for k, v in ap.peaks.items()},
        means={k: acc.means[k] + jnp.where(sample, v, jnp.zeros_like(v)) for k, v in ap.means.items()},
    )


def run(level: Level, x0: Any, path: Route, tol: Any, timeout: Any, *, n_steps: int, dt: Any,
        limits: Limits = Limits(), order: str = "after", inputs: Any = None,
        record: Callable[[Any, Progress, Tick], Any] | None = None,
        record_every: int = 1) -> tuple[Outcome, Any]:
    """One episode in event mode (module docstring); traceable, batch it with vmap or lax.map.

    Args:
      level: the level's `observe` and `act`. x0: its initial state.
      path: the tracked point's set-points and segment starts (`route`).
      tol: switching radius [m]. timeout: time allowed per segment [s].
      n_steps: steps (static; a multiple of `record_every`). dt: step [s].
      limits: divergence thresholds (static). order: "after" or "before" (static, module docstring).
      inputs: per-step inputs, a pytree with leading axis n_steps (None: none), given to `act`.
      record: record(x, progress, tick) -> pytree, sampled after every `record_every` steps with
        the state and progress after the last step and its `Tick`; None records nothing.

    Returns:
      (Outcome, records with a leading axis n_steps / record_every, or None).
    """
    if order not in ORDERS:
        raise ValueError(f"order: expected one of {ORDERS}, found {order!r}")
    if n_steps % record_every:
        raise ValueError(f"n_steps: expected a multiple of record_every={record_every}, found {n_steps}")
    dtype = jnp.result_type(path.targets)
    dt = jnp.asarray(dt, dtype)
    S = path.targets.shape[0]

    def check(p, t, obs, target):
        err = jnp.linalg.norm(obs.r - target)
        nonfinite, diverged = failure(obs.tilt, err, obs.finite, limits)
        return switch(p, t, err, S, tol, timeout, nonfinite, diverged), nonfinite | diverged

    def tick(c: _Carry, ex: Any) -> tuple[_Carry, Tick]:
        running = c.p.status == RUNNING
        if order == "after":
            target, start = path.targets[c.p.k], path.starts[c.p.k]
            x1, ap = level.act(c.x, c.obs, target, ex)
            t1 = c.t + dt
            obs1 = level.observe(x1)
            p1, failed = check(c.p, t1, obs1, target)
            seen, t_seen = obs1, t1
        else:
            t_seen = c.i.astype(dtype) * dt
            p1, failed = check(c.p, t_seen, c.obs, path.targets[c.p.k])
            target, start = path.targets[p1.k], path.starts[p1.k]
            x1, ap = level.act(c.x, c.obs, target, ex)
            t1 = (c.i + 1).astype(dtype) * dt
            obs1 = level.observe(x1)
            seen = c.obs
        acc = _accumulate(c.acc, running, running & ~failed, seen, target, start, ap)
        x1, obs1 = freeze(failed, (x1, obs1), (c.x, c.obs))
        return _Carry(x=x1, obs=obs1, t=t1, i=c.i + 1, p=p1, acc=acc), Tick(t_seen, seen, target, ap)

    def chunk(c: _Carry, ex: Any) -> tuple[_Carry, Any]:
        c, ticks = jax.lax.scan(tick, c, ex, length=record_every)
        if record is None:
            return c, None
        last = jax.tree.map(lambda a: a[-1], ticks)
        return c, record(c.x, c.p, last)

    obs0 = level.observe(x0)
    zero = jnp.zeros((), dtype)
    probe = jax.eval_shape(lambda: level.act(x0, obs0, path.targets[0],
                                             None if inputs is None else jax.tree.map(lambda a: a[0], inputs))[1])
    acc0 = _Acc(zero, zero, jnp.zeros((), jnp.int32), zero, zero, zero, zero,
                peaks={k: jnp.zeros(v.shape, v.dtype) for k, v in probe.peaks.items()},
                means={k: jnp.zeros(v.shape, v.dtype) for k, v in probe.means.items()})
    c0 = _Carry(x=x0, obs=obs0, t=zero, i=jnp.zeros((), jnp.int32), p=progress0(dtype), acc=acc0)
    n_chunks = n_steps // record_every
    xs = None if inputs is None else jax.tree.map(
        lambda a: a.reshape(n_chunks, record_every, *a.shape[1:]), inputs)
    c, recs = jax.lax.scan(chunk, c0, xs, length=n_chunks)
    return _finish(c), recs


def _finish(c: _Carry) -> Outcome:
    still = c.p.status == RUNNING
    status = jnp.where(still, TIMEOUT, c.p.status).astype(jnp.int32)
    t_end = jnp.where(still, c.t, c.p.t_end)
    dtype = c.acc.sum_e2.dtype
    n = jnp.maximum(c.acc.n, 1).astype(dtype)
    completed = status == COMPLETED
    metrics = Metrics(
        status=status,
        t_complete=jnp.where(completed, t_end, jnp.nan),
        t_end=t_end,
        segments=(c.p.k + completed.astype(jnp.int32)).astype(jnp.int32),
        mse_pos=c.acc.sum_e2 / (3 * n),
        mse_att=c.acc.sum_att2 / (3 * n),
        max_path_dev=c.acc.max_dev,
        peak_acc=c.acc.peak_acc,
        peak_dtau=c.acc.peak_dtau,
        peak_tilt=jnp.degrees(c.acc.peak_tilt),
    )
    means = {k: v / n.astype(v.dtype) for k, v in c.acc.means.items()}
    return Outcome(metrics=metrics, peaks=dict(c.acc.peaks), means=means)


# ----------------------------------------------------------------------------- time-scheduled mode

DTAU_UNIT = 0.1  # N m; makes |d_tau_att| comparable with |a_EE| in m/s^2 in `effort`
# m; the smooth max of the path deviation is taken per cm, so that beta = 20 resolves it to
# log(N) / beta = 0.4 cm at worst (N = 2400 steps; a peaked signal is resolved much better)
PATH_UNIT = 0.01


@dataclasses.dataclass(frozen=True)
class Schedule:
    """Static settings of the time-scheduled mode (hashable).

    Attributes:
      segment_time: [s] T_seg, the time each set-point is held.
      dt: [s] RK4 and control step (1e-2 .. 1e-3; 5e-3 keeps lam dt < 0.1 for |lam| < 20 1/s).
      settle_width: [m] w, width of the soft indicator of |e| > tol.
      beta: [1/(m/s^2)] sharpness of the smooth max of |a_EE| (and of tilt in 1/deg, of
        |d_tau| per 0.1 N m).
      max_tilt_deg: [deg] tilt beyond which the run is frozen as diverged.
      max_error: [m] tracked-point distance from the active set-point beyond which it is frozen
        as diverged (as `Limits.max_error`).
      max_rate, max_speed: [rad/s], [m/s] body rate |w| and pivot speed |v| beyond which it is
        frozen as diverged (`Level` states that have them; `run_scheduled`'s `bounded`). Not in
        the event mode: they bound the state every step starts from, so that a step cannot
        overflow (a spinning UAV's tilt can stay below `max_tilt_deg` while |w| grows without
        bound), which keeps the gradient of a diverging design finite. The paper's designs stay
        below ~3 rad/s and ~0.5 m/s.
      remat: checkpoint each segment's scan (memory O(S + steps per segment) instead of O(steps)).
    """

    segment_time: float = 4.0
    dt: float = 5e-3
    settle_width: float = 2e-3
    beta: float = 20.0
    max_tilt_deg: float = MAX_TILT_DEG
    max_error: float = MAX_ERROR
    max_rate: float = 100.0
    max_speed: float = 20.0
    remat: bool = True

    def steps_per_segment(self) -> int:
        return int(round(self.segment_time / self.dt))


class SmoothMetrics(NamedTuple):
    """Smooth metrics of one time-scheduled episode (`tuning.objective`'s table); scalars, batch
    dims in front."""

    t_settle: jax.Array  # s
    mse_pos: jax.Array  # m^2
    mse_att: jax.Array  # deg^2
    effort: jax.Array  # m^2/s^4
    peak_acc: jax.Array  # m/s^2
    peak_dtau: jax.Array  # N m
    peak_tilt: jax.Array  # deg
    path_dev: jax.Array  # m
    failed: jax.Array  # bool, diverged or non-finite within the horizon
    peaks: dict = {}  # name -> log sum_t exp(Applied.peaks[name]) over the live steps (`run_scheduled(signals=)`)
    means: dict = {}  # name -> sum_t Applied.means[name] dt / horizon over the live steps


def run_scheduled(level: Level, x0: Any, path: Route, tol: Any, schedule: Schedule,
                  bounded: Callable[[Any], Any] = lambda x: True, inputs: Any = None,
                  signals: bool = False) -> SmoothMetrics:
    """One episode in time-scheduled mode (module docstring); differentiable in the level's leaves.

    Args:
      level: the level's `observe` and `act` (`Applied.peaks` / `means` are not accumulated here).
      x0: initial state. path: set-points and segment starts (`route`). tol: [m] the settle radius.
      schedule: static `Schedule`.
      bounded: x -> () bool, the state within `schedule.max_rate` / `max_speed`.
      inputs: per-step inputs, a pytree with leading axis S * steps_per_segment (None: none).
      signals: static; also accumulate the level's `Applied.peaks` as log-sum-exp over the live
        steps (a smooth max: the level emits its signal already scaled by its sharpness, beta x,
        and the caller divides by beta) and `Applied.means` as means over the horizon, into
        `SmoothMetrics.peaks` / `means` (off: they are {} and cost nothing).

    Returns:
      `SmoothMetrics` (scalars; `peaks` / `means` elementwise as the level emits them).
    """
    dt = schedule.dt
    max_tilt = np.radians(schedule.max_tilt_deg)
    deg = 180.0 / np.pi
    w = schedule.settle_width
    beta = schedule.beta

    def one_step(carry, seg, ex):
        r_start, r_d = seg
        x_frozen, failed, acc, sig = carry
        # After a failure the step is taken from the start state instead of the frozen one and its
        # result is thrown away: a frozen, diverged state can overflow in the step, and even a
        # discarded overflow poisons the adjoint (jnp.where's cotangent 0 * inf = NaN), which made
        # the gradient of every diverging design non-finite.
        x = freeze(failed, x_frozen, x0)
        x1, ap = level.act(x, level.observe(x), r_d, ex)
        seen = level.observe(x1)
        far = ~(jnp.sum((seen.r - r_d) ** 2) < schedule.max_error**2)
        failed1 = failed | ~seen.finite | (seen.tilt > max_tilt) | far | ~bounded(x1)
        # freeze after a failure; the where on the inputs of later steps keeps NaNs out of the adjoint
        x1 = freeze(failed1, x1, x_frozen)
        obs1 = level.observe(x1)
        e2 = jnp.sum((obs1.r - r_d) ** 2)
        e = jnp.sqrt(e2 + 1e-12)
        tilt1 = obs1.tilt if obs1.tilt_smooth is None else obs1.tilt_smooth
        a_n = jnp.sqrt(jnp.sum(ap.a**2) + 1e-12)
        tau_n = jnp.sqrt(jnp.sum(ap.dtau**2) + 1e-12)
        s_e2, s_att, s_out, s_eff, m_acc, m_tau, m_tilt, m_path = acc
        # after a failure the frozen state's errors keep counting (the run never settles) but its
        # commands do not: they are what the frozen gains would command, not what was flown
        live = ~failed
        acc1 = (
            s_e2 + e2 * dt,
            s_att + jnp.sum(obs1.euler**2) * deg**2 * dt,
            s_out + jax.nn.sigmoid((e - tol) / w) * dt,
            s_eff + jnp.where(live, a_n**2 + (tau_n / DTAU_UNIT) ** 2, 0.0) * dt,
            jnp.where(live, jnp.logaddexp(m_acc, beta * a_n), m_acc),
            jnp.where(live, jnp.logaddexp(m_tau, beta * tau_n / DTAU_UNIT), m_tau),
            jnp.logaddexp(m_tilt, beta * tilt1 * deg),
            jnp.logaddexp(m_path, beta * segment_distance(obs1.r, r_start, r_d, floor=1e-6) / PATH_UNIT),
        )
        if signals:
            sig_peaks, sig_means = sig
            sig = ({k: jnp.where(live, jnp.logaddexp(v, ap.peaks[k]), v) for k, v in sig_peaks.items()},
                   {k: v + jnp.where(live, ap.means[k], 0.0) * dt for k, v in sig_means.items()})
        return (x1, failed1, acc1, sig), None

    n = schedule.steps_per_segment()

    def segment(carry, seg_ex):
        seg, ex = seg_ex
        carry, _ = jax.lax.scan(lambda c, e: one_step(c, seg, e), carry, ex, length=n)
        return carry, None

    if schedule.remat:
        segment = jax.checkpoint(segment)
    zero = jnp.zeros(())
    low = jnp.asarray(-1e30)  # logaddexp's start; -inf would make its gradient inf - inf = NaN
    acc0 = (zero, zero, zero, zero, low, low, low, low)
    S = path.targets.shape[0]
    sig0 = ({}, {})
    if signals:  # the signals' shapes and dtypes, from one step of the start state (traced, not run)
        ap0 = jax.eval_shape(lambda: level.act(x0, level.observe(x0), path.targets[0],
                                               None if inputs is None else jax.tree.map(lambda a: a[0], inputs))[1])
        sig0 = ({k: jnp.full(v.shape, -1e30, v.dtype) for k, v in ap0.peaks.items()},
                {k: jnp.zeros(v.shape, v.dtype) for k, v in ap0.means.items()})
    xs = None if inputs is None else jax.tree.map(lambda a: a.reshape(S, n, *a.shape[1:]), inputs)
    (_, failed, acc, sig), _ = jax.lax.scan(segment, (x0, jnp.asarray(False), acc0, sig0),
                                            ((path.starts, path.targets), xs))
    s_e2, s_att, s_out, s_eff, m_acc, m_tau, m_tilt, m_path = acc
    horizon = n * dt * S
    T = jnp.maximum(s_out, dt)
    return SmoothMetrics(
        t_settle=s_out,
        mse_pos=s_e2 / (3.0 * T),
        mse_att=s_att / (3.0 * T),
        effort=s_eff / horizon,
        peak_acc=m_acc / beta,
        peak_dtau=m_tau / beta * DTAU_UNIT,
        peak_tilt=m_tilt / beta,
        path_dev=m_path / beta * PATH_UNIT,
        failed=failed,
        peaks=sig[0],
        means={k: v / horizon for k, v in sig[1].items()},
    )


__all__ = ["COMPLETED", "DIVERGED", "DTAU_UNIT", "MAX_ERROR", "MAX_TILT_DEG", "NONFINITE", "ORDERS", "PATH_UNIT",
           "RUNNING", "STATUS_NAMES", "TIMEOUT", "Applied", "Level", "Limits", "Metrics", "Observation", "Outcome",
           "Progress", "Route", "Schedule", "SmoothMetrics", "Status", "Tick", "all_finite", "failure", "freeze",
           "progress0", "route", "run", "run_scheduled", "segment_distance", "switch"]
