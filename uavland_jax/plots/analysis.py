"""What the figures compute from stored results, apart from drawing them (no matplotlib here).

Every function reads the results DataFrame of `uavland_jax.sweep.load` (or any frame with the same
columns) and returns numbers: columns derived in closed form from stored inputs (`derive`: m g l,
k / (m g l), the requested decay rate), w0 and zeta of eqs. (13)-(14) on a chosen linear model
(`mode_values`), rows reduced onto the cells of two swept parameters (`grid`, `cell_summary`), the
achieved closed-loop poles as the roots of the stored achieved characteristic polynomial and their
matching to the requested ones (`achieved_poles`, `match_poles`, `pole_displacements`), and the
worst cases of a robustness sweep (`worst_case`, `worst_row`). Nothing re-designs gains.

A figure whose inputs are missing raises `MissingColumns`, naming them.

Two swept parameters x, y make a plane. Rows are put on it by `grid`: the distinct values of a
grid parameter are the cells; a random (continuous) parameter is binned. Several rows in one cell
(other swept parameters, several cases) are reduced: the fraction for a flag (`ok`), the median
(or `reduce=`) for a metric.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from uavland_jax.expressions import filter_frame
from uavland_jax.plant import Plant, field_names
from uavland_jax.stability import eigfreq_damping

# ---------------------------------------------------------------------------------------------
# labels: the paper's symbols with units
# ---------------------------------------------------------------------------------------------

_UNITS = {
    "m": "m [kg]", "l": "l [m]", "g": "g [m/s^2]",
    "J_xx": "J_xx [kg m^2]", "J_yy": "J_yy [kg m^2]", "J_zz": "J_zz [kg m^2]",
    "k_phi": "k_phi [N m/rad]", "k_theta": "k_theta [N m/rad]", "k_psi": "k_psi [N m/rad]",
    "k_wx": "k_wx [N m s/rad]", "k_wy": "k_wy [N m s/rad]", "k_wz": "k_wz [N m s/rad]",
    "mgl": "m g l [N m]",
    "k_phi_over_mgl": "k_phi / (m g l)", "k_theta_over_mgl": "k_theta / (m g l)",
    "alpha": "alpha = -max Re(lam) [1/s]",
    "alpha_eval": "alpha on the eval model [1/s]",
    "stable_eval": "stable on the eval model",
    "ok": "ok", "rollout_ok": "scenario completed",
    "t_complete": "completion time [s]", "t_end": "end time [s]", "segments": "segments reached",
    "mse_pos": "position MSE [m^2]", "mse_att": "orientation MSE [deg^2]",
    "max_path_dev": "max path deviation [m]", "peak_acc": "peak r_ddot_EE [m/s^2]",
    "peak_dtau": "peak d_tau_att [N m]", "peak_tilt": "peak tilt [deg]",
    "timeout": "timeout per segment [s]", "tol": "switching radius [m]", "scale": "set-point scale",
}
AXIS_ANGLE = {"x": "phi", "y": "theta", "z": "psi"}


def label(name: str) -> str:
    """Axis label of a column: the paper's symbol and unit where known, else the column name."""
    if name in _UNITS:
        return _UNITS[name]
    for suffix in ("_eval",):
        if name.endswith(suffix) and name[: -len(suffix)] in _UNITS:
            return f"{_UNITS[name[:-len(suffix)]]} (eval plant)"
    for prefix, text in (("w0_", "w0"), ("zeta_", "zeta"), ("alpha_eval_", "alpha_eval"), ("alpha_", "alpha"),
                         ("pole_error_", "pole error"), ("ctrb_", "ctrb measure"),
                         ("criterion_", "criterion (12)")):
        if name.startswith(prefix) and name[len(prefix):] in AXIS_ANGLE:
            axis = name[len(prefix):]
            unit = {"w0": " [rad/s]", "alpha": " [1/s]", "alpha_eval": " [1/s]"}.get(text, "")
            return f"{text} ({axis}, {AXIS_ANGLE[axis]}){unit}"
    return name


# metrics where larger is better; every other metric is minimised
LARGER_IS_BETTER = ("alpha", "alpha_eval", "ctrb", "segments", "stable_eval", "ok", "rollout_ok", "tuning_gain")


