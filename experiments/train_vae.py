"""Train the Cornell beta-VAE on unlabeled candidate patches of every scene.

    python -m experiments.train_vae                         # Cornell from ../shared/data/cornell
    python -m experiments.train_vae --pack cornell01.npz    # a scene pack (lgps_jax.data.pack)

Writes the model (``lgps_jax/assets/vae_cornell.msgpack`` by default), its training run
(``experiments/results/vae_training.json``: epochs, wall time, device, train/val loss) and a
reconstruction figure (``experiments/results/vae_reconstruction.png``). ``--tiny`` trains a small
model for a few steps (a smoke test of the whole script on CPU).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import lgps_jax  # noqa: F401  (XLA flags before jax)
import jax.numpy as jnp
import numpy as np

from experiments._common import (REPO, bad_input_exits, load_scenes, machine_info, output_folder, scene_candidates,
                                 sim_camera)
from lgps_jax.patches import PatchConfig, extract_patches, make_image7
from lgps_jax.vae import VAEConfig, reconstruct
from lgps_jax.vae_training import TrainConfig, train_vae, save_model


def reconstruction_figure(params, images, candidates, vae_config, patch_config, path, n=4, seed=0):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(seed)
    picks = candidates[rng.choice(len(candidates), n, replace=False)]
    patches = jnp.concatenate([extract_patches(images[int(r[0])], r[None, 1:], patch_config) for r in picks])
    recon = np.asarray(reconstruct(params, patches, vae_config))
    patches = np.asarray(patches)
    cols = [("RGB", slice(0, 3)), ("depth", slice(3, 4)), ("normals", slice(4, 7))]
    fig, axes = plt.subplots(n, 6, figsize=(12, 2.1 * n))
    for i in range(n):
        for j, (name, sl) in enumerate(cols):
            for k, (label, arr) in enumerate((("input", patches), ("output", recon))):
                ax = axes[i, 2 * j + k]
                img = (arr[i][..., sl] + 1) / 2
                ax.imshow(np.clip(img[..., 0] if img.shape[-1] == 1 else img, 0, 1), cmap="gray" if img.shape[-1] == 1 else None)
                ax.set_xticks([]), ax.set_yticks([])
                if i == 0:
                    ax.set_title(f"{name} {label}", fontsize=9)
    fig.suptitle("beta-VAE reconstructions of held-out candidate patches (closing axis horizontal)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--root", default=str(REPO.parent / "shared" / "data" / "cornell"),
                    help="dataset folder; also where the generator's background images come from (ROOT/backgrounds, "
                         "if any), with --pack too")
    ap.add_argument("--pack", default=None, help="read scenes from a scene pack instead of --root")
    ap.add_argument("--candidates", default=None,
                    help="cached candidates (.npz), written if missing; for a simulated pack, the sim experiments' "
                         "cache (experiments/cache/sim_candidates.npz)")
    ap.add_argument("--model", default=str(REPO / "lgps_jax" / "assets" / "vae_cornell.msgpack"))
    ap.add_argument("--results", default=str(REPO / "experiments" / "results"))
    ap.add_argument("--checkpoint", default=str(REPO / "experiments" / "cache" / "vae_train_state.msgpack"))
    ap.add_argument("--epochs", type=int, default=TrainConfig.max_epochs)
    ap.add_argument("--max-minutes", type=float, default=float("inf"), help="no new epoch after this")
    ap.add_argument("--beta", type=float, default=VAEConfig.beta)
    ap.add_argument("--lr", type=float, default=TrainConfig.learning_rate, help="Adam's learning rate")
    ap.add_argument("--clip-norm", type=float, default=None, help="clip each gradient to this global norm")
    ap.add_argument("--fresh", action="store_true", help="ignore an existing training checkpoint")
    ap.add_argument("--tiny", action="store_true", help="small model, 3 scenes, 1 epoch (smoke test)")
    ap.add_argument("--pixel-size", type=float, default=None,
                    help="depth pixel size for the normals (metres per pixel at the table); default: a simulated "
                         "dataset's camera (from its sim.json), else Cornell's")
    ap.add_argument("--tag", default="vae", help="results are TAG_training.json and TAG_reconstruction.png")
    ap.add_argument("--cpu-size", action="store_true",
                    help="a VAE sized for CPU training: 64x64 patches sampled at scale 2 (the same 128 px window)")
    args = ap.parse_args(argv)
    output_folder(args.results)
    output_folder(Path(args.model).parent)

    scenes = load_scenes(args.root, args.pack)
    vae_config = VAEConfig(beta=args.beta)
    train_config = TrainConfig(max_epochs=args.epochs, max_seconds=60 * args.max_minutes, learning_rate=args.lr,
                               clip_norm=args.clip_norm)
    patch_config = PatchConfig()
    if args.cpu_size:
        vae_config = VAEConfig(patch_size=64, widths=(16, 32, 64, 128), hidden=128, beta=args.beta)
        patch_config = PatchConfig(size=64, scale=2.0)
    pixel_size = args.pixel_size
    if pixel_size is None and (camera := sim_camera(scenes)) is not None:
        pixel_size = camera.table_pixel_size
    if pixel_size is not None:  # a pack does not carry the sim JSON, hence --pixel-size
        patch_config = dataclasses.replace(patch_config, pixel_size=pixel_size)
    if args.tiny:
        scenes = scenes[:3]
        args.checkpoint = str(Path(args.checkpoint).with_name("vae_train_state_tiny.msgpack"))
        vae_config = VAEConfig(patch_size=32, widths=(8, 16), hidden=32, beta=args.beta)
        patch_config = PatchConfig(size=32, scale=4.0, pixel_size=patch_config.pixel_size)
        train_config = TrainConfig(max_epochs=1, batch_size=16, min_train_patches=400)
    t0 = time.perf_counter()
    candidates = scene_candidates(scenes, args.candidates, args.root)
    t_candidates = time.perf_counter() - t0
    table = np.concatenate([np.c_[np.full(len(c), i, np.float32), c] for i, c in enumerate(candidates)])
    images = jnp.stack([make_image7(s.rgb, s.depth, patch_config) for s in scenes])
    print(f"{len(scenes)} scenes, {len(table)} candidates ({t_candidates:.1f} s), images {images.shape}")

    t0 = time.perf_counter()
    params, history = train_vae(images, table, vae_config, train_config, patch_config,
                                checkpoint_path=args.checkpoint, resume=not args.fresh)
    wall = time.perf_counter() - t0
    run = {
        "epochs": len(history["epoch"]),
        "wall_seconds": wall,
        "candidate_seconds": t_candidates,
        "n_scenes": len(scenes),
        "n_candidates": int(len(table)),
        "n_train_patches": history["n_train_patches"],
        "n_val_patches": history["n_val_patches"],
        "best_val_loss": history["best_val_loss"],
        "stop_reason": history["stop_reason"],
        "history": {k: v for k, v in history.items() if isinstance(v, list)},
        "vae_config": dataclasses.asdict(vae_config),
        "train_config": dataclasses.asdict(train_config),
        "patch_config": dataclasses.asdict(patch_config),
        "machine": machine_info(),
    }
    results = Path(args.results)
    name = f"{args.tag}_training_tiny" if args.tiny else f"{args.tag}_training"
    if not args.tiny:
        save_model(args.model, params, vae_config, patch_config, {"training": {k: run[k] for k in (
            "epochs", "wall_seconds", "best_val_loss", "n_train_patches", "n_val_patches")}, "machine": run["machine"]})
    (results / f"{name}.json").write_text(json.dumps(run, indent=1))
    reconstruction_figure(params, images, table, vae_config, patch_config, results / f"{name.replace('training', 'reconstruction')}.png")
    print(json.dumps({k: run[k] for k in ("epochs", "wall_seconds", "n_train_patches", "n_val_patches", "best_val_loss")}))
    return run


if __name__ == "__main__":
    with bad_input_exits():
        main()
