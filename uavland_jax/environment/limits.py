"""Actuator limits: the UAV's collective thrust and attitude torques, the LWR's joint torques and angles.

Saturation is applied inside the step (`saturate`); a rollout reports per actuator the fraction of
its steps spent saturated and the peak of demand over limit (`uavland_jax.environment.episode`).

UAV (defaults ASSUMED for an AR.Drone 2.0, no data sheet is published for these): collective thrust
f_T in [0, 2 m g] (a thrust-to-weight ratio of 2 is assumed; with the paper's constant thrust
f_T = m g this limit never binds on the default plant, and at the hinge level the thrust does not
move the UAV at all: it only changes the force the arm must apply, since the thrust acts along the
pivot-CM line, hinge.py), and the attitude torque tau_att = (7) + d_tau_att, limited per body
axis to +-(0.25, 0.25, 0.05) N m: for a quadrotor with rotor arm d ~ 0.13 m, roll/pitch torque
headroom is about 2 d (f_max - f_hover) per rotor pair, ~0.3 N m at 2 m g / 4 per rotor, minus a
margin for yaw and thrust; yaw torque from rotor drag is an order of magnitude smaller.

LWR (used at the MJX level, where the arm's joints exist; the hinge level has none): joint torque
limits `LWR4_TORQUE_MAX` = (176, 176, 100, 100, 100, 38, 38) N m, the values quoted for the KUKA
LWR 4+ (KUKA Roboter GmbH, LWR 4+ specification; not re-checked against the data sheet here;
the kuka-isir/rtt_lwr URDF used for the link masses lists 200, 200, 100, 100, 100, 30, 30 N m),
and joint position limits +-(170, 120, 170, 120, 170, 120, 170) deg (the same in both sources).
Note that the MJX home posture puts joint 2 at 131 deg, outside its +-120 deg (uavland_jax.arm.model;
the posture's geometry needs it, docs/environment.md): the MJX level reports such a joint as
outside from the start (`mjx_level.JOINT_STATUS` 2), not as one that left its range.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

LWR4_TORQUE_MAX = (176.0, 176.0, 100.0, 100.0, 100.0, 38.0, 38.0)  # N m
LWR4_POSITION_MAX_DEG = (170.0, 120.0, 170.0, 120.0, 170.0, 120.0, 170.0)  # deg, symmetric
ARDRONE_TORQUE_MAX = (0.25, 0.25, 0.05)  # N m, assumed (module docstring)
ARDRONE_THRUST_TO_WEIGHT = 2.0  # assumed


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Limits:
    """Actuator ranges; inf means unlimited (module docstring).

    Attributes:
      | field         | shape    | unit | meaning                                          |
      | ------------- | -------- | ---- | ------------------------------------------------ |
      | thrust_min    | (...)    | N    | lowest collective thrust                         |
      | thrust_max    | (...)    | N    | highest collective thrust                        |
      | torque_max    | (..., 3) | N m  | |tau_att| per body axis ((7) + d_tau_att)        |
      | joint_torque  | (..., 7) | N m  | |tau_i| per LWR joint (MJX level)                |
      | joint_lower   | (..., 7) | rad  | LWR joint angle lower limits (MJX level)         |
      | joint_upper   | (..., 7) | rad  | LWR joint angle upper limits (MJX level)         |
    """

    thrust_min: jax.Array
    thrust_max: jax.Array
    torque_max: jax.Array
    joint_torque: jax.Array
    joint_lower: jax.Array
    joint_upper: jax.Array

    @classmethod
    def none(cls) -> Limits:
        """No limits (every range infinite)."""
        inf = np.inf
        return cls.create(thrust_min=-inf, thrust_max=inf, torque_max=(inf,) * 3, joint_torque=(inf,) * 7,
                          joint_lower=(-inf,) * 7, joint_upper=(inf,) * 7)

    @classmethod
    def default(cls, m: float = 0.48, g: float = 9.81) -> Limits:
        """The assumed AR.Drone 2.0 and the LWR 4+ values of the module docstring for a UAV of mass m."""
        pos = np.radians(LWR4_POSITION_MAX_DEG)
        return cls.create(thrust_min=0.0, thrust_max=ARDRONE_THRUST_TO_WEIGHT * m * g, torque_max=ARDRONE_TORQUE_MAX,
                          joint_torque=LWR4_TORQUE_MAX, joint_lower=-pos, joint_upper=pos)

    @classmethod
    def create(cls, **values: Any) -> Limits:
        """Build and validate (float64): ranges non-empty, maxima positive, shapes (.., 3) and (.., 7)."""
        names = [f.name for f in dataclasses.fields(cls)]
        if set(values) != set(names):
            raise ValueError(f"Limits: expected fields {names}, found {sorted(values)}")
        v = {k: np.asarray(values[k], np.float64) for k in names}
        for k, a in v.items():
            if np.any(np.isnan(a)):
                raise ValueError(f"Limits.{k}: expected numbers (inf allowed), found NaN")
        if v["torque_max"].shape[-1:] != (3,) or any(v[k].shape[-1:] != (7,) for k in
                                                      ("joint_torque", "joint_lower", "joint_upper")):
            raise ValueError("Limits: expected torque_max (..., 3) and joint_* (..., 7), found "
                             + str({k: v[k].shape for k in names}))
        if np.any(v["thrust_min"] >= v["thrust_max"]) or np.any(v["joint_lower"] >= v["joint_upper"]):
            raise ValueError(f"Limits: expected min < max, found thrust [{v['thrust_min']}, {v['thrust_max']}], "
                             f"joints [{v['joint_lower']}, {v['joint_upper']}]")
        if np.any(v["torque_max"] <= 0) or np.any(v["joint_torque"] <= 0):
            raise ValueError(f"Limits: expected torque limits > 0, found {v['torque_max']}, {v['joint_torque']}")
        return cls(**{k: jnp.asarray(a) for k, a in v.items()})


def saturate(demand: jax.Array, lower: jax.Array, upper: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Clip a demand to [lower, upper]; also return the saturated flags and the excess beyond the range.

    Returns:
      (applied, saturated (bool, shape of demand), excess = max(demand - upper, lower - demand, 0)).
    """
    applied = jnp.clip(demand, lower, upper)
    excess = jnp.maximum(jnp.maximum(demand - upper, lower - demand), 0.0)
    return applied, excess > 0, excess


__all__ = ["ARDRONE_THRUST_TO_WEIGHT", "ARDRONE_TORQUE_MAX", "LWR4_POSITION_MAX_DEG", "LWR4_TORQUE_MAX", "Limits",
           "saturate"]
