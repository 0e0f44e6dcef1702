"""The criterion inside an episode: a toy level (a point moving straight at constant speed, tests/helpers.py)
plugged into `envelope.levels.ADAPTERS`, with torque demand and relative speed given in closed form,
so the first breach time of every limit is known exactly (a numpy loop over the same steps)."""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import mover_level

from uavland_jax import episode
from uavland_jax.envelope import ADAPTERS, Criterion, Prepared, Reason, Signals, rollout_judged
from uavland_jax.plant import Plant
from uavland_jax.rollout import Sim
from uavland_jax.scenario import Scenario

DT, SPEED, RATE, V_REL = 0.01, 0.5, 1.0, 0.3  # s, m/s, (N m)/s of torque demand, m/s
TORQUE_MAX = 0.995
T_FINAL = 3.0


def _toy(plant, K, scenario, controller, env, sim, augment, observer):
    """Start at 0, one set-point 1 m along x (reached at t = 2 s), or `env` m (a segment timeout)."""
    start = jnp.zeros(3)
    path = episode.route(start, jnp.asarray([[1.0, 0.0, 0.0]]))

    def signals(s, s1, t1, ap):
        return Signals(torque_demand=jnp.stack([RATE * t1, 0.0, 0.0]), torque_max=jnp.full(3, TORQUE_MAX),
                       v_rel=jnp.asarray([V_REL, 0.0, 0.0]))

    n = int(round(T_FINAL / DT))
    return Prepared(level=mover_level(SPEED, DT), x0=start, path=path, signals=signals, tol=jnp.asarray(1e-3),
                    timeout=env, dt=jnp.asarray(DT), n_steps=n, limits=episode.Limits(), order="after",
                    horizon=n * DT)


@pytest.fixture(scope="module", autouse=True)
def toy_level():
    ADAPTERS["toy"] = _toy
    yield
    del ADAPTERS["toy"]


def _first(cond):
    """First t1 = (i + 1) dt at which cond(t1, count) holds, over the steps of the window (numpy loop)."""
    count = 0
    for i in range(int(round(2.0 / DT))):
        t1 = (i + 1) * DT
        count += RATE * t1 > TORQUE_MAX
        if cond(t1, count):
            return t1
    return np.inf


def _run(timeout=15.0, **limits):
    return rollout_judged(Plant.ardrone(), {}, Scenario.default(), "model_free", jnp.asarray(timeout),
                          Criterion.create(**limits), Sim(dt=DT, t_final=T_FINAL, record_every=1), level="toy")


@pytest.mark.parametrize("limits, timeout, reason, t_expected", [
    ({}, 15.0, Reason.OK, np.nan),
    (dict(max_torque_frac=0.505), 15.0, Reason.TORQUE, _first(lambda t, c: RATE * t / TORQUE_MAX > 0.505)),
    (dict(max_sat_time=0.105), 15.0, Reason.SATURATION_TIME, _first(lambda t, c: c * DT > 0.105)),
    # both: the torque fraction is broken first (0.90 s against ~1.1 s)
    (dict(max_sat_time=0.105, max_torque_frac=0.9), 15.0, Reason.TORQUE,
     _first(lambda t, c: RATE * t / TORQUE_MAX > 0.9)),
    (dict(max_rel_speed=0.2), 15.0, Reason.REL_SPEED, 2.0),
    # the segment times out at 1.0 s: a saturation breach later is outside the window
    (dict(max_sat_time=0.105), 1.0, Reason.TIMEOUT, None),
])
def test_first_broken_limit_in_time(limits, timeout, reason, t_expected):
    v = _run(timeout, **limits)
    assert int(v.reason) == int(reason)
    assert bool(v.success) == (reason == Reason.OK)
    if reason == Reason.OK:
        assert np.isnan(float(v.t_fail))
        assert float(v.t_complete) == pytest.approx(2.0, abs=1e-9)
        assert float(v.rel_speed) == pytest.approx(V_REL, abs=1e-12)  # at the completing step
        # the window metrics: demand up to t = 2 s, saturated from t > TORQUE_MAX
        assert float(v.torque_frac) == pytest.approx(2.0 * RATE / TORQUE_MAX, rel=1e-12)
        assert float(v.sat_time) == pytest.approx(DT * sum(RATE * (i + 1) * DT > TORQUE_MAX for i in range(200)),
                                                  abs=1e-12)
    elif t_expected is None:
        assert float(v.t_fail) == pytest.approx(float(v.t_end), abs=1e-12) and float(v.t_end) < 1.1
    else:
        assert float(v.t_fail) == pytest.approx(t_expected, abs=1e-9)
