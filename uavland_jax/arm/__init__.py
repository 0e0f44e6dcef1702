"""Full-system truth level: 7-DoF LWR-type arm, ball-joint hinge and UAV in MuJoCo MJX / C.

Modules: `model` (MJCF built in code, per-plant model fields), `control` (eq. (21), (19), (7) and
the outer loops (18), (26)-(28), (34)-(35) as one u = -K xi), `scenario` (the hinge level's
scenario as moves, switching, statuses), `rollout` (MJX closed loop, batches, metrics,
`run_paper_mjx`), `reference` (MuJoCo C closed loop; on a moving deck in wind it is
`uavland_jax.environment.mjx_reference`), `render` (picture). The "mjx" level of
`uavland sweep` is `uavland_jax.sweep.levels.mjx`.
"""

from uavland_jax.arm.control import (
    ArmGains,
    OuterGains,
    from_design,
    from_K,
    outer_gains,
    paper_gains,
)
from uavland_jax.arm.model import build, mjcf
from uavland_jax.arm.reference import rollout_c
from uavland_jax.arm.rollout import Metrics, Record, rollout, run_paper_mjx

__all__ = [
    "ArmGains", "Metrics", "OuterGains", "Record", "build", "from_K", "from_design", "mjcf", "outer_gains",
    "paper_gains", "rollout", "rollout_c", "run_paper_mjx",
]
