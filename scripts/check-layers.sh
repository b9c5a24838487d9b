#!/usr/bin/env bash
# The layering of README.md's "Layout", checked on the sources: every file includes headers of
# its own layer or of the layers below it only, exit codes are known to bench/cli/ alone, and the
# procedures print nothing themselves.
# Exit 1 with each offending line named.
set -euo pipefail
cd "$(dirname "$0")/.."
# Top to bottom; a layer may include itself and anything after it.
layers=(cli live procedures session analysis record config platform)
# The libraries under bench/ (control, drivers, plant_emulator) never include a bench layer.
status=0
check() {  # folder, allowed include prefixes (regex alternatives)
  local folder=$1 allowed=$2 bad
  bad=$(grep -rnE '#include "axisbench/(cli|live|procedures|session|analysis|record|config|platform)/' \
          "$folder" | grep -vE "#include \"axisbench/($allowed)/" || true)
  if [ -n "$bad" ]; then
    echo "layering: $folder includes a layer above it:"; echo "$bad"; status=1
  fi
}
for i in "${!layers[@]}"; do
  allowed=$(IFS='|'; echo "${layers[*]:$i}")
  # session and analysis sit side by side: neither includes the other.
  [ "${layers[$i]}" = session ] && allowed=$(echo "$allowed" | sed 's/|analysis//')
  check "bench/${layers[$i]}" "$allowed"
done
for lib in control drivers plant_emulator; do check "$lib" "none"; done
bad=$(grep -rn 'kExit\|axisbench/cli/cli.hpp' bench plant_emulator drivers control \
        | grep -v '^bench/cli/' || true)
if [ -n "$bad" ]; then echo "exit codes outside bench/cli/:"; echo "$bad"; status=1; fi
# Procedures never print: their words go through ProcedureOutput, which the command line shows.
bad=$(grep -rnE 'std::(cout|cerr|clog)|[^a-z_]printf\(|fmt::print\(|<iostream>' bench/procedures || true)
if [ -n "$bad" ]; then echo "printing in bench/procedures/:"; echo "$bad"; status=1; fi
[ $status -eq 0 ] && echo "layering: every include runs down the layers of README.md"
exit $status
