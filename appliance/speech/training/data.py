"""The synthetic training set: which voices, what they say, how it is varied, and the
features the command model learns from (the same front end the appliance runs).

Splits, by whole voice and whole synthesizer:
- ``TRAIN_VOICES``: eSpeak NG (accents x variants), MBROLA (native and accented English),
  Festival and RHVoice voices;
- the evaluation set's ``tune`` voices (``appliance.speech.evaluation.evalset``): other
  voices of the same synthesizers, used to choose the thresholds, never trained on;
- the evaluation set's ``heldout`` voices: Flite and SVOX Pico, synthesizers training never
  saw. Voices built from the same recorded speakers as a Flite voice (Festival's kal and
  CMU ARCTIC slt, RHVoice's slt and alan) are left out of training for that reason.
Reserved acceptance voices are refused by ``tts.Voice`` itself.
"""

from __future__ import annotations

import json
import random
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from appliance.speech.command_model import pool_features
from appliance.speech.speech_embedding import FrontEndModels, embed_audio
from appliance.speech.training import augment
from appliance.speech.training.corpus import EVERYDAY, Utterance, sample_utterances
from appliance.speech.tts import SynthesizerMissing, Voice, synthesize

_ESPEAK_BASES = ("en-us", "en-gb", "en-gb-x-rp", "en-gb-x-gbcwmd", "en-us-nyc",
                 "en-gb-x-gbclan")
_ESPEAK_VARIANTS = ("m1", "m2", "m3", "m4", "m6", "m7", "f1", "f2", "f4", "klatt", "klatt4",
                    "Andy", "Annie", "aunty", "belinda", "benjamin", "david", "edward",
                    "iven3", "john", "linda", "max", "Michael", "norbert", "paul", "quincy",
                    "rob", "steph", "travis", "zac", "grandma", "grandpa")

TRAIN_VOICES: tuple[Voice, ...] = (
    *(Voice("espeak", f"{_ESPEAK_BASES[i % len(_ESPEAK_BASES)]}+{v}")
      for i, v in enumerate(_ESPEAK_VARIANTS)),
    *(Voice("mbrola", v) for v in ("mb-us1", "mb-us2", "mb-en1", "mb-de1-en", "mb-de4-en",
                                    "mb-fr1-en", "mb-nl2-en", "mb-pl1-en", "mb-hu1-en",
                                    "mb-gr2-en", "mb-sw1-en", "mb-af1-en", "mb-ro1-en")),
    *(Voice("festival", v) for v in ("ked_diphone", "don_diphone", "us1_mbrola",
                                      "us2_mbrola", "en1_mbrola")),
    *(Voice("rhvoice", v) for v in ("bdl", "clb", "evgeniy-eng")),
)

#: Per voice: how many of each kind of utterance (each spoken once, then augmented twice).
PER_VOICE = {"n_wake_per_intent": 12, "n_bare_per_intent": 3, "n_wake_only": 6,
             "n_wake_other": 36, "n_none": 30}
AUGMENTED_COPIES = 2  # per utterance: one mostly clean, one in noise


@dataclass(frozen=True)
class Clip:
    features: np.ndarray
    label: str
    record: dict  # the manifest line


def vary(voice: Voice, rng: random.Random) -> Voice:
    """This utterance's speaking rate and pitch."""
    if voice.engine in ("espeak", "mbrola"):
        return Voice(voice.engine, voice.name, rng.randint(125, 205), rng.randint(25, 75))
    return Voice(voice.engine, voice.name, rng.randint(135, 195), rng.randint(38, 62))


_BABBLE: dict[int, np.ndarray] = {}


def babble_bank(seed: int, tmp: Path) -> np.ndarray:
    """About 10 s of four overlapping training talkers (eSpeak/MBROLA: fast to make)."""
    if seed not in _BABBLE:
        rng = random.Random(seed)
        talkers = [v for v in TRAIN_VOICES if v.engine in ("espeak", "mbrola")]
        n = 10 * 16000
        mix = np.zeros(n)
        for _ in range(4):
            voice = rng.choice(talkers)
            track = np.concatenate([synthesize(voice, rng.choice(EVERYDAY), tmp)
                                    for _ in range(4)]).astype(np.float64)
            track /= np.sqrt(augment.active_power(track)) + 1e-9
            track = np.tile(track, n // len(track) + 2)
            start = rng.randrange(0, len(track) - n)
            mix += track[start : start + n]
        _BABBLE[seed] = mix
    return _BABBLE[seed]


def voice_clips(voice: Voice, intents: Mapping[str, Sequence[str]], wake_word: str,
                seed: int, models: FrontEndModels, *, per_voice: Mapping[str, int] = PER_VOICE,
                copies: int = AUGMENTED_COPIES) -> Iterator[Clip]:
    """All clips of one voice; deterministic for (voice, seed)."""
    rng = random.Random(f"{seed}:{voice.engine}:{voice.name}")
    nrng = np.random.default_rng(rng.getrandbits(63))
    utterances: list[Utterance] = sample_utterances(intents, wake_word, rng, **per_voice)
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        babble = babble_bank(seed, tmp)
        for utt in utterances:
            spoken = vary(voice, rng)
            speech = synthesize(spoken, utt.text, tmp)
            for copy in range(copies):
                aug = augment.draw(nrng, noisy=copy % 2 == 1)
                clip = augment.apply(speech, aug, nrng, babble)
                feats = pool_features(embed_audio(models, clip))
                yield Clip(feats, utt.label, {
                    "synth": voice.engine, "voice": voice.name, "text": utt.text,
                    "label": utt.label, "speed_wpm": spoken.speed_wpm,
                    "pitch": spoken.pitch, **aug.as_dict()})


def _worker(args: tuple) -> tuple[np.ndarray, list[str], list[dict]]:
    voice, intents, wake_word, seed, per_voice, copies = args
    models = FrontEndModels()
    clips = list(voice_clips(voice, intents, wake_word, seed, models, per_voice=per_voice,
                             copies=copies))
    return (np.stack([c.features for c in clips]), [c.label for c in clips],
            [c.record for c in clips])


def build_features(voices: Sequence[Voice], intents: Mapping[str, Sequence[str]],
                   wake_word: str, seed: int, *, processes: int = 2,
                   per_voice: Mapping[str, int] = PER_VOICE, copies: int = AUGMENTED_COPIES,
                   log=print) -> tuple[np.ndarray, list[str], list[dict]]:
    """Features, labels and manifest records of every clip of ``voices``, in voice order
    (the pool's scheduling cannot change the result)."""
    from appliance.speech.tts import check_installed

    check_installed({v.engine for v in voices})
    jobs = [(v, dict(intents), wake_word, seed, dict(per_voice), copies) for v in voices]
    feats: list[np.ndarray] = []
    labels: list[str] = []
    records: list[dict] = []
    if processes > 1:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(processes) as pool:
            results = pool.imap(_worker, jobs)
            for v, (f, lab, rec) in zip(voices, results, strict=True):
                feats.append(f)
                labels += lab
                records += rec
                log(f"  {v.engine}:{v.name}: {len(lab)} clips")
    else:
        for v, job in zip(voices, jobs, strict=True):
            f, lab, rec = _worker(job)
            feats.append(f)
            labels += lab
            records += rec
            log(f"  {v.engine}:{v.name}: {len(lab)} clips")
    return np.concatenate(feats), labels, records


def write_manifest(path: Path, records: list[dict]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w") as fh:
        for r in records:
            fh.write(json.dumps(r, sort_keys=True) + "\n")


__all__ = ["TRAIN_VOICES", "SynthesizerMissing", "build_features", "voice_clips"]
