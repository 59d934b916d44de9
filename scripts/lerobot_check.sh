#!/usr/bin/env bash
# Check that datasets made by `more-ros bag2dataset` work with LeRobot's own code.
#
#   bash scripts/lerobot_check.sh        # install (first run only), convert bags/sample, check
#
# Builds a separate virtual environment, .venv-lerobot (LEROBOT_VENV overrides; git-ignored),
# with LeRobot beside the CPU build of torch that this machine has on disk; converts bags/sample
# with this project's converter (the project's .venv, made by `make install` if missing), once
# with PNG images and once with --videos; then runs scripts/lerobot_check.py in the LeRobot venv,
# which prints one PASS / FAIL line per LeRobot operation. Exit status 1 on any failure.
# Not part of `make test`. LeRobot's own log (and any traceback) goes to $LOG.
#
# Why the install looks the way it does:
# - LeRobot 0.4.4 is the newest release for Python 3.11 (0.5 and later need Python >= 3.12, for
#   which the package index has only a multi-GB CUDA build of torch).
# - LeRobot 0.4.4 declares torch < 2.11 and torchvision < 0.26; the CPU torch on disk is 2.13.0.
#   So LeRobot goes in with --no-deps, after torch==2.13.0, and what its dataset code imports is
#   listed here within the ranges LeRobot declares (an unpinned torch would pull a CUDA build).
# - numpy < 2.3: what LeRobot 0.4.4's own requirements resolve to (opencv-python-headless < 4.13
#   needs numpy < 2.3). numpy 2.4 refuses float() of a 1-element array, which LeRobot's
#   save_episode does for every shape-(1,) feature (next.reward, ...).
# - No torchvision matches torch 2.13.0 here (PyPI's fails to import: "operator torchvision::nms
#   does not exist"); lerobot_check.py puts a stand-in module in its place (see its docstring).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
PYTHON="${PYTHON:-python3}"
VENV="${LEROBOT_VENV:-$ROOT/.venv-lerobot}"
LEROBOT_VERSION="${LEROBOT_VERSION:-0.4.4}"
STAMP="$VENV/.installed-$LEROBOT_VERSION"
WORK="$(mktemp -d "${TMPDIR:-/tmp}/lerobot-check.XXXXXX")"
LOG="${LOG:-$WORK/lerobot.log}"
trap 'rm -rf "$WORK"' EXIT
start=$(date +%s)

if [ ! -f "$STAMP" ]; then
    echo "== installing LeRobot $LEROBOT_VERSION into $VENV"
    test -x "$VENV/bin/python" || "$PYTHON" -m venv "$VENV"
    pip=("$VENV/bin/python" -m pip install --quiet --disable-pip-version-check)
    "${pip[@]}" --upgrade pip wheel
    "${pip[@]}" torch==2.13.0  # the CPU build, from this machine's disk: nothing below may replace it
    "${pip[@]}" --no-deps "lerobot==$LEROBOT_VERSION"
    "${pip[@]}" torch==2.13.0 "numpy>=2.0,<2.3" \
        "datasets>=4.0.0,<5.0.0" "huggingface-hub>=0.34.2,<0.36.0" "av>=15.0.0,<16.0.0" \
        "packaging>=24.2,<26.0" "draccus==0.10.0" "deepdiff>=7.0.1,<9.0.0" "jsonlines>=4.0.0,<5.0.0" \
        "termcolor>=2.4.0,<4.0.0" "accelerate>=1.10.0,<2.0.0" "imageio>=2.34.0,<3.0.0" \
        "einops>=0.8.0,<0.9.0" pandas pyarrow pillow tqdm
    touch "$STAMP"
    echo "== installed in $(( $(date +%s) - start )) s"
fi

test -x .venv/bin/more-ros || make install
export SVT_LOG=1  # SVT-AV1 prints its whole configuration otherwise
for kind in png video; do
    flags=()
    [ "$kind" = video ] && flags=(--videos)
    t0=$(date +%s.%N)
    .venv/bin/more-ros bag2dataset bags/sample --out "$WORK/$kind" --no-progress "${flags[@]}"
    t1=$(date +%s.%N)
    size=$(du -sb "$WORK/$kind" | cut -f1)
    printf '== %s: %.2f MB in %.1f s (the whole command)\n' "$kind" "$(echo "$size / 1048576" | bc -l)" \
        "$(echo "$t1 - $t0" | bc -l)"
done

status=0
"$VENV/bin/python" scripts/lerobot_check.py --png "$WORK/png" --video "$WORK/video" 2>"$LOG" || status=$?
if [ "$status" != 0 ]; then
    echo "== LeRobot's log, last lines ($LOG):"
    tail -n 40 "$LOG"
fi
echo "== lerobot_check: $(( $(date +%s) - start )) s in all"
exit "$status"
