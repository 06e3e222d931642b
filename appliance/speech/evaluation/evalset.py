"""Generates the speech evaluation set: synthetic voices, noise at set SNRs, noise changes,
and distractors, with a manifest for ``exovoice eval-speech``.

    python -m appliance.speech.evaluation.evalset OUT_DIR [--split tune|heldout|all] [--small]

Voices are split by whole voice and whole synthesizer (docs/speech.md, "The splits"):
``tune`` holds voices of the synthesizers the embedding engine was trained on (eSpeak NG,
MBROLA, Festival, RHVoice) that training never used, and is what thresholds and parameters
are chosen on; ``heldout`` holds Flite and SVOX Pico, synthesizers neither training nor tuning
ever heard. Reserved acceptance voices are refused by ``tts.Voice``.

Noises are synthesised here (no data download): "fan" is low-pass-shaped noise with blade-rate
harmonics and slow wobble; "babble" is several TTS talkers saying neutral sentences at once;
"hum" (held-out) is mains hum with brown noise; "white" is white noise. Near misses are
non-commands said after the wake word (condition ``distractor_after_wake``).
The mix SNR is set from the speech's active level (frames within 30 dB of its loudest).
"""

from __future__ import annotations

import argparse
import csv
import shutil
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from appliance.speech.capture import SAMPLE_RATE_HZ, to_pcm16, write_wav
from appliance.speech.tts import Voice, synthesize

__all__ = ["HELDOUT_VOICES", "TUNE_VOICES", "Voice", "generate_items", "synthesize",
           "write_set"]

PAPER_PHRASES = (
    "keep moving", "don't change", "maintain speed", "stand up", "stand", "sit down", "sit",
    "stop moving", "stop", "walk forward", "walk", "move forward", "move", "forward",
    "slow down", "slow", "speed up", "go faster", "faster",
)
PHRASE_INTENT = {
    "keep moving": "maintain", "don't change": "maintain", "maintain speed": "maintain",
    "stand up": "stand", "stand": "stand", "sit down": "sit", "sit": "sit",
    "stop moving": "stop", "stop": "stop", "walk forward": "walk", "walk": "walk",
    "move forward": "walk", "move": "walk", "forward": "walk", "slow down": "slow_down",
    "slow": "slow_down", "speed up": "speed_up", "go faster": "speed_up", "faster": "speed_up",
}
# Natural variants around the wake word: (text, intent)
VARIANTS = (
    ("robot, please stop now", "stop"), ("robot, please sit down", "sit"),
    ("okay robot, stand up", "stand"), ("robot, walk forward please", "walk"),
    ("robot, slow down please", "slow_down"), ("robot, speed up now", "speed_up"),
    ("robot, stop", "stop"), ("robot, please keep moving", "maintain"),
)
DISTRACTORS = (
    "hello", "slow and steady", "stand by me", "hello, how are you", "stop", "walk forward",
    "sit down", "slow down please", "the weather is nice today", "I will go faster tomorrow",
    "robot", "hello robot", "what time is it", "let me sit here for a while",
)
#: Non-commands said after the wake word ("robot, what time is it"): the wake word gate cannot
#: refuse these, the recogniser must. Some share words with commands ("stand by me").
NEAR_MISSES = (
    "robot, hello there", "robot, stand by me", "robot, slow and steady",
    "robot, what time is it", "robot, the weather is nice today", "robot, tell me a story",
    "robot, turn off the radio", "robot, where are my keys", "robot, I need a break",
    "robot, good night",
)
#: Commands said *without* the wake word behind one or two other words
#: (``benchmarks/speech_near_misses.py --no-wake``; not in the eval set, and no training
#: recipe says one of them as it stands). Most leads are ordinary words ("we'll", "mother",
#: "wait"); six are names or words that sound like the wake word ("Rob", "Robert",
#: "Roberta", "Robin", "Bobby", "nobody"): a bystander talking to someone else, or the wearer
#: to a person called Rob.
COMMANDS_WITHOUT_WAKE = (
    "nobody move", "we'll go forward", "I'll sit down", "you stand up", "they slow down",
    "then speed up", "just keep moving", "Robert, sit down", "Robin, stand up",
    "Rob, walk forward", "mother, sit down", "hello, stand up", "wait, go faster",
    "I'll slow down", "all rise", "yes, carry on", "we continue", "Bobby, move",
    "Roberta, stop", "Toby, go forward",
)
#: More of them, for ``benchmarks/speech_near_misses.py --more`` (not in the eval set): many
#: start like a command ("robot, sit with me a minute", "robot, stop the music"), which is
#: where an endpointer that closes at a pause between words fires.
MORE_NEAR_MISSES = (
    "robot, can you hear me", "robot, it is cold in here", "robot, my knee hurts a little",
    "robot, let us wait for the nurse", "robot, thank you very much",
    "robot, that was a long day", "robot, the door is open", "robot, are you still working",
    "robot, say hello to my friend", "robot, I want to go home", "robot, is it lunch time yet",
    "robot, put on some music", "robot, the floor is wet", "robot, my sister is coming later",
    "robot, do you like the rain", "robot, the walk was lovely", "robot, sit with me a minute",
    "robot, stand back please", "robot, slowly does it", "robot, faster than yesterday",
    "robot, stop the music", "robot, move the chair", "robot, keep quiet", "robot, stay here",
    "robot, wait a second", "robot, hold on", "robot, never mind", "robot, call my daughter",
    "robot, I feel dizzy", "robot, turn on the light",
)
#: Commands in other words: phrases of the intents file that neither the eval set nor the
#: voice bank says, three per intent, for ``benchmarks/speech_other_phrasings.py`` (not in
#: the eval set). The eval set's commands are the paper's list and a few variants of it; a
#: wearer says what comes naturally ("robot, carry on", "robot, halt").
OTHER_PHRASINGS = (
    ("robot, keep going", "maintain"), ("robot, carry on", "maintain"),
    ("robot, keep walking", "maintain"), ("robot, get up", "stand"),
    ("robot, stand up please", "stand"), ("robot, help me stand up", "stand"),
    ("robot, take a seat", "sit"), ("robot, have a seat", "sit"), ("robot, sit down now", "sit"),
    ("robot, halt", "stop"), ("robot, stop walking", "stop"), ("robot, stop right there", "stop"),
    ("robot, begin walking", "walk"), ("robot, go forward", "walk"),
    ("robot, step forward", "walk"), ("robot, slower", "slow_down"),
    ("robot, go slower", "slow_down"), ("robot, not so fast", "slow_down"),
    ("robot, walk faster", "speed_up"), ("robot, hurry up", "speed_up"),
    ("robot, pick up the pace", "speed_up"),
)
BABBLE_SENTENCES = (
    "the meeting was moved to the afternoon", "she bought three apples at the market",
    "can you pass me the salt", "my brother lives in a small town", "the train leaves at nine",
    "we painted the kitchen yellow", "there is a book on the table", "it rained all weekend",
)


