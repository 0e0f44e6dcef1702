"""Throughput of the hinged-UAV model: RK4 steps per second against batch size, float32 and float64.

Two modes:
  hinge    open-loop `hinge.step` (RK4, 4 dynamics evaluations) vmapped over a batch of plants and
           states, `lax.fori_loop` over the steps (the raw model cost; the issue's 1e9 steps/s target).
  rollout  the closed-loop Section IV rollout (`rollout.rollout_batch`, metrics only, decoupling
           controller with the paper's gains, set-point switching and status logic included).

steps/s counts one RK4 step of one plant as one step. Timings exclude compilation (one warm-up
call) and take the best of --repeats. Run on a GPU, e.g.
  python benchmarks/bench_hinge.py --batch 1000 10000 100000 1000000 --steps 2000
and on a CPU with the defaults. The device is printed with every row.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import uavland_jax  # noqa: F401  (turns on float64 support)
from uavland_jax import Plant, hinge
from uavland_jax.rollout import Sim, rollout_batch
from uavland_jax.scenario import Scenario

jax.config.update("jax_default_matmul_precision", "highest")  # no TF32 surprises on the GPU


def _plants(batch: int, seed: int = 0) -> Plant:
    """A batch of AR.Drone-like plants with a random hinge length (so nothing constant-folds)."""
    rng = np.random.default_rng(seed)
    return Plant.ardrone().replace(l=jnp.asarray(rng.uniform(0.04, 0.08, batch))).broadcast()


def bench_hinge(batch: int, steps: int, dtype: str, unroll: int) -> float:
    plants = _plants(batch)
    dt = jnp.dtype(dtype)
    rng = np.random.default_rng(1)
    euler = jnp.asarray(rng.uniform(-0.1, 0.1, (batch, 3)), dt)
    x0 = jax.vmap(lambda p, e: hinge.hover_state(p, jnp.zeros(3, dt), e, dtype=dt))(plants, euler)
    u = hinge.HingeInput(a=jnp.asarray(rng.uniform(-1, 1, (batch, 3)), dt), dtau=jnp.zeros((batch, 3), dt))

    @jax.jit
    def run(plants, x, u):
        one = jax.vmap(lambda p, s, ui: hinge.step(p, s, ui, hinge.DT_DEFAULT))
        return jax.lax.fori_loop(0, steps, lambda _, s: one(plants, s, u), x, unroll=unroll)

    jax.block_until_ready(run(plants, x0, u))
    return _best(lambda: run(plants, x0, u))


def bench_rollout(batch: int, steps: int, dtype: str, K: dict) -> float:
    plants = _plants(batch)
    Kb = {ax: jnp.broadcast_to(k, (batch, *k.shape)) for ax, k in K.items()}
    sim = Sim(t_final=steps * hinge.DT_DEFAULT, record=False, record_every=10, dtype=dtype)
    scenario = Scenario.default()
    call = lambda: rollout_batch(plants, Kb, scenario, "decoupling", sim)[1]  # noqa: E731
    jax.block_until_ready(call())
    return _best(call)


_REPEATS = 3


def _best(fn) -> float:
    times = []
    for _ in range(_REPEATS):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    global _REPEATS
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch", type=int, nargs="+", default=[1, 10, 100, 1000])
    parser.add_argument("--steps", type=int, default=1000, help="RK4 steps per run (1 kHz -> 1 s)")
    parser.add_argument("--dtype", nargs="+", default=["float32", "float64"])
    parser.add_argument("--mode", nargs="+", default=["hinge", "rollout"], choices=["hinge", "rollout"])
    parser.add_argument("--unroll", type=int, default=4, help="fori_loop unroll of the hinge mode")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", help="also write the rows to this JSON file")
    args = parser.parse_args()
    _REPEATS = args.repeats

    device = jax.devices()[0]
    name = f"{device.platform}:{getattr(device, 'device_kind', '?')}"
    K = None
    if "rollout" in args.mode:
        from uavland_jax.controllers import design

        K = design(Plant.ardrone(), "decoupling").K
    rows = []
    print(f"{'device':28s} {'mode':8s} {'dtype':8s} {'batch':>9s} {'steps':>7s} {'seconds':>9s} {'steps/s':>10s}")
    for mode in args.mode:
        for dtype in args.dtype:
            for batch in args.batch:
                if mode == "hinge":
                    seconds = bench_hinge(batch, args.steps, dtype, args.unroll)
                else:
                    seconds = bench_rollout(batch, args.steps, dtype, K)
                rate = batch * args.steps / seconds
                rows.append(dict(device=name, mode=mode, dtype=dtype, batch=batch, steps=args.steps,
                                 seconds=seconds, steps_per_s=rate))
                print(f"{name:28s} {mode:8s} {dtype:8s} {batch:9d} {args.steps:7d} {seconds:9.4f} {rate:10.3e}",
                      flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
