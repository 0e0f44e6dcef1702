"""Sweeps: validated TOML configs, sampling, chunked batched evaluation, parquet results.

    config = load_config("sweeps/paper.toml")   # typed, validated; ConfigError otherwise
    print(dry_run(config))                       # designs, chunks, memory and time estimates
    run(config, "results/paper")                 # chunked, sharded, atomic chunk files
    df = load("results/paper")                   # pandas DataFrame, one row per design and case
    s = load_summary("results/million_maps")     # a [summary]'s maps and best designs
"""

from uavland_jax.sweep.config import ConfigError, SweepConfig, load_config, parse
from uavland_jax.sweep.evaluate import LEVELS, STATUS, Case, available_levels, cases, evaluate_chunk
from uavland_jax.sweep.runner import dry_run, plan, run
from uavland_jax.sweep.sampling import DesignSpace
from uavland_jax.sweep.storage import load
from uavland_jax.sweep.summary import SweepSummary, load_summary

__all__ = [
    "LEVELS",
    "STATUS",
    "Case",
    "ConfigError",
    "DesignSpace",
    "SweepConfig",
    "SweepSummary",
    "available_levels",
    "cases",
    "dry_run",
    "evaluate_chunk",
    "load",
    "load_config",
    "load_summary",
    "parse",
    "plan",
    "run",
]
