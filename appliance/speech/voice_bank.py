"""Other voices' takes as templates: the generic whisper engine's second opinion.

A wearer's profile gives Whisper the wearer's own takes to compare an unsure utterance with
(``wearer_templates``). Without a profile, the same can be done with the takes of other
voices: Whisper's encoder states are trained to carry the words more than the speaker, so
"robot, sit down" in a fan lies nearer to other voices' clean "robot, sit down" than to
their "robot, stand up". The bank is the enrollment script said by eight of the *training*
voices (never a tune or held-out voice, so both splits stay honest), each take's states
pooled to 40 ms (half the size, a quarter of the DTW work of 20 ms frames).

It speaks only for an utterance Whisper wrote with the wake word and without a command: under
its own rule (``RULE``, chosen on the tune voices, docs/speech.md) when Whisper was unsure
(the same -0.5 as a wearer's takes), under a stricter one (``SURE_RULE``) when Whisper was
sure of its wrong words. Without the wake word nothing may fire at all. With a wearer's
profile the wearer's own takes are asked first, and the bank only about what they leave alone.

    python -m appliance.speech.voice_bank [--out DIR]     # make voice-bank: rebuild it
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import sys
import tempfile
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from appliance.speech.tts import Voice
from appliance.speech.wearer_templates import (
    MAX_FRAMES,
    MIN_FRAMES,
    NONE_LABEL,
    MatchRule,
    OtherWeightsError,
    TemplatesError,
    WearerTemplates,
    pool_frames,
)

log = logging.getLogger(__name__)

BANK_DIR = Path(__file__).resolve().parent / "data" / "whisper_voice_bank"
BANK_FILE = "voice_bank.npz"
MANIFEST_FILE = "voice_bank.json"
#: The shipped bank's sha256: a missing, altered or other bank is an error at start.
BANK_SHA256 = "3d7b725b08b24786e0edbd09b7cd88606c1e65bced1320aab5a2d5c58d1692a7"
FRAME_STEP = 2
SEED_BASE = 300  # + the voice's index; enrollment benchmarks use 100 + / 200 +
#: Training voices only (appliance.speech.training.data.TRAIN_VOICES): two MBROLA English
#: and one accented, two Festival, two RHVoice, one eSpeak NG.
VOICES: tuple[Voice, ...] = (
    Voice("mbrola", "mb-us1"), Voice("mbrola", "mb-en1"), Voice("mbrola", "mb-de4-en"),
    Voice("festival", "ked_diphone"), Voice("festival", "us1_mbrola"),
    Voice("rhvoice", "bdl"), Voice("rhvoice", "clb"), Voice("espeak", "en-us+m1"),
)
#: Chosen on the tune voices only (docs/speech.md), offline from one cached run of their
#: eval files and 360 more non-commands after the wake word: of the settings that fired on
#: no more non-commands than Whisper alone (24 of 420, none without the wake word), the one
#: in the middle of those that rescued the most (distance 0.35-0.45 and margin 0 or 0.03
#: all gave 21.9-22.1 % IER against 24.0 %; a negative margin under 0.07 fired on 26-34).
RULE = MatchRule(max_distance=0.4, min_margin=0.03, min_negative_margin=0.07)
#: For a text Whisper was sure of (mean log p above -0.5) that is no command: "robot, go to
#: change." for "robot keep moving", "robot, start." for "robot stop". Sure texts are where
#: the real near misses are ("robot, keep quiet", "robot, slowly does it"), so the nearest
#: negative take must be farther. Chosen on the tune voices only, offline from the same
#: cached run: a negative margin of 0.11-0.12 rescued 5-6 commands (clean IER 3.1 -> 1.2-1.9
#: %) and fired on no more non-commands; 0.10 and under fired on "robot, stand by me" or
#: "robot, keep quiet", 0.13 and over rescued 2 or none. 0.12 keeps the margin from those;
#: every rescue was within 0.25, so the distance is held to 0.3 (0.3-0.4 were the same).
SURE_RULE = MatchRule(max_distance=0.3, min_margin=0.03, min_negative_margin=0.12)


class VoiceBankUnavailable(RuntimeError):
    """The shipped bank cannot be used: one line naming the file and the reason."""


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_voice_bank(weights_sha256: str, intents: Iterable[str],
                    directory: Path | None = None) -> WearerTemplates | None:
    """The shipped bank, checked against its pin. None (logged) when it was made with other
    Whisper weights than the ones running (a configured ``whisper_model_dir``): the states
    of another model mean nothing, and the engine runs without it. A missing or altered
    file is a ``VoiceBankUnavailable``: the package is damaged."""
    path = (directory or BANK_DIR) / BANK_FILE
    if not path.is_file():
        raise VoiceBankUnavailable(f"Whisper voice bank {path} is missing (make voice-bank "
                                   "rebuilds it)")
    if _sha256(path) != BANK_SHA256:
        raise VoiceBankUnavailable(f"Whisper voice bank {path} does not match its sha256 "
                                   "(corrupt or altered)")
    try:
        return WearerTemplates.load(path, weights_sha256, intents)
    except OtherWeightsError:
        log.warning("speech: the voice bank was made with other Whisper weights than "
                    "the ones configured; the whisper engine runs without it")
        return None
    except TemplatesError as exc:
        raise VoiceBankUnavailable(f"Whisper voice bank: {exc}") from None


def build(out_dir: Path) -> Path:
    """Every voice says the enrollment script (``enrollment_synth``, seed SEED_BASE + its
    index); each take goes through the generic whisper pipeline as an enrollment take does;
    the states are pooled to FRAME_STEP frames and written with a manifest."""
    from appliance.speech.capture import read_wav
    from appliance.speech.enrollment import enrollment_script
    from appliance.speech.enrollment_synth import write_synthetic_takes
    from appliance.speech.pipeline import SpeechPipeline
    from appliance.speech.wearer_enroll import run_take

    t0 = time.process_time()
    pipeline = SpeechPipeline.from_config(None, engine="whisper", wearer="")
    recognizer: Any = pipeline.recognizer  # engine_whisper.WhisperRecognizer
    steps = [s for s in enrollment_script(3) if s.kind != "background"]
    takes, labels, phrases, manifest = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp_name:
        for i, voice in enumerate(VOICES):
            folder = Path(tmp_name) / f"v{i}"
            write_synthetic_takes(voice, folder, seed=SEED_BASE + i)
            kept = 0
            for step in steps:
                states = run_take(pipeline, read_wav(folder / f"{step.key}.wav")).states
                if states is None or len(states) < MIN_FRAMES * FRAME_STEP:
                    continue
                takes.append(pool_frames(states[: MAX_FRAMES * FRAME_STEP], FRAME_STEP))
                labels.append(step.intent or NONE_LABEL)
                phrases.append(step.text)
                kept += 1
            manifest.append({"voice": f"{voice.engine}:{voice.name}", "seed": SEED_BASE + i,
                             "takes": kept, "of": len(steps)})
            print(f"{voice.engine}:{voice.name}: {kept} of {len(steps)} takes", flush=True)
    bank = WearerTemplates(takes, labels, phrases, recognizer.model.weights_sha256, FRAME_STEP)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / BANK_FILE
    bank.save(path)
    (out_dir / MANIFEST_FILE).write_text(json.dumps({
        "voices": manifest, "frame_step": FRAME_STEP, "takes": len(takes),
        "whisper_weights_sha256": recognizer.model.weights_sha256,
        "sha256": _sha256(path)}, indent=1) + "\n")
    print(f"{len(takes)} takes, {path.stat().st_size / 1e6:.1f} MB, sha256 {_sha256(path)}, "
          f"{time.process_time() - t0:.0f} s CPU")
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=BANK_DIR)
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    build(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
