"""The envelope config: a TOML file validated into typed models (unknown keys rejected) before any run.

    name = "envelope_sea"
    description = "sea-state envelope of the three controllers"
    controllers = ["model_free", "coupled", "decoupling"]
    models = { coupled = "exact" }       # design model per controller (default "paper")
    variants = ["as printed", "base+observer"]   # `hinge_level.Augment` names
    level = "hinge"                      # the rollout level: "hinge" or "mjx" (`envelope.levels.ADAPTERS`)
    seeds = 32                           # Monte Carlo repetitions per cell (common random numbers)
    seed = 0                             # realisations seed, seed + 1, ..., the same in every cell and case
    t_max = 20.0                         # s, simulated horizon (default: the scenario's)
    dtype = "float64"                    # or "float32"

    [environment]                        # the base environment (docs/environment.md), every key allowed
    ...

    [axes]                               # grid axes over the environment; a cell per combination
    Hs = { linspace = [0.5, 3.5, 7] }    # values / linspace / logspace as in sweep configs
    Tp = { values = [6.0, 8.0, 10.0] }

    [criterion]                          # limits of a successful landing; a missing key is not checked
    max_tilt_deg = 10.0
    max_path_dev = 0.10
    max_torque_frac = 1.0
    max_sat_time = 0.2
    max_rel_speed = 0.5

    [output]
    rows = false                         # true: also a row per rollout (small runs)
    quantiles = [0.05, 0.5, 0.95]
    level = 0.95                         # confidence of the intervals
    chunk = 4096                         # rollouts per device call (whole cells: all seeds of a cell)

    [compare]
    reference = "decoupling/as printed"  # each case against it (default: the first case)

    [report]
    success_level = 0.9                  # the boundary drawn on the maps
    worst = ["decoupling/as printed"]    # cases whose worst seed (in their worst cell) is re-flown
                                         # for its time series (default: every case)

Axes (`AXES`): `Hs` [m], `Tp` [s], `gamma`, `heading_deg` [deg] of `environment.deck.sea`;
`wind_speed` [m/s], `wind_direction_deg` [deg, towards], `turbulence_intensity` (sigma =
TI x U x the base table's sigma / sigma_u, or (1, 1, 1) without base turbulence), `gust_amplitude`
[m/s] (the first gust's magnitude, horizontal along the cell's mean wind direction),
`gust_length` [m], `gust_onset` [s] of `environment.wind`. A case is "controller/variant".
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import pydantic
from pydantic import AllowInfNan, BaseModel, ConfigDict, Field, Strict

from uavland_jax.controllers import CONTROLLERS
from uavland_jax.envelope.criterion import LIMIT_FIELDS, Criterion
from uavland_jax.errors import ConfigError
from uavland_jax.models import MODELS
from uavland_jax.sweep.config import Linspace, Logspace, ParamSpec, Values, format_errors
from uavland_jax.tomlfile import read_toml

Positive = Annotated[float, Strict(), AllowInfNan(False), Field(gt=0.0)]
SEA_AXES = ("Hs", "Tp", "gamma", "heading_deg")
WIND_AXES = ("wind_speed", "wind_direction_deg", "turbulence_intensity", "gust_amplitude", "gust_length",
             "gust_onset")
AXES = SEA_AXES + WIND_AXES
AXIS_UNITS = {"Hs": "m", "Tp": "s", "gamma": "-", "heading_deg": "deg", "wind_speed": "m/s",
              "wind_direction_deg": "deg", "turbulence_intensity": "-", "gust_amplitude": "m/s", "gust_length": "m",
              "gust_onset": "s"}
VARIANTS = ("as printed", "base", "observer", "base+observer")
MAX_CELLS = 1 << 20


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class CriterionConfig(_Model):
    max_tilt_deg: Positive | None = None
    max_path_dev: Positive | None = None
    max_torque_frac: Positive | None = None
    max_sat_time: Positive | None = None
    max_rel_speed: Positive | None = None

    def build(self) -> Criterion:
        return Criterion.create(**{k: getattr(self, k) for k in LIMIT_FIELDS if getattr(self, k) is not None})


class OutputConfig(_Model):
    rows: Annotated[bool, Strict()] = False
    quantiles: list[Annotated[float, Strict(), Field(ge=0.0, le=1.0)]] = Field(default=[0.05, 0.5, 0.95],
                                                                                 max_length=16)
    level: Annotated[float, Strict(), Field(gt=0.0, lt=1.0)] = 0.95
    chunk: Annotated[int, Strict(), Field(ge=1, le=1 << 24)] = 4096


class CompareConfig(_Model):
    reference: str | None = None


class ReportConfig(_Model):
    success_level: Annotated[float, Strict(), Field(gt=0.0, lt=1.0)] = 0.9
    worst: list[str] | None = None


class EnvelopeConfig(_Model):
    """A validated envelope study (module docstring)."""

    name: str = Field(min_length=1)
    description: str = ""
    controllers: list[Literal[CONTROLLERS]] = Field(default_factory=lambda: list(CONTROLLERS), min_length=1)
    models: dict[Literal[CONTROLLERS], Literal[MODELS]] = Field(default_factory=dict)
    variants: list[Literal[VARIANTS]] = Field(default_factory=lambda: ["as printed"], min_length=1)
    level: Literal["hinge", "mjx"] = "hinge"
    seeds: Annotated[int, Strict(), Field(ge=1, le=1 << 24)] = 16
    seed: Annotated[int, Strict(), Field(ge=0, le=2**31 - 1)] = 0
    t_max: Positive | None = None
    dtype: Literal["float64", "float32"] = "float64"
    environment: dict[str, Any] = Field(default_factory=dict)
    axes: dict[str, ParamSpec] = Field(default_factory=dict)
    criterion: CriterionConfig = CriterionConfig()
    output: OutputConfig = OutputConfig()
    compare: CompareConfig = CompareConfig()
    report: ReportConfig = ReportConfig()

    def cases(self) -> list[str]:
        """"controller/variant" for every controller and variant, in config order."""
        return [f"{c}/{v}" for c in self.controllers for v in self.variants]

    def model_for(self, controller: str) -> str:
        return self.models.get(controller, "paper")

    def points(self) -> dict[str, list[float]]:
        """Axis name -> its grid values, in config order."""
        return {k: [float(v) for v in spec.points()] for k, spec in self.axes.items()}

    def cells(self) -> list[dict[str, float]]:
        """Every combination of the axes' values (the first axis varies slowest); [{}] without axes."""
        pts = self.points()
        return [dict(zip(pts, combo, strict=True)) for combo in itertools.product(*pts.values())]

    def reference(self) -> str:
        return self.compare.reference or self.cases()[0]


