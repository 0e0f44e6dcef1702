"""The `uavland` command line: thin commands that parse, call one library function and write.

Each subcommand lives in this file as a small function; the work is done in the library. An
error a user can cause (a bad config, option or file, a damaged results folder, a full disk)
ends with one `error: ...` line and a non-zero exit; `uavland --debug COMMAND ...` shows the
traceback instead. Output folders are never overwritten silently (`ensure_output`).
"""

from __future__ import annotations

import fnmatch
import functools
import os
from pathlib import Path

import typer

from uavland_jax import runtime
from uavland_jax.tomlfile import read_toml

app = typer.Typer(add_completion=False, no_args_is_help=True, help=__doc__)

CACHE_ENV = "UAVLAND_COMPILE_CACHE"
_DEBUG = {"on": False}  # `--debug`: let exceptions through with their traceback

# Exit codes: 2 a bad config, option or input; 1 a failure of the environment (a disk, a
# permission) or an internal error; 130 interrupted.
EXIT_USAGE, EXIT_FAILURE = 2, 1


def _fail(message: str, code: int = EXIT_USAGE) -> typer.Exit:
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(code)


def guarded(fn):
    """Run a command so that every error ends with one message and a non-zero exit (`--debug`:
    the traceback). User errors (ValueError and its subclasses: ConfigError, ResultsError,
    LimitError, ReportError, bad TOML or text) exit 2; OSError (disk full, permissions) 1; any
    other exception is an internal error, exit 1, with a hint to rerun with --debug."""
    @functools.wraps(fn)
    def run(*args, **kwargs):
        if _DEBUG["on"]:
            return fn(*args, **kwargs)
        try:
            return fn(*args, **kwargs)
        except (typer.Exit, typer.Abort, SystemExit):
            raise
        except typer.BadParameter as err:  # one line, not click's wrapped box
            hint = err.param_hint if isinstance(err.param_hint, str) else ""
            raise _fail(f"{hint}: {err.message}" if hint else err.message) from None
        except KeyboardInterrupt:
            raise _fail("interrupted", 130) from None
        except OSError as err:
            where = f" ({err.filename})" if getattr(err, "filename", None) else ""
            raise _fail(f"{err.strerror or err}{where}", EXIT_FAILURE) from None
        except (ValueError, RecursionError, MemoryError) as err:
            text = str(err) or type(err).__name__
            if isinstance(err, RecursionError):
                text = "input nested too deeply"
            elif isinstance(err, MemoryError):
                text = "out of memory; expected a smaller config or option (see `uavland sweep --dry-run`)"
            raise _fail(text) from None
        except Exception as err:  # noqa: BLE001 -- the boundary: a bug, said in one line
            raise _fail(f"internal error {type(err).__name__}: {err} (rerun with `uavland --debug ...` "
                        f"for the traceback)", EXIT_FAILURE) from None
    return run


def out_path(out: str | None, option: str = "--out") -> str | None:
    """An --out value: None (the default) or a non-empty path; `--out ""` is an error."""
    if out is not None and not out.strip():
        raise _fail(f"{option}: expected a path, found an empty string")
    return out


# The names each command writes into its folder; a folder holding only these (or nothing) is its
# own output and is rewritten; any other file makes the command refuse unless --force.
OWN_FILES = {
    "report": ("index.html", "*.png"),
    "paper": ("comparison.md", "comparison.parquet", "timeseries.parquet", "fig_*.png"),
    "envelope": ("manifest.json", "cells.parquet", "compare.parquet", "rows.parquet", "worst.parquet",
                 "animation*.gif", "animation*.mp4"),
}


