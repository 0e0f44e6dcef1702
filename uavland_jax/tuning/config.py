"""Tuning config: a TOML file validated into typed, frozen pydantic models (unknown keys rejected).

Layout (every table is optional; `name` and `controller` are required)::

    name = "tune-decoupling"
    controller = "decoupling"       # model_free, coupled or decoupling
    model = "paper"                 # linear model the gains are designed on: paper or exact
    seed = 0

    [plant]                         # Plant fields overriding Plant.ardrone() (the nominal plant)
    [scenario]                      # the Section IV experiment (uavland_jax.scenario)
    tol = 0.01                      # m, switching radius / settle radius
    # r0 = [0.6, 0.0, 0.5]; setpoints = [[1.0, 0.0, 0.5], ...]   (default: Scenario.default())
    euler0_deg = [0.0, 0.0, 0.0]    # deg, initial UAV attitude (phi, theta, psi); nonzero excites the
                                    # rotational modes (needed to tune decoupling's rotational poles)

    [poles]                         # parametrisation (uavland_jax.tuning.parametrize)
    axes = ["x", "y", "z", "psi"]   # tuned axes (default all); the others keep the paper's poles
    tie_xy = false
    pair_form = "w0_zeta"           # or "sigma_omega"
    sigma = [0.5, 20.0]             # 1/s, decay bounds of real poles (lo = minimum decay)
    w0 = [1.0, 25.0]                # rad/s;  zeta = [0.1, 0.98];  omega = [0.2, 20.0] rad/s
    [poles.layout]                  # axis -> slot kinds, default the paper's
    x = ["pair", "real", "real", "real", "real"]

    [objective]                     # uavland_jax.tuning.objective
    segment_time = 4.0              # s per set-point (time-based schedule)
    dt = 0.005                      # s
    settle_width = 0.002            # m
    beta = 20.0
    combine = "sum"                 # or "smooth_max"
    reduce = "mean"                 # over robust plants, or "smooth_max"
    fail_penalty = 10.0
    [objective.weights]             # t_settle, mse_pos, mse_att, effort, peak_acc, peak_dtau, peak_tilt, path_dev
    [objective.scales]

    [robust]                        # robust tuning over sampled plants (n = 1: the nominal only)
    n = 8
    spread = { m = 0.1, l = 0.2, J_xx = 0.2, J_yy = 0.2, k_phi = 0.1, k_theta = 0.1 }   # relative +-

    [optimizer]                     # uavland_jax.tuning.tuner
    name = "adam"                   # or "lbfgs"
    learning_rate = 0.1
    clip_norm = 1.0
    iters = 100
    starts = 4                      # random starts run at once (vmapped)
    include_paper = true            # start 0 is the paper's poles
    patience = 20
    min_delta = 1e-4
    max_consecutive_errors = 5
    strategy = "screen"             # screen-then-refine (uavland_jax.tuning.screen), or "starts"
    screen_fraction = 0.25          # of the starts x iters rollouts, spent on the screen
    screen_sampler = "sobol"        # or "uniform"

    [eval]                          # fresh re-evaluation of paper vs tuned poles
    dt = 0.001                      # s, hinge-level event-based rollout (rollout.rollout)
    timeout = 15.0                  # s per segment
    mjx = false                     # also fly both on the full arm system (slow on a CPU)
    mjx_t_max = 0.0                 # s, MJX horizon (0: the scenario's horizon)

A design space (`tuning.grid`): a `[plant]` field may be a sweep spec instead of a number, and so
may a number inside `[environment]`; every point of the space tunes its own poles, all at once::

    [plant]
    l = { linspace = [0.10, 0.25, 4] }    # grid axes: values / linspace / logspace
    m = { values = [0.40, 0.48, 0.56] }
    # J_xx = { uniform = [0.003, 0.005] } # random axes, drawn [sampling] n times per grid point
    [sampling]
    n = 0
    method = "sobol"                # uniform, sobol or lhs

An environment (`objective.smooth_rollout_env`, the disturbed hinge level; robust tuning)::

    [environment]
    file = "../environments/moderate.toml"  # an environment file, relative to this config (optional)
    seeds = 16                      # Monte Carlo seeds of the objective: env seed + [0, seeds)
    fresh_seeds = 32                # re-evaluation seeds: env seed + seeds + [0, fresh_seeds), disjoint
    wind = { speed = 10.0 }         # any [environment] key, merged over the file's table
    [objective]
    risk = "mean_cvar"              # over the seeds: mean, mean_cvar (mean + cvar_weight CVaR) or cvar
    cvar_alpha = 0.8
    cvar_weight = 1.0
    augment = "as printed"          # or "base", "observer", "base+observer" (Augment.name)

Tuning for landing (`tuning.landing`): `risk = "landing"` minimises the mean over the seeds of the
soft failure probability under the landing criterion of `[criterion]` (the envelope configs'
table, `envelope.config`; the fresh re-evaluation judges every design by it)::

    [objective]
    risk = "landing"
    landing_temperature = 0.1       # relative width of the soft indicators (-> 0: the hard criterion)
    tracking_weight = 0.0           # + this times the tracking objective per seed
    [criterion]
    max_tilt_deg = 10.0             # deg; max_path_dev [m], max_torque_frac, max_sat_time [s],
    max_rel_speed = 0.5             # m/s: a missing key is not checked

The environment's `sensing.latency` counts control ticks at `eval.dt` (the rate of the fresh
re-evaluation, `rollout_env`); the objective, at its coarser `objective.dt`, holds the same delay
in seconds, rounded to its own ticks.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

import pydantic
from pydantic import AllowInfNan, BaseModel, ConfigDict, Field, Strict, model_validator

from uavland_jax.controllers import CONTROLLERS
from uavland_jax.envelope.config import CriterionConfig
from uavland_jax.environment import config as env_config
from uavland_jax.environment.hinge_level import AUGMENTS, Augment
from uavland_jax.errors import ConfigError
from uavland_jax.plant import field_names
from uavland_jax.sweep.config import (
    METHODS,
    SPEC_KINDS,
    Linspace,
    Logspace,
    LogUniform,
    Uniform,
    Values,
    is_spec,
    merge_tables,
    set_path,
    split_specs,
)
from uavland_jax.tomlfile import read_toml
from uavland_jax.tuning.objective import METRICS, Problem, Scales, Schedule, Weights
from uavland_jax.tuning.parametrize import Bounds, Parametrization
from uavland_jax.tuning.risk import RISKS
from uavland_jax.tuning.tuner import TunerSettings

Number = Annotated[float, Strict(), AllowInfNan(False)]
Int = Annotated[int, Strict()]
PosNumber = Annotated[float, Strict(), AllowInfNan(False), Field(gt=0)]
Range = tuple[PosNumber, PosNumber]
AXIS_KINDS = tuple(k for k in SPEC_KINDS if k != "expr")
AUGMENT_NAMES = {a.name: a for a in (*AUGMENTS, Augment(observer=True))}
_AXIS_ADAPTER = pydantic.TypeAdapter(
    Annotated[Values | Linspace | Logspace | Uniform | LogUniform, Field(discriminator="kind")])


def _axis_spec(raw: Any, where: str) -> Any:
    """A swept value ({values | linspace | logspace | uniform | log_uniform = ...}) as its sweep spec."""
    kinds = [k for k in raw if k in AXIS_KINDS]
    if len(kinds) != 1:
        raise ValueError(f"{where}: expected a number or a table with exactly one of {list(AXIS_KINDS)}, "
                         f"found keys {sorted(raw)}")
    if raw.get("zip") is not None:
        raise ValueError(f"{where}.zip: zip groups are for sweeps; a tuning space is a product of its axes")
    try:
        return _AXIS_ADAPTER.validate_python({"kind": kinds[0], **raw})
    except pydantic.ValidationError as err:
        raise ValueError(f"{where}: {err.errors()[0]['msg']} (found {raw!r})") from None


def _is_axis(raw: Any) -> bool:
    return is_spec(raw, AXIS_KINDS)


def _env_axes(table: dict) -> tuple[dict, dict[str, Any]]:
    """The environment table with each swept value replaced by its first point (its lower bound for
    a random axis), and the swept specs by dotted path (tables only; values inside lists, such as
    gusts, are not swept)."""
    fixed, raw = split_specs(table, AXIS_KINDS)
    axes = {}
    for path, v in raw.items():
        spec = axes[path] = _axis_spec(v, f"environment.{path}")
        fixed = set_path(fixed, path, float(spec.points()[0]) if hasattr(spec, "points") else float(spec.bounds[0]))
    return fixed, axes


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ScenarioConfig(_Model):
    tol: PosNumber = 0.01
    r0: tuple[Number, Number, Number] | None = None
    setpoints: list[tuple[Number, Number, Number]] | None = Field(default=None, min_length=1)
    euler0_deg: tuple[Number, Number, Number] = (0.0, 0.0, 0.0)

    @model_validator(mode="after")
    def _check(self) -> ScenarioConfig:
        if not abs(self.euler0_deg[1]) < 90.0:
            raise ValueError(f"euler0_deg: expected |theta| < 90 deg (gimbal lock), found {self.euler0_deg[1]}")
        return self


class PolesConfig(_Model):
    axes: list[str] | None = None
    tie_xy: bool = False
    pair_form: Literal["w0_zeta", "sigma_omega"] = "w0_zeta"
    sigma: Range = (0.5, 20.0)
    w0: Range = (1.0, 25.0)
    zeta: Range = (0.1, 0.98)
    omega: Range = (0.2, 20.0)
    layout: dict[str, list[Literal["real", "pair"]]] = Field(default_factory=dict)


class MetricTable(_Model):
    t_settle: Number | None = None
    mse_pos: Number | None = None
    mse_att: Number | None = None
    effort: Number | None = None
    peak_acc: Number | None = None
    peak_dtau: Number | None = None
    peak_tilt: Number | None = None
    path_dev: Number | None = None


class ObjectiveConfig(_Model):
    segment_time: PosNumber = 4.0
    dt: PosNumber = 5e-3
    settle_width: PosNumber = 2e-3
    beta: PosNumber = 20.0
    combine: Literal["sum", "smooth_max"] = "sum"
    combine_beta: PosNumber = 10.0
    reduce: Literal["mean", "smooth_max"] = "mean"
    reduce_beta: PosNumber = 10.0
    fail_penalty: Annotated[float, Strict(), AllowInfNan(False), Field(ge=0)] = 10.0
    risk: Literal[RISKS] = "mean"
    cvar_alpha: Annotated[float, Strict(), AllowInfNan(False), Field(ge=0, lt=1)] = 0.9
    cvar_weight: Annotated[float, Strict(), AllowInfNan(False), Field(ge=0)] = 1.0
    augment: Literal[tuple(AUGMENT_NAMES)] = "as printed"
    landing_temperature: PosNumber = 0.1
    tracking_weight: Annotated[float, Strict(), AllowInfNan(False), Field(ge=0)] = 0.0
    remat: bool = True
    weights: MetricTable = MetricTable()
    scales: MetricTable = MetricTable()

    @model_validator(mode="after")
    def _check(self) -> ObjectiveConfig:
        if self.dt > self.segment_time / 10:
            raise ValueError(f"objective.dt: expected <= segment_time / 10, found dt={self.dt}, "
                             f"segment_time={self.segment_time}")
        for k in METRICS:
            w, s = getattr(self.weights, k), getattr(self.scales, k)
            if w is not None and w < 0:
                raise ValueError(f"objective.weights.{k}: expected >= 0, found {w}")
            if s is not None and s <= 0:
                raise ValueError(f"objective.scales.{k}: expected > 0, found {s}")
        merged = {k: getattr(Weights(), k) if getattr(self.weights, k) is None else getattr(self.weights, k)
                  for k in METRICS}
        if not any(merged.values()):
            raise ValueError("objective.weights: every weight is zero; nothing to minimise")
        return self


class RobustConfig(_Model):
    n: Annotated[int, Strict(), Field(ge=1, le=4096)] = 1
    spread: dict[str, Annotated[float, Strict(), AllowInfNan(False), Field(ge=0, lt=1)]] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _check(self) -> RobustConfig:
        bad = sorted(set(self.spread) - set(field_names()))
        if bad:
            raise ValueError(f"robust.spread: unknown Plant field(s) {bad}; fields are {field_names()}")
        return self


class SamplingConfig(_Model):
    n: Annotated[int, Strict(), Field(ge=0, le=1 << 20)] = 0
    method: Literal[METHODS] = "sobol"


class EnvironmentTable(_Model):
    """`[environment]` of a tuning config: `file`, `seeds`, `fresh_seeds` and the environment table
    (`table`: the file's merged with the inline keys; swept values replaced by their first point,
    the specs in `axes`)."""

    file: str | None = None
    base_dir: str = "."
    seeds: Annotated[int, Strict(), Field(ge=1, le=1 << 16)] = 1
    fresh_seeds: Annotated[int, Strict(), Field(ge=1, le=1 << 16)] = 32
    table: dict[str, Any] = Field(default_factory=dict)
    axes: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _split(cls, raw: Any) -> Any:
        if not isinstance(raw, dict) or "table" in raw:
            return raw
        raw = dict(raw)
        head = {k: raw.pop(k) for k in ("file", "base_dir", "seeds", "fresh_seeds") if k in raw}
        base_dir = head.get("base_dir", ".")
        table = {}
        if head.get("file") is not None:
            path = Path(head["file"])
            path = path if path.is_absolute() else Path(base_dir) / path
            table = env_config.read_table(path, f"environment.file {str(path)!r}")
            head["base_dir"] = str(path.parent)
        table, axes = _env_axes(merge_tables(table, raw, AXIS_KINDS))
        env_config.parse(table, source="environment")  # unknown keys, ranges, a missing deck kind
        return {**head, "table": table, "axes": axes}

    def config(self, point: dict[str, float] | None = None) -> env_config.EnvironmentConfig:
        """The environment config at one point of the swept fields (default: their first values)."""
        table = self.table
        for path, v in (point or {}).items():
            table = set_path(table, path, float(v))
        return env_config.parse(table, source="environment")


class OptimizerConfig(_Model):
    name: Literal["adam", "lbfgs"] = "adam"
    learning_rate: PosNumber | None = 0.1
    clip_norm: PosNumber = 1.0
    iters: Annotated[int, Strict(), Field(ge=1, le=100_000)] = 100
    starts: Annotated[int, Strict(), Field(ge=1, le=100_000)] = 4
    include_paper: bool = True
    patience: Annotated[int, Strict(), Field(ge=1)] = 20
    min_delta: Annotated[float, Strict(), AllowInfNan(False), Field(ge=0)] = 1e-4
    max_consecutive_errors: Annotated[int, Strict(), Field(ge=1)] = 5
    strategy: Literal["starts", "screen"] = "screen"
    screen_fraction: Annotated[float, Strict(), AllowInfNan(False), Field(gt=0, lt=1)] = 0.25
    screen_sampler: Literal["sobol", "uniform"] = "sobol"

    @model_validator(mode="after")
    def _check(self) -> OptimizerConfig:
        self.settings().check_budget(self.starts)
        return self

    def settings(self) -> TunerSettings:
        return TunerSettings(optimizer=self.name, learning_rate=self.learning_rate, clip_norm=self.clip_norm,
                             max_consecutive_errors=self.max_consecutive_errors, iters=self.iters,
                             patience=self.patience, min_delta=self.min_delta, strategy=self.strategy,
                             screen_fraction=self.screen_fraction, screen_sampler=self.screen_sampler)


class EvalConfig(_Model):
    dt: PosNumber = 1e-3
    timeout: PosNumber = 15.0
    mjx: bool = False
    mjx_t_max: Annotated[float, Strict(), AllowInfNan(False), Field(ge=0)] = 0.0


class TuneConfig(_Model):
    """The whole tuning config (module docstring)."""

    name: str = Field(min_length=1)
    controller: Literal[CONTROLLERS]
    model: Literal["paper", "exact"] = "paper"
    seed: Int = 0
    plant: dict[str, Number | dict[str, Any]] = Field(default_factory=dict)
    sampling: SamplingConfig = SamplingConfig()
    environment: EnvironmentTable | None = None
    scenario: ScenarioConfig = ScenarioConfig()
    poles: PolesConfig = PolesConfig()
    objective: ObjectiveConfig = ObjectiveConfig()
    robust: RobustConfig = RobustConfig()
    optimizer: OptimizerConfig = OptimizerConfig()
    eval: EvalConfig = EvalConfig()
    criterion: CriterionConfig | None = None

    @model_validator(mode="after")
    def _check(self) -> TuneConfig:
        if self.objective.risk == "landing":
            if self.environment is None:
                raise ValueError("objective.risk = 'landing': expected an [environment] table (the Monte Carlo "
                                 "seeds the landing probability is over), found none")
            if self.criterion is None or not self.criterion.model_dump(exclude_none=True):
                raise ValueError("objective.risk = 'landing': expected a [criterion] table with at least one limit "
                                 "(max_tilt_deg, max_path_dev, max_torque_frac, max_sat_time, max_rel_speed), "
                                 f"found {None if self.criterion is None else {}}")
        if self.criterion is not None and self.environment is None:
            raise ValueError("criterion: the landing criterion judges rollouts in an environment; expected an "
                             "[environment] table, found none")
        bad = sorted(set(self.plant) - set(field_names()))
        if bad:
            raise ValueError(f"plant: unknown field(s) {bad}; fields are {field_names()}")
        for k, v in self.plant.items():
            if isinstance(v, bool) or not (isinstance(v, int | float) and math.isfinite(v) or _is_axis(v)):
                raise ValueError(f"plant.{k}: expected a finite number or a table with exactly one of "
                                 f"{list(AXIS_KINDS)}, found {v!r}")
        axes = self.axes()  # spec errors surface here
        if any(isinstance(v, Uniform | LogUniform) for v in axes.values()) and self.sampling.n < 1:
            raise ValueError("sampling.n: expected >= 1 for the random axes "
                             f"{sorted(k for k, v in axes.items() if isinstance(v, Uniform | LogUniform))}, found 0")
        self.parametrization()  # layout / bounds / axes errors surface here
        return self

    # ---- the design space
    def axes(self) -> dict[str, Any]:
        """Swept fields by column name: plant fields by name, environment fields as `env.<path>`."""
        out = {k: _axis_spec(v, f"plant.{k}") for k, v in self.plant.items() if _is_axis(v)}
        if self.environment is not None:
            out.update({f"env.{k}": v for k, v in self.environment.axes.items()})
        return out

    def swept(self) -> bool:
        """True when the config names a design space (`tuning.grid`) rather than one plant."""
        return bool(self.axes())

    def space_points(self) -> dict[str, Any]:
        """name -> (G,) values of the design space (`grid.space_points`)."""
        from uavland_jax.tuning.grid import space_points

        return space_points(self.axes(), self.sampling.n, self.sampling.method, self.seed)

    # ---- the environment
    def train_seeds(self):
        """(S,) int32 Monte Carlo seeds of the objective: environment seed + [0, seeds)."""
        import jax.numpy as jnp

        from uavland_jax.tuning.robust import seed_ranges

        e = self.environment
        return jnp.asarray(seed_ranges(e.config().seed, e.seeds, e.fresh_seeds)[0], jnp.int32)

    def fresh_seeds(self):
        """(M,) int32 seeds of the re-evaluation, disjoint from `train_seeds`: seed + seeds + [0, fresh_seeds)."""
        import jax.numpy as jnp

        from uavland_jax.tuning.robust import seed_ranges

        e = self.environment
        return jnp.asarray(seed_ranges(e.config().seed, e.seeds, e.fresh_seeds)[1], jnp.int32)

    def build_environment(self, dt: float, point: dict[str, float] | None = None):
        """The `Environment` at one point of the swept environment fields, for control step `dt` [s]:
        the latency (ticks at `eval.dt`) converted to ticks of `dt`."""
        e = self.environment
        c = e.config(point)
        if c.sensing is not None and dt != self.eval.dt:
            ticks = int(round(c.sensing.latency * self.eval.dt / dt))
            c = c.model_copy(update={"sensing": c.sensing.model_copy(update={"latency": ticks})})
        return c.build(dt=dt, base_dir=e.base_dir, m=float(self.nominal_plant().m), g=float(self.nominal_plant().g))

    def objective_environment(self, points: dict[str, Any] | None = None):
        """(environment, per_point): None, or the objective's `Environment` (at `objective.dt`), with
        leaves stacked over the points of the space where environment fields are swept."""
        if self.environment is None:
            return None, False
        dt = self.objective.dt
        env_names = [k for k in (points or {}) if k.startswith("env.")]
        if not env_names:
            return self.build_environment(dt), False
        import jax
        import jax.numpy as jnp

        G = len(points[env_names[0]])
        envs = [self.build_environment(dt, {k[4:]: points[k][i] for k in env_names}) for i in range(G)]
        return jax.tree.map(lambda *a: jnp.stack([jnp.asarray(x) for x in a]), *envs), True

    # ---- the library objects this config names
    def parametrization(self) -> Parametrization:
        p = self.poles
        return Parametrization.create(
            self.controller, layout=p.layout or None,
            bounds=Bounds(sigma=tuple(p.sigma), w0=tuple(p.w0), zeta=tuple(p.zeta), omega=tuple(p.omega)),
            pair_form=p.pair_form, tie_xy=p.tie_xy, axes=tuple(p.axes) if p.axes else None)

    def problem(self) -> Problem:
        o = self.objective
        pick = lambda table, default: type(default)(**{  # noqa: E731
            k: getattr(default, k) if getattr(table, k) is None else getattr(table, k) for k in METRICS})
        return Problem(
            param=self.parametrization(), model=self.model,
            schedule=Schedule(segment_time=o.segment_time, dt=o.dt, settle_width=o.settle_width, beta=o.beta,
                              remat=o.remat),
            weights=pick(o.weights, Weights()), scales=pick(o.scales, Scales()), combine=o.combine,
            combine_beta=o.combine_beta, reduce=o.reduce, reduce_beta=o.reduce_beta, fail_penalty=o.fail_penalty,
            risk=o.risk, cvar_alpha=o.cvar_alpha, cvar_weight=o.cvar_weight, augment=AUGMENT_NAMES[o.augment],
            landing=self.landing())

    def settings(self) -> TunerSettings:
        return self.optimizer.settings()

    def build_criterion(self):
        """The landing criterion of `[criterion]` (`envelope.criterion.Criterion`; no limits without one)."""
        from uavland_jax.envelope.criterion import Criterion

        return Criterion() if self.criterion is None else self.criterion.build()

    def landing(self):
        """The smooth landing settings (`tuning.landing.Landing`) with risk "landing", else None."""
        from uavland_jax.tuning.landing import Landing

        if self.objective.risk != "landing":
            return None
        return Landing.from_criterion(self.build_criterion(), self.objective.landing_temperature,
                                      self.objective.tracking_weight)

    def nominal_plant(self):
        """The plant of the fixed `[plant]` fields (swept fields at the AR.Drone's values)."""
        from uavland_jax.plant import Plant

        return Plant.ardrone(**{k: float(v) for k, v in self.plant.items() if not _is_axis(v)})

    def make_scenario(self, timeout: float | None = None):
        from uavland_jax.scenario import DEFAULT_TIMEOUT, Scenario

        kw = {"tol": self.scenario.tol, "timeout": DEFAULT_TIMEOUT if timeout is None else timeout,
              "euler0": tuple(math.radians(v) for v in self.scenario.euler0_deg)}
        if self.scenario.r0 is not None:
            kw["r0"] = self.scenario.r0
        if self.scenario.setpoints is not None:
            kw["setpoints"] = self.scenario.setpoints
        return Scenario.default(**kw)


def parse_config(data: dict) -> TuneConfig:
    """Validate a config mapping; raises `ConfigError` naming every problem."""
    try:
        return TuneConfig.model_validate(data)
    except pydantic.ValidationError as err:
        lines = []
        for e in err.errors():
            loc = ".".join(str(x) for x in e["loc"]) or "(top level)"
            lines.append(f"{loc}: {e['msg']} (found {e.get('input')!r})")
        raise ConfigError("invalid tuning config:\n  " + "\n  ".join(lines)) from None
    except ValueError as err:
        raise ConfigError(f"invalid tuning config: {err}") from None


def load_config(path: str | Path) -> TuneConfig:
    """Read and validate a TOML tuning config (`ConfigError` on a missing file or bad content);
    `environment.file` is read relative to the config's folder."""
    path = Path(path)
    data = read_toml(path, "tuning config")
    if isinstance(data.get("environment"), dict):
        data["environment"] = {"base_dir": str(path.parent), **data["environment"]}
    if "controllers" in data and "controller" not in data:
        raise ConfigError(f"{path}: this is a sweep config (it has `controllers`); run it with "
                          f"`uavland sweep {path}` (a tuning config names one `controller`, see tunes/)")
    return parse_config(data)


__all__ = ["ConfigError", "TuneConfig", "load_config", "parse_config"]
