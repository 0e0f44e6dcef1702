"""Reference of `environment.mjx_level` on MuJoCo's C engine: the closed loop on a moving deck in wind.

The fixed-base reference (`arm.reference.rollout_c`: numpy controller, `mj_step1` / `mj_step2`)
with the environment of the MJX level: the deck's prescribed motion, wind as an applied force,
actuator limits as MuJoCo's own control ranges, sensing and the disturbance observer. The tests
compare `mjx_level.rollout_env_mjx` with it (tests/test_environment_mjx.py).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import mujoco
import numpy as np

from uavland_jax.arm import model as arm_model
from uavland_jax.arm.control import ArmGains, CtrlState, OuterGains
from uavland_jax.arm.reference import N, Trajectory, _np, judge_c, reset_by_mujoco, sense_c
from uavland_jax.arm.scenario import coerce, moves
from uavland_jax.environment import mjx_level as ml
from uavland_jax.environment.hinge_level import ObserverGains
from uavland_jax.episode import DIVERGED, NONFINITE, Limits, progress0
from uavland_jax.plant import Plant


@dataclasses.dataclass
class EnvTrajectory(Trajectory):
    """`Trajectory` plus, per tick, demand (n, 11) the actuator demand before the limits and
    base_follow (n,) [m] the distance of the base's origin from its prescribed position that the
    tick's reset removed (`environment.mjx_level`)."""

    demand: np.ndarray = None
    base_follow: np.ndarray = None


