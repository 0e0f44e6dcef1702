"""Sweep configuration: a TOML file validated into typed, frozen models before any computation.

A config names what is fixed and what is swept; nothing in it is executed. Expressions
(`k_theta = "2 * m * g * l"`) are parsed into a small arithmetic grammar (numbers, parameter
names, + - * / **, and the functions in `FUNCTIONS`), never evaluated by Python.

Layout of a config (every table and key is optional except `name`)::

    name = "stability-region"
    seed = 0
    controllers = ["model_free", "coupled", "decoupling"]   # one row per design and controller
    models = ["paper"]                                       # model each design is made on
    levels = ["linear"]                                      # evaluation levels
    eval_model = "exact"          # optional: evaluate the fixed gains on this model too

    [sampling]                    # how the random parameters fill their box
    n = 4096                      # random samples (needed when a parameter is random)
    method = "sobol"              # "uniform" (iid), "sobol" or "lhs"

    [run]
    chunk_size = 65536            # designs per jit call (last chunk padded)
    backend = "xla"               # gain design: "xla" or "pallas" (fused kernel, for the GPU)
    store_constants = true        # false: parameters fixed over the sweep go to the manifest once
    float32 = ["w0_*", "zeta_*"]  # stored float64 columns written as float32 (default: none)
    rows = true                   # false: no row per design, only the [summary] (needs one)
    writers = 4                   # writer threads (default: half the cores, 1 to 4); not hashed
    host_copy = "auto"            # "columns", "packed" or "pinned" (auto: by backend); not hashed

    [plant]                       # Plant fields of the design plant (default Plant.ardrone())
    l = { linspace = [0.0, 0.2, 21] }
    k_theta = "factor * m * g * l"

    [params]                      # free parameters, usable in expressions and poles
    factor = { values = [0.5, 1.0, 2.0] }

    [eval_plant]                  # optional: plant the fixed gains are evaluated on (robustness)
    m = "m * (1 + dm)"

    [poles.decoupling]            # per controller and axis: numbers, expressions, pairs
    x = [{ w0 = "w", zeta = 0.36 }, -3, -4, -5, -5]

    [environment]                 # optional: the rollout levels fly in this environment
    file = "../environments/moderate.toml"   # an environment file, relative to this config
    seeds = 8                     # Monte Carlo repetitions per design: environment seed + [0, seeds)
    augment = "as printed"        # controller additions (`hinge_level.Augment` name)
    wind = { speed = { linspace = [0.0, 10.0, 3] } }   # inline keys merged over the file's;
                                  # a batchable number may be a grid or random spec (`ENV_AXES`)

    [[summary.maps]]              # optional: binned maps reduced on the device (sweep.summary)
    name = "region"
    axes = ["l", "factor"]        # 0-3 swept parameters or result columns; "status" by code
    bins = 40                     # or { l = 40, factor = 20 }; grid axes: a cell per value
    log = { l = false }           # default: true for log_uniform and logspace parameters
    # range = { alpha = [0, 5] }  # [lo, hi] of an axis: needed for derived parameters and
                                  # result columns (then `alpha` must be one of the axes)
    values = ["alpha", "w0_y"]    # count, sum, min, max per cell, besides ok
    where = "all"                 # or "ok"

    [summary.best]                # optional: the k best designs per case, as rows
    by = "alpha"
    k = 100
    order = "max"

A parameter value is a number (fixed), a string (an expression), or a table with exactly one of
`values` (grid), `linspace = [a, b, n]`, `logspace = [a, b, n]` (grid, geometric), `uniform = [lo,
hi]`, `log_uniform = [lo, hi]` (random) or `expr`. Grid kinds take an optional `zip = "group"`:
parameters of one zip group advance together (equal lengths) instead of forming a product.
"""

from __future__ import annotations

import hashlib
import json
import math
from typing import Annotated, Any, Literal

import pydantic
from pydantic import AllowInfNan, BaseModel, ConfigDict, Field, Strict, model_validator

from uavland_jax.controllers import CONTROLLERS
from uavland_jax.controllers import PAPER_POLES as _PAPER_POLES
from uavland_jax.environment import config as env_config
from uavland_jax.environment.hinge_level import AUGMENTS, Augment
from uavland_jax.errors import ConfigError
from uavland_jax.expressions import FUNCTIONS, expr_names, parse_expr
from uavland_jax.limits import check_axis_points
from uavland_jax.models import MODELS
from uavland_jax.plant import _RANGES, field_names

# Finite, strictly typed scalars: TOML's `nan`/`inf` and strings like "1" are rejected.
Number = Annotated[float, Strict(), AllowInfNan(False)]
Int = Annotated[int, Strict()]

LEVELS = ("linear", "hinge", "mjx")  # evaluation levels (their code: `uavland_jax.sweep.levels`)
METHODS = ("uniform", "sobol", "lhs")


def _entries(poles: tuple[complex, ...]) -> list[Any]:
    """One axis's poles as config entries: a number per real pole, {re, im} per conjugate pair."""
    return [{"re": p.real, "im": p.imag} if p.imag > 0 else p.real
            for p in map(complex, poles) if p.imag >= 0]


# The paper's poles (`controllers.PAPER_POLES`) as config entries, and the pole slots per
# controller and axis in the order of `controllers.design`.
PAPER_POLES: dict[str, dict[str, list[Any]]] = {
    c: {axis: _entries(p) for axis, p in axes.items()} for c, axes in _PAPER_POLES.items()
}
POLE_COUNTS: dict[str, dict[str, int]] = {c: {axis: len(p) for axis, p in axes.items()}
                                          for c, axes in _PAPER_POLES.items()}
