"""Benchmark: where the fused kernel's cold start goes, and what shortens it.

Every variant runs in a fresh process (no in-process compilation or Triton cache carries over),
on the decoupling design (paper model, float64) at one chunk of random plants:

* `whole`: the jitted design as the sweep compiles it, split as `kernel.SPLIT` (the default);
  `whole_nosplit` / `whole_split`: every signature fused / split;
* `sig_<name>`: one signature's kernels alone (which of them dominates the compile);
* `threads`: the signatures' jitted functions lowered and compiled at once from a thread pool
  (`jax.stages.Lowered.compile` releases the GIL), then run: the wall time a design would need
  if it compiled its kernels concurrently.

For each: trace+lower [s], compile [s], first run [s], and the warm throughput [designs/s]
(median of --repeats). With --sweep, also the wall time of a cold `uavland sweep CONFIG` with
`backend = "pallas"` (subprocess, compile included).

    python benchmarks/bench_coldstart.py --chunk 262144 --repeats 3 --sweep sweeps/million_maps.toml
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

VARIANTS = ("whole", "whole_nosplit", "whole_split", "sig_n6_p2_K", "sig_n3_p1", "threads")


def _child(variant: str, chunk: int, repeats: int) -> dict:
    import jax
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_design import random_plants

    import uavland_jax as ul
    from uavland_jax.placement import kernel

    plants = random_plants(chunk, seed=0)
    real = kernel.placement_pallas_many

    row: dict = {"variant": variant, "chunk": chunk, "device": jax.devices()[0].device_kind,
                 "jax": jax.__version__}
    t0 = time.perf_counter()
    if variant.startswith("whole"):
        split = {"whole": None, "whole_nosplit": False, "whole_split": True}[variant]
        if split is not None:
            kernel.SPLIT = frozenset({(6, 2, True)}) if split else frozenset()
        fn = jax.jit(lambda p: ul.design(p, "decoupling", backend="pallas").K)
        lowered = fn.lower(plants)
        t1 = time.perf_counter()
        compiled = lowered.compile()
        t2 = time.perf_counter()
        jax.block_until_ready(compiled(plants))
        t3 = time.perf_counter()
        run = lambda: compiled(plants)  # noqa: E731
    else:
        # the design's kernel problems as concrete arrays, grouped by signature as the kernel groups them
        fn_design = jax.jit(lambda p: _problems(ul, p))
        probs = fn_design(plants)
        groups: dict[str, dict] = {}
        for name, prob in probs.items():
            A, B, _, K = prob
            sig = f"n{A.shape[-1]}_p{B.shape[-1]}" + ("_K" if K is not None else "")
            groups.setdefault(sig, {})[name] = prob
        if variant.startswith("sig_"):
            groups = {variant[4:]: groups[variant[4:]]}
        fns = {sig: jax.jit(lambda g: {k: v.K for k, v in real(g).items()}) for sig in groups}
        t0 = time.perf_counter()
        lowered = {sig: fns[sig].lower(g) for sig, g in groups.items()}
        t1 = time.perf_counter()
        if variant == "threads":
            with concurrent.futures.ThreadPoolExecutor(len(lowered)) as pool:
                compiled = dict(zip(lowered, pool.map(lambda lo: lo.compile(), lowered.values()), strict=True))
        else:
            compiled = {sig: lo.compile() for sig, lo in lowered.items()}
        t2 = time.perf_counter()
        jax.block_until_ready([compiled[s](groups[s]) for s in compiled])
        t3 = time.perf_counter()
        run = lambda: [compiled[s](groups[s]) for s in compiled]  # noqa: E731
        row["signatures"] = sorted(groups)
    times = []
    for _ in range(repeats):
        s = time.perf_counter()
        jax.block_until_ready(run())
        times.append(time.perf_counter() - s)
    row.update(lower_s=t1 - t0, compile_s=t2 - t1, first_run_s=t3 - t2,
               designs_per_s=chunk / float(np.median(times)) if variant.startswith(("whole", "threads")) else None,
               run_s=float(np.median(times)))
    return row


def _problems(ul, plants):
    """The decoupling design's kernel problems (axis -> (A, B, poles, K or None)), paper model."""
    from uavland_jax.controllers import decoupling_K, default_poles
    from uavland_jax.models import decoupling_model

    poles = default_poles("decoupling")
    out = {}
    for ax in ("x", "y"):
        A, B = decoupling_model(plants, ax, "paper")
        out[ax] = (A, B, poles[ax], decoupling_K(plants, poles[ax], ax))
    for ax in ("z", "psi"):
        A, B = decoupling_model(plants, ax, "paper")
        out[ax] = (A, B, poles[ax], None)
    return out


def _cold_sweep(config: str) -> dict:
    text = Path(config).read_text()
    text = re.sub(r"^\[run\]\s*$", '[run]\nbackend = "pallas"', text, count=1, flags=re.M)
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "pallas.toml"
        cfg.write_text(text)
        s = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "uavland_jax.cli", "sweep", str(cfg), "--out",
                               str(Path(tmp) / "out")], capture_output=True, text=True)
        wall = time.perf_counter() - s
    return {"variant": "cold_sweep", "config": config, "wall_s": wall, "rc": proc.returncode,
            "tail": (proc.stdout + proc.stderr)[-600:]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chunk", type=int, default=262144)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    ap.add_argument("--sweep", default=None, help="also time a cold `uavland sweep` of this config (pallas)")
    ap.add_argument("--out", default=None, help="JSON lines file")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print("ROW " + json.dumps(_child(args.child, args.chunk, args.repeats)))
        return
    rows = []
    for variant in args.variants:
        s = time.perf_counter()
        proc = subprocess.run([sys.executable, __file__, "--child", variant, "--chunk", str(args.chunk),
                               "--repeats", str(args.repeats)], capture_output=True, text=True,
                              env={**os.environ, "JAX_ENABLE_X64": "1"})
        found = [ln[4:] for ln in proc.stdout.splitlines() if ln.startswith("ROW ")]
        row = json.loads(found[0]) if found else {"variant": variant, "error": proc.stderr[-800:]}
        row["process_s"] = time.perf_counter() - s
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.sweep:
        rows.append(_cold_sweep(args.sweep))
        print(json.dumps(rows[-1]), flush=True)
    if args.out:
        Path(args.out).write_text("".join(json.dumps(r) + "\n" for r in rows))


if __name__ == "__main__":
    main()
