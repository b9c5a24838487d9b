# Sourced by the scripts that configure a build folder (setup.sh, fuzz.sh, sanitize.sh,
# cross-arm64.sh).
# ninja_build_dir DIR: forgets DIR's configuration when another generator made it (the presets
# were Unix Makefiles before Ninja, and cmake refuses to switch generators in place); the
# objects stay, and ccache makes the rebuild cheap.
ninja_build_dir() {
  local cache="$1/CMakeCache.txt"
  if [ -f "$cache" ] && ! grep -qx 'CMAKE_GENERATOR:INTERNAL=Ninja' "$cache"; then
    echo "$(basename "$0"): $1 was configured for another generator: configuring it for Ninja" >&2
    rm -rf "$cache" "$1/CMakeFiles"
  fi
}
