"""Packs what a GPU run on the device machine needs into one ignored folder (default ``.carry/``).

    python -m experiments.pack_device [--cornell ROOT] [--sim SIMDS | --cornell-only] [--out .carry]
    python -m experiments.pack_device --physics [--out .carry]

The device machine gets the working tree but neither ``../shared`` nor gpjax / mujoco, and a call
carries at most 64 MiB, so this writes (then run with ``carry=[".carry"]``, see
``experiments/device_job.sh``):

    cornell01.npz            the Cornell scenes (``lgps_jax.data.pack``; RGB as WebP at quality 95:
                             23.5 MB for folder 01 instead of 60 MB lossless)
    backgrounds/             Cornell's empty-table images (4 MB), for the generator's MOG2 cue in
                             ``experiments.bench_select``
    cornell_candidates.npz   their candidates (a copy of the experiments' cache, made there if missing)
    simds.npz                the simulated dataset (seed 0), generated into SIMDS first when missing
    sim_candidates.npz       its candidates (likewise)
    sim_pixel_size.txt       its camera's metres per pixel at the table (a pack has no sim JSON)
    wheels/                  py3.12 wheels of gpjax and its pure-Python dependencies

``--physics`` writes instead what ``experiments.bench_physics`` needs there (the scenes and MuJoCo
would not fit in one call together):

    physics_wheels/          py3.12 wheels of this machine's MuJoCo, MJX and Menagerie versions and
                             of their dependencies that the device lacks
    panda.tar.xz             MuJoCo Menagerie's Franka Panda (``$MENAGERIE_ROOT``; 33 MB of meshes, 3 MB as xz)

Everything is deterministic in the inputs, so a new checkout rebuilds the same folder.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import os
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

from experiments._common import (DEFAULT_CORNELL, REPO, bad_input_exits, load_scenes, output_folder,
                                 scene_candidates, sim_camera)
from lgps_jax.candidates import cornell_background_dir

# gpjax 1.0.0 declares jax<0.11 while the device has jax 0.11.2, hence wheels installed --no-deps.
DEVICE_WHEELS = ("gpjax==1.0.0", "beartype", "equinox", "jaxtyping", "wadler_lindig", "lineax", "numpyro",
                 "paramax", "tqdm", "tifffile")
# Pinned to this machine's versions, so the GPU runs the physics the CPU results came from; the
# device's jax, scipy and numpy stay (hence --no-deps). mujoco-studio (the viewer) is left out.
PHYSICS_PACKAGES = ("mujoco", "mujoco-core", "mujoco-mjx", "mujoco-menagerie")
PHYSICS_DEPENDENCIES = ("glfw", "pyopengl", "trimesh", "absl-py", "etils")


def _download(wheels: tuple[str, ...], folder: Path, python_version: str) -> None:
    subprocess.run([sys.executable, "-m", "pip", "download", "-q", "-d", str(folder), "--python-version",
                    python_version, "--only-binary=:all:", "--no-deps", *wheels], check=True)


def pack_physics(out: Path, python_version: str) -> None:
    """``out/physics_wheels/`` and ``out/panda.tar.xz`` (the module docstring says what and why)."""
    root = os.environ.get("MENAGERIE_ROOT")
    panda = Path(root) / "franka_emika_panda" if root else None
    if panda is None or not (panda / "mjx_panda.xml").is_file():
        raise SystemExit(f"MENAGERIE_ROOT={root}: expected a MuJoCo Menagerie folder holding franka_emika_panda/mjx_panda.xml")
    pinned = tuple(f"{name}=={importlib.metadata.version(name)}" for name in PHYSICS_PACKAGES)
    _download(pinned + PHYSICS_DEPENDENCIES, out / "physics_wheels", python_version)
    with tarfile.open(out / "panda.tar.xz", "w:xz") as tar:
        tar.add(panda, arcname=panda.name)


def main(argv=None) -> None:
    from lgps_jax.data.pack import pack_scenes
    from lgps_jax.sim.dataset import write_dataset

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cornell", default=str(DEFAULT_CORNELL), help="a Cornell-layout folder")
    ap.add_argument("--sim", default="/tmp/simds_full",
                    help="the simulated dataset (written there when missing, as experiments/make_sim_dataset.py does)")
    ap.add_argument("--out", default=str(REPO / ".carry"))
    ap.add_argument("--python-version", default="3.12", help="the device machine's Python, for the wheels")
    ap.add_argument("--physics", action="store_true", help="MuJoCo wheels and the Panda instead of the scenes")
    ap.add_argument("--cornell-only", action="store_true",
                    help="leave the simulated dataset out (JOB=bench-select and the Cornell jobs need only Cornell)")
    args = ap.parse_args(argv)
    out = output_folder(args.out)
    if args.physics:
        pack_physics(out, args.python_version)
        _download(DEVICE_WHEELS, out / "wheels", args.python_version)  # gpjax: lgps_jax imports it
        return

    cache = REPO / "experiments" / "cache"
    cornell = load_scenes(args.cornell)
    pack_scenes(cornell, out / "cornell01.npz", rgb_quality=95)
    backgrounds = cornell_background_dir(args.cornell)
    if backgrounds is not None:
        shutil.copytree(backgrounds, out / "backgrounds", dirs_exist_ok=True)
    scene_candidates(cornell, cache / "cornell_candidates.npz", args.cornell)
    shutil.copy(cache / "cornell_candidates.npz", out)

    sims = []
    if not args.cornell_only:
        sim = Path(args.sim)
        if not (sim / "objects.csv").is_file():
            write_dataset(sim)  # not make_sim_dataset.py: that one also rewrites its committed results
        sims = load_scenes(sim)
        pack_scenes(sims, out / "simds.npz")
        scene_candidates(sims, cache / "sim_candidates.npz", sim)
        shutil.copy(cache / "sim_candidates.npz", out)
        (out / "sim_pixel_size.txt").write_text(f"{sim_camera(sims).table_pixel_size!r}\n")

    _download(DEVICE_WHEELS, out / "wheels", args.python_version)
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    print(f"{out}: {len(cornell)} Cornell + {len(sims)} simulated scenes, wheels; {size / 2**20:.1f} MiB")


if __name__ == "__main__":
    with bad_input_exits():
        main()
