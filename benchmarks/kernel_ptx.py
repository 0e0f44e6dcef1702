"""Profile of the Pallas placement kernels on a GPU: time, registers and spills per kernel (issue 8).

For each kernel signature (n states, p inputs, K given) that `controllers.design` uses, one jitted
`placement_pallas_many` call on `--size` random problems (lanes) is timed (warm-up excluded,
median of repeats, block_until_ready). XLA dumps the PTX of every module it compiles
(`--xla_dump_to`); `ptxas -v` (from the CUDA wheels jax installs, or PATH) then reports each
kernel's registers per thread, spill stores and loads, and stack frame: a thread that needs more
than 255 registers spills to local memory, and the registers per thread bound how many warps an SM
keeps in flight (65,536 registers per SM on an H100). With `--variants`, the 3-state kernels are
also timed with two other bisections for `stability.hurwitz_columns` (the sixth session's earlier
one, and a division-free one), in the same run; with `--split`, the 6-state kernel also as
`placement_pallas_many(split=True)` runs it (the controllability measure in a kernel of its own),
checked equal bit for bit. `--only` restricts the signatures.

    python benchmarks/kernel_ptx.py --size 1000000 --out kernel_ptx.json
"""

from __future__ import annotations

import argparse
import functools
import glob
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

SIGNATURES = [(6, 2, True), (5, 1, False), (3, 1, False), (3, 1, True)]
VARIANT_SIGNATURES = [(3, 1, False), (3, 1, True)]  # small kernels: seconds to compile


# ---- variants of the bisection (`stability.hurwitz_columns`), timed on the small kernels only


def _routh_ok_before(c):
    """The Routh test before this session: the normalised first column (`stability._routh_columns`)
    positive, the coefficients finite."""
    import jax.numpy as jnp

    from uavland_jax.stability import _routh_columns

    ok = functools.reduce(jnp.logical_and, [x > 0 for x in _routh_columns(c)])
    return ok & functools.reduce(jnp.logical_and, [jnp.isfinite(x) for x in c])


