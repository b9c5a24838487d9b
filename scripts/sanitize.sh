#!/usr/bin/env bash
# The multithreaded parts under ThreadSanitizer: builds into build-tsan/ (-fsanitize=thread,
# no preset) and runs the test programs that exercise threads -- the recorder thread and the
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
scripts/install-packages.sh clang
programs=(test_transport test_session test_faults test_process test_live)

# clang, as the asan preset: it compiles these sources in about 40 % of gcc's time (13 s against
# 33 s for tests/bench/test_session.cpp under a sanitizer), and line tables are all a report's
# stack needs. Warnings are not errors here: the gcc build keeps them honest.
flags="-fsanitize=thread -fno-omit-frame-pointer"
cmake -S . -B "$build" -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -gline-tables-only -DNDEBUG" -DAXISBENCH_BENCHMARKS=OFF \
  -DAXISBENCH_WERROR=OFF -DCMAKE_CXX_FLAGS="$flags" -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=thread" \
  >/dev/null
nice cmake --build "$build" -j "$jobs" --target "${programs[@]}" axisbench

# halt_on_error: the first race fails the program (and its exit status) at once.
export TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1 history_size=4 ${TSAN_OPTIONS:-}"
status=0
for p in "${programs[@]}"; do
  echo "sanitize: tsan: $p"
  log="$build/tsan-$p.log"
  if ! (cd "$build/tests" && "./$p" --gtest_filter="$filter" >"$PWD/../tsan-$p.log" 2>&1); then
    status=1
    echo "sanitize: tsan: $p FAILED (log: $log)" >&2
    grep -m 40 -A 30 'WARNING: ThreadSanitizer' "$log" >&2 || tail -n 40 "$log" >&2
  else
    grep -E '^\[  (PASSED|SKIPPED) ' "$log" | sed "s/^/sanitize: tsan: $p: /"
  fi
done
[ "$status" -eq 0 ] && echo "sanitize: tsan: OK (${programs[*]})"
exit "$status"
