"""A sweep config from TOML or data to a validated `SweepConfig`, or a `ConfigError` naming the key.

Three checks, each on what the one before guarantees: the schema (`config.SweepConfig`: types,
ranges, names, poles), the summary's map axes against the sweep's parameters (`axes.check`), and
the derived values on a probe of designs (`sampling.DesignSpace.probe`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pydantic

from uavland_jax.errors import ConfigError
from uavland_jax.limits import LimitError
from uavland_jax.sweep import axes
from uavland_jax.sweep.budget import check_sweep
from uavland_jax.sweep.config import SweepConfig, format_errors
from uavland_jax.sweep.sampling import DesignSpace
from uavland_jax.tomlfile import read_toml


def parse(data: dict[str, Any], source: str = "<dict>") -> SweepConfig:
    """Validate a config given as data (the parsed TOML); raise ConfigError on any problem."""
    try:
        config = SweepConfig.model_validate(data)
    except pydantic.ValidationError as err:
        raise ConfigError(format_errors(err, source)) from None
    problems = axes.check(config)
    if problems:
        raise ConfigError(f"invalid sweep config {source}:\n  " + "\n  ".join(problems))
    try:  # sizes before anything is allocated (the sampling table, the probe)
        check_sweep(config)
    except LimitError as err:
        raise ConfigError(f"invalid sweep config {source}:\n  " + str(err).replace("\n", "\n  ")) from None
    # Derived values can only be checked on numbers: probe a sample of designs.
    DesignSpace(config).probe(source)
    return config


def load_config(path: str | Path) -> SweepConfig:
    """Read and validate a TOML sweep config; raise ConfigError naming what is wrong."""
    path = Path(path)
    data = read_toml(path, "sweep config")
    if "controller" in data and "controllers" not in data:
        raise ConfigError(f"{path}: this is a tuning config (it has `controller`); run it with `uavland tune {path}`")
    return parse(located(data, path), str(path))


def located(data: dict[str, Any], path: str | Path) -> dict[str, Any]:
    """The config data read from `path` with its `[environment]` told the config's folder (its
    `file` and a recorded deck are relative to it)."""
    if isinstance(data.get("environment"), dict):
        data = {**data, "environment": {"base_dir": str(Path(path).parent), **data["environment"]}}
    return data


__all__ = ["load_config", "located", "parse"]
