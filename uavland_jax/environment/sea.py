"""Generated deck motion: a long-crested JONSWAP sea through second-order ship responses.

The wave elevation at the ship's centre of rotation is a seeded sum of N sinusoids (the random-phase
spectral representation; St. Denis and Pierson 1953, DNV-RP-C205 (2010) Sec. 3.5.6):

    eta(t) = sum_i a_i cos(w_i t + eps_i),    a_i = sqrt(2 S(w_i) dw),

with the N frequencies one per equal bin of [w_min, w_max] = [f_lo, f_hi] * w_p, placed at a
seeded uniform position inside the bin (so the record does not repeat with period 2 pi / dw) and
the phases eps_i uniform on [0, 2 pi). S is the JONSWAP spectrum as DNV-RP-C205 (2010) Sec. 3.5.5
writes it:

    S(w) = A_gamma 5/16 Hs^2 w_p^4 w^-5 exp(-5/4 (w / w_p)^-4) gamma^exp(-(w - w_p)^2 / (2 s^2 w_p^2)),
    A_gamma = 1 - 0.287 ln(gamma),  s = 0.07 (w <= w_p), 0.09 (w > w_p),  w_p = 2 pi / Tp.

A_gamma makes 4 sqrt(m0) = Hs to about 1 % for 1 <= gamma <= 7 (tested by quadrature).

Ship response (zero forward speed, so encounter frequency = wave frequency; deep water, k = w^2/g).
Each of heave, roll, pitch is a second-order low-pass of its wave excitation (a "raft" model: the
hull follows the surface at low frequency and filters it above its natural frequency):

    H_j(w) = w_j^2 / (w_j^2 - w^2 + 2 i zeta_j w_j w),     w_j = 2 pi / T_j,
    heave  = H_heave * F_0(k_x L / 2) F_0(k_y B / 2) * eta,
    pitch  = H_pitch * F_1(k_x L / 2) * (-d eta / dx_ship),
    roll   = H_roll * F_1(k_y B / 2) * (d eta / dy_ship),

where k_x = k cos(beta), k_y = k sin(beta) and the factors average the elevation and the slope
over a box-shaped waterplane of length L and beam B (F_0(u) = sin(u) / u; F_1(u) = 3 (sin u -
u cos u) / u^3, the first moment of the elevation over the length divided by the restoring
moment's L^3 / 12): waves much shorter than the ship barely move it. This is the homogeneous
box-shaped hull of Jensen, Mansour and Olsen, "Estimation of ship motions using closed-form
expressions", Ocean Engineering 31 (2004), without their coupling and added-mass terms.

with the waves travelling at heading beta relative to the bow (beta = 180 deg: head seas, 90 deg:
beam seas), so the slopes are k eta cos(beta) and k eta sin(beta), in quadrature with eta.
Ship axes: x forward, y to port, z up (the world frame of the hinge level at rest); roll about x,
pitch about y (positive pitch puts the bow down).

Default ship (`ShipRAO.frigate`), estimates for a generic frigate-size hull (length 125 m, beam
15 m, draught ~4.5 m, GM ~1.2 m), NOT a particular ship:
- heave and pitch natural periods 5.0 s from T = 2 pi sqrt((m + A) / C) with the added mass A ~ m
  (Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, Wiley 2011, Sec. 4.3);
- roll natural period 11 s from T = 2 pi k_xx / sqrt(g GM) with k_xx ~ 0.4 B (same source);
- damping ratios 0.25 (heave, pitch: strong wave-radiation damping) and 0.07 (roll, unstabilised:
  lightly damped), typical of the values quoted for naval vessels (Perez, Ship Motion Control,
  Springer 2005); to be replaced by a real ship's RAOs when they are known.

Limits of the model: a box waterplane (a real hull's finer ends filter less), no forward speed, no
surge/sway/yaw, no coupling between the modes, linear (small-amplitude) responses.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax.plant import with_overrides

G_SEA = 9.81  # m/s^2, deep-water dispersion k = w^2 / g


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ShipRAO:
    """Natural periods and damping ratios of the second-order heave, roll and pitch responses.

    Attributes:
      | field       | shape | unit | meaning                               |
      | ----------- | ----- | ---- | ------------------------------------- |
      | T_heave     | (...) | s    | heave natural period                  |
      | zeta_heave  | (...) | -    | heave damping ratio                   |
      | T_roll      | (...) | s    | roll natural period                   |
      | zeta_roll   | (...) | -    | roll damping ratio                    |
      | T_pitch     | (...) | s    | pitch natural period                  |
      | zeta_pitch  | (...) | -    | pitch damping ratio                   |
      | L           | (...) | m    | waterplane length                     |
      | B           | (...) | m    | waterplane beam                       |
    """

    T_heave: jax.Array
    zeta_heave: jax.Array
    T_roll: jax.Array
    zeta_roll: jax.Array
    T_pitch: jax.Array
    zeta_pitch: jax.Array
    L: jax.Array
    B: jax.Array

    @classmethod
    def frigate(cls, **overrides: Any) -> ShipRAO:
        """The generic frigate-size defaults of the module docstring; keywords override fields."""
        values = dict(T_heave=5.0, zeta_heave=0.25, T_roll=11.0, zeta_roll=0.07, T_pitch=5.0, zeta_pitch=0.25,
                      L=125.0, B=15.0)
        return cls(**with_overrides("ShipRAO", values, overrides))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SeaState:
    """A long-crested JONSWAP sea and the ship it moves (module docstring).

    Attributes:
      | field   | shape    | unit | meaning                                                      |
      | ------- | -------- | ---- | ------------------------------------------------------------ |
      | Hs      | (...)    | m    | significant wave height (4 sqrt(m0))                         |
      | Tp      | (...)    | s    | peak period                                                  |
      | gamma   | (...)    | -    | peak enhancement factor (1: Pierson-Moskowitz, 3.3: JONSWAP) |
      | heading | (...)    | rad  | wave heading relative to the bow (pi: head seas)             |
      | lever   | (..., 3) | m    | nominal pivot position from the ship's centre of rotation,   |
      |         |          |      | ship axes (x forward, y port, z up)                          |
      | ship    | ShipRAO  |      | second-order responses                                       |
      | n_waves | static   |      | N, number of sinusoids                                       |
      | band    | static   |      | (f_lo, f_hi): frequency band as multiples of w_p             |
    """

    Hs: jax.Array
    Tp: jax.Array
    gamma: jax.Array
    heading: jax.Array
    lever: jax.Array
    ship: ShipRAO
    n_waves: int = dataclasses.field(default=128, metadata=dict(static=True))
    band: tuple[float, float] = dataclasses.field(default=(0.5, 4.0), metadata=dict(static=True))

    @classmethod
    def create(cls, Hs: Any, Tp: Any, gamma: Any = 3.3, heading: Any = np.pi, lever: Any = (0.0, 0.0, 0.0),
               ship: ShipRAO | None = None, n_waves: int = 128, band: tuple[float, float] = (0.5, 4.0)) -> SeaState:
        """Build and validate a sea state at the boundary (float64); raises ValueError on bad values."""
        vals = {k: np.asarray(v, np.float64) for k, v in dict(Hs=Hs, Tp=Tp, gamma=gamma, heading=heading).items()}
        lever_ = np.asarray(lever, np.float64)
        for k, v in {**vals, "lever": lever_}.items():
            if not np.all(np.isfinite(v)):
                raise ValueError(f"SeaState.{k}: expected finite values, found {v}")
        if np.any(vals["Hs"] < 0) or np.any(vals["Tp"] <= 0) or np.any(vals["gamma"] < 1):
            raise ValueError(f"SeaState: expected Hs >= 0, Tp > 0, gamma >= 1, found Hs={vals['Hs']}, "
                             f"Tp={vals['Tp']}, gamma={vals['gamma']}")
        if lever_.shape[-1:] != (3,):
            raise ValueError(f"SeaState.lever: expected shape (..., 3), found {lever_.shape}")
        if int(n_waves) < 1 or not (0 < band[0] < band[1]):
            raise ValueError(f"SeaState: expected n_waves >= 1 and 0 < band[0] < band[1], found {n_waves}, {band}")
        ship = ShipRAO.frigate() if ship is None else ship
        return cls(**{k: jnp.asarray(v) for k, v in vals.items()}, lever=jnp.asarray(lever_), ship=ship,
                   n_waves=int(n_waves), band=(float(band[0]), float(band[1])))


def jonswap(w: jax.Array, Hs: jax.Array, Tp: jax.Array, gamma: jax.Array) -> jax.Array:
    """One-sided JONSWAP spectrum S(w) [m^2 s/rad] (DNV-RP-C205 (2010) eq. 3.5.5; module docstring).

    Args:
      w: angular frequencies [rad/s] (> 0), any shape broadcasting with the parameters.
      Hs: [m]; Tp: [s]; gamma: [-].
    """
    wp = 2.0 * jnp.pi / Tp
    sigma = jnp.where(w <= wp, 0.07, 0.09)
    a_gamma = 1.0 - 0.287 * jnp.log(gamma)
    pm = 5.0 / 16.0 * Hs**2 * wp**4 * w**-5.0 * jnp.exp(-1.25 * (w / wp) ** -4.0)
    return a_gamma * pm * gamma ** jnp.exp(-0.5 * ((w - wp) / (sigma * wp)) ** 2)


def second_order_rao(w: jax.Array, T: jax.Array, zeta: jax.Array) -> jax.Array:
    """H(w) = w_n^2 / (w_n^2 - w^2 + 2 i zeta w_n w), w_n = 2 pi / T (complex, shape of w)."""
    wn = 2.0 * jnp.pi / T
    return wn**2 / (wn**2 - w**2 + 2j * zeta * wn * w)


def box_factors(u: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(F_0, F_1)(u) of the module docstring; series near u = 0 (F_0 = 1 - u^2/6, F_1 = 1 - u^2/10)."""
    small = jnp.abs(u) < 1e-3
    us = jnp.where(small, 1.0, u)
    f0 = jnp.where(small, 1 - u**2 / 6, jnp.sin(us) / us)
    f1 = jnp.where(small, 1 - u**2 / 10, 3 * (jnp.sin(us) - us * jnp.cos(us)) / us**3)
    return f0, f1


