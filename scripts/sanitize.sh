#!/usr/bin/env bash
# The multithreaded parts under ThreadSanitizer: builds into build-tsan/ (the tsan preset)
# and runs the test programs that exercise threads -- the recorder thread and the
# real-time built-in emulator (test_session, test_faults), real processes with signals
# (test_process), the in-process bus (test_transport), the live view's server thread and ring
# against sessions (test_live). test_no_alloc is left out: it replaces
# operator new, which TSan's runtime also intercepts.
#   scripts/sanitize.sh tsan [GTEST_FILTER]
# Exit status: 0 when every program passed with no TSan report.
# Environment: SANITIZE_JOBS (build parallelism, default 2), SANITIZE_BUILD_DIR (build-tsan).
set -euo pipefail
cd "$(dirname "$0")/.."
kind="${1:-}"
filter="${2:-*}"
[ "$kind" = tsan ] || { echo "usage: scripts/sanitize.sh tsan [GTEST_FILTER]   (ASan+UBSan: scripts/test.sh asan)" >&2; exit 2; }
build="${SANITIZE_BUILD_DIR:-build-tsan}"
jobs="${SANITIZE_JOBS:-2}"
scripts/install-packages.sh clang ninja-build lld
# Two lanes (the machine's 2 cores), led by the two longest programs under TSan (test_faults
# 26 s, test_process 23 s).
lane_a=(test_faults test_session test_transport)
lane_b=(test_process test_live)
programs=("${lane_a[@]}" "${lane_b[@]}")

# The tsan preset: clang, as the asan preset (it compiles these sources in about 40 % of gcc's
# time: 13 s against 33 s for tests/bench/test_session.cpp under a sanitizer), line tables all a
# report's stack needs, warnings not errors (the gcc build keeps them honest).
. scripts/build-dir.sh
ninja_build_dir "$build"
cmake --preset tsan -B "$build" >/dev/null
nice cmake --build "$build" -j "$jobs" --target "${programs[@]}" axisbench

# halt_on_error: the first race fails the program (and its exit status) at once.
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 history_size=4 ${TSAN_OPTIONS:-}"
# Each program's result is printed when it ends.
run_program() {
  local p="$1" log="$build/tsan-$1.log"
  if ! (cd "$build/tests" && "./$p" --gtest_filter="$filter" >"$PWD/../tsan-$p.log" 2>&1); then
    echo "sanitize: tsan: $p FAILED (log: $log)" >&2
    grep -m 40 -A 30 'WARNING: ThreadSanitizer' "$log" >&2 || tail -n 40 "$log" >&2
    return 1
  fi
  grep -E '^\[  (PASSED|SKIPPED) ' "$log" | sed "s/^/sanitize: tsan: $p: /"
}
lane() {
  local p lane_status=0
  for p in "$@"; do run_program "$p" || lane_status=1; done
  return "$lane_status"
}
status=0
lane "${lane_a[@]}" & first=$!
lane "${lane_b[@]}" & second=$!
wait "$first" || status=1
wait "$second" || status=1
[ "$status" -eq 0 ] && echo "sanitize: tsan: OK (${programs[*]})"
exit "$status"
