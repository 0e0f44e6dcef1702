"""The "hinge" level in a sweep's `[environment]`: Monte Carlo rollouts of the disturbed episode per design.

Each design of a chunk flies the hinge level's Section IV scenario (the same `[scenario]`
parameters and horizon, `levels.scenario`) in the environment of the config's `[environment]`
table, once per Monte Carlo seed: `seeds` rollouts with the environment's `seed` set to
seed + 0, 1, ..., seeds - 1 (the same realisations for every design: common random numbers), each
one `environment.hinge_level.rollout_env_jit` (the episode of `uavland paper --environment`), with
the config's controller additions (`augment`). Swept environment fields (`config.ENV_AXES`) are
parameter columns `env_*` (`config.env_column`) and replace the matching leaves of the
environment built from the table on the host (`template`), so that every design shares one
program. Without a `limits.thrust` key the thrust range is [0, 2 m g] of each design's rollout
plant (`environment.limits`; at this level the thrust is reported, not flown).

Columns (besides the linear level's), aggregated over the seeds of a design:

  | column                               | over the seeds                                             |
  | ------------------------------------ | ---------------------------------------------------------- |
  | rollout_status                       | the worst (largest) `rollout.Status` code                  |
  | landed                               | fraction of seeds that completed the scenario              |
  | segments                             | the fewest set-points reached                              |
  | t_complete                           | mean over the seeds that completed (NaN if none)          |
  | t_complete_worst                     | the latest; NaN unless every seed completed                |
  | M, M_worst                           | mean and largest, for M in `FLOAT_METRICS`                 |
  | status_code                          | the row's `sweep.status` code of `rollout_status`          |

`FLOAT_METRICS` are the hinge level's `t_end`, `mse_pos`, `mse_att`, `max_path_dev`, `peak_acc`,
`peak_dtau`, `peak_tilt` and the disturbance and saturation metrics of `rollout_env`
(`hinge_level.EnvMetrics`): `sat_thrust`, `sat_torque_{x,y,z}` (fractions of the sampled steps
saturated), `excess_thrust`, `excess_torque_{x,y,z}` (peak demand beyond the limit), `peak_excursion`,
`peak_wind_force`. A row is `ok` only when every seed completed (`rollout_status` 0); `landed`
says how many did. With one seed each mean is that rollout's value, so the hinge level's own
columns keep their meaning. The mjx level in an environment (`levels.mjx_environment`) builds its
environments and aggregates with this module's `environments`, `per_seed` and `aggregate`.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax import episode
from uavland_jax.environment import wind as wind_mod
from uavland_jax.environment.hinge_level import AUGMENTS, Augment, ObserverGains, rollout_env_jit
from uavland_jax.environment.limits import ARDRONE_THRUST_TO_WEIGHT
from uavland_jax.environment.model import Environment
from uavland_jax.plant import Plant, field_names
from uavland_jax.rollout import Sim
from uavland_jax.sweep import status
from uavland_jax.sweep.cases import Case, rollout_plant
from uavland_jax.sweep.config import ENV_AXES, SHIP_FIELDS, EnvironmentTable, env_column
from uavland_jax.sweep.levels.scenario import horizon, scenario_of

_deg = jnp.deg2rad
# Axis path -> (the Environment leaf it sets, as attribute names from the top, and the conversion
# from the config's unit). The turbulence's W20 and height set sigma and length together
# (`environments`, through `wind.low_altitude`); their entries here name only the part.
LEAVES: dict[str, tuple[tuple[str, ...], Any]] = {
    "deck.ramp": (("ramp",), None),
    "deck.sea.Hs": (("deck", "Hs"), None),
    "deck.sea.Tp": (("deck", "Tp"), None),
    "deck.sea.gamma": (("deck", "gamma"), None),
    "deck.sea.heading_deg": (("deck", "heading"), _deg),
    **{f"deck.ship.{f}": (("deck", "ship", f), None) for f in SHIP_FIELDS},
    "deck.sine.w": (("deck", "w"), None),
    "wind.speed": (("wind", "speed"), None),
    "wind.direction_deg": (("wind", "direction"), _deg),
    "wind.turbulence.W20": (("wind",), None),
    "wind.turbulence.height": (("wind",), None),
    "wind.drag.rho": (("wind", "drag", "rho"), None),
    "sensing.latency": (("sensing", "latency"), lambda v: jnp.round(v).astype(jnp.int32)),
    "sensing.noise.position": (("sensing", "noise_position"), None),
    "sensing.noise.velocity": (("sensing", "noise_velocity"), None),
    "sensing.noise.angle_deg": (("sensing", "noise_angle"), _deg),
    "sensing.noise.rate": (("sensing", "noise_rate"), None),
}
if tuple(LEAVES) != ENV_AXES:  # the config's vocabulary and this map are one list
    raise ImportError(f"sweep environment: expected leaves of {ENV_AXES}, found {tuple(LEAVES)}")

FLOAT_METRICS = ("t_end", "mse_pos", "mse_att", "max_path_dev", "peak_acc", "peak_dtau", "peak_tilt",
                 "sat_thrust", "sat_torque_x", "sat_torque_y", "sat_torque_z", "excess_thrust", "excess_torque_x",
                 "excess_torque_y", "excess_torque_z", "peak_excursion", "peak_wind_force")
AUGMENT_BY_NAME = {a.name: a for a in (*AUGMENTS, Augment(observer=True))}

_TEMPLATES: dict[str, Environment] = {}


def template(e: EnvironmentTable, m: float, g: float, dt: float) -> Environment:
    """The environment of the table with every axis at its first value, built on the host (cached);
    a swept latency at its largest value, so that the ring buffer (a static size) holds every one."""
    key = json.dumps([e.model_dump(mode="json"), m, g, dt], sort_keys=True)
    if key not in _TEMPLATES:
        point = {}
        if "sensing.latency" in e.axes:
            point["sensing.latency"] = max(e.axes["sensing.latency"].points())
        with jax.ensure_compile_time_eval():  # built while the chunk's program is traced: constants
            _TEMPLATES[key] = e.config(point).build(dt=dt, base_dir=e.base_dir, m=m, g=g)
    return _TEMPLATES[key]


def _set(obj: Any, path: tuple[str, ...], value: Any) -> Any:
    """A copy of the dataclass pytree with the leaf at `path` replaced."""
    if len(path) == 1:
        return dataclasses.replace(obj, **{path[0]: value})
    return dataclasses.replace(obj, **{path[0]: _set(getattr(obj, path[0]), path[1:], value)})


def environments(e: EnvironmentTable, params: dict[str, jax.Array], plant: Plant, dt: float) -> Environment:
    """The chunk's environments, every leaf with the design axis (B,) in front.

    Args:
      e: the config's `[environment]`. params: parameter columns (B,) (the `env_*` axes among them).
      plant: the rollout plant (B,) (default thrust range). dt: control step [s].
    """
    shape = params["m"].shape
    env = template(e, 0.48, 9.81, dt)  # its thrust range is replaced per design below
    env = jax.tree.map(lambda a: jnp.broadcast_to(a, (*shape, *jnp.shape(a))), env)
    table = e.config()
    for path in e.axes:
        leaf, convert = LEAVES[path]
        if path.startswith("wind.turbulence."):
            continue
        value = params[env_column(path)]
        env = _set(env, leaf, value if convert is None else convert(value))
    turb = [p for p in e.axes if p.startswith("wind.turbulence.")]
    if turb:
        fixed = table.wind.turbulence
        W20 = params.get(env_column("wind.turbulence.W20"), jnp.full(shape, fixed.W20 or 0.0))
        height = params.get(env_column("wind.turbulence.height"), jnp.full(shape, fixed.height or 1.0))
        sigma, length = wind_mod.low_altitude(W20, height)
        env = _set(_set(env, ("wind", "sigma"), sigma), ("wind", "length"), length)
    if table.limits is not None and table.limits.thrust is None:  # [0, 2 m g] of each design's UAV
        env = _set(env, ("limits", "thrust_max"), ARDRONE_THRUST_TO_WEIGHT * plant.m * plant.g)
    return env


def seeds(e: EnvironmentTable) -> np.ndarray:
    """(S,) int32 Monte Carlo seeds: the table's seed + [0, seeds)."""
    return np.asarray(e.config().seed + np.arange(e.seeds), np.int32)


