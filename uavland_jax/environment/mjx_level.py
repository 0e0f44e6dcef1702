"""The Section IV episode at the MJX level in an `Environment`: the arm on a moving deck, wind on the
UAV, actuator limits, sensing, and the torque law (21) with base-motion compensation.

The full system of `uavland_jax.arm` (7-DoF arm under (21), ball-joint hinge, UAV) with:

- Deck (a prescribed-motion base). The arm's base stands on a "deck" body with six scalar joints
  (slides x, y, z, hinges z, y, x about the ship's centre of rotation, `arm.model.mjcf(
  moving_base=True)`), whose coordinates are the deck pose of `environment.deck` (the same
  `SeaState` / `DeckSine` / `DeckSeries` as the hinge level, with its ramp). The centre of rotation
  sits at `lever` from the pivot's rest position (`arm.model.with_deck`), so the pivot's deck
  point is the hinge level's. Each tick the deck's dofs get the deck's acceleration q_ddot at the
  step's midpoint, the other dofs the forward dynamics given it,

      qacc_b = q_ddot_b,    M_rr qacc_r = qfrc_smooth_r - M_rb qacc_b,

  (M, qfrc_smooth from MuJoCo: the inertial coupling of the base's acceleration into the arm and
  the UAV is exact), MuJoCo's Euler step follows, and the deck's qpos and qvel are then set to the
  deck's pose and rate at the new tick. So at every tick the base's pose and velocity are the
  deck's to rounding; within a tick Euler's step lands off it by what the reset removes,
  `base_follow` (the largest distance of the arm's base origin from its prescribed position over
  the run, ~dt^2 |q_ddot| / 2 at the base's distance from the centre of rotation; tested against
  twice that bound).
- Wind: the air velocity of the hinge level (mean + Dryden + 1-cos gusts, ramped in with the deck,
  evaluated at the step's midpoint) through the same drag model gives a force at the UAV's CM and
  a torque about it (`drag_load`), applied as `xfrc_applied` of the UAV body and held over the
  tick (evaluated on the tick's start state; the hinge level re-evaluates it in each RK4 stage).
- Limits: the joint torques tau_j, the collective thrust f_T and the attitude torques tau_att are
  clipped to their ranges before they enter MuJoCo (`limits.saturate`); per rollout the fraction
  of sampled ticks each of the 11 actuators spent saturated and its peak demand beyond the limit.
  The joint position limits are not enforced (no joint-limit constraint: the LWR's controller
  would stop the robot); a run whose arm leaves the range gets `joint_status` 1 and
  `joint_excess` (7) [rad], the largest excursion beyond each joint's range in the window. The home
  posture (`arm.model.Q_HOME`) has joint 2 at 131 deg, outside the LWR 4+'s +-120 deg: such a joint
  is reported in `joint_excess_start` (7) [rad] and, if no other joint leaves its range, by
  `joint_status` 2 ("outside from the start", `JOINT_STATUS`), not as having left it.
- Sensing: as the hinge level, the outer loop sees the tracked point's position and velocity, the
  UAV's Euler angles and body rates of `latency` ticks ago with Gaussian noise (the same draws),
  and integrates what it sees; the arm's own joint sensing and the UAV's attitude PD (7) use the
  true state. Compensation reads the deck's motion with the same latency, without noise.

The torque law on a moving base (`Compensation`, array weights 0 or 1, so that every variant is
one program). With world-frame measurements (MuJoCo's Jacobians and velocities, the arm block M_aa
and the arm model of `arm.control.arm_model_terms`):

- bias = 0 ("as printed"): (21) with the bias of the arm on a base at rest, C(q, q_dot) q_dot + g(q)
  with the deck's dofs' velocity set to zero (gravity in its true direction): the base's
  acceleration and rotation act on the arm as disturbance forces.
- bias = 1: the bias of the moving base, MuJoCo's C q_dot + g with the deck's velocity, plus
  M_ab q_ddot_b (the arm model's arm-base block, its UAV taken as a point mass at the pivot, as
  `arm_model_terms` does for M_aa) with the measured q_ddot_b: then J_a q_ddot_a is the commanded
  EE acceleration relative to the base.
- feedforward = 1: the measured deck motion enters the commanded EE acceleration,
  r_ddot_EE,d = u - a_P - 2 w_d x v_rel and w_dot_EE,d = (19) - alpha_d - w_d x w_rel, where a_P is
  the acceleration of the deck point coincident with the EE, w_d and alpha_d the deck's angular
  velocity and acceleration, v_rel and w_rel the EE's velocity relative to the deck
  (J_a q_dot_a). With bias = 1, the world-frame EE acceleration is then the designed law's (up to
  the arm's own J_dot q_dot, neglected as on a fixed base): the hinge level's
  `Augment(base_compensation=True)`. `Compensation.of(augment)` maps that to bias = feedforward = 1.
  bias = 1 with feedforward = 0 carries the pivot with the deck plus the command, the hinge
  level's "as printed" assumption (used by the cross-level test).
- observer = 1: the hinge level's extended-state observer of the body rates (`hinge_level`,
  gains `ObserverGains`), fed forward through d_tau_att.

Limits of the model: one control tick per simulation step (n_sub = 1); the wind force is held
over the tick; the deck's ship-motion model is the hinge level's; the LWR's joint friction,
motor inertia and the joint-limit constraint are not modelled.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax import episode, hinge
from uavland_jax.arm import model as arm_model
from uavland_jax.arm._mjx_import import mjx
from uavland_jax.arm.control import (
    ArmGains,
    CtrlState,
    OuterGains,
    Sensed,
    arm_model_terms,
    arm_torque,
    ee_angular_accel,
    euler_angles,
)
from uavland_jax.arm.rollout import Metrics as ArmMetrics
from uavland_jax.arm.rollout import _cast, at_home, batch_mode, sense
from uavland_jax.arm.scenario import arm_path, coerce, moves
from uavland_jax.environment import deck as deck_mod
from uavland_jax.environment import sensing as sensing_mod
from uavland_jax.environment import wind as wind_mod
from uavland_jax.environment.hinge_level import Augment, ObserverGains
from uavland_jax.environment.limits import saturate
from uavland_jax.environment.model import Environment
from uavland_jax.laws import attitude_torque
from uavland_jax.linalg import solve
from uavland_jax.plant import Plant, field_names

N = arm_model.N_ARM
NB = arm_model.N_DECK


def _joints(v: Any, xp: Any = jnp) -> Any:
    """Deck pose coordinates (..., 6) in the deck joints' order (`arm.model.DECK_FROM_POSE`); by a
    stack of static slices (an integer-array gather traced once with x64 off and once with it on
    in one process mixed int32 and int64 indices)."""
    return xp.stack([v[..., j] for j in arm_model.DECK_FROM_POSE], axis=-1)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Compensation:
    """Weights (0 or 1, array leaves) of the moving-base terms of the torque law (module docstring).

    Attributes:
      bias: the moving base's bias terms (its velocity and the measured M_ab q_ddot_b) in (21).
      feedforward: the measured deck motion in the commanded EE acceleration.
      observer: the disturbance observer's torque feed-forward.
    """

    bias: jax.Array
    feedforward: jax.Array
    observer: jax.Array

    @classmethod
    def of(cls, augment: Augment) -> Compensation:
        """The MJX level's counterpart of a hinge-level `Augment`."""
        b = float(augment.base_compensation)
        return cls(bias=jnp.asarray(b), feedforward=jnp.asarray(b), observer=jnp.asarray(float(augment.observer)))

    @classmethod
    def create(cls, bias: Any = 0.0, feedforward: Any = 0.0, observer: Any = 0.0) -> Compensation:
        return cls(*(jnp.asarray(v, jnp.float64) for v in (bias, feedforward, observer)))


