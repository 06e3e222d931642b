#!/usr/bin/env bash
# Build the exovoice SD card image for Raspberry Pi 3B/3B+/4B (64-bit):
#   dist/exovoice-<version>-arm64.img.xz and its .sha256
#
# Debian bookworm arm64 the way Debian's own Raspberry Pi images are made (raspi-firmware
# from non-free-firmware + linux-image-arm64, FAT boot partition + ext4 root), built with
# mmdebstrap on an x86_64 Debian machine through qemu-user binfmt emulation. Emulation is
# slow, so only what must run on the target runs under it (dpkg maintainer scripts,
# python3 -m venv, `exovoice models install`); the appliance's Python packages are installed
# from the host with uv for the aarch64 platform (wheels only are unpacked, hashes checked
# against requirements.lock) and byte-compiled by the host's Python 3.11.
#
# No loop devices or mounts: the file systems are made from directories (mkfs.ext4 -d,
# mtools) and written into the partitioned image file, so the build works in containers and
# leaves nothing attached when it fails.
#
# Environment: VOSK_MODEL=path.zip [VOSK_MODEL_SHA256=hex], CONFIG=config/exovoice.toml,
# MIRROR=http://deb.debian.org/debian, WORK=build/image, DIST=dist. Run as root.
set -euo pipefail

REPO=$(cd "$(dirname "$0")/.." && pwd)
cd "$REPO"
IMAGE_SRC=$REPO/image
PY=${PY:-$REPO/.venv/bin/python}
UV=${UV:-$REPO/.venv/bin/uv}
CONFIG=${CONFIG:-$REPO/config/exovoice.toml}
MIRROR=${MIRROR:-http://deb.debian.org/debian}
WORK=${WORK:-$REPO/build/image}
DIST=${DIST:-$REPO/dist}
VOSK_MODEL=${VOSK_MODEL:-}
VOSK_MODEL_SHA256=${VOSK_MODEL_SHA256:-}
VERSION=${VERSION:-$(sed -n 's/^__version__ = "\(.*\)"/\1/p' "$REPO/appliance/__init__.py")}
SUITE=bookworm
PYVER=3.11
export REPO IMAGE_SRC UV CONFIG WORK VOSK_MODEL VOSK_MODEL_SHA256 PYVER
BOOT_MIB=256
LOG_MIB=256
NAME=exovoice-$VERSION-arm64
START_S=$(date +%s)

log() { printf '[image +%4ss] %s\n' "$(( $(date +%s) - START_S ))" "$*"; }
# mmdebstrap unmounts /proc, /sys and /dev of the chroot when it is done, but a busy mount is
# left behind with a warning, and mkfs.ext4 -d would then copy the host's /sys into the image.
unmount_below() {
    local m
    [ -d "$1" ] || return 0
    for m in $(findmnt -rn -o TARGET | grep "^$1/" | sort -r); do
        umount "$m" 2>/dev/null || umount -l "$m"
    done
    if findmnt -rn -o TARGET | grep -q "^$1/"; then die "cannot unmount below $1"; fi
}
die() { printf 'image: error: %s\n' "$*" >&2; exit 1; }

[ "$(id -u)" = 0 ] || die "needs root (mmdebstrap --mode=root, chroot, binfmt_misc)"
for tool in mmdebstrap qemu-aarch64-static sfdisk mkfs.vfat mkfs.ext4 mcopy dtc fdtput \
            fdtoverlay xz systemctl systemd-sysusers arch-test; do
    command -v "$tool" >/dev/null || die "$tool missing: apt-get install mmdebstrap arch-test qemu-user-static fdisk dosfstools e2fsprogs mtools device-tree-compiler xz-utils systemd"
done
[ -x "$PY" ] && [ -x "$UV" ] || die "no project venv: run 'make venv' first"
if [ -n "$VOSK_MODEL" ]; then
    [ -f "$VOSK_MODEL" ] || die "VOSK_MODEL=$VOSK_MODEL: no such file"
    VOSK_MODEL=$(realpath "$VOSK_MODEL")
fi

"$IMAGE_SRC/binfmt-aarch64.sh"

ROOT=$WORK/rootfs
# REUSE_ROOTFS=1: keep a finished root file system from an earlier run and only assemble the
# image again (for iterating on the partitioning; a release build starts from scratch).
REUSE=0
if [ "${REUSE_ROOTFS:-0}" = 1 ] && [ -e "$ROOT/opt/exovoice/.built" ]; then
    REUSE=1
    log "REUSE_ROOTFS=1: assembling from the existing $ROOT"
else
    unmount_below "$ROOT"
    rm -rf "$WORK"
fi
mkdir -p "$WORK/render" "$WORK/wheel" "$DIST"

if [ "$REUSE" = 0 ]; then
# One snapshot of the config (and its trajectory profiles) for the whole build: what is
# validated here is exactly what goes onto the boot partition, even if the checkout changes
# during the build.
mkdir -p "$WORK/config"
install -m 0644 "$CONFIG" "$WORK/config/exovoice.toml"
if [ -d "$(dirname "$CONFIG")/profiles" ]; then
    cp -r "$(dirname "$CONFIG")/profiles" "$WORK/config/profiles"
fi
CONFIG=$WORK/config/exovoice.toml

log "validating the config and rendering its [image] settings"
"$PY" -m appliance.cli check-config "$CONFIG"
"$PY" "$IMAGE_SRC/render.py" "$CONFIG" "$WORK/render"

log "compiling the MCP2515 overlay"
dtc -@ -I dts -O dtb -o "$WORK/exovoice-mcp2515.dtbo" "$IMAGE_SRC/overlay/exovoice-mcp2515.dts"

log "building the exovoice wheel from this checkout (with Whisper's int8 copy)"
"$PY" -m appliance.speech.whisper_int8
"$UV" build --wheel --quiet -o "$WORK/wheel" "$REPO"
"$PY" -c 'import sys, zipfile; sys.exit(not any(n.endswith("whisper_int8/model.bin")
    for n in zipfile.ZipFile(sys.argv[1]).namelist()))' "$WORK"/wheel/exovoice-*.whl \
    || { echo "the wheel lacks appliance/speech/data/whisper_int8/model.bin" >&2; exit 1; }
