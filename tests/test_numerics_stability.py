"""hurwitz alpha to a relative tolerance, and hurwitz(charpoly(A)) as a matrix stability verdict,
against 50-digit roots and constructed spectra."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numerics_reference import mp_alpha, mp_charpoly, wide_spectrum_matrix

import uavland_jax as ul
from uavland_jax.stability import (
    ALPHA_RTOL,
    LANES_MAX,
    charpoly,
    charpoly_loops,
    closed_loop_charpoly,
    closed_loop_charpoly_loops,
    hurwitz,
    root_bound,
)

_verdict = jax.jit(lambda A: hurwitz(charpoly(A)))
# The stated margin (docs/numerics.md): an eigenvalue with Re > STABILITY_MARGIN * rho(A) is never
# called stable, for n <= 6 and eigenvector condition numbers up to 1e3 (measured: no miss down
# to 1e-10 rho; the first misses at 1e-12 rho with cond(V) = 1e3).
STABILITY_MARGIN = 1e-9


def _random_roots(rng, n):
    """n roots, moduli log-uniform over 1e-4..1e4, conjugate pairs and real ones, some unstable."""
    roots = []
    while len(roots) < n:
        mag = 10 ** rng.uniform(-4, 4)
        if n - len(roots) >= 2 and rng.random() < 0.4:
            z = mag * np.exp(1j * rng.uniform(0.02, np.pi - 0.02))
            roots += [z, np.conj(z)]
        else:
            roots.append(mag * (1 if rng.random() < 0.3 else -1) + 0j)
    return np.array(roots)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 6])
def test_alpha_relative_accuracy_for_root_scales_1e_minus4_to_1e4(n):
    rng = np.random.default_rng(n)
    coeffs = np.stack([np.poly(_random_roots(rng, n)).real for _ in range(40)])
    res = hurwitz(jnp.asarray(coeffs))
    ref = np.array([mp_alpha(c) for c in coeffs])  # roots of the same float coefficients
    np.testing.assert_array_equal(np.asarray(res.stable), ref > 0)
    np.testing.assert_allclose(np.asarray(res.alpha), ref, rtol=ALPHA_RTOL)


def test_alpha_unstable_beside_fast_roots():
    # the bracket [-R, 0] with Cauchy's R and 60 halvings gave -2.2e8 here
    c = np.poly([-1e3, -2e3, -4e3, -7e3, 100.0])
    np.testing.assert_allclose(float(hurwitz(jnp.asarray(c)).alpha), -100.0, rtol=ALPHA_RTOL)
    c = np.poly([-5.1e4, -3e4 + 2e4j, -3e4 - 2e4j, 1.0])
    np.testing.assert_allclose(float(hurwitz(jnp.asarray(c.real)).alpha), -1.0, rtol=ALPHA_RTOL)


def test_fujiwara_bound_is_a_bound_and_tight():
    rng = np.random.default_rng(3)
    for n in (1, 3, 6):
        roots = [_random_roots(rng, n) for _ in range(50)]
        R = np.asarray(root_bound(jnp.asarray(np.stack([np.poly(r).real for r in roots]))))
        top = np.array([np.abs(r).max() for r in roots])
        assert np.all(R >= top * (1 - 1e-12)) and np.all(R <= 2 * n * top * (1 + 1e-12))


def test_alpha_keeps_the_input_float_dtype():
    c = np.poly([-1.0, -2.0, -3.0])
    assert hurwitz(jnp.asarray(c, jnp.float32)).alpha.dtype == jnp.float32
    assert hurwitz(jnp.asarray(c)).alpha.dtype == jnp.float64
    assert charpoly(jnp.eye(3, dtype=jnp.float32)).dtype == jnp.float32


def test_leading_zero_is_nan_under_tracing():
    res = jax.jit(hurwitz)(jnp.array([0.0, 1.0, 2.0]))
    assert not bool(res.stable) and np.isnan(float(res.alpha))


@pytest.mark.parametrize("n", [3, 6])
@pytest.mark.parametrize("cond", [10.0, 1e3])
def test_matrix_verdict_margin_on_wide_spectra(n, cond):
    # spectra over 4 decades with a slow unstable mode at 1e-8 .. 1e-4 of rho(A): Faddeev-LeVerrier
    # called up to a quarter of these stable at cond(V) = 1e3; the Hessenberg path none
    rng = np.random.default_rng(int(n * cond))
    mats, margins = [], []
    for _ in range(80):
        rho = 10 ** rng.uniform(-2, 2)
        delta = 10 ** rng.uniform(np.log10(STABILITY_MARGIN) + 1, -4)
        A, lam = wide_spectrum_matrix(rng, n, rho=rho, unstable=delta * rho, cond=cond)
        mats.append(A)
        margins.append(np.linalg.eigvals(A).real.max() / np.abs(np.linalg.eigvals(A)).max())
    res = _verdict(jnp.asarray(np.stack(mats)))
    assert np.all(np.asarray(margins) > STABILITY_MARGIN)
    assert not np.any(np.asarray(res.stable))
    # and the stable ones are called stable, alpha to the eigenvalues' accuracy
    stable = np.stack([wide_spectrum_matrix(rng, n, rho=1.0, cond=cond)[0] for _ in range(80)])
    res = _verdict(jnp.asarray(stable))
    assert np.all(np.asarray(res.stable))
    ref = -np.linalg.eigvals(stable).real.max(-1)
    # the slowest mode is >= 1e-4 rho: its eigenvalue moves by ~cond eps ||A||, so ~1e-9 relative
    np.testing.assert_allclose(np.asarray(res.alpha), ref, rtol=1e-6)


_closed_verdict = jax.jit(lambda A, B, K: hurwitz(closed_loop_charpoly(A, B, K)))


@pytest.mark.parametrize("p", [1, 2])
def test_closed_loop_verdict_margin_with_a_fast_open_loop(p):
    # A = A_cl + B K with ||K|| = 1..1e4 rho(A_cl): the open loop is far faster than the closed loop
    # A_cl, whose slow pair sits at Re = +delta rho (cond(V) = 1). The Markov form alone cancels
    # open-loop coefficients ~||A||^k down to ~rho^k and called up to 30 % of these stable; the
    # formed A - B K (chosen where ||A - B K|| < ||A||) resolves them
    rng = np.random.default_rng(100 + p)
    n = 5
    mats, Bs, Ks, margins = [], [], [], []
    for gain in np.repeat(10.0 ** np.arange(0, 5), 16):
        delta = 10 ** rng.uniform(np.log10(STABILITY_MARGIN) + 1, -4)
        D = np.zeros((n, n))
        D[range(n - 2), range(n - 2)] = -(10 ** rng.uniform(-2, 0, n - 2))
        D[-2:, -2:] = [[delta, 1.0], [-1.0, delta]]
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        B, K = rng.normal(size=(n, p)), gain * rng.normal(size=(p, n))
        Acl = Q @ D @ Q.T
        mats.append(Acl + B @ K)
        Bs.append(B)
        Ks.append(K)
        lam = np.linalg.eigvals(Acl)
        margins.append(lam.real.max() / np.abs(lam).max())
    A, B, K = (jnp.asarray(np.stack(x)) for x in (mats, Bs, Ks))
    assert np.all(np.asarray(margins) > STABILITY_MARGIN)
    assert not np.any(np.asarray(_closed_verdict(A, B, K).stable))
    # the AR.Drone's own closed loops (slow open loop, large K) are judged on the Markov form: see
    # tests/test_numerics_placement.py


def test_charpoly_against_50_digits_on_wide_spectra():
    # relative to each coefficient's own scale e_k(|lam|) (the coefficient of prod (s + |lam_i|)):
    # Faddeev-LeVerrier missed the small-root coefficients here by orders
    rng = np.random.default_rng(4)
    for n in (3, 6, 10):  # 10: the looped form (above LANES_MAX)
        for _ in range(10):
            A, lam = wide_spectrum_matrix(rng, n, rho=1e2, cond=10.0)
            ref = mp_charpoly(A)
            scale = np.poly(-np.abs(lam)).real
            got = np.asarray(charpoly(jnp.asarray(A)))
            np.testing.assert_array_less(np.abs(got - ref), 1e-10 * scale)


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_looped_charpolys_agree_with_the_lanes(n):
    # the same algorithms as loops over arrays (used above LANES_MAX states): rounding apart, the
    # coefficients of the lane code, relative to each coefficient's own scale e_k(|lam|)
    rng = np.random.default_rng(40 + n)
    A = np.stack([wide_spectrum_matrix(rng, n, rho=10.0, cond=10.0)[0] for _ in range(20)])
    B, K = rng.normal(size=(20, n, 2)), rng.normal(size=(20, 2, n))
    scale = np.stack([np.poly(-np.abs(np.linalg.eigvals(a))).real for a in A])
    loops, lanes = np.asarray(charpoly_loops(jnp.asarray(A))), np.asarray(charpoly(jnp.asarray(A)))
    np.testing.assert_array_less(np.abs(loops - lanes), 1e-12 * scale)
    got = np.asarray(closed_loop_charpoly_loops(*(jnp.asarray(x) for x in (A, B, K))))
    ref = np.asarray(closed_loop_charpoly(*(jnp.asarray(x) for x in (A, B, K))))
    assert LANES_MAX >= n
    np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-11 * np.abs(ref).max())


def test_eigfreq_damping_nan_gain_is_nan():
    modes = ul.eigfreq_damping(ul.Plant.ardrone().replace(k_theta=np.nan))
    assert np.isnan(float(modes.y.w0)) and np.isnan(float(modes.y.zeta)) and not bool(modes.y.stable)
    assert float(modes.x.w0) > 0  # the other axes unaffected
