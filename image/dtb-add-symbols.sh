#!/bin/sh
# Publish the one label the exovoice MCP2515 overlay needs ("gpio") in the __symbols__ node
# of Debian's upstream Raspberry Pi device trees. They are built without symbols (dtc -@),
# and without them the firmware cannot resolve an overlay's <&gpio> reference.
# Usage: dtb-add-symbols.sh FILE.dtb...   Idempotent; fails if a tree has no GPIO node there.
set -eu
for dtb in "$@"; do
    fdtget "$dtb" /soc/gpio@7e200000 phandle >/dev/null || {
        echo "dtb-add-symbols: $dtb has no /soc/gpio@7e200000 with a phandle" >&2; exit 1; }
    fdtput -p -t s "$dtb" /__symbols__ gpio /soc/gpio@7e200000
done
