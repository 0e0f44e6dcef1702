"""Write docs/sweeps.md from the sweep config's pydantic models (uavland_jax/sweep/config.py), and
the config-key section of docs/tuning.md from the tuning config's (uavland_jax/tuning/config.py).

    python docs/gen_sweeps.py            # rewrite both
    python docs/gen_sweeps.py --check    # exit 1 if either differs from what the code gives

Every key of every table is read from the models, so a key added to a model appears here with its
type, default and allowed values. Its description comes, in this order, from the field's
`description=`, from `DESCRIPTIONS` below, or from the comment lines written directly above the
field in the model's source (a key added with a comment needs no change here). Every example on the
page is validated: per-key examples against the field's own type, whole-table examples by
`uavland_jax.sweep.parse`, so the page cannot show a key or a value that the code rejects.
"""

from __future__ import annotations

import argparse
import ast
import inspect
import io
import json
import re
import sys
import textwrap
import tokenize
import tomllib
import types
import typing
from pathlib import Path
from typing import Annotated, Any, Literal, Union

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "sweeps.md"

# Curated descriptions by "table.key" ("" is the top level). A key not named here falls back to
# the comment above its field in the source. A name here that is not a field is an error.
DESCRIPTIONS: dict[str, str] = {
    ".name": "Name of the sweep (stored in the manifest).",
    ".description": "Free text, stored in the manifest.",
    ".seed": "Seed of the random samplers; design i is the same point whatever the chunking.",
    ".controllers": "Controllers designed for every point; one row per design and controller.",
    ".models": "Linear model each design is made on: the paper's (`paper`) or the linearised hinged "
               "dynamics (`exact`), see [models](models.md).",
    ".levels": "Evaluation levels: `linear` (gains and diagnostics, always part of a row), `hinge` "
               "(the Section IV scenario on the nonlinear hinged UAV), `mjx` (the same scenario on "
               "the arm + UAV system in MuJoCo MJX).",
    ".eval_model": "Also evaluate the fixed gains on this model (columns `*_eval`).",
    ".sampling": "How random parameters are drawn: [`[sampling]`](#sampling).",
    ".run": "Execution settings: [`[run]`](#run).",
    ".plant": "Plant fields of the design plant (default `Plant.ardrone()`): "
              "[parameter tables](#parameter-tables).",
    ".params": "Free parameters, usable in expressions and poles.",
    ".eval_plant": "The plant the fixed gains are evaluated on (robustness): by the linear "
                   "`*_eval` columns and, at the hinge and MJX levels, by flying the rollouts on it.",
    ".scenario": "Scenario parameters of the rollout levels.",
    ".poles": "Poles per controller and axis: [`[poles.CONTROLLER]`](#polescontroller).",
    ".summary": "Maps and best designs reduced on the device: [`[summary]`](#summary).",
    ".environment": "The environment the rollout levels fly in, with Monte Carlo seeds and swept "
                    "environment fields: [`[environment]`](#environment). Omitted: the laboratory "
                    "(today's rows).",
    "sampling.n": "Number of random samples (needed when a parameter is random, 0 otherwise).",
    "sampling.method": "`uniform` (independent draws), `sobol` (scrambled Sobol' points, scipy) or `lhs` "
                       "(Latin hypercube) on the unit cube, mapped to each parameter's range.",
    "run.chunk_size": "Designs per compiled call; the last chunk is padded to the same shape.",
    "run.compression": "Parquet compression of the chunk files.",
    "run.backend": "How the gains are designed: `xla`, or `pallas` for the fused placement kernel "
                   "on a GPU (same results to rounding; long compile, see "
                   "[performance](performance.md#gain-design)). On a CPU, Pallas' interpreter runs "
                   "it, slowly.",
    "run.columns": "Result columns to store (fnmatch patterns); omitted: all. The design index, "
                   "the case columns, `ok`, `status` and the parameters are always stored.",
    "run.store_constants": "false: parameters that take one value over the whole sweep go once "
                           "into the manifest instead of into every chunk file; `load` puts them "
                           "back, so its DataFrame is the same (chunk files read by other tools "
                           "lack them).",
    "run.float32": "Stored float64 columns written as float32 (fnmatch patterns), cast on the "
                   "device after the float64 evaluation: half the copy and the bytes. Fine for "
                   "maps; keep gains that are to be reused in float64.",
    "run.rows": "false: no row per design is written, only the `[summary]` (which the config then "
                "needs), so nothing per design leaves the device.",
    "summary.maps": "Binned maps: [`[[summary.maps]]`](#summarymaps).",
    "summary.best": "The k best designs per case: [`[summary.best]`](#summarybest).",
    "summary.maps.name": "Name of the map (an identifier, distinct per sweep).",
    "summary.maps.axes": "0 to 3 swept parameters or result columns; `status` gives one cell per "
                         "status code.",
    "summary.maps.bins": "Cells per axis, one number or a table per axis; a grid axis gets one cell "
                         "per value.",
    "summary.maps.range": "`[lo, hi]` per axis; default: the sampler's range. Needed for a derived "
                          "parameter or a result column on an axis.",
    "summary.maps.log": "Logarithmic bins per axis; default true for `log_uniform` and `logspace` "
                        "parameters.",
    "summary.maps.values": "Columns whose count, sum, min and max of the finite values are kept per "
                           "cell, besides `ok`.",
    "summary.maps.where": "`all` designs, or only the `ok` ones, enter the values.",
    "summary.best.by": "Column that ranks the designs.",
    "summary.best.k": "Designs kept per case; of designs tied at the k-th value the lower indices "
                      "are kept.",
    "summary.best.order": "`max`: the largest values are best; `min`: the smallest.",
}

