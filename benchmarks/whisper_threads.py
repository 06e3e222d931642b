"""Whisper with one CTranslate2 thread against two: wall time per decoding and per file.

    python benchmarks/whisper_threads.py [--manifest M.csv] [--conditions clean,fan_5dB]
                                         [--threads 1,2] [--limit N]

``eval-speech`` counts a decoding's CPU time over all threads (``time.process_time``), so
it cannot show what a second thread gains: the work is the same or more, only the wait may
be shorter. This loads one pipeline per thread count in one process and runs every file
through each, the order alternating file by file so that a busy neighbour costs both the same,
and prints wall and CPU time per Whisper decoding and per file, and whether each file fired
the same intents with every count (it should: the threads split the same arithmetic).
Run it on idle cores; the second thread's gain is what the wearer would wait less.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from evalset_files import require_manifest
from machine_info import describe_machine

from appliance.speech.capture import read_wav, split_frames
from appliance.speech.config import load_speech_config
from appliance.speech.evaluation.scoring import read_manifest
from appliance.speech.pipeline import SpeechPipeline

DEFAULT_MANIFEST = Path("out/speech_evalset/tune/manifest.csv")


class TimedModel:
    """Wraps the Whisper model's ``transcribe``: wall and CPU time of every decoding."""

    def __init__(self, model: Any) -> None:
        self._model = model
        self.wall_ms: list[float] = []
        self.cpu_ms: list[float] = []

    def transcribe(self, *args: Any, **kwargs: Any) -> Any:
        w0, c0 = time.perf_counter(), time.process_time()
        result = self._model.transcribe(*args, **kwargs)
        self.wall_ms.append((time.perf_counter() - w0) * 1000.0)
        self.cpu_ms.append((time.process_time() - c0) * 1000.0)
        return result

    def __getattr__(self, name: str) -> Any:
        return getattr(self._model, name)


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manifest", type=Path, default=DEFAULT_MANIFEST)
    ap.add_argument("--conditions", default="clean,fan_5dB,babble_10dB")
    ap.add_argument("--threads", default="1,2")
    ap.add_argument("--limit", type=int, default=0, help="at most N files (0: all)")
    args = ap.parse_args()
    require_manifest(args.manifest)
    counts = [int(t) for t in args.threads.split(",")]
    wanted = set(args.conditions.split(","))
    rows = [r for r in read_manifest(args.manifest) if r.condition in wanted]
    if args.limit:
        rows = rows[:args.limit]
    print(describe_machine())
    base = load_speech_config(None).replace(engine="whisper")
    runs: dict[int, tuple[SpeechPipeline, TimedModel]] = {}
    for n in counts:
        pipeline = SpeechPipeline.from_config(config=base.replace(whisper_threads=n),
                                              engine="whisper")
        timed = TimedModel(pipeline.recognizer.model)  # type: ignore[attr-defined]
        pipeline.recognizer.model = timed  # type: ignore[attr-defined]
        runs[n] = (pipeline, timed)
    file_wall: dict[int, list[float]] = {n: [] for n in counts}
    fired: dict[int, list[tuple[str | None, ...]]] = {n: [] for n in counts}
    for i, row in enumerate(rows):
        frames = list(split_frames(read_wav(row.wav)))
        order = counts if i % 2 == 0 else counts[::-1]
        for n in order:
            pipeline, _ = runs[n]
            pipeline.reset()
            t0 = time.perf_counter()
            events = list(pipeline.process(iter(frames)))
            file_wall[n].append((time.perf_counter() - t0) * 1000.0)
            fired[n].append(tuple(e.intent for e in events))
    print(f"{len(rows)} files ({args.conditions}) of {args.manifest}")
    print(f"{'threads':>7} {'decodings':>9} {'wall p50':>9} {'wall p95':>9} {'cpu p50':>8} "
          f"{'cpu p95':>8} {'file wall p50':>13} {'file wall p95':>13}   (ms)")
    for n in counts:
        t = runs[n][1]
        print(f"{n:>7} {len(t.wall_ms):>9} {pct(t.wall_ms, 50):>9.0f} {pct(t.wall_ms, 95):>9.0f}"
              f" {pct(t.cpu_ms, 50):>8.0f} {pct(t.cpu_ms, 95):>8.0f}"
              f" {pct(file_wall[n], 50):>13.0f} {pct(file_wall[n], 95):>13.0f}")
    first = counts[0]
    for n in counts[1:]:
        differ = sum(a != b for a, b in zip(fired[first], fired[n], strict=True))
        ratio = pct(runs[n][1].wall_ms, 50) / pct(runs[first][1].wall_ms, 50)
        print(f"threads {n} against {first}: decoding wall p50 ratio {ratio:.2f}, "
              f"files that fired differently {differ} of {len(rows)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
