"""The paper's Section IV comparison, on the nonlinear hinged dynamics or the full arm system (MJX).

`run_paper_experiment` designs the three controllers (on the paper's or the exact linear model),
flies the default scenario with each and returns a table (one row per controller) and the time
series: at the "hinge" level with `rollout.rollout` (pivot acceleration exact), at the "mjx" level
with `arm.rollout.run_paper_mjx` (7-DoF arm under the torque law (21), whose per-tick records are
mapped onto the same series columns by `mjx_quantities`, plus the joint torques).
`write_paper_report` stores both as parquet, writes the table as markdown and draws figures in the
style of the paper's Figs. 6 and 8-10 (and the joint torques at the MJX level) from the stored parquet.
"""

from __future__ import annotations

import dataclasses
import math
import os
import warnings
from typing import Any

import numpy as np
import pandas as pd

from uavland_jax.controllers import CONTROLLERS, GAIN_NAMES, design
from uavland_jax.plant import Plant
from uavland_jax.rollout import STATUS_NAMES, Metrics, Sim, Trajectory, rollout
from uavland_jax.scenario import Scenario

# Section IV's reported values; the coupled controller's orientation MSE is not stated.
PAPER_RESULTS = {
    "model_free": {"paper_t_complete": 19.0, "paper_mse_pos": 0.028, "paper_mse_att": 3.77},
    "coupled": {"paper_t_complete": 17.0, "paper_mse_pos": 0.029, "paper_mse_att": math.nan},
    "decoupling": {"paper_t_complete": 20.0, "paper_mse_pos": 0.029, "paper_mse_att": 1.81},
}

_SERIES = {"r_cm": "r_cm", "r_ee": "r_ee", "euler": "euler", "w": "w", "a_EE": "a_EE",
           "d_tau_att": "d_tau_att", "setpoint": "setpoint"}
LEVELS = ("hinge", "mjx")
# Replaying the outer law on the recorded MJX states must give back the recorded joint torques: the
# MuJoCo C kinematics and the numpy law differ from MJX only in the order of float64 operations
# (the C reference test measures ~1e-15 in qpos); torques are O(40) N m, so 1e-6 N m is loose
# enough for any BLAS and tight enough to catch a wrong integral state or a one-tick lag (>= 1e-3).
REPLAY_CTRL_ATOL = 1e-6