class BaseMotion(NamedTuple):
    """The deck's measured motion at a tick, world frame: T (3,) translation [m], a_T (3,) its
    acceleration [m/s^2], w (3,) angular velocity [rad/s], alpha (3,) angular acceleration
    [rad/s^2], qdd_b (6,) the deck dofs' accelerations (joint order of `arm.model.DECK_JOINTS`)."""

    T: Any
    a_T: Any
    w: Any
    alpha: Any
    qdd_b: Any


def base_motion(q: Any, q_dot: Any, q_ddot: Any, xp: Any = jnp) -> BaseMotion:
    """`BaseMotion` of a deck pose (x, y, z, roll, pitch, yaw) and its derivatives (6,) each.

    R = Rz(psi) Ry(theta) Rx(phi): w = psi' e_z + theta' Rz e_y + phi' Rz Ry e_x, and alpha its
    derivative (each axis turns with the frames before it).
    """
    th, psi = q[4], q[5]
    phid, thd, psid = q_dot[3], q_dot[4], q_dot[5]
    z = 0.0 * th
    ez = xp.stack([z, z, z + 1.0])
    ey1 = xp.stack([-xp.sin(psi), xp.cos(psi), z])
    ex2 = xp.stack([xp.cos(psi) * xp.cos(th), xp.sin(psi) * xp.cos(th), -xp.sin(th)])
    w1 = psid * ez
    w2 = w1 + thd * ey1
    w = w2 + phid * ex2
    alpha = (q_ddot[5] * ez + q_ddot[4] * ey1 + thd * xp.cross(w1, ey1) + q_ddot[3] * ex2
             + phid * xp.cross(w2, ex2))
    return BaseMotion(T=q[:3], a_T=q_ddot[:3], w=w, alpha=alpha, qdd_b=_joints(q_ddot, xp))


def coincident_acceleration(bm: BaseMotion, C: Any, r: Any, xp: Any = jnp) -> Any:
    """Acceleration (3,) [m/s^2] of the deck point at world position r (3,): a_T + alpha x rho +
    w x (w x rho), rho = r - C - T (C the centre of rotation at rest)."""
    rho = r - C - bm.T
    return bm.a_T + xp.cross(bm.alpha, rho) + xp.cross(bm.w, xp.cross(bm.w, rho))


def drag_load(drag: wind_mod.Drag, R: Any, v_air: Any, v_cm: Any, xp: Any = jnp) -> tuple[Any, Any]:
    """Drag force and torque about the CM (3,) each, world frame, of the UAV with orientation R
    (3, 3) in air velocity v_air, CM velocity v_cm (world, m/s): `wind.air_load`'s model,
    F_b = c_lin v_r + rho / 2 CdA |v_r| v_r with v_r = R^T (v_air - v_cm), tau = R (r_cp x F_b)."""
    v_r = R.T @ (v_air - v_cm)
    speed = xp.sqrt(xp.sum(v_r**2) + 1e-30)
    F_b = drag.c_lin * v_r + 0.5 * drag.rho * drag.CdA * speed * v_r
    return R @ F_b, R @ xp.cross(drag.r_cp, F_b)