# Per-key examples by "table.key" (TOML value text). A key not named here gets one made from its
# type. Each is validated against the field's type.
EXAMPLES: dict[str, str] = {
    ".name": '"stability-region"',
    ".description": '"coupled design over l and k_theta"',
    ".seed": "1",
    ".controllers": '["coupled", "decoupling"]',
    ".models": '["paper", "exact"]',
    ".levels": '["linear", "hinge"]',
    ".eval_model": '"exact"',
    "sampling.n": "4096",
    "sampling.method": '"sobol"',
    "run.chunk_size": "262144",
    "run.columns": '["ok", "status", "alpha*", "K_*"]',
    "run.float32": '["w0_*", "zeta_*", "alpha*"]',
    "summary.maps.name": '"region"',
    "summary.maps.axes": '["l", "factor"]',
    "summary.maps.bins": "{ l = 64, factor = 32 }",
    "summary.maps.range": "{ l = [0.02, 0.2] }",
    "summary.maps.log": "{ l = false }",
    "summary.maps.values": '["alpha", "w0_y"]',
    "summary.maps.where": '"ok"',
    "summary.best.by": '"alpha"',
    "summary.best.k": "1000",
    "summary.best.order": '"min"',
}

# Whole-table examples, each a complete config that `parse` must accept.
TABLE_EXAMPLES: dict[str, str] = {
    "top": """\
name = "stability-region"
seed = 0
controllers = ["coupled", "decoupling"]
models = ["paper", "exact"]
levels = ["linear"]
eval_model = "exact"

[plant]
l = { linspace = [0.02, 0.2, 10] }
k_theta = "factor * m * g * l"

[params]
factor = { values = [0.5, 1.0, 2.0, 4.0] }
""",
    "run": """\
name = "million"

[sampling]
n = 1048576
method = "sobol"

[plant]
l = { uniform = [0.02, 0.2] }
m = { log_uniform = [0.2, 2.0] }

[run]
chunk_size = 262144
columns = ["ok", "status", "alpha*", "w0_*", "zeta_*"]
store_constants = false
float32 = ["w0_*", "zeta_*"]
""",
    "params": """\
name = "robustness"
controllers = ["decoupling"]
levels = ["linear", "hinge"]

[sampling]
n = 64
method = "lhs"

[params]
dl = { uniform = [-0.3, 0.3] }

[eval_plant]
l = "l * (1 + dl)"

[scenario]
theta0_deg = { values = [0.0, 5.0] }
timeout = 10.0
""",
    "poles": """\
name = "poles-decoupling"
controllers = ["decoupling"]

[params]
w = { linspace = [4.0, 12.0, 9] }
zeta = { values = [0.3, 0.5, 0.7] }

[poles.decoupling]
x = [{ w0 = "w", zeta = "zeta" }, -3, -4, -5, -5]
y = [{ re = -3.5, im = 9.0 }, -3, -4, -5, -5]
psi = [-2, -3, "-w / 2"]
""",
    "environment": """\
name = "paper-wind"
controllers = ["model_free", "decoupling"]
levels = ["linear", "hinge"]

[scenario]
timeout = 10.0
tol = 0.02

[environment]
seeds = 8
augment = "base+observer"
deck = { lever = [-40.0, 0.0, 6.0], ramp = 5.0, sea = { Hs = { values = [0.5, 1.9] }, Tp = 7.5 } }
wind = { speed = { linspace = [0.0, 10.0, 3] }, turbulence = { W20 = 8.0, height = 10.0 } }
limits = {}
""",
    "summary": """\
name = "maps"
controllers = ["decoupling"]

[sampling]
n = 65536
method = "sobol"

[plant]
l = { uniform = [0.02, 0.2] }
k_theta = "factor * m * g * l"

[params]
factor = { log_uniform = [0.5, 8.0] }

[run]
rows = false

[[summary.maps]]
name = "region"
axes = ["l", "factor"]
bins = { l = 64, factor = 32 }
values = ["alpha", "w0_y"]

[[summary.maps]]
name = "by_status"
axes = ["status"]

[summary.best]
by = "alpha"
k = 100
""",
}

INTRO = """\
# Sweep configs

A sweep evaluates the paper's controllers over a design space described by a TOML file:

```
uavland sweep sweeps/stability_region.toml --out results/stability_region --dry-run   # the plan only
uavland sweep sweeps/stability_region.toml --out results/stability_region
uavland sweep sweeps/stability_region.toml --out results/stability_region --resume    # after a stop
```

The file is validated before anything runs: unknown keys (the message lists the allowed ones),
wrong types, NaN or inf, empty ranges, out-of-range physics, unstable requested poles, wrong pole
counts and circular expressions are rejected with a message naming the key, what was expected and
what was found. Expressions go through a whitelisted arithmetic parser; no Python is evaluated.
How a sweep runs, what it stores and how to read it back is in [Running a sweep](#running-a-sweep).

This page is generated from the config's models (`uavland_jax/sweep/config.py`) by
`python docs/gen_sweeps.py`; `tests/test_docs.py` fails when it differs from the code.
"""

RUNNING = """\
## Running a sweep

- Evaluation runs in chunks padded to one shape (one compile per case), with a progress bar on a
  terminal and plain log lines otherwise. Writer threads (half the host's cores, 1 to 4, or
  {writers}) copy chunks to the host and write parquet while the device computes the
  next ones. Design i is the same point whatever the chunking, device count or process.
- Results: `chunks/part-NNNNNN.parquet` (written to a temporary name, fsynced, renamed) and a
  manifest (config, its hash, package versions, devices, seed, plan, start and end times). A
  finished folder is never overwritten; `--resume` computes only missing chunks and refuses a
  changed config.
- Every row carries `ok` and a `status` (placement reasons, `invalid_params`, `unstable_eval`,
  `rollout_*`); columns are named as in the code (plant fields, `lam_*`, `K_*`, `pole_error_*`,
  `ctrb_*`, `alpha_*`, `w0_*`, `zeta_*`, `coeffs_achieved_{axis}_{k}`, rollout metrics
  `rollout_status`, `t_complete`, `mse_pos`, `mse_att`, `max_path_dev`, `peak_*`, and at the MJX
  level `tau_peak`, `tau_peak_1..7`).
- `ul.load(folder)` returns the rows as a pandas DataFrame; `uavland_jax.sweep.load_summary(folder)`
  returns the maps (`.maps[name]`, one row per case and non-empty cell: bin edges, `n`, `ok_mean`,
  `<value>_mean/_min/_max/_count`) and the best designs (`.best`).
- {copy} chooses how a chunk reaches the host: `pinned` (the default on a GPU),
  `columns` (the default elsewhere) or `packed`; all give the same folder.
- Several devices: the design axis is sharded over all local devices. Several hosts: run on every
  node `uavland sweep CFG.toml --out /shared/dir --coordinator host0:1234 --num-processes N
  --process-id $RANK` (or `--distributed` under SLURM or Open MPI); process p takes chunks
  p, p + N, ... into the same folder.
- At scale, store a `[summary]` with `run.rows = false`: rows are bound by the host's parquet
  pipeline near 1e7 designs/s, a summary is not ([performance](performance.md#sweeps)).
"""


