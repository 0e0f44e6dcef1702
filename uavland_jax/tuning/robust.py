"""Robust tuning in an environment: the tuned design re-evaluated on fresh Monte Carlo seeds.

The objective of a tuning config with `[environment]` averages (`Problem.risk`: mean, mean +
CVaR_alpha, `tuning.risk`, or the soft failure probability of `tuning.landing`) over the
training seeds `env seed + [0, seeds)`. A design tuned on those seeds is judged on others:
`fresh_seeds` draws `env seed + seeds + [0, fresh_seeds)`, disjoint from the training range by
construction, and the paper's poles, the tuned poles and the best of a random search with as
many objective evaluations as the tuner spent (so as many rollouts: every evaluation of either
flies every training seed) are each evaluated there twice:

- the same smooth objective on the fresh seeds (`objective.evaluate`: its risk value, mean and
  CVaR over the seeds, and with risk "landing" the mean soft probability of landing), which is
  what tuning minimised, measured out of sample;
- the event-based Section IV rollout in the environment at the evaluation rate judged by the
  hard landing criterion of `[criterion]` (`envelope.levels.evaluate_seeds`, 1 cm switching, the
  paper's metrics; no limits without the table: landing is completing the scenario): landed k of
  n with its Wilson and Clopper-Pearson 95 % intervals (`envelope.stats`), the paired difference
  of landing probability against the paper's poles on the same seeds with Newcombe's interval
  (common random numbers: the seeds give every design the same disturbances), the dominant
  failure reason, and the mean and CVaR_alpha over the seeds of the completion time and of the
  largest path deviation, the mean peak tilt and the mean time with the attitude torque saturated.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from uavland_jax.controllers import design
from uavland_jax.envelope.criterion import REASON_NAMES, Criterion
from uavland_jax.envelope.levels import evaluate_seeds
from uavland_jax.envelope.stats import clopper_pearson, newcombe_paired, wilson
from uavland_jax.results import cell, markdown_table
from uavland_jax.rollout import Sim, Status
from uavland_jax.tuning.objective import Problem, evaluate
from uavland_jax.tuning.risk import cvar


def seed_ranges(base: int, train: int, fresh: int) -> tuple[np.ndarray, np.ndarray]:
    """(training seeds base + [0, train), fresh seeds base + train + [0, fresh)): disjoint ranges."""
    if train < 1 or fresh < 0:
        raise ValueError(f"seeds: expected train >= 1 and fresh >= 0, found train={train}, fresh={fresh}")
    return base + np.arange(train, dtype=np.int64), base + train + np.arange(fresh, dtype=np.int64)


# one compile for every design evaluated on the fresh seeds (the problem is static and hashable)
_evaluate_jit = jax.jit(evaluate, static_argnums=0)


def fresh_objective(problem: Problem, theta: dict, design_plant: Any, flown: Any, scenario: Any, env: Any,
                    seeds: jax.Array) -> dict[str, float]:
    """The smooth objective of one theta on the given seeds: its risk value, the mean and
    CVaR_alpha (`problem.cvar_alpha`) of the per-seed objective (mean over the flown plants), and
    with risk "landing" the mean soft probability of landing (NaN otherwise)."""
    ev = _evaluate_jit(problem, theta, design_plant, flown, scenario, env, seeds)
    per_seed = np.mean(np.asarray(ev.outcomes), axis=0)
    soft = float(np.mean(np.asarray(ev.landing))) if ev.landing is not None else float("nan")
    return {"fresh_objective": float(ev.value), "fresh_mean": float(np.mean(per_seed)),
            "fresh_cvar": float(cvar(jnp.asarray(per_seed), problem.cvar_alpha)), "fresh_soft_landing": soft}


def judged_rollouts(plant: Any, controller: str, model: str, poles: dict, scenario: Any, env: Any, seeds: jax.Array,
                    criterion: Criterion, dt: float = 1e-3, augment: Any = None) -> pd.DataFrame:
    """The event-based rollout in the environment of one pole set once per seed, judged by the hard
    landing criterion (`envelope.levels.evaluate_seeds`, the seeds vmapped): one row per seed
    (seed, success, reason, reason_name, status, t_complete, the criterion's metrics, ...)."""
    from uavland_jax.environment.hinge_level import Augment

    augment = Augment() if augment is None else augment
    K = design(plant, controller, {ax: jnp.asarray(p) for ax, p in poles.items()}, model).K
    v = evaluate_seeds(plant, K, scenario, controller, env, seeds, criterion, Sim(dt=dt, record=False), augment)
    frame = pd.DataFrame({k: np.asarray(getattr(v, k)) for k in v._fields})
    frame.insert(0, "seed", np.asarray(seeds))
    frame["reason_name"] = [REASON_NAMES[int(r)] for r in frame["reason"]]
    return frame


def summarize_judged(frame: pd.DataFrame, alpha: float, horizon: float, level: float = 0.95) -> dict[str, Any]:
    """Over the seeds of `judged_rollouts`: landed k of n with Wilson and Clopper-Pearson intervals at
    `level`, the completed fraction, the dominant failure reason, the mean and CVaR_alpha of
    t_complete [s] (a run that does not complete counts as `horizon`) and of max_path_dev [m], mean
    peak_tilt [deg] and mean sat_time [s]."""
    n = len(frame)
    k = int(frame["success"].sum())
    w_lo, w_hi = wilson(k, n, level)
    cp_lo, cp_hi = clopper_pearson(k, n, level)
    done = frame["status"].to_numpy() == int(Status.COMPLETED)
    t = np.where(done, frame["t_complete"].to_numpy(float), horizon)
    dev = frame["max_path_dev"].to_numpy(float)
    dev = np.where(np.isfinite(dev), dev, np.inf)
    failed = frame.loc[~frame["success"].to_numpy(bool), "reason_name"]
    c = lambda x: float(cvar(jnp.asarray(x), alpha)) if np.all(np.isfinite(x)) else float("inf")  # noqa: E731
    return {"landed": k, "n": n, "p_land": k / n, "wilson_lo": float(w_lo), "wilson_hi": float(w_hi),
            "cp_lo": float(cp_lo), "cp_hi": float(cp_hi), "success": float(np.mean(done)),
            "dominant_reason": failed.value_counts().idxmax() if len(failed) else "-",
            "t_complete_mean": float(np.mean(t)), "t_complete_cvar": c(t),
            "max_path_dev_mean": float(np.mean(dev)), "max_path_dev_cvar": c(dev),
            "peak_tilt_mean": float(np.nanmean(frame["peak_tilt"].to_numpy(float))),
            "sat_time_mean": float(np.mean(frame["sat_time"].to_numpy(float)))}


def paired_difference(success: np.ndarray, reference: np.ndarray, level: float = 0.95) -> dict[str, float]:
    """p_land(design) - p_land(reference) on the same seeds, (N,) bools each: the difference and
    Newcombe's paired interval (`envelope.stats.newcombe_paired`), with the 2x2 counts."""
    sa, sb = np.asarray(success, bool), np.asarray(reference, bool)
    a, b, c, d = (int(np.sum(x)) for x in (sa & sb, sa & ~sb, ~sa & sb, ~sa & ~sb))
    D, lo, hi = newcombe_paired(a, b, c, d, level)
    return {"diff_vs_paper": float(D), "diff_lo": float(lo), "diff_hi": float(hi), "only_design": b,
            "only_paper": c}


_ROBUST_COLUMNS = [
    ("poles", lambda r: r["poles"]),
    ("rollouts (tuning)", lambda r: cell(r["rollouts"], ".0f")),
    ("objective (train seeds)", lambda r: cell(r["objective"], ".4g")),
    ("objective (fresh)", lambda r: cell(r["fresh_objective"], ".4g")),
    ("soft landing (fresh)", lambda r: cell(r.get("fresh_soft_landing"), ".3f")),
    ("landed", lambda r: f"{r['landed']}/{r['n']}"),
    ("Wilson 95 %", lambda r: f"[{r['wilson_lo']:.2f}, {r['wilson_hi']:.2f}]"),
    ("Clopper-Pearson 95 %", lambda r: f"[{r['cp_lo']:.2f}, {r['cp_hi']:.2f}]"),
    ("vs paper (Newcombe 95 %)", lambda r: "-" if r["poles"] == "paper" else
     f"{r['diff_vs_paper']:+.2f} [{r['diff_lo']:+.2f}, {r['diff_hi']:+.2f}]"),
    ("first failure (most)", lambda r: r["dominant_reason"]),
    ("completed", lambda r: cell(r["success"], ".2f")),
    ("time mean [s]", lambda r: cell(r["t_complete_mean"], ".2f")),
    ("path dev mean [cm]", lambda r: cell(r["max_path_dev_mean"], ".2f", 100)),
    ("peak tilt [deg]", lambda r: cell(r["peak_tilt_mean"], ".2f")),
    ("saturated [s]", lambda r: cell(r["sat_time_mean"], ".3f")),
]


def format_robust(table: pd.DataFrame) -> str:
    """Markdown table of the fresh-seed evaluation rows (paper, tuned, random search)."""
    return markdown_table(table.to_dict("records"), _ROBUST_COLUMNS)


def robust_header(cfg: Any, table: pd.DataFrame, train_seeds: Any, wall_s: float, command: str | None = None) -> str:
    """The lines above the table of `robust.md`: what was run, where and when, the seeds and the criterion."""
    import datetime
    import sys
    from pathlib import Path

    from uavland_jax.envelope.criterion import LIMIT_FIELDS
    from uavland_jax.envelope.runner import machine, source_commit

    m = machine()
    command = " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]) if command is None else command
    limits = ", ".join(f"{k} {float(np.asarray(getattr(cfg.build_criterion(), k))):g}" for k in LIMIT_FIELDS
                       if np.isfinite(np.asarray(getattr(cfg.build_criterion(), k)))) or "none (landed = completed)"
    o = cfg.objective
    risk_text = {"landing": f"soft landing probability, temperature {o.landing_temperature:g}, tracking weight "
                            f"{o.tracking_weight:g}", "mean_cvar": f"mean + {o.cvar_weight:g} CVaR_{o.cvar_alpha:g}",
                 "cvar": f"CVaR_{o.cvar_alpha:g}", "mean": "mean"}[o.risk]
    return (f"# {cfg.name}: tuned vs paper vs random search on fresh seeds\n\n"
            f"- command: `{command}`\n"
            f"- date: {datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC')}; commit {source_commit()}\n"
            f"- machine: {m['cpu']}, {m['cores']} cores, {m['devices']}; jax {jax.__version__}; "
            f"wall {wall_s:.0f} s to this table, compiles included\n"
            f"- objective: {risk_text} over training seeds {int(train_seeds[0])}..{int(train_seeds[-1])} "
            f"(schedule {o.segment_time:g} s per set-point, dt {o.dt:g} s, augment {o.augment})\n"
            f"- re-evaluation: event rollout at dt {cfg.eval.dt:g} s, timeout {cfg.eval.timeout:g} s per set-point, "
            f"fresh seeds {int(table['fresh_seed_first'][0])}..{int(table['fresh_seed_last'][0])}, "
            f"hard criterion: {limits}\n"
            f"- landed: k/n of the fresh seeds with 95 % intervals; vs paper: the paired difference in landing "
            f"probability on the same seeds (Newcombe's method 10)\n\n")


def robust_evaluation(cfg: Any, problem: Problem, plant: Any, flown: Any, scenario: Any,
                      named: dict[str, tuple[dict, float, int]]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Fresh-seed rows for pole sets named -> (theta, objective on the training seeds, rollouts spent).

    The smooth objective at `objective.dt` and the judged event rollouts at `eval.dt` (each with
    its environment, `TuneConfig.build_environment`), on `TuneConfig.fresh_seeds`, against the
    hard criterion `TuneConfig.build_criterion`; the paired differences are against the row named
    "paper" (which `named` must hold).

    Returns:
      (rows: one per name, seeds: one per (name, seed) with the verdict).
    """
    from uavland_jax.tuning.study import all_poles

    if "paper" not in named:
        raise ValueError(f"robust_evaluation: expected a pole set named 'paper', found {sorted(named)}")
    fresh = cfg.fresh_seeds()
    env_obj = cfg.build_environment(cfg.objective.dt)
    env_eval = cfg.build_environment(cfg.eval.dt)
    eval_sc = cfg.make_scenario(cfg.eval.timeout)
    criterion = cfg.build_criterion()
    rows, frames = [], {}
    for name, (theta, value, rollouts) in named.items():
        row = {"poles": name, "objective": value, "rollouts": rollouts, "fresh_seeds": int(fresh.shape[0]),
               "fresh_seed_first": int(fresh[0]), "fresh_seed_last": int(fresh[-1])}
        row.update(fresh_objective(problem, theta, plant, flown, scenario, env_obj, fresh))
        frame = judged_rollouts(plant, cfg.controller, cfg.model, all_poles(problem.param, theta), eval_sc, env_eval,
                                fresh, criterion, cfg.eval.dt, problem.augment)
        row.update(summarize_judged(frame, problem.cvar_alpha, eval_sc.horizon()))
        frames[name] = frame.assign(poles=name)
        rows.append(row)
    ref = frames["paper"]["success"].to_numpy(bool)
    for row in rows:
        row.update(paired_difference(frames[row["poles"]]["success"].to_numpy(bool), ref))
    return pd.DataFrame(rows), pd.concat(frames.values(), ignore_index=True)


__all__ = ["format_robust", "fresh_objective", "judged_rollouts", "paired_difference", "robust_evaluation",
           "robust_header", "seed_ranges", "summarize_judged"]
