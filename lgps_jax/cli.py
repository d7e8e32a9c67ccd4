"""The ``lgps`` command line: label, fit, select, candidates, sweep, demo.

    lgps label labels.jsonl --scene data/01/pcd0100r.png --grasp 310 240 0.4 35 --positive --who me
    lgps fit labels.jsonl --out model.msgpack
    lgps select scene_r.png scene_d.tiff --model model.msgpack --json
    lgps candidates --scene pcd0100 --out candidates.png
    lgps sweep --replicates 2 --budget-step 20
    lgps demo --views 21 --out demo_out

Every command reports bad input (missing or corrupt file, wrong image size, NaN depth, unknown scene,
malformed label store) as ``lgps <command>: error: <message>`` on stderr with exit code 1 (argparse's
own usage errors exit with 2), never with a traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from pathlib import Path

import numpy as np

from lgps_jax import label_jitter
from lgps_jax.checkpoint import CheckpointError
from lgps_jax.candidates import NoObjectError
from lgps_jax.data import DataError
from lgps_jax.labels import LabelStoreError
from lgps_jax.outputs import output_folder

MODEL_KIND = "lgps_model"
# The checkout an editable install runs from: experiments/ lives here, ../shared beside it.
REPO = Path(__file__).resolve().parents[1]


def default_root() -> Path:
    """Cornell data: ``$LGPS_SHARED/data/cornell``, else ``../shared/data/cornell`` next to the repository."""
    shared = os.environ.get("LGPS_SHARED")
    return (Path(shared) if shared else REPO.parent / "shared") / "data" / "cornell"


class CommandError(ValueError):
    """A command cannot run with the arguments it was given (message names the argument and value)."""


# ----------------------------------------------------------------------------------------------- model file

def save_model(path, model, vae: str | Path, gp_config, meta: dict) -> None:
    """Writes a fitted :class:`lgps_jax.select.LGPSModel`'s GPs; the encoder is referenced by its VAE file."""
    from lgps_jax import checkpoint

    tree = {"classifier": model.classifier, "opening": model.opening}
    checkpoint.save(path, MODEL_KIND, tree, {"vae": str(Path(vae).resolve()), "gp_config": dataclasses.asdict(gp_config),
                                             "latent_dim": int(model.opening.codes.shape[1]), **meta})


def load_model(path, vae: str | Path | None = None):
    """Reads a model written by :func:`save_model` -> ``(LGPSModel, meta)``; ``vae`` overrides the stored path."""
    import jax

    from lgps_jax import checkpoint, gp
    from lgps_jax.select import LGPSModel, load_encoder

    meta = checkpoint.read_meta(path, MODEL_KIND)
    try:
        config = gp.GPConfig(**meta["gp_config"])
        n, d = config.num_inducing, int(meta["latent_dim"])  # the fitted shapes depend on M and D alone
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(f"model {path} has unusable meta: {e}") from e
    encoder = load_encoder(vae or meta["vae"])
    if encoder.vae_config.latent_dim != d:
        raise CheckpointError(f"model {path} was fitted on {d}-dimensional codes but VAE {vae or meta['vae']} "
                              f"encodes {encoder.vae_config.latent_dim}")

    def shapes():
        codes = jax.numpy.zeros((n, d))
        mask = jax.numpy.ones(n, bool)
        classifier = gp.fit(codes, jax.numpy.zeros(n), mask, jax.random.key(0), config)
        return {"classifier": classifier,
                "opening": gp.fit_opening(codes, jax.numpy.zeros(n), mask, classifier.q.model.prior.kernel, config)}

    try:
        tree, meta = checkpoint.load(path, MODEL_KIND, jax.eval_shape(shapes))
    except CheckpointError as e:
        # A model file is a cache of a fit: one of an older lgps_jax is refitted, not converted.
        raise CheckpointError(f"{e}; fit the model again with `lgps fit` (model files of other lgps_jax "
                              "versions are not converted)") from None
    tree = jax.tree.map(jax.numpy.asarray, tree)
    return LGPSModel(encoder=encoder, classifier=tree["classifier"], opening=tree["opening"], gp_config=config), meta


