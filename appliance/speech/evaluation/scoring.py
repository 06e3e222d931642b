"""``exovoice eval-speech``: WER, IER (paper eq. 9), false activations, latency and RTF.

Manifest: CSV with columns ``wav,transcript,intent`` and optionally ``condition`` and
``speech_end_s`` (where speech ends in the file; written by the evaluation-set generator, else
the endpointer's estimate is used). Paths are relative to the manifest. ``intent`` is one of
the intent names or ``none`` (no command may fire).

Scoring per file (each file is an independent trial; the pipeline is reset between files):
- command file: correct iff exactly one intent fired and it is the expected one (a missed
  command, a wrong one, or an extra one is an intent error);
- ``none`` file: a false activation iff any intent fired;
- WER over command files: reference transcript vs. all recognised words of the file;
- latency: end of speech -> event of the fired intent, command files that fired.
"""

from __future__ import annotations

import csv
import math
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from appliance.speech.edit_distance import edit_distance
from appliance.speech.grammar import normalize_words

INTENT_LABELS = ("maintain", "stand", "sit", "stop", "walk", "slow_down", "speed_up", "none")


#: The manifest format, for ``eval-speech --help`` and docs/speech.md.
MANIFEST_FORMAT = f"""\
MANIFEST.csv: a CSV file with a header line. Columns (any order; others are ignored):
  wav           path of a WAV file, relative to the manifest's folder (any rate, 8-32 bit
                PCM or float, any channels: it is converted like the microphone's audio)
  transcript    the words spoken (for WER; may be empty for non-commands)
  intent        the intent that must fire, or "none" when no command may fire; one of
                {", ".join(INTENT_LABELS)}
  condition     optional: a label to group results by (clean, fan5, babble10, ...)
  speech_end_s  optional: where speech ends in the file, in seconds (latency is measured
                from it; without it, from the endpointer's estimate)
  voice         optional: who speaks (adds a per-voice table)
Example:
  wav,transcript,intent,condition
  clean/01_stand.wav,robot stand up,stand,clean
  fan5/07_chat.wav,what time is it,none,fan5
"""


class ManifestError(ValueError):
    """The manifest is unusable; the message names the line."""


@dataclass(frozen=True)
class ManifestRow:
    wav: Path
    transcript: str
    intent: str | None  # None: no command may fire
    condition: str = "(none)"  # the manifest has no condition column or leaves it empty
    speech_end_s: float | None = None
    voice: str = ""  # who speaks (per-voice tables); "" when the manifest does not say


def read_manifest(path: str | Path) -> list[ManifestRow]:
    p = Path(path)
    try:
        # utf-8-sig: a spreadsheet's CSV export starts with a byte order mark, which would
        # otherwise be part of the first column's name
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise ManifestError(f"{p}: cannot read manifest ({exc})") from None
    reader = csv.DictReader(text.splitlines())
    need = {"wav", "transcript", "intent"}
    if reader.fieldnames is None or not need <= set(reader.fieldnames):
        raise ManifestError(f"{p}: line 1: header must have columns wav,transcript,intent")
    rows = []
    for line_no, rec in enumerate(reader, start=2):
        intent = (rec.get("intent") or "").strip().lower()
        if intent not in INTENT_LABELS:
            raise ManifestError(f"{p}: line {line_no}: intent {intent!r} is not one of "
                                f"{', '.join(INTENT_LABELS)}")
        wav = (rec.get("wav") or "").strip()
        if not wav:
            raise ManifestError(f"{p}: line {line_no}: empty wav path")
        end_raw = (rec.get("speech_end_s") or "").strip()
        try:
            end = float(end_raw) if end_raw else None
        except ValueError:
            raise ManifestError(f"{p}: line {line_no}: speech_end_s {end_raw!r} is not a number"
                                ) from None
        rows.append(ManifestRow(
            wav=(p.parent / wav), transcript=(rec.get("transcript") or "").strip(),
            intent=None if intent == "none" else intent,
            condition=(rec.get("condition") or "").strip() or "(none)", speech_end_s=end,
            voice=(rec.get("voice") or "").strip(),
        ))
    if not rows:
        raise ManifestError(f"{p}: no rows")
    return rows


