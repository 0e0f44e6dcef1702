"""uavland_jax: batched design-space exploration of robot-assisted UAV landing.

Importing the package turns on JAX's float64 mode and the XLA CPU flag that avoids a deadlock
(`uavland_jax.runtime.configure`, where both are documented), unless `UAVLAND_JAX_CONFIGURE=0`
is set: then the import changes no process-wide state, and `uavland_jax.configure()` (before the
first computation) sets them.
"""

from uavland_jax import runtime as _runtime

if _runtime.wanted():  # before any module below builds arrays or starts a backend
    _runtime.configure()
configure = _runtime.configure

from uavland_jax.controllers import (  # noqa: E402
    CONTROLLERS,
    PAPER_POLES,
    Command,
    Design,
    Feedback,
    control,
    default_poles,
    design,
    design_columns,
    design_table,
    format_design,
    state_vectors,
)
from uavland_jax.hinge import HingeInput, HingeState, simulate, step  # noqa: E402
from uavland_jax.linearize import exact_coupled_model, exact_decoupling_model, linearize  # noqa: E402
from uavland_jax.models import (  # noqa: E402
    STATE_NAMES,
    attitude_model,
    coupled_model,
    decoupling_model,
    model_free_model,
)
from uavland_jax.placement import (  # noqa: E402
    PAPER_ZERO_STATES,
    Placement,
    Reason,
    acker,
    decoupling_gain,
    place,
    reason_names,
)
from uavland_jax.plant import Plant, field_names  # noqa: E402
from uavland_jax.rollout import (  # noqa: E402
    STATUS_NAMES,
    Metrics,
    Sim,
    Status,
    Trajectory,
    metrics_table,
    rollout,
    rollout_batch,
)
from uavland_jax.scenario import Scenario  # noqa: E402
from uavland_jax.stability import (  # noqa: E402
    attitude_criterion,
    charpoly,
    eigfreq_damping,
    hurwitz,
    poles_numpy,
)

__all__ = [
    "CONTROLLERS",
    "STATUS_NAMES",
    "HingeInput",
    "HingeState",
    "Metrics",
    "Scenario",
    "Sim",
    "Status",
    "Trajectory",
    "exact_coupled_model",
    "exact_decoupling_model",
    "linearize",
    "metrics_table",
    "rollout",
    "rollout_batch",
    "simulate",
    "step",
    "PAPER_POLES",
    "PAPER_ZERO_STATES",
    "STATE_NAMES",
    "Command",
    "Design",
    "Feedback",
    "Placement",
    "Plant",
    "Reason",
    "acker",
    "attitude_criterion",
    "attitude_model",
    "charpoly",
    "configure",
    "control",
    "coupled_model",
    "decoupling_gain",
    "decoupling_model",
    "default_poles",
    "design",
    "design_columns",
    "design_table",
    "eigfreq_damping",
    "field_names",
    "format_design",
    "hurwitz",
    "model_free_model",
    "place",
    "poles_numpy",
    "reason_names",
    "state_vectors",
]
__version__ = "0.1.0"

# Heavier layers load on first use, so `import uavland_jax` needs neither pydantic nor mujoco.
_LAZY = {
    "load": ("uavland_jax.sweep", "load"),
    "load_config": ("uavland_jax.sweep", "load_config"),
    "load_summary": ("uavland_jax.sweep", "load_summary"),
    "run_sweep": ("uavland_jax.sweep", "run"),
    "dry_run": ("uavland_jax.sweep", "dry_run"),
    "SweepConfig": ("uavland_jax.sweep", "SweepConfig"),
    "ConfigError": ("uavland_jax.errors", "ConfigError"),
    "tune_config": ("uavland_jax.tuning", "tune_config"),
    "Parametrization": ("uavland_jax.tuning", "Parametrization"),
    "make_tuner": ("uavland_jax.tuning", "make_tuner"),
    "TunerSettings": ("uavland_jax.tuning", "TunerSettings"),
    "TuneConfig": ("uavland_jax.tuning", "TuneConfig"),
    "write_report": ("uavland_jax.report", "write_report"),
    "write_index": ("uavland_jax.report", "write_index"),
    "Selection": ("uavland_jax.report", "Selection"),
    "ReportError": ("uavland_jax.report", "ReportError"),
    "MissingColumns": ("uavland_jax.plots", "MissingColumns"),
    "tune": ("uavland_jax.tuning", "tune"),
    "tune_grid": ("uavland_jax.tuning", "tune_grid"),
    "run_paper_mjx": ("uavland_jax.arm.rollout", "run_paper_mjx"),
    # the paper's study reaches the MJX level (mujoco) through arm.replay
    "run_paper_experiment": ("uavland_jax.experiment", "run_paper_experiment"),
    "write_paper_report": ("uavland_jax.experiment", "write_paper_report"),
}
_SUBMODULES = ("sweep", "report", "plots", "tuning", "arm")


def __getattr__(name):
    import importlib

    if name in _LAZY:
        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    if name in _SUBMODULES:
        return importlib.import_module(f"uavland_jax.{name}")
    raise AttributeError(f"module 'uavland_jax' has no attribute {name!r}")


__all__ += list(_LAZY)
