"""Wind on the UAV: mean wind, Dryden turbulence, discrete 1-cos gusts, and the drag that turns it
into a force and a torque.

Air velocity at the UAV (world frame, m/s): v_air = v_mean + R_w (u_g, v_g, w_g) + sum of gusts,
with R_w turning the along-wind / cross-wind / vertical axes of the turbulence into the world.

Mean wind: speed U [m/s] blowing TOWARDS azimuth `direction` [rad] (from world +x, counter-
clockwise; meteorological "wind from" is direction + pi).

Dryden turbulence, continuous forms of MIL-HDBK-1797 (1997), Sec. 3.7 (also MIL-F-8785C Sec.
3.7.2.2) with Taylor's frozen-field hypothesis at the convection speed V = max(U, V_MIN): one-sided
spectra in w [rad/s] (integral over (0, inf) = sigma^2)

    Phi_u(w) = sigma_u^2 2 L_u / (pi V) / (1 + (L_u w / V)^2),
    Phi_v(w) = sigma_v^2 2 L_v / (pi V) (1 + 12 (L_v w / V)^2) / (1 + 4 (L_v w / V)^2)^2,   (w alike)

realised by the shaping filters (unit-intensity white noise n, E[n(t) n(s)] = delta(t - s))

    H_u(s) = sigma_u sqrt(2 L_u / V) / (1 + (L_u / V) s),
    H_v(s) = sigma_v sqrt(2 L_v / V) (1 + 2 sqrt(3) (L_v / V) s) / (1 + 2 (L_v / V) s)^2.

Each filter is discretised exactly for the control step (matrix exponential and the noise
covariance by Van Loan's method), so the sampled sequence has the continuous process's covariance
at the sample times, driven by seeded standard normals (`turbulence_init`, `turbulence_step`).
`Wind.low_altitude` gives MIL-HDBK-1797's low-altitude intensities and lengths (h < 1000 ft) from
the wind speed at 20 ft, W20: sigma_w = 0.1 W20, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4,
2 L_w = h, L_u = 2 L_v = h / (0.177 + 0.000823 h)^1.2 (h in ft).

Discrete gusts, the full 1-cos shape (as in certification gust cases): over a gust length L [m]
travelling at V, starting at `onset` [s], v_gust = A (1 - cos(2 pi V (t - onset) / L)) / 2 for
0 <= V (t - onset) <= L, else 0; amplitude A (3,) [m/s], world frame. (MIL-F-8785C's discrete gust
rises over d_m = L / 2 and then holds; a long plateau is a later gust with the mean wind raised.)

Drag (`Drag`): the relative air velocity in the body frame v_r = R^T (v_air - r_dot_CM) gives

    F_b = c_lin * v_r + rho / 2 * CdA * |v_r| v_r        (elementwise per body axis, N)
    tau_b = r_cp x F_b                                   (about the CM, N m)

a linear (rotor, "induced") drag plus a quadratic bluff-body drag per body axis. Defaults are
ASSUMED for an AR.Drone 2.0 with the indoor hull (about 0.52 m x 0.45 m, 0.48 kg), not measured:
Cd = 1 on projected areas of 0.04 m^2 (x, y: side view of hull and rotors) and 0.09 m^2 (z: plan
view), no linear term, the centre of pressure 0.02 m above the CM. Set them from a wind-tunnel or
flight identification where one exists.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax import hinge
from uavland_jax.plant import with_overrides

V_MIN = 1.0  # m/s: convection speed floor of the frozen-field hypothesis (no Dryden at U = 0)
FT = 0.3048  # m per ft


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Drag:
    """Drag model coefficients (module docstring).

    Attributes:
      | field | shape    | unit    | meaning                                      |
      | ----- | -------- | ------- | -------------------------------------------- |
      | rho   | (...)    | kg/m^3  | air density                                  |
      | CdA   | (..., 3) | m^2     | drag coefficient x area per body axis        |
      | c_lin | (..., 3) | N s/m   | linear drag per body axis                    |
      | r_cp  | (..., 3) | m       | centre of pressure from the CM, body frame   |
    """

    rho: jax.Array
    CdA: jax.Array
    c_lin: jax.Array
    r_cp: jax.Array

    @classmethod
    def ardrone(cls, **overrides: Any) -> Drag:
        """The assumed AR.Drone 2.0 defaults of the module docstring."""
        values = dict(rho=1.225, CdA=(0.04, 0.04, 0.09), c_lin=(0.0, 0.0, 0.0), r_cp=(0.0, 0.0, 0.02))
        return cls(**with_overrides("Drag", values, overrides))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Wind:
    """Mean wind, Dryden turbulence and 1-cos gusts at the UAV (module docstring).

    Attributes:
      | field          | shape       | unit | meaning                                             |
      | -------------- | ----------- | ---- | --------------------------------------------------- |
      | speed          | (...)       | m/s  | mean wind speed U                                   |
      | direction      | (...)       | rad  | azimuth the wind blows towards (from +x, CCW)       |
      | sigma          | (..., 3)    | m/s  | turbulence intensities (along, cross, vertical)     |
      | length         | (..., 3)    | m    | Dryden scale lengths L_u, L_v, L_w (1797 form)      |
      | gust_amplitude | (..., G, 3) | m/s  | 1-cos gust amplitude vectors, world frame           |
      | gust_length    | (..., G)    | m    | gust lengths                                        |
      | gust_onset     | (..., G)    | s    | gust start times                                    |
      | drag           | Drag        |      | drag coefficients                                   |
    """

    speed: jax.Array
    direction: jax.Array
    sigma: jax.Array
    length: jax.Array
    gust_amplitude: jax.Array
    gust_length: jax.Array
    gust_onset: jax.Array
    drag: Drag

    @classmethod
    def create(cls, speed: Any = 0.0, direction: Any = 0.0, sigma: Any = (0.0, 0.0, 0.0),
               length: Any = (100.0, 50.0, 5.0), gusts: tuple = (), drag: Drag | None = None) -> Wind:
        """Build and validate (float64). `gusts`: (amplitude (3,), length, onset) triples."""
        speed_, dir_, sig_, len_ = (np.asarray(v, np.float64) for v in (speed, direction, sigma, length))
        amp = np.asarray([g[0] for g in gusts], np.float64).reshape(-1, 3)
        glen = np.asarray([g[1] for g in gusts], np.float64).reshape(-1)
        gon = np.asarray([g[2] for g in gusts], np.float64).reshape(-1)
        for name, v in (("speed", speed_), ("direction", dir_), ("sigma", sig_), ("length", len_),
                        ("gust amplitude", amp), ("gust length", glen), ("gust onset", gon)):
            if not np.all(np.isfinite(v)):
                raise ValueError(f"Wind.{name}: expected finite values, found {v}")
        if np.any(speed_ < 0) or np.any(sig_ < 0) or np.any(len_ <= 0) or np.any(glen <= 0):
            raise ValueError(f"Wind: expected speed >= 0, sigma >= 0, length > 0, gust length > 0, found "
                             f"speed={speed_}, sigma={sig_}, length={len_}, gust lengths={glen}")
        if sig_.shape[-1:] != (3,) or len_.shape[-1:] != (3,):
            raise ValueError(f"Wind: expected sigma and length of shape (..., 3), found {sig_.shape}, {len_.shape}")
        drag = Drag.ardrone() if drag is None else drag
        return cls(speed=jnp.asarray(speed_), direction=jnp.asarray(dir_), sigma=jnp.asarray(sig_),
                   length=jnp.asarray(len_), gust_amplitude=jnp.asarray(amp), gust_length=jnp.asarray(glen),
                   gust_onset=jnp.asarray(gon), drag=drag)

    @staticmethod
    def low_altitude(W20: float, height: float) -> tuple[np.ndarray, np.ndarray]:
        """MIL-HDBK-1797 low-altitude (sigma (3,), length (3,)) [m/s, m] for W20 [m/s] at height [m].

        The forms hold for 10 ft <= h <= 1000 ft; h is clipped to 10 ft below (module docstring).
        """
        return low_altitude(float(W20), float(height), np)


def low_altitude(W20: Any, height: Any, xp: Any = jnp) -> tuple[Any, Any]:
    """`Wind.low_altitude` on arrays (xp = jnp, traceable: W20 and height (...) give (..., 3))."""
    h = xp.maximum(xp.asarray(height) / FT, 10.0)
    sigma_w = 0.1 * xp.asarray(W20)
    sigma_uv = sigma_w / (0.177 + 0.000823 * h) ** 0.4
    L_u = h / (0.177 + 0.000823 * h) ** 1.2 * FT
    # 1797 form: L_v = L_u / 2, L_w = h / 2
    return xp.stack([sigma_uv, sigma_uv, sigma_w], axis=-1), xp.stack([L_u, L_u / 2.0, h / 2.0 * FT], axis=-1)


# ----------------------------------------------------------------------------- Dryden filters


def dryden_psd(w: jax.Array, sigma: jax.Array, L: jax.Array, V: jax.Array, axis: int) -> jax.Array:
    """The one-sided Dryden spectrum [(m/s)^2 s/rad] of axis 0 (u) or 1, 2 (v, w) at w [rad/s]."""
    x = L * w / V
    if axis == 0:
        return sigma**2 * 2 * L / (jnp.pi * V) / (1 + x**2)
    return sigma**2 * 2 * L / (jnp.pi * V) * (1 + 12 * x**2) / (1 + 4 * x**2) ** 2


def dryden_state_space(sigma: jax.Array, L: jax.Array, V: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Continuous (A (5, 5), B (5, 3), C (3, 5)) of the three shaping filters, states (u; v1, v2; w1, w2).

    Controllable canonical forms of H_u and H_v, H_w (module docstring); B maps the three unit
    white noises, C reads (u_g, v_g, w_g).
    """
    dtype = jnp.result_type(sigma, L, V)
    T = L / V  # (3,)
    z = jnp.zeros((), dtype)
    A = jnp.zeros((5, 5), dtype)
    A = A.at[0, 0].set(-1.0 / T[0])
    Bm = jnp.zeros((5, 3), dtype).at[0, 0].set(1.0)
    Cm = jnp.zeros((3, 5), dtype).at[0, 0].set(sigma[0] * jnp.sqrt(2 * T[0]) / T[0])
    for j, i0 in ((1, 1), (2, 3)):
        # H = k (1 + b s) / (1 + a s)^2 = (k b / a^2) (s + 1/b) / (s + 1/a)^2,  a = 2T, b = 2 sqrt(3) T
        a, b = 2 * T[j], 2 * jnp.sqrt(3.0) * T[j]
        k = sigma[j] * jnp.sqrt(2 * T[j])
        A = A.at[i0, i0 + 1].set(1.0 + z)
        A = A.at[i0 + 1, i0].set(-1.0 / a**2)
        A = A.at[i0 + 1, i0 + 1].set(-2.0 / a)
        Bm = Bm.at[i0 + 1, j].set(1.0)
        gain = k * b / a**2
        Cm = Cm.at[j, i0].set(gain / b)
        Cm = Cm.at[j, i0 + 1].set(gain)
    return A, Bm, Cm