def hurwitz_columns_before(c, iterations=60):
    """The bisection before this session: Routh test normalised, a division per entry, on [-R, R]."""
    import jax
    import jax.numpy as jnp

    from uavland_jax.stability import _taylor_shift_columns

    stable = _routh_ok_before(c)
    R = 1.0 + functools.reduce(jnp.maximum, [jnp.abs(ck / c[0]) for ck in c[1:]])
    finite = functools.reduce(jnp.logical_and, [jnp.isfinite(ck) for ck in c]) & jnp.isfinite(R)
    R = jnp.where(finite, R, 1.0)
    columns = [jnp.where(finite, ck, 1.0) for ck in c]

    def step(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        ok = _routh_ok_before(_taylor_shift_columns(columns, mid))
        return jnp.where(ok, mid, lo), jnp.where(ok, hi, mid)

    lo, hi = jax.lax.fori_loop(0, iterations, step, (-R, R))
    return stable, jnp.where(finite, 0.5 * (lo + hi), jnp.nan)


def hurwitz_columns_fraction_free(c, iterations=60):
    """Division-free Routh test (each new row scaled by the current pivot cur[0], positive while
    the test holds) on the polynomial in t = s / R, whose coefficients are at most 1, so that the rows'
    growth stays bounded."""
    import jax
    import jax.numpy as jnp

    from uavland_jax.stability import _taylor_shift_columns

    stable = _routh_ok_before(c)
    n = len(c) - 1
    R = 1.0 + functools.reduce(jnp.maximum, [jnp.abs(ck / c[0]) for ck in c[1:]])
    finite = functools.reduce(jnp.logical_and, [jnp.isfinite(ck) for ck in c]) & jnp.isfinite(R)
    R = jnp.where(finite, R, 1.0)
    inv = 1.0 / R
    scale, columns = 1.0 / c[0], []
    for ck in c:
        columns.append(jnp.where(finite, ck * scale, 1.0))
        scale = scale * inv
    mean = columns[1] / n
    lo = jnp.where(stable, 0.0, -1.0)
    hi = jnp.where(stable, mean, jnp.minimum(0.0, mean))

    def test(d):
        prev, cur = d[0::2], d[1::2]
        ok = cur[0] > 0
        for _ in range(len(d) - 2):
            nxt = [cur[0] * prev[k] - prev[0] * cur[k] if k < len(cur) else cur[0] * prev[k]
                   for k in range(1, len(prev))]
            prev, cur = cur, nxt
            ok = ok & (cur[0] > 0)
        return ok

    def step(_, bounds):
        lo, hi = bounds
        mid = 0.5 * (lo + hi)
        ok = test(_taylor_shift_columns(columns, mid))
        return jnp.where(ok, mid, lo), jnp.where(ok, hi, mid)

    lo, hi = jax.lax.fori_loop(0, iterations, step, (lo, hi))
    return stable, jnp.where(finite, R * 0.5 * (lo + hi), jnp.nan)


def find_ptxas() -> str | None:
    """The ptxas of the CUDA wheels jax uses (the one XLA compiles with), else the one on PATH."""
    for root in sys.path:
        for pattern in ("nvidia/*/bin/ptxas", "nvidia/*/*/bin/ptxas"):
            hits = glob.glob(os.path.join(root, pattern))
            if hits:
                return hits[0]
    return shutil.which("ptxas")


def ptxas_report(ptxas: str, ptx: Path, arch: str) -> list[dict]:
    """Per entry function of one PTX file: registers, spill bytes, stack frame."""
    res = subprocess.run([ptxas, "-v", f"--gpu-name={arch}", str(ptx), "-o", os.devnull],
                         capture_output=True, text=True)
    rows, name = [], None
    for line in (res.stderr + res.stdout).splitlines():
        m = re.search(r"Compiling entry function '([^']+)'", line)
        if m:
            name = m.group(1)
        m = re.search(r"(\d+) bytes stack frame, (\d+) bytes spill stores, (\d+) bytes spill loads", line)
        if m and name:
            rows.append(dict(kernel=name, stack=int(m.group(1)), spill_stores=int(m.group(2)),
                             spill_loads=int(m.group(3))))
        m = re.search(r"Used (\d+) registers", line)
        if m and rows and rows[-1]["kernel"] == name:
            rows[-1]["registers"] = int(m.group(1))
    if res.returncode and not rows:
        rows.append(dict(file=ptx.name, error=res.stderr[-500:]))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, default=1_000_000, help="lanes (problems) per kernel")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--arch", default="sm_90")
    ap.add_argument("--variants", action="store_true",
                    help="also time the 3-state kernels with the earlier and a division-free bisection")
    ap.add_argument("--split", action="store_true",
                    help="also time the 6-state kernel split in two (placement_pallas_many(split=True))")
    ap.add_argument("--only", nargs="+", default=None, metavar="KERNEL",
                    help="time only these signatures, e.g. placement_n6_p2_K")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    dump = tempfile.mkdtemp(prefix="xla_dump_")
    flags = f" --xla_dump_to={dump} --xla_dump_hlo_module_re=jit_run"
    os.environ["XLA_FLAGS"] = os.environ.get("XLA_FLAGS", "") + flags

    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_design import timed

    from uavland_jax.placement import kernel
    from uavland_jax.placement.kernel import placement_pallas_many

    dev = jax.devices()[0]
    print(f"device: {getattr(dev, 'device_kind', dev.platform)}; jax {jax.__version__}; float64", flush=True)
    rows, ref = [], {}
    key = jax.random.PRNGKey(0)
    current = kernel.hurwitz_columns
    variants = [("current", current, SIGNATURES, False)]
    if args.variants:
        variants += [("before", hurwitz_columns_before, VARIANT_SIGNATURES, False),
                     ("fraction_free", hurwitz_columns_fraction_free, VARIANT_SIGNATURES, False)]
    if args.split:
        variants += [("split", current, [(6, 2, True)], True)]

    def wanted(n, p, given):
        return args.only is None or f"placement_n{n}_p{p}" + ("_K" if given else "") in args.only

    for variant, hc, signatures, split in variants:
        kernel.hurwitz_columns = hc  # read by placement_lanes when the kernel is traced
        for n, p, given in filter(lambda s: wanted(*s), signatures):
            ka, kb, kp, kk = jax.random.split(jax.random.fold_in(key, 10 * n + p), 4)
            N = args.size
            A = jax.random.normal(ka, (N, n, n)) - 2.0 * jnp.eye(n)
            B = jax.random.normal(kb, (N, n, p))
            poles = -1.0 - jax.random.uniform(kp, (N, n)) * 5.0
            K = 0.1 * jax.random.normal(kk, (N, p, n)) if given else None

            def run(A, B, poles, K, split=split):
                return placement_pallas_many({"x": (A, B, poles, K)}, split=split)["x"]

            t, compile_s, out = timed(jax.jit(run), A, B, poles, K, repeats=args.repeats)
            name = f"placement_n{n}_p{p}" + ("_K" if given else "")
            row = dict(kernel=name, variant=variant, lanes=N, s=t, lanes_per_s=N / t, compile_s=compile_s)
            if variant == "current":
                ref[name] = out
            elif split:  # the same operations in two kernels: the same results, bit for bit
                row["equal"] = all(bool(jnp.array_equal(a, b, equal_nan=True))
                                   for a, b in zip(out, ref[name], strict=True))
            else:  # the same placements, alpha to the bisection's resolution
                row["alpha_max_abs_diff"] = float(jnp.nanmax(jnp.abs(out.alpha - ref[name].alpha)))
                row["stable_equal"] = bool(jnp.all(out.stable == ref[name].stable))
            print(f"{name:<20} {variant:<14} {t * 1e3:9.2f} ms  {N / t:10.3g} lanes/s  compile {compile_s:.1f} s"
                  + (f"  alpha diff {row['alpha_max_abs_diff']:.1e}" if "alpha_max_abs_diff" in row else "")
                  + (f"  equal {row['equal']}" if "equal" in row else ""), flush=True)
            rows.append(row)
    kernel.hurwitz_columns = current
    ptxas = find_ptxas()
    ptx_files = sorted(Path(dump).glob("*.ptx"))
    print(f"ptxas: {ptxas}; {len(ptx_files)} PTX files in {dump}", flush=True)
    static = []
    if ptxas:
        for f in ptx_files:
            for r in ptxas_report(ptxas, f, args.arch):
                r["file"] = f.name
                if "placement" in r.get("kernel", "") or "error" in r or "triton" in r.get("kernel", ""):
                    static.append(r)
                    print(r, flush=True)
    if not static:  # show what was dumped, to find the kernels by hand
        names = sorted(os.listdir(dump))
        print(f"{len(names)} files dumped; first: {names[:40]}", flush=True)
        for f in ptx_files:
            entries = re.findall(r"\.entry\s+(\S+)\(", f.read_text())
            print(f.name, entries[:20], flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(dict(timed=rows, ptxas=static, ptxas_path=ptxas), indent=2))


if __name__ == "__main__":
    main()
