"""LGPS end to end: fit the preference model from labeled scenes, select a grasp on a new scene.

``select(scene, model)`` runs the candidate generator (OpenCV, on the host) and then one
jit-compiled function of arrays: patches -> latent codes -> GP scores -> the best candidate by
``GPConfig.selection`` (default: the highest lower confidence bound, latent mean - 2 sd) -> opening
from the GP regressor -> grasp height from the depth image.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from lgps_jax import gp
from lgps_jax.candidates import CandidateConfig, NoObjectError, generate
from lgps_jax.data.scene import Scene
from lgps_jax.geometry import DEFAULT_HEIGHT, closing_axis
from lgps_jax.implicit_negatives import ImplicitNegatives, matches_each, negatives
from lgps_jax.label_jitter import LabelJitter, jitter_grasps
from lgps_jax.patches import PatchConfig, extract_patches, make_image7
from lgps_jax.vae import VAEConfig, encode

# The height crop spans the opening with this many samples (enough for openings up to ~2x this in
# pixels at sub-pixel spacing) and +-2 px across it: "opening x 5 px".
_HEIGHT_SAMPLES = 96
_HEIGHT_ACROSS = jnp.arange(-2.0, 3.0)
# The fewest rows a label fit and a scene's candidates are padded to (then powers of two).
_MIN_FIT_ROWS = 64
_MIN_CANDIDATE_ROWS = 64


class Encoder(eqx.Module):
    """A trained VAE's encoder side: parameters and the configs that go with them."""

    params: nnx.State
    vae_config: VAEConfig = eqx.field(static=True)
    patch_config: PatchConfig = eqx.field(static=True)

    def __call__(self, image7: jax.Array, poses: jax.Array) -> jax.Array:
        """Latent codes (N, D) of the patches at poses (N, 3) or grasps (N, 5) of image7 (H, W, 7)."""
        return encode(self.params, extract_patches(image7, poses, self.patch_config), self.vae_config)


DEFAULT_VAE = Path(__file__).resolve().parent / "assets" / "vae_cornell.msgpack"


def load_encoder(path: str | Path = DEFAULT_VAE) -> Encoder:
    """The encoder of a VAE saved by ``lgps_jax.vae_training.save_model`` (default: the committed Cornell one)."""
    from lgps_jax.vae_training import load_model

    params, vae_config, patch_config, _ = load_model(path)
    return Encoder(params=params, vae_config=vae_config, patch_config=patch_config)


class LGPSModel(eqx.Module):
    """Everything ``select`` needs: the encoder, the fitted classifier and opening regressor, and the
    GP configuration they were fitted with (its ``selection`` rule picks the candidate)."""

    encoder: Encoder
    classifier: gp.PreferenceGP
    opening: gp.OpeningGP
    gp_config: gp.GPConfig = eqx.field(static=True, default=gp.GPConfig())


@dataclasses.dataclass(frozen=True)
class Selection:
    """The chosen grasp and what led to it.

    Attributes:
      grasp: ``(5,)`` [x, y, theta, width, height] with height = 38 px.
      z: depth of the closest point under the grasp (same units as the scene's depth).
      index: the chosen candidate's row in ``candidates``.
      candidates: ``(N, 3)`` [x, y, theta] from the generator.
      scores: ``(N,)`` probability that the expert would choose each candidate.
    """

    grasp: np.ndarray
    z: float
    index: int
    candidates: np.ndarray
    scores: np.ndarray


def choose(scores: jax.Array, valid: jax.Array, key: jax.Array) -> jax.Array:
    """Index of the best valid score, ties broken uniformly at random (so 0 labels = random choice)."""
    s = jnp.where(valid, scores, -jnp.inf)
    ties = valid & (s >= jnp.max(s))
    return jax.random.categorical(key, jnp.where(ties, 0.0, -jnp.inf))


def grasp_height(depth: jax.Array, grasp: jax.Array) -> jax.Array:
    """Closest depth (minimum) in an oriented crop of ``grasp``'s opening x 5 px of ``depth (H, W)``."""
    along = closing_axis(grasp[2])
    across = jnp.stack([-along[1], along[0]])
    u = jnp.linspace(-0.5, 0.5, _HEIGHT_SAMPLES) * grasp[3]
    pts = grasp[None, None, :2] + u[:, None, None] * along + _HEIGHT_ACROSS[None, :, None] * across
    values = jax.scipy.ndimage.map_coordinates(depth, [pts[..., 1], pts[..., 0]], order=1, mode="nearest")
    return jnp.min(values)


@jax.jit
def select_arrays(model: LGPSModel, image7: jax.Array, depth: jax.Array, candidates: jax.Array,
                  valid: jax.Array, key: jax.Array):
    """The compiled part of ``select``: returns ``(grasp (5,), z, index, scores (N,))``.

    ``candidates (N, 3)`` may be padded; ``valid (N,)`` marks the real ones.
    """
    return choose_from_codes(model, model.encoder(image7, candidates), depth, candidates, valid, key)


