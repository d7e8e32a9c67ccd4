"""``lgps demo``: the paper's hammer test in simulation, end to end.

One view of a hammer; the simulated expert's rule gives one positive label (the handle next to
the heavy head) and one negative (the far end of the handle). LGPS is fitted on those two labels,
then chooses a grasp on new views of the same hammer (new drops), and a Panda executes every
choice in physics (C MuJoCo on a CPU, MJX when a GPU is present). Writes a PNG of the views with
the chosen grasps coloured by outcome, optionally a video of one execution, and prints the table.

    lgps demo [--views 21] [--out DIR] [--vae PATH] [--backend auto|c|mjx] [--video] [--tiny]

``experiments/hammer.py`` runs the same trial with the shape-only choices beside LGPS.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import lgps_jax  # noqa: F401  (XLA flags before jax)
import lgps_jax.sim  # noqa: F401  (MUJOCO_GL before mujoco)  # isort: skip

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from scipy import ndimage

from lgps_jax import gp
from lgps_jax.candidates import CandidateConfig, NoObjectError
from lgps_jax.data.scene import Scene
from lgps_jax.geometry import grasp_to_rect
from lgps_jax.label_jitter import LabelJitter
from lgps_jax.outputs import output_folder
from lgps_jax.patches import PatchConfig
from lgps_jax.select import DEFAULT_VAE, Encoder, fit_model, grasp_height, load_encoder, select
from lgps_jax.sim.dataset import DatasetConfig, SimView, make_view
from lgps_jax.sim.execute import execute_c, execute_mjx
from lgps_jax.sim.grasps import image_to_world
from lgps_jax.sim.objects import make_object
from lgps_jax.sim.outcome import Outcome, OutcomeConfig
from lgps_jax.sim.plan import PlanConfig, batch_planner, make_planner
from lgps_jax.sim.rollout import make_rollout_mjx, rollout_c
from lgps_jax.sim.rules import rule_for
from lgps_jax.sim.scene import SimScene, build_scene, reset_data
from lgps_jax.vae import VAEConfig, init_vae

ASSETS = Path(__file__).resolve().parent / "assets"
SIM_VAE = ASSETS / "vae_sim.msgpack"
METHODS = ("LGPS", "random", "first")

# The Cornell-tuned generator segments the simulated renders as they are (mean IoU 0.91 against
# the part masks over the 91-scene dataset, experiments/sim_sweep.py), so the sim uses its defaults.
SIM_CANDIDATES = CandidateConfig()


@dataclasses.dataclass(frozen=True)
class DemoConfig:
    """The hammer trial.

    Attributes:
      category, variant: the object (``lgps_jax.sim.make_object``).
      seed: the labelled view is drop ``k = 0``, new views are ``k = 1..views``, each seeded by ``(seed, k)``.
      views: new views to select on.
      part_tolerance: a grasp centre counts as on a part when that part's mask is within this
        many pixels; edge candidates sit on the object's outline by construction.
      dataset: the work cell, the drop and the expert's labels.
      plan, outcome: grasp execution and its success criteria.
      candidates: the candidate generator.
      gp: the preference GP. Its kernel stays at the heuristic start (``hyperparameters="fixed"``):
        with two labels the ELBO-fitted kernel is a fit to two points; over 5 hammer trials
        (``python -m experiments.hammer``, labels alone, CPU VAE) it chose the preferred part in
        12.6 of 21 views on average, the fixed kernel in 16.6
        (``experiments/results/cpu_vae/hammer_shared.json``, ``hammer_plain.json``).
      label_jitter: the two labels' training copies (``fit_model``'s ``jitter``; the default's
        4 jittered copies and half turns took the same test to 20.8, ``cpu_vae/hammer.json``).
    """

    category: str = "hammer"
    variant: int = 0
    seed: int = 0
    views: int = 21
    part_tolerance: float = 3.0
    dataset: DatasetConfig = DatasetConfig()
    plan: PlanConfig = PlanConfig()
    outcome: OutcomeConfig = OutcomeConfig()
    candidates: CandidateConfig = SIM_CANDIDATES
    gp: gp.GPConfig = gp.GPConfig(hyperparameters="fixed")
    label_jitter: LabelJitter = LabelJitter()


@dataclasses.dataclass(frozen=True, eq=False)
class ViewResult:
    """One new view and what each method chose on it.

    Attributes:
      view: the rendered, rule-labelled view.
      grasps: method -> ``(5,)`` image grasp (NaN when the generator found nothing).
      parts: method -> index of the part under the grasp centre (-1: none).
      preferred: method -> the part is one the rule allows.
      outcome: method -> ``Outcome`` fields of that grasp's execution, as floats / bools.
      n_candidates: the generator's candidate count.
    """

    view: SimView
    grasps: dict
    parts: dict
    preferred: dict
    outcome: dict
    n_candidates: int


@dataclasses.dataclass(frozen=True, eq=False)
class Trial:
    """A labelled view, its two labels, the new views' results, and timings (s)."""

    scene: SimScene
    label_view: SimView
    labels: np.ndarray
    results: list
    seconds: dict
    backend: str