# ----------------------------------------------------------------------------------------------- inputs

def _read_scene(rgb_path: str | Path, depth_path: str | Path, fill_holes: bool = False):
    """A :class:`Scene` without labels from an RGB image and a depth TIFF of the same size
    (``fill_holes``: inpaint the depth's holes instead of refusing them)."""
    from lgps_jax.data.readers import read_depth, read_rgb
    from lgps_jax.data.scene import Scene

    rgb, depth = read_rgb(Path(rgb_path)), read_depth(Path(depth_path), fill_holes=fill_holes)
    if depth.shape != rgb.shape[:2]:
        raise DataError(f"{depth_path}: depth is {depth.shape} but the image {rgb_path} is {rgb.shape[:2]}; "
                        "expected the same size")
    empty = np.zeros((0, 4, 2), np.float32)
    return Scene(scene_id=Path(rgb_path).stem, object_id=None, rgb=rgb, depth=depth, positive_rects=empty,
                 negative_rects=empty, path=Path(rgb_path))


def _cornell_scene(root: str | Path, scene_id: str):
    import warnings

    from lgps_jax.data import load_cornell

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the loader's known NaN rectangles
        return load_cornell(root, scene_ids=[scene_id])[0]


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _candidate_config(backgrounds: str | None, image: Path):
    """The generator's config for ``image``. Without ``--backgrounds``, the empty-table images of the
    Cornell-layout dataset the image lies in (``ROOT/backgrounds`` for ``ROOT/01/pcd0100r.png``), when
    there are any: the MOG2 cue the experiments' candidates were made with."""
    from lgps_jax.candidates import CandidateConfig, cornell_background_dir

    if backgrounds is None:
        found = cornell_background_dir(Path(image).resolve().parent.parent)
        return CandidateConfig(background_dir=str(found) if found else None)
    if not Path(backgrounds).is_dir():
        raise CommandError(f"--backgrounds {backgrounds}: folder not found; expected empty-table *.png images")
    return CandidateConfig(background_dir=backgrounds)


def _figure(width: float, height: float):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt, plt.figure(figsize=(width, height))


# ----------------------------------------------------------------------------------------------- commands

def cmd_label(args) -> int:
    from lgps_jax.data.readers import read_rgb
    from lgps_jax.labels import append_label, make_label

    scene = Path(args.scene)
    height, width = read_rgb(scene).shape[:2]  # the scene must exist and be an image
    grasp = list(args.grasp) + ([args.height] if len(args.grasp) == 4 else [])
    if len(grasp) != 5:
        raise CommandError(f"--grasp {args.grasp}: expected 4 or 5 numbers X Y THETA OPENING [HEIGHT]")
    label = make_label(scene.resolve(), grasp, args.positive, who=args.who)  # finite, opening and height > 0
    if not (0 <= grasp[0] < width and 0 <= grasp[1] < height):
        raise CommandError(f"--grasp centre ({grasp[0]}, {grasp[1]}) lies outside the {width}x{height} image {scene}")
    append_label(args.store, label)
    print(f"{args.store}: {'positive' if label.positive else 'negative'} label for {label.scene} at "
          f"x={label.grasp[0]:.1f} y={label.grasp[1]:.1f} theta={label.grasp[2]:.3f} opening={label.grasp[3]:.1f}")
    return 0


