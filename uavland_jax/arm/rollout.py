"""Full-system closed loop in MuJoCo MJX: arm torque control, hinge, attitude-controlled UAV.

One configuration is a `lax.scan` over control ticks. Each tick runs MJX's position and velocity
stages, reads the measurements, evaluates the control law of `arm.control` (which needs the mass
matrix and bias forces of *this* state), then finishes the step (actuation, acceleration, Euler),
followed by `n_sub - 1` plain `mjx.step`s with the control held. This is MuJoCo's
`mj_step1` / `mj_step2` split, which `arm.reference` uses on the C engine.

Batches: `vmap` on a GPU; `lax.map` (one configuration after another) on the CPU, where vmapped
MJX was measured ~1000x slower. The MJX model is closed over (passing it as a jit argument costs
~0.85 s per call on the CPU); per-configuration UAV parameters enter through `model.with_plant`.

The episode (switching rule, statuses, freezing, metrics) is `uavland_jax.episode`'s event mode,
the same as the hinge level's, checked on the state the controller sees (order "before"); this
module gives it the MJX level (`arm_level`, state `ArmLoop`), so the two levels' tables line up
column for column.
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pandas as pd

from uavland_jax import episode
from uavland_jax.arm import model as arm_model
from uavland_jax.arm._mjx_import import mjx
from uavland_jax.arm.control import (
    ArmGains,
    CtrlState,
    OuterGains,
    Sensed,
    control_law,
    euler_angles,
    from_design,
)
from uavland_jax.arm.scenario import arm_path, coerce, moves
from uavland_jax.controllers import CONTROLLERS, design
from uavland_jax.plant import Plant, field_names
from uavland_jax.results import result_row

N = arm_model.N_ARM


# The hinge level's fields (`episode.Metrics`: same names, units and windows) plus the arm's torques
Metrics = NamedTuple("Metrics", [(f, jax.Array) for f in (*episode.Metrics._fields, "tau_peak", "tau_peak_j")])
Metrics.__doc__ = """Per-configuration results, batch dims in front: the fields of `episode.Metrics`
(status, t_complete, t_end, segments, mse_pos, mse_att, max_path_dev, peak_acc, peak_dtau,
peak_tilt) and tau_peak: max |tau_j| over joints and time [N m]; tau_peak_j: (7,) per joint [N m]
(the episode's extra peak "tau_j")."""


class Record(NamedTuple):
    """Per-tick trajectory (leading axis: ticks), the state the controller saw: t [s], r (3) tracked
    point [m], Phi (3) [rad], qpos (11), qvel (10), ctrl (11), idx (active set-point), status."""

    t: jax.Array
    r: jax.Array
    Phi: jax.Array
    qpos: jax.Array
    qvel: jax.Array
    ctrl: jax.Array
    idx: jax.Array
    status: jax.Array


def sense(mx: mjx.Model, d: mjx.Data, i: arm_model.Ids) -> Sensed:
    """Measurements from MJX data after `fwd_position` and `fwd_velocity` (world frame; on a moving
    base the velocities include the base's motion, the arm blocks are those of the arm's dofs)."""
    M = mjx.full_m(mx, d)
    jp, jr = mjx.jac(mx, d, d.site_xpos[i.ee_site], i.ee_body)             # (nv, 3) each
    cp, cr = mjx.jac(mx, d, d.xipos[i.uav_body], i.uav_body)
    qvel = d.qvel
    R_UAV = d.xmat[i.uav_body]
    a = slice(i.arm_dof, i.arm_dof + N)  # the arm's dofs (after a moving base's six)
    return Sensed(
        q=d.qpos[a], qdot=qvel[a], M=M[a, a], bias=d.qfrc_bias[a],
        J=jnp.concatenate([jp.T, jr.T])[:, a], Jp_cm=cp.T[:, a],
        r_EE=d.site_xpos[i.ee_site], v_EE=jp.T @ qvel, w_EE=jr.T @ qvel, R_EE=d.site_xmat[i.ee_site],
        r_CM=d.xipos[i.uav_body], v_CM=cp.T @ qvel, R_UAV=R_UAV, w_b=R_UAV.T @ (cr.T @ qvel),
    )


def _cast(tree: Any, dtype) -> Any:
    def leaf(x):
        if isinstance(x, jax.Array | np.ndarray) and jnp.issubdtype(x.dtype, jnp.floating):
            return jnp.asarray(x, dtype)
        return x

    return jax.tree_util.tree_map(leaf, tree)


def batch_mode(batch: str = "auto") -> str:
    """"vmap" or "map" for `batch` ("auto": "vmap" on a GPU, "map" elsewhere, where vmapped MJX
    was measured ~1000x slower than one configuration after another)."""
    if batch == "auto":
        batch = "vmap" if jax.default_backend() == "gpu" else "map"
    if batch not in ("vmap", "map"):
        raise ValueError(f"batch: expected 'auto', 'vmap' or 'map', found {batch!r}")
    return batch


@functools.lru_cache(maxsize=8)
def system(dt_sim: float = 1e-3, dtype: str = "float64"):
    """(MjModel, mjx.Model, Ids, initial mjx.Data at the home posture) for a simulation step.

    Built concretely even when first reached inside a trace: the result is cached, and a cached
    tracer would leak into every later program.
    """
    mj = arm_model.build(dt_sim)
    _, mx, d0 = at_home(mj, dtype)
    return mj, mx, arm_model.ids(mj), d0


def at_home(mj: mujoco.MjModel, dtype: str) -> tuple[mujoco.MjData, Any, Any]:
    """(MjData at the home posture after `mj_forward`, its mjx.Model, its mjx.Data), the MJX pair
    in MJX's JAX implementation with floats as `dtype`, built concretely even inside a trace."""
    data = mujoco.MjData(mj)
    data.qpos[:] = arm_model.home_qpos(mj)
    mujoco.mj_forward(mj, data)
    with jax.ensure_compile_time_eval():
        mx = _cast(mjx.put_model(mj, impl="jax"), jnp.dtype(dtype))
        d0 = _cast(mjx.put_data(mj, data, impl="jax"), jnp.dtype(dtype))
    return data, mx, d0


class ArmLoop(NamedTuple):
    """State of the MJX level's closed loop: the MJX data and the outer loop's integrators."""

    d: mjx.Data
    c: CtrlState


def _observe(m: mjx.Model, i: arm_model.Ids, outer: OuterGains):
    """observe(ArmLoop) -> `episode.Observation` after MJX's position and velocity stages; its
    `sensed` is (the forwarded data, `Sensed`), which `act` steps from."""
    w = outer.use_cm

    def observe(x: ArmLoop) -> episode.Observation:
        d = mjx.fwd_velocity(m, mjx.fwd_position(m, x.d))
        s = sense(m, d, i)
        return episode.Observation(
            r=w * s.r_CM + (1.0 - w) * s.r_EE, euler=euler_angles(s.R_UAV),
            tilt=jnp.arccos(jnp.clip(s.R_UAV[2, 2], -1.0, 1.0)),
            finite=jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel)), sensed=(d, s))

    return observe