def tiny_encoder(seed: int = 0) -> Encoder:
    """An untrained 16-px VAE encoder (tests and ``--tiny``): the whole pipeline at a fraction of the cost."""
    vae_config = VAEConfig(patch_size=16, widths=(8, 16), hidden=32, latent_dim=4)
    return Encoder(params=init_vae(vae_config, seed)[1], vae_config=vae_config,
                   patch_config=PatchConfig(size=16, scale=8.0))


def default_vae() -> Path:
    """The VAE trained on simulated patches when it exists, else the committed Cornell one."""
    return SIM_VAE if SIM_VAE.exists() else DEFAULT_VAE


def for_camera(encoder: Encoder, camera) -> Encoder:
    """``encoder`` with its normals' pixel size set to the sim camera's (metres per pixel at the table).

    Simulated depth is in metres 0.65 m below a 615 px focal length: ~1.06 mm per pixel, not
    Cornell's 2.3 (``PatchConfig.pixel_size``); the normals' slopes follow from it.
    """
    return Encoder(params=encoder.params, vae_config=encoder.vae_config,
                   patch_config=dataclasses.replace(encoder.patch_config, pixel_size=camera.table_pixel_size))


def view_seed(seed: int, k: int) -> int:
    """Drop seed of view ``k`` (0 = the labelled one)."""
    return int(np.random.SeedSequence([seed, k]).generate_state(1)[0])


def to_scene(view: SimView, scene_id: str, object_id: int = 0) -> Scene:
    """A :class:`SimView` as the ``Scene`` LGPS reads (labels as rectangles)."""
    return Scene(scene_id=scene_id, object_id=object_id, rgb=view.frame.rgb, depth=view.frame.depth,
                 positive_rects=grasp_to_rect(view.positives.astype(np.float64)).astype(np.float32),
                 negative_rects=grasp_to_rect(view.negatives.astype(np.float64)).astype(np.float32))


def rest_data(scene: SimScene, view: SimView) -> mujoco.MjData:
    """The view's settled state (object at its resting pose, arm at home, all at rest)."""
    return reset_data(scene, view.object_pose)


def touches(parts_image: np.ndarray, grasps: np.ndarray, part_indices) -> np.ndarray:
    """Whether each grasp's rectangle ``grasps (N, 5)`` covers any pixel of the given parts ``(H, W)``."""
    import cv2

    wanted = np.isin(np.asarray(parts_image), list(part_indices))
    out = np.zeros(len(grasps), bool)
    for i, rect in enumerate(np.rint(grasp_to_rect(np.asarray(grasps, np.float64))).astype(np.int32)):
        footprint = np.zeros(wanted.shape, np.uint8)
        cv2.fillPoly(footprint, [rect], 1)
        out[i] = bool((wanted & footprint.astype(bool)).any())
    return out