def base_origin(qpos_b: Any, C: Any, offset: Any, xp: Any = jnp) -> Any:
    """World position (3,) [m] of the arm's base origin for deck joint coordinates qpos_b (6,):
    C + T + Rz(yaw) Ry(pitch) Rx(roll) offset."""
    T, yaw, pitch, roll = qpos_b[:3], qpos_b[3], qpos_b[4], qpos_b[5]
    c, s = xp.cos, xp.sin
    o = offset
    o = xp.stack([o[0], c(roll) * o[1] - s(roll) * o[2], s(roll) * o[1] + c(roll) * o[2]])
    o = xp.stack([c(pitch) * o[0] + s(pitch) * o[2], o[1], -s(pitch) * o[0] + c(pitch) * o[2]])
    o = xp.stack([c(yaw) * o[0] - s(yaw) * o[1], s(yaw) * o[0] + c(yaw) * o[1], o[2]])
    return C + T + o


class BaseSensed(NamedTuple):
    """The moving base's part of the measurements (arm dofs a, deck dofs b), world frame.

    Attributes:
      M_ab: (7, 6) arm-deck block of MuJoCo's mass matrix. J_b: (6, 6) EE Jacobian, deck columns.
      Jp_cm_b: (3, 6) the UAV CM's translational Jacobian, deck columns.
      bias_fixed: (7,) arm rows of the bias forces with the deck's dofs at rest.
    """

    M_ab: Any
    J_b: Any
    Jp_cm_b: Any
    bias_fixed: Any


def outer_measurement(s: Sensed, use_cm: Any, xp: Any = jnp) -> Any:
    """y (12,): the tracked point's position and velocity, the UAV's Euler angles, its body rates."""
    r = use_cm * s.r_CM + (1.0 - use_cm) * s.r_EE
    r_dot = use_cm * s.v_CM + (1.0 - use_cm) * s.v_EE
    return xp.concatenate([r, r_dot, euler_angles(s.R_UAV, xp), s.w_b])


class LawOut(NamedTuple):
    """The torque law's demand (before limits): ctrl (11,), the outer loop's u (6,), the next
    integrators, the commanded EE acceleration handed to (21) xdd (6,)."""

    ctrl: Any
    u: Any
    c: CtrlState
    xdd: Any


def control_law_env(plant: Plant, arm: ArmGains, outer: OuterGains, s: Sensed, c: CtrlState, r_0: Any, r_d: Any,
                    dt: Any, y: Any, comp: Compensation, base: BaseSensed | None, bm: BaseMotion | None, C: Any,
                    d_hat: Any, xp: Any = jnp) -> LawOut:
    """One control tick on a moving base (module docstring), over `xp` (jnp for MJX, numpy for C).

    Args:
      plant, arm, outer, s, c, r_0, r_d, dt: as `arm.control.control_law`.
      y: (12,) the outer loop's (possibly delayed and noisy) measurement (`outer_measurement`).
      comp: weights. base: the deck columns (None on a fixed base). bm: the measured deck motion
        (None on a fixed base). C: (3,) the centre of rotation at rest [m]. d_hat: (3,) observer
        estimate [N m] (zeros without observer).
    """
    xi = xp.concatenate([y[3:6], y[0:3] - r_0, y[9:12], y[6:9], c.int_r, c.int_Phi])
    u = -outer.K @ xi                                                      # (18), (26)-(28), (34)-(35)
    w_dot_d = ee_angular_accel(arm, s.R_EE, s.w_EE, xp.eye(3), xp)         # (19) with R_d = I
    M, bias = arm_model_terms(plant, s, arm.payload, xp)
    a_lin = u[:3]
    if base is not None:
        J_p, J_w = s.J[:3], s.J[3:]
        J_b = xp.stack([plant.J_xx, plant.J_yy, plant.J_zz])
        I_w = (s.R_UAV * J_b) @ s.R_UAV.T
        # arm model's arm-deck block: the UAV locked to the flange removed, its mass at the pivot
        M_ab = (base.M_ab - plant.m * (s.Jp_cm.T @ base.Jp_cm_b) - J_w.T @ I_w @ base.J_b[3:]
                + arm.payload * plant.m * (J_p.T @ base.J_b[:3]))
        bias_fixed = base.bias_fixed - plant.m * plant.g * s.Jp_cm[2]
        bias = comp.bias * (bias + M_ab @ bm.qdd_b) + (1.0 - comp.bias) * bias_fixed
        v_rel, w_rel = J_p @ s.qdot, J_w @ s.qdot
        a_P = coincident_acceleration(bm, C, s.r_EE, xp)
        a_lin = a_lin - comp.feedforward * (a_P + 2.0 * xp.cross(bm.w, v_rel))
        w_dot_d = w_dot_d - comp.feedforward * (bm.alpha + xp.cross(bm.w, w_rel))
    xdd = xp.concatenate([a_lin, w_dot_d])
    tau_j = arm_torque(arm, s._replace(M=M), xdd, bias, xp)
    Phi = euler_angles(s.R_UAV, xp)
    tau_att = attitude_torque(plant, Phi, s.w_b, xp) + u[3:] - comp.observer * d_hat   # (7) + Delta tau_att
    ctrl = xp.concatenate([tau_j, xp.stack([plant.m * plant.g]), tau_att])
    c_next = CtrlState(int_r=c.int_r + dt * (r_d - y[0:3]), int_Phi=c.int_Phi - dt * y[6:9])
    return LawOut(ctrl=ctrl, u=u, c=c_next, xdd=xdd)


