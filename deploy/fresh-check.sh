#!/usr/bin/env bash
# Runs the README's two set-up commands as a new user would, on a bare Debian 12 machine: builds a
# minimal Debian 12 tree (debootstrap --variant=minbase, nothing else installed), copies this
# checkout's committed files into it, and inside it (chroot, with /proc, /sys, /dev and /dev/shm)
# runs deploy/quickstart.sh and then deploy/test.sh. A package that bootstrap.sh forgets, or a test
# that passes only where earlier work installed something by hand, fails here.
#
# Usage: deploy/fresh-check.sh [WORK_DIR]      (as root; default /var/tmp/demservice-fresh)
# Takes most of an hour on 2 cores (packages, two builds, the whole suite). The log of each command
# is WORK_DIR/quickstart.log and WORK_DIR/test.log; the exit code is that of the first that failed.
# FRESH_KEEP=1 keeps the tree afterwards (it is removed otherwise, and always at the start).
# Extra arguments after WORK_DIR go on to deploy/test.sh (and so to ctest), e.g. -R Service.
set -euo pipefail
cd "$(dirname "$0")/.."
src=$(pwd)
work=${1:-/var/tmp/demservice-fresh}
shift || true
tree=$work/root

if [ "$(id -u)" -ne 0 ]; then
  echo "fresh-check: needs root (debootstrap and chroot)" >&2
  exit 2
fi
if ! command -v debootstrap > /dev/null; then
  echo "fresh-check: installing debootstrap"
  DEBIAN_FRONTEND=noninteractive apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends debootstrap
fi

# The mirror this machine's apt uses (debootstrap's own default when none is found).
mirror=$(sed -n 's/^URIs: *\([^ ]*\).*/\1/p; s/^deb  *\(\[[^]]*\]  *\)\{0,1\}\(http[^ ]*\) .*/\2/p' \
  /etc/apt/sources.list.d/*.sources /etc/apt/sources.list 2> /dev/null | grep -v security | head -1 || true)

mounted=()
unmount_all() {
  local i
  for ((i = ${#mounted[@]} - 1; i >= 0; i--)); do umount -l "${mounted[$i]}" 2> /dev/null || true; done
  mounted=()
}
cleanup() {
  # Anything the run left behind in the tree (a server, a worker) would keep the mounts busy.
  if [ -d "$tree/proc" ]; then
    for p in /proc/[0-9]*; do
      if [ "$(readlink "$p/root" 2> /dev/null)" = "$tree" ]; then kill -KILL "${p#/proc/}" 2> /dev/null || true; fi
    done
  fi
  unmount_all
  if [ "${FRESH_KEEP:-0}" != 1 ]; then rm -rf --one-file-system "$tree"; fi
}
trap cleanup EXIT

unmount_all
rm -rf --one-file-system "$tree"
mkdir -p "$work"
echo "fresh-check: debootstrap bookworm (minbase) into $tree${mirror:+ from $mirror}"
debootstrap --variant=minbase bookworm "$tree" ${mirror:+"$mirror"} > "$work/debootstrap.log" 2>&1 ||
  { tail -20 "$work/debootstrap.log" >&2; exit 1; }
# The host's apt sources (security updates too), so that the tree installs what this machine would.
cp -a /etc/apt/sources.list.d/. "$tree/etc/apt/sources.list.d/" 2> /dev/null || true
[ -f /etc/apt/sources.list ] && cp /etc/apt/sources.list "$tree/etc/apt/sources.list"
cp /etc/resolv.conf "$tree/etc/resolv.conf"

# Only what is committed: what a fresh clone has.
mkdir -p "$tree/root/demservice"
git -C "$src" archive HEAD | tar -x -C "$tree/root/demservice"

# sys/fs/cgroup: a booted Debian 12 has its cgroups mounted (by systemd); slurmd (the Slurm test)
# will not start without them.
for fs_ in proc sys sys/fs/cgroup dev dev/pts dev/shm; do
  mkdir -p "$tree/$fs_"
  case $fs_ in
    proc) mount -t proc proc "$tree/proc" ;;
    sys) mount -t sysfs sys "$tree/sys" ;;
    sys/fs/cgroup) mount --rbind /sys/fs/cgroup "$tree/sys/fs/cgroup" ;;
    dev) mount --bind /dev "$tree/dev" ;;
    dev/pts) mount -t devpts devpts "$tree/dev/pts" ;;
    dev/shm) mount -t tmpfs shm "$tree/dev/shm" ;;
  esac
  mounted+=("$tree/$fs_")
done

run_in_tree() {  # NAME COMMAND...: runs COMMAND in the checkout inside the tree, log to WORK/NAME.log
  local name=$1
  shift
  echo "fresh-check: $name: $* (log $work/$name.log)"
  local start=$SECONDS
  if env -i HOME=/root PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin LANG=C.UTF-8 TERM=dumb \
    chroot "$tree" /bin/bash -c 'cd /root/demservice && "$@"' bash "$@" > "$work/$name.log" 2>&1; then
    echo "fresh-check: $name passed in $((SECONDS - start)) s"
  else
    local code=$?
    echo "fresh-check: $name FAILED (exit $code) after $((SECONDS - start)) s; its last lines:" >&2
    tail -40 "$work/$name.log" >&2
    exit "$code"
  fi
}

run_in_tree quickstart deploy/quickstart.sh
run_in_tree test deploy/test.sh "$@"
grep -E "tests passed|tests failed" "$work/test.log" | tail -1
echo "fresh-check: both README commands passed on a bare Debian 12 tree"
