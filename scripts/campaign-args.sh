# Sourced by the campaign scripts (compare-controllers, noise-budget, identification-table,
# live-load, loop-timing, performance; none in CI): their common arguments, [BUILD_DIR] and,
# where the script splices a section into a page, [--doc FILE].
#   campaign_args NAME doc|nodoc "$@"
# Sets repo (the checkout), build (BUILD_DIR, default $repo/build), doc (the array `--doc FILE`,
# or empty) and axisbench (the built program); exits 2 with a message naming NAME when an
# argument is wrong or axisbench is not built.
campaign_args() {
  local name=$1 takes_doc=$2
  shift 2
  repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
  build="$repo/build"
  doc=()
  while [[ $# -gt 0 ]]; do
    case "$1" in
      --doc)
        [[ $takes_doc = doc ]] || { echo "$name: no --doc option (usage in the script's header)" >&2; exit 2; }
        [[ $# -ge 2 ]] || { echo "$name: --doc needs a FILE" >&2; exit 2; }
        doc=(--doc "$2")
        shift 2 ;;
      *)
        [[ -d $1 ]] || { echo "$name: build folder $1 not found" >&2; exit 2; }
        build="$(cd "$1" && pwd)"
        shift ;;
    esac
  done
  axisbench="$build/bench/axisbench"
  [[ -x "$axisbench" ]] || { echo "$name: $axisbench not found; build first (scripts/setup.sh)" >&2; exit 2; }
}