def arm_level(m: mjx.Model, i: arm_model.Ids, plant: Plant, arm: ArmGains, outer: OuterGains, r_0: jax.Array,
              dt: Any, n_sub: int = 1) -> episode.Level:
    """The MJX level of `episode` (state `ArmLoop`): `act` is one control tick of Fig. 3
    (`arm.control.control_law` on the sensed state, set-point `target`), then MuJoCo's actuation,
    acceleration and Euler stages, then `n_sub - 1` plain `mjx.step`s with the control held. Its
    extra peak `tau_j` is |tau_j| (7,) [N m]; `aux` is the actuator command (11,).

    Args:
      m: the MJX model with this configuration's UAV (`arm.model.with_plant`); i: its ids.
      plant, arm, outer: one configuration. r_0: (3,) [m] start of the tracked point.
      dt: [s] control period (n_sub simulation steps).
    """

    def act(x: ArmLoop, obs: episode.Observation, target: jax.Array, inputs: Any):
        d, s = obs.sensed
        ctrl, c, _, u = control_law(plant, arm, outer, s, x.c, r_0, target, dt)
        d1 = d.replace(ctrl=ctrl)
        d1 = mjx.fwd_acceleration(m, mjx.fwd_actuation(m, d1))
        d1 = mjx.euler(m, d1.replace(qacc=d1.qacc_smooth))                 # no constraints here
        if n_sub > 1:
            d1 = jax.lax.fori_loop(0, n_sub - 1, lambda _, dd: mjx.step(m, dd), d1)
        return ArmLoop(d=d1, c=c), episode.Applied(a=u[:3], dtau=u[3:], peaks={"tau_j": jnp.abs(ctrl[:N])},
                                                    aux=ctrl)

    return episode.Level(observe=_observe(m, i, outer), act=act)


