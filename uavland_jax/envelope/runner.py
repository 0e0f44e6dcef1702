"""Run an envelope study: cells x seeds x cases, judged and reduced on the device, written as parquet.

    cfg = load_config("sweeps/envelope_sea.toml")
    run_envelope(cfg, "results/envelope_sea")      # manifest.json, cells.parquet, compare.parquet, ...

For each case ("controller/variant") one program is compiled: a vmap over the cells of a chunk and
a vmap over the seeds, each rollout judged by the criterion (`levels`), reduced per cell
(`summary.cell_summary`). Chunks hold whole cells (all seeds of a cell, so the quantiles are
exact). Per chunk the success flags of every case stay on the device until the paired tables
against the reference case are counted (`summary.pair_counts`). The host then adds the intervals
(`stats`). Every case sees the same seeds in every cell: the disturbances depend on the
environment and the seed only, so the comparison uses common random numbers.

Written into `out`:

| file             | rows                                  | columns                                       |
| ---------------- | ------------------------------------- | --------------------------------------------- |
| manifest.json    |                                       | config, axes, cases, sizes, machine, timings  |
| cells.parquet    | case x cell                           | axes, n, k, p, wilson_lo/hi, cp_lo/hi, n_<reason>,  |
|                  |                                       | dominant, worst_seed, mean_ / q<pct>_<metric>       |
| compare.parquet  | (case != reference) x cell            | axes, a, b, c, d, p_case, p_ref, diff, diff_lo, diff_hi |
| rows.parquet     | case x cell x seed (`output.rows`)    | every `Verdict` field                         |
| worst.parquet    | worst seed of the worst cell per case | time series (`environment.paper.env_series_frame`) |
|                  | of `report.worst`                     | at the study's level                          |
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import platform
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pyarrow as pa

from uavland_jax.controllers import design
from uavland_jax.envelope import stats
from uavland_jax.envelope.config import AXIS_UNITS, EnvelopeConfig, cell_environments
from uavland_jax.envelope.criterion import LIMIT_FIELDS, METRICS, N_REASONS, REASON_NAMES, Criterion, Verdict
from uavland_jax.envelope.levels import CHECKS, _rollout_judged, batch_mode, batched
from uavland_jax.envelope.summary import cell_summary, pair_counts
from uavland_jax.environment.hinge_level import Augment, ObserverGains
from uavland_jax.plant import Plant
from uavland_jax.rollout import Sim, _resolve
from uavland_jax.scenario import Scenario
from uavland_jax.sweep.storage import atomic_write_bytes, versions, write_table

MANIFEST, CELLS, COMPARE, ROWS, WORST = "manifest.json", "cells.parquet", "compare.parquet", "rows.parquet", \
    "worst.parquet"
OWN_FILES = (MANIFEST, CELLS, COMPARE, ROWS, WORST)


def augment_of(variant: str) -> Augment:
    """The `Augment` of a variant name ("as printed", "base", "observer", "base+observer")."""
    parts = set(variant.split("+")) if variant != "as printed" else set()
    return Augment(base_compensation="base" in parts, observer="observer" in parts)


def quantile_name(q: float) -> str:
    """Column tag of a quantile: 0.05 -> "q05", 0.5 -> "q50", 0.975 -> "q97.5"."""
    pct = 100.0 * q
    return f"q{int(round(pct)):02d}" if abs(pct - round(pct)) < 1e-9 else f"q{pct:g}"


def _program(plant: Plant, K: dict, scenario: Scenario, controller: str, criterion: Criterion, sim: Sim,
             augment: Augment, observer: ObserverGains, level: str, quantiles: tuple[float, ...], rows: bool):
    mode = batch_mode(level)  # vmap, or lax.map for MJX off a GPU (`levels.batch_mode`)

    def cells_fn(env_cells, seeds):
        def cell(env):
            return batched(lambda s: _rollout_judged(plant, K, scenario, controller, env.replace(seed=s), criterion,
                                                     sim, augment, observer, level), mode)(seeds)

        v = batched(cell, mode)(env_cells)
        return cell_summary(v, criterion, quantiles), v.success, (v if rows else None)

    return jax.jit(cells_fn)


def machine() -> dict[str, str]:
    """What the study ran on: the CPU model, core count and the JAX devices."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            names = [line.split(":", 1)[1].strip() for line in f if line.startswith("model name")]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    devs = jax.devices()
    return {"cpu": cpu, "cores": str(os.cpu_count()), "devices": f"{len(devs)} x {devs[0].device_kind}",
            "platform": devs[0].platform}