# --- reading the models ---------------------------------------------------------------------

def _config_module():
    sys.path.insert(0, str(ROOT))
    from uavland_jax.sweep import config

    return config


def field_comments(cls: type) -> dict[str, str]:
    """Comment lines written directly above each field of a class body (joined into one text)."""
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}
    comments: dict[int, str] = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
    out: dict[str, str] = {}
    body = ast.parse(source).body[0]
    for node in getattr(body, "body", []):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            lines = []
            line = node.lineno - 1
            while line in comments:
                lines.insert(0, comments[line])
                line -= 1
            if lines:
                out[node.target.id] = " ".join(lines)
    return out


def _unwrap(annotation: Any) -> tuple[Any, list[Any]]:
    """(bare type, metadata) of a possibly nested Annotated type."""
    meta: list[Any] = []
    while typing.get_origin(annotation) is Annotated:
        args = typing.get_args(annotation)
        annotation, meta = args[0], meta + list(args[1:])
    return annotation, meta


def _number(value: Any) -> str:
    """A bound as text; large powers of two as 2^k (e.g. the int64 range of `seed`)."""
    if isinstance(value, int) and abs(value) >= 1 << 16 and abs(value) & (abs(value) - 1) == 0:
        return ("-" if value < 0 else "") + f"2^{abs(value).bit_length() - 1}"
    return f"{value:g}" if isinstance(value, float) else f"{value}"


def _constraints(meta: list[Any], bare: Any = None) -> list[str]:
    out = []
    for m in meta:
        for attr, sym in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")):
            value = getattr(m, attr, None)
            if value is not None and type(m).__name__ in ("Ge", "Gt", "Le", "Lt"):
                out.append(f"{sym} {_number(value)}")
        if type(m).__name__ in ("MinLen", "MaxLen"):
            least = type(m).__name__ == "MinLen"
            n = m.min_length if least else m.max_length
            if bare is str:
                out.append("non-empty" if least and n == 1 else f"{'at least' if least else 'at most'} {n} characters")
            else:
                out.append(f"{'at least' if least else 'at most'} {n} entr{'y' if n == 1 else 'ies'}")
        for sub in getattr(m, "metadata", []) or []:
            out += _constraints([sub], bare)
    return out


def type_text(annotation: Any, models: dict[type, str], meta: list[Any] | None = None) -> str:
    """A short English name of a field type (the models' own names link to their tables)."""
    config = _config_module()
    if meta:
        annotation = Annotated[annotation, *meta]
    if annotation is config.ParamSpec:
        return "parameter value"
    if annotation is config.PoleEntry:
        return "pole"
    bare, meta = _unwrap(annotation)
    origin, args = typing.get_origin(bare), typing.get_args(bare)
    if origin is Literal:
        return "string" if all(isinstance(a, str) for a in args) else "literal"
    if origin in (Union, types.UnionType):
        parts = [type_text(a, models) for a in args if a is not type(None)]
        text = " or ".join(dict.fromkeys(parts))
        return text + (" (optional)" if type(None) in args else "")
    if origin is list:
        return f"list of {type_text(args[0], models)}"
    if origin is tuple:
        return "[" + ", ".join(type_text(a, models) for a in args) + "]"
    if origin is dict:
        return f"table of {type_text(args[1], models)}"
    if isinstance(bare, type) and bare in models:
        return f"table {models[bare]}"
    if isinstance(bare, type) and hasattr(bare, "model_fields"):
        return "table"
    names = {bool: "boolean", int: "integer", float: "number", str: "string"}
    if bare in names:
        text = names[bare]
        if any(type(m).__name__ == "AllowInfNan" for m in meta):
            text = "finite " + text
        return text
    return getattr(bare, "__name__", str(bare))


def allowed_text(annotation: Any, meta: list[Any]) -> str:
    """Allowed values: the literals (anywhere in the type) and numeric or length constraints."""
    config = _config_module()
    if annotation is config.ParamSpec:
        return "[a number, an expression or a table](#parameter-values)"
    if annotation is config.PoleEntry:
        return "[a number, an expression or a pair](#polescontroller)"
    bare, inner = _unwrap(annotation)
    literals: list[str] = []
    cons = _constraints(meta + inner, bare)

    def walk(t: Any, member: bool) -> None:
        # constraints of union members apply to the value itself; those of list, tuple or table
        # entries are left out (an entry's own type says enough); literals are listed from anywhere
        b, m = _unwrap(t)
        if member:
            cons.extend(c for c in _constraints(m, b) if c not in cons)
        if typing.get_origin(b) is Literal:
            literals.extend(json.dumps(a) for a in typing.get_args(b))
        union = typing.get_origin(b) in (Union, types.UnionType)
        for a in typing.get_args(b):
            if a is not type(None):
                walk(a, union)

    walk(bare, False)
    parts = []
    if literals:
        parts.append(", ".join(f"`{lit}`" for lit in dict.fromkeys(literals)))
    parts += dict.fromkeys(cons)
    return "; ".join(parts)


def toml_value(value: Any) -> str:
    """A Python default as TOML text."""
    if value is None:
        return "(none)"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, int | float):
        return f"{value}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{}" if not value else "{ " + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + " }"
    if hasattr(value, "model_dump"):
        return "(table)"
    return repr(value)