def columns(space: Any, case: Case, params: dict[str, jax.Array], d: Any) -> dict[str, jax.Array]:
    """The hinge level's columns in the config's environment (module docstring) for one chunk.

    Args:
      space: the sweep's `DesignSpace` (its config has `[environment]`). case: the row's `Case`.
      params: parameter columns (B,) float64. d: the chunk's `controllers.Design`.

    Returns:
      dict of (B,) arrays: the module table's columns and `status_code`.
    """
    e = space.config.environment
    sim = Sim(t_final=horizon(space), record=False)
    plant = rollout_plant(case, params)
    shape = params["m"].shape
    plant = Plant(**{f: jnp.broadcast_to(getattr(plant, f), shape) for f in field_names()})
    K = {ax: jnp.broadcast_to(k, (*shape, *k.shape[-2:])) for ax, k in d.K.items()}
    scenario = scenario_of(space, params)
    env = environments(e, params, plant, sim.dt)
    augment = AUGMENT_BY_NAME[e.augment]
    observer = ObserverGains.default()
    seed = jnp.asarray(seeds(e))
    B, S = int(np.prod(shape)), seed.shape[0]

    def one(plant: Plant, K: dict[str, jax.Array], scenario: Any, env: Environment, s: jax.Array) -> Any:
        return rollout_env_jit(plant, K, scenario, case.controller, env.replace(seed=s), sim, augment, observer)[1]

    # one vmap over the B x S rollouts (design-major): measured on the 2-core CPU, its program
    # compiles in ~20 % less time than a vmap over seeds inside a vmap over designs
    rep = lambda t: per_seed(t, shape, S)  # noqa: E731
    m = jax.vmap(one)(rep(plant), rep(K), rep(scenario), rep(env), jnp.tile(seed, B))
    return aggregate(by_seed(m, shape, S))  # `hinge_level.EnvMetrics`, (B, S) in front