def simulate(mx: mjx.Model, d0: mjx.Data, i: arm_model.Ids, plant: Plant, arm: ArmGains,
             outer: OuterGains, mv, tol, timeout, euler0=None, *, n_ticks: int, n_sub: int = 1,
             record: bool = False) -> tuple[Metrics, Record | None]:
    """One configuration's closed loop (traceable; batch it with vmap or lax.map).

    Args:
      mx: base MJX model (closed over by the caller's jit). d0: initial data.
      plant, arm, outer: one configuration (scalar plant fields).
      mv: (S, 3) set-point moves relative to the start [m] (`arm.scenario.moves`).
      tol: switching radius [m]. timeout: per-segment timeout [s].
      euler0: (3,) initial UAV attitude [rad] (`Scenario.euler0`; None or zero: the home posture,
        upright): the ball joint starts turned so that the UAV has that world attitude.
      n_ticks: control ticks. n_sub: simulation steps per tick. record: also return `Record`.
    """
    m = arm_model.with_plant(mx, plant, i)
    dtype = mx.body_mass.dtype
    dt = n_sub * m.opt.timestep
    mv = jnp.asarray(mv, dtype)
    zero3 = jnp.zeros(3, dtype)
    if euler0 is not None:
        eu = jnp.asarray(euler0, dtype)
        a = i.hinge_qpos
        tilted = d0.qpos.at[a:a + 4].set(arm_model.tilted_hinge_quat(d0.xquat[i.uav_body].astype(dtype), eu))
        d0 = d0.replace(qpos=jnp.where(jnp.any(eu != 0), tilted, d0.qpos))  # upright: the home posture as is
    x0 = ArmLoop(d=d0, c=CtrlState(zero3, zero3))
    observe = _observe(m, i, outer)
    r_0 = observe(x0).r
    level = arm_level(m, i, plant, arm, outer, r_0, dt, n_sub)

    def rec(x: ArmLoop, p: episode.Progress, tick: episode.Tick) -> Record:
        d, _ = tick.obs.sensed
        return Record(t=tick.t, r=tick.obs.r, Phi=tick.obs.euler, qpos=d.qpos, qvel=d.qvel, ctrl=tick.applied.aux,
                      idx=p.k, status=p.status)

    out, records = episode.run(level, x0, arm_path(r_0, mv, jnp), tol, timeout, n_steps=n_ticks, dt=dt,
                               order="before", record=rec if record else None)
    tau_j = out.peaks["tau_j"]
    return Metrics(**out.metrics._asdict(), tau_peak=jnp.max(tau_j), tau_peak_j=tau_j), records


