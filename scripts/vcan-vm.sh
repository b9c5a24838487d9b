#!/usr/bin/env bash
# Runs a shell command inside a throwaway qemu VM that has SocketCAN (DESIGN.md §4): a Debian
# kernel (apt-get download linux-image-*-amd64, unpacked, not installed) and a busybox initramfs
# holding the given files, their shared libraries and iproute2's ip/tc. In the VM the modules
# can, can-raw, vcan and sch_tbf are loaded and vcan0 and vcan1 are up before COMMAND runs.
#
#   scripts/vcan-vm.sh [OPTIONS] -- COMMAND...
#
# COMMAND (its words joined by spaces) is a command line for busybox sh, run in /tmp with
# stdin from /dev/null; its stdout and stderr come to this script's stdout. /proc, /sys, /dev,
# /dev/pts and /dev/shm are mounted; the whole root (tmpfs) is writable.
#
# Options:
#   --file HOST_PATH[:VM_PATH]  copy a file or directory into the VM (repeatable). ELF binaries
#                               bring their shared libraries and dynamic loader (found with ldd;
#                               libraries loaded with dlopen must be given as files too). Default
#                               VM_PATH: /bin/NAME for an executable file, /data/NAME otherwise.
#                               The folders of the given files come first in the VM's PATH.
#   --collect VM_DIR:HOST_DIR   after COMMAND (also when it fails), copy VM_DIR's contents into
#                               HOST_DIR (created if needed; repeatable, up to 20). Each is a tar
#                               written to a raw virtio disk (sparse file, VCAN_VM_COLLECT_SIZE,
#                               default 4G) and unpacked on the host. Not on timeout.
#   --timeout SECONDS           kill the VM after SECONDS (default 600): exit status 124
#   --module NAME               also load kernel module NAME and its dependencies (repeatable)
#   --mem SIZE                  guest memory (default 1024M)      --smp N  vCPUs (default 2)
#   --verbose                   also show the boot console (kernel messages, module loading)
#   -h, --help                  this text
#
# Exit status: COMMAND's; 124 on timeout; 125 when the VM could not be set up or never reported
# COMMAND's status. Timing lines and diagnostics go to stderr, prefixed "vcan-vm:".
#
# Environment: VCAN_VM_CACHE  cache folder (default ${XDG_CACHE_HOME:-$HOME/.cache}/axisbench-vm)
#              VCAN_VM_KERNEL_PKG  kernel package (default: what linux-image-amd64 depends on)
#              VCAN_VM_APPEND  extra kernel command line   VCAN_VM_COLLECT_SIZE  see --collect
#
# The VM's console is a serial tty: COMMAND's stdout and stderr arrive merged, and programs see
# a terminal (line-buffered stdio). Its clocksource is the TSC (tsc=reliable): clock_gettime
# costs ~60 ns there instead of ~2 us with the HPET.
#
# Plain emulation (no KVM) runs code ~15-20x slower than the host and a process start costs
# ~25 ms: give tests in the VM timing limits that allow for it.
#
# Example: scripts/vcan-vm.sh --file /usr/bin/cansend --file /usr/bin/candump -- \
#            'candump -n 1 vcan0 & sleep 1; cansend vcan0 123#DEADBEEF; wait'
set -euo pipefail

readonly default_modules=(can can-raw vcan sch_tbf)
readonly host_packages=(qemu-system-x86 busybox-static cpio xz-utils iproute2 can-utils kmod)

log() { printf 'vcan-vm: %s\n' "$*" >&2; }
die() { log "error: $*"; exit 125; }
is_elf() { [[ -f $1 ]] && [[ $(head -c 4 "$1" | od -An -tx1 | tr -d ' \n') == 7f454c46 ]]; }
usage() { sed -n '2,/^set -euo/{/^set -euo/d;s/^# \{0,1\}//;p}' "$0"; }

as_root() {
  if [[ $(id -u) -eq 0 ]]; then "$@"
  elif command -v sudo >/dev/null; then sudo "$@"
  else die "need root (or sudo) to run: $*"
  fi
}

