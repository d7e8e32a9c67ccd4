"""What every experiment script shares: where the data is, cached candidates, the machine's description."""

from __future__ import annotations

import contextlib
import gzip
import json
import os
import platform
import sys
import time
import warnings
import zlib
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from lgps_jax.outputs import OutputError, output_folder  # noqa: F401  (the scripts import it from here)

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CORNELL = REPO.parent / "shared" / "data" / "cornell"


@contextlib.contextmanager
def bad_input_exits() -> Iterator[None]:
    """For a script's entry point: bad input (a ``DataError``: an absent folder, a corrupt or wrong file;
    an :class:`OutputError`) ends the script with its message and exit status 1, as ``lgps`` commands
    do, not a traceback."""
    try:
        yield
    # DataError is a ValueError, imported only here: lgps_jax.data imports jax.
    except (ValueError, OutputError) as e:
        from lgps_jax.data.errors import DataError

        if not isinstance(e, (DataError, OutputError)):
            raise
        print(f"{Path(sys.argv[0]).stem}: error: {e}", file=sys.stderr)
        raise SystemExit(1) from None


def load_scenes(root: str | Path | None = None, pack: str | Path | None = None):
    """Scenes from a Cornell-layout folder, or from a scene pack when ``pack`` is given."""
    from lgps_jax.data import load_cornell
    from lgps_jax.data.pack import load_pack

    if pack is not None:
        return load_pack(pack)
    with warnings.catch_warnings():
        # The two NaN rectangles of folder 01 are reported once by the loader's own tests.
        warnings.simplefilter("ignore")
        return load_cornell(root or DEFAULT_CORNELL)


def parse_budgets(values: str | list[str]) -> list[int]:
    """``--budgets "0,10,all"`` (or its words, ``["0", "10", "all"]``) -> ``[0, 10, lgps_jax.sweep.ALL]``;
    stops the script on anything else."""
    from lgps_jax.sweep import ALL

    words = values.split(",") if isinstance(values, str) else list(values)
    try:
        budgets = [ALL if b.strip().lower() == "all" else int(b) for b in words]
    except ValueError:
        budgets = None
    if budgets is None or any(b < 0 and b != ALL for b in budgets):
        shown, form = (values, "comma-separated ") if isinstance(values, str) else (" ".join(values), "")
        raise SystemExit(f"--budgets {shown!r}: expected {form}label counts >= 0 or 'all'")
    return budgets


def experiment_encoder(vae: str | Path | None, tiny: bool, camera=None):
    """The encoder an experiment runs with and its name for the results: ``(Encoder, str)``.

    ``tiny``: an untrained 16-px encoder (smoke runs). Else the VAE at ``vae``, by default the
    committed Cornell VAE for Cornell scenes (``camera`` None) and ``lgps_jax.demo.default_vae()``
    for simulated ones; a missing file stops the script with the fix. With a sim ``camera`` the
    encoder's pixel size is set for that camera (``lgps_jax.demo.for_camera``).
    """
    from lgps_jax.select import DEFAULT_VAE, load_encoder

    # lgps_jax.demo imports MuJoCo, which a GPU machine may lack: a Cornell run with a trained VAE
    # does without it.
    if tiny or camera is not None:
        from lgps_jax import demo
    if tiny:
        encoder, name = demo.tiny_encoder(), "tiny (untrained)"
    else:
        path = Path(vae or (DEFAULT_VAE if camera is None else demo.default_vae()))
        if not path.is_file():
            raise SystemExit(f"{path}: no trained VAE there; pass --vae PATH or --tiny")
        # Repository paths are written relative to it: results name the file, not this machine.
        name = str(path.resolve().relative_to(REPO)) if path.resolve().is_relative_to(REPO) else str(path)
        encoder = load_encoder(path)
    return (encoder if camera is None else demo.for_camera(encoder, camera)), name


