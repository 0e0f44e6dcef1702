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
from uavland_jax.envelope.levels import ADAPTERS, Prepared, Signals, evaluate_seeds, prepare_hinge, rollout_judged

__all__ = ["ADAPTERS", "LIMIT_FIELDS", "METRICS", "REASON_NAMES", "Criterion", "Prepared", "Reason", "Signals",
           "Verdict", "evaluate_seeds", "judge", "prepare_hinge", "rollout_judged"]