def better_is_larger(metric: str) -> bool:
    """Whether a larger value of `metric` is better (margins), or smaller (times, errors, peaks)."""
    return metric in LARGER_IS_BETTER or metric.startswith(("alpha_", "ctrb_"))


def case_label(row: Any) -> str:
    """"controller / model" (and "/ level" when not linear) of a row or a group key."""
    parts = [str(row["controller"]), str(row["model"])]
    if "level" in row and str(row["level"]) != "linear":
        parts.append(str(row["level"]))
    return " / ".join(parts)


# ---------------------------------------------------------------------------------------------
# inputs
# ---------------------------------------------------------------------------------------------


class MissingColumns(ValueError):
    """A figure's inputs are not in the results: the message names the figure and the columns."""


def require(df: pd.DataFrame, columns: Sequence[str], figure: str) -> None:
    """Raise `MissingColumns` unless every column is present (and the frame is not empty)."""
    missing = [c for c in columns if c not in df.columns]
    if missing:
        have = ", ".join(sorted(map(str, df.columns))[:40])
        raise MissingColumns(
            f"{figure}: expected the columns {missing} in the results, found none of them "
            f"(present: {have}{', ...' if len(df.columns) > 40 else ''})"
        )
    if len(df) == 0:
        raise MissingColumns(f"{figure}: expected rows with the columns {list(columns)}, found an empty table")


def numeric(values: pd.Series) -> pd.Series:
    """A column as floats (booleans as 0/1, anything unparsable as NaN)."""
    return pd.to_numeric(values.astype(float) if values.dtype == bool else values, errors="coerce")


def derive(df: pd.DataFrame) -> pd.DataFrame:
    """The results with closed-form columns of stored inputs added (where their inputs are present).

    Added: `mgl` = m g l [N m] and `k_phi_over_mgl`, `k_theta_over_mgl` (criterion (12) holds above
    1, the coupled design is uncontrollable at 2), the same with `_eval` for the eval plant;
    `rollout_ok` (rollout_status == 0); `lam_decay_<axis>` = -max_k Re(lam_<axis>_k) [1/s], the
    requested decay rate. Existing columns are left as they are.
    """
    out = df.copy()
    for sfx in ("", "_eval"):
        if {f"m{sfx}", f"g{sfx}", f"l{sfx}"} <= set(out.columns) and f"mgl{sfx}" not in out:
            out[f"mgl{sfx}"] = out[f"m{sfx}"] * out[f"g{sfx}"] * out[f"l{sfx}"]
        for k in ("k_phi", "k_theta"):
            if f"{k}{sfx}" in out and f"mgl{sfx}" in out and f"{k}_over_mgl{sfx}" not in out:
                with np.errstate(divide="ignore", invalid="ignore"):
                    out[f"{k}_over_mgl{sfx}"] = out[f"{k}{sfx}"] / out[f"mgl{sfx}"]
    if "rollout_status" in out and "rollout_ok" not in out:
        out["rollout_ok"] = out["rollout_status"] == 0
    for axis in ("x", "y", "z", "psi"):
        re = [c for c in out.columns if c.startswith(f"lam_{axis}_") and c.endswith("_re")]
        if re and f"lam_decay_{axis}" not in out:
            out[f"lam_decay_{axis}"] = -out[re].max(axis=1)
    return out


def apply_filters(df: pd.DataFrame, filters: Sequence[str] = ()) -> pd.DataFrame:
    """Rows where every filter holds (e.g. "controller == 'coupled' and l < 0.1").

    Filters use the whitelisted grammar of `uavland_jax.expressions.parse_filter` (column names,
    numbers, strings, comparisons, and/or/not, `in` lists); no Python is evaluated.

    Raises:
      ValueError: a filter does not parse, uses anything else, or names an unknown column.
    """
    for expr in filters:
        try:
            df = filter_frame(df, expr)
        except ValueError as err:
            text = str(err)  # "filter 'x': ..." already names the filter
            raise ValueError(f"--{text}" if text.startswith("filter ") else f"--filter {expr!r}: {text}") from None
    return df


# ---------------------------------------------------------------------------------------------
# eigenfrequency and damping, eqs. (13)-(14)
# ---------------------------------------------------------------------------------------------


