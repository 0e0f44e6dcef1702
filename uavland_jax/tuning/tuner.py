"""Gradient-based tuning as an init/update pair with NamedTuple state, in the style of optax.

`make_tuner(fun, settings)` returns a `Tuner(init, update)` for an objective `fun(theta, *args) ->
(value, aux)`; `update(state, *args)` takes one value-and-gradient evaluation (one rollout forward and its
adjoint), one optax step, and keeps the best point seen, a stall counter for early stopping and a
`done` flag (a start that is done keeps its state). The optimiser is

    apply_if_finite(chain(clip_by_global_norm(clip_norm), adam(learning_rate)), max_errors)

or `apply_if_finite(lbfgs(), max_errors)` (L-BFGS with optax's zoom line search; no clipping,
which would break the line search's curvature conditions). `apply_if_finite` skips a step whose
gradient is not finite (a design that overflows) and counts it; after `max_consecutive_errors`
such steps the start is marked done.

Many random starts run at once: `run` vmaps `update` over a leading start axis of theta and
calls it in a Python loop, one jitted call per iteration, logging every iteration of every start
(`IterLog`), and stopping when every start is done. Data the objective reads (plants, scenario)
pass as `args`, not in a closure, so that one tuner's compiled `update` serves every call of
`run` with data of the same shapes (`study.tune` keeps one tuner per problem and settings).

How the starts are chosen (`TunerSettings.strategy`, `screen_fraction`, `screen_sampler`) is
`study.tune`'s business (screen-then-refine: `tuning.screen`); one start's algorithm is this one.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

STRATEGIES = ("starts", "screen")


@dataclasses.dataclass(frozen=True)
class TunerSettings:
    """Optimiser and stopping settings (static).

    Attributes:
      optimizer: "adam" or "lbfgs".
      learning_rate: Adam's step size in theta units (theta is a logit: 0.1 moves a pole by
        ~2.5 % of its bound range at mid-range); L-BFGS: None uses the line search alone.
      clip_norm: global-norm gradient clipping before Adam.
      max_consecutive_errors: non-finite gradients tolerated in a row (`optax.apply_if_finite`).
      iters: maximum iterations.
      patience: iterations without a relative improvement of `min_delta` in the best value
        after which a start stops.
      min_delta: relative improvement that resets the stall counter.
      strategy: how `study.tune` picks its starts. "starts": the paper's poles and random draws,
        each run for `iters` iterations. "screen": screen-then-refine (`tuning.screen`): a
        fraction `screen_fraction` of the budget of starts x iters rollouts screens the pole box,
        the starts are the paper's poles and the best screened points, run for the iterations the
        budget has left. `make_tuner` and `run` do not read it (one start's algorithm is the same).
      screen_fraction: 0 < f < 1, the budget fraction the screen spends ("screen" only).
      screen_sampler: "sobol" or "uniform" (`screen.SAMPLERS`).
    """

    optimizer: str = "adam"
    learning_rate: float | None = 0.1
    clip_norm: float = 1.0
    max_consecutive_errors: int = 5
    iters: int = 100
    patience: int = 20
    min_delta: float = 1e-4
    strategy: str = "screen"
    screen_fraction: float = 0.25
    screen_sampler: str = "sobol"

    def __post_init__(self):
        if self.strategy not in STRATEGIES:
            raise ValueError(f"strategy: expected one of {STRATEGIES}, found {self.strategy!r}")
        if self.screen_sampler not in ("sobol", "uniform"):
            raise ValueError(f"screen_sampler: expected 'sobol' or 'uniform', found {self.screen_sampler!r}")
        if not 0.0 < self.screen_fraction < 1.0:
            raise ValueError(f"screen_fraction: expected 0 < f < 1, found {self.screen_fraction}")

    def screen_size(self, starts: int) -> int:
        """Rollouts of the screen for `starts` starts (0 for strategy "starts")."""
        if self.strategy != "screen":
            return 0
        return int(round(self.screen_fraction * starts * self.iters))

    def refine_iters(self, starts: int) -> int:
        """Iterations of each start after the screen: the budget starts x iters less the screen."""
        return self.iters - math.ceil(self.screen_size(starts) / starts)

    def check_budget(self, starts: int) -> TunerSettings:
        """Raise ValueError where the screen leaves fewer points than starts or no iteration."""
        if self.strategy == "screen":
            n = self.screen_size(starts)
            if n < starts:
                raise ValueError(f"screen_fraction: {self.screen_fraction} x {starts} starts x {self.iters} iters = "
                                 f"{n} screened points, fewer than the {starts} starts; raise it or iters")
            if self.refine_iters(starts) < 1:
                raise ValueError(f"screen_fraction: {self.screen_fraction} leaves no iteration of the "
                                 f"{self.iters} to refine; lower it")
        return self

    def transformation(self) -> optax.GradientTransformationExtraArgs:
        """The optax transformation these settings name."""
        if self.optimizer == "adam":
            inner = optax.chain(optax.clip_by_global_norm(self.clip_norm), optax.adam(self.learning_rate))
        elif self.optimizer == "lbfgs":
            inner = optax.lbfgs(learning_rate=self.learning_rate)
        else:
            raise ValueError(f"optimizer: expected 'adam' or 'lbfgs', found {self.optimizer!r}")
        return optax.apply_if_finite(inner, self.max_consecutive_errors)


class TunerState(NamedTuple):
    """State of one start (batch with a leading start axis for many).

    Attributes:
      theta: current parameters (pytree). opt_state: optax state.
      best_theta, best_value: best point evaluated so far and its value (inf before any).
      stall: int32, iterations since the best value last improved by `min_delta`.
      step: int32, iterations taken. evals: int32, objective evaluations (rollouts) so far,
        line-search evaluations included.
      done: bool, stopped (patience, iteration limit or too many non-finite steps).
    """

    theta: Any
    opt_state: Any
    best_theta: Any
    best_value: jax.Array
    stall: jax.Array
    step: jax.Array
    evals: jax.Array
    done: jax.Array


class IterLog(NamedTuple):
    """What one iteration of one start logs (leading start axis under `run`)."""

    theta: Any  # parameters the iteration evaluated
    value: jax.Array  # objective at the iteration's theta (before the step)
    best_value: jax.Array
    grad_norm: jax.Array
    step_norm: jax.Array
    finite: jax.Array  # the gradient was finite (the step was applied)
    evals: jax.Array
    done: jax.Array
    aux: Any  # the objective's aux at theta


class Tuner(NamedTuple):
    """An init/update pair: `init(theta) -> TunerState`, `update(state, *args) -> (TunerState, IterLog)`."""

    init: Callable[[Any], TunerState]
    update: Callable[..., tuple[TunerState, IterLog]]


def make_tuner(fun: Callable[..., tuple[jax.Array, Any]], settings: TunerSettings = TunerSettings()) -> Tuner:
    """Build the tuner of an objective.

    Args:
      fun: (theta, *args) -> (scalar value, aux pytree); differentiable in theta; args are data
        (pytrees of arrays) that `update` passes through.
      settings: `TunerSettings`.

    Returns:
      `Tuner(init, update)`; both pure, jit- and vmap-compatible.
    """
    opt = settings.transformation()
    value_and_grad = jax.value_and_grad(fun, has_aux=True)

    def init(theta: Any) -> TunerState:
        # a strong dtype: a weak-typed inf here made the first update's output a different type
        # from its input, so `run` compiled `update` twice (the second time at iteration 1)
        inf = jnp.asarray(jnp.inf, dtype=jax.dtypes.canonicalize_dtype(jnp.float64))
        return TunerState(theta=theta, opt_state=opt.init(theta), best_theta=theta,
                          best_value=inf, stall=jnp.zeros((), jnp.int32),
                          step=jnp.zeros((), jnp.int32), evals=jnp.zeros((), jnp.int32),
                          done=jnp.asarray(False))

    def update(s: TunerState, *args: Any) -> tuple[TunerState, IterLog]:
        (value, aux), grad = value_and_grad(s.theta, *args)
        value_only = lambda th: fun(th, *args)[0]  # noqa: E731
        # a non-finite value counts as a non-finite step even where the gradient is finite
        grad = jax.tree.map(lambda g: jnp.where(jnp.isfinite(value), g, jnp.nan), grad)
        if settings.optimizer == "lbfgs":
            updates, opt_state = opt.update(grad, s.opt_state, s.theta, value=value, grad=grad, value_fn=value_only)
            ls = optax.tree_utils.tree_get(opt_state, "num_linesearch_steps")
            evals = s.evals + 1 + jnp.asarray(ls, jnp.int32)
        else:
            updates, opt_state = opt.update(grad, s.opt_state, s.theta)
            evals = s.evals + 1
        theta = optax.apply_updates(s.theta, updates)
        grad_norm = optax.tree.norm(grad)
        finite = jnp.isfinite(grad_norm) & jnp.isfinite(value)
        better = jnp.isfinite(value) & (value < s.best_value)
        improved = jnp.isfinite(value) & (value < s.best_value - settings.min_delta * jnp.abs(s.best_value))
        improved = improved | ~jnp.isfinite(s.best_value)
        best_theta = jax.tree.map(lambda a, b: jnp.where(better, a, b), s.theta, s.best_theta)
        best_value = jnp.where(better, value, s.best_value).astype(s.best_value.dtype)
        stall = jnp.where(improved & jnp.isfinite(value), 0, s.stall + 1).astype(jnp.int32)
        errors = optax.tree_utils.tree_get(opt_state, "notfinite_count")
        step = s.step + 1
        done = (stall >= settings.patience) | (step >= settings.iters) | (errors >= settings.max_consecutive_errors)
        new = TunerState(theta=theta, opt_state=opt_state, best_theta=best_theta, best_value=best_value,
                         stall=stall, step=step, evals=evals, done=done)
        # a start that was already done keeps its state
        new = jax.tree.map(lambda a, b: jnp.where(s.done, b, a), new, s)
        log = IterLog(theta=s.theta, value=value, best_value=new.best_value, grad_norm=grad_norm,
                      step_norm=jnp.where(s.done, 0.0, optax.tree.norm(updates)), finite=finite,
                      evals=new.evals, done=new.done, aux=aux)
        return new, log

    return Tuner(init=init, update=update)


@functools.lru_cache(maxsize=64)
def _jitted(tuner: Tuner, n_args: int) -> tuple[Callable, Callable]:
    """jit(vmap(init)), jit(vmap(update)) over the start axis, args shared; one per tuner (jit's
    own cache then compiles once per shape)."""
    return (jax.jit(jax.vmap(tuner.init)),
            jax.jit(jax.vmap(tuner.update, in_axes=(0,) + (None,) * n_args)))


def run(tuner: Tuner, theta0: Any, iters: int, callback: Callable[[int, IterLog], None] | None = None,
        args: tuple = ()) -> tuple[TunerState, list[IterLog]]:
    """Run many starts at once until all are done or `iters` iterations have passed.

    Args:
      tuner: from `make_tuner`.
      theta0: initial parameters with a leading start axis (R, ...) on every leaf.
      iters: iteration limit of the loop (the settings' `iters` stops each start too).
      callback: called as callback(i, log) after each iteration (progress printing).
      args: the objective's data, shared by all starts (`make_tuner`).

    Returns:
      (final state, list of per-iteration `IterLog`s as numpy, leading axis R).
    """
    init, update = _jitted(tuner, len(args))
    state = init(theta0)
    logs: list[IterLog] = []
    for i in range(iters):
        state, log = update(state, *args)
        log = jax.tree.map(np.asarray, log)
        logs.append(log)
        if callback is not None:
            callback(i, log)
        if bool(np.all(log.done)):
            break
    return state, logs


__all__ = ["STRATEGIES", "IterLog", "Tuner", "TunerSettings", "TunerState", "make_tuner", "run"]
