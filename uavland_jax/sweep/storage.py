"""The results folder of a sweep: a manifest and one parquet file per chunk, written atomically.

Layout::

    OUT/
      manifest.json            config, its hash, versions, devices, seed, start/end, chunk plan
      chunks/part-000000.parquet
      chunks/part-000001.parquet
      ...
      summary/part-000000.parquet  with a `[summary]`: the chunk's partial maps
      best/part-000000.parquet     with `[summary.best]`: the chunk's best rows
                                   (`run.rows = false`: no chunks/ folder)

A chunk file is written to a temporary name in the same folder, fsynced, renamed to its final
name (atomic on POSIX) and the folder fsynced: a killed sweep leaves only whole chunk files, and
`--resume` recomputes exactly the missing ones (a chunk is done when its file exists in every
folder of the plan's `folders`). The manifest is replaced the same way. Rows of a
chunk file are the chunk's designs for every case (controller x model x level), in that order.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import re
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from uavland_jax.sweep.config import ConfigError, SweepConfig

MANIFEST = "manifest.json"
CHUNKS = "chunks"
FORMAT = 1
_PART = re.compile(r"^part-(\d{6,})\.parquet$")


def part_name(chunk: int) -> str:
    """File name of chunk `chunk`."""
    return f"part-{chunk:06d}.parquet"


def now() -> str:
    """UTC time stamp, ISO 8601."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def versions() -> dict[str, str]:
    """Versions of the packages that shape the results."""
    out = {"python": platform.python_version()}
    for pkg in ("uavland-jax", "jax", "jaxlib", "numpy", "scipy", "pyarrow", "pandas", "pydantic"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write `data` to `path` through a temporary name, fsync, rename, fsync the folder."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def dictionary_columns(schema: pa.Schema) -> list[str]:
    """Columns given parquet's dictionary encoding: the categorical, small-integer and boolean ones.

    A float column (parameters, gains, diagnostics) is stored plain: a swept one is nearly all
    distinct values, so its dictionary page only fills up and falls back to plain encoding, and
    building it took about half the writing time of a chunk (README, "Sweeps at scale"). A float
    column that a config holds fixed is then ~5% of its raw size after snappy instead of a few bytes,
    which makes wide chunk files up to ~17% larger; narrow ones (`run.columns`) come out the same.
    """
    def small(t: pa.DataType) -> bool:
        return pa.types.is_dictionary(t) or pa.types.is_boolean(t) or (pa.types.is_integer(t) and t.bit_width <= 16)

    return [f.name for f in schema if small(f.type)]


def write_table(path: Path, table: pa.Table, compression: str = "snappy") -> None:
    """Write a parquet file atomically (temporary name, fsync, rename, fsync the folder)."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with open(tmp, "wb") as f:
        pq.write_table(table, f, compression=None if compression == "none" else compression,
                       use_dictionary=dictionary_columns(table.schema))
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def read_manifest(out: Path) -> dict[str, Any] | None:
    """The manifest of a results folder, or None if there is none."""
    path = Path(out) / MANIFEST
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise ConfigError(
            f"{path}: expected a sweep manifest (JSON), found an unreadable file ({err})"
        ) from None


def plan_folders(plan: dict[str, Any]) -> list[str]:
    """The per-chunk folders of a chunk plan (`runner.plan`; sweeps older than the key: chunks/)."""
    return list(plan.get("folders", [CHUNKS]))


def folders(out: Path) -> list[str]:
    """The per-chunk folders of a results folder (`plan_folders` of its manifest's plan)."""
    return plan_folders((read_manifest(Path(out)) or {}).get("plan", {}))


def done_chunks(out: Path) -> set[int]:
    """Chunk numbers whose files are complete (present under their final names in every folder)."""
    done: set[int] | None = None
    for name in folders(out):
        folder = Path(out) / name
        here = ({int(m.group(1)) for p in folder.iterdir() if (m := _PART.match(p.name))}
                if folder.exists() else set())
        done = here if done is None else done & here
    return done or set()


def clean_temporaries(out: Path) -> int:
    """Remove partial chunk files of this host's killed runs; returns how many were removed."""
    n = 0
    for name in folders(out):
        n += _clean(Path(out) / name)
    return n


def _clean(folder: Path) -> int:
    if not folder.exists():
        return 0
    n = 0
    for p in folder.iterdir():
        if p.name.startswith(".") and ".tmp-" in p.name:
            p.unlink(missing_ok=True)
            n += 1
    return n


def new_manifest(config: SweepConfig, plan: dict[str, Any], devices: dict[str, Any]) -> dict[str, Any]:
    """The manifest of a sweep that starts now."""
    return {
        "format": FORMAT,
        "name": config.name,
        "config": config.canonical(),
        "config_hash": config.hash(),
        "seed": config.seed,
        "plan": plan,
        "versions": versions(),
        "devices": devices,
        "started": now(),
        "runs": [],
        "finished": None,
        "complete": False,
    }


def write_manifest(out: Path, manifest: dict[str, Any]) -> None:
    """Replace the manifest atomically."""
    atomic_write_bytes(Path(out) / MANIFEST, (json.dumps(manifest, indent=2, sort_keys=True) + "\n").encode())


def prepare(out: Path, config: SweepConfig, plan: dict[str, Any], devices: dict[str, Any],
            resume: bool) -> tuple[dict[str, Any], set[int]]:
    """Open a results folder for a run (process 0); return its manifest and the chunks done.

    A new or empty folder gets a fresh manifest. A folder with a manifest is refused unless
    `resume`, and then only for the same config (hash) and chunk plan. Never overwrites results.
    """
    out = Path(out)
    manifest = read_manifest(out)
    if manifest is None:
        if out.exists() and any(out.iterdir()):
            raise ConfigError(
                f"--out {out}: expected a new or empty folder or a sweep results folder, found other files "
                f"({sorted(p.name for p in out.iterdir())[:5]}); refusing to write there"
            )
        out.mkdir(parents=True, exist_ok=True)
        for name in plan_folders(plan):
            (out / name).mkdir(exist_ok=True)
        manifest = new_manifest(config, plan, devices)
        write_manifest(out, manifest)
        return manifest, set()
    if manifest.get("config_hash") != config.hash():
        raise ConfigError(
            f"--out {out}: holds results of a different config "
            f"(hash {str(manifest.get('config_hash'))[:12]}, "
            f"this config {config.hash()[:12]}); expected the same config to resume, or use a new --out"
        )
    if manifest.get("plan", {}).get("chunks") != plan["chunks"]:
        raise ConfigError(f"--out {out}: chunk plan {manifest.get('plan')} differs from this run's {plan}")
    if not resume:
        state = "complete" if manifest.get("complete") else "incomplete"
        raise ConfigError(
            f"--out {out}: already holds {state} results of this sweep; expected --resume to finish "
            f"missing chunks, or a new --out (results are never overwritten)"
        )
    for name in plan_folders(plan):
        (out / name).mkdir(exist_ok=True)
    return manifest, done_chunks(out)


def attach(out: Path, config: SweepConfig) -> set[int]:
    """For processes other than 0, after process 0's `prepare`: check the manifest, return done chunks."""
    manifest = read_manifest(Path(out))
    if manifest is None or manifest.get("config_hash") != config.hash():
        raise ConfigError(f"--out {out}: expected the manifest process 0 wrote for this config, found none")
    return done_chunks(Path(out))


def finish(out: Path, run: dict[str, Any]) -> dict[str, Any]:
    """Record a run in the manifest and mark the sweep complete when every chunk is present."""
    manifest = read_manifest(out)
    if manifest is None:
        raise RuntimeError(f"{out}: finish() before prepare()")
    manifest["runs"].append(run)
    missing = sorted(set(range(manifest["plan"]["chunks"])) - done_chunks(out))
    manifest["missing_chunks"] = len(missing)
    if not missing:
        manifest["complete"] = True
        manifest["finished"] = now()
    write_manifest(out, manifest)
    return manifest


def to_table(columns: dict[str, np.ndarray], dictionaries: dict[str, tuple[str, ...]]) -> pa.Table:
    """Columns to an arrow table; the columns in `dictionaries` are stored as categorical strings."""
    arrays, names = [], []
    for name, values in columns.items():
        if name in dictionaries:
            arr = pa.DictionaryArray.from_arrays(pa.array(values), pa.array(list(dictionaries[name])))
        else:
            arr = pa.array(values)
        arrays.append(arr)
        names.append(name)
    return pa.Table.from_arrays(arrays, names=names)


def load(path: str | Path, allow_incomplete: bool = False):
    """The results of a sweep as a pandas DataFrame, one row per design and case.

    Args:
      path: a results folder written by `uavland sweep` (or one chunk file).
      allow_incomplete: return the chunks present even if the sweep is not complete.

    Returns:
      pandas.DataFrame with every parameter and result column; `controller`, `model`, `level`
      and `status` are categorical. Rows come chunk by chunk, and within a chunk case by
      case (controller, model, level) in design order; sort by `design` for another order.

    Raises:
      ValueError: if the folder is not a results folder, or the sweep is incomplete and
        `allow_incomplete` is False.
    """
    path = Path(path)
    if path.is_file():
        frame = pq.read_table(path).to_pandas()
        folder = path.parent.parent if path.parent.name == CHUNKS else None
        manifest = read_manifest(folder) if folder is not None else None
        return with_constants(frame, manifest["plan"]) if manifest else frame
    manifest = read_manifest(path)
    if manifest is None:
        raise ValueError(f"{path}: expected a sweep results folder with {MANIFEST}, found none")
    if CHUNKS not in plan_folders(manifest["plan"]):
        raise ValueError(f"{path}: this sweep stored no rows (run.rows = false); its maps and best "
                         f"designs are read by uavland_jax.sweep.load_summary")
    done = done_chunks(path)
    n = manifest["plan"]["chunks"]
    if len(done) < n and not allow_incomplete:
        raise ValueError(
            f"{path}: sweep incomplete, {len(done)} of {n} chunks present; "
            f"run `uavland sweep --resume` or pass allow_incomplete=True"
        )
    files = [path / CHUNKS / part_name(c) for c in sorted(done)]
    if not files:
        import pandas as pd

        return pd.DataFrame()
    tables = [pq.read_table(f) for f in files]
    table = pa.concat_tables(tables, promote_options="default")
    # unify the categorical dictionaries of the chunks so pandas sees one category set
    table = table.unify_dictionaries()
    return with_constants(table.to_pandas(), manifest["plan"])


LEADING = ("design", "controller", "model", "level", "ok", "status")  # the first columns of a chunk


def with_constants(frame, plan: dict[str, Any]):
    """`frame` with the constant parameters of a `store_constants = false` sweep put back as
    columns, in the column order a sweep that stores them writes (unchanged for other sweeps)."""
    constants = plan.get("constants")
    if not constants or frame.empty:
        return frame
    frame = frame.assign(**{k: np.full(len(frame), v, dtype=np.float64) for k, v in constants.items()
                            if k not in frame.columns})
    params = [c for c in plan["parameters"] if c in frame.columns]
    lead = [c for c in LEADING if c in frame.columns]
    rest = [c for c in frame.columns if c not in params and c not in lead]
    return frame[lead + params + rest]


__all__ = [
    "CHUNKS",
    "MANIFEST",
    "atomic_write_bytes",
    "attach",
    "clean_temporaries",
    "dictionary_columns",
    "done_chunks",
    "finish",
    "folders",
    "load",
    "plan_folders",
    "part_name",
    "prepare",
    "read_manifest",
    "to_table",
    "versions",
    "with_constants",
    "write_manifest",
    "write_table",
]
