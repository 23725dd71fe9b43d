#!/usr/bin/env bash
# The whole benchmark report in one command, on any machine with a Vulkan device
# (a GPU, or lavapipe): the devices, every kernel variant, the kernel tuning
# sweep, the network at 224 and 512 (cold and warm), and the 16-image
# reconstruction, each printed with its device, driver and precision.
#   scripts/bench_device.sh [OUT_DIR]     # default: bench-report-<date>
# Environment: REGIST3R_BIN (default build/regist3r), REGIST3R_DEVICE (device
# index or name), REGIST3R_ICD (another driver's ICD manifest), WEIGHTS
# (auto|f32|f16, default auto), REPS (default 3), SKIP_RECONSTRUCT=1, TUNE=1
# (run `regist3r tune` first, so every later figure uses the tuned kernels).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
bin="${REGIST3R_BIN:-$root/build/regist3r}"
out="${1:-bench-report-$(date +%Y%m%d-%H%M%S)}"
weights="${WEIGHTS:-auto}"
reps="${REPS:-3}"
mkdir -p "$out"
[[ -x "$bin" ]] || { echo "bench_device: $bin is not built (scripts/setup.sh)" >&2; exit 1; }
run() {  # run NAME CMD...: tee the output into OUT/NAME.txt, with the command line first
  local name="$1"; shift
  echo "== $name: $*" | tee "$out/$name.txt"
  local start=$SECONDS
  "$@" 2>&1 | tee -a "$out/$name.txt"
  echo "== $name: $((SECONDS - start)) s wall" | tee -a "$out/$name.txt"
}
run devices "$bin" devices
if [[ "${TUNE:-0}" == 1 ]]; then run tune "$bin" tune --size 224x224,512x384 --weights "$weights"; fi
run kernels "$bin" bench kernels --variant all --reps "$reps"
run sweep "$bin" bench kernels --sweep --reps 2 --filter 'linear auto|conv|attention'
for size in 224x224 512x384; do
  run "model-regist3r-$size" "$bin" bench model --arch regist3r --random --size "$size" --reps "$reps" --weights "$weights"
  run "model-dust3r-$size" "$bin" bench model --arch dust3r --random --size "$size" --reps "$reps" --weights "$weights"
done
if [[ "${SKIP_RECONSTRUCT:-0}" != 1 ]]; then
  # Checkpoints (5 GB) and the scene go to the script's work folder, not the report.
  REGIST3R_BIN="$bin" run reconstruct "$root/scripts/bench_reconstruct.sh" "${TMPDIR:-/tmp}/regist3r-bench-reconstruct" \
    --weights "$weights"
fi
echo "bench_device: report in $out/"
