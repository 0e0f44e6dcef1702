"""The three designs and their control laws (Section III)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uavland_jax as ul
from uavland_jax.controllers import (
    CONTROLLERS,
    Feedback,
    control,
    design,
    design_columns,
    state_vectors,
)
from uavland_jax.models import coupled_model, decoupling_model, model_free_model
from uavland_jax.placement import Reason

P = ul.Plant.ardrone()
TOL = 1e-9  # gains are rounding-level functions of the table values


def test_paper_designs_reference_numbers():
    mf = design(P, "model_free")
    for ax in "xyz":
        np.testing.assert_allclose(mf.K[ax], [[12, 47, -60]], rtol=TOL)
    co = design(P, "coupled")
    np.testing.assert_allclose(co.K["z"], [[12, 47, -60]], rtol=TOL)
    np.testing.assert_allclose(co.K["x"][0, :2], [17.736, 109.06], atol=1e-2)
    de = design(P, "decoupling")
    np.testing.assert_allclose(de.K["z"], [[9, 27, -27]], rtol=TOL)
    np.testing.assert_allclose(de.K["x"][1, 5], -3.26375, rtol=TOL)
    for d in (mf, co, de):
        assert bool(d.ok) and int(d.reason) == 0
        np.testing.assert_allclose(d.alpha, 3.0, atol=1e-4)  # slowest requested pole is -3


def test_closed_loop_of_law_equals_A_minus_BK():
    # the law applied to the model's own state gives the input u = -K xi used in A - B K
    rng = np.random.default_rng(0)
    de = design(P, "decoupling")
    fb = Feedback(*(jnp.asarray(rng.normal(size=3)) for _ in range(6)))
    cmd = control(de.K, "decoupling", fb)
    xi = state_vectors("decoupling", fb)
    ux = -np.asarray(de.K["x"]) @ np.asarray(xi["x"])
    uy = -np.asarray(de.K["y"]) @ np.asarray(xi["y"])
    np.testing.assert_allclose(cmd.a_EE[:2], [ux[0], uy[0]], rtol=1e-12)
    # u_x carries d_tau_att,y and u_y carries d_tau_att,x, eqs. (29)-(30)
    np.testing.assert_allclose(cmd.d_tau_att[:2], [uy[1], ux[1]], rtol=1e-12)
    # x couples to (w_y, theta), y to (w_x, phi), eqs. (34)-(35)
    np.testing.assert_array_equal(xi["x"], [fb.r_dot[0], fb.r_rel[0], fb.w[1], fb.euler[1], fb.int_r[0],
                                            fb.int_euler[1]])
    np.testing.assert_array_equal(xi["psi"], [fb.w[2], fb.euler[2], fb.int_euler[2]])


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_linear_simulation_with_law_converges(controller):
    # Euler-integrate each axis model under the law and check the set-point is reached
    d = design(P, controller)
    models = {
        "model_free": {ax: model_free_model() for ax in "xyz"},
        "coupled": {ax: coupled_model(P, ax) for ax in "xyz"},
        "decoupling": {ax: decoupling_model(P, ax) for ax in ("x", "y", "z", "psi")},
    }[controller]
    for ax, (A, B) in models.items():
        A, B, K = map(np.asarray, (A, B, d.K[ax]))
        n = A.shape[0]
        x = np.zeros(n)
        r_d = np.zeros(n)
        pos = 1  # r, or psi for the psi axis
        integ = n - (2 if (controller == "decoupling" and ax in "xy") else 1)
        r_d[integ] = 0.1  # set-point 0.1 enters as + r_d in d/dt int r~
        dt = 1e-3
        for _ in range(15000):
            x = x + dt * ((A - B @ K) @ x + r_d)
        assert abs(x[pos] - 0.1) < 1e-3, (ax, x)


def test_design_batched_loop_vmap_jit():
    ls = jnp.linspace(0.02, 0.15, 4)
    batch = ul.Plant.ardrone(l=ls)
    for controller in CONTROLLERS:
        b = design(batch, controller)
        # `design` is itself jitted: b is the jit of the batch, v the vmap, singles the loop (one
        # compile each; the loop calls `design` itself, so it reuses the scalar program the other
        # tests of the worker compiled: a jit around the jitted call would compile it again)
        v = jax.vmap(lambda p, c=controller: design(p, c))(batch.broadcast())
        singles = [design(ul.Plant.ardrone(l=float(li)), controller) for li in ls]
        for ax in b.K:
            np.testing.assert_allclose(v.K[ax], b.K[ax], rtol=1e-10, atol=1e-12)
            for i, single in enumerate(singles):
                np.testing.assert_allclose(single.K[ax], b.K[ax][i], rtol=1e-10, atol=1e-12)


def test_batched_poles_broadcast_with_plant():
    re = jnp.linspace(-2.0, -6.0, 3)
    poles = {"x": jnp.stack([re, re - 1, re - 2, re - 3, re - 4], -1)}
    d = design(P, "coupled", poles)
    assert d.K["x"].shape == (3, 1, 5) and d.ok.shape == (3,)
    cols = design_columns(d)
    assert cols["K_x_15"].shape == (3,) and cols["ok"].dtype == bool


def test_design_flags_failure_without_raising():
    bad = ul.Plant.ardrone(k_theta=jnp.array([0.66, 2 * float(P.mgl)]))
    d = design(bad, "coupled")
    np.testing.assert_array_equal(d.ok, [True, False])
    assert int(d.reason[1]) != Reason.OK and int(d.reason[0]) == Reason.OK


@pytest.mark.parametrize("kwargs, match", [
    (dict(controller="pid"), "controller: expected one of"),
    (dict(controller="coupled", poles={"psi": jnp.ones(3)}), "has axes"),
    (dict(controller="coupled", poles={"x": jnp.ones(3)}), "expected 5 poles"),
    (dict(controller="coupled", model="true"), "model: expected one of"),
])
def test_design_rejects_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        design(P, **kwargs)
