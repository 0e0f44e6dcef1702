"""Figures of operability envelopes, from the stored `cells.parquet` / `compare.parquet` / `worst.parquet`
of `uavland envelope` (`uavland_jax.envelope.load_envelope`).

- `envelope_map`: success probability of one case over two grid axes (e.g. Hs x Tp), with the
  contour where it crosses a level;
- `envelope_polar`: over wind speed (radius) x the direction the wind comes FROM relative to the
  deck's x axis (0 at the top, clockwise), as ship-helicopter operating limit (SHOL) diagrams draw
  it (the config's direction is where the wind blows towards; from = towards + 180 deg);
- `boundaries`: the level crossing of every case on one plane (cartesian or polar);
- `reason_map`: the dominant failure reason per cell;
- `difference_map`: the paired difference in success probability against the reference, cells
  whose interval excludes 0 marked;
- `worst_series`: the re-flown worst seed of a cell: path deviation, tilt, deck displacement, air
  velocity.

Axes other than the two drawn are held at their first grid value (`slice_cells`). Every function
takes `ax=` and returns a `Drawn`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from uavland_jax.plots.base import Drawn, new_axes, new_panels

REASON_COLORS = {"ok": "#2ca02c", "timeout": "#7f7f7f", "diverged": "#000000", "nonfinite": "#8c564b",
                 "tilt": "#d62728", "path_deviation": "#ff7f0e", "torque": "#9467bd", "saturation_time": "#e377c2",
                 "rel_speed": "#1f77b4"}
AXIS_LABELS = {"Hs": "Hs [m]", "Tp": "Tp [s]", "gamma": "gamma", "heading_deg": "wave heading [deg]",
               "wind_speed": "wind speed [m/s]", "wind_direction_deg": "wind towards [deg]",
               "turbulence_intensity": "turbulence intensity", "gust_amplitude": "gust amplitude [m/s]",
               "gust_length": "gust length [m]", "gust_onset": "gust onset [s]"}


def slice_cells(frame: pd.DataFrame, x: str, y: str, axes: list[str]) -> pd.DataFrame:
    """The rows of `frame` with every axis other than x and y at its first (smallest) value."""
    keep = np.ones(len(frame), bool)
    for a in axes:
        if a not in (x, y):
            keep &= np.isclose(frame[a].to_numpy(), np.min(frame[a].to_numpy()))
    return frame[keep]


def _grid(frame: pd.DataFrame, x: str, y: str, value: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    piv = frame.pivot_table(index=y, columns=x, values=value, aggfunc="first")
    return piv.columns.to_numpy(float), piv.index.to_numpy(float), piv.to_numpy(float)


def _edges(v: np.ndarray) -> np.ndarray:
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]])


def envelope_map(cells: pd.DataFrame, case: str, x: str, y: str, axes: list[str], level: float | None = None,
                 ax: Any = None, value: str = "p") -> Drawn:
    """Success probability (or `value`) of `case` over (x, y); handles mesh, colorbar, contour."""
    ax = new_axes(ax)
    f = slice_cells(cells[cells["case"] == case], x, y, axes)
    xs, ys, z = _grid(f, x, y, value)
    mesh = ax.pcolormesh(_edges(xs), _edges(ys), z, vmin=0, vmax=1, cmap="RdYlGn", shading="flat")
    cbar = ax.figure.colorbar(mesh, ax=ax, label="success probability" if value == "p" else value)
    for i, yy in enumerate(ys):
        for j, xx in enumerate(xs):
            if np.isfinite(z[i, j]):
                ax.text(xx, yy, f"{z[i, j]:.2f}", ha="center", va="center", fontsize=7)
    handles = {"mesh": mesh, "colorbar": cbar}
    if level is not None and len(xs) > 1 and len(ys) > 1:
        handles["contour"] = ax.contour(xs, ys, z, levels=[level], colors="k", linewidths=1.5)
    ax.set_xlabel(AXIS_LABELS.get(x, x))
    ax.set_ylabel(AXIS_LABELS.get(y, y))
    ax.set_title(case, fontsize=9)
    return Drawn((ax,), handles)


def _polar_grid(f: pd.DataFrame, speed: str, direction: str, value: str):
    xs, rs, z = _grid(f, direction, speed, value)  # columns: direction (towards), rows: speed
    frm = np.mod(xs + 180.0, 360.0)
    order = np.argsort(frm)
    frm, z = frm[order], z[:, order]
    step = 360.0 / len(frm) if len(frm) > 1 else 360.0
    th_edges = np.radians(np.concatenate([frm - step / 2, [frm[-1] + step / 2]]))
    r_edges = np.clip(_edges(rs), 0.0, None)
    return frm, rs, z, th_edges, r_edges


def _polar_axes(ax: Any) -> Any:
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(5.0, 4.6), subplot_kw={"projection": "polar"})
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    return ax


def envelope_polar(cells: pd.DataFrame, case: str, axes: list[str], speed: str = "wind_speed",
                   direction: str = "wind_direction_deg", level: float | None = None, ax: Any = None,
                   value: str = "p") -> Drawn:
    """Success probability over wind speed x the direction the wind comes from (SHOL style; module
    docstring); handles mesh, colorbar, contour."""
    ax = _polar_axes(ax)
    f = slice_cells(cells[cells["case"] == case], speed, direction, axes)
    frm, rs, z, th_e, r_e = _polar_grid(f, speed, direction, value)
    mesh = ax.pcolormesh(th_e, r_e, z, vmin=0, vmax=1, cmap="RdYlGn", shading="flat")
    cbar = ax.figure.colorbar(mesh, ax=ax, label="success probability", pad=0.1)
    handles = {"mesh": mesh, "colorbar": cbar}
    if level is not None:
        handles["contour"] = _polar_contour(ax, frm, rs, z, level, color="k")
    ax.set_title(f"{case}\n(wind from, relative to deck x; radius {AXIS_LABELS.get(speed, speed)})", fontsize=8)
    return Drawn((ax,), handles)


def _polar_contour(ax: Any, frm: np.ndarray, rs: np.ndarray, z: np.ndarray, level: float, color: Any,
                   label: str | None = None) -> Any:
    if len(frm) < 2 or len(rs) < 2:
        return None
    th = np.radians(np.concatenate([frm, [frm[0] + 360.0]]))
    zz = np.concatenate([z, z[:, :1]], axis=1)
    return ax.contour(th, rs, zz, levels=[level], colors=[color], linewidths=1.5)


def boundaries(cells: pd.DataFrame, cases: list[str], x: str, y: str, axes: list[str], level: float,
               ax: Any = None, polar: bool = False) -> Drawn:
    """The contour p = level of every case on one plane; handles `contours` (case -> artist or None)."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    ax = _polar_axes(ax) if polar else new_axes(ax)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    out, legend = {}, []
    for i, case in enumerate(cases):
        color = colors[i % len(colors)]
        f = slice_cells(cells[cells["case"] == case], x, y, axes)
        if polar:
            frm, rs, z, _, _ = _polar_grid(f, x, y, "p")
            out[case] = _polar_contour(ax, frm, rs, z, level, color)
        else:
            xs, ys, z = _grid(f, x, y, "p")
            out[case] = ax.contour(xs, ys, z, levels=[level], colors=[color], linewidths=1.5) \
                if len(xs) > 1 and len(ys) > 1 and np.nanmin(z) < level < np.nanmax(z) else None
        legend.append(Line2D([], [], color=color, label=case + ("" if out[case] is not None and
                                                                (polar or np.nanmin(z) < level) else
                                                                " (no crossing)")))
    ax.legend(handles=legend, fontsize=7, loc="upper right", bbox_to_anchor=(1.0, -0.08) if polar else None)
    if not polar:
        ax.set_xlabel(AXIS_LABELS.get(x, x))
        ax.set_ylabel(AXIS_LABELS.get(y, y))
    ax.set_title(f"success probability = {level:g}", fontsize=9)
    return Drawn((ax,), {"contours": out})


