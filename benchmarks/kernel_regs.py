"""Registers and spills of the Pallas placement kernels, found on a machine without a GPU (issue 8).

For each kernel signature (`kernel_ptx.SIGNATURES`), the jitted `placement_pallas_many` call is
lowered for CUDA on the CPU (`.lower(lowering_platforms=("cuda",))`), and the Triton module that
Pallas builds is captured (by wrapping `jax._src.pallas.triton.lowering.lower_jaxpr_to_triton_module`,
a private function: this script may need updating with jax). The Triton IR is then compiled to
PTX for sm_90a by a separately installed Triton (`pip install triton --target DIR`, `--triton-site
DIR`), with the kernel's launch settings (`BLOCK // 32` warps, one stage), and `ptxas -v` from that
Triton's bundle reports registers per thread, spill stores and loads, and the stack frame.

Caveat: the GPU runs the kernel as XLA compiles it, with the Triton and ptxas bundled in jaxlib;
this uses another Triton release and ptxas, so the figures describe the same IR compiled by a
similar toolchain, not the binary that ran. (`kernel_ptx.py` tries to read XLA's own PTX on the
GPU.)

    pip download triton --no-deps -d /tmp/w && pip install --no-deps --target /tmp/tritonsite /tmp/w/triton-*.whl
    python benchmarks/kernel_regs.py --triton-site /tmp/tritonsite --out reports/kernel_regs.json

`--split` adds the 6-state signature as `placement_pallas_many(split=True)` compiles it: a kernel
of the controllability measure alone (`..._ctrb__split`) and the placement kernel that reads it
(`...__split`).
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from kernel_ptx import SIGNATURES  # noqa: E402


def triton_ir(n: int, p: int, given: bool, split: bool = False) -> list[str]:
    """The Triton modules (text) of one kernel signature, lowered for CUDA on this machine: one,
    or with `split` two (the controllability measure's kernel first)."""
    import jax
    import jax.numpy as jnp
    from jax._src.pallas.triton import lowering

    from uavland_jax.placement.kernel import placement_pallas_many

    captured: list[str] = []
    original = lowering.lower_jaxpr_to_triton_module

    def capture(*args, **kwargs):
        result = original(*args, **kwargs)
        captured.append(result.module.operation.get_asm(enable_debug_info=False))
        return result

    lowering.lower_jaxpr_to_triton_module = capture
    try:
        N = 1024
        A, B = jnp.ones((N, n, n)), jnp.ones((N, n, p))
        poles, K = -jnp.ones((N, n)), (jnp.ones((N, p, n)) if given else None)

        def run(A, B, poles, K):
            return placement_pallas_many({"x": (A, B, poles, K)}, interpret=False, split=split)["x"]

        jax.jit(run).trace(A, B, poles, K).lower(lowering_platforms=("cuda",))
    finally:
        lowering.lower_jaxpr_to_triton_module = original
    if len(captured) != 1 + split:
        raise RuntimeError(f"expected {1 + split} Triton module(s), captured {len(captured)}")
    return captured


def ptxas_usage(ptxas: str, ptx: Path, arch: str) -> dict:
    res = subprocess.run([ptxas, "-v", f"--gpu-name={arch}", str(ptx), "-o", os.devnull],
                         capture_output=True, text=True)
    text = res.stdout + res.stderr
    version = subprocess.run([ptxas, "--version"], capture_output=True, text=True).stdout.strip().splitlines()
    out: dict = {"ptxas": os.path.basename(ptxas), "ptxas_version": version[-1] if version else None}
    m = re.search(r"(\d+) bytes stack frame, (\d+) bytes spill stores, (\d+) bytes spill loads", text)
    if m:
        out.update(stack=int(m.group(1)), spill_stores=int(m.group(2)), spill_loads=int(m.group(3)))
    m = re.search(r"Used (\d+) registers", text)
    if m:
        out["registers"] = int(m.group(1))
    if res.returncode:
        out["error"] = text.strip()[-300:]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--triton-site", default=None, help="folder holding a pip-installed triton (--target)")
    ap.add_argument("--arch", default="sm_90a", help="ptxas target (Triton emits sm_90a PTX for Hopper)")
    ap.add_argument("--split", action="store_true",
                    help="also the 6-state signature split in two kernels (placement_pallas_many(split=True))")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    if args.triton_site:
        sys.path.insert(0, args.triton_site)
    os.environ.setdefault("TRITON_DEFAULT_FP_FUSION", "1")  # Triton's default (FMA contraction)

    import jax

    jax.config.update("jax_enable_x64", True)
    import triton
    from triton.backends.compiler import GPUTarget

    from uavland_jax.placement.kernel import BLOCK

    bins = sorted(glob.glob(os.path.join(os.path.dirname(triton.__file__), "backends", "nvidia", "bin", "ptxas*")))
    print(f"jax {jax.__version__}; triton {triton.__version__}; ptxas candidates: "
          f"{[os.path.basename(b) for b in bins]}", flush=True)
    tmp = Path(tempfile.mkdtemp(prefix="kernel_regs_"))
    rows = []
    jobs = [(n, p, given, False) for n, p, given in SIGNATURES]
    if args.split:
        jobs += [(6, 2, True, True)]
    units = []
    for n, p, given, split in jobs:
        base = f"placement_n{n}_p{p}" + ("_K" if given else "")
        names = [base + "_ctrb__split", base + "__split"] if split else [base]
        units += list(zip(names, triton_ir(n, p, given, split), strict=True))
    for name, ir in units:
        src = tmp / f"{name}.ttir"
        src.write_text(ir)
        compiled = triton.compile(str(src), target=GPUTarget("cuda", 90, 32),
                                  options={"num_warps": BLOCK // 32, "num_stages": 1})
        ptx = tmp / f"{name}.ptx"
        ptx.write_text(compiled.asm["ptx"])
        usage = {}
        for b in reversed(bins):  # the newest first: the PTX version Triton writes may be recent
            usage = ptxas_usage(b, ptx, args.arch)
            if "registers" in usage:
                break
        row = dict(kernel=name, ptx_bytes=len(compiled.asm["ptx"]), **usage)
        rows.append(row)
        print(row, flush=True)
    if args.out:
        Path(args.out).write_text(json.dumps(dict(jax=jax.__version__, triton=triton.__version__,
                                                  arch=args.arch, block=BLOCK, rows=rows), indent=2) + "\n")


if __name__ == "__main__":
    main()