@dataclass
class TrialResult:
    row: ManifestRow
    fired: list[str]
    hypothesis: str
    latency_ms: float | None
    processing_s: float
    audio_s: float
    #: (class, probability) of each utterance, from engines that score classes (embedding)
    scores: tuple[tuple[str, float], ...] = ()

    @property
    def intent_error(self) -> bool:
        return self.fired != [self.row.intent]

    @property
    def false_activation(self) -> bool:
        return bool(self.fired)

    @property
    def wrong(self) -> bool:
        """Scored as an error: a non-command that fired, or a command not fired as itself."""
        return self.false_activation if self.row.intent is None else self.intent_error

    def describe(self) -> str:
        """One line for a list of wrong files (``eval-speech --errors``, the benchmarks)."""
        return (f"{self.row.wav}: expected {self.row.intent or 'none'}, fired {self.fired}, "
                f"heard {self.hypothesis!r}")


def percentile(values: list[float], q: float) -> float | None:
    if not values:
        return None
    s = sorted(values)
    k = (len(s) - 1) * q / 100.0
    lo, hi = math.floor(k), math.ceil(k)
    return s[lo] + (s[hi] - s[lo]) * (k - lo)


@dataclass
class Summary:
    utterances: int = 0
    commands: int = 0
    intent_errors: int = 0
    distractors: int = 0
    false_activations: int = 0
    word_errors: int = 0
    ref_words: int = 0
    latencies_ms: list[float] = field(default_factory=list)
    processing_s: float = 0.0
    audio_s: float = 0.0

    def add(self, t: TrialResult) -> None:
        self.utterances += 1
        self.processing_s += t.processing_s
        self.audio_s += t.audio_s
        if t.row.intent is None:
            self.distractors += 1
            self.false_activations += int(t.false_activation)
            return
        self.commands += 1
        self.intent_errors += int(t.intent_error)
        ref = normalize_words(t.row.transcript)
        self.word_errors += edit_distance(ref, normalize_words(t.hypothesis))
        self.ref_words += len(ref)
        if t.latency_ms is not None:
            self.latencies_ms.append(t.latency_ms)

    def metrics(self) -> dict[str, float | int | None]:
        def ratio(a: int, b: int) -> float | None:
            return round(a / b, 4) if b else None

        p50 = percentile(self.latencies_ms, 50)
        p95 = percentile(self.latencies_ms, 95)
        return {
            "utterances": self.utterances,
            "wer": ratio(self.word_errors, self.ref_words),
            "ier": ratio(self.intent_errors, self.commands),
            "false_activation_rate": ratio(self.false_activations, self.distractors),
            "latency_ms_p50": None if p50 is None else round(p50, 1),
            "latency_ms_p95": None if p95 is None else round(p95, 1),
            "rtf": round(self.processing_s / self.audio_s, 4) if self.audio_s else None,
        }


def evaluate(
    rows: Iterable[ManifestRow], run_file: Callable[[ManifestRow], TrialResult],
) -> tuple[Summary, dict[str, Summary], list[TrialResult]]:
    total = Summary()
    per_condition: dict[str, Summary] = {}
    trials = []
    for row in rows:
        t = run_file(row)
        trials.append(t)
        total.add(t)
        per_condition.setdefault(row.condition, Summary()).add(t)
    return total, per_condition, trials


def per_voice(trials: Iterable[TrialResult]) -> dict[str, Summary]:
    out: dict[str, Summary] = {}
    for t in trials:
        if t.row.voice:
            out.setdefault(t.row.voice, Summary()).add(t)
    return out


def per_intent(trials: Iterable[TrialResult]) -> dict[str, Summary]:
    """Command files by the intent they should give ("stop" must be the best heard)."""
    out: dict[str, Summary] = {}
    for t in trials:
        if t.row.intent is not None:
            out.setdefault(t.row.intent, Summary()).add(t)
    return out