def cmd_fit(args) -> int:
    from lgps_jax import gp, implicit_negatives
    from lgps_jax.labels import labels_by_scene, read_labels
    from lgps_jax.select import DEFAULT_VAE, fit_model, load_encoder

    output_folder(Path(args.out).parent)
    vae = args.vae or DEFAULT_VAE
    labels = read_labels(args.store)
    if not labels:
        raise CommandError(f"label store {args.store} is empty; add labels with `lgps label` first")
    grouped = labels_by_scene(labels)
    scenes = [_read_scene(path, _depth_next_to(path), args.fill_depth_holes) for path in grouped]
    encoder = load_encoder(vae)
    config = gp.GPConfig(steps=args.steps, num_inducing=args.inducing, selection=args.selection)
    jitter = label_jitter.from_arguments(args)
    implicit, candidates = implicit_negatives.from_arguments(args), None
    if implicit is not None:
        from lgps_jax.candidates import generate

        candidates = []  # the generator runs only where a scene has enough positive labels to use it
        for scene, (path, (_, positive)) in zip(scenes, grouped.items()):
            if positive.sum() < implicit.min_positives:
                candidates.append(None)
                continue
            try:
                candidates.append(generate(scene.rgb, scene.depth, _candidate_config(args.backgrounds, Path(path)),
                                           seed=args.seed))
            except NoObjectError as e:
                raise CommandError(f"implicit negatives: no candidates on {path}: {e}; `--implicit-negatives 0` "
                                   "fits without them") from None
    model = fit_model(encoder, scenes, [g for g, _ in grouped.values()], [p for _, p in grouped.values()], config,
                      args.seed, jitter, implicit, candidates)
    n_pos = sum(label.positive for label in labels)
    save_model(args.out, model, vae, config, {"store": str(Path(args.store).resolve()), "scenes": len(scenes),
                                              "positives": n_pos, "negatives": len(labels) - n_pos,
                                              "label_jitter": dataclasses.asdict(jitter),
                                              "implicit_negatives": dataclasses.asdict(implicit) if implicit else None,
                                              "n_codes": len(labels) * jitter.codes_per_label})
    print(f"{args.out}: fitted on {_count(len(labels), 'label')} ({n_pos} positive) from {_count(len(scenes), 'scene')}")
    if n_pos == 0:
        print("no positive label: `lgps select` chooses a random candidate until the store has one "
              "(lgps_jax.gp.selection_key)", file=sys.stderr)
    return 0


def _depth_next_to(rgb_path: str) -> Path:
    """Cornell's naming: ``pcdXXXXr.png`` -> ``pcdXXXXd.tiff``; otherwise ``<stem>_depth.tiff``."""
    p = Path(rgb_path)
    candidate = p.with_name(p.name[:-5] + "d.tiff") if p.name.endswith("r.png") else p.with_name(p.stem + "_depth.tiff")
    if not candidate.is_file():
        raise DataError(f"{rgb_path}: no depth image found next to it (looked for {candidate})")
    return candidate


def cmd_select(args) -> int:
    from lgps_jax import gp
    from lgps_jax.select import select

    scene = _read_scene(args.image, args.depth, args.fill_depth_holes)
    out = Path(args.out) if args.out else Path(f"{scene.scene_id}_selection.png")
    output_folder(out.parent)
    model, meta = load_model(args.model, args.vae)
    generator = _candidate_config(args.backgrounds, scene.path)
    try:
        sel = select(scene, model, generator, seed=args.seed)
    except NoObjectError as e:
        raise CommandError(f"{scene.path}: {e}") from None
    x, y, theta, width, height = (float(v) for v in sel.grasp)
    chosen_by = gp.chosen_by(model.classifier, model.gp_config)
    result = {"image": str(args.image), "x": x, "y": y, "theta": theta, "opening": width, "height": height,
              "z": sel.z, "score": float(sel.scores[sel.index]), "candidate": sel.index,
              "n_candidates": int(len(sel.candidates)), "chosen_by": chosen_by,
              "backgrounds": generator.background_dir, "model": str(args.model)}
    _draw_selection(scene.rgb, sel, out)
    result["figure"] = str(out)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"grasp x={x:.1f} y={y:.1f} theta={theta:.3f} rad opening={width:.1f} px height={height:.0f} px "
              f"z={sel.z:.3f} (score {result['score']:.3f}, candidate {sel.index} of {len(sel.candidates)}, "
              f"{'at random: the model has no positive label' if chosen_by == 'random' else 'by ' + chosen_by}"
              f"{', MOG2 cue from ' + generator.background_dir if generator.background_dir else ''}); drawn in {out}")
    return 0


