"""Benchmark: the I/O floor of a sweep's writing, on the machine it runs on.

    python benchmarks/bench_io.py --rows 1048576 --columns 28 --threads 1 4 8 --out io.json

Measures, in one run, what bounds "writing keeps up" for a sweep that stores one row per design:
  d2h_*_GB_per_s     device-to-host copy of one large float64 array (jax.device_get), and of
                     `--columns` arrays of `--rows` each in one device_get (the runner's copy),
                     each time of a freshly computed array (jax caches an array's host copy);
                     `d2h_pinned_columns` the columns through pinned host memory;
  disk_GB_per_s      writing `--disk-MB` of bytes to a file in `--dir` with fsync (the chunk
                     files' filesystem), one stream;
  parquet_rows_per_s arrow table of `--columns` float64 columns written to parquet per
                     compression, on 1..N threads at once (each thread its own file), i.e. the
                     parquet encoding rate against the disk's;
  host_copy_GB_per_s numpy copy of one large array (the host memory floor).
Every figure is the best of `--repeat`. Prints one JSON object; not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

jax.config.update("jax_enable_x64", True)


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def disk_and_parquet(args, res: dict) -> None:
    """The disk with fsync, and parquet per compression and thread count, into `res`."""
    n, k = args.rows, args.columns
    nbytes = n * k * 8
    tmp = Path(tempfile.mkdtemp(prefix="bench_io_", dir=args.dir))
    try:
        block = np.random.default_rng(0).bytes(64 << 20)

        def disk() -> None:
            with open(tmp / "disk.bin", "wb") as f:
                for _ in range(max(1, args.disk_MB // 64)):
                    f.write(block)
                f.flush()
                os.fsync(f.fileno())
            os.remove(tmp / "disk.bin")

        res["disk_MB"] = args.disk_MB
        res["disk_GB_per_s"] = (args.disk_MB // 64 * 64 << 20) / best(disk, args.repeat) / 1e9
        rng = np.random.default_rng(1)
        table = pa.Table.from_arrays([pa.array(rng.standard_normal(n)) for _ in range(k)],
                                     names=[f"c{i}" for i in range(k)])
        res["parquet"] = {}
        for comp in args.compressions:
            for t in args.threads:
                def write(i: int, comp=comp) -> None:
                    path = tmp / f"p{i}.parquet"
                    with open(path, "wb") as f:
                        pq.write_table(table, f, compression=None if comp == "none" else comp)
                        f.flush()
                        os.fsync(f.fileno())

                def many(t=t, write=write) -> None:
                    with ThreadPoolExecutor(t) as pool:
                        list(pool.map(write, range(t)))

                s = best(many, args.repeat)
                res["parquet"][f"{comp}_x{t}"] = {"rows_per_s": t * n / s, "GB_per_s": t * nbytes / s / 1e9}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1 << 20)
    ap.add_argument("--columns", type=int, default=28)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--compressions", nargs="+", default=["none", "snappy", "lz4"])
    ap.add_argument("--disk-MB", type=int, default=2048)
    ap.add_argument("--dir", default=None, help="folder on the filesystem to test (default: a temp dir)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-disk", action="store_true", help="the copies only (no disk, no parquet)")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    n, k = args.rows, args.columns
    res: dict = {"device": f"{jax.local_devices()[0].device_kind} x{len(jax.local_devices())}",
                 "backend": jax.default_backend(), "cpus": os.cpu_count(), "rows": n, "columns": k}

    nbytes = n * k * 8
    base = jax.block_until_ready(jnp.arange(n * k, dtype=jnp.float64) * 1.5)
    fresh = jax.jit(lambda x, t: x + t)  # a new device array per copy: jax caches an array's host value

    def d2h(split: bool, pinned: bool = False) -> float:
        times = []
        for r in range(args.repeat + 1):  # the first one warms up
            big = jax.block_until_ready(fresh(base, float(r)))
            src = jax.block_until_ready([big[i * n:(i + 1) * n] for i in range(k)]) if split else [big]
            t = time.perf_counter()
            if pinned:  # DMA into page-locked host memory, then numpy views (runner.to_host "pinned")
                moved = [jax.device_put(x, x.sharding.with_memory_kind("pinned_host")) for x in src]
                [np.asarray(x) for x in moved]
            else:
                jax.device_get(src)
            times.append(time.perf_counter() - t)
        return min(times[1:])

    res["d2h_one_array_GB_per_s"] = nbytes / d2h(False) / 1e9
    res["d2h_columns_GB_per_s"] = nbytes / d2h(True) / 1e9
    res["d2h_pinned_columns_GB_per_s"] = nbytes / d2h(True, pinned=True) / 1e9
    host = np.asarray(jax.device_get(base))
    dst = np.empty_like(host)
    res["host_copy_GB_per_s"] = nbytes / best(lambda: np.copyto(dst, host), args.repeat) / 1e9

    if not args.no_disk:
        disk_and_parquet(args, res)
    res = json.loads(json.dumps(res), parse_float=lambda s: float(f"{float(s):.4g}"))
    print(json.dumps(res, indent=1))
    if args.out:
        Path(args.out).write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
