"""The sizes of a sweep, estimated from its config before anything is allocated, and the refusal
of a sweep that would exceed them (the limits and the memory budget are `uavland_jax.limits`).
`uavland sweep --dry-run` prints the estimate (`describe`)."""

from __future__ import annotations

import math
import os
from typing import Any

from uavland_jax.hinge import DT_DEFAULT
from uavland_jax.limits import (
    IN_FLIGHT,
    MAX_CHUNKS,
    MAX_DESIGNS,
    MAX_ROLLOUT_STEPS,
    MEMORY_ENV,
    ROW_COLUMNS,
    LimitError,
    gb,
    memory_budget,
)
from uavland_jax.scenario import DEFAULT_SETPOINTS, DEFAULT_TIMEOUT
from uavland_jax.sweep.config import LogUniform, SweepConfig, Uniform, spec_extremes, total_grid


def sweep_estimate(config: SweepConfig) -> dict[str, Any]:
    """Sizes of a sweep computed from its config alone (nothing is allocated).

    Returns a dict: designs, cases, chunks, chunk_size, `table_bytes` (the Sobol'/LHS table),
    `chunk_bytes` (host memory of one chunk's rows, upper bound), `host_bytes` (what the run holds
    at once: the table and the chunks in flight), `rollout_steps` (control steps per rollout, 0
    for a linear sweep), `seeds` (rollouts per design at the hinge level: `[environment] seeds`, else
    1) and `budget` (`memory_budget`).
    """
    specs = config.tables()
    n_random = sum(isinstance(v, Uniform | LogUniform) for v in specs.values())
    designs = total_grid(config) * (config.sampling.n if n_random else 1)
    cases = len(config.controllers) * len(config.models) * len(config.levels)
    chunk = min(config.run.chunk_size, max(designs, 1))
    chunks = -(-designs // chunk) if designs else 0  # integers: designs may exceed a float
    table = config.sampling.n * n_random * 8 if config.sampling.method != "uniform" and n_random else 0
    chunk_bytes = chunk * cases * ROW_COLUMNS * 8 if config.run.rows else 0
    writers = max(1, min(4, (os.cpu_count() or 2) // 2))
    steps = 0
    if {"hinge", "mjx"} & set(config.levels):
        spec = config.scenario.get("timeout")
        timeout = max(spec_extremes(spec)) if spec is not None and spec_extremes(spec) else DEFAULT_TIMEOUT
        steps = math.ceil(len(DEFAULT_SETPOINTS) * timeout / DT_DEFAULT)
    return {"designs": designs, "cases": cases, "chunks": chunks, "chunk_size": chunk, "table_bytes": table,
            "chunk_bytes": chunk_bytes, "host_bytes": table + chunk_bytes * (IN_FLIGHT * writers + 1),
            "rollout_steps": steps, "seeds": config.environment.seeds if config.environment is not None else 1,
            "budget": memory_budget()}


def check_sweep(config: SweepConfig) -> dict[str, Any]:
    """Refuse a sweep whose sizes exceed the limits (LimitError naming the key); return the estimate."""
    e = sweep_estimate(config)
    problems = []
    if e["designs"] > MAX_DESIGNS:
        problems.append(f"sampling.n and the grid axes: expected at most {MAX_DESIGNS} designs, found {e['designs']}")
    if e["chunks"] > MAX_CHUNKS:
        need = -(-e["designs"] // MAX_CHUNKS)
        problems.append(f"run.chunk_size: {e['chunk_size']} gives {e['chunks']} chunks for {e['designs']} designs; "
                        f"expected at most {MAX_CHUNKS} chunks (chunk_size >= {need}, or fewer designs)")
    if e["table_bytes"] > e["budget"]:
        problems.append(f"sampling.n: the {config.sampling.method} table of {config.sampling.n} points needs "
                        f"{gb(e['table_bytes'])}, more than the memory budget {gb(e['budget'])} "
                        f"(${MEMORY_ENV}); expected fewer points or method = \"uniform\" (no table)")
    if e["chunk_bytes"] * (IN_FLIGHT + 1) > e["budget"]:
        problems.append(f"run.chunk_size: {e['chunk_size']} designs x {e['cases']} cases per chunk hold up to "
                        f"{gb(e['chunk_bytes'])} of rows on the host, several chunks at once more than the "
                        f"memory budget {gb(e['budget'])} (${MEMORY_ENV}); expected a smaller chunk_size")
    if e["rollout_steps"] > MAX_ROLLOUT_STEPS:
        problems.append(f"scenario.timeout: a rollout of {e['rollout_steps']} control steps (4 x the largest "
                        f"timeout at 1 kHz) exceeds {MAX_ROLLOUT_STEPS}; expected a smaller timeout")
    if problems:
        raise LimitError("\n".join(problems))
    return e


def describe(e: dict[str, Any]) -> list[str]:
    """Dry-run lines of a `sweep_estimate`."""
    lines = [f"  host memory (upper bound): {gb(e['host_bytes'])} "
             f"(rows of one chunk {gb(e['chunk_bytes'])}, sampling table {gb(e['table_bytes'])}); "
             f"budget {gb(e['budget'])} (${MEMORY_ENV})"]
    if e["rollout_steps"]:
        lines.append(f"  rollouts: {e['rollout_steps']} control steps each")
    if e.get("seeds", 1) > 1:  # `[environment]`: one program flies chunk_size x seeds rollouts
        lines.append(f"  environment: {e['seeds']} Monte Carlo rollouts per design, "
                     f"{e['chunk_size'] * e['seeds']} per chunk of each rollout level")
    return lines


__all__ = ["check_sweep", "describe", "sweep_estimate"]
