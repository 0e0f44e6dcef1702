"""Envelope rollouts end to end at the hinge or the MJX level: cells x seeds judged and reduced on the
device, the summaries written as parquet (`uavland_jax.envelope.run_envelope`).

A sea-state envelope (Hs x Tp grid of --cells cells, the `environments/moderate.toml` ship, pad
and limits, with wind and sensing off unless --wind / --sensing), one controller and variant,
rollouts of --t-max s at 1 kHz, --rollouts in all (seeds per cell = rollouts / cells), no rows.
Each run is timed end to end (config to parquet written, compiling included) and, with --repeat
2, again with the programs read from a persistent compile cache (a warm run; `cache_files`
counts its entries: 0 means nothing was cached and the second run compiled again). The design targets
on one GPU: at the hinge level 1e6 rollouts of 20 s in under 60 s, at the MJX level (`--level mjx`:
the arm on the prescribed-motion deck, vmapped on a GPU, `lax.map` on a CPU) 1e4. One JSON line per
run. On a GPU:

  python benchmarks/bench_envelope.py --rollouts 1000000 --cells 100 --t-max 20 --repeat 2
  python benchmarks/bench_envelope.py --level mjx --rollouts 10000 --cells 100 --t-max 20 --repeat 2

and on a CPU at a small size, e.g. --rollouts 64 --cells 4 --t-max 2 (hinge) or --level mjx
--rollouts 4 --cells 2 --t-max 0.5 (several minutes of compiling).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time

import jax

import uavland_jax  # noqa: F401  (turns on float64 support)
from uavland_jax.envelope import parse, run_envelope

jax.config.update("jax_default_matmul_precision", "highest")  # no TF32 surprises on the GPU


def config(rollouts: int, cells: int, t_max: float, controller: str, variant: str, dtype: str, chunk: int,
           n_waves: int, wind: bool, sensing: bool, level: str = "hinge") -> dict:
    side = max(1, int(round(math.sqrt(cells))))
    n_hs, n_tp = side, max(1, cells // side)
    seeds = max(1, rollouts // (n_hs * n_tp))
    env = {"deck": {"lever": [-40.0, 0.0, 6.0], "ramp": 2.0,
                    "sea": {"Hs": 2.0, "Tp": 8.0, "heading_deg": 150.0, "n_waves": n_waves}},
           "limits": {}}
    if wind:
        env["wind"] = {"speed": 8.0, "direction_deg": 180.0, "turbulence": {"W20": 8.0, "height": 10.0}}
    if sensing:
        env["sensing"] = {"latency": 10, "noise": {"position": 0.002, "velocity": 0.01, "angle_deg": 0.2,
                                                   "rate": 0.01}}
    return {"name": "bench_envelope", "level": level, "controllers": [controller], "variants": [variant],
            "seeds": seeds, "t_max": t_max, "dtype": dtype, "environment": env,
            "axes": {"Hs": {"linspace": [0.5, 4.0, n_hs]}, "Tp": {"linspace": [6.0, 12.0, n_tp]}},
            "criterion": {"max_tilt_deg": 10.0, "max_path_dev": 0.1, "max_torque_frac": 1.5, "max_sat_time": 0.2,
                          "max_rel_speed": 0.5},
            "output": {"rows": False, "chunk": chunk}, "report": {"worst": []}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--level", default="hinge", choices=["hinge", "mjx"])
    ap.add_argument("--rollouts", type=int, default=64)
    ap.add_argument("--cells", type=int, default=4)
    ap.add_argument("--t-max", type=float, default=2.0)
    ap.add_argument("--controller", default="decoupling")
    ap.add_argument("--variant", default="as printed")
    ap.add_argument("--dtype", default="float64", choices=["float64", "float32"])
    ap.add_argument("--chunk", type=int, default=65536, help="rollouts per device call (whole cells)")
    ap.add_argument("--n-waves", type=int, default=32)
    ap.add_argument("--wind", action="store_true")
    ap.add_argument("--sensing", action="store_true")
    ap.add_argument("--repeat", type=int, default=1, help="2: a second, warm-cache run")
    args = ap.parse_args()
    cfg = parse(config(args.rollouts, args.cells, args.t_max, args.controller, args.variant, args.dtype, args.chunk,
                       args.n_waves, args.wind, args.sensing, args.level))
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as out:
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        for i in range(args.repeat):
            t0 = time.perf_counter()
            m = run_envelope(cfg, f"{out}/run{i}")
            wall = time.perf_counter() - t0
            steps = int(round(m["t_final_s"] / m["dt_s"]))
            print(json.dumps({
                "run": "cold" if i == 0 else "warm cache", "level": args.level, "device": m["machine"]["devices"],
                "rollouts": m["rollouts"],
                "cells": m["cells"], "seeds": m["seeds"], "t_final_s": m["t_final_s"], "steps": steps,
                "dtype": args.dtype, "n_waves": args.n_waves, "wind": args.wind, "sensing": args.sensing,
                "controller": args.controller, "variant": args.variant, "chunk": args.chunk,
                "end_to_end_s": round(wall, 3), "summaries_written_s": round(m["timings"]["summaries_written_s"], 3),
                "rollouts_per_s": float(f"{m['rollouts'] / wall:.4g}"),
                "steps_per_s": float(f"{m['rollouts'] * steps / wall:.4g}"),
                "cache_files": len(os.listdir(cache)), "commit": m["commit"]}), flush=True)


if __name__ == "__main__":
    main()