# ---------------------------------------------------------------- arguments
timeout_s=600 mem=1024M smp=2 verbose=0
files=() collects=() extra_modules=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --file) [[ $# -ge 2 ]] || die "--file needs HOST_PATH[:VM_PATH]"; files+=("$2"); shift 2 ;;
    --file=*) files+=("${1#*=}"); shift ;;
    --collect) [[ $# -ge 2 ]] || die "--collect needs VM_DIR:HOST_DIR"; collects+=("$2"); shift 2 ;;
    --collect=*) collects+=("${1#*=}"); shift ;;
    --timeout) [[ $# -ge 2 ]] || die "--timeout needs SECONDS"; timeout_s=$2; shift 2 ;;
    --timeout=*) timeout_s=${1#*=}; shift ;;
    --module) [[ $# -ge 2 ]] || die "--module needs NAME"; extra_modules+=("$2"); shift 2 ;;
    --mem) [[ $# -ge 2 ]] || die "--mem needs SIZE"; mem=$2; shift 2 ;;
    --smp) [[ $# -ge 2 ]] || die "--smp needs N"; smp=$2; shift 2 ;;
    --verbose|-v) verbose=1; shift ;;
    -h|--help) usage; exit 0 ;;
    --) shift; break ;;
    *) die "unknown argument '$1' (the command goes after --; see --help)" ;;
  esac
done
[[ $# -gt 0 ]] || die "no command given (usage: $0 [OPTIONS] -- COMMAND...)"
[[ ${#collects[@]} -eq 0 ]] || extra_modules+=(virtio_pci virtio_blk)
command_line="$*"
[[ $timeout_s =~ ^[0-9]+$ && $timeout_s -gt 0 ]] || die "--timeout must be a positive integer, got '$timeout_s'"
[[ $smp =~ ^[0-9]+$ && $smp -gt 0 ]] || die "--smp must be a positive integer, got '$smp'"

# ---------------------------------------------------------------- host packages
command -v dpkg-query >/dev/null || die "this script needs a Debian-based host (dpkg/apt)"
"$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/install-packages.sh" --no-recommends "${host_packages[@]}"
export PATH="$PATH:/usr/sbin:/sbin"
for tool in qemu-system-x86_64 cpio xz ldd ip tc depmod flock timeout base64; do
  command -v "$tool" >/dev/null || die "'$tool' not found after installing packages"
done
[[ -x /bin/busybox ]] || die "/bin/busybox missing (package busybox-static)"

# ---------------------------------------------------------------- kernel (cached)
cache=${VCAN_VM_CACHE:-${XDG_CACHE_HOME:-${HOME:-/tmp}/.cache}/axisbench-vm}
mkdir -p "$cache"

resolve_kernel_pkg() {
  if [[ -n ${VCAN_VM_KERNEL_PKG:-} ]]; then printf '%s\n' "$VCAN_VM_KERNEL_PKG"; return; fi
  apt-cache depends linux-image-amd64 2>/dev/null \
    | sed -n 's/^ *Depends: \(linux-image-[^ ]*-amd64\)$/\1/p' | head -n 1
}
pkg_version() {
  apt-cache show --no-all-versions "$1" 2>/dev/null | sed -n 's/^Version: //p' | head -n 1
}

# "PACKAGE VERSION" of the kernel to boot. apt-cache takes ~1 s a call, so the answer is kept
# in the cache until apt's package lists change.
resolve_kernel() {
  local memo=$cache/.resolved-${VCAN_VM_KERNEL_PKG:-default} pkg ver
  if [[ -s $memo && $memo -nt /var/lib/apt/lists && $memo -nt /var/cache/apt/pkgcache.bin ]]; then
    cat "$memo"; return
  fi
  pkg=$(resolve_kernel_pkg)
  [[ -n $pkg ]] || return 0
  ver=$(pkg_version "$pkg")
  [[ -n $ver ]] || return 0
  printf '%s %s\n' "$pkg" "$ver" | tee "$memo"
}

# Finds the kernel package and version, downloads and unpacks it into the cache once.
# Sets kdir (cache folder of this kernel). Runs under the cache lock.
prepare_kernel() {
  local pkg='' ver=''
  read -r pkg ver < <(resolve_kernel) || true
  if [[ -z $pkg || -z $ver ]]; then
    if [[ -z ${VCAN_VM_KERNEL_PKG:-} && -L $cache/current && -f $cache/current/vmlinuz ]]; then
      kdir=$(readlink -f "$cache/current")
      log "apt knows no linux-image-amd64; using the cached kernel $(basename "$kdir")"
      return
    fi
    log "apt lists lack ${VCAN_VM_KERNEL_PKG:-linux-image-amd64}: running apt-get update"
    as_root apt-get update -qq
    read -r pkg ver < <(resolve_kernel) || true
    [[ -n $pkg && -n $ver ]] \
      || die "cannot resolve the kernel package (apt-cache depends linux-image-amd64; apt-cache show)"
  fi
  kdir=$cache/${pkg}_$ver
  if [[ -f $kdir/vmlinuz && -f $kdir/modules.dep && -f $kdir/kernel.deb && -f $kdir/kver ]]; then
    ln -sfn "$(basename "$kdir")" "$cache/current"
    ensure_vmlinux
    return
  fi
  if [[ -f $kdir/kernel.deb ]] && dpkg-deb --info "$kdir/kernel.deb" >/dev/null 2>&1; then
    log "unpacking the cached $pkg again"
    extract_kernel_files "$kdir" || die "unpacking $kdir/kernel.deb failed"
    ln -sfn "$(basename "$kdir")" "$cache/current"
    ensure_vmlinux
    return
  fi
  log "downloading $pkg ($ver) from Debian (once; cached in $kdir)"
  local t0=$EPOCHREALTIME tmp
  tmp=$(mktemp -d "$cache/.dl.XXXXXX")
  local apt_opts=(-q)
  [[ $(id -u) -eq 0 ]] && apt_opts+=(-o APT::Sandbox::User=root)
  (cd "$tmp" && apt-get download "${apt_opts[@]}" "$pkg=$ver" >/dev/null) \
    || { rm -rf "$tmp"; die "apt-get download $pkg=$ver failed"; }
  local deb
  deb=$(find "$tmp" -maxdepth 1 -name '*.deb' | head -n 1)
  [[ -n $deb ]] || { rm -rf "$tmp"; die "apt-get download produced no .deb"; }
  mkdir -p "$tmp/k"
  cp "$deb" "$tmp/k/kernel.deb"
  rm -f "$deb"
  extract_kernel_files "$tmp/k" || { rm -rf "$tmp"; die "unpacking $pkg failed"; }
  rm -rf "$kdir"
  mv "$tmp/k" "$kdir"
  rm -rf "$tmp"
  ln -sfn "$(basename "$kdir")" "$cache/current"
  ensure_vmlinux
  local old
  for old in "$cache"/linux-image-*; do   # kernels that Debian has since replaced
    [[ -d $old && $old != "$kdir" ]] && { log "removing the old cached $(basename "$old")"; rm -rf "$old"; }
  done
  log "kernel $(cat "$kdir/kver") ready in $(elapsed "$t0") s"
}

# dpkg -x the cached kernel.deb of folder $1 into a scratch folder; keep vmlinuz, the module
# index files and (decompressed) the modules this run needs.
extract_kernel_files() {
  local d=$1 x mroot kver
  x=$(mktemp -d "$cache/.x.XXXXXX")
  dpkg -x "$d/kernel.deb" "$x" || { rm -rf "$x"; return 1; }
  mroot=$(find "$x/lib/modules" "$x/usr/lib/modules" -mindepth 1 -maxdepth 1 -type d 2>/dev/null | head -n 1)
  [[ -n $mroot ]] || { rm -rf "$x"; log "no lib/modules/<version> in the package"; return 1; }
  kver=$(basename "$mroot")
  local vmlinuz
  vmlinuz=$(find "$x/boot" -maxdepth 1 -name "vmlinuz-$kver" | head -n 1)
  [[ -n $vmlinuz ]] || { rm -rf "$x"; log "no boot/vmlinuz-$kver in the package"; return 1; }
  # The package ships no modules.dep (its postinst runs depmod): make it, in the scratch tree.
  [[ -f $mroot/modules.dep ]] || depmod -b "${mroot%/lib/modules/*}" "$kver" \
    || { rm -rf "$x"; log "depmod failed"; return 1; }
  if ! cp "$vmlinuz" "$d/vmlinuz" || ! cp "$mroot/modules.dep" "$d/modules.dep"; then
    rm -rf "$x"; return 1
  fi
  if [[ -f $mroot/modules.builtin ]]; then cp "$mroot/modules.builtin" "$d/modules.builtin"; fi
  printf '%s\n' "$kver" >"$d/kver"
  rm -f "$d/vmlinux" "$d/.no-vmlinux"
  # Every CAN, qdisc and virtio module (small; covers --collect and most --module asks).
  local rel
  while IFS= read -r rel; do
    unpack_module "$mroot" "$d" "$rel" || { rm -rf "$x"; return 1; }
  done < <(grep -oE '^kernel/(net/can|drivers/net/can|net/sched|drivers/virtio|drivers/block/virtio_blk)[^:]*' "$mroot/modules.dep")
  for rel in "${need_rel[@]}"; do
    [[ -f $d/mods/$(decompressed_name "$rel") ]] || unpack_module "$mroot" "$d" "$rel" || { rm -rf "$x"; return 1; }
  done
  rm -rf "$x"
}
# qemu boots an uncompressed ELF vmlinux with a PVH entry note directly, which saves the
# ~2.5 s the emulated CPU takes to decompress the bzImage. Best effort: without it, vmlinuz.
extract_vmlinux() {
  local in=$1 out=$2 off
  rm -f "$out"
  command -v readelf >/dev/null || return 0
  off=$(LC_ALL=C grep -obUaP '\xfd7zXZ\x00' "$in" 2>/dev/null | head -n 1 | cut -d: -f1) || true
  [[ -n $off ]] || return 0
  tail -c +"$((off + 1))" "$in" | xz -dc --single-stream >"$out.tmp" 2>/dev/null || true
  if is_elf "$out.tmp" && readelf -n "$out.tmp" 2>/dev/null | grep -qE 'type: \(0x0*12\)|PHYS32_ENTRY'; then
    mv "$out.tmp" "$out"
  else
    rm -f "$out.tmp"
  fi
}
ensure_vmlinux() {
  [[ -f $kdir/vmlinux || -f $kdir/.no-vmlinux ]] && return 0
  extract_vmlinux "$kdir/vmlinuz" "$kdir/vmlinux"
  [[ -f $kdir/vmlinux ]] || touch "$kdir/.no-vmlinux"
}
decompressed_name() { local r=${1%.xz}; r=${r%.zst}; r=${r%.gz}; printf '%s\n' "$r"; }
unpack_module() {
  local mroot=$1 d=$2 rel=$3 out
  out=$d/mods/$(decompressed_name "$rel")
  mkdir -p "$(dirname "$out")"
  case $rel in
    *.ko.xz) xz -dc "$mroot/$rel" >"$out.tmp" ;;
    *.ko.zst) zstd -qdc "$mroot/$rel" >"$out.tmp" ;;
    *.ko.gz) gzip -dc "$mroot/$rel" >"$out.tmp" ;;
    *.ko) cp "$mroot/$rel" "$out.tmp" ;;
    *) log "unknown module file type: $rel"; return 1 ;;
  esac && mv "$out.tmp" "$out"
}

elapsed() { awk -v a="$1" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.1f", b - a }'; }

# Module closure in load order (dependencies first), from modules.dep. Sets need_rel.
declare -A mod_seen=()
need_rel=()
norm() { local n=${1##*/}; n=${n%%.ko*}; printf '%s\n' "${n//-/_}"; }
find_module() {
  local want line
  want=$(norm "$1")
  while IFS= read -r line; do
    line=${line%%:*}
    [[ $(norm "$line") == "$want" ]] && { printf '%s\n' "$line"; return 0; }
  done < <(grep -E "/${want//_/[-_]}\.ko(\.xz|\.zst|\.gz)?:" "$kdir/modules.dep")
  return 1
}
add_module_rel() {
  local rel=$1 deps dep
  [[ -n ${mod_seen[$rel]:-} ]] && return 0
  mod_seen[$rel]=1
  deps=$(grep -F -m 1 "$rel:" "$kdir/modules.dep" | sed 's/^[^:]*://')
  for dep in $deps; do add_module_rel "$dep"; done
  need_rel+=("$rel")
}
resolve_modules() {
  local m rel
  for m in "${default_modules[@]}" "${extra_modules[@]}"; do
    if rel=$(find_module "$m"); then
      add_module_rel "$rel"
    elif [[ -f $kdir/modules.builtin ]] && grep -qE "/${m//[-_]/[-_]}\.ko$" "$kdir/modules.builtin"; then
      [[ $verbose -eq 1 ]] && log "module $m is built into the kernel"
    else
      die "kernel $(cat "$kdir/kver") has no module '$m'"
    fi
  done
}

kernel_t0=$EPOCHREALTIME
exec 9>"$cache/.lock"
flock 9
prepare_kernel
resolve_modules
missing_mods=0
for rel in "${need_rel[@]}"; do
  [[ -f $kdir/mods/$(decompressed_name "$rel") ]] || missing_mods=1
done
if [[ $missing_mods -eq 1 ]]; then
  log "unpacking more modules from the cached package"
  extract_kernel_files "$kdir" || die "unpacking modules failed"
fi

# The VM's busybox: Debian's plain "busybox" package (downloaded once, unpacked, not installed,
# as it conflicts with busybox-static). busybox-static's sh runs its own applets ahead of PATH
# (FEATURE_SH_STANDALONE), so there `ip` would be busybox's, not iproute2's, and any copied
# program named like an applet would be shadowed. busybox-static is the fallback.
busybox_bin=$cache/busybox/busybox
if [[ ! -x $busybox_bin ]]; then
  log "downloading Debian's busybox package (once)"
  bbtmp=$(mktemp -d "$cache/.bb.XXXXXX")
  bb_opts=(-q)
  [[ $(id -u) -eq 0 ]] && bb_opts+=(-o APT::Sandbox::User=root)
  if (cd "$bbtmp" && apt-get download "${bb_opts[@]}" busybox >/dev/null 2>&1) \
      && dpkg -x "$(find "$bbtmp" -maxdepth 1 -name 'busybox_*.deb' | head -n 1)" "$bbtmp/x" \
      && [[ -x $bbtmp/x/bin/busybox ]]; then
    mkdir -p "$cache/busybox"
    cp "$bbtmp/x/bin/busybox" "$busybox_bin.tmp" && mv "$busybox_bin.tmp" "$busybox_bin"
  fi
  rm -rf "$bbtmp"
fi
if [[ ! -x $busybox_bin ]]; then
  busybox_bin=/bin/busybox
  log "warning: no Debian busybox package; using busybox-static, whose sh prefers its own" \
    "applets to PATH (call iproute2's tools as /sbin/ip, /sbin/tc)"
fi
flock -u 9
exec 9>&-

# ---------------------------------------------------------------- initramfs
work=$(mktemp -d "${TMPDIR:-/tmp}/vcan-vm.XXXXXX")

vm_pid=
# shellcheck disable=SC2317  # called by the trap
cleanup() {
  if [[ -n $vm_pid ]]; then kill "$vm_pid" 2>/dev/null; wait "$vm_pid" 2>/dev/null; fi
  rm -rf "$work"
}
trap cleanup EXIT
trap 'log "interrupted"; exit 130' INT TERM
root=$work/root
mkdir -p "$root"/{bin,sbin,usr/bin,usr/sbin,lib,lib64,etc,proc,sys,dev,tmp,run,root,data,vcan-vm/modules}
chmod 1777 "$root/tmp"

# Copies the shared libraries (and loader) that ELF file $1 needs to the same paths in the VM.
add_libs() {
  local f=$1 out line lib
  out=$(ldd "$f" 2>&1) || true
  case $out in
    *'not a dynamic executable'*|*'statically linked'*) return 0 ;;
  esac
  while IFS= read -r line; do
    case $line in
      *'=> not found'*) die "$f needs ${line%% =>*}, which ldd cannot find" ;;
      *'=> /'*) lib=${line#*=> }; lib=${lib%% (*} ;;
      [[:space:]]/*) lib=${line#"${line%%[![:space:]]*}"}; lib=${lib%% (*} ;;
      *) continue ;;
    esac
    [[ -e $root$lib ]] && continue
    mkdir -p "$root$(dirname "$lib")"
    cp -L "$lib" "$root$lib" || die "cannot copy $lib (needed by $f)"
  done <<<"$out"
}

vm_path_dirs=()
declare -A real_programs=()
# add_file HOST_PATH VM_PATH
add_file() {
  local host=$1 vm=$2 dst f
  [[ -e $host ]] || die "--file: $host does not exist"
  [[ $vm == /* ]] || die "--file: VM path '$vm' must be absolute"
  dst=$root$vm
  if [[ -d $host ]]; then
    mkdir -p "$dst"
    cp -a "$host/." "$dst/"
    while IFS= read -r -d '' f; do
      is_elf "$f" && add_libs "$f"
    done < <(find "$host" -type f -print0)
    vm_path_dirs+=("$vm")
  else
    mkdir -p "$(dirname "$dst")"
    rm -f "$dst"
    cp -L --preserve=mode "$host" "$dst"
    [[ -x $host ]] && real_programs[${vm##*/}]=1
    is_elf "$host" && add_libs "$host"
    [[ -x $host ]] && vm_path_dirs+=("$(dirname "$vm")")
  fi
  return 0
}

