"""The HTML page of an envelope study (`uavland envelope CONFIG --out DIR`), from its stored files only.

Sections: the finding (which case has the larger envelope, by how much), provenance (command,
date, commit, machine, size), the criterion, a table per case (pooled success with its Wilson
interval, the cells at or above the report's success level, the dominant failure reasons), the
paired comparison against the reference (mean difference, cells where the interval excludes 0),
and the figures of `uavland_jax.plots.envelope`. A page of the same style as `report.page`
(`write_index` lists it).
"""

from __future__ import annotations

import html
import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from uavland_jax.report.page import DESCRIPTION_META, FINDING_META, PNG_DPI, THUMBNAIL_META, _head
from uavland_jax.report.tables import table_html


def case_table(cells: pd.DataFrame, level: float, confidence: float) -> pd.DataFrame:
    """Per case: rollouts, pooled success with its Wilson interval, cells with p >= level, top reasons."""
    from uavland_jax.envelope.criterion import REASON_NAMES
    from uavland_jax.envelope.stats import wilson

    rows = []
    for case, f in cells.groupby("case", sort=False):
        n, k = int(f["n"].sum()), int(f["k"].sum())
        lo, hi = wilson(k, n, confidence)
        fails = {name: int(f[f"n_{name}"].sum()) for code, name in REASON_NAMES.items() if code > 0}
        top = ", ".join(f"{name} {c}" for name, c in sorted(fails.items(), key=lambda kv: -kv[1]) if c > 0)
        rows.append({"case": case, "rollouts": n, "success": k / n, "wilson_lo": float(lo), "wilson_hi": float(hi),
                     f"cells p>={level:g}": f"{int((f['p'] >= level).sum())} / {len(f)}",
                     f"cells lower bound>={level:g}": int((f["wilson_lo"] >= level).sum()),
                     "failures by first reason": top or "none"})
    return pd.DataFrame(rows)


def compare_table(compare: pd.DataFrame) -> pd.DataFrame:
    """Per case against the reference: mean paired difference, cells where the interval is above / below 0."""
    rows = []
    for case, f in compare.groupby("case", sort=False):
        rows.append({"case": case, "reference": f["reference"].iloc[0], "mean diff": float(f["diff"].mean()),
                     "cells better (lo > 0)": int((f["diff_lo"] > 0).sum()),
                     "cells worse (hi < 0)": int((f["diff_hi"] < 0).sum()), "cells": len(f)})
    return pd.DataFrame(rows)


def finding(table: pd.DataFrame, level: float) -> str:
    """One line: the case(s) with the most cells at p >= level (every case that ties for the most is
    named) and the pooled success of each case."""
    if table.empty:
        return ""
    col = f"cells p>={level:g}"
    count = table[col].str.split(" / ").str[0].astype(int).to_numpy()
    top = table[count == count.max()]
    if len(top) == len(table) and len(table) > 1:
        head = f"every case has the same number of cells at p >= {level:g} ({top.iloc[0][col]})"
    elif len(top) > 1:
        head = f"largest envelope at p >= {level:g}, tied: {', '.join(top['case'])} ({top.iloc[0][col]} cells each)"
    else:
        head = f"largest envelope at p >= {level:g}: {top.iloc[0]['case']} ({top.iloc[0][col]} cells)"
    parts = "; ".join(f"{r['case']} {100 * r['success']:.0f} % ({r[col]} cells)" for _, r in table.iterrows())
    return f"{head}; pooled success: {parts}"


