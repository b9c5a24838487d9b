#!/usr/bin/env bash
# scripts/check-layers.sh refuses each kind of violation: on a copy of the sources with one
# planted, it exits 1 naming the offending file (or CMake call); on the copy as it is, it passes.
#   tests/layout/check_layers_test.sh SOURCE_DIR
set -euo pipefail
source_dir=$1
check=$source_dir/scripts/check-layers.sh
work=$(mktemp -d "${TMPDIR:-/tmp}/check-layers.XXXXXX")
trap 'rm -rf "$work"' EXIT
failures=0

fresh_copy() {
  rm -rf "$work/tree" && mkdir -p "$work/tree"
  cp -r "$source_dir"/{bench,control,drivers,plant_emulator} "$work/tree/"
}
expect_refused() {  # what, expected text in the output; the violation is planted in $work/tree
  local what=$1 expected=$2 out rc=0
  out=$("$check" "$work/tree" 2>&1) || rc=$?
  if [ "$rc" -ne 1 ] || [[ "$out" != *"$expected"* ]]; then
    echo "FAIL: $what: exit $rc, expected 1 and \"$expected\" in:"; echo "$out"
    failures=$((failures + 1))
  else
    echo "ok: $what"
  fi
}
plant_include() {  # file (in the copy), header
  echo "#include \"$2\"" >>"$work/tree/$1"
}
plant_link() {  # CMakeLists.txt (in the copy), target, extra library
  sed -i -E "s/target_link_libraries\\($2( |\$)/target_link_libraries($2 $3\\1/" "$work/tree/$1"
  grep -q "target_link_libraries($2 $3" "$work/tree/$1" || { echo "FAIL: no call for $2 in $1"; exit 1; }
}

fresh_copy
out=$("$check" "$work/tree") || { echo "FAIL: the unchanged copy is refused:"; echo "$out"; exit 1; }
echo "ok: the unchanged copy passes"

cases=(
  "live includes procedures|bench/live/src/live_page.cpp|axisbench/procedures/session_runner.hpp"
  "procedures includes live|bench/procedures/src/tune.cpp|axisbench/live/live_server.hpp"
  "session includes analysis|bench/session/src/profile.cpp|axisbench/analysis/report.hpp"
  "config includes record|bench/config/src/config_load.cpp|axisbench/record/session_row.hpp"
  "config.hpp includes the emulator|bench/config/include/axisbench/config/config.hpp|axisbench/emulator/rig_model.hpp"
  "control includes drivers|control/src/axis_model.cpp|axisbench/dronecan/messages.hpp"
  "control includes the emulator|control/src/axis_model.cpp|axisbench/emulator/rig_model.hpp"
  "the emulator includes a bench layer|plant_emulator/src/rig_model.cpp|axisbench/config/config.hpp"
  "dronecan includes rigbus|drivers/dronecan/src/messages.cpp|axisbench/rigbus/bench_node.hpp"
  "transport includes dronecan|drivers/transport/src/transport.cpp|axisbench/dronecan/messages.hpp"
  "devices includes can|drivers/devices/src/mixer.cpp|axisbench/can/frame.hpp"
  "an unknown component|drivers/can/src/candump.cpp|axisbench/nowhere/x.hpp"
)
for c in "${cases[@]}"; do
  IFS='|' read -r what file header <<<"$c"
  fresh_copy
  plant_include "$file" "$header"
  expect_refused "$what" "$file"
done

links=(
  "live links procedures|bench/CMakeLists.txt|axisbench_live|axisbench_procedures"
  "session links analysis|bench/CMakeLists.txt|axisbench_session|axisbench_analysis"
  "control links transport|control/CMakeLists.txt|axisbench_control|axisbench_transport"
  "dronecan links rigbus, by its alias|drivers/dronecan/CMakeLists.txt|axisbench_dronecan|axisbench::rigbus"
  "the emulator links config|plant_emulator/CMakeLists.txt|axisbench_emulator|axisbench_config"
)
for c in "${links[@]}"; do
  IFS='|' read -r what file target library <<<"$c"
  fresh_copy
  plant_link "$file" "$target" "$library"
  expect_refused "$what" "$file"
done

fresh_copy
mkdir -p "$work/tree/drivers/newbus/src" && touch "$work/tree/drivers/newbus/src/x.cpp"
expect_refused "a source folder of no component" "drivers/newbus/src/x.cpp"
fresh_copy
echo 'add_library(axisbench_extra x.cpp)
target_link_libraries(axisbench_extra PUBLIC axisbench_can)' >>"$work/tree/drivers/can/CMakeLists.txt"
expect_refused "a target of no component" "axisbench_extra"
fresh_copy
echo 'int f() { return kExitAborted; }' >>"$work/tree/bench/session/src/profile.cpp"
expect_refused "an exit code outside bench/cli" "bench/session/src/profile.cpp"
fresh_copy
echo 'void g() { std::cout << 1; }' >>"$work/tree/bench/procedures/src/tune.cpp"
expect_refused "a print in bench/procedures" "bench/procedures/src/tune.cpp"

[ "$failures" -eq 0 ] || { echo "$failures violation(s) not refused"; exit 1; }
echo "check-layers: every planted violation refused"