def mode_values(df: pd.DataFrame, quantity: str, axis: str, model: str) -> pd.Series:
    """w0 [rad/s] or zeta [-] of an attitude axis on one linear model, per row, eqs. (13)-(14).

    The stored `w0_<axis>` / `zeta_<axis>` of a row is on the model the row was designed on; rows of
    another model get the closed form (`stability.eigfreq_damping`) of their stored plant columns.
    "paper" is (8) with J about the CM, "exact" the pivot inertia J + m l^2 (docs/models.md, "Paper
    model vs hinged dynamics"). Where criterion (12) fails (no oscillating mode) the value is NaN,
    not 0 or inf.
    """
    if quantity not in ("w0", "zeta"):
        raise ValueError(f"quantity: expected 'w0' or 'zeta', found {quantity!r}")
    if axis not in ("x", "y", "z"):
        raise ValueError(f"axis: expected 'x', 'y' or 'z', found {axis!r}")
    stored = f"{quantity}_{axis}"
    same = (df["model"].astype(str) == model).to_numpy() if "model" in df else np.zeros(len(df), bool)
    same = same & (stored in df)
    values = np.full(len(df), np.nan)
    if same.any():
        values[same] = df.loc[same, stored].to_numpy(dtype=float)
    if not same.all():
        require(df, field_names(), f"{quantity} ({axis}) on the {model} model")
        rest = df.loc[~same]
        plant = Plant(**{f: rest[f].to_numpy(dtype=float) for f in field_names()})
        mode = getattr(eigfreq_damping(plant, model), axis)
        values[~same] = np.asarray(getattr(mode, quantity), dtype=float)
    values[~np.isfinite(values) | (values <= 0)] = np.nan
    return pd.Series(values, index=df.index, name=f"{stored}_{model}")


def shared_levels(values: Sequence[pd.Series], levels: int, what: str = "mode maps") -> np.ndarray:
    """`levels` contour levels from the 1st to the 99th percentile of the finite values of all
    series together (so that side-by-side maps share one scale).

    Raises:
      MissingColumns: no finite value (criterion (12) fails everywhere: no mode to draw).
    """
    both = pd.concat(list(values))
    finite = both[np.isfinite(both)]
    if finite.empty:
        raise MissingColumns(f"{what}: no row where criterion (12) holds, nothing to draw")
    return np.linspace(float(finite.quantile(0.01)), float(finite.quantile(0.99)), levels)


# ---------------------------------------------------------------------------------------------
# the plane of two swept parameters
# ---------------------------------------------------------------------------------------------

MAX_LEVELS = 120  # more distinct values than this: a random parameter, binned


class Grid(NamedTuple):
    """Rows reduced onto the cells of two parameters.

    Attributes:
      x: (nx,) cell centres. y: (ny,) cell centres.
      z: (ny, nx) reduced value, NaN in empty cells. count: (ny, nx) rows per cell.
      log_x, log_y: whether the values are geometrically spaced (drawn on a log axis).
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    count: np.ndarray
    log_x: bool
    log_y: bool


def _log_spaced(u: np.ndarray) -> bool:
    if len(u) < 3 or u[0] <= 0:
        return False
    d, dl = np.diff(u), np.diff(np.log(u))
    return bool(np.ptp(dl) < 1e-6 * np.mean(dl) and np.ptp(d) > 1e-3 * np.mean(d))


def cells(values: np.ndarray, bins: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """The cell of each value along one parameter: (codes, centres, log).

    Up to `MAX_LEVELS` distinct values (a grid parameter) each value is a cell; more (a random
    parameter) are binned into `bins` equal cells, logarithmic for positive values spread over
    decades and crowded at the low end (log-uniform). Non-finite values get code -1.
    """
    finite = values[np.isfinite(values)]
    u = np.unique(finite)
    if len(u) == 0:
        return np.zeros(len(values), int), np.array([np.nan]), False
    if len(u) <= MAX_LEVELS:
        codes = np.searchsorted(u, values)
        return np.where(np.isfinite(values), np.minimum(codes, len(u) - 1), -1), u, _log_spaced(u)
    log = bool(u[0] > 0 and u[-1] / u[0] > 20 and np.median(finite) < u[0] + 0.25 * (u[-1] - u[0]))
    t = np.log(values) if log else values
    lo, hi = (np.log(u[0]), np.log(u[-1])) if log else (u[0], u[-1])
    edges = np.linspace(lo, hi, bins + 1)
    codes = np.clip(np.digitize(t, edges) - 1, 0, bins - 1)
    centres = 0.5 * (edges[1:] + edges[:-1])
    return np.where(np.isfinite(values), codes, -1), np.exp(centres) if log else centres, log


def edges(c: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around centres (midpoints; geometric midpoints on a log axis)."""
    c = np.asarray(c, dtype=float)
    if len(c) == 1 or not np.isfinite(c).all():
        v = c[0] if np.isfinite(c[0]) else 0.0
        half = 0.1 * abs(v) if v else 0.5
        return np.array([v - half, v + half])
    t = np.log(c) if log else c
    mid = 0.5 * (t[1:] + t[:-1])
    e = np.concatenate([[t[0] - (mid[0] - t[0])], mid, [t[-1] + (t[-1] - mid[-1])]])
    return np.exp(e) if log else e


