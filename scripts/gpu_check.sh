#!/usr/bin/env bash
# The GPU checks, as one script for a lent CUDA machine: the `gpu` test tier plus the GPU sim benchmark.
# Usage (repo root): bash scripts/gpu_check.sh [OUT_DIR]   -> OUT_DIR/gpu_tests.log, OUT_DIR/bench_sim_gpu.md
set -uo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT="${1:-${OUT:-gpu_check_out}}"
mkdir -p "$OUT"
[ -x .venv/bin/python ] || bash scripts/setup.sh || exit 1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
PYTHONUNBUFFERED=1 .venv/bin/python -m pytest -m gpu -ra 2>&1 | tee "$OUT/gpu_tests.log"
tests_rc=${PIPESTATUS[0]}
PYTHONUNBUFFERED=1 .venv/bin/league-ms bench sim --backend gpu --num-envs 1024 --out "$OUT/bench_sim_gpu.md" \
  2>&1 | tee "$OUT/bench_sim_gpu.log"
bench_rc=${PIPESTATUS[0]}
echo "gpu tests rc=$tests_rc, bench rc=$bench_rc"
[ "$tests_rc" -eq 0 ] || [ "$tests_rc" -eq 5 ] || exit "$tests_rc"
exit "$bench_rc"
