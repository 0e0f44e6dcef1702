"""The fused Pallas placement kernel against the XLA path and python-control (Pallas interpreter on CPU)."""

import functools

import control
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uavland_jax as ul
from uavland_jax.models import model_free_model
from uavland_jax.placement import POLE_TOL, Reason, acker, diagnose, placement_pallas, placement_pallas_many

P = ul.Plant.ardrone()

# its time is compiling Pallas kernels (interpreted) and designs (conftest.py)
pytestmark = pytest.mark.usefixtures("quick_compiles")


def _random_systems(n, count, seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(count, n, n))
    B = rng.normal(size=(count, n, 1))
    re = -rng.uniform(0.5, 5, (count, n))
    poles = re.astype(complex)
    poles[:, 0] = re[:, 0] + 2j  # one complex pair
    poles[:, 1] = re[:, 0] - 2j
    return A, B, poles


def test_inv_upper_is_the_inverse():
    from uavland_jax.placement.kernel import _inv_upper

    rng = np.random.default_rng(3)
    for n in (1, 3, 6):
        R = np.triu(rng.normal(size=(64, n, n)))
        R[:, range(n), range(n)] = rng.uniform(0.2, 2.0, size=(64, n))
        lanes = [[jnp.asarray(R[:, i, j]) for j in range(n)] for i in range(n)]
        X = _inv_upper(lanes, [1.0 / lanes[i][i] for i in range(n)])  # row i holds columns i..n-1
        got = np.zeros_like(R)
        for i in range(n):
            for j, x in enumerate(X[i]):
                got[:, i, i + j] = np.asarray(x)
        np.testing.assert_allclose(got, np.linalg.inv(R), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("n", [3, 6])
def test_kernel_acker_against_python_control_and_xla(n):
    A, B, poles = _random_systems(n, 40, seed=n)
    got = placement_pallas(jnp.asarray(A), jnp.asarray(B), jnp.asarray(poles))
    ref = acker(jnp.asarray(A), jnp.asarray(B), jnp.asarray(poles))
    assert got.K.shape == ref.K.shape == (40, 1, n)
    for i in range(40):
        pc = np.atleast_2d(control.acker(A[i], B[i], poles[i]))
        # random O(1) systems (cond(ctrb) up to ~1e4), as test_placement's acker test
        np.testing.assert_allclose(got.K[i], pc, rtol=1e-7, atol=1e-9 * np.abs(pc).max())
    np.testing.assert_allclose(got.K, ref.K, rtol=1e-9, atol=1e-11 * float(jnp.max(jnp.abs(ref.K))))
    np.testing.assert_allclose(got.coeffs_requested, ref.coeffs_requested, rtol=1e-14)
    np.testing.assert_allclose(got.ctrb, ref.ctrb, rtol=1e-6)
    # the achieved polynomial amplifies K's rounding by cond(ctrb) (and Faddeev-LeVerrier's own):
    # where that is moderate, both land on the requested polynomial far inside POLE_TOL
    well = np.asarray(ref.ctrb) > 1e-3
    assert well.sum() >= 10, well.sum()
    np.testing.assert_allclose(got.coeffs_achieved[well], ref.coeffs_achieved[well], rtol=1e-5)
    assert float(jnp.max(got.pole_error[well])) < 0.1 * POLE_TOL
    assert float(jnp.max(ref.pole_error[well])) < 0.1 * POLE_TOL
    np.testing.assert_allclose(got.alpha[well], ref.alpha[well], rtol=1e-5)  # distinct poles
    np.testing.assert_array_equal(got.reason[well], ref.reason[well])
    np.testing.assert_array_equal(got.stable, ref.stable)
    assert bool(jnp.all(got.ok[well]))


def test_kernel_flags_what_the_xla_path_flags():
    # uncontrollable, non-conjugate, unstable request, fine: one batch of the 3-state model
    A_mf, B_mf = model_free_model()
    A_unc = jnp.diag(jnp.array([-1.0, -2.0, -3.0]))
    B_unc = jnp.array([[1.0], [1.0], [0.0]])
    A = jnp.stack([A_unc, A_mf, A_mf, A_mf])
    B = jnp.stack([B_unc, B_mf, B_mf, B_mf])
    poles = jnp.array([[-4, -5, -6], [-1 + 1j, -2, -3], [1, -4, -5], [-3, -4, -5]], dtype=jnp.complex128)
    got = placement_pallas(A, B, poles)
    ref = acker(A, B, poles)
    assert int(got.reason[0]) in (Reason.UNCONTROLLABLE, Reason.NONFINITE)
    assert [int(r) for r in got.reason[1:]] == [Reason.BAD_POLES, Reason.UNSTABLE, Reason.OK]
    np.testing.assert_array_equal(got.reason[1:], ref.reason[1:])
    assert float(got.pole_error[2]) < POLE_TOL
    np.testing.assert_allclose(got.alpha[2:], [-1.0, 3.0], atol=1e-8)


def test_kernel_diagnoses_a_given_multi_input_gain():
    rng = np.random.default_rng(3)
    n = 100  # plausible plants whose decoupling pair measures down to ~1e-9 (test_placement)
    plant = ul.Plant.ardrone(m=rng.uniform(0.3, 1.5, n), l=rng.uniform(0.02, 0.2, n),
                             J_yy=rng.uniform(0.006, 0.018, n), k_theta=rng.uniform(1.0, 4.0, n),  # inside the inertia
                             k_wy=rng.uniform(0.02, 0.3, n))  # triangle with J_xx = 0.006, J_zz = 0.012
    A, B = ul.models.decoupling_model(plant, "x")
    poles = jnp.array([-3.5 + 9j, -3.5 - 9j, -3, -4, -5, -5])
    K = ul.placement.decoupling_K(plant, poles, "x")
    got = placement_pallas(A, B, poles, K=K)
    ref = diagnose(A, B, K, poles)
    assert got.K.shape == (n, 2, 6)
    np.testing.assert_allclose(got.coeffs_achieved, ref.coeffs_achieved, rtol=1e-10)
    # the measure's definition: C with each column, then each row at unit norm, 1 / (sqrt(n) ||C^+||_F)
    C = np.asarray(ul.placement.ctrb_matrix(A, B))
    C = C / np.linalg.norm(C, axis=-2, keepdims=True)
    s = np.linalg.svd(C / np.linalg.norm(C, axis=-1, keepdims=True), compute_uv=False)
    svd = 1 / (np.sqrt(6) * np.sqrt(np.sum(s**-2.0, axis=-1)))
    np.testing.assert_allclose(got.ctrb, svd, rtol=1e-6)
    np.testing.assert_allclose(got.alpha, ref.alpha, rtol=1e-6)
    # alpha of the achieved polynomial: its rounding (~1e-9 of a coefficient) moves the slowest
    # pole by about as much, on top of the bisection's ALPHA_RTOL
    np.testing.assert_allclose(got.alpha, 3.0, rtol=1e-8)
    np.testing.assert_array_equal(got.reason, ref.reason)
    assert bool(jnp.all(got.ok))


def _near_pole_tol(err):
    return (np.asarray(err) > POLE_TOL / 100) & (np.asarray(err) < POLE_TOL * 100)


@pytest.mark.parametrize("controller", ul.CONTROLLERS)
def test_design_backends_agree_on_a_plant_batch(controller):
    rng = np.random.default_rng(7)
    n = 100
    plant = ul.Plant.ardrone(m=rng.uniform(0.3, 1.0, n), l=rng.uniform(0.02, 0.15, n),
                             k_theta=rng.uniform(0.5, 2.0, n), k_phi=rng.uniform(0.5, 2.0, n))
    a = ul.design(plant, controller)
    b = ul.design(plant, controller, backend="pallas")
    assert set(a.placements) == set(b.placements)
    for ax, pa in a.placements.items():
        pb = b.placements[ax]
        for f in pa._fields:  # the XLA path leaves plant-independent fields unbatched (model-free ctrb)
            assert np.broadcast_shapes(getattr(pa, f).shape, getattr(pb, f).shape) == getattr(pb, f).shape, (ax, f)
        both = np.asarray(pa.ok & pb.ok)
        assert both.mean() > 0.5, (ax, both.mean())
        Ka, Kb = np.asarray(pa.K)[both], np.asarray(pb.K)[both]
        scale = np.abs(Ka).max(axis=(-2, -1), keepdims=True)
        np.testing.assert_allclose(Ka / scale, Kb / scale, atol=1e-8, err_msg=ax)
        # a design may flip only where it sits at a threshold: pole error within 100x of POLE_TOL
        flip = np.asarray(pa.reason != pb.reason)
        border = _near_pole_tol(pa.pole_error) | _near_pole_tol(pb.pole_error)
        assert not np.any(flip & ~border), (ax, np.nonzero(flip & ~border))
    np.testing.assert_array_equal(a.ok[:1], b.ok[:1])


def test_design_backend_is_validated():
    with pytest.raises(ValueError, match="backend"):
        ul.design(P, "coupled", backend="cuda")


def test_grouped_kernels_equal_one_kernel_per_problem():
    # two signatures, (3, 1, no K) three times and (6, 2, K given) twice, with batch shapes that
    # differ inside a group (and one that spans two blocks of lanes once concatenated)
    rng = np.random.default_rng(11)
    A3, B3, poles3 = _random_systems(3, 100, seed=1)
    A6 = rng.normal(size=(2, 3, 6, 6))
    B6 = rng.normal(size=(2, 3, 6, 2))
    K6 = rng.normal(size=(2, 3, 2, 6))
    problems = {
        "a": (A3, B3, poles3, None),  # (100,)
        "b": (A3[:35].reshape(5, 7, 3, 3), B3[0], poles3[:35].reshape(5, 7, 3), None),  # (5, 7), B broadcast
        "c": (A3[0], B3[0], poles3[0], None),  # ()
        "d": (A6, B6, jnp.array([-3.5 + 9j, -3.5 - 9j, -3, -4, -5, -5]), K6),  # (2, 3), poles broadcast
        "e": (A6[0], B6[0], -rng.uniform(0.5, 5, (3, 6)), K6[1]),  # (3,), real poles
    }
    got = placement_pallas_many(problems)
    assert list(got) == list(problems)
    for name, (A, B, poles, K) in problems.items():
        ref = placement_pallas(A, B, poles, K=K)
        for f in ref._fields:
            g, r = getattr(got[name], f), getattr(ref, f)
            assert g.shape == r.shape and g.dtype == r.dtype, (name, f, g.shape, r.shape)
            # pole_error is a relative residual at rounding level (1e-16..1e-13) for these placements:
            # the grouped program may order (and fuse) its operations differently, so it agrees to
            # 1e-12 absolute (measured 7.5e-14; POLE_TOL is 1e-6) and the rest to 1e-12 relative
            # (measured 1.5e-13), far below what a mixed-up slot would give
            atol = 1e-12 if f == "pole_error" else 0
            np.testing.assert_allclose(g, r, rtol=1e-12, atol=atol, err_msg=f"{name} {f}")
    assert got["b"].K.shape == (5, 7, 1, 3) and got["c"].K.shape == (1, 3) and got["d"].K.shape == (2, 3, 2, 6)


# Triton kernels per design, one per distinct (n states, p inputs, K given) of the axes
# (controllers.design, models): model-free x, y, z are all (3, 1) -> 1; coupled x, y (5, 1) share
# one and z (3, 1) has its own -> 2; decoupling on the paper model x, y (6, 2, K given) share one and
# z, psi (3, 1) another -> 2; on the exact model x, y are Roppenecker on XLA and z, psi share 1.
KERNELS = {("model_free", "paper"): 1, ("coupled", "paper"): 2, ("decoupling", "paper"): 3,
           ("decoupling", "exact"): 1}


@pytest.mark.parametrize(("controller", "model"), list(KERNELS))
def test_design_kernel_lowers_for_cuda_through_triton(controller, model, monkeypatch):
    # lowering needs no GPU: this catches an op without a Triton rule (or Mosaic GPU picked instead,
    # whose copies have no float64) before a GPU run does
    monkeypatch.setattr(ul.controllers, "placement_pallas_many",
                        functools.partial(placement_pallas_many, interpret=False))
    plant = ul.Plant.ardrone(l=np.linspace(0.05, 0.2, 300))
    # the undecorated design, so no CPU trace from the jit cache is reused
    design = ul.controllers.design.__wrapped__
    traced = jax.jit(lambda p: design(p, controller, model=model, backend="pallas")).trace(plant)
    text = traced.lower(lowering_platforms=("cuda",)).as_text()
    assert text.count("__gpu$xla.gpu.triton") == KERNELS[controller, model]


@pytest.mark.usefixtures("optimized")
def test_split_kernels_equal_the_fused_kernel():
    # compiled with XLA's optimisations (conftest.py): the bit-equality below is of two optimised
    # programs (with most optimisations off they differ in the last bit of ctrb); every call traces
    # its kernels anew, and the persistent cache keys on the compile options, so both are optimised
    # split=True runs the controllability measure as a kernel of its own and feeds it to the
    # placement kernel: the same operations on the same lanes, so the same bits, on a 6-state
    # signature with K given (as decoupling x, y) and a 5-state Ackermann one
    rng = np.random.default_rng(5)
    problems = {
        "dec": (rng.normal(size=(2, 3, 6, 6)), rng.normal(size=(2, 3, 6, 2)),
                jnp.array([-3.5 + 9j, -3.5 - 9j, -3, -4, -5, -5]), rng.normal(size=(2, 3, 2, 6))),
        "ack": (rng.normal(size=(7, 5, 5)), rng.normal(size=(7, 5, 1)), -rng.uniform(0.5, 5, (7, 5)), None),
    }
    fused = placement_pallas_many(problems, split=False)
    split = placement_pallas_many(problems, split=True)
    for name in problems:
        for f in fused[name]._fields:
            np.testing.assert_array_equal(getattr(split[name], f), getattr(fused[name], f), err_msg=f"{name} {f}")
        assert np.all(np.asarray(fused[name].ctrb) > 0), name  # the measure is computed, not left at 0