def components(sea: SeaState, key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """The N sinusoids of one sea: frequencies, amplitudes, phases and the complex response gains.

    Args:
      sea: one `SeaState` (scalar fields, lever (3,)).
      key: a JAX PRNG key (the seed of the realisation).

    Returns:
      w (N,) [rad/s], a (N,) [m], eps (N,) [rad], G (N, 3) complex: the complex amplitude per metre
      of wave of (heave [m], roll [rad], pitch [rad]), so that q_j(t) = sum_i a_i Re(G_ij e^{i(w_i t + eps_i)}).
    """
    n = sea.n_waves
    wp = 2.0 * jnp.pi / sea.Tp
    w_lo, w_hi = sea.band[0] * wp, sea.band[1] * wp
    dw = (w_hi - w_lo) / n
    k_pos, k_phase = jax.random.split(key)
    # float32 rollouts draw in float32: for one seed a different realisation than float64's
    dtype = jnp.result_type(sea.Tp)
    u = jax.random.uniform(k_pos, (n,), dtype=dtype)
    w = w_lo + (jnp.arange(n) + u) * dw
    a = jnp.sqrt(2.0 * jonswap(w, sea.Hs, sea.Tp, sea.gamma) * dw)
    eps = jax.random.uniform(k_phase, (n,), dtype=dtype, maxval=2.0 * jnp.pi)
    k = w**2 / G_SEA
    ship = sea.ship
    kx, ky = k * jnp.cos(sea.heading), k * jnp.sin(sea.heading)
    ux, uy = 0.5 * kx * ship.L, 0.5 * ky * ship.B
    G = jnp.stack([
        box_factors(ux)[0] * box_factors(uy)[0] * second_order_rao(w, ship.T_heave, ship.zeta_heave),
        -1j * ky * box_factors(uy)[1] * second_order_rao(w, ship.T_roll, ship.zeta_roll),  # roll = d eta/dy
        1j * kx * box_factors(ux)[1] * second_order_rao(w, ship.T_pitch, ship.zeta_pitch),  # pitch = -d eta/dx
    ], axis=-1)
    return w, a, eps, G


def elevation(w: jax.Array, a: jax.Array, eps: jax.Array, t: jax.Array) -> jax.Array:
    """eta(t) [m] at the centre of rotation; t any shape -> that shape."""
    return jnp.sum(a * jnp.cos(w * t[..., None] + eps), axis=-1)


def motion(w: jax.Array, a: jax.Array, eps: jax.Array, G: jax.Array, t: jax.Array
           ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(heave, roll, pitch), their first and second time derivatives at time t [s] (scalar).

    Returns three (3,) arrays: q [m, rad, rad], q_dot [m/s, rad/s, rad/s], q_ddot [m/s^2, rad/s^2, ...].
    """
    phase = w * t + eps
    c, s = jnp.cos(phase), jnp.sin(phase)
    Gr, Gi = jnp.real(G), jnp.imag(G)
    # Re(G e^{i phase}) = Gr c - Gi s; d/dt multiplies the complex amplitude by i w
    q = (a * c) @ Gr - (a * s) @ Gi
    qd = -(a * w * s) @ Gr - (a * w * c) @ Gi
    qdd = -((a * w**2 * c) @ Gr - (a * w**2 * s) @ Gi)
    return q, qd, qdd


__all__ = ["G_SEA", "SeaState", "ShipRAO", "box_factors", "components", "elevation", "jonswap", "motion",
           "second_order_rao"]
