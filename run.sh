#!/usr/bin/env bash
# One entry point for a fresh machine. It installs what it needs, then runs the job.
#   ./run.sh reproduce [activestereo reproduce options]   the paper's comparison (results/paper)
#   ./run.sh test [pytest options]                          the test suite (2 workers)
#   ./run.sh setup                                          only install
# Safe to run twice: each step checks first and says what it does.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")"

VENV=${ACTIVESTEREO_VENV:-.venv}
PY=${PYTHON:-python3}

say() { printf '[run.sh] %s\n' "$*"; }

find_libllvm() {
    local f
    for f in /usr/lib/x86_64-linux-gnu/libLLVM.so.19* /usr/lib/aarch64-linux-gnu/libLLVM.so.19* \
             /usr/lib/llvm-19/lib/libLLVM.so* /usr/lib/*/libLLVM-19.so*; do
        [ -e "$f" ] && { echo "$f"; return 0; }
    done
    return 1
}

ensure_llvm() {
    if find_libllvm >/dev/null; then
        say "libLLVM 19 found ($(find_libllvm)): Mitsuba's LLVM backend is available."
        return
    fi
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        say "Installing Debian's libllvm19 (Mitsuba's fast CPU backend, llvm_ad_mono)..."
        apt-get update -qq || say "apt-get update failed; trying the install anyway"
        if DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libllvm19 >/dev/null; then
            say "libllvm19 installed."
        else
            say "Could not install libllvm19: renders will use Mitsuba's slower scalar_rgb variant."
        fi
    else
        say "libLLVM 19 not found and not root: renders will use Mitsuba's slower scalar_rgb variant."
        say "(As root: apt-get install libllvm19.)"
    fi
}

ensure_venv() {
    if [ ! -x "$VENV/bin/python" ]; then
        say "Creating the Python environment in $VENV ..."
        "$PY" -m venv "$VENV"
    fi
    local stamp="$VENV/.installed-stamp"
    if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ]; then
        say "Installing the package and its dependencies into $VENV (first time: a few minutes)..."
        "$VENV/bin/python" -m pip install -q --upgrade pip
        # cv2 comes from opencv-contrib-python-headless (it adds cv2.structured_light); the plain
        # builds install the same cv2 files, so one left from an older set-up must go first
        if "$VENV/bin/python" -m pip show -q opencv-python-headless >/dev/null 2>&1 \
                || "$VENV/bin/python" -m pip show -q opencv-python >/dev/null 2>&1; then
            say "Replacing opencv-python(-headless) by opencv-contrib-python-headless (the same cv2 plus contrib)..."
            "$VENV/bin/python" -m pip uninstall -q -y opencv-python-headless opencv-python
            "$VENV/bin/python" -m pip uninstall -q -y opencv-contrib-python-headless 2>/dev/null || true
        fi
        "$VENV/bin/python" -m pip install -q -e ".[dev]"
        touch "$stamp"
        say "Python environment ready."
    else
        say "Python environment $VENV is up to date."
    fi
}

cmd=${1:-}
[ $# -gt 0 ] && shift
case "$cmd" in
    setup)
        ensure_llvm; ensure_venv ;;
    reproduce)
        ensure_llvm; ensure_venv
        say "Running: activestereo reproduce $*"
        exec "$VENV/bin/activestereo" reproduce "$@" ;;
    test)
        ensure_llvm; ensure_venv
        # two workers (pytest-xdist) by default: a cold run spends most of its time in numba's
        # compiles, and tests/conftest.py orders the files so each worker compiles different
        # kernels; ACTIVESTEREO_TEST_WORKERS=0 runs in one process
        workers=${ACTIVESTEREO_TEST_WORKERS:-2}
        xdist=()
        [ "$workers" != 0 ] && xdist=(-n "$workers" --dist loadfile --no-loadscope-reorder)
        say "Running the test suite: pytest ${xdist[*]} $*"
        exec "$VENV/bin/python" -m pytest "${xdist[@]}" "$@" ;;
    *)
        echo "usage: ./run.sh {reproduce|test|setup} [options]" >&2
        exit 2 ;;
esac
