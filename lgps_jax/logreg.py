"""Ours-LR, the paper's first ablation: L2-regularised logistic regression on the same latent codes.

Same interface and padding rules as ``lgps_jax.gp.fit`` (codes ``(N, D)``, labels, mask), so the
sweep swaps one for the other.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
import optax


@dataclasses.dataclass(frozen=True)
class LogRegConfig:
    """L2 weight (per label-sum objective), Adam steps and step size."""

    l2: float = 1e-2
    steps: int = 300
    learning_rate: float = 0.05


@partial(jax.jit, static_argnames="config")
def fit_logreg(codes, labels, labels_mask, config: LogRegConfig = LogRegConfig()) -> dict[str, jax.Array]:
    """Weights ``{"w": (D,), "b": ()}`` fitted on the masked-in labels (0 labels: all zero)."""
    codes = jnp.asarray(codes, jnp.float32)
    labels = jnp.asarray(labels, jnp.float32)
    m = jnp.asarray(labels_mask, jnp.float32)
    params = {"w": jnp.zeros(codes.shape[1]), "b": jnp.zeros(())}
    optimizer = optax.adam(config.learning_rate)

    def loss(p):
        logits = codes @ p["w"] + p["b"]
        nll = optax.sigmoid_binary_cross_entropy(logits, labels)
        return jnp.sum(m * nll) + config.l2 * jnp.sum(jnp.square(p["w"]))

    def step(carry, _):
        p, state = carry
        grads = jax.grad(loss)(p)
        grads = jax.tree.map(lambda g: jnp.where(m.sum() > 0, g, 0.0), grads)
        updates, state = optimizer.update(grads, state, p)
        return (optax.apply_updates(p, updates), state), None

    (params, _), _ = jax.lax.scan(step, (params, optimizer.init(params)), None, length=config.steps)
    return params


@jax.jit
def predict_logreg(params: dict[str, jax.Array], codes: jax.Array) -> jax.Array:
    """Probabilities (M,) that the expert would choose each of codes (M, D)."""
    return jax.nn.sigmoid(codes @ params["w"] + params["b"])
