"""``make train-whisper-decoder``: Whisper tiny.en's decoder fitted on synthetic commands.

    python -m appliance.speech.training.whisper_decoder [--out out/train_whisper_decoder]
                                                       [--seed 40] [--processes 2]
                                                       [--names N] [--motor-bare N]
                                                       [--motor-wake N] [--motor-snr-min-db DB]

Why: Whisper's encoder was trained on 680 000 hours of real speech and hears a command in a
fan or in babble; what loses most of those commands is the decoder, which writes the
talkers' words after it, the wake word as a name, or a text too unsure to act on
(docs/speech.md, "Why the commands in fan and babble are missed"). Its four layers can
learn, from the training voices' commands and non-commands in noise, to write what was
said; the encoder, and so every acoustic feature it learnt from real speech, is untouched.

1. Every training voice (``data.TRAIN_VOICES``) says its share of the corpus (commands with
   and without the wake word, the wake word alone, the wake word before everyday sentences
   and before sentences that start like a command, everyday sentences), each augmented twice
   as for the command model (one copy mostly clean, one in noise at -3..20 dB SNR).
   With ``--names N --motor-bare N --motor-wake N`` (``Extras``; none by default: tried
   twice, not shipped) also commands after a name like the wake word, written as said, and
   commands over a model of the exoskeleton's motors (other numbers than the walking
   benchmark's), after all of the above.
   Sentences of the evaluation set's lists and of the near-miss benchmark are dropped, so
   that its figures stay measured on sentences training never saw.
2. Each clip goes through the shipped (int8) encoder exactly as at run time (window padded
   to 6 s); the target is the sentence as Whisper writes one ("Robot, stand up.").
3. The decoder's layers (not the token embedding, which is also the output projection, and
   not the cross-attention's key/value projection of the encoder states) are fitted with
   AdamW, one pass over the clips, with the shipped prompt before four of five targets and
   none before the rest (the engine's checks read the unprompted decoder).
4. The fitted layers replace the decoder's in a copy of the float model, which is quantized
   to int8 as the shipped copy is (``whisper_int8``): ``OUT/whisper_int8``, with
   ``OUT/manifest.json`` (every clip's voice, text and augmentation; the fit's settings).
5. The fitted layers as they are in the int8 model, beside the pretrained int8 model's:
   ``OUT/decoder_patch.npz`` (``whisper_decoder_patch``) and its training manifest, which is
   what the package ships (``appliance/speech/data/whisper_decoder/``, pinned by sha256).

The engine's checks (the copy check, the early end, the phrase scores, the name check) were
chosen again on the tune voices for the fitted decoder, which is surer of everything, of the
commands it hears in noise and of the ones it writes for non-commands (docs/speech.md,
"Whisper's decoder fitted on the training voices, shipped"). ``benchmarks/
finetuned_decoder.py`` runs the pipeline with another fit's weights.

Needs PyTorch for the fit only (``pip install torch==2.13.0``, CPU); the device never
imports it. Deterministic for a seed on one machine (fixed data, fixed order, two
torch threads); about 36 min here on 2 cores (clips 18 min, fit 18 min).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import gzip
import hashlib
import json
import random
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from appliance.speech.grammar import normalize_words
from appliance.speech.training import augment, data
from appliance.speech.training.corpus import Utterance, sample_utterances

SEED = 40
#: One voice's share: as many non-commands as commands, so that the decoder does not learn
#: to write a command for every sentence after the wake word.
COMMANDS = {"n_wake_per_intent": 6, "n_bare_per_intent": 2, "n_wake_only": 3,
            "n_wake_other": 18, "n_none": 15}
NEGATIVES = {"n_wake_per_intent": 0, "n_bare_per_intent": 1, "n_wake_only": 2,
             "n_wake_other": 10, "n_none": 12}
N_WAKE_NEAR = 10
#: Sentences that start like a command, for training only (none is in an evaluation list;
#: ``in_evaluation`` drops any that would be).
WAKE_NEAR = (
    "sit tight for a moment", "sit by the window", "stand in line with me",
    "standing room only", "walk me through it", "walking is hard today", "walk the dog later",
    "slow news day today", "the slow cooker is on", "speed dial my son", "speed bumps ahead",
    "keep it down", "keep the change", "keep an eye on the kettle", "move over a bit",
    "go ahead and tell me", "go to sleep", "faster internet please", "let's talk later",
    "let's eat", "up the volume", "down the hall", "forward my email", "hold the door",
    "maintain the garden", "the speed is fine", "stop worrying", "stop by the bakery",
    "stand up comedy is fun", "sit still while I think", "walk with care",
    "slowly, slowly, no rush", "speed reading is hard", "keep calm", "stay with me",
    "start the kettle", "step outside for me", "go back to the menu",
)
WAKE_LEADS = ("{w}, ", "{w} ", "okay {w}, ", "hey {w}, ")
#: The motors under the commands of ``Extras``: ``walking_noise``'s model with other numbers
#: than the walking benchmark's (its gear ratio 100, 4 pole pairs, 60 teeth, the shipped pace
#: and two speed-ups faster), so that the benchmark's motor sound stays one training never
#: heard.
MOTOR_GEAR_RATIOS = (50.0, 80.0, 125.0, 160.0)
MOTOR_POLE_PAIRS = (2, 3, 5, 7)
MOTOR_MESH_TEETH = (36, 48, 75, 90)
MOTOR_SPEED_UPS = (1, 3)
MOTOR_SNR_MAX_DB = 20.0
MOTOR_LEAD_S = (0.2, 1.2)  # motor sound alone before the speech (the endpointer's pre-roll
#                           and a late onset)


@dataclass(frozen=True)
class Extras:
    """Clips beyond the shipped recipe's, per voice, said after all of its own (so that its
    clips stay what they were): commands after a name like the wake word or another word,
    written as said ("Robin, stand up."), and commands over the exoskeleton's motors, most
    without the wake word. Why: the fitted decoder wrote a bystander's "slow down please" as
    "Robot, slow down please." after motor sound, and a name before a command as the wake
    word. Tried twice, neither shipped (docs/speech.md, "Commands after names and over the
    motors in the decoder's fit"); the default is none, the shipped recipe."""

    names: int = 0
    motor_bare: int = 0
    motor_wake: int = 0
    motor_snr_min_db: float = 0.0

    def __post_init__(self) -> None:
        if min(self.names, self.motor_bare, self.motor_wake) < 0:
            raise ValueError("extra clips per voice cannot be negative")
        if not -10.0 <= self.motor_snr_min_db <= MOTOR_SNR_MAX_DB:
            raise ValueError(f"motor SNR floor must be -10..{MOTOR_SNR_MAX_DB:g} dB")

    @property
    def any(self) -> bool:
        return self.names + self.motor_bare + self.motor_wake > 0


LEARNING_RATE = 2e-5
BATCH = 16
EPOCHS = 1.0
P_PROMPT = 0.8
WARMUP_STEPS = 50
D_MODEL = 384
N_HEADS = 6


def written(text: str) -> str:
    """The sentence as Whisper writes one: capital first letter, a full stop at the end."""
    t = text.strip()
    t = t[0].upper() + t[1:]
    return t if t[-1] in ".?!" else t + "."


def evaluation_sentences(manifests: list[Path]) -> set[tuple[str, ...]]:
    """The word sequences (wake word left out) of every non-command the evaluation set and the
    near-miss benchmark say, and of the eval set's babble, from its lists and from the
    manifests given (generated sets may add their own). The eval set's distractors include
    commands said without the wake word ("walk forward"): a training non-command that
    contains one is dropped too; a training command never is (``_voice_clips``)."""
    from appliance.speech.evaluation.evalset import (
        BABBLE_SENTENCES,
        DISTRACTORS,
        MORE_NEAR_MISSES,
        NEAR_MISSES,
    )

    texts = [*DISTRACTORS, *NEAR_MISSES, *MORE_NEAR_MISSES, *BABBLE_SENTENCES]
    for manifest in manifests:
        if manifest.is_file():
            with manifest.open(newline="") as fh:
                texts += [row["transcript"] for row in csv.DictReader(fh)
                          if row["intent"] == "none"]
    return {words for words in map(_folded_words, texts) if len(words) >= 2}


def without_wake_sentences() -> set[tuple[str, ...]]:
    """The word sequences of ``COMMANDS_WITHOUT_WAKE``, which ``Extras``' commands after a name
    must not say (kept apart from ``evaluation_sentences``, which the shipped recipe's clips
    were dropped by: "can you stand up now" says "you stand up")."""
    from appliance.speech.evaluation.evalset import COMMANDS_WITHOUT_WAKE

    return {_folded_words(t) for t in COMMANDS_WITHOUT_WAKE}


def in_evaluation(text: str, sentences: set[tuple[str, ...]]) -> bool:
    words = _folded_words(text)
    return any(s == words[i:i + len(s)]
               for s in sentences for i in range(len(words) - len(s) + 1))


def _folded_words(text: str) -> tuple[str, ...]:
    """Words without the wake word, plurals folded ("call my daughters" is "call my
    daughter")."""
    return tuple(w.rstrip("s") for w in normalize_words(text) if w != "robot")


def voice_utterances(voice: data.Voice, intents: dict[str, list[str]], rng: random.Random,
                     extras: Extras = Extras()) -> list[Utterance]:
    """One voice's sentences; ``extras``' last (those over the motors: ``MOTOR_LABELS``)."""
    utts = sample_utterances(intents, "robot", rng, **COMMANDS)
    utts += sample_utterances(intents, "robot", rng, **NEGATIVES)
    utts += [Utterance(rng.choice(WAKE_LEADS).format(w="robot") + rng.choice(WAKE_NEAR),
                       "wake_near") for _ in range(N_WAKE_NEAR)]
    if not extras.any:
        return utts
    from appliance.speech.training.corpus import command_phrases
    from appliance.speech.training.wake_names import LEADS, NAMES

    phrases = sorted((p, i) for i, ps in command_phrases(intents).items() for p in ps)
    for _ in range(extras.names):
        phrase, intent = rng.choice(phrases)
        lead = rng.choice(NAMES) if rng.random() < 0.75 else rng.choice(LEADS)
        utts.append(Utterance(lead + rng.choice((", ", " ")) + phrase, f"name:{intent}"))
    for _ in range(extras.motor_bare):
        phrase, intent = rng.choice(phrases)
        utts.append(Utterance(phrase, f"motor_bare:{intent}"))
    for _ in range(extras.motor_wake):
        phrase, intent = rng.choice(phrases)
        utts.append(Utterance(rng.choice(WAKE_LEADS).format(w="robot") + phrase,
                              f"motor_wake:{intent}"))
    return utts


MOTOR_LABELS = ("motor_bare:", "motor_wake:")
_GAITS: dict[int, Any] = {}


def motor_clip(speech: np.ndarray, rng: np.random.Generator, snr_min_db: float = 0.0
               ) -> tuple[np.ndarray, dict[str, Any]]:
    """int16 speech over the sound of motors drawn from the training ranges (``MOTOR_*``):
    float clip in [-1, 1] and what was drawn."""
    from appliance.speech.capture import SAMPLE_RATE_HZ
    from appliance.speech.evaluation.walking_noise import MotorSound, steady_gait, walking_noise

    ups = int(rng.choice(MOTOR_SPEED_UPS))
    if ups not in _GAITS:
        _GAITS[ups] = steady_gait(20.0, speed_ups=ups)
    sound = MotorSound(gear_ratio=float(rng.choice(MOTOR_GEAR_RATIOS)),
                       pole_pairs=int(rng.choice(MOTOR_POLE_PAIRS)),
                       mesh_teeth=int(rng.choice(MOTOR_MESH_TEETH)),
                       heel_strike_level=float(rng.uniform(1.5, 4.0)))
    snr_db = float(rng.uniform(snr_min_db, MOTOR_SNR_MAX_DB))
    lead_s, tail_s = float(rng.uniform(*MOTOR_LEAD_S)), float(rng.uniform(0.05, 0.5))
    x = speech.astype(np.float64)
    power = augment.active_power(x)
    x = np.concatenate((np.zeros(int(lead_s * SAMPLE_RATE_HZ)), x,
                        np.zeros(int(tail_s * SAMPLE_RATE_HZ))))
    x = x + walking_noise(len(x), _GAITS[ups], rng, sound) * np.sqrt(
        power / 10.0 ** (snr_db / 10.0))
    peak_dbfs = float(rng.uniform(-16.0, -2.0))
    x *= 10.0 ** (peak_dbfs / 20.0) / (np.abs(x).max() + 1e-12)
    return x.astype(np.float32), {
        "noise": "motors", "snr_db": round(snr_db, 1), "speed_ups": ups,
        "gear_ratio": sound.gear_ratio, "pole_pairs": sound.pole_pairs,
        "mesh_teeth": sound.mesh_teeth, "heel_strike_level": round(sound.heel_strike_level, 2),
        "peak_dbfs": round(peak_dbfs, 1), "lead_s": round(lead_s, 2), "tail_s": round(tail_s, 2)}


def _voice_clips(args: tuple[data.Voice, dict[str, list[str]], int, list[tuple[str, ...]],
                             Extras]
                 ) -> tuple[list[np.ndarray], list[list[int]], list[dict[str, Any]]]:
    """One voice's clips through the shipped encoder (a worker process: its own model)."""
    from appliance.speech.tts import synthesize
    from appliance.speech.whisper_model import WhisperModel

    voice, intents, seed, evaluation, extras = args
    sentences = set(evaluation)
    name_sentences = sentences | without_wake_sentences()
    model = WhisperModel()
    rng = random.Random(f"{seed}:{voice.engine}:{voice.name}")
    nrng = np.random.default_rng(rng.getrandbits(63))
    encoded, targets, records = [], [], []
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        babble = data.babble_bank(seed, tmp)
        for utt in voice_utterances(voice, intents, rng, extras):
            spoken = data.vary(voice, rng)
            speech = synthesize(spoken, utt.text, tmp)
            target = model.text_tokens(written(utt.text))
            if utt.label.startswith(MOTOR_LABELS):  # one clip, over the motors
                clip, drawn = motor_clip(speech, nrng, extras.motor_snr_min_db)
                out, _ = model.encode_window(clip)
                encoded.append(out.astype(np.float16))
                targets.append(target)
                records.append({"voice": voice.name, "engine": voice.engine,
                                "text": utt.text, "label": utt.label, **drawn})
                continue
            dropped = not utt.label.startswith(("wake:", "bare:")) and in_evaluation(
                utt.text, name_sentences if utt.label.startswith("name:") else sentences)
            for noisy in (False, True):
                aug = augment.draw(nrng, noisy=noisy)
                clip = augment.apply(speech, aug, nrng, babble).astype(np.float32) / 32768.0
                if dropped:  # drawn all the same: the other clips stay what they were
                    continue
                out, _ = model.encode_window(clip)
                encoded.append(out.astype(np.float16))
                targets.append(target)
                records.append({"voice": voice.name, "engine": voice.engine,
                                "text": utt.text, "label": utt.label, **aug.as_dict()})
    return encoded, targets, records


def _decoder_module(variables: dict[str, np.ndarray]) -> Any:
    """Whisper's decoder in PyTorch over CTranslate2's variables (pre-norm layers: causal
    self-attention, cross-attention, GELU feed-forward; tied output projection). Written here
    because the only copy of the weights is CTranslate2's, which trains nothing. Checked
    against CTranslate2 (float32) on one clip: the token probabilities of a command agree
    to 0.005, but for its full stop (0.64 against 0.79; docs/speech.md)."""
    import torch
    import torch.nn.functional as F

    class Decoder(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.emb = torch.tensor(variables["decoder/embeddings/weight"].astype(np.float32))
            self.pos = torch.tensor(
                variables["decoder/position_encodings/encodings"].astype(np.float32))
            self.n_layers = sum(1 for k in variables if k.startswith("decoder/layer_")
                                and k.endswith("/ffn/linear_0/weight"))
            self.names = sorted(k for k, v in variables.items()
                                if k.startswith("decoder/layer") and v.dtype == np.float16)
            self.p = torch.nn.ParameterDict({
                k.replace("/", "__"): torch.nn.Parameter(
                    torch.tensor(variables[k].astype(np.float32)),
                    # the encoder states' key/value projection stays as it is: the costliest
                    # product to train, and what it reads is what the encoder heard
                    requires_grad=not _is_cross_kv(k))
                for k in self.names})

        def _p(self, name: str) -> Any:
            return self.p[name.replace("/", "__")]

        def _ln(self, x: Any, pre: str) -> Any:
            return F.layer_norm(x, (x.shape[-1],), self._p(pre + "/gamma"),
                                self._p(pre + "/beta"), 1e-5)

        def _lin(self, x: Any, pre: str) -> Any:
            return F.linear(x, self._p(pre + "/weight"), self._p(pre + "/bias"))

        @staticmethod
        def _attend(q: Any, k: Any, v: Any, mask: Any = None) -> Any:
            b, lq, d = q.shape
            lk = k.shape[1]
            q = q.view(b, lq, N_HEADS, d // N_HEADS).transpose(1, 2)
            k = k.view(b, lk, N_HEADS, d // N_HEADS).transpose(1, 2)
            v = v.view(b, lk, N_HEADS, d // N_HEADS).transpose(1, 2)
            out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
            return out.transpose(1, 2).reshape(b, lq, d)

        def forward(self, tokens: Any, encoded: Any) -> Any:
            n = tokens.shape[1]
            x = self.emb[tokens] + self.pos[:n]
            causal = torch.ones(n, n, dtype=torch.bool).tril()
            for i in range(self.n_layers):
                pre = f"decoder/layer_{i}"
                h = self._ln(x, pre + "/self_attention/layer_norm")
                q, k, v = self._lin(h, pre + "/self_attention/linear_0").split(D_MODEL, -1)
                x = x + self._lin(self._attend(q, k, v, causal),
                                  pre + "/self_attention/linear_1")
                h = self._ln(x, pre + "/attention/layer_norm")
                q = self._lin(h, pre + "/attention/linear_0")
                with torch.no_grad():
                    k, v = self._lin(encoded, pre + "/attention/linear_1").split(D_MODEL, -1)
                x = x + self._lin(self._attend(q, k, v), pre + "/attention/linear_2")
                h = self._ln(x, pre + "/ffn/layer_norm")
                x = x + self._lin(F.gelu(self._lin(h, pre + "/ffn/linear_0")),
                                  pre + "/ffn/linear_1")
            return self._ln(x, "decoder/layer_norm") @ self.emb.T

        def fitted(self) -> dict[str, np.ndarray]:
            return {k: self._p(k).detach().numpy().astype(np.float16) for k in self.names}

    return Decoder()


def _is_cross_kv(name: str) -> bool:
    return "/attention/linear_1/" in name and "self_attention" not in name


def _batch(torch: Any, items: list[tuple[np.ndarray, list[int]]], prefixes: list[list[int]],
           eot: int) -> tuple[Any, Any, Any]:
    """Token inputs, targets (-100 where no loss: the prefix, the padding) and encoder states
    for one batch. A clip longer than the 6 s window has more encoder states; the batch's
    shorter ones are padded with zeros that attention is not kept from (such clips are rare:
    speech, lead and tail are mostly under 4 s)."""
    seqs = [prefix + target + [eot] for (_, target), prefix in zip(items, prefixes, strict=True)]
    n = max(map(len, seqs))
    frames = max(e.shape[0] for e, _ in items)
    x = torch.full((len(items), n), eot, dtype=torch.long)
    y = torch.full((len(items), n - 1), -100, dtype=torch.long)
    enc = torch.zeros(len(items), frames, D_MODEL)
    for b, ((e, _), prefix, seq) in enumerate(zip(items, prefixes, seqs, strict=True)):
        x[b, :len(seq)] = torch.tensor(seq)
        y[b, len(prefix) - 1:len(seq) - 1] = torch.tensor(seq[len(prefix):])
        enc[b, :e.shape[0]] = torch.tensor(e.astype(np.float32))
    return x, y, enc


def fit(encoded: list[np.ndarray], targets: list[list[int]], prompted: list[int],
        bare: list[int], eot: int, variables: dict[str, np.ndarray], seed: int,
        log: Any = print) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """The decoder's layers fitted to the clips, and how the fit went."""
    import torch
    import torch.nn.functional as F

    torch.manual_seed(seed)
    torch.set_num_threads(2)
    rng = random.Random(seed)
    model = _decoder_module(variables)
    params = [p for p in model.p.values() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=LEARNING_RATE, weight_decay=0.0)
    index = list(range(len(encoded)))

    def loss_of(idx: list[int], pick: random.Random) -> Any:
        prefixes = [prompted if pick.random() < P_PROMPT else bare for _ in idx]
        x, y, enc = _batch(torch, [(encoded[i], targets[i]) for i in idx], prefixes, eot)
        logits = model(x[:, :-1], enc)
        return F.cross_entropy(logits.reshape(-1, logits.shape[-1]), y.reshape(-1),
                               ignore_index=-100)

    steps = int(EPOCHS * len(index) / BATCH)
    order: list[int] = []
    t0 = time.monotonic()
    for step in range(steps):
        if len(order) < BATCH:
            order += rng.sample(index, len(index))
        idx, order = order[:BATCH], order[BATCH:]
        lr = LEARNING_RATE * min(1.0, (step + 1) / WARMUP_STEPS) * (1 - step / steps)
        for group in opt.param_groups:
            group["lr"] = lr
        loss = loss_of(idx, rng)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 100 == 0:
            log(f"whisper-decoder: step {step}/{steps} loss {float(loss.detach()):.3f} "
                f"({time.monotonic() - t0:.0f} s)")
    return model.fitted(), {"steps": steps, "fit_s": round(time.monotonic() - t0, 1)}


def _float_variables(model_dir: Path) -> tuple[str, int, list[Any], list[tuple[str, str]]]:
    from appliance.speech import whisper_int8

    return whisper_int8.read_model((model_dir / "model.bin").read_bytes())


def write_model(fitted: dict[str, np.ndarray], src: Path, dst: Path) -> Path:
    """The float model with the fitted layers in place, then its int8 copy (``dst``)."""
    import shutil

    from appliance.speech import whisper_int8

    spec, revision, variables, aliases = _float_variables(src)
    replaced = [whisper_int8.Variable(v.name, fitted.get(v.name, v.array)) for v in variables]
    with tempfile.TemporaryDirectory() as tmp_name:
        float_dir = Path(tmp_name) / "float"
        float_dir.mkdir()
        whisper_int8.write_model(float_dir / "model.bin", spec, revision, replaced, aliases)
        for name in whisper_int8.COPIED_FILES:
            shutil.copyfile(src / name, float_dir / name)
        return whisper_int8.convert(float_dir, dst)


def write_patch(src: Path, fitted_dir: Path, path: Path) -> str:
    """The fitted layers as they are in the int8 model (``whisper_decoder_patch``): the
    variables of ``fitted_dir``'s model.bin that differ from the pretrained int8 one; its
    sha256."""
    from appliance.speech import whisper_decoder_patch, whisper_int8

    with tempfile.TemporaryDirectory() as tmp_name:
        base_dir = whisper_int8.convert(src, Path(tmp_name) / "pretrained")
        _, _, base, _ = whisper_int8.read_model((base_dir / "model.bin").read_bytes())
    _, _, fitted, _ = whisper_int8.read_model((fitted_dir / "model.bin").read_bytes())
    return whisper_decoder_patch.write_patch(
        path, whisper_decoder_patch.difference(base, fitted))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/train_whisper_decoder"))
    ap.add_argument("--seed", type=int, default=SEED)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--voices", type=int, default=0,
                    help="only the first N training voices (a quick check of the recipe)")
    ap.add_argument("--names", type=int, default=0, metavar="N",
                    help="per voice, N commands after a name like the wake word (Extras)")
    ap.add_argument("--motor-bare", type=int, default=0, metavar="N",
                    help="per voice, N commands without the wake word over motor sound")
    ap.add_argument("--motor-wake", type=int, default=0, metavar="N",
                    help="per voice, N commands with the wake word over motor sound")
    ap.add_argument("--motor-snr-min-db", type=float, default=0.0,
                    help=f"the motors' SNR is drawn from this to {MOTOR_SNR_MAX_DB:g} dB")
    args = ap.parse_args(argv)
    try:
        import torch  # noqa: F401
    except ImportError:
        print("whisper-decoder: the fit needs PyTorch: pip install torch==2.13.0",
              file=sys.stderr)
        return 2
    import multiprocessing

    from appliance.speech import whisper_model
    from appliance.speech.nlu import default_dataset_path, load_dataset
    from appliance.speech.tts import SynthesizerMissing, check_installed

    voices = list(data.TRAIN_VOICES[: args.voices] if args.voices else data.TRAIN_VOICES)
    try:
        check_installed({v.engine for v in voices})
    except SynthesizerMissing as exc:
        print(f"whisper-decoder: {exc}", file=sys.stderr)
        return 2
    intents = {k: list(v) for k, v in load_dataset(default_dataset_path()).intents.items()}
    evaluation = sorted(evaluation_sentences(
        [Path("out/speech_evalset") / s / "manifest.csv" for s in ("tune", "heldout")]))
    t0 = time.monotonic()
    encoded: list[np.ndarray] = []
    targets: list[list[int]] = []
    records: list[dict[str, Any]] = []
    try:
        extras = Extras(args.names, args.motor_bare, args.motor_wake, args.motor_snr_min_db)
    except ValueError as exc:
        print(f"whisper-decoder: {exc}", file=sys.stderr)
        return 2
    jobs = [(v, intents, args.seed, evaluation, extras) for v in voices]
    with multiprocessing.get_context("spawn").Pool(args.processes) as pool:
        for e, t, r in pool.imap(_voice_clips, jobs):
            encoded += e
            targets += t
            records += r
            print(f"whisper-decoder: {r[0]['engine'] if r else '?'} {r[0]['voice'] if r else '?'}"
                  f": {len(r)} clips ({time.monotonic() - t0:.0f} s)", flush=True)
    model = whisper_model.WhisperModel()
    vocab_prompt = prompt_tokens(model, intents)
    bare = [model.special_token("<|startoftranscript|>"), model.special_token("<|notimestamps|>")]
    src = whisper_model.float_model_dir()
    whisper_model.verify_model_dir(src, whisper_model.MODEL_FILES)
    _, _, variables, _ = _float_variables(src)
    fitted, info = fit(encoded, targets, vocab_prompt, bare,
                       model.special_token("<|endoftext|>"),
                       {v.name: v.array for v in variables}, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    dst = write_model(fitted, src, args.out / "whisper_int8")
    patch_sha = write_patch(src, dst, args.out / "decoder_patch.npz")
    settings = {"seed": args.seed, "voices": len(voices), "clips": len(records),
                "learning_rate": LEARNING_RATE, "batch": BATCH, "epochs": EPOCHS,
                "p_prompt": P_PROMPT, "total_s": round(time.monotonic() - t0, 1), **info,
                "model_sha256": hashlib.sha256((dst / "model.bin").read_bytes()).hexdigest(),
                "patch_sha256": patch_sha}
    if extras.any:  # the shipped recipe's manifest stays as it was
        settings["extras"] = dataclasses.asdict(extras)
    with (args.out / "manifest.json").open("w") as fh:
        json.dump({**settings, "records": records}, fh)
    # Shipped beside the patch: the settings, then one line per clip.
    with gzip.GzipFile(args.out / "training_manifest.jsonl.gz", "wb", mtime=0) as gz:
        for line in (settings, *records):
            gz.write((json.dumps(line, sort_keys=True) + "\n").encode())
    print(f"whisper-decoder: {len(records)} clips of {len(voices)} voices, {info['steps']} "
          f"steps, {time.monotonic() - t0:.0f} s in all; model in {dst}")
    print(f"whisper-decoder: to ship it, copy {args.out / 'decoder_patch.npz'} and "
          f"{args.out / 'training_manifest.jsonl.gz'} to appliance/speech/data/"
          "whisper_decoder/ and pin PATCH_SHA256 = "
          f"{patch_sha!r} (whisper_decoder_patch) and the model.bin sha256 "
          f"{hashlib.sha256((dst / 'model.bin').read_bytes()).hexdigest()!r} "
          "(whisper_model.INT8_MODEL_FILES)")
    return 0


def prompt_tokens(model: Any, intents: dict[str, list[str]]) -> list[int]:
    """The engine's own prompt, built the engine's way."""
    from appliance.speech.engine_whisper import WhisperRecognizer
    from appliance.speech.grammar import CommandVocabulary

    vocab = CommandVocabulary.from_intents(intents, "robot", max_words=0)
    return list(model.prompt_tokens(WhisperRecognizer(vocab, model=model).prompt))


if __name__ == "__main__":
    raise SystemExit(main())