def scene_parts(scene) -> tuple[np.ndarray, dict]:
    """The part image ``(H, W)`` (-1 = background) and the sim JSON of a simulated scene."""
    import cv2

    folder, sid = Path(scene.path).parent, scene.scene_id
    parts = cv2.imread(str(folder / f"{sid}parts.png"), cv2.IMREAD_UNCHANGED)
    if parts is None:
        raise FileNotFoundError(f"{folder / f'{sid}parts.png'}: missing or unreadable; expected a simulated dataset "
                                "written by lgps_jax.sim.write_dataset")
    return parts.astype(np.int16) - 1, json.loads((folder / f"{sid}sim.json").read_text())


def sim_camera(scenes):
    """The ``lgps_jax.sim.Camera`` of a simulated dataset (from its scenes' sim JSON); None for Cornell.

    A simulated scene is one with ``<id>sim.json`` beside its RGB; a dataset mixing both kinds is an error.
    """
    sim = [(Path(s.path).parent / f"{s.scene_id}sim.json").is_file() for s in scenes]
    if not any(sim):
        return None  # before importing lgps_jax.sim: Cornell work needs no MuJoCo
    from lgps_jax.sim.camera import Camera

    if not all(sim):
        cornell = [s.scene_id for s, k in zip(scenes, sim) if not k]
        raise ValueError(f"{Path(scenes[0].path).parent}: scenes {cornell[:5]}{'...' if len(cornell) > 5 else ''} "
                         f"have no sim.json but {sum(sim)} others do; expected a Cornell or a simulated dataset, not both")
    return Camera.from_dict(scene_parts(scenes[0])[1]["camera"])


def smallest_pool(scenes, replicates: int, seed: int) -> int:
    """Labels in the smallest pool of the replicates' object splits (``object_split(scenes, seed + r)``):
    the largest stepped budget that every replicate can draw."""
    from lgps_jax.data import label_pool, object_split

    pool = label_pool(scenes, np.arange(len(scenes)))
    return min(int(np.isin(pool.scene_index, object_split(scenes, seed + r).pool_indices).sum()) for r in range(replicates))


def scene_seed(scene_id: str) -> int:
    """A stable per-scene seed (the same candidates whatever subset of scenes is loaded)."""
    return zlib.crc32(scene_id.encode())


def scene_candidates(scenes, cache: str | Path | None = None, root: str | Path | None = None):
    """Candidates ``[(N_i, 3)]`` of every scene, read from / written to an ``.npz`` cache.

    Computed with the Cornell generator (MOG2 cue from ``root/backgrounds`` when it exists).
    """
    import cv2

    from lgps_jax.candidates import CandidateConfig, NoObjectError, cornell_background_dir, generate

    if cache is not None and Path(cache).exists():
        from lgps_jax.data.readers import read_npz

        stored = read_npz(cache, "candidate cache", "expected an .npz of candidates per scene id; delete it to "
                          "generate them again", names={s.scene_id for s in scenes}, optional=True)
        if len(stored) == len(scenes):
            return [stored[s.scene_id] for s in scenes]
    bg = cornell_background_dir(root or DEFAULT_CORNELL)
    config = CandidateConfig(background_dir=str(bg) if bg else None)
    # GrabCut draws from OpenCV's process-wide RNG: seed 0 is the state a fresh process starts in,
    # so the candidates do not depend on GrabCut calls made earlier in this process
    # (experiments/RESULTS.md, Notes).
    cv2.setRNGSeed(0)
    out = []
    for s in scenes:
        try:
            out.append(generate(s.rgb, s.depth, config, seed=scene_seed(s.scene_id)))
        except NoObjectError as e:
            warnings.warn(f"{s.scene_id}: {e}; the scene gets no candidates")
            out.append(np.zeros((0, 3), np.float32))
    if cache is not None:
        Path(cache).parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(cache, **{s.scene_id: c for s, c in zip(scenes, out)})
    return out