def expert_pair(scene: SimScene, view: SimView) -> tuple[np.ndarray, np.ndarray]:
    """The two labels the demo gives: (grasps ``(2, 5)``, is_positive ``(2,)``).

    Of the rule's labels on ``view``: the positive nearest the object's centre of mass in the image
    (a hammer's: the handle next to its head) among those whose jaws clear every part to avoid
    (the label right at the head would put a finger on it), and the negative farthest from the
    centre of mass (the handle's far end).
    """
    if len(view.positives) == 0 or len(view.negatives) == 0:
        raise ValueError(f"object {scene.obj.name!r}, drop seed {view.seed}: {len(view.positives)} positive and "
                         f"{len(view.negatives)} negative labels; expected at least one of each")
    com_world = rest_data(scene, view).xipos[scene.object_body]
    com = np.asarray(lgps_jax.sim.project(scene.camera, jnp.asarray(com_world))[0])
    avoid = [scene.obj.part_index(n) for n in rule_for(scene.obj).avoid]
    clear = ~touches(view.frame.parts, view.positives, avoid)
    distance = np.linalg.norm(view.positives[:, :2] - com, axis=1)
    pos = view.positives[np.argmin(np.where(clear, distance, np.inf) if clear.any() else distance)]
    neg = view.negatives[np.argmax(np.linalg.norm(view.negatives[:, :2] - com, axis=1))]
    return np.stack([pos, neg]).astype(np.float32), np.array([True, False])


def parts_at(parts_image: np.ndarray, xy: np.ndarray, tolerance: float) -> np.ndarray:
    """Part index ``(N,)`` nearest each point ``xy (N, 2)`` within ``tolerance`` px of ``parts_image (H, W)``; -1 if none."""
    parts_image = np.asarray(parts_image)
    xy = np.asarray(xy, float).reshape(-1, 2)
    if parts_image.ndim != 2 or not (parts_image >= 0).any():
        raise ValueError(f"part image of shape {parts_image.shape} with no part pixel; expected (H, W) showing the object")
    distance, (rows, cols) = ndimage.distance_transform_edt(parts_image < 0, return_indices=True)
    h, w = parts_image.shape
    finite = np.isfinite(xy).all(axis=1)
    c = np.clip(np.rint(np.where(finite[:, None], xy, 0)).astype(int), 0, [w - 1, h - 1])
    inside = finite & (xy[:, 0] > -0.5) & (xy[:, 0] < w - 0.5) & (xy[:, 1] > -0.5) & (xy[:, 1] < h - 0.5)
    near = distance[c[:, 1], c[:, 0]] <= tolerance
    found = parts_image[rows[c[:, 1], c[:, 0]], cols[c[:, 1], c[:, 0]]]
    return np.where(inside & near, found, -1).astype(int)


def allowed(obj, part_index: np.ndarray) -> np.ndarray:
    """Whether each part index ``(N,)`` (-1 = none) is one the object's rule says to grasp."""
    ok = np.array([name in rule_for(obj).grasp for name in obj.part_names] + [False])
    return ok[np.asarray(part_index)]