def per_seed(tree: Any, shape: tuple[int, ...], S: int) -> Any:
    """Every leaf of `tree` ((*shape, ...) in front, the designs) repeated for S seeds, design-major:
    (B S, ...) with B = prod(shape), row b S + s the design b at seed s (`seeds(e)[s]`)."""
    B = int(np.prod(shape))
    return jax.tree.map(lambda a: jnp.repeat(a.reshape(B, *a.shape[len(shape):]), S, axis=0), tree)


def by_seed(tree: Any, shape: tuple[int, ...], S: int) -> Any:
    """The inverse layout of `per_seed` for results: (B S, ...) leaves to (*shape, S, ...)."""
    return jax.tree.map(lambda a: a.reshape(*shape, S, *a.shape[1:]), tree)


def aggregate(m: Any, extra: dict[str, jax.Array] | None = None) -> dict[str, jax.Array]:
    """The module table's columns from `hinge_level.EnvMetrics` with (B, S) in front (S seeds), or
    any metrics with those fields (`mjx_level.EnvMetrics`); `extra`: more per-seed float metrics
    (B, S), each aggregated like `FLOAT_METRICS` into M and M_worst."""
    base = m.base
    per_seed = {name: getattr(base, name) for name in FLOAT_METRICS if name in episode.Metrics._fields}
    for name in ("sat_thrust", "excess_thrust", "peak_excursion", "peak_wind_force"):
        per_seed[name] = getattr(m, name)
    for i, axis in enumerate("xyz"):
        per_seed[f"sat_torque_{axis}"] = m.sat_torque[..., i]
        per_seed[f"excess_torque_{axis}"] = m.excess_torque[..., i]
    completed = base.status == episode.COMPLETED
    worst = jnp.max(base.status, axis=-1).astype(jnp.int32)
    cols: dict[str, jax.Array] = {
        "rollout_status": worst,
        "landed": jnp.mean(completed.astype(jnp.float64), axis=-1),
        "segments": jnp.min(base.segments, axis=-1),
        "t_complete": jnp.nanmean(base.t_complete, axis=-1),
        "t_complete_worst": jnp.max(base.t_complete, axis=-1),
    }
    per_seed.update(extra or {})
    for name in (*FLOAT_METRICS, *(extra or {})):
        cols[name] = jnp.mean(per_seed[name], axis=-1)
        cols[f"{name}_worst"] = jnp.max(per_seed[name], axis=-1)
    cols["status_code"] = status.from_rollout(worst)
    return cols


__all__ = ["FLOAT_METRICS", "LEAVES", "aggregate", "by_seed", "columns", "environments", "per_seed", "seeds",
           "template"]