def observer_step(plant: Plant, y: Any, u: Any, dtau: Any, w_hat: Any, d_hat: Any, bandwidth: Any,
                  dt: Any) -> tuple[Any, Any]:
    """One Euler step of the hinge level's extended-state observer (`hinge_level`) from the
    measurement y (12,), the outer loop's u[:3] and the torque command dtau (3,) as sent."""
    zero3 = jnp.zeros(3, y.dtype)
    x_seen = hinge.HingeState(p=zero3, v=zero3, q=hinge.quat_from_euler(y[6:9]), w=y[9:12])
    w_dot_model, _ = hinge.accelerations(plant, x_seen, hinge.HingeInput(a=u, dtau=dtau))
    J_p = hinge.pivot_inertia(plant)
    e = y[9:12] - w_hat
    return w_hat + dt * (w_dot_model + d_hat / J_p + 2 * bandwidth * e), d_hat + dt * bandwidth**2 * J_p * e


# ----------------------------------------------------------------------------- signals


class Signals(NamedTuple):
    """The environment's exogenous signals over n ticks (leading axis n), as the level computes them:
    q, q_dot (n + 1, 6) deck pose and rate at the ticks t_k = k dt (k = 0..n); q_mid, qd_mid,
    qdd_mid (n, 6) at the midpoints; d_mid (n, 3) the pivot's deck-point displacement there;
    v_air (n, 3) [m/s]; noise (n, 12) the measurement noise (zeros without sensing)."""

    q: Any
    q_dot: Any
    q_mid: Any
    qd_mid: Any
    qdd_mid: Any
    d_mid: Any
    v_air: Any
    noise: Any


def signals(env: Environment, dt: float, n: int, dtype: Any = jnp.float64) -> Signals:
    """`Signals` of one environment (traceable; the C reference takes them as numpy arrays)."""
    keys = env.keys()
    env = _cast(env, jnp.dtype(dtype))
    dt = jnp.asarray(dt, dtype)
    k = jnp.arange(n + 1, dtype=dtype)
    zero6 = jnp.zeros((n + 1, 6), dtype)
    if env.deck is not None:
        at = deck_mod.prepare(env.deck, keys["sea"], env.ramp)
        p = jax.vmap(at)(k * dt)
        pm = jax.vmap(at)((k[:-1] + 0.5) * dt)
        d_mid = jax.vmap(lambda a, b, c: deck_mod.point_motion(deck_mod.DeckPose(a, b, c), env.deck.lever).d)(*pm)
        q, q_dot, q_mid, qd_mid, qdd_mid = p.q, p.q_dot, pm.q, pm.q_dot, pm.q_ddot
    else:
        q, q_dot = zero6, zero6
        q_mid = qd_mid = qdd_mid = zero6[:-1]
        d_mid = jnp.zeros((n, 3), dtype)
    v_air = jnp.zeros((n, 3), dtype)
    if env.wind is not None:
        filters = wind_mod.turbulence_filters(env.wind, dt)
        v_mean = wind_mod.mean_velocity(env.wind)

        def step(x, i):
            t_mid = (i.astype(dtype) + 0.5) * dt
            ramp_s, _, _ = deck_mod._smoothstep(t_mid, env.ramp)  # the wind ramps in with the deck
            v = ramp_s * (v_mean + wind_mod.turbulence_velocity(env.wind, filters, x)) + \
                wind_mod.gust_velocity(env.wind, t_mid)
            return wind_mod.turbulence_step(filters, x, jax.random.fold_in(keys["turbulence"], i)), v

        x0 = wind_mod.turbulence_init(filters, keys["turb0"])
        _, v_air = jax.lax.scan(step, x0, jnp.arange(n, dtype=jnp.int32))
    noise = jnp.zeros((n, 12), dtype)
    if env.sensing is not None:
        std = sensing_mod.noise_std(env.sensing, dtype)
        noise = jax.vmap(lambda i: std * jax.random.normal(jax.random.fold_in(keys["noise"], i), (12,), dtype))(
            jnp.arange(n, dtype=jnp.int32))
    return Signals(q=q, q_dot=q_dot, q_mid=q_mid, qd_mid=qd_mid, qdd_mid=qdd_mid, d_mid=d_mid, v_air=v_air,
                   noise=noise)


# ----------------------------------------------------------------------------- the MJX level


class EnvArmLoop(NamedTuple):
    """State of the level: MJX data, the outer loop's integrators, the tick, the measurement ring
    buffer (B, 12 + 18) or None, the observer's w_hat, d_hat (3,) each."""

    d: mjx.Data
    c: CtrlState
    tick: jax.Array
    buf: Any
    w_hat: jax.Array
    d_hat: jax.Array


class EnvMetrics(NamedTuple):
    """`arm.rollout.Metrics` plus the disturbance and saturation metrics of one rollout (sampled
    window; the hinge level's `hinge_level.EnvMetrics` names where they exist)."""

    base: ArmMetrics
    sat_joint: jax.Array  # (7,) fraction of sampled ticks with |tau_j| demand beyond its limit
    sat_thrust: jax.Array  # fraction with the thrust demand outside its range
    sat_torque: jax.Array  # (3,) fraction with |tau_att,i| demand beyond its limit
    excess_joint: jax.Array  # (7,) N m, peak demand beyond each joint torque limit
    excess_thrust: jax.Array  # N
    excess_torque: jax.Array  # (3,) N m
    joint_excess: jax.Array  # (7,) rad, largest excursion beyond each joint's position range
    joint_status: jax.Array  # int32 `JOINT_STATUS`: 0 in range, 1 a joint left its range, 2 outside from the start
    joint_excess_start: jax.Array  # (7,) rad, excursion beyond each joint's range at t = 0 (the home posture)
    peak_excursion: jax.Array  # m, largest pivot distance from its deck point
    peak_wind_force: jax.Array  # N, largest drag force on the UAV
    base_follow: jax.Array  # m, largest distance of the base from its prescribed position (module docstring)