def default_of(field: Any) -> Any:
    from pydantic_core import PydanticUndefined

    if field.default_factory is not None:
        return field.default_factory()
    if field.default is PydanticUndefined:
        return "(required)"
    return field.default


def made_example(annotation: Any, default: Any) -> str | None:
    """An example value of a field from its type: another literal, the other boolean, ..."""
    bare, _ = _unwrap(annotation)
    args = [a for a in typing.get_args(bare) if a is not type(None)]
    if typing.get_origin(bare) in (Union, types.UnionType) and args:
        bare, _ = _unwrap(args[0])
    if typing.get_origin(bare) is Literal:
        options = [a for a in typing.get_args(bare) if a != default] or list(typing.get_args(bare))
        return json.dumps(options[0])
    if bare is bool:
        return "false" if default is True else "true"
    if isinstance(default, dict) or (isinstance(default, list) and not default):
        return None  # an empty table or list: the page's table examples show it filled
    if default not in (None, "(required)") and not hasattr(default, "model_dump"):
        return toml_value(default)
    return None


def check_example(annotation: Any, meta: list[Any], text: str, key: str) -> None:
    """Validate a per-key example against the field's type; raise naming the key."""
    import pydantic

    value = tomllib.loads(f"v = {text}")["v"]
    target = Annotated[annotation, *meta] if meta else annotation
    try:
        pydantic.TypeAdapter(target).validate_python(value)
    except pydantic.ValidationError as err:
        raise SystemExit(f"docs/gen_sweeps.py: example {key} = {text} is rejected by the code: {err}") from None


def model_table(cls: type, table: str, models: dict[type, str], descriptions: dict[str, str] | None = None,
                examples: dict[str, str] | None = None) -> list[str]:
    """Markdown table of every field of a model: key, type, default, allowed, description, example."""
    descriptions = DESCRIPTIONS if descriptions is None else descriptions
    examples = EXAMPLES if examples is None else examples
    comments = field_comments(cls)
    rows = ["| key | type | default | allowed | description | example |",
            "| --- | --- | --- | --- | --- | --- |"]
    for name, field in cls.model_fields.items():
        if name == "kind":
            continue
        key = f"{table}.{name}"
        desc = field.description or descriptions.get(key) or comments.get(name, "")
        default = default_of(field)
        example = examples.get(key) or made_example(field.annotation, default)
        if example is not None and not hasattr(default, "model_dump"):
            check_example(field.annotation, field.metadata, example, key)
        if hasattr(default, "model_dump"):
            shown = ""  # a sub-table: its own section lists its defaults
        else:
            shown = f"`{toml_value(default)}`"
            shown = "required" if default == "(required)" else "omitted" if default is None else shown
        cells = [
            f"`{name}`",
            type_text(field.annotation, models, field.metadata),
            shown,
            allowed_text(field.annotation, field.metadata),
            desc.replace("|", "\\|"),
            f"`{name} = {example}`" if example is not None else "",
        ]
        rows.append("| " + " | ".join(cells) + " |")
    return rows


def undocumented(config: Any) -> list[str]:
    """Keys of the models with no description anywhere (a test fails on any)."""
    out = []
    for tables, descriptions in ((_tables(config), DESCRIPTIONS), (_tune_tables(), _tune_descriptions())):
        for cls, table in tables:
            comments = field_comments(cls)
            for name, field in cls.model_fields.items():
                key = f"{table}.{name}"
                if name != "kind" and not (field.description or descriptions.get(key) or comments.get(name)):
                    out.append(f"[{table or 'top level'}] {name}")
    return out


def stale_descriptions(config: Any) -> list[str]:
    """Names in DESCRIPTIONS / EXAMPLES / TUNE_DESCRIPTIONS that are no field of the models."""
    keys = {f"{table}.{name}" for cls, table in _tables(config) for name in cls.model_fields}
    tune_keys = {f"{table}.{name}" for cls, table in _tune_tables() for name in cls.model_fields}
    return sorted(((set(DESCRIPTIONS) | set(EXAMPLES)) - keys) | (set(TUNE_DESCRIPTIONS) - tune_keys))


def _tables(config: Any) -> list[tuple[type, str]]:
    return [
        (config.SweepConfig, ""),
        (config.Sampling, "sampling"),
        (config.Run, "run"),
        (config.Summary, "summary"),
        (config.MapSpec, "summary.maps"),
        (config.BestSpec, "summary.best"),
    ]


# --- the tuning config (a generated section of docs/tuning.md) ----------------------------------

TUNING_PAGE = ROOT / "docs" / "tuning.md"
TUNE_BEGIN = "<!-- config keys: generated by python docs/gen_sweeps.py from uavland_jax/tuning/config.py -->"
TUNE_END = "<!-- end of the generated config keys -->"

