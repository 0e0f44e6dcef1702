"""Independent references and case generators for the numerics tests (50-digit mpmath).

Not a test module: imported by tests/test_numerics_*.py and by benchmarks/audit_placement.py
(the larger audit that CI does not run).
"""

from __future__ import annotations

import mpmath as mp
import numpy as np

import uavland_jax as ul

DIGITS = 50


def mp_charpoly(A, B=None, K=None) -> np.ndarray:
    """Coefficients of det(sI - A + B K) in exact-enough arithmetic (50 digits) from the float
    entries as given: the closed loop is formed in mpmath, so no float rounding of A - B K enters.
    Berkowitz-free: Faddeev-LeVerrier is exact in exact arithmetic, and 50 digits leave > 30 after
    its cancellation for the sizes here (n <= 10, entries <= 1e8)."""
    with mp.workdps(DIGITS):
        M = mp.matrix(np.asarray(A, dtype=float).tolist())
        if B is not None:
            M = M - mp.matrix(np.asarray(B, dtype=float).tolist()) * mp.matrix(np.asarray(K, dtype=float).tolist())
        n = M.rows
        c = [mp.mpf(1)]
        Mk = mp.zeros(n, n)
        for k in range(1, n + 1):
            Mk = M * Mk + c[-1] * mp.eye(n)
            MMk = M * Mk  # once per k (the trace's generator formed it once per diagonal entry)
            c.append(-sum(MMk[i, i] for i in range(n)) / k)
        return np.array([float(x) for x in c])


def mp_alpha(coeffs) -> float:
    """-max Re of the roots of the float polynomial as given, by mpmath's polyroots at 50 digits."""
    with mp.workdps(DIGITS):
        asc = [mp.mpf(float(x)) for x in coeffs][::-1]
        roots = mp.polyroots(asc, maxsteps=400, extraprec=400, asc=True)
        return -max(float(mp.re(r)) for r in roots)


def root_scaled_error(achieved, requested, rho) -> np.ndarray:
    """`placement.Placement.pole_error` in numpy: max_k |a_k - r_k| rho^-k / max_k |r_k| rho^-k."""
    achieved, requested = np.asarray(achieved), np.asarray(requested)
    scale = np.asarray(rho, dtype=float)[..., None] ** -np.arange(requested.shape[-1])
    return np.max(np.abs(achieved - requested) * scale, -1) / np.max(np.abs(requested) * scale, -1)


def neighbourhood(count: int, seed: int) -> ul.Plant:
    """AR.Drone plants with every Table I field and attitude gain scaled by a factor uniform in
    0.5..2 (g by 0.98..1.02), drawn until the inertias satisfy the triangle inequality (`Plant.valid`)."""
    rng = np.random.default_rng(seed)
    base = ul.Plant.ardrone()
    fields = {}
    rows = []
    while len(rows) < count:
        f = {name: float(getattr(base, name)) * rng.uniform(0.5, 2.0) for name in ul.plant.field_names()}
        f["g"] = float(base.g) * rng.uniform(0.98, 1.02)
        J = f["J_xx"], f["J_yy"], f["J_zz"]
        if 2 * max(J) <= sum(J):
            rows.append(f)
    for name in ul.plant.field_names():
        fields[name] = np.array([r[name] for r in rows])
    return ul.Plant.from_dict(fields)


def wide_spectrum_matrix(rng, n: int, rho: float = 1.0, unstable: float | None = None, cond: float = 10.0):
    """A = V diag(lam) V^-1 (real, lam closed under conjugation) with |lam| log-uniform over
    rho 1e-4 .. rho and cond(V) about `cond`; if `unstable` is given, the slowest mode is moved to
    +unstable (a real eigenvalue). Returns (A, lam)."""
    lam = []
    while len(lam) < n:
        mag = rho * 10 ** rng.uniform(-4, 0)
        if n - len(lam) >= 2 and rng.random() < 0.5:
            z = mag * np.exp(1j * rng.uniform(np.pi / 2 + 0.05, np.pi))
            lam += [z, np.conj(z)]
        else:
            lam.append(-mag + 0j)
    lam = np.array(lam)
    if unstable is not None:
        real = np.flatnonzero(np.abs(lam.imag) == 0)
        k = real[np.argmin(np.abs(lam[real]))] if real.size else None
        if k is None:  # no real mode: replace a pair by two real modes
            lam[-2:] = [-rho * 1e-2, unstable]
        else:
            lam[k] = unstable
    D = np.zeros((n, n))
    i = 0
    while i < n:  # real block-diagonal form of diag(lam)
        if lam[i].imag != 0:
            a, b = lam[i].real, abs(lam[i].imag)
            D[i:i + 2, i:i + 2] = [[a, b], [-b, a]]
            i += 2
        else:
            D[i, i] = lam[i].real
            i += 1
    U, _, Vt = np.linalg.svd(rng.normal(size=(n, n)))
    V = U @ np.diag(np.geomspace(1.0, cond, n)) @ Vt
    return V @ D @ np.linalg.inv(V), lam


def random_place_problems(count: int, n: int, seed: int):
    """Random controllable n-state, 2-input pairs (entries of A of standard deviation 30, so
    ||A||_F ~ 30 n) and conjugate-closed stable poles of moduli 1..30 (a pair or two real poles at
    each even position; n even), the regime above the paper's sizes where a polynomial from the
    Hessenberg form loses the slow roots. Returns
    (A (count, n, n), B (count, n, 2), poles (count, n) complex, zero_states (n,)): a pole pair
    (i, i + 1) shares its zero state, so that K is real."""
    if n % 2:
        raise ValueError(f"random_place_problems: expected an even n, found {n}")
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(count, n, n)) * 30
    B = rng.normal(size=(count, n, 2))
    lam = np.zeros((count, n), complex)
    for i in range(count):
        for k in range(0, n, 2):
            mag = 10 ** rng.uniform(0, 1.5, 2)
            if rng.random() < 0.5:
                z = mag[0] * np.exp(1j * rng.uniform(np.pi / 2 + 0.2, np.pi))
                lam[i, k:k + 2] = z, np.conj(z)
            else:
                lam[i, k:k + 2] = -mag
    return A, B, lam, pair_zero_states(n)


def pair_zero_states(n: int) -> np.ndarray:
    """Zero states (0, 0, 1, 1, ..) for `place` with 2 inputs: pole pair (i, i + 1) shares one, so
    that a conjugate pair gives a real K."""
    return np.repeat(np.arange(n // 2), 2)
