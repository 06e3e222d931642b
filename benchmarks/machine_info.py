"""One line naming the machine a benchmark ran on, printed first by every benchmark so that
its numbers are never quoted without it (these machines are shared: the load average says
how busy this one was)."""

from __future__ import annotations

import os
import platform


def describe_machine(*extra: str) -> str:
    model = "unknown CPU"
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    parts = [model, f"{os.cpu_count()} cores", platform.machine(),
             f"{platform.python_implementation()} {platform.python_version()}", *extra,
             f"load avg {os.getloadavg()[0]:.1f}"]
    return ", ".join(parts)
