"""Pole placement against python-control, scipy and reference numbers worked out by hand from Table I."""

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.signal
from hypothesis import given
from hypothesis import strategies as st

import uavland_jax as ul
from uavland_jax.models import coupled_model, decoupling_model, model_free_model
from uavland_jax.placement import (
    PAPER_ZERO_STATES,
    POLE_TOL,
    Reason,
    acker,
    decoupling_gain,
    place,
)
from uavland_jax.stability import poles_numpy

P = ul.Plant.ardrone()
# Reference numbers worked out by hand from Table I (products of table values): rounding only.
REF_EXACT = 1e-9
PAPER_DEC = jnp.array([-3.5 + 9j, -3.5 - 9j, -3, -4, -5, -5])


def root_scaled_error(A, B, K, poles):
    """Independent check: numpy's eigenvalue-based polynomial of A - B K against the request."""
    achieved = np.poly(np.asarray(A) - np.asarray(B) @ np.asarray(K)).real
    requested = np.poly(np.asarray(poles)).real
    rho = np.max(np.abs(poles))
    scale = rho ** -np.arange(len(requested))
    return np.max(np.abs(achieved - requested) * scale) / np.max(np.abs(requested) * scale)


def test_model_free_K1_reference():
    A, B = model_free_model()
    res = acker(A, B, jnp.array([-3.0, -4.0, -5.0]))
    np.testing.assert_allclose(res.K, [[12, 47, -60]], rtol=REF_EXACT)
    assert bool(res.ok)


def test_decoupling_z_reference():
    A, B = decoupling_model(P, "z")
    np.testing.assert_allclose(acker(A, B, jnp.array([-3.0, -3, -3])).K, [[9, 27, -27]], rtol=REF_EXACT)


def test_decoupling_gain_38_reference():
    Kx = [[12, 47, 0, 9.81, -60, 0], [0.3456, 1.3536, 0.034, 0.80281, -1.728, -3.26375]]
    Ky = [[12, 47, 0, -9.81, -60, 0], [-0.3456, -1.3536, 0.032, 0.74456, 1.728, -2.7975]]
    for axis, ref in (("x", Kx), ("y", Ky)):
        res = decoupling_gain(P, PAPER_DEC, axis)
        # 0.80281 and 0.74456 are printed to 5 decimals in the notes
        np.testing.assert_allclose(res.K, ref, rtol=REF_EXACT, atol=1e-5)
        assert bool(res.ok) and res.pole_error < 1e-12


def test_closed_loop_39_block_structure():
    res = decoupling_gain(P, PAPER_DEC, "x")
    A, B = decoupling_model(P, "x")
    Acl = np.asarray(A - B @ res.K)
    a, b, c = -12.0, 47.0, -60.0
    d, e, f = -12.0, 128.25, -466.25
    expected = [[a, -b, 0, 0, -c, 0], [1, 0, 0, 0, 0, 0], [0, 0, d, -e, 0, -f],
                [0, 0, 1, 0, 0, 0], [0, -1, 0, 0, 0, 0], [0, 0, 0, -1, 0, 0]]
    np.testing.assert_allclose(Acl, expected, atol=1e-10)


@pytest.mark.parametrize("axis", ["x", "y"])
def test_roppenecker_reproduces_38(axis):
    A, B = decoupling_model(P, axis)
    ours = place(A, B, PAPER_DEC, PAPER_ZERO_STATES)
    closed = decoupling_gain(P, PAPER_DEC, axis)
    # the numerical formula reproduces (38) to 1e-11
    np.testing.assert_allclose(ours.K, closed.K, atol=1e-10)
    assert bool(ours.ok)