# Scenario parameters of the rollout levels: per-segment timeout [s], switching radius [m], a
# factor on the default set-point moves, and the initial UAV attitude [deg] (`Scenario.euler0`)
# (uavland_jax.scenario).
ATTITUDE_PARAMS = ("phi0_deg", "theta0_deg", "psi0_deg")
SCENARIO_PARAMS = ("timeout", "tol", "scale", *ATTITUDE_PARAMS)
SPEC_KINDS = ("values", "linspace", "logspace", "uniform", "log_uniform", "expr")
GRID_KINDS = ("values", "linspace", "logspace")
RANDOM_KINDS = ("uniform", "log_uniform")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# --- parameter specs ------------------------------------------------------------------------

class Fixed(_Model):
    """A fixed value."""

    kind: Literal["fixed"] = "fixed"
    value: Number


class Values(_Model):
    """A grid axis through the listed values (or a zip group member)."""

    kind: Literal["values"] = "values"
    values: list[Number] = Field(min_length=1)
    zip: str | None = None

    def points(self) -> list[float]:
        return list(self.values)


class _Spaced(_Model):
    """A grid axis of n values from a to b inclusive, given as [a, b, n] under the key that names
    its kind (or a zip group member)."""

    zip: str | None = None

    @model_validator(mode="after")
    def _check(self) -> _Spaced:
        a, b, n = getattr(self, self.kind)
        problem = f"expected [a, b, n] with n >= 1, found n = {n}" if n < 1 else self.problem(a, b)
        if problem:
            raise ValueError(problem)
        check_axis_points(n, f"{self.kind} n")  # before points() builds the list
        return self

    def points(self) -> list[float]:
        a, b, n = getattr(self, self.kind)
        return [a] if n == 1 else [self.point(a, b, i, n) for i in range(n)]


class Linspace(_Spaced):
    """A grid axis of n evenly spaced values from a to b inclusive."""

    kind: Literal["linspace"] = "linspace"
    linspace: tuple[Number, Number, Int]

    @staticmethod
    def problem(a: float, b: float) -> str:
        return ""

    @staticmethod
    def point(a: float, b: float, i: int, n: int) -> float:
        return a + (b - a) * i / (n - 1)


class Logspace(_Spaced):
    """A grid axis of n geometrically spaced values from a to b inclusive (a, b > 0)."""

    kind: Literal["logspace"] = "logspace"
    logspace: tuple[Number, Number, Int]

    @staticmethod
    def problem(a: float, b: float) -> str:
        return "" if a > 0 and b > 0 else f"expected a > 0 and b > 0 for a geometric grid, found [{a}, {b}]"

    @staticmethod
    def point(a: float, b: float, i: int, n: int) -> float:
        return a * (b / a) ** (i / (n - 1))


class _Random(_Model):
    """A random parameter on [lo, hi], given under the key that names its kind."""

    @property
    def bounds(self) -> tuple[float, float]:
        return getattr(self, self.kind)

    @model_validator(mode="after")
    def _check(self) -> _Random:
        problem = self.problem(*self.bounds)
        if problem:
            raise ValueError(problem)
        return self


class Uniform(_Random):
    """A random parameter, uniform on [lo, hi]."""

    kind: Literal["uniform"] = "uniform"
    uniform: tuple[Number, Number]

    @staticmethod
    def problem(lo: float, hi: float) -> str:
        return "" if lo < hi else f"expected [lo, hi] with lo < hi, found [{lo}, {hi}] (an empty range)"


class LogUniform(_Random):
    """A random parameter whose logarithm is uniform: lo * (hi / lo)^u, 0 < lo < hi."""

    kind: Literal["log_uniform"] = "log_uniform"
    log_uniform: tuple[Number, Number]

    @staticmethod
    def problem(lo: float, hi: float) -> str:
        return "" if 0 < lo < hi else f"expected [lo, hi] with 0 < lo < hi, found [{lo}, {hi}]"


class Expr(_Model):
    """A derived parameter: an arithmetic expression of other parameters."""

    kind: Literal["expr"] = "expr"
    expr: str

    @model_validator(mode="after")
    def _check(self) -> Expr:
        parse_expr(self.expr)
        return self

    def names(self) -> set[str]:
        return expr_names(self.expr)


def _tag_spec(raw: Any) -> Any:
    """Turn the TOML shorthand (number, string, one-key table) into a tagged spec."""
    if isinstance(raw, bool):
        raise ValueError(f"expected a number, an expression string or a table, found the boolean {raw}")
    if isinstance(raw, int | float):
        if isinstance(raw, int) and abs(raw) > 2**1023:  # float() would raise OverflowError
            raise ValueError(f"expected a finite float64 number, found an integer of {len(str(abs(raw)))} digits")
        return {"kind": "fixed", "value": float(raw) if isinstance(raw, int) else raw}
    if isinstance(raw, str):
        return {"kind": "expr", "expr": raw}
    if isinstance(raw, dict):
        if "kind" in raw:
            raise ValueError(f"unknown key 'kind'; expected exactly one of {list(SPEC_KINDS)}")
        kinds = [k for k in raw if k in SPEC_KINDS]
        if len(kinds) != 1:
            raise ValueError(
                f"expected a table with exactly one of {list(SPEC_KINDS)}, found keys {sorted(raw)}"
            )
        return {"kind": kinds[0], **raw}
    raise ValueError(
        f"expected a number, an expression string or a table, found {type(raw).__name__} {raw!r}"
    )


ParamSpec = Annotated[
    Annotated[
        Fixed | Values | Linspace | Logspace | Uniform | LogUniform | Expr, Field(discriminator="kind")
    ],
    pydantic.BeforeValidator(_tag_spec),
]


# --- expressions: the whitelisted grammar lives in uavland_jax.expressions ---------------------


# --- poles ----------------------------------------------------------------------------------