# busybox, iproute2's ip and tc, the given files; then links to busybox for its applets, except
# where a real program of that name was copied in (perl: one process for ~300 links).
cp "$busybox_bin" "$root/bin/busybox"
add_libs "$busybox_bin"
# init itself runs on busybox-static: its applets run in-process, which saves ~1.5 s of
# process starts under emulation.
init_shell=/bin/busybox
if ! ldd /bin/busybox >/dev/null 2>&1; then
  cp /bin/busybox "$root/bin/busybox-static"
  init_shell=/bin/busybox-static
fi
add_file "$(command -v ip)" /sbin/ip
add_file "$(command -v tc)" /sbin/tc
vm_path_dirs=()

for spec in "${files[@]}"; do
  if [[ $spec == *:/* ]]; then
    host=${spec%:/*} vm=/${spec##*:/}
  else
    host=$spec
    if [[ -f $host && -x $host ]]; then vm=/bin/$(basename "$host"); else vm=/data/$(basename "$host"); fi
  fi
  add_file "$host" "$vm"
done

applets=()
while IFS= read -r applet; do
  [[ -n $applet && -z ${real_programs[${applet##*/}]:-} && ! -e $root/$applet ]] && applets+=("$applet")
done < <("$busybox_bin" --list-full)
(cd "$root" && perl -e 'for (@ARGV) { symlink("/bin/busybox", $_) or die "symlink $_: $!\n" }' "${applets[@]}") \
  || die "cannot make busybox's applet links"

