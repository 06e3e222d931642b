#!/bin/sh
# Register qemu-aarch64-static as the binfmt_misc handler for arm64 ELF binaries, so the
# image's own binaries (dpkg maintainer scripts, python3 -m venv) run in the chroot on an
# x86_64 build machine. Written for machines without systemd (no systemd-binfmt): mounts
# binfmt_misc itself and writes the register line directly. Idempotent.
set -eu
QEMU=${QEMU_AARCH64:-/usr/bin/qemu-aarch64-static}
[ -x "$QEMU" ] || { echo "binfmt: $QEMU missing (apt-get install qemu-user-static)" >&2; exit 1; }
BINFMT=/proc/sys/fs/binfmt_misc
if [ ! -e "$BINFMT/register" ]; then
    mount -t binfmt_misc binfmt_misc "$BINFMT"
fi
if [ -e "$BINFMT/qemu-aarch64" ]; then
    if grep -q "interpreter $QEMU" "$BINFMT/qemu-aarch64" && grep -q '^flags: .*F' "$BINFMT/qemu-aarch64"; then
        echo "binfmt: aarch64 handler already registered ($QEMU)"
        exit 0
    fi
    # Another handler (e.g. the Debian wrapper without the F flag) would not work inside the
    # chroot, where the interpreter path does not exist: replace it.
    echo -1 > "$BINFMT/qemu-aarch64"
fi
# ELF64, little-endian, e_machine = 0xb7 (AArch64). Flag F: the kernel opens the
# interpreter now, so it works inside a chroot that does not contain it.
MAGIC='\x7f\x45\x4c\x46\x02\x01\x01\x00\x00\x00\x00\x00\x00\x00\x00\x00\x02\x00\xb7\x00'
MASK='\xff\xff\xff\xff\xff\xff\xff\x00\xff\xff\xff\xff\xff\xff\xff\xff\xfe\xff\xff\xff'
printf ':qemu-aarch64:M::%s:%s:%s:F\n' "$MAGIC" "$MASK" "$QEMU" > "$BINFMT/register"
echo "binfmt: registered $QEMU for aarch64"