_PEAKS = ("excess_joint", "excess_thrust", "excess_torque", "joint_excess", "peak_excursion", "peak_wind_force",
          "base_follow")
_MEANS = ("sat_joint", "sat_thrust", "sat_torque")


def env_arm_level(m: mjx.Model, i: arm_model.Ids, plant: Plant, arm: ArmGains, outer: OuterGains, r_0: Any,
                  dt: Any, env: Environment, comp: Compensation, observer: ObserverGains, sig: Signals,
                  C: Any, offset: Any, r_pivot: Any) -> episode.Level:
    """The MJX level in an environment (module docstring): `episode.Level` over `EnvArmLoop`.

    Args:
      m: the MJX model with this configuration's UAV (and deck, on a moving base); i: its ids.
      plant, arm, outer, r_0, dt: as `arm.rollout.arm_level` (one simulation step per tick).
      env: one `Environment`; comp: weights; observer: its gains; sig: `signals(env, dt, n)`.
      C, offset: (3,) the centre of rotation and the base's offset from it (`arm.model.deck_frame`).
      r_pivot: (3,) the pivot at rest [m], from which its deck point moves.
    """
    dtype = m.body_mass.dtype
    zero, zero3 = jnp.zeros((), dtype), jnp.zeros(3, dtype)
    moving = i.moving_base
    a_sl = slice(i.arm_dof, i.arm_dof + N)

    def observe(x: EnvArmLoop) -> episode.Observation:
        d = mjx.fwd_velocity(m, mjx.fwd_position(m, x.d))
        s = sense(m, d, i)
        return episode.Observation(
            r=outer.use_cm * s.r_CM + (1.0 - outer.use_cm) * s.r_EE, euler=euler_angles(s.R_UAV),
            tilt=jnp.arccos(jnp.clip(s.R_UAV[2, 2], -1.0, 1.0)),
            finite=jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel)), sensed=(d, s))

    def act(x: EnvArmLoop, obs: episode.Observation, target: jax.Array, inputs: Any):
        d, s = obs.sensed
        k = x.tick
        y = outer_measurement(s, outer.use_cm)
        bm_true = base_motion(sig.q_mid[k], sig.qd_mid[k], sig.qdd_mid[k]) if moving else None
        deck_seen = jnp.concatenate([sig.q_mid[k], sig.qd_mid[k], sig.qdd_mid[k]])
        buf = x.buf
        if env.sensing is not None:
            buf = sensing_mod.buffer_push(buf, k, jnp.concatenate([y + sig.noise[k], deck_seen]))
            seen = sensing_mod.buffer_read(buf, k, env.sensing.latency)
            y, deck_seen = seen[:12], seen[12:]
        base = bm = None
        Mfull = mjx.full_m(m, d)
        if moving:
            bm = base_motion(deck_seen[0:6], deck_seen[6:12], deck_seen[12:18])
            jp, jr = mjx.jac(m, d, d.site_xpos[i.ee_site], i.ee_body)
            cp, _ = mjx.jac(m, d, d.xipos[i.uav_body], i.uav_body)
            d_rest = mjx.fwd_velocity(m, d.replace(qvel=d.qvel.at[:NB].set(0.0)))
            base = BaseSensed(M_ab=Mfull[a_sl, :NB], J_b=jnp.concatenate([jp.T, jr.T])[:, :NB], Jp_cm_b=cp.T[:, :NB],
                              bias_fixed=d_rest.qfrc_bias[a_sl])
        law = control_law_env(plant, arm, outer, s, x.c, r_0, target, dt, y, comp, base, bm, C, x.d_hat)
        demand = law.ctrl
        ctrl = demand
        peaks = {"excess_joint": jnp.zeros(N, dtype), "excess_thrust": zero, "excess_torque": zero3,
                 "joint_excess": jnp.zeros(N, dtype), "peak_excursion": zero, "peak_wind_force": zero,
                 "base_follow": zero}
        means = {"sat_joint": jnp.zeros(N, dtype), "sat_thrust": zero, "sat_torque": zero3}
        if env.limits is not None:
            lim = env.limits
            lo = jnp.concatenate([-lim.joint_torque, lim.thrust_min[None], -lim.torque_max])
            hi = jnp.concatenate([lim.joint_torque, lim.thrust_max[None], lim.torque_max])
            ctrl, sat, excess = saturate(demand, lo, hi)
            q_a = s.q
            peaks.update(excess_joint=excess[:N], excess_thrust=excess[N], excess_torque=excess[N + 1:],
                         joint_excess=jnp.maximum(jnp.maximum(q_a - lim.joint_upper, lim.joint_lower - q_a), 0.0))
            sat = sat.astype(dtype)
            means.update(sat_joint=sat[:N], sat_thrust=sat[N], sat_torque=sat[N + 1:])
        xfrc = d.xfrc_applied
        if env.wind is not None:
            F, tau = drag_load(env.wind.drag, s.R_UAV, sig.v_air[k], s.v_CM)
            xfrc = xfrc.at[i.uav_body].set(jnp.concatenate([F, tau]))
            peaks["peak_wind_force"] = jnp.linalg.norm(F)
        d1 = mjx.fwd_acceleration(m, mjx.fwd_actuation(m, d.replace(ctrl=ctrl, xfrc_applied=xfrc)))
        if moving:
            qdd_b = bm_true.qdd_b
            f = d1.qfrc_smooth
            qacc_r = solve(Mfull[NB:, NB:], (f[NB:] - Mfull[NB:, :NB] @ qdd_b)[:, None])[:, 0]
            d1 = mjx.euler(m, d1.replace(qacc=jnp.concatenate([qdd_b, qacc_r])))
            q1, qd1 = _joints(sig.q[k + 1]), _joints(sig.q_dot[k + 1])
            peaks["base_follow"] = jnp.linalg.norm(base_origin(d1.qpos[:NB], C, offset)
                                                   - base_origin(q1, C, offset))
            d1 = d1.replace(qpos=d1.qpos.at[:NB].set(q1), qvel=d1.qvel.at[:NB].set(qd1))
            peaks["peak_excursion"] = jnp.linalg.norm(s.r_EE - r_pivot - sig.d_mid[k])
        else:
            d1 = mjx.euler(m, d1.replace(qacc=d1.qacc_smooth))
        w_hat, d_hat = x.w_hat, x.d_hat
        if observer is not None:
            w_hat, d_hat = observer_step(plant, y, law.u[:3], law.u[3:] - comp.observer * x.d_hat, w_hat, d_hat,
                                         observer.bandwidth, dt)
        x1 = EnvArmLoop(d=d1, c=law.c, tick=k + 1, buf=buf, w_hat=w_hat, d_hat=d_hat)
        peaks["tau_j"] = jnp.abs(ctrl[:N])
        return x1, episode.Applied(a=law.u[:3], dtau=law.u[3:], peaks=peaks, means=means,
                                   aux=(ctrl, demand, sig.v_air[k], x.d_hat, sig.d_mid[k]))

    return episode.Level(observe=observe, act=act)


