#!/usr/bin/env bash
# One-command set-up on a fresh Debian 12 machine: installs the Debian packages
# regist3r-vk needs (idempotent), configures and builds into ./build, installs the
# glTF validator the tests use (npm), and ends by reconstructing the bundled
# example (examples/room) with tiny random checkpoints.
#   scripts/setup.sh                 # packages + Release build + the example run
#   SKIP_APT=1 scripts/setup.sh      # no package step
#   SKIP_EXAMPLE=1 scripts/setup.sh  # no example run
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  build-essential cmake            # compiler and build system
  libvulkan-dev                    # Vulkan loader and headers
  mesa-vulkan-drivers              # lavapipe: the CPU Vulkan device used by tests and CI
  glslc                            # GLSL -> SPIR-V compiler (shaderc) run by the build
  spirv-tools                      # spirv-val / spirv-dis for inspecting shaders
  vulkan-validationlayers          # Khronos validation layer: the test suite fails on any message
  vulkan-tools                     # vulkaninfo, for diagnosing drivers
  libeigen3-dev                    # CPU linear algebra (poses, alignment)
  libjpeg62-turbo-dev              # JPEG decoding with libjpeg-turbo's warnings heard (truncated/corrupt files fail)
  libpng-dev                       # PNG decoding through libpng directly, likewise
  libopencv-dev                    # WebP/TIFF/BMP decoding, image writing, PnP (SQPnP RANSAC)
  libstb-dev                       # stb_image_write for small image outputs
  libnanoflann-dev                 # nanoflann (header only): `bench eval` times it against our k-d tree
  nlohmann-json3-dev               # JSON (safetensors headers, configs, cameras.json)
  libssl-dev                       # SHA-256 of the inputs a partial run is bound to (OpenSSL)
  libopenmpi-dev openmpi-bin       # several machines: mpirun -n R regist3r reconstruct (Open MPI)
  libgtest-dev googletest          # unit tests
  colmap                           # tests read our COLMAP export back with `colmap model_analyzer`
  libtinygltf-dev                  # scene.glb writer (header-only) and the tests' glTF reader
  libjs-three                      # three.js r111, inlined into viewer.html when it is written
  chromium chromium-driver         # the viewer's test opens it in headless chromium (WebDriver)
  nodejs                           # runs the Khronos glTF validator (npm gltf-validator) in the tests
)

if [[ "${SKIP_APT:-0}" != 1 ]]; then
  missing=()
  for p in "${PACKAGES[@]}"; do
    [[ "$p" == \#* ]] && continue
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  if ((${#missing[@]})); then
    SUDO=""
    [[ $(id -u) -ne 0 ]] && SUDO=sudo
    echo "setup: installing ${missing[*]}"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
  fi
fi

JOBS=${JOBS:-$(nproc)}
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j "$JOBS"
echo "setup: built build/regist3r"

# The Khronos glTF validator (npm, no dependencies) for the tests' scene.glb
# checks, in build/node/node_modules (tests/CMakeLists.txt points there). Debian's
# nodejs comes without npm, which is then installed from Debian too.
GLTF_VALIDATOR=gltf-validator@2.0.0-dev.3.10
if [[ ! -f build/node/node_modules/gltf-validator/package.json ]]; then
  if ! command -v npm > /dev/null && [[ "${SKIP_APT:-0}" != 1 ]]; then
    SUDO=""
    [[ $(id -u) -ne 0 ]] && SUDO=sudo
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends npm
  fi
  if command -v npm > /dev/null &&
     npm install --silent --no-audit --no-fund --prefix build/node "$GLTF_VALIDATOR"; then
    echo "setup: installed $GLTF_VALIDATOR in build/node"
  else
    echo "setup: could not install $GLTF_VALIDATOR with npm: the glTF checks skip (and fail under CI)" >&2
  fi
fi

# The newcomer run: the bundled example (five 256x192 renders of a synthetic
# room, examples/room) through the whole pipeline with tiny random-weight
# checkpoints: it shows that everything works here, not what the networks can do
# (random weights make meaningless geometry; see the README for real checkpoints).
if [[ "${SKIP_EXAMPLE:-0}" != 1 ]]; then
  EXAMPLE=build/example
  mkdir -p "$EXAMPLE/models"
  for arch in dust3r regist3r; do
    [[ -f "$EXAMPLE/models/$arch-tiny.safetensors" ]] ||
      build/regist3r make-random-checkpoint --tiny --arch "$arch" --out "$EXAMPLE/models/$arch-tiny.safetensors" > /dev/null
  done
  # --focal 233: the renders' focal (200 px at 256x192) at the processed 224
  # crops; --min-conf 0: a random network's focal estimate and confidences mean
  # nothing, so without these PnP would fail and the cloud be empty.
  build/regist3r reconstruct --images examples/room --size 224 --focal 233 --min-conf 0 --overwrite \
    --dust3r "$EXAMPLE/models/dust3r-tiny.safetensors" --regist3r "$EXAMPLE/models/regist3r-tiny.safetensors" \
    --output "$EXAMPLE/room" 2> "$EXAMPLE/room.log" || { cat "$EXAMPLE/room.log" >&2; exit 1; }
  grep -E "^(warning|[0-9]+ images)" "$EXAMPLE/room.log" || true
  echo "setup: the example's output is in $PWD/$EXAMPLE/room (log: $EXAMPLE/room.log)"
  if [[ -f "$EXAMPLE/room/viewer.html" ]]; then
    echo "setup: open it in a browser: file://$PWD/$EXAMPLE/room/viewer.html"
  fi
fi
