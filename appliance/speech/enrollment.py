"""Guided enrollment: what the wearer is asked to say, how each take is checked, and the
session that collects the takes (from the headset, or from a folder of WAV files).

The script (defaults: 3 takes per command):
1. 10 s of the wearer's usual background, in silence (it sets the take checks' noise floor
   and is mixed into the takes during adaptation);
2. every command of the paper's vocabulary with the wake word, each intent at least
   ``takes`` times and each of its paper phrases at least once ("robot, stand up",
   "robot, stand", ...), round-robin, so the same command does not come twice in a row
   while others remain;
3. negatives: everyday sentences with and without "robot", and "robot" alone. (Commands
   without the wake word were tried as negatives too: the wearer's own "stand up" then
   pulled "robot, stand up" towards "no wake word", and the bank has such clips already.)

Every take is checked before it is kept (``check_take``): empty, too quiet, clipped, only
noise, too long, or (commands) heard by the generic model as a different command. A refused
take is prompted again with the reason, up to ``max_attempts`` times; a take that never
passes is left out and reported, never learnt.
"""

from __future__ import annotations

import csv
import logging
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import numpy as np

from appliance.speech.adaptation import Take, speech_span

log = logging.getLogger(__name__)

SAMPLE_RATE_HZ = 16000
#: The paper's command vocabulary (the first phrases of each intent in config/intents.yaml):
#: what a wearer is taught to say, so what enrollment asks for.
PAPER_COMMANDS: dict[str, tuple[str, ...]] = {
    "maintain": ("keep moving", "don't change", "maintain speed"),
    "stand": ("stand up", "stand"),
    "sit": ("sit down", "sit"),
    "stop": ("stop moving", "stop"),
    "walk": ("walk forward", "walk", "move forward", "move", "forward"),
    "slow_down": ("slow down", "slow"),
    "speed_up": ("speed up", "go faster", "faster"),
}
#: The wearer's own negatives: the everyday kind of thing said near the appliance.
NEGATIVES_WITH_WAKE = ("robot, how are you today", "robot, what is the date",
                       "robot, I am a bit tired")
NEGATIVES_WITHOUT_WAKE = ("could you open the door for me", "I would like some water",
                          "we are going outside after lunch")
BACKGROUND_S = 10.0

MIN_TAKE_S = 0.3
MAX_SPEECH_S = {"command": 4.0, "negative": 7.0}
MIN_PEAK_DBFS = -40.0
CLIP_LEVEL = 32700
MIN_SNR_DB = 10.0
OTHER_COMMAND_P = 0.9  # the generic model must be this sure of another command to flag


@dataclass(frozen=True)
class Step:
    """One take to record: what to say and which class of the command model it is."""

    key: str  # file stem: "cmd03-stand", "neg01", "background"
    kind: str  # "background", "command" or "negative"
    text: str  # what the wearer says ("" for the background)
    label: str  # command model class ("none" for the background)

    @property
    def intent(self) -> str | None:
        return self.label.split(":", 1)[1] if self.label.startswith("wake:") else None


def enrollment_script(takes: int = 3, wake_word: str = "robot",
                      commands: dict[str, tuple[str, ...]] | None = None) -> list[Step]:
    if not 1 <= takes <= 10:
        raise ValueError("takes per command must be within 1 .. 10")
    commands = commands or PAPER_COMMANDS
    steps = [Step("background", "background", "", "none")]
    per_intent = {i: [ps[k % len(ps)] for k in range(max(takes, len(ps)))]
                  for i, ps in commands.items()}
    order: list[tuple[str, str]] = []
    rounds = max(len(v) for v in per_intent.values())
    for r in range(rounds):  # round-robin: each command once per round
        for intent in commands:
            if r < len(per_intent[intent]):
                order.append((intent, per_intent[intent][r]))
    for n, (intent, phrase) in enumerate(order):
        steps.append(Step(f"cmd{n:02d}-{intent}", "command", f"{wake_word}, {phrase}",
                          f"wake:{intent}"))
    negatives = [(t.replace("robot", wake_word), "wake_other") for t in NEGATIVES_WITH_WAKE]
    negatives += [(t, "none") for t in NEGATIVES_WITHOUT_WAKE]
    negatives += [(wake_word, "wake_only")]
    for n, (text, label) in enumerate(negatives):
        steps.append(Step(f"neg{n:02d}", "negative", text, label))
    return steps


