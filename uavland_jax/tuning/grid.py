"""Tuning a design space in one run: every plant of a grid or sample tunes its own poles, all at once.

A tuning config whose `[plant]` (or `[environment]`) table sweeps fields, as a sweep config does
(`{ values = [...] }`, `{ linspace = [a, b, n] }`, `{ logspace = [a, b, n] }`, `{ uniform = [lo,
hi] }`, `{ log_uniform = [lo, hi] }` with `[sampling] n`, `method`), names G points of a design
space: the Cartesian product of the grid axes, times the `sampling.n` random points where there
are random axes. `space_points` expands it. `tune_grid` tunes each point's poles as `study.tune`
would tune that plant alone (same problem, settings, key and starts), with the starts and the
plants vmapped together: the objective's `update` is `jit(vmap_plants(vmap_starts(update)))`,
compiled once for the whole space, and the screen of screen-then-refine is one
`jit(vmap_plants(vmap_points(objective)))` over the same screened points for every plant (they
come from the key alone). Each plant's starts are chosen from its own screen values and its
result is the best of its own screen and starts, so plant g of the batch equals `tune` of plant g
(`tests/test_tuning_grid.py` states to what tolerance). A plant whose starts are all done keeps
its state while the others go on (`tuner.TunerState.done`).

The gains are designed on each point's plant and flown on it (robust spreads, `[robust]`, fly
plants around each point). `tune_grid_config` writes `grid.parquet` / `grid.md` (one row per
point: its parameters, tuned poles, tuned and paper objective, `tuning_gain` = paper / tuned objective,
and the fresh hinge-level event rollout of both pole sets) and `tuned.json`; the figures are drawn
from the stored parquet by `uavland_jax.plots.tuned_maps`.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
import os
import time
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from uavland_jax.controllers import design
from uavland_jax.paper import PAPER_POLES
from uavland_jax.plant import Plant, field_names
from uavland_jax.results import cell, markdown_table
from uavland_jax.rollout import Sim, metrics_table, rollout_batch
from uavland_jax.scenario import Scenario
from uavland_jax.sweep.config import Fixed, Linspace, Logspace, LogUniform, Uniform, Values
from uavland_jax.sweep.sampling import unit_table
from uavland_jax.tuning.objective import Problem, evaluate, sample_plants
from uavland_jax.tuning.parametrize import Parametrization
from uavland_jax.tuning.screen import best_indices, screen_points
from uavland_jax.tuning.study import _tuner, data_args, in_chunks, poles_json, start_points
from uavland_jax.tuning.tuner import TunerSettings

GRID_SPECS = (Values, Linspace, Logspace)
RANDOM_SPECS = (Uniform, LogUniform)


def space_points(axes: dict[str, Any], n: int = 0, method: str = "sobol", seed: int = 0) -> dict[str, np.ndarray]:
    """The points of a design space: name -> (G,) float64.

    Args:
      axes: name -> a sweep spec (`sweep.config` Fixed / Values / Linspace / Logspace / Uniform /
        LogUniform). The grid axes form a Cartesian product (the first axis varies slowest); the
        random ones are drawn `n` times ("sobol", "lhs": `sweep.sampling.unit_table`; "uniform":
        numpy's default generator seeded with `seed`), and every grid point meets every draw.
      n, method, seed: of the random axes.

    Returns:
      name -> (G,) values, G = prod(grid sizes) x (n if random axes else 1).
    """
    grid = {k: np.asarray(v.points(), np.float64) for k, v in axes.items() if isinstance(v, GRID_SPECS)}
    rand = {k: v for k, v in axes.items() if isinstance(v, RANDOM_SPECS)}
    fixed = {k: v.value for k, v in axes.items() if isinstance(v, Fixed)}
    if rand and n < 1:
        raise ValueError(f"sampling.n: expected >= 1 for the random axes {sorted(rand)}, found {n}")
    combos = list(itertools.product(*grid.values())) or [()]
    if rand:
        u = (np.random.default_rng(seed).random((n, len(rand))) if method == "uniform"
             else unit_table(method, n, len(rand), seed))
        draws = []
        for j, spec in enumerate(rand.values()):
            lo, hi = spec.bounds
            draws.append(lo * (hi / lo) ** u[:, j] if isinstance(spec, LogUniform) else lo + (hi - lo) * u[:, j])
        draws = np.stack(draws, axis=1)
    else:
        draws = np.zeros((1, 0))
    out: dict[str, list[float]] = {k: [] for k in (*grid, *rand, *fixed)}
    for c in combos:
        for d in draws:
            for k, v in zip(grid, c, strict=True):
                out[k].append(v)
            for k, v in zip(rand, d, strict=True):
                out[k].append(v)
            for k, v in fixed.items():
                out[k].append(v)
    return {k: np.asarray(v, np.float64) for k, v in out.items()}


class GridResult(NamedTuple):
    """Outcome of `tune_grid` (leading axis G: the points of the space).

    Attributes:
      theta: axis -> (G, n_params) best parameters of each point.
      poles: axis -> (G, n) complex poles of them (all axes of the controller).
      value: (G,) their objective. start: (G,) the start that found it (-1: a screened point).
      evals: (G,) objective evaluations each point spent (screen included).
      best_history: (iterations, G) best objective over the starts after each iteration.
      screen_best: (G,) best screened objective (empty for strategy "starts").
      wall_s: [s] the whole run; compile_s: [s] the part of it that compiled (first iteration and
        first screen chunk less their warm cost); warm_s: wall_s - compile_s.
    """

    theta: dict[str, jax.Array]
    poles: dict[str, jax.Array]
    value: np.ndarray
    start: np.ndarray
    evals: np.ndarray
    best_history: np.ndarray
    screen_best: np.ndarray
    wall_s: float
    compile_s: float
    warm_s: float


def _data_axes(env: Any, env_per_plant: bool) -> tuple:
    """in_axes of `data_args` over the points: plants and flown plants batched, the scenario and
    seeds shared, the environment batched where it is swept."""
    return (0, 0, None) if env is None else (0, 0, None, 0 if env_per_plant else None, None)


@functools.lru_cache(maxsize=16)
def _grid_jitted(problem: Problem, settings: TunerSettings, data_axes: tuple):
    """jit(vmap_points(vmap_starts(init))), jit(vmap_points(vmap_starts(update))): one compile per shape."""
    tuner = _tuner(problem, settings)
    n = len(data_axes)
    update = jax.vmap(jax.vmap(tuner.update, in_axes=(0,) + (None,) * n), in_axes=(0,) + data_axes)
    return jax.jit(jax.vmap(jax.vmap(tuner.init))), jax.jit(update)


@functools.lru_cache(maxsize=16)
def _grid_values_fn(problem: Problem, data_axes: tuple):
    """jit(vmap_points(vmap_thetas(objective))): the screen of every point at once."""
    n = len(data_axes)
    per = jax.vmap(lambda th, *data: evaluate(problem, th, *data).value, in_axes=(0,) + (None,) * n)
    return jax.jit(jax.vmap(per, in_axes=(None,) + data_axes))


def grid_values(problem: Problem, data: tuple, data_axes: tuple, theta: dict, chunk: int = 16,
                timings: list[float] | None = None) -> np.ndarray:
    """(G, N) objective of the N theta (shared by all points) at every point, in chunks of `chunk`
    theta (padded to one shape, as `study.value_batch`)."""
    return in_chunks(_grid_values_fn(problem, data_axes), theta, data, chunk, timings, axis=1)


def tune_grid(problem: Problem, design_plants: Plant, flown: Plant, scenario: Scenario, settings: TunerSettings,
              starts: int = 4, key: jax.Array | None = None, include_paper: bool = True, env: Any = None,
              seeds: jax.Array | None = None, env_per_plant: bool = False,
              callback: Any = None) -> GridResult:
    """Tune the poles of G plants at once, each as `study.tune` tunes it alone (module docstring).

    Args:
      problem: the objective (`objective.Problem`), shared by every point.
      design_plants: the G plants the gains are designed on, fields (G,).
      flown: the plants flown at each point, fields (G, P).
      scenario: one `Scenario`, shared.
      settings, starts, key, include_paper: as `study.tune` (the same key gives every point the
        same screened points and random starts that `tune` would give it).
      env, seeds: an `Environment` and its (S,) Monte Carlo seeds, or None; the seeds are shared
        by every point (common random numbers). env_per_plant: the environment's leaves have a
        leading axis G (swept environment fields), else they are shared.
      callback: callback(i, best (G,)) after each iteration.

    Returns:
      `GridResult`.
    """
    settings.check_budget(starts)
    key = jax.random.PRNGKey(0) if key is None else key
    param = problem.param
    G = int(design_plants.batch_shape[0])
    data = data_args(design_plants, flown, scenario, env, seeds)
    axes = _data_axes(env, env_per_plant)
    t0 = time.perf_counter()
    screen_best, screen_compile = np.zeros(0), 0.0
    iters = settings.iters
    if settings.strategy == "screen":
        screen_theta = screen_points(param, settings.screen_size(starts), key, settings.screen_sampler)
        chunk_s: list[float] = []
        values = grid_values(problem, data, axes, screen_theta, timings=chunk_s)  # (G, n)
        screen_compile = chunk_s[0] - (float(np.mean(chunk_s[1:])) if len(chunk_s) > 1 else 0.0)
        k = starts - 1 if include_paper else starts
        take = np.stack([best_indices(v, k) for v in values])  # (G, k)
        theta0 = jax.tree.map(lambda a: a[take], screen_theta)
        if include_paper:
            paper = param.paper_theta()
            theta0 = {ax: jnp.concatenate([jnp.broadcast_to(paper[ax], (G, 1, paper[ax].shape[-1])), v], axis=1)
                      for ax, v in theta0.items()}
        iters = settings.refine_iters(starts)
        settings = dataclasses.replace(settings, iters=iters)
        s_i = np.array([best_indices(v, 1)[0] for v in values])
        screen_best = values[np.arange(G), s_i]
    else:
        th = start_points(param, starts, key, include_paper)
        theta0 = {ax: jnp.broadcast_to(v, (G, *v.shape)) for ax, v in th.items()}
    init, update = _grid_jitted(problem, settings, axes)
    t1 = time.perf_counter()
    state = init(theta0)
    history, first = [], None
    for i in range(iters):
        state, log = update(state, *data)
        best = np.asarray(log.best_value)  # (G, R); a host copy per iteration syncs the device
        history.append(np.min(np.where(np.isfinite(best), best, np.inf), axis=1))
        if i == 0:
            first = time.perf_counter() - t1
        if callback is not None:
            callback(i, history[-1])
        if bool(np.all(np.asarray(log.done))):
            break
    wall = time.perf_counter() - t0
    n_iter = len(history)
    warm_iter = (time.perf_counter() - t1 - first) / (n_iter - 1) if n_iter > 1 else 0.0
    compile_s = screen_compile + (first - warm_iter if first is not None else 0.0)
    best = np.asarray(state.best_value)  # (G, R)
    r = np.argmin(np.where(np.isfinite(best), best, np.inf), axis=1)
    theta = jax.tree.map(lambda a: np.asarray(a)[np.arange(G), r], state.best_theta)
    value = best[np.arange(G), r].astype(float)
    start = r.astype(int)
    if screen_best.size:  # as `tune`: a screened point no start improved on is the result
        use = np.isfinite(screen_best) & ~(screen_best >= value)
        for ax in theta:
            theta[ax][use] = np.asarray(screen_theta[ax])[s_i[use]]
        value = np.where(use, screen_best, value)
        start = np.where(use, -1, start)
    theta = {ax: jnp.asarray(v) for ax, v in theta.items()}
    evals = np.sum(np.asarray(state.evals), axis=1)
    if screen_best.size:
        evals = evals + int(screen_theta[next(iter(screen_theta))].shape[0])
    poles = {ax: jnp.broadcast_to(jnp.asarray(p, jnp.complex128), (G, len(p)))
             for ax, p in PAPER_POLES[param.controller].items()}
    poles.update(param.poles(theta))
    return GridResult(theta=theta, poles=poles, value=value, start=start, evals=evals,
                      best_history=np.stack(history), screen_best=screen_best, wall_s=wall, compile_s=compile_s,
                      warm_s=wall - compile_s)


def pole_columns(poles: dict[str, Any], prefix: str = "") -> dict[str, np.ndarray]:
    """axis -> (G, n) poles as columns `{prefix}lam_{axis}_{k}_re` / `_im` (k 1-based)."""
    out = {}
    for ax, lam in poles.items():
        lam = np.asarray(lam)
        for k in range(lam.shape[-1]):
            out[f"{prefix}lam_{ax}_{k + 1}_re"] = lam[:, k].real
            out[f"{prefix}lam_{ax}_{k + 1}_im"] = lam[:, k].imag
    return out


def grid_evaluation(plants: Plant, controller: str, model: str, poles: dict[str, Any], scenario: Scenario,
                    dt: float = 1e-3) -> pd.DataFrame:
    """The fresh event-based Section IV rollout (`rollout.rollout_batch`, the paper's metrics) of
    one pole set per plant (poles (G, n)), all plants in one batch: one row per plant."""
    d = design(plants, controller, {ax: jnp.asarray(p) for ax, p in poles.items()}, model)
    _, m = rollout_batch(plants, d.K, scenario, controller, Sim(dt=dt, record=False))
    cols = metrics_table(m)
    keep = ("status_name", "t_complete", "mse_pos", "mse_att", "max_path_dev", "peak_acc", "peak_tilt")
    frame = pd.DataFrame({k: cols[k] for k in keep})
    frame["design_ok"] = np.asarray(d.ok).reshape(-1)
    return frame


_GRID_COLUMNS_FMT = {"objective_tuned": ".4g", "objective_paper": ".4g", "tuning_gain": ".3g", "t_complete": ".2f",
                     "paper_t_complete": ".2f", "mse_pos": ".4f", "paper_mse_pos": ".4f"}


def format_grid(table: pd.DataFrame, names: list[str], max_rows: int = 64) -> str:
    """Markdown table of the per-point rows (parameters, objectives, gain, fresh metrics); at most
    `max_rows` rows (the parquet has all)."""
    def column(name: str, spec: str):
        return name, lambda r: cell(r[name], spec)

    cols = [column(n, ".4g") for n in names] + [column(k, f) for k, f in _GRID_COLUMNS_FMT.items()]
    cols += [("status tuned", lambda r: r["status_name"]), ("status paper", lambda r: r["paper_status_name"])]
    rows = table.head(max_rows).to_dict("records")
    text = markdown_table(rows, cols)
    if len(table) > max_rows:
        text += f"\n({len(table) - max_rows} more rows in grid.parquet)\n"
    return text


def tune_grid_config(cfg: Any, out: str, log: Any = print) -> pd.DataFrame:
    """Run a `TuneConfig` with swept `[plant]` / `[environment]` axes and write its outputs to `out`.

    Files: `grid.parquet` (one row per point: its parameters, `ok`, tuned poles `lam_*`, paper
    poles `paper_lam_*`, `objective_tuned`, `objective_paper`, `tuning_gain` = objective_paper /
    objective_tuned, `best_start`, `evals`, and the fresh hinge-level rollout of the tuned poles
    and, prefixed `paper_`, of the paper's), `grid.md` (the same, first rows), `tuned.json`
    (settings, timings, device). The maps are `uavland_jax.plots.tuned_maps` of `grid.parquet`.

    Returns:
      The per-point table.
    """
    os.makedirs(out, exist_ok=True)
    problem = cfg.problem()
    points = cfg.space_points()
    names = list(points)
    G = len(next(iter(points.values())))
    plant_names = [k for k in names if k in field_names()]
    nominal = cfg.nominal_plant()
    design_plants = Plant(**{f: jnp.asarray(points[f]) if f in plant_names else
                             jnp.full((G,), float(getattr(nominal, f)), jnp.float64) for f in field_names()})
    key = jax.random.PRNGKey(cfg.seed)
    k_start, k_plants = jax.random.split(key)
    flown = jax.vmap(lambda p: sample_plants(p, k_plants, cfg.robust.n, cfg.robust.spread))(design_plants)
    scenario = cfg.make_scenario()
    env, env_per_plant = cfg.objective_environment(points)
    seeds = cfg.train_seeds() if env is not None else None
    log(f"tuning {G} points ({', '.join(names)}) x {cfg.optimizer.starts} starts x {cfg.optimizer.iters} iters")

    def progress(i, best):
        if i % 10 == 0:
            log(f"iter {i:4d}  best objective: median {np.median(best):.5g}, max {np.max(best):.5g}")

    res = tune_grid(problem, design_plants, flown, scenario, cfg.settings(), cfg.optimizer.starts, k_start,
                    cfg.optimizer.include_paper, env, seeds, env_per_plant, progress)
    data = data_args(design_plants, flown, scenario, env, seeds)
    paper_theta = {ax: jnp.broadcast_to(v, (1, *v.shape)) for ax, v in problem.param.paper_theta().items()}
    # padded to the screen's chunk of 16: the screen's compiled program evaluates it
    paper_value = grid_values(problem, data, _data_axes(env, env_per_plant), paper_theta)[:, 0]
    eval_sc = cfg.make_scenario(cfg.eval.timeout)
    paper_poles = {ax: jnp.broadcast_to(jnp.asarray(p, jnp.complex128), (G, len(p)))
                   for ax, p in PAPER_POLES[cfg.controller].items()}
    tuned_eval = grid_evaluation(design_plants, cfg.controller, cfg.model, res.poles, eval_sc, cfg.eval.dt)
    paper_eval = grid_evaluation(design_plants, cfg.controller, cfg.model, paper_poles, eval_sc, cfg.eval.dt)
    table = pd.DataFrame({k: points[k] for k in names})
    table["ok"] = np.isfinite(res.value) & tuned_eval["design_ok"].to_numpy()
    table["objective_tuned"] = res.value
    table["objective_paper"] = paper_value
    table["tuning_gain"] = paper_value / res.value
    table["best_start"] = res.start
    table["evals"] = res.evals
    for k, v in pole_columns(res.poles).items():
        table[k] = v
    for k, v in pole_columns(paper_poles, "paper_").items():
        table[k] = v
    for k in tuned_eval:
        table[k] = tuned_eval[k].to_numpy()
        table[f"paper_{k}"] = paper_eval[k].to_numpy()
    table.to_parquet(os.path.join(out, "grid.parquet"), index=False)
    with open(os.path.join(out, "grid.md"), "w") as f:
        f.write(f"# {cfg.name}: {cfg.controller} ({cfg.model} model), {G} points tuned at once\n\n")
        f.write(format_grid(table, names))
    summary = {
        "name": cfg.name, "controller": cfg.controller, "model": cfg.model, "points": G, "axes": names,
        "starts": cfg.optimizer.starts, "iters": cfg.optimizer.iters, "strategy": cfg.optimizer.strategy,
        "iterations": int(res.best_history.shape[0]), "wall_s": res.wall_s, "compile_s": res.compile_s,
        "warm_s": res.warm_s, "evals": int(np.sum(res.evals)), "device": jax.devices()[0].device_kind,
        "median_gain": float(np.nanmedian(table["tuning_gain"])),
        "best_point": {k: float(points[k][int(np.nanargmax(table["tuning_gain"]))]) for k in names},
        "paper_poles": poles_json(PAPER_POLES[cfg.controller]),
        "config": cfg.model_dump(mode="json"),
    }
    with open(os.path.join(out, "tuned.json"), "w") as f:
        json.dump(summary, f, indent=2, default=str)
    log(f"{G} points tuned in {res.wall_s:.1f} s ({res.compile_s:.1f} s compiling); median gain over the paper's "
        f"poles {summary['median_gain']:.3g}")
    return table


def tuned_pole_names(param: Parametrization) -> list[str]:
    """The table columns of the tuned axes' poles (one column per distinct pole: real parts, and
    the positive imaginary part of a pair)."""
    out = []
    for ax, kinds in param.layout:
        k = 1
        for kind in kinds:
            out.append(f"lam_{ax}_{k}_re")
            if kind == "pair":
                out.append(f"lam_{ax}_{k}_im")
                k += 2
            else:
                k += 1
    return out


__all__ = ["GRID_SPECS", "GridResult", "RANDOM_SPECS", "format_grid", "grid_evaluation", "grid_values",
           "pole_columns", "space_points", "tune_grid", "tune_grid_config", "tuned_pole_names"]