@functools.lru_cache(maxsize=16)
def _compiled(dt_sim: float, dtype: str, n_ticks: int, n_sub: int, record: bool, batch: str,
              per_design: bool = False):
    """The jitted batch closed loop f(plant, outer, arm, mv, tol, timeout, euler0) -> (Metrics, Record | None).

    plant and outer carry the batch axis, arm is shared; mv, tol, timeout and euler0 are shared
    too, or, with `per_design`, batched like the plant (the sweep's per-design scenarios).
    """
    _, mx, i, d0 = system(dt_sim, dtype)
    scen_axis = 0 if per_design else None

    def one(plant, outer, arm, mv, tol, timeout, euler0):
        # Full-precision matmuls: TF32 (the GPU default for float32) would cost ~3 digits.
        with jax.default_matmul_precision("highest"):
            return simulate(mx, d0, i, plant, arm, outer, mv, tol, timeout, euler0, n_ticks=n_ticks, n_sub=n_sub,
                            record=record)

    def many(plant, outer, arm, mv, tol, timeout, euler0):
        if batch == "vmap":
            in_axes = (0, 0, None, scen_axis, scen_axis, scen_axis, scen_axis)
            return jax.vmap(one, in_axes=in_axes)(plant, outer, arm, mv, tol, timeout, euler0)
        if per_design:
            return jax.lax.map(lambda x: one(x[0], x[1], arm, *x[2:]), (plant, outer, mv, tol, timeout, euler0))
        return jax.lax.map(lambda po: one(po[0], po[1], arm, mv, tol, timeout, euler0), (plant, outer))

    return jax.jit(many)


def rollout(plant: Plant, outer: OuterGains, *, arm: ArmGains | None = None, scenario: Any = None,
            dt_sim: float = 1e-3, n_sub: int = 1, t_max: float | None = None, batch: str = "auto",
            dtype: Any = jnp.float64, record: bool = False) -> tuple[Metrics, Record | None]:
    """Closed-loop MJX rollouts of a batch of configurations.

    Args:
      plant: UAV parameters; fields with a common batch shape (or scalars, broadcast).
      outer: outer loop; K (..., 6, 18), use_cm (...). Broadcast against the plant batch.
      arm: inner gains (shared by the batch; default `ArmGains.paper()`).
      scenario: one `uavland_jax.scenario.Scenario` (default `Scenario.default()`), flown as moves
        relative to the start (`arm.scenario`).
      dt_sim: simulation step [s]; n_sub: simulation steps per control tick (1 kHz control at the
        default 1 ms step and n_sub = 1). t_max: horizon [s] (default `scenario.horizon()`).
      batch: "vmap" (GPU), "map" (CPU: one configuration after another) or "auto" (by backend).
      dtype: float64 (default) or float32 (benchmarks; see bench_mjx.py).
      record: also return per-tick trajectories (memory: n_ticks x ~45 values per configuration).

    Returns:
      (Metrics, Record or None), leading axes = the broadcast batch shape.
    """
    fn, args, dname, shape = prepare(plant, outer, arm=arm, scenario=scenario, dt_sim=dt_sim, n_sub=n_sub,
                                     t_max=t_max, batch=batch, dtype=dtype, record=record)
    # float32 is traced with x64 off, so that no float64 constant (eye, zeros) promotes the step.
    with jax.enable_x64(dname != "float32"):
        metrics, rec = fn(*args)
    unflat = lambda x: x.reshape(shape + x.shape[1:])  # noqa: E731
    rec = None if rec is None else jax.tree_util.tree_map(unflat, rec)
    return jax.tree_util.tree_map(unflat, metrics), rec


def prepare(plant: Plant, outer: OuterGains, *, arm: ArmGains | None = None, scenario: Any = None,
            dt_sim: float = 1e-3, n_sub: int = 1, t_max: float | None = None, batch: str = "auto",
            dtype: Any = jnp.float64, record: bool = False):
    """`rollout`'s jitted function and flattened arguments, for ahead-of-time lowering (benchmarks).

    Returns (fn, args, dtype name, batch shape); `fn(*args)` (under `jax.enable_x64(dtype !=
    "float32")`) gives the flat (Metrics, Record | None). Arguments as `rollout`.
    """
    arm = ArmGains.paper() if arm is None else arm
    sc = coerce(scenario)
    t_max = sc.horizon() if t_max is None else t_max
    dt = n_sub * dt_sim
    n_ticks = int(math.ceil(round(t_max / dt, 9)))
    batch = batch_mode(batch)
    dname = jnp.dtype(dtype).name
    shape = jnp.broadcast_shapes(plant.batch_shape, outer.use_cm.shape)
    size = int(np.prod(shape, dtype=int))
    flat = lambda x, tail: jnp.broadcast_to(x, shape + tail).reshape((size,) + tail)  # noqa: E731
    plant_b = Plant(**{f: flat(getattr(plant, f), ()) for f in field_names()})
    outer_b = OuterGains(K=flat(outer.K, (6, 18)), use_cm=flat(outer.use_cm, ()))
    args = _cast((plant_b, outer_b, arm, jnp.asarray(moves(sc)), sc.tol, sc.timeout, sc.euler0), jnp.dtype(dname))
    fn = _compiled(float(dt_sim), dname, n_ticks, int(n_sub), bool(record), batch)
    return fn, args, dname, shape


