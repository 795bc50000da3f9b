#!/usr/bin/env bash
# One-command set-up for league_ms on a fresh Debian 12 or 13 machine.
#   1. Vulkan: libvulkan1 + mesa-vulkan-drivers >= 24.3 (software rendering, lavapipe), unless a
#      Vulkan GPU driver is already present. ManiSkill 3.0.1 needs a Vulkan device even for state obs.
#   2. .venv with torch (the local CPU wheel torch==2.13.0 first, else the newest torch).
#   3. pip install -e ".[dev]".
# Idempotent: every step checks before it acts, so re-running it is safe and fast.
#
# On bookworm, Mesa >= 24.3 comes from bookworm-backports. Its apt line reuses the Debian
# archive the machine's apt sources already name (/etc/apt/sources.list and
# /etc/apt/sources.list.d/*, one-line and deb822 formats): this script names no mirror itself.
# `scripts/setup.sh --backports-line` prints that line and exits (1, saying what to add, when
# no bookworm archive can be read). LEAGUE_APT_ETC points it at another /etc/apt (tests).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
VENV="${LEAGUE_VENV:-$ROOT/.venv}"
PYTHON="${PYTHON:-python3}"
MESA_MIN="24.3"

say() { printf '\033[1;34m[setup]\033[0m %s\n' "$*"; }
die() { printf '\033[1;31m[setup] error:\033[0m %s\n' "$*" >&2; exit 1; }

APT_ETC="${LEAGUE_APT_ETC:-/etc/apt}"

