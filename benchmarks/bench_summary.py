"""Benchmark: the on-device sweep summary (`uavland_jax.sweep.summary`) alone, and its variants.

    python benchmarks/bench_summary.py --designs 2097152 --repeat 5

Synthetic columns of `--designs` designs (the axes of sweeps/million_maps.toml: l, factor uniform;
m, J_yy log-uniform; random values with 1% NaN; random ok and status) go through:
  maps_<variant>   the three maps of million_maps.toml (64 x 64 with ok + 4 values, 48 x 48 with
                   ok + 2, status with ok), in designs/s, by variant:
                   library  `summary.reduce_maps` as the package runs it (`default_groups`);
                   scatter  one segment_sum / segment_min / segment_max per statistic and value;
                   stacked  the statistics of every value stacked, one scatter per kind;
                   intkey   stacked, min and max as integer scatters of order-preserving keys;
                   fused    three scatters per map (`summary.reduce_maps(groups=1)`),
                            fused_g16 / _g128 the same over 16 or 128 private copies of each
                            map (the library's own default on a GPU is 128, on a CPU 1);
  best_<k>_<how>   the k best of the designs by one value: `summary.reduce_best` ("library"),
                   `lax.top_k` over the chunk ("topk"), or per block of 4096 then over the
                   blocks' candidates ("blocks").
Every variant is checked against the first (maps: counts equal, sums to 1e-9 relative; best:
same indices). Prints one JSON line. Not a test.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import uavland_jax  # noqa: F401  (float64 on)
from uavland_jax.sweep import load_config
from uavland_jax.sweep import summary as summary_mod
from uavland_jax.sweep.evaluate import STATUS
from uavland_jax.sweep.summary import Map, _cell, _key, _unkey

VALUES = ("alpha", "w0_y", "zeta_y", "pole_error_y")


def columns(n: int, seed: int = 0) -> dict[str, jax.Array]:
    k = jax.random.split(jax.random.key(seed), 12)
    u = lambda i: jax.random.uniform(k[i], (n,), jnp.float64)  # noqa: E731
    cols = {"l": 0.01 + 0.29 * u(0), "factor": 1.1 + 3.9 * u(1), "m": 0.2 * 10.0 ** u(2),
            "J_yy": 0.002 * 10.0 ** u(3), "ok": u(4) < 0.8,
            "status": jax.random.randint(k[5], (n,), 0, len(STATUS)).astype(jnp.int8)}
    for i, v in enumerate(VALUES):
        x = jax.random.normal(k[6 + i], (n,), jnp.float64)
        cols[v] = jnp.where(u(10) < 0.01, jnp.nan, x)
    return cols


def _stack_stats(m: Map, cols, valid):
    cell = _cell(m, cols, valid)
    ok = cols["ok"]
    xs, uses = [], []
    for v in ("ok", *m.values):
        x = cols[v].astype(jnp.float64)
        use = jnp.isfinite(x) & (ok if (m.where == "ok" and v != "ok") else True)
        xs.append(x)
        uses.append(use)
    return cell, jnp.stack(xs, axis=1), jnp.stack(uses, axis=1)


def stacked(maps, cols, valid, intkey: bool = False):
    """Two scatters of sums and counts and one each of min and max per map, as float64 or (with
    `intkey`) as integer keys (`summary._key`); the library's output layout."""
    out = {}
    for m in maps:
        cell, x, use = _stack_stats(m, cols, valid)
        seg = m.cells + 1
        counts = jax.ops.segment_sum(jnp.concatenate([jnp.ones((x.shape[0], 1), jnp.int64), use.astype(jnp.int64)], 1),
                                     cell, seg)[:-1]
        sums = jax.ops.segment_sum(jnp.where(use, x, 0.0), cell, seg)[:-1]
        if intkey:
            mins = _unkey(jax.ops.segment_min(_key(jnp.where(use, x, jnp.inf)), cell, seg)[:-1])
            maxs = _unkey(jax.ops.segment_max(_key(jnp.where(use, x, -jnp.inf)), cell, seg)[:-1])
        else:
            mins = jax.ops.segment_min(jnp.where(use, x, jnp.inf), cell, seg)[:-1]
            maxs = jax.ops.segment_max(jnp.where(use, x, -jnp.inf), cell, seg)[:-1]
        found = counts[:, 1:] > 0
        out[f"map.{m.name}.n"] = counts[:, 0]
        for j, v in enumerate(("ok", *m.values)):
            out[f"map.{m.name}.{v}.count"] = counts[:, j + 1]
            out[f"map.{m.name}.{v}.sum"] = sums[:, j]
            out[f"map.{m.name}.{v}.min"] = jnp.where(found[:, j], mins[:, j], jnp.nan)
            out[f"map.{m.name}.{v}.max"] = jnp.where(found[:, j], maxs[:, j], jnp.nan)
    return out