# Kernel modules, numbered in load order.
i=0
for rel in "${need_rel[@]}"; do
  src=$kdir/mods/$(decompressed_name "$rel")
  cp "$src" "$root/vcan-vm/modules/$(printf '%02d' "$i")-$(basename "$src")"
  i=$((i + 1))
done

printf 'root:x:0:0:root:/root:/bin/sh\n' >"$root/etc/passwd"
printf 'root:x:0:\n' >"$root/etc/group"
printf '127.0.0.1 localhost\n::1 localhost\n' >"$root/etc/hosts"

nonce=$(od -An -N8 -tx1 /dev/urandom | tr -d ' \n')
vm_path=/bin:/sbin:/usr/bin:/usr/sbin
declare -A seen_dir=()
for d in "${vm_path_dirs[@]}"; do
  [[ -n ${seen_dir[$d]:-} || :$vm_path: == *:$d:* ]] && continue
  seen_dir[$d]=1
  vm_path=$d:$vm_path
done
printf '%s\n' "$command_line" >"$root/vcan-vm/cmd.sh"
: >"$root/vcan-vm/collect"
collect_hosts=() collect_drives=()
letters=abcdefghijklmnopqrstuvwxyz
for idx in "${!collects[@]}"; do
  spec=${collects[$idx]}
  [[ $spec == /*:?* ]] || die "--collect wants VM_DIR:HOST_DIR with an absolute VM_DIR, got '$spec'"
  [[ $idx -lt 20 ]] || die "at most 20 --collect"
  printf '/dev/vd%s %s\n' "${letters:idx:1}" "${spec%%:*}" >>"$root/vcan-vm/collect"
  collect_hosts+=("${spec#*:}")
  truncate -s "${VCAN_VM_COLLECT_SIZE:-4G}" "$work/collect$idx.img"
  collect_drives+=(-drive "file=$work/collect$idx.img,format=raw,if=virtio,cache=unsafe")
done
{
  printf 'NONCE=%s\n' "$nonce"
  printf 'VM_PATH=%q\n' "$vm_path"
} >"$root/vcan-vm/config"

{ printf '#!%s sh\n' "$init_shell"; cat; } >"$root/init" <<'EOF'
# PID 1 of the vcan VM (written by scripts/vcan-vm.sh).
export PATH=/bin:/sbin:/usr/bin:/usr/sbin HOME=/root TERM=dumb  # no colour codes in logs
mount -t devtmpfs devtmpfs /dev 2>/dev/null || mount -t tmpfs tmpfs /dev
exec </dev/null >/dev/console 2>&1
. /vcan-vm/config
mount -t proc proc /proc
mount -t sysfs sysfs /sys
mkdir -p /dev/pts /dev/shm
mount -t devpts devpts /dev/pts
mount -t tmpfs -o mode=1777 tmpfs /dev/shm
[ -e /dev/fd ] || ln -s /proc/self/fd /dev/fd

# --collect: a tar of each VM_DIR onto its raw virtio disk. The exit status goes over ttyS1
# (a file on the host): closing the last open file of a serial port waits until it has been
# sent, so nothing is lost at power-off.
finish() {
  rc=$1
  while read -r dev d; do
    n=0
    while [ ! -b "$dev" ] && [ "$n" -lt 100 ]; do sleep 0.1; n=$((n + 1)); done
    if [ ! -d "$d" ]; then
      echo "vcan-vm(init): --collect: $d is no directory in the VM"
    elif [ ! -b "$dev" ]; then
      echo "vcan-vm(init): --collect: no disk $dev for $d"
    else
      tar -C "$d" -cf "$dev" . || echo "vcan-vm(init): --collect: tar of $d failed"
    fi
  done </vcan-vm/collect
  sync
  stty -F /dev/ttyS1 raw -echo 2>/dev/null
  echo "VCAN_VM_EXIT=$rc" >/dev/ttyS1
  echo "VCAN_VM_EXIT=$rc"
  poweroff -f
  reboot -f
}
fail() { echo "vcan-vm(init): $*"; finish 125; }

for ko in /vcan-vm/modules/*.ko; do
  [ -e "$ko" ] || continue
  insmod "$ko" || fail "insmod $ko failed"
done
/sbin/ip link set lo up || fail "cannot bring up lo"
for dev in vcan0 vcan1; do
  /sbin/ip link add dev "$dev" type vcan && /sbin/ip link set up "$dev" || fail "cannot set up $dev"
done
export PATH="$VM_PATH"
read -r up _ </proc/uptime
echo "VCAN_VM_BEGIN_$NONCE $up"
cd /tmp
/bin/sh /vcan-vm/cmd.sh
rc=$?
echo "VCAN_VM_END_$NONCE"
finish "$rc"
EOF
chmod 755 "$root/init"

initrd=$work/initrd.cpio
(cd "$root" && find . -print0 | LC_ALL=C sort -z | cpio --null -o -H newc --owner=0:0 --quiet) >"$initrd" \
  || die "building the initramfs failed"

# ---------------------------------------------------------------- boot
console_log=$work/console.log
ctl=$work/ctl.txt
: >"$ctl"
loglevel=3
[[ $verbose -eq 1 ]] && loglevel=7
append="console=ttyS0 rdinit=/init panic=-1 oops=panic loglevel=$loglevel"
append+=" mitigations=off random.trust_cpu=on edd=off tsc=reliable ${VCAN_VM_APPEND:-}"
[[ $verbose -eq 1 ]] || append+=" quiet"
kernel_image=$kdir/vmlinuz
[[ -f $kdir/vmlinux ]] && kernel_image=$kdir/vmlinux
# shellcheck disable=SC2054  # the commas are qemu's
qemu=(qemu-system-x86_64 -nographic -nodefaults -no-user-config -no-reboot
  -accel tcg,thread=multi -cpu max -smp "$smp" -m "$mem"
  -kernel "$kernel_image" -initrd "$initrd" -append "$append"
  -serial stdio -serial "file:$ctl" "${collect_drives[@]}")

log "kernel $(cat "$kdir/kver") ($(basename "$kdir")), modules: $(for r in "${need_rel[@]}"; do norm "$r"; done | tr '\n' ' ')"
log "preparation took $(elapsed "$kernel_t0") s; booting (timeout ${timeout_s} s)"

# Console filter: boot noise hidden (unless --verbose), COMMAND's output shown, markers parsed.
filter_console() {
  local state=boot line
  while IFS= read -r line || [[ -n $line ]]; do
    line=${line%$'\r'}
    printf '%s\n' "$line" >>"$console_log"
    case $state in
      boot)
        if [[ $line == *"VCAN_VM_BEGIN_$nonce "* ]]; then
          state=run
          printf '%s %s\n' "$EPOCHREALTIME" "${line##* }" >"$work/begin"
        elif [[ $verbose -eq 1 ]]; then
          printf '%s\n' "$line"
        fi ;;
      run)
        if [[ $line == *"VCAN_VM_END_$nonce" ]]; then
          state=end
          printf '%s\n' "$EPOCHREALTIME" >"$work/end"
          line=${line%"VCAN_VM_END_$nonce"}
          [[ -n $line ]] && printf '%s\n' "$line"
        else
          printf '%s\n' "$line"
        fi ;;
      end)
        if [[ $line == VCAN_VM_EXIT=* ]]; then
          printf '%s\n' "${line#VCAN_VM_EXIT=}" >"$work/exit_console"
        elif [[ $verbose -eq 0 && $line =~ ^\[\ *[0-9.]+\]\ (reboot|ACPI):\  ]]; then
          :
        else
          printf '%s\n' "$line"
        fi ;;
    esac
  done
}

# qemu and the filter run as background jobs joined by a FIFO, so that an interrupted or
# killed script can stop qemu (through timeout, which passes the signal on).
mkfifo "$work/console.fifo"
filter_console <"$work/console.fifo" &
filter_pid=$!
vm_t0=$EPOCHREALTIME
timeout -k 5 "$timeout_s" "${qemu[@]}" </dev/null >"$work/console.fifo" 2>"$work/qemu.err" &
vm_pid=$!
qemu_rc=0
wait "$vm_pid" || qemu_rc=$?
vm_pid=
wait "$filter_pid" || true
vm_secs=$(elapsed "$vm_t0")

timing="VM stage took $vm_secs s"
if [[ -f $work/begin ]]; then
  read -r begin_t guest_up <"$work/begin"
  timing+=" (boot to command $(awk -v a="$vm_t0" -v b="$begin_t" 'BEGIN { printf "%.1f", b - a }') s, guest uptime then ${guest_up} s"
  if [[ -f $work/end ]]; then
    timing+="; command $(awk -v a="$begin_t" -v b="$(cat "$work/end")" 'BEGIN { printf "%.1f", b - a }') s"
  fi
  timing+=")"
fi

show_console_tail() {
  if [[ $verbose -eq 0 && -s $console_log ]]; then
    log "last console lines:"
    tail -n 25 "$console_log" | sed 's/^/  | /' >&2
  fi
  [[ -s $work/qemu.err ]] && { log "qemu stderr:"; sed 's/^/  | /' "$work/qemu.err" >&2; }
  return 0
}

if [[ $qemu_rc -eq 124 || $qemu_rc -eq 137 ]]; then
  log "$timing"
  [[ -f $work/begin ]] || show_console_tail
  log "error: timeout: the VM ran longer than ${timeout_s} s and was killed (--timeout SECONDS)"
  exit 124
fi

exit_code=$(sed -n 's/^VCAN_VM_EXIT=\([0-9]\{1,3\}\)\r\{0,1\}$/\1/p' "$ctl" | tail -n 1)
[[ -n $exit_code ]] || exit_code=$(cat "$work/exit_console" 2>/dev/null || true)
if [[ -z $exit_code ]]; then
  log "$timing"
  show_console_tail
  die "the VM stopped (qemu status $qemu_rc) without reporting the command's exit status"
fi
if [[ ! -f $work/begin ]]; then
  log "$timing"
  show_console_tail
  die "setting up the VM failed before COMMAND ran (see the console lines above; --verbose)"
fi

# Results: the tar on each collect disk (all zeros if nothing was written).
for idx in "${!collect_hosts[@]}"; do
  hd=${collect_hosts[$idx]} img=$work/collect$idx.img
  if [[ $(head -c 512 "$img" | tr -d '\0' | wc -c) -eq 0 ]]; then
    log "warning: nothing came back for --collect ${collects[$idx]}"
    continue
  fi
  mkdir -p "$hd" || die "cannot create $hd"
  tar -x -C "$hd" --no-same-owner -f "$img" \
    || die "unpacking the results of --collect ${collects[$idx]} failed"
done

log "$timing; exit status $exit_code"
exit "$exit_code"
