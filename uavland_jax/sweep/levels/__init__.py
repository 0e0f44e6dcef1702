"""Evaluation levels of a sweep, from cheap to true: one module each, and their registry.

| level    | module          | columns (besides the linear level's)                        | runs        |
| -------- | --------------- | ----------------------------------------------------------- | ----------- |
| "linear" | `sweep.evaluate` (`linear_columns`, every row) | gains, diagnostics, modes, robustness | fused |
| "hinge"  | `levels.hinge`  | Section IV rollout on the hinged dynamics (`rollout`)      | fused       |
| "mjx"    | `levels.mjx`    | the same rollout on the arm + hinge + UAV system (`arm`)   | from the host |

With `[environment]` the rollout levels fly the disturbed episode per design and Monte Carlo seed
instead: `levels.environment` (hinge, fused) and `levels.mjx_environment` (mjx, from the host),
with the same aggregated columns.

A level function has the signature `fn(space, case, params, design) -> dict[str, (B,) Array]`; a
`status_code` entry (0 = fine, else a `sweep.status` code) is folded into the row's `ok` and
`status`. A fused level is traced into the chunk's evaluation program; one run from the host
(`Level.fused` False) is called between the chunk's programs on the device arrays, so that its own
jitted program compiles once for every case of the sweep, and provides
`module.lower(space, case, params, design)` for the dry run's memory analysis.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from types import ModuleType

from uavland_jax.errors import ConfigError
from uavland_jax.sweep.config import LEVELS as NAMES
from uavland_jax.sweep.levels import hinge


def _mjx() -> ModuleType:
    # imported when a sweep names the level: MuJoCo MJX takes ~2 s to import and prints its own
    # messages; where MuJoCo is missing (ImportError) the level is not available
    from uavland_jax.sweep.levels import mjx

    return mjx


@dataclasses.dataclass(frozen=True)
class Level:
    """An evaluation level: `load()` returns its module (with `columns`), None for "linear";
    `fused`: traced into the chunk's evaluation program (else called from the host)."""

    load: Callable[[], ModuleType | None]
    fused: bool = True


LEVELS: dict[str, Level] = {
    "linear": Level(lambda: None),
    "hinge": Level(lambda: hinge),
    "mjx": Level(_mjx, fused=False),
}
if tuple(LEVELS) != NAMES:  # the config's vocabulary and the code of the levels are one list
    raise ImportError(f"sweep levels: expected implementations of {NAMES}, found {tuple(LEVELS)}")


def module(name: str) -> ModuleType | None:
    """The module of a level (None for "linear"); ConfigError if it cannot be imported here."""
    try:
        return LEVELS[name].load()
    except ImportError as err:
        raise ConfigError(
            f"levels: level {name!r} needs the module {err.name}, which is not in this installation; "
            f"expected one of the available levels {available()}"
        ) from None


def available() -> list[str]:
    """Levels whose modules import here."""
    out = []
    for name, level in LEVELS.items():
        try:
            level.load()
        except ImportError:
            continue
        out.append(name)
    return out


__all__ = ["LEVELS", "NAMES", "Level", "available", "module"]
