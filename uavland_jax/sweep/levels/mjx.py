"""The "mjx" level: the full arm + hinge + UAV closed loop (MJX) for every design of a chunk.

Each design of the chunk flies the hinge level's Section IV scenario (the same `[scenario]`
parameters, set-points and horizon, `levels.scenario`) on the full system of
`arm.rollout.simulate`: the UAV of the design's plant on the ball joint of the torque-controlled
arm, the design's gains as the outer loop (`control.from_design`), `ArmGains.paper()` inside,
1 kHz control on the 1 ms MuJoCo step, float64. The columns have the hinge level's names, so
reports treat the two levels alike (the `level` column tells them apart):

  | column                             | unit   | meaning                                          |
  | ---------------------------------- | ------ | ------------------------------------------------ |
  | rollout_status                     | -      | `rollout.Status`: 0 completed, 1 timeout, 2 diverged, 3 nonfinite |
  | t_complete                         | s      | last set-point reached (NaN unless completed)    |
  | t_end                              | s      | end of the metrics window                        |
  | segments                           | -      | set-points reached                               |
  | mse_pos, mse_att                   | m^2, deg^2 | as the hinge level (`uavland_jax.rollout`)   |
  | max_path_dev                       | m      | as the hinge level                               |
  | peak_acc, peak_dtau, peak_tilt     | m/s^2, N m, deg | as the hinge level                      |
  | tau_peak, tau_peak_1 .. tau_peak_7 | N m    | max joint torque over joints, and per joint      |

A config with `[environment]` flies the disturbed episode per design and Monte Carlo seed
instead, with the hinge environment level's aggregated columns and these (`levels.mjx_environment`).

Designs whose gains are not finite (a failed placement gives NaN gains) are flown with zero
outer gains, so that nothing non-finite enters the simulation, and come back as
`rollout_status` = nonfinite with NaN metrics; their row's `status` stays the placement's reason.

Batching: one configuration after another (`lax.map`) on the CPU, where vmapped MJX was measured
~1000x slower, `vmap` on a GPU (`arm.rollout`). The MJX model is closed over by the jitted program,
never passed as an argument (that costs ~0.85 s per call on the CPU).

`columns` is traceable (no host values), so it can sit inside any jitted program. The sweep
nevertheless calls it from the host between the chunk's programs (`levels.Level.fused` is False
for this level): its MJX program, whose arguments do not depend on the controller, then
compiles once for all cases of a sweep instead of once inside each case's evaluation program.
Measured on the 2-core CPU, two controllers: fused, 10.8 s + 12.1 s of MJX compilation; from the
host, 8.6 s once; the results are identical.

Cost on the CPU (`uavland sweep sweeps/mjx_check.toml --dry-run`): 4.2 s for 9 rollouts of 4 s
(4000 ticks each), ~8.6e3 ticks/s, ~120x the hinge level on the same config.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp

from uavland_jax.arm import model as arm_model
from uavland_jax.arm.control import ArmGains, OuterGains, from_design
from uavland_jax.arm.rollout import Metrics, _compiled, batch_mode
from uavland_jax.plant import Plant, field_names
from uavland_jax.rollout import Status
from uavland_jax.sweep import status as sweep_status
from uavland_jax.sweep.cases import rollout_plant
from uavland_jax.sweep.levels.scenario import horizon, scenario_of

DT_SIM = 1e-3  # s, simulation step and control period (the hinge level's 1 kHz)
DTYPE = "float64"


class _Program:
    """`arm.rollout`'s jitted batch closed loop with per-design scenarios, metrics only. The
    compiled program is that of `arm.rollout` (kept by it, per simulation settings and shapes, as
    `uavland paper --level mjx` uses it too), so the sweep holds no cache of its own: every case,
    chunk and sweep of a process with the same horizon and chunk shape shares one compilation."""

    def __init__(self, n_ticks: int, dt_sim: float, dtype: str, batch: str):
        self.many = _compiled(dt_sim, dtype, n_ticks, 1, False, batch, per_design=True)

    def __call__(self, *args: Any) -> Metrics:
        return self.many(*args)[0]  # without a record (None)

    def lower(self, *args: Any) -> jax.stages.Lowered:
        return self.many.lower(*args)


def program(n_ticks: int, dt_sim: float = DT_SIM, dtype: str = DTYPE, batch: str = "auto"):
    """The jitted batch rollout f(plant, outer, arm, mv, tol, timeout) -> `arm.rollout.Metrics` (B,).

    Args:
      n_ticks: control ticks (static). dt_sim: simulation step [s]. dtype: "float64" or "float32".
      batch: "vmap" (GPU), "map" (CPU) or "auto" (by the default backend).

    The function's arguments: plant fields (B,), OuterGains K (B, 6, 18) and use_cm (B,), one
    `ArmGains`, moves mv (B, S, 3) [m], tol (B,) [m], timeout (B,) [s]. One compilation per
    (n_ticks, dt_sim, dtype, batch, B), shared by every controller.
    """
    return _Program(int(n_ticks), float(dt_sim), dtype, batch_mode(batch))


def n_ticks(space: Any) -> int:
    """Control ticks of the sweep's horizon (`levels.scenario.horizon`: S x the largest timeout)."""
    return int(math.ceil(round(horizon(space) / DT_SIM, 9)))


