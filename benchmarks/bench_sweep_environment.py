"""Benchmark: the mjx sweep level with `[environment]` beside the same sweep without it.

One chunk of a sweep config (default `sweeps/paper_moderate_mjx.toml`) through the sweep's chunk
function (`sweep.evaluate.chunk_function`: parameters, gains, the mjx level's columns), first with
its `[environment]` (`sweep.levels.mjx_environment`: B designs x S seeds of disturbed MJX rollouts)
and then with the table removed (`sweep.levels.mjx`: B undisturbed rollouts on the fixed base).
The designs are the config's, repeated to `--designs` (random hinge lengths l in [0.05, 0.07] m
replace the config's plant, so that every design is its own configuration). Compilation is timed
apart (the first call); the rates are the best of `--repeat` calls after it. Prints one JSON line
per variant: device, designs, seeds, ticks per rollout, compile_s, s per chunk, rollouts/s and
ticks/s (one 1 kHz closed-loop tick of one rollout), and for the environment the ratio of its
ticks/s to the undisturbed ones (the environment's cost). On one GPU:

  python benchmarks/bench_sweep_environment.py --designs 512 --seeds 8 --timeout 0.5

and on a CPU with the defaults (8 designs, the config's seeds). Not a test.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp

import uavland_jax  # noqa: F401  (float64 on)
from uavland_jax.sweep import load_config, parse
from uavland_jax.sweep.cases import cases
from uavland_jax.sweep.evaluate import chunk_function
from uavland_jax.sweep.levels.mjx import n_ticks
from uavland_jax.sweep.sampling import DesignSpace

ROOT = Path(__file__).resolve().parent.parent


def _config(path: str, designs: int, seeds: int | None, timeout: float | None, environment: bool):
    base = load_config(path).canonical()
    data = {**base, "controllers": ["decoupling"], "levels": ["mjx"], "seed": 0,
            "plant": {"l": {"uniform": [0.05, 0.07]}}, "sampling": {**base.get("sampling", {}), "n": designs},
            "run": {**base.get("run", {}), "chunk_size": designs}}
    if timeout is not None:
        data["scenario"] = {**data.get("scenario", {}), "timeout": timeout}
    if not environment:
        data.pop("environment", None)
    elif seeds is not None:
        data["environment"] = {**data["environment"], "seeds": seeds}
    return parse(data)


def bench(config, repeat: int) -> dict:
    space = DesignSpace(config)
    case = cases(config)[0]
    fn = chunk_function(space, case, config.run.chunk_size)
    table = jnp.asarray(space.table, jnp.float64)
    t0 = time.perf_counter()
    jax.block_until_ready(fn(jnp.int64(0), table))
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(jnp.int64(0), table))
        best = min(best, time.perf_counter() - t0)
    seeds = config.environment.seeds if config.environment is not None else 1
    rollouts = config.run.chunk_size * seeds
    ticks = n_ticks(space)
    return {"device": jax.devices()[0].device_kind, "backend": jax.default_backend(),
            "environment": config.environment is not None, "designs": config.run.chunk_size, "seeds": seeds,
            "ticks": ticks, "compile_s": round(first - best, 3), "chunk_s": round(best, 4),
            "rollouts_per_s": round(rollouts / best, 2), "ticks_per_s": round(rollouts * ticks / best, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default=str(ROOT / "sweeps" / "paper_moderate_mjx.toml"))
    ap.add_argument("--designs", type=int, default=8, help="designs per chunk (one chunk is timed)")
    ap.add_argument("--seeds", type=int, default=None, help="override [environment] seeds")
    ap.add_argument("--timeout", type=float, default=None, help="override [scenario] timeout [s per segment]")
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    plain = bench(_config(args.config, args.designs, args.seeds, args.timeout, False), args.repeat)
    print(json.dumps(plain), flush=True)
    env = bench(_config(args.config, args.designs, args.seeds, args.timeout, True), args.repeat)
    env["ratio"] = round(env["ticks_per_s"] / plain["ticks_per_s"], 4)
    print(json.dumps(env), flush=True)


if __name__ == "__main__":
    main()