def reason_map(cells: pd.DataFrame, case: str, x: str, y: str, axes: list[str], ax: Any = None,
               polar: bool = False) -> Drawn:
    """The dominant failure reason per cell ("ok" where no seed failed) with its share of the seeds."""
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    ax = _polar_axes(ax) if polar else new_axes(ax)
    names = list(REASON_COLORS)
    f = slice_cells(cells[cells["case"] == case], x, y, axes).copy()
    f["code"] = [names.index(n) for n in f["dominant_name"]]
    f["share"] = [row[f"n_{row['dominant_name']}"] / row["n"] for _, row in f.iterrows()]
    cmap = ListedColormap(list(REASON_COLORS.values()))
    if polar:
        frm, rs, z, th_e, r_e = _polar_grid(f, x, y, "code")
        mesh = ax.pcolormesh(th_e, r_e, z, cmap=cmap, vmin=-0.5, vmax=len(names) - 0.5, shading="flat")
    else:
        xs, ys, z = _grid(f, x, y, "code")
        _, _, share = _grid(f, x, y, "share")
        mesh = ax.pcolormesh(_edges(xs), _edges(ys), z, cmap=cmap, vmin=-0.5, vmax=len(names) - 0.5, shading="flat")
        for i, yy in enumerate(ys):
            for j, xx in enumerate(xs):
                ax.text(xx, yy, f"{share[i, j]:.0%}", ha="center", va="center", fontsize=7, color="w")
        ax.set_xlabel(AXIS_LABELS.get(x, x))
        ax.set_ylabel(AXIS_LABELS.get(y, y))
    present = sorted(set(f["dominant_name"]), key=names.index)
    ax.legend(handles=[Patch(color=REASON_COLORS[n], label=n) for n in present], fontsize=7, loc="upper right",
              bbox_to_anchor=(1.35, 1.0) if polar else None)
    ax.set_title(f"{case}: dominant failure reason", fontsize=9)
    return Drawn((ax,), {"mesh": mesh})


