"""A tuning study end to end: starts -> tuner -> history -> fresh re-evaluation -> files.

`tune` runs the tuner from the paper's poles and the best points of a screen of the pole box
(or random starts, `TunerSettings.strategy`) at once and returns the best design;
`random_search` is the baseline with the same number of objective evaluations;
`evaluate_hinge` re-flies a pole set in a fresh event-based rollout of the Section IV experiment
(`rollout.rollout`, 1 kHz, 1 cm switching: the paper's metrics); `tune_config` does all of it for
a `TuneConfig` and writes `tuned.json`, `history.parquet`, `evaluation.{md,parquet}` and
`convergence.png` (drawn from the stored parquet).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
import time
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from uavland_jax.arm.rollout import run_paper_mjx
from uavland_jax.controllers import design
from uavland_jax.paper import PAPER_POLES
from uavland_jax.plant import Plant
from uavland_jax.results import Column, cell, markdown_table, result_row
from uavland_jax.rollout import Sim, rollout
from uavland_jax.scenario import Scenario
from uavland_jax.tuning.objective import METRICS, Problem, evaluate, sample_plants
from uavland_jax.tuning.parametrize import Parametrization
from uavland_jax.tuning.screen import best_indices, screen_points
from uavland_jax.tuning.tuner import IterLog, TunerSettings, make_tuner, run


class TuneResult(NamedTuple):
    """Outcome of `tune`.

    Attributes:
      theta: best parameters over the screen and all starts and iterations (one point).
      poles: axis -> complex poles of that point (all axes of the controller).
      value: its objective. start: which start found it (-1: a screened point no start improved).
      history: DataFrame, one row per (iteration, start): iter, start, value, best_value,
        grad_norm, step_norm, finite, evals, done and the smooth metrics of the nominal plant.
      evals: objective evaluations spent, the screen's and line searches included.
      wall_s: [s] tuning time (screen and compilation included); compile_s: [s] the part of it
        that compiled (the first Adam iteration and the screen's first chunk, less a warm chunk);
        warm_s: [s] wall_s less compile_s.
      screen_values: (n,) objective of each screened point (empty for strategy "starts").
      screen_theta: the screened points, leading axis n (None for strategy "starts").
    """

    theta: dict[str, jax.Array]
    poles: dict[str, jax.Array]
    value: float
    start: int
    history: pd.DataFrame
    evals: int
    wall_s: float
    compile_s: float
    warm_s: float = math.nan
    screen_values: np.ndarray = np.zeros(0)
    screen_theta: dict[str, jax.Array] | None = None


def all_poles(param: Parametrization, theta: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """The tuned axes' poles with the untuned axes at the paper's."""
    poles = {ax: jnp.asarray(p, jnp.complex128) for ax, p in PAPER_POLES[param.controller].items()}
    poles.update(param.poles(theta))
    return poles


def start_points(param: Parametrization, starts: int, key: jax.Array, include_paper: bool = True) -> dict:
    """theta with a leading axis `starts`: the paper's poles first (if asked), then random draws."""
    theta = param.sample(key, (starts,))
    if include_paper:
        paper = param.paper_theta()
        theta = {ax: v.at[0].set(paper[ax]) for ax, v in theta.items()}
    return theta


def history_frame(logs: list[IterLog], param: Parametrization) -> pd.DataFrame:
    """Per-iteration logs (leading start axis) -> a long DataFrame, one row per (iter, start).

    Columns: iter, start, value, best_value, grad_norm, step_norm, finite, evals, done, the smooth
    metrics of the nominal (first) flown plant, failed, and the evaluated poles as
    `lam_{axis}_{k}_re` / `_im` (k 1-based).
    """
    rows = []
    for i, log in enumerate(logs):
        R = log.value.shape[0]
        frame = {"iter": np.full(R, i), "start": np.arange(R), "value": log.value, "best_value": log.best_value,
                 "grad_norm": log.grad_norm, "step_norm": log.step_norm, "finite": log.finite, "evals": log.evals,
                 "done": log.done}
        for k in METRICS:
            frame[k] = np.asarray(getattr(log.aux.metrics, k))[:, 0]  # the nominal (first) flown plant
        frame["failed"] = np.asarray(log.aux.metrics.failed)[:, 0]
        for ax, lam in param.poles(log.theta).items():
            lam = np.asarray(lam)
            for k in range(lam.shape[-1]):
                frame[f"lam_{ax}_{k + 1}_re"], frame[f"lam_{ax}_{k + 1}_im"] = lam[:, k].real, lam[:, k].imag
        rows.append(pd.DataFrame(frame))
    return pd.concat(rows, ignore_index=True)


def tune(problem: Problem, design_plant: Plant, flown: Plant, scenario: Scenario, settings: TunerSettings,
         starts: int = 4, key: jax.Array | None = None, include_paper: bool = True,
         callback: Any = None, env: Any = None, seeds: jax.Array | None = None) -> TuneResult:
    """Tune the poles of `problem.param` from `starts` starts at once (vmapped).

    With `settings.strategy == "screen"` (screen-then-refine, `tuning.screen`): screen
    `settings.screen_size(starts)` points of the pole box (forward rollouts, counted in `evals`),
    start from the paper's poles (with `include_paper`) and the best screened points, and run
    `settings.refine_iters(starts)` iterations; the result is the best of both phases, so it is
    never worse than the best screened point. With "starts": the paper's poles and random draws,
    `settings.iters` iterations.

    Args:
      problem: the objective (`objective.Problem`).
      design_plant: plant the gains are designed on (scalar fields).
      flown: plants flown, fields (P,) (P = 1: nominal tuning).
      scenario: one `Scenario`.
      settings: optimiser, stopping and start strategy settings.
      starts: number of starts R; start 0 is the paper's poles when `include_paper`.
      key: PRNG key of the screen or the random starts (default key 0); the result is a
        deterministic function of it.
      callback: callback(i, IterLog) after each iteration.
      env, seeds: an `Environment` and its (S,) Monte Carlo seeds (`objective.evaluate`), or None.

    Returns:
      `TuneResult`.
    """
    settings.check_budget(starts)
    key = jax.random.PRNGKey(0) if key is None else key
    t0 = time.perf_counter()
    screen_values, screen_theta, screen_compile = np.zeros(0), None, 0.0
    iters = settings.iters
    if settings.strategy == "screen":
        screen_theta = screen_points(problem.param, settings.screen_size(starts), key, settings.screen_sampler)
        chunk_s: list[float] = []
        screen_values = value_batch(problem, design_plant, flown, scenario, screen_theta, timings=chunk_s, env=env,
                                    seeds=seeds)
        screen_compile = chunk_s[0] - (float(np.mean(chunk_s[1:])) if len(chunk_s) > 1 else 0.0)
        take = best_indices(screen_values, starts - 1 if include_paper else starts)
        theta0 = jax.tree.map(lambda a: a[take], screen_theta)
        if include_paper:
            paper = problem.param.paper_theta()
            theta0 = {ax: jnp.concatenate([paper[ax][None], v]) for ax, v in theta0.items()}
        iters = settings.refine_iters(starts)
        settings = dataclasses.replace(settings, iters=iters)
    else:
        theta0 = start_points(problem.param, starts, key, include_paper)
    t1 = time.perf_counter()
    first: list[float] = []

    def cb(i, log):
        if i == 0:
            first.append(time.perf_counter() - t1)
        if callback is not None:
            callback(i, log)

    data = data_args(design_plant, flown, scenario, env, seeds)
    state, logs = run(_tuner(problem, settings), theta0, iters, cb, data)
    wall = time.perf_counter() - t0
    n_iter = len(logs)
    # the first iteration compiles; what it would have cost warm is the mean of the others
    warm_iter = (time.perf_counter() - t1 - first[0]) / (n_iter - 1) if n_iter > 1 else 0.0
    compile_s = screen_compile + (first[0] - warm_iter if first else 0.0)
    best = np.asarray(state.best_value)
    r = int(np.argmin(np.where(np.isfinite(best), best, np.inf)))
    theta, value = jax.tree.map(lambda a: a[r], state.best_theta), float(best[r])
    if screen_values.size:
        i = int(best_indices(screen_values, 1)[0])
        if np.isfinite(screen_values[i]) and not screen_values[i] >= value:  # by construction, never worse
            theta, value, r = jax.tree.map(lambda a: a[i], screen_theta), float(screen_values[i]), -1
    evals = int(np.sum(np.asarray(state.evals))) + int(screen_values.size)
    return TuneResult(theta=theta, poles=all_poles(problem.param, theta), value=value, start=r,
                      history=history_frame(logs, problem.param), evals=evals, wall_s=wall, compile_s=compile_s,
                      warm_s=wall - compile_s, screen_values=screen_values, screen_theta=screen_theta)


@functools.cache
def _tuner(problem: Problem, settings: TunerSettings):
    """One tuner per (problem, settings), the data passed as args: repeated `tune` calls reuse its
    compiled update (`tuner.run`)."""

    def fun(theta, design_plant, flown, scenario, env=None, seeds=None):
        ev = evaluate(problem, theta, design_plant, flown, scenario, env, seeds)
        return ev.value, ev

    return make_tuner(fun, settings)


def data_args(design_plant: Plant, flown: Plant, scenario: Scenario, env: Any = None, seeds: Any = None) -> tuple:
    """The objective's data as the tuner passes them (`_tuner`'s fun): the environment and its seeds
    only where there is one, so that the laboratory objective keeps its compiled form."""
    return (design_plant, flown, scenario) if env is None else (design_plant, flown, scenario, env, seeds)


@functools.cache
def _values_fn(problem: Problem, n_args: int = 3):
    """One jitted, vmapped forward objective per problem (cached: repeated searches reuse it)."""
    return jax.jit(jax.vmap(lambda th, *data: evaluate(problem, th, *data).value, in_axes=(0,) + (None,) * n_args))


def value_batch(problem: Problem, design_plant: Plant, flown: Plant, scenario: Scenario, theta: dict,
                chunk: int = 16, timings: list[float] | None = None, env: Any = None,
                seeds: jax.Array | None = None) -> np.ndarray:
    """Objective values of many theta (leading axis N), forward only, in vmapped chunks of `chunk`.

    `timings`, if given, receives each chunk's wall time [s] (the first one compiles); `env`, `seeds`
    as `tune`."""
    data = data_args(design_plant, flown, scenario, env, seeds)
    return in_chunks(_values_fn(problem, len(data)), theta, data, chunk, timings)


def in_chunks(fn: Any, theta: dict, data: tuple, chunk: int, timings: list[float] | None = None,
              axis: int = 0) -> np.ndarray:
    """`fn(part, *data)` on chunks of `chunk` theta (leading axis N), the last padded with copies of
    its final theta so that every chunk has one shape (one compilation); the outputs, whose theta
    axis is `axis`, cut back and concatenated along it. `timings` receives each chunk's wall time."""
    n = next(iter(theta.values())).shape[0]
    out = []
    for i in range(0, n, chunk):
        t0 = time.perf_counter()
        part = {ax: a[i:i + chunk] for ax, a in theta.items()}
        size = next(iter(part.values())).shape[0]
        if size < chunk:
            part = {ax: jnp.concatenate([a, jnp.repeat(a[-1:], chunk - size, 0)]) for ax, a in part.items()}
        out.append(np.take(np.asarray(fn(part, *data)), np.arange(size), axis=axis))
        if timings is not None:
            timings.append(time.perf_counter() - t0)
    return np.concatenate(out, axis=axis)


class SearchResult(NamedTuple):
    """Outcome of `random_search`: best theta, its poles and value, all values, wall time [s]."""

    theta: dict[str, jax.Array]
    poles: dict[str, jax.Array]
    value: float
    values: np.ndarray
    wall_s: float


def random_search(problem: Problem, design_plant: Plant, flown: Plant, scenario: Scenario, n: int,
                  key: jax.Array, chunk: int = 16, timings: list[float] | None = None, env: Any = None,
                  seeds: jax.Array | None = None) -> SearchResult:
    """The baseline: n poles uniform in the parametrisation's box, the best by the same objective.

    `timings`, if given, receives each chunk's wall time [s] (`value_batch`); `env`, `seeds` as
    `tune` (each of the n evaluations flies every seed, as each of the tuner's does)."""
    t0 = time.perf_counter()
    theta = problem.param.sample(key, (n,))
    values = value_batch(problem, design_plant, flown, scenario, theta, chunk, timings, env, seeds)
    i = int(np.argmin(np.where(np.isfinite(values), values, np.inf)))
    best = jax.tree.map(lambda a: a[i], theta)
    return SearchResult(theta=best, poles=all_poles(problem.param, best), value=float(values[i]), values=values,
                        wall_s=time.perf_counter() - t0)


# the columns of a hinge-level evaluation row (`results.result_row`'s names)
_HINGE_KEYS = ("t_complete", "mse_pos", "mse_att", "max_path_dev", "peak_acc", "peak_dtau", "peak_tilt",
               "status_name", "design_ok")


def evaluate_hinge(plant: Plant, controller: str, model: str, poles: dict, scenario: Scenario,
                   dt: float = 1e-3) -> dict[str, Any]:
    """Fresh event-based Section IV rollout (`rollout.rollout`) of one pole set: the paper's metrics.

    Returns:
      dict with status_name, t_complete [s], mse_pos [m^2], mse_att [deg^2], max_path_dev [m],
      peak_acc [m/s^2], peak_dtau [N m], peak_tilt [deg], design_ok.
    """
    d = design(plant, controller, {ax: jnp.asarray(p) for ax, p in poles.items()}, model)
    _, m = rollout(plant, d.K, scenario, controller, Sim(dt=dt, record=False))
    row = result_row(controller, model, m, bool(np.asarray(d.ok)))
    return {k: row[k] for k in _HINGE_KEYS}


def evaluate_mjx(plant: Plant, controller: str, model: str, named_poles: dict[str, dict], scenario: Scenario,
                 t_max: float | None = None) -> pd.DataFrame:
    """The full arm system (MJX, `arm.run_paper_mjx`) for several pole sets; one row per name."""
    designs = {f"{controller}_{name}": design(plant, controller, {ax: jnp.asarray(p) for ax, p in poles.items()},
                                              model) for name, poles in named_poles.items()}
    df = run_paper_mjx(plant, designs, scenario, model=model, t_max=t_max)
    df["poles"] = list(named_poles)
    return df


def format_poles(poles: dict) -> str:
    """'x: -3.50+9.00j, ...; y: ...' for tables."""
    def one(z: complex) -> str:
        z = complex(z)
        return f"{z.real:.3g}" if abs(z.imag) < 1e-12 else f"{z.real:.3g}{z.imag:+.3g}j"

    return "; ".join(f"{ax}: " + ", ".join(one(z) for z in np.asarray(p)) for ax, p in poles.items())


def poles_json(poles: dict) -> dict[str, list[list[float]]]:
    """axis -> [[re, im], ...] (JSON has no complex numbers)."""
    return {ax: [[float(np.real(z)), float(np.imag(z))] for z in np.asarray(p)] for ax, p in poles.items()}


def plot_convergence(history: pd.DataFrame, ax: Any = None, paper_value: float | None = None,
                     screen_value: float | None = None) -> Any:
    """Objective per iteration for every start (thin), the best so far over all starts (thick), and
    the paper poles' and the best screened point's values (dashed) where given."""
    if ax is None:
        ax = Figure(figsize=(6, 4)).subplots()
    for r, h in history.groupby("start"):
        ax.plot(h["iter"], h["value"], lw=0.8, alpha=0.6, label=f"start {r}" if r < 8 else None)
    best = history.groupby("iter")["best_value"].min()
    ax.plot(best.index, best.to_numpy(), "k-", lw=2, label="best so far")
    if paper_value is not None and np.isfinite(paper_value):
        ax.axhline(paper_value, color="r", ls="--", lw=1, label="paper poles")
    if screen_value is not None and np.isfinite(screen_value):
        ax.axhline(screen_value, color="b", ls=":", lw=1, label="best screened")
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("objective")
    ax.grid(True, lw=0.3, which="both")
    ax.legend(fontsize=7)
    return ax


_EVAL_COLUMNS: list[Column] = [
    ("controller", lambda r: r["controller"]),
    ("model", lambda r: r["model"]),
    ("level", lambda r: r["level"]),
    ("poles", lambda r: r["poles"]),
    ("objective", lambda r: cell(r.get("objective"), ".4g")),
    ("status", lambda r: r["status_name"]),
    ("time [s]", lambda r: cell(r["t_complete"], ".2f")),
    ("MSE pos [m^2]", lambda r: cell(r["mse_pos"], ".4f")),
    ("MSE att [deg^2]", lambda r: cell(r["mse_att"], ".3f")),
    ("max path dev [cm]", lambda r: cell(r["max_path_dev"], ".2f", 100)),
    ("peak r_ddot_EE [m/s^2]", lambda r: cell(r["peak_acc"], ".2f")),
    ("peak tilt [deg]", lambda r: cell(r["peak_tilt"], ".2f")),
]


def format_evaluation(table: pd.DataFrame) -> str:
    """Markdown table of the evaluation rows (paper vs tuned [vs random search]), `results.markdown_table`."""
    return markdown_table(table.to_dict("records"), _EVAL_COLUMNS)


def tune_config(cfg: Any, out: str, log: Any = print) -> pd.DataFrame:
    """Run a `TuneConfig` and write its outputs to the folder `out`.

    Files: `tuned.json` (tuned and paper poles, gains, objective values, timings), `history.parquet`
    (`TuneResult.history`), `evaluation.parquet` / `evaluation.md` (paper vs tuned poles: the
    objective and a fresh hinge-level rollout, plus MJX rows with `eval.mjx`), `convergence.png`.
    With `[environment]` the objective flies the training seeds, and `robust.parquet` /
    `robust.md` compare the paper's poles, the tuned poles and a random search with as many
    objective evaluations on fresh seeds, judged by the landing criterion of `[criterion]`
    (`tuning.robust`; `robust_seeds.parquet`: the verdict of every design on every fresh seed).

    Returns:
      The evaluation table.
    """
    t_start = time.perf_counter()
    os.makedirs(out, exist_ok=True)
    problem = cfg.problem()
    plant = cfg.nominal_plant()
    scenario = cfg.make_scenario()
    key = jax.random.PRNGKey(cfg.seed)
    k_start, k_plants = jax.random.split(key)
    flown = sample_plants(plant, k_plants, cfg.robust.n, cfg.robust.spread)
    env = cfg.build_environment(cfg.objective.dt) if cfg.environment is not None else None
    seeds = cfg.train_seeds() if env is not None else None

    def progress(i, lg):
        if i % 10 == 0 or bool(np.all(lg.done)):
            log(f"iter {i:4d}  best {np.nanmin(lg.best_value):.5g}  values {np.array2string(lg.value, precision=4)}")

    res = tune(problem, plant, flown, scenario, cfg.settings(), cfg.optimizer.starts, k_start,
               cfg.optimizer.include_paper, progress, env, seeds)
    res.history.to_parquet(os.path.join(out, "history.parquet"), index=False)

    paper_poles = {ax: jnp.asarray(p, jnp.complex128) for ax, p in PAPER_POLES[cfg.controller].items()}
    if env is not None:  # the screen's / random search's compiled forward (`value_batch`), not a new compile
        paper_value = float(value_batch(problem, plant, flown, scenario,
                                        {ax: v[None] for ax, v in problem.param.paper_theta().items()},
                                        env=env, seeds=seeds)[0])
    else:
        paper_value = float(evaluate(problem, problem.param.paper_theta(), plant, flown, scenario, env, seeds).value)
    robust_summary = None
    if env is not None:
        from uavland_jax.tuning.robust import format_robust, robust_evaluation, robust_header

        rs = random_search(problem, plant, flown, scenario, res.evals, jax.random.fold_in(key, 2), env=env,
                           seeds=seeds)
        robust, per_seed = robust_evaluation(cfg, problem, plant, flown, scenario, {
            "paper": (problem.param.paper_theta(), paper_value, 0), "tuned": (res.theta, res.value, res.evals),
            "random search": (rs.theta, rs.value, res.evals)})
        robust.to_parquet(os.path.join(out, "robust.parquet"), index=False)
        per_seed.to_parquet(os.path.join(out, "robust_seeds.parquet"), index=False)
        with open(os.path.join(out, "robust.md"), "w") as f:
            f.write(robust_header(cfg, robust, seeds, time.perf_counter() - t_start))
            f.write(format_robust(robust))
        log(format_robust(robust))
        robust_summary = robust.to_dict("records")
    eval_scenario = cfg.make_scenario(cfg.eval.timeout)
    rows = []
    for name, poles, value in (("paper", paper_poles, paper_value), ("tuned", res.poles, res.value)):
        row = {"controller": cfg.controller, "model": cfg.model, "level": "hinge", "poles": name, "objective": value}
        row.update(evaluate_hinge(plant, cfg.controller, cfg.model, poles, eval_scenario, cfg.eval.dt))
        row["pole_values"] = format_poles(poles)
        rows.append(row)
    if cfg.eval.mjx:
        mjx = evaluate_mjx(plant, cfg.controller, cfg.model, {"paper": paper_poles, "tuned": res.poles},
                           eval_scenario, cfg.eval.mjx_t_max or None)
        for r in mjx.to_dict("records"):
            rows.append({"controller": cfg.controller, "model": cfg.model, "level": "mjx", "poles": r["poles"],
                         "objective": math.nan, **{k: r[k] for k in ("t_complete", "mse_pos", "mse_att",
                                                                     "max_path_dev", "peak_acc", "peak_tilt",
                                                                     "status_name", "design_ok")},
                         "pole_values": format_poles(paper_poles if r["poles"] == "paper" else res.poles)})
    table = pd.DataFrame(rows)
    table.to_parquet(os.path.join(out, "evaluation.parquet"), index=False)
    with open(os.path.join(out, "evaluation.md"), "w") as f:
        f.write(format_evaluation(table))
    d = design(plant, cfg.controller, res.poles, cfg.model)
    summary = {
        "name": cfg.name, "controller": cfg.controller, "model": cfg.model,
        "tuned_poles": poles_json(res.poles), "paper_poles": poles_json(paper_poles),
        "tuned_K": {ax: np.asarray(K).tolist() for ax, K in d.K.items()}, "tuned_design_ok": bool(np.asarray(d.ok)),
        "objective_tuned": res.value, "objective_paper": paper_value, "best_start": res.start,
        "evals": res.evals, "wall_s": res.wall_s, "compile_s": res.compile_s,
        "strategy": cfg.optimizer.strategy, "screen_evals": int(res.screen_values.size),
        "objective_best_screened": float(np.min(res.screen_values)) if res.screen_values.size else None,
        "iterations": int(res.history["iter"].max()) + 1, "device": jax.devices()[0].device_kind,
        "config": cfg.model_dump(mode="json"),
    }
    if robust_summary is not None:
        summary["train_seeds"] = [int(seeds[0]), int(seeds[-1])]
        summary["robust"] = robust_summary
    with open(os.path.join(out, "tuned.json"), "w") as f:
        json.dump(summary, f, indent=2, default=str)
    stored = pd.read_parquet(os.path.join(out, "history.parquet"))
    ax = plot_convergence(stored, paper_value=paper_value,
                          screen_value=float(np.min(res.screen_values)) if res.screen_values.size else None)
    ax.set_title(f"{cfg.name}: {cfg.controller} ({cfg.model} model)")
    ax.figure.tight_layout()
    ax.figure.savefig(os.path.join(out, "convergence.png"), dpi=110)
    return table


__all__ = ["SearchResult", "TuneResult", "all_poles", "evaluate_hinge", "evaluate_mjx", "format_evaluation",
           "format_poles", "history_frame", "plot_convergence", "random_search", "start_points", "tune",
           "tune_config", "value_batch"]