PREDICTION_FIELDS = ("method", "budget", "replicate", "scene", "x", "y", "theta", "correct")


def read_prediction_rows(path: str | Path) -> list[dict]:
    """The rows of a ``*_predictions.jsonl`` file (or ``.gz``) that the sweeps write, one dict per line.

    Raises ``DataError`` (a ``ValueError``) naming the file, and the line of a row that is not JSON or
    lacks one of ``PREDICTION_FIELDS``; also for a file that is absent or cannot be read (a truncated gzip).
    """
    from lgps_jax.data.errors import DataError

    path = Path(path)
    expected = f"the JSON lines with {', '.join(PREDICTION_FIELDS)} that experiments/cornell_sweep.py writes"
    if not path.is_file():
        raise DataError(f"{path}: no such file; expected {expected}")
    opener = gzip.open if path.suffix == ".gz" else open
    rows = []
    try:
        with opener(path, "rt") as f:
            for number, line in enumerate(f, 1):
                if not line.strip():
                    continue
                try:
                    row = json.loads(line)
                    if not isinstance(row, dict) or any(k not in row for k in PREDICTION_FIELDS):
                        raise ValueError(f"got {line.strip()[:80]}")
                except ValueError as e:  # json.JSONDecodeError included
                    raise DataError(f"{path}:{number}: not a prediction row ({e}); expected {expected}") from e
                rows.append(row)
    except (OSError, EOFError, UnicodeDecodeError) as e:  # gzip.BadGzipFile is an OSError
        raise DataError(f"{path}: cannot be read ({e}); expected {expected}") from e
    return rows


def sign_test_p(gained: int, lost: int) -> float:
    """Exact two-sided sign test of paired trials: how likely ``gained`` vs ``lost`` discordant pairs
    are by chance (binomial, p = 1/2); 1 without any."""
    from scipy.stats import binomtest

    return float(binomtest(gained, gained + lost, 0.5).pvalue) if gained + lost else 1.0


def add_bench_inducing_argument(parser) -> None:
    """``--inducing M`` of a GP micro-benchmark: 128 by default, not the GP's default (256 since
    2026-12-25), because 128 is the M of the benchmarks' committed figures (experiments/RESULTS.md)."""
    parser.add_argument("--inducing", type=int, default=128, help="inducing points M of every fit (default 128)")


def call_seconds(fn, repeats: int) -> tuple[float, list[float]]:
    """Seconds of ``fn()``'s first call (compilation included) and of each of ``repeats`` more,
    each waited for with ``jax.block_until_ready``."""
    import jax

    start = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - start)
    return first, times


def first_and_median_seconds(fn, repeats: int) -> tuple[float, float]:
    """Seconds of ``fn()``'s first call (compilation included) and the median of ``repeats`` more."""
    first, times = call_seconds(fn, repeats)
    return first, float(np.median(times))


def machine_info() -> dict:
    """Platform, accelerator and package versions, for every results file."""
    import importlib.metadata as md

    import jax

    versions = {}
    for pkg in ("jax", "jaxlib", "flax", "optax", "gpjax", "numpy", "opencv-python-headless", "scikit-image", "mujoco",
                "mujoco-mjx"):
        try:
            versions[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            versions[pkg] = None
    devices = jax.devices()
    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "backend": jax.default_backend(),
        "devices": [d.device_kind for d in devices],
        "versions": versions,
        # Settings that move a run's speed or its float rounding (experiments/RESULTS.md, Notes).
        "environment": {name: os.environ.get(name) for name in ("XLA_FLAGS", "OPENBLAS_NUM_THREADS")},
    }


def finish_percent_plot(fig, ax, path, xlabel: str, ylabel: str, title: str) -> None:
    """Labels, 0-100 % axis, grid and legend of a score-vs-labels axis; the figure is saved to ``path``
    and closed (``path=None``: left open, for a panel of a larger figure)."""
    import matplotlib.pyplot as plt

    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    if path is None:
        return
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
