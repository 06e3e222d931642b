"""Where the wait between the end of a command and its intent goes, command by command.

    python benchmarks/speech_latency_parts.py [--manifest M.csv] [--limit N]

Whisper is not streaming: it decodes once at a pause (the last 100 ms quiet) and the
endpointer closes the utterance after its short hangover (0.1 s) only when that decoding
is a sure command, else after the long one (0.5 s; docs/speech.md, "Only a sure command ends
the utterance early"). This runs every file of an eval manifest through the shipped pipeline,
watches the pause decodings, and sorts every command that fired by why it waited:

- short: closed after the short hangover;
- sure-command rule: the pause decoding had words after the wake word, at a mean log p
  under the early floor, so it was read as the wake word alone;
- wake word alone / other words: the pause decoding gave no command to close on;
- decoded late: the pause decoding had the command, but came after the long hangover had
  mostly run (the pause test passed late: a noise whose level swings);
- no pause decoding: the pause test never passed.

The wait is counted from the endpointer's end of speech (RNNoise), the finalisation is the
CPU time the event adds (``finalize_ms``). Run it on an idle core (``taskset -c 1``).
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from evalset_files import require_manifest
from machine_info import describe_machine

from appliance.speech.capture import read_wav, split_frames
from appliance.speech.engine_whisper import MIN_AVG_LOGPROB_EARLY, OTHER_TOKEN
from appliance.speech.evaluation.scoring import read_manifest
from appliance.speech.grammar import normalize_words
from appliance.speech.pipeline import SpeechPipeline

DEFAULT_MANIFEST = Path("out/speech_evalset/tune/manifest.csv")
SHORT_WAIT_MS = 300.0  # between the two hangovers (0.1 s + RNNoise's delay, 0.5 s)
KINDS = ("short", "sure-command rule", "wake word alone / other words", "decoded late",
         "no pause decoding")


class PauseWatcher:
    """Stands in for the recogniser and notes every new pause decoding (``partial``)."""

    def __init__(self, recognizer: Any) -> None:
        self._rec = recognizer
        self.decodings: list[tuple[Any, tuple[str, ...]]] = []

    def partial(self) -> list[str]:
        before = self._rec.pause_decoding
        words = self._rec.partial()
        now = self._rec.pause_decoding
        if now is not None and (before is None or now[0] is not before[0]):
            self.decodings.append(now)
        return list(words)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._rec, name)


def kind_of(wait_ms: float, decodings: list[tuple[Any, tuple[str, ...]]], wake: str) -> str:
    if wait_ms <= SHORT_WAIT_MS:
        return "short"
    if not decodings:
        return "no pause decoding"
    result, reading = decodings[-1]
    after = list(reading[reading.index(wake) + 1:]) if wake in reading else []
    if [w for w in after if w != OTHER_TOKEN]:
        return "decoded late"
    words = normalize_words(result.text)
    said_more = wake in words and words.index(wake) < len(words) - 1
    if said_more and result.avg_logprob < MIN_AVG_LOGPROB_EARLY:
        return "sure-command rule"
    return "wake word alone / other words"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--manifest", type=Path, default=DEFAULT_MANIFEST)
    ap.add_argument("--limit", type=int, default=0, help="at most N files (0: all)")
    args = ap.parse_args()
    rows = [r for r in read_manifest(require_manifest(args.manifest)) if r.intent is not None]
    if args.limit:
        rows = rows[:args.limit]
    print(describe_machine())
    pipeline = SpeechPipeline.from_config(engine="whisper", wearer="")
    if not hasattr(pipeline.recognizer, "pause_decoding"):
        print("the whisper engine is not available here", file=sys.stderr)
        return 2
    watcher = PauseWatcher(pipeline.recognizer)
    pipeline.recognizer = watcher  # type: ignore[assignment]
    wake = pipeline.vocab.wake_word.split()[-1]
    waits: dict[str, list[float]] = collections.defaultdict(list)
    finals: list[float] = []
    by_condition: dict[str, collections.Counter[str]] = collections.defaultdict(
        collections.Counter)
    for row in rows:
        pipeline.reset()
        watcher.decodings.clear()
        for event in pipeline.process(split_frames(read_wav(row.wav))):
            if event.intent is not None:
                t = event.timings
                wait_ms = (t.decided_at_s - t.audio_end_s) * 1000.0
                kind = kind_of(wait_ms, watcher.decodings, wake)
                waits[kind].append(wait_ms)
                finals.append(t.finalize_ms)
                by_condition[kind][row.condition] += 1
            watcher.decodings.clear()
    total = sum(len(v) for v in waits.values())
    print(f"{len(rows)} command files of {args.manifest}; {total} commands fired")
    print(f"{'why it waited':<32} {'commands':>8} {'wait p50':>9} {'wait p95':>9}   "
          "conditions (most first)")
    for kind in KINDS:
        w = waits.get(kind, [])
        if not w:
            print(f"{kind:<32} {0:>8}")
            continue
        top = ", ".join(f"{c} {n}" for c, n in by_condition[kind].most_common(4))
        print(f"{kind:<32} {len(w):>8} {np.percentile(w, 50):>9.0f} "
              f"{np.percentile(w, 95):>9.0f}   {top}")
    if finals:
        print(f"finalisation (CPU the event adds): p50 {np.percentile(finals, 50):.0f} ms, "
              f"p95 {np.percentile(finals, 95):.0f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
