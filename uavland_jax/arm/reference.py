"""Reference closed loop on MuJoCo's C engine: numpy controller, `mj_step1` / `mj_step2`.

The same scheme as `arm.rollout` (control law from `arm.control` evaluated with numpy), with the
measurements taken by MuJoCo C's own routines (`mj_fullM`, `mj_jac`), the switching rule
of `episode` (`episode.switch` over numpy) and MuJoCo's Euler step. Used by the tests to check MJX
and by the benchmark as the CPU baseline.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import mujoco
import numpy as np

from uavland_jax.arm import model as arm_model
from uavland_jax.arm.control import ArmGains, CtrlState, OuterGains, Sensed, control_law
from uavland_jax.arm.scenario import coerce, moves
from uavland_jax.episode import DIVERGED, NONFINITE, RUNNING, TIMEOUT, Limits, Progress, failure, progress0, switch
from uavland_jax.plant import Plant

N = arm_model.N_ARM


def _np(tree: Any) -> Any:
    return jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64), tree)


RESET_WARNINGS = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADCTRL,
                  mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL)
"""The warnings after which MuJoCo's C engine has reset the state (a non-finite or huge value)."""


def reset_by_mujoco(d: mujoco.MjData) -> bool:
    """Whether MuJoCo raised one of `RESET_WARNINGS` (the reference treats that as non-finite)."""
    return any(d.warning[wn].number for wn in RESET_WARNINGS)


def judge_c(d: mujoco.MjData, s: Sensed, r: np.ndarray, target: np.ndarray, t: float, e: Progress,
            n_moves: int, tol: float, timeout: float, limits: Limits) -> Progress:
    """One tick of the Section IV episode on MuJoCo C data (`episode.failure`, `episode.switch`):
    the tracked point `r` against the active `target`, the UAV's tilt, finiteness of the state."""
    finite = bool(np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)))
    tilt = float(np.arccos(np.clip(s.R_UAV[2, 2], -1.0, 1.0)))
    err = float(np.sqrt(np.sum((r - target) ** 2)))
    nonfinite, diverged = failure(tilt, err, finite, limits, xp=np)
    return Progress(*(np.asarray(x).item() for x in switch(e, t, err, n_moves, tol, timeout, nonfinite, diverged,
                                                             xp=np)))


def sense_c(model: mujoco.MjModel, data: mujoco.MjData, i: arm_model.Ids) -> Sensed:
    """Measurements from MuJoCo C data after `mj_step1` (position and velocity stages)."""
    nv = model.nv
    M = np.zeros((nv, nv))
    mujoco.mj_fullM(model, data, M)
    jp, jr = np.zeros((3, nv)), np.zeros((3, nv))
    mujoco.mj_jac(model, data, jp, jr, data.site_xpos[i.ee_site], i.ee_body)
    cp, cr = np.zeros((3, nv)), np.zeros((3, nv))
    mujoco.mj_jac(model, data, cp, cr, data.xipos[i.uav_body], i.uav_body)
    qvel = data.qvel
    R_UAV = data.xmat[i.uav_body].reshape(3, 3).copy()
    a = slice(i.arm_dof, i.arm_dof + N)  # the arm's dofs (after a moving base's six)
    return Sensed(
        q=data.qpos[a].copy(), qdot=qvel[a].copy(), M=M[a, a], bias=data.qfrc_bias[a].copy(),
        J=np.vstack([jp, jr])[:, a], Jp_cm=cp[:, a],
        r_EE=data.site_xpos[i.ee_site].copy(), v_EE=jp @ qvel, w_EE=jr @ qvel,
        R_EE=data.site_xmat[i.ee_site].reshape(3, 3).copy(),
        r_CM=data.xipos[i.uav_body].copy(), v_CM=cp @ qvel, R_UAV=R_UAV, w_b=R_UAV.T @ (cr @ qvel),
    )


