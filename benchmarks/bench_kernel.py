"""Benchmark: the gain design with diagnostics, XLA path against the fused Pallas kernel.

`design(plant, c, backend="xla")` and `design(plant, c, backend="pallas")` for the three
controllers on random plants (bench_design.random_plants), float64. Rules as bench_design:
warm-up excluded (its time is reported as compile), median of repeats, block_until_ready, and the
two results compared in the same run: the largest relative difference of K over the designs that
are ok in both (scaled by the largest |K| of the design), and the share of designs whose `reason`
differs (borderline designs near POLE_TOL or CTRB_TOL can flip; a larger share is an error).

    python benchmarks/bench_kernel.py --sizes 1000000 10000000 --repeats 3 --out kernel.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from bench_design import coupled_models_numpy, peer_python_control, random_plants, timed  # noqa: E402

import uavland_jax as ul  # noqa: E402
from uavland_jax.placement import kernel  # noqa: E402

# (n states, p inputs, K given) of each axis a design places with the kernel, per controller
# (controllers.design, paper model); the axes of one signature share one kernel
# (placement_pallas_many), so a design compiles len(set(AXES[c])) kernels
AXES = {"model_free": [(3, 1, False)] * 3, "coupled": [(5, 1, False)] * 2 + [(3, 1, False)],
        "decoupling": [(6, 2, True)] * 2 + [(3, 1, False)] * 2}
H100_FP64 = 34e12  # [op/s] FP64 without tensor cores, SXM (NVIDIA's datasheet)
H100_BW = 3.35e12  # [B/s] HBM3, SXM


SLOW = ("div", "sqrt", "rsqrt")  # several FP64 instructions each on a GPU (Newton iterations)


def _count(jaxpr, mult: int = 1, slow: bool = False) -> int:
    """Equations of a jaxpr, loops times their trip count; only divisions and roots if `slow`."""
    total = 0
    for e in jaxpr.eqns:
        if e.primitive.name == "scan":
            total += _count(e.params["jaxpr"].jaxpr, mult * e.params["length"], slow)
        elif "jaxpr" in e.params:
            total += _count(getattr(e.params["jaxpr"], "jaxpr", e.params["jaxpr"]), mult, slow)
        elif not slow or e.primitive.name in SLOW:
            total += mult
    return total


def kernel_cost(controller: str) -> tuple[int, int, int]:
    """(elementwise operations, of them divisions and square roots, bytes read and written) per
    design in the kernels of a design, summed over its axes (each axis is a lane of its
    signature's kernel): every jaxpr equation of the lane code once per lane (loops times their
    trip count), a lower bound on instructions (a division or square root is several)."""

    ops = slow = nbytes = 0
    for n, p, given in AXES[controller]:
        n_in = kernel.n_inputs(n, p, given)
        jaxpr = jax.make_jaxpr(lambda *xs, n=n, p=p, given=given: kernel.lanes_of(n, p, given, list(xs)))
        jx = jaxpr(*[jax.numpy.ones(8) for _ in range(n_in)]).jaxpr
        ops += _count(jx)
        slow += _count(jx, slow=True)
        n_f64, n_i32 = kernel.n_outputs(n, given)
        nbytes += 8 * (n_in + n_f64) + 4 * n_i32
    return ops, slow, nbytes


def compare(a: ul.Design, b: ul.Design) -> tuple[float, float]:
    """(max relative K difference over designs ok in both, share of designs whose reason differs)."""
    worst, flips, n = 0.0, 0, 0
    for ax in a.placements:
        pa, pb = a.placements[ax], b.placements[ax]
        ok = np.asarray(pa.ok & pb.ok).reshape(-1)
        Ka = np.asarray(pa.K).reshape(ok.size, -1)[ok]
        Kb = np.asarray(pb.K).reshape(ok.size, -1)[ok]
        if Ka.size:
            scale = np.max(np.abs(Ka), axis=1, keepdims=True)
            worst = max(worst, float(np.max(np.abs(Ka - Kb) / scale)))
        flips += int(np.sum(np.asarray(pa.reason) != np.asarray(pb.reason)))
        n += ok.size
    return worst, flips / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--controllers", nargs="+", default=list(ul.CONTROLLERS))
    ap.add_argument("--cap-python-control", type=int, default=300,
                    help="coupled designs done by python-control's acker in a loop (the peer), 0: none")
    ap.add_argument("--split", action="store_true",
                    help="run the 6-state signature's controllability measure as a kernel of its own "
                         "(kernel.SPLIT), as placement_pallas_many(split=True)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    if args.split:
        kernel.SPLIT = frozenset({(6, 2, True)})
    dev = jax.devices()[0]
    print(f"device: {getattr(dev, 'device_kind', dev.platform)}; jax {jax.__version__}; float64", flush=True)
    rows = []
    for c in args.controllers:
        ops, slow, nbytes = kernel_cost(c)
        floor = max(ops / H100_FP64, nbytes / H100_BW)
        print(f"{c:<11} {len(set(AXES[c]))} kernel(s): {ops} elementwise ops ({slow} divisions or roots) and "
              f"{nbytes} B per design; H100 floor "
              f"{1 / floor:.3g} designs/s ({'compute' if ops / H100_FP64 > nbytes / H100_BW else 'memory'} bound)",
              flush=True)
    for n in args.sizes:
        plant = jax.device_put(random_plants(n))
        for c in args.controllers:
            row = dict(controller=c, designs=n)
            outs = {}
            for backend in ("xla", "pallas"):
                fn = jax.jit(lambda p, c=c, b=backend: ul.design(p, c, backend=b))
                t0 = time.perf_counter()
                try:
                    t, compile_s, outs[backend] = timed(fn, plant, repeats=args.repeats)
                except Exception as e:  # report and go on: a failed lowering is a result too
                    print(f"{n:>10} {c:<11} {backend:<6} failed after {time.perf_counter() - t0:.1f} s: "
                          f"{type(e).__name__}: {str(e)[:300]}", flush=True)
                    row[f"{backend}_error"] = f"{type(e).__name__}: {str(e)[:300]}"
                    continue
                row[f"{backend}_s"], row[f"{backend}_compile_s"] = t, compile_s
                print(f"{n:>10} {c:<11} {backend:<6} {t * 1e3:10.2f} ms  {n / t:10.3g} designs/s  "
                      f"compile {compile_s:.1f} s", flush=True)
            if len(outs) == 2:
                row["K_rel_diff"], row["reason_flips"] = compare(outs["xla"], outs["pallas"])
                row["speedup"] = row["xla_s"] / row["pallas_s"]
                print(f"{n:>10} {c:<11} pallas/xla speedup {row['speedup']:.2f}x; K rel diff "
                      f"{row['K_rel_diff']:.1e}; reason differs for {row['reason_flips']:.1e} of designs",
                      flush=True)
            if c == "coupled" and "pallas" in outs and args.cap_python_control > 0:
                # the peer a user would use instead, on the first designs of the same batch, in this run
                k = min(n, args.cap_python_control)
                sub = jax.tree.map(lambda x, k=k: x[:k], plant.broadcast())
                pc_per, K2_pc = peer_python_control(coupled_models_numpy(sub), k)
                K2 = np.asarray(outs["pallas"].K["x"][:k, 0])
                row["python_control_per_s"] = 1 / pc_per
                row["python_control_designs"] = k
                row["K2_vs_python_control"] = float(np.max(np.abs(K2 - K2_pc) / np.maximum(np.abs(K2_pc), 1.0)))
                row["pallas_over_python_control"] = (n / row["pallas_s"]) * pc_per
                print(f"{n:>10} {c:<11} python-control acker loop ({k} designs, rate extrapolated to {n}): "
                      f"{1 / pc_per:.3g} designs/s; pallas/python-control {row['pallas_over_python_control']:.3g}x; "
                      f"K2 vs python-control max rel {row['K2_vs_python_control']:.1e}", flush=True)
            rows.append(row)
            if args.out:  # after every case, so a run cut off keeps what it finished
                Path(args.out).write_text(json.dumps(dict(device=str(dev), jax=jax.__version__,
                                                          split=sorted(kernel.SPLIT), rows=rows), indent=1))


if __name__ == "__main__":
    main()