class Record(NamedTuple):
    """Per tick (leading axis: ticks), the state the controller saw: t [s], r (3) tracked point [m],
    Phi (3) [rad], qpos (nq), qvel (nv), ctrl (11) applied, demand (11) before the limits,
    v_air (3) [m/s], d_hat (3) [N m], idx (active set-point), status; and for the series r_cm,
    r_ee (3) [m], w (3) [rad/s] body rate, u (6) the outer loop's (r_ddot_EE,d, d_tau_att),
    target (3) [m] the active set-point, deck (3) [m] the pivot's deck-point displacement."""

    t: jax.Array
    r: jax.Array
    Phi: jax.Array
    qpos: jax.Array
    qvel: jax.Array
    ctrl: jax.Array
    demand: jax.Array
    v_air: jax.Array
    d_hat: jax.Array
    idx: jax.Array
    status: jax.Array
    r_cm: jax.Array
    r_ee: jax.Array
    w: jax.Array
    u: jax.Array
    target: jax.Array
    deck: jax.Array


@functools.lru_cache(maxsize=4)
def system_env(dt_sim: float = 1e-3, dtype: str = "float64", moving_base: bool = True):
    """(MjModel, mjx.Model, Ids, initial mjx.Data at home, pivot at rest (3,) numpy) of the level."""
    mj = arm_model.build(dt_sim, moving_base)
    data, mx, d0 = at_home(mj, dtype)
    i = arm_model.ids(mj)
    return mj, mx, i, d0, np.array(data.site_xpos[i.ee_site])


class Setup(NamedTuple):
    """One configuration's episode parts at the MJX level (`setup_env`): the level, its start state,
    the tracked point's route, the exogenous signals, the centre of rotation C (3,) and the base's
    offset from it (3,) [m], the configuration's MJX model, and the arm's joint positions (7,) [rad]
    at the start."""

    level: episode.Level
    x0: EnvArmLoop
    path: episode.Route
    sig: Signals
    C: Any
    offset: Any
    m: mjx.Model
    q0: Any


def setup_env(mx: mjx.Model, d0: mjx.Data, i: arm_model.Ids, r_pivot: Any, plant: Plant, arm: ArmGains,
              outer: OuterGains, env: Environment, comp: Compensation, observer: ObserverGains | None, mv: Any, *,
              n_ticks: int) -> Setup:
    """The episode of `simulate_env` before it runs (traceable): the configuration's model (plant,
    deck), the signals, the start state on the deck and the route from the tracked point's start.
    Also the entry of the envelope's MJX adapter (`envelope.levels.prepare_mjx`)."""
    m = arm_model.with_plant(mx, plant, i)
    dtype = mx.body_mass.dtype
    dt = m.opt.timestep
    zero3 = jnp.zeros(3, dtype)
    r_pivot = jnp.asarray(r_pivot, dtype)
    sig = signals(env, dt, n_ticks, dtype)
    C, offset = zero3, zero3
    if i.moving_base:
        lever = jnp.asarray(env.deck.lever, dtype)
        m = arm_model.with_deck(m, i, r_pivot, lever)
        C, offset = arm_model.deck_frame(r_pivot, lever)
        d0 = d0.replace(qpos=d0.qpos.at[:NB].set(_joints(sig.q[0])), qvel=d0.qvel.at[:NB].set(_joints(sig.q_dot[0])))
    buf0 = None
    x0 = EnvArmLoop(d=d0, c=CtrlState(zero3, zero3), tick=jnp.zeros((), jnp.int32), buf=None, w_hat=zero3,
                    d_hat=zero3)
    level0 = env_arm_level(m, i, plant, arm, outer, zero3, dt, env, comp, observer, sig, C, offset, r_pivot)
    obs0 = level0.observe(x0)
    if env.sensing is not None:
        _, s0 = obs0.sensed
        deck0 = jnp.concatenate([sig.q_mid[0], sig.qd_mid[0], sig.qdd_mid[0]])
        buf0 = sensing_mod.buffer_init(jnp.concatenate([outer_measurement(s0, outer.use_cm), deck0]),
                                       env.sensing.buffer)
    x0 = x0._replace(buf=buf0, w_hat=obs0.sensed[1].w_b)
    r_0 = obs0.r
    level = env_arm_level(m, i, plant, arm, outer, r_0, dt, env, comp, observer, sig, C, offset, r_pivot)
    return Setup(level=level, x0=x0, path=arm_path(r_0, jnp.asarray(mv, dtype), jnp), sig=sig, C=C, offset=offset,
                 m=m, q0=obs0.sensed[1].q)


