"""``make fuzz``: 10^6 mutated intent-socket datagrams and 10^6 CAN frames (feedback bursts
and host commands) through the real decoders, with the same harness and oracles as the
tests (``tests/fuzzing.py``), which run 10^5 of each inside ``make test``.

Prints inputs/s, crashes and motions caused; exits 1 if either is not 0. A crash is any
exception out of a decoder (it would stop the process that met the input).

    .venv/bin/python benchmarks/fuzz.py [--socket N] [--can N] [--seed S]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the shared harness in tests/

from machine_info import describe_machine

from tests.fuzzing import (
    fuzz_feedback_decoder,
    fuzz_host_command_decoder,
    fuzz_intent_socket,
)


def _run(name: str, job: Callable[[], Any]) -> tuple[Any, int]:
    try:
        return job(), 0
    except Exception:
        print(f"{name}: CRASH\n{traceback.format_exc()}")
        return None, 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--socket", type=int, default=1_000_000, help="datagrams (default 10^6)")
    ap.add_argument("--can", type=int, default=1_000_000,
                    help="frames for each CAN decoder (default 10^6)")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    print(f"machine: {describe_machine()}")
    failures = 0
    with tempfile.TemporaryDirectory(prefix="exovoice-fuzz-") as tmp:
        n = args.socket
        rep, crashed = _run("intent socket", lambda: fuzz_intent_socket(
            Path(tmp) / "intent.sock", n_random_bytes=n * 4 // 10, n_random_json=n * 2 // 10,
            n_mutated=n - n * 4 // 10 - n * 2 // 10, seed=args.seed))
        failures += crashed
        if rep is not None:
            print(f"intent socket: {rep.sent} datagrams in {rep.elapsed_s:.1f} s = "
                  f"{rep.sent / rep.elapsed_s:,.0f}/s; crashes 0; motions caused "
                  f"{rep.motions_caused} (from garbage {rep.accepted_from_garbage}, not "
                  f"well-formed {rep.accepted_not_well_formed}); {rep.accepted_mutations} "
                  f"mutations still well-formed and accepted; {rep.refused_total} refused "
                  f"by kind {rep.refusals}; server still works: {rep.still_works}")
            failures += rep.motions_caused > 0 or not rep.still_works
    fb, crashed = _run("feedback decoder", lambda: fuzz_feedback_decoder(args.can, args.seed))
    failures += crashed
    if fb is not None:
        print(f"CAN feedback decoder: {fb.sent} frames in {fb.elapsed_s:.1f} s = "
              f"{fb.sent / fb.elapsed_s:,.0f}/s; crashes 0; motions caused "
              f"{fb.motions_caused} (feedback from invalid frames); {fb.produced} feedback "
              f"records from {fb.clean_bursts} clean bursts; {fb.counter.total} frames refused")
        failures += fb.motions_caused > 0 or fb.produced != fb.clean_bursts
    hc, crashed = _run("host command decoder",
                       lambda: fuzz_host_command_decoder(args.can, args.seed))
    failures += crashed
    if hc is not None:
        print(f"CAN host command decoder: {hc.sent} frames in {hc.elapsed_s:.1f} s = "
              f"{hc.sent / hc.elapsed_s:,.0f}/s; crashes 0; motions caused "
              f"{hc.motions_caused} (decoded with a disallowed value); {hc.decoded} decoded, "
              f"{hc.counter.total} refused")
        failures += hc.motions_caused > 0
    print("fuzz: PASS" if failures == 0 else f"fuzz: FAIL ({failures} problems)")
    return 0 if failures == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