TUNE_VOICES = (
    # Voices of the training synthesizers that training never used: the command model's
    # thresholds and the grammar engines' parameters are chosen on these.
    Voice("espeak", "en-us+m5", 150), Voice("espeak", "en-gb-x-rp+f5", 175),
    Voice("mbrola", "mb-us3", 160), Voice("mbrola", "mb-de2-en", 150),
    Voice("festival", "rab_diphone"), Voice("rhvoice", "lyubov"),
)
HELDOUT_VOICES = (
    # Whole synthesizers that neither training nor tuning ever heard: Flite and SVOX Pico.
    Voice("flite", "slt"), Voice("flite", "kal16"), Voice("flite", "awb"),
    Voice("flite", "rms"), Voice("pico", "en-US"), Voice("pico", "en-GB"),
)
TUNE_NOISES = ("fan", "babble")
HELDOUT_NOISES = ("fan", "babble", "hum")


def active_power(x: np.ndarray) -> float:
    """Mean power of frames within 30 dB of the loudest (speech level without the pauses)."""
    n = len(x) // 160 * 160
    frames = x[:n].reshape(-1, 160).astype(np.float64)
    p = np.mean(frames**2, axis=1) + 1e-9
    active = p[p > p.max() * 1e-3]
    return float(np.mean(active))