def test_coupled_gains_reference_and_python_control():
    # as worked out by hand, to one unit of the last printed digit (its -0.0294 is -0.029345)
    K2 = ([17.736, 109.06, -0.0294, 9.644, -230.40], [1e-3, 1e-2, 1e-4, 1e-3, 1e-2])
    K3 = ([847.4, -453.7, -172.7, -1041.1, -751.7], [0.1] * 5)
    for axis, (ref, half_digit) in (("x", K2), ("y", K3)):
        A, B = coupled_model(P, axis)
        res = acker(A, B, jnp.full(5, -5.0))
        assert np.all(np.abs(np.asarray(res.K[0]) - ref) <= half_digit)
        pc = control.acker(np.asarray(A), np.asarray(B), [-5.0] * 5)
        # python-control computes the same formula; the y axis is badly conditioned (cond ~ 7e5)
        np.testing.assert_allclose(res.K, np.atleast_2d(pc), rtol=1e-9)
        assert bool(res.ok)


@pytest.mark.parametrize("seed", range(5))
def test_acker_random_systems_against_python_control(seed):
    rng = np.random.default_rng(seed)
    n = rng.integers(2, 7)
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, 1))
    re = -rng.uniform(0.5, 5, n)
    poles = re.astype(complex)
    if n >= 2:  # one complex pair
        poles[0] = re[0] + 2j
        poles[1] = re[0] - 2j
    res = acker(jnp.asarray(A), jnp.asarray(B), jnp.asarray(poles))
    pc = np.atleast_2d(control.acker(A, B, poles))
    # random O(1) systems: cond(ctrb) up to ~1e4, so agreement to ~1e-9 relative
    np.testing.assert_allclose(res.K, pc, rtol=1e-7, atol=1e-9 * np.abs(pc).max())
    assert bool(res.ok)
    np.testing.assert_allclose(poles_numpy(A - B @ np.asarray(res.K)), poles_numpy(np.diag(poles)), atol=1e-6)


@pytest.mark.parametrize("seed", range(5))
def test_place_random_systems_eigenvalues_and_scipy(seed):
    rng = np.random.default_rng(100 + seed)
    n = 6
    A = rng.normal(size=(n, n))
    B = rng.normal(size=(n, 2))
    poles = np.array([-1 + 2j, -1 - 2j, -2, -3, -4, -5])
    zero_states = rng.integers(0, n, size=n)
    res = place(jnp.asarray(A), jnp.asarray(B), jnp.asarray(poles), tuple(zero_states))
    lam = np.sort_complex(np.linalg.eigvals(A - B @ np.asarray(res.K)))
    if bool(res.ok):
        np.testing.assert_allclose(lam, np.sort_complex(poles), atol=1e-7)
    else:
        assert int(res.reason) != Reason.OK
    # same eigenvalues as scipy's (different, also valid) multi-input gain
    sp = scipy.signal.place_poles(A, B, poles)
    np.testing.assert_allclose(np.sort_complex(sp.computed_poles), np.sort_complex(poles), atol=1e-7)


def test_place_eigenvector_structure_of_37():
    # lam_i must not appear in state j(i): the closed-loop eigenvector w_i has w_i[j(i)] = 0
    A, B = decoupling_model(P, "x")
    res = place(A, B, PAPER_DEC, PAPER_ZERO_STATES)
    Acl = np.asarray(A - B @ res.K)
    lam, V = np.linalg.eig(Acl)
    for i, target in enumerate(np.asarray(PAPER_DEC)):
        if i in (4, 5):  # the repeated -5 has a 2-D eigenspace; checked through (39) instead
            continue
        k = np.argmin(np.abs(lam - target))
        v = V[:, k] / np.max(np.abs(V[:, k]))
        assert abs(v[PAPER_ZERO_STATES[i]]) < 1e-8


def test_place_pole_at_open_loop_eigenvalue_stays_finite():
    # choose the decoupling rotational pair equal to the open-loop attitude poles of (8)
    lam_ol = np.linalg.eigvals(np.asarray(ul.models.attitude_model(P, "y")))
    poles = jnp.array([lam_ol[0], lam_ol[1], -3, -4, -5, -5])
    A, B = decoupling_model(P, "x")
    res = place(A, B, poles, PAPER_ZERO_STATES)
    closed = decoupling_gain(P, poles, "x")
    assert bool(res.ok)
    np.testing.assert_allclose(res.K, closed.K, atol=1e-9)


