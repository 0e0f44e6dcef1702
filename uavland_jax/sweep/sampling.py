"""Design index -> parameter values: grids, zipped lists, random boxes and derived expressions.

A sweep is a mixed-radix counter. Each grid parameter is one digit (a zip group shares one
digit), and the random block is the fastest digit with `sampling.n` values. Design `i` is the
same point whatever the chunking, device count or process: `DesignSpace.params(i)` is a pure,
jittable function of the index, so the parameters are generated on the device (only the chunk's
first index travels) and `--resume` recomputes exactly the missing designs.

Random points of the unit cube are:
  * "uniform": iid, `jax.random.uniform(fold_in(key(seed), r))` per random index r (counter-based,
    so no table is needed even for 1e9 designs);
  * "sobol": scrambled Sobol' (scipy.stats.qmc), a table of n points;
  * "lhs": Latin hypercube (scipy.stats.qmc), a table of n points.
Each column u_j maps to its parameter as lo + u (hi - lo) (uniform) or lo (hi / lo)^u
(log-uniform).
"""

from __future__ import annotations

import ast
import math
import warnings
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uavland_jax.plant import _RANGES, Plant, field_names
from uavland_jax.sweep.config import (
    ConfigError,
    Expr,
    Fixed,
    Linspace,
    Logspace,
    LogUniform,
    PairReIm,
    PairW0Zeta,
    SweepConfig,
    Uniform,
    Values,
    derived_order,
    parse_expr,
    spec_extremes,
)

_FUNCS = {
    "sqrt": jnp.sqrt, "exp": jnp.exp, "log": jnp.log, "sin": jnp.sin, "cos": jnp.cos,
    "tan": jnp.tan, "abs": jnp.abs, "minimum": jnp.minimum, "maximum": jnp.maximum,
}
_OPS = {
    ast.Add: jnp.add, ast.Sub: jnp.subtract, ast.Mult: jnp.multiply, ast.Div: jnp.divide,
    ast.Pow: jnp.power,
}


def evaluate_expr(text: str, env: dict[str, jax.Array]) -> jax.Array:
    """Value of a validated arithmetic expression (config grammar) over arrays in `env`."""

    def ev(node: ast.AST) -> Any:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant):
            return jnp.float64(node.value)
        if isinstance(node, ast.Name):
            return env[node.id]
        if isinstance(node, ast.BinOp):
            return _OPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp):
            return -ev(node.operand) if isinstance(node.op, ast.USub) else ev(node.operand)
        if isinstance(node, ast.Call):
            return _FUNCS[node.func.id](*(ev(a) for a in node.args))
        raise ValueError(f"unsupported expression node {ast.dump(node)}")  # parse_expr forbids this

    return ev(parse_expr(text))


def unit_table(method: str, n: int, d: int, seed: int) -> np.ndarray:
    """The (n, d) table of Sobol' or LHS points in [0, 1)^d ("uniform" needs none: (0, d))."""
    if method == "uniform" or d == 0 or n == 0:
        return np.zeros((0, d))
    from scipy.stats import qmc

    if method == "sobol":
        engine = qmc.Sobol(d, scramble=True, seed=np.random.default_rng(seed))
        with warnings.catch_warnings():
            # balance properties need n = 2^k; other n are still low-discrepancy, only less so
            warnings.simplefilter("ignore", UserWarning)
            return engine.random(n)
    return qmc.LatinHypercube(d, seed=np.random.default_rng(seed)).random(n)


