"""Sweep scaling over devices of one host: designs/s per device count, equal results.

Runs one sweep config end to end (`uavland_jax.sweep.run`, parquet included) with its design axis
sharded over the first 1, 2, 4, ... local devices, and reports for each device count the wall
time (compilation excluded: a warm-up run per count compiles the memoised chunk functions),
designs/s, the scaling efficiency against one device, and whether the stored results equal the
one-device run's exactly (every column, after sorting by design index).

On a multi-GPU host the devices are the GPUs. On a CPU, `--force-host-devices N` splits the host
into N XLA devices first (the mechanics and the equality are then real; the speed-up is bounded by
the host's cores).

    python benchmarks/bench_scaling.py --config sweeps/million.toml --devices 1 2 4 8
    python benchmarks/bench_scaling.py --config sweeps/robustness.toml --devices 1 2 4 --force-host-devices 4

Prints a markdown table and writes the rows as JSON (`--json`).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path


def compare(a, b) -> tuple[bool, str]:
    """(identical?, the largest difference: column, max |a-b| / max(|b|, 1e-300) and max |a-b|)."""
    import numpy as np

    if list(a.columns) != list(b.columns) or len(a) != len(b):
        return False, "different columns or row counts"
    worst, text = -1.0, ""
    for col in a.columns:
        x, y = a[col].to_numpy(), b[col].to_numpy()
        if np.issubdtype(x.dtype, np.floating):
            both_nan = np.isnan(x) & np.isnan(y)
            with np.errstate(invalid="ignore"):  # inf - inf where both are inf (zeta of k <= m g l)
                d = np.where(both_nan | (x == y), 0.0, np.abs(x - y))
            if np.any(np.isnan(d)):
                return False, f"{col}: NaN in one run only"
            rel = float(np.max(d / np.maximum(np.abs(y), 1e-300))) if d.size else 0.0
            if rel > worst and np.max(d, initial=0) > 0:
                worst, text = rel, f"{col}: max rel {rel:.1e}, max abs {np.max(d):.1e}"
        elif not np.array_equal(x, y):
            return False, f"{col}: {int(np.sum(x != y))} values differ"
    return worst < 0, text


def main(argv: list[str] | None = None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(Path(__file__).resolve().parent.parent / "sweeps" / "million.toml"))
    ap.add_argument("--devices", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--designs", type=int, default=None, help="override sampling.n")
    ap.add_argument("--force-host-devices", type=int, default=0, help="CPU: split the host into N XLA devices")
    ap.add_argument("--repeat", type=int, default=2, help="timed runs per device count (best is kept)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.force_host_devices:
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                                   + f" --xla_force_host_platform_device_count={args.force_host_devices}")
    import jax

    import uavland_jax as ul
    from uavland_jax.sweep import load_config, parse, runner

    data = load_config(args.config).canonical()
    if args.designs:
        data["sampling"]["n"] = args.designs
    config = parse(data, args.config)
    local = jax.local_devices()
    counts = [n for n in args.devices if n <= len(local)]
    skipped = [n for n in args.devices if n > len(local)]
    kind = local[0].device_kind
    print(f"{len(local)} local devices ({kind}); running on {counts}; not available: {skipped}", flush=True)
    tmp = Path(tempfile.mkdtemp(prefix="bench_scaling_"))
    rows, reference = [], None
    try:
        for n in counts:
            devs = local[:n]
            runner.run(config, tmp / f"warm{n}", devices=devs, log=lambda s: None, tty=False)
            best = float("inf")
            for r in range(args.repeat):
                out = tmp / f"run{n}_{r}"
                t0 = time.perf_counter()
                runner.run(config, out, devices=devs, log=lambda s: None, tty=False)
                best = min(best, time.perf_counter() - t0)
            df = ul.load(out)
            order = [c for c in ("design", "controller", "model", "level") if c in df.columns]
            df = df.sort_values(order).reset_index(drop=True)
            if reference is None:
                reference, equal, worst = df, True, ""
            else:
                equal, worst = compare(df, reference)
                print(f"  {n} devices against 1: {'identical' if equal else worst}", flush=True)
            designs = len(df)
            row = dict(devices=n, device_kind=kind, designs=designs, wall_s=best, designs_per_s=designs / best,
                       equal_to_one_device=equal, largest_difference=worst, config=Path(args.config).name,
                       jax=jax.__version__)
            rows.append(row)
            print(row, flush=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    base = rows[0]["designs_per_s"] if rows else float("nan")
    lines = ["| devices | device | designs | wall [s] | designs/s | speed-up | efficiency | against 1 device |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        r["speedup"] = r["designs_per_s"] / base
        r["efficiency"] = r["speedup"] / (r["devices"] / rows[0]["devices"])
        lines.append(f"| {r['devices']} | {r['device_kind']} | {r['designs']} | {r['wall_s']:.2f} | "
                     f"{r['designs_per_s']:.3g} | {r['speedup']:.2f} | {r['efficiency']:.2f} | "
                     f"{'identical' if r['equal_to_one_device'] else r['largest_difference']} |")
    print("\n".join(lines))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(rows=rows, argv=sys.argv, date=time.strftime("%Y-%m-%d %H:%M")), f, indent=1)
    return rows


if __name__ == "__main__":
    main()