def test_coupled_loses_controllability_at_2mgl():
    # docs/models.md, "Where controllability is lost": at k_theta = 2 m g l a zero cancels the integrator
    bad = P.replace(k_theta=2 * P.mgl)
    A, B = coupled_model(bad, "x")
    res = acker(A, B, jnp.full(5, -5.0))
    assert not bool(res.ok)
    assert int(res.reason) in (Reason.UNCONTROLLABLE, Reason.POLE_ERROR, Reason.NONFINITE)
    # near it, the design is accepted but the controllability measure drops by orders
    near = acker(*coupled_model(P.replace(k_theta=2 * P.mgl * 1.01), "x"), jnp.full(5, -5.0))
    nominal = acker(*coupled_model(P, "x"), jnp.full(5, -5.0))
    assert float(near.ctrb) < 0.05 * float(nominal.ctrb)


def test_uncontrollable_pair_is_flagged():
    A = jnp.diag(jnp.array([-1.0, -2.0, -3.0]))
    B = jnp.array([[1.0], [1.0], [0.0]])
    res = acker(A, B, jnp.array([-4.0, -5.0, -6.0]))
    assert not bool(res.ok) and int(res.reason) in (Reason.UNCONTROLLABLE, Reason.NONFINITE)
    res2 = place(A, jnp.concatenate([B, B], axis=1), jnp.array([-4.0, -5.0, -6.0]), (0, 1, 0))
    assert not bool(res2.ok)


def test_non_conjugate_poles_are_flagged():
    A, B = model_free_model()
    res = acker(A, B, jnp.array([-1 + 1j, -2 + 0j, -3 + 0j]))
    assert int(res.reason) == Reason.BAD_POLES


def test_unstable_request_is_placed_but_not_ok():
    A, B = model_free_model()
    res = acker(A, B, jnp.array([1.0, -4.0, -5.0]))
    assert res.pole_error < POLE_TOL and int(res.reason) == Reason.UNSTABLE
    np.testing.assert_allclose(res.alpha, -1.0, atol=1e-8)


def _batch(n, seed=0):
    rng = np.random.default_rng(seed)
    J_xx, J_yy = rng.uniform(0.004, 0.02, n), rng.uniform(0.004, 0.02, n)
    return ul.Plant.ardrone(
        m=rng.uniform(0.3, 1.0, n), l=rng.uniform(0.02, 0.15, n), k_theta=rng.uniform(0.5, 2.0, n),
        k_phi=rng.uniform(0.5, 2.0, n), J_xx=J_xx, J_yy=J_yy, J_zz=0.9 * (J_xx + J_yy),  # physical inertias
    )


