"""Profile of the coupled gain design: where the time goes, stage by stage (issue 8).

Times cumulative stages of `design(plant, "coupled")` on one batch of random plants, each stage a
separate jitted function (warm-up excluded, best of repeats, block_until_ready):

  models      the three coupled models (23)-(28)
  gains       + Ackermann gains (controllability matrix, Gauss-Jordan solve, Horner phi(A))
  charpoly    + achieved closed-loop polynomials (Faddeev-LeVerrier) and pole error
  ctrb        + controllability measure (row-normalised inverse)
  routh       + the Routh flag of the achieved polynomials
  alpha       + the decay rate alpha by 60 bisection steps (= the full design with diagnostics)

and, separately, batched 5x5 products `A @ B` (a dot: a cuBLAS batched GEMM on the GPU) against
the same product written as broadcast-multiply-and-sum (fusable elementwise code), and the full
design with the alpha bisection shortened.

    python benchmarks/bench_profile.py --size 1000000 --out results/profile.json
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import uavland_jax as ul
from uavland_jax import linalg
from uavland_jax.models import coupled_model
from uavland_jax.placement.diagnostics import ctrb_matrix, ctrb_measure, pole_error
from uavland_jax.stability import charpoly, hurwitz, is_hurwitz, polyval_matrix, real_poly_from_roots

try:  # run as a script (benchmarks/ on sys.path) or as a module
    from bench_design import random_plants, timed
except ImportError:  # pragma: no cover
    from benchmarks.bench_design import random_plants, timed

POLES = {"x": jnp.full(5, -5.0), "y": jnp.full(5, -5.0), "z": jnp.array([-3.0, -4.0, -5.0])}
STAGES = ("models", "gains", "charpoly", "ctrb", "routh", "alpha")


def staged(plant: ul.Plant, upto: str, iterations: int = 60):
    """The coupled design truncated after stage `upto`; returns a pytree of everything computed."""
    level = STAGES.index(upto)
    out = {}
    for ax in "xyz":
        A, B = coupled_model(plant, ax)
        res = [A, B]
        if level >= 1:
            coeffs, _ = real_poly_from_roots(POLES[ax])
            C = ctrb_matrix(A, B)
            n = A.shape[-1]
            e_n = jnp.zeros((*C.shape[:-2], n)).at[..., -1].set(1.0)
            q = linalg.solve(jnp.swapaxes(C, -1, -2), e_n[..., None])
            K = jnp.swapaxes(q, -1, -2) @ polyval_matrix(coeffs, A)
            res = [K]
        if level >= 2:
            achieved = charpoly(A - B @ K)
            res += [achieved, pole_error(achieved, coeffs, jnp.max(jnp.abs(POLES[ax])))]
        if level >= 3:
            res.append(ctrb_measure(A, B))
        if level >= 4:
            res.append(is_hurwitz(achieved))
        if level >= 5:
            res.append(hurwitz(achieved, iterations=iterations).alpha)
        out[ax] = res
    return out


def best_time(fn, *args, repeats: int) -> tuple[float, float]:
    """(best of the timed calls [s], first call incl. compile [s]): `bench_design.timed` with min."""
    best, compile_s, _ = timed(fn, *args, repeats=repeats, reduce=min)
    return best, compile_s


def bmm_broadcast(A, B):
    return jnp.sum(A[..., :, :, None] * B[..., None, :, :], axis=-2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", type=int, nargs="+", default=[100_000])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    dev = jax.devices()[0]
    print(f"device: {dev.device_kind}; jax {jax.__version__}; float64")
    rows = []
    for n in args.size:
        plant = random_plants(n)
        prev = 0.0
        for stage in STAGES:
            t, tc = best_time(jax.jit(lambda p, s=stage: staged(p, s)), plant, repeats=args.repeats)
            rows.append(dict(size=n, stage=stage, seconds=t, incremental_s=t - prev, compile_s=tc,
                             designs_per_s=n / t, device=dev.device_kind))
            print(f"{n:>10} {stage:<9} cumulative {t * 1e3:9.2f} ms  (+{(t - prev) * 1e3:8.2f} ms)  "
                  f"{n / t:10.3g} designs/s  compile {tc:.1f} s", flush=True)
            prev = t
        t, tc = best_time(jax.jit(lambda p: ul.design(p, "coupled")), plant, repeats=args.repeats)
        rows.append(dict(size=n, stage="design() as shipped", seconds=t, designs_per_s=n / t, compile_s=tc,
                         device=dev.device_kind))
        print(f"{n:>10} design() as shipped {t * 1e3:9.2f} ms  {n / t:10.3g} designs/s", flush=True)
        for it in (0, 20, 40):
            t, tc = best_time(jax.jit(lambda p, it=it: staged(p, "alpha", iterations=it)), plant,
                              repeats=args.repeats)
            rows.append(dict(size=n, stage=f"alpha with {it} bisection steps", seconds=t, designs_per_s=n / t,
                             compile_s=tc, device=dev.device_kind))
            print(f"{n:>10} alpha with {it:2d} bisection steps {t * 1e3:9.2f} ms  {n / t:10.3g} designs/s",
                  flush=True)
        rng = np.random.default_rng(0)
        A = jnp.asarray(rng.standard_normal((n, 5, 5)))
        B = jnp.asarray(rng.standard_normal((n, 5, 5)))

        def chain(mm):
            def f(X, Y):
                P = Y
                for _ in range(5):  # a Horner-like chain of products, as in polyval_matrix
                    P = mm(X, P) + 0.5 * P
                return P
            return jax.jit(f)

        t_dot, _ = best_time(chain(jnp.matmul), A, B, repeats=args.repeats)
        t_bc, _ = best_time(chain(bmm_broadcast), A, B, repeats=args.repeats)
        err = float(jnp.max(jnp.abs(chain(jnp.matmul)(A, B) - chain(bmm_broadcast)(A, B))))
        rows.append(dict(size=n, stage="5 chained 5x5 products: dot", seconds=t_dot, device=dev.device_kind))
        rows.append(dict(size=n, stage="5 chained 5x5 products: broadcast-sum", seconds=t_bc, device=dev.device_kind,
                         check=err))
        print(f"{n:>10} 5 chained 5x5 products: dot {t_dot * 1e3:.2f} ms, broadcast-sum {t_bc * 1e3:.2f} ms "
              f"(max diff {err:.1e})", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(dict(rows=rows, jax=jax.__version__, date=time.strftime("%Y-%m-%d %H:%M")), f, indent=1)


if __name__ == "__main__":
    main()
