#!/usr/bin/env bash
# The layering of README.md's "Layout", checked on the sources and on the CMake link graph:
# every file includes headers of its own component or of those below it only (and config.hpp no
# emulator header), every axisbench target links only targets of the components below it, exit
# codes are known to bench/cli/ alone, and the procedures print nothing themselves.
#   scripts/check-layers.sh [ROOT]   (default: this checkout; the tests run it on a copy)
# Exit 1 with each offending line named.
set -euo pipefail
cd "${1:-$(dirname "$0")/..}"

# The components, top to bottom (README.md, "Layout"): folder, and what each may include and
# link besides itself. Its headers are axisbench/<name>/, its library axisbench_<name>.
# live and procedures sit side by side (SessionWatcher, in session/, is their one meeting
# point), as do session and analysis: neither of a pair includes the other.
declare -A folder=(
  [cli]=bench/cli [live]=bench/live [procedures]=bench/procedures [session]=bench/session
  [analysis]=bench/analysis [record]=bench/record [config]=bench/config
  [platform]=bench/platform [emulator]=plant_emulator [control]=control
  [rigbus]=drivers/rigbus [dronecan]=drivers/dronecan [transport]=drivers/transport
  [devices]=drivers/devices [can]=drivers/can
)
components=(cli live procedures session analysis record config platform
            emulator control rigbus dronecan transport devices can)
libraries="emulator control rigbus dronecan transport devices can"
declare -A below=(
  [cli]="live procedures session analysis record config platform $libraries"
  [live]="session analysis record config platform $libraries"
  [procedures]="session analysis record config platform $libraries"
  [session]="record config platform $libraries"
  [analysis]="record config platform $libraries"
  [record]="config platform $libraries"
  [config]="platform $libraries"
  [platform]="$libraries"
  # plant_emulator/ depends on control/ (the shared model types) and drivers/ only.
  [emulator]="control rigbus dronecan transport devices can"
  [control]=""
  # drivers/: the bus layer on the codec, the transports and the devices; those on CAN frames.
  [rigbus]="dronecan transport devices can"
  [dronecan]="can"
  [transport]="can"
  [devices]=""
  [can]=""
)
# Targets that are not a component's library, and the component they belong to.
declare -A target_component=([axisbench]=cli [plant-emulator]=cli [axisbench_bench]=cli)
# Link items that are not layers: the warning flags every target takes.
not_layers="axisbench_warnings"

status=0
fail() {  # heading [offending lines]
  echo "$1"; [ -z "${2:-}" ] || echo "$2"; status=1
}
allowed_regex() {  # component: its include names as regex alternatives
  local names="$1 ${below[$1]}"
  echo "${names// /|}" | sed 's/|*$//'
}

# Includes: each component's files include their own headers and those below only.
all_names=$(IFS='|'; echo "${!folder[*]}")
for c in "${components[@]}"; do
  [ -d "${folder[$c]}" ] || { fail "layering: no folder ${folder[$c]} for $c"; continue; }
  bad=$(grep -rnE '#include ["<]axisbench/[a-z_]+/' "${folder[$c]}" \
          | grep -vE "#include [\"<]axisbench/($(allowed_regex "$c"))/" || true)
  [ -z "$bad" ] || fail "layering: ${folder[$c]} includes a component it may not ($c may include: ${below[$c]:-nothing else}):" "$bad"
done
# config.hpp keeps the emulator out of every file that reads a config: of the config's headers
# only emulator_config.hpp, for the code that builds an emulator, includes the emulator's.
bad=$(grep -rnE '#include ["<]axisbench/emulator/' bench/config/include \
        | grep -v '^bench/config/include/axisbench/config/emulator_config.hpp:' || true)
[ -z "$bad" ] || fail "layering: a config header other than emulator_config.hpp includes the emulator:" "$bad"
# Every source file lies in a component's folder (a new folder is added to the table above).
sources=$(find bench control drivers plant_emulator -name '*.cpp' -o -name '*.hpp' | sort)
bad=$(echo "$sources" | grep -vE "^($(printf '%s/|' "${folder[@]}" | sed 's/|$//'))" || true)
[ -z "$bad" ] || fail "layering: sources outside every component of scripts/check-layers.sh:" "$bad"
bad=$(grep -rnoE '#include ["<]axisbench/[a-z_]+/' bench control drivers plant_emulator \
        | grep -vE "axisbench/($all_names)/$" || true)
[ -z "$bad" ] || fail "layering: includes of no known component:" "$bad"

# The CMake link graph: each target_link_libraries call, joined onto one line.
links=$(find bench control drivers plant_emulator -name CMakeLists.txt | sort | while read -r f; do
  awk -v file="$f" '
    /target_link_libraries\(/ { call = ""; line = FNR; open = 1 }
    open { call = call " " $0 }
    open && /\)/ { sub(/.*target_link_libraries\(/, "", call); sub(/\).*/, "", call)
                   print file ":" line ":" call; open = 0 }' "$f"
done)
while IFS= read -r entry; do
  [ -n "$entry" ] || continue
  where=${entry%%:*}; rest=${entry#*:}; where="$where:${rest%%:*}"; call=${rest#*:}
  read -r target items <<<"$call"
  component=${target_component[$target]:-${target#axisbench_}}
  if [ -z "${folder[$component]:-}" ]; then
    fail "layering: $where: target $target is of no component (add it to scripts/check-layers.sh)"
    continue
  fi
  for item in $items; do
    item=${item/axisbench::/axisbench_}
    case "$item" in axisbench_*) ;; *) continue ;; esac
    [[ " $not_layers " == *" $item "* ]] && continue
    name=${item#axisbench_}
    [[ " $component ${below[$component]} " == *" $name "* ]] && continue
    fail "layering: $where: $target links $item ($component may link: ${below[$component]:-nothing else})" ""
  done
done <<<"$links"

bad=$(grep -rn 'kExit\|axisbench/cli/cli.hpp' bench plant_emulator drivers control \
        | grep -v '^bench/cli/' || true)
[ -z "$bad" ] || fail "exit codes outside bench/cli/:" "$bad"
# Procedures never print: their words go through ProcedureOutput, which the command line shows.
bad=$(grep -rnE 'std::(cout|cerr|clog)|[^a-z_]printf\(|fmt::print\(|<iostream>' bench/procedures || true)
[ -z "$bad" ] || fail "printing in bench/procedures/:" "$bad"
[ $status -eq 0 ] && echo "layering: every include and every link runs down the layers of README.md"
exit $status