def ensure_output(folder: str | os.PathLike, command: str, force: bool) -> None:
    """Refuse to write `command`'s files into a folder that holds other things (unless `force`)."""
    path = Path(folder)
    if path.exists() and not path.is_dir():
        raise _fail(f"--out {path}: expected a folder, found a file")
    if force or not path.exists():
        return
    others = sorted(p.name + ("/" if p.is_dir() else "") for p in path.iterdir()
                    if p.is_dir() or not any(fnmatch.fnmatchcase(p.name, pat) for pat in OWN_FILES[command]))
    if others:
        raise _fail(f"--out {path}: holds files that `uavland {command}` did not write ({others[:5]}); expected a "
                    f"new folder, one of its own outputs, or --force to write beside them (files of the same "
                    f"name are replaced)")
    if not os.access(path, os.W_OK):
        raise _fail(f"--out {path}: cannot write there (permission denied)", EXIT_FAILURE)


def default_cache_dir() -> str:
    """$UAVLAND_COMPILE_CACHE, else $XDG_CACHE_HOME/uavland_jax/xla (~/.cache/...)."""
    import os

    env = os.environ.get(CACHE_ENV, "").strip()
    if env:
        return env
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "uavland_jax", "xla")


@app.callback()
def _setup(
    compile_cache: str = typer.Option(None, "--compile-cache", metavar="DIR",
                                      help="JAX's persistent compilation cache folder (default: "
                                           "$UAVLAND_COMPILE_CACHE or ~/.cache/uavland_jax/xla)"),
    no_compile_cache: bool = typer.Option(False, "--no-compile-cache", help="compile everything afresh"),
    debug: bool = typer.Option(False, "--debug", help="show the Python traceback of an error"),
) -> None:
    """Every command: turn on JAX's persistent compilation cache (programs that took over a
    second to compile are stored on disk and reused by later runs: the fused Pallas design
    kernels compile for minutes on a GPU, the MJX programs for tens of seconds)."""
    _DEBUG["on"] = debug
    runtime.configure()  # float64 and the XLA CPU flag, whatever the package import did
    if no_compile_cache or (compile_cache is None and default_cache_dir() in ("0", "off", "none")):
        return
    import jax

    jax.config.update("jax_compilation_cache_dir", compile_cache or default_cache_dir())
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def _plant_from_options(plant_file: str | None, settings: list[str]):
    """Plant.ardrone() updated by a TOML file ([plant] table or top-level keys) and FIELD=VALUE."""
    import math

    from uavland_jax import Plant
    from uavland_jax.plant import field_names

    values: dict[str, float] = {}
    if plant_file is not None:
        if not plant_file.strip():
            raise _fail("--plant: expected a TOML file, found an empty string")
        data = read_toml(plant_file, "--plant")
        table = data.get("plant", data)
        if not isinstance(table, dict):
            raise _fail(f"--plant {plant_file}: expected a [plant] table of Plant fields, found {table!r}")
        for key, value in table.items():
            if key not in field_names():
                raise _fail(f"--plant {plant_file}: {key}: expected a Plant field {list(field_names())}, found {key!r}")
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(float(value)):
                raise _fail(f"--plant {plant_file}: {key}: expected a finite number, found {value!r}")
            values[key] = float(value)
    for item in settings:
        if "=" not in item:
            raise typer.BadParameter(f"expected FIELD=VALUE, found {item!r}", param_hint="--set")
        key, value = item.split("=", 1)
        try:
            values[key.strip()] = float(value)
        except ValueError:
            raise typer.BadParameter(f"{key}: expected a number, found {value!r}", param_hint="--set") from None
        if not math.isfinite(values[key.strip()]):
            raise typer.BadParameter(f"{key}: expected a finite number, found {value!r}", param_hint="--set")
    try:
        return Plant.ardrone(**values)
    except ValueError as err:
        raise typer.BadParameter(str(err)) from None