PoleValue = Annotated[Number | str, pydantic.Field(union_mode="left_to_right")]


class PairReIm(_Model):
    """A conjugate pair re +- i im (im > 0) filling two slots."""

    re: PoleValue
    im: PoleValue


class PairW0Zeta(_Model):
    """A conjugate pair of frequency w0 [rad/s] and damping zeta: -zeta w0 +- i w0 sqrt(1 - zeta^2).

    zeta >= 1 gives two real poles -w0 (zeta -+ sqrt(zeta^2 - 1)).
    """

    w0: PoleValue
    zeta: PoleValue


def _pole_tag(raw: Any) -> str | None:
    if isinstance(raw, PairReIm | PairW0Zeta):
        return type(raw).__name__
    if isinstance(raw, dict):
        return {frozenset(("re", "im")): "PairReIm", frozenset(("w0", "zeta")): "PairW0Zeta"}.get(
            frozenset(raw)
        )
    if isinstance(raw, str):
        return "expr"
    if isinstance(raw, int | float) and not isinstance(raw, bool):
        return "number"
    return None


def _check_pole_value(raw: Any) -> Any:
    if _pole_tag(raw) is None:
        found = f"a table with keys {sorted(raw)}" if isinstance(raw, dict) else repr(raw)
        raise ValueError(
            f"expected a pole: a number, an expression, or a pair table {{re, im}} or {{w0, zeta}}, "
            f"found {found}"
        )
    if isinstance(raw, str):
        parse_expr(raw)
    return raw


PoleEntry = Annotated[
    Annotated[
        Annotated[Number, pydantic.Tag("number")]
        | Annotated[str, pydantic.Tag("expr")]
        | Annotated[PairReIm, pydantic.Tag("PairReIm")]
        | Annotated[PairW0Zeta, pydantic.Tag("PairW0Zeta")],
        pydantic.Discriminator(_pole_tag),
    ],
    pydantic.BeforeValidator(_check_pole_value),
]


def pole_slots(entries: list[Any]) -> int:
    """Number of poles a list of entries fills (a pair fills two)."""
    return sum(2 if isinstance(e, PairReIm | PairW0Zeta) else 1 for e in entries)


class Sampling(_Model):
    """How random parameters are drawn: n points of the unit cube, mapped to each range."""

    n: Int = Field(default=0, ge=0)
    method: Literal[METHODS] = "uniform"


class Run(_Model):
    """Execution settings (do not change the results, except `compression` the file size)."""

    chunk_size: Int = Field(default=65536, ge=1, le=1 << 26)
    compression: Literal["none", "snappy", "zstd", "lz4"] = "snappy"
    # How the gains are designed (`controllers.design`'s backend): "xla", or "pallas" for the fused
    # placement kernel on a GPU (same results to rounding; on a CPU Pallas' interpreter runs it).
    backend: Literal["xla", "pallas"] = "xla"
    # Result columns to store (fnmatch patterns, e.g. ["ok", "status", "alpha*"]); None stores all.
    # The design index, the case columns, ok, status and the parameters are always stored. Large
    # sweeps are limited by parquet writing, not by evaluation (benchmarks/bench_sweep.py).
    columns: list[Annotated[str, Field(min_length=1)]] | None = Field(default=None, min_length=1)
    # False: parameters that take one value over the whole sweep (not swept, not derived) are not
    # written into every chunk file but once into the manifest's plan ("constants"); `load` puts
    # them back as columns, so its DataFrame is the same. Chunk files read by other tools then lack
    # them. Saves copying and writing ~8 of the ~36 columns of `million.toml`.
    store_constants: Annotated[bool, Strict()] = True
    # Stored float64 columns to write as float32 (fnmatch patterns, e.g. ["w0_*", "zeta_*"]); None:
    # none. The cast is made on the device, after evaluation in float64 and before the copy to the
    # host, so those columns cost half the copy and the bytes (7 significant digits: fine for
    # maps, not for gains that are to be reused).
    float32: list[Annotated[str, Field(min_length=1)]] | None = Field(default=None, min_length=1)
    # False: no row files; the sweep keeps only its `[summary]` (maps and best designs, reduced on
    # the device), so nothing per design leaves the device and writing cannot fall behind.
    rows: Annotated[bool, Strict()] = True
    # Threads that build and write the chunk files; None: half the host's cores, 1 to 4
    # (`runner.writer_count`). $UAVLAND_SWEEP_WRITERS overrides it.
    writers: Annotated[int, Strict(), Field(ge=1, le=256)] | None = None
    # How a chunk is copied to the host (`runner.to_host`): "auto" ("pinned" on a GPU, "columns"
    # elsewhere), "columns", "packed" or "pinned". $UAVLAND_SWEEP_COPY overrides it.
    host_copy: Literal["auto", "columns", "packed", "pinned"] = "auto"


# `[run]` keys that change how a sweep runs on this host, never its results, with their defaults:
# left out of the config hash, so a sweep may resume with other values.
HOST_SETTINGS = {"writers": None, "host_copy": "auto"}

Range = tuple[Number, Number]
Bins = Annotated[int, Strict(), Field(ge=1, le=65536)]
MAX_BINS = 1 << 22  # cells of one map (all cases together stay small next to a chunk)


class MapSpec(_Model):
    """A binned map of a sweep, reduced on the device chunk by chunk (`uavland_jax.sweep.summary`).

    Each cell counts its designs and, for `ok` and every name in `values`, the count, sum, min and
    max of the finite values of the designs there (`where = "ok"`: of the ok designs only).
    """

    name: str = Field(min_length=1)
    axes: list[Annotated[str, Field(min_length=1)]] = Field(default_factory=list, max_length=3)
    bins: Bins | dict[str, Bins] = 32
    range: dict[str, Range] = Field(default_factory=dict)
    log: dict[str, Annotated[bool, Strict()]] = Field(default_factory=dict)
    values: list[Annotated[str, Field(min_length=1)]] = Field(default_factory=list)
    where: Literal["all", "ok"] = "all"