def grid(df: pd.DataFrame, x: str, y: str, value: str | pd.Series, reduce: str | Callable = "mean",
         bins: int = 30) -> Grid:
    """Reduce `value` over the cells of (x, y); see the module docstring.

    Args:
      df: results (one row per design and case).
      x, y: parameter columns.
      value: a column name or a Series aligned with `df` (booleans give fractions with "mean").
      reduce: a pandas aggregation ("mean", "median", "min", "max", ...).
      bins: cells per axis for a random (continuous) parameter.
    """
    v = numeric(df[value] if isinstance(value, str) else value)
    ci, xs, lx = cells(df[x].to_numpy(dtype=float), bins)
    cj, ys, ly = cells(df[y].to_numpy(dtype=float), bins)
    frame = pd.DataFrame({"i": ci, "j": cj, "v": v.to_numpy(dtype=float)})
    frame = frame[(frame.i >= 0) & (frame.j >= 0)]
    z = np.full((len(ys), len(xs)), np.nan)
    count = np.zeros((len(ys), len(xs)), int)
    if len(frame):
        g = frame.groupby(["j", "i"])["v"]
        red = g.agg(reduce)
        n = g.size()
        jj, ii = (np.asarray(a) for a in zip(*red.index, strict=True))
        z[jj, ii] = red.to_numpy()
        count[jj, ii] = n.to_numpy()
    return Grid(xs, ys, z, count, lx, ly)


def align(g: Grid, ref: Grid) -> Grid:
    """`g` re-indexed onto the cells of `ref` (a subset of rows may miss whole rows/columns)."""
    if len(g.x) == len(ref.x) and len(g.y) == len(ref.y) and np.allclose(g.x, ref.x) and np.allclose(g.y, ref.y):
        return g
    z = np.full_like(ref.z, np.nan)
    ix = np.array([np.argmin(np.abs(ref.x - v)) for v in g.x])
    iy = np.array([np.argmin(np.abs(ref.y - v)) for v in g.y])
    z[np.ix_(iy, ix)] = g.z
    return ref._replace(z=z)


def varies(df: pd.DataFrame, x: str, y: str, values: pd.Series) -> bool:
    """Whether `values` changes over the (x, y) plane (its cell medians differ, not only rows in a cell)."""
    g = grid(df, x, y, values, "median")
    z = g.z[np.isfinite(g.z)]
    return z.size >= 4 and len(g.x) > 1 and len(g.y) > 1 and float(np.ptp(z)) > 1e-9 * max(1.0, float(np.abs(z).max()))


def binned_median(x: np.ndarray, values: np.ndarray, bins: int = 30) -> tuple[np.ndarray, np.ndarray, bool]:
    """Median of `values` per cell of `x` (`cells`): (cell centres, medians, log), occupied cells only."""
    ci, xs, log = cells(np.asarray(x, dtype=float), bins)
    med = pd.Series(np.asarray(values, dtype=float)).groupby(ci).median()
    med = med[med.index >= 0]
    return xs[med.index.to_numpy()], med.to_numpy(), log


