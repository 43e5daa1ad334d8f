#!/usr/bin/env bash
# Every figure of benchmarks/README.md, measured in one paired run on two trees of es_bench.
#
#   git worktree add /tmp/before <commit>
#   benchmarks/compare_trees.sh /tmp/before "$PWD" /tmp/compare
#
# Each benchmark runs on the first tree, then on the second (same interpreter, the tree's own
# benchmark scripts, es_bench imported from the tree via PYTHONPATH); outputs land in
# OUT/{before,after}_<section>.txt with the load average in OUT/log. Run it on a quiet machine:
# whole-benchmark ratios move by more than 5% with the load.
set -u
BEFORE=${1:?usage: compare_trees.sh BEFORE_TREE AFTER_TREE OUT_DIR}
AFTER=${2:?usage: compare_trees.sh BEFORE_TREE AFTER_TREE OUT_DIR}
OUT=${3:?usage: compare_trees.sh BEFORE_TREE AFTER_TREE OUT_DIR}
PY=${PYTHON:-python}
mkdir -p "$OUT"
run() {  # name tree section args...
  local name=$1 tree=$2 section=$3; shift 3
  echo "=== $(date -u +%T) $name $section (load $(cut -d' ' -f1 /proc/loadavg))" | tee -a "$OUT/log"
  (cd "$tree" && PYTHONPATH="$tree" timeout 900 "$PY" "$@") > "$OUT/${name}_${section}.txt" 2>&1
  echo "    rc=$? $(date -u +%T)" | tee -a "$OUT/log"
}
pair() { local section=$1; shift; run before "$BEFORE" "$section" "$@"; run after "$AFTER" "$section" "$@"; }
pair env benchmarks/env_throughput.py --repeats 3 --seconds 3 --core 1
pair cheetah benchmarks/es_peers.py --only cheetah --repeats 3
pair flappy benchmarks/es_peers.py --only flappy
pair scaling benchmarks/es_peers.py --only scaling --repeats 5 --generations 4
pair ray64 benchmarks/ray_scaling.py --population 64 --repeats 3 --generations 3
pair ray1024 benchmarks/ray_scaling.py --population 1024 --repeats 3 --generations 3
pair raycheetah benchmarks/ray_scaling.py --env HalfCheetah-v5 --population 16 --repeats 3 --generations 3
echo DONE | tee -a "$OUT/log"