# ---------------------------------------------------------------- 1. Vulkan
# The archive URI that a readable apt source gives for `bookworm` or `bookworm-updates` (the main
# Debian archive: not -security, not a third-party suite); empty when there is none.
bookworm_archive() {
  local f
  local files=("$APT_ETC/sources.list")
  for f in "$APT_ETC"/sources.list.d/*.list "$APT_ETC"/sources.list.d/*.sources; do
    files+=("$f")
  done
  for f in "${files[@]}"; do
    [ -r "$f" ] || continue
    case "$f" in
      *.sources)
        # deb822 stanzas: Types / URIs / Suites / Enabled, blank-line separated
        awk '
          function flush() {
            if (types ~ /(^| )deb( |$)/ && enabled != "no" && uris != "") {
              n = split(suites, s, " ")
              for (i = 1; i <= n; i++) if (s[i] == "bookworm" || s[i] == "bookworm-updates") {
                split(uris, u, " "); print u[1]; exit
              }
            }
            types = ""; uris = ""; suites = ""; enabled = ""
          }
          /^[ \t]*#/ { next }
          /^[ \t]*$/ { flush(); next }
          tolower($1) == "types:" { $1 = ""; types = $0 }
          tolower($1) == "uris:" { $1 = ""; uris = $0; sub(/^ +/, "", uris) }
          tolower($1) == "suites:" { $1 = ""; suites = $0 }
          tolower($1) == "enabled:" { enabled = tolower($2) }
          END { flush() }
        ' "$f"
        ;;
      *)
        # one-line sources: deb [options] URI suite components...
        awk '
          $1 == "deb" {
            i = 2
            if ($i ~ /^\[/) { while (i <= NF && $i !~ /\]$/) i++; i++ }
            if ($(i + 1) == "bookworm" || $(i + 1) == "bookworm-updates") { print $i; exit }
          }
        ' "$f"
        ;;
    esac
  done | awk 'NF { print; exit }'
}

# The bookworm-backports apt line on the archive this machine already uses; fails, saying what
# to add, when no readable source names one.
backports_line() {
  local uri
  uri="$(bookworm_archive || true)"
  if [ -z "$uri" ]; then
    printf '%s\n' "no readable apt source in $APT_ETC/sources.list or $APT_ETC/sources.list.d/ names a bookworm archive to reuse for bookworm-backports. Add one line, with the Debian mirror you use, to $APT_ETC/sources.list.d/bookworm-backports.list:
    deb <your Debian mirror URI> bookworm-backports main
then re-run scripts/setup.sh (or install libvulkan1 and mesa-vulkan-drivers >= $MESA_MIN yourself)" >&2
    return 1
  fi
  printf 'deb %s bookworm-backports main\n' "${uri%/}"
}

if [ "${1:-}" = "--backports-line" ]; then
  backports_line
  exit
fi

version_ge() { [ "$(printf '%s\n%s\n' "$2" "$1" | sort -V | head -n1)" = "$2" ]; }

mesa_version() {
  dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null | sed -E 's/^[0-9]+://; s/[-+~].*$//'
}

have_gpu_vulkan_driver() {
  # An NVIDIA (or other vendor) ICD that is not Mesa's software rasteriser.
  local d
  for d in /usr/share/vulkan/icd.d /etc/vulkan/icd.d /usr/local/share/vulkan/icd.d; do
    [ -d "$d" ] || continue
    if ls "$d" 2>/dev/null | grep -qiE 'nvidia|radeon|intel'; then return 0; fi
  done
  command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi >/dev/null 2>&1
}

install_vulkan() {
  local have
  have="$(mesa_version || true)"
  if [ -n "$have" ] && version_ge "$have" "$MESA_MIN" && dpkg -s libvulkan1 >/dev/null 2>&1; then
    say "Vulkan: mesa-vulkan-drivers $have and libvulkan1 present"
    return
  fi
  if have_gpu_vulkan_driver; then
    say "Vulkan: a GPU Vulkan driver is present; not installing Mesa's software driver"
    return
  fi
  [ -r /etc/os-release ] || die "cannot read /etc/os-release; install libvulkan1 and mesa-vulkan-drivers >= $MESA_MIN by hand"
  . /etc/os-release
  local apt_args=()
  case "${VERSION_CODENAME:-}" in
    bookworm)
      apt_args=(-t bookworm-backports)
      ;;
    trixie|forky|sid) ;;
    *) die "unsupported distribution '${PRETTY_NAME:-unknown}': install libvulkan1 and mesa-vulkan-drivers >= $MESA_MIN yourself, then re-run" ;;
  esac
  local need_backports="" backports=""
  if [ "${VERSION_CODENAME}" = bookworm ] && ! grep -rqs 'bookworm-backports' "$APT_ETC/sources.list" "$APT_ETC/sources.list.d/"; then
    need_backports=1
    backports="$(backports_line)" || die "cannot add bookworm-backports (see above)"
  fi
  if [ "$(id -u)" -ne 0 ]; then
    local line="sudo apt-get update && sudo apt-get install -y ${apt_args[*]} libvulkan1 mesa-vulkan-drivers"
    [ -n "$need_backports" ] && line="echo '$backports' | sudo tee $APT_ETC/sources.list.d/bookworm-backports.list && $line"
    die "Vulkan packages missing and this is not root. Run once:
    $line
then re-run scripts/setup.sh"
  fi
  if [ -n "$need_backports" ]; then
    say "adding bookworm-backports to apt sources: $backports"
    printf '%s\n' "$backports" >"$APT_ETC/sources.list.d/bookworm-backports.list"
  fi
  say "apt-get install ${apt_args[*]} libvulkan1 mesa-vulkan-drivers"
  apt-get update -qq || die "apt-get update failed"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${apt_args[@]}" libvulkan1 mesa-vulkan-drivers \
    || die "apt-get install of the Vulkan packages failed"
  have="$(mesa_version || true)"
  version_ge "${have:-0}" "$MESA_MIN" || die "mesa-vulkan-drivers is $have after install; SAPIEN needs >= $MESA_MIN"
  say "Vulkan: mesa-vulkan-drivers $have installed"
}

# ---------------------------------------------------------------- 2. venv + torch
make_venv() {
  if [ ! -x "$VENV/bin/python" ]; then
    say "creating $VENV"
    "$PYTHON" -m venv "$VENV" || die "python -m venv failed (is python3-venv installed?)"
  fi
  "$VENV/bin/python" -m pip install -q --upgrade pip setuptools wheel || die "upgrading pip in $VENV failed"
}

install_torch() {
  if "$VENV/bin/python" -c "import torch" 2>/dev/null; then
    say "torch $("$VENV/bin/python" -c 'import torch; print(torch.__version__)') already installed"
    return
  fi
  say "installing torch==2.13.0 (local CPU wheel where available)"
  if ! "$VENV/bin/python" -m pip install -q "torch==2.13.0"; then
    say "torch==2.13.0 not available here; installing the newest torch"
    "$VENV/bin/python" -m pip install -q torch || die "installing torch failed"
  fi
}

# ---------------------------------------------------------------- 3. the package
install_package() {
  say "pip install -e .[dev]"
  "$VENV/bin/python" -m pip install -q -e "$ROOT[dev]" || die "pip install -e .[dev] failed"
  "$VENV/bin/python" - <<'PY' || die "the installed environment does not import; see the traceback above"
import cv2, mani_skill, ompl, pinocchio, sapien, torch, league_ms  # noqa: F401
print(f"[setup] ok: torch {torch.__version__}, mani_skill {mani_skill.__version__}, sapien {sapien.__version__}, cv2 {cv2.__version__}")
PY
  touch "$VENV/.league-ms-stamp"
}

install_vulkan
make_venv
install_torch
install_package
say "done. Activate with: source ${VENV#$ROOT/}/bin/activate"