def make_executor(scene: SimScene, batch: int, plan_config: PlanConfig, outcome_config: OutcomeConfig,
                  backend: str):
    """``run(scene, data0, grasps (batch, 5), depth (H, W)) -> (Outcome, controls (batch, T, nu))``.

    Planning compiles once for ``scene``'s arm and serves every scene with the same robot (other
    objects); the MJX back end is built for ``scene``'s model and runs only that one. The grasp height is ``lgps_jax.select.grasp_height`` (nearest surface under the opening) for
    every method alike; NaN grasps (no candidate) are replaced by a grasp beside the object, a sure miss.
    """
    if backend not in ("c", "mjx"):
        raise ValueError(f"physics back end {backend!r}; expected 'c' or 'mjx'")
    planner = make_planner(scene, plan_config)
    plan = batch_planner(planner)
    heights = jax.jit(jax.vmap(grasp_height, in_axes=(None, 0)))
    mjx_run = make_rollout_mjx(scene.model) if backend == "mjx" else None

    def run(on: SimScene, data0, grasps, depth):
        if backend == "mjx" and on is not scene:
            raise ValueError(f"the MJX executor was built for {scene.obj.name!r}; got a scene of {on.obj.name!r}")
        grasps = np.asarray(grasps, np.float32).reshape(batch, 5)
        # a corner of the image is the table, away from the object (the drop keeps it central)
        grasps = np.where(np.isfinite(grasps).all(axis=1, keepdims=True), grasps, [[20.0, 20.0, 0.0, 40.0, 20.0]])
        z = heights(jnp.asarray(depth, jnp.float32), jnp.asarray(grasps))
        controls = np.asarray(plan(image_to_world(on.camera, grasps, z)))
        if backend == "c":
            return execute_c(on, planner, data0, controls, outcome_config), controls
        return execute_mjx(mjx_run, on, planner, data0, controls, outcome_config), controls

    return run


def auto_backend() -> str:
    """``"mjx"`` on a GPU, where MJX's batched steps pay, else ``"c"`` (C MuJoCo)."""
    return "mjx" if jax.default_backend() == "gpu" else "c"


def run_trial(encoder: Encoder, config: DemoConfig = DemoConfig(), methods=("LGPS",), backend: str = "c",
              menagerie_root=None, progress=None, log=print) -> Trial:
    """Labels one view by the rule, fits LGPS, chooses with each of ``methods`` on new views, executes.

    ``methods``: any of ``METHODS``. ``random`` and ``first`` are shape-only: a uniformly random
    candidate, and the generator's first; they get LGPS's opening on the same view, so only
    where they grasp differs. ``progress`` wraps the view iterator (e.g. ``tqdm.tqdm``).
    """
    unknown = set(methods) - set(METHODS)
    if unknown or not methods:
        raise ValueError(f"methods {methods}; expected a non-empty subset of {METHODS}")
    t0 = time.perf_counter()
    obj = make_object(config.category, config.variant)
    scene = build_scene(obj, config.dataset.scene, menagerie_root)
    encoder = for_camera(encoder, scene.camera)
    label_view = make_view(scene, view_seed(config.seed, 0), config.dataset)
    labels, is_positive = expert_pair(scene, label_view)
    rule = rule_for(obj)
    label_parts = parts_at(label_view.frame.parts, labels[:, :2], config.part_tolerance)
    log(f"expert's rule for {obj.name}: grasp {list(rule.grasp)}, avoid {list(rule.avoid)}; it labels view 0 "
        f"(drop seed {label_view.seed}) with {len(label_view.positives)} positives and {len(label_view.negatives)} "
        f"negatives; the demo keeps the positive nearest the centre of mass (on "
        f"{obj.part_names[label_parts[0]]!r}) and the negative farthest from it (on {obj.part_names[label_parts[1]]!r})")
    model = fit_model(encoder, [to_scene(label_view, "view00")], [labels], [is_positive], config.gp, config.seed,
                      config.label_jitter)
    execute = make_executor(scene, len(methods), config.plan, config.outcome, backend)
    seconds = {"setup": time.perf_counter() - t0, "select": 0.0, "physics": 0.0, "render": 0.0}
    results = []
    ks = list(range(1, config.views + 1))
    for k in progress(ks) if progress else ks:
        t = time.perf_counter()
        view = make_view(scene, view_seed(config.seed, k), config.dataset)
        seconds["render"] += time.perf_counter() - t
        t = time.perf_counter()
        grasps, n = choose(model, view, config, methods, seed=k)
        seconds["select"] += time.perf_counter() - t
        t = time.perf_counter()
        outcome, _ = execute(scene, rest_data(scene, view), np.stack([grasps[m] for m in methods]), view.frame.depth)
        outcome = jax.tree.map(np.asarray, outcome)
        seconds["physics"] += time.perf_counter() - t
        part = {m: int(p) for m, p in zip(methods, parts_at(view.frame.parts, np.stack([grasps[m][:2] for m in methods]),
                                                            config.part_tolerance))}
        per = {m: {f.name: getattr(outcome, f.name)[i].item() for f in dataclasses.fields(Outcome)}
               for i, m in enumerate(methods)}
        results.append(ViewResult(view=view, grasps=grasps, parts=part,
                                  preferred={m: bool(allowed(obj, np.array([part[m]]))[0]) for m in methods},
                                  outcome=per, n_candidates=n))
    seconds["total"] = time.perf_counter() - t0
    return Trial(scene=scene, label_view=label_view, labels=labels, results=results, seconds=seconds, backend=backend)


