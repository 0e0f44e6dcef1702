"""The "hinge" level: the Section IV rollout on the nonlinear hinged dynamics, metrics only.

Columns (besides the linear level's): `rollout_status` (`rollout.Status`), `t_complete`, `t_end`,
`segments`, `mse_pos`, `mse_att`, `max_path_dev`, `peak_acc`, `peak_dtau`, `peak_tilt`
(`uavland_jax.rollout.Metrics`), and `status_code`, the row's `sweep.status` code of a failed
rollout (0 where it completed). A config with `[environment]` flies the disturbed episode instead,
with Monte Carlo seeds and their aggregates (`levels.environment`).
"""

from __future__ import annotations

from typing import Any

import jax

from uavland_jax.rollout import Metrics, Sim, rollout_batch
from uavland_jax.sweep import status
from uavland_jax.sweep.cases import Case, rollout_plant
from uavland_jax.sweep.levels import environment
from uavland_jax.sweep.levels.scenario import horizon, scenario_of


def columns(space: Any, case: Case, params: dict[str, jax.Array], d: Any) -> dict[str, jax.Array]:
    """Section IV rollout on the nonlinear hinged dynamics with the design's gains (metrics only).

    In a robustness sweep (`case.evaluated`) the gains designed on the nominal plant fly the
    evaluation plant (`rollout_plant`), as the linear robustness columns judge them there.
    """
    if space.config.environment is not None:  # Monte Carlo in the environment (`levels.environment`)
        return environment.columns(space, case, params, d)
    plant = rollout_plant(case, params)
    sim = Sim(t_final=horizon(space), record=False)
    _, metrics = rollout_batch(plant, d.K, scenario_of(space, params), case.controller, sim)
    cols = {name: getattr(metrics, name) for name in Metrics._fields if name != "status"}
    cols["rollout_status"] = metrics.status
    cols["status_code"] = status.from_rollout(metrics.status)
    return cols


__all__ = ["columns"]