def _problems(cfg: EnvelopeConfig) -> list[str]:
    out = []
    for name, spec in cfg.axes.items():
        if name not in AXES:
            out.append(f"axes.{name}: expected one of {list(AXES)}, found {name!r}")
        if not isinstance(spec, Values | Linspace | Logspace):
            out.append(f"axes.{name}: expected a grid (values, linspace or logspace), found {spec.kind}")
        elif spec.zip is not None:
            out.append(f"axes.{name}.zip: expected no zip groups (an envelope is a full grid), found {spec.zip!r}")
    if out:
        return out
    env = cfg.environment
    deck = env.get("deck") or {}
    if any(a in cfg.axes for a in SEA_AXES) and "sea" not in deck:
        out.append(f"axes: {[a for a in cfg.axes if a in SEA_AXES]} need a generated sea, "
                   f"expected [environment.deck] with sea = {{...}}, found {sorted(deck) or 'no deck'}")
    if any(a in cfg.axes for a in WIND_AXES) and "wind" not in env:
        out.append(f"axes: {[a for a in cfg.axes if a in WIND_AXES]} need [environment.wind], found none")
    pts = cfg.points()
    for name in ("Hs", "wind_speed", "turbulence_intensity", "gust_onset"):
        if name in pts and min(pts[name]) < 0:
            out.append(f"axes.{name}: expected values >= 0, found {min(pts[name])}")
    for name in ("Tp", "gust_length"):
        if name in pts and min(pts[name]) <= 0:
            out.append(f"axes.{name}: expected values > 0, found {min(pts[name])}")
    if "gamma" in pts and min(pts["gamma"]) < 1:
        out.append(f"axes.gamma: expected values >= 1, found {min(pts['gamma'])}")
    n_cells = math.prod(len(v) for v in pts.values())
    if n_cells > MAX_CELLS:
        out.append(f"axes: expected at most {MAX_CELLS} cells, found {n_cells}")
    cases = cfg.cases()
    if cfg.compare.reference is not None and cfg.compare.reference not in cases:
        out.append(f"compare.reference: expected one of {cases}, found {cfg.compare.reference!r}")
    for w in cfg.report.worst or []:
        if w not in cases:
            out.append(f"report.worst: expected cases among {cases}, found {w!r}")
    for key in ("controllers", "variants"):
        values = getattr(cfg, key)
        if len(set(values)) != len(values):
            out.append(f"{key}: expected distinct entries, found {values}")
    for c in cfg.models:
        if c not in cfg.controllers:
            out.append(f"models.{c}: expected a controller of this study {cfg.controllers}, found {c!r}")
    return out


