"""The controllers inside the full-system step: arm torque law (21), EE orientation (19), UAV (7).

The control law is written once over an array namespace `xp` (`jax.numpy` for MJX, `numpy` for the
MuJoCo C reference): both simulators extract their own measurements (`Sensed`) with their own
Jacobian and mass-matrix routines and then run the same arithmetic here.

The outer loop is one linear map u = -K xi with xi (18,) and u (6,) in the layout of
`uavland_jax.laws` (`laws.XI`, `laws.U`; the sign of (34) is u = -K xi, `docs/models.md`). One
(6, 18) K represents all three outer loops: model-free (18), coupled (26)-(28), decoupling
(34)-(35); `from_K` places the per-axis gains by `laws.state_index` / `laws.output_index`, and
`outer_gains` fills it from the paper's gain names.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax import linalg
from uavland_jax.arm.model import Q_HOME
from uavland_jax.controllers import CONTROLLERS, GAIN_NAMES
from uavland_jax.laws import attitude_torque, output_index, state_index
from uavland_jax.paper import REFERENCE_GAINS
from uavland_jax.plant import Plant, with_overrides


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ArmGains:
    """Gains of the arm's inner torque controller.

    Attributes:
      | field  | shape | unit        | meaning                                                   |
      | ------ | ----- | ----------- | --------------------------------------------------------- |
      | k_EE   | ()    | 1/s^2       | EE orientation P gain, eq. (19)                           |
      | k_wEE  | ()    | 1/s         | EE orientation D gain, eq. (19)                           |
      | lam    | ()    | -           | damping of the pseudo-inverse J^T (J J^T + lam^2 I)^-1    |
      | k_n    | ()    | N m/rad     | nullspace posture stiffness (elbow-down field, see below) |
      | d_n    | ()    | N m s/rad   | nullspace posture damping                                 |
      | q_home | (7,)  | rad         | elbow-down posture the nullspace torques pull toward      |
      | payload| ()    | -           | 1: the UAV's mass at the pivot is in M (see arm_model_terms) |

    The paper's elbow field [19] is not specified; it is approximated by a joint-space PD toward
    `q_home`, projected into the nullspace.
    """

    k_EE: jax.Array
    k_wEE: jax.Array
    lam: jax.Array
    k_n: jax.Array
    d_n: jax.Array
    q_home: jax.Array
    payload: jax.Array

    @classmethod
    def paper(cls, **overrides: Any) -> ArmGains:
        """(k_EE, k_wEE) = (12, 7) from Section IV; lam = 1e-3, k_n = 20, d_n = 5, payload = 1
        (this project's choices)."""
        values = dict(k_EE=12.0, k_wEE=7.0, lam=1e-3, k_n=20.0, d_n=5.0, q_home=Q_HOME, payload=1.0)
        return cls(**with_overrides("ArmGains", values, overrides))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class OuterGains:
    """The outer loop as one linear map u = -K xi (see the module docstring for xi and u).

    Attributes:
      K: (6, 18) gain matrix.
      use_cm: () 1.0 when the controlled point is the UAV's CM (coupled, decoupling), 0.0 when it is
        the end-effector (model-free); an array leaf so all three controllers share one compilation.
    """

    K: jax.Array
    use_cm: jax.Array


def outer_gains(controller: str, **gains: Any) -> OuterGains:
    """Fill the (6, 18) K of one controller from its per-axis gains (u = -K xi).

    Args:
      controller: "model_free" (gains K1: (3,) for every axis or (3, 3) rows x, y, z),
        "coupled" (K2: (5,), K3: (5,), K4: (3,)) or "decoupling" (K_x, K_y: (2, 6), K_z, K_psi: (3,)).
        Gain vectors are in the paper's state order of (18), (26)-(28), (34)-(35) (`laws.LAYOUTS`).

    Returns:
      OuterGains (float64).
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"controller: expected one of {CONTROLLERS}, found {controller!r}")
    per_axis = {}
    for i, (axis, name) in enumerate(GAIN_NAMES[controller].items()):
        g = np.asarray(gains[name], float)
        if controller == "model_free":  # K1 for every axis, or one row per axis
            g = np.broadcast_to(g, (3, 3))[i]
        per_axis[axis] = np.atleast_2d(g)
    return from_K(controller, per_axis)


def paper_gains(plant: Plant | None = None) -> dict[str, OuterGains]:
    """Outer gains of Section IV for the AR.Drone from the rounded reference numbers (`paper.REFERENCE_GAINS`).

    A fixed, dependency-free set for tests and the benchmark; `run_paper_mjx` designs with
    `uavland_jax.controllers.design` instead (`from_design` converts its output).
    K2 and K3 ("coupled") are the paper-model Ackermann designs (K3 is unstable on the true hinged
    dynamics, `docs/models.md`); "coupled_exact" is the same design on the exact linearisation
    (4 significant digits). K_psi places {-3, -3, -3} on (32) with int psi~.
    """
    p = Plant.ardrone() if plant is None else plant
    J_zz, k_psi, k_wz = float(p.J_zz), float(p.k_psi), float(p.k_wz)
    K_psi = (9.0 * J_zz - k_wz, 27.0 * J_zz - k_psi, -27.0 * J_zz)         # (s + 3)^3 on (32)
    out = {}
    for name, gains in REFERENCE_GAINS.items():
        base = name.removesuffix("_exact")
        out[name] = outer_gains(base, **gains, **({"K_psi": K_psi} if base == "decoupling" else {}))
    return out


def from_K(controller: str, K: dict[str, Any]) -> OuterGains:
    """`OuterGains` from per-axis gains axis -> (..., p, n), as `controllers.design(...).K` gives.

    Batch dimensions in front are kept: K (..., 6, 18), use_cm (...).
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"controller: expected one of {CONTROLLERS}, found {controller!r}")
    K = {ax: jnp.asarray(K[ax], jnp.float64) for ax in GAIN_NAMES[controller]}
    batch = jnp.broadcast_shapes(*[k.shape[:-2] for k in K.values()])
    out = jnp.zeros((*batch, 6, 18), jnp.float64)
    for ax, k in K.items():
        cols = jnp.asarray(state_index(controller, ax))
        for p, row in enumerate(output_index(controller, ax)):
            out = out.at[..., row, cols].set(jnp.broadcast_to(k[..., p, :], (*batch, len(cols))))
    use_cm = 0.0 if controller == "model_free" else 1.0
    return OuterGains(K=out, use_cm=jnp.full(batch, use_cm, jnp.float64))


