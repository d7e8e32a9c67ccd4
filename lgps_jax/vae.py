"""Convolutional beta-VAE over grasp patches: the latent space the preference GP works in.

The model is a flax.nnx module; training and inference use it functionally, split into a static
``graphdef`` and a ``params`` pytree (``nnx.split``), so every step is one ``jax.jit``-compiled pure
function of arrays and the parameters can be vmapped, saved and restored like any pytree.

Decoder upsampling is nearest-neighbour resize + 3x3 convolution rather than ``ConvTranspose``:
on XLA its backward pass is ~4x faster and it avoids checkerboard artefacts.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp
from flax import nnx


@dataclasses.dataclass(frozen=True)
class VAEConfig:
    """Architecture and objective of the beta-VAE.

    Attributes:
      patch_size: side of the square input patches (must be divisible by 2**len(widths)).
      channels: input channels (RGB + depth + 3 normals = 7).
      latent_dim: size of the latent code.
      widths: output channels of the stride-2 encoder convolutions (the decoder mirrors them).
      hidden: width of the dense layer between the conv stack and the latent heads.
      beta: weight of the KL term (beta = 1 is the plain VAE, the paper's setting).
    """

    patch_size: int = 128
    channels: int = 7
    latent_dim: int = 32
    widths: tuple[int, ...] = (32, 64, 128, 128, 256)
    hidden: int = 256
    beta: float = 1.0

    def __post_init__(self):
        if self.patch_size % (2 ** len(self.widths)):
            raise ValueError(
                f"VAEConfig.patch_size={self.patch_size} must be divisible by 2**len(widths)="
                f"{2 ** len(self.widths)}"
            )

    @property
    def bottleneck(self) -> int:
        """Spatial side of the encoder's last feature map."""
        return self.patch_size // 2 ** len(self.widths)


class Encoder(nnx.Module):
    """(N, P, P, C) patches -> posterior mean and log-variance, each (N, latent_dim)."""

    def __init__(self, config: VAEConfig, *, rngs: nnx.Rngs):
        ins = (config.channels,) + config.widths[:-1]
        self.convs = nnx.List(
            [
                nnx.Conv(i, o, kernel_size=(4, 4), strides=(2, 2), padding="SAME", rngs=rngs)
                for i, o in zip(ins, config.widths)
            ]
        )
        flat = config.bottleneck**2 * config.widths[-1]
        self.dense = nnx.Linear(flat, config.hidden, rngs=rngs)
        self.head = nnx.Linear(config.hidden, 2 * config.latent_dim, rngs=rngs)

    def features(self, x: jax.Array) -> jax.Array:
        """(N, P, P, C) -> (N, hidden): the representation the latent heads read."""
        for conv in self.convs:
            x = nnx.gelu(conv(x))
        return nnx.gelu(self.dense(x.reshape(x.shape[0], -1)))

    def __call__(self, x: jax.Array) -> tuple[jax.Array, jax.Array]:
        mean, logvar = jnp.split(self.head(self.features(x)), 2, axis=-1)
        return mean, logvar


class Decoder(nnx.Module):
    """(N, latent_dim) codes -> (N, P, P, C) reconstructions in [-1, 1] (tanh output)."""

    def __init__(self, config: VAEConfig, *, rngs: nnx.Rngs):
        self.config = config
        top = config.widths[-1]
        self.dense = nnx.Linear(config.latent_dim, config.hidden, rngs=rngs)
        self.expand = nnx.Linear(config.hidden, config.bottleneck**2 * top, rngs=rngs)
        outs = tuple(reversed(config.widths[:-1])) + (config.widths[0],)
        ins = (top,) + outs[:-1]
        self.convs = nnx.List(
            [nnx.Conv(i, o, kernel_size=(3, 3), padding="SAME", rngs=rngs) for i, o in zip(ins, outs)]
        )
        self.out = nnx.Conv(outs[-1], config.channels, kernel_size=(3, 3), padding="SAME", rngs=rngs)

    def __call__(self, z: jax.Array) -> jax.Array:
        c = self.config
        h = nnx.gelu(self.expand(nnx.gelu(self.dense(z))))
        h = h.reshape(z.shape[0], c.bottleneck, c.bottleneck, c.widths[-1])
        for conv in self.convs:
            n, s, _, ch = h.shape
            h = jax.image.resize(h, (n, 2 * s, 2 * s, ch), method="nearest")
            h = nnx.gelu(conv(h))
        return jnp.tanh(self.out(h))


class VAE(nnx.Module):
    """The beta-VAE: an :class:`Encoder` and a :class:`Decoder` of one configuration."""

    def __init__(self, config: VAEConfig, *, rngs: nnx.Rngs):
        self.encoder = Encoder(config, rngs=rngs)
        self.decoder = Decoder(config, rngs=rngs)


def init_vae(config: VAEConfig, seed: int = 0) -> tuple[nnx.GraphDef, nnx.State]:
    """A freshly initialised VAE as ``(graphdef, params)``."""
    return vae_graphdef(config), _init_params(config, seed)


@partial(jax.jit, static_argnums=(0, 1))
def _init_params(config: VAEConfig, seed: int) -> nnx.State:
    # One program for every layer's draw: eagerly each initialiser compiles on its own (6.6 s for
    # the Cornell VAE on a cold 2-core CPU against 3.2 s), with the same weights bit for bit.
    return nnx.split(VAE(config, rngs=nnx.Rngs(seed)))[1]


def vae_graphdef(config: VAEConfig) -> nnx.GraphDef:
    """The static structure of a VAE of this config, without initialising weights."""
    graphdef, _ = nnx.split(nnx.eval_shape(lambda: VAE(config, rngs=nnx.Rngs(0))))
    return graphdef


def loss_terms(
    graphdef: nnx.GraphDef, params: nnx.State, patches: jax.Array, key: jax.Array, beta: float
) -> dict[str, jax.Array]:
    """Negative ELBO of a batch (N, P, P, C), averaged over the batch.

    Reconstruction is the per-patch sum of squared errors (a unit-variance Gaussian decoder up to
    a factor 1/2), the KL term is the closed form against N(0, I). ``logvar_max`` and
    ``mean_abs_max`` (the batch's largest log-variance and largest ``|mean|``) tell a posterior
    that drifts away from one that is calm while a few training steps spike.
    """
    model = nnx.merge(graphdef, params)
    mean, logvar = model.encoder(patches)
    z = mean + jnp.exp(0.5 * logvar) * jax.random.normal(key, mean.shape, mean.dtype)
    recon = model.decoder(z)
    sse = jnp.sum(jnp.square(recon - patches), axis=(1, 2, 3))
    kl = 0.5 * jnp.sum(jnp.exp(logvar) + jnp.square(mean) - 1.0 - logvar, axis=-1)
    recon_mean, kl_mean = jnp.mean(sse), jnp.mean(kl)
    return {"loss": recon_mean + beta * kl_mean, "recon": recon_mean, "kl": kl_mean,
            "logvar_max": jnp.max(logvar), "mean_abs_max": jnp.max(jnp.abs(mean))}


@partial(jax.jit, static_argnames="config")
def encode(params: nnx.State, patches: jax.Array, config: VAEConfig = VAEConfig()) -> jax.Array:
    """Posterior means (N, latent_dim) of patches (N, P, P, C) in [-1, 1]."""
    if patches.ndim != 4 or patches.shape[1:] != (config.patch_size, config.patch_size, config.channels):
        raise ValueError(
            f"encode expects patches of shape (N, {config.patch_size}, {config.patch_size}, "
            f"{config.channels}), got {patches.shape}"
        )
    model = nnx.merge(vae_graphdef(config), params)
    mean, _ = model.encoder(patches.astype(jnp.float32))
    return mean


@partial(jax.jit, static_argnames="config")
def reconstruct(params: nnx.State, patches: jax.Array, config: VAEConfig = VAEConfig()) -> jax.Array:
    """Decoder output at the posterior mean: (N, P, P, C) -> (N, P, P, C)."""
    model = nnx.merge(vae_graphdef(config), params)
    mean, _ = model.encoder(patches.astype(jnp.float32))
    return model.decoder(mean)