@dataclass(frozen=True)
class TakeCheck:
    ok: bool
    reason: str = ""  # short, for the prompt and the log: "too quiet", "clipped", ...


def level_dbfs(x: np.ndarray) -> float:
    peak = float(np.max(np.abs(x.astype(np.int32)))) if x.size else 0.0
    return 20 * np.log10(max(peak, 1.0) / 32768.0)


def check_take(samples: np.ndarray, step: Step, *, noise_floor_db: float | None = None,
               heard: Callable[[np.ndarray], tuple[str, float]] | None = None) -> TakeCheck:
    """Is this take usable for ``step``? ``noise_floor_db``: the background's 10 ms RMS
    level (dBFS); ``heard``: the generic model, (class, probability) of a take."""
    x = np.asarray(samples)
    if x.ndim != 1 or x.size < int(MIN_TAKE_S * SAMPLE_RATE_HZ):
        return TakeCheck(False, "empty")
    if step.kind == "background":
        if np.count_nonzero(np.abs(x.astype(np.int32)) >= CLIP_LEVEL) > 3:
            return TakeCheck(False, "clipped")
        if x.size < int(0.8 * BACKGROUND_S * SAMPLE_RATE_HZ):
            return TakeCheck(False, "too short")
        return TakeCheck(True)
    if level_dbfs(x) < MIN_PEAK_DBFS:
        return TakeCheck(False, "too quiet")
    if np.count_nonzero(np.abs(x.astype(np.int32)) >= CLIP_LEVEL) > 3:
        return TakeCheck(False, "clipped")
    n = x.size // 160
    frames = x[: n * 160].astype(np.float64).reshape(n, 160)
    rms_db = 10 * np.log10(np.mean(frames**2, axis=1) + 1e-3) - 10 * np.log10(32768.0**2)
    floor = noise_floor_db if noise_floor_db is not None else float(np.percentile(rms_db, 10))
    loud = rms_db > floor + MIN_SNR_DB
    # Under 150 ms above the background, or a steady sound (speech rises and falls by far
    # more than 8 dB within a take; a fan, a hum or a hiss does not).
    if np.count_nonzero(loud) < 15 or np.percentile(rms_db, 95) - np.percentile(rms_db, 10) < 8:
        return TakeCheck(False, "only noise")
    span = speech_span(x)
    if span is not None and (span[1] - span[0]) / SAMPLE_RATE_HZ > MAX_SPEECH_S[step.kind]:
        return TakeCheck(False, "too long")
    if heard is not None and step.kind == "command":
        label, p = heard(x)
        if label.startswith("wake:") and label != step.label and p >= OTHER_COMMAND_P:
            other = label.split(":", 1)[1].replace("_", " ")
            return TakeCheck(False, f"sounded like {other}")
    return TakeCheck(True)


def background_level_db(background: np.ndarray) -> float:
    """Median 10 ms RMS level of the background recording, dBFS."""
    n = background.size // 160
    if n == 0:
        return -90.0
    frames = background[: n * 160].astype(np.float64).reshape(n, 160)
    return float(np.median(10 * np.log10(np.mean(frames**2, axis=1) + 1e-3)
                           - 10 * np.log10(32768.0**2)))


class TakeSource(Protocol):
    """Where takes come from: the headset (prompt, then record) or a folder of files."""

    def record(self, step: Step, attempt: int, reason: str) -> np.ndarray | None:
        """The take for ``step``; ``reason`` says why the previous attempt was refused
        (""), None when this source has no (more) take for it."""
        ...


class Progress(Protocol):
    def step(self, k: int, n: int, step: Step, attempt: int) -> None: ...
    def result(self, step: Step, check: TakeCheck) -> None: ...
    def done(self, ok: bool) -> None: ...


@dataclass
class TerminalProgress:
    """``take 4 of 33: say "robot, stand up"`` lines, and each take's verdict."""

    write: Callable[[str], None] = print

    def step(self, k: int, n: int, step: Step, attempt: int) -> None:
        what = "stay quiet (background)" if step.kind == "background" else f'say "{step.text}"'
        again = f" (attempt {attempt})" if attempt > 1 else ""
        self.write(f"take {k} of {n}: {what}{again}")

    def result(self, step: Step, check: TakeCheck) -> None:
        self.write("  ok" if check.ok else f"  again: {check.reason}")

    def done(self, ok: bool) -> None:
        self.write("enrollment complete" if ok else "enrollment incomplete")