# Curated descriptions of the tuning keys by "table.key"; a key not named here takes the comment of
# its line in the layout of `uavland_jax/tuning/config.py`'s module docstring, or the comment above
# its field.
TUNE_DESCRIPTIONS: dict[str, str] = {
    ".name": "Name of the run (default output folder `results/<name>`).",
    ".controller": "The controller whose poles are tuned.",
    ".model": "Linear model the gains are designed on ([models](models.md)).",
    ".seed": "Seed of the random starts and the screen.",
    ".plant": "Plant fields overriding `Plant.ardrone()`: the nominal plant. A field given as a sweep "
              "spec (`values`, `linspace`, `logspace`, `uniform`, `log_uniform`) makes a design space "
              "whose every point tunes its own poles ([design spaces](#tuning-a-design-space)).",
    ".sampling": "Draws of the random axes of a design space: `[sampling]`.",
    ".environment": "Deck, wind, limits and sensing, flown once per Monte Carlo seed "
                    "([robust tuning](#robust-tuning-in-an-environment)); omitted: the laboratory.",
    "sampling.n": "Draws of the random axes, each met by every grid point (0: no random axes).",
    "sampling.method": "How the random axes are drawn: `uniform`, `sobol` or `lhs`.",
    "objective.risk": "Over the Monte Carlo seeds of a plant: `mean`, `mean_cvar` (mean + cvar_weight "
                      "CVaR), `cvar`, or `landing`: the soft probability of failing `[criterion]` "
                      "([tuning for landing](#tuning-for-landing)).",
    "objective.landing_temperature": "Relative width of the soft indicators of the landing probability "
                                     "(smaller: closer to the hard criterion, flatter gradient).",
    "objective.tracking_weight": "With `landing`: weight of the tracking objective added per seed.",
    ".criterion": "Limits of a successful landing, as in envelope configs; the fresh re-evaluation "
                  "judges every design by them, `risk = \"landing\"` tunes for them "
                  "([tuning for landing](#tuning-for-landing)); omitted: landing = completing.",
    "objective.cvar_alpha": "CVaR level: the mean of the worst 1 - alpha of the seeds.",
    "objective.cvar_weight": "Weight of the CVaR in `mean_cvar`.",
    "objective.augment": "Controller additions flown in the environment (base-motion compensation, "
                         "disturbance observer).",
    ".scenario": "The Section IV experiment: `[scenario]`.",
    ".poles": "The pole parametrisation: `[poles]`.",
    ".objective": "The smooth objective: `[objective]`.",
    ".robust": "Robust tuning over sampled plants: `[robust]`.",
    ".optimizer": "The optimiser and the start strategy: `[optimizer]`.",
    ".eval": "The fresh re-evaluation of the paper's and the tuned poles: `[eval]`.",
    "scenario.tol": "Switching and settle radius [m].",
    "scenario.r0": "Initial CM position [m]; omitted: the default scenario's.",
    "scenario.setpoints": "Set-points [m], each sent when the previous one is reached; omitted: the "
                          "default sequence.",
    "scenario.euler0_deg": "Initial UAV attitude (phi, theta, psi) [deg]; nonzero excites the "
                           "rotational modes (needed to tune decoupling's rotational poles).",
    "poles.axes": "Tuned axes; the others keep the paper's poles. Omitted: all.",
    "poles.tie_xy": "x and y share their poles.",
    "poles.pair_form": "How a complex pair is parametrised: (w0, zeta) or (sigma, omega).",
    "poles.sigma": "Decay bounds of real poles [1/s] (lo is the minimum decay).",
    "poles.w0": "Frequency bounds of a pair [rad/s].",
    "poles.zeta": "Damping bounds of a pair.",
    "poles.omega": "Imaginary-part bounds of a pair [rad/s] (`sigma_omega` form).",
    "poles.layout": "Per axis, the slot kinds (`real` or `pair`); default the paper's.",
    "objective.segment_time": "Time per set-point of the fixed schedule the gradient sees [s].",
    "objective.dt": "RK4 step of the differentiable rollout [s] (at most segment_time / 10).",
    "objective.settle_width": "Width of the soft indicator of being outside the switching radius [m].",
    "objective.beta": "Sharpness of the smooth peaks (of the acceleration per m/s^2, the tilt per deg, "
                      "the torque command per 0.1 N m).",
    "objective.combine": "How the weighted metrics combine: a sum or a smooth max.",
    "objective.combine_beta": "Sharpness of the smooth max over metrics.",
    "objective.reduce": "How the objective is reduced over robust plants: mean or smooth max.",
    "objective.reduce_beta": "Sharpness of the smooth max over plants.",
    "objective.fail_penalty": "Added for a diverging design.",
    "objective.remat": "Checkpoint each segment's scan: memory O(segments + steps per segment) "
                       "instead of O(steps).",
    "objective.weights": "Weight per metric (0 leaves it out): `[objective.weights]`.",
    "objective.scales": "Scale per metric (the objective uses metric / scale): `[objective.scales]`.",
    "robust.n": "Plants sampled around the nominal one (1: the nominal only).",
    "robust.spread": "Relative +- spread per Plant field of the sampled plants.",
    "optimizer.name": "Adam or L-BFGS (optax).",
    "optimizer.learning_rate": "Step size.",
    "optimizer.clip_norm": "Gradient clipping by global norm.",
    "optimizer.iters": "Iterations per start.",
    "optimizer.starts": "Starts run at once (vmapped).",
    "optimizer.include_paper": "Start 0 is the paper's poles.",
    "optimizer.patience": "Iterations without a relative improvement of `min_delta` before a start "
                          "stops.",
    "optimizer.min_delta": "Relative improvement of the best value that resets the stall count.",
    "optimizer.max_consecutive_errors": "Non-finite gradients tolerated in a row "
                                      "(`optax.apply_if_finite`) before a start stops.",
    "optimizer.strategy": "`screen`: a Sobol' screen of the pole box, then refine the best points; "
                          "`starts`: the paper's poles and random starts.",
    "optimizer.screen_fraction": "Share of the starts x iters rollouts spent on the screen.",
    "optimizer.screen_sampler": "Points of the screen.",
    "eval.dt": "Step of the fresh event-based rollout (hinge level) [s].",
    "eval.timeout": "Timeout per segment of the fresh rollout [s].",
    "eval.mjx": "Also fly the paper's and the tuned poles on the full arm system (slow on a CPU).",
    "eval.mjx_t_max": "MJX horizon [s]; 0: the scenario's.",
}


def _tune_module():
    sys.path.insert(0, str(ROOT))
    from uavland_jax.tuning import config

    return config


def _tune_tables() -> list[tuple[type, str]]:
    """(model, table) of the tuning config, found by walking TuneConfig's sub-models."""
    tune = _tune_module()
    out: list[tuple[type, str]] = []

    def walk(cls: type, table: str) -> None:
        out.append((cls, table))
        for name, field in cls.model_fields.items():
            sub = field.annotation
            if isinstance(sub, type) and hasattr(sub, "model_fields"):
                walk(sub, f"{table}.{name}".lstrip("."))

    walk(tune.TuneConfig, "")
    return out


