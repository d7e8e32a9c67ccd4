#!/usr/bin/env bash
# A GPU job on the device machine, from what `python -m experiments.pack_device` put in .carry/
# (run with carry=[".carry"]); results in $OUT/results.tar.gz (the device returns at most 8 files,
# so a sweep of several jobs comes back as one archive: `tar xzf results.tar.gz`).
# How the jobs are queued, run and merged, and which sessions got a machine: experiments/GPU.md.
#
#   JOB=sim-vae MAXMIN=3 bash experiments/device_job.sh
#       the simulation VAE, MAXMIN minutes of epochs -> vae_sim.msgpack, simvae/ (VAE_ARGS: more
#       train_vae.py flags, e.g. "--clip-norm 10000")
#   JOB=bench-select bash experiments/device_job.sh
#       experiments/bench_select.py's per-scene stage timings on the GPU -> bench/bench_select_gpu.{json,png}
#   JOB=encoder-precision bash experiments/device_job.sh
#       experiments/encoder_precision.py (the encoder's codes at the GPU's default precision and at full
#       float32, against the CPU's codes of the same pack: first, on the CPU, `python -m
#       experiments.encoder_precision --pack .carry/cornell01.npz --cache .carry/cornell_candidates.npz
#       --save-codes .carry/encoder_precision_cpu_codes.npz`) -> bench/encoder_precision_gpu.json
#   JOB=bench-physics bash experiments/device_job.sh
#       experiments/bench_physics.py (MJX vs C MuJoCo, 256 grasps) -> bench/bench_physics_both.{json,png};
#       .carry from `python -m experiments.pack_device --physics` (MuJoCo wheels and the Panda).
#   JOB=baselines LIMIT=560 JOBS="GG-CNN:all GG-CNN:320" LANES=3 bash experiments/device_job.sh
#       experiments/baselines_gpu_lanes.sh on JOBS, ending LIMIT s after this script starts -> sweep/
#       BENCH=1 first times GR-ConvNet's step (float32 vs bf16, ...) -> bench/baselines_bench_gpu.json;
#       GR_DTYPE=float32|bfloat16 is GR-ConvNet's convolution arithmetic in the sweep (GG-CNN's stays float32);
#       GR_DTYPE=auto (with BENCH=1) takes bfloat16 where the bench just timed its step >= 1.2x faster.
#       SET=sim runs them on the simulated scenes (sim_sweep.py's draws) -> sweep_sim/ instead of sweep/.
#
# JOB_S (seconds per job of a method, measured on the GPU named; see baselines_gpu_lanes.sh) defaults
# by the card; the steps and early stop are baselines_sweep.py's defaults (the committed sweep's protocol).
set -u
t0=$(date +%s)
: "${OUT:?results folder}" "${JOB:?sim-vae, baselines, bench-select, encoder-precision or bench-physics}"
res=$(mktemp -d)
# Whatever ends the job, what it wrote so far comes back.
trap 'tar czf "$OUT/results.tar.gz" -C "$res" .' EXIT
# gpjax 1.0.0 declares jax<0.11 and the device has jax 0.11.2: its wheels go in --no-deps.
python -m pip install -q --no-deps .carry/wheels/*.whl || exit 3
python -c "import jax, gpjax; print('jax', jax.__version__, jax.devices(), 'gpjax', gpjax.__version__)" || exit 3
gpu=$(nvidia-smi --query-gpu=name --format=csv,noheader | head -1)
export XLA_PYTHON_CLIENT_PREALLOCATE=false
case "$JOB" in
  sim-vae)
    python -m experiments.train_vae --pack .carry/simds.npz --candidates .carry/sim_candidates.npz \
      --pixel-size "$(cat .carry/sim_pixel_size.txt)" --tag vae_sim --model "$res/vae_sim.msgpack" \
      --results "$res/simvae" --checkpoint /tmp/vae_sim_state.msgpack --fresh --max-minutes "${MAXMIN:-3}" ${VAE_ARGS:-} \
      2>&1 | grep -v "it/s\]"
    echo "sim-vae rc ${PIPESTATUS[0]} after $(( $(date +%s) - t0 )) s on $gpu" ;;
  baselines)
    if [ "${BENCH:-0}" = 1 ]; then
      python -m experiments.baselines_sanity --pack .carry/cornell01.npz --arch grconvnet --no-train --bench \
        --out "$res/bench/baselines_bench_gpu.json" 2>&1 | grep -v "^{"
    fi
    if [ "${GR_DTYPE:-float32}" = auto ]; then
      GR_DTYPE=$(python -c "import json, sys; r = json.load(open(sys.argv[1]))['bench']['runs_grconvnet']['float32_over_bf16']
print('bfloat16' if r >= 1.2 else 'float32')" "$res/bench/baselines_bench_gpu.json") || GR_DTYPE=float32
      echo "GR_DTYPE=auto: $GR_DTYPE"
    fi
    case "$gpu" in
      *H200*) default_s="GG-CNN=330 GR-ConvNet=290 Ours-CNN=100" ;;
      *) default_s="GG-CNN=420 GR-ConvNet=300 Ours-CNN=100" ;;  # H100: GR-ConvNet 246-269 s (session 22)
    esac
    case "${SET:-cornell}" in  # pack, candidates, the LGPS sweep's budget step, results folder
      cornell) set -- .carry/cornell01.npz .carry/cornell_candidates.npz 10 sweep ;;
      sim) set -- .carry/simds.npz .carry/sim_candidates.npz 4 sweep_sim; export LGPS_CURVE=none ;;
      *) echo "SET=$SET: expected cornell or sim" >&2; exit 2 ;;
    esac
    PACK=$1 CANDS=$2 OUT="$res/$4" LANES="${LANES:-1}" \
      DEADLINE_S=$(( ${LIMIT:-560} - ($(date +%s) - t0) - 15 )) JOB_S="${JOB_S:-$default_s}" JOBS="${JOBS:?method:budgets ...}" \
      EXTRA="--compute-dtype GR-ConvNet=${GR_DTYPE:-float32} --budget-step $3" \
      bash experiments/baselines_gpu_lanes.sh ;;
  bench-select)
    # Needs the committed Cornell VAE in the checkout (see experiments/GPU.md for what to move out).
    python -m experiments.bench_select --pack .carry/cornell01.npz --cache .carry/cornell_candidates.npz \
      --out "$res/bench" 2>&1 | tail -14
    echo "bench-select rc ${PIPESTATUS[0]} after $(( $(date +%s) - t0 )) s on $gpu" ;;
  encoder-precision)
    python -m experiments.encoder_precision --pack .carry/cornell01.npz --cache .carry/cornell_candidates.npz \
      --reference .carry/encoder_precision_cpu_codes.npz --out "$res/bench" 2>&1 | tail -2
    echo "encoder-precision rc ${PIPESTATUS[0]} after $(( $(date +%s) - t0 )) s on $gpu" ;;
  bench-physics)
    python -m pip install -q --no-deps .carry/physics_wheels/*.whl || exit 3
    mkdir -p /tmp/menagerie && tar xJf .carry/panda.tar.xz -C /tmp/menagerie || exit 3
    MENAGERIE_ROOT=/tmp/menagerie python -m experiments.bench_physics --backend both --out "$res/bench" 2>&1 | tail -8
    echo "bench-physics rc ${PIPESTATUS[0]} after $(( $(date +%s) - t0 )) s on $gpu" ;;
  *) echo "JOB=$JOB: expected sim-vae, baselines, bench-select, encoder-precision or bench-physics" >&2; exit 2 ;;
esac