@dataclass
class Session:
    steps: list[Step]
    takes: list[Take] = field(default_factory=list)
    background: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int16))
    refused: list[tuple[str, str]] = field(default_factory=list)  # (step key, reason)
    missing: list[str] = field(default_factory=list)  # steps without a usable take
    attempts: int = 0


def run_session(steps: Sequence[Step], source: TakeSource, progress: Iterable[Progress], *,
                heard: Callable[[np.ndarray], tuple[str, float]] | None = None,
                max_attempts: int = 3) -> Session:
    """Collect a checked take for every step (the background first)."""
    sinks = list(progress)
    session = Session(list(steps))
    floor_db: float | None = None
    for k, step in enumerate(steps, start=1):
        reason = ""
        for attempt in range(1, max_attempts + 1):
            for s in sinks:
                s.step(k, len(steps), step, attempt)
            samples = source.record(step, attempt, reason)
            if samples is None:
                break
            session.attempts += 1
            check = check_take(samples, step, noise_floor_db=floor_db, heard=heard)
            for s in sinks:
                s.result(step, check)
            if check.ok:
                if step.kind == "background":
                    session.background = np.asarray(samples, dtype=np.int16)
                    floor_db = background_level_db(session.background)
                else:
                    session.takes.append(Take(step.key, step.label,
                                              np.asarray(samples, dtype=np.int16)))
                break
            reason = check.reason
            session.refused.append((step.key, check.reason))
            log.info("enroll: take %s refused: %s", step.key, check.reason)
        else:
            session.missing.append(step.key)
            continue
        if samples is None:
            session.missing.append(step.key)
    for s in sinks:
        s.done(not session.missing)
    return session


# --- the folder source -------------------------------------------------------------------

MANIFEST_HELP = """DIR/manifest.csv: a header line, then one line per take. Columns:
  wav     the take's WAV file, relative to DIR (any rate/width/channels: converted)
  key     the script step it answers (exovoice enroll --print-script lists them:
          background, cmd00-maintain, ..., neg00, ...)
A step may have several lines: they are the attempts, in order (the first that passes its
checks is used). Steps without a line are reported as missing."""


class ManifestError(ValueError):
    """The folder's manifest cannot be used: one line."""


class FolderTakes:
    """Takes recorded with any device, named in ``manifest.csv`` by script step."""

    def __init__(self, folder: Path, steps: Sequence[Step]) -> None:
        from appliance.speech.capture import AudioReadError, read_wav

        self.folder = folder
        manifest = folder / "manifest.csv"
        try:
            # utf-8-sig: the byte order mark of a spreadsheet's CSV export is no column name
            with manifest.open(newline="", encoding="utf-8-sig") as fh:
                rows = list(csv.DictReader(fh))
        except FileNotFoundError:
            raise ManifestError(f"{manifest} missing\n{MANIFEST_HELP}") from None
        except (OSError, UnicodeDecodeError, csv.Error) as exc:
            raise ManifestError(f"{manifest} unreadable: {exc}") from None
        keys = {s.key for s in steps}
        self.files: dict[str, list[np.ndarray]] = {}
        for n, row in enumerate(rows, start=2):
            key, wav = (row.get("key") or "").strip(), (row.get("wav") or "").strip()
            if not key or not wav:
                raise ManifestError(f"{manifest} line {n}: needs 'wav' and 'key'")
            if key not in keys:
                raise ManifestError(f"{manifest} line {n}: {key!r} is no step of the script")
            path = (folder / wav).resolve()
            if folder.resolve() not in path.parents:
                raise ManifestError(f"{manifest} line {n}: {wav!r} is outside {folder}")
            try:
                self.files.setdefault(key, []).append(read_wav(path))
            except AudioReadError as exc:
                raise ManifestError(f"{manifest} line {n}: {exc}") from None

    def record(self, step: Step, attempt: int, reason: str) -> np.ndarray | None:
        takes = self.files.get(step.key, [])
        return takes[attempt - 1] if attempt <= len(takes) else None
