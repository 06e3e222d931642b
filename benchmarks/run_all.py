"""``make bench``: the quick benchmarks one after another (motion core, CAN, NLU, runtime),
each printing what it measures here. The long ones have their own targets: ``make
speech-bench`` (speech pipelines over the evaluation set), ``make feedback-bench`` (prompts
in the headset), ``make fuzz`` (10^6 inputs per decoder) and
``benchmarks/hil_vcan_bench.py`` (boots the vcan VM).

    .venv/bin/python benchmarks/run_all.py
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
QUICK = ("motion_bench.py", "can_bench.py", "nlu_bench.py", "runtime_bench.py")


def main() -> int:
    failed = []
    for name in QUICK:
        print(f"== {name}", flush=True)
        started = time.monotonic()
        rc = subprocess.call([sys.executable, str(HERE / name)], cwd=HERE.parent)
        print(f"== {name}: exit {rc} after {time.monotonic() - started:.0f} s", flush=True)
        if rc != 0:
            failed.append(name)
    if failed:
        print("failed: " + ", ".join(failed))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