def run_paper_experiment(plant: Plant | None = None, model: str = "paper", scenario: Scenario | None = None,
                         sim: Sim | None = None, *, level: str = "hinge",
                         t_max: float | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Design and fly the three controllers of Section III on the default scenario.

    Args:
      plant: one UAV (default `Plant.ardrone()`).
      model: "paper" or "exact": the linear model the gains are designed on.
      scenario: default `Scenario.default()`.
      sim: hinge-level rollout settings (default `Sim()`: 1 kHz, recorded at 100 Hz); at the MJX
        level only `record_every` is used (1 kHz control and simulation, `arm.rollout` defaults).
      level: "hinge" (nonlinear hinged UAV, pivot acceleration exact) or "mjx" (7-DoF arm + UAV).
      t_max: [s] simulated horizon (default `scenario.horizon()`); short ones for tests.

    Returns:
      (table, series): table has one row per controller with the metrics of `rollout.Metrics`,
      `status_name`, the design's `design_ok` and the paper's reported values (at the MJX level also
      `level`, `tau_peak`, `tau_peak_1..7` [N m]); series is long format (controller, t, and x/y/z
      columns per recorded quantity; at the MJX level also the joint torques `tau_1..7` [N m]).
    """
    if level not in LEVELS:
        raise ValueError(f"level: expected one of {LEVELS}, found {level!r}")
    plant = Plant.ardrone() if plant is None else plant
    scenario = Scenario.default() if scenario is None else scenario
    sim = Sim() if sim is None else sim
    if t_max is not None:
        sim = dataclasses.replace(sim, t_final=float(t_max))
    designs = {c: design(plant, c, model=model) for c in CONTROLLERS}
    if level == "mjx":
        return _run_mjx(plant, designs, model, scenario, sim.record_every, t_max)
    rows, series = [], []
    for controller, d in designs.items():
        traj, metrics = rollout(plant, d.K, scenario, controller, sim)
        rows.append(table_row(controller, model, metrics, bool(np.asarray(d.ok))))
        series.append(series_frame(controller, traj))
    return pd.DataFrame(rows), pd.concat(series, ignore_index=True)


def _run_mjx(plant: Plant, designs: dict[str, Any], model: str, scenario: Scenario, every: int,
             t_max: float | None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The MJX level of `run_paper_experiment`: one batched rollout, then its records as series."""
    import jax

    from uavland_jax.arm.control import ArmGains, from_design
    from uavland_jax.arm.rollout import run_paper_mjx

    arm = ArmGains.paper()
    table, rec = run_paper_mjx(plant, designs, scenario, model=model, arm=arm, t_max=t_max, return_record=True)
    series = []
    for k, (controller, d) in enumerate(designs.items()):
        one = jax.tree_util.tree_map(lambda x, k=k: x[k], rec)
        series.append(mjx_series_frame(controller, one, plant, from_design(controller, d), scenario, arm, every))
    return table, pd.concat(series, ignore_index=True)


def mjx_quantities(rec: Any, plant: Plant, outer: Any, scenario: Scenario | None = None, arm: Any = None,
                   every: int = 1) -> dict[str, np.ndarray]:
    """The hinge level's time-series quantities from one MJX rollout's per-tick `arm.rollout.Record`.

    The record holds the state the controller saw (qpos, qvel), the tracked point r, the Euler
    angles, the active set-point index and the actuator commands (tau_j, f_T, b_tau_att). From it:
    positions, velocities and the UAV body rate by MuJoCo C kinematics of the recorded state
    (`arm.reference.sense_c`); the integral states int r~ and int Phi~ by summing the recorded
    errors tick by tick, as the controller did; and the outer loop's output u = -K xi (r_ddot_EE,d,
    Delta tau_att) by evaluating the same law (`arm.control.control_law`, numpy) on them. The
    replay reproduces the recorded torques to `REPLAY_CTRL_ATOL` (checked; a warning if not).
    After a failure (diverged, nonfinite) MJX freezes the state but not the controller's
    integrators, so the recorded commands would keep ramping on a frozen state; from the failure
    tick on, every quantity is held at that tick's value, as the hinge level does (it freezes its
    integrators too).

    Args:
      rec: one configuration's Record (leading axis: ticks), numpy or jax arrays.
      plant: the UAV flown (scalar fields). outer: its `arm.control.OuterGains`.
      scenario: the scenario flown (default `Scenario.default()`). arm: the `ArmGains` flown
        (default `ArmGains.paper()`, `run_paper_mjx`'s default).
      every: keep every `every`-th tick (10: 100 Hz at the 1 kHz control rate).

    Returns:
      Arrays over the kept ticks: t (n,) [s]; r_cm, r_ee (n, 3) [m]; euler (n, 3) [rad]; w (n, 3)
      [rad/s] UAV body rate; a_EE (n, 3) [m/s^2] commanded r_ddot_EE,d; d_tau_att (n, 3) [N m];
      setpoint (n, 3) [m] of the tracked point; segment (n,); tau (n, 7) [N m] joint torques;
      f_T (n,) [N]; ctrl_error () [N m], the largest |replayed - recorded| actuator command.
    """
    import jax
    import mujoco

    from uavland_jax.arm import model as arm_model
    from uavland_jax.arm.control import ArmGains, CtrlState, control_law
    from uavland_jax.arm.reference import sense_c
    from uavland_jax.arm.scenario import DIVERGED, NONFINITE, coerce, moves

    to_np = lambda tree: jax.tree_util.tree_map(lambda x: np.asarray(x, np.float64), tree)  # noqa: E731
    p, o = to_np(plant), to_np(outer)
    a = to_np(ArmGains.paper() if arm is None else arm)
    t, r, Phi = np.asarray(rec.t, float), np.asarray(rec.r, float), np.asarray(rec.Phi, float)
    qpos, qvel, ctrl = np.asarray(rec.qpos, float), np.asarray(rec.qvel, float), np.asarray(rec.ctrl, float)
    idx = np.asarray(rec.idx, int)
    dt = float(t[1] - t[0]) if len(t) > 1 else 1e-3
    r_0 = r[0]
    r_d = r_0 + moves(coerce(scenario))[idx]
    # int r~ and int Phi~ before tick k: the controller's sums of dt (r_d - r) and -dt Phi up to k - 1
    int_r = np.concatenate([np.zeros((1, 3)), np.cumsum(dt * (r_d - r), axis=0)[:-1]])
    int_Phi = np.concatenate([np.zeros((1, 3)), np.cumsum(-dt * Phi, axis=0)[:-1]])
    m = arm_model.set_plant_c(arm_model.build(dt), plant)
    i = arm_model.ids(m)
    data = mujoco.MjData(m)
    keep = np.arange(0, len(t), max(int(every), 1))
    fail = np.flatnonzero(np.isin(np.asarray(rec.status), (DIVERGED, NONFINITE)))
    ticks = np.minimum(keep, fail[0]) if fail.size else keep             # held from the failure on
    out = {key: np.zeros((len(keep), 3)) for key in ("r_cm", "r_ee", "w", "a_EE", "d_tau_att")}
    err = 0.0
    for n, k in enumerate(ticks):
        data.qpos[:], data.qvel[:] = qpos[k], qvel[k]
        mujoco.mj_fwdPosition(m, data)
        mujoco.mj_fwdVelocity(m, data)
        sensed = sense_c(m, data, i)
        c_k, _, _, u = control_law(p, a, o, sensed, CtrlState(int_r[k], int_Phi[k]), r_0, r_d[k], dt, xp=np)
        if np.all(np.isfinite(ctrl[k])):
            err = max(err, float(np.max(np.abs(c_k - ctrl[k]))))
        out["r_cm"][n], out["r_ee"][n], out["w"][n] = sensed.r_CM, sensed.r_EE, sensed.w_b
        out["a_EE"][n], out["d_tau_att"][n] = u[:3], u[3:]
    if err > REPLAY_CTRL_ATOL:
        warnings.warn(f"MJX record replay: expected the replayed outer law to give the recorded actuator "
                      f"commands within {REPLAY_CTRL_ATOL} N m, found {err:.3g} N m; a_EE and d_tau_att "
                      f"in the series may be off", RuntimeWarning, stacklevel=2)
    n_arm = arm_model.N_ARM
    out.update(t=t[keep], euler=Phi[ticks], setpoint=r_d[ticks], segment=idx[ticks], tau=ctrl[ticks, :n_arm],
               f_T=ctrl[ticks, n_arm], ctrl_error=np.asarray(err))
    return out


def mjx_series_frame(controller: str, rec: Any, plant: Plant, outer: Any, scenario: Scenario | None = None,
                     arm: Any = None, every: int = 10) -> pd.DataFrame:
    """One MJX run in the long format of `series_frame` (same columns) plus `tau_1..tau_7` [N m].

    Quantities from `mjx_quantities` (arguments as there); `every` = 10 keeps 100 Hz, as the hinge
    level records.
    """
    q = mjx_quantities(rec, plant, outer, scenario, arm, every)
    cols: dict[str, Any] = {"controller": controller, "t": q["t"]}
    for key, name in _SERIES.items():
        for i, axis in enumerate("xyz"):
            cols[f"{name}_{axis}"] = q[key][:, i]
    cols["segment"] = q["segment"]
    for j in range(q["tau"].shape[1]):
        cols[f"tau_{j + 1}"] = q["tau"][:, j]
    return pd.DataFrame(cols)


def table_row(controller: str, model: str, metrics: Metrics, design_ok: bool) -> dict[str, Any]:
    """One row of the comparison table: metrics of one run, its status name and the paper's values."""
    row: dict[str, Any] = {"controller": controller, "model": model}
    row.update({name: np.asarray(getattr(metrics, name)).item() for name in Metrics._fields})
    row["status_name"] = STATUS_NAMES[row["status"]]
    row["design_ok"] = design_ok
    row["gains"] = ", ".join(dict.fromkeys(GAIN_NAMES[controller].values()))
    row.update(PAPER_RESULTS[controller])
    return row


def series_frame(controller: str, traj: Trajectory) -> pd.DataFrame:
    """One run's recorded time series in long format: controller, t, `<quantity>_<x|y|z>`, segment."""
    cols: dict[str, Any] = {"controller": controller, "t": np.asarray(traj.t)}
    for key, name in _SERIES.items():
        values = np.asarray(getattr(traj, key))
        for i, axis in enumerate("xyz"):
            cols[f"{name}_{axis}"] = values[:, i]
    cols["segment"] = np.asarray(traj.segment)
    return pd.DataFrame(cols)


def format_table(table: pd.DataFrame) -> str:
    """Markdown comparison table: simulation beside the paper's numbers."""
    torque = "tau_peak" in table
    head = ("| controller | gains | model | status | time [s] (paper) | MSE pos [m^2] (paper) | "
            "MSE att [deg^2] (paper) | max path dev [cm] | peak tilt [deg] | peak r_ddot_EE [m/s^2] |"
            + (" peak tau_j [N m] |" if torque else ""))
    lines = [head, "|" + " --- |" * (11 if torque else 10)]

    def num(v: float, fmt: str) -> str:
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else format(v, fmt)

    for r in table.to_dict("records"):
        lines.append(
            f"| {r['controller']} | {r['gains']} | {r['model']} | {r['status_name']} | "
            f"{num(r['t_complete'], '.2f')} ({num(r['paper_t_complete'], '.0f')}) | "
            f"{num(r['mse_pos'], '.4f')} ({num(r['paper_mse_pos'], '.3f')}) | "
            f"{num(r['mse_att'], '.3f')} ({num(r['paper_mse_att'], '.2f')}) | "
            f"{num(100 * r['max_path_dev'], '.2f')} | {num(r['peak_tilt'], '.2f')} | {num(r['peak_acc'], '.2f')} |"
            + (f" {num(r['tau_peak'], '.1f')} |" if torque else "")
        )
    return "\n".join(lines) + "\n"


_LEVEL_TITLE = {"hinge": "nonlinear hinged dynamics, pivot acceleration exact",
                "mjx": "full system in MJX (7-DoF arm under (21), hinge, UAV)"}


def plot_timeseries(series: pd.DataFrame, controller: str, axes: Any = None, t_max: float | None = None,
                    level: str = "hinge") -> Any:
    """Rows as in Figs. 8-10: position with set-points, Euler angles, body rates, r_ddot_EE,d, d_tau_att.

    Args:
      series: the long table of `run_paper_experiment` (or its parquet).
      controller: which controller's rows to draw.
      axes: five matplotlib axes (created if None).
      t_max: [s] right end of the time axis (default: the whole series).
      level: "hinge" or "mjx", the level the series was flown on (named in the title).

    Returns:
      The axes.
    """
    import matplotlib.pyplot as plt

    s = series[series["controller"] == controller]
    if t_max is not None:
        s = s[s["t"] <= t_max]
    if axes is None:
        _, axes = plt.subplots(5, 1, figsize=(7, 11), sharex=True)
    point = "r_ee" if controller == "model_free" else "r_cm"
    label = "EE" if controller == "model_free" else "CM"
    t = s["t"].to_numpy()
    panels = [
        (point, 1.0, f"r_{label} [m]", "setpoint"),
        ("euler", 180 / np.pi, "angle [deg]", None),
        ("w", 180 / np.pi, "w [deg/s]", None),
        ("a_EE", 1.0, "r_ddot_EE,d [m/s^2]", None),
        ("d_tau_att", 1.0, "d_tau_att [N m]", None),
    ]
    names = {"euler": ("phi", "theta", "psi")}
    for ax, (key, scale, ylabel, ref) in zip(axes, panels, strict=True):
        for i, axis in enumerate("xyz"):
            lab = names.get(key, ("x", "y", "z"))[i]
            (line,) = ax.plot(t, scale * s[f"{key}_{axis}"].to_numpy(), label=lab)
            if ref:
                ax.plot(t, s[f"{ref}_{axis}"].to_numpy(), "--", color=line.get_color(), lw=0.8)
        ax.set_ylabel(ylabel)
        ax.grid(True, lw=0.3)
        ax.legend(loc="upper right", fontsize=7, ncol=3)
    axes[0].set_title(f"{controller}: {_LEVEL_TITLE.get(level, level)}")
    axes[-1].set_xlabel("t [s]")
    return axes


def plot_torques(series: pd.DataFrame, axes: Any = None, t_max: float | None = None) -> Any:
    """The arm's joint torques tau_1..tau_7 [N m] over time, one panel per controller (MJX level).

    Args:
      series: the long table of `run_paper_experiment(level="mjx")` (or its parquet).
      axes: one matplotlib axis per controller in the series (created if None).
      t_max: [s] right end of the time axis (default: the whole series).

    Returns:
      The axes.
    """
    import matplotlib.pyplot as plt

    controllers = list(dict.fromkeys(map(str, series["controller"])))
    if axes is None:
        _, axes = plt.subplots(len(controllers), 1, figsize=(8, 2.6 * len(controllers)), sharex=True,
                               squeeze=False)
        axes = axes[:, 0]
    joints = [c for c in series.columns if c.startswith("tau_") and c[4:].isdigit()]
    for ax, controller in zip(axes, controllers, strict=True):
        s = series[series["controller"] == controller]
        if t_max is not None:
            s = s[s["t"] <= t_max]
        for j in joints:
            ax.plot(s["t"].to_numpy(), s[j].to_numpy(), lw=0.9, label=j)
        ax.set_ylabel("tau_j [N m]")
        ax.set_title(f"{controller}: joint torques of the arm (MJX)", fontsize=9)
        ax.grid(True, lw=0.3)
    if joints:  # outside the panels: the torques fill them
        axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    axes[-1].set_xlabel("t [s]")
    return axes


def plot_path(series: pd.DataFrame, ax: Any = None) -> Any:
    """Fig. 6: the CM path in the x-y plane for the coupled and decoupling controllers."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(5, 5))
    for controller, style in (("coupled", "-"), ("decoupling", "--"), ("model_free", ":")):
        s = series[series["controller"] == controller]
        if len(s):
            ax.plot(s["r_cm_x"], s["r_cm_y"], style, label=controller)
    ax.set_xlabel("r_CM,x [m]")
    ax.set_ylabel("r_CM,y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, lw=0.3)
    ax.legend()
    return ax


def write_paper_report(out: str, plant: Plant | None = None, model: str = "paper",
                       scenario: Scenario | None = None, sim: Sim | None = None, *, level: str = "hinge",
                       t_max: float | None = None) -> pd.DataFrame:
    """Run the experiment and write comparison.{md,parquet}, timeseries.parquet and figures to `out`.

    Figures: fig_<controller>.png (Figs. 8-10 layout), fig_path.png (Fig. 6) and, at the MJX level,
    fig_torques.png (joint torques), drawn from the stored parquet (compute first, then plot).
    Arguments as `run_paper_experiment`. Returns the table.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    os.makedirs(out, exist_ok=True)
    table, series = run_paper_experiment(plant, model, scenario, sim, level=level, t_max=t_max)
    table.to_parquet(os.path.join(out, "comparison.parquet"), index=False)
    series.to_parquet(os.path.join(out, "timeseries.parquet"), index=False)
    with open(os.path.join(out, "comparison.md"), "w") as f:
        f.write(format_table(table))
    stored = pd.read_parquet(os.path.join(out, "timeseries.parquet"))
    t_max = float(table["t_end"].max()) + 3.0  # the end events plus some settling; not the idle tail
    for controller in CONTROLLERS:
        axes = plot_timeseries(stored, controller, t_max=t_max, level=level)
        axes[0].figure.tight_layout()
        axes[0].figure.savefig(os.path.join(out, f"fig_{controller}.png"), dpi=110)
        plt.close(axes[0].figure)
    ax = plot_path(stored[stored["t"] <= t_max])
    ax.figure.tight_layout()
    ax.figure.savefig(os.path.join(out, "fig_path.png"), dpi=110)
    plt.close(ax.figure)
    if level == "mjx":
        axes = plot_torques(stored, t_max=t_max)
        axes[0].figure.tight_layout()
        axes[0].figure.savefig(os.path.join(out, "fig_torques.png"), dpi=110)
        plt.close(axes[0].figure)
    return table


__all__ = ["LEVELS", "PAPER_RESULTS", "REPLAY_CTRL_ATOL", "format_table", "mjx_quantities", "mjx_series_frame",
           "plot_path", "plot_timeseries", "plot_torques", "run_paper_experiment", "series_frame", "table_row",
           "write_paper_report"]
