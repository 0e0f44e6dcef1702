"""A chunk's evaluation: parameters of a chunk of designs -> columns of results, one jittable call.

Every level returns a dict of (B,) arrays (B designs), all computed on the device:

* "linear" (always part of a row): the controller design (`uavland_jax.controllers.design`) with
  its gains `K_{axis}_{row}{col}` and per-axis diagnostics `pole_error_{axis}`, `ctrb_{axis}`,
  `alpha_{axis}`, `ok_{axis}`, `reason_{axis}`, the achieved closed-loop characteristic polynomial
  `coeffs_achieved_{axis}_{k}` (k = 0 .. n, descending powers, k = 0 the leading 1); the attitude
  modes `w0_{x,y,z}`, `zeta_{x,y,z}` and criterion (12) `criterion_{x,y,z}`; the requested poles
  `lam_{axis}_{k}_re/_im`; and, for robustness sweeps, the fixed gains on the evaluation
  plant/model: `alpha_eval_{axis}`, `stable_eval_{axis}` and `stable_eval` from the closed-loop
  characteristic polynomial of A(eval) - B(eval) K(design) and Routh-Hurwitz (no eigenvalue
  routine on the batch axis).
* "hinge", "mjx": the linear columns plus a level's own (`uavland_jax.sweep.levels`: the
  Section IV rollout on the hinged dynamics, or on the arm + hinge + UAV system in MJX).
A level whose module cannot be imported here is a config error, raised before any work.

Row verdict: `ok` = design ok, parameters physical, and (robustness) stable on the eval plant;
`status` (int8 code, `sweep.status`) is the first failing check.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

from uavland_jax.controllers import design
from uavland_jax.models import coupled_model, decoupling_model, model_free_model
from uavland_jax.plant import Plant
from uavland_jax.stability import attitude_criterion, closed_loop_charpoly, eigfreq_damping, hurwitz
from uavland_jax.sweep import levels, status
from uavland_jax.sweep.cases import Case, cases, plant_of, rollout_plant
from uavland_jax.sweep.levels import LEVELS, Level
from uavland_jax.sweep.levels.scenario import horizon, scenario_of
from uavland_jax.sweep.sampling import DesignSpace, valid_mask

# the status codes by name, importable from here as before (`sweep.status.NAMES`)
STATUS = status.NAMES
INVALID_PARAMS = status.INVALID_PARAMS
UNSTABLE_EVAL = status.UNSTABLE_EVAL
available_levels = levels.available


def resolve_level(name: str) -> Callable[..., dict[str, jax.Array]] | None:
    """The columns function of a level (None for "linear"); ConfigError if it cannot be imported."""
    module = levels.module(name)
    return None if module is None else module.columns


def _model_fn(controller: str) -> Callable[[Plant, str, str], tuple[jax.Array, jax.Array]]:
    if controller == "model_free":
        def fn(plant: Plant, axis: str, model: str) -> tuple[jax.Array, jax.Array]:
            A, B = model_free_model()
            shape = plant.batch_shape
            return jnp.broadcast_to(A, (*shape, *A.shape)), jnp.broadcast_to(B, (*shape, *B.shape))
        return fn
    return {"coupled": coupled_model, "decoupling": decoupling_model}[controller]


def design_chunk(space: DesignSpace, case: Case, params: dict[str, jax.Array]) -> Any:
    """The controller design (`uavland_jax.controllers.design`) of a chunk, with its poles."""
    return design(plant_of(params), case.controller, space.poles(case.controller, params), model=case.model,
                  backend=space.config.run.backend)


def linear_columns(space: DesignSpace, case: Case, params: dict[str, jax.Array],
                   d: Any = None) -> tuple[dict, Any]:
    """Linear-level columns of one chunk (see the module docstring) and the `Design` pytree.

    `d`: the chunk's design if already computed (`design_chunk`), else it is computed here.
    """
    plant = plant_of(params)
    poles = space.poles(case.controller, params)
    d = design_chunk(space, case, params) if d is None else d
    cols: dict[str, jax.Array] = {}
    for axis, lam in poles.items():
        for k in range(lam.shape[-1]):
            cols[f"lam_{axis}_{k + 1}_re"] = lam[..., k].real
            cols[f"lam_{axis}_{k + 1}_im"] = lam[..., k].imag
    cols.update(d.columns())  # gains and diagnostics (`controllers.Design.columns`)
    modes = eigfreq_damping(plant, case.model)
    crit = attitude_criterion(plant)
    for axis in ("x", "y", "z"):
        cols[f"w0_{axis}"] = getattr(modes, axis).w0
        cols[f"zeta_{axis}"] = getattr(modes, axis).zeta
        cols[f"criterion_{axis}"] = getattr(crit, axis)
    valid = valid_mask(params)
    ok = d.ok & valid
    code = jnp.where(valid, status.from_reason(d.reason), jnp.int8(status.INVALID_PARAMS))
    if case.evaluated:
        plant_eval = plant_of(params, "_eval")
        model_eval = case.eval_model or case.model
        model_fn = _model_fn(case.controller)
        stable_all = jnp.ones(ok.shape, dtype=bool)
        for axis, pl in d.placements.items():
            A, B = model_fn(plant_eval, axis, model_eval)
            h = hurwitz(closed_loop_charpoly(A, B, pl.K))  # the more accurate of two forms: see its docstring
            cols[f"alpha_eval_{axis}"] = h.alpha
            cols[f"stable_eval_{axis}"] = h.stable
            stable_all = stable_all & h.stable
        cols["stable_eval"] = stable_all
        cols["alpha_eval"] = jnp.min(jnp.stack([cols[f"alpha_eval_{a}"] for a in d.placements]), axis=0)
        code = jnp.where((code == 0) & ~stable_all, jnp.int8(status.UNSTABLE_EVAL), code)
        ok = ok & stable_all
    cols["ok"] = ok
    cols["status"] = code.astype(jnp.int8)
    return cols, d


def evaluate_chunk(space: DesignSpace, case: Case, params: dict[str, jax.Array],
                   d: Any = None) -> dict[str, jax.Array]:
    """All result columns of one chunk at the case's level: a pure, jittable function.

    Args:
      space: the sweep's design space (static: poles, expressions).
      case: controller, model and level (static).
      params: parameter columns, each (B,) float64, from `space.params`.
      d: the chunk's `Design` if already computed (`design_chunk`).

    Returns:
      dict of (B,) arrays, the linear columns plus the level's rollout columns.
    """
    cols, d = linear_columns(space, case, params, d)
    rollout = resolve_level(case.level)
    if rollout is not None:
        cols = merge_level(case.level, cols, rollout(space, case, params, d))
    return cols


def merge_level(level: str, cols: dict[str, jax.Array], extra: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """The linear columns `cols` with a level's columns `extra` added and its `status_code` folded
    into `ok` and `status` (a rollout failure counts where the linear design itself was fine)."""
    extra = dict(extra)
    code = extra.pop("status_code", None)
    clash = set(extra) & set(cols)
    if clash:
        raise ValueError(f"level {level!r} returned columns of the linear level: {sorted(clash)}")
    cols = {**cols, **extra}
    if code is not None:
        failed = (cols["status"] == 0) & (code != 0)
        cols["status"] = jnp.where(failed, code, cols["status"]).astype(jnp.int8)
        cols["ok"] = cols["ok"] & (code == 0)
    return cols


def chunk_function(space: DesignSpace, case: Case, padded: int,
                   sharding: jax.sharding.Sharding | None = None,
                   select: Callable[[dict[str, jax.Array]], dict[str, jax.Array]] | None = None,
                   ) -> Callable[[jax.Array, jax.Array], dict]:
    """Jitted f(start, table) -> parameter and result columns of designs start .. start + padded - 1.

    `sharding` (a `NamedSharding` over the design axis) splits the chunk over devices. A level
    with `Level.fused` False is called between the jitted programs (see `Level`).
    `select` (traced): the result columns to return, e.g. the stored ones and those a summary
    reads (`runner.selection`); columns it drops are not computed (XLA removes the code that only
    they need) and never leave the device. Default: every column.
    Indices past the last design are clipped to it (padding of the last chunk, so that every
    chunk has one shape and one compilation); the caller drops those rows.
    """
    last = space.size - 1
    names: list[str] = []  # result column order as built (jit would sort a returned dict's keys)
    ev_names: list[str] = []  # the same for the evaluation program alone
    level = LEVELS[case.level]

    def generate(start: jax.Array, table: jax.Array) -> dict[str, jax.Array]:
        idx = jnp.minimum(start + jnp.arange(padded, dtype=jnp.int64), last)
        if sharding is not None:
            # the design axis is split over the devices; everything downstream follows it
            idx = jax.lax.with_sharding_constraint(idx, sharding)
        return space.params(idx, table if table.shape[0] else None)

    def flat(cols: dict[str, jax.Array], order: list[str]) -> tuple[jax.Array, ...]:
        if select is not None:
            cols = select(cols)
        order[:] = list(cols)
        # plant-independent diagnostics (model-free ctrb) come out unbatched
        return tuple(jnp.broadcast_to(v, (padded,)) for v in cols.values())

    def evaluate(params: dict[str, jax.Array], d: Any) -> tuple[jax.Array, ...]:
        if level.fused:
            return flat(evaluate_chunk(space, case, params, d), ev_names)
        return flat(linear_columns(space, case, params, d)[0], ev_names)

    # Three programs, not one. Fused into one XLA:CPU program, parameter generation, design and
    # columns ran orders of magnitude slower, or hung, from ~4096 designs per chunk on (measured
    # on 2 CPU cores: 1024 designs 0.04 s, 4096 designs > 180 s; the three parts separately
    # 0.003 s + 0.1 s + 0.002 s). Everything stays on the device between the calls.
    gen, des, ev = jax.jit(generate), jax.jit(lambda p: design_chunk(space, case, p)), jax.jit(evaluate)
    # A level that is not fused (`Level.fused`: MJX) is called here, between the programs, on the
    # device arrays. Its rollout program has no controller-dependent static argument, so every case
    # of the sweep shares one compilation of it; traced into `ev`, it would compile once per case.
    host_level = None if level.fused else levels.module(case.level)

    def named(start: jax.Array, table: jax.Array) -> dict[str, jax.Array]:
        params = gen(start, table)
        d = des(params)
        cols = dict(zip(ev_names, ev(params, d), strict=True))
        if host_level is None:
            names[:] = ev_names
        else:
            cols = merge_level(case.level, cols, host_level.columns(space, case, params, d))
            cols = dict(zip(list(cols), flat(cols, names), strict=True))
        out = {**{k: params[k] for k in space.columns}, **cols}
        return out if select is None else select(out)

    def lower(start: jax.Array, table: jax.Array) -> Any:
        p = jax.eval_shape(gen, start, table)
        d = jax.eval_shape(des, p)
        if host_level is not None:
            return host_level.lower(space, case, p, d)  # its program dominates a chunk's memory
        return ev.lower(p, d)

    named.lower = lower  # for the dry run's memory analysis (evaluation or host-level program)
    named.names = names
    named.parts = (gen, des, ev)  # the three programs, for benchmarks/bench_sweep.py --parts
    return named


__all__ = [
    "Case",
    "INVALID_PARAMS",
    "LEVELS",
    "Level",
    "STATUS",
    "UNSTABLE_EVAL",
    "available_levels",
    "cases",
    "chunk_function",
    "design_chunk",
    "evaluate_chunk",
    "horizon",
    "linear_columns",
    "merge_level",
    "plant_of",
    "resolve_level",
    "rollout_plant",
    "scenario_of",
]