def from_design(controller: str, design: Any) -> OuterGains:
    """Convert a design to `OuterGains`: a `controllers.Design` (or anything with a `.K` dict of
    axis -> (..., p, n)), or a mapping / object with the gain names of `outer_gains`
    (K1 / K2, K3, K4 / K_x, K_y, K_z, K_psi)."""
    if isinstance(getattr(design, "K", None), dict):
        return from_K(controller, design.K)
    names = {"model_free": ("K1",), "coupled": ("K2", "K3", "K4"),
             "decoupling": ("K_x", "K_y", "K_z", "K_psi")}[controller]
    get = (lambda k: design[k]) if isinstance(design, dict) else (lambda k: getattr(design, k))
    return outer_gains(controller, **{k: np.asarray(get(k)) for k in names})


class Sensed(NamedTuple):
    """What the controller measures, extracted from a simulator state (arm dofs first, n = 7).

    Attributes:
      q, qdot: (7,) arm joint angles [rad] and rates [rad/s].
      M: (7, 7) arm block of the joint-space mass matrix [kg m^2].
      bias: (7,) arm block of the bias forces C qdot + g [N m].
      J: (6, 7) EE Jacobian (translational rows, then rotational), world frame.
      Jp_cm: (3, 7) translational Jacobian of the UAV CM w.r.t. the arm joints.
      r_EE, v_EE, w_EE: (3,) EE position [m], velocity [m/s], angular velocity [rad/s], world.
      R_EE: (3, 3) EE orientation (columns: EE axes in the world).
      r_CM, v_CM: (3,) UAV CM position [m] and velocity [m/s], world.
      R_UAV: (3, 3) UAV orientation; w_b: (3,) UAV body rate [rad/s] in the body frame.
    """

    q: Any
    qdot: Any
    M: Any
    bias: Any
    J: Any
    Jp_cm: Any
    r_EE: Any
    v_EE: Any
    w_EE: Any
    R_EE: Any
    r_CM: Any
    v_CM: Any
    R_UAV: Any
    w_b: Any