def difference_map(compare: pd.DataFrame, case: str, x: str, y: str, axes: list[str], ax: Any = None) -> Drawn:
    """p_case - p_reference per cell (paired, Newcombe interval); '*' where the interval excludes 0."""
    ax = new_axes(ax)
    f = slice_cells(compare[compare["case"] == case], x, y, axes)
    xs, ys, z = _grid(f, x, y, "diff")
    _, _, lo = _grid(f, x, y, "diff_lo")
    _, _, hi = _grid(f, x, y, "diff_hi")
    mesh = ax.pcolormesh(_edges(xs), _edges(ys), z, vmin=-1, vmax=1, cmap="PuOr", shading="flat")
    cbar = ax.figure.colorbar(mesh, ax=ax, label="difference in success probability")
    for i, yy in enumerate(ys):
        for j, xx in enumerate(xs):
            star = "*" if lo[i, j] > 0 or hi[i, j] < 0 else ""
            ax.text(xx, yy, f"{z[i, j]:+.2f}{star}", ha="center", va="center", fontsize=7)
    ax.set_xlabel(AXIS_LABELS.get(x, x))
    ax.set_ylabel(AXIS_LABELS.get(y, y))
    ref = f["reference"].iloc[0] if len(f) else ""
    ax.set_title(f"{case} - {ref}", fontsize=9)
    return Drawn((ax,), {"mesh": mesh, "colorbar": cbar})


def worst_series(worst: pd.DataFrame, case: str, ax: Any = None) -> Drawn:
    """The worst seed's time series: tracked-point error, tilt, deck displacement, air velocity (4 panels)."""
    axs = new_panels(ax, 4, 1, (7.0, 7.5), sharex=True)
    s = worst[worst["case"] == case]
    t = s["t"].to_numpy()
    track = "r_ee" if len(s) and s["controller"].iloc[0] == "model_free" else "r_cm"  # the tracked point
    err = np.linalg.norm(s[[f"{track}_{a}" for a in "xyz"]].to_numpy() - s[[f"setpoint_{a}" for a in "xyz"]].to_numpy(),
                         axis=1)
    axs[0].plot(t, err)
    axs[0].set_ylabel("|r - r_d| [m]")
    phi, theta = s["euler_x"].to_numpy(), s["euler_y"].to_numpy()  # rad
    tilt = np.degrees(np.arccos(np.clip(np.cos(phi) * np.cos(theta), -1, 1)))
    axs[1].plot(t, tilt)
    axs[1].set_ylabel("tilt [deg]")
    for k, (key, lab) in enumerate((("deck", "deck point [m]"), ("v_air", "air velocity [m/s]"))):
        for a in "xyz":
            col = f"{key}_{a}"
            if col in s:
                axs[2 + k].plot(t, s[col].to_numpy(), label=a)
        axs[2 + k].set_ylabel(lab)
        axs[2 + k].legend(fontsize=7, ncol=3, loc="upper right")
    for a in axs:
        a.grid(True, lw=0.3)
    axs[-1].set_xlabel("t [s]")
    if len(s):
        axs[0].set_title(f"{case}: seed {int(s['seed'].iloc[0])} of cell {int(s['cell'].iloc[0])}", fontsize=9)
    return Drawn(tuple(axs), {})


__all__ = ["AXIS_LABELS", "REASON_COLORS", "boundaries", "difference_map", "envelope_map", "envelope_polar",
           "reason_map", "slice_cells", "worst_series"]
