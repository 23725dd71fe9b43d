#!/usr/bin/env bash
# One-command set-up on a fresh Debian 12 machine: installs the Debian packages
# regist3r-vk needs (idempotent), configures and builds into ./build.
#   scripts/setup.sh            # packages + Release build
#   SKIP_APT=1 scripts/setup.sh # build only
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
  nlohmann-json3-dev               # JSON (safetensors headers, configs, cameras.json)
  libgtest-dev googletest          # unit tests
  colmap                           # tests read our COLMAP export back with `colmap model_analyzer`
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