def discretize(A: jax.Array, B: jax.Array, dt: float) -> tuple[jax.Array, jax.Array]:
    """Exact discretisation of dx = A x dt + B dW: (Ad, chol(Qd)) by Van Loan's method.

    Qd = int_0^dt e^{A s} B B^T e^{A^T s} ds is the covariance a unit-intensity white noise adds
    over one step; x_{k+1} = Ad x_k + chol(Qd) n_k with n_k standard normal reproduces the
    continuous process at the sample times exactly.
    """
    n = A.shape[0]
    M = jnp.block([[-A, B @ B.T], [jnp.zeros_like(A), A.T]]) * dt
    E = jax.scipy.linalg.expm(M)
    Ad = E[n:, n:].T
    Qd = Ad @ E[:n, n:]
    Qd = 0.5 * (Qd + Qd.T) + 1e-300 * jnp.eye(n, dtype=A.dtype)
    return Ad, jnp.linalg.cholesky(Qd)


def convection_speed(wind: Wind) -> jax.Array:
    """V = max(U, V_MIN) [m/s], the speed at which the frozen turbulence field passes the UAV."""
    return jnp.maximum(wind.speed, V_MIN)


def turbulence_filters(wind: Wind, dt: float) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(Ad (5, 5), chol(Qd) (5, 5), C (3, 5)) of one wind for the step dt [s] (computed once per rollout)."""
    V = convection_speed(wind)
    A, B, C = dryden_state_space(wind.sigma, wind.length, V)
    Ad, Ld = discretize(A, B, dt)
    return Ad, Ld, C


def turbulence_init(filters: tuple[jax.Array, jax.Array, jax.Array], key: jax.Array) -> jax.Array:
    """A draw of the filter state from its stationary distribution (so the record starts stationary)."""
    Ad, Ld, _ = filters
    # stationary covariance P = Ad P Ad^T + Q, by a doubling iteration (converges as Ad^(2^k))
    Q = Ld @ Ld.T
    P, Ak = Q, Ad
    for _ in range(40):
        P = P + Ak @ P @ Ak.T
        Ak = Ak @ Ak
    P = 0.5 * (P + P.T) + 1e-300 * jnp.eye(5, dtype=P.dtype)
    return jnp.linalg.cholesky(P) @ jax.random.normal(key, (5,), P.dtype)


def turbulence_step(filters: tuple[jax.Array, jax.Array, jax.Array], x: jax.Array, key: jax.Array) -> jax.Array:
    """x_{k+1} = Ad x_k + chol(Qd) n_k, n_k ~ N(0, I) from `key`."""
    Ad, Ld, _ = filters
    return Ad @ x + Ld @ jax.random.normal(key, (5,), x.dtype)


def turbulence_velocity(wind: Wind, filters: tuple[jax.Array, jax.Array, jax.Array], x: jax.Array) -> jax.Array:
    """World-frame turbulence velocity (3,) [m/s] of the filter state: R_w (u_g, v_g, w_g)."""
    ugw = filters[2] @ x
    c, s = jnp.cos(wind.direction), jnp.sin(wind.direction)
    return jnp.stack([c * ugw[0] - s * ugw[1], s * ugw[0] + c * ugw[1], ugw[2]])


def mean_velocity(wind: Wind) -> jax.Array:
    """World-frame mean wind (3,) [m/s]."""
    return wind.speed * jnp.stack([jnp.cos(wind.direction), jnp.sin(wind.direction), jnp.zeros_like(wind.speed)])


def gust_velocity(wind: Wind, t: jax.Array) -> jax.Array:
    """Sum of the 1-cos gusts (3,) [m/s] at time t [s] (module docstring)."""
    V = convection_speed(wind)
    s = V * (t - wind.gust_onset)  # (G,) distance travelled into each gust
    inside = (s >= 0) & (s <= wind.gust_length)
    shape = jnp.where(inside, 0.5 * (1 - jnp.cos(2 * jnp.pi * s / wind.gust_length)), 0.0)
    return jnp.sum(shape[:, None] * wind.gust_amplitude, axis=0)  # zeros for G = 0


def air_load(drag: Drag, q: jax.Array, v_air: jax.Array, v_cm: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Drag force (world, (3,) N) and torque about the CM (body, (3,) N m) on the UAV (module docstring).

    Args:
      drag: coefficients; q: UAV quaternion (4,); v_air: air velocity (3,) [m/s], world;
      v_cm: CM velocity (3,) [m/s], world.
    """
    v_r = hinge.rotate_inverse(q, v_air - v_cm)
    speed = jnp.sqrt(jnp.sum(v_r**2) + 1e-30)
    F_b = drag.c_lin * v_r + 0.5 * drag.rho * drag.CdA * speed * v_r
    return hinge.rotate(q, F_b), jnp.cross(drag.r_cp, F_b)


__all__ = [
    "FT", "V_MIN", "Drag", "Wind", "air_load", "convection_speed", "discretize", "dryden_psd",
    "dryden_state_space", "gust_velocity", "low_altitude", "mean_velocity", "turbulence_filters", "turbulence_init",
    "turbulence_step", "turbulence_velocity",
]
