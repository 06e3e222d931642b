"""The eval set's clean files as another microphone, room or speaker would give them.

Every eval file is a synthetic voice at one level (peaks at -6 dBFS), dry (no room) and at the
synthesizer's rate, and every choice of the engines was made on files like that. A wearer's
headset, room and way of speaking move all three. This takes a split's clean commands and
its distractors (with and without the wake word) and renders each through sox again:

- ``quieter_20dB`` / ``quieter_30dB``: a lower input gain or a softer voice;
- ``room``: sox ``reverb`` (reverberance 40 %, room scale 60 %, wet and dry mixed), the
  sound of an open microphone in a living room rather than a close headset;
- ``faster_1.3x`` / ``slower_0.7x``: sox ``tempo`` (time stretched, pitch kept), a quick
  speaker and a slow one. Time stretching leaves artefacts that a natural fast speaker does
  not have, so read it as a bound.

It prints, per variant, the intent error rate of the commands and the false activations of
the distractors next to the same files unchanged, all from one run on one core. Nothing is
chosen on it: it shows where the engine stands outside the conditions it was tuned in.

    python benchmarks/speech_recording_conditions.py [--engine whisper] [--split tune|heldout|both]
        [--cpu N] [--evalset out/speech_evalset] [--variants NAME ...] [--config FILE]

The eval set must exist (``make speech-evalset``).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from evalset_files import require_manifest
from speech_near_misses import pipeline_on_one_core

from appliance.speech.evaluation.runner import FileEvaluator
from appliance.speech.evaluation.scoring import ManifestRow, Summary, TrialResult, read_manifest

#: name -> (sox effect arguments, factor on the speech's end time)
VARIANTS: dict[str, tuple[tuple[str, ...], float]] = {
    "unchanged": ((), 1.0),
    "quieter_20dB": (("gain", "-20"), 1.0),
    "quieter_30dB": (("gain", "-30"), 1.0),
    "room": (("reverb", "40", "50", "60", "100", "0", "0"), 1.0),
    "faster_1.3x": (("tempo", "-s", "1.3"), 1 / 1.3),
    "slower_0.7x": (("tempo", "-s", "0.7"), 1 / 0.7),
}


@dataclass
class VariantTally:
    """One variant's figures: the commands (and the stops among them), the distractors after
    the wake word and without it, and every file that fired something it should not."""

    commands: Summary = field(default_factory=Summary)
    stops: Summary = field(default_factory=Summary)
    after_wake: Summary = field(default_factory=Summary)
    other: Summary = field(default_factory=Summary)
    wrong: list[str] = field(default_factory=list)
    #: Files that fired a command other than stop that was not said.
    not_stop: int = 0

    def add(self, row: ManifestRow, trial: TrialResult) -> None:
        which = self.commands if row.intent is not None else \
            self.after_wake if row.condition == "distractor_after_wake" else self.other
        which.add(trial)
        if row.intent == "stop":
            self.stops.add(trial)
        if trial.fired and trial.fired != [row.intent]:
            self.wrong.append(f"{row.wav.name} ({row.transcript!r}) -> {trial.fired}")
            self.not_stop += any(i not in ("stop", row.intent) for i in trial.fired)


def render(row: ManifestRow, effect: tuple[str, ...], factor: float, out: Path) -> ManifestRow:
    """``row``'s file through sox ``effect`` (16 kHz, 16 bit, mono, repeatable dither)."""
    if not effect:
        return row
    dst = out / row.wav.name
    subprocess.run(["sox", "-R", "-q", str(row.wav), "-r", "16000", "-b", "16", "-c", "1",
                    str(dst), *effect], check=True)
    end = None if row.speech_end_s is None else row.speech_end_s * factor
    return ManifestRow(dst, row.transcript, row.intent, row.condition, end, row.voice)


def evalset_arguments(ap: argparse.ArgumentParser, variants: list[str]) -> None:
    """The options of a benchmark that re-renders the eval set's files as ``variants``."""
    ap.add_argument("--engine", default="whisper")
    ap.add_argument("--config", type=Path, default=None, help="config file (default: shipped)")
    ap.add_argument("--split", choices=("tune", "heldout", "both"), default="both")
    ap.add_argument("--cpu", type=int, default=None, help="the CPU to pin to")
    ap.add_argument("--evalset", type=Path, default=Path("out/speech_evalset"))
    ap.add_argument("--variants", nargs="+", choices=variants, default=variants,
                    help="only these (default: all)")


def split_manifests(args: argparse.Namespace) -> dict[str, Path]:
    """Each selected split's manifest; a clear exit when the eval set is not there."""
    splits = ("tune", "heldout") if args.split == "both" else (args.split,)
    manifests = {s: args.evalset / s / "manifest.csv" for s in splits}
    for split, path in manifests.items():
        require_manifest(path, f"the {split} split")
    return manifests


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    evalset_arguments(ap, list(VARIANTS))
    args = ap.parse_args()
    if shutil.which("sox") is None:
        raise SystemExit("sox not found: apt-get install sox")
    manifests = split_manifests(args)
    evaluator = FileEvaluator(pipeline_on_one_core(args))
    for split, path in manifests.items():
        rows = [r for r in read_manifest(path)
                if r.condition == "clean" or r.condition.startswith("distractor")]
        print(f"{args.engine} {split}: {sum(r.intent is not None for r in rows)} clean "
              f"commands, {sum(r.intent is None for r in rows)} distractors", flush=True)
        print(f"  {'variant':14s} {'IER':>16s} {'FA after wake':>14s} {'FA no wake':>11s} "
              f"{'p50 / p95 ms':>14s}")
        for name in args.variants:
            effect, factor = VARIANTS[name]
            tally = VariantTally()
            with tempfile.TemporaryDirectory() as tmp:
                for row in rows:
                    tally.add(row, evaluator.run(render(row, effect, factor, Path(tmp))))
            m = tally.commands.metrics()
            p50, p95 = m["latency_ms_p50"], m["latency_ms_p95"]
            print(f"  {name:14s} {100 * (m['ier'] or 0):5.1f} % ({tally.commands.intent_errors:2d}/"
                  f"{tally.commands.commands}) {tally.after_wake.false_activations:5d}/"
                  f"{tally.after_wake.distractors:<8d} {tally.other.false_activations:4d}/"
                  f"{tally.other.distractors:<6d} {p50:6.0f} / {p95:4.0f}", flush=True)
            for line in tally.wrong:
                print(f"      fired: {line}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
