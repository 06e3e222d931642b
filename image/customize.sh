#!/usr/bin/env bash
# mmdebstrap --customize-hook for the exovoice image: runs on the build host with the
# finished Debian root in $1 (still set up for chroot: /proc, /sys and /dev mounted).
# Installs the appliance (venv, units, udev rules, boot partition files) and makes the root
# file system ready to be read-only. Called by image/build.sh, which exports the variables
# used here.
set -euo pipefail
ROOT=$1
: "${IMAGE_SRC:?}" "${REPO:?}" "${WORK:?}" "${WHEEL:?}" "${UV:?}" "${CONFIG:?}" "${PYVER:?}"
VENV=/opt/exovoice/venv
SITE=$ROOT$VENV/lib/python$PYVER/site-packages
log() { printf '[image customize] %s\n' "$*"; }

log "appliance files: units, network, udev, sysusers, tmpfiles, fstab, journald, hooks"
install -m 0644 "$IMAGE_SRC"/systemd/*.service "$ROOT/etc/systemd/system/"
install -m 0644 "$IMAGE_SRC"/network/*.network "$ROOT/etc/systemd/network/"
install -m 0644 "$REPO"/udev/*.rules "$WORK/render/70-exovoice-headset-local.rules" \
    "$ROOT/etc/udev/rules.d/"
install -D -m 0644 "$IMAGE_SRC/sysusers/exovoice.conf" "$ROOT/usr/lib/sysusers.d/exovoice.conf"
install -D -m 0644 "$IMAGE_SRC/tmpfiles/exovoice.conf" "$ROOT/usr/lib/tmpfiles.d/exovoice.conf"
cp -r --preserve=mode "$IMAGE_SRC"/rootfs/. "$ROOT/"
install -m 0755 "$IMAGE_SRC/dtb-add-symbols.sh" "$ROOT/usr/local/sbin/exovoice-dtb-add-symbols"
install -m 0644 "$WORK/render/config-txt.extra" "$ROOT/etc/default/raspi-firmware-custom"
install -m 0644 "$WORK/render/hostname" "$ROOT/etc/hostname"
sed -i "s/^127\.0\.1\.1.*/127.0.1.1\t$(cat "$WORK/render/hostname")/" "$ROOT/etc/hosts"

log "service user and groups (systemd-sysusers --root)"
systemd-sysusers --root="$ROOT" "$ROOT/usr/lib/sysusers.d/exovoice.conf"

log "venv $VENV (python3 -m venv in the image, packages installed from the host for aarch64)"
chroot "$ROOT" python3 -m venv --without-pip "$VENV"
[ -d "$SITE" ] || { echo "no $SITE: the image's python is not $PYVER" >&2; exit 1; }
# --constraint with the lock: every dependency is the locked version and its hash is
# checked; wheels only for everything with compiled code (checked below by ELF machine).
"$UV" pip install --quiet --target "$SITE" --python-platform aarch64-manylinux_2_36 \
    --python-version "$PYVER" --constraint "$REPO/requirements.lock" "$WHEEL"
rm -rf "$SITE/bin"
python3 - "$SITE" <<'EOF'
import pathlib, sys
bad = []
for so in pathlib.Path(sys.argv[1]).rglob("*.so*"):
    if so.is_file() and not so.is_symlink():
        head = so.read_bytes()[:20]
        if head[:4] == b"\x7fELF" and int.from_bytes(head[18:20], "little") != 0xB7:
            bad.append(str(so))
if bad:
    sys.exit("not aarch64 code in the image venv:\n" + "\n".join(bad))
print(f"[image customize] all native extensions are aarch64")
EOF
cat > "$ROOT$VENV/bin/exovoice" <<EOF
#!$VENV/bin/python
import sys

from appliance.cli import main

sys.exit(main())
EOF
chmod 0755 "$ROOT$VENV/bin/exovoice"
# The root is read-only: byte-compile now (same 3.11 bytecode on any platform), with hashes
# so a changed file time can never make Python want to rewrite a .pyc.
python3 -m compileall -q -j 2 --invalidation-mode unchecked-hash "$SITE" >/dev/null || true
mkdir -p "$ROOT/opt/exovoice/docs"
install -m 0644 "$REPO/docs/image.md" "$ROOT/opt/exovoice/docs/" 2>/dev/null || true

log "boot partition: overlay, config.txt, cmdline.txt, the wearer's config"
FW=$ROOT/boot/firmware
install -D -m 0644 "$WORK/exovoice-mcp2515.dtbo" "$FW/overlays/exovoice-mcp2515.dtbo"
# The initramfs was built when the kernel was installed, before our fstab existed; rebuild
# it now, with FSTYPE=ext4 (image/initramfs/conf.d/exovoice) telling the fsck hook the
# root's type, so that fsck and fsck.ext4 are in it and the root is checked (and repaired,
# fsck.repair=yes) before it is mounted. The boot test checks for it.
chroot "$ROOT" update-initramfs -u -k all >/dev/null
chroot "$ROOT" sh -c 'lsinitramfs /boot/initrd.img-* | grep -q "sbin/fsck$"' \
    || { echo "customize: the initramfs has no fsck (see image/initramfs/conf.d)" >&2; exit 1; }