def test_placement_loop_vmap_jit():
    batch = _batch(6)
    poles = jnp.asarray(PAPER_DEC)
    fns = {
        "acker": lambda p: acker(*coupled_model(p, "x"), jnp.full(5, -5.0)).K,
        "place": lambda p: place(*decoupling_model(p, "y"), poles, PAPER_ZERO_STATES).K,
        "closed": lambda p: decoupling_gain(p, poles, "y").K,
    }
    for name, f in fns.items():
        jf = jax.jit(f)  # the batched call, and below one design per call
        jt = jf(batch)
        vm = jax.jit(jax.vmap(f))(batch.broadcast())
        loop = np.stack([jf(jax.tree.map(lambda x, i=i: x[i], batch.broadcast())) for i in range(6)])
        np.testing.assert_allclose(vm, jt, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(loop, jt, rtol=1e-10, atol=1e-12)
        if name == "closed":  # op by op as well (most of this test's time for the other two)
            np.testing.assert_allclose(f(batch), jt, rtol=1e-10, atol=1e-12)


_acker_jit = jax.jit(acker)
_place_jit = jax.jit(place, static_argnums=3)


@given(
    m=st.floats(0.1, 3.0), l=st.floats(0.0, 0.3), k=st.floats(0.05, 3.0), kw=st.floats(0.005, 0.5),
    J=st.floats(0.006, 0.018),  # J_yy inside the triangle of J_xx = 0.006, J_zz = 0.012
    re=st.lists(st.floats(-12, -0.5), min_size=6, max_size=6),
    im=st.floats(0.0, 12.0),
)
def test_property_placed_within_tolerance_or_flagged(m, l, k, kw, J, re, im):
    plant = ul.Plant.ardrone(m=m, l=l, k_theta=k, k_wy=kw, J_yy=J)
    poles = np.array([re[0] + 1j * im, re[0] - 1j * im, *re[2:]], dtype=complex)
    cases = [
        (coupled_model(plant, "x"), poles[1:], lambda A, B, p: _acker_jit(A, B, jnp.asarray(p))),
        (decoupling_model(plant, "x"), poles,
         lambda A, B, p: _place_jit(A, B, jnp.asarray(p), PAPER_ZERO_STATES)),
    ]
    for (A, B), p, method in cases:
        if method is cases[0][2]:
            p = np.array([re[1], re[2], re[3], re[4], re[5]], dtype=complex)
        res = method(A, B, p)
        if bool(res.ok):
            # independent (numpy eigenvalue) evaluation agrees with the claimed placement
            assert root_scaled_error(A, B, res.K, p) < 100 * POLE_TOL
        else:
            assert int(res.reason) in {r.value for r in Reason if r != Reason.OK}


def test_exact_model_coupled_loses_controllability_at_mgl_not_2mgl():
    # Seen in the stability-region report and checked here: on the exact hinged model the zero of
    # r_ddot_EE -> r sits at s = 0 when k = m g l (criterion (12)'s boundary), not at 2 m g l.
    mgl = float(P.mgl)
    at_mgl = ul.design(P.replace(k_theta=mgl, k_phi=mgl), "coupled", model="exact")
    at_2mgl = ul.design(P.replace(k_theta=2 * mgl, k_phi=2 * mgl), "coupled", model="exact")
    for ax in ("x", "y"):
        assert int(at_mgl.placements[ax].reason) == Reason.UNCONTROLLABLE
        assert bool(at_2mgl.placements[ax].ok)


def _ctrb_measure_svd(A, B):
    """Independent: 1 / (sqrt(n) ||C^+||_F) of the column- then row-normalised C from numpy's SVD."""
    C = np.asarray(ul.placement.ctrb_matrix(A, B))
    C = C / np.linalg.norm(C, axis=-2, keepdims=True)
    Cn = C / np.linalg.norm(C, axis=-1, keepdims=True)
    s = np.linalg.svd(Cn, compute_uv=False)
    return 1 / (np.sqrt(C.shape[-2]) * np.sqrt(np.sum(s**-2.0, axis=-1)))


def test_multi_input_ctrb_measure_against_svd():
    # the decoupling pair on plausible plants, and random 8-state pairs with ||A|| ~ 10 (the
    # measure's QR factor by modified Gram-Schmidt against numpy's SVD of the same matrix)
    rng = np.random.default_rng(3)
    n = 300
    plant = ul.Plant.ardrone(m=rng.uniform(0.3, 1.5, n), l=rng.uniform(0.02, 0.2, n),
                             J_yy=rng.uniform(0.007, 0.018, n), k_theta=rng.uniform(1.0, 4.0, n),
                             k_wy=rng.uniform(0.02, 0.3, n))
    A, B = decoupling_model(plant, "x")
    got = np.asarray(ul.placement.ctrb_measure(A, B))
    np.testing.assert_allclose(got, _ctrb_measure_svd(A, B), rtol=1e-6)
    A = rng.normal(size=(100, 8, 8)) * 10
    B = rng.normal(size=(100, 8, 2))
    ref = _ctrb_measure_svd(A, B)
    np.testing.assert_allclose(ul.placement.ctrb_measure(jnp.asarray(A), jnp.asarray(B)), ref, rtol=1e-6)
    # and the single-input definition is the same quantity
    Ac, Bc = coupled_model(P, "x")
    np.testing.assert_allclose(ul.placement.ctrb_measure(Ac, Bc), _ctrb_measure_svd(Ac, Bc), rtol=1e-9)
