"""The landing experiment of Section IV as data: start point, set-points, switching rule, timeout.

The paper sends four position set-points one after another, each "as soon as the previous waypoint
is reached within 1 cm accuracy", with no interpolation between them; the model-free controller
commands the end-effector, the coupled and decoupling controllers the UAV's CM. The paper does not
list the set-points. The default sequence here (`Scenario.default`) has one move per axis and one
diagonal move back, sizes like those of Figs. 8-10 (a few tens of cm):

| segment | from (CM) [m]      | to (CM) [m]        | move                          |
| ------- | ------------------ | ------------------ | ----------------------------- |
| 1       | (0.60, 0.00, 0.50) | (1.00, 0.00, 0.50) | +0.40 m in x                  |
| 2       | (1.00, 0.00, 0.50) | (1.00, 0.40, 0.50) | +0.40 m in y                  |
| 3       | (1.00, 0.40, 0.50) | (1.00, 0.40, 0.80) | +0.30 m in z                  |
| 4       | (1.00, 0.40, 0.80) | (0.60, 0.00, 0.50) | back to the start, diagonal   |

For the model-free controller the commanded end-effector set-points are the CM set-points minus the
hover offset (0, 0, l), so that all three controllers fly the same CM path when the UAV is upright.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

DEFAULT_R0 = (0.60, 0.00, 0.50)
DEFAULT_SETPOINTS = (
    (1.00, 0.00, 0.50),
    (1.00, 0.40, 0.50),
    (1.00, 0.40, 0.80),
    (0.60, 0.00, 0.50),
)
DEFAULT_TIMEOUT = 15.0  # s per segment; the paper's segments take ~4-5 s (19 s / 4)
DEFAULT_TOL = 0.01  # m, Section IV's 1 cm switching rule


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Scenario:
    """One run of the Section IV experiment; batch with leading dims on every field.

    Attributes:
      | field     | shape     | unit | meaning                                                  |
      | --------- | --------- | ---- | -------------------------------------------------------- |
      | r0        | (..., 3)  | m    | initial CM position (UAV upright, at rest)               |
      | setpoints | (..., S, 3)| m   | CM set-points, sent one after the other                  |
      | timeout   | (...)     | s    | time allowed per segment before the run is a timeout     |
      | tol       | (...)     | m    | switching radius around the active set-point (1 cm)      |
      | euler0    | (..., 3)  | rad  | initial UAV attitude (phi, theta, psi), ZYX; default 0   |

    `euler0` is an initial attitude disturbance (the UAV at rest, CM at r0, tilted/turned by
    euler0). The paper's runs start upright (zero); a nonzero value excites the rotational modes,
    which the paper's move sequence alone does not excite at the hinge level for the decoupling
    design (it holds the angles at zero there, to rounding, so its rotational poles, psi's among
    them, have no effect on any metric without it). At the MJX level the ball joint starts turned
    so that the UAV has this world attitude, the arm in its home posture.
    """

    r0: jax.Array
    setpoints: jax.Array
    timeout: jax.Array
    tol: jax.Array
    euler0: jax.Array

    @classmethod
    def default(cls, **overrides: Any) -> Scenario:
        """The default four-set-point sequence of the module table; keywords override fields."""
        values = dict(r0=DEFAULT_R0, setpoints=DEFAULT_SETPOINTS, timeout=DEFAULT_TIMEOUT, tol=DEFAULT_TOL,
                      euler0=(0.0, 0.0, 0.0))
        unknown = set(overrides) - set(values)
        if unknown:
            raise ValueError(f"Scenario has no field(s) {sorted(unknown)}; fields are {sorted(values)}")
        values.update(overrides)
        return cls.create(**values)

    @classmethod
    def create(cls, r0: Any, setpoints: Any, timeout: Any = DEFAULT_TIMEOUT,
               tol: Any = DEFAULT_TOL, euler0: Any = (0.0, 0.0, 0.0)) -> Scenario:
        """Build and validate a scenario (float64); raises ValueError on bad shapes or values."""
        r0_, sp_ = np.asarray(r0, np.float64), np.asarray(setpoints, np.float64)
        timeout_, tol_ = np.asarray(timeout, np.float64), np.asarray(tol, np.float64)
        eu_ = np.asarray(euler0, np.float64)
        if r0_.shape[-1:] != (3,):
            raise ValueError(f"Scenario.r0: expected shape (..., 3), found {r0_.shape}")
        if eu_.shape[-1:] != (3,):
            raise ValueError(f"Scenario.euler0: expected shape (..., 3) (phi, theta, psi) [rad], found {eu_.shape}")
        if sp_.ndim < 2 or sp_.shape[-1] != 3 or sp_.shape[-2] < 1:
            raise ValueError(f"Scenario.setpoints: expected shape (..., S, 3) with S >= 1, found {sp_.shape}")
        for name, v in (("r0", r0_), ("setpoints", sp_), ("timeout", timeout_), ("tol", tol_), ("euler0", eu_)):
            if not np.all(np.isfinite(v)):
                raise ValueError(f"Scenario.{name}: expected finite values, found {v[~np.isfinite(v)][:3]}")
        if np.any(np.abs(eu_[..., 1]) >= np.pi / 2):
            raise ValueError(f"Scenario.euler0: expected |theta| < pi/2 (ZYX gimbal lock), found {eu_[..., 1]}")
        if np.any(timeout_ <= 0) or np.any(tol_ <= 0):
            raise ValueError(f"Scenario: timeout and tol must be > 0, found timeout={timeout_}, tol={tol_}")
        return cls(r0=jnp.asarray(r0_), setpoints=jnp.asarray(sp_), timeout=jnp.asarray(timeout_),
                   tol=jnp.asarray(tol_), euler0=jnp.asarray(eu_))

    @property
    def n_setpoints(self) -> int:
        """S, the number of set-points (static)."""
        return int(self.setpoints.shape[-2])

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """Broadcast leading shape of the fields (() for one scenario)."""
        return tuple(np.broadcast_shapes(self.r0.shape[:-1], self.setpoints.shape[:-2],
                                         np.shape(self.timeout), np.shape(self.tol), self.euler0.shape[:-1]))

    def horizon(self) -> float:
        """S * max(timeout) [s]: a simulated time long enough that every run ends (concrete values)."""
        return float(self.n_setpoints * np.max(np.asarray(self.timeout)))


__all__ = ["DEFAULT_R0", "DEFAULT_SETPOINTS", "DEFAULT_TIMEOUT", "DEFAULT_TOL", "Scenario"]