WHEEL=$(ls "$WORK"/wheel/exovoice-*.whl)
export WHEEL

log "bootstrapping Debian $SUITE arm64 (mmdebstrap under qemu-user)"
PACKAGES=(
    systemd systemd-sysv udev kmod initramfs-tools linux-image-arm64 raspi-firmware
    python3 python3-venv libportaudio2 libsndfile1 alsa-utils zstd
    iproute2 can-utils device-tree-compiler dosfstools e2fsprogs
)
mmdebstrap --mode=root --architectures=arm64 --variant=minbase \
    --components=main,non-free-firmware \
    --include="$(IFS=,; echo "${PACKAGES[*]}")" \
    --aptopt='Acquire::Languages "none"' --aptopt='APT::Install-Recommends "false"' \
    --dpkgopt='path-exclude=/usr/share/doc/*' --dpkgopt='path-include=/usr/share/doc/*/copyright' \
    --dpkgopt='path-exclude=/usr/share/man/*' --dpkgopt='path-exclude=/usr/share/locale/*' \
    --dpkgopt='path-exclude=/usr/share/info/*' \
    --essential-hook="mkdir -p \"\$1/etc/initramfs-tools\" && cp -r \"$IMAGE_SRC/initramfs/.\" \"\$1/etc/initramfs-tools/\"" \
    --customize-hook="\"$IMAGE_SRC/customize.sh\" \"\$1\"" \
    "$SUITE" "$ROOT" "$MIRROR" 2>&1 | grep -v '^I: \(running\|downloading\|extracting\|installing\)' || true
[ -e "$ROOT/opt/exovoice/.built" ] || die "mmdebstrap or the customize hook failed (see above)"
# mmdebstrap empties /etc/machine-id so that each system makes its own at first boot; on a
# read-only root that would be a new id at every boot (and a new journal directory on the log
# partition each time, and systemd's first-boot units every time): fix one per image.
systemd-machine-id-setup --root="$ROOT" >/dev/null
[ -s "$ROOT/etc/machine-id" ] || die "could not set /etc/machine-id"
fi
unmount_below "$ROOT"
log "root file system ready: $(du -sm --exclude=./boot/firmware "$ROOT" | cut -f1) MiB"