def check_poles(axis: str, values: list[complex], controller: str) -> str:
    """'' if `values` are poles a sweep config would accept for `controller`'s `axis` (its slot count,
    finite, real part < 0, complex ones in conjugate pairs), else what is wrong."""
    import math

    from uavland_jax.sweep.config import POLE_COUNTS

    counts = POLE_COUNTS[controller]
    if axis not in counts:
        return f"{controller}: expected an axis of {list(counts)}, found {axis!r}"
    if len(values) != counts[axis]:
        return f"{controller}.{axis}: expected {counts[axis]} poles, found {len(values)}"
    for v in values:
        if not (math.isfinite(v.real) and math.isfinite(v.imag)):
            return f"{controller}.{axis}: expected finite poles, found {v}"
        if v.real >= 0:
            return f"{controller}.{axis}: expected stable poles (real part < 0), found {v}"
    rest = sorted((v for v in values if v.imag != 0), key=lambda v: (v.real, abs(v.imag), v.imag))
    unpaired = [v for v in rest if not any(w == v.conjugate() for w in rest)]
    if unpaired or sum(v.imag > 0 for v in rest) != sum(v.imag < 0 for v in rest):
        bad = unpaired[0] if unpaired else rest[0]
        return (f"{controller}.{axis}: expected complex poles in conjugate pairs (a real gain needs them), "
                f"found {bad} without {bad.conjugate()}")
    return ""


def _poles_from_options(items: list[str], controllers: list[str]) -> dict:
    """--poles AXIS=v1,v2,... (complex as -3.5+9j) applied to every chosen controller; checked as a
    sweep config's poles are (`check_poles`)."""
    import jax.numpy as jnp

    poles: dict[str, list[complex]] = {}
    for item in items:
        if "=" not in item:
            raise typer.BadParameter(f"expected AXIS=v1,v2,..., found {item!r}", param_hint="--poles")
        axis, values = item.split("=", 1)
        try:
            poles[axis.strip()] = [complex(v.replace(" ", "")) for v in values.split(",")]
        except ValueError:
            raise typer.BadParameter(f"{axis}: expected numbers like -3 or -3.5+9j, found {values!r}",
                                     param_hint="--poles") from None
    for c in controllers:
        for axis, values in poles.items():
            problem = check_poles(axis, values, c)
            if problem:
                raise typer.BadParameter(problem, param_hint="--poles")
    return {c: {a: jnp.asarray(v) for a, v in poles.items()} for c in controllers} if poles else {}


@app.command()
@guarded
def design(
    controller: list[str] = typer.Option(None, "--controller", "-c",
                                         help="model_free, coupled or decoupling (repeatable; default all)"),
    model: str = typer.Option("paper", "--model", help="design on the 'paper' or the 'exact' linear model"),
    plant_file: str = typer.Option(None, "--plant", help="TOML with Plant fields (a [plant] table or top level)"),
    settings: list[str] = typer.Option([], "--set", help="override a Plant field, FIELD=VALUE (repeatable)"),
    poles: list[str] = typer.Option([], "--poles", help="AXIS=v1,v2,... e.g. x=-3.5+9j,-3.5-9j,-3,-4,-5,-5"),
    out: str = typer.Option(None, "--out", help="also write the gains and diagnostics to this parquet file"),
    force: bool = typer.Option(False, "--force", help="replace an existing --out file"),
) -> None:
    """Print the controller gains with their diagnostics (default: the paper's AR.Drone design)."""
    from uavland_jax.controllers import CONTROLLERS, design_table, format_design
    from uavland_jax.controllers import design as design_fn

    out = out_path(out)
    controllers = controller or list(CONTROLLERS)
    for c in controllers:
        if c not in CONTROLLERS:
            raise typer.BadParameter(f"expected one of {CONTROLLERS}, found {c!r}", param_hint="--controller")
    if model not in ("paper", "exact"):
        raise typer.BadParameter(f"expected 'paper' or 'exact', found {model!r}", param_hint="--model")
    if out is not None:
        target = Path(out)
        if target.is_dir():
            raise _fail(f"--out {target}: expected a file path (FILE.parquet), found a folder")
        if target.exists() and not force:
            raise _fail(f"--out {target}: the file exists; expected a new path, or --force to replace it")
        if not target.parent.is_dir():
            raise _fail(f"--out {target}: expected an existing folder {target.parent}, found none")
    plant = _plant_from_options(plant_file, settings)
    pole_sets = _poles_from_options(poles, controllers)
    try:
        for c in controllers:
            typer.echo(format_design(design_fn(plant, c, pole_sets.get(c), model)))
        if out:
            import io

            from uavland_jax.sweep.storage import atomic_write_bytes

            buf = io.BytesIO()
            design_table(plant, controllers, pole_sets, model).to_parquet(buf, index=False)
            atomic_write_bytes(Path(out), buf.getvalue())
            typer.echo(f"wrote {out}")
    except ValueError as err:
        raise typer.BadParameter(str(err)) from None


