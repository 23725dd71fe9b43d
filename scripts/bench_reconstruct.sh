#!/usr/bin/env bash
# The issue-#6 end-to-end benchmark: `regist3r reconstruct` on 16 images at 224
# with full-size random-weight DUSt3R and Regist3R checkpoints, written here by
# the generator (never committed). Prints the reconstruct summary: per-stage
# times, total, views/min, peak device and host memory, FLOPs saved.
#   scripts/bench_reconstruct.sh [WORKDIR] [extra reconstruct options...]
# Images: the 16 real images of ../shared/golden (pipeline_tiny and preprocess);
# their content does not matter for timing random weights. Set REGIST3R_BIN to
# use another binary, BENCH_ENC_DEPTH to shrink the encoders for a quick check.
# --focal 224 --min-conf 1: random weights give no usable focal estimate and
# low confidences; this way PnP runs on every image as it would on real ones.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
bin="${REGIST3R_BIN:-$root/build/regist3r}"
golden="${REGIST3R_GOLDEN_DIR:-$root/../shared/golden}"
work="${1:-${TMPDIR:-/tmp}/regist3r-bench-reconstruct}"
shift || true
mkdir -p "$work"
depth_args=()
if [[ -n "${BENCH_ENC_DEPTH:-}" ]]; then depth_args=(--enc-depth "$BENCH_ENC_DEPTH"); fi
tag="${BENCH_ENC_DEPTH:-full}"
# Same seed for both: the target encoder tensors have the same names, so they
# get the same values, as Regist3R's frozen encoder is DUSt3R's.
for arch in dust3r regist3r; do
  ckpt="$work/$arch-$tag.safetensors"
  [[ -s "$ckpt" ]] || "$bin" make-random-checkpoint --arch "$arch" --seed 1 "${depth_args[@]}" --out "$ckpt"
done
images=()
for f in "$golden"/pipeline_tiny/*.jpg "$golden"/preprocess/*.jpg "$golden"/preprocess/*.png; do images+=("$f"); done
if (( ${#images[@]} < 16 )); then
  echo "bench_reconstruct: need 16 images under $golden (pipeline_tiny, preprocess), found ${#images[@]}" >&2
  exit 1
fi
"$bin" reconstruct --size 224 --dust3r "$work/dust3r-$tag.safetensors" --regist3r "$work/regist3r-$tag.safetensors" \
  --focal 224 --min-conf 1 --output "$work/out" --overwrite "$@" --images "${images[@]:0:16}"
