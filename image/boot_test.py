"""``make image-test``: boot the built SD image under qemu-system-aarch64 and check that it
comes up ready and safe with no exoskeleton, CAN HAT or headset attached.

Two boots, both of the image's own kernel and initrd (read off its FAT partition) on QEMU's
``virt`` machine with the whole card as a virtio disk (so fstab, the read-only root, the log
partition and the config on the boot partition are the real ones):

1. the image as built: systemd reaches multi-user, exovoice-config validated
   /boot/firmware/exovoice.toml, the motion process is up with real-time scheduling on its own
   core and waits (no crash loop) for can0, which is not there, and the voice process waits
   for a microphone;
2. the same image with a broken exovoice.toml on the boot partition: the config unit fails,
   the fault unit runs, and neither process is ever started.

The checks run inside the guest from a small probe script on a second disk, started by
systemd's own ``systemd.run=`` kernel parameter, which prints to the serial console and
powers off; nothing is added to the image. The artifact is never modified (the first boot
uses QEMU's snapshot mode, the second a scratch copy). Prints each check and the measured
boot times; exit status 1 if any check failed.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: Timers allowed on the read-only root (the image build refuses others too).
ALLOWED_TIMERS = {"systemd-tmpfiles-clean.timer"}
#: e2fsck's summary line for a clean file system, as the initramfs prints it.
ROOT_FSCK_CLEAN = re.compile(r": clean, \d+/\d+ files, \d+/\d+ blocks")
#: The boards the image supports (their device trees must take the CAN overlay).
BOARD_DTBS = ("bcm2837-rpi-3-b.dtb", "bcm2837-rpi-3-b-plus.dtb", "bcm2711-rpi-4-b.dtb")
#: Kernel command line options the image may use, and who reads them: anything else in
#: cmdline.txt is a typo or an option nobody honours. Values are not checked here.
KNOWN_CMDLINE = {
    "console": "kernel", "root": "kernel", "rootwait": "kernel", "ro": "kernel",
    "rw": "kernel", "cma": "kernel", "isolcpus": "kernel", "quiet": "kernel",
    "loglevel": "kernel", "net.ifnames": "systemd-udevd", "fsck.repair": "systemd-fsck",
    "fsck.mode": "systemd-fsck", "systemd.show_status": "systemd",
}

PROBE = r"""#!/bin/sh
# Runs in the guest as exovoice-probe.service (started through systemd.run=).
exec >/dev/console 2>&1
echo EXOVOICE-PROBE-BEGIN
i=0
while [ "$(systemctl is-active multi-user.target)" != active ] && [ $i -lt 900 ]; do
    sleep 1; i=$((i + 1))
    if [ $((i % 20)) = 0 ]; then
        jobs=$(systemctl list-jobs --no-legend --plain | awk '{print $2 "/" $4}' | tr '\n' ' ')
        echo "WAIT ${i}s: $jobs"
    fi
done
echo "PROBE multi_user $(systemctl is-active multi-user.target)"
mu=$(systemctl show -p ActiveEnterTimestampMonotonic --value multi-user.target)
echo "PROBE multi_user_us $mu"
echo "PROBE userspace_start_us $(systemctl show -p UserspaceTimestampMonotonic --value)"
# Let the processes run for a while: a crash loop or a watchdog kill would show as restarts.
sleep __SETTLE__
for u in exovoice-config exovoice-motion exovoice-voice exovoice-config-fault systemd-networkd; do
    echo "PROBE unit $u active=$(systemctl show -p ActiveState --value $u.service)" \
         "sub=$(systemctl show -p SubState --value $u.service)" \
         "result=$(systemctl show -p Result --value $u.service)" \
         "restarts=$(systemctl show -p NRestarts --value $u.service)" \
         "pid=$(systemctl show -p MainPID --value $u.service)"
done
pid=$(systemctl show -p MainPID --value exovoice-motion.service)
if [ "$pid" != 0 ]; then
    echo "PROBE motion_sched $(chrt -p "$pid" | head -2 | tr '\n' ' ')"
    echo "PROBE motion_affinity $(taskset -cp "$pid" | sed 's/.*: //')"
    echo "PROBE motion_user $(stat -c %U /proc/"$pid")"
    grep -E '^Cap(Eff|Amb)' /proc/"$pid"/status | tr '\n' ' ' | sed 's/^/PROBE motion_caps /'; echo