def _is_tuning_config(data: dict) -> bool:
    return "controller" in data or any(k in data for k in ("optimizer", "objective", "robust"))


@app.command()
@guarded
def sweep(
    config: str = typer.Argument(..., help="sweep config (TOML), see sweeps/ for examples"),
    out: str = typer.Option(None, "--out", help="results folder (default results/<name>)"),
    dry_run: bool = typer.Option(False, "--dry-run", help="print the plan and estimates only"),
    resume: bool = typer.Option(False, "--resume", help="compute only the chunks missing from --out (and "
                                                        "recompute damaged ones)"),
    distributed: bool = typer.Option(False, "--distributed", help="jax.distributed, ranks from the env"),
    coordinator: str = typer.Option(None, "--coordinator", help="host:port of process 0 (multi-host)"),
    num_processes: int = typer.Option(None, "--num-processes", help="number of processes (multi-host)"),
    process_id: int = typer.Option(None, "--process-id", help="this process's rank (multi-host)"),
) -> None:
    """Evaluate a sweep config into a parquet results folder (`uavland_jax.sweep.run`)."""
    from uavland_jax import sweep as sw
    from uavland_jax.sweep import distributed as dist
    from uavland_jax.sweep.validate import located

    out = out_path(out)
    data = read_toml(config, "sweep config")
    if _is_tuning_config(data) and "controllers" not in data:
        key = "controller" if "controller" in data else "[optimizer]/[objective]"
        raise _fail(f"{config}: this is a tuning config (it has {key}); run it with `uavland tune {config}` "
                    f"(a sweep config lists `controllers`, see sweeps/)")
    try:
        if distributed or coordinator is not None:
            dist.initialize(coordinator, num_processes, process_id)
        cfg = sw.parse(located(data, config), config)
        if dry_run:
            typer.echo(sw.dry_run(cfg))
            return
        sw.run(cfg, out or f"results/{cfg.name}", resume=resume)
    except sw.ConfigError as err:
        raise _fail(str(err)) from None


@app.command()
@guarded
def verify(
    results: str = typer.Argument(..., help="a sweep results folder"),
) -> None:
    """Check every file of a results folder against the manifest: footer record, rows, design range,
    sha256 and parquet page checksums. Exit 1 if any file is foreign, damaged or missing."""
    from uavland_jax.sweep.storage import verify as verify_folder

    problems, notes = verify_folder(results)
    for line in problems:
        typer.echo(f"damaged: {line}")
    for line in notes:
        typer.echo(line)
    if problems:
        typer.echo(f"{len(problems)} problem(s); `uavland sweep CONFIG --out {results} --resume` moves the damaged "
                   f"files to damaged/ and recomputes their chunks", err=True)
        raise typer.Exit(EXIT_FAILURE)
    typer.echo(f"ok: {results}")