def _tune_descriptions() -> dict[str, str]:
    """TUNE_DESCRIPTIONS, then the comments of the module docstring's layout (`key = ...  # text`)."""
    doc = _tune_module().__doc__ or ""
    found: dict[str, str] = {}
    table = ""
    for line in doc.splitlines():
        head = re.match(r"\s*\[([\w.]+)\]", line)
        if head:
            table = head.group(1)
        item = re.match(r"\s*(\w+)\s*=\s*[^#]*#\s*(.+)$", line)
        if item and not head:
            found.setdefault(f"{table}.{item.group(1)}", item.group(2).strip())
    # the per-metric tables: one line per metric of the objective, with the default it replaces
    objective = sys.modules[_tune_module().__name__.replace("config", "objective")]
    for metric in objective.METRICS:
        what = METRIC_TEXT.get(metric, metric)
        found[f"objective.weights.{metric}"] = (
            f"Weight of {what}; omitted: {getattr(objective.Weights(), metric):g}.")
        found[f"objective.scales.{metric}"] = (
            f"Scale of {what}; omitted: {getattr(objective.Scales(), metric):g}.")
    return {**found, **TUNE_DESCRIPTIONS}


METRIC_TEXT = {
    "t_settle": "the soft time outside the settle ball [s]",
    "mse_pos": "the integrated position error [m^2]",
    "mse_att": "the integrated orientation error [deg^2]",
    "effort": "the commanded acceleration's integrated square [m^2/s^4]",
    "peak_acc": "the peak commanded acceleration [m/s^2]",
    "peak_dtau": "the peak attitude torque command [N m]",
    "peak_tilt": "the peak tilt [deg]",
    "path_dev": "the smooth maximum path deviation [m]",
}


def render_tuning_keys() -> str:
    """The generated section of docs/tuning.md: one table per table of the tuning config."""
    tables = _tune_tables()
    descriptions = _tune_descriptions()
    out = [TUNE_BEGIN, ""]
    for cls, table in tables:
        out += [f"### {'[' + table + ']' if table else 'Top-level keys'}", ""]
        out += model_table(cls, table, {}, descriptions, {}) + [""]
    out += [TUNE_END]
    return "\n".join(out)


def tuning_page() -> str:
    """docs/tuning.md with its generated section replaced by what the code gives."""
    text = TUNING_PAGE.read_text()
    if TUNE_BEGIN not in text or TUNE_END not in text:
        raise SystemExit(f"docs/tuning.md: expected the markers {TUNE_BEGIN!r} and {TUNE_END!r}")
    head, rest = text.split(TUNE_BEGIN, 1)
    tail = rest.split(TUNE_END, 1)[1]
    return head + render_tuning_keys() + tail


def _example_block(name: str) -> list[str]:
    _config_module()
    from uavland_jax import sweep  # the public parse (where it lives inside the package may move)

    text = TABLE_EXAMPLES[name]
    try:
        sweep.parse(tomllib.loads(text), f"docs/gen_sweeps.py example {name!r}")
    except sweep.ConfigError as err:
        raise SystemExit(str(err)) from None
    return ["```toml", text.rstrip("\n"), "```"]


def _plant_rows() -> list[str]:
    from uavland_jax.plant import _RANGES, Plant, field_names

    doc = inspect.getdoc(Plant) or ""
    meaning = {}
    for line in doc.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[0] in field_names():
            meaning[cells[0]] = (cells[2], cells[3])
    ardrone = Plant.ardrone()
    rows = ["| field | unit | meaning | range | AR.Drone default |", "| --- | --- | --- | --- | --- |"]
    for name in field_names():
        low, high, inclusive = _RANGES.get(name, (float("-inf"), float("inf"), True))
        bracket = "[" if inclusive else "("
        unit, text = meaning.get(name, ("", ""))
        rows.append(f"| `{name}` | {unit} | {text} | {bracket}{low:g}, {high:g}] | {float(getattr(ardrone, name)):g} |")
    return rows


def _spec_rows(config: Any) -> list[str]:
    rows = ["| form | kind | meaning | example |", "| --- | --- | --- | --- |"]
    rows.append("| a number | fixed | the value | `m = 0.48` |")
    rows.append("| a string | expression | an arithmetic expression of other parameters "
                "| `k_theta = \"2 * m * g * l\"` |")
    examples = {
        "values": "l = { values = [0.03, 0.06, 0.12] }",
        "linspace": "l = { linspace = [0.02, 0.2, 10] }",
        "logspace": "m = { logspace = [0.1, 10.0, 5] }",
        "uniform": "l = { uniform = [0.02, 0.2] }",
        "log_uniform": "m = { log_uniform = [0.2, 2.0] }",
        "expr": "J_yy = { expr = \"0.007 * m / 0.48\" }",
    }
    for cls in (config.Values, config.Linspace, config.Logspace, config.Uniform, config.LogUniform, config.Expr):
        kind = cls.model_fields["kind"].default
        kind_of = "grid" if kind in config.GRID_KINDS else "random" if kind in config.RANDOM_KINDS else "expression"
        fields = [n for n in cls.model_fields if n not in ("kind",)]
        form = "{ " + ", ".join(f"{n} = ..." for n in fields) + " }"
        doc = (inspect.getdoc(cls) or "").split("\n")[0]
        rows.append(f"| `{form}` | {kind_of} | {doc} | `{examples.get(kind, '')}` |")
    return rows


def _example_configs(config: Any) -> list[str]:
    rows = ["| file | what |", "| --- | --- |"]
    for path in sorted((ROOT / "sweeps").glob("*.toml")):
        try:
            data = tomllib.loads(path.read_text())
            if isinstance(data.get("environment"), dict):  # its `file` is relative to the config
                data["environment"] = {"base_dir": str(path.parent), **data["environment"]}
            config.SweepConfig.model_validate(data)
        except Exception:  # not a sweep config (e.g. a tuning config): listed where it belongs
            continue
        lead = []
        for line in path.read_text().splitlines():
            if not line.startswith("#"):
                break
            lead.append(line.lstrip("#").strip())
        what = " ".join(lead) or data.get("description", "")
        rows.append(f"| `sweeps/{path.name}` | {what.replace('|', '/')} |")
    return rows


