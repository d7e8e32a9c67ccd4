"""Shared fixtures. Importing lgps_jax first puts the safe XLA CPU flags in place before jax starts."""

from __future__ import annotations

import os
from pathlib import Path

# Tests compile hundreds of small programs and run each a few times. At LLVM's level 3 (XLA's
# default) a program with one threefry draw takes ~3.5 s to compile on a 2-core CI CPU, at level 2
# 0.25 s; the suite ran in 486 s instead of 701 s. Semantics are the same: encoder codes and VAE updates come
# out bit-identical, GP scores within 4e-7. XLA:CPU's older elemental emitters instead of its fusion
# emitters compile a GP fit in ~2.2 s instead of ~3.3 s (the cold suite 549 s instead of 676-682 s,
# 2026-12-25), with values within float32 rounding (GP probabilities 1e-6, encoder codes 6e-5 on a
# random image). Notebook kernels and subprocesses inherit the flags. The library itself keeps XLA's
# defaults, under which its committed results were made.
for _flag in ("xla_backend_optimization_level=2", "xla_cpu_use_fusion_emitters=false"):
    if _flag.split("=")[0] not in os.environ.get("XLA_FLAGS", ""):
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --{_flag}".strip()

# jax's CPU Cholesky factors and triangular solves call scipy's OpenBLAS, whose own threads spin
# beside XLA's on the same cores: with one OpenBLAS thread the Cornell table sweep ran 1.1-1.3x
# faster on the 2-core CPU, choosing the same grasp in 954 of its 1,000 LGPS choices (float
# rounding; experiments/results/openblas/), and a clean clone's suite took 381 s instead of 437 s.
# The library keeps OpenBLAS's default, under which its committed results were made. It must be
# set before scipy.linalg loads (jax loads it at its first LAPACK call).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
# The two workers, the notebook kernels and the CLI subprocesses compile many of the same programs
# (the committed encoder, GP fits of the same shapes): a compilation cache on disk that they share
# compiles each once per checkout. Keys hold the program, the flags and the jax version, so a stale
# entry is never used. With the notebooks' candidate cap it took the suite from 743 s to 625 s here.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(REPO / ".cache" / "jax"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")

import lgps_jax  # noqa: E402, F401  (sets XLA_FLAGS before jax is imported)
import pytest

SHARED = Path(os.environ.get("LGPS_SHARED", REPO.parent / "shared"))
CORNELL_ROOT = SHARED / "data" / "cornell"
MENAGERIE_ROOT = SHARED / "menagerie"


def _missing(reason: str):
    # CI sets LGPS_REQUIRE_SHARED=1: there, missing shared data is a failure, never a skip.
    if os.environ.get("LGPS_REQUIRE_SHARED") == "1":
        pytest.fail(reason)
    pytest.skip(reason)


@pytest.fixture(scope="session")
def cornell_root() -> Path:
    if not (CORNELL_ROOT / "01").is_dir():
        _missing(f"Cornell data not found at {CORNELL_ROOT} (set LGPS_SHARED to the folder holding data/cornell)")
    return CORNELL_ROOT


@pytest.fixture(scope="session")
def menagerie_root() -> Path:
    if not (MENAGERIE_ROOT / "franka_emika_panda").is_dir():
        _missing(f"MuJoCo Menagerie not found at {MENAGERIE_ROOT} (set LGPS_SHARED)")
    return MENAGERIE_ROOT