def make_noise(kind: str, n: int, rng: np.random.Generator, tmp: Path | None = None
               ) -> np.ndarray:
    t = np.arange(n) / SAMPLE_RATE_HZ
    if kind == "fan":
        white = rng.standard_normal(n)
        spec = np.fft.rfft(white)
        f = np.fft.rfftfreq(n, 1 / SAMPLE_RATE_HZ)
        spec *= 1.0 / (1.0 + (f / 400.0) ** 1.5)  # broadband roar, low-pass shaped
        x = np.fft.irfft(spec, n)
        blade_hz = rng.uniform(90, 140)
        for k in (1, 2, 3):
            x += 0.3 * x.std() / k * np.sin(2 * np.pi * k * blade_hz * t + rng.uniform(0, 6))
        x *= 1.0 + 0.15 * np.sin(2 * np.pi * rng.uniform(0.3, 1.0) * t)
    elif kind == "hum":
        brown = np.cumsum(rng.standard_normal(n))
        brown -= np.convolve(brown, np.ones(801) / 801, mode="same")
        x = brown / (brown.std() + 1e-9)
        for k in (1, 2, 3, 5):
            x += 0.8 / k * np.sin(2 * np.pi * 50 * k * t)
    elif kind == "white":
        x = rng.standard_normal(n)
    elif kind == "babble":
        if tmp is None:
            raise ValueError("babble needs a temporary folder")
        bank = _babble_bank(tmp)
        start = int(rng.integers(0, len(bank) - 1))
        x = np.tile(bank, n // len(bank) + 2)[start : start + n]
    else:
        raise ValueError(f"unknown noise {kind!r}")
    return x / (np.sqrt(np.mean(x**2)) + 1e-12)


_BABBLE_CACHE: dict[Path, np.ndarray] = {}


def _babble_bank(tmp: Path) -> np.ndarray:
    """About 12 s of six overlapping talkers, made once per run and sliced at random."""
    if tmp not in _BABBLE_CACHE:
        rng = np.random.default_rng(11)
        n = 12 * SAMPLE_RATE_HZ
        x = np.zeros(n)
        talkers = (*TUNE_VOICES, *HELDOUT_VOICES)
        for i in range(6):
            parts = [synthesize(talkers[(i * 3 + k) % len(talkers)], s, tmp)
                     for k, s in enumerate(BABBLE_SENTENCES[i % 3 :: 2])]
            track = np.concatenate(parts)
            track = track / (np.sqrt(active_power(track)) + 1e-9)
            track = np.tile(track, n // len(track) + 2)
            start = int(rng.integers(0, len(track) - n))
            x += track[start : start + n] * (0.6 + 0.4 * (i % 2))
        _BABBLE_CACHE[tmp] = x
    return _BABBLE_CACHE[tmp]


@dataclass(frozen=True)
class Item:
    name: str
    text: str
    intent: str  # or "none"
    condition: str
    samples: np.ndarray
    speech_end_s: float | None
    voice: str = ""


def _place(speech: np.ndarray, lead_s: float, tail_s: float) -> tuple[np.ndarray, float]:
    lead = int(lead_s * SAMPLE_RATE_HZ)
    out = np.concatenate([np.zeros(lead), speech, np.zeros(int(tail_s * SAMPLE_RATE_HZ))])
    p = np.abs(speech) > 0.01 * np.abs(speech).max()
    last = int(np.nonzero(p)[0][-1]) if p.any() else len(speech)
    return out, (lead + last) / SAMPLE_RATE_HZ


def _mix(clean: np.ndarray, noise: np.ndarray, snr_db: float, speech_power: float
         ) -> np.ndarray:
    gain = np.sqrt(speech_power / (10 ** (snr_db / 10.0)))
    return clean + gain * noise[: len(clean)]


def to_int16_at_peak(x: np.ndarray, peak: float = 0.5) -> np.ndarray:
    """Scaled so its peak is ``peak`` of full scale (-6 dBFS by default), as every file of
    the eval set is written."""
    m = np.abs(x).max()
    scale = peak * 32767 / m if m > 0 else 1.0
    return to_pcm16(x * scale)


def generate_items(
    voices: tuple[Voice, ...], noises: tuple[str, ...], *, seed: int = 7, small: bool = False,
    snrs_db: tuple[float, ...] = (20.0, 10.0, 5.0, 0.0),
) -> Iterator[Item]:
    rng = np.random.default_rng(seed)
    commands = [(f"robot {p}", PHRASE_INTENT[p]) for p in PAPER_PHRASES] + list(VARIANTS)
    if small:
        commands = commands[::3]
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        for voice in voices:
            for i, (text, intent) in enumerate(commands):
                speech = synthesize(voice, text, tmp)
                power = active_power(speech)
                clean, end_s = _place(speech, 0.5, 0.6)
                base = f"{voice.label}-cmd{i:02d}"
                yield Item(f"{base}-clean", text, intent, "clean", to_int16_at_peak(clean), end_s,
                           voice.label)
                # Each command once per noise at one SNR (rotating), to keep the set small.
                for k, noise in enumerate(noises):
                    snr = snrs_db[(i + k) % len(snrs_db)]
                    n = make_noise(noise, len(clean), rng, tmp)
                    yield Item(f"{base}-{noise}{snr:g}", text, intent, f"{noise}_{snr:g}dB",
                               to_int16_at_peak(_mix(clean, n, snr, power)), end_s, voice.label)
                if i % 2 == 0:
                    # Quiet, then noise starts; the command follows within 2 s.
                    delay_s = (0.3, 0.8, 1.5)[(i // 2) % 3]
                    quiet_s = 2.0
                    placed, end_s2 = _place(speech, quiet_s + delay_s, 0.6)
                    noise = noises[(i // 2) % len(noises)]
                    n = make_noise(noise, len(placed), rng, tmp)
                    n[: int(quiet_s * SAMPLE_RATE_HZ)] *= 0.01
                    yield Item(f"{base}-change", text, intent, "noise_change_10dB",
                               to_int16_at_peak(_mix(placed, n, 10.0, power)), end_s2, voice.label)
            for j, text in enumerate(DISTRACTORS if not small else DISTRACTORS[::2]):
                speech = synthesize(voice, text, tmp)
                clean, _ = _place(speech, 0.5, 0.6)
                noise = noises[j % len(noises)]
                mixed = _mix(clean, make_noise(noise, len(clean), rng, tmp), 10.0,
                             active_power(speech)) if j % 2 else clean
                cond = "distractor_speech"
                yield Item(f"{voice.label}-distractor{j:02d}", text, "none", cond,
                           to_int16_at_peak(mixed), None, voice.label)
            for j, text in enumerate(NEAR_MISSES if not small else NEAR_MISSES[::2]):
                speech = synthesize(voice, text, tmp)
                clean, _ = _place(speech, 0.5, 0.6)
                yield Item(f"{voice.label}-nearmiss{j:02d}", text, "none",
                           "distractor_after_wake", to_int16_at_peak(clean), None, voice.label)
        # Non-speech: silence, pure noise, white noise, clipping, DC offset.
        n_samples = 3 * SAMPLE_RATE_HZ
        yield Item("silence", "", "none", "distractor_nonspeech",
                   np.zeros(n_samples, np.int16), None)
        for noise in noises:
            yield Item(f"noise-{noise}", "", "none", "distractor_nonspeech",
                       to_int16_at_peak(make_noise(noise, n_samples, rng, tmp), 0.3), None)


def write_set(out_dir: Path, items: Iterator[Item]) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    manifest = out_dir / "manifest.csv"
    with manifest.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["wav", "transcript", "intent", "condition", "speech_end_s", "voice"])
        for item in items:
            write_wav(out_dir / f"{item.name}.wav", item.samples)
            w.writerow([f"{item.name}.wav", item.text, item.intent, item.condition,
                        "" if item.speech_end_s is None else f"{item.speech_end_s:.3f}",
                        item.voice])
    return manifest


def tools_available() -> bool:
    """Every synthesizer of both splits is installed (``make speech-tts-deps``)."""
    from appliance.speech.tts import SYNTHESIZERS

    engines = {v.engine for v in (*TUNE_VOICES, *HELDOUT_VOICES)}
    return all(shutil.which(SYNTHESIZERS[e][0]) is not None for e in engines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("--split", choices=("tune", "heldout", "all"), default="all")
    ap.add_argument("--small", action="store_true", help="a third of the commands")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    voices: tuple[Voice, ...]
    noises: tuple[str, ...]
    if args.split == "tune":
        voices, noises = TUNE_VOICES, TUNE_NOISES
    elif args.split == "heldout":
        voices, noises = HELDOUT_VOICES, HELDOUT_NOISES
    else:
        voices, noises = TUNE_VOICES + HELDOUT_VOICES, TUNE_NOISES + HELDOUT_NOISES
    manifest = write_set(args.out_dir, generate_items(voices, noises, seed=args.seed,
                                                      small=args.small))
    print(manifest)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