class CtrlState(NamedTuple):
    """Integrator states of the outer loop: int r~ (3,) [m s] and int Phi~ (3,) [rad s]."""

    int_r: Any
    int_Phi: Any


def euler_angles(R, xp=jnp):
    """(phi, theta, psi) [rad] of R = Rz(psi) Ry(theta) Rx(phi) (body x, y, z; `docs/models.md`, "Conventions")."""
    phi = xp.arctan2(R[2, 1], R[2, 2])
    theta = -xp.arcsin(xp.clip(R[2, 0], -1.0, 1.0))
    psi = xp.arctan2(R[1, 0], R[0, 0])
    return xp.stack([phi, theta, psi])


def ee_angular_accel(arm: ArmGains, R_EE, w_EE, R_d, xp=jnp):
    """Desired EE angular acceleration (3,) [rad/s^2], eq. (19) as printed (R_EE R_d)."""
    A = R_EE @ R_d
    vee = xp.stack([A[2, 1] - A[1, 2], A[0, 2] - A[2, 0], A[1, 0] - A[0, 1]])
    return -0.5 * arm.k_EE * vee - arm.k_wEE * w_EE                         # eq. (19)


def _solve(A, B, xp):
    """A^-1 B; in JAX through `uavland_jax.linalg` (batched LAPACK calls in one program deadlocked
    XLA on the CPU, see that module), in numpy through LAPACK."""
    if xp is np:
        return np.linalg.solve(A, B)
    vector = B.ndim == A.ndim - 1
    X = linalg.solve(A, B[..., None] if vector else B)
    return X[..., 0] if vector else X


def arm_torque(arm: ArmGains, s: Sensed, xdd_d, bias, xp=jnp):
    """Joint torques (7,) [N m] of the feed-forward law (21) plus nullspace torques (16).

    tau_j = M J^+ (r_ddot, w_dot)_EE,d + C qdot + g + tau_nsp, with the damped pseudo-inverse
    J^+ = J^T (J J^T + lam^2 I)^-1. tau_nsp = (I - J^T Lambda J M^-1) Gamma_0 uses the dynamically
    consistent projector (Lambda = (J M^-1 J^T)^-1), so the posture torques leave the EE
    acceleration untouched; eq. (16)'s (I - (J^+ J)^T) equals it only for M = I.
    """
    n = s.J.shape[0]
    JJt = s.J @ s.J.T + arm.lam**2 * xp.eye(n)
    qdd = s.J.T @ _solve(JJt, xdd_d, xp)                                   # J^+ x_ddot_d
    gamma0 = -arm.k_n * (s.q - arm.q_home) - arm.d_n * s.qdot
    Minv_Jt = _solve(s.M, s.J.T, xp)                                       # M^-1 J^T (7, 6)
    Lam = _solve(s.J @ Minv_Jt + arm.lam**2 * xp.eye(n), xp.eye(n), xp)
    tau_nsp = gamma0 - s.J.T @ (Lam @ (Minv_Jt.T @ gamma0))                # eq. (16), consistent
    return s.M @ qdd + bias + tau_nsp                                      # eq. (21)


