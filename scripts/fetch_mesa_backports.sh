#!/usr/bin/env bash
# Unpacks a second lavapipe (Mesa from Debian's bookworm-backports suite) into a
# folder beside the stock driver, without installing it system-wide, and writes
# an ICD file that points at it. Used for per-driver benchmarks and the optional
# test run under another driver:
#   scripts/fetch_mesa_backports.sh [DIR]        # default: /opt/regist3r-mesa-backports
#   REGIST3R_ICD=DIR/lvp_icd.json ctest --test-dir build   (or any regist3r command)
# The stock driver stays the default for everything else (CI included).
set -euo pipefail
dir="${1:-/opt/regist3r-mesa-backports}"
mkdir -p "$dir/apt/lists/partial" "$dir/apt/archives/partial" "$dir/root"
src="$dir/apt/backports.sources"
cat >"$src" <<SRC
Types: deb
URIs: http://deb.debian.org/debian
Suites: bookworm-backports
Components: main
Signed-By: /usr/share/keyrings/debian-archive-keyring.gpg
SRC
apt_opts=(-o "Dir::Etc::sourcelist=$src" -o "Dir::Etc::sourceparts=-" -o "Dir::State::Lists=$dir/apt/lists"
          -o "Dir::Cache::archives=$dir/apt/archives" -o "APT::Get::List-Cleanup=0")
apt-get "${apt_opts[@]}" update -qq
# The package list of the suite only; the stock lists are untouched.
(cd "$dir/apt/archives" && apt-get "${apt_opts[@]}" download mesa-vulkan-drivers/bookworm-backports)
for deb in "$dir"/apt/archives/*.deb; do dpkg -x "$deb" "$dir/root"; done
icd_src=$(find "$dir/root/usr/share/vulkan/icd.d" -name 'lvp_icd*.json' | head -n 1)
[[ -n "$icd_src" ]] || { echo "fetch_mesa_backports: no lvp_icd json in the package" >&2; exit 1; }
lib=$(find "$dir/root" -name 'libvulkan_lvp.so' | head -n 1)
sed -E "s#\"library_path\": *\"[^\"]*\"#\"library_path\": \"$lib\"#" "$icd_src" >"$dir/lvp_icd.json"
ver=$(dpkg-deb -f "$(ls "$dir"/apt/archives/mesa-vulkan-drivers_*.deb | head -n 1)" Version)
echo "fetch_mesa_backports: Mesa $ver lavapipe in $dir/root; ICD file $dir/lvp_icd.json"
