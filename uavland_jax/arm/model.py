"""MJCF of the full landing system: a 7-DoF LWR-type arm holding the UAV on a ball-joint hinge.

The XML is built in Python (no package data). Kinematics follow the DLR/KUKA LWR 4: seven
revolute joints with axes z, y, z, y, z, y, z, all frames aligned at q = 0 (arm straight up),
segment lengths 0.3105 (base to shoulder), 0.4 (shoulder to elbow), 0.39 (elbow to wrist) and
0.078 m (wrist to flange).

A 0.8 kg tool (FT sensor, camera, electromagnet, approximated) sits on the flange; the hinge
pivot, the end-effector EE, is at its tip, 0.08 m above the flange.

Link masses and centre-of-mass offsets are rounded from the CAD-derived LWR 4+ description of ISIR
(github.com/kuka-isir/rtt_lwr, `lwr_description/urdf/lwr.urdf.xacro`; total moving mass 12.1 kg,
close to the 13.5 kg KUKA quotes for the whole LWR 4+ with its base). The inertias there are not
all physical (link 7: 0.04 kg m^2 for 0.11 kg), so the inertias here are APPROXIMATED as uniform
solid cylinders of radius 0.06 m and the segment's length about each link's CM. Joint friction,
motor inertia and limits are left out (torque-controlled, `limited="false"`).

The UAV (Table I): a body whose frame origin is the hinge pivot at the tool tip, attached by a ball
joint (passes forces, no torques), CM at (0, 0, l) in its own frame. Its mass, inertia and l are
written as placeholders and set per rollout from a `Plant` by `with_plant` (MJX) or
`set_plant_c` (MuJoCo C), so one XML serves every configuration.

Actuators (`ctrl`, 11 entries): seven joint torques [N m]; the collective thrust f_T [N] along the
UAV's body z at its CM; the attitude torques tau_att,x/y/z [N m] about the body axes (eq. (7)).
Everything is contact-free (contype = conaffinity = 0).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp
import mujoco
import numpy as np

from uavland_jax import hinge
from uavland_jax.plant import Plant

N_ARM = 7
"""Number of arm joints (the first 7 dofs and the first 7 controls)."""

# (joint axis, segment offset from the parent joint [m], mass [kg], CM in the link frame [m]).
# Offsets and masses: kuka-isir/rtt_lwr lwr.urdf.xacro (rounded); axes z,y,z,y,z,y,z (LWR 4).
_LINKS = (
    ("0 0 1", 0.1020, 2.30, (0.0, 0.023, 0.118)),
    ("0 1 0", 0.2085, 2.30, (0.0, -0.033, 0.074)),
    ("0 0 1", 0.1915, 2.30, (0.0, -0.023, 0.118)),
    ("0 1 0", 0.2085, 2.30, (0.0, 0.033, 0.074)),
    ("0 0 1", 0.1915, 1.60, (0.0, 0.021, 0.086)),
    ("0 1 0", 0.1985, 1.49, (0.0, -0.005, -0.003)),
    ("0 0 1", 0.0780, 0.11, (0.0, 0.0, -0.016)),
)
# Length of each link's solid-cylinder inertia approximation [m] (to the next joint or flange).
_LINK_LEN = (0.2085, 0.1915, 0.2085, 0.1915, 0.1985, 0.078, 0.03)
_LINK_RADIUS = 0.06
# Tool between flange and hinge (FT sensor, camera, electromagnet; Section IV): APPROXIMATED as a
# 0.8 kg solid cylinder, 0.08 m long; the hinge pivot (EE) sits at its tip.
_TOOL_MASS = 0.8
_TOOL_LEN = 0.08

Q_HOME = np.array([-2.819842, 2.278715, 0.0, -1.276837, 0.0, -1.001878, 2.819842])
"""Elbow-down home posture [rad]: the wrist 0.632 m from the shoulder, 0.05 m below it, the elbow
below the shoulder-wrist line, flange pointing up with zero yaw (q1 + q7 = 0 and
q2 + q4 + q6 = 0, so R_EE = I). q2 = 131 deg lies outside the real LWR's +-120 deg (the same
joint and sign convention as the LWR's A2; elbow up would put q6 at about -132 deg instead,
docs/environment.md); joint limits are not modelled, and the MJX level in an environment reports
joint 2 as outside its range from the start (`environment.mjx_level.JOINT_STATUS`)."""

BASE_POS = (1.2, 0.2, 0.0215)
"""Arm base position [m]: puts the UAV's CM at the hinge level's default start (0.60, 0, 0.50) for
l = 0.06 m, with the base on the far side so that the default moves (+0.4 x, +0.4 y, +0.3 z) stay
0.29 to 0.68 m from the shoulder (reach 0.79 m)."""


DECK_JOINTS = (("x", "slide", "1 0 0"), ("y", "slide", "0 1 0"), ("z", "slide", "0 0 1"),
               ("yaw", "hinge", "0 0 1"), ("pitch", "hinge", "0 1 0"), ("roll", "hinge", "1 0 0"))
"""The moving base's joints in tree order (`mjcf(moving_base=True)`): name, type, axis."""
DECK_FROM_POSE = (0, 1, 2, 5, 4, 3)
"""Deck joint k is coordinate DECK_FROM_POSE[k] of the pose (x, y, z, roll, pitch, yaw) of `environment.deck`."""
N_DECK = 6


