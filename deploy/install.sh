#!/usr/bin/env bash
# Installs vmsr on the robot computer (Raspberry Pi OS bookworm, JetPack 6, any systemd Linux):
#   the user vmsr (groups dialout, video)      the binary   /usr/local/bin/vmsr
#   the models   /usr/local/share/vmsr/models  the config   /etc/vmsr/create2.toml (kept if there)
#   the unit     /etc/systemd/system/vmsr.service
#   the rule     /etc/udev/rules.d/99-create2.rules
# Run it again at will: files are copied only when they differ (install -C), the user is made
# once, and an existing config is never replaced (change the unit with `systemctl edit vmsr`,
# which survives this script). It does not enable or start the service (deploy/BRINGUP.md).
#
#   sudo deploy/install.sh [--camera uvc|rpi-camera|jetson-csi] [--binary PATH] [--dry-run]
set -euo pipefail

usage="usage: deploy/install.sh [--camera uvc|rpi-camera|jetson-csi] [--binary PATH] [--dry-run]"
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
camera=uvc
binary=$repo/target/robot/vmsr
dry_run=0
while (($#)); do
    case $1 in
        --camera) camera=${2:?$usage}; shift 2 ;;
        --binary) binary=${2:?$usage}; shift 2 ;;
        --dry-run) dry_run=1; shift ;;
        -h | --help) echo "$usage"; exit 0 ;;
        *) echo "install.sh: unknown option $1; $usage" >&2; exit 2 ;;
    esac
done

if ((!dry_run)) && [[ $(id -u) -ne 0 ]]; then
    echo "install.sh: must run as root (sudo $0 ...); --dry-run shows what it would do" >&2
    exit 1
fi
case $camera in
    uvc | rpi-camera | jetson-csi) config=$repo/deploy/camera/$camera.toml ;;
    *) echo "install.sh: unknown camera $camera; $usage" >&2; exit 2 ;;
esac
if [[ ! -x $binary ]]; then
    echo "install.sh: no binary at $binary: build it on the robot with" >&2
    echo "  cargo build --profile robot --no-default-features -p vmsr" >&2
    echo "or pass a cross-built one with --binary PATH" >&2
    exit 1
fi

# Every change goes through `run`: printed, and done unless --dry-run.
run() {
    local out=+ a
    for a in "$@"; do
        if [[ $a =~ ^[][A-Za-z0-9_./:=,+-]+$ ]]; then out+=" $a"; else out+=" $(printf %q "$a")"; fi
    done
    echo "$out"
    ((dry_run)) || "$@"
}

if ! getent passwd vmsr >/dev/null; then
    run useradd --system --user-group --home-dir /var/lib/vmsr --no-create-home \
        --shell /usr/sbin/nologin vmsr
fi
run usermod --append --groups dialout,video vmsr
run install -C -D -m 0755 "$binary" /usr/local/bin/vmsr
for f in "$repo"/models/*.onnx "$repo"/models/pointgoal/*.onnx; do
    run install -C -D -m 0644 "$f" "/usr/local/share/vmsr/models/${f#"$repo"/models/}"
done
if [[ -e /etc/vmsr/create2.toml ]]; then
    echo "kept /etc/vmsr/create2.toml (compare it with $config)"
else
    run install -C -D -m 0644 "$config" /etc/vmsr/create2.toml
fi
run install -C -D -m 0644 "$repo/deploy/systemd/vmsr.service" /etc/systemd/system/vmsr.service
run install -C -D -m 0644 "$repo/deploy/udev/99-create2.rules" /etc/udev/rules.d/99-create2.rules
run systemctl daemon-reload
run udevadm control --reload
run udevadm trigger --subsystem-match=tty
echo "installed; unplug and replug the Create 2 cable (the rule's latency setting applies on"
echo "plug-in), then follow deploy/BRINGUP.md: vmsr create2 probe --port /dev/create2 ..."