@jax.jit
def choose_from_codes(model: LGPSModel, codes: jax.Array, depth: jax.Array, candidates: jax.Array,
                      valid: jax.Array, key: jax.Array):
    """The GP query of ``select_arrays`` on the candidates' codes ``(N, D)``: the same returns."""
    scores, mean, variance = gp.predict(model.classifier, codes)
    index = choose(gp.selection_key(scores, mean, variance, model.classifier.positives, model.gp_config), valid, key)
    width = gp.predict_opening(model.opening, codes[index][None])[0]
    grasp = jnp.concatenate([candidates[index], jnp.stack([width, jnp.asarray(DEFAULT_HEIGHT, width.dtype)])])
    return grasp, grasp_height(depth, grasp), index, scores


def _zero_padded(rows: np.ndarray, length: int) -> np.ndarray:
    """``rows (N, ...)`` followed by zero rows up to ``length`` rows (float32)."""
    out = np.zeros((length, *rows.shape[1:]), np.float32)
    out[: len(rows)] = rows
    return out


def _power_of_two_rows(n: int, minimum: int) -> int:
    """The compiled length for ``n`` rows: the next power of two, at least ``minimum``, so a program
    compiles once per doubling and pads at most 2x."""
    return max(minimum, 1 << max(n - 1, 0).bit_length())


def padded_candidates(candidates: np.ndarray) -> tuple[jax.Array, jax.Array]:
    """``candidates (N, 3)`` zero-padded to ``select_arrays``' compiled length ``(M, 3)``, and the
    ``(M,)`` mask of the real rows."""
    n = len(candidates)
    m = _power_of_two_rows(n, _MIN_CANDIDATE_ROWS)
    return jnp.asarray(_zero_padded(np.asarray(candidates, np.float32), m)), jnp.arange(m) < n