def _cylinder_inertia(mass: float, length: float, radius: float) -> tuple[float, float, float]:
    ixx = mass * (3.0 * radius**2 + length**2) / 12.0
    return ixx, ixx, 0.5 * mass * radius**2


def mjcf(timestep: float = 1e-3, moving_base: bool = False) -> str:
    """The MJCF string of arm + hinge + UAV (UAV mass, inertia and l are placeholders).

    Args:
      timestep: simulation step [s] (the LWR's control loop runs at 1 kHz).
      moving_base: put the arm's base on a 6-DoF "deck" body (slides x, y, z, then hinges z, y, x
        about the ship's centre of rotation: pose (x, y, z, yaw, pitch, roll), R = Rz Ry Rx as
        `environment.deck`), whose motion is prescribed (`environment.mjx_level`). Its 6 dofs come
        first (qpos, qvel); the arm's follow (`Ids.arm_dof`). The deck's position (the centre of
        rotation) and the base's offset from it are placeholders set by `with_deck` / `set_deck_c`.
    """
    body = ""
    close = ""
    for i, ((axis, offset, mass, com), length) in enumerate(zip(_LINKS, _LINK_LEN, strict=True), start=1):
        ixx, iyy, izz = _cylinder_inertia(mass, length, _LINK_RADIUS)
        cx, cy, cz = com
        body += f"""
      <body name="link{i}" pos="0 0 {offset}">
        <joint name="q{i}" type="hinge" axis="{axis}"/>
        <inertial pos="{cx} {cy} {cz}" mass="{mass}" diaginertia="{ixx:.6g} {iyy:.6g} {izz:.6g}"/>
        <geom type="capsule" fromto="0 0 0 0 0 {length if i < 7 else 0.01}" size="0.055"
              rgba="0.95 0.55 0.1 1"/>"""
        close = "\n      </body>" + close
    # Tool on the flange (FT sensor, camera, electromagnet of Fig. 5), then the hinge pivot at its
    # tip: the end-effector EE. The UAV's frame origin is the pivot; m, J, l are placeholders.
    tix, tiy, tiz = _cylinder_inertia(_TOOL_MASS, _TOOL_LEN, 0.05)
    uav = f"""
      <body name="tool" pos="0 0 0">
      <inertial pos="0 0 {_TOOL_LEN / 2}" mass="{_TOOL_MASS}" diaginertia="{tix:.6g} {tiy:.6g} {tiz:.6g}"/>
      <geom type="cylinder" fromto="0 0 0 0 0 {_TOOL_LEN}" size="0.045" rgba="0.3 0.3 0.35 1"/>
      <site name="ee" pos="0 0 {_TOOL_LEN}" size="0.012" rgba="0.1 0.1 0.1 1"/>
      <body name="uav" pos="0 0 {_TOOL_LEN}">
        <joint name="hinge" type="ball"/>
        <inertial pos="0 0 0.06" mass="0.48" diaginertia="0.006 0.007 0.012"/>
        <site name="uav_cm" pos="0 0 0.06" size="0.01"/>
        <geom type="cylinder" fromto="0 0 0 0 0 0.06" size="0.006" rgba="0.3 0.3 0.3 1"/>
        <geom type="box" pos="0 0 0.06" size="0.06 0.04 0.02" rgba="0.2 0.4 0.9 1"/>
        <geom type="capsule" fromto="-0.2 -0.2 0.06 0.2 0.2 0.06" size="0.01" rgba="0.2 0.2 0.2 1"/>
        <geom type="capsule" fromto="-0.2 0.2 0.06 0.2 -0.2 0.06" size="0.01" rgba="0.2 0.2 0.2 1"/>
        <geom type="cylinder" pos="0.2 0.2 0.075" size="0.09 0.003" rgba="0.8 0.8 0.8 0.5"/>
        <geom type="cylinder" pos="-0.2 0.2 0.075" size="0.09 0.003" rgba="0.8 0.8 0.8 0.5"/>
        <geom type="cylinder" pos="0.2 -0.2 0.075" size="0.09 0.003" rgba="0.8 0.8 0.8 0.5"/>
        <geom type="cylinder" pos="-0.2 -0.2 0.075" size="0.09 0.003" rgba="0.8 0.8 0.8 0.5"/>
      </body>
      </body>"""
    motors = "\n".join(f'    <motor name="tau{i}" joint="q{i}" gear="1"/>' for i in range(1, 8))
    base_open = f"""
    <body name="base" pos="{BASE_POS[0]} {BASE_POS[1]} {BASE_POS[2]}">"""
    base_close = "\n    </body>"
    if moving_base:  # the deck: 6 scalar joints in one body, applied in order (slides, then z, y, x)
        joints = "".join(f'\n      <joint name="deck_{n}" type="{t}" axis="{a}"/>' for n, t, a in DECK_JOINTS)
        base_open = f"""
    <body name="deck" pos="0 0 0">{joints}
      <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>""" + base_open
        base_close += "\n    </body>"
    return f"""<mujoco model="lwr_uav_landing">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option timestep="{timestep}" integrator="Euler" gravity="0 0 -9.81">
    <flag contact="disable" eulerdamp="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0"/>
    <joint limited="false" damping="0" armature="0"/>
    <motor ctrllimited="false"/>
  </default>
  <visual><global offwidth="960" offheight="720"/></visual>
  <worldbody>
    <light pos="0.5 -1 2.5" dir="-0.2 0.4 -1" diffuse="0.8 0.8 0.8"/>
    <geom type="plane" pos="0.8 0.2 0" size="1.5 1.5 0.01" rgba="0.85 0.85 0.85 1"/>{base_open}
      <inertial pos="0 0 0.048" mass="1.21" diaginertia="0.005 0.005 0.005"/>
      <geom type="cylinder" fromto="0 0 0 0 0 0.102" size="0.07" rgba="0.5 0.5 0.5 1"/>{body}{uav}{close}{base_close}
  </worldbody>
  <actuator>
{motors}
    <motor name="f_T" site="uav_cm" gear="0 0 1 0 0 0"/>
    <motor name="tau_att_x" site="uav_cm" gear="0 0 0 1 0 0"/>
    <motor name="tau_att_y" site="uav_cm" gear="0 0 0 0 1 0"/>
    <motor name="tau_att_z" site="uav_cm" gear="0 0 0 0 0 1"/>
  </actuator>
</mujoco>
"""


