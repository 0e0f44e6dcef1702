"""The rollouts behind a cell as an animation: one rollout of an envelope study re-flown at the MJX
level with its qpos recorded, rendered with MuJoCo (`arm.render`) as a GIF or MP4.

    uavland envelope-animate results/envelope_sea --out results/envelope_sea/animation.gif
    uavland envelope-animate results/envelope_sea --case "decoupling/as printed" --cell 11 --seed 3

Which rollout (`pick`): the case given, else the first of the study's `report.worst`, else the case
with the lowest pooled success; its cell given, else its worst cell (lowest success probability,
then the lower cell index, as the worst series); its seed given, else, with `metric` (a `Verdict`
field, needs the study's rows), the seed with the largest value of that metric in the cell, else,
with rows, among the seeds that failed for the cell's dominant reason the one that failed first,
else the cell's `worst_seed` (`summary.cell_summary`).

At which level: the MJX level always. An MJX-level study's rollout is the same rollout (the same
cell environment, seed, design and variant through `environment.mjx_level`, to rounding). The hinge
level has no arm, and `uavland_jax.arm` has no inverse kinematics to place one under a hinge-level
pivot, so a hinge-level study's rollout is shown as the MJX re-flight of the same case, cell and
seed: the same deck motion, wind and sensor noise (common random numbers across the levels), flown
by the arm and the UAV of the MJX level (`animate` returns and the report states which).

The re-flight runs on MJX on a GPU and on the MJX level's MuJoCo C reference elsewhere (`refly`'s
engine: the same closed loop, equal to 1e-9 in qpos; one rollout in seconds where one MJX program
takes minutes to compile on a CPU). The frames are taken every `every` ticks (default: real time at
`fps`, slowed down or sped up to at most `max_frames` frames), the camera follows the arm's base and
a plate marks the deck under it (`arm.render.frames`); each frame carries the time and the case.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from uavland_jax.envelope.criterion import REASON_NAMES, Verdict


def pick(manifest: dict[str, Any], cells: pd.DataFrame, rows: pd.DataFrame | None = None, case: str | None = None,
         cell: int | None = None, seed: int | None = None, metric: str | None = None) -> dict[str, Any]:
    """(case, cell, seed, why) of the rollout to show (module docstring). ValueError names a bad choice."""
    cases = list(manifest["cases"])
    if case is None:
        worst = manifest["config"].get("report", {}).get("worst") or []
        if worst:
            case = worst[0]
        else:
            pooled = cells.groupby("case", sort=False)[["k", "n"]].sum()
            case = str((pooled["k"] / pooled["n"]).idxmin())
    if case not in cases:
        raise ValueError(f"case: expected one of {cases}, found {case!r}")
    mine = cells[cells["case"] == case]
    if cell is None:
        cell = int(mine.sort_values(["p", "cell"], kind="stable").iloc[0]["cell"])
    if cell not in set(mine["cell"].astype(int)):
        raise ValueError(f"cell: expected one of 0..{len(mine) - 1}, found {cell}")
    row = mine[mine["cell"] == cell].iloc[0]
    dominant = str(row["dominant_name"])
    if seed is not None:
        why = "seed given"
    elif metric is not None:
        if metric not in Verdict._fields:
            raise ValueError(f"metric: expected a Verdict field {list(Verdict._fields)}, found {metric!r}")
        if rows is None:
            raise ValueError("metric: needs the study's rows (output.rows = true), found no rows.parquet")
        r = rows[(rows["case"] == case) & (rows["cell"] == cell)]
        seed = int(r.loc[r[metric].astype(float).fillna(-np.inf).idxmax(), "seed"])
        why = f"largest {metric} in the cell"
    elif rows is not None and dominant != "ok":
        r = rows[(rows["case"] == case) & (rows["cell"] == cell) & (rows["reason"] == _code(dominant))]
        seed = int(r.sort_values(["t_fail", "seed"], kind="stable").iloc[0]["seed"])
        why = f"first to fail by the dominant reason ({dominant})"
    else:
        seed = int(row["worst_seed"])
        why = "the cell's worst seed" + (f" (dominant reason {dominant})" if dominant != "ok" else "")
    return {"case": case, "cell": int(cell), "seed": int(seed), "why": why, "dominant": dominant}


def _code(name: str) -> int:
    return {v: k for k, v in REASON_NAMES.items()}[name]


def config_of(manifest: dict[str, Any]) -> dict[str, Any]:
    """The study's config as `envelope.config.parse` reads it, from the manifest's dump (which adds
    each axis spec's `kind` and its unset keys)."""
    data = dict(manifest["config"])
    data["axes"] = {k: {f: v for f, v in spec.items() if f != "kind" and v is not None}
                    for k, spec in data.get("axes", {}).items()}
    return data


class Reflight(NamedTuple):
    """One rollout flown again: qpos (n, nq) and t (n,) [s] per tick, the episode's status name and
    end t_end [s], the MuJoCo C model to render it with, and the engine that flew it."""

    qpos: np.ndarray
    t: np.ndarray
    status: str
    t_end: float
    model: Any
    engine: str


def refly(manifest: dict[str, Any], case: str, cell: int, seed: int, base_dir: str | Path = ".", plant: Any = None,
          scenario: Any = None, engine: str = "auto") -> Reflight:
    """One rollout of a study flown again at the MJX level with its qpos recorded (module docstring).

    Args:
      engine: "mjx" (`mjx_level.rollout_env_mjx`), "c" (its MuJoCo C reference,
        `mjx_reference.rollout_c_env`: the same closed loop, equal to 1e-9 in qpos, in float64) or
        "auto": MJX on a GPU, C elsewhere, where one MJX program takes minutes to compile and C
        flies the rollout in seconds.
    """
    import jax
    import jax.numpy as jnp

    from uavland_jax.arm import model as arm_model
    from uavland_jax.arm.control import from_K
    from uavland_jax.controllers import design
    from uavland_jax.envelope.config import cell_environments, parse
    from uavland_jax.envelope.runner import augment_of
    from uavland_jax.environment import mjx_level
    from uavland_jax.environment.hinge_level import ObserverGains
    from uavland_jax.episode import RUNNING, STATUS_NAMES, TIMEOUT
    from uavland_jax.plant import Plant
    from uavland_jax.scenario import Scenario

    if engine == "auto":
        engine = "mjx" if jax.default_backend() == "gpu" else "c"
    if engine not in ("mjx", "c"):
        raise ValueError(f"engine: expected 'auto', 'mjx' or 'c', found {engine!r}")
    cfg = parse(config_of(manifest), "the study's manifest")
    plant = Plant.ardrone() if plant is None else plant
    scenario = Scenario.default() if scenario is None else scenario
    dt, t_final = float(manifest["dt_s"]), float(manifest["t_final_s"])
    env_cells, _ = cell_environments(cfg, base_dir, dt=dt, m=float(plant.m), g=float(plant.g))
    env = jax.tree.map(lambda a: a[cell], env_cells).replace(seed=jnp.asarray(seed, jnp.int32))
    controller, variant = case.split("/", 1)
    outer = from_K(controller, design(plant, controller, model=cfg.model_for(controller)).K)
    comp = mjx_level.Compensation.of(augment_of(variant))
    if engine == "mjx":
        metrics, rec = mjx_level.rollout_env_mjx(plant, outer, env, comp, scenario=scenario,
                                                 observer=ObserverGains.default(), dt_sim=dt, t_max=t_final,
                                                 batch="map", dtype=jnp.dtype(cfg.dtype), record=True)
        qpos, t = np.asarray(rec.qpos), np.asarray(rec.t)
        status, t_end = int(np.asarray(metrics.base.status)), float(np.asarray(metrics.base.t_end))
    else:
        from uavland_jax.environment.mjx_reference import rollout_c_env

        n = int(round(t_final / dt))
        with jax.enable_x64(True):  # the signals in one jitted call (eagerly they take longer than its compile)
            sig = jax.jit(mjx_level.signals, static_argnums=(1, 2))(env, dt, n)
        tr = rollout_c_env(plant, outer, env, comp, t_final, scenario=scenario, observer=ObserverGains.default(),
                           dt_sim=dt, signals=sig)
        qpos, t = np.asarray(tr.qpos), np.asarray(tr.t)
        ended = np.flatnonzero(np.asarray(tr.status) != RUNNING)  # the episode's end: its first decided check
        status = int(tr.status[ended[0]]) if len(ended) else TIMEOUT
        t_end = float(t[ended[0]]) if len(ended) else len(t) * dt
    moving = env.deck is not None
    mj = arm_model.set_plant_c(arm_model.build(dt, moving), plant)
    if moving:
        r_pivot = mjx_level.system_env(dt, cfg.dtype, True)[4]
        arm_model.set_deck_c(mj, r_pivot, np.asarray(env.deck.lever, float))
    return Reflight(qpos=qpos, t=t, status=STATUS_NAMES[status], t_end=t_end, model=mj, engine=engine)


def _label(images: np.ndarray, lines: list[str]) -> np.ndarray:
    from PIL import Image, ImageDraw

    out = np.empty_like(images)
    for k, f in enumerate(images):
        im = Image.fromarray(f)
        ImageDraw.Draw(im).multiline_text((6, 4), lines[k], fill=(255, 255, 255))
        out[k] = np.asarray(im)
    return out


def animate(run_dir: str | Path, out: str | Path | None = None, case: str | None = None, cell: int | None = None,
            seed: int | None = None, metric: str | None = None, fps: float = 20.0, every: int | None = None,
            max_frames: int = 200, width: int = 480, height: int = 360, base_dir: str | Path = ".",
            plant: Any = None, scenario: Any = None, engine: str = "auto") -> dict[str, Any]:
    """Pick, re-fly and render one rollout of the study in `run_dir` (module docstring).

    Returns what was drawn: path, case, cell, seed, why, level (of the study), flown ("mjx"), engine
    ("mjx" or "c", `refly`), frames, every (ticks per frame), fps, t_end and status of the re-flight.
    """
    from uavland_jax.arm import render
    from uavland_jax.envelope.runner import load_envelope

    run_dir = Path(run_dir)
    manifest, cells, _, rows, _ = load_envelope(run_dir)
    choice = pick(manifest, cells, rows, case, cell, seed, metric)
    out = Path(out) if out is not None else run_dir / "animation.gif"
    render.gl_backend()  # fail before the re-flight when nothing can render
    fl = refly(manifest, choice["case"], choice["cell"], choice["seed"], base_dir, plant, scenario, engine)
    qpos, t = fl.qpos, fl.t
    dt = float(manifest["dt_s"])
    if every is None:
        every = max(1, int(round(1.0 / (fps * dt))), int(math.ceil(len(qpos) / max_frames)))
    idx = np.arange(0, len(qpos), every)
    images = render.frames(fl.model, qpos[idx], width, height)
    axes = ", ".join(f"{a} {v['values'][0] if len(v['values']) == 1 else _axis_value(cells, choice, a):g}"
                     for a, v in manifest["axes"].items())
    head = f"{choice['case']}, cell {choice['cell']}{' (' + axes + ')' if axes else ''}, seed {choice['seed']}"
    images = _label(images, [f"{head}\nt = {t[k]:5.2f} s" for k in idx])
    render.write_animation(str(out), images, fps)
    return {**choice, "path": str(out), "level": manifest["level"], "flown": "mjx", "engine": fl.engine,
            "frames": len(idx), "every": int(every), "fps": float(fps), "t_end": fl.t_end, "status": fl.status}


def _axis_value(cells: pd.DataFrame, choice: dict[str, Any], axis: str) -> float:
    r = cells[(cells["case"] == choice["case"]) & (cells["cell"] == choice["cell"])]
    return float(r[axis].iloc[0])


__all__ = ["Reflight", "animate", "config_of", "pick", "refly"]
