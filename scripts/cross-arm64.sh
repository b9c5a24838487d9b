#!/usr/bin/env bash
# The arm64 rig computer (a Raspberry Pi class board running Debian), checked from an amd64
# Debian machine: installs Debian's cross compiler and the arm64 builds of the project's
# libraries (multiarch), cross-builds axisbench, plant-emulator and the test programs labelled
# `arch` into build-arm64/ (cmake --preset arm64, cmake/toolchain-aarch64.cmake), runs them under
# qemu-user, then one short virtual-clock session and its report under qemu. With an amd64
# build in build/ (scripts/setup.sh), the same session is also run natively and the two
# session.csv files are compared.
#   scripts/cross-arm64.sh [--no-tests]
# Exit status: 0 when the build, the tests and the session all passed.
# Environment: CROSS_JOBS (build parallelism, default nproc).
set -euo pipefail
cd "$(dirname "$0")/.."
run_tests=1
[ "${1:-}" = --no-tests ] && run_tests=0
jobs="${CROSS_JOBS:-$(nproc)}"
build=build-arm64
start=$(date +%s)
stage_start=$start
stage() {
  local now
  now=$(date +%s)
  echo "cross-arm64: $1 ($((now - stage_start)) s)"
  stage_start=$now
}

# 1. Packages. Header-only libraries are Architecture: all (Eigen, CLI11, nlohmann-json): the
# native packages serve both builds. The compiled ones (and Boost, whose -dev is per
# architecture) come as :arm64 beside the amd64 ones. Google Benchmark is left out: the
# benchmark programs are measurements of the build machine, not checks (AXISBENCH_BENCHMARKS
# is OFF in the preset). python3 + matplotlib: `axisbench report` runs the plotting scripts,
# which the emulated process starts as host programs.
if ! dpkg --print-foreign-architectures | grep -qx arm64; then
  sudo=""
  [ "$(id -u)" -ne 0 ] && sudo="sudo"
  $sudo dpkg --add-architecture arm64
fi
scripts/install-packages.sh --no-recommends \
  cmake ninja-build lld git ccache crossbuild-essential-arm64 qemu-user \
  libeigen3-dev libcli11-dev nlohmann-json3-dev \
  libboost-dev:arm64 libfmt-dev:arm64 libspdlog-dev:arm64 libtomlplusplus-dev:arm64 \
  libgtest-dev:arm64 libgmock-dev:arm64 \
  python3 python3-matplotlib python3-numpy
stage "packages"

# 2. Cross build (through ccache like the native one: CMakeLists.txt sets the launcher).
. scripts/build-dir.sh
ninja_build_dir build-arm64
cmake --preset arm64 >/dev/null
# The test programs labelled `arch` (tests/CMakeLists.txt: the codecs, the controllers and the
# emulator's numerics, the config and CSV parsers, the threads of the recorder and the bus); the
# rest of the suite checks what this architecture does not change (command lines, documents,
# processes), and the release build on amd64 runs it.
nice cmake --build --preset arm64 -j "$jobs" --target axisbench plant-emulator arch_tests
stage "build"
# ctest and the session below run the arm64 programs through this (the toolchain file's
# CMAKE_CROSSCOMPILING_EMULATOR): the multiarch arm64 loader and libc, never the cross
# toolchain's loader with them (cmake/toolchain-aarch64.cmake says why).
qemu=(qemu-aarch64)
# 3. The `arch` tests under qemu-user (none of them execs a child process or needs a browser).
if [ "$run_tests" -eq 1 ]; then
  ctest --preset arm64 -j "$jobs" -L arch
  stage "ctest -L arch under qemu-aarch64"
fi
# 4. One short virtual-clock session and its report, under qemu.
out="$build/session-check"
rm -rf "$out"
"${qemu[@]}" "$build/bench/axisbench" simulate --duration 8 --seed 7 --out "$out/arm64"
"${qemu[@]}" "$build/bench/axisbench" report "$out/arm64" --out "$out/report"
stage "virtual-clock session and report under qemu-aarch64"
check="$out/arm64"
[ -f "$check/report.md" ] || { echo "cross-arm64: the arm64 session wrote no report.md" >&2; exit 1; }
grep -q '"end_state": *"disarmed"' "$check/session.json" ||
  { echo "cross-arm64: the arm64 session did not end disarmed (session.json)" >&2; exit 1; }

# 5. The same session on the amd64 build, when there is one, and the two session.csv compared
# (compute_us left out: the wall time a step took differs from run to run on any machine).
# Not a failure when they differ: see the note printed.
native=build/bench/axisbench
if [ -x "$native" ]; then
  "$native" simulate --duration 8 --seed 7 --out "$out/amd64" --quiet --no-report >/dev/null
  python3 - "$out/amd64/session.csv" "$check/session.csv" <<'PY'
import csv, sys
rows = [list(csv.reader(open(p))) for p in sys.argv[1:]]
head = rows[0][0]
keep = [i for i, c in enumerate(head) if c != "compute_us"]
a, b = ([[r[i] for i in keep] for r in t[1:]] for t in rows)
cols = [head[i] for i in keep]
same = next((k for k, (x, y) in enumerate(zip(a, b)) if x != y), None)
print(f"cross-arm64: session.csv amd64 {len(a)} rows, arm64 {len(b)} rows", end="")
if same is None and len(a) == len(b):
    print(": byte-identical (compute_us left out)")
    sys.exit(0)
differ = sum(x != y for x, y in zip(a, b))
print(f"; identical up to row {same} (t_s {a[same][0]}), {differ} rows differ")
for c, x, y in zip(cols, a[same], b[same]):
    if x != y:
        print(f"cross-arm64:   first difference {c}: amd64 {x} arm64 {y}")
worst = {}
for x, y in zip(a, b):
    for c, u, v in zip(cols, x, y):
        try:
            d = abs(float(u) - float(v))
        except ValueError:
            continue
        worst[c] = max(worst.get(c, 0.0), d)
big = sorted(((d, c) for c, d in worst.items() if d > 0), reverse=True)[:4]
print("cross-arm64:   largest differences: " + ", ".join(f"{c} {d:.3g}" for d, c in big))
PY
fi
stage "comparison with the amd64 build"
echo "cross-arm64: OK in $(($(date +%s) - start)) s"