class DesignSpace:
    """The designs of a sweep: `size` points, each a dict of named scalars.

    Attributes:
      size: number of designs (product of the grid sizes, zip lengths and `sampling.n`).
      radix: [(digit names, size)] slowest first; the random block (if any) is last.
      columns: names of the parameter columns, in output order.
    """

    def __init__(self, config: SweepConfig):
        self.config = config
        specs = config.tables()
        self.evaluated = bool(config.eval_plant) or config.eval_model is not None
        if self.evaluated:
            # an eval-plant field not given is the design plant's value
            for f in field_names():
                specs.setdefault(f"{f}_eval", Expr(expr=f))
        self.specs = specs
        self.fixed: dict[str, float] = {k: v.value for k, v in specs.items() if isinstance(v, Fixed)}
        ardrone = Plant.ardrone()
        defaults = {f: float(getattr(ardrone, f)) for f in field_names()}
        for f, v in defaults.items():
            self.fixed.setdefault(f, v)
        self.grid: list[tuple[list[str], np.ndarray]] = []  # (names, values (size, len(names)))
        zips: dict[str, list[tuple[str, list[float]]]] = {}
        for name, spec in specs.items():
            if isinstance(spec, Values | Linspace | Logspace):
                if spec.zip is None:
                    self.grid.append(([name], np.asarray(spec.points())[:, None]))
                else:
                    if spec.zip not in zips:
                        self.grid.append(([f"zip:{spec.zip}"], np.zeros((0, 0))))  # placeholder
                    zips.setdefault(spec.zip, []).append((name, spec.points()))
        for i, (names, _) in enumerate(self.grid):
            if names[0].startswith("zip:"):
                members = zips[names[0][4:]]
                values = np.stack([np.asarray(v) for _, v in members], axis=1)
                self.grid[i] = ([m for m, _ in members], values)
        self.random = [k for k, v in specs.items() if isinstance(v, Uniform | LogUniform)]
        self.n_random = config.sampling.n if self.random else 1
        self.method = config.sampling.method
        self.table = unit_table(self.method, config.sampling.n, len(self.random), config.seed)
        self.derived = derived_order(specs)
        self.radix = [(names, len(values)) for names, values in self.grid]
        if self.random:
            self.radix.append((self.random, self.n_random))
        self.size = math.prod(s for _, s in self.radix)
        cols = list(field_names())
        if self.evaluated:
            cols += [f"{f}_eval" for f in field_names()]
        cols += [k for k in config.params] + [k for k in config.scenario]
        if config.environment is not None:  # the swept environment fields (`levels.environment`)
            cols += list(config.environment.columns())
        self.columns = cols
        varying = set(self.random) | set(self.derived) | {n for names, _ in self.grid for n in names}
        # columns with one value for every design (`[run] store_constants = false` stores them once)
        self.constants: dict[str, float] = {k: float(self.fixed[k]) for k in cols
                                            if k not in varying and k in self.fixed}

    # --- the pure map ------------------------------------------------------------------------

    def params(self, idx: jax.Array, table: jax.Array | None = None) -> dict[str, jax.Array]:
        """Parameter values of designs `idx` (int64, any shape): a dict of float64 arrays.

        Args:
          idx: design indices in [0, size).
          table: `self.table` as a device array (Sobol'/LHS); None for "uniform".
        """
        idx = jnp.asarray(idx, dtype=jnp.int64)
        env: dict[str, jax.Array] = {}
        for names, values in self.grid:
            digit = self._digit(idx, names)
            for j, name in enumerate(names):
                env[name] = jnp.asarray(values[:, j])[digit]
        if self.random:
            u = self._unit(self._digit(idx, self.random), table)
            for j, name in enumerate(self.random):
                spec = self.specs[name]
                lo, hi = spec.bounds
                if isinstance(spec, Uniform):
                    env[name] = lo + u[..., j] * (hi - lo)
                else:
                    env[name] = lo * (hi / lo) ** u[..., j]
        shape = idx.shape
        for name, value in self.fixed.items():
            env.setdefault(name, jnp.full(shape, value))
        for name in self.derived:
            env[name] = jnp.broadcast_to(evaluate_expr(self.specs[name].expr, env), shape)
        return {k: env[k] for k in self.columns}

    def _digit(self, idx: jax.Array, names: list[str]) -> jax.Array:
        stride = 1
        for other, size in reversed(self.radix):
            if other is names:
                return (idx // stride) % size
            stride *= size
        raise KeyError(names)

    def _unit(self, r: jax.Array, table: jax.Array | None) -> jax.Array:
        d = len(self.random)
        if self.method == "uniform":
            key = jax.random.key(self.config.seed)
            flat = r.reshape(-1)
            draw = lambda i: jax.random.uniform(jax.random.fold_in(key, i), (d,), dtype=jnp.float64)  # noqa: E731
            u = jax.vmap(draw)(flat)
            return u.reshape(*r.shape, d)
        return jnp.asarray(table)[r]

    def static_max(self, name: str, default: float) -> float:
        """Largest value a non-derived parameter takes (for static sizes such as a horizon)."""
        spec = self.specs.get(name)
        return default if spec is None else max(spec_extremes(spec))

    def poles(self, controller: str, env: dict[str, jax.Array]) -> dict[str, jax.Array]:
        """Requested closed-loop poles per axis, complex128 (..., n), from the config entries."""
        shape = env["m"].shape
        out = {}
        for axis, entries in self.config.poles_for(controller).items():
            poles: list[jax.Array] = []
            for e in entries:
                if isinstance(e, PairReIm):
                    re, im = self._value(e.re, env, shape), self._value(e.im, env, shape)
                    poles += [re + 1j * im, re - 1j * im]
                elif isinstance(e, PairW0Zeta):
                    w0, zeta = self._value(e.w0, env, shape), self._value(e.zeta, env, shape)
                    # zeta >= 1: two real poles -w0 (zeta -+ sqrt(zeta^2 - 1))
                    disc = jnp.sqrt((1.0 - zeta**2).astype(jnp.complex128))
                    poles += [-zeta * w0 + 1j * w0 * disc, -zeta * w0 - 1j * w0 * disc]
                else:
                    poles.append(self._value(e, env, shape).astype(jnp.complex128))
            out[axis] = jnp.stack([jnp.asarray(p, dtype=jnp.complex128) for p in poles], axis=-1)
        return out

    @staticmethod
    def _value(v: Any, env: dict[str, jax.Array], shape: tuple[int, ...]) -> jax.Array:
        if isinstance(v, str):
            return jnp.broadcast_to(evaluate_expr(v, env), shape)
        return jnp.full(shape, float(v))

    # --- boundary checks ---------------------------------------------------------------------

    def probe_indices(self, k: int = 2048) -> np.ndarray:
        """Indices checked at load: the first k, the last k and k evenly spaced designs.

        Always 3 k of them (repeated for small sweeps): one shape for every config, so the
        eager operations of the probe compile once per process, not once per config.
        """
        if self.size <= 3 * k:
            return np.resize(np.arange(self.size), 3 * k)
        return np.concatenate([
            np.arange(k), np.arange(self.size - k, self.size),
            np.linspace(0, self.size - 1, k).astype(np.int64),
        ])

    def probe(self, source: str = "<config>") -> None:
        """Evaluate a sample of designs and raise ConfigError on non-finite or unphysical values.

        Fixed values and sampler bounds are checked exactly by the config model; derived values can
        only be checked on numbers, so a sample is checked here and, during the run, every design
        outside the ranges becomes a row with ok = False and status "invalid_params".
        """
        idx = self.probe_indices()
        p = {k: np.asarray(v) for k, v in self.params(idx, self.table if len(self.table) else None).items()}
        problems = []
        for name, values in p.items():
            bad = ~np.isfinite(values)
            if bad.any():
                i = int(np.argmax(bad))
                problems.append(
                    f"{self._key(name)}: expected finite values, found {values[i]} at design {idx[i]}"
                )
                continue
            base = name.removesuffix("_eval")
            if base in _RANGES:
                low, high, inclusive = _RANGES[base]
                out = ((values < low) if inclusive else (values <= low)) | (values > high)
                if out.any():
                    i = int(np.argmax(out))
                    bracket = "[" if inclusive else "("
                    problems.append(
                        f"{self._key(name)}: expected values in {bracket}{low:g}, {high:g}], "
                        f"found {values[i]:g} at design {idx[i]}"
                    )
        for controller in self.config.controllers:
            jp = {k: jnp.asarray(v) for k, v in p.items()}
            for axis, lam in self.poles(controller, jp).items():
                lam = np.asarray(lam)
                bad = ~np.isfinite(lam).all(axis=-1) | (lam.real >= 0).any(axis=-1)
                if bad.any():
                    i = int(np.argmax(bad))
                    problems.append(
                        f"poles.{controller}.{axis}: expected finite poles with real part < 0, "
                        f"found {np.round(lam[i], 6).tolist()} at design {idx[i]}"
                    )
        if problems:
            raise ConfigError(f"invalid sweep config {source}:\n  " + "\n  ".join(problems))

    def _key(self, column: str) -> str:
        c = self.config
        if column.endswith("_eval") and column[:-5] in c.eval_plant:
            return f"eval_plant.{column[:-5]}"
        for table in ("plant", "params", "scenario"):
            if column in getattr(c, table):
                return f"{table}.{column}"
        if c.environment is not None and column in c.environment.columns():
            return f"environment.{c.environment.columns()[column]}"
        return column


def valid_mask(params: dict[str, jax.Array]) -> jax.Array:
    """True where every Plant field (design and eval) is finite and inside its physical range."""
    ok = jnp.ones(params["m"].shape, dtype=bool)
    for name, value in params.items():
        base = name.removesuffix("_eval")
        ok = ok & jnp.isfinite(value)
        if base in _RANGES:
            low, high, inclusive = _RANGES[base]
            ok = ok & ((value >= low) if inclusive else (value > low)) & (value <= high)
    return ok


__all__ = ["DesignSpace", "evaluate_expr", "unit_table", "valid_mask"]
