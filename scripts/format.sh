#!/usr/bin/env bash
# clang-format (.clang-format) over the tracked C++ sources.
#   scripts/format.sh          check: list the files that differ, exit 1 if any
#   scripts/format.sh --fix    rewrite them in place
# scripts/test.sh runs the check, so a change that drifts from the format fails the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
command -v clang-format >/dev/null || { echo "format: clang-format missing (scripts/setup.sh installs it)" >&2; exit 2; }
mapfile -t files < <(git ls-files '*.cpp' '*.hpp')
if [ "${1:-}" = --fix ]; then
  clang-format -i "${files[@]}"
  exit 0
fi
drifted=()
for f in "${files[@]}"; do
  clang-format --dry-run --Werror "$f" >/dev/null 2>&1 || drifted+=("$f")
done
if [ ${#drifted[@]} -gt 0 ]; then
  echo "format: ${#drifted[@]} file(s) differ from .clang-format (scripts/format.sh --fix):" >&2
  printf '  %s\n' "${drifted[@]}" >&2
  exit 1
fi
echo "format: ${#files[@]} files follow .clang-format"