def rollout_c_env(plant: Plant, outer: OuterGains, environment: Any, comp: Any, t_end: float | None = None, *,
                  arm: ArmGains | None = None, scenario: Any = None, observer: Any = None,
                  dt_sim: float = 1e-3, signals: Any = None) -> EnvTrajectory:
    """The closed loop of `environment.mjx_level` on MuJoCo C: a prescribed-motion deck, wind as
    `xfrc_applied`, the limits as MuJoCo actuator control ranges, sensing, the moving-base law.

    The same scheme as `rollout_c`, with: the deck's dofs given the deck's acceleration and the
    rest the forward dynamics given it (M from `mj_fullM`, qfrc_smooth from `mj_fwdAcceleration`,
    solved by numpy's LAPACK), then `mj_Euler` and the deck's pose and rate set at the new tick;
    the fixed-base bias by a second `MjData` with the deck's velocity zeroed; the actuator demand
    clamped by MuJoCo itself (`actuator_ctrlrange`, `actuator_ctrllimited`); the wind force from
    `mjx_level.drag_load` over numpy. The exogenous signals (deck motion, air velocity, noise)
    are `mjx_level.signals`, the input of both engines. One simulation step per control tick.

    Args:
      plant, outer, t_end, arm, scenario, dt_sim: as `rollout_c` (the scenario starts upright).
      environment: one `environment.Environment`; comp: one `mjx_level.Compensation`;
      observer: `hinge_level.ObserverGains` (default) used where comp.observer is 1.
      signals: `mjx_level.signals(environment, dt_sim, n)` if already computed (else computed here).
    """

    arm = ArmGains.paper() if arm is None else arm
    observer = ObserverGains.default() if observer is None else observer
    sc = coerce(scenario)
    t_end = sc.horizon() if t_end is None else t_end
    p, a, o, cw = _np(plant), _np(arm), _np(outer), _np(comp)
    mv, tol, timeout = moves(sc), float(sc.tol), float(sc.timeout)
    env = environment
    moving = env.deck is not None
    n = int(round(t_end / dt_sim))
    with jax.enable_x64(True):
        sig = _np(ml.signals(env, dt_sim, n) if signals is None else signals)
    m_fixed = arm_model.build(dt_sim)
    d_fixed = mujoco.MjData(m_fixed)
    d_fixed.qpos[:] = arm_model.home_qpos(m_fixed)
    mujoco.mj_kinematics(m_fixed, d_fixed)
    r_pivot = d_fixed.site_xpos[arm_model.ids(m_fixed).ee_site].copy()
    m = arm_model.build(dt_sim, moving_base=moving)
    arm_model.set_plant_c(m, plant)
    i = arm_model.ids(m)
    C = offset = np.zeros(3)
    fp = np.asarray(arm_model.DECK_FROM_POSE)
    nb = arm_model.N_DECK
    if moving:
        lever = np.asarray(env.deck.lever, float)
        arm_model.set_deck_c(m, r_pivot, lever)
        C, offset = arm_model.deck_frame(r_pivot, lever, np)
    lim = None if env.limits is None else _np(env.limits)
    if lim is not None:  # the limits as MuJoCo's actuator ranges (inf -> a finite bound MuJoCo accepts)
        big = 1e30
        lo = np.concatenate([-lim.joint_torque, [lim.thrust_min], -lim.torque_max])
        hi = np.concatenate([lim.joint_torque, [lim.thrust_max], lim.torque_max])
        m.actuator_ctrllimited[:] = 1
        m.actuator_ctrlrange[:] = np.stack([np.clip(lo, -big, big), np.clip(hi, -big, big)], axis=1)
    d = mujoco.MjData(m)
    d.qpos[:] = arm_model.home_qpos(m)
    if moving:
        d.qpos[:nb], d.qvel[:nb] = sig.q[0][fp], sig.q_dot[0][fp]
    d_rest = mujoco.MjData(m)
    drag = None if env.wind is None else _np(env.wind.drag)
    latency = 0 if env.sensing is None else int(np.asarray(env.sensing.latency))
    use_obs = bool(np.any(cw.observer != 0))
    obs_step = jax.jit(lambda y, u, dtau, w_hat, d_hat: ml.observer_step(plant, y, u, dtau, w_hat, d_hat,
                                                                          observer.bandwidth, dt_sim))
    c = CtrlState(np.zeros(3), np.zeros(3))
    e = progress0(xp=np)
    limits = Limits()
    keys = ("t", "qpos", "qvel", "ctrl", "r", "Phi", "idx", "status", "demand", "base_follow")
    out = {k: [] for k in keys}
    r_0 = None
    history = []
    w_hat, d_hat = None, np.zeros(3)
    w = float(o.use_cm)
    for k in range(n):
        t = k * dt_sim
        mujoco.mj_step1(m, d)
        s = sense_c(m, d, i)
        r = w * s.r_CM + (1 - w) * s.r_EE
        y_true = ml.outer_measurement(s, w, np)
        if r_0 is None:
            r_0, w_hat = r.copy(), s.w_b.copy()
        deck_now = np.concatenate([sig.q_mid[k], sig.qd_mid[k], sig.qdd_mid[k]])
        history.append(np.concatenate([y_true + sig.noise[k], deck_now]))
        seen = history[max(k - latency, 0)] if env.sensing is not None else np.concatenate([y_true, deck_now])
        y, deck_seen = seen[:12], seen[12:]
        e = judge_c(d, s, r, r_0 + mv[e.k], t, e, len(mv), tol, timeout, limits)
        base = bm = None
        nv = m.nv
        M = np.zeros((nv, nv))
        mujoco.mj_fullM(m, d, M)
        if moving:
            bm = ml.base_motion(deck_seen[0:6], deck_seen[6:12], deck_seen[12:18], np)
            jp, jr = np.zeros((3, nv)), np.zeros((3, nv))
            mujoco.mj_jac(m, d, jp, jr, d.site_xpos[i.ee_site], i.ee_body)
            cp = np.zeros((3, nv))
            mujoco.mj_jac(m, d, cp, np.zeros((3, nv)), d.xipos[i.uav_body], i.uav_body)
            d_rest.qpos[:], d_rest.qvel[:] = d.qpos, d.qvel
            d_rest.qvel[:nb] = 0.0
            mujoco.mj_fwdPosition(m, d_rest)
            mujoco.mj_fwdVelocity(m, d_rest)
            arm_sl = slice(i.arm_dof, i.arm_dof + N)
            base = ml.BaseSensed(M_ab=M[arm_sl, :nb], J_b=np.vstack([jp, jr])[:, :nb], Jp_cm_b=cp[:, :nb],
                                 bias_fixed=d_rest.qfrc_bias[arm_sl].copy())
        law = ml.control_law_env(p, a, o, s, c, r_0, r_0 + mv[e.k], dt_sim, y, cw, base, bm, C,
                                 d_hat if use_obs else np.zeros(3), xp=np)
        demand = np.asarray(law.ctrl)
        ctrl = demand if lim is None else np.clip(demand, m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1])
        follow = 0.0
        for key, v in (("t", t), ("qpos", d.qpos.copy()), ("qvel", d.qvel.copy()), ("ctrl", ctrl), ("r", r),
                       ("Phi", y_true[6:9].copy()), ("idx", e.k), ("status", e.status), ("demand", demand)):
            out[key].append(v)
        if e.status in (DIVERGED, NONFINITE) or not np.all(np.isfinite(demand)):
            out["base_follow"].append(follow)
            break
        c = law.c
        d.ctrl[:] = demand  # MuJoCo clamps it to actuator_ctrlrange
        d.xfrc_applied[:] = 0.0
        if drag is not None:
            F, tau = ml.drag_load(drag, s.R_UAV, sig.v_air[k], s.v_CM, np)
            d.xfrc_applied[i.uav_body] = np.concatenate([F, tau])
        if moving:
            mujoco.mj_fwdActuation(m, d)
            mujoco.mj_fwdAcceleration(m, d)
            qdd_b = ml.base_motion(sig.q_mid[k], sig.qd_mid[k], sig.qdd_mid[k], np).qdd_b
            f = d.qfrc_smooth
            d.qacc[:nb] = qdd_b
            d.qacc[nb:] = np.linalg.solve(M[nb:, nb:], f[nb:] - M[nb:, :nb] @ qdd_b)
            mujoco.mj_Euler(m, d)
            q1, qd1 = sig.q[k + 1][fp], sig.q_dot[k + 1][fp]
            follow = float(np.linalg.norm(ml.base_origin(d.qpos[:nb], C, offset, np)
                                          - ml.base_origin(q1, C, offset, np)))
            d.qpos[:nb], d.qvel[:nb] = q1, qd1
        else:
            mujoco.mj_step2(m, d)
        out["base_follow"].append(follow)
        if use_obs:
            w_hat, d_hat = (np.asarray(v) for v in obs_step(y, law.u[:3], law.u[3:] - cw.observer * d_hat, w_hat,
                                                            d_hat))
        if reset_by_mujoco(d):
            out["status"][-1] = NONFINITE
            break
    return EnvTrajectory(**{k: np.asarray(v) for k, v in out.items()})


__all__ = ["EnvTrajectory", "rollout_c_env"]
