"""The early-stopping loop the trained baselines share (GG-CNN / GR-ConvNet, Ours-CNN)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from lgps_jax.baselines.early_stopping import train_early_stopped


@dataclasses.dataclass(frozen=True)
class Schedule:
    steps: int
    eval_every: int
    patience: int


def _counting(val_table, config, parallel, has_val, key=jax.random.key(0)):
    """Runs whose state is the number of steps taken; chunk ``e`` of run ``r`` validates at ``val_table[e, r]``.

    A carry is (count, seen key data); each step's loss is the count before it.
    """
    val_table = np.asarray(val_table, float)
    n_runs = val_table.shape[1]
    seen = []

    def step_one(r, carry, k):
        seen.append((r, np.asarray(jax.random.key_data(k))))
        return (carry[0] + 1.0, carry[1]), carry[0]

    def step_all(carry, keys):
        seen.extend((r, np.asarray(jax.random.key_data(keys[r]))) for r in range(n_runs))
        return (carry[0] + 1.0, carry[1]), carry[0]

    def validate(count):
        chunk = np.asarray(count).astype(int) // config.eval_every - 1
        return val_table[chunk, np.arange(n_runs)]

    carries = [(jnp.float32(0.0), jnp.zeros(2)) for _ in range(n_runs)]
    out = train_early_stopped(config, carries, step_all, step_one, lambda c: c[0], validate, has_val, parallel, key)
    return out, seen


@pytest.mark.parametrize("parallel", [True, False])
def test_runs_stop_after_patience_and_keep_their_best_chunk(parallel):
    config = Schedule(steps=20, eval_every=2, patience=2)
    # Run 0 improves until chunk 2, worsens twice (done after chunk 4): its later 0s come too late.
    # Run 1 improves until chunk 4 and is done after chunk 6, which ends the loop.
    table = np.array([[3, 2, 1, 2, 3, 0, 0, 0, 0, 0], [5, 4, 3, 2, 1, 2, 3, 4, 5, 6]]).T
    out, seen = _counting(table, config, parallel, np.array([True, True]))
    assert out.val_history.shape == (7, 2) and out.train_loss.shape == (7, 2)
    # Once stopped (after chunk 4), run 0 has no further losses.
    stopped = np.zeros((7, 2), bool)
    stopped[5:, 0] = True
    np.testing.assert_array_equal(out.val_history, np.where(stopped, np.nan, table[:7]))
    np.testing.assert_array_equal(out.best_step, [6, 10])
    # The kept state is the best chunk's: 6 and 10 steps taken.
    np.testing.assert_array_equal(np.asarray(out.best), [6.0, 10.0])
    # Losses are the counts 2e, 2e + 1 of chunk e while a run trains.
    np.testing.assert_array_equal(out.train_loss, np.where(stopped, np.nan, 2 * np.arange(7)[:, None] + 0.5))
    # Step s gives run r split(fold_in(key, s), R)[r], the runs in order; looped, a stopped run is
    # not stepped (vmapped, it is carried along).
    expected = [(r, np.asarray(jax.random.key_data(jax.random.split(jax.random.fold_in(jax.random.key(0), s), 2)[r])))
                for s in range(14) for r in range(2) if parallel or r == 1 or s < 10]
    assert [r for r, _ in seen] == [r for r, _ in expected]
    for (_, got), (_, want) in zip(seen, expected):
        np.testing.assert_array_equal(got, want)


def test_a_run_without_validation_keeps_its_last_state_and_ties_do_not_count_as_progress():
    config = Schedule(steps=5, eval_every=2, patience=1)  # rounded up to 3 chunks
    # Run 0 ties its best at chunk 1 (no progress: done with patience 1); run 1 has no validation.
    table = np.array([[2.0, 2.0, 1.0], [np.nan, np.nan, np.nan]]).T
    out, _ = _counting(table, config, False, np.array([True, False]))
    assert out.val_history.shape == (3, 2)
    np.testing.assert_array_equal(out.best_step, [2, 6])
    np.testing.assert_array_equal(np.asarray(out.best), [2.0, 6.0])
