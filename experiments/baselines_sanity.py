"""Sanity check of the GG-CNN / GR-ConvNet baselines on their own protocol, plus design timings.

Accuracy: each network is trained on all positive labels of the first 90 Cornell scenes (image-wise
90/10 split in file order, as both papers' ``--split 0.9``) and scored with the rectangle metric on
the last 10, next to the published Cornell figures (GR-ConvNet 97.7 %, GG-CNN 73 %). Test crops are
centred two ways: on the mean of the scene's labelled grasps (what both papers' evaluation does)
and on the image centre (what ``fit_and_predict`` does, labels being unknown there). Weights are the
last ones (no early stopping: the papers pick their best epoch on the test split itself).

``--bench`` times the three measured design choices, each as a ratio in one process:
jnp rectangle rendering vs ``cv2.fillPoly``; the sub-pixel transposed convolution vs
``nnx.ConvTranspose`` vs nearest up-sampling + conv (forward + backward); vmapped runs vs a loop of runs;
float32 vs bf16 convolutions (``BaselineConfig.compute_dtype``) in that loop.

    python -m experiments.baselines_sanity --root /path/to/cornell --steps 20000          # GPU
    python -m experiments.baselines_sanity --pack .carry/cornell01.npz --steps 20000      # GPU, packed scenes
    python -m experiments.baselines_sanity --root ../shared/data/cornell --tiny --bench   # CPU smoke
Writes experiments/results/baselines_sanity.json and .png.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
import warnings
from pathlib import Path

import lgps_jax  # noqa: F401  (XLA flags before jax)
import jax
import jax.numpy as jnp
import numpy as np

from lgps_jax.baselines import BaselineConfig, predict, stack_rgbd
from lgps_jax.baselines.fit import _pack
from lgps_jax.baselines.layers import ConvTranspose
from lgps_jax.baselines.maps import render_targets
from lgps_jax.baselines.train import Targets, _step_all, _step_one, make_model, train
from lgps_jax.choices import field_choices
from lgps_jax.data import load_cornell
from lgps_jax.data.pack import load_pack
from lgps_jax.data.errors import DataWarning
from lgps_jax.metrics import rectangle_match

from experiments._common import bad_input_exits, machine_info, output_folder

PUBLISHED = {"grconvnet": 0.977, "ggcnn": 0.73}
RESULTS = Path(__file__).resolve().parent / "results"


def configs(args) -> list[BaselineConfig]:
    common = {"steps": args.steps, "batch": args.batch, "lr": args.lr, "eval_every": args.eval_every,
              "compute_dtype": args.compute_dtype}
    if args.tiny:  # a CPU smoke run: small inputs and net, a few steps
        return [
            BaselineConfig.ggcnn(input_size=96, **common) if a == "ggcnn"
            else BaselineConfig.grconvnet(input_size=96, channels=8, n_residual=1, **common)
            for a in args.arch
        ]
    return [BaselineConfig.ggcnn(**common) if a == "ggcnn" else BaselineConfig.grconvnet(**common) for a in args.arch]


def accuracy(args, scenes) -> dict:
    train_scenes, test_scenes = scenes[: int(0.9 * len(scenes))], scenes[int(0.9 * len(scenes)) :]
    train_images = stack_rgbd(np.stack([s.rgb for s in train_scenes]), np.stack([s.depth for s in train_scenes]))
    test_images = stack_rgbd(np.stack([s.rgb for s in test_scenes]), np.stack([s.depth for s in test_scenes]))
    groups = [(np.concatenate([np.full(len(s.positives), i) for i, s in enumerate(train_scenes)]),
               np.concatenate([s.positives for s in train_scenes]).astype(np.float32))]
    per_row = max(len(s.positives) for s in train_scenes)
    identity = {i: i for i in range(len(train_scenes))}
    train_targets = _pack(groups, identity, len(train_scenes), per_row)
    no_val = Targets(jnp.zeros((1, 1), jnp.int32), jnp.zeros((1, 1, 1, 5)), jnp.zeros((1, 1, 1), bool))
    label_centres = np.stack([s.positives[:, :2].mean(axis=0) for s in test_scenes])
    results = {}
    for config in configs(args):
        start = time.perf_counter()
        trained = train(config, train_images, train_targets, no_val, jax.random.key(args.seed))
        seconds = time.perf_counter() - start
        row = {"config": dataclasses.asdict(config), "train_seconds": seconds,
               "train_loss": trained.train_loss[:, 0].tolist(), "published": PUBLISHED[config.arch]}
        for name, centres in (("label_centred", label_centres), ("image_centred", None)):
            grasps = predict(trained, test_images, centres)[0]
            hits = [bool(rectangle_match(g, s.positives)) for g, s in zip(grasps, test_scenes)]
            row[name] = {"accuracy": float(np.mean(hits)), "hits": hits, "grasps": grasps.tolist()}
        results[config.arch] = row
        print(f"{config.arch}: accuracy {row['label_centred']['accuracy']:.2f} (label-centred crops), "
              f"{row['image_centred']['accuracy']:.2f} (image-centred); published {PUBLISHED[config.arch]:.3f}; "
              f"{config.steps} steps in {seconds:.0f} s; loss {trained.train_loss[0, 0]:.3f} -> {trained.train_loss[-1, 0]:.3f}")
    results["test_scenes"] = [s.scene_id for s in test_scenes]
    return results


def _time(fn, *args, repeats: int = 5) -> float:
    jax.block_until_ready(fn(*args))
    start = time.perf_counter()
    for _ in range(repeats):
        jax.block_until_ready(fn(*args))
    return (time.perf_counter() - start) / repeats


def bench(args, scenes) -> dict:
    import cv2
    import optax
    from flax import nnx

    from lgps_jax.geometry import grasp_to_rect

    out = {}
    size, batch = 224, 8
    # The first scenes' positives, moved into a 224-pixel crop around the image centre.
    per_crop = [s.positives.astype(np.float32) - [208.0, 128.0, 0, 0, 0] for s in scenes[:batch]]
    k = max(len(g) for g in per_crop)
    padded = np.zeros((batch, k, 5), np.float32)
    mask = np.zeros((batch, k), bool)
    for i, g in enumerate(per_crop):
        padded[i, : len(g)] = g
        mask[i, : len(g)] = True

    def fill(padded, mask):
        maps = np.zeros((batch, size, size, 4), np.float32)
        maps[..., 1] = 1.0
        for i in range(batch):
            for g in padded[i][mask[i]]:
                compact = g.copy()
                compact[3] /= 3
                q = np.zeros((size, size), np.uint8)
                cv2.fillPoly(q, [np.round(grasp_to_rect(compact) * 16).astype(np.int32)], 1, shift=4)
                inside = q.astype(bool)
                maps[i, inside] = [1.0, np.cos(2 * g[2]), np.sin(2 * g[2]), min(g[3], 150.0) / 150.0]
        return maps

    render = jax.jit(jax.vmap(lambda g, m: render_targets(g, m, size)))
    t_cv2 = _time(lambda: fill(padded, mask))
    t_jnp = _time(render, jnp.asarray(padded), jnp.asarray(mask))
    out["render_targets"] = {"cv2_fillPoly_s": t_cv2, "jnp_s": t_jnp, "jnp_over_cv2": t_jnp / t_cv2,
                             "batch": batch, "size": size, "rects_per_crop": k}
    print(f"render {batch} crops {size}^2: cv2.fillPoly {t_cv2 * 1e3:.2f} ms, jnp {t_jnp * 1e3:.2f} ms "
          f"(ratio {t_jnp / t_cv2:.2f}; jnp also runs inside the jitted step, no host round trip)")

    # Up-sampling layers, forward + backward: flax's ConvTranspose, the same function as a sub-pixel
    # convolution (lgps_jax.baselines.layers.ConvTranspose), and nearest up-sampling + convolution.
    layers = {"grconvnet_up1": (128, 64, 4, 2, 56), "ggcnn_up3": (16, 32, 9, 3, 100)}
    out["upsampling"] = {}
    for name, (c_in, c_out, kernel, stride, side) in layers.items():
        x = jax.random.normal(jax.random.key(0), (batch, side, side, c_in))
        candidates = {
            "flax_conv_transpose": (nnx.ConvTranspose(c_in, c_out, (kernel, kernel), strides=stride, rngs=nnx.Rngs(0)), False),
            "subpixel": (ConvTranspose(c_in, c_out, kernel, stride, rngs=nnx.Rngs(0)), False),
            "upsample_conv": (nnx.Conv(c_in, c_out, (kernel, kernel), rngs=nnx.Rngs(0)), True),
        }
        row = {"batch": batch, "in": [side, side, c_in], "out_channels": c_out, "kernel": kernel, "stride": stride}
        for label, (layer, resize) in candidates.items():
            def loss(m, resize=resize):
                y = m(jnp.repeat(jnp.repeat(x, stride, 1), stride, 2)) if resize else m(x)
                return jnp.mean(y**2)
            row[f"{label}_s"] = _time(nnx.jit(lambda m, loss=loss: nnx.grad(loss)(m)), layer)
        row["flax_over_subpixel"] = row["flax_conv_transpose_s"] / row["subpixel_s"]
        row["upsample_conv_over_subpixel"] = row["upsample_conv_s"] / row["subpixel_s"]
        out["upsampling"][name] = row
        print(f"{name} fwd+bwd: flax ConvTranspose {row['flax_conv_transpose_s'] * 1e3:.1f} ms, sub-pixel "
              f"{row['subpixel_s'] * 1e3:.1f} ms, upsample+conv {row['upsample_conv_s'] * 1e3:.1f} ms")

    # vmapped runs vs a loop of runs, one training step each, on 4 runs.
    for config in configs(args):
        runs = 4
        images = jnp.asarray(stack_rgbd(np.stack([s.rgb for s in scenes[:runs]]), np.stack([s.depth for s in scenes[:runs]])))
        labels = [s.positives.astype(np.float32) for s in scenes[:runs]]
        targets = _pack([(np.zeros(len(g), int) + i, g) for i, g in enumerate(labels)], {i: i for i in range(runs)}, 1, k)
        graphdef, _, _ = nnx.split(make_model(config, nnx.Rngs(0)), nnx.Param, nnx.BatchStat)
        carries = []
        for r in range(runs):
            params, stats = nnx.as_pure(nnx.split(make_model(config, nnx.Rngs(r)), nnx.Param, nnx.BatchStat)[1:])
            carries.append((params, stats, optax.adam(config.lr).init(params)))
        stacked = jax.tree.map(lambda *l: jnp.stack(l), *carries)
        keys = jax.random.split(jax.random.key(0), runs)
        single = [jax.tree.map(lambda leaf, r=r: leaf[r], targets) for r in range(runs)]
        t_vmap = _time(lambda: _step_all(config, graphdef, images, targets, stacked, keys)[1])
        t_loop = _time(lambda: [(_step_one(config, graphdef, images, single[r], carries[r], keys[r])[1]) for r in range(runs)])
        # The same looped step with bf16 convolutions (mixed precision), and how far its loss moves.
        bf16 = dataclasses.replace(config, compute_dtype="bfloat16")
        graphdef16 = nnx.split(make_model(bf16, nnx.Rngs(0)), nnx.Param, nnx.BatchStat)[0]
        step16 = [lambda r=r: _step_one(bf16, graphdef16, images, single[r], carries[r], keys[r])[1] for r in range(runs)]
        t_bf16 = _time(lambda: [f() for f in step16])
        loss32 = np.array([float(_step_one(config, graphdef, images, single[r], carries[r], keys[r])[1]) for r in range(runs)])
        loss16 = np.array([float(f()) for f in step16])
        out[f"runs_{config.arch}"] = {"vmap_s": t_vmap, "loop_s": t_loop, "vmap_over_loop": t_vmap / t_loop, "runs": runs,
                                      "input_size": config.input_size, "loop_bf16_s": t_bf16,
                                      "float32_over_bf16": t_loop / t_bf16,
                                      "bf16_loss_rel_diff": float(np.max(np.abs(loss16 - loss32) / np.abs(loss32)))}
        print(f"{config.arch} step of {runs} runs: vmap {t_vmap * 1e3:.1f} ms, loop {t_loop * 1e3:.1f} ms (ratio {t_vmap / t_loop:.2f}), "
              f"loop bf16 {t_bf16 * 1e3:.1f} ms ({t_loop / t_bf16:.2f}x; loss off by {out[f'runs_{config.arch}']['bf16_loss_rel_diff']:.1e})")
    return out


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [k for k in ("accuracy", "bench") if k in results]
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4), squeeze=False)
    for ax, panel in zip(axes[0], panels):
        if panel == "accuracy":
            archs = [a for a in ("ggcnn", "grconvnet") if a in results["accuracy"]]
            xs = np.arange(len(archs))
            for i, (key, label) in enumerate((("label_centred", "ours, label-centred crop"), ("image_centred", "ours, image-centred crop"))):
                ax.bar(xs + (i - 1) * 0.27, [results["accuracy"][a][key]["accuracy"] for a in archs], 0.27, label=label)
            ax.bar(xs + 0.27, [PUBLISHED[a] for a in archs], 0.27, label="published")
            ax.set_xticks(xs, archs)
            ax.set_ylabel("rectangle-metric accuracy, 10 test scenes")
            ax.set_ylim(0, 1)
            ax.legend(fontsize=8)
        else:
            ratios = {}
            for key, value in results["bench"].items():
                rows = value.items() if key == "upsampling" else [(key, value)]
                for name, row in rows:
                    ratios.update({f"{name}: {r}": row[r] for r in row if "_over_" in r})
            ax.barh(list(ratios), list(ratios.values()))
            ax.axvline(1.0, color="k", lw=0.8)
            ax.set_xlabel("time ratio (see JSON for which over which)")
    fig.suptitle(f"baselines sanity on {results['machine']['devices'][0]}")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--root", type=Path, help="Cornell dataset folder (holding 01/)")
    source.add_argument("--pack", type=Path, help="a scene pack (lgps_jax.data.pack) of the same scenes")
    parser.add_argument("--arch", nargs="+", default=["ggcnn", "grconvnet"],
                        choices=field_choices(BaselineConfig, "arch"))
    parser.add_argument("--steps", type=int, default=20000, help="training steps (papers: 50 epochs x 1000 batches)")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--lr", type=float, default=1e-3)
    parser.add_argument("--eval-every", type=int, default=500, help="steps between loss reports")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--compute-dtype", choices=field_choices(BaselineConfig, "compute_dtype"), default="float32",
                        help="the convolutions' arithmetic (BaselineConfig.compute_dtype)")
    parser.add_argument("--tiny", action="store_true", help="small inputs and networks: a CPU smoke run")
    parser.add_argument("--bench", action="store_true", help="also time the design choices")
    parser.add_argument("--no-train", action="store_true", help="only --bench")
    parser.add_argument("--out", type=Path, default=RESULTS / "baselines_sanity.json")
    args = parser.parse_args(argv)
    output_folder(args.out.parent)
    if args.pack is not None:
        scenes = load_pack(args.pack)
    else:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DataWarning)  # the two known NaN rectangles
            scenes = load_cornell(args.root)
    results = {"machine": machine_info(), "args": {k: str(v) for k, v in vars(args).items()}}
    print(results["machine"])
    if not args.no_train:
        results["accuracy"] = accuracy(args, scenes)
    if args.bench:
        results["bench"] = bench(args, scenes)
    args.out.write_text(json.dumps(results, indent=1))
    plot(results, args.out.with_suffix(".png"))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


if __name__ == "__main__":
    with bad_input_exits():
        main()