def encode_scene_grasps(encoder: Encoder, scenes, grasps_per_scene, batch: int = 64) -> list[np.ndarray]:
    """Codes ``[(K_i, D)]`` of ``grasps_per_scene[i] (K_i, 3 or 5)`` on ``scenes[i]``.

    Grasps are encoded in batches of ``batch`` (the last one padded), so the encoder compiles once.
    64 is the fastest per patch on a CPU (measured: 257 patches/s against 215 at 256) and pads a
    scene's last batch less.
    """
    out = []
    for scene, grasps in zip(scenes, grasps_per_scene):
        grasps = np.asarray(grasps, np.float32)[:, :3]
        if len(grasps) == 0:
            out.append(np.zeros((0, encoder.vae_config.latent_dim), np.float32))
            continue
        image7 = make_image7(scene.rgb, scene.depth, encoder.patch_config)
        n = len(grasps)
        padded = _zero_padded(grasps, -(-n // batch) * batch)
        codes = [np.asarray(encoder(image7, jnp.asarray(padded[i : i + batch]))) for i in range(0, len(padded), batch)]
        out.append(np.concatenate(codes)[:n])
    return out


def _implicit_candidates(scene: Scene, config: CandidateConfig | None, seed: int) -> np.ndarray:
    """The generator's candidates ``(C, 3)`` of a labelled scene, for its implicit negatives."""
    try:
        return generate(scene.rgb, scene.depth, config, seed=seed)
    except NoObjectError as e:
        raise NoObjectError(f"fit_model: scene {scene.scene_id} ({scene.path}): {e}; its implicit negatives need "
                            "candidates (pass them, or implicit=None to fit on the labels alone)") from e


def _checked_labels(scene_id: str, grasps, is_positive) -> tuple[np.ndarray, np.ndarray]:
    """One scene's labels as ``(K, 5)`` float32 grasps and ``(K,)`` bool, or a ValueError saying what is wrong."""
    g, y = np.asarray(grasps, np.float32), np.asarray(is_positive)
    g = g.reshape(0, 5) if g.size == 0 else g
    finite = bool(np.isfinite(g).all())
    if g.ndim != 2 or g.shape[1] != 5 or not finite:
        raise ValueError(f"fit_model: the grasps of scene {scene_id} are {g.dtype} {g.shape}"
                         f"{'' if finite else ' with non-finite values'}; expected finite "
                         "(K, 5) [x, y, theta, width, height]")
    if y.shape != (len(g),):
        raise ValueError(f"fit_model: scene {scene_id} has {len(g)} grasps but labels of shape {y.shape}")
    if y.dtype != bool and not np.isin(y, (0, 1)).all():
        raise ValueError(f"fit_model: the labels of scene {scene_id} hold {np.unique(y).tolist()}; expected "
                         "bool (or 0 / 1): True for positive")
    return g, y.astype(bool)


def fit_model(
    encoder: Encoder,
    scenes: list[Scene],
    grasps: list[np.ndarray],
    is_positive: list[np.ndarray],
    gp_config: gp.GPConfig = gp.GPConfig(),
    seed: int = 0,
    jitter: LabelJitter = LabelJitter(),
    implicit: ImplicitNegatives | None = ImplicitNegatives(),
    candidates: list[np.ndarray | None] | None = None,
    candidate_config: CandidateConfig | None = None,
) -> LGPSModel:
    """Fits LGPS to labels given per scene: ``grasps[i] (K_i, 5)``, ``is_positive[i] (K_i,)`` bool.

    Labels become training points the way candidates do: rectangle -> grasp -> patch -> code; with
    ``jitter``, each label's copies (``lgps_jax.label_jitter``) too, with its class and opening.
    With ``implicit`` (the default; ``None`` turns them off), the candidates that the positive labels
    of a scene with ``implicit.min_positives`` or more pass over train as negatives too
    (``lgps_jax.implicit_negatives``): ``candidates[i] (C_i, 3)`` where given, else the generator's
    (``candidate_config``, ``seed``, as ``select`` makes them). With no positive label (or no label
    at all) ``select`` picks a random candidate (``gp.selection_key``).
    """
    if not (len(scenes) == len(grasps) == len(is_positive)):
        raise ValueError(
            f"fit_model: {len(scenes)} scenes, {len(grasps)} grasp arrays and {len(is_positive)} label "
            "arrays; expected one of each per scene"
        )
    if candidates is not None and len(candidates) != len(scenes):
        raise ValueError(f"fit_model: {len(candidates)} candidate arrays for {len(scenes)} scenes; expected one "
                         "per scene (or None where the generator should make them)")
    rng = np.random.default_rng(implicit.seed) if implicit else None
    used, copies, labels = [], [], []
    for i, (scene, g, y) in enumerate(zip(scenes, grasps, is_positive)):
        g, y = _checked_labels(scene.scene_id, g, y)
        if len(g) == 0:
            continue
        c = jitter_grasps(g, dataclasses.replace(jitter, seed=jitter.seed + i)).reshape(-1, 5)  # other draws per scene
        c_labels = np.repeat(y.astype(np.float32), len(c) // len(g))
        if implicit is not None and y.sum() >= implicit.min_positives:
            given = None if candidates is None else candidates[i]
            poses = np.asarray(_implicit_candidates(scene, candidate_config, seed) if given is None else given,
                               np.float32)
            if poses.ndim != 2 or poses.shape[1] != 3:
                raise ValueError(f"fit_model: the candidates of scene {scene.scene_id} have shape {poses.shape}; "
                                 "expected (C, 3) poses x, y, theta")
            # Padded as select pads them: the metric compiles once per doubling of the count, not per scene (~1 s each).
            padded, valid = (np.asarray(a) for a in padded_candidates(poses))
            matches = np.asarray(matches_each(jnp.asarray(padded), jnp.asarray(g[y])))
            picked = padded[negatives(padded, valid, g[y], np.ones(int(y.sum()), bool), matches, rng, implicit)]
            # Opening 0: a negative's opening plays no part (the regressor trains on positives).
            c = np.concatenate([c, np.c_[picked, np.zeros(len(picked)), np.full(len(picked), DEFAULT_HEIGHT)]])
            c_labels = np.concatenate([c_labels, np.zeros(len(picked), np.float32)])
        used.append(scene)
        copies.append(c.astype(np.float32))
        labels.append(c_labels)
    if copies:
        codes = np.concatenate(encode_scene_grasps(encoder, used, copies))
        openings, targets = np.concatenate(copies)[:, 3], np.concatenate(labels)
    else:
        codes, openings, targets = np.zeros((0, encoder.vae_config.latent_dim)), np.zeros(0), np.zeros(0)
    n = len(codes)
    # Padded to a power of two with a mask, so a growing label set recompiles the fit once per
    # doubling instead of once per label count (~5 s each on a CPU with the committed VAE).
    width = _power_of_two_rows(n, _MIN_FIT_ROWS)
    codes, openings, targets = (_zero_padded(a, width) for a in (codes, openings, targets))
    mask = np.arange(width) < n
    classifier = gp.fit(codes, targets, mask, jax.random.key(seed), gp_config)
    opening = gp.fit_opening(codes, openings, mask & (targets > 0.5), classifier.q.model.prior.kernel, gp_config)
    return LGPSModel(encoder=encoder, classifier=classifier, opening=opening, gp_config=gp_config)


def select(scene: Scene, model: LGPSModel, candidate_config: CandidateConfig | None = None,
           seed: int = 0) -> Selection:
    """Chooses the grasp the expert would choose on ``scene``.

    The candidates come from ``lgps_jax.candidates.generate`` (see there for OpenCV's RNG).
    Raises ``lgps_jax.candidates.NoObjectError`` when the generator finds no object (or no candidate).
    """
    candidates = generate(scene.rgb, scene.depth, candidate_config, seed=seed)
    if len(candidates) == 0:
        raise NoObjectError(f"scene {scene.scene_id}: the generator proposed no candidate")
    image7 = make_image7(scene.rgb, scene.depth, model.encoder.patch_config)
    # Padded to a power of two: one compiled program per doubling of the candidate count, and the
    # encoder (most of a selection's time) runs on at most twice the real patches.
    padded, valid = padded_candidates(candidates)
    grasp, z, index, scores = select_arrays(model, image7, jnp.asarray(scene.depth, jnp.float32),
                                            padded, valid, jax.random.key(seed))
    return Selection(grasp=np.asarray(grasp), z=float(z), index=int(index), candidates=candidates,
                     scores=np.asarray(scores)[: len(candidates)])
