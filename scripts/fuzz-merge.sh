#!/usr/bin/env bash
# Keeps what a fuzz run learnt: merges the corpus a run grew (build-asan/corpus/<target>/, not in
# the repo) into the seed corpus tests/fuzz/corpus/<target>/ with libFuzzer's -merge=1, which
# adds only the inputs that reach coverage the seeds do not. The replay test (test_fuzz_replay)
# then runs every kept input in the normal suite, and CI's short fuzz run starts from there
# instead of from the hand-written seeds. Run it after scripts/fuzz.sh or fuzz-campaign.sh, with
# the fuzz targets built (it builds nothing), and commit tests/fuzz/corpus/.
#   scripts/fuzz-merge.sh [TARGET ...]     (corpus names: dronecan candump config specs tune;
#                                           default all)
# Environment: FUZZ_BUILD_DIR (default build-asan).
set -euo pipefail
cd "$(dirname "$0")/.."
build="${FUZZ_BUILD_DIR:-build-asan}"
declare -A exe=([dronecan]=fuzz_dronecan_frames [candump]=fuzz_candump_log
  [config]=fuzz_config_text [specs]=fuzz_spec_parsers [tune]=fuzz_tune_plan)
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(dronecan candump config specs tune)
for name in "${names[@]}"; do
  [ -n "${exe[$name]:-}" ] || { echo "fuzz-merge: unknown target '$name' (dronecan candump config specs tune)" >&2; exit 2; }
  program="$build/tests/fuzz/${exe[$name]}"
  [ -x "$program" ] || { echo "fuzz-merge: $program is not built (scripts/fuzz.sh builds it)" >&2; exit 2; }
  seeds="tests/fuzz/corpus/$name"
  grown="$build/corpus/$name"
  [ -d "$grown" ] || { echo "fuzz-merge: $name: no grown corpus in $grown (run scripts/fuzz.sh first)"; continue; }
  before=$(find "$seeds" -type f | wc -l)
  "$program" -merge=1 -max_len=4096 -timeout=120 -rss_limit_mb=2048 "$seeds" "$grown" \
    >"$build/$name-merge.log" 2>&1 || { echo "fuzz-merge: $name: merge failed, see $build/$name-merge.log" >&2; exit 1; }
  after=$(find "$seeds" -type f | wc -l)
  echo "fuzz-merge: $name: $after inputs in $seeds (+$((after - before))), $(du -sb "$seeds" | cut -f1) bytes"
done
