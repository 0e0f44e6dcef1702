"""Gauss-Jordan small solves against numpy, and the CPU deadlock they replace."""

import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

from uavland_jax import linalg


@pytest.mark.parametrize("n, dtype", [(2, float), (5, float), (8, float), (6, complex), (8, complex)])
def test_solve_and_inv_match_numpy(n, dtype):
    rng = np.random.default_rng(n)
    A = rng.normal(size=(50, n, n)) + (1j * rng.normal(size=(50, n, n)) if dtype is complex else 0)
    B = rng.normal(size=(50, n, 3)).astype(dtype)
    ref = np.linalg.solve(A, B)
    # random O(1) matrices, cond up to ~1e3: partial pivoting keeps the error ~cond * eps
    np.testing.assert_allclose(linalg.solve(A, B), ref, rtol=1e-9, atol=1e-11)
    np.testing.assert_allclose(linalg.inv(A), np.linalg.inv(A), rtol=1e-9, atol=1e-11)


def test_solve_needs_pivoting():
    A = np.array([[0.0, 1.0, 2.0], [1e-3, 1.0, 0.0], [3.0, 0.0, 1.0]])
    b = np.array([[1.0], [2.0], [3.0]])
    np.testing.assert_allclose(linalg.solve(A, b), np.linalg.solve(A, b), rtol=1e-12)


def test_singular_gives_nonfinite_not_error():
    A = np.array([[1.0, 2.0], [2.0, 4.0]])
    x = np.asarray(linalg.solve(A, np.ones((2, 1))))
    assert not np.all(np.isfinite(x))


def test_loop_vmap_jit():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(4, 5, 5)) + 3 * np.eye(5)
    b = rng.normal(size=(4, 5, 1))
    out = linalg.solve(A, b)
    np.testing.assert_allclose(jax.vmap(linalg.solve)(A, b), out, rtol=1e-13)
    np.testing.assert_allclose(jax.jit(linalg.solve)(A, b), out, rtol=1e-13)
    for i in range(4):
        np.testing.assert_allclose(linalg.solve(A[i], b[i]), out[i], rtol=1e-13)


@pytest.mark.slow
def test_concurrent_batched_solves_do_not_deadlock():
    # four independent batched inv/solve in one program hung with jnp.linalg on a 2-core CPU (module
    # docstring); with linalg they must finish. Run in a subprocess so a hang is a timeout, not a stuck suite.
    code = textwrap.dedent("""
        import jax, jax.numpy as jnp, numpy as np
        import uavland_jax
        from uavland_jax import linalg
        f = jax.jit(lambda *xs: [linalg.inv(x) for x in xs] + [linalg.solve(x, x[..., :1]) for x in xs])
        rng = np.random.default_rng(0)
        xs = [jnp.asarray(rng.normal(size=(2048, 6, 6)) + 3 * np.eye(6)) for _ in range(4)]
        for _ in range(100):
            jax.block_until_ready(f(*xs))
        print("done")
    """)
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240)
    assert res.returncode == 0 and "done" in res.stdout, res.stderr[-2000:]


@pytest.mark.parametrize("shapes", [((7, 5, 5), (7, 5, 5)), ((5, 1), (3, 1, 5)), ((4, 6, 3), (3, 2))])
def test_matmul_both_paths_match_numpy(shapes):
    rng = np.random.default_rng(1)
    A, B = rng.normal(size=shapes[0]), rng.normal(size=shapes[1])
    for fused in (True, False, None):
        np.testing.assert_allclose(linalg.matmul(A, B, fused=fused), A @ B, rtol=1e-13, atol=1e-13)
    Ac = A + 1j * rng.normal(size=A.shape)
    np.testing.assert_allclose(linalg.matmul(Ac, B, fused=True), Ac @ B, rtol=1e-13, atol=1e-13)


def test_gpu_code_path_gives_the_same_designs(monkeypatch):
    """The broadcast-sum products the GPU takes, run here on the CPU: same gains and diagnostics."""
    import jax.numpy as jnp

    import uavland_jax as ul
    from uavland_jax.controllers import default_poles, design

    rng = np.random.default_rng(0)
    plant = ul.Plant.ardrone(m=rng.uniform(0.3, 1.5, 6), l=rng.uniform(0.02, 0.2, 6)).broadcast()
    # coupled on the paper's poles (rows 0-5) and on distinct x, y poles (rows 6-11, the same six
    # plants) in one batch, so that the slow unjitted run below designs coupled once
    twice = jax.tree.map(lambda a: jnp.concatenate([a, a]), plant)
    paper = default_poles("coupled")
    distinct = {"x": [-2.0, -3.0, -4.0, -5.0, -6.0], "y": [-2.5, -3.0, -4.0, -5.0, -6.0]}
    poles = {ax: jnp.concatenate([jnp.broadcast_to(paper[ax], (6, 5)),
                                  jnp.broadcast_to(jnp.asarray(distinct[ax], jnp.complex128), (6, 5))])
             for ax in distinct}
    # alpha of a k-fold repeated root moves by ~eps^(1/k) |root| under rounding (the paper's x, y
    # poles are 5-fold): tight only for distinct poles (and coupled z, as on distinct x, y before)
    paper_rows, distinct_rows = slice(0, 6), slice(6, 12)
    coupled_tol = {"x": [(paper_rows, 5e-3), (distinct_rows, 1e-9)], "y": [(paper_rows, 5e-3), (distinct_rows, 1e-9)],
                   "z": [(slice(None), 1e-9)]}
    cases = [(twice, "coupled", poles, coupled_tol), (plant, "decoupling", None, None)]
    ref = [design(pl, c, p) for pl, c, p, _ in cases]
    monkeypatch.setattr(jax, "default_backend", lambda: "gpu")
    assert linalg.matmul(np.eye(2), np.eye(2)).shape == (2, 2)
    jax.clear_caches()  # every jit traces afresh, with the patched backend
    try:
        got = [jax.jit(design.__wrapped__, static_argnums=1)(pl_in, c, p) for pl_in, c, p, _ in cases]
    finally:
        jax.clear_caches()  # later tests in this process trace for the CPU again
    for (_, c, _, tols), d_ref, d in zip(cases, ref, got, strict=True):
        for ax, pl in d.placements.items():
            r = d_ref.placements[ax]
            np.testing.assert_allclose(pl.K, r.K, rtol=1e-9, atol=1e-12)
            np.testing.assert_allclose(pl.coeffs_achieved, r.coeffs_achieved, rtol=1e-9, atol=1e-9)
            for rows, tol in (tols[ax] if tols else [(slice(None), 5e-3)]):
                np.testing.assert_allclose(pl.alpha[rows], r.alpha[rows], rtol=tol, atol=tol, err_msg=f"{c} {ax}")
            np.testing.assert_array_equal(pl.reason, r.reason)
