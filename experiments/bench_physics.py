"""Grasps checked per second: MJX (jit + scan + vmap, the GPU path) vs C MuJoCo's rollout (CPU threads).

    python -m experiments.bench_physics [--backend both|mjx|c] [--batch 256] [--steps 0] [--object hammer_0]

One hammer scene, ``--batch`` top-down grasps spread over all its parts (the expert's positives and
negatives, jittered), planned once, executed on each back end from the same settled state with the
same controls. MJX compile time is measured apart and excluded from its rate. ``--steps N`` cuts the
plan to its first N steps (for a CPU smoke run; 0 = the whole 4.4 s plan). Prints and saves
bench_physics_<backend>.json and .png, with the machine, in ``--out`` (experiments/results/). On the
GPU machine: ``python -m experiments.pack_device --physics``, then ``JOB=bench-physics`` in
experiments/device_job.sh.
Target on one GPU: 256 grasps in < 5 s with MJX.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import lgps_jax  # noqa: F401  (before jax)
import lgps_jax.sim  # noqa: F401  (before mujoco)

import jax
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lgps_jax.sim.drop import drop_object  # noqa: E402
from lgps_jax.sim.grasps import image_to_world  # noqa: E402
from lgps_jax.sim.objects import make_object  # noqa: E402
from lgps_jax.sim.outcome import evaluate  # noqa: E402
from lgps_jax.sim.plan import batch_planner, make_planner  # noqa: E402
from lgps_jax.sim.rollout import make_rollout_mjx, rollout_c, rollout_mjx  # noqa: E402
from lgps_jax.sim.rules import extent, part_grasps  # noqa: E402
from lgps_jax.sim.scene import build_scene  # noqa: E402

from experiments._common import bad_input_exits, machine_info, output_folder  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def bench_grasps(scene, data, batch: int, seed: int = 0):
    """``batch`` image grasps ``(B, 5)`` over all parts and the depth ``(B,)`` of each part's top.

    From the expert's label geometry, without rendering (so no GL is needed), jittered past the first round.
    """
    grasps, depths = [], []
    for i, part in enumerate(scene.obj.parts):
        pos = data.geom_xpos[scene.visual_geoms[i]]
        rot = data.geom_xmat[scene.visual_geoms[i]].reshape(3, 3)
        g, _ = part_grasps(scene.camera, part.shape, part.size, pos, rot)
        top = pos[2] + extent(part.shape, part.size, rot, np.array([[0.0, 0.0, 1.0]]))[0] / 2
        grasps.append(g)
        depths.append(np.full(len(g), scene.camera.position[2] - top))
    grasps, depths = np.concatenate(grasps), np.concatenate(depths)
    pick = np.arange(batch) % len(grasps)
    jitter = np.random.default_rng(seed).normal(size=(batch, 5)) * [2.0, 2.0, 0.1, 0.0, 0.0]
    return grasps[pick] + jitter * (np.arange(batch) >= len(grasps))[:, None], depths[pick]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--backend", choices=("both", "mjx", "c"), default="both")
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--steps", type=int, default=0)
    parser.add_argument("--object", default="hammer_0")
    parser.add_argument("--menagerie-root", type=Path, default=None)
    parser.add_argument("--out", type=Path, default=RESULTS, help="folder of bench_physics_<backend>.json and .png")
    args = parser.parse_args()
    output_folder(args.out)

    category, variant = args.object.rsplit("_", 1)
    scene = build_scene(make_object(category, int(variant)), menagerie_root=args.menagerie_root)
    data0 = drop_object(scene, seed=0)
    planner = make_planner(scene)
    image, depth = bench_grasps(scene, data0, args.batch)
    grasps = image_to_world(scene.camera, image, depth)
    plan = batch_planner(planner)
    t = time.perf_counter()
    controls = np.asarray(jax.block_until_ready(plan(grasps)))
    plan_compile_s = time.perf_counter() - t
    t = time.perf_counter()
    controls = np.asarray(jax.block_until_ready(plan(grasps)))
    plan_s = time.perf_counter() - t
    if args.steps:
        controls = controls[:, : args.steps]
    n_steps = controls.shape[1]
    full_plan = n_steps >= planner.n_steps
    result = {"object": args.object, "batch": args.batch, "steps_per_grasp": n_steps, "full_plan": full_plan,
              "timestep_s": planner.timestep, "plan_compile_s": plan_compile_s, "plan_s": plan_s,
              "machine": machine_info()}

    outcomes = {}
    if args.backend in ("both", "c"):
        rollout_c(scene.model, data0, controls[:2, :10])  # warm the thread pool
        t = time.perf_counter()
        q_c = rollout_c(scene.model, data0, controls)
        s = time.perf_counter() - t
        result["c"] = {"seconds": s, "grasps_per_s": args.batch / s, "us_per_step": s / (args.batch * n_steps) * 1e6,
                       "nthread": os.cpu_count()}
        outcomes["c"] = q_c
    if args.backend in ("both", "mjx"):
        run = make_rollout_mjx(scene.model)
        t = time.perf_counter()
        jax.block_until_ready(rollout_mjx(run, data0, controls))
        compile_s = time.perf_counter() - t
        t = time.perf_counter()
        q_mjx = jax.block_until_ready(rollout_mjx(run, data0, controls))
        s = time.perf_counter() - t
        result["mjx"] = {"seconds": s, "compile_and_first_run_s": compile_s, "grasps_per_s": args.batch / s,
                         "us_per_env_step": s / (args.batch * n_steps) * 1e6, "device": str(jax.devices()[0])}
        outcomes["mjx"] = np.asarray(q_mjx)
    if full_plan:
        for name, q in outcomes.items():
            o = evaluate(scene, data0.qpos, q, planner.lift_step)
            result[name]["success_rate"] = float(np.mean(o.success))
    if "c" in result and "mjx" in result:
        result["mjx_over_c_speed"] = result["mjx"]["grasps_per_s"] / result["c"]["grasps_per_s"]
        a, b = outcomes["c"], outcomes["mjx"]
        result["max_abs_qpos_diff_arm"] = float(np.abs(a[..., scene.arm_qpos] - b[..., scene.arm_qpos]).max())
        if full_plan:
            sa = evaluate(scene, data0.qpos, a, planner.lift_step).success
            sb = evaluate(scene, data0.qpos, b, planner.lift_step).success
            result["outcome_agreement"] = float(np.mean(np.asarray(sa) == np.asarray(sb)))
    print(json.dumps(result, indent=1))
    stem = args.out / f"bench_physics_{args.backend}"
    stem.with_suffix(".json").write_text(json.dumps(result, indent=1))
    names = [n for n in ("c", "mjx") if n in result]
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.bar(names, [result[n]["grasps_per_s"] for n in names], color=["tab:blue", "tab:orange"][: len(names)])
    ax.set_ylabel("grasps checked per second")
    ax.set_title(f"{args.batch} grasps x {n_steps} steps\n{result['machine']['devices'][0]}", fontsize=8)
    fig.tight_layout()
    fig.savefig(stem.with_suffix(".png"), dpi=120)


if __name__ == "__main__":
    with bad_input_exits():
        main()