@dataclasses.dataclass
class Trajectory:
    """Per control tick (n ticks), the state the controller saw: t (n,) [s], qpos (n, 11),
    qvel (n, 10), ctrl (n, 11), r (n, 3) tracked point [m], Phi (n, 3) [rad], idx (n,) active
    set-point, status (n,) (`Status` after the tick's check). The run stops at a failure
    (diverged, nonfinite, or a MuJoCo instability warning, reported as nonfinite)."""

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    r: np.ndarray
    Phi: np.ndarray
    idx: np.ndarray
    status: np.ndarray

    @property
    def final_status(self) -> int:
        """Last status; RUNNING at the end of the horizon counts as TIMEOUT."""
        s = int(self.status[-1])
        return TIMEOUT if s == RUNNING else s


def rollout_c(plant: Plant, outer: OuterGains, t_end: float | None = None, *, arm: ArmGains | None = None,
              scenario: Any = None, dt_sim: float = 1e-3, n_sub: int = 1,
              model: mujoco.MjModel | None = None) -> Trajectory:
    """Simulate one configuration on MuJoCo C (recorded at each control tick).

    Args:
      plant: one UAV (scalar fields). outer: one outer loop. t_end: horizon [s] (default
        `scenario.horizon()`). arm: inner gains (default `ArmGains.paper()`).
      scenario: one `uavland_jax.scenario.Scenario` (default `Scenario.default()`), flown as moves
        relative to the start (`arm.scenario`).
      dt_sim: simulation step [s]; n_sub: simulation steps per control tick (control at
        1 / (n_sub dt_sim) Hz, zero-order hold).
      model: a model from `arm.model.build` to reuse (its UAV fields are overwritten).
    """
    arm = ArmGains.paper() if arm is None else arm
    sc = coerce(scenario)
    t_end = sc.horizon() if t_end is None else t_end
    p, a, o = _np(plant), _np(arm), _np(outer)
    mv, tol, timeout = moves(sc), float(sc.tol), float(sc.timeout)
    m = arm_model.build(dt_sim) if model is None else model
    m.opt.timestep = dt_sim
    arm_model.set_plant_c(m, plant)
    i = arm_model.ids(m)
    d = mujoco.MjData(m)
    d.qpos[:] = arm_model.home_qpos(m)
    if np.any(np.asarray(sc.euler0) != 0):  # Scenario.euler0: start the UAV at that world attitude
        mujoco.mj_kinematics(m, d)
        q = arm_model.tilted_hinge_quat(np.array(d.xquat[i.uav_body]), np.asarray(sc.euler0, float))
        d.qpos[i.hinge_qpos:i.hinge_qpos + 4] = np.asarray(q)
    dt = n_sub * dt_sim
    n = int(round(t_end / dt))
    c = CtrlState(np.zeros(3), np.zeros(3))
    e = progress0(xp=np)
    limits = Limits()
    out = {k: [] for k in ("t", "qpos", "qvel", "ctrl", "r", "Phi", "idx", "status")}
    r_0 = None
    w = float(o.use_cm)
    for k in range(n):
        t = k * dt
        mujoco.mj_step1(m, d)
        s = sense_c(m, d, i)
        r = w * s.r_CM + (1 - w) * s.r_EE
        if r_0 is None:
            r_0 = r.copy()
        e = judge_c(d, s, r, r_0 + mv[e.k], t, e, len(mv), tol, timeout, limits)
        ctrl, c, xi, _ = control_law(p, a, o, s, c, r_0, r_0 + mv[e.k], dt, xp=np)
        for key, v in (("t", t), ("qpos", d.qpos.copy()), ("qvel", d.qvel.copy()), ("ctrl", ctrl), ("r", r),
                       ("Phi", xi[9:12].copy()), ("idx", e.k), ("status", e.status)):
            out[key].append(v)
        if e.status in (DIVERGED, NONFINITE) or not np.all(np.isfinite(ctrl)):
            break
        d.ctrl[:] = ctrl
        mujoco.mj_step2(m, d)
        for _ in range(n_sub - 1):
            mujoco.mj_step(m, d)
        if reset_by_mujoco(d):  # MuJoCo reset the state: treat as non-finite
            out["status"][-1] = NONFINITE
            break
    return Trajectory(**{k: np.asarray(v) for k, v in out.items()})


__all__ = ["Trajectory", "rollout_c", "sense_c"]
