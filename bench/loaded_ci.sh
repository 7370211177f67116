#!/usr/bin/env bash
# Issue 15, item 7: `bash .ci/run` on a fresh clone, N times in a row, beside two busy-loop
# processes; stops at the first failure. Usage: bench/loaded_ci.sh [REV] [N] [OUT_DIR].
# One line per run in OUT_DIR/log.txt (rev, exit code, seconds, pytest's last line), each run's
# output in OUT_DIR/runK.out. About 20-30 min a run on this 2-core machine.
set -u
REV=${1:-HEAD}
N=${2:-5}
OUT=${3:-runs/loaded-ci}
REPO=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$OUT" && OUT=$(cd "$OUT" && pwd)
CLONE=$(mktemp -d /tmp/holostep-loaded-ci.XXXXXX)
python3 -c 'while True: pass' & B1=$!
python3 -c 'while True: pass' & B2=$!
trap 'kill $B1 $B2 2>/dev/null; rm -rf "$CLONE"' EXIT
for i in $(seq 1 "$N"); do
  rm -rf "$CLONE/src" && git clone -q "$REPO" "$CLONE/src" && git -C "$CLONE/src" checkout -q "$REV"
  start=$(date +%s)
  (cd "$CLONE/src" && CI=true bash .ci/run) > "$OUT/run$i.out" 2>&1
  rc=$?
  echo "run $i rev $(git -C "$CLONE/src" rev-parse --short HEAD) rc=$rc $(( $(date +%s) - start )) s $(tail -1 "$OUT/run$i.out")" >> "$OUT/log.txt"
  [ $rc -ne 0 ] && exit $rc
done