def parse(data: dict[str, Any], source: str = "envelope config") -> EnvelopeConfig:
    """Validate an envelope config (a dict); ConfigError naming every problem (`key: expected, found`)."""
    from uavland_jax.environment.config import parse as parse_env

    try:
        cfg = EnvelopeConfig.model_validate(data)
    except pydantic.ValidationError as err:
        raise ConfigError(format_errors(err, source).replace("invalid sweep config", "invalid envelope config")) \
            from None
    problems = _problems(cfg)
    try:
        parse_env(cfg.environment, source="environment")
    except ValueError as err:
        problems.append(str(err))
    if problems:
        raise ConfigError(f"invalid envelope config {source}:\n  " + "\n  ".join(problems))
    return cfg


def load_config(path: str | Path) -> EnvelopeConfig:
    """Read and validate an envelope config file (TOML)."""
    return parse(read_toml(path, "envelope config"), str(path))


def cell_environments(cfg: EnvelopeConfig, base_dir: str | Path = ".", dt: float = 1e-3, m: float = 0.48,
                      g: float = 9.81):
    """(environments stacked over cells (leading axis C), cell axis values (C, n_axes) float64).

    The base `[environment]` is built once; each cell replaces the swept leaves (module docstring).
    """
    import dataclasses

    import jax
    import jax.numpy as jnp

    from uavland_jax.environment.config import parse as parse_env

    base = parse_env(cfg.environment).build(dt=dt, base_dir=base_dir, m=m, g=g)
    envs = []
    for cell in cfg.cells():
        env = base
        if any(a in cell for a in SEA_AXES):
            sea = env.deck
            changes = {k: jnp.asarray(cell[k], jnp.float64) for k in ("Hs", "Tp", "gamma") if k in cell}
            if "heading_deg" in cell:
                changes["heading"] = jnp.asarray(math.radians(cell["heading_deg"]), jnp.float64)
            env = env.replace(deck=dataclasses.replace(sea, **changes))
        if any(a in cell for a in WIND_AXES):
            env = env.replace(wind=_wind_cell(env.wind, cell))
        envs.append(env)
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *envs)
    names = list(cfg.axes)
    values = np.asarray([[c[k] for k in names] for c in cfg.cells()], np.float64).reshape(len(envs), len(names))
    return stacked, values


def _wind_cell(wind, cell: dict[str, float]):
    import dataclasses

    import jax.numpy as jnp

    w = {}
    speed = cell.get("wind_speed", float(wind.speed))
    if "wind_speed" in cell:
        w["speed"] = jnp.asarray(speed, jnp.float64)
    direction = math.radians(cell["wind_direction_deg"]) if "wind_direction_deg" in cell else float(wind.direction)
    if "wind_direction_deg" in cell:
        w["direction"] = jnp.asarray(direction, jnp.float64)
    if "turbulence_intensity" in cell:
        sigma = np.array(wind.sigma, np.float64)
        ratio = sigma / sigma[0] if sigma[0] > 0 else np.ones(3)
        w["sigma"] = jnp.asarray(cell["turbulence_intensity"] * speed * ratio)
    if any(k in cell for k in ("gust_amplitude", "gust_length", "gust_onset")):
        amp = np.array(wind.gust_amplitude, np.float64).reshape(-1, 3)  # copies: jax arrays are read-only
        glen = np.array(wind.gust_length, np.float64).reshape(-1)
        gon = np.array(wind.gust_onset, np.float64).reshape(-1)
        if len(glen) == 0:  # no gust in the base table: one along the mean wind
            amp, glen, gon = np.zeros((1, 3)), np.array([40.0]), np.array([10.0])
        unit = np.array([math.cos(direction), math.sin(direction), 0.0])  # along the cell's mean wind
        if "gust_amplitude" in cell:
            amp[0] = cell["gust_amplitude"] * unit
        if "gust_length" in cell:
            glen[0] = cell["gust_length"]
        if "gust_onset" in cell:
            gon[0] = cell["gust_onset"]
        w.update(gust_amplitude=jnp.asarray(amp), gust_length=jnp.asarray(glen), gust_onset=jnp.asarray(gon))
    return dataclasses.replace(wind, **w)


__all__ = ["AXES", "AXIS_UNITS", "SEA_AXES", "VARIANTS", "WIND_AXES", "EnvelopeConfig", "cell_environments",
           "load_config", "parse"]
