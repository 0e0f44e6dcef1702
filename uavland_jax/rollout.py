"""Closed-loop rollouts of the Section IV experiment on the nonlinear hinged dynamics, with metrics.

One rollout: the hinged UAV (`uavland_jax.hinge`, RK4) under one of the paper's outer-loop laws
(`uavland_jax.controllers.control`: (18), (26)-(28) or (34)-(35), u = -K xi, set-point only
through the integral states, proportional terms on r - r0) flies the set-point sequence of a
`Scenario`. The pivot follows the commanded acceleration exactly (the paper's assumption); the
command is recomputed every step and held over it (zero-order hold at 1/dt). The integral states
int r~ = int (r_d - r) dt and int Phi~ = -int Phi dt are integrated by the same RK4 step.

Switching rule (Section IV): the next set-point is sent when the tracked point (EE for
"model_free", CM otherwise) is within `tol` of the active one; the run is complete when the last
one is reached. Status codes (`Status`), decided in this order each step:

| code | name       | meaning                                                                 |
| ---- | ---------- | ----------------------------------------------------------------------- |
| 0    | completed  | every set-point reached                                                 |
| 1    | timeout    | a segment took longer than `Scenario.timeout` (or the horizon ended)    |
| 2    | diverged   | tilt > `Sim.max_tilt_deg` or tracked-point error > `Sim.max_error`      |
| 3    | nonfinite  | a NaN or inf appeared in the state                                      |

After a failure (2, 3) the state is frozen, so a diverging design stays a finite row of a batch.
After completion or timeout the simulation goes on (holding the last set-point) for the figures;
the metrics cover the window from t = 0 to the end event.

Metrics (`Metrics`), all over that window, sampled every step:
- `t_complete` [s]: time the last set-point was reached (NaN unless completed).
- `mse_pos` [m^2]: mean over samples and the three components of (r_track - r_d,active)^2; for
  the model-free controller r_track is the EE and r_d the EE set-point, else the CM.
- `mse_att` [deg^2]: mean over samples and the three angles of (phi, theta, psi)^2 against zero.
  (The paper's units are not stated; degrees squared fit its 1.81 .. 3.77.)
- `max_path_dev` [m]: largest distance of r_track from the straight segment between the previous
  set-point (the start point for the first) and the active one (Fig. 6's d1, d2).
- `peak_acc` [m/s^2]: max |r_ddot_EE,d| (Euclidean norm); `peak_dtau` [N m]: max |d_tau_att|;
  `peak_tilt` [deg]: max tilt of body z from vertical.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax import hinge
from uavland_jax.controllers import CONTROLLERS, Feedback, control
from uavland_jax.plant import Plant, field_names
from uavland_jax.scenario import Scenario


class Status(enum.IntEnum):
    """Outcome of a rollout (module table). RUNNING only appears inside the scan."""

    RUNNING = -1
    COMPLETED = 0
    TIMEOUT = 1
    DIVERGED = 2
    NONFINITE = 3


STATUS_NAMES = {int(s): s.name.lower() for s in Status}


@dataclasses.dataclass(frozen=True)
class Sim:
    """Static settings of a rollout (hashable; changing one recompiles).

    Attributes:
      dt: [s] RK4 and control step (1 kHz, see `hinge.step`).
      t_final: [s] simulated time; None takes `Scenario.horizon()` (S x timeout).
      record_every: steps between recorded samples of the time series (10 -> 100 Hz).
      record: False returns no time series (metrics only; for sweeps and benchmarks).
      max_tilt_deg: [deg] tilt beyond which a run counts as diverged.
      max_error: [m] tracked-point distance from the active set-point beyond which it diverged.
      dtype: "float64" or "float32" for the simulation arithmetic.
    """

    dt: float = hinge.DT_DEFAULT
    t_final: float | None = None
    record_every: int = 10
    record: bool = True
    max_tilt_deg: float = 75.0
    max_error: float = 5.0
    dtype: str = "float64"

    def n_steps(self, scenario: Scenario) -> int:
        t_final = scenario.horizon() if self.t_final is None else self.t_final
        return int(np.ceil(t_final / self.dt / self.record_every)) * self.record_every


class Metrics(NamedTuple):
    """Per-rollout results (module docstring); each a scalar per run, batch dims in front."""

    status: jax.Array  # int32, `Status`
    t_complete: jax.Array  # s
    t_end: jax.Array  # s, end of the metrics window
    segments: jax.Array  # int32, set-points reached
    mse_pos: jax.Array  # m^2
    mse_att: jax.Array  # deg^2
    max_path_dev: jax.Array  # m
    peak_acc: jax.Array  # m/s^2
    peak_dtau: jax.Array  # N m
    peak_tilt: jax.Array  # deg


class Trajectory(NamedTuple):
    """Time series sampled every `Sim.record_every` steps; leading axis T (after batch dims)."""

    t: jax.Array  # (T,) s
    r_cm: jax.Array  # (T, 3) m
    r_ee: jax.Array  # (T, 3) m
    euler: jax.Array  # (T, 3) rad, (phi, theta, psi)
    w: jax.Array  # (T, 3) rad/s, body rates
    a_EE: jax.Array  # (T, 3) m/s^2, commanded r_ddot_EE,d
    d_tau_att: jax.Array  # (T, 3) N m
    setpoint: jax.Array  # (T, 3) m, active set-point of the tracked point
    segment: jax.Array  # (T,) int32, index of the active set-point
    status: jax.Array  # (T,) int32


class _Acc(NamedTuple):
    sum_e2: jax.Array
    sum_att2: jax.Array
    n: jax.Array
    max_dev: jax.Array
    peak_acc: jax.Array
    peak_dtau: jax.Array
    peak_tilt: jax.Array


class _Carry(NamedTuple):
    x: hinge.HingeState
    int_r: jax.Array
    int_euler: jax.Array
    t: jax.Array
    t_seg: jax.Array
    k: jax.Array
    status: jax.Array
    t_end: jax.Array
    acc: _Acc


def _tracked(plant: Plant, x: hinge.HingeState, track_ee: bool) -> tuple[jax.Array, jax.Array]:
    """Position and velocity of the point the controller commands: EE (model-free) or CM."""
    if track_ee:
        return x.p, x.v
    return hinge.cm_position(plant, x), hinge.cm_velocity(plant, x)


def _segment_distance(p: jax.Array, a: jax.Array, b: jax.Array) -> jax.Array:
    """Distance of p from the segment [a, b] (all (3,))."""
    ab = b - a
    s = jnp.clip(jnp.dot(p - a, ab) / jnp.maximum(jnp.dot(ab, ab), 1e-30), 0.0, 1.0)
    return jnp.linalg.norm(p - (a + s * ab))


def _rollout_one(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
                 sim: Sim) -> tuple[Trajectory | None, Metrics]:
    dtype = jnp.dtype(sim.dtype)
    cast = lambda t: jax.tree.map(lambda a: jnp.asarray(a, dtype), t)  # noqa: E731
    plant, K, scenario = cast(plant), cast(K), cast(scenario)
    track_ee = controller == "model_free"
    dt = jnp.asarray(sim.dt, dtype)
    x0 = hinge.hover_state(plant, scenario.r0, scenario.euler0, dtype=dtype)
    track0, _ = _tracked(plant, x0, track_ee)
    offset = jnp.stack([0.0, 0.0, plant.l]).astype(dtype) if track_ee else jnp.zeros(3, dtype)
    targets = scenario.setpoints - offset  # (S, 3) set-points of the tracked point
    starts = jnp.concatenate([track0[None], targets[:-1]], axis=0)  # segment start points
    S = targets.shape[0]
    max_tilt = jnp.asarray(np.radians(sim.max_tilt_deg), dtype)
    deg2 = jnp.asarray((180.0 / np.pi) ** 2, dtype)
    zero, zero3 = jnp.zeros((), dtype), jnp.zeros(3, dtype)

    def command(c: _Carry) -> hinge.HingeInput:
        r, r_dot = _tracked(plant, c.x, track_ee)
        fb = Feedback(r_dot=r_dot, r_rel=r - track0, w=c.x.w, euler=hinge.euler_zyx(c.x.q),
                      int_r=c.int_r, int_euler=c.int_euler)
        cmd = control(K, controller, fb)
        return hinge.HingeInput(a=cmd.a_EE, dtau=cmd.d_tau_att)

    def one_step(c: _Carry, _: Any) -> tuple[_Carry, hinge.HingeInput]:
        u = command(c)
        r_d = targets[c.k]

        def f(s):
            x, _ir, _ie = s
            return (hinge.dynamics(plant, x, u), r_d - _tracked(plant, x, track_ee)[0], -hinge.euler_zyx(x.q))

        x1, ir1, ie1 = hinge.rk4(f, (c.x, c.int_r, c.int_euler), dt)
        x1 = hinge.normalize(x1)
        t1 = c.t + dt
        r1, _ = _tracked(plant, x1, track_ee)
        err = jnp.linalg.norm(r1 - r_d)
        tilt = hinge.tilt(x1.q)
        leaves = jax.tree.leaves((x1, ir1, ie1))
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(a)) for a in leaves]))
        diverged = (tilt > max_tilt) | (err > sim.max_error)
        failed = (~finite) | diverged
        running = c.status == Status.RUNNING

        # metrics over the window: sample at t1 with the set-point active during the step
        euler1 = hinge.euler_zyx(x1.q)
        sample = running & ~failed
        acc = c.acc
        acc = _Acc(
            sum_e2=acc.sum_e2 + jnp.where(sample, jnp.sum((r1 - r_d) ** 2), zero),
            sum_att2=acc.sum_att2 + jnp.where(sample, jnp.sum(euler1**2) * deg2, zero),
            n=acc.n + jnp.where(sample, 1, 0),
            max_dev=jnp.where(sample, jnp.maximum(acc.max_dev, _segment_distance(r1, starts[c.k], r_d)),
                              acc.max_dev),
            peak_acc=jnp.where(running, jnp.maximum(acc.peak_acc, jnp.linalg.norm(u.a)), acc.peak_acc),
            peak_dtau=jnp.where(running, jnp.maximum(acc.peak_dtau, jnp.linalg.norm(u.dtau)), acc.peak_dtau),
            peak_tilt=jnp.where(sample, jnp.maximum(acc.peak_tilt, tilt), acc.peak_tilt),
        )

        reached = err < scenario.tol
        last = c.k == S - 1
        timed_out = (t1 - c.t_seg) > scenario.timeout
        status = jnp.where(~finite, Status.NONFINITE,
                           jnp.where(diverged, Status.DIVERGED,
                                     jnp.where(reached & last, Status.COMPLETED,
                                               jnp.where(timed_out, Status.TIMEOUT, Status.RUNNING))))
        status = jnp.where(running, status, c.status).astype(jnp.int32)
        advance = running & ~failed & reached & ~last
        k1 = jnp.where(advance, c.k + 1, c.k)
        t_seg1 = jnp.where(advance, t1, c.t_seg)
        ended_now = running & (status != Status.RUNNING)
        t_end = jnp.where(ended_now, t1, c.t_end)

        keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(failed, b, a), new, old)  # noqa: E731
        x1, ir1, ie1 = keep((x1, ir1, ie1), (c.x, c.int_r, c.int_euler))
        c1 = _Carry(x=x1, int_r=ir1, int_euler=ie1, t=t1, t_seg=t_seg1, k=k1, status=status,
                    t_end=t_end, acc=acc)
        return c1, u

    def record(c: _Carry, u: hinge.HingeInput) -> Trajectory:
        offset_sp = targets[c.k]
        return Trajectory(
            t=c.t, r_cm=hinge.cm_position(plant, c.x), r_ee=c.x.p, euler=hinge.euler_zyx(c.x.q), w=c.x.w,
            a_EE=u.a, d_tau_att=u.dtau, setpoint=offset_sp, segment=c.k, status=c.status,
        )

    def chunk(c: _Carry, _: Any) -> tuple[_Carry, Trajectory | None]:
        c, us = jax.lax.scan(one_step, c, None, length=sim.record_every)
        u_last = jax.tree.map(lambda a: a[-1], us)
        return c, (record(c, u_last) if sim.record else None)

    acc0 = _Acc(zero, zero, jnp.zeros((), jnp.int32), zero, zero, zero, zero)
    c0 = _Carry(x=x0, int_r=zero3, int_euler=zero3, t=zero, t_seg=zero, k=jnp.zeros((), jnp.int32),
                status=jnp.asarray(Status.RUNNING, jnp.int32), t_end=zero, acc=acc0)
    n_chunks = sim.n_steps(scenario) // sim.record_every
    c, traj = jax.lax.scan(chunk, c0, None, length=n_chunks)

    status = jnp.where(c.status == Status.RUNNING, Status.TIMEOUT, c.status).astype(jnp.int32)
    t_end = jnp.where(c.status == Status.RUNNING, c.t, c.t_end)
    n = jnp.maximum(c.acc.n, 1).astype(dtype)
    completed = status == Status.COMPLETED
    metrics = Metrics(
        status=status,
        t_complete=jnp.where(completed, t_end, jnp.nan),
        t_end=t_end,
        segments=(c.k + completed.astype(jnp.int32)).astype(jnp.int32),
        mse_pos=c.acc.sum_e2 / (3 * n),
        mse_att=c.acc.sum_att2 / (3 * n),
        max_path_dev=c.acc.max_dev,
        peak_acc=c.acc.peak_acc,
        peak_dtau=c.acc.peak_dtau,
        peak_tilt=jnp.degrees(c.acc.peak_tilt),
    )
    return traj, metrics


def _check_controller(controller: str) -> None:
    if controller not in CONTROLLERS:
        raise ValueError(f"controller: expected one of {CONTROLLERS}, found {controller!r}")


def rollout(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
            sim: Sim = Sim()) -> tuple[Trajectory | None, Metrics]:
    """One closed-loop run of the Section IV experiment on the nonlinear hinged dynamics.

    Args:
      plant: one UAV (scalar fields).
      K: axis -> gain (p, n) for u = -K xi, e.g. `controllers.design(plant, controller).K`.
      scenario: one `Scenario` (r0 (3,), setpoints (S, 3)).
      controller: "model_free", "coupled" or "decoupling" (static).
      sim: static settings (`Sim`).

    Returns:
      (trajectory or None if `sim.record` is False, metrics). Jit- and vmap-compatible when
      `sim.t_final` is set (the step count is static; None reads it from the concrete scenario);
      for batches see `rollout_batch`.
    """
    _check_controller(controller)
    sim = _resolve(sim, scenario)
    return _rollout_jit(plant, K, scenario, controller, sim)


def _resolve(sim: Sim, scenario: Scenario) -> Sim:
    """Fix t_final from the concrete scenario before tracing (the step count is static)."""
    return dataclasses.replace(sim, t_final=scenario.horizon() if sim.t_final is None else sim.t_final)


_rollout_jit = jax.jit(_rollout_one, static_argnames=("controller", "sim"))


def rollout_batch(plant: Plant, K: dict[str, jax.Array], scenario: Scenario, controller: str,
                  sim: Sim = Sim()) -> tuple[Trajectory | None, Metrics]:
    """Rollouts over a batch: plant, gains and scenario may each carry leading batch dims.

    The batch shape is the broadcast of `plant.batch_shape`, the leading dims of every K[axis]
    (beyond its (p, n)) and `scenario.batch_shape`. Everything is broadcast to it, flattened and
    mapped with one `jax.vmap`; a diverging design is a row with its `status`, not an error.

    Returns:
      (trajectory, metrics) with the batch shape in front of every field.
    """
    _check_controller(controller)
    k_shape = np.broadcast_shapes(*(np.shape(v)[:-2] for v in K.values()))
    shape = tuple(np.broadcast_shapes(plant.batch_shape, k_shape, scenario.batch_shape))
    size = int(np.prod(shape)) if shape else 1

    def flat(a: jax.Array, trailing: int) -> jax.Array:
        a = jnp.asarray(a)
        tail = a.shape[a.ndim - trailing:] if trailing else ()
        return jnp.broadcast_to(a, (*shape, *tail)).reshape(size, *tail)

    plants = Plant(**{f: flat(getattr(plant, f), 0) for f in field_names()})
    Ks = {ax: flat(v, 2) for ax, v in K.items()}
    scenarios = Scenario(r0=flat(scenario.r0, 1), setpoints=flat(scenario.setpoints, 2),
                         timeout=flat(scenario.timeout, 0), tol=flat(scenario.tol, 0),
                         euler0=flat(scenario.euler0, 1))
    sim = _resolve(sim, scenario)
    traj, metrics = _rollout_batch_jit(plants, Ks, scenarios, controller, sim)
    unflat = lambda t: jax.tree.map(lambda a: a.reshape(*shape, *a.shape[1:]), t)  # noqa: E731
    return (unflat(traj) if traj is not None else None), unflat(metrics)


@functools.partial(jax.jit, static_argnames=("controller", "sim"))
def _rollout_batch_jit(plants: Plant, Ks: dict[str, jax.Array], scenarios: Scenario, controller: str,
                       sim: Sim) -> tuple[Trajectory | None, Metrics]:
    return jax.vmap(lambda p, k, s: _rollout_one(p, k, s, controller, sim))(plants, Ks, scenarios)


def metrics_table(metrics: Metrics) -> dict[str, np.ndarray]:
    """Metrics as flat numpy columns (batch flattened), with `status_name` added."""
    cols = {name: np.asarray(getattr(metrics, name)).reshape(-1) for name in Metrics._fields}
    cols["status_name"] = np.array([STATUS_NAMES[int(s)] for s in cols["status"]])
    return cols


__all__ = ["Metrics", "STATUS_NAMES", "Sim", "Status", "Trajectory", "metrics_table", "rollout",
           "rollout_batch"]
