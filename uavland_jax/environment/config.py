"""The `[environment]` TOML table, validated into typed models (unknown keys rejected) and built into
an `Environment`.

Layout (every table optional; a missing table is that part switched off)::

    [environment]
    description = "sea state 4, Beaufort 5"
    seed = 0                      # realisation of waves, turbulence and noise

    [environment.deck]            # motion of the arm's base: exactly one of sea / record / sine
    lever = [-40.0, 0.0, 6.0]     # m, pivot from the ship's centre of rotation (x fwd, y port, z up)
    ramp = 5.0                    # s, smooth ramp-in of the motion
    sea = { Hs = 2.5, Tp = 8.8, gamma = 3.3, heading_deg = 150.0, n_waves = 128, band = [0.5, 4.0] }
    # record = "deck_example.csv" # CSV/parquet, relative to this file (columns in deck.py)
    # sine = { amplitude = [0, 0, 0.1, 0, 0, 0], w = 1.0, phase_deg = [0, 0, 0, 0, 0, 0] }

    [environment.deck.ship]       # optional: second-order responses (sea.py defaults: a frigate)
    T_roll = 11.0

    [environment.wind]
    speed = 8.0                   # m/s mean
    direction_deg = 0.0           # towards, from +x counter-clockwise
    turbulence = { W20 = 8.0, height = 10.0 }   # MIL-HDBK-1797 low altitude, or sigma/length
    # turbulence = { sigma = [1.5, 1.5, 0.8], length = [200.0, 100.0, 5.0] }
    gusts = [{ amplitude = [4.0, 0.0, 0.0], length = 40.0, onset = 12.0 }]
    drag = { CdA = [0.04, 0.04, 0.09] }         # rho, CdA, c_lin, r_cp (wind.py defaults)

    [environment.limits]          # a present table fills missing keys with the limits.py defaults
    thrust = [0.0, 9.42]          # N
    torque = [0.25, 0.25, 0.05]   # N m per body axis
    joint_torque = [176, 176, 100, 100, 100, 38, 38]       # N m (MJX level)
    joint_position_deg = [170, 120, 170, 120, 170, 120, 170]  # +- deg (MJX level)

    [environment.sensing]
    latency = 20                  # control ticks
    noise = { position = 0.002, velocity = 0.01, angle_deg = 0.2, rate = 0.01 }  # std per component

A file given to `uavland paper --environment FILE.toml` holds this table; so may sweep and tune
configs.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import AllowInfNan, BaseModel, ConfigDict, Field, Strict, ValidationError, model_validator

from uavland_jax.environment import deck as _deck
from uavland_jax.environment import sea as _sea
from uavland_jax.environment import wind as _wind
from uavland_jax.environment.limits import LWR4_POSITION_MAX_DEG, LWR4_TORQUE_MAX, Limits
from uavland_jax.environment.model import Environment
from uavland_jax.environment.sensing import Sensing
from uavland_jax.tomlfile import read_toml

# Finite, strictly typed numbers (TOML integers are accepted, strings like "1" and nan/inf are not)
Number = Annotated[float, Strict(), AllowInfNan(False)]
NonNeg = Annotated[float, Strict(), AllowInfNan(False), Field(ge=0.0)]
Positive = Annotated[float, Strict(), AllowInfNan(False), Field(gt=0.0)]
Int = Annotated[int, Strict()]
Vec3 = Annotated[list[Number], Field(min_length=3, max_length=3)]
Vec6 = Annotated[list[Number], Field(min_length=6, max_length=6)]
Vec7 = Annotated[list[Number], Field(min_length=7, max_length=7)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ShipConfig(_Model):
    T_heave: Positive = 5.0
    zeta_heave: NonNeg = 0.25
    T_roll: Positive = 11.0
    zeta_roll: NonNeg = 0.07
    T_pitch: Positive = 5.0
    zeta_pitch: NonNeg = 0.25
    L: Positive = 125.0
    B: Positive = 15.0


class SeaConfig(_Model):
    Hs: NonNeg
    Tp: Positive
    gamma: Annotated[float, Strict(), AllowInfNan(False), Field(ge=1.0, le=20.0)] = 3.3
    heading_deg: Number = 180.0
    n_waves: Annotated[int, Strict(), Field(ge=1, le=4096)] = 128
    band: Annotated[list[Positive], Field(min_length=2, max_length=2)] = [0.5, 4.0]

    @model_validator(mode="after")
    def _band(self) -> SeaConfig:
        if not self.band[0] < self.band[1]:
            raise ValueError(f"band: expected [lo, hi] with lo < hi (multiples of the peak frequency), "
                             f"found {self.band}")
        return self


class SineConfig(_Model):
    amplitude: Vec6
    w: Positive
    phase_deg: Vec6 = [0.0] * 6


class DeckConfig(_Model):
    lever: Vec3 = [0.0, 0.0, 0.0]
    ramp: NonNeg = 5.0
    sea: SeaConfig | None = None
    record: str | None = None
    sine: SineConfig | None = None
    ship: ShipConfig = ShipConfig()

    @model_validator(mode="after")
    def _one_kind(self) -> DeckConfig:
        given = [k for k in ("sea", "record", "sine") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"deck: expected exactly one of 'sea', 'record', 'sine', found {given or 'none'}")
        return self


class TurbulenceConfig(_Model):
    sigma: Annotated[list[NonNeg], Field(min_length=3, max_length=3)] | None = None
    length: Annotated[list[Positive], Field(min_length=3, max_length=3)] | None = None
    W20: NonNeg | None = None
    height: Positive | None = None

    @model_validator(mode="after")
    def _one_form(self) -> TurbulenceConfig:
        explicit = self.sigma is not None and self.length is not None
        low = self.W20 is not None and self.height is not None
        mixed = (self.sigma is None) != (self.length is None) or (self.W20 is None) != (self.height is None)
        if explicit == low or mixed:
            raise ValueError("turbulence: expected either sigma and length, or W20 and height (MIL-HDBK-1797 "
                             f"low altitude), found {self.model_dump(exclude_none=True)}")
        return self

    def values(self) -> tuple[np.ndarray, np.ndarray]:
        if self.sigma is not None:
            return np.asarray(self.sigma), np.asarray(self.length)
        return _wind.Wind.low_altitude(self.W20, self.height)


class GustConfig(_Model):
    amplitude: Vec3
    length: Positive
    onset: NonNeg


class DragConfig(_Model):
    rho: Positive = 1.225
    CdA: Annotated[list[NonNeg], Field(min_length=3, max_length=3)] = [0.04, 0.04, 0.09]
    c_lin: Annotated[list[NonNeg], Field(min_length=3, max_length=3)] = [0.0, 0.0, 0.0]
    r_cp: Vec3 = [0.0, 0.0, 0.02]


class WindConfig(_Model):
    speed: NonNeg = 0.0
    direction_deg: Number = 0.0
    turbulence: TurbulenceConfig | None = None
    gusts: list[GustConfig] = []
    drag: DragConfig = DragConfig()


class LimitsConfig(_Model):
    thrust: Annotated[list[NonNeg], Field(min_length=2, max_length=2)] | None = None
    torque: Annotated[list[Positive], Field(min_length=3, max_length=3)] = [0.25, 0.25, 0.05]
    joint_torque: Annotated[list[Positive], Field(min_length=7, max_length=7)] = list(LWR4_TORQUE_MAX)
    joint_position_deg: Annotated[list[Positive], Field(min_length=7, max_length=7)] = list(LWR4_POSITION_MAX_DEG)

    @model_validator(mode="after")
    def _range(self) -> LimitsConfig:
        if self.thrust is not None and not self.thrust[0] < self.thrust[1]:
            raise ValueError(f"thrust: expected [min, max] with min < max [N], found {self.thrust}")
        return self


class NoiseConfig(_Model):
    position: NonNeg = 0.0
    velocity: NonNeg = 0.0
    angle_deg: NonNeg = 0.0
    rate: NonNeg = 0.0


class SensingConfig(_Model):
    latency: Annotated[int, Strict(), Field(ge=0, le=1000)] = 0
    noise: NoiseConfig = NoiseConfig()


class EnvironmentConfig(_Model):
    description: str = ""
    seed: Annotated[int, Strict(), Field(ge=0, le=2**31 - 1)] = 0
    deck: DeckConfig | None = None
    wind: WindConfig | None = None
    limits: LimitsConfig | None = None
    sensing: SensingConfig | None = None

    def build(self, dt: float = 1e-3, base_dir: str | Path = ".", m: float = 0.48, g: float = 9.81) -> Environment:
        """The `Environment` of this table (a recorded deck is read relative to `base_dir`).

        Args:
          dt: control step [s] (a recorded deck is resampled to it).
          m, g: the UAV's mass [kg] and gravity [m/s^2] for the default thrust range (2 m g).
        """
        deck = wind = limits = sensing = None
        ramp = 0.0
        if self.deck is not None:
            d = self.deck
            ramp = d.ramp
            if d.sea is not None:
                deck = _sea.SeaState.create(Hs=d.sea.Hs, Tp=d.sea.Tp, gamma=d.sea.gamma,
                                            heading=math.radians(d.sea.heading_deg), lever=d.lever,
                                            ship=_sea.ShipRAO.frigate(**d.ship.model_dump()), n_waves=d.sea.n_waves,
                                            band=tuple(d.sea.band))
            elif d.sine is not None:
                deck = _deck.DeckSine.create(d.sine.amplitude, d.sine.w, np.radians(d.sine.phase_deg), d.lever)
            else:
                path = Path(d.record)
                path = path if path.is_absolute() else Path(base_dir) / path
                if not path.exists():
                    raise ValueError(f"environment.deck.record: expected an existing file, found {str(path)!r}")
                deck = _deck.load_deck_series(path, dt, d.lever)
        if self.wind is not None:
            w = self.wind
            sigma, length = w.turbulence.values() if w.turbulence is not None else (np.zeros(3), np.ones(3))
            wind = _wind.Wind.create(speed=w.speed, direction=math.radians(w.direction_deg), sigma=sigma,
                                     length=length, gusts=tuple((gu.amplitude, gu.length, gu.onset) for gu in w.gusts),
                                     drag=_wind.Drag.ardrone(**w.drag.model_dump()))
        if self.limits is not None:
            lim = self.limits
            thrust = lim.thrust if lim.thrust is not None else [0.0, 2.0 * m * g]
            pos = np.radians(lim.joint_position_deg)
            limits = Limits.create(thrust_min=thrust[0], thrust_max=thrust[1], torque_max=lim.torque,
                                   joint_torque=lim.joint_torque, joint_lower=-pos, joint_upper=pos)
        if self.sensing is not None:
            s = self.sensing
            sensing = Sensing.create(latency=s.latency, noise_position=s.noise.position,
                                     noise_velocity=s.noise.velocity, noise_angle=math.radians(s.noise.angle_deg),
                                     noise_rate=s.noise.rate)
        import jax.numpy as jnp

        return Environment(deck=deck, wind=wind, limits=limits, sensing=sensing,
                           seed=jnp.asarray(self.seed, jnp.int32), ramp=jnp.asarray(ramp, jnp.float64))


def parse(data: dict[str, Any], source: str = "environment") -> EnvironmentConfig:
    """Validate an `[environment]` table (a dict); raises ValueError naming the key and what was found."""
    try:
        return EnvironmentConfig.model_validate(data)
    except ValidationError as err:
        lines = []
        for e in err.errors():
            loc = ".".join(str(p) for p in e["loc"])
            if e["type"] == "extra_forbidden":
                lines.append(f"{source}.{loc}: unknown key; expected one of {_keys(e['loc'][:-1])}")
            else:
                lines.append(f"{source}.{loc}: {e['msg']} (found {e.get('input')!r})")
        raise ValueError("invalid [environment] table:\n  " + "\n  ".join(lines)) from None


def _keys(loc: tuple[Any, ...]) -> list[str]:
    """The keys the table at `loc` of an `[environment]` table accepts (for the unknown-key message)."""
    model: Any = EnvironmentConfig
    for p in loc:
        field = getattr(model, "model_fields", {}).get(p)
        if field is None:
            continue  # a list index (gusts[i]) keeps the model of its entries
        args = [field.annotation, *getattr(field.annotation, "__args__", ())]
        for a in args:
            a = getattr(a, "__args__", (a,))[0] if getattr(a, "__origin__", None) is list else a
            if isinstance(a, type) and issubclass(a, BaseModel):
                model = a
                break
    return sorted(getattr(model, "model_fields", {}))


def read_table(path: str | Path, where: str | None = None) -> dict[str, Any]:
    """The raw `[environment]` table of a TOML file holding only that table (not validated);
    ValueError naming `where` (default: the path) otherwise, ConfigError if it cannot be read."""
    path = Path(path)
    data = read_toml(path, "environment file")
    if set(data) != {"environment"}:
        raise ValueError(f"{path if where is None else where}: expected one top-level table [environment], "
                         f"found {sorted(data)}")
    return data["environment"]


def load_config(path: str | Path) -> EnvironmentConfig:
    """Read a TOML file holding an `[environment]` table and validate it."""
    path = Path(path)
    return parse(read_table(path), source=f"{path.name}: environment")


def load_environment(path: str | Path, dt: float = 1e-3, m: float = 0.48, g: float = 9.81) -> Environment:
    """The `Environment` of a TOML file (`load_config(path).build(dt, path's folder, m, g)`)."""
    path = Path(path)
    return load_config(path).build(dt=dt, base_dir=path.parent, m=m, g=g)


__all__ = ["EnvironmentConfig", "load_config", "load_environment", "parse", "read_table"]
