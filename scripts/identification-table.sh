#!/usr/bin/env bash
# Regenerates the figures of docs/identification.md's "Results on the built-in emulator"
# section (every figure of the docs comes from a script): `axisbench identify
# --virtual-clock` on nine rigs of known J and p, six seeds at the nominal rig, a PRBS
# excitation and the noise off; tools/identification_table.py does the work.
#
#   scripts/identification-table.sh [BUILD_DIR] [--doc docs/identification.md]
#
# About a minute on 2 cores (virtual clock: machine load changes the time, not the figures).
# Output in $ID_TABLE_OUT (default a new /tmp/axisbench-id-table.XXXX). Not part of CI.
set -euo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/campaign-args.sh"
campaign_args identification-table doc "$@"
out="${ID_TABLE_OUT:-$(mktemp -d /tmp/axisbench-id-table.XXXX)}"
exec /usr/bin/python3 "$repo/tools/identification_table.py" --axisbench "$axisbench" --out "$out" \
  --jobs "${ID_TABLE_JOBS:-2}" --commit "$(git -C "$repo" rev-parse --short HEAD 2>/dev/null || echo '?')" \
  "${doc[@]}"
