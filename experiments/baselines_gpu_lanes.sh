#!/usr/bin/env bash
# The baselines' label-budget sweep on ONE GPU as side-by-side processes ("lanes") taking jobs from a queue.
#
#   PACK=scenes.npz CANDS=cornell_candidates.npz OUT=results/ bash experiments/baselines_gpu_lanes.sh
#   JOBS="GR-ConvNet:all GR-ConvNet:320 ..." LANES=4 DEADLINE_S=540 EXTRA="--steps GR-ConvNet=3000" \
#     JOB_S="GR-ConvNet=320 GG-CNN=230" ...
#
# A job is method:budgets (one baselines_sweep.py call, 5 replicates, into its own folder $OUT/bs_*).
# LANES processes take the jobs in the order given (put the longest first), so a deadline loses at
# most the LANES jobs then running; a finished job's folder is kept. JOB_S (seconds a job of a method
# takes, measured) skips a job that cannot end before the deadline instead of starting it in vain.
# Whether lanes beat one process depends on how idle one process leaves the device:
# `experiments/bench_lanes.py` measures it. The finished folders are merged into $OUT/merged at the end (`baselines_sweep.py --merge`; rerun that
# line on copied folders after a partial run).
set -u
: "${PACK:?scene pack (lgps_jax.data.pack)}" "${CANDS:?candidate cache (.npz)}" "${OUT:?results folder}"
# Default: the longest jobs first (a GR-ConvNet step is ~3x a GG-CNN step; gpu/bench_lanes_*_gpu.json).
JOBS=${JOBS:-"GR-ConvNet:all GR-ConvNet:320 GR-ConvNet:160 GR-ConvNet:80 GR-ConvNet:40 GR-ConvNet:20 GR-ConvNet:0,10 GG-CNN:all GG-CNN:320 GG-CNN:160 GG-CNN:80 GG-CNN:40 GG-CNN:20 GG-CNN:0,10 Ours-CNN:0,10,20,40,80,160,320,all"}
export XLA_PYTHON_CLIENT_PREALLOCATE=false JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-/tmp/jaxcache}
start=$(date +%s); deadline=$(( start + ${DEADLINE_S:-540} ))
mkdir -p "$OUT/.claimed"
declare -A need
for kv in ${JOB_S:-}; do need[${kv%%=*}]=${kv#*=}; done
job() {  # method:budgets
  local m=${1%%:*} b=${1#*:}; local d=$OUT/bs_${m}_${b//,/_}
  local left=$(( deadline - $(date +%s) ))
  if [ $left -lt ${need[$m]:-30} ]; then echo "$1: skipped ($left s to the deadline)"; return; fi
  mkdir -p "$d"
  timeout $left python -m experiments.baselines_sweep --pack "$PACK" --candidates "$CANDS" --methods "$m" \
    --budgets "$b" --out "$d" ${EXTRA:-} > "$d/log.txt" 2>&1
  echo "$1: rc $? after $(( $(date +%s) - start )) s"
}
lane() {  # takes the next unclaimed job until none is left (mkdir is the atomic claim)
  local i=0
  for j in $JOBS; do
    i=$(( i + 1 ))
    mkdir "$OUT/.claimed/$i" 2> /dev/null && job "$j"
  done
}
for _ in $(seq "${LANES:-4}"); do lane & done
wait
rm -r "$OUT/.claimed"
done_dirs=$(for d in "$OUT"/bs_*; do [ -s "$d/baselines_sweep.json" ] && echo "$d"; done)
if [ -z "$done_dirs" ]; then echo "no job finished before the deadline; see $OUT/bs_*/log.txt" >&2; exit 1; fi
# LGPS's curve in the merged plot, for Cornell packs only (LGPS_CURVE=none: another dataset's sweep).
lgps_curve=${LGPS_CURVE:-experiments/results/cornell_sweep.json}
[ -f "$lgps_curve" ] && mkdir -p "$OUT/merged" && cp "$lgps_curve" "$OUT/merged/cornell_sweep.json"
python -m experiments.baselines_sweep --merge $done_dirs --out "$OUT/merged"