def choose(model, view: SimView, config: DemoConfig, methods, seed: int) -> tuple[dict, int]:
    """Each method's image grasp ``(5,)`` on ``view`` (NaN when no candidate), and the candidate count."""
    try:
        sel = select(to_scene(view, f"drop{view.seed}"), model, config.candidates, seed=seed)
    except NoObjectError:
        return {m: np.full(5, np.nan, np.float32) for m in methods}, 0
    candidates, grasp, n = sel.candidates, sel.grasp, len(sel.candidates)
    rng = np.random.default_rng(seed)
    out = {"LGPS": grasp,
           "random": np.concatenate([candidates[rng.integers(n)], grasp[3:]]),
           "first": np.concatenate([candidates[0], grasp[3:]])}
    return {m: out[m].astype(np.float32) for m in methods}, n


# ------------------------------------------------------------------------------------------------
# Output: table, PNG, video.

def summary(trial: Trial, methods) -> dict:
    """Counts per method: views, preferred (centre on an allowed part), lifted, both."""
    out = {}
    for m in methods:
        pref = [r.preferred[m] for r in trial.results]
        lift = [bool(r.outcome[m]["success"]) for r in trial.results]
        out[m] = {"views": len(trial.results), "preferred": int(sum(pref)), "lifted": int(sum(lift)),
                  "preferred_and_lifted": int(sum(p and s for p, s in zip(pref, lift))),
                  "mean_max_tilt_lifted": float(np.mean([r.outcome[m]["max_tilt"] for r in trial.results
                                                         if r.outcome[m]["success"]] or [np.nan]))}
    return out


def table(trial: Trial, methods) -> str:
    """The trial as a text table: one row per view, per method the part chosen, preferred, lifted, tilt."""
    names = trial.scene.obj.part_names
    head = f"{'view':>4} {'seed':>10} {'cands':>5} | " + " | ".join(f"{m + ' part':>18} {'pref':>4} {'lift':>4} {'tilt':>5}"
                                                                   for m in methods)
    rows = [head, "-" * len(head)]
    for k, r in enumerate(trial.results, 1):
        cells = []
        for m in methods:
            part = names[r.parts[m]] if r.parts[m] >= 0 else "-"
            o = r.outcome[m]
            cells.append(f"{part:>18} {'yes' if r.preferred[m] else 'no':>4} {'yes' if o['success'] else 'no':>4} "
                         f"{o['max_tilt']:5.2f}")
        rows.append(f"{k:>4} {r.view.seed:>10} {r.n_candidates:>5} | " + " | ".join(cells))
    s = summary(trial, methods)
    rows.append("-" * len(head))
    rows += [f"{m}: preferred {v['preferred']}/{v['views']}, lifted {v['lifted']}/{v['views']}, both "
             f"{v['preferred_and_lifted']}/{v['views']}" for m, v in s.items()]
    return "\n".join(rows)


