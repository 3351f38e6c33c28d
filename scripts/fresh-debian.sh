#!/bin/sh
# fresh-debian.sh [ROOT] - the README's promise, checked from nothing: in a
# bare Debian 12 root that holds only build-essential and git, a clone of this
# repository (its HEAD, nothing beside it) passes `make test`, which installs
# every other package itself.
#
#   sudo scripts/fresh-debian.sh              # root in build/fresh-root
#   sudo scripts/fresh-debian.sh /tmp/root    # elsewhere
#   MIRROR=http://deb.debian.org/debian sudo scripts/fresh-debian.sh
#
# Needs root (debootstrap, chroot, mounts), network access to a Debian mirror
# (MIRROR, default deb.debian.org), and about 3 GB of disk.  Takes 15 to 30
# minutes; not part of `make test` (it runs `make test` itself).  The root is
# kept for a second run (delete it to start from nothing again); the clone
# inside it is made afresh each time.  Exit status: make test's.
set -eu
top=$(cd "$(dirname "$0")/.." && pwd)
root=${1:-$top/build/fresh-root}
mirror=${MIRROR:-http://deb.debian.org/debian}
[ "$(id -u)" -eq 0 ] || { echo "fresh-debian.sh: needs root (debootstrap, chroot)" >&2; exit 2; }
if ! command -v debootstrap >/dev/null 2>&1; then
    echo "fresh-debian.sh: installing debootstrap" >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null ||
        { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap; }
fi

if [ ! -x "$root/usr/bin/git" ]; then
    echo "fresh-debian.sh: debootstrap bookworm (minbase + build-essential, git) into $root" >&2
    mkdir -p "$root"
    debootstrap --variant=minbase --include=build-essential,git,ca-certificates bookworm "$root" "$mirror"
fi

mounted=""
cleanup() {
    for m in $mounted; do umount -l "$m" 2>/dev/null || true; done
}
trap cleanup EXIT INT TERM
for m in proc sys dev; do
    mkdir -p "$root/$m"
    case $m in
    proc) mount -t proc proc "$root/proc" ;;
    sys) mount --rbind /sys "$root/sys" ;;
    dev) mount --rbind /dev "$root/dev" ;;   # ptys for the pty, console and rig tests
    esac
    mounted="$root/$m $mounted"
done
cp /etc/resolv.conf "$root/etc/resolv.conf" 2>/dev/null || true

rm -rf "$root/src"
mkdir -p "$root/src"
git clone -q --no-local "$top" "$root/src/mountlab"
echo "fresh-debian.sh: make test in the chroot (packages installed by make itself)" >&2
chroot "$root" /usr/bin/env -i PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    HOME=/root TERM=xterm LANG=C.UTF-8 /bin/sh -c 'cd /src/mountlab && make test'