def render() -> str:
    config = _config_module()
    models = {
        config.Sampling: "[`[sampling]`](#sampling)",
        config.Run: "[`[run]`](#run)",
        config.Summary: "[`[summary]`](#summary)",
        config.MapSpec: "[`[[summary.maps]]`](#summarymaps)",
        config.BestSpec: "[`[summary.best]`](#summarybest)",
        config.EnvironmentTable: "[`[environment]`](#environment)",
    }
    stale = stale_descriptions(config)
    if stale:
        raise SystemExit(f"docs/gen_sweeps.py: DESCRIPTIONS/EXAMPLES name keys the models lack: {stale}")
    out: list[str] = [INTRO]
    out += ["## Top-level keys", ""]
    out += model_table(config.SweepConfig, "", models)
    out += ["", "A config's rows per design are the product of `controllers`, `models` and `levels`.", ""]
    out += _example_block("top") + [""]
    out += ["## [sampling]", "", (inspect.getdoc(config.Sampling) or "").split("\n")[0], ""]
    out += model_table(config.Sampling, "sampling", models) + [""]
    out += ["Grids are Cartesian products of their axes (a zip group counts once); random "
            "parameters take `n` points. A config may mix both: every grid point gets the same "
            "`n` random samples.", ""]
    out += ["## [run]", "", (inspect.getdoc(config.Run) or "").split("\n")[0], ""]
    out += model_table(config.Run, "run", models) + [""]
    out += _example_block("run") + [""]
    out += ["## Parameter tables", ""]
    out += ["`[plant]` and `[eval_plant]` take Plant fields; `[params]` takes free names (identifiers "
            "that are no Plant field and no function name); `[scenario]` takes "
            + ", ".join(f"`{p}`" for p in config.SCENARIO_PARAMS)
            + " (the rollout levels only: per-segment timeout [s], switching radius [m], a factor on "
            "the default set-point moves, and the initial UAV attitude [deg]). Every entry is a "
            "[parameter value](#parameter-values). A value outside a field's range is rejected "
            "before the sweep runs.", ""]
    out += _plant_rows() + [""]
    out += _example_block("params") + [""]
    out += ["### Parameter values", ""]
    out += _spec_rows(config) + [""]
    out += ["Grid kinds take an optional `zip = \"group\"`: parameters of one zip group advance "
            "together (equal lengths) instead of forming a product. Expressions use numbers, "
            "parameter names (every Plant field, with its default when not set), `+ - * / **` and "
            "the functions " + ", ".join(f"`{f}`" for f in config.FUNCTIONS) + ".", ""]
    out += ["## [poles.CONTROLLER]", ""]
    out += ["Per controller and axis, a list of poles in the order of `controllers.design`; an "
            "axis not given keeps the paper's poles. An entry is a number, an expression string, "
            "`{ re = ..., im = ... }` (the pair re +- i im, im > 0) or `{ w0 = ..., zeta = ... }` "
            "(the pair -zeta w0 +- i w0 sqrt(1 - zeta^2); zeta >= 1 gives two real poles); a pair "
            "fills two slots. Fixed poles must be stable.", ""]
    rows = ["| controller | axis | poles | the paper's poles (Section IV) |", "| --- | --- | --- | --- |"]
    for controller, axes in config.POLE_COUNTS.items():
        for axis, n in axes.items():
            paper = config.PAPER_POLES[controller][axis]
            text = ", ".join(
                f"{p['re']:g} +- {p['im']:g}i" if isinstance(p, dict) else f"{p:g}" for p in paper
            )
            rows.append(f"| `{controller}` | `{axis}` | {n} | {text} |")
    out += rows + [""]
    out += _example_block("poles") + [""]
    out += ["## [summary]", "", (inspect.getdoc(config.Summary) or "").replace("\n", " "), ""]
    out += model_table(config.Summary, "summary", models) + [""]
    map_doc = (inspect.getdoc(config.MapSpec) or "").replace("\n\n", "\n").replace("\n", " ")
    out += ["### [[summary.maps]]", "", map_doc, ""]
    out += model_table(config.MapSpec, "summary.maps", models) + [""]
    out += ["### [summary.best]", "", (inspect.getdoc(config.BestSpec) or "").split("\n")[0], ""]
    out += model_table(config.BestSpec, "summary.best", models) + [""]
    out += _example_block("summary") + [""]
    out += ["Each chunk writes its partial maps (`summary/part-*.parquet`) and best rows "
            "(`best/part-*.parquet`); `load_summary` merges them. Designs outside an axis range "
            "fall in no cell; padding never counts. Result columns named by a summary are checked "
            "against the sweep's outputs before the results folder is made.", ""]
    out += _environment_section(config)
    # the execution settings a config may carry, else only their environment variables
    run_keys = config.Run.model_fields
    writers = ("`[run] writers` or `$UAVLAND_SWEEP_WRITERS`, which overrides it" if "writers" in run_keys
               else "`$UAVLAND_SWEEP_WRITERS`")
    copy = ("`[run] host_copy` (or `$UAVLAND_SWEEP_COPY`, which overrides it)" if "host_copy" in run_keys
            else "`$UAVLAND_SWEEP_COPY`")
    out += [RUNNING.replace("{writers}", writers).replace("{copy}", copy)]
    out += ["## Example configs", ""]
    out += _example_configs(config) + [""]
    text = "\n".join(out)
    return re.sub(r"\n{3,}", "\n\n", text).rstrip("\n") + "\n"


