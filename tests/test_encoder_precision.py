"""experiments.encoder_precision: the codes of one set of candidates at two precisions, and how far apart."""

from __future__ import annotations

import types

import numpy as np
import pytest

from experiments.encoder_precision import codes_at, difference
from lgps_jax.patches import PatchConfig
from lgps_jax.select import Encoder
from lgps_jax.vae import VAEConfig, init_vae

TINY = VAEConfig(patch_size=16, widths=(8, 16), hidden=32, latent_dim=4)


def test_the_check_encodes_every_candidate_and_measures_the_gap():
    encoder = Encoder(params=init_vae(TINY)[1], vae_config=TINY, patch_config=PatchConfig(size=16, scale=8.0))
    rng = np.random.default_rng(0)
    scene = types.SimpleNamespace(rgb=rng.integers(0, 256, (60, 80, 3), np.uint8),
                                  depth=(1.0 + 0.1 * rng.random((60, 80))).astype(np.float32))
    candidates = [np.c_[rng.uniform(10, 70, n), rng.uniform(10, 50, n), rng.uniform(-1.5, 1.5, n)] for n in (5, 70)]
    default, seconds = codes_at(encoder, [scene, scene], candidates, "default")
    highest, _ = codes_at(encoder, [scene, scene], candidates, "highest")
    assert default.shape == (75, 4) and seconds > 0
    assert np.isfinite(default).all() and default.std() > 0
    # A CPU multiplies float32 in full at either precision, so the two passes agree exactly.
    np.testing.assert_array_equal(default, highest)

    shifted = default.copy()
    shifted[3] += np.array([0.3, 0.0, 0.0, -0.4], np.float32)
    gap = difference(shifted, default)
    assert gap["max_abs"] == pytest.approx(0.4, rel=1e-5)
    assert gap["max_row_distance"] == pytest.approx(0.5, rel=1e-5)
    assert gap["rms"] == pytest.approx(np.sqrt(0.25 / default.size), rel=1e-4)
    assert gap["median_row_distance"] == 0.0
    assert difference(default, default) == {"max_abs": 0.0, "rms": 0.0, "max_row_distance": 0.0,
                                            "median_row_distance": 0.0}
    with pytest.raises(ValueError, match=r"codes are \(74, 4\) and the reference \(75, 4\); expected the same scenes"):
        difference(default[:-1], default)