def cell_summary(df: pd.DataFrame, x: str, y: str, parameters: Sequence[str], metrics: Sequence[str],
                 rank: str | None = None, best: int = 5, bins: int = 20, by: Sequence[str] = ()
                 ) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per cell of (x, y) (`cells`, over all rows) and group of `by`: what a reader of a map needs
    to find the designs behind it.

    Args:
      parameters: columns whose range (min, max) over the cell's rows is given (the swept ones).
      metrics: columns whose mean over the cell's ok rows is given.
      rank: the metric the best designs of a cell are ranked by (`better_is_larger`); None: none.
      best: how many best ok rows per cell.
      by: columns that split the rows into groups (e.g. the case: controller, model, level); the
        cells are the same in every group.

    Returns:
      (cells, best rows): `cells` has one row per occupied cell and group with the `by` columns,
      `i`, `j` (cell indices along x and y), `rows`, `designs` (distinct `design`), `ok` (ok rows),
      `ok_frac`, `<p>_min`/`<p>_max` per parameter and `<m>_mean` per metric (NaN where no ok row
      has a finite value); `best rows` has the `by` columns, `i`, `j`, `rank` (1 = best), the rows'
      `design`, the `rank` metric and the other parameters.
    """
    require(df, [x, y, "ok", *parameters, *metrics, *by], f"cell summary over ({x}, {y})")
    ci, _, _ = cells(df[x].to_numpy(dtype=float), bins)
    cj, _, _ = cells(df[y].to_numpy(dtype=float), bins)
    keep = (ci >= 0) & (cj >= 0)
    frame = df[keep].assign(_i=ci[keep], _j=cj[keep], _ok=df.loc[keep, "ok"].astype(bool))
    for b in by:
        frame[b] = frame[b].astype(str)
    keys = [*by, "_i", "_j"]
    group = frame.groupby(keys, sort=True)
    out = pd.DataFrame({"rows": group.size(), "ok": group["_ok"].sum().astype(int)})
    out["designs"] = group["design"].nunique() if "design" in frame else out["rows"]
    out["ok_frac"] = out["ok"] / out["rows"]
    values = pd.DataFrame({p: numeric(frame[p]) for p in parameters}, index=frame.index)
    by_cell = values.groupby([frame[k] for k in keys], sort=True)
    lo, hi = by_cell.min(), by_cell.max()
    for p in parameters:
        out[f"{p}_min"], out[f"{p}_max"] = lo[p], hi[p]
    good = frame[frame["_ok"]]
    for m in metrics:
        v = numeric(good[m])
        out[f"{m}_mean"] = v.where(np.isfinite(v)).groupby([good[k] for k in keys]).mean().reindex(out.index)
    out = out.rename_axis([*by, "i", "j"]).reset_index()
    top = pd.DataFrame()
    if rank is not None:
        require(df, [rank], f"best designs per cell over ({x}, {y})")
        v = numeric(good[rank])
        ranked = good.assign(_v=v)[np.isfinite(v)]
        ranked = ranked.sort_values("_v", ascending=not better_is_larger(rank), kind="stable")
        top = ranked.groupby(keys, sort=True).head(best)
        top = top.assign(rank=top.groupby(keys).cumcount() + 1)
        cols = [*keys, "rank", *(["design"] if "design" in top else []), rank, *[p for p in parameters if p != rank]]
        top = top[cols].rename(columns={"_i": "i", "_j": "j"}).sort_values([*by, "i", "j", "rank"])
        top = top.reset_index(drop=True)
    return out, top


# ---------------------------------------------------------------------------------------------
# poles
# ---------------------------------------------------------------------------------------------


def pole_columns(df: pd.DataFrame, axis: str) -> list[tuple[str, str]]:
    """The stored requested poles of an axis, [(`lam_<axis>_k_re`, `lam_<axis>_k_im`)] for k = 1.."""
    k, out = 1, []
    while f"lam_{axis}_{k}_re" in df:
        out.append((f"lam_{axis}_{k}_re", f"lam_{axis}_{k}_im"))
        k += 1
    return out


def coeff_columns(df: pd.DataFrame, axis: str, prefix: str = "") -> list[str]:
    """The stored achieved characteristic polynomial of an axis, `{prefix}coeffs_achieved_{axis}_{k}`,
    k = 0..n in descending powers (k = 0 the leading coefficient), as far as present in `df`."""
    k, out = 0, []
    while f"{prefix}coeffs_achieved_{axis}_{k}" in df:
        out.append(f"{prefix}coeffs_achieved_{axis}_{k}")
        k += 1
    return out


def has_achieved(df: pd.DataFrame, axis: str, prefix: str = "") -> bool:
    """Whether the results store the achieved polynomial of `axis` (newer sweeps; older ones do not)."""
    return f"{prefix}coeffs_achieved_{axis}_0" in df


def requested_poles(df: pd.DataFrame, axis: str) -> np.ndarray:
    """(rows, n) complex requested poles lam_<axis>_k [1/s] from their stored re/im columns."""
    cols = pole_columns(df, axis)
    if not cols:
        require(df, [f"lam_{axis}_1_re", f"lam_{axis}_1_im"], f"requested poles of axis {axis!r}")
    return np.stack([df[r].to_numpy(dtype=float) + 1j * df[i].to_numpy(dtype=float) for r, i in cols], axis=1)


def achieved_poles(df: pd.DataFrame, axis: str, prefix: str = "") -> np.ndarray:
    """(rows, n) complex achieved closed-loop poles [1/s]: the roots of the stored polynomial.

    Display of stored results, not a recomputation of the design: the sweep stored the
    characteristic polynomial of A - B K (`{prefix}coeffs_achieved_{axis}_{k}`, k = 0..n, descending
    powers); this takes its roots as `numpy.roots` does (eigenvalues of the companion matrix),
    batched over the rows, on the CPU. Rows with a non-finite or zero leading coefficient give NaN.
    A repeated root of multiplicity m moves by about (relative coefficient error)^(1/m) |lam|: the
    double pole -5 of the paper's decoupling design shows ~1e-6 from coefficient errors of ~1e-13.
    That is the sensitivity of a repeated root (of the polynomial and of A - B K alike), not a
    failed placement; the stored `pole_error_<axis>` measures the polynomial itself.

    Raises:
      MissingColumns: no coefficient column, a gap in k, or a count that is not the number of
        requested poles + 1.
    """
    cols = coeff_columns(df, axis, prefix)
    n_req = len(pole_columns(df, axis))
    n = n_req if n_req else max(len(cols) - 1, 1)
    need = [f"{prefix}coeffs_achieved_{axis}_{k}" for k in range(n + 1)]
    require(df, need, f"achieved poles of axis {axis!r}")
    extra = f"{prefix}coeffs_achieved_{axis}_{n + 1}"
    if extra in df:
        raise MissingColumns(
            f"achieved poles of axis {axis!r}: expected {n + 1} coefficients coeffs_achieved_{axis}_0..{n} "
            f"for the {n} requested poles lam_{axis}_1..{n}, found {len(cols)}"
        )
    c = np.stack([df[k].to_numpy(dtype=float) for k in need], axis=1)
    lead = c[:, 0]
    good = np.isfinite(c).all(axis=1) & (lead != 0)
    out = np.full((len(c), n), np.nan + 1j * np.nan)
    if good.any():
        companion = np.zeros((int(good.sum()), n, n))
        companion[:, 0, :] = -c[good, 1:] / lead[good, None]
        companion[:, np.arange(1, n), np.arange(n - 1)] = 1.0
        out[good] = np.linalg.eigvals(companion)
    return out


def match_poles(requested: np.ndarray, achieved: np.ndarray) -> np.ndarray:
    """`achieved` (rows, n) reordered so that column k is the achieved pole nearest to requested
    pole k, by greedy nearest matching per row (closest pair first, then the closest of the rest).

    NaN achieved poles stay NaN (matched last). Returns (rows, n) complex.
    """
    requested, achieved = np.asarray(requested, complex), np.asarray(achieved, complex)
    rows, n = requested.shape
    dist = np.abs(requested[:, :, None] - achieved[:, None, :])            # (rows, k requested, j achieved)
    dist = np.where(np.isfinite(dist), dist, np.inf)
    out = np.full((rows, n), np.nan + 1j * np.nan)
    free_k = np.ones((rows, n), bool)
    free_j = np.ones((rows, n), bool)
    r = np.arange(rows)
    for _ in range(n):
        d = np.where(free_k[:, :, None] & free_j[:, None, :], dist, np.inf)
        # an all-inf row (NaN achieved) still pairs some free k with some free j, kept as NaN below
        d = np.where(np.isinf(d) & free_k[:, :, None] & free_j[:, None, :], np.finfo(float).max, d)
        flat = np.argmin(d.reshape(rows, n * n), axis=1)
        k, j = np.divmod(flat, n)
        out[r, k] = achieved[r, j]
        free_k[r, k] = False
        free_j[r, j] = False
    return out


def pole_displacements(df: pd.DataFrame, axis: str, prefix: str = "") -> np.ndarray:
    """(rows, n) |achieved - requested| [1/s] per requested pole lam_<axis>_k (`match_poles`)."""
    req = requested_poles(df, axis)
    return np.abs(match_poles(req, achieved_poles(df, axis, prefix)) - req)


def largest_displacement(displacement: np.ndarray, floor: float = 1e-16) -> np.ndarray:
    """(rows,) the largest |achieved - requested| per design, at least `floor` (exact placements sit
    there on a log axis); `floor` for a design whose achieved poles are all NaN."""
    shown = np.where(np.isfinite(displacement), np.maximum(displacement, floor), np.nan)
    return np.nanmax(np.where(np.isnan(shown).all(axis=1, keepdims=True), floor, shown), axis=1)


class PoleView(NamedTuple):
    """The part of the complex plane a pole map shows: limits [1/s] and the achieved poles outside."""

    re: tuple[float, float]
    im: tuple[float, float]
    outside: int


def pole_view(requested: np.ndarray, shown: np.ndarray, achieved: np.ndarray) -> PoleView | None:
    """The view fitted to the requested poles and the `shown` achieved ones (of ok designs), 10 %
    margin, the imaginary axis kept in view; counts the `achieved` poles outside it. Far-off achieved
    poles of failed designs would squash the view onto one point, hence not all achieved poles.
    None where no pole is finite."""
    pts = np.concatenate([np.ravel(requested), np.ravel(shown)])
    pts = pts[np.isfinite(pts)]
    if not pts.size:
        return None
    span = max(float(np.ptp(pts.real)), float(np.ptp(pts.imag)), 1e-3 * max(1.0, float(np.abs(pts).max())))
    lo_re, hi_re = pts.real.min() - 0.1 * span, max(pts.real.max() + 0.1 * span, 0.05 * span)
    lo_im, hi_im = pts.imag.min() - 0.1 * span, pts.imag.max() + 0.1 * span
    a = np.ravel(achieved)
    a = a[np.isfinite(a)]
    outside = int(((a.real < lo_re) | (a.real > hi_re) | (a.imag < lo_im) | (a.imag > hi_im)).sum())
    return PoleView((float(lo_re), float(hi_re)), (float(lo_im), float(hi_im)), outside)


# ---------------------------------------------------------------------------------------------
# robustness
# ---------------------------------------------------------------------------------------------


def _margin(df: pd.DataFrame, margin: str) -> pd.Series:
    """A margin column with NaN as -inf: a non-finite closed loop is the worst."""
    return pd.to_numeric(df[margin], errors="coerce").fillna(-np.inf)


def worst_case(df: pd.DataFrame, margin: str = "alpha_eval", by: Sequence[str] = ("controller", "model")
               ) -> pd.DataFrame:
    """The row of the smallest `margin` (the worst perturbed plant) per case; NaN margins count as
    worst (non-finite closed loop)."""
    require(df, [margin, *by], "worst case")
    idx = _margin(df, margin).groupby([df[b] for b in by], observed=True).idxmin()
    return df.loc[idx.to_numpy()]


def worst_row(df: pd.DataFrame, margin: str = "alpha_eval") -> pd.Series:
    """The one row of the smallest `margin` over all of `df` (NaN counts as worst)."""
    require(df, [margin], "worst case")
    return df.loc[_margin(df, margin).idxmin()]


__all__ = [
    "AXIS_ANGLE",
    "Grid",
    "LARGER_IS_BETTER",
    "MAX_LEVELS",
    "MissingColumns",
    "PoleView",
    "achieved_poles",
    "align",
    "apply_filters",
    "better_is_larger",
    "binned_median",
    "case_label",
    "cell_summary",
    "cells",
    "coeff_columns",
    "derive",
    "edges",
    "grid",
    "has_achieved",
    "label",
    "largest_displacement",
    "match_poles",
    "mode_values",
    "numeric",
    "pole_columns",
    "pole_displacements",
    "pole_view",
    "requested_poles",
    "require",
    "shared_levels",
    "varies",
    "worst_case",
    "worst_row",
]