@app.command()
@guarded
def paper(
    model: str = typer.Option("paper", "--model", help="design on the 'paper' or the 'exact' linear model"),
    out: str = typer.Option("reports/paper", "--out", help="output folder"),
    level: str = typer.Option("hinge", "--level", help="'hinge' (hinged UAV, pivot exact) or 'mjx' (arm + UAV)"),
    t_max: float = typer.Option(None, "--t-max", help="simulated horizon [s] (default: the scenario's, "
                                                      "segments x timeout); short for smoke tests"),
    force: bool = typer.Option(False, "--force", help="write into a folder holding other files"),
    environment: str = typer.Option(None, "--environment", metavar="FILE.toml",
                                    help="fly in the environment of a TOML file (deck motion, wind, limits, "
                                         "sensing; environments/*.toml), as printed and compensated (both levels)"),
) -> None:
    """Section IV: fly the three controllers; write the comparison table (md + parquet), the time
    series (parquet) and Fig. 6/8-10 style figures, at the MJX level also the joint torques."""
    from uavland_jax.experiment import format_table, write_paper_report
    from uavland_jax.limits import check_horizon
    from uavland_jax.rollout import Sim

    out = out_path(out)
    if model not in ("paper", "exact"):
        raise typer.BadParameter(f"expected 'paper' or 'exact', found {model!r}", param_hint="--model")
    if level not in ("hinge", "mjx"):
        raise typer.BadParameter(f"expected 'hinge' or 'mjx', found {level!r}", param_hint="--level")
    if t_max is not None and not (t_max > 0 and t_max < float("inf")):
        raise typer.BadParameter(f"expected a positive finite horizon in s, found {t_max!r}", param_hint="--t-max")
    if t_max is not None:
        check_horizon(t_max, Sim().dt, Sim().record_every)
    ensure_output(out, "paper", force)
    if environment is not None:  # --environment: uavland_jax.environment.paper
        from uavland_jax.environment.paper import format_environment_table, write_environment_report

        try:
            table = write_environment_report(out, environment, model=model, t_max=t_max, level=level)
        except (ValueError, OSError) as err:
            raise typer.BadParameter(str(err), param_hint="--environment") from None
        typer.echo(format_environment_table(table))
        typer.echo(f"wrote {out}")
        return
    typer.echo(format_table(write_paper_report(out, model=model, level=level, t_max=t_max)))
    typer.echo(f"wrote {out}")


@app.command()
@guarded
def report(
    results: str = typer.Argument(..., help="a sweep results folder and/or a `uavland paper` folder"),
    out: str = typer.Option(None, "--out", help="report folder (default RESULTS/report)"),
    x: str = typer.Option(None, "--x", help="swept column on the maps' x axis (default: from the data)"),
    y: str = typer.Option(None, "--y", help="swept column on the maps' y axis (default: from the data)"),
    color: str = typer.Option(None, "--color", help="metric column of the performance maps (default: from the data)"),
    filters: list[str] = typer.Option([], "--filter", help="a condition a row must satisfy, e.g. \"model == 'exact' "
                                                           "and l < 0.1\" (column names, numbers, strings, "
                                                           "comparisons, and/or/not, in [...]; repeatable)"),
    force: bool = typer.Option(False, "--force", help="write into a folder holding other files"),
) -> None:
    """Figures and an HTML page from stored results (`uavland_jax.report.write_report`); never recomputes."""
    from uavland_jax.expressions import parse_filter
    from uavland_jax.report import ReportError, Selection, write_report

    out = out_path(out)
    for f in filters:
        try:
            parse_filter(f)  # no code runs: the whitelisted grammar, checked before anything is read
        except ValueError as err:
            text = str(err)
            raise _fail(f"--{text}" if text.startswith("filter ") else f"--filter {f!r}: {text}") from None
    ensure_output(out if out is not None else Path(results) / "report", "report", force)
    try:
        page = write_report(results, out, Selection(x, y, color, tuple(filters)))
    except ReportError as err:
        raise _fail(str(err)) from None
    typer.echo(f"wrote {page}")


@app.command()
@guarded
def tune(
    config: str = typer.Argument(..., help="tuning config (TOML), see tunes/"),
    out: str = typer.Option(None, "--out", help="output folder (default results/<name>)"),
) -> None:
    """Tune the poles by gradients through the gains and rollouts (`uavland_jax.tuning.tune_config`)."""
    from uavland_jax.tuning import ConfigError, format_evaluation, load_config, tune_config

    out = out_path(out)
    try:
        cfg = load_config(config)
    except ConfigError as err:
        raise _fail(str(err)) from None
    folder = out or f"results/{cfg.name}"
    if cfg.swept():  # a design space: every point tunes its own poles, at once (`tuning.grid`)
        from uavland_jax.plots.tuned import write_tuned_maps
        from uavland_jax.tuning.grid import tune_grid_config

        tune_grid_config(cfg, folder, log=typer.echo)
        for path in write_tuned_maps(folder):
            typer.echo(f"wrote {path}")
        typer.echo(f"wrote {folder}")
        return
    typer.echo(format_evaluation(tune_config(cfg, folder, log=typer.echo)))
    typer.echo(f"wrote {folder}")


