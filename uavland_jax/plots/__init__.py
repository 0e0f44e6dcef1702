"""Figures from stored sweep results (compute first, then plot from the parquet).

By figure family: `regions` (stability regions, criterion (12), robustness, summary maps),
`modes` (w0 and zeta of eqs. (13)-(14)), `performance` (metric maps, the controllers compared),
`poles` (requested against achieved poles), `series` (Figs. 6, 8-10, joint torques) and `tuned`
(maps of a tuned design space, `tuning.grid`). What they
compute (grids, mode values, achieved poles and their matching, worst cases, derived columns) is in
`analysis`, which imports no matplotlib. Nothing is recomputed except closed-form formulas of
stored inputs and the roots of the stored achieved characteristic polynomials.

Every drawing function takes the results DataFrame of `uavland_jax.sweep.load` (or any frame with
the same columns), draws into `ax=` (created if None) and returns a `Drawn` (its axes and named
handles). A figure whose inputs are missing raises `MissingColumns`, naming them.
"""

from uavland_jax.plots.analysis import (
    LARGER_IS_BETTER,
    Grid,
    MissingColumns,
    achieved_poles,
    apply_filters,
    better_is_larger,
    case_label,
    cell_summary,
    coeff_columns,
    derive,
    grid,
    has_achieved,
    label,
    match_poles,
    mode_values,
    pole_displacements,
    requested_poles,
    require,
    worst_case,
    worst_row,
)
from uavland_jax.plots.base import Drawn
from uavland_jax.plots.modes import mode_map, mode_maps
from uavland_jax.plots.performance import compare_controllers, metric_map
from uavland_jax.plots.poles import pole_achievement, pole_displacement, pole_map
from uavland_jax.plots.regions import criterion_map, margin_lines, region_map, robustness_map, summary_map
from uavland_jax.plots.series import TORQUE_COLUMNS, path, timeseries, torques
from uavland_jax.plots.tuned import tuned_maps, tuned_pole_columns, write_tuned_maps

__all__ = [
    "Drawn",
    "Grid",
    "LARGER_IS_BETTER",
    "MissingColumns",
    "TORQUE_COLUMNS",
    "achieved_poles",
    "apply_filters",
    "better_is_larger",
    "case_label",
    "cell_summary",
    "coeff_columns",
    "compare_controllers",
    "criterion_map",
    "derive",
    "grid",
    "has_achieved",
    "label",
    "margin_lines",
    "match_poles",
    "metric_map",
    "mode_map",
    "mode_maps",
    "mode_values",
    "path",
    "pole_achievement",
    "pole_displacement",
    "pole_displacements",
    "pole_map",
    "region_map",
    "require",
    "requested_poles",
    "robustness_map",
    "summary_map",
    "timeseries",
    "torques",
    "tuned_maps",
    "tuned_pole_columns",
    "worst_case",
    "worst_row",
    "write_tuned_maps",
]