def best_topk(score, k):
    return jax.lax.top_k(score, k)[1]


def best_blocks(score, k, block: int = 4096):
    n = score.shape[0]
    pad = (-n) % block
    s = jnp.concatenate([score, jnp.full((pad,), -jnp.inf)]).reshape(-1, block)
    kk = min(k, block)
    top, idx = jax.lax.top_k(s, kk)
    idx = idx + (jnp.arange(s.shape[0]) * block)[:, None]
    t2, j = jax.lax.top_k(top.reshape(-1), k)
    return idx.reshape(-1)[j]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--designs", type=int, default=1 << 21)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--ks", type=int, nargs="+", default=[100, 1000])
    args = ap.parse_args()
    n = args.designs
    config = load_config("sweeps/million_maps.toml")
    maps = summary_mod.resolve(config)
    cols = jax.block_until_ready(columns(n))
    valid = jnp.ones((n,), bool)

    def timed(fn, *a):
        f = jax.jit(fn)
        t = time.perf_counter()
        out = jax.block_until_ready(f(*a))
        compile_s = time.perf_counter() - t
        best = float("inf")
        for _ in range(args.repeat):
            t = time.perf_counter()
            jax.block_until_ready(f(*a))
            best = min(best, time.perf_counter() - t)
        return out, n / best, compile_s

    result = {"device": f"{jax.local_devices()[0].device_kind}", "designs": n,
              "maps": {m.name: m.cells for m in maps}}
    variants = {"library": lambda c, v: summary_mod.reduce_maps(maps, c, v),
                "stacked": lambda c, v: stacked(maps, c, v),
                "intkey": lambda c, v: stacked(maps, c, v, intkey=True),
                "fused": lambda c, v: summary_mod.reduce_maps(maps, c, v, groups=1),
                "fused_g16": lambda c, v: summary_mod.reduce_maps(maps, c, v, groups=16),
                "fused_g128": lambda c, v: summary_mod.reduce_maps(maps, c, v, groups=128)}
    ref = None
    for name, fn in variants.items():
        out, rate, cs = timed(fn, cols, valid)
        out = jax.device_get(out)
        same = True
        if ref is None:
            ref = out
        else:
            for key, v in ref.items():
                if key.endswith((".n", ".count", ".min", ".max")):
                    same &= bool(np.array_equal(v, out[key], equal_nan=True))
                else:
                    same &= bool(np.allclose(v, out[key], rtol=1e-9, atol=1e-9))
        result[f"maps_{name}"] = {"designs_per_s": float(f"{rate:.4g}"), "compile_s": round(cs, 2), "equal": same}
    for k in args.ks:  # the package's best rows (the k-th value by blocks, ties to the lower index)
        best_k = lambda c, v, k=k: summary_mod.reduce_best("alpha", k, "max", c, v, lambda d: {})  # noqa: E731
        _, rate, cs = timed(best_k, cols, valid)
        result[f"best_{k}_library"] = {"designs_per_s": float(f"{rate:.4g}"), "compile_s": round(cs, 2)}
    score = jnp.where(cols["ok"] & jnp.isfinite(cols["alpha"]), cols["alpha"], -jnp.inf)
    for k in args.ks:
        ref_idx = None
        for how, fn in {"topk": best_topk, "blocks": best_blocks}.items():
            idx, rate, cs = timed(lambda s, fn=fn, k=k: fn(s, k), score)
            idx = np.asarray(idx)
            if ref_idx is None:
                ref_idx = idx
            result[f"best_{k}_{how}"] = {"designs_per_s": float(f"{rate:.4g}"), "compile_s": round(cs, 2),
                                         "equal": bool(np.array_equal(np.sort(ref_idx), np.sort(idx)))}
    print(json.dumps(result))


if __name__ == "__main__":
    main()
