"""Packs what a GPU run on the device machine needs into one ignored folder (default ``.carry/``).

    python -m experiments.pack_device [--cornell ROOT] [--sim SIMDS] [--out .carry]

The device machine gets the working tree but neither ``../shared`` nor gpjax / mujoco, and a call
carries at most 64 MiB, so this writes (then run with ``carry=[".carry"]``, see
``experiments/device_job.sh``):

    cornell01.npz            the Cornell scenes (``lgps_jax.data.pack``; RGB as WebP at quality 95:
                             23.5 MB for folder 01 instead of 60 MB lossless)
    cornell_candidates.npz   their candidates (a copy of the experiments' cache, made there if missing)
    simds.npz                the simulated dataset (seed 0), generated into SIMDS first when missing
    sim_candidates.npz       its candidates (likewise)
    sim_pixel_size.txt       its camera's metres per pixel at the table (a pack has no sim JSON)
    wheels/                  py3.12 wheels of gpjax and its pure-Python dependencies

Everything is deterministic in the inputs, so a new checkout rebuilds the same folder.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
from pathlib import Path

from experiments._common import DEFAULT_CORNELL, REPO, load_scenes, scene_candidates, sim_camera

# gpjax 1.0.0 declares jax<0.11 while the device has jax 0.11.2, hence wheels installed --no-deps.
DEVICE_WHEELS = ("gpjax==1.0.0", "beartype", "equinox", "jaxtyping", "wadler_lindig", "lineax", "numpyro",
                 "paramax", "tqdm", "tifffile")


def main(argv=None) -> None:
    from lgps_jax.data.pack import pack_scenes
    from lgps_jax.sim.dataset import write_dataset

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cornell", default=str(DEFAULT_CORNELL), help="a Cornell-layout folder")
    ap.add_argument("--sim", default="/tmp/simds_full",
                    help="the simulated dataset (written there when missing, as experiments/make_sim_dataset.py does)")
    ap.add_argument("--out", default=str(REPO / ".carry"))
    ap.add_argument("--python-version", default="3.12", help="the device machine's Python, for the wheels")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    cache = REPO / "experiments" / "cache"
    cornell = load_scenes(args.cornell)
    pack_scenes(cornell, out / "cornell01.npz", rgb_quality=95)
    scene_candidates(cornell, cache / "cornell_candidates.npz", args.cornell)
    shutil.copy(cache / "cornell_candidates.npz", out)

    sim = Path(args.sim)
    if not (sim / "objects.csv").is_file():
        write_dataset(sim)  # not make_sim_dataset.py: that one also rewrites its committed results
    scenes = load_scenes(sim)
    pack_scenes(scenes, out / "simds.npz")
    scene_candidates(scenes, cache / "sim_candidates.npz", sim)
    shutil.copy(cache / "sim_candidates.npz", out)
    (out / "sim_pixel_size.txt").write_text(f"{sim_camera(scenes).table_pixel_size!r}\n")

    subprocess.run([sys.executable, "-m", "pip", "download", "-q", "-d", str(out / "wheels"),
                    "--python-version", args.python_version, "--only-binary=:all:", "--no-deps", *DEVICE_WHEELS],
                   check=True)
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    print(f"{out}: {len(cornell)} Cornell + {len(scenes)} simulated scenes, wheels; {size / 2**20:.1f} MiB")


if __name__ == "__main__":
    main()
