"""Closed-loop full-system throughput: MJX (batched, float32 and float64) beside MuJoCo C.

Each configuration runs the whole control scheme of `uavland_jax.arm` (arm torque law (21) with
(19), outer loop, UAV PD (7), set-point switching, metrics) at 1 kHz for `--ticks` steps. MJX:
`vmap` over the batch on a GPU (`lax.map` on a CPU), one jitted call per (dtype, batch), timed on
its second call (the first compiles). MuJoCo C: `arm.reference.rollout_c` (numpy controller,
mj_step1/mj_step2) in one process per host core. Configurations: UAV m and l drawn uniformly,
controllers model-free / coupled (exact-model gains) / decoupling in turn.

Usage:
  python benchmarks/bench_mjx.py --out DIR [--batches 1024 4096 16384 65536] [--ticks 1000]
Writes DIR/bench_mjx.json and DIR/bench_mjx.md (rewritten after every measurement).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import platform
import subprocess
import time


def _c_worker(args):
    seed, ticks = args
    import numpy as np

    from uavland_jax import Plant
    from uavland_jax.arm.control import paper_gains
    from uavland_jax.arm.reference import rollout_c

    rng = np.random.default_rng(seed)
    names = ("model_free", "coupled_exact", "decoupling")
    plant = Plant.ardrone(m=rng.uniform(0.4, 0.56), l=rng.uniform(0.04, 0.08))
    t0 = time.perf_counter()
    tr = rollout_c(plant, paper_gains()[names[seed % 3]], ticks * 1e-3)
    return len(tr.t), time.perf_counter() - t0


def bench_c(ticks: int, n_procs: int, tasks_per_proc: int = 2) -> dict:
    """MuJoCo C closed loop on `n_procs` processes; steps/s over the whole pool."""
    env = os.environ.get("JAX_PLATFORMS")
    os.environ["JAX_PLATFORMS"] = "cpu"  # the workers must not touch the GPU
    try:
        ctx = mp.get_context("spawn")
        with ctx.Pool(n_procs) as pool:
            pool.map(_c_worker, [(k, 10) for k in range(n_procs)])  # warm up imports
            t0 = time.perf_counter()
            res = pool.map(_c_worker, [(k, ticks) for k in range(n_procs * tasks_per_proc)])
            wall = time.perf_counter() - t0
    finally:
        if env is None:
            os.environ.pop("JAX_PLATFORMS", None)
        else:
            os.environ["JAX_PLATFORMS"] = env
    steps = sum(r[0] for r in res)
    per_proc = [r[0] / r[1] for r in res]
    return dict(engine="mujoco-c", processes=n_procs, configs=len(res), ticks=ticks, steps=steps,
                wall_s=wall, steps_per_s=steps / wall, steps_per_s_per_process=sum(per_proc) / len(per_proc))


def _configs(batch: int, seed: int = 0):
    import jax.numpy as jnp
    import numpy as np

    from uavland_jax import Plant
    from uavland_jax.arm.control import OuterGains, paper_gains

    rng = np.random.default_rng(seed)
    g = paper_gains()
    names = ("model_free", "coupled_exact", "decoupling")
    # by indexing the three stacked gains, not by stacking `batch` arrays: a jnp.stack of 16384
    # operands is a 16384-operand concatenate, which on the H100 did not even finish compiling in
    # 280 s (the earlier "16384 never finished" of this benchmark was this, not MJX)
    which = np.arange(batch) % 3
    K = jnp.stack([g[n].K for n in names])[which]
    w = jnp.stack([g[n].use_cm for n in names])[which]
    plant = Plant.ardrone(m=rng.uniform(0.4, 0.56, batch), l=rng.uniform(0.04, 0.08, batch))
    return plant, OuterGains(K=K, use_cm=w)


def bench_mjx(batch: int, dtype: str, ticks: int) -> tuple[dict, object]:
    import jax
    import jax.numpy as jnp

    from uavland_jax.arm.rollout import prepare, rollout

    plant, outer = _configs(batch)
    kw = dict(t_max=ticks * 1e-3, dtype=jnp.dtype(dtype))
    # ahead of time, so that tracing, XLA compilation and the first run are timed apart
    fn, args, dname, _ = prepare(plant, outer, **kw)
    with jax.enable_x64(dname != "float32"):
        t0 = time.perf_counter()
        lowered = fn.lower(*args)
        t_lower = time.perf_counter() - t0
        print(f"  {dtype} batch {batch}: traced in {t_lower:.1f} s", flush=True)
        t0 = time.perf_counter()
        compiled = lowered.compile()
        t_compile = time.perf_counter() - t0
        print(f"  {dtype} batch {batch}: compiled in {t_compile:.1f} s", flush=True)
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        t_first = time.perf_counter() - t0
        print(f"  {dtype} batch {batch}: first run {t_first:.2f} s", flush=True)
    t0 = time.perf_counter()
    metrics, _ = rollout(plant, outer, **kw)  # the public path, warm (same jitted function)
    jax.block_until_ready(metrics)
    wall = time.perf_counter() - t0
    steps = batch * ticks
    row = dict(engine="mjx", dtype=dtype, batch=batch, ticks=ticks, steps=steps, wall_s=wall,
               trace_s=t_lower, compile_s=t_compile, first_run_s=t_first,
               compile_and_first_run_s=t_lower + t_compile + t_first, steps_per_s=steps / wall)
    return row, metrics


def _card() -> str:
    import jax

    d = jax.devices()[0]
    name = getattr(d, "device_kind", str(d))
    try:
        smi = subprocess.run(["nvidia-smi", "--query-gpu=name,memory.total,driver_version", "--format=csv,noheader"],
                             capture_output=True, text=True, timeout=20).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        smi = ""
    return f"{name} ({d.platform})" + (f"; nvidia-smi: {smi}" if smi else "")


def _write(out: str, result: dict) -> None:
    with open(os.path.join(out, "bench_mjx.json"), "w") as f:
        json.dump(result, f, indent=2)
    lines = ["# Closed-loop MJX benchmark\n", f"card: {result['card']}  ", f"host: {result['host']}  ",
             f"jax {result['jax']}, mujoco {result['mujoco']}, ticks per rollout {result['ticks']} (1 kHz)\n",
             "| engine | dtype | batch | steps/s | wall [s] | compile+first [s] |",
             "| --- | --- | --- | --- | --- | --- |"]
    for r in result["mjx"]:
        lines.append(f"| mjx | {r['dtype']} | {r['batch']} | {r['steps_per_s']:.3e} | {r['wall_s']:.2f} | "
                     f"{r['compile_and_first_run_s']:.1f} |")
    c = result.get("c")
    if c:
        lines.append(f"| mujoco C, {c['processes']} processes | float64 | {c['configs']} | {c['steps_per_s']:.3e} | "
                     f"{c['wall_s']:.2f} | - |")
        lines.append(f"\nC per process: {c['steps_per_s_per_process']:.3e} steps/s")
    if result.get("f32_vs_f64"):
        lines.append(f"\nfloat32 vs float64 (batch {result['f32_vs_f64']['batch']}): {result['f32_vs_f64']}")
    with open(os.path.join(out, "bench_mjx.md"), "w") as f:
        f.write("\n".join(lines) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".")
    ap.add_argument("--batches", type=int, nargs="+", default=[1024, 4096, 16384, 65536])
    ap.add_argument("--batches64", type=int, nargs="+", default=None, help="float64 batches (default: --batches)")
    ap.add_argument("--ticks", type=int, default=1000)
    ap.add_argument("--dtypes", nargs="+", default=["float32", "float64"])
    ap.add_argument("--c-procs", type=int, default=os.cpu_count())
    ap.add_argument("--c-ticks", type=int, default=2000)
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)

    import jax
    import mujoco
    import numpy as np

    import uavland_jax  # noqa: F401  (turns on x64)

    result = dict(card=_card(), host=f"{platform.node()} {os.cpu_count()} cores", jax=jax.__version__,
                  mujoco=mujoco.__version__, ticks=args.ticks, mjx=[], c=None, f32_vs_f64=None)
    print(result["card"], flush=True)
    _write(args.out, result)
    if args.c_procs > 0:  # first: cheap, and kept if a long MJX run is cut off
        result["c"] = bench_c(args.c_ticks, args.c_procs)
        print(result["c"], flush=True)
        _write(args.out, result)
    first = {}
    for dtype in args.dtypes:
        batches = args.batches64 if (dtype == "float64" and args.batches64) else args.batches
        for batch in batches:
            row, metrics = bench_mjx(batch, dtype, args.ticks)
            print(row, flush=True)
            result["mjx"].append(row)
            if batch == min(batches):
                first[dtype] = jax.tree_util.tree_map(np.asarray, metrics)
            _write(args.out, result)
    if len(first) == 2 and first["float32"].mse_pos.shape == first["float64"].mse_pos.shape:
        a, b = first["float32"], first["float64"]
        rel = lambda x, y: float(np.nanmax(np.abs(x - y) / np.maximum(np.abs(y), 1e-30)))  # noqa: E731
        result["f32_vs_f64"] = dict(batch=int(a.mse_pos.shape[0]), status_equal=bool(np.all(a.status == b.status)),
                                    rel_mse_pos=rel(a.mse_pos, b.mse_pos), rel_tau_peak=rel(a.tau_peak, b.tau_peak),
                                    rel_mse_att=rel(a.mse_att, b.mse_att))
        print(result["f32_vs_f64"], flush=True)
        _write(args.out, result)
    best = max((r["steps_per_s"] for r in result["mjx"]), default=float("nan"))
    if result["c"]:
        result["speedup_best_mjx_over_c"] = best / result["c"]["steps_per_s"]
        print("best MJX / C:", result["speedup_best_mjx_over_c"], flush=True)
        _write(args.out, result)


if __name__ == "__main__":
    main()
