"""Audit of the placement checks against 50-digit references (not part of the test suite).

For plants of the AR.Drone neighbourhood (`tests/numerics_reference.neighbourhood`: every Table I
field and attitude gain scaled by 0.5..2) and several pole sets, designs every controller axis
with `controllers.design` (XLA, and with --kernel also the Pallas kernel, interpreted on a CPU),
forms A - B K of the float gains in 50-digit arithmetic and counts

* false rejections: a design whose exact pole error is below POLE_TOL / 10 and whose exact
  closed loop is stable, reported not ok (any reason);
* wrong passes: a design reported ok whose exact pole error is above POLE_TOL.

Run: python benchmarks/audit_placement.py --plants 3000 [--kernel]  (about 1 ms of mpmath per
axis and design: minutes for thousands of plants). Exit status 1 if either count is non-zero.

With --states N (N even, above the paper's sizes: N > 6 is judged by eigenvalues), the same counts
for `place` on random controllable N-state, 2-input pairs (`numerics_reference.random_place_problems`,
--plants of them) instead of the neighbourhood:

    python benchmarks/audit_placement.py --states 10 --plants 1000
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("JAX_ENABLE_X64", "1")
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from numerics_reference import mp_charpoly, neighbourhood, random_place_problems, root_scaled_error  # noqa: E402

import uavland_jax as ul  # noqa: E402
from uavland_jax.models import coupled_model, decoupling_model  # noqa: E402
from uavland_jax.placement import POLE_TOL, Reason, place  # noqa: E402

jax.config.update("jax_enable_x64", True)


def pole_sets(count: int, rng) -> dict[str, dict]:
    """name -> controller -> axis -> (count, n) poles."""
    fast = -rng.uniform(20, 100, (count, 1))
    sets = {
        "paper": {c: {ax: jnp.broadcast_to(p, (count, len(p))) for ax, p in ul.controllers.default_poles(c).items()}
                  for c in ("coupled", "decoupling")},
        "fast_repeated": {"coupled": {"x": np.repeat(fast, 5, 1) + 0j, "y": np.repeat(fast, 5, 1) + 0j}},
    }
    re = -rng.uniform(1, 30, (count, 6))
    im = rng.uniform(0, 15, (count, 1))
    dec = np.concatenate([re[:, :1] + 1j * im, re[:, :1] - 1j * im, re[:, 2:] + 0j], axis=1)
    # coupled x, y have 5 poles: the pair and three real ones (a set closed under conjugation)
    sets["random"] = {"coupled": {"x": dec[:, :5], "y": dec[:, :5]}, "decoupling": {"x": dec, "y": dec}}
    # repeated poles on zero states that cannot separate their eigenvectors (Jordan chains in `place`)
    pair = dec.copy()
    pair[:, 3] = pair[:, 2]
    sets["repeated"] = {"decoupling": {"x": pair, "y": np.repeat(re[:, :1], 6, 1) + 0j}}
    return sets


def audit(plants: ul.Plant, backends: tuple[str, ...], seed: int = 0) -> dict[str, int]:
    count = plants.batch_shape[0]
    rng = np.random.default_rng(seed)
    counts = {"designs": 0, "false_rejections": 0, "wrong_passes": 0}
    for set_name, by_controller in pole_sets(count, rng).items():
        for controller, poles in by_controller.items():
            for model in ("paper", "exact"):
                for backend in backends:
                    d = ul.design(plants, controller, poles, model=model, backend=backend)
                    model_fn = coupled_model if controller == "coupled" else decoupling_model
                    for ax in poles:
                        A, B = model_fn(plants, ax, model)
                        pl = d.placements[ax]
                        A, B, K = (np.broadcast_to(np.asarray(x), (count, *x.shape[-2:])) for x in (A, B, pl.K))
                        lam = np.broadcast_to(np.asarray(poles[ax]), (count, np.shape(poles[ax])[-1]))
                        judge(counts, f"{set_name} {controller} {model} {backend} {ax}", A, B, K, lam, pl)
    return counts


def judge(counts: dict[str, int], label: str, A, B, K, lam, pl) -> None:
    """Add one batch of designs to `counts`, against the 50-digit polynomials of the float gains."""
    count = len(A)
    req = np.stack([np.poly(p).real for p in lam])
    rho = np.abs(lam).max(-1)
    exact = np.stack([mp_charpoly(A[i], B[i], K[i]) for i in range(count)])
    err = root_scaled_error(exact, req, rho)
    stable = np.array([np.all(np.roots(c).real < 0) for c in exact])
    ok = np.asarray(pl.ok)
    false = (err < 0.1 * POLE_TOL) & stable & ~ok
    wrong = ok & (err > POLE_TOL)
    counts["designs"] += count
    counts["false_rejections"] += int(false.sum())
    counts["wrong_passes"] += int(wrong.sum())
    if false.any() or wrong.any():
        reasons = sorted({Reason(int(r)).name for r in np.asarray(pl.reason)[false | wrong]})
        print(f"{label}: {int(false.sum())} false rejections, {int(wrong.sum())} wrong passes ({reasons}); "
              f"exact errors {err[false | wrong][:3]}", flush=True)


def audit_states(n: int, count: int, seed: int) -> dict[str, int]:
    """`place` on `count` random controllable n-state, 2-input pairs, judged as `audit`."""
    A, B, lam, J = random_place_problems(count, n, seed)
    pl = jax.jit(lambda A, B, lam: place(A, B, lam, J))(jnp.asarray(A), jnp.asarray(B), jnp.asarray(lam))
    counts = {"designs": 0, "false_rejections": 0, "wrong_passes": 0}
    judge(counts, f"place {n} states", A, B, np.asarray(pl.K), lam, pl)
    counts["ok"] = int(np.asarray(pl.ok).sum())
    return counts


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--kernel", action="store_true", help="also audit the Pallas kernel backend")
    ap.add_argument("--states", type=int, default=0, help="audit `place` on random N-state, 2-input pairs instead")
    args = ap.parse_args()
    if args.states:
        counts = audit_states(args.states, args.plants, args.seed)
    else:
        plants = neighbourhood(args.plants, args.seed)
        counts = audit(plants, ("xla", "pallas") if args.kernel else ("xla",), args.seed)
    print(counts)
    return int(counts["false_rejections"] > 0 or counts["wrong_passes"] > 0)


if __name__ == "__main__":
    sys.exit(main())
