#!/usr/bin/env bash
# The GPU check, one script for a lent CUDA machine, offline, within 5 minutes on one H100:
#   1. refuse at once (exit 3, one line) unless python3's torch sees a CUDA GPU;
#   2. install the bundle (scripts/gpu_bundle.py builds it; carry `.gpu_bundle`) into a temporary
#      directory with pip --no-index --target, unpack the Vulkan/X11 loaders where missing;
#   3. the `gpu` test tier, failed if any gpu test is skipped (tests/gpu_guard.py and the summary);
#   4. `league-ms bench sim --backend gpu` for StackAtTarget, StowHammer and StackCube-v1, N=1024.
# It never runs scripts/setup.sh and needs no network.
#
# Usage (repo root):  bash scripts/gpu_check.sh [options] [OUT_DIR]     (OUT_DIR: $OUT, else
#                     gpu_check_out)
#   --bundle DIR        the bundle (default .gpu_bundle; without one, python3 must already import
#                       mani_skill, sapien, gymnasium and tyro)
#   --python PY         the interpreter with the CUDA torch (default: $LEAGUE_GPU_PYTHON or python3)
#   --budget SECONDS    whole-run deadline (default 295); each part also has its own cap
#   --install-only DIR  install the bundle into DIR, print the environment to use, exit (no check)
# Writes to OUT_DIR: gpu_check.json (everything, per-part times), gpu.txt, gpu_tests.log,
# gpu_tests.json, bench_sim_gpu.{md,json,log}. Exit: 0 passed, 1 a part failed, 2 bad usage or
# bundle, 3 refused (no CUDA / no torch).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
TOOLS="$ROOT/scripts/gpu_bundle_check.py"
PY="${LEAGUE_GPU_PYTHON:-python3}"
BUNDLE="${GPU_BUNDLE:-$ROOT/.gpu_bundle}"
BUDGET=295
INSTALL_ONLY=""
OUT_ARG=""

# Per-part caps (seconds); they add up to under 5 minutes with the start-up.
T_PROBE=20
T_INSTALL=40
T_TESTS=170
T_BENCH=75
BENCH_ARGS=(--backend gpu --num-envs 1024 --tasks StackAtTarget-v0 StowHammer-v0 StackCube-v1
  --steps 80 --rounds 3 --episode-steps 40)

die() { echo "gpu_check: error: $*" >&2; exit 2; }

while [ $# -gt 0 ]; do
  case "$1" in
    --bundle) BUNDLE="${2:?--bundle needs a folder}"; shift 2 ;;
    --python) PY="${2:?--python needs an interpreter}"; shift 2 ;;
    --budget) BUDGET="${2:?--budget needs seconds}"; shift 2 ;;
    --install-only) INSTALL_ONLY="${2:?--install-only needs a folder}"; shift 2 ;;
    -h|--help) sed -n '2,/^set /{/^#/p}' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'; exit 0 ;;
    -*) die "unknown option $1 (see --help)" ;;
    *) [ -z "$OUT_ARG" ] || die "one OUT_DIR only"; OUT_ARG="$1"; shift ;;
  esac
done
[[ "$BUDGET" =~ ^[0-9]+$ ]] || die "--budget takes whole seconds, not '$BUDGET'"
command -v "$PY" >/dev/null 2>&1 || { echo "gpu_check: refused: no python '$PY' on PATH" >&2; exit 3; }

START=$(date +%s)
left() { echo $(( BUDGET - ($(date +%s) - START) )); }
cap() { local l; l=$(left); [ "$1" -lt "$l" ] && echo "$1" || echo "$(( l > 1 ? l : 1 ))"; }

