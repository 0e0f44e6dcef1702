"""Section IV in an environment: the three controllers as printed and with base-motion compensation
and the disturbance observer, at the hinge level (`uavland paper --environment FILE.toml`).

`run_paper_environment` designs the three controllers (as `experiment.run_paper_experiment`),
flies the default scenario in the environment with each variant of `hinge_level.AUGMENTS` and
returns a table (one row per controller and variant: the Section IV metrics beside the disturbance
and saturation metrics) and the time series (the hinge level's columns plus the deck displacement,
the air velocity, the applied attitude torque and the observer's estimate).
`write_environment_report` stores both as parquet, the table as markdown, and draws the Figs. 8-10
layout per controller and variant and one figure of the environment itself.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uavland_jax.controllers import CONTROLLERS, design
from uavland_jax.environment.config import load_config
from uavland_jax.environment.hinge_level import AUGMENTS, Augment, EnvMetrics, EnvTrajectory, ObserverGains, rollout_env
from uavland_jax.environment.model import Environment
from uavland_jax.experiment import plot_timeseries, series_frame, table_row
from uavland_jax.plant import Plant
from uavland_jax.rollout import Sim
from uavland_jax.scenario import Scenario

_ENV_SERIES = {"deck": "deck", "v_air": "v_air", "tau_att": "tau_att", "d_hat": "d_hat"}


def metric_columns(m: EnvMetrics) -> dict[str, float]:
    """The disturbance and saturation metrics of one run as named scalars."""
    cols = {"sat_thrust": float(m.sat_thrust), "excess_thrust": float(m.excess_thrust),
            "peak_excursion": float(m.peak_excursion), "peak_wind_force": float(m.peak_wind_force)}
    for i, axis in enumerate("xyz"):
        cols[f"sat_torque_{axis}"] = float(m.sat_torque[i])
        cols[f"excess_torque_{axis}"] = float(m.excess_torque[i])
    return cols


def env_series_frame(controller: str, variant: str, traj: EnvTrajectory) -> pd.DataFrame:
    """`experiment.series_frame` of one run plus `variant` and the environment's x/y/z columns."""
    frame = series_frame(controller, traj.base)
    frame.insert(1, "variant", variant)
    for key, name in _ENV_SERIES.items():
        values = np.asarray(getattr(traj, key))
        for i, axis in enumerate("xyz"):
            frame[f"{name}_{axis}"] = values[:, i]
    return frame


def run_paper_environment(environment: Environment, plant: Plant | None = None, model: str = "paper",
                          scenario: Scenario | None = None, sim: Sim | None = None, *, t_max: float | None = None,
                          variants: tuple[Augment, ...] = AUGMENTS, observer: ObserverGains | None = None,
                          description: str = "") -> tuple[pd.DataFrame, pd.DataFrame]:
    """Fly the three controllers and their variants in `environment` at the hinge level.

    Args:
      environment: one `Environment`. plant, model, scenario, sim, t_max: as
        `experiment.run_paper_experiment`. variants: the controller additions to compare.
      observer: the disturbance observer's gains (default `ObserverGains.default()`).
      description: written into the table's `environment` column.

    Returns:
      (table, series): one row per (controller, variant) with `experiment.table_row`'s columns,
      `variant`, `environment` and `metric_columns`; series in long format with `variant`.
    """
    plant = Plant.ardrone() if plant is None else plant
    scenario = Scenario.default() if scenario is None else scenario
    sim = Sim() if sim is None else sim
    if t_max is not None:
        sim = dataclasses.replace(sim, t_final=float(t_max))
    rows, series = [], []
    for controller in CONTROLLERS:
        d = design(plant, controller, model=model)
        for aug in variants:
            traj, m = rollout_env(plant, d.K, scenario, controller, environment, sim, aug, observer)
            row = table_row(controller, model, m.base, bool(np.asarray(d.ok)))
            row.update(variant=aug.name, environment=description, **metric_columns(m))
            rows.append(row)
            series.append(env_series_frame(controller, aug.name, traj))
    return pd.DataFrame(rows), pd.concat(series, ignore_index=True)


def mjx_metric_columns(m: Any, k: int) -> dict[str, float]:
    """The MJX level's disturbance and saturation metrics of batch member k (`mjx_level.EnvMetrics`)
    as named scalars: the hinge level's names (`metric_columns`) plus the joints and the base."""
    v = lambda name: np.asarray(getattr(m, name))[k]  # noqa: E731
    cols = {"sat_thrust": float(v("sat_thrust")), "excess_thrust": float(v("excess_thrust")),
            "peak_excursion": float(v("peak_excursion")), "peak_wind_force": float(v("peak_wind_force")),
            "base_follow": float(v("base_follow")), "joint_status": int(v("joint_status"))}
    for i, axis in enumerate("xyz"):
        cols[f"sat_torque_{axis}"] = float(v("sat_torque")[i])
        cols[f"excess_torque_{axis}"] = float(v("excess_torque")[i])
    for j in range(7):
        cols[f"sat_joint_{j + 1}"] = float(v("sat_joint")[j])
        cols[f"excess_joint_{j + 1}"] = float(v("excess_joint")[j])
        cols[f"joint_excess_{j + 1}"] = float(v("joint_excess")[j])
        cols[f"joint_excess_start_{j + 1}"] = float(v("joint_excess_start")[j])
    return cols


