"""The "mjx" level in a sweep's `[environment]`: Monte Carlo rollouts of the full system per design.

Each design of a chunk flies the mjx level's Section IV scenario (`levels.mjx`: the same
`[scenario]` moves, radius, timeouts and horizon, the design's gains as the outer loop,
`ArmGains.paper()` inside, 1 kHz control on the 1 ms MuJoCo step, float64) on the arm + hinge +
UAV system in the environment of the config's `[environment]` table, once per Monte Carlo seed:
the episode of `uavland paper --environment FILE --level mjx` (`environment.mjx_level`, the arm on
the prescribed-motion deck, wind on the UAV, actuator limits, sensing), with the controller
additions of `augment` as `mjx_level.Compensation.of(augment)` (base-motion compensation: the
moving base's bias terms and the deck's motion in the commanded EE acceleration; the observer's
torque feed-forward with `ObserverGains.default()`). The environments are the hinge level's
(`levels.environment.environments`: `env_*` axes, seeds seed + 0, 1, ..., seeds - 1, the same
realisations for every design and controller: common random numbers; without a `limits.thrust`
key each design's thrust range [0, 2 m g]); the same seed gives the same deck motion, turbulence
and noise at both levels (`mjx_level.signals`).

Columns (besides the linear level's): the hinge environment level's, with the same names and
aggregates over the seeds (`levels.environment`: `rollout_status`, `landed`, `segments`,
`t_complete`, `t_complete_worst`, M and M_worst for M in its `FLOAT_METRICS`, `status_code`), so
that reports treat the two levels alike, and the MJX level's own, M (mean) and M_worst (largest)
over the seeds for M in `MJX_METRICS`:

  | column                             | unit | per rollout                                          |
  | ---------------------------------- | ---- | ---------------------------------------------------- |
  | tau_peak, tau_peak_1 .. tau_peak_7 | N m  | largest applied joint torque, over joints and per joint |
  | sat_joint                          | -    | the largest fraction of ticks a joint torque saturated |
  | excess_joint                       | N m  | peak joint-torque demand beyond its limit, over joints |
  | joint_excess, joint_excess_1 .. 7  | rad  | largest excursion beyond a joint's position range      |
  | base_follow                        | m    | how far the base strayed from the deck within a tick   |

and `joint_status`, the worst `mjx_level.JOINT_STATUS` over the seeds (1 "left the range" if any
seed's arm left a joint's range, else 2 "outside from the start" where a joint started outside,
else 0), and `joint_left`, the fraction of seeds in which a joint left its range. The joint
position limits are monitored, not enforced (`mjx_level`): `ok` is, as at the hinge level, every
seed completed; filter on `joint_status` for designs that keep the arm in range. The thrust is
flown at its limit (at the hinge level it is only reported). Designs whose gains are not finite
fly zero outer gains and come back `rollout_status` nonfinite with NaN metrics (`levels.mjx`).

The MJX episode starts upright: a `[scenario]` initial attitude is refused (`sweep.config`).

Batching: the B designs x S seeds of a chunk are one batch of B S configurations (design-major,
`levels.environment.per_seed`), flown by the jitted program of `rollout_env_mjx`
(`mjx_level._compiled`: the MJX model closed over, never an argument) one after another
(`lax.map`) on the CPU and vmapped on a GPU (`arm.rollout.batch_mode`). Its arguments do not
depend on the controller, so one compilation per (horizon, chunk size x seeds, deck or not,
observer or not) serves every case of a sweep; like `levels.mjx` it is called from the host
between the chunk's programs (`levels.Level.fused` False).

Cost on the CPU (`benchmarks/bench_sweep_environment.py --designs 2 --timeout 0.25`, a 2-core
x86 CPU shared with other jobs): ~9.4e2 control ticks per second per configuration once compiled,
a quarter of the fixed-base mjx level's ~3.7e3 in the same run; the program compiles in ~2.5 min
(docs/sweeps.md, section "[environment]").
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax.arm.model import N_ARM
from uavland_jax.arm.rollout import _cast, batch_mode
from uavland_jax.environment import mjx_level
from uavland_jax.environment.hinge_level import ObserverGains
from uavland_jax.rollout import Status
from uavland_jax.sweep.levels import environment as env_level
from uavland_jax.sweep.levels import mjx

JOINTS = tuple(range(1, N_ARM + 1))
MJX_METRICS = ("tau_peak", *(f"tau_peak_{j}" for j in JOINTS), "sat_joint", "excess_joint", "joint_excess",
               *(f"joint_excess_{j}" for j in JOINTS), "base_follow")
"""Per-seed float metrics of the MJX level, aggregated as M (mean) and M_worst (largest) over the seeds."""


def program(space: Any, batch: str = "auto") -> Any:
    """The jitted batch f(plant, outer, comp, env, arm, observer, mv, tol, timeout) ->
    (`mjx_level.EnvMetrics`, None) of the sweep's environment, every argument but arm and observer
    with the batch axis B S in front (`mjx_level._compiled`, shared with every case and chunk)."""
    e = space.config.environment
    table = e.config()
    observer = env_level.AUGMENT_BY_NAME[e.augment].observer
    return mjx_level._compiled(mjx.DT_SIM, mjx.DTYPE, mjx.n_ticks(space), False, batch_mode(batch),
                               table.deck is not None, bool(observer))


def sweep_inputs(space: Any, case: Any, params: dict[str, jax.Array], design: Any) -> tuple[tuple, jax.Array]:
    """The arguments of `program(space)` for one chunk (B designs x S seeds), and which designs fly.

    Args:
      space: the sweep's `DesignSpace` (its config has `[environment]`). case: the row's `Case`.
      params: parameter columns (B,) float64. design: the chunk's `controllers.Design`.

    Returns:
      (args of the program, flyable (B,) bool: the design's gains are finite, `levels.mjx`).
    """
    e = space.config.environment
    (plant, outer, arm, mv, tol, timeout, _), flyable = mjx.sweep_inputs(space, case, params, design)
    shape = params["m"].shape
    seed = jnp.asarray(env_level.seeds(e))
    S, B = seed.shape[0], int(np.prod(shape))
    env = env_level.environments(e, params, plant, mjx.DT_SIM)
    rep = lambda t: env_level.per_seed(t, shape, S)  # noqa: E731
    env = rep(env).replace(seed=jnp.tile(seed, B))
    comp = mjx_level.Compensation.of(env_level.AUGMENT_BY_NAME[e.augment])
    comp = jax.tree.map(lambda a: jnp.broadcast_to(a, (B * S,)), comp)
    dtype = jnp.dtype(mjx.DTYPE)
    args = (rep(plant), rep(outer), comp, env, arm, ObserverGains.default(), rep(mv), rep(tol), rep(timeout))
    return _cast(args, dtype), flyable


def grounded(m: mjx_level.EnvMetrics, flyable: jax.Array) -> mjx_level.EnvMetrics:
    """Per-seed metrics (B, S) with the designs that could not fly (flyable (B,) False) nonfinite:
    NaN floats, zero counts (`levels.mjx.grounded`), `rollout_status` nonfinite."""
    status = jnp.where(flyable[:, None], m.base.status, int(Status.NONFINITE)).astype(m.base.status.dtype)
    m = mjx.grounded(m, flyable)
    return m._replace(base=m.base._replace(status=status))


def aggregate(m: mjx_level.EnvMetrics) -> dict[str, jax.Array]:
    """The module table's columns from `mjx_level.EnvMetrics` with (B, S) in front (S seeds)."""
    extra = {"tau_peak": m.base.tau_peak, "sat_joint": jnp.max(m.sat_joint, axis=-1),
             "excess_joint": jnp.max(m.excess_joint, axis=-1), "joint_excess": jnp.max(m.joint_excess, axis=-1),
             "base_follow": m.base_follow}
    for j in JOINTS:
        extra[f"tau_peak_{j}"] = m.base.tau_peak_j[..., j - 1]
        extra[f"joint_excess_{j}"] = m.joint_excess[..., j - 1]
    cols = env_level.aggregate(m, {k: extra[k] for k in MJX_METRICS})
    left = m.joint_status == 1
    outside = jnp.any(m.joint_status == 2, axis=-1)
    cols["joint_status"] = jnp.where(jnp.any(left, axis=-1), 1, jnp.where(outside, 2, 0)).astype(jnp.int32)
    cols["joint_left"] = jnp.mean(left.astype(jnp.float64), axis=-1)
    return cols


def columns(space: Any, case: Any, params: dict[str, jax.Array], design: Any) -> dict[str, jax.Array]:
    """The "mjx" level's columns in the config's environment (module docstring) for one chunk.

    The level's function (`levels.Level`, signature `fn(space, case, params, design)`), called
    by `levels.mjx.columns` when the config has `[environment]`; from the host, like it.

    Args:
      space: the sweep's `DesignSpace`. case: the row's `Case`.
      params: parameter columns (B,) float64. design: the chunk's `controllers.Design`.

    Returns:
      dict of (B,) arrays: the module table's columns and `status_code`.
    """
    args, flyable = sweep_inputs(space, case, params, design)
    sharding = getattr(params["m"], "sharding", None)
    if sharding is not None and len(sharding.device_set) == 1:
        # one placement for every argument (some come from the chunk's programs, some are built
        # here): the program's compilation key, which includes each argument's placement, is then
        # one per sweep, and `rollout_env_mjx`'s arguments put there share it (the tests do)
        args = jax.device_put(args, sharding)
    metrics, _ = program(space)(*args)
    S = int(env_level.seeds(space.config.environment).shape[0])
    return aggregate(grounded(env_level.by_seed(metrics, params["m"].shape, S), flyable))


def lower(space: Any, case: Any, params: Any, design: Any) -> jax.stages.Lowered:
    """The chunk's MJX program lowered for abstract `params` and `design` (the dry run's memory)."""
    args, _ = jax.eval_shape(lambda p, d: sweep_inputs(space, case, p, d), params, design)
    return program(space).lower(*args)


__all__ = ["JOINTS", "MJX_METRICS", "aggregate", "columns", "grounded", "lower", "program", "sweep_inputs"]
