#!/usr/bin/env bash
# Installs those of the named Debian packages that are not installed yet (apt-get update, then
# apt-get install; through sudo when not root). Every script of the project that needs a
# package installs it with this, so a fresh Debian machine needs nothing by hand.
#   scripts/install-packages.sh [--no-recommends] PACKAGE...
set -euo pipefail
apt_options=()
if [ "${1:-}" = --no-recommends ]; then
  apt_options+=(--no-install-recommends)
  shift
fi
missing=()
for p in "$@"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
[ ${#missing[@]} -eq 0 ] && exit 0
sudo=""
[ "$(id -u)" -ne 0 ] && sudo="sudo"
echo "install-packages: installing ${missing[*]}" >&2
$sudo apt-get update -qq
DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq "${apt_options[@]}" "${missing[@]}" >/dev/null