def run_paper_environment_mjx(environment: Environment, plant: Plant | None = None, model: str = "paper",
                              scenario: Scenario | None = None, *, t_max: float | None = None,
                              variants: tuple[Augment, ...] = AUGMENTS, observer: ObserverGains | None = None,
                              description: str = "", every: int = 10,
                              dtype: Any = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """`run_paper_environment` at the MJX level (`environment.mjx_level`): the three controllers x
    the variants as one batch of MJX rollouts (one program), the variants through
    `mjx_level.Compensation.of`.

    Returns:
      (table, series) as `run_paper_environment`, with `level` = "mjx", the arm's torque columns
      (`tau_peak`, `tau_peak_1..7`) and `mjx_metric_columns`; series at every `every`-th tick with
      the joint torques `tau_1..7` and the environment's columns.
    """
    import jax.numpy as jnp

    from uavland_jax.arm.control import OuterGains, from_design
    from uavland_jax.environment.mjx_level import Compensation, rollout_env_mjx
    from uavland_jax.results import result_row, series_frame

    plant = Plant.ardrone() if plant is None else plant
    scenario = Scenario.default() if scenario is None else scenario
    designs = {c: design(plant, c, model=model) for c in CONTROLLERS}
    members = [(c, aug) for c in CONTROLLERS for aug in variants]
    gains = {c: from_design(c, d) for c, d in designs.items()}
    outer = OuterGains(K=jnp.stack([gains[c].K for c, _ in members]),
                       use_cm=jnp.stack([gains[c].use_cm for c, _ in members]))
    comps = [Compensation.of(aug) for _, aug in members]
    comp = Compensation(*(jnp.stack([getattr(c, f) for c in comps]) for f in ("bias", "feedforward", "observer")))
    metrics, rec = rollout_env_mjx(plant, outer, environment, comp, scenario=scenario, observer=observer,
                                   t_max=t_max, record=True, dtype=jnp.float64 if dtype is None else dtype)
    rows, series = [], []
    for k, (controller, aug) in enumerate(members):
        row = result_row(controller, model, metrics.base, bool(np.asarray(designs[controller].ok)), level="mjx",
                         index=k)
        row.update(variant=aug.name, environment=description, **mjx_metric_columns(metrics, k))
        rows.append(row)
        r = {f: np.asarray(getattr(rec, f))[k, ::every] for f in rec._fields}
        q = dict(t=r["t"], r_cm=r["r_cm"], r_ee=r["r_ee"], euler=r["Phi"], w=r["w"], a_EE=r["u"][:, :3],
                 d_tau_att=r["u"][:, 3:], setpoint=r["target"], segment=r["idx"], tau=r["ctrl"][:, :7])
        frame = series_frame(controller, q)
        frame.insert(1, "variant", aug.name)
        for key, values in (("deck", r["deck"]), ("v_air", r["v_air"]), ("tau_att", r["ctrl"][:, 8:11]),
                            ("d_hat", r["d_hat"])):
            for i, axis in enumerate("xyz"):
                frame[f"{key}_{axis}"] = values[:, i]
        series.append(frame)
    return pd.DataFrame(rows), pd.concat(series, ignore_index=True)


def format_environment_table(table: pd.DataFrame) -> str:
    """Markdown: the Section IV metrics and the disturbance / saturation metrics per controller and variant."""
    head = ("| controller | variant | status | time [s] | MSE pos [m^2] | MSE att [deg^2] | max path dev [cm] | "
            "peak tilt [deg] | peak r_ddot_EE [m/s^2] | torque sat. x/y/z [%] | peak torque excess [N m] | "
            "thrust sat. [%] | arm excursion [m] | peak wind force [N] |")
    mjx = "joint_status" in table
    if mjx:  # the MJX level's joints and base
        head += " joint torque sat. (max) [%] | joint range | base follow [m] |"
    lines = [head, "|" + " --- |" * (17 if mjx else 14)]

    def num(v: Any, fmt: str) -> str:
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)

    for r in table.to_dict("records"):
        sat = "/".join(num(100 * r[f"sat_torque_{a}"], ".1f") for a in "xyz")
        excess = max(r[f"excess_torque_{a}"] for a in "xyz")
        lines.append(
            f"| {r['controller']} | {r['variant']} | {r['status_name']} | {num(r['t_complete'], '.2f')} | "
            f"{num(r['mse_pos'], '.4f')} | {num(r['mse_att'], '.3f')} | {num(100 * r['max_path_dev'], '.2f')} | "
            f"{num(r['peak_tilt'], '.2f')} | {num(r['peak_acc'], '.2f')} | {sat} | {num(excess, '.3f')} | "
            f"{num(100 * r['sat_thrust'], '.1f')} | {num(r['peak_excursion'], '.3f')} | "
            f"{num(r['peak_wind_force'], '.2f')} |"
            + (f" {num(100 * max(r[f'sat_joint_{j}'] for j in range(1, 8)), '.1f')} | "
               f"{_joint_range(r)} | {num(r['base_follow'], '.1e')} |" if mjx else ""))
    return "\n".join(lines) + "\n"


