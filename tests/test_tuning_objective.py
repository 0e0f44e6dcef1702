"""The tuning objective: gradients against central finite differences, smooth metrics' sanity."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavland_jax import Plant, Scenario
from uavland_jax.controllers import design
from uavland_jax.rollout import Sim, rollout
from uavland_jax.tuning import Parametrization, Problem, Schedule, Weights, evaluate, flatten, smooth_rollout, unflatten

# its time is compiling gradient programs of short rollouts (conftest.py)
pytestmark = pytest.mark.usefixtures("quick_compiles")

# A short problem (two set-points, 0.8 s each at dt 1e-2): the gradient path is the same as for
# the full experiment (gains formula -> RK4 scan -> smooth metrics), only shorter.
SCENARIO = dict(setpoints=[[0.75, 0.05, 0.55], [0.7, 0.1, 0.5]])
SCHEDULE = Schedule(segment_time=0.8, dt=1e-2, settle_width=5e-3, beta=5.0)
WEIGHTS = Weights(effort=0.5, peak_acc=0.5, peak_tilt=0.5)  # every metric on the gradient path

# Directional derivative d/dh J(theta + h v) by central differences with h = 1e-5: truncation
# O(h^2 J''') ~ 1e-10 and round-off O(eps J / h) ~ 1e-11 relative, so a relative error of 1e-6
# leaves four orders of margin and still catches any dropped term (errors of order 1e-2 .. 1).
_H = 1e-5
_RTOL = 1e-6
_ATOL = 1e-9

CASES = [("model_free", "paper"), ("decoupling", "paper"), ("coupled", "exact")]


@functools.cache
def _problem(controller, model):
    plant = Plant.ardrone()
    flown = jax.tree.map(lambda a: a[None], plant)
    sc = Scenario.default(**SCENARIO)
    par = Parametrization.create(controller)
    pr = Problem(param=par, model=model, schedule=SCHEDULE, weights=WEIGHTS)
    f = lambda v: evaluate(pr, unflatten(par, v), plant, flown, sc).value  # noqa: E731
    return par, jax.jit(jax.value_and_grad(f)), jax.jit(jax.vmap(f))


@pytest.mark.parametrize(("controller", "model"), CASES)
def test_gradient_matches_finite_differences(controller, model):
    par, vg, fwd = _problem(controller, model)
    key = jax.random.PRNGKey(7)
    points = [flatten(par.paper_theta())] + list(flatten(par.sample(key, (2,))))
    dirs = jax.random.normal(jax.random.PRNGKey(8), (2, par.size))
    for th in points:
        value, grad = vg(th)
        assert np.isfinite(value) and np.all(np.isfinite(grad))
        probes = jnp.stack([th + s * _H * d for d in dirs for s in (1.0, -1.0)])
        vals = np.asarray(fwd(probes)).reshape(len(dirs), 2)
        fd = (vals[:, 0] - vals[:, 1]) / (2 * _H)
        ad = np.asarray(dirs @ grad)
        np.testing.assert_allclose(ad, fd, rtol=_RTOL, atol=_ATOL, err_msg=f"{controller} at {th}")


def test_rotational_poles_need_an_attitude_disturbance():
    """Decoupling at the hinge level: on the paper's moves the angles stay at zero, so the psi
    poles get no gradient (below 1e-30: the smoothing epsilons); an initial attitude
    (Scenario.euler0) gives them one, and it matches finite differences."""
    plant = Plant.ardrone()
    flown = jax.tree.map(lambda a: a[None], plant)
    par = Parametrization.create("decoupling")
    pr = Problem(param=par, model="paper", schedule=SCHEDULE, weights=WEIGHTS)
    th = par.paper_theta()

    # jitted, so that the two scenarios (same shapes) share one compile of the value and one of its
    # gradient (run eagerly, every call traced and compiled its scans afresh)
    value = jax.jit(lambda theta, sc: evaluate(pr, theta, plant, flown, sc).value)
    grad = jax.jit(jax.grad(value))

    upright = grad(th, Scenario.default(**SCENARIO))
    assert np.max(np.abs(np.asarray(upright["psi"]))) < 1e-30  # zero up to the smoothing epsilons
    tilted_sc = Scenario.default(**SCENARIO, euler0=(0.03, -0.03, 0.2))
    tilted = grad(th, tilted_sc)
    g = np.asarray(tilted["psi"])
    assert np.all(np.isfinite(g)) and np.max(np.abs(g)) > 1e-4
    d = jnp.asarray(g / np.linalg.norm(g))
    shift = lambda h: {**th, "psi": th["psi"] + h * d}  # noqa: E731
    fd = (value(shift(_H), tilted_sc) - value(shift(-_H), tilted_sc)) / (2 * _H)
    np.testing.assert_allclose(float(fd), float(np.linalg.norm(g)), rtol=_RTOL, atol=_ATOL)


# Poles of a design that diverges within 0.15 s (coupled, paper model: gains ~4e4, found among
# random starts); with the paper's coupled poles it is the y design that diverges (docs/models.md,
# "The coupled y instability").
_DIVERGING = {"x": [-11.78, -10.07, -19.07, -17.73, -11.84], "y": [-12.70, -7.48, -7.67, -6.58, -16.61],
              "z": [-5.36, -18.46, -14.88]}


def test_gradient_finite_and_pointing_back_where_the_design_diverges():
    """A diverging design keeps a finite objective and gradient (the frozen state is not stepped
    again, RK4 stages see unit quaternions, rate and speed bound the state), and a small step
    against the gradient lowers the objective: the gradient points back."""
    plant = Plant.ardrone()
    flown, sc = jax.tree.map(lambda a: a[None], plant), Scenario.default(**SCENARIO)
    par = Parametrization.create("coupled")
    pr = Problem(param=par, model="paper", schedule=SCHEDULE, weights=WEIGHTS)

    def f(v):
        ev = evaluate(pr, unflatten(par, v), plant, flown, sc)
        return ev.value, ev.metrics.failed[0]

    vg = jax.jit(jax.value_and_grad(f, has_aux=True))
    for poles in (None, _DIVERGING):
        th = par.paper_theta() if poles is None else par.theta({ax: jnp.asarray(p, complex) for ax, p in poles.items()})
        (value, failed), grad = vg(flatten(th))
        assert bool(failed)
        assert np.isfinite(value) and np.all(np.isfinite(grad)) and np.linalg.norm(grad) > 0
        (lower, _), _ = vg(flatten(th) - 1e-3 * grad / np.linalg.norm(grad))
        assert float(lower) < float(value)


def test_smooth_path_deviation_bounds_the_rollouts():
    """path_dev is a logsumexp over the same samples: at least the event-based rollout's max path
    deviation (same dt, one set-point, so the same trajectory up to completion), at most that plus
    the smooth max's bias log(N) / beta cm and 2 mm for the hold after completion, which the event
    window leaves out (the path stays within the 1 cm ball there)."""
    plant = Plant.ardrone()
    sc = Scenario.default(setpoints=[[0.9, 0.1, 0.6]])
    sched = Schedule(segment_time=3.0, dt=5e-3)
    for controller in ("model_free", "decoupling"):
        K = design(plant, controller).K
        m = smooth_rollout(plant, K, sc, controller, sched)
        _, ev = rollout(plant, K, sc, controller, Sim(dt=sched.dt, t_final=3.0, record=False))
        n = sched.steps_per_segment()
        dev, smooth = float(ev.max_path_dev), float(m.path_dev)
        assert dev - 1e-6 <= smooth <= dev + np.log(n) / sched.beta * 0.01 + 2e-3, (controller, dev, smooth)
