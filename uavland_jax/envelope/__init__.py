"""Operability envelopes: where each controller lands, by sea state and wind (docs/envelope.md)."""

from uavland_jax.envelope.criterion import (
    LIMIT_FIELDS,
    METRICS,
    REASON_NAMES,
    Criterion,
    Reason,
    Verdict,
    judge,
)
from uavland_jax.envelope.levels import (
    ADAPTERS,
    Prepared,
    Signals,
    batch_mode,
    evaluate_seeds,
    prepare_hinge,
    prepare_mjx,
    rollout_judged,
)

__all__ = ["ADAPTERS", "LIMIT_FIELDS", "METRICS", "REASON_NAMES", "Criterion", "Prepared", "Reason", "Signals",
           "Verdict", "batch_mode", "evaluate_seeds", "judge", "prepare_hinge", "prepare_mjx", "rollout_judged"]

from uavland_jax.envelope.config import AXES, EnvelopeConfig, cell_environments, load_config, parse  # noqa: E402
from uavland_jax.envelope.runner import load_envelope, run_envelope  # noqa: E402
from uavland_jax.envelope.stats import clopper_pearson, newcombe_paired, wilson  # noqa: E402
from uavland_jax.envelope.summary import cell_summary, pair_counts  # noqa: E402

__all__ += ["AXES", "EnvelopeConfig", "cell_environments", "cell_summary", "clopper_pearson", "load_config",
            "load_envelope", "newcombe_paired", "pair_counts", "parse", "run_envelope", "wilson"]