if [ -z "$INSTALL_ONLY" ]; then
  OUT="${OUT_ARG:-${OUT:-gpu_check_out}}"
  mkdir -p "$OUT"
  OUT="$(cd "$OUT" && pwd)"
  WORK="$(mktemp -d "${TMPDIR:-/tmp}/league_gpu_check.XXXXXX")"
  trap 'rm -rf "$WORK"' EXIT
  # ------------------------------------------------------------ 1. CUDA, before anything else
  if [ "${GPU_CHECK_UNSAFE_SKIP_CUDA_PROBE:-}" = 1 ]; then
    # For testing the rest of this script on a CPU machine: the run is recorded as failed.
    echo "gpu_check: WARNING: CUDA probe skipped (GPU_CHECK_UNSAFE_SKIP_CUDA_PROBE=1); this run cannot pass"
    printf 'probe\t1\t0\t%s\tskipped by GPU_CHECK_UNSAFE_SKIP_CUDA_PROBE\n' "$T_PROBE" >"$WORK/parts.tsv"
  else
    rc=0
    timeout -k 5 "$T_PROBE" "$PY" "$TOOLS" probe-cuda --info "$WORK/gpu.json" || rc=$?
    if [ "$rc" -eq 124 ] || [ "$rc" -eq 137 ]; then
      echo "gpu_check: refused: probing CUDA with $PY took over $T_PROBE s" >&2; exit 3
    fi
    [ "$rc" -eq 0 ] || exit 3
    printf 'probe\t0\t%s\t%s\t\n' "$(( $(date +%s) - START ))" "$T_PROBE" >"$WORK/parts.tsv"
  fi
  if command -v nvidia-smi >/dev/null 2>&1; then
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv >"$OUT/gpu.txt" 2>&1 || true
  fi
  SITE="$WORK/site"
else
  mkdir -p "$INSTALL_ONLY"
  WORK="$(cd "$INSTALL_ONLY" && pwd)"
  SITE="$WORK/site"
fi

