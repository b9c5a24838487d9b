#!/usr/bin/env bash
# clang-tidy (.clang-tidy: the naming rules and a few bug checks) over the C++ sources of the
# build, with its compile_commands.json. Each finding is listed once (a header's findings come
# from every file that includes it); exit 1 when there is any, 0 when there is none.
#   scripts/clang-tidy.sh [--build DIR] [-j N]                 every source file of the build
#   scripts/clang-tidy.sh [--build DIR] [-j N] --changed BASE  the files changed against BASE
#     (git diff BASE, the work tree included): changed sources, and for each changed header one
#     source that includes it (a header's findings show in any file that includes it)
#   --list: only print the files it would check
# DIR defaults to build/ (scripts/setup.sh makes it); clang-tidy is installed when missing.
set -euo pipefail
cd "$(dirname "$0")/.."
build=build jobs=$(nproc) base="" list=false
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build=$2; shift 2 ;;
    -j) jobs=$2; shift 2 ;;
    --changed) base=${2:?"--changed needs a base (a commit or branch)"}; shift 2 ;;
    --list) list=true; shift ;;
    *) echo "clang-tidy.sh: unknown argument '$1' (--build DIR, -j N, --changed BASE, --list)" >&2; exit 2 ;;
  esac
done
[ -f "$build/compile_commands.json" ] || {
  echo "clang-tidy.sh: no $build/compile_commands.json (scripts/setup.sh configures the build)" >&2
  exit 2
}
if [ -n "$base" ] && ! git rev-parse --verify -q "$base^{commit}" >/dev/null; then
  echo "clang-tidy.sh: --changed $base: no such commit here" >&2
  exit 2
fi
command -v clang-tidy >/dev/null || scripts/install-packages.sh clang-tidy

# The project's sources in the build, relative to this checkout.
top=$(pwd)
mapfile -t compiled < <(python3 -c '
import json, os, sys
top = sys.argv[2]
for e in json.load(open(sys.argv[1])):
    f = os.path.realpath(os.path.join(e["directory"], e["file"]))
    if f.startswith(top + "/") and not f.startswith(os.path.realpath(sys.argv[3]) + "/"):
        print(os.path.relpath(f, top))
' "$build/compile_commands.json" "$top" "$build" | sort -u)

if [ -z "$base" ]; then
  files=("${compiled[@]}")
else
  mapfile -t changed < <(git diff --name-only --diff-filter=d "$base" -- '*.cpp' '*.hpp' | sort -u)
  files=()
  for f in "${changed[@]}"; do
    if [[ "$f" == *.cpp ]]; then
      printf '%s\n' "${compiled[@]}" | grep -qxF "$f" && files+=("$f")
      continue
    fi
    # A header: one compiled source that includes it, directly or not, as the build's
    # dependency files (*.o.d) say.
    dep=$(grep -rlF --include='*.o.d' "/$f" "$build" 2>/dev/null | head -1 || true)
    [ -n "$dep" ] || continue
    src=$(awk '{ for (i = 1; i <= NF; i++) if ($i ~ /\.cpp$/) { print $i; exit } }' "$dep")
    for c in "${compiled[@]}"; do
      if [[ "$src" == "$c" || "$src" == */"$c" ]]; then files+=("$c"); break; fi
    done
  done
  mapfile -t files < <(printf '%s\n' "${files[@]}" | sed '/^$/d' | sort -u)
fi
if [ ${#files[@]} -eq 0 ]; then
  echo "clang-tidy: no source file to check"; exit 0
fi
if $list; then printf '%s\n' "${files[@]}"; exit 0; fi

# GCC's flags in compile_commands.json that clang does not know are no finding; the compiler's
# own warnings are the builds' (GCC here, clang in the fuzz build), not clang-tidy's.
out=$(mktemp -d "${TMPDIR:-/tmp}/clang-tidy.XXXXXX")
trap 'rm -rf "$out"' EXIT
start=$(date +%s)
printf '%s\n' "${files[@]}" | xargs -P "$jobs" -I{} sh -c \
  'clang-tidy --quiet -p "$1" --extra-arg=-Wno-everything "$2" >"$3/$(echo "$2" | tr / _).log" 2>&1 || true' \
  _ "$build" {} "$out"
# A tool failure (a file that does not parse) is a finding too: it hides the file's others.
findings=$(cat "$out"/*.log | grep -E '^[^ ]+:[0-9]+:[0-9]+: (warning|error):' \
             | sed "s|^$top/||" | sort -u || true)
errors=$(cat "$out"/*.log | grep -E '^Error while processing' | sort -u || true)
count=$(printf '%s' "$findings" | grep -c . || true)
if [ -n "$findings" ]; then
  # Each finding with the lines clang-tidy shows under it (the source line and the caret).
  for log in "$out"/*.log; do cat "$log"; done | awk -v top="$top/" '
    /^[^ ]+:[0-9]+:[0-9]+: (warning|error):/ { sub("^" top, ""); key = $0; show = !(key in seen); seen[key] = 1 }
    /^[^ ]+:[0-9]+:[0-9]+: note:/ { sub("^" top, "") }
    show'
fi
[ -z "$errors" ] || echo "$errors"
echo "clang-tidy: $count finding(s) in ${#files[@]} file(s), $(($(date +%s) - start)) s"
[ "$count" -eq 0 ] && [ -z "$errors" ]