def _draw_selection(rgb, sel, out: Path) -> None:
    from lgps_jax.labeling import draw_grasps

    plt, fig = _figure(8, 6)
    ax = fig.add_subplot()
    ax.imshow(rgb)
    sc = ax.scatter(sel.candidates[:, 0], sel.candidates[:, 1], c=sel.scores, s=6, cmap="viridis", vmin=0, vmax=1)
    fig.colorbar(sc, ax=ax, label="P(expert chooses)")
    draw_grasps(ax, sel.grasp[None], color="lime", linewidth=2.5)
    ax.set_title(f"chosen grasp: score {sel.scores[sel.index]:.2f}")
    ax.axis("off")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100, bbox_inches="tight")
    plt.close(fig)


def cmd_candidates(args) -> int:
    from lgps_jax.candidates import generate
    from lgps_jax.patches import PatchConfig, extract_patches, make_image7

    if (args.rgb is None) != (args.depth is None):
        raise CommandError("--rgb and --depth go together; give both or neither")
    if args.rgb is not None:
        scene = _read_scene(args.rgb, args.depth, args.fill_depth_holes)
    else:
        scene = _cornell_scene(args.root, args.scene)
    out = Path(args.out) if args.out else Path(f"{scene.scene_id}_candidates.png")
    output_folder(out.parent)
    try:
        candidates = generate(scene.rgb, scene.depth, _candidate_config(args.backgrounds, scene.path), seed=args.seed)
    except NoObjectError as e:
        raise CommandError(f"{scene.path}: {e}") from None
    config = PatchConfig(size=args.patch_size, scale=args.scale)
    pick = np.linspace(0, len(candidates) - 1, min(args.patches, len(candidates))).round().astype(int)
    patches = np.asarray(extract_patches(make_image7(scene.rgb, scene.depth, config), candidates[pick], config))
    _draw_candidates(scene, candidates, pick, patches, out)
    print(f"{scene.scene_id}: {len(candidates)} candidates; {len(pick)} patches of {args.patch_size} px "
          f"(RGB / depth / normals) drawn in {out}")
    return 0


def _draw_candidates(scene, candidates, pick, patches, out: Path) -> None:
    from lgps_jax.labeling import as_grasps, draw_grasps

    n = len(pick)
    plt, fig = _figure(4 + 1.3 * n, 6)
    grid = fig.add_gridspec(3, n + 3)
    ax = fig.add_subplot(grid[:, :3])
    ax.imshow(scene.rgb)
    ax.scatter(candidates[:, 0], candidates[:, 1], s=3, c="yellow")
    draw_grasps(ax, as_grasps(candidates[pick], 40.0), color="lime")
    for j, i in enumerate(pick):
        ax.annotate(str(j), candidates[i, :2], color="white", fontsize=7)
    lo, hi = candidates[:, :2].min(0) - 60, candidates[:, :2].max(0) + 60  # zoom on the object
    ax.set_xlim(max(lo[0], 0), min(hi[0], scene.rgb.shape[1])), ax.set_ylim(min(hi[1], scene.rgb.shape[0]), max(lo[1], 0))
    ax.set_title(f"{scene.scene_id}: {len(candidates)} candidates")
    ax.axis("off")
    for j in range(n):
        p = patches[j]
        views = ((p[..., :3] + 1) / 2, p[..., 3], (p[..., 4:7] + 1) / 2)
        for row, (view, name) in enumerate(zip(views, ("RGB", "depth", "normals"))):
            a = fig.add_subplot(grid[row, 3 + j])
            a.imshow(np.clip(view, 0, 1) if view.ndim == 3 else view, cmap=None if view.ndim == 3 else "gray")
            a.set_xticks([]), a.set_yticks([])
            if j == 0:
                a.set_ylabel(name)
            if row == 0:
                a.set_title(str(j), fontsize=8)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90, bbox_inches="tight")
    plt.close(fig)