# --- partitions -----------------------------------------------------------------------------
BOOTFS=$WORK/bootfs
LOGFS=$WORK/logfs
if [ ! -d "$BOOTFS" ]; then  # (already moved out when REUSE_ROOTFS=1)
    mv "$ROOT/boot/firmware" "$BOOTFS" && mkdir -m 0755 "$ROOT/boot/firmware"
    mv "$ROOT/var/log" "$LOGFS" && mkdir -m 0755 "$ROOT/var/log"
fi

ROOT_MIB=$(( $(du -sm "$ROOT" | cut -f1) * 115 / 100 + 160 ))
log "file systems: boot ${BOOT_MIB} MiB FAT32, root ${ROOT_MIB} MiB ext4 (read-only), log ${LOG_MIB} MiB ext4"
rm -f "$WORK"/*.part
mkfs.vfat -F 32 -n EXOBOOT -C "$WORK/boot.part" $(( BOOT_MIB * 1024 )) >/dev/null
mcopy -s -p -m -i "$WORK/boot.part" "$BOOTFS"/* ::/
E2OPTS=(-q -t ext4 -E "root_owner=0:0")
mkfs.ext4 "${E2OPTS[@]}" -L EXOROOT -m 0 -d "$ROOT" "$WORK/root.part" "${ROOT_MIB}M" >/dev/null
mkfs.ext4 "${E2OPTS[@]}" -L EXOLOG -m 0 -d "$LOGFS" "$WORK/log.part" "${LOG_MIB}M" >/dev/null

IMG=$WORK/$NAME.img
P1=4; P2=$(( P1 + BOOT_MIB )); P3=$(( P2 + ROOT_MIB )); TOTAL=$(( P3 + LOG_MIB ))
truncate -s "${TOTAL}M" "$IMG"
sfdisk --quiet "$IMG" <<EOF
label: dos
unit: sectors
start=$(( P1 * 2048 )), size=$(( BOOT_MIB * 2048 )), type=c, bootable
start=$(( P2 * 2048 )), size=$(( ROOT_MIB * 2048 )), type=83
start=$(( P3 * 2048 )), size=$(( LOG_MIB * 2048 )), type=83
EOF
dd if="$WORK/boot.part" of="$IMG" bs=1M seek=$P1 conv=notrunc,sparse status=none
dd if="$WORK/root.part" of="$IMG" bs=1M seek=$P2 conv=notrunc,sparse status=none
dd if="$WORK/log.part" of="$IMG" bs=1M seek=$P3 conv=notrunc,sparse status=none
rm -f "$WORK/boot.part" "$WORK/root.part" "$WORK/log.part"
# Kernel and initrd beside the image for `make image-test` (QEMU boots them directly).
cp "$BOOTFS"/vmlinuz-* "$WORK/vmlinuz" && cp "$BOOTFS"/initrd.img-* "$WORK/initrd.img"

log "compressing (xz)"
xz -T0 -${XZ_LEVEL:-3} -c "$IMG" > "$DIST/$NAME.img.xz.part"
mv "$DIST/$NAME.img.xz.part" "$DIST/$NAME.img.xz"
(cd "$DIST" && sha256sum "$NAME.img.xz" > "$NAME.img.xz.sha256")

IMG_MIB=$(( $(stat -c %s "$IMG") / 1048576 ))
XZ_MIB=$(awk "BEGIN { printf \"%.1f\", $(stat -c %s "$DIST/$NAME.img.xz") / 1048576 }")
log "done: $DIST/$NAME.img.xz ($XZ_MIB MiB compressed, $IMG_MIB MiB on the card), sha256 $(cut -d' ' -f1 "$DIST/$NAME.img.xz.sha256")"
ENGINE=$(sed -n 's/^engine *= *"\([a-z]*\)".*/\1/p' "$WORK/config/exovoice.toml" | head -1)
log "speech engine: ${ENGINE:-whisper} (the card's exovoice.toml)$( [ -n "$VOSK_MODEL" ] || echo "; no Vosk model installed (make image VOSK_MODEL=model.zip)")"
printf 'image_build_s=%s image_mib=%s image_xz_mib=%s\n' "$(( $(date +%s) - START_S ))" "$IMG_MIB" "$XZ_MIB" > "$WORK/build-stats.txt"