# ---------------------------------------------------------------- 2. install the bundle
part_start=$(date +%s)
install_note=""
LIBDIRS=()
have_lib() { ldconfig -p 2>/dev/null | grep -q "[[:space:]]$1 "; }
unpack_debs() {  # unpack_debs GROUP_DIR LIB: only where the machine lacks LIB
  local dir="$1" lib="$2" f
  compgen -G "$dir/*.deb" >/dev/null || return 0
  have_lib "$lib" && return 0
  if [ "$(id -u)" -eq 0 ] && [ "$(basename "$dir")" = vulkan ] && command -v ldconfig >/dev/null; then
    # the device notes' recipe for the loaders: unpack into / and refresh the linker cache
    for f in "$dir"/*.deb; do dpkg -x "$f" /; done
    ldconfig
    echo "gpu_check: unpacked $(basename "$dir") loaders into / ($lib was missing)"
  else
    mkdir -p "$WORK/sysroot"
    for f in "$dir"/*.deb; do dpkg -x "$f" "$WORK/sysroot"; done
    LIBDIRS+=("$WORK/sysroot/usr/lib/x86_64-linux-gnu" "$WORK/sysroot/lib/x86_64-linux-gnu")
    echo "gpu_check: unpacked $(basename "$dir") libraries into $WORK/sysroot ($lib was missing)"
  fi
}

install_failed() {  # the bundle is unusable: record it (in a check run) and stop with 2
  echo "gpu_check: error: $1" >&2
  if [ -z "$INSTALL_ONLY" ]; then
    printf 'install\t2\t%s\t%s\t%s\n' "$(( $(date +%s) - part_start ))" "$T_INSTALL" "$1" \
      >>"$WORK/parts.tsv"
    "$PY" "$TOOLS" report --out "$OUT/gpu_check.json" --work "$WORK" --started "$START" || true
  fi
  exit 2
}

install_rc=0
if [ -f "$BUNDLE/manifest.json" ]; then
  "$PY" "$TOOLS" unpack --bundle "$BUNDLE" --dest "$WORK" --record "$WORK/bundle.json" ||
    install_failed "the bundle at $BUNDLE is unusable (see above)"
  if ! timeout -k 5 "$(cap "$T_INSTALL")" "$PY" -m pip install -q --no-index --no-deps \
      --upgrade --no-compile --no-cache-dir --disable-pip-version-check --target "$SITE" \
      "$WORK"/wheels/*.whl >"$WORK/pip.log" 2>&1; then
    tail -20 "$WORK/pip.log" >&2
    install_failed "pip could not install the bundle into $SITE"
  fi
  rm -rf "$WORK/wheels"
  unpack_debs "$BUNDLE/debs/vulkan" libvulkan.so.1
  unpack_debs "$BUNDLE/debs/x11" libX11.so.6
  export PYTHONPATH="$ROOT:$SITE${PYTHONPATH:+:$PYTHONPATH}"
  install_note="bundle from $BUNDLE"
elif [ -e "$BUNDLE" ]; then
  die "$BUNDLE has no manifest.json: rebuild it with scripts/gpu_bundle.py"
else
  if ! "$PY" -c "import mani_skill, sapien, gymnasium, tyro" >/dev/null 2>&1; then
    die "no bundle at $BUNDLE, and $PY lacks mani_skill/sapien/gymnasium/tyro: build one with
    .venv/bin/python scripts/gpu_bundle.py (on a machine with the package index) and carry it"
  fi
  export PYTHONPATH="$ROOT${PYTHONPATH:+:$PYTHONPATH}"
  install_note="no bundle: $PY's own packages"
  echo "gpu_check: $install_note"
fi
if [ "${#LIBDIRS[@]}" -gt 0 ]; then
  LD_LIBRARY_PATH="$(IFS=:; echo "${LIBDIRS[*]}")${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
  export LD_LIBRARY_PATH
fi
# Vulkan and EGL find the NVIDIA driver through these where it sits outside the usual folders.
NV=/usr/local/nvidia/share
if [ -z "${VK_ICD_FILENAMES:-}${VK_DRIVER_FILES:-}" ] && [ -f "$NV/vulkan/icd.d/nvidia_icd.json" ] &&
   ! ls /usr/share/vulkan/icd.d/*nvidia* /etc/vulkan/icd.d/*nvidia* >/dev/null 2>&1; then
  export VK_DRIVER_FILES="$NV/vulkan/icd.d/nvidia_icd.json" VK_ICD_FILENAMES="$NV/vulkan/icd.d/nvidia_icd.json"
fi
if [ -z "${__EGL_VENDOR_LIBRARY_FILENAMES:-}" ] && [ -f "$NV/glvnd/egl_vendor.d/10_nvidia.json" ] &&
   ! ls /usr/share/glvnd/egl_vendor.d/*nvidia* >/dev/null 2>&1; then
  export __EGL_VENDOR_LIBRARY_FILENAMES="$NV/glvnd/egl_vendor.d/10_nvidia.json"
fi
export PYTHONUNBUFFERED=1
if ! (cd "${WORK}" && "$PY" -c "import sapien, mani_skill.envs, gymnasium, tyro, league_ms, tasks") \
    >"$WORK/import.log" 2>&1; then
  tail -15 "$WORK/import.log" >&2
  echo "gpu_check: error: the installed environment does not import (see above)" >&2
  install_rc=1
fi

if [ -n "$INSTALL_ONLY" ]; then
  [ "$install_rc" -eq 0 ] || exit 2
  echo "gpu_check: installed into $SITE; use it with:"
  echo "export PYTHONPATH=$PYTHONPATH"
  [ -z "${LD_LIBRARY_PATH:-}" ] || echo "export LD_LIBRARY_PATH=$LD_LIBRARY_PATH"
  [ -z "${VK_DRIVER_FILES:-}" ] || echo "export VK_DRIVER_FILES=$VK_DRIVER_FILES VK_ICD_FILENAMES=$VK_ICD_FILENAMES"
  [ -z "${__EGL_VENDOR_LIBRARY_FILENAMES:-}" ] || echo "export __EGL_VENDOR_LIBRARY_FILENAMES=$__EGL_VENDOR_LIBRARY_FILENAMES"
  exit 0
fi
printf 'install\t%s\t%s\t%s\t%s\n' "$install_rc" "$(( $(date +%s) - part_start ))" "$T_INSTALL" \
  "$install_note" >>"$WORK/parts.tsv"

# A part: run_part NAME BUDGET LOG CMD...  (rc 124/137 = cut off at its cap)
run_part() {
  local name="$1" budget="$2" log="$3" t0 rc note="" c
  shift 3
  c=$(cap "$budget")
  t0=$(date +%s)
  if [ "$(left)" -le 5 ]; then
    rc=124; note="not started: the ${BUDGET} s budget was spent"
    echo "gpu_check: $name: $note" | tee "$log"
  else
    echo "gpu_check: $name (cap ${c} s): $*"
    set +e
    timeout -k 10 "$c" "$@" 2>&1 | tee "$log"
    rc=${PIPESTATUS[0]}
    set -e
    if [ "$rc" -eq 124 ] || [ "$rc" -eq 137 ]; then
      note="cut off at ${c} s"
    elif [ "$rc" -ne 0 ]; then  # the last line said, as the part's note
      note="rc=$rc: $(grep -v '^[[:space:]]*$' "$log" | tail -1 | tr -d '\t' | cut -c1-200)"
    fi
  fi
  PART_RC=$rc
  PART_NOTE=$note
  PART_SECONDS=$(( $(date +%s) - t0 ))
}
record_part() { printf '%s\t%s\t%s\t%s\t%s\n' "$1" "$2" "$PART_SECONDS" "$3" "$4" >>"$WORK/parts.tsv"; }

# ---------------------------------------------------------------- 3. the gpu test tier
motion=()
if ! "$PY" -c "import ompl, pinocchio, coal" >/dev/null 2>&1; then motion=(--without-motion); fi
mapfile -t FILES < <("$PY" "$TOOLS" gpu-test-files "${motion[@]}" --left-out "$WORK/left_out.json")
if [ "${#FILES[@]}" -eq 0 ]; then
  PART_SECONDS=0; record_part tests 1 "$T_TESTS" "no test file holds gpu tests"
else
  pytest_args=(-m pytest -p tests.gpu_guard --gpu-guard-json "$OUT/gpu_tests.json" -m gpu
    -o "addopts=" --strict-markers -ra -p no:cacheprovider)
  if "$PY" -c "import pytest_timeout" >/dev/null 2>&1; then pytest_args+=(--timeout "$T_TESTS"); fi
  rm -f "$OUT/gpu_tests.json"
  run_part tests "$T_TESTS" "$OUT/gpu_tests.log" "$PY" "${pytest_args[@]}" "${FILES[@]}"
  tests_rc=$PART_RC
  verdict="$("$PY" "$TOOLS" summary "$OUT/gpu_tests.log" || true)"
  why="$(printf '%s' "$verdict" | "$PY" -c 'import json,sys; print(json.load(sys.stdin)["why"] or "")')"
  if [ -n "$why" ] && [ "$tests_rc" -eq 0 ]; then tests_rc=1; fi
  note="${why:-$PART_NOTE}"
  case "$PART_NOTE" in "cut off"*) note="$PART_NOTE" ;; esac
  record_part tests "$tests_rc" "$T_TESTS" "$note"
fi

# ---------------------------------------------------------------- 4. bench sim at N=1024
rm -f "$OUT/bench_sim_gpu.json"
run_part bench "$T_BENCH" "$OUT/bench_sim_gpu.log" "$PY" "$TOOLS" bench-sim \
  --json "$OUT/bench_sim_gpu.json" -- "${BENCH_ARGS[@]}" --out "$OUT/bench_sim_gpu.md"
record_part bench "$PART_RC" "$T_BENCH" "$PART_NOTE"

"$PY" "$TOOLS" report --out "$OUT/gpu_check.json" --work "$WORK" --started "$START"
