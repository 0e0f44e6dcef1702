"""Physical parameters of the hinged, attitude-controlled UAV (Table I and Section IV of the paper)."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

# Physical ranges checked at the boundary (`Plant.validate`). Open lower bounds are strict.
# name: (low, high, low_inclusive); grouped by kind of quantity
_MASS_LIKE = (0.0, 1e3, False)  # kg, kg m^2: positive
_GAIN = (0.0, 1e4, True)  # attitude stiffness and damping: non-negative
_RANGES: dict[str, tuple[float, float, bool]] = {
    **dict.fromkeys(("m", "J_xx", "J_yy", "J_zz"), _MASS_LIKE),
    "l": (0.0, 10.0, True),
    "g": (0.0, 100.0, False),
    **dict.fromkeys(("k_phi", "k_theta", "k_psi", "k_wx", "k_wy", "k_wz"), _GAIN),
}


def with_overrides(name: str, defaults: dict[str, Any], overrides: dict[str, Any]) -> dict[str, jax.Array]:
    """`defaults` with `overrides` applied, every value a float64 array: the keyword constructors'
    common step (`Plant.ardrone`, `ShipRAO.frigate`, `Drag.ardrone`, `ArmGains.paper`).

    Raises:
      ValueError: an override names no field of `name`.
    """
    unknown = set(overrides) - set(defaults)
    if unknown:
        raise ValueError(f"{name} has no field(s) {sorted(unknown)}; fields are {sorted(defaults)}")
    return {k: jnp.asarray(v, jnp.float64) for k, v in {**defaults, **overrides}.items()}


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Plant:
    """The UAV on the hinge and its PD attitude controller (7).

    Every field is an array leaf: a scalar for one plant, or an array with leading batch
    dimensions (all fields broadcast against each other) for a batch of plants. `jax.vmap`
    over a `Plant` maps over those leading dimensions.

    Attributes:
      | field   | shape | unit       | meaning                                             |
      | ------- | ----- | ---------- | --------------------------------------------------- |
      | m       | (...) | kg         | UAV mass                                            |
      | J_xx    | (...) | kg m^2     | inertia about the CM, body x                        |
      | J_yy    | (...) | kg m^2     | inertia about the CM, body y                        |
      | J_zz    | (...) | kg m^2     | inertia about the CM, body z                        |
      | l       | (...) | m          | hinge length, pivot (EE) to CM along body z         |
      | g       | (...) | m/s^2      | gravitational acceleration                          |
      | k_phi   | (...) | N m/rad    | attitude P gain about x, eq. (7)                    |
      | k_theta | (...) | N m/rad    | attitude P gain about y                             |
      | k_psi   | (...) | N m/rad    | attitude P gain about z                             |
      | k_wx    | (...) | N m s/rad  | attitude D gain about x                             |
      | k_wy    | (...) | N m s/rad  | attitude D gain about y                             |
      | k_wz    | (...) | N m s/rad  | attitude D gain about z                             |
    """

    m: jax.Array
    J_xx: jax.Array
    J_yy: jax.Array
    J_zz: jax.Array
    l: jax.Array
    g: jax.Array
    k_phi: jax.Array
    k_theta: jax.Array
    k_psi: jax.Array
    k_wx: jax.Array
    k_wy: jax.Array
    k_wz: jax.Array

    @classmethod
    def ardrone(cls, **overrides: Any) -> Plant:
        """AR.Drone 2.0: Table I and the identified attitude gains of Section IV.

        Keyword arguments override single fields, e.g. `Plant.ardrone(l=0.1)`.
        """
        values = dict(
            m=0.480, J_xx=0.006, J_yy=0.007, J_zz=0.012, l=0.06, g=9.81,
            k_phi=0.59, k_theta=0.66, k_psi=0.03, k_wx=0.04, k_wy=0.05, k_wz=0.03,
        )
        return cls.from_dict(with_overrides("Plant", values, overrides))

    @classmethod
    def from_dict(cls, values: dict[str, Any], validate: bool = True) -> Plant:
        """Build a plant from a mapping of field name to scalar or array (float64).

        `validate=False` skips the boundary check (`validate`); designs still flag an invalid plant
        (`valid`, INVALID_PLANT)."""
        missing = [f for f in field_names() if f not in values]
        unknown = [k for k in values if k not in field_names()]
        if missing or unknown:
            raise ValueError(f"Plant fields: missing {missing}, unknown {unknown}; expected {field_names()}")
        plant = cls(**{f: jnp.asarray(values[f], dtype=jnp.float64) for f in field_names()})
        if validate:
            plant.validate()
        return plant

    def replace(self, **changes: Any) -> Plant:
        """A copy with some fields replaced (no validation, so it works on traced values: call
        `validate` at the boundary; designs check `valid` themselves)."""
        return dataclasses.replace(self, **{k: jnp.asarray(v, dtype=jnp.float64) for k, v in changes.items()})

    def validate(self) -> Plant:
        """Check every field's physical range on concrete values; raise ValueError otherwise.

        Must be called outside traced code (it reads values). Returns `self` for chaining.
        """
        for name in field_names():
            value = np.asarray(getattr(self, name), dtype=np.float64)
            if not np.all(np.isfinite(value)):
                raise ValueError(f"Plant.{name}: expected finite values, found {_show(value[~np.isfinite(value)])}")
            low, high, inclusive = _RANGES[name]
            bad = (value < low) if inclusive else (value <= low)
            bad = bad | (value > high)
            if np.any(bad):
                bracket = "[" if inclusive else "("
                raise ValueError(
                    f"Plant.{name}: expected a value in {bracket}{low}, {high}], found {_show(value[bad])}"
                )
        J = [np.asarray(getattr(self, f), dtype=np.float64) for f in ("J_xx", "J_yy", "J_zz")]
        for k, name in enumerate(("J_xx", "J_yy", "J_zz")):
            others = [J[i] for i in range(3) if i != k]
            bad = J[k] > others[0] + others[1]
            if np.any(bad):
                rest = [n for n in ("J_xx", "J_yy", "J_zz") if n != name]
                found = _show(np.broadcast_to(J[k], bad.shape)[bad])
                bound = _show(np.broadcast_to(others[0] + others[1], bad.shape)[bad])
                raise ValueError(
                    f"Plant.{name}: expected principal inertias satisfying the triangle inequality "
                    f"{name} <= {rest[0]} + {rest[1]} (as MuJoCo requires of a rigid body), found {name} = "
                    f"{found} > {rest[0]} + {rest[1]} = {bound}"
                )
        try:
            np.broadcast_shapes(*(np.shape(getattr(self, f)) for f in field_names()))
        except ValueError as err:
            shapes = {f: np.shape(getattr(self, f)) for f in field_names()}
            raise ValueError(f"Plant fields must broadcast to one batch shape, found shapes {shapes}") from err
        return self

    def valid(self) -> jax.Array:
        """(batch_shape) bool: every field finite and in its range (as `validate`), and the inertias
        satisfying the triangle inequality. Traceable: the check the designs apply to plants made
        by any constructor (`replace`, `from_dict(validate=False)`, a sweep), so that no design is
        ok for a physically invalid plant (`controllers.design` reports INVALID_PLANT)."""
        ok = jnp.ones(self.batch_shape, dtype=bool)
        for name in field_names():
            value = getattr(self, name)
            low, high, inclusive = _RANGES[name]
            ok = ok & jnp.isfinite(value) & ((value >= low) if inclusive else (value > low)) & (value <= high)
        return ok & triangle_ok(self.J_xx, self.J_yy, self.J_zz)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        """The broadcast shape of all fields (() for a single plant)."""
        return tuple(jnp.broadcast_shapes(*(jnp.shape(getattr(self, f)) for f in field_names())))

    @property
    def mgl(self) -> jax.Array:
        """m g l [N m/rad]: the destabilising gravity torque per radian of the hinged UAV, eq. (10)."""
        return self.m * self.g * self.l

    def broadcast(self) -> Plant:
        """All fields broadcast to `batch_shape` (needed before `jax.vmap` over mixed shapes)."""
        shape = self.batch_shape
        return Plant(**{f: jnp.broadcast_to(getattr(self, f), shape) for f in field_names()})


def triangle_ok(J_xx, J_yy, J_zz) -> jax.Array:
    """Whether principal inertias can belong to a rigid body: each at most the sum of the other two
    (equality is a flat body), the test MuJoCo's compiler applies ("inertia must satisfy A + B >= C")."""
    return (J_zz <= J_xx + J_yy) & (J_xx <= J_yy + J_zz) & (J_yy <= J_xx + J_zz)


def field_names() -> tuple[str, ...]:
    """Plant field names in declaration order (also the parquet column names)."""
    return tuple(f.name for f in dataclasses.fields(Plant))


def _show(values: np.ndarray) -> str:
    flat = values.ravel()
    head = ", ".join(f"{v:g}" for v in flat[:3])
    return head + (f", ... ({flat.size} values)" if flat.size > 3 else "")


__all__ = ["Plant", "field_names", "triangle_ok"]