fi
echo "PROBE root_mount $(findmnt -n -o OPTIONS /)"
echo "PROBE boot_mount $(findmnt -n -o OPTIONS /boot/firmware)"
echo "PROBE log_mount $(findmnt -n -o OPTIONS /var/log)"
echo "PROBE rundir $(stat -c '%a %U %G' /run/exovoice 2>&1)"
wl=$(runuser -u exovoice -- /opt/exovoice/venv/bin/exovoice wearer list \
     --config /boot/firmware/exovoice.toml 2>&1 | head -1)
echo "PROBE wearers $(stat -L -c '%a %U %G' /var/lib/exovoice/wearers 2>&1) $wl"
# The default speech engine hears a shipped recording (the package's demo "robot stop"),
# as the service user, with the card's config: the model and front end load on the Pi's
# architecture and give the intent.
wav=$(ls /opt/exovoice/venv/lib/python3*/site-packages/appliance/speech/data/demo/06_stop.wav \
      2>/dev/null | head -1)
heard=$(runuser -u exovoice -- /opt/exovoice/venv/bin/exovoice transcribe \
        --config /boot/firmware/exovoice.toml "$wav" 2>&1 | tr '\n' ' ')
echo "PROBE heard_demo $heard"
# A motion command goes through the wake word's name check as well (a stop never does).
wav=$(ls /opt/exovoice/venv/lib/python3*/site-packages/appliance/speech/data/demo/02_stand.wav \
      2>/dev/null | head -1)
heard=$(runuser -u exovoice -- /opt/exovoice/venv/bin/exovoice -v transcribe \
        --config /boot/firmware/exovoice.toml "$wav" 2>&1 | tr '\n' ' ')
echo "PROBE heard_motion $heard"
int8=$(ls /opt/exovoice/venv/lib/python3*/site-packages/appliance/speech/data/whisper_int8/ 2>&1)
echo "PROBE whisper_int8 $(echo "$int8" | tr '\n' ' ')"
echo "PROBE failed $(systemctl --failed --no-legend --plain | awk '{print $1}' | tr '\n' ' ')"
# A unit that failed at any point of the boot, even if restarted or stopped since.
journalctl -b --no-pager -o cat | grep -E "Failed with result|Failed to start" \
    | sed 's/^/PROBE boot_failure /'
# (masked timers still listed because a target wants them are not loaded: left out)
echo "PROBE timers $(systemctl list-units --type=timer --all --no-legend --plain \
    | awk '$2 == "loaded" {print $1}' | tr '\n' ' ')"
echo "PROBE fsck_log $(tr '\n' ' ' < /run/initramfs/fsck.log 2>&1)"
ip -br link | sed 's/^/PROBE link /'
journalctl -b --no-pager -o short-monotonic -u exovoice-config -u exovoice-motion \
    -u exovoice-voice -u exovoice-config-fault | sed 's/^/JOURNAL /'
