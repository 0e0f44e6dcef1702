"""Robust tuning in an environment: the tuned design re-evaluated on fresh Monte Carlo seeds.

The objective of a tuning config with `[environment]` averages (`Problem.risk`: mean, or mean +
CVaR_alpha, `tuning.risk`) over the training seeds `env seed + [0, seeds)`. A design tuned on
those seeds is judged on others: `fresh_seeds` draws `env seed + seeds + [0, fresh_seeds)`,
disjoint from the training range by construction, and the paper's poles, the tuned poles and
the best of a random search with as many objective evaluations as the tuner spent (so as many
rollouts: every evaluation of either flies every training seed) are each evaluated there twice:

- the same smooth objective on the fresh seeds (`objective.evaluate`: its risk value, mean and
  CVaR over the seeds), which is what tuning minimised, measured out of sample;
- the event-based Section IV rollout in the environment at the evaluation rate
  (`environment.hinge_level.rollout_env`, 1 cm switching, the paper's metrics): the fraction of
  seeds that complete the scenario, and the mean and CVaR_alpha over the seeds of the completion
  time and of the largest path deviation, the mean peak tilt and the mean fraction of time with
  a saturated attitude torque.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from uavland_jax.controllers import design
from uavland_jax.environment.hinge_level import ObserverGains, rollout_env_jit
from uavland_jax.results import cell, markdown_table
from uavland_jax.rollout import Sim, Status, _resolve, metrics_table
from uavland_jax.tuning.objective import Problem, evaluate
from uavland_jax.tuning.risk import cvar


def seed_ranges(base: int, train: int, fresh: int) -> tuple[np.ndarray, np.ndarray]:
    """(training seeds base + [0, train), fresh seeds base + train + [0, fresh)): disjoint ranges."""
    if train < 1 or fresh < 0:
        raise ValueError(f"seeds: expected train >= 1 and fresh >= 0, found train={train}, fresh={fresh}")
    return base + np.arange(train, dtype=np.int64), base + train + np.arange(fresh, dtype=np.int64)


def fresh_objective(problem: Problem, theta: dict, design_plant: Any, flown: Any, scenario: Any, env: Any,
                    seeds: jax.Array) -> dict[str, float]:
    """The smooth objective of one theta on the given seeds: its risk value, and the mean and
    CVaR_alpha (`problem.cvar_alpha`) of the per-seed objective (mean over the flown plants)."""
    ev = jax.jit(lambda th, s: evaluate(problem, th, design_plant, flown, scenario, env, s))(theta, seeds)
    per_seed = np.mean(np.asarray(ev.outcomes), axis=0)
    return {"fresh_objective": float(ev.value), "fresh_mean": float(np.mean(per_seed)),
            "fresh_cvar": float(cvar(jnp.asarray(per_seed), problem.cvar_alpha))}


def fresh_rollouts(plant: Any, controller: str, model: str, poles: dict, scenario: Any, env: Any, seeds: jax.Array,
                   dt: float = 1e-3, augment: Any = None) -> pd.DataFrame:
    """The event-based rollout in the environment (`rollout_env`) of one pole set, once per seed,
    the seeds vmapped: one row per seed (seed, status_name, t_complete, max_path_dev, peak_tilt, ...,
    sat_torque: the mean over the three axes of the fraction of time saturated)."""
    from uavland_jax.environment.hinge_level import Augment

    augment = Augment() if augment is None else augment
    K = design(plant, controller, {ax: jnp.asarray(p) for ax, p in poles.items()}, model).K
    sim = _resolve(Sim(dt=dt, record=False), scenario)
    obs = ObserverGains.default()
    _, m = jax.vmap(lambda s: rollout_env_jit(plant, K, scenario, controller, env.replace(seed=s), sim, augment,
                                              obs))(jnp.asarray(seeds, jnp.int32))
    frame = pd.DataFrame(metrics_table(m.base))
    frame.insert(0, "seed", np.asarray(seeds))
    frame["sat_torque"] = np.mean(np.asarray(m.sat_torque), axis=-1)
    return frame


def summarize_rollouts(frame: pd.DataFrame, alpha: float, horizon: float) -> dict[str, float]:
    """Over the seeds of `fresh_rollouts`: success fraction (status completed), mean and CVaR_alpha
    of t_complete [s] (a run that does not complete counts as `horizon`, the scenario's S x
    timeout: it did not land within it) and of max_path_dev [m], mean peak_tilt [deg], mean
    sat_torque."""
    done = frame["status"].to_numpy() == int(Status.COMPLETED)
    t = np.where(done, frame["t_complete"].to_numpy(float), horizon)
    dev = frame["max_path_dev"].to_numpy(float)
    dev = np.where(np.isfinite(dev), dev, np.inf)
    c = lambda x: float(cvar(jnp.asarray(x), alpha)) if np.all(np.isfinite(x)) else float("inf")  # noqa: E731
    return {"success": float(np.mean(done)), "t_complete_mean": float(np.mean(t)), "t_complete_cvar": c(t),
            "max_path_dev_mean": float(np.mean(dev)), "max_path_dev_cvar": c(dev),
            "peak_tilt_mean": float(np.nanmean(frame["peak_tilt"].to_numpy(float))),
            "sat_torque_mean": float(np.mean(frame["sat_torque"].to_numpy(float)))}


_ROBUST_COLUMNS = [
    ("poles", lambda r: r["poles"]),
    ("rollouts (tuning)", lambda r: cell(r["rollouts"], ".0f")),
    ("objective (train seeds)", lambda r: cell(r["objective"], ".4g")),
    ("objective (fresh)", lambda r: cell(r["fresh_objective"], ".4g")),
    ("mean (fresh)", lambda r: cell(r["fresh_mean"], ".4g")),
    ("CVaR (fresh)", lambda r: cell(r["fresh_cvar"], ".4g")),
    ("success", lambda r: cell(r["success"], ".2f")),
    ("time mean [s]", lambda r: cell(r["t_complete_mean"], ".2f")),
    ("time CVaR [s]", lambda r: cell(r["t_complete_cvar"], ".2f")),
    ("path dev mean [cm]", lambda r: cell(r["max_path_dev_mean"], ".2f", 100)),
    ("path dev CVaR [cm]", lambda r: cell(r["max_path_dev_cvar"], ".2f", 100)),
    ("peak tilt [deg]", lambda r: cell(r["peak_tilt_mean"], ".2f")),
    ("torque saturated", lambda r: cell(r["sat_torque_mean"], ".3f")),
]


def format_robust(table: pd.DataFrame) -> str:
    """Markdown table of the fresh-seed evaluation rows (paper, tuned, random search)."""
    return markdown_table(table.to_dict("records"), _ROBUST_COLUMNS)


def robust_evaluation(cfg: Any, problem: Problem, plant: Any, flown: Any, scenario: Any,
                      named: dict[str, tuple[dict, float, int]]) -> pd.DataFrame:
    """Fresh-seed rows for pole sets named -> (theta, objective on the training seeds, rollouts spent).

    The smooth objective at `objective.dt` and the event rollouts at `eval.dt` (each with its
    environment, `TuneConfig.build_environment`), on `TuneConfig.fresh_seeds`."""
    from uavland_jax.tuning.study import all_poles

    fresh = cfg.fresh_seeds()
    env_obj = cfg.build_environment(cfg.objective.dt)
    env_eval = cfg.build_environment(cfg.eval.dt)
    eval_sc = cfg.make_scenario(cfg.eval.timeout)
    rows = []
    for name, (theta, value, rollouts) in named.items():
        row = {"poles": name, "objective": value, "rollouts": rollouts, "fresh_seeds": int(fresh.shape[0]),
               "fresh_seed_first": int(fresh[0]), "fresh_seed_last": int(fresh[-1])}
        row.update(fresh_objective(problem, theta, plant, flown, scenario, env_obj, fresh))
        frame = fresh_rollouts(plant, cfg.controller, cfg.model, all_poles(problem.param, theta), eval_sc, env_eval,
                               fresh, cfg.eval.dt, problem.augment)
        row.update(summarize_rollouts(frame, problem.cvar_alpha, eval_sc.horizon()))
        rows.append(row)
    return pd.DataFrame(rows)


__all__ = ["format_robust", "fresh_objective", "fresh_rollouts", "robust_evaluation", "seed_ranges",
           "summarize_rollouts"]
