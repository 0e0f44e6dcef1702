"""Cost of the environment at the hinge level: disturbed Section IV rollouts beside undisturbed ones.

For each batch size and dtype: the undisturbed closed-loop rollout (`rollout.rollout_batch`, metrics
only, decoupling controller with the paper's gains) and the same rollouts in an environment
(`environment.hinge_level.rollout_env_jit` vmapped over the batch: each rollout its own seed and
hinge length; deck, wind, limits and sensing of the chosen file), as printed and with base-motion
compensation plus the disturbance observer. steps/s counts one 1 kHz control step of one rollout.
The target of the design: the environment costs at most 25 % of the undisturbed rate, i.e.
`ratio` = disturbed / undisturbed >= 0.75. Timings exclude compilation (one warm-up call) and take
the best of --repeats. On a GPU:

  python benchmarks/bench_environment.py --batch 1000 10000 100000 --steps 2000 --dtype float32 float64

and on a CPU with the defaults. The device is printed with every row (JSON lines).

`--level mjx` (or `both`) times the MJX level the same way: the undisturbed full system on its
fixed base (`arm.rollout.prepare`, the decoupling controller's paper design, UAV l drawn per
rollout) against the same batch on the moving deck with the wind (and the file's limits and
sensing; `environment.mjx_level.prepare_env`, each rollout its own seed), as printed and with the
moving-base compensation plus the observer; vmap on a GPU, lax.map on a CPU. steps/s counts one
1 kHz closed-loop tick of one rollout; compile time is reported apart (ahead-of-time lowering).
On one GPU:

  python benchmarks/bench_environment.py --level both --batch 1024 4096 --mjx-batch 1024 4096 \
      --steps 2000 --mjx-steps 1000 --dtype float32 float64
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import uavland_jax  # noqa: F401  (turns on float64 support)
from uavland_jax import Plant, design, hinge
from uavland_jax.environment import load_environment
from uavland_jax.environment.hinge_level import Augment, ObserverGains, rollout_env_jit
from uavland_jax.rollout import Sim, rollout_batch
from uavland_jax.scenario import Scenario

jax.config.update("jax_default_matmul_precision", "highest")  # no TF32 surprises on the GPU


def _best(f, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f())
        best = min(best, time.perf_counter() - t0)
    return best


def bench(batch: int, steps: int, dtype: str, env_file: str, repeats: int) -> dict:
    rng = np.random.default_rng(0)
    plants = Plant.ardrone().replace(l=jnp.asarray(rng.uniform(0.05, 0.07, batch))).broadcast()
    K = design(Plant.ardrone(), "decoupling").K
    Kb = {ax: jnp.broadcast_to(k, (batch, *k.shape)) for ax, k in K.items()}
    sim = Sim(t_final=steps * hinge.DT_DEFAULT, record=False, record_every=10, dtype=dtype)
    scenario = Scenario.default()
    env = load_environment(env_file)
    seeds = jnp.arange(batch, dtype=jnp.int32)
    out = {"device": str(jax.devices()[0].device_kind), "batch": batch, "steps": steps, "dtype": dtype,
           "environment": env_file}

    def undisturbed():
        return rollout_batch(plants, Kb, scenario, "decoupling", sim)[1].status

    _best(undisturbed, 1)  # compile
    t = _best(undisturbed, repeats)
    out["undisturbed_steps_per_s"] = batch * steps / t
    for name, aug in (("as_printed", Augment()), ("compensated", Augment(True, True))):
        run = jax.jit(jax.vmap(lambda p, s, aug=aug: rollout_env_jit(
            p, K, scenario, "decoupling", env.replace(seed=s), sim, aug, ObserverGains.default())[1].base.status))
        f = lambda run=run: run(plants, seeds)  # noqa: E731
        _best(f, 1)  # compile
        t = _best(f, repeats)
        out[f"{name}_steps_per_s"] = batch * steps / t
        out[f"{name}_ratio"] = out[f"{name}_steps_per_s"] / out["undisturbed_steps_per_s"]
    return out


def bench_mjx(batch: int, steps: int, dtype: str, env_file: str) -> dict:
    """MJX level: undisturbed (fixed base) and moving base + wind (+ the file's limits, sensing)."""
    from uavland_jax.arm.control import OuterGains, from_design
    from uavland_jax.arm.rollout import prepare
    from uavland_jax.environment.mjx_level import Compensation, prepare_env

    rng = np.random.default_rng(0)
    plants = Plant.ardrone(l=jnp.asarray(rng.uniform(0.05, 0.07, batch)))
    g = from_design("decoupling", design(Plant.ardrone(), "decoupling"))
    outer = OuterGains(K=jnp.broadcast_to(g.K, (batch, 6, 18)), use_cm=jnp.broadcast_to(g.use_cm, (batch,)))
    env = load_environment(env_file)
    envs = jax.tree.map(lambda a: jnp.broadcast_to(a, (batch, *np.shape(a))), env)
    envs = envs.replace(seed=jnp.arange(batch, dtype=jnp.int32))
    scenario = Scenario.default()
    t_max = steps * 1e-3
    out = {"level": "mjx", "device": str(jax.devices()[0].device_kind), "batch": batch, "steps": steps,
           "dtype": dtype, "environment": env_file}

    def timed(fn, args, dname):
        with jax.enable_x64(dname != "float32"):
            t0 = time.perf_counter()
            compiled = fn.lower(*args).compile()
            t_compile = time.perf_counter() - t0
            jax.block_until_ready(compiled(*args))  # first run
            t0 = time.perf_counter()
            jax.block_until_ready(compiled(*args))
            return time.perf_counter() - t0, t_compile

    fn, args, dname, _ = prepare(plants, outer, scenario=scenario, t_max=t_max, dtype=jnp.dtype(dtype))
    t, tc = timed(fn, args, dname)
    out.update(undisturbed_steps_per_s=batch * steps / t, undisturbed_compile_s=tc)
    for name, comp in (("as_printed", Compensation.create(0.0, 0.0, 0.0)),
                       ("compensated", Compensation.create(1.0, 1.0, 1.0))):
        fn, args, dname, _ = prepare_env(plants, outer, envs, comp, scenario=scenario, t_max=t_max,
                                         dtype=jnp.dtype(dtype), env_batched=True)
        t, tc = timed(fn, args, dname)
        out[f"{name}_steps_per_s"] = batch * steps / t
        out[f"{name}_compile_s"] = tc
        out[f"{name}_ratio"] = out[f"{name}_steps_per_s"] / out["undisturbed_steps_per_s"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--batch", type=int, nargs="+", default=[16, 64])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--dtype", nargs="+", default=["float64"])
    ap.add_argument("--environment", default="environments/moderate.toml")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--level", choices=("hinge", "mjx", "both"), default="hinge")
    ap.add_argument("--mjx-batch", type=int, nargs="+", default=[2])
    ap.add_argument("--mjx-steps", type=int, default=200)
    args = ap.parse_args()
    for dtype in args.dtype:
        if args.level in ("hinge", "both"):
            for batch in args.batch:
                print(json.dumps(bench(batch, args.steps, dtype, args.environment, args.repeats)), flush=True)
        if args.level in ("mjx", "both"):
            for batch in args.mjx_batch:
                print(json.dumps(bench_mjx(batch, args.mjx_steps, dtype, args.environment)), flush=True)


if __name__ == "__main__":
    main()
