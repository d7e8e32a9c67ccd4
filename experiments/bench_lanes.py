"""Training throughput of N side-by-side processes ("lanes") on one device, against one process.

    python -m experiments.bench_lanes --arch ggcnn,grconvnet --lanes 1,2,4 --steps 1000     # GPU
    python -m experiments.bench_lanes --tiny --lanes 1,2 --steps 20                          # CPU smoke run

Why: a GG-CNN / GR-ConvNet training step is one jitted call of a few milliseconds, dispatched from
Python; whether several processes can share a GPU (``experiments/baselines_gpu_lanes.sh``) depends on
how much of that time the device sits idle, which only a measurement tells. Each lane trains one
network (the sweep's configuration, 480x640 scenes, batch 8) for ``--steps`` steps after a compile
warm-up; the lanes wait for each other before the timed part, so their steps overlap. The aggregate
(summed steps per second of all lanes) over the one-lane figure is the gain; the per-lane figure
says how much slower a single job becomes.

Writes ``--out`` (JSON) and prints one line per (arch, lanes).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from experiments._common import REPO, bad_input_exits, machine_info, output_folder


def worker(arch: str, steps: int, tiny: bool, barrier: Path, lanes: int) -> dict:
    """Trains one run for ``steps`` steps after a warm-up; ``{"steps_per_s", "compile_s"}``."""
    import lgps_jax  # noqa: F401  (XLA flags before jax)
    import jax
    import jax.numpy as jnp
    import numpy as np

    from lgps_jax.baselines import BaselineConfig
    from lgps_jax.baselines.train import Targets, train

    size = {"input_size": 96} if tiny else {}
    small = {"channels": 8, "n_residual": 1} if tiny and arch == "grconvnet" else {}
    make = BaselineConfig.ggcnn if arch == "ggcnn" else BaselineConfig.grconvnet
    rng = np.random.default_rng(0)
    shape = (120, 160) if tiny else (480, 640)
    images = np.concatenate([rng.uniform(0, 255, (6, *shape, 3)), rng.uniform(0.5, 0.7, (6, *shape, 1))],
                            -1).astype(np.float32)
    grasps = np.tile(np.array([shape[1] / 2, shape[0] / 2, 0.3, 40.0, 20.0], np.float32), (1, 6, 1, 1))
    targets = Targets(jnp.arange(6, dtype=jnp.int32)[None], jnp.asarray(grasps), jnp.ones((1, 6, 1), bool))

    def run(n):
        config = make(steps=n, eval_every=min(n, 100), patience=10**6, **size, **small)
        start = time.perf_counter()
        trained = train(config, images, targets, targets, jax.random.key(0))
        jax.block_until_ready(trained.params)
        return time.perf_counter() - start

    compile_s = run(min(steps, 100))
    (barrier / f"{os.getpid()}").touch()
    while len(list(barrier.iterdir())) < lanes:
        time.sleep(0.05)
    seconds = run(steps)
    return {"steps_per_s": steps / seconds, "compile_s": compile_s}


def measure(arch: str, lanes: int, steps: int, tiny: bool) -> list[dict]:
    """Starts ``lanes`` worker processes at once; their results, one per lane."""
    with tempfile.TemporaryDirectory() as barrier:
        cmd = [sys.executable, "-m", "experiments.bench_lanes", "--worker", arch, "--steps", str(steps),
               "--barrier", barrier, "--lanes", str(lanes)] + (["--tiny"] if tiny else [])
        procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, cwd=REPO) for _ in range(lanes)]
        outs = [p.communicate()[0] for p in procs]
    failed = [p.returncode for p in procs if p.returncode]
    if failed:
        raise SystemExit(f"bench_lanes: {arch} with {lanes} lanes: workers exited with {failed}")
    return [json.loads(o.strip().splitlines()[-1]) for o in outs]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arch", default="ggcnn,grconvnet")
    ap.add_argument("--lanes", default="1,2,4")
    ap.add_argument("--steps", type=int, default=1000, help="timed steps per lane")
    ap.add_argument("--tiny", action="store_true", help="tiny inputs and networks (CPU smoke run)")
    ap.add_argument("--out", default=str(REPO / "experiments" / "results" / "bench_lanes.json"))
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--barrier", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    output_folder(Path(args.out).parent)
    if args.worker:
        print(json.dumps(worker(args.worker, args.steps, args.tiny, args.barrier, int(args.lanes))), flush=True)
        return None

    lanes = [int(n) for n in args.lanes.split(",")]
    results = {}
    for arch in args.arch.split(","):
        if arch not in ("ggcnn", "grconvnet"):
            raise SystemExit(f"--arch: got {arch!r}; expected ggcnn and/or grconvnet")
        rows = {}
        for n in lanes:
            per_lane = measure(arch, n, args.steps, args.tiny)
            total = sum(r["steps_per_s"] for r in per_lane)
            rows[n] = {"aggregate_steps_per_s": total, "per_lane_steps_per_s": [r["steps_per_s"] for r in per_lane],
                       "compile_s": [r["compile_s"] for r in per_lane]}
            base = rows[lanes[0]]["aggregate_steps_per_s"]
            rows[n]["gain"] = total / base
            print(f"{arch:10s} {n} lanes: {total:7.1f} steps/s in all ({1000 * n / total:6.2f} ms per step and lane), "
                  f"{rows[n]['gain']:.2f}x the {lanes[0]}-lane figure", flush=True)
        results[arch] = rows
    payload = {**results, "_meta": {"steps": args.steps, "tiny": args.tiny, "machine": machine_info()}}
    Path(args.out).write_text(json.dumps(payload, indent=1))
    return payload


if __name__ == "__main__":
    with bad_input_exits():
        main()
