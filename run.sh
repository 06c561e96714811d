#!/usr/bin/env bash
# nvp developer entry point: set-up (idempotent) and the project's jobs.
#
#   ./run.sh demo [ARGS]   set up, then run the main job (a simulated PR2 episode)
#   ./run.sh test [ARGS]   set up, check (ruff lint + format, import contracts, types), then run
#                          the whole test suite (ARGS go to pytest)
#   ./run.sh bench         set up, then run the benchmarks into docs/benchmarks.md
#   ./run.sh setup         only set up
#
# Set-up creates .venv with the package and all its extras, and installs the system
# library open3d needs (libusb-1.0-0) with apt-get when it is missing and we may
# (root or password-less sudo, and NVP_NO_APT unset); the test command also installs
# Debian's chromium for the viewer's browser tests when it is missing. A re-run with
# nothing changed installs nothing.
set -euo pipefail
cd "$(dirname "$0")"
ROOT=$(pwd)
VENV="$ROOT/.venv"
say() { printf 'nvp-setup: %s\n' "$*" >&2; }

as_root() {
  if [ "$(id -u)" = 0 ]; then "$@"; elif command -v sudo >/dev/null && sudo -n true 2>/dev/null; then sudo -n "$@"; else return 1; fi
}
may_apt() { [ -z "${NVP_NO_APT:-}" ] && command -v apt-get >/dev/null && { [ "$(id -u)" = 0 ] || { command -v sudo >/dev/null && sudo -n true 2>/dev/null; }; }; }
apt_install() {
  DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq "$@" >/dev/null 2>&1 && return 0
  as_root apt-get update -qq >/dev/null 2>&1 || true
  DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq "$@" >/dev/null 2>&1
}

find_python() {
  for p in "${NVP_PYTHON:-}" python3.11 python3.12 python3; do
    [ -n "$p" ] && command -v "$p" >/dev/null || continue
    if "$p" -c 'import sys; sys.exit(0 if (3, 11) <= sys.version_info[:2] < (3, 13) else 1)' 2>/dev/null; then
      echo "$p"; return 0
    fi
  done
  return 1
}

have_libusb() {
  { /sbin/ldconfig -p 2>/dev/null || ldconfig -p 2>/dev/null; } | grep -q 'libusb-1.0.so.0' && return 0
  ls /usr/lib/*/libusb-1.0.so.0 /lib/*/libusb-1.0.so.0 >/dev/null 2>&1
}

have_chromium() { command -v chromium >/dev/null || command -v chromium-browser >/dev/null; }

# The viewer's tests drive a real browser (playwright with the system chromium, no download).
setup_browser() {
  have_chromium && return 0
  if may_apt && apt_install chromium; then say "installed chromium (the viewer's browser tests)"
  else say "the viewer's browser tests need chromium: run 'sudo apt-get install -y chromium' (they fail without it)"; fi
}

setup() {
  local py
  py=$(find_python) || { say "Python 3.11 or 3.12 is needed (set NVP_PYTHON to its path)"; exit 1; }
  if ! have_libusb; then
    if may_apt && apt_install libusb-1.0-0; then say "installed libusb-1.0-0 (needed by open3d)"
    else say "open3d needs the system package libusb-1.0-0: run 'sudo apt-get install -y libusb-1.0-0' and re-run"; exit 1; fi
  fi
  if [ ! -x "$VENV/bin/python" ]; then
    if ! "$py" -m venv "$VENV" >/dev/null 2>&1; then
      rm -rf "$VENV"
      local ver; ver=$("$py" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
      if may_apt && apt_install "python${ver}-venv"; then "$py" -m venv "$VENV"
      else say "could not create a virtual environment: run 'sudo apt-get install -y python${ver}-venv' and re-run"; exit 1; fi
    fi
  fi
  local want have=""
  want=$(cat pyproject.toml | sha256sum | cut -c1-16)-$("$VENV/bin/python" -c 'import sys; print(sys.version.split()[0])')
  [ -f "$VENV/.nvp-install.stamp" ] && have=$(cat "$VENV/.nvp-install.stamp")
  if [ "$want" != "$have" ]; then
    say "installing nvp and its dependencies into .venv (about a minute the first time)"
    "$VENV/bin/python" -m pip install -q --disable-pip-version-check --upgrade pip >/dev/null 2>&1 || true
    if ! "$VENV/bin/python" -m pip install -q --disable-pip-version-check -e ".[all]" > "$VENV/pip-install.log" 2>&1 \
       || ! "$VENV/bin/python" -c 'import open3d, pinocchio, mink, ompl, pybullet, launch_scripts.cli' > /dev/null 2>> "$VENV/pip-install.log"; then
      grep -vE "is ignored: it is neither a file nor a directory" "$VENV/pip-install.log" | tail -n 25 >&2
      say "the installation did not complete (full log: .venv/pip-install.log)"; exit 1
    fi
    echo "$want" > "$VENV/.nvp-install.stamp"
  fi
}

# The house's contracts, checked rather than promised (configuration in pyproject.toml):
# ruff (lint and format) over the whole tree, import-linter's layer / independence / acyclic
# contracts, and mypy over the package (strict on nvp, planning.model, .solver, .formats).
checks() {
  local failed=0
  say "checks: ruff, ruff format, import contracts, mypy"
  "$VENV/bin/ruff" check --quiet . || { say "ruff found problems (fix them, or 'ruff check --fix .')"; failed=1; }
  "$VENV/bin/ruff" format --check --quiet . || { say "files need formatting: run '.venv/bin/ruff format .'"; failed=1; }
  "$VENV/bin/lint-imports" --no-logo --no-cache > "$VENV/lint-imports.log" 2>&1 \
    || { cat "$VENV/lint-imports.log" >&2; say "an import contract is broken (see above)"; failed=1; }
  "$VENV/bin/mypy" --no-error-summary --cache-dir "$VENV/.mypy_cache" || { say "mypy found type errors"; failed=1; }
  return $failed
}

cmd=${1:-demo}; [ $# -gt 0 ] && shift
case "$cmd" in
  setup) setup ;;
  demo)  setup; exec "$VENV/bin/nvp" episode "$@" ;;
  test)  setup; setup_browser; checks; exec "$VENV/bin/python" -m pytest "$@" ;;
  check) setup; checks ;;
  bench) setup; exec "$VENV/bin/python" -m bench "$@" ;;
  *) say "unknown command '$cmd' (use demo, test, check, bench or setup)"; exit 2 ;;
esac
