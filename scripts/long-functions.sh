#!/usr/bin/env bash
# Lists the function definitions longer than N lines (from the line naming the function to its
# closing brace, both counted), longest first, then how many per file and in all. The extents
# come from Universal Ctags' C++ parser (its `end:` field), so a brace in a string or a comment
# does not fool the count; a lambda counts toward the function that holds it.
#   scripts/long-functions.sh [--check] [-n N] [PATH...]   N: 60; PATHs: bench drivers control
#                                                            plant_emulator
# Exit 0: a measure. With --check, a gate (the test Layout.NoFunctionPastAScreen): exit 1 when a
# function other than the declarative tables below is longer than N lines.
set -euo pipefail
cd "$(dirname "$0")/.."
limit=60
check=0
# Declarative tables: one line per entry, longer than a screen by nature (file:function).
exempt=("bench/config/src/config_keys.cpp:config_keys")
while [ $# -gt 0 ]; do
  case "$1" in
    --check) check=1; shift ;;
    -n) [[ ${2:-} =~ ^[0-9]+$ ]] || { echo "long-functions: -n needs a number of lines" >&2; exit 2; }
        limit=$2; shift 2 ;;
    *) break ;;
  esac
done
[ $# -eq 0 ] && set -- bench drivers control plant_emulator
command -v ctags >/dev/null || scripts/install-packages.sh universal-ctags
ctags --version 2>/dev/null | grep -q 'Universal Ctags' ||
  { echo "long-functions: needs Universal Ctags (Debian package universal-ctags)" >&2; exit 2; }
list=$(mktemp)
trap 'rm -f "$list"' EXIT
# One tag line per definition: name, file, pattern, kind, then key:value fields.
find "$@" -type f \( -name '*.cpp' -o -name '*.hpp' -o -name '*.h' \) -print0 | sort -z |
  xargs -0 ctags -f - --language-force=C++ --kinds-C++=f --fields=+ne |
  awk -F'\t' -v limit="$limit" '
    {
      line = 0; end = 0; owner = ""
      for (i = 5; i <= NF; i++) {
        if ($i ~ /^line:/) line = substr($i, 6)
        else if ($i ~ /^end:/) end = substr($i, 5)
        else if ($i ~ /^(class|struct):/) { owner = $i; sub(/.*[:]/, "", owner) }
      }
      n = end - line + 1
      if (line == 0 || end == 0 || n <= limit) next
      printf "%5d %s:%d %s%s\n", n, $2, line, owner == "" ? "" : owner "::", $1
    }' | sort -k1,1nr -k2,2 >"$list"
cat "$list"
echo "per file:"
awk '{ split($2, a, ":"); n[a[1]]++ } END { for (f in n) printf "%5d %s\n", n[f], f }' "$list" |
  sort -k1,1nr -k2,2
echo "$(wc -l <"$list") functions over $limit lines in $*"
[ "$check" -eq 1 ] || exit 0
over=$(awk -v exempt="${exempt[*]}" '
  BEGIN { n = split(exempt, e, " "); for (i = 1; i <= n; i++) skip[e[i]] = 1 }
  { split($2, a, ":"); if (!((a[1] ":" $3) in skip)) print }' "$list")
if [ -n "$over" ]; then
  echo "long-functions: $(echo "$over" | wc -l) function(s) over $limit lines: split them into named steps" >&2
  echo "$over" >&2
  exit 1
fi