def sweep_inputs(space: Any, case: Any, params: dict[str, jax.Array], design: Any) -> tuple[tuple, jax.Array]:
    """The arguments of `program(n_ticks(space))` for one chunk, and which designs can fly.

    Args:
      space: the sweep's `DesignSpace`. case: its `Case` (controller, model).
      params: parameter columns (B,). design: the chunk's `controllers.Design` (gains (B, p, n)).

    Returns:
      (args of the program, flyable (B,) bool: the design's gains are finite).
    """
    shape = params["m"].shape
    dtype = jnp.dtype(DTYPE)
    plant = rollout_plant(case, params)  # the evaluation plant in a robustness sweep
    plant = Plant(**{f: jnp.broadcast_to(getattr(plant, f), shape).astype(dtype) for f in field_names()})
    outer = from_design(case.controller, design)
    K = jnp.broadcast_to(outer.K, (*shape, 6, 18))
    flyable = jnp.all(jnp.isfinite(K), axis=(-2, -1))
    outer = OuterGains(K=jnp.where(flyable[..., None, None], K, 0.0).astype(dtype),
                       use_cm=jnp.broadcast_to(outer.use_cm, shape).astype(dtype))
    scenario = scenario_of(space, params)
    # moves relative to the start, as `arm.scenario.moves` (setpoints - r0)
    mv = (scenario.setpoints - scenario.r0[..., None, :]).astype(dtype)
    args = (plant, outer, ArmGains.paper(), mv, scenario.tol.astype(dtype), scenario.timeout.astype(dtype),
            scenario.euler0.astype(dtype))
    return args, flyable


def grounded(tree: Any, flyable: jax.Array) -> Any:
    """`tree` (every leaf with the designs' axis first, (B, ...)) with the designs that could not fly
    (flyable (B,) False) blanked: NaN floats, zero integers. Shared with `levels.mjx_environment`."""

    def leaf(v: jax.Array) -> jax.Array:
        empty = jnp.nan if jnp.issubdtype(v.dtype, jnp.floating) else 0
        return jnp.where(flyable.reshape(flyable.shape + (1,) * (v.ndim - 1)), v, empty).astype(v.dtype)

    return jax.tree.map(leaf, tree)


def metric_columns(metrics: Metrics, flyable: jax.Array) -> dict[str, jax.Array]:
    """Result columns (module table) and `status_code` from batched `Metrics`; rows that could
    not fly are nonfinite with NaN metrics."""
    m = grounded(metrics, flyable)
    cols: dict[str, jax.Array] = {name: getattr(m, name) for name in Metrics._fields
                                  if name not in ("status", "tau_peak_j")}
    for j in range(arm_model.N_ARM):
        cols[f"tau_peak_{j + 1}"] = m.tau_peak_j[..., j]
    status = jnp.where(flyable, metrics.status, int(Status.NONFINITE)).astype(jnp.int32)
    cols["rollout_status"] = status
    cols["status_code"] = sweep_status.from_rollout(status)
    return cols


def columns(space: Any, case: Any, params: dict[str, jax.Array], design: Any) -> dict[str, jax.Array]:
    """The "mjx" level's columns of one chunk: a full-system MJX rollout per design.

    The level's function (`levels.Level`, signature `fn(space, case, params, design)`):
    traceable, called by the sweep from the host (module docstring).

    Args:
      space: the sweep's `DesignSpace` (static: horizon from the largest `[scenario] timeout`).
      case: the row's `Case` (controller; the design model only shaped the gains).
      params: parameter columns, each (B,) float64 (plant fields, scenario parameters).
      design: the chunk's `controllers.Design`.

    Returns:
      dict of (B,) arrays: the module table's columns and `status_code` (0 or a `sweep.status`
      code `rollout_*`).
    """
    if space.config.environment is not None:  # Monte Carlo in the environment (`levels.mjx_environment`)
        from uavland_jax.sweep.levels import mjx_environment

        return mjx_environment.columns(space, case, params, design)
    args, flyable = sweep_inputs(space, case, params, design)
    return metric_columns(program(n_ticks(space))(*args), flyable)


def lower(space: Any, case: Any, params: Any, design: Any) -> jax.stages.Lowered:
    """The chunk's MJX program lowered for abstract `params` and `design` (the dry run's memory)."""
    if space.config.environment is not None:
        from uavland_jax.sweep.levels import mjx_environment

        return mjx_environment.lower(space, case, params, design)
    args, _ = jax.eval_shape(lambda p, d: sweep_inputs(space, case, p, d), params, design)
    return program(n_ticks(space)).lower(*args)


__all__ = ["DT_SIM", "DTYPE", "columns", "grounded", "lower", "metric_columns", "n_ticks", "program",
           "sweep_inputs"]
