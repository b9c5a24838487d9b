#!/usr/bin/env bash
# Builds everything, checks that the sources follow .clang-format (scripts/format.sh), and runs
# every test: the CTest suite (unit, whole-session and process tests), then the real-SocketCAN
# stage on vcan (directly, or in a qemu VM when this kernel has no vcan).
#   scripts/test.sh [release|asan]
set -euo pipefail
cd "$(dirname "$0")/.."
preset="${1:-release}"
scripts/setup.sh "$preset"
scripts/format.sh
ctest --preset "$preset" -j "$(nproc)"
build_dir=build
[ "$preset" = release ] || build_dir="build-$preset"
scripts/vcan-tests.sh "$build_dir"