@dataclasses.dataclass(frozen=True)
class Ids:
    """Static indices into the model (Python ints; the same for every configuration).

    Attributes:
      ee_site: the end-effector site EE (pivot of the hinge, at the tool tip).
      ee_body: the body carrying the EE site (the tool welded to link 7's flange).
      uav_body: the UAV body (frame origin at the pivot, CM at body_ipos).
      uav_site: the site at the UAV's CM where thrust and attitude torques act.
      hinge_qpos: first qpos address of the ball joint (4 entries, quaternion w, x, y, z).
      arm_dof: first qpos and dof address of the arm's joints (0; 6 on a moving base, whose dofs
        come first and coincide in qpos and qvel: six scalar joints).
      deck_body, base_body: the deck (-1 on a fixed base) and the arm's base.
    """

    ee_site: int
    ee_body: int
    uav_body: int
    uav_site: int
    hinge_qpos: int
    arm_dof: int = 0
    deck_body: int = -1
    base_body: int = -1

    @property
    def moving_base(self) -> bool:
        return self.deck_body >= 0


def ids(model: mujoco.MjModel) -> Ids:
    """Look up the static indices of `model` (built by `build`)."""
    name = mujoco.mj_name2id
    uav = name(model, mujoco.mjtObj.mjOBJ_BODY, "uav")
    return Ids(
        ee_site=name(model, mujoco.mjtObj.mjOBJ_SITE, "ee"),
        ee_body=name(model, mujoco.mjtObj.mjOBJ_BODY, "tool"),
        uav_body=uav,
        uav_site=name(model, mujoco.mjtObj.mjOBJ_SITE, "uav_cm"),
        hinge_qpos=int(model.jnt_qposadr[name(model, mujoco.mjtObj.mjOBJ_JOINT, "hinge")]),
        arm_dof=int(model.jnt_dofadr[name(model, mujoco.mjtObj.mjOBJ_JOINT, "q1")]),
        deck_body=name(model, mujoco.mjtObj.mjOBJ_BODY, "deck"),
        base_body=name(model, mujoco.mjtObj.mjOBJ_BODY, "base"),
    )


def build(timestep: float = 1e-3, moving_base: bool = False) -> mujoco.MjModel:
    """Compile the MuJoCo model (nq = 11, nv = 10, nu = 11; on a moving base nq = 17, nv = 16) with
    the given step [s]."""
    return mujoco.MjModel.from_xml_string(mjcf(timestep, moving_base))


