"""Maps of a tuned design space (`tuning.grid`): the tuned poles and the gain over the paper's poles.

Drawn from the stored `grid.parquet` of `uavland tune` with swept axes: one row per point of the
space with its parameters, the tuned poles `lam_{axis}_{k}_re` / `_im`, the paper's
`paper_lam_*`, and `tuning_gain` = objective of the paper's poles / objective of the tuned poles
at that point (> 1: tuning helped there).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from uavland_jax.plots.base import Drawn, new_panels
from uavland_jax.plots.performance import metric_map


def tuned_pole_columns(df: pd.DataFrame) -> list[str]:
    """The pole columns that tuning changed somewhere (differ from `paper_*`), each distinct
    column once (a tied y axis or a conjugate's mirror image repeats another)."""
    out, seen = [], []
    for c in df.columns:
        if not c.startswith("lam_") or f"paper_{c}" not in df:
            continue
        v = df[c].to_numpy(float)
        if c.endswith("_im") and np.all(v <= 0):
            continue  # the conjugate of a pair's positive imaginary part
        if np.allclose(v, df[f"paper_{c}"].to_numpy(float), rtol=1e-12, atol=1e-12):
            continue
        if any(np.array_equal(v, s) for s in seen):
            continue
        seen.append(v)
        out.append(c)
    return out


def tuned_maps(df: pd.DataFrame, x: str, y: str, columns: Sequence[str] | None = None, ax: Any = None,
               bins: int = 30) -> Drawn:
    """One map per tuned pole column and one of `tuning_gain`, over the swept parameters x and y.

    Args:
      df: `grid.parquet` rows. x, y: two swept parameter columns.
      columns: the pole columns to map (default `tuned_pole_columns`).
      ax: a sequence of len(columns) + 1 axes, or None (a new figure).
      bins: cells per axis for a random (continuous) axis.

    Returns:
      handles "maps": one `metric_map` Drawn per panel, the gain's last; "columns".
    """
    columns = list(tuned_pole_columns(df) if columns is None else columns)
    n = len(columns) + 1
    ncols = min(n, 3)
    nrows = -(-n // ncols)
    axes = new_panels(ax, nrows, ncols, (4.6 * ncols, 3.8 * nrows), layout="constrained")
    maps = []
    for a, c in zip(axes, [*columns, "tuning_gain"], strict=False):
        title = "objective paper / tuned" if c == "tuning_gain" else f"tuned {c}"
        maps.append(metric_map(df, x, y, c, ax=a, reduce="median", bins=bins, title=title))
    for a in axes[n:]:
        a.set_visible(False)
    return Drawn(tuple(axes), {"maps": maps, "columns": columns})


def write_tuned_maps(folder: str, x: str | None = None, y: str | None = None) -> list[str]:
    """Draw `tuned_maps` from `folder/grid.parquet` into `folder/maps.png` (the first two swept
    axes with more than one value, unless x, y are given; with one such axis, the poles and the
    gain against it into `folder/lines.png`). Returns the files written."""
    import json

    import matplotlib

    matplotlib.use("Agg")
    df = pd.read_parquet(os.path.join(folder, "grid.parquet"))
    with open(os.path.join(folder, "tuned.json")) as f:
        names = [n for n in json.load(f)["axes"] if df[n].nunique() > 1]  # the axes that vary
    if len(names) >= 2 or (x and y):
        x, y = x or names[0], y or names[1]
        drawn = tuned_maps(df, x, y)
        path = os.path.join(folder, "maps.png")
    else:
        import matplotlib.pyplot as plt

        x = x or names[0]
        cols = [*tuned_pole_columns(df), "tuning_gain"]
        fig, axes = plt.subplots(len(cols), 1, figsize=(5, 2.2 * len(cols)), sharex=True, layout="constrained")
        axes = np.atleast_1d(axes)
        order = np.argsort(df[x].to_numpy(float))
        for a, c in zip(axes, cols, strict=True):
            a.plot(df[x].to_numpy(float)[order], df[c].to_numpy(float)[order], "o-")
            a.set_ylabel(c)
            a.grid(True, lw=0.3)
        axes[-1].set_xlabel(x)
        drawn = Drawn(tuple(axes), {})
        path = os.path.join(folder, "lines.png")
    drawn.figure.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(drawn.figure)
    return [path]


__all__ = ["tuned_maps", "tuned_pole_columns", "write_tuned_maps"]
