#!/usr/bin/env bash
# Installs every Debian package axisbench needs (idempotent), then configures and builds.
#   scripts/setup.sh [release|debug|asan]   (default: release, into build/)
set -euo pipefail
cd "$(dirname "$0")/.."
preset="${1:-release}"

packages=(
  build-essential cmake ninja-build lld git pkg-config ccache
  libeigen3-dev libboost-dev libcli11-dev libspdlog-dev libfmt-dev libtomlplusplus-dev
  nlohmann-json3-dev libgtest-dev libgmock-dev libbenchmark-dev
  python3 python3-matplotlib python3-numpy
  can-utils     # cansend: error frames for the bus-off case of the vcan stage
  clang-format  # scripts/format.sh, run by scripts/test.sh
  universal-ctags  # scripts/long-functions.sh, the test Layout.NoFunctionPastAScreen
  libjs-dygraphs  # the live view's plots, served from /usr/share/javascript/dygraphs
  chromium chromium-driver python3-selenium  # the live view's browser test (ctest -L browser)
)
# The asan preset is a clang build (ASan+UBSan, and the libFuzzer targets of scripts/fuzz.sh):
# libFuzzer ships in libclang-rt-*-dev.
[ "$preset" = asan ] && packages+=(clang libclang-rt-dev)
scripts/install-packages.sh "${packages[@]}"

. scripts/build-dir.sh
ninja_build_dir "$(case "$preset" in release) echo build ;; *) echo "build-$preset" ;; esac)"
cmake --preset "$preset" >/dev/null
cmake --build --preset "$preset" -j "$(nproc)"
