#!/usr/bin/env bash
# The baselines' label-budget sweep on ONE GPU as side-by-side processes ("lanes").
#
#   PACK=scenes.npz CANDS=cornell_candidates.npz OUT=results/ bash experiments/baselines_gpu_lanes.sh
#
# Each training step of GG-CNN / GR-ConvNet is one jitted call of a few ms, so one process leaves the
# GPU idle between steps; lanes fill it. Each lane runs its jobs (method:budgets) one after the other
# into its own folder, and a finished job is kept even when a later one hits DEADLINE_S (seconds from
# the start; a device call's limit). The jobs' folders are merged into $OUT/merged at the end
# (`baselines_sweep.py --merge`; rerun that line on the copied folders after a partial run).
set -u
: "${PACK:?scene pack (lgps_jax.data.pack)}" "${CANDS:?candidate cache (.npz)}" "${OUT:?results folder}"
export XLA_PYTHON_CLIENT_PREALLOCATE=false JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-/tmp/jaxcache}
start=$(date +%s); deadline=$(( start + ${DEADLINE_S:-540} ))
job() {  # method:budgets
  local m=${1%%:*} b=${1#*:}; local d=$OUT/bs_${m}_${b//,/_}; mkdir -p "$d"
  local left=$(( deadline - $(date +%s) ))
  if [ $left -lt 30 ]; then echo "$1: skipped (deadline)"; return; fi
  timeout $left python -m experiments.baselines_sweep --pack "$PACK" --candidates "$CANDS" --methods "$m" \
    --budgets "$b" --out "$d" ${EXTRA:-} > "$d/log.txt" 2>&1
  echo "$1: rc $? after $(( $(date +%s) - start )) s"
}
lane() { for j in "$@"; do job "$j"; done; }
lane GG-CNN:10,20 GG-CNN:40,80 &
lane GG-CNN:0,160 GG-CNN:320 GG-CNN:all &
lane GR-ConvNet:0,10 GR-ConvNet:20 GR-ConvNet:40 &
lane GR-ConvNet:80 GR-ConvNet:160 &
lane GR-ConvNet:320 GR-ConvNet:all &
lane Ours-CNN:0,10,20,40 Ours-CNN:80,160,320,all &
wait
done_dirs=$(for d in "$OUT"/bs_*; do [ -s "$d/baselines_sweep.json" ] && echo "$d"; done)
if [ -z "$done_dirs" ]; then echo "no job finished before the deadline; see $OUT/bs_*/log.txt" >&2; exit 1; fi
[ -f experiments/results/cornell_sweep.json ] && mkdir -p "$OUT/merged" && cp experiments/results/cornell_sweep.json "$OUT/merged/"
python -m experiments.baselines_sweep --merge $done_dirs --out "$OUT/merged"
