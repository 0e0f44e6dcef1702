"""Placement checks against 50-digit references: no correct gain rejected, no wrong gain passed,
reasons that say what happened; the XLA path and the Pallas kernel (interpreted) alike."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from numerics_reference import (
    mp_charpoly,
    neighbourhood,
    pair_zero_states,
    random_place_problems,
    root_scaled_error,
)

import uavland_jax as ul
from uavland_jax.models import coupled_model, decoupling_model
from uavland_jax.placement import (
    CTRB_TOL,
    PAPER_ZERO_STATES,
    POLE_TOL,
    Reason,
    acker,
    ctrb_measure,
    decoupling_gain,
    diagnose,
    place,
    placement_pallas,
    placement_pallas_many,
)
from uavland_jax.stability import closed_loop_charpoly

# The example of a correct gain that the Faddeev-LeVerrier check rejected (cond(ctrb) ~ 1e10).
EXAMPLE = dict(m=0.43861, J_xx=0.0049081, J_yy=0.0043990, J_zz=0.011441, l=0.059896, g=9.8251,
               k_phi=0.72023, k_theta=0.51210, k_psi=0.029235, k_wx=0.031205, k_wy=0.092325, k_wz=0.019162)
# Agreement of the float achieved polynomial with the 50-digit one of the same A, B, K, in the
# root-scaled measure of `pole_error`: the Markov-parameter formula's error is ~eps |K| |A^j B|
# relative to rho^k (K up to ~1e7 here); 1e-8 is 100x under POLE_TOL.
ACHIEVED_TOL = 1e-8
# `ul.design` is jitted itself (a jit around it would compile each program a second time, apart
# from the same programs the worker's other tests compile)
_design = ul.design


def test_issue_example_is_ok_on_both_backends():
    # (its inertias violate the triangle inequality, so `design` calls the plant invalid; the
    # placement and its check are tested on the model directly)
    plant = ul.Plant.ardrone().replace(**EXAMPLE)
    A, B = coupled_model(plant, "x")
    lam = jnp.full(5, -5.0 + 0j)
    xla = acker(A, B, lam)
    ker = placement_pallas_many({"x": (A, B, lam, None)})["x"]
    exact = mp_charpoly(A, B, xla.K)
    req = np.poly(np.full(5, -5.0))
    # the gain itself is right to ~1e-9 (50 digits), and both checks now say so
    assert root_scaled_error(exact, req, 5.0) < 1e-8
    for res in (xla, ker):
        assert int(res.reason) == Reason.OK, Reason(int(res.reason)).name
        assert root_scaled_error(np.asarray(res.coeffs_achieved), exact, 5.0) < ACHIEVED_TOL
    # forming A - B K in float loses the polynomial (c_3 off by ~5e-6 relative): the cause
    Acl_exact_of_rounded = mp_charpoly(np.asarray(A) - np.asarray(B) @ np.asarray(xla.K))
    assert root_scaled_error(Acl_exact_of_rounded, req, 5.0) > POLE_TOL


_acker = jax.jit(acker)
_diagnose = jax.jit(diagnose)
_place = jax.jit(place, static_argnums=3)


@pytest.mark.slow
def test_neighbourhood_no_false_rejection_no_wrong_pass():
    # 40 plants x 4 axis designs here (mostly mpmath time); benchmarks/audit_placement.py runs
    # every controller, model and backend on thousands. Faddeev-LeVerrier on the formed A - B K
    # rejected ~5 % of the coupled designs of this neighbourhood.
    count = 40
    plants = neighbourhood(count, seed=11)
    rng = np.random.default_rng(5)
    fast = np.repeat(-rng.uniform(20, 100, (count, 1)), 5, 1) + 0j  # coupled poles at -20..-100
    paper = np.broadcast_to(np.asarray(ul.controllers.default_poles("decoupling")["x"]), (count, 6))
    A5, B5 = coupled_model(plants, "x")
    A6, B6 = decoupling_model(plants, "y")
    A6e, B6e = decoupling_model(plants, "x", "exact")
    cases = {"coupled x, -20..-100": (A5, B5, fast, _acker(A5, B5, jnp.asarray(fast))),
             "decoupling y, (38)": (A6, B6, paper, decoupling_gain(plants, jnp.asarray(paper), "y")),
             "decoupling x exact, (36)-(37)": (A6e, B6e, paper,
                                               _place(A6e, B6e, jnp.asarray(paper), PAPER_ZERO_STATES))}
    kernel = placement_pallas_many({"coupled": (A5, B5, fast, None), "decoupling": (A6, B6, paper, cases[
        "decoupling y, (38)"][3].K)})
    for name, (A, B, lam, pl) in cases.items():
        A, B, K = (np.broadcast_to(np.asarray(x), (count, *x.shape[-2:])) for x in (A, B, pl.K))
        exact = np.stack([mp_charpoly(A[i], B[i], K[i]) for i in range(count)])
        req = np.stack([np.poly(p).real for p in lam])
        rho = np.abs(lam).max(-1)
        err = root_scaled_error(exact, req, rho)
        stable = np.array([np.all(np.roots(e).real < 0) for e in exact])
        ok = np.asarray(pl.ok)
        assert not np.any((err < 0.1 * POLE_TOL) & stable & ~ok), (name, np.asarray(pl.reason)[~ok])
        assert not np.any(ok & (err > POLE_TOL)), name
        # the reported polynomial is the exact one of the float gains
        assert np.max(root_scaled_error(np.asarray(pl.coeffs_achieved), exact, rho)) < ACHIEVED_TOL, name
    # the kernel agrees on every verdict and on the gain
    for key, name in (("coupled", "coupled x, -20..-100"), ("decoupling", "decoupling y, (38)")):
        ref = cases[name][3]
        np.testing.assert_array_equal(np.asarray(kernel[key].reason), np.asarray(ref.reason), err_msg=name)
        np.testing.assert_allclose(kernel[key].coeffs_achieved, ref.coeffs_achieved, rtol=1e-9)


def test_wrong_gain_is_still_caught():
    # a gain perturbed by 1e-5 relative: exact pole error ~1e-4, reported as pole_error
    A, B = coupled_model(ul.Plant.ardrone(), "x")
    lam = jnp.full(5, -5.0 + 0j)
    K = acker(A, B, lam).K * (1 + 1e-5 * jnp.arange(1, 6))
    assert int(diagnose(A, B, K, lam).reason) == Reason.POLE_ERROR
    assert int(placement_pallas_many({"x": (A, B, lam, K)})["x"].reason) == Reason.POLE_ERROR


def test_closed_loop_charpoly_against_mpmath_on_large_gains():
    # random pairs with gains up to 1e6 (the rank-p B K whose rounding Faddeev-LeVerrier on the
    # formed A - B K could not survive): coefficients against 50 digits, relative to |c| + rho^k
    rng = np.random.default_rng(2)
    for n, p in ((3, 1), (5, 1), (6, 2)):
        A = rng.normal(size=(20, n, n))
        B = rng.normal(size=(20, n, p))
        K = rng.normal(size=(20, p, n)) * 10 ** rng.uniform(0, 6, (20, 1, 1))
        got = np.asarray(closed_loop_charpoly(jnp.asarray(A), jnp.asarray(B), jnp.asarray(K)))
        for i in range(20):
            ref = mp_charpoly(A[i], B[i], K[i])
            # error bound ~ eps sum_j |a| |K| |A^j B|: 1e-16 * 1e6 * ||A^j B|| with n! growth
            scale = np.abs(K[i]).max() * np.array([np.linalg.norm(np.linalg.matrix_power(A[i], k)) + 1
                                                    for k in range(n + 1)])
            np.testing.assert_array_less(np.abs(got[i] - ref), 1e-12 * scale * (1 + np.abs(ref)))


# ---------------------------------------------------------------- reasons


def test_exactly_uncontrollable_pairs_say_uncontrollable():
    lam = jnp.full(5, -5.0 + 0j)
    for A, B in (coupled_model(ul.Plant.ardrone(l=0.0), "x"),                     # l = 0: no coupling
                 (coupled_model(ul.Plant.ardrone(), "x")[0], jnp.zeros((5, 1)))):  # a zero B
        assert int(acker(A, B, lam).reason) == Reason.UNCONTROLLABLE
        assert int(placement_pallas_many({"x": (A, B, lam, None)})["x"].reason) == Reason.UNCONTROLLABLE
    d = _design(ul.Plant.ardrone(l=0.0), "coupled")
    assert int(d.placements["x"].reason) == Reason.UNCONTROLLABLE


def test_split_conjugate_pair_is_complex_gain():
    # lam_1 in the rotational block, its conjugate lam_3 in the translational one
    split = jnp.array([-3.5 + 9j, -3.0, -3.5 - 9j, -4, -5, -5])
    for model in ("paper", "exact"):
        d = _design(ul.Plant.ardrone(), "decoupling", {"x": split}, model=model)
        assert int(d.placements["x"].reason) == Reason.COMPLEX_GAIN, model
        assert int(d.placements["y"].reason) == Reason.OK
    assert int(decoupling_gain(ul.Plant.ardrone(), split, "x").reason) == Reason.COMPLEX_GAIN
    A, B = decoupling_model(ul.Plant.ardrone(), "x", "exact")
    assert int(place(A, B, split, PAPER_ZERO_STATES).reason) == Reason.COMPLEX_GAIN


def test_controllable_ten_state_two_input_is_not_called_uncontrollable():
    # ||A|| ~ 30: the powers A^j B span 1e13, which the row-normalised measure read as < 1e-15
    rng = np.random.default_rng(8)
    A = rng.normal(size=(40, 10, 10)) * 30
    B = rng.normal(size=(40, 10, 2))
    m = np.asarray(ctrb_measure(jnp.asarray(A), jnp.asarray(B)))
    assert m.min() > 1e3 * CTRB_TOL
    # against the SVD of the same equilibrated matrix
    C = np.concatenate([np.linalg.matrix_power(A, j) @ B for j in range(10)], axis=-1)
    C = C / np.linalg.norm(C, axis=-2, keepdims=True)
    C = C / np.linalg.norm(C, axis=-1, keepdims=True)
    s = np.linalg.svd(C, compute_uv=False)
    np.testing.assert_allclose(m, 1 / np.sqrt(10 * np.sum(s**-2.0, -1)), rtol=1e-6)


# ---------------------------------------------------------------- more states than the paper's

_TEN_ZERO_STATES = pair_zero_states(10)
_place_ten = jax.jit(lambda A, B, lam: place(A, B, lam, _TEN_ZERO_STATES))


def _exact_errors(A, B, K, lam):
    exact = np.stack([mp_charpoly(A[i], B[i], K[i]) for i in range(len(A))])
    req = np.stack([np.poly(p).real for p in lam])
    return root_scaled_error(exact, req, np.abs(lam).max(-1))


def test_ten_state_two_input_place_is_judged_right():
    # Roppenecker's formula and the checks above LANES_MAX states run as loops (they compiled in
    # minutes unrolled); the polynomial from the Hessenberg form misjudged 3 or 4 of the 39 right
    # gains among these 40 (pole_error, or unstable with alpha < 0 for alpha > 0.7; which ones
    # depends on the rounding of the code generation): with the eigenvalue judgement each verdict
    # is that of the exact polynomial of the float gain, and its error is the exact one where the
    # gain is moderate (the 40th has |K| ~ 5e5 and an exact error above POLE_TOL: a bad gain)
    A, B, lam, _ = random_place_problems(40, 10, seed=8)
    pl = _place_ten(jnp.asarray(A), jnp.asarray(B), jnp.asarray(lam))
    err = _exact_errors(A, B, np.asarray(pl.K), lam)
    ok = np.asarray(pl.ok)
    np.testing.assert_array_equal(ok, err < POLE_TOL)
    assert ok.sum() == 39, [Reason(int(r)).name for r in np.asarray(pl.reason)]
    good = err < 1e-2 * POLE_TOL
    np.testing.assert_allclose(np.asarray(pl.pole_error)[good], err[good], rtol=0, atol=1e-2 * POLE_TOL)
    Acl = A - B @ np.asarray(pl.K)
    top = np.linalg.eigvals(Acl).real.max(-1)
    np.testing.assert_allclose(np.asarray(pl.alpha)[good], -top[good], rtol=1e-9)


def test_ten_state_wrong_gain_and_unstable_poles_are_caught():
    A, B, lam, _ = random_place_problems(8, 10, seed=81)
    lam[:4, 9] = 0.5  # an unstable real pole requested (its partner at 8 stays real)
    lam[:4, 8] = -3.0
    pl = _place_ten(jnp.asarray(A), jnp.asarray(B), jnp.asarray(lam))
    err = _exact_errors(A, B, np.asarray(pl.K), lam)
    assert not np.any(np.asarray(pl.stable)[:4])
    placed = err[:4] < POLE_TOL  # placed, hence unstable (the pole error comes first where not)
    assert placed.sum() >= 3
    np.testing.assert_array_equal(np.asarray(pl.reason)[:4], np.where(placed, Reason.UNSTABLE, Reason.POLE_ERROR))
    np.testing.assert_allclose(np.asarray(pl.alpha)[:4][placed], -0.5, rtol=1e-6)
    assert np.all(np.asarray(pl.ok)[4:])
    K = np.asarray(pl.K)[4:] * (1 + 1e-5 * np.arange(1, 11))
    res = diagnose(jnp.asarray(A[4:]), jnp.asarray(B[4:]), jnp.asarray(K), jnp.asarray(lam[4:]))
    assert np.all(np.asarray(res.reason) == Reason.POLE_ERROR)
    assert np.all(_exact_errors(A[4:], B[4:], K, lam[4:]) > POLE_TOL)


def test_ten_state_repeated_poles():
    # a double and a triple pole, a repeated conjugate pair, a ten-fold pole (chains of five on two
    # inputs, genuinely ill-conditioned): every verdict agrees with the exact polynomial of the float gain
    count = 12
    rng = np.random.default_rng(12)
    A, B, _, _ = random_place_problems(count, 10, seed=12)
    lam = -(10 ** rng.uniform(0, 1.3, (count, 10))) + 0j
    patterns = [lambda p: p.__setitem__(3, p[2]), lambda p: p.__setitem__(slice(2, 5), p[2]),
                lambda p: p.__setitem__(slice(None, 4), [-3 + 4j, -3 - 4j, -3 + 4j, -3 - 4j]),
                lambda p: p.__setitem__(slice(None), p[0])]
    for i in range(count):
        patterns[i % len(patterns)](lam[i])
    pl = _place_ten(jnp.asarray(A), jnp.asarray(B), jnp.asarray(lam))
    err = _exact_errors(A, B, np.asarray(pl.K), lam)
    ok = np.asarray(pl.ok)
    assert np.all(ok[np.arange(count) % 4 != 3]), [Reason(int(r)).name for r in np.asarray(pl.reason)]
    np.testing.assert_array_equal(ok, err < POLE_TOL)
    # a k-fold eigenvalue moves by ~eps^(1/k): the reported error is the exact one to ~3e-7 here
    np.testing.assert_allclose(np.asarray(pl.pole_error), err, rtol=0, atol=0.5 * POLE_TOL)


def test_rounding_imaginary_part_beside_a_right_real_gain_is_not_complex_gain(monkeypatch):
    # 10-state pairs of the audit (benchmarks/audit_placement.py --states 10, seed 0) whose
    # ill-conditioned W leaves an imaginary part above 1e-8 in K while the real part places the poles
    from uavland_jax.placement import roppenecker

    A, B, lam, J = random_place_problems(1000, 10, seed=0)
    pick = [68, 390, 490, 550, 844, 876, 940, 962]
    A, B, lam = A[pick], B[pick], lam[pick]
    pl = place(jnp.asarray(A), jnp.asarray(B), jnp.asarray(lam), J)
    assert np.all(np.asarray(pl.ok)), [Reason(int(r)).name for r in np.asarray(pl.reason)]
    assert np.all(_exact_errors(A, B, np.asarray(pl.K), lam) < POLE_TOL)
    monkeypatch.setattr(roppenecker, "POLE_TOL", 0.0)  # the imaginary part alone decides
    assert np.all(np.asarray(place(jnp.asarray(A), jnp.asarray(B), jnp.asarray(lam), J).reason) == Reason.COMPLEX_GAIN)


def test_looped_jordan_chains_match_the_unrolled(monkeypatch):
    # the loop over the poles (above LANES_MAX) does the unrolled steps in the same order: same bits
    from uavland_jax.placement import roppenecker

    rng = np.random.default_rng(25)
    lam = -(10 ** rng.uniform(0, 1.3, (8, 6))) + 0j
    lam[0, 3] = lam[0, 2]
    lam[1, 2:5] = lam[1, 2]
    lam[2, :] = lam[2, 0]
    lam[3, :4] = [-3 + 4j, -3 - 4j, -3 + 4j, -3 - 4j]
    A, B = decoupling_model(neighbourhood(8, seed=26), "x", "exact")
    ref = place(A, B, jnp.asarray(lam), PAPER_ZERO_STATES)
    monkeypatch.setattr(roppenecker, "LANES_MAX", 0)
    got = place(A, B, jnp.asarray(lam), PAPER_ZERO_STATES)
    np.testing.assert_array_equal(np.asarray(got.K), np.asarray(ref.K))


def test_uncontrollable_random_pairs_stay_below_tol():
    # exactly uncontrollable in exact arithmetic, hidden by a rounded similarity; 40 pairs, as the
    # controllable ten-state test, so that the 10-state measure's operations compile once
    rng = np.random.default_rng(9)
    for n, p in ((5, 1), (6, 2), (10, 2)):
        A = rng.normal(size=(40, n, n)) * 10
        B = rng.normal(size=(40, n, p))
        A[:, -2:, :-2] = 0
        B[:, -2:, :] = 0
        T = rng.normal(size=(40, n, n))
        m = np.asarray(ctrb_measure(jnp.asarray(T @ A @ np.linalg.inv(T)), jnp.asarray(T @ B)))
        assert m.max() < CTRB_TOL, (n, p, m.max())


def test_single_input_place_with_repeated_poles_is_ackermann():
    A, B = coupled_model(ul.Plant.ardrone(), "x")
    lam = jnp.full(5, -5.0 + 0j)
    res = place(A, B, lam, np.zeros((5, 0), dtype=int))
    ref = acker(A, B, lam)
    assert bool(res.ok)
    np.testing.assert_array_equal(res.K, ref.K)


def test_two_input_place_with_repeated_poles_places_them():
    # lam_3 = lam_4 on the decoupling model's zero states j = 3 (omega) and 4 (angle), which are
    # equivalent on the kernel (angle' = omega), gave W singular and a gain of ~1e17 reported as
    # complex_gain, pole_error or nonfinite; a triple pole, a six-fold one (at most m = 2
    # eigenvectors: chains of three) and a repeated conjugate pair likewise. Checked on the exact
    # 50-digit polynomial of the float gain, 12 plants of the AR.Drone neighbourhood
    count = 12
    plants = neighbourhood(count, seed=23)
    rng = np.random.default_rng(24)
    lam = -(10 ** rng.uniform(0, 1.3, (count, 6))) + 0j
    patterns = [lambda p: p.__setitem__(3, p[2]), lambda p: p.__setitem__(slice(2, 5), p[2]),
                lambda p: p.__setitem__(slice(None), p[0]),
                lambda p: p.__setitem__(slice(None, 4), [-3 + 4j, -3 - 4j, -3 + 4j, -3 - 4j])]
    for i in range(count):
        patterns[i % len(patterns)](lam[i])
    A, B = decoupling_model(plants, "x", "exact")
    pl = _place(A, B, jnp.asarray(lam), PAPER_ZERO_STATES)
    assert np.all(np.asarray(pl.ok)), [Reason(int(r)).name for r in np.asarray(pl.reason)]
    A, B, K = (np.asarray(x) for x in (A, B, pl.K))
    exact = np.stack([mp_charpoly(A[i], B[i], K[i]) for i in range(count)])
    req = np.stack([np.poly(p).real for p in lam])
    # repeated poles are placed as well as simple ones: the exact polynomial of the float gain
    # within 1e-9 (root-scaled) of the requested one, as for the paper's poles
    assert np.max(root_scaled_error(exact, req, np.abs(lam).max(-1))) < 1e-3 * POLE_TOL
    # (the paper's lam_5 = lam_6 on j = 4 and 2 keeps two eigenvectors: test_placement.py's
    # test_roppenecker_reproduces_38 and test_place_eigenvector_structure_of_37)


# ---------------------------------------------------------------- the boundary


@pytest.mark.parametrize("controller, backend", [("model_free", "xla"), ("model_free", "pallas"),
                                                 ("coupled", "xla"), ("decoupling", "xla")])
def test_invalid_plant_is_never_ok(controller, backend):
    # NaN mass, negative mass, negative hinge length, J_zz > J_xx + J_yy, negative J_xx, and the
    # valid AR.Drone last; made by replace/from_dict(validate=False), which do not validate
    P = ul.Plant.ardrone()
    fields = {f: np.full(6, float(getattr(P, f))) for f in ul.plant.field_names()}
    for i, (name, value) in enumerate((("m", np.nan), ("m", -0.4), ("l", -0.06), ("J_zz", 0.02), ("J_xx", -1.0))):
        fields[name][i] = value
    plants = ul.Plant.from_dict(fields, validate=False)
    d = _design(plants, controller, backend=backend)
    np.testing.assert_array_equal(np.asarray(d.reason), [Reason.INVALID_PLANT] * 5 + [Reason.OK])
    assert bool(_design(P.replace(l=-0.06), controller, backend=backend).reason == Reason.INVALID_PLANT)


def test_validate_rejects_the_triangle_inequality():
    with pytest.raises(ValueError, match=r"J_zz <= J_xx \+ J_yy"):
        ul.Plant.ardrone(J_zz=0.014)
    with pytest.raises(ValueError, match=r"J_xx <= J_yy \+ J_zz"):
        ul.Plant.ardrone(J_xx=0.02)
    ul.Plant.ardrone(J_zz=0.013)  # equality: a flat body, allowed (as MuJoCo)
    assert not bool(ul.Plant.ardrone().replace(J_zz=0.0131).valid())


def test_triangle_inequality_matches_mujoco():
    mujoco = pytest.importorskip("mujoco")

    def compiles(J):
        xml = (f'<mujoco><worldbody><body><joint type="free"/><inertial pos="0 0 0" mass="1" '
               f'diaginertia="{J[0]} {J[1]} {J[2]}"/></body></worldbody></mujoco>')
        try:
            mujoco.MjModel.from_xml_string(xml)
            return True
        except ValueError:
            return False

    for J in ((0.006, 0.007, 0.012), (0.006, 0.007, 0.014), (0.02, 0.007, 0.012), (0.006, 0.03, 0.012)):
        assert compiles(J) == bool(ul.plant.triangle_ok(*J)), J


@pytest.mark.parametrize("call, match", [
    (lambda: acker(jnp.eye(3), jnp.ones((3, 1)), jnp.ones(2)), r"expected 3 poles .* found shape \(2,\)"),
    (lambda: acker(jnp.eye(3), jnp.ones((2, 1)), jnp.ones(3)), r"expected B of shape \(\.\.\., 3, p\)"),
    (lambda: acker(jnp.ones((3, 2)), jnp.ones((3, 1)), jnp.ones(3)), r"expected A of shape \(\.\.\., n, n\)"),
    (lambda: acker(jnp.eye(3), jnp.ones((3, 2)), jnp.ones(3)), r"single input"),
    (lambda: acker(jnp.eye(3) * 1j, jnp.ones((3, 1)), jnp.ones(3)), r"expected real A"),
    (lambda: place(jnp.eye(3), jnp.ones((3, 2)), -jnp.ones(3), (0, 1)), r"zero_states of shape \(3,\)"),
    (lambda: place(jnp.eye(3), jnp.ones((3, 2)), -jnp.ones(3), (0, 1, 3)), r"zero_states in 0 \.\. 2"),
    (lambda: place(jnp.eye(3), jnp.ones((3, 2)), -jnp.ones(3), (0, 1.5, 2)), r"integer zero_states"),
    (lambda: ul.charpoly(jnp.ones((2, 3))), r"charpoly: expected A of shape"),
    (lambda: ul.charpoly(jnp.eye(2) * 1j), r"charpoly: expected real A"),
    (lambda: ul.hurwitz(jnp.array([0.0, 1.0, 2.0])), r"non-zero leading coefficient"),
    (lambda: ul.hurwitz(jnp.array([1.0 + 0j, 2.0])), r"hurwitz: expected real coeffs"),
    (lambda: ul.hurwitz(jnp.array([1.0])), r"n >= 1"),
    (lambda: diagnose(jnp.eye(3), jnp.ones((3, 1)), jnp.ones((1, 2)), -jnp.ones(3)), r"K of shape \(\.\.\., 1, 3\)"),
    (lambda: placement_pallas_many({"big": (jnp.eye(8), jnp.ones((8, 1)), -jnp.ones(8), None)}),
     r"up to 6 states .* found 8 in problem 'big'"),
    (lambda: placement_pallas(jnp.eye(8), jnp.ones((8, 1)), -jnp.ones(8)), r"up to 6 states .* found 8; use"),
])
def test_boundary_messages(call, match):
    with pytest.raises(ValueError, match=match):
        call()