def _environment_section(config: Any) -> list[str]:
    """`[environment]`: its own keys, the sweepable fields and the columns (`levels.environment`)."""
    from uavland_jax.sweep.levels import environment as level

    out = ["## [environment]", ""]
    out += ["Optional. The rollout levels (`hinge`, `mjx`) fly every design in this environment "
            "(deck motion, wind, actuator limits, sensing: [environment](environment.md)), `seeds` "
            "times, and store per design the aggregates over the seeds. Without it the rows are those "
            "of the laboratory, as before the table existed (same columns, same config hash). A config "
            "with `[environment]` needs one of the two levels.", ""]
    out += ["| key | type | default | description |", "| --- | --- | --- | --- |",
            "| `file` | string | omitted | An environment file (a TOML file holding one `[environment]` "
            "table, `environments/*.toml`), relative to the config's folder; the inline keys are "
            "merged over its table. The hash covers its content, not its name. |",
            f"| `seeds` | integer | `{config.EnvironmentTable.model_fields['seeds'].default}` | Monte "
            "Carlo repetitions per design: the environment's `seed` + 0, 1, ..., `seeds` - 1, the same "
            "realisations for every design (common random numbers). |",
            "| `augment` | string | `\"as printed\"` | Controller additions: "
            + ", ".join(f"`\"{a}\"`" for a in config.AUGMENT_NAMES)
            + " (base-motion compensation, disturbance observer; `hinge_level.Augment`). |",
            "| any other key | | | A key of the environment table ([environment](environment.md)): "
            "`seed`, `description`, `[environment.deck]`, `.wind`, `.limits`, `.sensing`. |", ""]
    out += ["A number of the environment table may instead be a grid or random [parameter "
            "value](#parameter-values) (not an expression): a sweep axis like a Plant field, stored "
            "as the column `env_` + its path with `_` for `.` (`wind.speed` -> `env_wind_speed`), "
            "usable in `zip` groups, `[summary]` maps and expressions. The fields that can be swept "
            "(the rest sets the program's structure):", ""]
    out += [", ".join(f"`{a}`" for a in config.ENV_AXES) + ".", ""]
    out += ["Each end of each axis is checked like a fixed value (ranges, types) before the sweep "
            "runs. Without `limits.thrust` the thrust range is [0, 2 m g] of each design's UAV.", ""]
    out += ["Columns of the hinge level in an environment, over the seeds of a design: "
            "`rollout_status` (the worst), `landed` (fraction of seeds that completed), `segments` "
            "(the fewest), `t_complete` (mean over the seeds that completed) and `t_complete_worst` "
            "(the latest; NaN unless every seed completed), and a mean `M` and a largest `M_worst` "
            "for every M of " + ", ".join(f"`{m}`" for m in level.FLOAT_METRICS)
            + ". A row is `ok` only when every seed completed.", ""]
    out += _mjx_environment_text()
    out += _example_block("environment") + [""]
    return out


MJX_ENVIRONMENT_COST = (
    "Cost on the CPU, measured on a 2-core x86 CPU, jax 0.10.2, while other jobs loaded the machine "
    "(a quiet machine is faster): `uavland sweep sweeps/paper_moderate_mjx.toml --out DIR` (the three "
    "controllers x 2 seeds: 6 rollouts of 2000 ticks) took 151 s wall, 145 s of CPU, from a cold "
    "compile cache, and 42 s with the programs in the persistent compile cache (`~/.cache/uavland_jax/"
    "xla`): compiling the MJX program is ~110 s of it, once per sweep. `python benchmarks/"
    "bench_sweep_environment.py --designs 2 --timeout 0.25` times one chunk (2 designs, 1 s horizon) "
    "after compilation: 944 ticks/s per configuration in the environment (2 seeds, 4.2 s per chunk) "
    "against 3,734 ticks/s on the fixed base without it (0.54 s), the environment's MJX program "
    "compiling in 154 s against 73 s; on a GPU the same script times vmapped batches (its docstring "
    "has the command).")


def _mjx_environment_text() -> list[str]:
    """The mjx level in an environment (`levels.mjx_environment`): what it flies, its own columns, its cost."""
    from uavland_jax.sweep.levels import mjx_environment as mjx_env

    out = ["The `mjx` level flies the same environments (the same `env_*` axes and seeds: common random "
           "numbers with the hinge level and across controllers) on the arm + hinge + UAV system in MJX: "
           "the episode of `uavland paper --environment FILE --level mjx` (the arm on the "
           "prescribed-motion deck, wind as a force on the UAV, the limits as actuator ranges, sensing), "
           "with `augment` as the torque law's base-motion compensation and the observer's feed-forward. "
           "Its rows have the hinge level's columns above, with the same names and aggregates, and a mean "
           "`M` and a largest `M_worst` over the seeds for every M of "
           + ", ".join(f"`{m}`" for m in mjx_env.MJX_METRICS)
           + " (joint torques, joint-torque saturation and excess, the excursion beyond each joint's "
           "position range [rad], how far the base strays from the deck within a tick [m]), "
           "`joint_status` (the worst over the seeds: 1 a joint left its range, 2 a joint was outside "
           "it from the start, as the home posture's joint 2 is, 0 in range) and `joint_left` (the "
           "fraction of seeds in which a joint left its range). The joint position limits are "
           "monitored, not enforced: `ok` is, as at the hinge level, every seed completed. The MJX "
           "episode starts upright, so an initial attitude in `[scenario]` (`phi0_deg`, `theta0_deg`, "
           "`psi0_deg`) is rejected with the mjx level. One program compiles per sweep (the chunk's "
           "designs x seeds, the horizon, deck or not, observer or not), shared by every controller; it "
           "runs the configurations one after another on the CPU and vmapped on a GPU.", ""]
    out += [MJX_ENVIRONMENT_COST, ""]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if a generated page is not up to date")
    args = ap.parse_args(argv)
    pages = {PAGE: render(), TUNING_PAGE: tuning_page()}
    stale = [p for p, text in pages.items() if p.read_text() != text]
    if args.check:
        for p in stale:
            print(f"{p.relative_to(ROOT)} is out of date: run python docs/gen_sweeps.py", file=sys.stderr)
        return 1 if stale else 0
    for p, text in pages.items():
        p.write_text(text)
        print(f"wrote {p.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