def cmd_sweep(args) -> int:
    # The experiments live beside the package in the checkout, not in the wheel.
    if (REPO / "experiments" / "cornell_sweep.py").is_file() and str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    try:
        from experiments import cornell_sweep
    except ImportError as e:
        print(f"lgps sweep: error: experiments.cornell_sweep is not importable ({e}); it ships with the "
              "repository, not the package: install the checkout with `pip install -e .`", file=sys.stderr)
        return 2
    from lgps_jax.stall import restart_on_cpu_stall

    with restart_on_cpu_stall():
        payload = cornell_sweep.main(args.rest, prog="lgps sweep")
    print(json.dumps({k: {b: round(v["mean"], 1) for b, v in per.items()} for k, per in payload.items()
                      if not k.startswith("_")}))
    return 0


def cmd_demo(args) -> int:
    try:
        from lgps_jax import demo
    except ModuleNotFoundError as e:
        if e.name != "lgps_jax.demo":
            raise
        print("lgps demo: error: the demo is not installed in this version (lgps_jax.demo is missing)", file=sys.stderr)
        return 2
    demo.main(args.rest)  # it prints and writes its own results
    return 0


# ----------------------------------------------------------------------------------------------- parser

def _add_fill_holes(p: argparse.ArgumentParser) -> None:
    p.add_argument("--fill-depth-holes", action="store_true",
                   help="inpaint the depth's holes (NaN, inf, zeros: what a sensor writes where it measured "
                        "nothing) instead of refusing them")