_COLOURS = {(True, True): (0, 170, 0), (True, False): (230, 150, 0), (False, True): (200, 0, 200),
            (False, False): (220, 0, 0)}  # RGB by (preferred, lifted)


def draw_grasp(image: np.ndarray, grasp: np.ndarray, colour, thickness: int = 2) -> None:
    """Draws one grasp rectangle on ``image (H, W, 3)`` uint8 in place; jaw sides thicker."""
    import cv2

    if not np.isfinite(grasp).all():
        return
    corners = np.rint(grasp_to_rect(np.asarray(grasp, np.float64))).astype(np.int32)
    cv2.polylines(image, [corners], True, colour, thickness)


def contact_sheet(trial: Trial, method: str, path: Path, columns: int = 7, crop: int = 200) -> None:
    """PNG: the labelled view (green +, red -) then every new view with ``method``'s grasp coloured by outcome."""
    import cv2

    cam = trial.scene.camera
    tiles = []

    def tile(rgb, grasps_colours, title):
        im = np.ascontiguousarray(rgb.copy())
        for g, c in grasps_colours:
            draw_grasp(im, g, c)
        cx, cy = int(cam.cx), int(cam.cy)
        im = im[max(cy - crop, 0): cy + crop, max(cx - crop, 0): cx + crop].copy()
        cv2.putText(im, title, (6, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2)
        return im

    tiles.append(tile(trial.label_view.frame.rgb, [(trial.labels[0], (0, 170, 0)), (trial.labels[1], (220, 0, 0))],
                      "labels"))
    for k, r in enumerate(trial.results, 1):
        key = (r.preferred[method], bool(r.outcome[method]["success"]))
        tiles.append(tile(r.view.frame.rgb, [(r.grasps[method], _COLOURS[key])], f"{k}"))
    tiles += [np.full_like(tiles[0], 255)] * (-len(tiles) % columns)
    sheet = np.vstack([np.hstack(tiles[i: i + columns]) for i in range(0, len(tiles), columns)])
    legend = np.full((28, sheet.shape[1], 3), 255, np.uint8)
    x = 6
    for (pref, lift), c in _COLOURS.items():
        text = f"{'preferred' if pref else 'not preferred'}, {'lifted' if lift else 'dropped'}"
        cv2.rectangle(legend, (x, 8), (x + 14, 22), c, -1)
        cv2.putText(legend, text, (x + 18, 21), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1)
        x += 30 + 9 * len(text)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), np.vstack([legend, sheet])[..., ::-1]):
        raise OSError(f"{path}: could not be written")


def write_video(scene: SimScene, data0: mujoco.MjData, controls: np.ndarray, path: Path, every: int = 8,
                size=(480, 640)) -> int:
    """MP4 of one execution ``controls (T, nu)`` from ``data0`` seen from the side, robot shown; returns frames.

    One frame every ``every`` steps, played in real time; shadows and reflections off (3x faster in
    software rendering: ~55 ms a frame on a 2-core CPU).
    """
    import cv2

    qpos = rollout_c(scene.model, data0, np.asarray(controls)[None])[0]
    data = mujoco.MjData(scene.model)
    camera = mujoco.MjvCamera()
    camera.lookat[:] = data0.xpos[scene.object_body] + [0.0, 0.0, 0.08]
    camera.distance, camera.azimuth, camera.elevation = 0.9, 140.0, -25.0
    fps = max(1, int(round(1 / (scene.model.opt.timestep * every))))
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (size[1], size[0]))
    if not writer.isOpened():
        raise OSError(f"{path}: OpenCV could not open an mp4v video writer")
    n = 0
    with mujoco.Renderer(scene.model, height=size[0], width=size[1]) as renderer:
        for q in qpos[::every]:
            data.qpos[:] = q
            mujoco.mj_forward(scene.model, data)
            renderer.update_scene(data, camera=camera)
            for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
                renderer.scene.flags[flag] = 0
            writer.write(renderer.render()[..., ::-1])
            n += 1
    writer.release()
    return n