systemd-analyze 2>&1 | head -3 | sed 's/^/PROBE analyze /'
echo EXOVOICE-PROBE-END
systemctl --no-block poweroff
"""


@dataclass
class Boot:
    name: str
    log: str
    wall_s: float
    probe: dict[str, list[str]] = field(default_factory=dict)
    units: dict[str, dict[str, str]] = field(default_factory=dict)
    journal: list[str] = field(default_factory=list)


@dataclass
class Results:
    passed: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)

    def check(self, ok: bool, what: str, detail: str = "") -> None:
        line = what + (f"  [{detail}]" if detail else "")
        (self.passed if ok else self.failed).append(line)
        print(("PASS  " if ok else "FAIL  ") + line, flush=True)


def run(cmd: list[str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, check=True, text=True, capture_output=True)


def partitions(img: Path) -> list[dict[str, int]]:
    table = json.loads(run(["sfdisk", "--json", str(img)]).stdout)["partitiontable"]
    return [{"start": p["start"] * 512, "size": p["size"] * 512} for p in table["partitions"]]


def fat(img: Path, part: dict[str, int]) -> str:
    return f"{img}@@{part['start']}"


def extract_kernel(img: Path, work: Path) -> tuple[Path, Path]:
    boot = fat(img, partitions(img)[0])
    names = run(["mdir", "-b", "-i", boot, "::/"]).stdout.split()
    kernel = next(n for n in names if re.search(r"vmlinuz-[^/]*$", n))
    initrd = next(n for n in names if re.search(r"initrd\.img-[^/]*$", n))
    for name, dest in ((kernel, "vmlinuz"), (initrd, "initrd.img")):
        run(["mcopy", "-o", "-n", "-i", boot, "::" + name.rsplit("/", 1)[-1], str(work / dest)])
    return work / "vmlinuz", work / "initrd.img"


def make_probe_disk(work: Path, settle_s: int) -> Path:
    script = work / "probe.sh"
    script.write_text(PROBE.replace("__SETTLE__", str(settle_s)))
    disk = work / "probe.img"
    disk.unlink(missing_ok=True)
    run(["mkfs.vfat", "-n", "EXOPROBE", "-C", str(disk), "4096"])
    run(["mcopy", "-i", str(disk), str(script), "::probe.sh"])
    return disk


def boot(name: str, img: Path, kernel: Path, initrd: Path, probe: Path, *, snapshot: bool,
         timeout_s: float, work: Path) -> Boot:
    cmdline = " ".join([
        "console=ttyAMA0,115200", "root=LABEL=EXOROOT", "ro", "rootwait", "fsck.repair=yes",
        "isolcpus=3", "systemd.show_status=true",
        # The probe must not be part of the boot transaction (multi-user.target would wait for
        # it while it waits for multi-user): systemd.run= only hands it to systemd-run and
        # returns; the probe powers the machine off itself. systemd.run= alone would also
        # replace the default target, hence systemd.unit= and systemd.wants=.
        'systemd.run="/usr/bin/systemd-run --no-block --unit=exovoice-probe /bin/sh -c'
        " 'mkdir -p /run/probe; mount -o ro LABEL=EXOPROBE /run/probe;"
        " exec /bin/sh /run/probe/probe.sh'\"",
        "systemd.run_success_action=none", "systemd.run_failure_action=poweroff",
        "systemd.unit=multi-user.target", "systemd.wants=kernel-command-line.service",
    ])
    accel = "kvm" if os.access("/dev/kvm", os.W_OK) and os.uname().machine == "aarch64" else "tcg"
    cmd = [
        "qemu-system-aarch64", "-M", "virt", "-accel", accel,
        "-cpu", "cortex-a72" if accel == "tcg" else "host",
        "-smp", "4", "-m", "1024", "-nographic", "-no-reboot", "-nic", "none",
        "-kernel", str(kernel), "-initrd", str(initrd), "-append", cmdline,
        "-drive", f"file={img},format=raw,if=virtio,snapshot={'on' if snapshot else 'off'}",
        "-drive", f"file={probe},format=raw,if=virtio,readonly=on",
    ]
    serial = work / f"serial-{name}.log"
    print(f"boot {name}: {' '.join(cmd[:12])} ... (serial console -> {serial})", flush=True)
    start = time.monotonic()
    with serial.open("w") as out:
        try:
            subprocess.run(cmd, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                           timeout=timeout_s, check=False)
        except subprocess.TimeoutExpired:
            print(f"boot {name}: no power-off within {timeout_s:.0f} s", flush=True)
    wall = time.monotonic() - start
    text = serial.read_text(errors="replace").replace("\r", "")
    b = Boot(name, text, wall)
    block = text.split("EXOVOICE-PROBE-BEGIN", 1)[-1].split("EXOVOICE-PROBE-END", 1)[0]
    for line in block.splitlines():
        # The serial console is shared with the login prompt: a marker may not start the line.
        if "PROBE " in line:
            key, _, rest = line.split("PROBE ", 1)[1].partition(" ")
            b.probe.setdefault(key, []).append(rest.strip())
        elif "JOURNAL " in line:
            b.journal.append(line.split("JOURNAL ", 1)[1])
    for rest in b.probe.get("unit", []):
        unit, *pairs = rest.split()
        b.units[unit] = dict(p.split("=", 1) for p in pairs if "=" in p)
    return b


def first(b: Boot, key: str) -> str:
    return (b.probe.get(key) or [""])[0]


def check_good_boot(b: Boot, r: Results) -> None:
    r.check("EXOVOICE-PROBE-END" in b.log, "probe ran to the end and the guest powered off")
    r.check(first(b, "multi_user") == "active", "systemd reached multi-user.target")
    cfg, motion, voice = (b.units.get(u, {}) for u in ("exovoice-config", "exovoice-motion",
                                                       "exovoice-voice"))
    r.check(cfg.get("active") == "active" and cfg.get("result") == "success",
            "exovoice-config validated the boot partition's config", str(cfg))
    r.check(any("/boot/firmware/exovoice.toml: valid" in x for x in b.journal),
            "config read from /boot/firmware/exovoice.toml")
    r.check(motion.get("active") == "active" and motion.get("sub") == "running",
            "exovoice-motion is active (running)", str(motion))
    r.check(motion.get("restarts") == "0", "exovoice-motion did not crash or hit its watchdog",
            f"NRestarts={motion.get('restarts')}")
    r.check(voice.get("active") == "active" and voice.get("sub") == "running",
            "exovoice-voice is active (running)", str(voice))
    r.check(voice.get("restarts") == "0", "exovoice-voice is not in a restart loop",
            f"NRestarts={voice.get('restarts')}")
    links = " ".join(b.probe.get("link", []))
    r.check("can0" not in links, "no CAN interface present in the VM", links)
    exited = " ".join(x for x in b.journal if "Main process exited" in x)
    mj = " ".join(x for x in b.journal if "exovoice-motion[" in x).lower()
    r.check("can0" in mj and "exovoice-motion.service" not in exited,
            "motion process waits for can0 (says so, never exits)",
            "exited" if "exovoice-motion.service" in exited else "")
    vj = " ".join(x for x in b.journal if "exovoice-voice[" in x).lower()
    r.check(any(w in vj for w in ("microphone", "headset", "audio device", "input device"))
            and "exovoice-voice.service" not in exited,
            "voice process waits for a microphone (says so, never exits)",
            "exited" if "exovoice-voice.service" in exited else "")
    # The output edge is built only once the prompts have loaded and passed their checks, so
    # its warning (the VM has no earpiece) shows both; a prompt problem is an ERROR line.
    prompt_errors = [x for x in b.journal if "feedback:" in x and "ERROR" in x]
    r.check(not prompt_errors and "headset output" in vj and "traceback" not in vj,
            "voice process loaded the shipped prompts; no earpiece in the VM: says it runs "
            "silent", (prompt_errors or [x for x in b.journal if "headset output" in x]
                       or [""])[0][:200])
    sched = first(b, "motion_sched")
    r.check("SCHED_FIFO" in sched, "motion process runs SCHED_FIFO", sched)
    r.check(first(b, "motion_affinity") == "3", "motion process pinned to CPU 3",
            first(b, "motion_affinity"))
    r.check(first(b, "motion_user") == "exovoice", "motion process runs as user exovoice")
    heard = first(b, "heard_demo")
    r.check('"intent": "stop"' in heard, "the default speech engine hears the shipped "
            "'robot stop' recording as stop", heard[:300])
    r.check('"engine": "whisper"' in heard, "... and that engine is Whisper", heard[:300])
    motion = first(b, "heard_motion")
    r.check('"intent": "stand"' in motion and "name check" in motion,
            "... and the 'robot, stand up' recording as stand, through the wake word's name "
            "check", motion[:300])
    int8 = first(b, "whisper_int8")
    r.check("model.bin" in int8 and "QUANTIZED_INT8" in int8,
            "Whisper's int8 copy is in the image (no float copies at load)", int8[:200])
    r.check(first(b, "root_mount").startswith("ro"), "root file system is read-only",
            first(b, "root_mount"))
    r.check(first(b, "boot_mount").startswith("ro"), "boot partition is read-only",
            first(b, "boot_mount"))
    r.check(first(b, "log_mount").startswith("rw"), "log partition is writable",
            first(b, "log_mount"))
    r.check(first(b, "rundir") == "770 exovoice exovoice",
            "/run/exovoice is 0770 exovoice:exovoice", first(b, "rundir"))
    wearers = first(b, "wearers")
    r.check(wearers.startswith("700 exovoice exovoice no wearer profiles in"),
            "wearer profiles: /var/lib/exovoice/wearers is the log partition's 0700 folder of "
            "the service user, and `exovoice wearer list` reads it", wearers[:200])
    failures = b.probe.get("boot_failure", [])
    r.check(not failures, "no unit failed at any point of the boot", "; ".join(failures)[:400])
    timers = first(b, "timers").split()
    r.check(set(timers) <= ALLOWED_TIMERS, "only timers that write nowhere on the root",
            " ".join(timers))
    r.check("fsck not present" not in b.log and bool(ROOT_FSCK_CLEAN.search(b.log)),
            "the initramfs checked the root file system before mounting it",
            first(b, "fsck_log")[:200])


def check_bad_config_boot(b: Boot, r: Results) -> None:
    r.check("EXOVOICE-PROBE-END" in b.log, "bad config: probe ran and the guest powered off")
    r.check(first(b, "multi_user") == "active", "bad config: systemd still reaches multi-user")
    cfg, fault = b.units.get("exovoice-config", {}), b.units.get("exovoice-config-fault", {})
    r.check(cfg.get("active") == "failed", "bad config: exovoice-config failed", str(cfg))
    r.check(fault.get("active") == "active", "bad config: fault signal unit is running",
            str(fault))
    for unit in ("exovoice-motion", "exovoice-voice"):
        u = b.units.get(unit, {})
        r.check(u.get("active") in ("inactive", "failed") and u.get("pid") == "0",
                f"bad config: {unit} never started", str(u))
    r.check(any("will not move" in x for x in b.journal),
            "bad config: the journal says the appliance will not move")


def check_cmdline(text: str, r: Results) -> None:
    """cmdline.txt: one line of options that the kernel or systemd knows; ro, not rw."""
    lines = [x for x in text.splitlines() if x.strip()]
    r.check(len(lines) == 1, "cmdline.txt is one line", f"{len(lines)} lines")
    tokens = " ".join(lines).split()
    unknown = [t for t in tokens if t.split("=", 1)[0] not in KNOWN_CMDLINE]
    r.check(not unknown, "cmdline.txt names only options the kernel or systemd reads",
            " ".join(unknown))
    modes = [t for t in tokens if t in ("ro", "rw")]
    r.check(modes == ["ro"], "cmdline.txt mounts the root ro (and only says so once)",
            " ".join(modes))
    r.check("root=LABEL=EXOROOT" in tokens, "cmdline.txt names the root by its label")


def config_txt_files(text: str) -> list[str]:
    """The files config.txt asks the firmware to load (kernel, initramfs, device tree,
    overlays), as paths on the boot partition."""
    files = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line or line.startswith("["):
            continue
        if line.startswith("initramfs "):
            files.append(line.split()[1])
            continue
        key, _, value = line.partition("=")
        value = value.strip()
        if key.strip() in ("kernel", "device_tree") and value:
            files.append(value)
        elif key.strip() == "dtoverlay" and value.split(",", 1)[0]:
            files.append(f"overlays/{value.split(',', 1)[0]}.dtbo")
    return files


def check_boot_partition(img: Path, work: Path, r: Results) -> None:
    """What the boot test's own kernel command line never exercises (QEMU's virt board
    boots neither the Pi firmware nor config.txt nor cmdline.txt): checked statically."""
    part = fat(img, partitions(img)[0])
    listing = run(["mdir", "-/", "-b", "-i", part, "::/"]).stdout.split()
    present = {n.lstrip(":").lstrip("/").lower() for n in listing}
    for name in ("cmdline.txt", "config.txt"):
        run(["mcopy", "-o", "-n", "-i", part, f"::{name}", str(work / name)])
    check_cmdline((work / "cmdline.txt").read_text(), r)
    wanted = config_txt_files((work / "config.txt").read_text())
    missing = [f for f in wanted if f.lower() not in present]
    r.check(bool(wanted) and not missing,
            "config.txt names only files present on the boot partition",
            f"missing: {' '.join(missing)}" if missing else f"{len(wanted)} files")
    overlay = work / "exovoice-mcp2515.dtbo"
    run(["mcopy", "-o", "-n", "-i", part, "::overlays/exovoice-mcp2515.dtbo", str(overlay)])
    for board in BOARD_DTBS:
        dtb, merged = work / board, work / f"merged-{board}"
        if board.lower() not in present:
            r.check(False, f"{board} is on the boot partition")
            continue
        run(["mcopy", "-o", "-n", "-i", part, f"::{board}", str(dtb)])
        done = subprocess.run(["fdtoverlay", "-i", str(dtb), "-o", str(merged), str(overlay)],
                              capture_output=True, text=True, check=False)
        compat = subprocess.run(["fdtget", "-t", "s", str(merged), "/soc/spi@7e204000/can@0",
                                 "compatible"], capture_output=True, text=True, check=False)
        r.check(done.returncode == 0 and compat.stdout.strip() == "microchip,mcp2515",
                f"the CAN overlay applies to {board} (as the firmware would apply it)",
                (done.stderr + compat.stderr).strip()[:200])


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("image", type=Path, help="dist/exovoice-<version>-arm64.img.xz (or .img)")
    ap.add_argument("--work", type=Path, default=REPO / "build/image-test")
    ap.add_argument("--settle", type=int, default=120,
                    help="seconds the services run before they are inspected")
    ap.add_argument("--timeout", type=float, default=1200.0, help="per boot, seconds")
    args = ap.parse_args(argv)
    for tool in ("qemu-system-aarch64", "sfdisk", "mcopy", "mkfs.vfat", "xz", "fdtoverlay"):
        if shutil.which(tool) is None:
            print(f"image-test: {tool} missing (apt-get install qemu-system-arm fdisk mtools "
                  "dosfstools xz-utils device-tree-compiler)", file=sys.stderr)
            return 2
    work = args.work
    shutil.rmtree(work, ignore_errors=True)
    work.mkdir(parents=True)
    img = work / "disk.img"
    if args.image.suffix == ".xz":
        with img.open("wb") as out:
            subprocess.run(["xz", "-dc", str(args.image)], stdout=out, check=True)
    else:
        shutil.copyfile(args.image, img)
    kernel, initrd = extract_kernel(img, work)
    probe = make_probe_disk(work, args.settle)
    r = Results()
    check_boot_partition(img, work, r)
    load_before = os.getloadavg()

    good = boot("as-built", img, kernel, initrd, probe, snapshot=True, timeout_s=args.timeout,
                work=work)
    check_good_boot(good, r)

    boot_part = fat(img, partitions(img)[0])
    bad_cfg = work / "exovoice.toml"
    run(["mcopy", "-o", "-n", "-i", boot_part, "::exovoice.toml", str(bad_cfg)])
    bad_cfg.write_text(bad_cfg.read_text().replace("[motion]", "[motoin]", 1))
    run(["mcopy", "-o", "-i", boot_part, str(bad_cfg), "::exovoice.toml"])
    bad = boot("bad-config", img, kernel, initrd, probe, snapshot=True,
               timeout_s=args.timeout, work=work)
    check_bad_config_boot(bad, r)

    mu = first(good, "multi_user_us")
    multi_user_s = int(mu) / 1e6 if mu.isdigit() else float("nan")
    analyze = " | ".join(x for x in good.probe.get("analyze", []) if "Startup finished" in x)
    load_after = os.getloadavg()
    report = (f"boot (QEMU virt, TCG, 4 vCPU cortex-a72, 1 GiB): multi-user.target reached "
              f"{multi_user_s:.1f} s after kernel start; power-on to probe done "
              f"{good.wall_s:.0f} s wall (incl. {args.settle} s settle); {analyze}; host "
              f"{os.cpu_count()} cores, load average {load_before[0]:.1f} before the boots "
              f"and {load_after[0]:.1f} after (emulation is slower on a loaded host)")
    print(report)
    (work / "report.txt").write_text("\n".join(
        [report, *(f"PASS {x}" for x in r.passed), *(f"FAIL {x}" for x in r.failed)]) + "\n")
    print(f"image-test: {len(r.passed)} passed, {len(r.failed)} failed")
    return 0 if not r.failed else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
