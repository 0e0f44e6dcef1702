"""The landing criterion as data: limits a user sets, and the verdict of one rollout.

A rollout succeeds when it completes the scenario within its timeouts (`episode.Status.COMPLETED`)
and, over the metrics window (start to completion, `episode.Metrics`), stays inside every limit:

| limit            | metric (per rollout)                                                         | unit |
| ---------------- | ---------------------------------------------------------------------------- | ---- |
| max_tilt_deg     | `peak_tilt`: largest tilt of the UAV's body z from vertical                   | deg  |
| max_path_dev     | `max_path_dev`: largest distance of the tracked point from the active segment | m    |
| max_torque_frac  | `torque_frac`: peak over steps and body axes of |tau_att demand| / limit      | -    |
| max_sat_time     | `sat_time`: time the attitude torque demand spent beyond its limit (worst axis) | s  |
| max_rel_speed    | `rel_speed`: |v_CM - v_deck| when the last set-point is reached               | m/s  |

A limit of +inf is not checked (the default of every field). The torque demand is the
attitude torque (7) + d_tau_att before saturation; its limit is `Environment.limits.torque_max`,
or the assumed AR.Drone values (`environment.limits.ARDRONE_TORQUE_MAX`) where the environment has
no limits. `rel_speed` is the UAV's speed relative to the deck point that carries the pivot, at the
step the episode completes (the touchdown of the landing sequence).

A failed rollout carries the reason it failed first (`Reason`): the earliest in time of the
episode's own end (timeout, divergence, non-finite state, at `t_end`) and the first step at which
each user limit was broken (inside the window; `rel_speed` at completion). Ties go to the user
limits in the table's order, then the episode's status. Everything here runs on the device.
"""

from __future__ import annotations

import dataclasses
import enum
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax import episode


class Reason(enum.IntEnum):
    """Why a rollout failed first (0: it succeeded)."""

    OK = 0
    TIMEOUT = 1
    DIVERGED = 2
    NONFINITE = 3
    TILT = 4
    PATH_DEVIATION = 5
    TORQUE = 6
    SATURATION_TIME = 7
    REL_SPEED = 8


REASON_NAMES = {int(r): r.name.lower() for r in Reason}
N_REASONS = len(Reason)
LIMIT_FIELDS = ("max_tilt_deg", "max_path_dev", "max_torque_frac", "max_sat_time", "max_rel_speed")
# the reason code of each user limit, in LIMIT_FIELDS order
LIMIT_REASONS = (Reason.TILT, Reason.PATH_DEVIATION, Reason.TORQUE, Reason.SATURATION_TIME, Reason.REL_SPEED)
# the per-rollout metric each limit bounds, in LIMIT_FIELDS order
LIMIT_METRICS = ("peak_tilt", "max_path_dev", "torque_frac", "sat_time", "rel_speed")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Criterion:
    """User limits of a successful landing (module table); +inf switches a limit off.

    Attributes:
      | field           | shape | unit | meaning                                             |
      | --------------- | ----- | ---- | --------------------------------------------------- |
      | max_tilt_deg    | (...) | deg  | peak tilt of the UAV                                |
      | max_path_dev    | (...) | m    | largest path deviation of the tracked point         |
      | max_torque_frac | (...) | -    | peak attitude-torque demand over its limit          |
      | max_sat_time    | (...) | s    | time with the attitude torque demand saturated      |
      | max_rel_speed   | (...) | m/s  | UAV speed relative to the deck at completion        |
    """

    max_tilt_deg: jax.Array = dataclasses.field(default_factory=lambda: jnp.asarray(np.inf))
    max_path_dev: jax.Array = dataclasses.field(default_factory=lambda: jnp.asarray(np.inf))
    max_torque_frac: jax.Array = dataclasses.field(default_factory=lambda: jnp.asarray(np.inf))
    max_sat_time: jax.Array = dataclasses.field(default_factory=lambda: jnp.asarray(np.inf))
    max_rel_speed: jax.Array = dataclasses.field(default_factory=lambda: jnp.asarray(np.inf))

    @classmethod
    def create(cls, **limits: Any) -> Criterion:
        """Build and validate at the boundary: every given limit > 0 (inf allowed), float64."""
        unknown = set(limits) - set(LIMIT_FIELDS)
        if unknown:
            raise ValueError(f"Criterion: expected fields among {list(LIMIT_FIELDS)}, found {sorted(unknown)}")
        out = {}
        for k in LIMIT_FIELDS:
            v = np.asarray(limits.get(k, np.inf), np.float64)
            if np.any(np.isnan(v)) or np.any(v <= 0):
                raise ValueError(f"Criterion.{k}: expected a limit > 0 (inf: not checked), found {v}")
            out[k] = jnp.asarray(v)
        return cls(**out)

    def replace(self, **changes: Any) -> Criterion:
        return dataclasses.replace(self, **changes)

    def stacked(self) -> jax.Array:
        """The limits as a (..., 5) array in `LIMIT_FIELDS` order."""
        return jnp.stack([jnp.asarray(getattr(self, k)) for k in LIMIT_FIELDS], axis=-1)