class BestSpec(_Model):
    """The k best designs of each case by one column (rows with every stored column)."""

    by: str = Field(min_length=1)
    k: Int = Field(default=100, ge=1, le=100000)
    order: Literal["max", "min"] = "max"


class Summary(_Model):
    """`[summary]`: on-device reductions written beside (or, with `run.rows = false`, instead
    of) the rows: `[[summary.maps]]` and `[summary.best]`."""

    maps: list[MapSpec] = Field(default_factory=list)
    best: BestSpec | None = None

    def empty(self) -> bool:
        return not self.maps and self.best is None


# --- the environment ------------------------------------------------------------------------

# Fields of `[environment]` (dotted paths, docs/environment.md) that may be sweep axes: each is an
# array leaf of `Environment` (`uavland_jax.sweep.levels.environment` maps it there), so designs
# with different values share one program. Everything else (the kind of deck, `n_waves`, `band`,
# the number of gusts, lists such as `lever` or `gusts`) sets the program's structure and is fixed.
SHIP_FIELDS = ("T_heave", "zeta_heave", "T_roll", "zeta_roll", "T_pitch", "zeta_pitch", "L", "B")
ENV_AXES = (
    "deck.ramp", "deck.sea.Hs", "deck.sea.Tp", "deck.sea.gamma", "deck.sea.heading_deg",
    *(f"deck.ship.{f}" for f in SHIP_FIELDS), "deck.sine.w",
    "wind.speed", "wind.direction_deg", "wind.turbulence.W20", "wind.turbulence.height", "wind.drag.rho",
    "sensing.latency", "sensing.noise.position", "sensing.noise.velocity", "sensing.noise.angle_deg",
    "sensing.noise.rate",
)
ENV_PREFIX = "env_"  # column of an environment axis: env_ + its path with "_" for "." (env_wind_speed)
AUGMENT_NAMES = tuple(a.name for a in (*AUGMENTS, Augment(observer=True)))
_ENV_HEAD = ("file", "base_dir", "seeds", "augment")


def env_column(path: str) -> str:
    """The parameter column of an environment axis: `wind.speed` -> `env_wind_speed`."""
    return ENV_PREFIX + path.replace(".", "_")


def is_spec(raw: Any, kinds: tuple[str, ...] = SPEC_KINDS) -> bool:
    """Whether a config value is a sweep spec: a table holding one of `kinds`."""
    return isinstance(raw, dict) and any(kind in raw for kind in kinds)


def split_specs(table: dict[str, Any], kinds: tuple[str, ...] = SPEC_KINDS,
                prefix: str = "") -> tuple[dict[str, Any], dict[str, Any]]:
    """The nested table with every spec of `kinds` (`is_spec`) taken out, and those specs by dotted
    path. Lists are not entered (their entries are not axes). The one splitter of an
    [environment] table, for the sweep's axes and tuning's."""
    fixed, axes = {}, {}
    for k, v in table.items():
        path = f"{prefix}{k}"
        if is_spec(v, kinds):
            axes[path] = v
        elif isinstance(v, dict):
            fixed[k], sub = split_specs(v, kinds, f"{path}.")
            axes.update(sub)
        else:
            fixed[k] = v
    return fixed, axes


def set_path(table: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """A copy of the nested table with `path` (dotted) set to value."""
    head, _, rest = path.partition(".")
    out = dict(table)
    out[head] = set_path(dict(out.get(head) or {}), rest, value) if rest else value
    return out


def merge_tables(base: dict[str, Any], over: dict[str, Any], kinds: tuple[str, ...] = SPEC_KINDS) -> dict[str, Any]:
    """`over` merged into the nested `base` table by table (a spec of `kinds`, like any value that
    is not a table, replaces what it overrides). The one merge of an [environment] file with its
    inline keys, for the sweep and tuning."""
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict) and not is_spec(v, kinds):
            out[k] = merge_tables(out[k], v, kinds)
        else:
            out[k] = v
    return out


