"""Early-stopped training of ``R`` independent runs, the loop every trained baseline shares.

A run's *carry* is whatever its step function threads through (weights, optimiser state, ...);
the caller says which part of it is validated and kept (``evaluated``). Runs advance in chunks of
``config.eval_every`` steps, one validation per chunk. Each run keeps the state of its lowest
validation loss and stops improving it after ``config.patience`` validations without progress
(the others go on); the loop ends when all runs are done or after ``config.steps``, rounded up to
a multiple of ``config.eval_every``. A run without validation data trains for all steps and keeps
its last state.

Steps and validations are Python loops over the callers' jitted calls on purpose: XLA:CPU runs
the convolutions of a lax.scan / lax.map body ~40x slower than the same convolutions outside a
loop (jaxlib 0.10.2), and on accelerators one call per step costs only the dispatch.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np


class StoppingConfig(Protocol):
    """The schedule fields of a training config (``BaselineConfig``, ``CNNConfig``)."""

    @property
    def steps(self) -> int: ...

    @property
    def eval_every(self) -> int: ...

    @property
    def patience(self) -> int: ...


class EarlyStopped(NamedTuple):
    """``best``: the kept evaluated state of every run, leading ``(R,)``; ``train_loss (E, R)``: mean
    training loss over the steps before each of the E validations and ``val_history (E, R)``: the
    validation losses (both NaN once a run has stopped); ``best_step (R,)``: training step of the kept state."""

    best: Any
    train_loss: np.ndarray
    val_history: np.ndarray
    best_step: np.ndarray


def stack_runs(trees: Sequence[Any]):
    """One pytree with a leading run axis ``(R, ...)`` from ``R`` per-run pytrees."""
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *trees)


def keep_best(take, best, current):
    """Per run, ``current`` where ``take (R,)`` else ``best``, leaf by leaf (leading ``(R,)``)."""
    return jax.tree.map(lambda b, c: jnp.where(take.reshape(-1, *([1] * (c.ndim - 1))), c, b), best, current)


def train_early_stopped(
    config: StoppingConfig,
    carries: Sequence[Any],
    step_all: Callable[[Any, jax.Array], tuple[Any, jax.Array]],
    step_one: Callable[[int, Any, jax.Array], tuple[Any, jax.Array]],
    evaluated: Callable[[Any], Any],
    validate: Callable[[Any], np.ndarray],
    has_val: np.ndarray,
    parallel: bool,
    key: jax.Array,
) -> EarlyStopped:
    """Trains ``R = len(carries)`` runs with per-run early stopping.

    Args:
      config: ``steps``, ``eval_every``, ``patience``.
      carries: the ``R`` initial per-run carries (no run axis).
      step_all: ``(carry (R, ...), keys (R,)) -> (carry, losses (R,))``, all runs at once; used
        when ``parallel``, on the carries stacked along a leading run axis.
      step_one: ``(run, carry, key) -> (carry, loss ())``, one run; used when not ``parallel``.
      evaluated: the part of a carry that is validated and kept, e.g. ``carry -> carry[0]``; it
        must work on a stacked carry and on a single run's carry alike.
      validate: evaluated state with a leading ``(R,)`` -> validation losses ``(R,)``.
      has_val: ``(R,)`` bool, whether a run has validation data (False: never stops).
      parallel: step all runs in one call (``step_all``) or one after the other (``step_one``).
      key: training PRNG key; step ``s`` gives run ``r`` key ``split(fold_in(key, s), R)[r]``.
    """
    n_runs = len(carries)
    carries = [stack_runs(carries)] if parallel else list(carries)

    def current():
        return evaluated(carries[0]) if parallel else stack_runs([evaluated(c) for c in carries])

    best = current()
    best_loss = np.full(n_runs, np.inf)
    has_val = np.asarray(has_val, bool)
    bad, done, best_step = np.zeros(n_runs, int), np.zeros(n_runs, bool), np.zeros(n_runs, int)
    history, train_loss = [], []
    for chunk in range(max(1, math.ceil(config.steps / config.eval_every))):
        losses = []
        for step in range(chunk * config.eval_every, (chunk + 1) * config.eval_every):
            keys = jax.random.split(jax.random.fold_in(key, step), n_runs)
            if parallel:
                carries[0], loss = step_all(carries[0], keys)
            else:
                # A stopped run is not stepped: its kept state cannot change any more, and the runs of
                # one call stop at different times.
                loss = []
                for r in range(n_runs):
                    if not done[r]:
                        carries[r], run_loss = step_one(r, carries[r], keys[r])
                    loss.append(jnp.nan if done[r] else run_loss)
                loss = jnp.stack(loss)
            losses.append(loss)
        # NaN for stopped runs on both paths (the vmapped one steps them along, but nothing is kept).
        train_loss.append(np.where(done, np.nan, np.asarray(jnp.stack(losses)).mean(axis=0)))
        state = current()
        val = validate(state)
        history.append(np.where(done, np.nan, val))
        # A run without validation data always takes its latest state; a done run keeps its best.
        take = np.where(has_val, val < best_loss, True) & ~done
        best = keep_best(jnp.asarray(take), best, state)
        best_loss = np.where(take, val, best_loss)
        best_step = np.where(take, (chunk + 1) * config.eval_every, best_step)
        bad = np.where(take, 0, np.where(done, bad, bad + 1))
        done |= has_val & (bad >= config.patience)
        if done.all():
            break
    return EarlyStopped(best, np.stack(train_loss), np.stack(history), best_step)