def simulate_env(mx: mjx.Model, d0: mjx.Data, i: arm_model.Ids, r_pivot: Any, plant: Plant, arm: ArmGains,
                 outer: OuterGains, env: Environment, comp: Compensation, observer: ObserverGains | None, mv: Any,
                 tol: Any, timeout: Any, *, n_ticks: int,
                 record: bool = False) -> tuple[EnvMetrics, Record | None]:
    """One configuration's closed loop in an environment (traceable; batch with vmap or lax.map).

    Args: as `arm.rollout.simulate` (upright start), plus env, comp and observer (None: no observer
    state, `comp.observer` unused); r_pivot: (3,) the pivot at the home posture [m]. One
    simulation step per control tick.
    """
    su = setup_env(mx, d0, i, r_pivot, plant, arm, outer, env, comp, observer, mv, n_ticks=n_ticks)
    dt = su.m.opt.timestep

    def rec(x: EnvArmLoop, p: episode.Progress, tick: episode.Tick) -> Record:
        d, s = tick.obs.sensed
        ctrl, demand, v_air, d_hat, deck = tick.applied.aux
        return Record(t=tick.t, r=tick.obs.r, Phi=tick.obs.euler, qpos=d.qpos, qvel=d.qvel, ctrl=ctrl, demand=demand,
                      v_air=v_air, d_hat=d_hat, idx=p.k, status=p.status, r_cm=s.r_CM, r_ee=s.r_EE, w=s.w_b,
                      u=jnp.concatenate([tick.applied.a, tick.applied.dtau]), target=tick.target, deck=deck)

    out, records = episode.run(su.level, su.x0, su.path, tol, timeout, n_steps=n_ticks, dt=dt, order="before",
                               record=rec if record else None)
    tau_j = out.peaks["tau_j"]
    base = ArmMetrics(**out.metrics._asdict(), tau_peak=jnp.max(tau_j), tau_peak_j=tau_j)
    start = jnp.zeros(N, su.q0.dtype)
    if env.limits is not None:
        q0 = su.q0
        start = jnp.maximum(jnp.maximum(q0 - env.limits.joint_upper, env.limits.joint_lower - q0), 0.0)
    status = joint_status(start, out.peaks["joint_excess"])
    return EnvMetrics(base=base, joint_status=status, joint_excess_start=start, **{k: out.peaks[k] for k in _PEAKS},
                      **{k: out.means[k] for k in _MEANS}), records


JOINT_STATUS = ("in range", "left the range", "outside from the start")
"""`EnvMetrics.joint_status` codes: 0 every joint inside its range throughout the window; 1 a joint
that started inside its range left it; 2 no joint left its range, but one was outside it from the
start (the home posture, `arm.model.Q_HOME`: joint 2 at 131 deg against the LWR's +-120 deg)."""


def joint_status(start: jax.Array, excess: jax.Array) -> jax.Array:
    """`JOINT_STATUS` code from the excursions beyond the joint ranges at t = 0, `start` (..., 7),
    and over the window, `excess` (..., 7) [rad]: a joint outside from the start does not count as
    leaving its range."""
    left = jnp.any((excess > 0) & (start <= 0), axis=-1)
    outside = jnp.any(start > 0, axis=-1)
    return jnp.where(left, 1, jnp.where(outside, 2, 0)).astype(jnp.int32)


@functools.lru_cache(maxsize=8)
def _compiled(dt_sim: float, dtype: str, n_ticks: int, record: bool, batch: str, moving_base: bool,
              observer: bool):
    """The jitted batch f(plant, outer, comp, env, arm, observer_gains, mv, tol, timeout): every
    argument but arm and observer_gains carries the batch axis (per-configuration scenarios: one
    program for `rollout_env_mjx` and the sweep's mjx level, `sweep.levels.mjx_environment`); the
    model is closed over."""
    _, mx, i, d0, r_pivot = system_env(dt_sim, dtype, moving_base)

    def one(plant, outer, comp, env, arm, obs, mv, tol, timeout):
        with jax.default_matmul_precision("highest"):
            return simulate_env(mx, d0, i, r_pivot, plant, arm, outer, env, comp, obs if observer else None, mv,
                                tol, timeout, n_ticks=n_ticks, record=record)

    def many(plant, outer, comp, env, arm, obs, mv, tol, timeout):
        if batch == "vmap":
            return jax.vmap(one, in_axes=(0, 0, 0, 0, None, None, 0, 0, 0))(
                plant, outer, comp, env, arm, obs, mv, tol, timeout)
        return jax.lax.map(lambda b: one(*b[:4], arm, obs, *b[4:]), (plant, outer, comp, env, mv, tol, timeout))

    return jax.jit(many)