class EnvironmentTable(_Model):
    """`[environment]` of a sweep: the environment the rollout levels fly in, its Monte Carlo seeds
    and the controller additions (docs/sweeps.md, section "[environment]").

    Read from `file` (relative to `base_dir`, the config's folder) merged with the inline keys into
    `table`, the environment table of docs/environment.md; swept fields (`ENV_AXES`) are taken out
    of it into `axes` (path -> spec), the rest is validated by `environment.config.parse`.
    """

    seeds: Annotated[int, Strict(), Field(ge=1, le=1 << 16)] = 1
    augment: Literal[AUGMENT_NAMES] = "as printed"
    base_dir: str = "."
    table: dict[str, Any] = Field(default_factory=dict)
    axes: dict[str, ParamSpec] = Field(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _split(cls, raw: Any) -> Any:
        if not isinstance(raw, dict) or "table" in raw:
            return raw
        head = {k: raw[k] for k in _ENV_HEAD if k in raw}
        inline = {k: v for k, v in raw.items() if k not in _ENV_HEAD}
        base_dir = head.pop("base_dir", ".")
        if not isinstance(base_dir, str):
            raise ValueError(f"base_dir: expected a folder name, found {base_dir!r}")
        table: dict[str, Any] = {}
        file = head.pop("file", None)
        if file is not None:
            from pathlib import Path

            if not isinstance(file, str):
                raise ValueError(f"file: expected the name of an environment TOML file, found {file!r}")
            path = Path(file) if Path(file).is_absolute() else Path(base_dir) / file
            if not path.exists():
                raise ValueError(f"file: expected an existing environment file, found {str(path)!r}")
            table = env_config.read_table(path, f"file {str(path)!r}")
            base_dir = str(path.parent)  # a recorded deck is read relative to the environment file
        fixed, axes = split_specs(merge_tables(table, inline))
        return {**head, "base_dir": base_dir, "table": fixed, "axes": axes}

    @model_validator(mode="after")
    def _check(self) -> EnvironmentTable:
        problems = []
        for path, spec in self.axes.items():
            key = f"environment.{path}"
            if path not in ENV_AXES:
                problems.append(f"{key}: expected a fixed value here; the fields that can be swept are "
                                f"{list(ENV_AXES)}, found a {spec.kind} spec")
            elif isinstance(spec, Expr):
                problems.append(f"{key}: expected a grid (values, linspace, logspace) or a random range "
                                f"(uniform, log_uniform), found an expression")
            elif path == "sensing.latency" and not (isinstance(spec, Values | Linspace | Logspace)
                                                     and all(float(v).is_integer() for v in spec.points())):
                problems.append(f"{key}: expected a grid of whole control ticks, found {_spec_text(spec)}")
        if problems:
            raise ValueError("\n".join(problems))
        # the table at each end of each axis (the other axes at their first values) must be valid
        for path, spec in self.axes.items():
            for value in spec_extremes(spec):
                try:
                    self.config({path: value})
                except ValueError as err:
                    detail = str(err).split("\n", 1)[-1].strip()
                    problems.append(f"environment.{path} = {value:g} (an end of its axis): {detail}")
                    break
        if not problems:
            try:
                self.config()
            except ValueError as err:
                problems.append(str(err).split("\n", 1)[-1].strip())
        if self.axes.keys() & {f"deck.ship.{f}" for f in SHIP_FIELDS} and "sea" not in (self.table.get("deck") or {}):
            problems.append("environment.deck.ship: swept ship responses need a generated sea, expected "
                            "[environment.deck] with sea = {...}")
        if problems:
            raise ValueError("\n".join(problems))
        return self

    def first(self) -> dict[str, float]:
        """Every axis at its first value (grids) or its lower bound (random ranges)."""
        return {p: float(s.points()[0] if hasattr(s, "points") else s.bounds[0]) for p, s in self.axes.items()}

    def config(self, point: dict[str, float] | None = None) -> env_config.EnvironmentConfig:
        """The environment config with the axes at `point` (path -> value; missing: `first()`)."""
        values = {**self.first(), **(point or {})}
        table = self.table
        for path, v in values.items():
            table = set_path(table, path, int(round(v)) if path == "sensing.latency" else float(v))
        return env_config.parse(table, source="environment")

    def columns(self) -> dict[str, str]:
        """Parameter column -> axis path."""
        return {env_column(p): p for p in self.axes}

    def raw(self) -> dict[str, Any]:
        """The TOML form of this table (what `parse` reads back): seeds, augment, base_dir and the
        environment table with the axes' specs in place (the file's content, not its name)."""
        table = self.table
        for path, spec in self.axes.items():
            table = set_path(table, path, _spec_data(spec.model_dump(mode="json")))
        return {"seeds": self.seeds, "augment": self.augment, "base_dir": self.base_dir, **table}


def _spec_text(spec: Any) -> str:
    data = _spec_data(spec.model_dump(mode="json"))
    return json.dumps(data) if isinstance(data, dict) else repr(data)


class SweepConfig(_Model):
    """A validated sweep (see the module docstring for the TOML layout)."""

    name: str = Field(min_length=1)
    description: str = ""
    seed: Annotated[int, Strict(), Field(ge=-(1 << 63), lt=1 << 63)] = 0
    controllers: list[Literal[CONTROLLERS]] = Field(
        default_factory=lambda: list(CONTROLLERS), min_length=1
    )
    models: list[Literal[MODELS]] = Field(default_factory=lambda: ["paper"], min_length=1)
    levels: list[Literal[LEVELS]] = Field(default_factory=lambda: ["linear"], min_length=1)
    eval_model: Literal[MODELS] | None = None
    sampling: Sampling = Sampling()
    run: Run = Run()
    plant: dict[str, ParamSpec] = Field(default_factory=dict)
    params: dict[str, ParamSpec] = Field(default_factory=dict)
    eval_plant: dict[str, ParamSpec] = Field(default_factory=dict)
    scenario: dict[str, ParamSpec] = Field(default_factory=dict)
    poles: dict[Literal[CONTROLLERS], dict[str, list[PoleEntry]]] = Field(
        default_factory=dict
    )
    summary: Summary = Summary()
    environment: EnvironmentTable | None = None

    @model_validator(mode="after")
    def _semantics(self) -> SweepConfig:
        problems: list[str] = []
        for key in ("controllers", "models", "levels"):
            values = getattr(self, key)
            if len(set(values)) != len(values):
                problems.append(f"{key}: expected distinct entries, found {values}")
        fields = set(field_names())
        for table in ("plant", "eval_plant"):
            for name in getattr(self, table):
                if name not in fields:
                    problems.append(
                        f"{table}.{name}: expected a Plant field {sorted(fields)}, found {name!r}"
                    )
        for name in self.params:
            if not name.isidentifier() or name in FUNCTIONS:
                problems.append(f"params.{name}: expected an identifier that is not a function name")
            if name in fields or name.endswith("_eval"):
                problems.append(
                    f"params.{name}: a Plant field name belongs in [plant] (or [eval_plant]), "
                    f"found it in [params]"
                )
        for name, spec in self.scenario.items():
            if name not in SCENARIO_PARAMS:
                problems.append(f"scenario.{name}: expected one of {list(SCENARIO_PARAMS)}, found {name!r}")
                continue
            if name in self.params:
                problems.append(f"scenario.{name}: name already used by [params]")
            if name == "timeout" and isinstance(spec, Expr):
                problems.append(
                    "scenario.timeout: expected a number, grid or random range (it sets the static "
                    "simulated time), found an expression"
                )
            if name in ATTITUDE_PARAMS:
                if name == "theta0_deg" and any(abs(v) >= 90 for v in spec_extremes(spec)):
                    problems.append(f"scenario.theta0_deg: expected |values| < 90 (ZYX gimbal lock), "
                                    f"found {spec_extremes(spec)}")
            elif any(v <= 0 for v in spec_extremes(spec)):
                problems.append(f"scenario.{name}: expected values > 0, found {spec_extremes(spec)}")
        problems += self._check_environment()
        problems += self._check_sampling()
        problems += self._check_ranges()
        problems += self._check_poles()
        problems += self._check_names()
        problems += self._check_summary()
        if problems:
            raise ValueError("\n".join(problems))
        return self

    def _check_environment(self) -> list[str]:
        e = self.environment
        if e is None:
            return []
        out = []
        if not {"hinge", "mjx"} & set(self.levels):
            out.append(f"environment: used by the rollout levels, expected levels with 'hinge' or 'mjx', found "
                       f"{self.levels}")
        tilted = [k for k, v in self.scenario.items()  # an expression may tilt it
                  if k in ATTITUDE_PARAMS and (not spec_extremes(v) or any(spec_extremes(v)))]
        if "mjx" in self.levels and tilted:
            # `environment.mjx_level` starts the UAV upright on the deck (its initial state is the home posture)
            out.append(f"environment: the mjx level flies an environment from the upright start, expected no "
                       f"initial attitude in [scenario] (or 0), found {tilted}; fly it at the hinge level "
                       f"(levels without 'mjx')")
        taken = set(self.params) | set(self.scenario) | set(field_names())
        for column, path in e.columns().items():
            if column in taken:
                out.append(f"environment.{path}: its column {column!r} is already a parameter name")
        return out

    def _check_sampling(self) -> list[str]:
        out = []
        specs = self.tables()
        random = [k for k, v in specs.items() if isinstance(v, Uniform | LogUniform)]
        if random and self.sampling.n < 1:
            out.append(f"sampling.n: expected n >= 1 random samples for {random}, found {self.sampling.n}")
        if not random and self.sampling.n > 0:
            out.append(
                f"sampling.n: expected 0 when no parameter is random (uniform/log_uniform), "
                f"found {self.sampling.n}"
            )
        groups: dict[str, dict[str, int]] = {}
        for name, spec in specs.items():
            if isinstance(spec, Values | Linspace | Logspace) and spec.zip is not None:
                groups.setdefault(spec.zip, {})[name] = grid_len(spec)
        for group, sizes in groups.items():
            if len(set(sizes.values())) > 1:
                out.append(f"zip group {group!r}: expected lists of equal length, found {sizes}")
        if self.scenario and not {"hinge", "mjx"} & set(self.levels):
            out.append(f"scenario: used only by the levels hinge and mjx, found levels {self.levels}")
        return out

    def _check_ranges(self) -> list[str]:
        """Fixed values and sampler bounds of Plant fields inside the physical ranges."""
        out = []
        for table in ("plant", "eval_plant"):
            for name, spec in getattr(self, table).items():
                if name not in _RANGES:
                    continue
                low, high, inclusive = _RANGES[name]
                for value in spec_extremes(spec):
                    below = value < low if inclusive else value <= low
                    if below or value > high:
                        bracket = "[" if inclusive else "("
                        out.append(
                            f"{table}.{name}: expected values in {bracket}{low:g}, {high:g}], found {value:g}"
                        )
                        break
        return out

    def _check_poles(self) -> list[str]:
        out = []
        for controller, axes in self.poles.items():
            counts = POLE_COUNTS[controller]
            for axis, entries in axes.items():
                key = f"poles.{controller}.{axis}"
                if axis not in counts:
                    out.append(f"{key}: expected an axis of {list(counts)}, found {axis!r}")
                    continue
                if pole_slots(entries) != counts[axis]:
                    out.append(
                        f"{key}: expected {counts[axis]} poles (a pair counts two), "
                        f"found {pole_slots(entries)}"
                    )
                for i, e in enumerate(entries):
                    bad = _bad_fixed_pole(e)
                    if bad:
                        out.append(f"{key}[{i}]: {bad}")
        return out

    def _check_summary(self) -> list[str]:
        """`[summary]` names, tables and ranges; the axes themselves are resolved against the
        parameters by `axes.check` and their columns when the sweep is traced."""
        out = []
        if not self.run.rows and self.summary.empty():
            out.append("run.rows: expected true when the config has no [summary] (false would store "
                       "nothing), found false")
        names = [m.name for m in self.summary.maps]
        for i, m in enumerate(self.summary.maps):
            key = f"summary.maps[{i}]"
            if not m.name.isidentifier():
                out.append(f"{key}.name: expected an identifier, found {m.name!r}")
            if names.count(m.name) > 1:
                out.append(f"{key}.name: expected distinct map names, found {m.name!r} twice")
            if len(set(m.axes)) != len(m.axes):
                out.append(f"{key}.axes: expected distinct names, found {m.axes}")
            if len(set(m.values)) != len(m.values):
                out.append(f"{key}.values: expected distinct names, found {m.values}")
            for table in ("range", "log") + (("bins",) if isinstance(m.bins, dict) else ()):
                for name in sorted(set(getattr(m, table)) - set(m.axes)):
                    out.append(f"{key}.{table}.{name}: expected one of the axes {m.axes}, found {name!r}")
            for name, (lo, hi) in m.range.items():
                if not lo < hi:
                    out.append(f"{key}.range.{name}: expected lo < hi, found [{lo:g}, {hi:g}]")
        return out

    def _check_names(self) -> list[str]:
        """Every name an expression uses is defined, and definitions are not circular."""
        out = []
        known = self.names()
        for key, text in self.expressions():
            for name in sorted(expr_names(text) - known):
                out.append(f"{key} = {text!r}: unknown name {name!r}; expected one of {sorted(known)}")
        if not out:
            try:
                self.order()
            except ValueError as err:
                out.append(str(err))
        return out

    # --- views used by sampling and evaluation ---------------------------------------------

    def tables(self) -> dict[str, ParamSpec]:
        """Every parameter by its column name: plant fields, params, `<field>_eval`, scenario."""
        specs: dict[str, Any] = {}
        specs.update(self.params)
        specs.update(self.scenario)
        specs.update(self.plant)
        specs.update({f"{k}_eval": v for k, v in self.eval_plant.items()})
        if self.environment is not None:
            specs.update({env_column(p): v for p, v in self.environment.axes.items()})
        return specs

    def names(self) -> set[str]:
        """Names an expression may use: all Plant fields (defaults included) and declared params."""
        return set(field_names()) | set(self.tables())

    def expressions(self) -> list[tuple[str, str]]:
        """(config key, expression text) of every derived parameter and every pole expression."""
        out = []
        for table in ("plant", "params", "eval_plant", "scenario"):
            for name, spec in getattr(self, table).items():
                if isinstance(spec, Expr):
                    out.append((f"{table}.{name}", spec.expr))
        for controller, axes in self.poles.items():
            for axis, entries in axes.items():
                for i, e in enumerate(entries):
                    for part in _pole_parts(e):
                        if isinstance(part, str):
                            out.append((f"poles.{controller}.{axis}[{i}]", part))
        return out

    def order(self) -> list[str]:
        """Derived parameters in an order where each comes after the names it uses."""
        return derived_order(self.tables())

    def canonical(self) -> dict[str, Any]:
        """The config as TOML-shaped JSON data, every default filled in (what the hash covers).

        `parse(config.canonical())` gives the same config back.
        """
        data = self.model_dump(mode="json")
        for table in ("plant", "params", "eval_plant", "scenario"):
            data[table] = {k: _spec_data(v) for k, v in data[table].items()}
        # a config without an environment hashes as before `[environment]` existed
        if self.environment is None:
            del data["environment"]
        else:
            data["environment"] = self.environment.raw()
        # a config without a summary hashes as before `[summary]` and `run.rows` existed
        if self.summary.empty():
            del data["summary"]
        if self.run.rows:
            del data["run"]["rows"]
        for key, default in HOST_SETTINGS.items():  # as before these keys existed, where unset
            if data["run"][key] == default:
                del data["run"][key]
        return data

    def hash(self) -> str:
        """sha256 of the canonical config; a resumed sweep must have the same hash.

        `run` is included (`chunk_size` fixes which designs each chunk file holds), except the
        host settings (`HOST_SETTINGS`: writer threads, host copy), which change no result. An
        environment is hashed by its content (a file's table, not its name or folder).
        """
        data = self.canonical()
        if "environment" in data:
            data["environment"].pop("base_dir")
        for key in HOST_SETTINGS:
            data["run"].pop(key, None)
        text = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    def poles_for(self, controller: str) -> dict[str, list[Any]]:
        """The pole entries of one controller: the paper's, overridden per axis by the config."""
        out = {
            axis: [PairReIm(**e) if isinstance(e, dict) else e for e in entries]
            for axis, entries in PAPER_POLES[controller].items()
        }
        for axis, entries in self.poles.get(controller, {}).items():
            out[axis] = list(entries)
        return out


def _spec_data(spec: dict[str, Any]) -> Any:
    """A dumped spec back in the TOML shorthand (number, string or one-key table)."""
    kind = spec.pop("kind")
    if kind == "fixed":
        return spec["value"]
    if kind == "expr":
        return spec["expr"]
    if spec.get("zip", "") is None:
        del spec["zip"]
    return spec


def derived_order(specs: dict[str, Any]) -> list[str]:
    """Names of the `Expr` specs, each after the names it uses; ValueError on a cycle."""
    deps = {k: v.names() & set(specs) for k, v in specs.items() if isinstance(v, Expr)}
    done: list[str] = []
    visiting: list[str] = []

    def visit(name: str) -> None:
        if name in done or name not in deps:
            return
        if name in visiting:
            cycle = " -> ".join(visiting[visiting.index(name):] + [name])
            raise ValueError(f"derived parameters: expected no circular definitions, found {cycle}")
        visiting.append(name)
        for dep in sorted(deps[name]):
            visit(dep)
        visiting.pop()
        done.append(name)

    for name in deps:
        visit(name)
    return done


def _pole_parts(entry: Any) -> list[Any]:
    if isinstance(entry, PairReIm):
        return [entry.re, entry.im]
    if isinstance(entry, PairW0Zeta):
        return [entry.w0, entry.zeta]
    return [entry]


def _bad_fixed_pole(entry: Any) -> str:
    """A message if a fixed pole asks for something impossible or unstable, else ''."""
    if isinstance(entry, float | int) and entry >= 0:
        return f"expected a stable pole (real part < 0), found {entry:g}"
    if isinstance(entry, PairReIm):
        if isinstance(entry.re, float | int) and entry.re >= 0:
            return f"expected re < 0 for a stable pair, found re = {entry.re:g}"
        if isinstance(entry.im, float | int) and entry.im <= 0:
            return f"expected im > 0 (the pair is re +- i im), found im = {entry.im:g}"
    if isinstance(entry, PairW0Zeta):
        if isinstance(entry.w0, float | int) and entry.w0 <= 0:
            return f"expected w0 > 0, found w0 = {entry.w0:g}"
        if isinstance(entry.zeta, float | int) and entry.zeta <= 0:
            return f"expected zeta > 0 for a stable pair, found zeta = {entry.zeta:g}"
    return ""


def grid_len(spec: Values | Linspace | Logspace) -> int:
    """Points of a grid spec, without building them."""
    if isinstance(spec, Linspace | Logspace):
        return (spec.linspace if isinstance(spec, Linspace) else spec.logspace)[2]
    return len(spec.values)


def spec_extremes(spec: Any) -> list[float]:
    """The values a non-derived spec can take at its ends (for range checks); [] for expressions."""
    if isinstance(spec, Fixed):
        return [spec.value]
    if isinstance(spec, Linspace | Logspace):  # the ends, without building the grid
        a, b, n = spec.linspace if isinstance(spec, Linspace) else spec.logspace
        return [a] if n == 1 else [min(a, b), max(a, b)]
    if isinstance(spec, Values):
        pts = spec.points()
        return [min(pts), max(pts)]
    if isinstance(spec, Uniform | LogUniform):
        return list(spec.bounds)
    return []


# --- loading ---------------------------------------------------------------------------------

def format_errors(err: pydantic.ValidationError, source: str) -> str:
    """One line per problem: `key: expected ..., found ...`."""
    lines = []
    errors = _one_union_branch(err.errors())
    for e in errors:
        # the discriminated union repeats the tag in the location: plant.m.uniform.uniform.1
        loc: list[str] = []
        for p in map(str, e["loc"]):
            if p in ("number", "expr", "PairReIm", "PairW0Zeta") and len(loc) > 1 and loc[-2] == "poles":
                continue
            if not loc or loc[-1] != p:
                loc.append(p)
        if "fixed" in loc:  # plant.m.fixed.value -> plant.m
            loc = loc[: loc.index("fixed")]
        key = ".".join(loc)
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = f"unknown key; expected one of {_allowed_keys(e['loc'][:-1])}"
        elif e["type"] == "literal_error":
            msg = f"expected {e['ctx']['expected']}"
        elif e["type"] not in ("value_error", "assertion_error"):
            msg = f"expected: {msg.removeprefix('Input should be ')}"
        if e["type"] == "missing":
            msg += ", found nothing"
        elif e["type"] != "value_error":
            msg += f", found {e['input']!r}"
        for line in msg.split("\n"):  # a line naming its own key (a nested table's check) as it is
            lines.append(f"{key}: {line}" if key and not line.startswith(f"{key}.") else line)
    return f"invalid sweep config {source}:\n  " + "\n  ".join(lines)


def _one_union_branch(errors: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Errors of a plain union (`bins`: a number or a table) reported for the branch of the
    input's type only, without pydantic's branch tags in the location."""
    def is_tag(p: Any) -> bool:
        return isinstance(p, str) and ("[" in p or p.startswith("constrained-"))

    def prefix(e: dict[str, Any]) -> tuple:
        loc = e["loc"]
        i = next((j for j, p in enumerate(loc) if is_tag(p)), len(loc))
        return tuple(loc[:i])

    def wrong_type(e: dict[str, Any]) -> bool:  # the input is not of this branch's type at all
        return is_tag(e["loc"][-1]) and e["type"].endswith(("_type", "_parsing"))

    tagged = [e for e in errors if any(map(is_tag, e["loc"]))]
    out = [e for e in errors if not any(map(is_tag, e["loc"]))]
    for p in dict.fromkeys(map(prefix, tagged)):
        group = [e for e in tagged if prefix(e) == p]
        keep = [e for e in group if not wrong_type(e)] or group[:1]
        out += [{**e, "loc": tuple(x for x in e["loc"] if not is_tag(x))} for e in keep]
    return out


def _allowed_keys(loc: tuple[Any, ...]) -> list[str]:
    """Keys the table at `loc` accepts, for the unknown-key message."""
    specs = (Values, Linspace, Logspace, Uniform, LogUniform, Expr)
    kinds = {c.model_fields["kind"].default: c for c in specs}
    model: Any = SweepConfig
    for p in loc:
        if model is SweepConfig and p in ("sampling", "run", "summary"):
            model = {"sampling": Sampling, "run": Run, "summary": Summary}[p]
        elif model is Summary and p in ("maps", "best"):
            model = {"maps": MapSpec, "best": BestSpec}[p]
        elif p in kinds:
            model = kinds[p]
        elif p in ("PairReIm", "PairW0Zeta"):
            model = {"PairReIm": PairReIm, "PairW0Zeta": PairW0Zeta}[p]
    return sorted(k for k in model.model_fields if k != "kind")


def total_grid(config: SweepConfig) -> int:
    """Product of the grid axis sizes (zip groups count once)."""
    sizes: dict[str, int] = {}
    n = 1
    for spec in config.tables().values():
        if isinstance(spec, Values | Linspace | Logspace):
            if spec.zip is None:
                n *= grid_len(spec)
            else:
                sizes[spec.zip] = grid_len(spec)
    return n * math.prod(sizes.values())


__all__ = [
    "CONTROLLERS",
    "ConfigError",
    "Expr",
    "Fixed",
    "LEVELS",
    "LogUniform",
    "Linspace",
    "Logspace",
    "METHODS",
    "MODELS",
    "PAPER_POLES",
    "POLE_COUNTS",
    "PairReIm",
    "PairW0Zeta",
    "SweepConfig",
    "Uniform",
    "Values",
]
