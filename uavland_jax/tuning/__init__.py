"""Gradient-based pole tuning: parametrisation, differentiable objective, optax tuner, study, config.

Modules: `parametrize` (valid-by-construction poles), `objective` (smooth time-scheduled rollout
metrics), `tuner` (init/update pair, many starts, `TunerSettings`), `screen` (screen-then-refine:
the screen's points and the starts it picks), `study` (tune, random search, fresh re-evaluation,
files), `grid` (a design space tuned at once: every plant its own poles), `risk` (mean and CVaR over
Monte Carlo seeds), `landing` (a smooth probability of landing under the landing criterion),
`robust` (fresh-seed re-evaluation in an environment, judged by the criterion), `config` (validated TOML).
"""

from uavland_jax.tuning.config import ConfigError, TuneConfig, load_config, parse_config
from uavland_jax.tuning.grid import GridResult, grid_values, space_points, tune_grid, tune_grid_config
from uavland_jax.tuning.landing import Landing, SoftLanding, soft_landing, soft_success_of
from uavland_jax.tuning.objective import (
    METRICS,
    Evaluation,
    Problem,
    Scales,
    Schedule,
    SmoothMetrics,
    Weights,
    evaluate,
    objective_fn,
    sample_plants,
    smooth_rollout,
    smooth_rollout_env,
)
from uavland_jax.tuning.parametrize import PAPER_LAYOUT, Bounds, Parametrization, flatten, unflatten
from uavland_jax.tuning.risk import RISKS, cvar, risk
from uavland_jax.tuning.robust import (
    format_robust,
    fresh_objective,
    judged_rollouts,
    paired_difference,
    robust_evaluation,
    seed_ranges,
    summarize_judged,
)
from uavland_jax.tuning.screen import SAMPLERS, best_indices, screen_points
from uavland_jax.tuning.study import (
    SearchResult,
    TuneResult,
    all_poles,
    evaluate_hinge,
    evaluate_mjx,
    format_evaluation,
    plot_convergence,
    random_search,
    tune,
    tune_config,
)
from uavland_jax.tuning.tuner import STRATEGIES, IterLog, Tuner, TunerSettings, TunerState, make_tuner, run

__all__ = [
    "Landing", "SoftLanding", "judged_rollouts", "paired_difference", "soft_landing", "soft_success_of",
    "summarize_judged", "RISKS", "GridResult", "cvar", "format_robust", "fresh_objective",
    "grid_values", "risk",
    "robust_evaluation", "seed_ranges", "smooth_rollout_env", "space_points", "tune_grid", "tune_grid_config",
    "METRICS", "PAPER_LAYOUT", "SAMPLERS", "STRATEGIES", "Bounds", "ConfigError", "Evaluation", "IterLog",
    "Parametrization", "Problem", "Scales", "Schedule", "SearchResult", "SmoothMetrics", "TuneConfig", "TuneResult",
    "Tuner", "TunerSettings", "TunerState", "Weights", "all_poles", "best_indices", "evaluate", "evaluate_hinge",
    "evaluate_mjx", "flatten", "format_evaluation", "load_config", "make_tuner", "objective_fn", "parse_config",
    "plot_convergence", "random_search", "run", "sample_plants", "screen_points", "smooth_rollout", "tune",
    "tune_config", "unflatten",
]