def det_points(trials: Iterable[TrialResult], steps: int = 100
               ) -> list[tuple[float, float, float]]:
    """(threshold, false-accept rate, false-reject rate) over a common threshold on the
    engine's class probability, from the scores the trials recorded.

    A command file is accepted at threshold t if one of its utterances was scored as its own
    ``wake:<intent>`` class with probability >= t; a non-command file is a false accept if
    any utterance was scored as any ``wake:`` class with probability >= t. Files of engines
    that record no scores are skipped (the list is empty for them).
    """
    pos: list[float] = []
    neg: list[float] = []
    for t in trials:
        if not t.scores:
            continue
        if t.row.intent is None:
            neg.append(max((p for c, p in t.scores if c.startswith("wake:")), default=0.0))
        else:
            pos.append(max((p for c, p in t.scores if c == f"wake:{t.row.intent}"),
                           default=0.0))
    if not pos or not neg:
        return []
    points = []
    for i in range(steps + 1):
        th = i / steps
        far = sum(v >= th and v > 0 for v in neg) / len(neg)
        frr = sum(not (v >= th and v > 0) for v in pos) / len(pos)
        points.append((th, far, frr))
    return points


def plot_det(points: list[tuple[float, float, float]], path: str | Path, title: str,
             operating: dict[str, float] | None = None) -> None:
    """The DET curve as a PNG (matplotlib, no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    far = [max(p[1], 1e-4) * 100 for p in points]
    frr = [max(p[2], 1e-4) * 100 for p in points]
    ax.plot(far, frr, "-", color="tab:blue", label="common threshold 0..1")
    for th, a, r in points:
        if round(th * 100) in (30, 50, 70, 90):
            ax.annotate(f"{th:.1f}", (max(a, 1e-4) * 100, max(r, 1e-4) * 100), fontsize=7)
    if operating:
        ax.plot([max(operating["far"], 1e-4) * 100], [max(operating["frr"], 1e-4) * 100],
                "o", color="tab:red", label="as configured")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("false accepts: non-command files firing a command (%)")
    ax.set_ylabel("false rejects: commands not heard as themselves (%)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(str(path), dpi=120)
    plt.close(fig)


def format_table(total: Summary, per_condition: dict[str, Summary]) -> str:
    def pct(v: float | int | None) -> str:
        return "   -  " if v is None else f"{100 * float(v):5.1f}%"

    def ms(v: float | int | None) -> str:
        return "    -" if v is None else f"{float(v):5.0f}"

    head = (f"{'condition':24s} {'n':>4s} {'WER':>7s} {'IER':>7s} {'FA':>7s} "
            f"{'p50ms':>6s} {'p95ms':>6s} {'RTF':>6s}")
    lines = [head, "-" * len(head)]
    items = sorted(per_condition.items())
    if len(items) != 1:  # with one condition the total would repeat its row
        items.append(("total", total))
    for name, s in items:
        m = s.metrics()
        rtf = "   -" if m["rtf"] is None else f"{float(m['rtf']):6.3f}"
        lines.append(f"{name[:24]:24s} {s.utterances:4d} {pct(m['wer']):>7s} "
                     f"{pct(m['ier']):>7s} {pct(m['false_activation_rate']):>7s} "
                     f"{ms(m['latency_ms_p50']):>6s} {ms(m['latency_ms_p95']):>6s} {rtf}")
    return "\n".join(lines)


class ProgressBar:
    """A progress bar on stderr: redrawn in place on a terminal, a line per 10 % otherwise."""

    def __init__(self, total: int, stream: TextIO | None = None, min_total: int = 20) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = total >= min_total
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.done = 0
        self._last_decile = -1

    def step(self) -> None:
        self.done += 1
        if not self.enabled:
            return
        frac = self.done / self.total
        if self.tty:
            bar = "#" * int(30 * frac)
            self.stream.write(f"\r[{bar:30s}] {self.done}/{self.total}")
            if self.done == self.total:
                self.stream.write("\n")
        elif int(frac * 10) != self._last_decile:
            self._last_decile = int(frac * 10)
            self.stream.write(f"eval-speech: {self.done}/{self.total} files\n")
        self.stream.flush()