@app.command()
@guarded
def envelope(
    config: str = typer.Argument(None, help="envelope config (TOML), see sweeps/envelope_*.toml"),
    out: str = typer.Option(None, "--out", help="results folder (default results/<name>)"),
    report: str = typer.Option(None, "--report", help="where the HTML report goes (default <out>/report)"),
    no_report: bool = typer.Option(False, "--no-report", help="write the results only"),
    report_only: bool = typer.Option(False, "--report-only", help="draw the report from the stored results in "
                                                                   "--out; compute nothing"),
    force: bool = typer.Option(False, "--force", help="write into a folder holding other files"),
) -> None:
    """Operability envelopes: Monte Carlo landings over sea-state and wind grids, judged by a landing
    criterion and reduced per cell on the device (`uavland_jax.envelope.run_envelope`)."""
    import sys

    from uavland_jax.envelope import load_config as load_envelope_config
    from uavland_jax.envelope import run_envelope
    from uavland_jax.errors import ConfigError

    out = out_path(out)
    report = out_path(report, "--report")
    if report_only:
        if out is None:
            raise typer.BadParameter("expected --out RESULTS_DIR with --report-only", param_hint="--report-only")
    else:
        if config is None:
            raise typer.BadParameter("expected an envelope config (TOML)", param_hint="CONFIG")
        try:
            cfg = load_envelope_config(config)
        except ConfigError as err:
            raise _fail(str(err)) from None
        out = out or f"results/{cfg.name}"
        ensure_output(out, "envelope", force)
        run_envelope(cfg, out, base_dir=Path(config).parent, command="uavland " + " ".join(sys.argv[1:]),
                     log=typer.echo)
    if not no_report:
        from uavland_jax.report.envelope import write_envelope_report

        page = write_envelope_report(out, report or os.path.join(out, "report"), log=typer.echo)
        typer.echo(f"wrote {page}")


@app.command("envelope-animate")
@guarded
def envelope_animate(
    results: str = typer.Argument(..., help="an envelope results folder (uavland envelope --out)"),
    out: str = typer.Option(None, "--out", help="the animation, .gif or .mp4 (default RESULTS/animation.gif)"),
    case: str = typer.Option(None, "--case", help='"controller/variant" (default: report.worst[0], else the '
                                                  'case with the lowest success)'),
    cell: int = typer.Option(None, "--cell", help="cell index (default: the case's worst cell)"),
    seed: int = typer.Option(None, "--seed", help="seed (default: the first to fail by the cell's dominant reason)"),
    metric: str = typer.Option(None, "--metric", help="pick the seed with the largest value of this metric "
                                                      "(a Verdict field; needs output.rows)"),
    fps: float = typer.Option(20.0, "--fps", min=1.0),
    max_frames: int = typer.Option(200, "--max-frames", min=1),
    base_dir: str = typer.Option(".", "--base-dir", help="where the study's config was (recorded deck files)"),
) -> None:
    """The rollout behind a cell, re-flown at the MJX level and rendered with MuJoCo
    (`uavland_jax.envelope.animate`)."""
    from uavland_jax.envelope.animate import animate

    try:
        info = animate(results, out, case=case, cell=cell, seed=seed, metric=metric, fps=fps, max_frames=max_frames,
                       base_dir=base_dir)
    except (ValueError, RuntimeError) as err:
        raise _fail(str(err)) from None
    typer.echo(f"{info['case']}, cell {info['cell']}, seed {info['seed']} ({info['why']}), {info['level']}-level "
               f"study flown at the MJX level: {info['status']} at {info['t_end']:.2f} s, {info['frames']} frames")
    typer.echo(f"wrote {info['path']}")


def main() -> None:
    """Entry point of the `uavland` console script."""
    app()


if __name__ == "__main__":
    main()