log "initramfs rebuilt with fsck and fsck.ext4 for the root file system"
chroot "$ROOT" env DEB_MAINT_PARAMS=configure sh /etc/kernel/postinst.d/z50-raspi-firmware
chroot "$ROOT" /usr/local/sbin/exovoice-dtb-fixup
# raspi-firmware writes "root=... rw" and our raspi-extra-cmdline adds "ro": keep one, ro
# (the root is read-only; systemd would otherwise see both and the last one wins silently).
sed -i -E 's/(^| )rw( |$)/\1\2/; s/  +/ /g' "$FW/cmdline.txt"
[ "$(tr ' ' '\n' < "$FW/cmdline.txt" | grep -cxE 'rw|ro')" = 1 ] && grep -qw ro "$FW/cmdline.txt" \
    || { echo "customize: cmdline.txt must say ro once and not rw: $(cat "$FW/cmdline.txt")" >&2
         exit 1; }
# The overlay must apply (libfdt, as the firmware does) to every supported board's tree.
for board in bcm2837-rpi-3-b bcm2837-rpi-3-b-plus bcm2711-rpi-4-b; do
    fdtoverlay -i "$FW/$board.dtb" -o "$WORK/$board-check.dtb" "$FW/overlays/exovoice-mcp2515.dtbo"
    [ "$(fdtget -t s "$WORK/$board-check.dtb" /soc/spi@7e204000/can@0 compatible)" = microchip,mcp2515 ]
done
log "overlay applies to the Pi 3B, 3B+ and 4B trees"
install -m 0644 "$CONFIG" "$FW/exovoice.toml"
if [ -d "$(dirname "$CONFIG")/profiles" ]; then
    mkdir -p "$FW/profiles"
    install -m 0644 "$(dirname "$CONFIG")"/profiles/*.toml "$FW/profiles/"
fi
# The commands' default config (/etc/exovoice/exovoice.toml, e.g. for `exovoice send stop`)
# is the wearer's file on the boot partition.
mkdir -p "$ROOT/etc/exovoice"
ln -sfn /boot/firmware/exovoice.toml "$ROOT/etc/exovoice/exovoice.toml"
ln -sfn /boot/firmware/profiles "$ROOT/etc/exovoice/profiles"
# Wearer speech profiles ([speech] profiles_dir) need a writable ext4 (atomic renames,
# symlinks, 0600 files): the log partition's, made by tmpfiles at boot.
mkdir -p "$ROOT/var/lib/exovoice"
ln -sfn /var/log/exovoice/wearers "$ROOT/var/lib/exovoice/wearers"
grep -q '^dtoverlay=exovoice-mcp2515' "$FW/config.txt"
grep -q 'root=LABEL=EXOROOT' "$FW/cmdline.txt"

if [ -n "${VOSK_MODEL:-}" ]; then
    sha=${VOSK_MODEL_SHA256:-$(sha256sum "$VOSK_MODEL" | cut -d' ' -f1)}
    log "Vosk model $(basename "$VOSK_MODEL") (sha256 $sha): exovoice models install"
    cp "$VOSK_MODEL" "$ROOT/tmp/vosk-model.zip"
    chroot "$ROOT" "$VENV/bin/exovoice" models install /tmp/vosk-model.zip --sha256 "$sha" \
        --config /boot/firmware/exovoice.toml
    rm -f "$ROOT/tmp/vosk-model.zip"
else
    log "no VOSK_MODEL: the image uses the pocketsphinx engine (its model ships in the wheel)"
fi

log "enabling units; read-only root tweaks"
systemctl --root="$ROOT" enable systemd-networkd.service exovoice-config.service \
    exovoice-motion.service exovoice-voice.service >/dev/null 2>&1
# No IP network at all: nothing to wait for, nothing to sync time from.
systemctl --root="$ROOT" mask systemd-networkd-wait-online.service >/dev/null 2>&1
# Timers and state that would need a writable root; state of the ALSA mixer is not kept.
systemctl --root="$ROOT" mask alsa-state.service alsa-restore.service \
    systemd-random-seed.service e2scrub_all.timer e2scrub_reap.service \
    apt-daily.timer apt-daily-upgrade.timer fstrim.timer \
    dpkg-db-backup.timer dpkg-db-backup.service >/dev/null 2>&1 || true
# Every timer left must be one that writes nowhere on the root (the boot test checks the
# running system against the same list).
units=$(systemctl --root="$ROOT" list-unit-files --type=timer --no-legend) \
    || { echo "customize: cannot list the image's timers" >&2; exit 1; }
timers=$(echo "$units" | awk '$2 != "masked" && $2 != "disabled" {print $1}' | sort | tr '\n' ' ')
log "timers left: ${timers:-none}"
for t in $timers; do
    case "$t" in
        systemd-tmpfiles-clean.timer) ;;  # cleans /tmp and /var/tmp: tmpfs
        *) echo "customize: timer $t is enabled on a read-only root; mask it or allow it" >&2
           exit 1 ;;
    esac
done
mkdir -p "$ROOT/var/log/journal" "$ROOT/var/log/exovoice"
chroot "$ROOT" chown exovoice:exovoice /var/log/exovoice
chmod 0750 "$ROOT/var/log/exovoice"
chroot "$ROOT" systemd-tmpfiles --create --prefix=/var/log/journal >/dev/null 2>&1 || true
touch "$ROOT/opt/exovoice/.built"
log "done"