def source_commit() -> str:
    """The short git commit of this package's checkout (`+uncommitted changes` where it differs), or "unknown"."""
    try:
        here = Path(__file__).resolve().parent
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             timeout=10)
        commit = out.stdout.strip() or "unknown"
        dirty = subprocess.run(["git", "-C", str(here.parent), "status", "--porcelain", "--", "."],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return commit + ("+uncommitted changes" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def run_envelope(cfg: EnvelopeConfig, out: str | Path, base_dir: str | Path = ".", command: str = "",
                 log: Callable[[str], None] | None = None, plant: Plant | None = None,
                 scenario: Scenario | None = None) -> dict[str, Any]:
    """Run the study of `cfg` and write its files into `out` (module docstring); return the manifest."""
    log = log or (lambda s: None)
    t0 = time.perf_counter()
    commit = source_commit()  # of the code that computes, before anything else can change the checkout
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plant = Plant.ardrone() if plant is None else plant
    scenario = Scenario.default() if scenario is None else scenario
    CHECKS.get(cfg.level, lambda sc: None)(scenario)
    sim = _resolve(Sim(t_final=cfg.t_max, record=False, dtype=cfg.dtype), scenario)
    criterion = cfg.criterion.build()
    observer = ObserverGains.default()
    env_cells, axis_values = cell_environments(cfg, base_dir, dt=sim.dt, m=float(plant.m), g=float(plant.g))
    n_cells, n_seeds = axis_values.shape[0], cfg.seeds
    seeds = jnp.asarray(cfg.seed + np.arange(n_seeds), jnp.int32)
    per_chunk = max(1, min(n_cells, cfg.output.chunk // n_seeds))
    cases = cfg.cases()
    ref = cfg.reference()
    quantiles = tuple(cfg.output.quantiles)
    designs = {c: design(plant, c, model=cfg.model_for(c)) for c in cfg.controllers}
    programs = {}
    for case in cases:
        c, variant = case.split("/", 1)
        programs[case] = _program(plant, designs[c].K, scenario, c, criterion, sim, augment_of(variant), observer,
                                  cfg.level, quantiles, cfg.output.rows)
    sums: dict[str, list] = {case: [] for case in cases}
    pairs: dict[str, list] = {case: [] for case in cases if case != ref}
    rows: dict[str, list] = {case: [] for case in cases}
    timings = {"compile_and_run_s": {}}
    log(f"envelope {cfg.name}: {n_cells} cells x {n_seeds} seeds x {len(cases)} cases = "
        f"{n_cells * n_seeds * len(cases)} rollouts of {sim.t_final:g} s at {1 / sim.dt:g} Hz ({cfg.level} level, "
        f"{batch_mode(cfg.level)}), {per_chunk} cells per call")
    for start in range(0, n_cells, per_chunk):
        stop = min(start + per_chunk, n_cells)
        idx = np.minimum(np.arange(start, start + per_chunk), n_cells - 1)  # the last chunk repeats its last cell
        chunk_env = jax.tree.map(lambda a, i=idx: a[i], env_cells)
        success = {}
        for case in cases:
            t = time.perf_counter()
            s, ok, v = programs[case](chunk_env, seeds)
            s = jax.block_until_ready(s)
            timings["compile_and_run_s"][case] = timings["compile_and_run_s"].get(case, 0.0) + time.perf_counter() - t
            sums[case].append({k: np.asarray(a)[: stop - start] for k, a in s.items()})
            success[case] = ok
            if v is not None:
                rows[case].append(jax.tree.map(lambda a, m=stop - start: np.asarray(a)[:m], v))
            log(f"  cells {start}-{stop - 1} {case}: {time.perf_counter() - t:.1f} s")
        for case in pairs:
            pc = pair_counts(success[case], success[ref])
            pairs[case].append({k: np.asarray(a)[: stop - start] for k, a in pc.items()})
    axis_names = list(cfg.axes)
    frames = []
    for case in cases:
        s = {k: np.concatenate([p[k] for p in sums[case]]) for k in sums[case][0]}
        frames.append(_cells_frame(case, s, axis_names, axis_values, quantiles, cfg.output.level, seeds))
    cells = pd.concat(frames, ignore_index=True)
    compare = _compare_frame(pairs, ref, axis_names, axis_values, cfg.output.level)
    meta = {"name": cfg.name, "kind": "envelope"}
    write_table(out / CELLS, pa.Table.from_pandas(cells, preserve_index=False), meta=meta)
    write_table(out / COMPARE, pa.Table.from_pandas(compare, preserve_index=False), meta=meta)
    if cfg.output.rows:
        write_table(out / ROWS, pa.Table.from_pandas(_rows_frame(rows, axis_names, axis_values, seeds),
                                                     preserve_index=False), meta=meta)
    t_summary = time.perf_counter() - t0
    worst = _worst_series(cfg, cells, designs, plant, scenario, sim, env_cells, observer, log)
    if worst is not None:
        write_table(out / WORST, pa.Table.from_pandas(worst, preserve_index=False), meta=meta)
    manifest = {
        "kind": "envelope", "name": cfg.name, "description": cfg.description, "config": cfg.model_dump(mode="json"),
        "axes": {k: {"values": v, "unit": AXIS_UNITS[k]} for k, v in cfg.points().items()},
        "cases": cases, "reference": ref, "cells": n_cells, "seeds": n_seeds,
        "seed_values": [int(cfg.seed), int(cfg.seed + n_seeds - 1)],
        "rollouts": n_cells * n_seeds * len(cases), "t_final_s": sim.t_final, "dt_s": sim.dt, "level": cfg.level,
        "criterion": {k: float(np.asarray(getattr(criterion, k))) for k in LIMIT_FIELDS},
        "reasons": REASON_NAMES, "quantiles": list(quantiles), "confidence": cfg.output.level,
        "models": {c: cfg.model_for(c) for c in cfg.controllers},
        "date": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"), "commit": commit,
        "command": command, "machine": machine(), "versions": versions(),
        "timings": {**timings, "summaries_written_s": t_summary, "total_s": time.perf_counter() - t0},
        "files": [f for f in OWN_FILES if (out / f).exists() or f == MANIFEST],
    }
    atomic_write_bytes(out / MANIFEST, json.dumps(manifest, indent=2, sort_keys=True, default=str).encode())
    log(f"envelope {cfg.name}: wrote {out} in {manifest['timings']['total_s']:.1f} s")
    return manifest


def _cells_frame(case: str, s: dict[str, np.ndarray], axis_names: list[str], axis_values: np.ndarray,
                 quantiles: tuple[float, ...], level: float, seeds: Any) -> pd.DataFrame:
    c, variant = case.split("/", 1)
    f = pd.DataFrame({"case": case, "controller": c, "variant": variant, "cell": np.arange(len(s["n"]))})
    for i, name in enumerate(axis_names):
        f[name] = axis_values[:, i]
    f["n"], f["k"] = s["n"], s["k"]
    f["p"] = s["k"] / s["n"]
    f["wilson_lo"], f["wilson_hi"] = stats.wilson(s["k"], s["n"], level)
    f["cp_lo"], f["cp_hi"] = stats.clopper_pearson(s["k"], s["n"], level)
    for r in range(N_REASONS):
        f[f"n_{REASON_NAMES[r]}"] = s["reasons"][:, r]
    f["dominant"] = s["dominant"]
    f["dominant_name"] = [REASON_NAMES[int(r)] for r in s["dominant"]]
    f["worst_seed"] = np.asarray(seeds)[s["worst_seed"]]
    for m in METRICS:
        f[f"mean_{m}"] = s[f"mean_{m}"]
        f[f"count_{m}"] = s[f"count_{m}"]
        for j, q in enumerate(quantiles):
            f[f"{quantile_name(q)}_{m}"] = s[f"q_{m}"][:, j]
    return f


def _compare_frame(pairs: dict[str, list], ref: str, axis_names: list[str], axis_values: np.ndarray,
                   level: float) -> pd.DataFrame:
    frames = []
    for case, parts in pairs.items():
        t = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        f = pd.DataFrame({"case": case, "reference": ref, "cell": np.arange(len(t["a"]))})
        for i, name in enumerate(axis_names):
            f[name] = axis_values[:, i]
        for k in "abcd":
            f[k] = t[k]
        n = t["a"] + t["b"] + t["c"] + t["d"]
        f["p_case"], f["p_ref"] = (t["a"] + t["b"]) / n, (t["a"] + t["c"]) / n
        f["diff"], f["diff_lo"], f["diff_hi"] = stats.newcombe_paired(t["a"], t["b"], t["c"], t["d"], level)
        frames.append(f)
    cols = ["case", "reference", "cell", *axis_names, "a", "b", "c", "d", "p_case", "p_ref", "diff", "diff_lo",
            "diff_hi"]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=cols)


def _rows_frame(rows: dict[str, list], axis_names: list[str], axis_values: np.ndarray, seeds: Any) -> pd.DataFrame:
    frames = []
    for case, parts in rows.items():
        v = jax.tree.map(lambda *a: np.concatenate(a), *parts)
        C, N = v.success.shape
        f = pd.DataFrame({"case": case, "cell": np.repeat(np.arange(C), N), "seed": np.tile(np.asarray(seeds), C)})
        for i, name in enumerate(axis_names):
            f[name] = np.repeat(axis_values[:, i], N)
        for field in Verdict._fields:
            f[field] = np.asarray(getattr(v, field)).reshape(-1)
        frames.append(f)
    return pd.concat(frames, ignore_index=True)


def _worst_series(cfg: EnvelopeConfig, cells: pd.DataFrame, designs: dict, plant: Plant, scenario: Scenario,
                  sim: Sim, env_cells: Any, observer: ObserverGains, log: Callable[[str], None]) -> pd.DataFrame | None:
    """Re-fly, per case of `report.worst`, the worst seed of its worst cell (lowest p, then most failures
    of the dominant reason) with the time series recorded, at the study's level (MJX: every 10th tick)."""
    from uavland_jax.environment.hinge_level import rollout_env
    from uavland_jax.environment.paper import env_series_frame

    wanted = cfg.report.worst if cfg.report.worst is not None else cfg.cases()
    frames = []
    for case in wanted:
        rows = cells[cells["case"] == case].sort_values(["p", "cell"], kind="stable")
        row = rows.iloc[0]
        cell, seed = int(row["cell"]), int(row["worst_seed"])
        c, variant = case.split("/", 1)
        env = jax.tree.map(lambda a, i=cell: a[i], env_cells).replace(seed=jnp.asarray(seed, jnp.int32))
        t = time.perf_counter()
        if cfg.level == "mjx":
            f = _mjx_series(plant, designs[c].K, scenario, c, variant, env, sim, observer)
        else:
            traj, _ = rollout_env(plant, designs[c].K, scenario, c, env, dataclasses.replace(sim, record=True),
                                  augment_of(variant), observer)
            f = env_series_frame(c, variant, traj)
        f.insert(0, "case", case)
        f.insert(1, "cell", cell)
        f.insert(2, "seed", seed)
        frames.append(f)
        log(f"  worst seed {seed} of cell {cell} ({case}) re-flown in {time.perf_counter() - t:.1f} s")
    return pd.concat(frames, ignore_index=True) if frames else None


def _mjx_series(plant: Plant, K: dict, scenario: Scenario, controller: str, variant: str, env: Any, sim: Sim,
                observer: ObserverGains, every: int = 10) -> pd.DataFrame:
    """One MJX-level rollout re-flown with recording, every `every`-th tick, in the columns of
    `environment.paper.env_series_frame` (the joint torques as `tau_1..7`)."""
    from uavland_jax.arm.control import from_K
    from uavland_jax.environment.mjx_level import Compensation, rollout_env_mjx
    from uavland_jax.results import series_frame

    _, rec = rollout_env_mjx(plant, from_K(controller, K), env, Compensation.of(augment_of(variant)),
                             scenario=scenario, observer=observer, dt_sim=sim.dt, t_max=sim.t_final, batch="map",
                             dtype=jnp.dtype(sim.dtype), record=True)
    r = {f: np.asarray(getattr(rec, f))[::every] for f in rec._fields}
    frame = series_frame(controller, dict(t=r["t"], r_cm=r["r_cm"], r_ee=r["r_ee"], euler=r["Phi"], w=r["w"],
                                          a_EE=r["u"][:, :3], d_tau_att=r["u"][:, 3:], setpoint=r["target"],
                                          segment=r["idx"], tau=r["ctrl"][:, :7]))
    frame.insert(1, "variant", variant)
    for key, values in (("deck", r["deck"]), ("v_air", r["v_air"]), ("tau_att", r["ctrl"][:, 8:11]),
                        ("d_hat", r["d_hat"])):
        for i, axis in enumerate("xyz"):
            frame[f"{key}_{axis}"] = values[:, i]
    return frame


def load_envelope(path: str | Path) -> tuple[dict[str, Any], pd.DataFrame, pd.DataFrame, pd.DataFrame | None,
                                             pd.DataFrame | None]:
    """(manifest, cells, compare, rows or None, worst series or None) of an envelope results folder."""
    from uavland_jax.errors import ConfigError

    path = Path(path)
    if not (path / MANIFEST).exists():
        raise ConfigError(f"{path}: expected an envelope results folder with {MANIFEST}, found none")
    manifest = json.loads((path / MANIFEST).read_text())
    if manifest.get("kind") != "envelope":
        raise ConfigError(f"{path / MANIFEST}: expected kind 'envelope', found {manifest.get('kind')!r}")
    read = lambda name: pd.read_parquet(path / name) if (path / name).exists() else None  # noqa: E731
    return manifest, read(CELLS), read(COMPARE), read(ROWS), read(WORST)


__all__ = ["CELLS", "COMPARE", "MANIFEST", "OWN_FILES", "ROWS", "WORST", "augment_of", "load_envelope", "machine",
           "quantile_name", "run_envelope"]
