#!/usr/bin/env bash
# Builds everything and runs every test (CTest).   scripts/test.sh [release|asan]
set -euo pipefail
cd "$(dirname "$0")/.."
preset="${1:-release}"
scripts/setup.sh "$preset"
ctest --preset "$preset" -j "$(nproc)"