def build_parser() -> argparse.ArgumentParser:
    from lgps_jax import gp, implicit_negatives

    ap = argparse.ArgumentParser(prog="lgps", description="LGPS: learn a grasping expert's preferences from a "
                                 "handful of labels.", epilog="`lgps COMMAND --help` for each command.")
    ap.set_defaults(passthrough=False)
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("label", help="append a grasp label to a label store (JSON lines)",
                       description="Append one positive or negative grasp label to a label store (lgps_jax.labels).")
    p.add_argument("store", help="label store file (created if absent)")
    p.add_argument("--scene", required=True, help="the scene's RGB image (Cornell: pcdXXXXr.png)")
    p.add_argument("--grasp", required=True, type=float, nargs="+", metavar="V",
                   help="X Y THETA OPENING [HEIGHT]: pixels, radians")
    p.add_argument("--height", type=float, default=38.0, help="jaw height when --grasp gives 4 numbers (default 38)")
    sign = p.add_mutually_exclusive_group(required=True)
    sign.add_argument("--positive", action="store_true", help="the expert wants this grasp")
    sign.add_argument("--negative", action="store_true", help="the expert rejects this grasp")
    p.add_argument("--who", default="cli", help="who gives the label")
    p.set_defaults(run=cmd_label)

    p = sub.add_parser("fit", help="fit the preference GP from a label store and a VAE, save it",
                       description="Fit LGPS's classifier and opening regressor on every label of a store.")
    p.add_argument("store", help="label store file")
    p.add_argument("--vae", default=None, help="VAE checkpoint (default: the committed Cornell VAE, "
                   "lgps_jax/assets/vae_cornell.msgpack, as lgps_jax.select.load_encoder)")
    p.add_argument("--out", required=True, help="model file to write")
    p.add_argument("--steps", type=int, default=gp.GPConfig.steps, help="Adam steps of the GP fit (default %(default)s)")
    p.add_argument("--inducing", type=int, default=gp.GPConfig.num_inducing, help="inducing points (default %(default)s)")
    gp.add_selection_argument(p)  # stored with the model
    label_jitter.add_arguments(p)
    implicit_negatives.add_arguments(p)
    p.add_argument("--backgrounds", default=None,
                   help="empty-table images for the candidates of the implicit negatives (default as for `lgps select`)")
    _add_fill_holes(p)
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the fit's inducing-point order, of the label copies and of the implicit "
                        "negatives' candidates and draw (default %(default)s)")
    p.set_defaults(run=cmd_fit)

    p = sub.add_parser("select", help="choose and draw the grasp the expert would choose on a new scene",
                       description="Run the candidate generator and the fitted model on IMAGE + DEPTH.")
    p.add_argument("image", help="RGB image (PNG)")
    p.add_argument("depth", help="depth image (float TIFF, same size)")
    p.add_argument("--model", required=True, help="model file written by `lgps fit`")
    p.add_argument("--vae", default=None, help="VAE checkpoint (default: the one the model was fitted with)")
    p.add_argument("--out", default=None, help="PNG to draw the choice in (default: <image>_selection.png)")
    p.add_argument("--backgrounds", default=None,
                   help="folder of empty-table images, the MOG2 cue (default: ROOT/backgrounds when the image is "
                        "ROOT/NN/pcdXXXXr.png of a Cornell-layout folder that has them)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object (grasp, z, score, "
                   "candidate, n_candidates, chosen_by: the rule, or random without a positive label)")
    _add_fill_holes(p)
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the candidates' angle jitter and of tie-breaking (default %(default)s)")
    p.set_defaults(run=cmd_select)

    p = sub.add_parser("candidates", help="draw a scene's grasp candidates and a grid of their patches",
                       description="Run the candidate generator and patch extraction on a Cornell scene "
                       "(or --rgb/--depth files) and write a PNG.")
    p.add_argument("--root", default=str(default_root()), help="Cornell dataset folder (default: %(default)s)")
    p.add_argument("--scene", default="pcd0100", help="Cornell scene id (default: %(default)s)")
    p.add_argument("--rgb", default=None, help="RGB image instead of a Cornell scene")
    p.add_argument("--depth", default=None, help="depth TIFF going with --rgb")
    _add_fill_holes(p)
    p.add_argument("--backgrounds", default=None, help="folder of empty-table images (default: the scene's ROOT/backgrounds, if any)")
    p.add_argument("--patches", type=int, default=8, help="how many patches to show (default: %(default)s)")
    p.add_argument("--patch-size", type=int, default=64, help="patch side in pixels (default: %(default)s)")
    p.add_argument("--scale", type=float, default=2.0, help="image pixels per patch pixel (default: %(default)s)")
    p.add_argument("--out", default=None, help="PNG to write (default: <scene>_candidates.png)")
    p.add_argument("--seed", type=int, default=0, help="seed of the candidates' angle jitter (default %(default)s)")
    p.set_defaults(run=cmd_candidates)

    # These two hand every argument, --help included, to the parser of what they run.
    p = sub.add_parser("sweep", help="the label-budget sweep (experiments.cornell_sweep of an editable install)",
                       add_help=False)
    p.set_defaults(run=cmd_sweep, passthrough=True)
    p = sub.add_parser("demo", help="the hammer experiment in physics, end to end (lgps_jax.demo)", add_help=False)
    p.set_defaults(run=cmd_demo, passthrough=True)
    return ap


def main(argv: list[str] | None = None) -> int:
    """Runs one ``lgps`` command; returns its exit code (0 success, 1 bad input, 2 usage)."""
    import lgps_jax  # noqa: F401  (XLA flags before jax is imported by any command)

    parser = build_parser()
    args, rest = parser.parse_known_args(argv)
    if rest and not args.passthrough:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    args.rest = rest[1:] if rest[:1] == ["--"] else rest  # `lgps demo -- --tiny` as well as `lgps demo --tiny`
    try:
        return args.run(args)
    except (DataError, NoObjectError, CheckpointError, LabelStoreError, CommandError, ValueError, OSError) as e:
        print(f"lgps {args.command}: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