class Verdict(NamedTuple):
    """One rollout judged by a `Criterion` (scalars; batch dims in front).

    Attributes:
      success: bool. reason: int32 `Reason` (0 when success). t_fail: [s] when the first reason
        occurred (NaN on success).
      status: int32 `episode.Status`. t_complete, t_end: [s] (`episode.Metrics`).
      peak_tilt [deg], max_path_dev [m], torque_frac [-], sat_time [s], rel_speed [m/s] (NaN
        unless completed): the criterion's metrics (module table).
      mse_pos [m^2], mse_att [deg^2], peak_acc [m/s^2]: Section IV metrics.
      peak_excursion [m], peak_wind_force [N]: the environment's (0 where the part is off).
    """

    success: jax.Array
    reason: jax.Array
    t_fail: jax.Array
    status: jax.Array
    t_complete: jax.Array
    t_end: jax.Array
    peak_tilt: jax.Array
    max_path_dev: jax.Array
    torque_frac: jax.Array
    sat_time: jax.Array
    rel_speed: jax.Array
    mse_pos: jax.Array
    mse_att: jax.Array
    peak_acc: jax.Array
    peak_excursion: jax.Array
    peak_wind_force: jax.Array


# the metric fields of a Verdict that the summaries aggregate (mean, quantiles)
METRICS = ("t_complete", "peak_tilt", "max_path_dev", "torque_frac", "sat_time", "rel_speed", "mse_pos", "mse_att",
           "peak_acc", "peak_excursion", "peak_wind_force")


def judge(status: jax.Array, t_end: jax.Array, metrics: jax.Array, t_breach: jax.Array,
          criterion: Criterion) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(success, reason, t_fail) of one rollout (module docstring).

    Args:
      status: () int32 `episode.Status`. t_end: () [s] the end of the metrics window.
      metrics: (5,) the criterion's metrics in `LIMIT_METRICS` order (rel_speed NaN unless completed).
      t_breach: (5,) [s] first time in the window each limit was broken (+inf: never).
      criterion: the limits (scalar leaves).
    """
    completed = status == episode.COMPLETED
    limit = criterion.stacked().astype(metrics.dtype)
    violated = metrics > limit  # NaN compares False: an uncompleted run has no rel_speed verdict
    # a limit broken per the window metric but without a breach time (rounding) counts at t_end
    t_viol = jnp.where(violated, jnp.where(jnp.isfinite(t_breach), t_breach, t_end), jnp.inf)
    t_status = jnp.where(completed, jnp.inf, t_end)
    times = jnp.concatenate([t_viol, t_status[None]])
    codes = jnp.asarray([int(r) for r in LIMIT_REASONS] + [0], jnp.int32).at[-1].set(status.astype(jnp.int32))
    first = jnp.argmin(times)  # ties: the first in order, the user limits before the status
    success = completed & ~jnp.any(violated)
    reason = jnp.where(success, int(Reason.OK), codes[first]).astype(jnp.int32)
    t_fail = jnp.where(success, jnp.nan, times[first])
    return success, reason, t_fail


__all__ = ["LIMIT_FIELDS", "LIMIT_METRICS", "LIMIT_REASONS", "METRICS", "N_REASONS", "REASON_NAMES", "Criterion",
           "Reason", "Verdict", "judge"]