def _stack_designs(plant: Plant, designs: Any, model: str) -> tuple[list[str], list[str], OuterGains, list[bool]]:
    """(names, base controllers, stacked OuterGains, design_ok) from a mapping of designs."""
    if designs is None:
        designs = {c: design(plant, c, model=model) for c in CONTROLLERS}
    names, bases, Ks, ws, oks = [], [], [], [], []
    for name, d in designs.items():
        base = name if name in CONTROLLERS else next((c for c in CONTROLLERS if name.startswith(c)), None)
        if base is None:
            raise ValueError(f"designs: key {name!r} names no controller; expected one of {CONTROLLERS}")
        g = d if isinstance(d, OuterGains) else from_design(base, d)
        if g.K.shape != (6, 18):
            raise ValueError(f"designs[{name!r}]: expected one design (K (6, 18)), found K {g.K.shape}")
        names.append(name)
        bases.append(base)
        Ks.append(g.K)
        ws.append(g.use_cm)
        oks.append(bool(np.asarray(d.ok)) if hasattr(d, "ok") else True)
    return names, bases, OuterGains(K=jnp.stack(Ks), use_cm=jnp.stack(ws)), oks


def run_paper_mjx(plant: Plant | None = None, designs: Any = None, scenario: Any = None, *,
                  model: str = "paper", arm: ArmGains | None = None, dt_sim: float = 1e-3, n_sub: int = 1,
                  batch: str = "auto", dtype: Any = jnp.float64, t_max: float | None = None,
                  return_record: bool = False):
    """The paper's comparison (Section IV) on the full system in MJX, one row per design.

    Args:
      plant: one UAV (default AR.Drone).
      designs: mapping name -> `controllers.Design`, `OuterGains` or per-axis gains (names of
        `arm.control.outer_gains`); keys are controller names or start with one ("coupled_exact").
        Default: `controllers.design(plant, c, model=model)` for the three controllers.
      scenario: one `uavland_jax.scenario.Scenario` (default `Scenario.default()`).
      model: design model used when `designs` is None ("paper" or "exact"); written to the table.
      t_max: horizon [s] (default `scenario.horizon()`). return_record: also return the `Record`.

    Returns:
      pandas.DataFrame, one row per design, with the hinge level's columns (`results.result_row`:
      controller, model, the `rollout.Metrics` fields, status_name, design_ok, gains, paper_*) and
      level = "mjx", tau_peak, tau_peak_1..7 [N m]; with `return_record`, (DataFrame, Record).
    """
    plant = Plant.ardrone() if plant is None else plant
    names, bases, outer, oks = _stack_designs(plant, designs, model)
    metrics, rec = rollout(plant, outer, arm=arm, scenario=scenario, dt_sim=dt_sim, n_sub=n_sub,
                           batch=batch, dtype=dtype, t_max=t_max, record=return_record)
    rows = [result_row(name, model if designs is None else getattr(designs[name], "model", "given"), metrics,
                       oks[k], base=base, level="mjx", index=k)
            for k, (name, base) in enumerate(zip(names, bases, strict=True))]
    df = pd.DataFrame(rows)
    return (df, jax.tree_util.tree_map(np.asarray, rec)) if return_record else df


__all__ = ["Metrics", "Record", "batch_mode", "rollout", "run_paper_mjx", "sense", "simulate", "system"]