def _joint_range(r: dict[str, Any]) -> str:
    """'in range', or the joints outside their range from the start (the home posture) and those
    that left it, each with its largest excursion [deg]."""
    joints = range(1, 8)
    start = [j for j in joints if r.get(f"joint_excess_start_{j}", 0.0) > 0]
    left = [j for j in joints if r[f"joint_excess_{j}"] > 0 and j not in start]
    parts = []
    if start:
        parts.append("outside from the start: " + ", ".join(
            f"q{j} by {math.degrees(r[f'joint_excess_{j}']):.1f} deg" for j in start))
    if left:
        parts.append("left: " + ", ".join(f"q{j} by {math.degrees(r[f'joint_excess_{j}']):.1f} deg" for j in left))
    return "; ".join(parts) or "in range"


def plot_environment(series: pd.DataFrame, axes: Any = None, t_max: float | None = None) -> Any:
    """The environment of one run: deck-point displacement, air velocity, attitude torque applied."""
    import matplotlib.pyplot as plt

    first = series.iloc[0]
    s = series[(series["controller"] == first["controller"]) & (series["variant"] == first["variant"])]
    if t_max is not None:
        s = s[s["t"] <= t_max]
    if axes is None:
        _, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    t = s["t"].to_numpy()
    for ax, (key, label) in zip(axes, (("deck", "deck point [m]"), ("v_air", "air velocity [m/s]")), strict=True):
        for axis in "xyz":
            ax.plot(t, s[f"{key}_{axis}"].to_numpy(), label=axis)
        ax.set_ylabel(label)
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=3)
    axes[-1].set_xlabel("t [s]")
    return axes


def write_environment_report(out: str, environment_file: str | Path, plant: Plant | None = None,
                             model: str = "paper", *, t_max: float | None = None,
                             level: str = "hinge") -> pd.DataFrame:
    """Load an `[environment]` file, run `run_paper_environment` (level "hinge") or
    `run_paper_environment_mjx` (level "mjx") and write comparison.{md,parquet},
    timeseries.parquet, fig_<controller>_<variant>.png and fig_environment.png to `out`.

    Returns the table. Raises ValueError for a bad environment file (the message names the key).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plant = Plant.ardrone() if plant is None else plant
    cfg = load_config(environment_file)
    env = cfg.build(dt=Sim().dt, base_dir=Path(environment_file).parent, m=float(plant.m), g=float(plant.g))
    os.makedirs(out, exist_ok=True)
    if level not in ("hinge", "mjx"):
        raise ValueError(f"level: expected 'hinge' or 'mjx', found {level!r}")
    if level == "mjx":
        table, series = run_paper_environment_mjx(env, plant, model, t_max=t_max, description=cfg.description)
    else:
        table, series = run_paper_environment(env, plant, model, t_max=t_max, description=cfg.description)
    table.to_parquet(os.path.join(out, "comparison.parquet"), index=False)
    series.to_parquet(os.path.join(out, "timeseries.parquet"), index=False)
    with open(os.path.join(out, "comparison.md"), "w") as f:
        f.write(f"Environment: {cfg.description or Path(environment_file).name} ({level} level)\n\n")
        f.write(format_environment_table(table))
    stored = pd.read_parquet(os.path.join(out, "timeseries.parquet"))
    horizon = float(table["t_end"].max()) + 3.0
    for (controller, variant), s in stored.groupby(["controller", "variant"], sort=False):
        axes = plot_timeseries(s, controller, t_max=horizon, level=level)
        axes[0].set_title(f"{controller} ({variant}): {level} level in {cfg.description or 'the environment'}")
        axes[0].figure.tight_layout()
        tag = variant.replace(" ", "_").replace("+", "_")
        axes[0].figure.savefig(os.path.join(out, f"fig_{controller}_{tag}.png"), dpi=110)
        plt.close(axes[0].figure)
    axes = plot_environment(stored, t_max=horizon)
    axes[0].figure.tight_layout()
    axes[0].figure.savefig(os.path.join(out, "fig_environment.png"), dpi=110)
    plt.close(axes[0].figure)
    return table


__all__ = ["env_series_frame", "format_environment_table", "metric_columns", "mjx_metric_columns",
           "plot_environment", "run_paper_environment", "run_paper_environment_mjx", "write_environment_report"]
