"""Profile of the MJX level's physics: what a simulation step costs, stage by stage, by dtype.

The arm-and-UAV model of the MJX level (`arm.rollout.system`), a batch of configurations near the
home posture (vmapped), `--steps` steps in a `lax.fori_loop`, no controller. Cumulative pipelines,
each ending with MJX's semi-implicit Euler step so that every iteration depends on the last (no
stage can be hoisted out of the loop):

  euler        the integrator alone (on the accelerations of the initial data)
  position     + fwd_position (kinematics, CoM, CRB, mass-matrix factor, collision, constraints)
  velocity     + fwd_velocity (CoM velocities, bias forces RNE, passive forces)
  acceleration + fwd_actuation and fwd_acceleration (unconstrained accelerations)
  solve        + the constraint solver (= mjx.forward + euler, MJX's step without sensors)
  step         mjx.step itself

The differences between rows are the stages' costs. Warm-up (compile) excluded, best of
--repeats, block_until_ready; steps/s = batch x steps / time.

    python benchmarks/bench_mjx_profile.py --batch 16384 --steps 200 --dtypes float32 float64
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

from mujoco import mjx  # noqa: E402
from mujoco.mjx._src import forward as fwd  # noqa: E402
from mujoco.mjx._src import solver  # noqa: E402

from uavland_jax.arm.rollout import system  # noqa: E402


def _smooth_only(d):
    return d.replace(qacc=d.qacc_smooth)


def _pipelines():
    def pos(m, d):
        return fwd.fwd_position(m, d)

    def vel(m, d):
        return fwd.fwd_velocity(m, pos(m, d))

    def acc(m, d):
        return fwd.fwd_acceleration(m, fwd.fwd_actuation(m, vel(m, d)))

    def solve(m, d):
        d = acc(m, d)
        if d._impl.efc_J.size == 0:
            return _smooth_only(d)
        return solver.solve(m, d)

    return {
        "euler": lambda m, d: fwd.euler(m, d),
        "position": lambda m, d: fwd.euler(m, pos(m, d)),
        "velocity": lambda m, d: fwd.euler(m, vel(m, d)),
        "acceleration": lambda m, d: fwd.euler(m, _smooth_only(acc(m, d))),
        "solve": lambda m, d: fwd.euler(m, solve(m, d)),
        "step": mjx.step,
    }


def profile(batch: int, steps: int, dtype: str, repeats: int) -> list[dict]:
    mj, mx, _, d0 = system(1e-3, dtype)
    rng = np.random.default_rng(0)
    dq = rng.normal(0.0, 1e-2, (batch, mj.nq)).astype(dtype)
    d = jax.vmap(lambda q: d0.replace(qpos=d0.qpos + q))(jnp.asarray(dq))
    d = jax.block_until_ready(jax.vmap(lambda dd: mjx.forward(mx, dd))(d))
    rows = []
    for name, f in _pipelines().items():
        run = jax.jit(lambda dd, f=f: jax.lax.fori_loop(0, steps, lambda _, x: jax.vmap(lambda y: f(mx, y))(x), dd))
        t = time.perf_counter()
        jax.block_until_ready(run(d))
        compile_s = time.perf_counter() - t
        best = np.inf
        for _ in range(repeats):
            t = time.perf_counter()
            out = jax.block_until_ready(run(d))
            best = min(best, time.perf_counter() - t)
        finite = bool(jnp.all(jnp.isfinite(out.qpos)))
        rows.append(dict(stage=name, dtype=dtype, batch=batch, steps=steps, seconds=best,
                         steps_per_s=batch * steps / best, us_per_step_batch=1e6 * best / steps,
                         compile_s=compile_s, finite=finite, nefc=int(d._impl.efc_J.shape[-2])
                         if d._impl.efc_J.ndim >= 2 else 0))
        print(json.dumps(rows[-1]), flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, nargs="+", default=[16384])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--dtypes", nargs="+", default=["float32", "float64"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=None, help="JSON lines file")
    args = ap.parse_args()
    rows = []
    print(json.dumps({"device": jax.devices()[0].device_kind, "jax": jax.__version__}))
    for b in args.batch:
        for dt in args.dtypes:
            rows += profile(b, args.steps, dt, args.repeats)
    if args.out:
        with open(args.out, "w") as fh:
            fh.writelines(json.dumps(r) + "\n" for r in rows)


if __name__ == "__main__":
    main()