def parse_args(argv=None):
    """The options of ``lgps demo``."""
    ap = argparse.ArgumentParser(prog="lgps demo", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--views", type=int, default=DemoConfig.views, help="new views of the hammer to select on")
    ap.add_argument("--out", type=Path, default=Path("lgps_demo"), help="folder for the PNG, JSON and video")
    ap.add_argument("--vae", type=Path, default=None,
                    help=f"trained VAE (default: {SIM_VAE.name} if present, else {DEFAULT_VAE.name})")
    ap.add_argument("--backend", choices=("auto", "c", "mjx"), default="auto",
                    help="physics: auto = MJX on a GPU, C MuJoCo otherwise")
    ap.add_argument("--video", action="store_true", help="also write an MP4 of the first view's execution")
    ap.add_argument("--tiny", action="store_true", help="untrained 16-px encoder, short GP fit (smoke test)")
    ap.add_argument("--seed", type=int, default=DemoConfig.seed)
    ap.add_argument("--menagerie-root", type=Path, default=None)
    args = ap.parse_args(argv)
    if args.views < 1:
        ap.error(f"--views {args.views}: expected at least 1")
    return args


def main(argv=None) -> dict:
    """The ``lgps demo`` command; returns the summary it writes to ``OUT/demo.json``."""
    import tqdm

    args = parse_args(argv)
    out = output_folder(args.out)
    if args.tiny:
        encoder, vae = tiny_encoder(), "tiny (untrained)"
        config = DemoConfig(views=args.views, seed=args.seed, gp=dataclasses.replace(DemoConfig.gp, steps=50))
    else:
        path = args.vae or default_vae()
        if not Path(path).exists():
            raise SystemExit(f"lgps demo: VAE {path} not found; pass --vae PATH to a trained VAE "
                             "(experiments/train_vae.py writes one), or --tiny for an untrained smoke test")
        encoder, vae = load_encoder(path), str(path)
        config = DemoConfig(views=args.views, seed=args.seed)
    backend = auto_backend() if args.backend == "auto" else args.backend
    print(f"lgps demo: {args.views} new views of {config.category}_{config.variant}, VAE {vae}, physics "
          f"{'MJX' if backend == 'mjx' else 'C MuJoCo'} on {jax.default_backend()}")
    trial = run_trial(encoder, config, ("LGPS",), backend, args.menagerie_root,
                      progress=lambda xs: tqdm.tqdm(xs, desc="views", unit="view"))
    print(table(trial, ("LGPS",)))
    contact_sheet(trial, "LGPS", out / "demo.png")
    result = {**summary(trial, ("LGPS",))["LGPS"], "vae": vae, "backend": backend, "seconds": trial.seconds,
              "views_detail": [{"seed": r.view.seed, "part": r.parts["LGPS"], "preferred": r.preferred["LGPS"],
                                "grasp": r.grasps["LGPS"].tolist(), **r.outcome["LGPS"]} for r in trial.results]}
    if args.video:
        first = trial.results[0]
        execute = make_executor(trial.scene, 1, config.plan, config.outcome, "c")
        _, controls = execute(trial.scene, rest_data(trial.scene, first.view), first.grasps["LGPS"][None], first.view.frame.depth)
        result["video_frames"] = write_video(trial.scene, rest_data(trial.scene, first.view), controls[0],
                                             out / "demo.mp4")
    (out / "demo.json").write_text(json.dumps(result, indent=1))
    print(f"wrote {out / 'demo.png'}" + (f", {out / 'demo.mp4'}" if args.video else "") + f", {out / 'demo.json'} "
          f"in {trial.seconds['total']:.0f} s")
    return result


if __name__ == "__main__":
    main()