def write_envelope_report(path: str | Path, out: str | Path, dpi: int = PNG_DPI,
                          log: Callable[[str], None] | None = None) -> Path:
    """Write `index.html` and its PNGs for an envelope results folder; return the page's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from uavland_jax.envelope.runner import load_envelope
    from uavland_jax.plots import envelope as pe

    log = log or (lambda s: None)
    manifest, cells, compare, _rows, worst = load_envelope(path)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cfg = manifest["config"]
    level = float(cfg["report"]["success_level"])
    confidence = float(manifest["confidence"])
    axes = list(manifest["axes"])
    varying = [a for a in axes if len(manifest["axes"][a]["values"]) > 1]
    cases = manifest["cases"]
    table = case_table(cells, level, confidence)
    line = finding(table, level)
    name = manifest["name"]
    mach = manifest["machine"]
    parts = [f"<h1>uavland envelope: {html.escape(name)}</h1>"]
    if manifest.get("description"):
        parts.append(f"<p>{html.escape(manifest['description'])}</p>")
    if line:
        parts.append(f"<p class='finding'>Finding: {html.escape(line)}</p>")
    prov = pd.DataFrame([
        ("command", manifest.get("command") or "-"), ("date", manifest["date"]), ("commit", manifest["commit"]),
        ("machine", f"{mach['cpu']}, {mach['cores']} cores; {mach['devices']}"),
        ("versions", ", ".join(f"{k} {v}" for k, v in sorted(manifest["versions"].items()))),
        ("size", f"{manifest['cells']} cells x {manifest['seeds']} seeds (seeds {manifest['seed_values'][0]}.."
                 f"{manifest['seed_values'][1]}, the same in every cell and case) x {len(cases)} cases = "
                 f"{manifest['rollouts']} rollouts of {manifest['t_final_s']:g} s at {1 / manifest['dt_s']:g} Hz, "
                 f"{manifest['level']} level"),
        ("time", f"{manifest['timings']['total_s']:.0f} s in all (compiling included), summaries written after "
                 f"{manifest['timings']['summaries_written_s']:.0f} s"),
        ("axes", "; ".join(f"{a} [{v['unit']}] = {v['values']}" for a, v in manifest["axes"].items()) or "none"),
        ("design models", ", ".join(f"{c}: {m}" for c, m in manifest["models"].items())),
    ], columns=["item", "value"])
    parts.append("<h2>Provenance</h2>" + table_html(prov))
    crit = pd.DataFrame([(k, v if np.isfinite(v) else "not checked") for k, v in manifest["criterion"].items()],
                        columns=["limit", "value"])
    parts.append("<h2>Landing criterion</h2><p>A rollout succeeds when it completes the scenario within its "
                 "timeouts and stays inside every limit over the window up to completion; a failed rollout "
                 "counts under the limit it broke first in time (docs/envelope.md).</p>" + table_html(crit))
    parts.append(f"<h2>Cases</h2><p>Pooled over all cells (Wilson {confidence:.0%} interval); a cell counts "
                 f"when its success probability is at least {level:g}.</p>" + table_html(table))
    if compare is not None and len(compare):
        parts.append(f"<h2>Paired comparison</h2><p>Against <code>{html.escape(manifest['reference'])}</code> on the "
                     f"same seeds (common random numbers): per cell the difference of the success probabilities "
                     f"with Newcombe's paired interval (method 10, {confidence:.0%}).</p>"
                     + table_html(compare_table(compare)))
    parts.append("<details><summary>config</summary><pre>" + html.escape(json.dumps(cfg, indent=2)) +
                 "</pre></details>")
    figs: list[tuple[str, Callable[[], object], str]] = []
    polar = "wind_speed" in varying and "wind_direction_deg" in varying
    if polar:
        x, y = "wind_speed", "wind_direction_deg"
    elif len(varying) >= 2:
        x, y = varying[0], varying[1]
    else:
        x = y = None
    if x is not None:
        for case in cases:
            tag = case.replace("/", "_").replace(" ", "_").replace("+", "_")
            if polar:
                figs.append((f"envelope_{tag}.png", lambda c=case: pe.envelope_polar(cells, c, axes, level=level),
                             f"{case}: success probability over wind speed (radius) and the direction the wind comes "
                             f"from (0 deg: from ahead, clockwise), black line p = {level:g}."))
                figs.append((f"reasons_{tag}.png", lambda c=case: pe.reason_map(cells, c, x, y, axes, polar=True),
                             f"{case}: dominant failure reason per cell."))
            else:
                figs.append((f"envelope_{tag}.png", lambda c=case: pe.envelope_map(cells, c, x, y, axes, level=level),
                             f"{case}: success probability per cell over {x} x {y}, black line p = {level:g}."))
                figs.append((f"reasons_{tag}.png", lambda c=case: pe.reason_map(cells, c, x, y, axes),
                             f"{case}: dominant failure reason per cell and its share of the seeds."))
        figs.append(("boundaries.png", lambda: pe.boundaries(cells, cases, x, y, axes, level, polar=polar),
                     f"Where each case's success probability crosses {level:g}."))
        if compare is not None and len(compare) and not polar:
            for case in compare["case"].unique():
                tag = case.replace("/", "_").replace(" ", "_").replace("+", "_")
                figs.append((f"difference_{tag}.png", lambda c=case: pe.difference_map(compare, c, x, y, axes),
                             f"{case} minus the reference per cell; * where the paired interval excludes 0."))
    if worst is not None:
        for case in worst["case"].unique():
            tag = case.replace("/", "_").replace(" ", "_").replace("+", "_")
            s = worst[worst["case"] == case]
            figs.append((f"worst_{tag}.png", lambda c=case: pe.worst_series(worst, c),
                         f"{case}: the worst seed ({int(s['seed'].iloc[0])}) of its worst cell "
                         f"({int(s['cell'].iloc[0])}), re-flown with its time series: tracked-point error, tilt, "
                         f"deck displacement, air velocity."))
    drawn = []
    if figs:
        parts.append("<h2>Figures</h2>")
    for fname, draw, caption in figs:
        log(f"report: drawing {fname}")
        d = draw()
        fig = d.figure
        fig.tight_layout()
        fig.savefig(out / fname, dpi=dpi)
        plt.close(fig)
        drawn.append(fname)
        parts.append(f"<figure><img src='{fname}' alt='{html.escape(fname)}'><figcaption>{html.escape(caption)}"
                     f"</figcaption></figure>")
    animations = sorted(Path(path).glob("animation*.gif"))
    if animations:
        parts.append("<h2>Animations</h2>")
    for gif in animations:
        shutil.copyfile(gif, out / gif.name)
        note = ("the same rollout" if manifest["level"] == "mjx" else
                "the MJX re-flight of this hinge-level rollout: the same deck motion, wind and noise, flown by the "
                "arm and the UAV of the MJX level")
        parts.append(f"<figure><img src='{gif.name}' alt='{html.escape(gif.name)}'><figcaption>"
                     f"{html.escape(gif.name)}: rendered with MuJoCo by <code>uavland envelope-animate</code> "
                     f"({html.escape(note)}; docs/envelope.md).</figcaption></figure>")
    if not animations:
        parts.append("<p class='note'>No animation in the results folder: <code>uavland envelope-animate "
                     f"{html.escape(str(path))}</code> renders the worst rollout of a cell with MuJoCo.</p>")
    parts.append("</body></html>")
    thumb = "boundaries.png" if "boundaries.png" in drawn else (drawn[0] if drawn else "")
    metas = {DESCRIPTION_META: manifest.get("description", ""), FINDING_META: line, THUMBNAIL_META: thumb}
    page = out / "index.html"
    page.write_text(_head(f"uavland envelope: {name}", metas) + "\n" + "\n".join(parts))
    log(f"report: wrote {page} ({len(drawn)} figures)")
    return page


__all__ = ["case_table", "compare_table", "finding", "write_envelope_report"]