def arm_model_terms(plant: Plant, s: Sensed, payload=1.0, xp=jnp):
    """The arm's own mass matrix (7, 7) and bias forces (7,) from the full model's arm block.

    Eq. (21) uses the manipulator's M(q), C qdot and g(q) (the paper assumes the UAV does not
    affect the arm). MuJoCo's arm block counts the UAV as if locked to the flange; its rotational
    inertia would not even be felt through a ball joint (joint 7 would be given ~60x its inertia).
    So the locked UAV, m Jp_cm^T Jp_cm + J_w^T (R J R^T) J_w, is removed from M, and its weight
    m g Jp_cm^T e_3 from the bias (the thrust f_T = m g carries it). What a ball joint does pass
    is force, so with `payload` = 1 the UAV's mass is put back as a point mass at the pivot,
    m J_p^T J_p (a payload setting, as on the real LWR); with 0 the arm model is the bare arm.
    The UAV's velocity-product terms stay in the bias (second order at these speeds). What is left
    (the UAV's swing, l omega_dot) reaches the arm as a disturbance through the hinge force.
    """
    J_b = xp.stack([plant.J_xx, plant.J_yy, plant.J_zz])
    I_w = (s.R_UAV * J_b) @ s.R_UAV.T                                     # R diag(J) R^T
    J_w = s.J[3:]
    J_p = s.J[:3]
    M = (s.M - plant.m * (s.Jp_cm.T @ s.Jp_cm) - J_w.T @ I_w @ J_w      # the arm alone
         + payload * plant.m * (J_p.T @ J_p))                          # UAV mass at the pivot
    bias = s.bias - plant.m * plant.g * s.Jp_cm[2]
    return M, bias


def control_law(plant: Plant, arm: ArmGains, outer: OuterGains, s: Sensed, c: CtrlState,
                r_0, r_d, dt, xp=jnp):
    """One control tick of the whole scheme (Fig. 3): outer loop, arm torques, UAV commands.

    Args:
      plant: one UAV (scalars). arm: inner gains. outer: K and the controlled point.
      s: measurements. c: integrator states. r_0: (3,) initial position of the controlled point [m].
      r_d: (3,) current set-point of the controlled point [m]. dt: control period [s].

    Returns:
      (ctrl (11,) = (tau_j (7), f_T, b_tau_att (3)), next CtrlState, xi (18,), u (6,)).
    """
    w = outer.use_cm
    r = w * s.r_CM + (1.0 - w) * s.r_EE
    r_dot = w * s.v_CM + (1.0 - w) * s.v_EE
    Phi = euler_angles(s.R_UAV, xp)
    xi = xp.concatenate([r_dot, r - r_0, s.w_b, Phi, c.int_r, c.int_Phi])
    u = -outer.K @ xi                                                      # (18), (26)-(28), (34)-(35)
    w_dot_d = ee_angular_accel(arm, s.R_EE, s.w_EE, xp.eye(3), xp)         # (19) with R_d = I
    M, bias = arm_model_terms(plant, s, arm.payload, xp)
    tau_j = arm_torque(arm, s._replace(M=M), xp.concatenate([u[:3], w_dot_d]), bias, xp)
    tau_att = attitude_torque(plant, Phi, s.w_b, xp) + u[3:]               # (7) + Delta tau_att
    ctrl = xp.concatenate([tau_j, xp.stack([plant.m * plant.g]), tau_att])
    c_next = CtrlState(int_r=c.int_r + dt * (r_d - r), int_Phi=c.int_Phi - dt * Phi)
    return ctrl, c_next, xi, u


__all__ = [
    "CONTROLLERS", "ArmGains", "CtrlState", "OuterGains", "Sensed", "arm_model_terms", "arm_torque",
    "control_law", "ee_angular_accel", "euler_angles", "from_K", "from_design", "outer_gains", "paper_gains",
]