def home_qpos(model: mujoco.MjModel) -> np.ndarray:
    """qpos (nq,) of the home posture: arm at `Q_HOME`, UAV upright (hinge quaternion identity)."""
    qpos = np.zeros(model.nq)
    a = ids(model).arm_dof
    qpos[a:a + N_ARM] = Q_HOME
    qpos[ids(model).hinge_qpos] = 1.0
    return qpos


def tilted_hinge_quat(q_uav_home: Any, euler0: Any) -> Any:
    """Ball-joint quaternion (w, x, y, z) that starts the UAV at the world attitude of the ZYX Euler
    angles `euler0` (phi, theta, psi) [rad], given its world orientation `q_uav_home` with the ball
    joint at identity (`data.xquat` of the UAV body at the home posture): conj(q_home) x q(euler0).

    `Scenario.euler0` at the MJX level; jnp arithmetic, so it serves the MJX program and the C
    reference alike.
    """
    q_home = jnp.asarray(q_uav_home)
    conj = q_home * jnp.asarray([1.0, -1.0, -1.0, -1.0], q_home.dtype)
    return hinge.quat_multiply(conj, hinge.quat_from_euler(jnp.asarray(euler0, q_home.dtype)))


def set_plant_c(model: mujoco.MjModel, plant: Plant) -> mujoco.MjModel:
    """Write one plant's m, J, l and g into a MuJoCo C model (in place; returns it)."""
    i = ids(model)
    model.body_mass[i.uav_body] = float(plant.m)
    model.body_inertia[i.uav_body] = [float(plant.J_xx), float(plant.J_yy), float(plant.J_zz)]
    model.body_ipos[i.uav_body] = [0.0, 0.0, float(plant.l)]
    model.site_pos[i.uav_site] = [0.0, 0.0, float(plant.l)]
    model.opt.gravity[:] = [0.0, 0.0, -float(plant.g)]
    return model


def with_plant(mx, plant: Plant, i: Ids):
    """An `mjx.Model` with the UAV's m, J, l and g taken from `plant` (traceable, one plant).

    Batched rollouts call this inside `vmap`/`lax.map`, so the batch lives in these few fields of
    the model (body_mass, body_inertia, body_ipos, site_pos, opt.gravity), not in separate XMLs.
    """
    dtype = mx.body_mass.dtype
    l = jnp.asarray(plant.l, dtype)
    cm = jnp.stack([jnp.zeros_like(l), jnp.zeros_like(l), l])
    inertia = jnp.stack([plant.J_xx, plant.J_yy, plant.J_zz]).astype(dtype)
    gravity = jnp.stack([0.0 * l, 0.0 * l, -jnp.asarray(plant.g, dtype)])
    return mx.tree_replace({
        "body_mass": mx.body_mass.at[i.uav_body].set(jnp.asarray(plant.m, dtype)),
        "body_inertia": mx.body_inertia.at[i.uav_body].set(inertia),
        "body_ipos": mx.body_ipos.at[i.uav_body].set(cm),
        "site_pos": mx.site_pos.at[i.uav_site].set(cm),
        "opt.gravity": gravity,
    })


def deck_frame(r_pivot: Any, lever: Any, xp: Any = jnp) -> tuple[Any, Any]:
    """(centre of rotation C, base offset from C) [m], world, for a pivot at rest at r_pivot (3,)
    that sits at `lever` (3,) from the ship's centre of rotation (`environment.deck`): C = r_pivot
    - lever, and the arm's base at BASE_POS - C from it."""
    C = xp.asarray(r_pivot) - xp.asarray(lever)
    return C, xp.asarray(BASE_POS, C.dtype) - C


def with_deck(mx, i: Ids, r_pivot: Any, lever: Any):
    """An `mjx.Model` on a moving base whose deck's centre of rotation puts the pivot (at rest, home
    posture) at `lever` from it (`deck_frame`; traceable, one lever)."""
    dtype = mx.body_pos.dtype
    C, off = deck_frame(jnp.asarray(r_pivot, dtype), jnp.asarray(lever, dtype))
    return mx.tree_replace({"body_pos": mx.body_pos.at[i.deck_body].set(C).at[i.base_body].set(off)})


def set_deck_c(model: mujoco.MjModel, r_pivot: Any, lever: Any) -> mujoco.MjModel:
    """`with_deck` for a MuJoCo C model (in place; returns it)."""
    i = ids(model)
    C, off = deck_frame(np.asarray(r_pivot, float), np.asarray(lever, float), np)
    model.body_pos[i.deck_body] = C
    model.body_pos[i.base_body] = off
    return model


__all__ = ["BASE_POS", "DECK_FROM_POSE", "DECK_JOINTS", "N_ARM", "N_DECK", "Q_HOME", "Ids", "build", "deck_frame",
           "home_qpos", "ids", "mjcf", "set_deck_c", "set_plant_c", "with_deck", "with_plant"]
