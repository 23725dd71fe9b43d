#!/usr/bin/env bash
# Host memory and time of `reconstruct` as the collection grows: crops of a few
# real images (the bundled example and, where present, the golden cases'
# photos), the tiny golden networks at 224 (generated tiny ones without the
# golden data), one fresh process per collection size.
#   scripts/bench_scale.sh [COUNTS] [more `regist3r bench scale` flags]
# COUNTS defaults to 250,1000,2000. Prints a table of images, seconds per
# stage and peak host RSS. MIN_CONF (default 0: every pixel of every image
# enters PnP and the cloud) is reconstruct's --min-conf.
set -euo pipefail
cd "$(dirname "$0")/.."
COUNTS=${1:-250,1000,2000}
shift || true
BIN=${REGIST3R_BIN:-build/regist3r}
GOLDEN=${REGIST3R_GOLDEN_DIR:-../shared/golden}
WORK=build/bench_scale
mkdir -p "$WORK"
if [[ -f "$GOLDEN/dust3r_tiny/model.pth" && -f "$GOLDEN/regist3r_tiny/model.pth" ]]; then
  DUST3R=$GOLDEN/dust3r_tiny/model.pth REGIST3R=$GOLDEN/regist3r_tiny/model.pth
  echo "bench_scale: the tiny golden networks ($GOLDEN)"
else
  for arch in dust3r regist3r; do
    [[ -f "$WORK/$arch-tiny.safetensors" ]] ||
      "$BIN" make-random-checkpoint --tiny --arch "$arch" --out "$WORK/$arch-tiny.safetensors" > /dev/null
  done
  DUST3R=$WORK/dust3r-tiny.safetensors REGIST3R=$WORK/regist3r-tiny.safetensors
  echo "bench_scale: generated tiny networks (no golden data at $GOLDEN)"
fi
SOURCES=(--source examples/room)
[[ -d "$GOLDEN/pipeline_tiny" ]] && SOURCES+=(--source "$GOLDEN/pipeline_tiny")
# --focal/--min-conf: random networks' focal estimates and confidences mean
# nothing (as in the bundled example); PnP still runs on every image.
exec "$BIN" bench scale "${SOURCES[@]}" --counts "$COUNTS" --dust3r "$DUST3R" --regist3r "$REGIST3R" --work "$WORK" \
  --arg=--focal --arg=233 --arg=--min-conf --arg="${MIN_CONF:-0}" "$@"