def prepare_env(plant: Plant, outer: OuterGains, environment: Environment, comp: Compensation, *,
                arm: ArmGains | None = None, scenario: Any = None, observer: ObserverGains | None = None,
                dt_sim: float = 1e-3, t_max: float | None = None, batch: str = "auto", dtype: Any = jnp.float64,
                record: bool = False, env_batched: bool = False):
    """`rollout_env_mjx`'s jitted function and flattened arguments (benchmarks): (fn, args, dtype
    name, batch shape); `fn(*args)` under `jax.enable_x64(dtype != "float32")`."""
    arm = ArmGains.paper() if arm is None else arm
    observer = ObserverGains.default() if observer is None else observer
    sc = coerce(scenario)
    if np.any(np.asarray(sc.euler0) != 0):
        raise ValueError(f"scenario.euler0: the MJX level in an environment starts upright, found {sc.euler0}")
    t_max = sc.horizon() if t_max is None else t_max
    n_ticks = int(math.ceil(round(t_max / dt_sim, 9)))
    batch = batch_mode(batch)
    dname = jnp.dtype(dtype).name
    leaves = [plant.batch_shape, outer.use_cm.shape, *(np.shape(v) for v in jax.tree.leaves(comp))]
    if env_batched:
        leaves.append(np.shape(environment.seed))
    shape = jnp.broadcast_shapes(*leaves)
    size = int(np.prod(shape, dtype=int))
    flat = lambda x, tail: jnp.broadcast_to(x, shape + tail).reshape((size,) + tail)  # noqa: E731
    plant_b = Plant(**{f: flat(getattr(plant, f), ()) for f in field_names()})
    outer_b = OuterGains(K=flat(outer.K, (6, 18)), use_cm=flat(outer.use_cm, ()))
    comp_b = Compensation(*(flat(jnp.asarray(v, jnp.float64), ()) for v in (comp.bias, comp.feedforward,
                                                                            comp.observer)))
    if env_batched:  # leaves carry the batch shape in front
        env_b = jax.tree.map(lambda a: jnp.reshape(a, (size, *np.shape(a)[len(shape):])), environment)
    else:
        env_b = jax.tree.map(lambda a: jnp.broadcast_to(a, (size, *np.shape(a))), environment)
    scen = (flat(jnp.asarray(moves(sc)), np.shape(moves(sc))), flat(jnp.asarray(sc.tol), ()),
            flat(jnp.asarray(sc.timeout), ()))  # one scenario for the batch, per configuration (`_compiled`)
    args = _cast((plant_b, outer_b, comp_b, env_b, arm, observer, *scen), jnp.dtype(dname))
    fn = _compiled(float(dt_sim), dname, n_ticks, bool(record), batch, environment.deck is not None,
                   bool(np.any(np.asarray(comp.observer) != 0)))
    return fn, args, dname, shape


def rollout_env_mjx(plant: Plant, outer: OuterGains, environment: Environment | None = None,
                    comp: Compensation | None = None, *, arm: ArmGains | None = None, scenario: Any = None,
                    observer: ObserverGains | None = None, dt_sim: float = 1e-3, t_max: float | None = None,
                    batch: str = "auto", dtype: Any = jnp.float64, record: bool = False,
                    env_batched: bool = False) -> tuple[EnvMetrics, Record | None]:
    """Closed-loop MJX rollouts of a batch of configurations in one environment (module docstring).

    Args:
      plant: UAV parameters (common batch shape or scalars). outer: K (..., 6, 18), use_cm (...).
      environment: one `Environment` (scalar leaves; default: none, the laboratory on a fixed base).
      comp: `Compensation` weights, (...) each (default: as printed). Broadcast with the batch.
      arm, scenario, dt_sim, t_max, batch, dtype, record: as `arm.rollout.rollout` (one
        simulation step per control tick; the scenario starts upright).
      observer: the observer's gains (used where `comp.observer` is 1; default `ObserverGains.default()`).
      env_batched: the environment's leaves carry the batch shape in front (its `seed` has exactly
        that shape; a structure shared by the batch: the same parts, static fields and gust count).

    Returns:
      (EnvMetrics, Record or None), leading axes = the broadcast batch shape.
    """
    environment = Environment() if environment is None else environment
    comp = Compensation.create() if comp is None else comp
    fn, args, dname, shape = prepare_env(plant, outer, environment, comp, arm=arm, scenario=scenario,
                                         observer=observer, dt_sim=dt_sim, t_max=t_max, batch=batch, dtype=dtype,
                                         record=record, env_batched=env_batched)
    with jax.enable_x64(dname != "float32"):
        metrics, rec = fn(*args)
    unflat = lambda x: x.reshape(shape + x.shape[1:])  # noqa: E731
    rec = None if rec is None else jax.tree_util.tree_map(unflat, rec)
    return jax.tree_util.tree_map(unflat, metrics), rec


__all__ = ["BaseMotion", "BaseSensed", "Compensation", "EnvArmLoop", "EnvMetrics", "JOINT_STATUS", "LawOut", "Record",
           "Setup", "Signals", "base_motion", "base_origin", "coincident_acceleration", "control_law_env", "drag_load",
           "env_arm_level", "joint_status", "observer_step", "outer_measurement", "prepare_env", "rollout_env_mjx",
           "setup_env", "signals", "simulate_env", "system_env"]
