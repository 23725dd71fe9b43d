#!/usr/bin/env bash
# Builds the libFuzzer targets (clang, AddressSanitizer + UndefinedBehaviorSanitizer)
# into build-fuzz/ and runs each for a fixed time:
#   fuzz_checkpoint  the checkpoint readers (pickle, .pth zip, safetensors, configs)
#   fuzz_image       the image loader (header probe, JPEG/PNG decoders, EXIF, preprocessing)
#
#   scripts/fuzz.sh                  # 60 s per target
#   FUZZ_SECONDS=600 scripts/fuzz.sh # longer
#   FUZZ_TARGETS=fuzz_image scripts/fuzz.sh
#
# The corpus each run grows is kept in build-fuzz/fuzz-work/TARGET/corpus (later
# runs start from it); the seeds of fuzz/seeds/NAME are read as well. A finding
# (crash, sanitizer report, timeout, out-of-memory) stops that target, leaves the
# input in build-fuzz/fuzz-work/TARGET/findings/ and makes the script exit 1.
# Needs clang and libclang-rt-14-dev (Debian).
set -euo pipefail
cd "$(dirname "$0")/.."

SECONDS_PER_TARGET=${FUZZ_SECONDS:-60}
TARGETS=(${FUZZ_TARGETS:-fuzz_checkpoint fuzz_image})
BUILD=${FUZZ_BUILD_DIR:-build-fuzz}
WORK=$BUILD/fuzz-work
LAUNCHER=()
command -v ccache >/dev/null && LAUNCHER=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache)

cmake -S . -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ -DREGIST3R_FUZZ=ON \
  -DREGIST3R_BUILD_TESTS=OFF "${LAUNCHER[@]}" >/dev/null
cmake --build "$BUILD" -j "${JOBS:-$(nproc)}" --target "${TARGETS[@]}"

status=0
summary=()
for target in "${TARGETS[@]}"; do
  corpus=$WORK/$target/corpus
  findings=$WORK/$target/findings
  mkdir -p "$corpus" "$findings"
  seeds=()
  [[ -d fuzz/seeds/${target#fuzz_} ]] && seeds=("fuzz/seeds/${target#fuzz_}")
  log=$WORK/$target.log
  echo "fuzz: $target for ${SECONDS_PER_TARGET} s (log: $log)"
  rc=0
  "$BUILD/fuzz/$target" -max_total_time="$SECONDS_PER_TARGET" -rss_limit_mb=2048 -timeout=10 -max_len=65536 \
    -print_final_stats=1 -artifact_prefix="$findings/" "$corpus" "${seeds[@]}" >"$log" 2>&1 || rc=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  found=$(find "$findings" -type f | wc -l)
  line="$target: ${execs:-?} executions (${rate:-?}/s), corpus $(find "$corpus" -type f | wc -l) inputs, $found finding(s)"
  if ((rc != 0)); then
    status=1
    line+=" - stopped with status $rc: $(grep -m1 -E '^(==[0-9]+==ERROR|SUMMARY|.*runtime error)' "$log" || true)"
  fi
  summary+=("$line")
done
printf '%s\n' "${summary[@]}"
exit $status
