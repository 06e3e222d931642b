"""The ``whisper`` engine: Whisper tiny.en (pretrained on real speech), free text biased
towards the commands, read back through the command vocabulary.

Why free text and not a grammar: a grammar decoder maps any sound after "robot" to the
nearest command ("robot, what time is it" -> walk). Whisper writes what it heard, so every
word that is not a command word becomes the gate's garbage word ``<other>`` and the gate
refuses "robot, what time is it" as ``unexpected_words``; the NLU only ever sees texts made of
command words. What it misheard by one sound ("Robot, work forward.") is read as the phrase it
sounds nearest, when that is near and clear (``phonetic_match``). The prompt (the intents'
first phrases, "Robot, stand up. Robot, sit down. ...", as Whisper's previous text) is what
makes it hear "robot" and the command words in voices it would otherwise write as "Row
that..." (docs/speech.md).

It is not streaming: Whisper needs the whole utterance. To keep the endpointer's short
hangover (which needs a partial hypothesis), the engine decodes once as soon as the last
``PAUSE_S`` of the utterance is ``PAUSE_DROP_DB`` below its loudest frame, caches the result
as the partial, and ``finish`` reuses it when no loud frame came after it (at most
``MAX_SPECULATIVE`` such decodings per utterance, then only ``finish`` decodes). Confidence of
every word is exp(mean token log probability), so the gate's ``min_word_confidence`` refuses
an unsure decoding.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import re
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from appliance.speech.capture import FRAME_DURATION_S
from appliance.speech.grammar import CommandVocabulary, normalize_words
from appliance.speech.phonetic_match import PhraseMatcher, Pronunciations, default_dictionary
from appliance.speech.recognizer import EngineUnavailable, Transcript, Word
from appliance.speech.voice_bank import RULE as VOICE_BANK_RULE
from appliance.speech.voice_bank import SURE_RULE as VOICE_BANK_SURE_RULE
from appliance.speech.wake_name_check import WakeNameCheck, junction_features
from appliance.speech.wearer_templates import (
    WEARER_RULE,
    WEARER_SURE_RULE,
    MatchRule,
    WearerTemplates,
)
from appliance.speech.whisper_model import (
    WhisperModel,
    WhisperResult,
    WhisperUnavailable,
    collapse_repeats,
)

log = logging.getLogger(__name__)
OTHER_TOKEN = "<other>"
FRAME_SAMPLES = 160
PAUSE_S = 0.1
PAUSE_DROP_DB = 15.0  # a pause: this far below the loudest frame...
PAUSE_OVER_FLOOR_DB = 6.0  # ...or this close to the quietest 100 ms (speech in noise)
# Decodings at pauses per utterance (babble has a "pause" every syllable). With 2, "robot,
# please keep moving" spent both at "Robot." and "Robot, please keep." and waited the long
# hangover for the decoding at the end: on the tune voices 2 / 4 / 6 / 8 gave clean p95
# 538 / 365 / 370 / 364 ms and all commands 25.4 / 24.0 / 24.0 / 24.0 % IER at the same RTF.
MAX_SPECULATIVE = 4
MAX_UTTERANCE_S = 8.0  # the endpointer caps utterances well below; a bound on memory
# Whisper's own "no speech" rule: both a likely silence and an unsure text.
NO_SPEECH_PROB = 0.6
NO_SPEECH_LOGPROB = -1.0
# Below: too unsure to act on. Chosen on the tune voices (docs/speech.md): at -0.9 none of
# their non-commands fired (before: 3 of 26, Whisper copying "Robot, stop moving." from the
# prompt at -1.0..-1.2) and no clean command was lost.
MIN_AVG_LOGPROB = -0.9
# A stop word after the wake word: "stop" must be the command most reliably heard, and a
# false stop ends in a controlled hold, so a stop is read among other words ("Robot, stop,
# slow down.", "Robot, please stop in the end.") and at a lower floor. Chosen on the tune
# voices (docs/speech.md): stop IER 23.1 % -> 14.1 %, no false activation added; at -1.3
# a fan 10 dB "walk" became a stop.
MIN_AVG_LOGPROB_STOP = -1.1
# The two halves of a command said with a long pause ("robot ... sit down"), each its own
# utterance: the wake word alone, which arms the gate's window, and a stop word alone, which
# the gate takes only in that window. Both are short texts (two or three tokens), so their
# mean log p is lower than a whole command's, and in a fan Whisper wrote the said "Robot."
# at -0.91 .. -1.14 and the command after it was then refused for want of the wake word. On
# the tune voices (benchmarks/speech_paused_commands.py, docs/speech.md) 11 of the 35
# misses after a pause after the wake word were that. Neither can fire anything by itself:
# the lone wake word still needs its 100 ms of the audio (MIN_WAKE_FRAMES) and a command
# after it, heard at that command's own floor, and a lone stop needs a said "robot" before
# it.
# With the decoder fitted on the training voices: -0.45. It writes a lone "Robot." or "Hey
# robot." into the whine of the exoskeleton's own motors (benchmarks/speech_while_walking.py,
# tune, 20 dB: 135 such texts, nearly all at -0.47 .. -0.96 with p(no speech) 0.05-0.4),
# which armed the window for a bystander's "sit down" (7 of 84 sentences without the wake
# word fired); a said one, alone after a pause or before one, was at -0.34 or surer but once
# (-0.50) on the tune voices, clean and in fan 10 dB (benchmarks/speech_paused_commands.py).
MIN_AVG_LOGPROB_WAKE_ALONE = -0.45
# A text with the wake word that Whisper was unsure of (mean log p under
# WAKE_IN_NOISE_LOGPROB) and not sure anyone spoke (p(no speech) over
# WAKE_IN_NOISE_NO_SPEECH_PROB) is nothing, stop included: the decoder fitted on the training
# voices writes "Robot... stop.", "Robot... move." and "Robot, walk." into the whine of the
# exoskeleton's own motors (benchmarks/speech_while_walking.py, tune: 26 of 29 such texts at
# -0.67 .. -1.14 with p(no speech) 0.11-0.47; the motors alone fired walk, stop, walk). Said
# commands with the wake word in the text had p(no speech) 0.07 or less at those log p on
# the tune voices (eval set, commands with pauses), but one "Robot... stop." (-0.72, 0.13).
# Texts without the wake word are left to the window a said "robot" armed, whose lone wake
# word needs MIN_AVG_LOGPROB_WAKE_ALONE.
WAKE_IN_NOISE_LOGPROB = -0.6
WAKE_IN_NOISE_NO_SPEECH_PROB = 0.1
# Command words' mean probability without the prompt (see command_support), at the end of an
# utterance and for the partial hypothesis. The partial's is stricter: an unsupported command
# there closes the utterance after the short hangover, before the command that follows
# "robot," arrives. Chosen on the tune voices (docs/speech.md): no check / these two floors /
# 0.05 for both gave clean IER 1.8 / 3.7 / 7.4 %, fan 5 dB 50 / 43 / 50 %, babble 10 dB
# 43 / 29 / 36 %, no false activation in any.
MIN_UNPROMPTED_P = 0.005
MIN_UNPROMPTED_P_PARTIAL = 0.05
# A text Whisper was unsure of, and unsure that anything was said, needs more of that
# support. For the whine of the exoskeleton's own motors (benchmarks/speech_while_walking.py)
# Whisper writes the prompt's "Robot, stop moving." at a mean log p of -0.84 .. -1.10 (inside
# the stop rule's floor) and p(no speech) 0.29-0.59, its command words at p 0.005-0.016
# without the prompt: just over MIN_UNPROMPTED_P. Commands said in noise that it was as
# unsure of and that had as little support put p(no speech) lower: it heard someone speak.
# Chosen on the tune voices (docs/speech.md, Measured): their false stops while walking had
# p(no speech) 0.32 or more, their one such said stop in the eval set 0.14 (the held-out
# voices' 0.03-0.21, seen before the choice).
UNSURE_LOGPROB = -0.8
UNSURE_NO_SPEECH_PROB = 0.25
MIN_UNPROMPTED_P_UNSURE = 0.03
# A wake word that begins the text counts as said only if the unprompted alignment gives it
# at least this many encoder frames (20 ms each) of the audio. Whisper writes "Robot, stop."
# for a lone "up" (the end of "robot, speed ... up" said with a pause), copying the wake word
# from the prompt: the copy is squeezed into one frame. On the tune voices (docs/speech.md)
# 78 of 1350 decodings that began with the wake word gave it 0-3 frames, all copies of the
# prompt's pattern, the rest 6 or more, a said one 20 or more. Nobody says "robot" in 100 ms.
MIN_WAKE_FRAMES = 5
# Words that sound like the wake word, weighed against it where a text begins with it (the
# prompt turns "Robert, sit down" into "Robot, sit down."): a command other than stop is read
# without the wake word when, without the prompt, one of these beats it as the first word by
# more than MIN_WAKE_RIVAL_MARGIN (log p). Stop is never doubted: a false one ends in a hold.
# Chosen on the tune voices (docs/speech.md, benchmarks/speech_near_misses.py --no-wake):
# at -3 the commands other than stop that fired right lost 14 of 365 (none clean), and 21 of
# the 25 that a sound-alike name fired were refused; -4 / -2 gave 9 / 34 and 16 / 23.
# With the decoder fitted on the training voices the wake word is a likelier first word
# everywhere: for a said "robot" it beat every rival by 3.8 or more on the tune voices (258
# near misses after the wake word, clean and in noise; 5 % under 5.4), for a name like it by
# -0.5 .. 8.3 (benchmarks/speech_near_misses.py --no-wake, 61 texts that began with the wake
# word), so the margin is now a lead the wake word must have: +3.0 refuses 27 of those 61
# and no said one (docs/speech.md).
WAKE_RIVALS = {"robot": ("Rob", "Robert", "Robin", "Bobby", "Nobody", "Robbie", "Rabbit",
                         "Robo", "Roger")}
MIN_WAKE_RIVAL_MARGIN = 3.0
# Words Whisper writes before a wake word it copied, as it writes a filler: the fitted
# decoder wrote "Hey robot, stand up." for a bystander's "hello, stand up" in babble. A wake
# word after these (and the fillers) still begins the text for the copy check and the name
# check (``_leading_wake``).
WAKE_LEAD_INS = ("hey", "hi", "hello")
# A command read at a pause ends the utterance after the short hangover only when Whisper is
# this sure of it (stop always does); otherwise the long hangover, and the same decoding if
# nothing more is said. In noise the endpointer takes a gap between words for the end:
# "robot, sit with me a minute" became "Robot, sit." (-0.27 .. -0.81) at a pause and fired
# sit. On the tune voices (docs/speech.md): non-commands after the wake word that fired a
# command other than stop 10 -> 4 of 360; all commands 24.0 -> 24.7 % IER, clean latency
# p50 / p95 315 / 402 -> 377 / 555 ms.
MIN_AVG_LOGPROB_EARLY = -0.3
# Nor when Whisper marked a gap in the text ("Robot... sit."): the decoder fitted on the
# training voices writes its ellipsis where the speech trails off or breaks, as at a pause
# that is a gap between words in a fan. On the tune voices (docs/speech.md) 10 of the 13
# one-word commands read at a pause for a near miss after the wake word ("robot, sit with me
# a minute" in fan 5 dB: "Robot... sit.", -0.04) had it, 6 of the 139 said ones.
GAP_MARKS = ("...", "\u2026")
# Whisper was unsure of what it wrote at a mean log p at or under this; above it, a text is
# sure, and a take (the wearer's or the voice bank's) speaks over it only under the stricter
# sure rules and only after the wake word: a sure text is mostly what was said ("robot, what
# time is it?" at -0.1). Chosen on the tune voices (docs/wearers.md): with the unsure rule
# for all, at -0.3 "robot, slowly does it." (-0.32..-0.34) became slow_down for two voices;
# at -0.4 none did, -0.5 keeps a margin from them.
RESCUE_MAX_LOGPROB = -0.5
# A second hearing of the utterance's loud stretch. The headset's microphone is a few
# centimetres from the wearer's mouth, so the wearer is the loudest thing in it; what the
# endpointer kept around the command (the hangover after it, a bystander before it) is
# quieter, and Whisper, hearing it too, writes what neither said ("Robot, speed up the road."
# in babble; "I don't smell the sword, Robot, walk forward," as a fan came on). When the
# utterance's decoding gives no command and Whisper was unsure of it (RESCUE_MAX_LOGPROB),
# the stretch from LOUD_STRETCH_MARGIN_S before the first frame within LOUD_STRETCH_DB of the
# loudest to as much after the last is decoded again, if that leaves out at least
# LOUD_STRETCH_MIN_CUT_S, and read by every rule of the first. Only where the first decoding
# wrote the wake word and no check found it copied (its place in the audio, a name like it,
# the command words' support): a second decoding is a second try at every floor, and
# without that "Rob, walk forward" passed the names' check the second time and a bystander's
# "hello, stand up" in babble became "Robot, move the stand up." (benchmarks/
# speech_near_misses.py --no-wake). Its stop is not taken: the wrong and false commands it
# gave on the eval sets were all stops, mostly the prompt's "Robot, stop moving." written
# again for audio whose first decoding had been refused. Chosen on the tune voices
# (docs/speech.md).
LOUD_STRETCH_DB = 10.0
LOUD_STRETCH_MARGIN_S = 0.2
LOUD_STRETCH_MIN_CUT_S = 0.3
# The phrases scored against the audio: where a said wake word (no check found it copied or a
# name) was followed by words that no rule read as a command, every intent's phrase that
# sounds nearest to those words (``PhraseMatcher.nearest_of_each_intent``; with a filler after
# it where heard phones match one: "speed up now" for "Robot, speed up down.") is forced through
# the decoder without the prompt, and the likeliest is taken when the mean log p of its
# tokens after "Robot," is at least PHRASE_SCORE_MIN_LOGPROB and PHRASE_SCORE_MIN_MARGIN above
# every other intent's. Whisper's free text wanders from what was said ("Robot, man and
# speed." for "robot, maintain speed", "Robot, fast up." for "robot, faster" over a noise
# step), while the said phrase stays the one the audio supports best. One
# phrase per intent, not every phrase: each costs about 15 ms here (the decoder's projection
# onto the whole vocabulary at every token), the seven about 100 ms, and only for utterances
# that gave no command. Chosen on the tune voices (docs/speech.md), from one run with both
# floors off over the full eval set and the 360 non-commands after the wake word
# (benchmarks/speech_near_misses.py --more): -2.5 with margins of 1.5-2.5 rescued 4 commands
# and fired on nothing more; -3.0 fired 2-4 more non-commands ("robot, stay here" as "stop
# here", a "slow down a bit"); one step of slack from that edge, the middle of the margins.
# With the decoder fitted on the training voices (docs/speech.md), only over a text Whisper
# was unsure of (RESCUE_MAX_LOGPROB) and at -1.0: it writes what was said and is sure of it,
# and on the tune voices every phrase scored over a sure text that fired was a near miss
# ("Robot, slow and steady." -0.10 as "slow down a bit" -1.31; "Robot, the walk was lovely."
# as "walk more slowly" -1.65; "Robot move a chance." -0.40, for "move the chair", as "move
# ahead" -0.92), while the two said commands it rescued scored -0.32 and -0.52.
PHRASE_SCORE_MIN_LOGPROB = -1.0
PHRASE_SCORE_MIN_MARGIN = 2.0
# A one-word command other than stop after the wake word is weighed against the stop words
# in its place: the written text and the same text with a stop word for its command word,
# each forced through the decoder against the audio without the prompt. A stop within
# STOP_DOUBT_MARGIN (log p, summed over the text) of what was written is taken: when in doubt
# between a motion and a stop, the stop, which ends in a hold. The fitted decoder writes
# RHVoice's "robot, halt" in a fan as "Robot... slow." (the halt scored above the written
# text, tune voices, benchmarks/speech_other_phrasings.py); said one-word commands other than
# stop were written well above every stop word in their place (docs/speech.md).
STOP_DOUBT_MARGIN = 0.0


#: Whisper's spellings of a stop word (value) said alone after the wake word; used only
#: when the value is a stop word of the intents file and the key no command phrase.
STOP_SPELLINGS = {"hold": "halt"}


def collapse_wake_segments(words: list[str], wake: tuple[str, ...]) -> list[str]:
    """"robot robot walk robot walk robot" -> "robot walk": Whisper's short-window habit of
    repeating the prompt's pattern, where every copy is the same command (the last one often
    cut); copies that differ are kept, and the gate takes the last wake word."""
    n = len(wake)
    starts = [i for i in range(len(words) - n + 1) if tuple(words[i : i + n]) == wake]
    if len(starts) < 2:
        return words
    segments = [words[a:b] for a, b in zip(starts, [*starts[1:], len(words)], strict=True)]
    longest = max(segments, key=len)
    if all(seg == longest[: len(seg)] for seg in segments):
        return [*words[: starts[0]], *longest]
    return words


class WhisperRecognizer:
    engine = "whisper"
    # Whisper was trained on noisy real speech; RNNoise's output cost it 70 points of IER in
    # babble on the tune voices (docs/speech.md). RNNoise still drives the VAD and endpointer.
    prefers_raw_audio = True

    def __init__(self, vocab: CommandVocabulary, model_dir: Path | None = None,
                 *, model: WhisperModel | None = None,
                 templates: WearerTemplates | None = None,
                 voice_bank: WearerTemplates | None = None,
                 pronunciations: Pronunciations | None = None,
                 name_check: WakeNameCheck | None = None,
                 phrase_scores: bool = True, threads: int = 1) -> None:
        try:
            self.model = model if model is not None else WhisperModel(model_dir,
                                                                      threads=threads)
        except WhisperUnavailable as exc:
            raise EngineUnavailable(str(exc)) from None
        #: The wake word told from names like it by the encoder states around its end
        #: (``wake_name_check``); None: the text's own checks alone.
        if name_check is not None and name_check.whisper_weights_sha256 != \
                self.model.weights_sha256:
            raise EngineUnavailable("the wake word name check was trained on the states of "
                                    "other Whisper weights than the ones loaded")
        self.name_check = name_check
        if templates is not None and templates.weights_sha256 != self.model.weights_sha256:
            raise EngineUnavailable("the wearer's templates were made with other Whisper "
                                    "weights than the ones loaded")
        self.vocab = dataclasses.replace(vocab, garbage=(*vocab.garbage, OTHER_TOKEN))
        #: The wearer's takes (a profile), the second opinion for what Whisper left without
        #: a command.
        self.templates = templates
        #: Other voices' takes (``voice_bank``): the second opinion after the wearer's.
        self.voice_bank = voice_bank
        self._phrases = set(vocab.phrases)
        self.wake_words = tuple(vocab.wake_word.split())
        # Whisper's spellings of the wake word's last word followed by an "s": the s of
        # "stand", "stop", "sit", "speed up", "slow down" is heard on the wake word ("OK,
        # robots, stand up." for "okay robot, stand up"); read as the wake word.
        last = self.wake_words[-1] if self.wake_words else ""
        self._wake_spellings = {f"{last}s": last, f"{last}'s": last} if last else {}
        # Whisper's spelling of a stop word said alone after the wake word: "robot, halt" is
        # "Robot, hold." for 5 of the 12 takes of the tune voices (benchmarks/
        # speech_other_phrasings.py; "hold" is the commoner word). Read as that stop word
        # only when it is the whole command: "hold this speed" stays maintain and "robot,
        # hold on" no command, and what it can give is a stop, which ends in a hold.
        self._stop_spellings = {k: v for k, v in STOP_SPELLINGS.items()
                                if v in vocab.stop_words and k not in self._phrases}
        #: The phrase nearest by sound, the last reading of a text with the wake word and no
        #: command ("Robot, work forward."): phonetic_match.
        self._by_sound = self._phrase_matcher(vocab, pronunciations)
        #: Phrases scored against the audio where nothing else gave a command
        #: (PHRASE_SCORE_*); needs the matcher, which picks the candidates.
        self._phrase_scores = phrase_scores and self._by_sound is not None
        self._skip_words = frozenset(self.wake_words) | frozenset(vocab.fillers)
        names = WAKE_RIVALS.get(vocab.wake_word.lower(), ())
        self._rivals = self.model.wake_rivals(frozenset({last, *self._wake_spellings}), names) \
            if names and len(self.wake_words) == 1 else None
        self._known = {w for p in vocab.phrases for w in p.split()} | self._skip_words
        self._stop_words = frozenset(vocab.stop_words)
        #: Where a wearer who speaks slowly may pause inside a command
        #: (``CommandVocabulary.command_heads``).
        self._command_heads = vocab.command_heads()
        #: Words that name one intent alone (``CommandVocabulary.naming_words``): a take
        #: nearest by sound may not contradict them.
        self._naming = vocab.naming_words()
        intent_of = dict(vocab.intent_of)
        self._stop_intents = frozenset(intent_of[w] for w in vocab.stop_words if w in intent_of)
        phrases = vocab.prompt_phrases or vocab.phrases[-7:]
        wake = vocab.wake_word.capitalize()
        # "Robot. Robot, keep moving. ... Robot.": the wake word alone at both ends keeps a
        # lone "robot" from being continued with a prompt command (docs/speech.md, where the
        # other prompts tried are measured).
        self.prompt = (f"{wake}.", *(f"{wake}, {p}." for p in phrases), f"{wake}.")
        self._prefix = self.model.prompt_tokens(self.prompt)
        # Room for the longest command with "okay robot, ... please" and its full stop: a
        # longer text is no command, and every decoding step costs time.
        longest = max(self.model.token_count(f" Okay {wake}, {p} please.") for p in vocab.phrases)
        self._max_tokens = longest + 1
        self._max_frames = int(MAX_UTTERANCE_S * 100)
        self.last_result: WhisperResult | None = None  # not "last": that is a class score
        # CPU ms of the decoding ``finish`` reused from a pause that the real-time stream was
        # still waiting for when the endpointer closed the utterance: the pipeline adds it to
        # the latency. A decoding that started k frames before the close had k * 10 ms of
        # the stream to run in (the voice process decodes while frames queue up), so only its
        # CPU time beyond that is waited for.
        self.deferred_ms = 0.0
        self.reset()

    def reset(self) -> None:
        """Forget everything, the first words of a command cut by a pause too (between
        unrelated recordings)."""
        #: The first words of a command cut by a pause, and the audio they were heard in.
        self._cut_command: tuple[list[str], np.ndarray] | None = None
        self._new_utterance()

    def _new_utterance(self) -> None:
        self._frames: list[np.ndarray] = []
        self._levels_db: list[float] = []
        self._peak_db = -math.inf
        self._floor_db = math.inf  # quietest 100 ms so far
        # (CPU ms, frames fed when it started, result)
        self._cached: tuple[float, int, WhisperResult] | None = None
        self._partial: list[str] | None = None  # the cached decoding read as a partial
        self._speculative = 0

    def start(self) -> None:
        self._new_utterance()

    def feed(self, frame: np.ndarray) -> None:
        if len(self._frames) >= self._max_frames:
            return
        x = np.asarray(frame, dtype=np.float32).reshape(-1) / 32768.0
        level = 10.0 * math.log10(float(np.mean(x * x)) + 1e-12)
        self._frames.append(x)
        self._levels_db.append(level)
        if level > self._peak_db:
            self._peak_db = level
        n = int(PAUSE_S * 100)
        if len(self._levels_db) >= n:
            self._floor_db = min(self._floor_db, float(np.mean(self._levels_db[-n:])))
        if self._cached is not None and level > self._quiet_below_db():
            self._cached = None  # speech again after the pause: the decoding is stale
            self._partial = None

    def _quiet_below_db(self) -> float:
        return max(self._peak_db - PAUSE_DROP_DB, self._floor_db + PAUSE_OVER_FLOOR_DB)

    def _in_pause(self) -> bool:
        n = int(PAUSE_S * 100)
        tail = self._levels_db[-n:]
        return len(tail) == n and max(tail) <= self._quiet_below_db()

    def _decode(self) -> WhisperResult:
        if self._cached is not None:
            return self._cached[2]
        t0 = time.process_time()
        audio = np.concatenate(self._frames) if self._frames else np.zeros(0, np.float32)
        result = self._transcribe(audio)
        self._cached = ((time.process_time() - t0) * 1000.0, len(self._frames), result)
        return result

    def _transcribe(self, audio: np.ndarray) -> WhisperResult:
        """One decoding of ``audio`` with the prompt, the text cap and the wake word's rivals;
        nothing for less than 40 ms of it."""
        if audio.size < 4 * FRAME_SAMPLES:
            return WhisperResult("", "", 0.0, 1.0)
        return self.model.transcribe(audio, self._prefix, self._max_tokens, self._skip_words,
                                     self._rivals)

    def _words(self, result: WhisperResult, final: bool = True) -> tuple[Word, ...]:
        """The transcript a decoding stands for; refusals are logged at the end (``final``),
        not for the partial."""
        if not result.text:
            if result.raw_text and final:
                log.info("speech: whisper wrote %r: a repetition, taken for a hallucination",
                         result.raw_text)
            return ()
        if result.no_speech_prob > NO_SPEECH_PROB and result.avg_logprob < NO_SPEECH_LOGPROB:
            if final:
                log.info("speech: whisper wrote %r but p(no speech)=%.2f: nothing",
                         result.text, result.no_speech_prob)
            return ()
        heard = self._reading(result.text)
        # After the last wake word, or the whole of a text without one (the gate takes that
        # only in the window a said "robot" armed): the command the gate will see, and a stop
        # word in it.
        after_wake = self._command_start(heard)
        stop = next((w for w in heard[after_wake:] if w in self._stop_words), None)
        floor_logprob = self._floor(heard, stop)
        if result.avg_logprob < floor_logprob:
            if final:
                log.info("speech: whisper wrote %r, mean log p %.2f < %.2f: too unsure, "
                         "refused", result.text, result.avg_logprob, floor_logprob)
            return ()
        if self._written_into_noise(result, heard):
            if final:
                log.info("speech: whisper wrote %r, mean log p %.2f < %.2f and p(no speech) "
                         "%.2f > %.2f: the wake word written into noise, refused", result.text,
                         result.avg_logprob, WAKE_IN_NOISE_LOGPROB, result.no_speech_prob,
                         WAKE_IN_NOISE_NO_SPEECH_PROB)
            return ()
        confidence = math.exp(min(result.avg_logprob, 0.0))
        words = [w if w in self._known else OTHER_TOKEN for w in heard]
        support = self.command_support(result)
        floor = self._support_floor(result, final)
        if support is not None and support < floor:
            if final:
                # Nothing, not the wake word alone: a copy of the prompt is no evidence that
                # "robot" was said either, and the wake word alone would arm the gate for the
                # next utterance. In babble such copies armed it 7-24 times in 3 minutes, and
                # once a bystander's "slow down" fired in the window (benchmarks/
                # speech_background_commands.py, docs/speech.md). A lone "robot" is written
                # "Robot." and still arms.
                log.info("speech: whisper wrote %r (mean log p %.2f), but without the prompt "
                         "its command words have p=%.3f (< %.3f): copied from the prompt, "
                         "nothing heard", result.text, result.avg_logprob, support, floor)
                return ()
            # The partial keeps the wake word: the endpointer then waits the long hangover
            # for a command after "robot," and a prompt in the headset is cut for it.
            words = [w for w in words if w in self.wake_words][: len(self.wake_words)]
        elif stop is not None:
            said = " ".join(w for w in words[after_wake:] if w not in self.vocab.fillers)
            if said not in self._phrases:
                if final:
                    log.info("speech: whisper wrote %r: %r after the wake word or without one, "
                             "taken as stop (a stop is read among other words)", result.text,
                             stop)
                words = [*words[:after_wake], stop]
        words = self._exact(words)
        wake_frames = self._wake_frames(result) if final else None
        if wake_frames is not None and wake_frames < MIN_WAKE_FRAMES:
            # Read as if it were said (stop first, exact phrases), then without it: the gate
            # takes the rest only in the window a said "robot" armed.
            log.info("speech: whisper wrote %r, but its wake word has %d ms of the audio "
                     "(< %d ms): copied from the prompt, read without it", result.text,
                     20 * wake_frames, 20 * MIN_WAKE_FRAMES)
            words = [w for w in words if w not in self.wake_words]
        rival = self._rival_beating_wake(result) if final and stop is None else None
        if rival is not None and self._says_command(words):
            name, margin = rival
            log.info("speech: whisper wrote %r, but without the prompt the wake word leads "
                     "%r by only %.1f log p (< %.1f) as the first word: a name like it, read "
                     "without it", result.text, name, margin, MIN_WAKE_RIVAL_MARGIN)
            words = [w for w in words if w not in self.wake_words]
        copy_frames = self._copy_after_lone_wake(result) if final else None
        if copy_frames is not None and not self._says_command(words):
            # "Robot. Robot, roll back." for Pico en-US's lone "robot": the said wake word, then
            # the prompt's pattern again, its wake word squeezed into no audio of its own. The
            # rest is no command either way; read as the wake word alone, which arms the window
            # for the command after the pause, instead of refusing the wake word with it.
            log.info("speech: whisper wrote %r: the wake word alone, then again with %d ms of "
                     "the audio (< %d ms) and no command: read as the wake word alone",
                     result.text, 20 * copy_frames, 20 * MIN_WAKE_FRAMES)
            words = list(self.wake_words)
        return tuple(Word(w, confidence) for w in words)

    def _written_into_noise(self, result: WhisperResult, heard: list[str]) -> bool:
        """A text with the wake word that Whisper was unsure of and unsure anyone spoke
        (``WAKE_IN_NOISE_LOGPROB``): how it writes the wake word and a command into motor
        sound, where nobody said either."""
        return (result.avg_logprob < WAKE_IN_NOISE_LOGPROB
                and result.no_speech_prob > WAKE_IN_NOISE_NO_SPEECH_PROB
                and self._last_wake(heard) >= 0)

    def _says_command(self, words: list[str]) -> bool:
        """A command phrase or a stop word after the last wake word."""
        after = self._said_after_wake(words)
        return after is not None and (" ".join(after) in self._phrases
                                      or bool(set(after) & self._stop_words))

    @staticmethod
    def _support_floor(result: WhisperResult, final: bool = True) -> float:
        """The probability the command words need without the prompt (``command_support``)
        not to be a copy of it: MIN_UNPROMPTED_P, the partial's stricter floor, and more for a
        text Whisper was unsure of and unsure anyone spoke (MIN_UNPROMPTED_P_UNSURE)."""
        floor = MIN_UNPROMPTED_P if final else MIN_UNPROMPTED_P_PARTIAL
        if (result.avg_logprob < UNSURE_LOGPROB
                and result.no_speech_prob > UNSURE_NO_SPEECH_PROB):
            floor = max(floor, MIN_UNPROMPTED_P_UNSURE)
        return floor

    def _floor(self, heard: list[str], stop: str | None) -> float:
        """The mean log p a text needs: lower for a stop word after the wake word or in a
        text without one (the window's command: "Stop." said after a long pause), and its own
        for the wake word alone, lead-ins and fillers aside (``MIN_AVG_LOGPROB_WAKE_ALONE``)."""
        if [w for w in heard if w not in self.vocab.fillers and w not in WAKE_LEAD_INS] == \
                list(self.wake_words):
            return MIN_AVG_LOGPROB_WAKE_ALONE
        return MIN_AVG_LOGPROB_STOP if stop is not None else MIN_AVG_LOGPROB

    def _aligned_words(self, result: WhisperResult) -> list[tuple[str, int, int]]:
        """(word, encoder frames, sentence index) of the unprompted alignment, the wake word's
        spellings read as it; empty when the alignment was not measured. A word is its
        letters' tokens up to a space or punctuation: only letters count (a comma after a
        copied "Robot" was given 11 frames)."""
        if not result.unprompted_frames or len(result.unprompted_frames) != len(
                result.unprompted):
            return []
        words: list[tuple[str, int, int]] = []
        sentence, in_word = 0, False
        for (token, _), n in zip(result.unprompted, result.unprompted_frames, strict=True):
            letters = token.strip()
            if not letters.isalpha():
                in_word = False
                sentence += letters.endswith((".", "?", "!"))
            elif in_word and not token.startswith(" "):
                word, frames, _ = words[-1]
                words[-1] = (word + letters.lower(), frames + n, sentence)
            else:
                words.append((letters.lower(), n, sentence))
                in_word = True
        return [(self._wake_spellings.get(w, w), n, k) for w, n, k in words]

    def _leading_wake(self, result: WhisperResult) -> tuple[int, int] | None:
        """(frames, end frame) the unprompted alignment gave a wake word that begins the
        text, after fillers or lead-ins only ("Okay robot, ...", ``WAKE_LEAD_INS``); None when
        the text does not begin so or the alignment was not measured.

        Only at the start: there the alignment's path begins, and a said "robot" takes the
        lead-in with it (20 frames or more on the tune voices), while a copy gets one. Later
        in a text the path is squeezed by what came before: "Let us know if Robot, please
        keep moving." (a noise step, then a said command) gave its wake word one frame. A
        filler or a lead-in before it counts as the start: the decoder fitted on the training voices
        writes "Okay robot, walk forward." for a bare "walk forward", the copied "Okay robot"
        squeezed into a few frames like a copied "Robot" (docs/speech.md)."""
        words = self._aligned_words(result)
        end = 0
        for word, frames, _ in words:
            end += frames
            if word in self.vocab.fillers or word in WAKE_LEAD_INS:
                continue
            return (frames, end) if word == self.wake_words[0] else None
        return None

    def _wake_frames(self, result: WhisperResult) -> int | None:
        """The encoder frames of a wake word that begins the text (``_leading_wake``)."""
        leading = self._leading_wake(result)
        return leading[0] if leading is not None else None

    def _copy_after_lone_wake(self, result: WhisperResult) -> int | None:
        """The frames of a wake word that begins the second sentence, when the first is the
        wake word alone with its time in the audio and this one has less than
        ``MIN_WAKE_FRAMES`` ("Robot. Robot, roll back."); None otherwise. Squeezed after a
        lone wake word that took the audio, unlike one squeezed after other words (see
        ``_wake_frames``)."""
        words = self._aligned_words(result)
        first = [(w, n) for w, n, k in words if k == 0 and w not in self.vocab.fillers]
        second = [(w, n) for w, n, k in words if k == 1]
        if [w for w, _ in first] != list(self.wake_words) or not second:
            return None
        if first[0][1] < MIN_WAKE_FRAMES or second[0][0] != self.wake_words[0]:
            return None
        return second[0][1] if second[0][1] < MIN_WAKE_FRAMES else None

    def _wake_copied(self, result: WhisperResult) -> bool:
        frames = self._wake_frames(result)
        return frames is not None and frames < MIN_WAKE_FRAMES

    @staticmethod
    def _rival_beating_wake(result: WhisperResult) -> tuple[str, float] | None:
        """The likeliest sound-alike of the wake word (``WAKE_RIVALS``) as the text's first
        word when the wake word leads it by less than ``MIN_WAKE_RIVAL_MARGIN``, with that
        lead; None otherwise."""
        rival = result.wake_rival
        return rival if rival is not None and rival[1] < MIN_WAKE_RIVAL_MARGIN else None

    def _reading(self, text: str) -> list[str]:
        """Whisper's text as the words it stands for: the wake word's and the stop words'
        spellings read as them, copies of one command collapsed."""
        return self._read_stop_spelling(
            collapse_wake_segments(self._heard_words(text), self.wake_words))

    def _heard_words(self, text: str) -> list[str]:
        """Whisper's text as words, the wake word's spellings with an "s" read as it."""
        return [self._wake_spellings.get(w, w) for w in normalize_words(text)]

    def _read_stop_spelling(self, words: list[str]) -> list[str]:
        """"robot hold" -> "robot halt": a stop word's spelling (``STOP_SPELLINGS``) that is
        the whole command after the last wake word, or the whole text without one (the
        window's command), fillers aside."""
        said = [i for i in range(self._command_start(words), len(words))
                if words[i] not in self.vocab.fillers]
        if len(said) != 1 or words[said[0]] not in self._stop_spellings:
            return words
        return [*words[: said[0]], self._stop_spellings[words[said[0]]], *words[said[0] + 1 :]]

    def command_support(self, result: WhisperResult) -> float | None:
        """Mean probability of the command words' tokens with the prompt taken away, or None
        when the text has none. Whisper continues a lone "robot" with a command copied from
        the prompt ("Robot, stop moving."); forced through the decoder without the prompt,
        those words get p < 0.02, while words that were said keep theirs (the demo's "stop":
        0.68). The wake word and fillers are not counted: without the prompt Whisper finds
        "robot" improbable in any voice."""
        probs = self._command_token_probs(result)
        return float(np.mean(probs)) if probs else None

    def _command_token_probs(self, result: WhisperResult) -> list[float]:
        """The probabilities ``command_support`` averages: every token of a word that is
        neither the wake word nor a filler, with the prompt taken away."""
        return [p for token, p in result.unprompted
                if (word := token.strip().lower().strip(".,?!")) and word.isalpha()
                and word not in self._skip_words]

    def _last_wake(self, words: list[str]) -> int:
        """Index of the last wake word ("robot ... robot stop": the gate takes that one), -1
        when there is none."""
        n = len(self.wake_words)
        return max((i for i in range(len(words) - n + 1)
                    if tuple(words[i : i + n]) == self.wake_words), default=-1)

    def _command_start(self, words: list[str]) -> int:
        """Where the command the gate will see begins: after the last wake word, or at the
        start of a text without one (the gate takes that only in the window a said "robot"
        armed, and it is read the same way)."""
        at = self._last_wake(words)
        return at + len(self.wake_words) if at >= 0 else 0

    def _said_after_wake(self, words: list[str]) -> list[str] | None:
        """The words after the last wake word but the fillers: what the gate takes as the
        command; None without a wake word."""
        at = self._last_wake(words)
        if at < 0:
            return None
        return [w for w in words[at + len(self.wake_words) :] if w not in self.vocab.fillers]

    def _exact(self, words: list[str]) -> list[str]:
        """Words after the last wake word that are command words but no command phrase
        ("robot, hello there" written "robot slow there") get the garbage word: Whisper
        writes what it heard, so a text that is no phrase of the intents file is no command,
        and the NLU's tolerance of paraphrase is for grammar decoders' near-misses. The same
        for a text without the wake word, which the gate takes in the window a said "robot"
        armed: "Let's move down." for the "down" of "robot, slow ... down" was read as walk."""
        after = [w for w in words[self._command_start(words) :] if w not in self.vocab.fillers]
        if not after or OTHER_TOKEN in after or " ".join(after) in self._phrases:
            return words
        return [*words, OTHER_TOKEN]

    def _has_command(self, words: tuple[Word, ...]) -> bool:
        """A command phrase after the last wake word: the gate has something to act on."""
        after = self._said_after_wake([w.text for w in words])
        return after is not None and " ".join(after) in self._phrases

    def _second_opinion(self, result: WhisperResult, words: tuple[Word, ...]
                        ) -> tuple[Word, ...]:
        """For an utterance without a command: the wearer's takes when a profile is active,
        then other voices' takes (``voice_bank``) when they are loaded, those only when
        Whisper wrote the wake word (without it nothing may fire)."""
        wake = self._wake_written(result)
        if self.templates is not None:
            # Over a text whose command words were copied from the prompt (``_words``), the
            # wearer's takes need the stricter rule even where Whisper was unsure: the copy
            # says the audio did not carry those words, and a take of the same command near
            # it is then weaker evidence. Found on a tune voice: eSpeak en-gb rp f5's
            # "robot, hello there", written "Robot, slow down." (copied, p 0.004), was taken
            # as slow_down by its own "robot, slow down" take, 0.082 before a negative (the
            # profile's one false activation; docs/wearers.md).
            unsure = WEARER_SURE_RULE if self._copied_from_prompt(result) else WEARER_RULE
            rescued = self._rescue(result, words, self.templates, "the wearer's", unsure,
                                   WEARER_SURE_RULE if wake else None)
            if rescued is not words or self.voice_bank is None:
                return rescued
        if self.voice_bank is not None and wake:
            return self._rescue(result, words, self.voice_bank, "another voice's",
                                VOICE_BANK_RULE, VOICE_BANK_SURE_RULE)
        return words

    def _copied_from_prompt(self, result: WhisperResult) -> bool:
        """The text's command words have less support without the prompt than its floor
        (``_support_floor``): ``_words`` read it as nothing heard."""
        support = self.command_support(result)
        return support is not None and support < self._support_floor(result)

    def _wake_written(self, result: WhisperResult) -> bool:
        """Whisper wrote the wake word, and neither its place in the audio nor a name like it
        says it was copied from the prompt."""
        return self._last_wake(self._heard_words(result.text)) >= 0 and not \
            self._wake_copied(result) and self._rival_beating_wake(result) is None

    def _rescue(self, result: WhisperResult, words: tuple[Word, ...], bank: WearerTemplates,
                whose: str, unsure_rule: MatchRule, sure_rule: MatchRule | None = None
                ) -> tuple[Word, ...]:
        """The nearest take, when it is clearly nearer than every other command's and every
        negative: by ``unsure_rule`` when Whisper was unsure of what it wrote, by
        ``sure_rule`` (none: never) when it was sure (wearer_templates, voice_bank)."""
        sure = bool(result.text) and result.avg_logprob > RESCUE_MAX_LOGPROB
        rule = sure_rule if sure else unsure_rule
        if result.encoded is None or rule is None:
            return words
        match = bank.match(result.encoded)
        if match is None:
            return words
        how = (f"{whose} take {match.phrase!r} is nearest (DTW {match.distance:.3f}, "
               f"{match.margin:.3f} before another command, {match.negative_margin:.3f} "
               "before a negative)")
        if not match.accepted_by(rule):
            log.debug("speech: whisper wrote %r; %s: not clear enough, nothing", result.text,
                      how)
            return words
        named = self._naming_another(match.intent, (w.text for w in words))
        if named:
            # The text's own heard words say which command it is about (a copy of the
            # prompt leaves none): "Robot, keep." nearest a take of "robot, sit" in fan
            # noise would have seated the wearer at "robot, keep ... moving"
            # (benchmarks/speech_paused_commands.py). A stop is not doubted: it holds.
            log.info("speech: whisper wrote %r; %s, but its words %s name another command: "
                     "nothing", result.text, how, ", ".join(repr(w) for w in named))
            return words
        said = [w for w in normalize_words(match.phrase) if w not in self.wake_words]
        log.info("speech: whisper wrote %r (mean log p %.2f), no command; %s: taken as %s",
                 result.text, result.avg_logprob, how, match.intent)
        confidence = max(0.0, 1.0 - match.distance)
        return tuple(Word(w, confidence) for w in (*self.wake_words, *said))

    def _naming_another(self, intent: str, heard: Iterable[str]) -> list[str]:
        """The heard words that name a command other than ``intent`` (``naming_words``): a
        second opinion (a take, the scores) may not contradict them. Nothing for a stop, which
        is not doubted: it ends in a hold."""
        if intent in self._stop_intents:
            return []
        return sorted({w for w in heard if self._naming.get(w, intent) != intent})

    @staticmethod
    def _phrase_matcher(vocab: CommandVocabulary, pronunciations: Pronunciations | None
                        ) -> PhraseMatcher | None:
        if not vocab.intent_of:
            return None
        try:
            pron = pronunciations or Pronunciations(default_dictionary())
        except (ImportError, OSError) as exc:
            log.warning("speech: no pronunciation dictionary (%s): texts are read by their "
                        "exact words only", exc)
            return None
        return PhraseMatcher(dict(vocab.intent_of), pron, trailing_fillers=vocab.fillers)

    def _nearest_by_sound(self, result: WhisperResult, words: tuple[Word, ...]
                          ) -> tuple[Word, ...]:
        """A text with the wake word and words after it that are no command phrase: the
        phrase that sounds nearest, when it is near and clear (``phonetic_match``) and every
        word of the text was heard (each token's probability without the prompt at least
        ``MIN_UNPROMPTED_P``). Not for a text refused as unsure or copied from the prompt (no
        words)."""
        if self._by_sound is None or not words:
            return words
        if not self._said_after_wake([w.text for w in words]):
            return words
        heard = self._said_after_wake(self._reading(result.text))
        match = self._by_sound.nearest(heard) if heard else None
        if match is None or not match.accepted:
            return words
        weakest = min(self._command_token_probs(result), default=None)  # None: not measured
        if weakest is not None and weakest < MIN_UNPROMPTED_P:
            # Every word read by its sound must have been heard: the mean of
            # ``command_support`` lets one copied word through beside a heard one. A lone
            # "robot" of Pico en-US was written "Robot. Robot, roll forward." ("forward":
            # p=0.0004, the mean 0.20) and read as "go forward": a walk from the wake word
            # alone (benchmarks/speech_paused_commands.py).
            log.info("speech: whisper wrote %r; it sounds nearest %r, but a word of it has "
                     "p=%.4f without the prompt (< %.3f): copied, not read by its sound",
                     result.text, match.phrase, weakest, MIN_UNPROMPTED_P)
            return words
        log.info("speech: whisper wrote %r (mean log p %.2f), no command; it sounds nearest "
                 "%r (%.2f of its phones differ, %.2f nearer than another intent's phrase): "
                 "taken as %s", result.text, result.avg_logprob, match.phrase,
                 match.distance, match.margin, match.intent)
        confidence = words[0].confidence
        return tuple(Word(w, confidence) for w in (*self.wake_words, *match.phrase.split()))

    def partial(self) -> list[str]:
        """Asked on every pause frame: decoded and read once per pause, then cached."""
        if self._partial is None:
            if self._cached is None:
                if self._speculative >= MAX_SPECULATIVE or not self._in_pause():
                    return []
                self._speculative += 1
            result = self._decode()
            words = [w.text for w in self._words(result, final=False)]
            at = self._last_wake(words)
            unsure = result.avg_logprob < MIN_AVG_LOGPROB_EARLY or any(
                mark in result.text for mark in GAP_MARKS)
            if at >= 0 and unsure and not set(words[at:]) & self._stop_words:
                # Not sure enough to end the utterance after the short hangover: the wake
                # word alone, so the endpointer waits the long one, and ``finish`` reuses
                # this decoding if nothing more is said.
                words = words[: at + len(self.wake_words)]
            self._partial = words
        return list(self._partial)

    @property
    def pause_decoding(self) -> tuple[WhisperResult, tuple[str, ...]] | None:
        """The decoding made at this utterance's latest pause and its reading as the partial
        (cut to the wake word when not sure enough), or None. For measuring where the wait
        goes (benchmarks/speech_latency_parts.py); nothing in the engine reads it."""
        if self._cached is None or self._partial is None:
            return None
        return self._cached[2], tuple(self._partial)

    def _read(self, result: WhisperResult) -> tuple[Word, ...]:
        """The words of a decoding at the end of an utterance: Whisper's text by the rules of
        ``_words``, then the takes' second opinion and the reading by sound where it gave no
        command."""
        words = self._words(result)
        if not self._has_command(words):
            words = self._second_opinion(result, words)
        if not self._has_command(words):
            words = self._nearest_by_sound(result, words)
        if not self._has_command(words):
            words = self._likeliest_by_audio(result, words)
        return words

    def _likeliest_by_audio(self, result: WhisperResult, words: tuple[Word, ...]
                            ) -> tuple[Word, ...]:
        """After a said wake word and words that no rule read as a command, and that were not
        copied from the prompt (``_support_floor``): the phrase the
        audio supports best among every intent's nearest by sound, when it is likely and
        clearly likelier than every other intent's (PHRASE_SCORE_*). Not for the first words
        of a command ("Robot, speed."): the join waits for their rest. Like a take of the
        voice bank, it may not contradict a heard word that names another command, unless
        it is a stop."""
        if not self._phrase_scores or self._by_sound is None or result.window is None:
            return words
        heard = self._said_after_wake(self._reading(result.text))
        if not heard or " ".join(heard) in self._command_heads or \
                not self._wake_written(result):
            return words
        if result.avg_logprob > RESCUE_MAX_LOGPROB:
            return words  # sure of what it wrote: mostly what was said (PHRASE_SCORE_*)
        if self._copied_from_prompt(result):
            # Its command words were copied from the prompt (``_words``): no evidence that
            # "robot" was said either. Of about 900 such texts scored over the eval sets and
            # the walking benchmark, none gave a command, each at about 100 ms of CPU
            # (docs/speech.md, Measured).
            return words
        candidates = self._by_sound.nearest_of_each_intent(heard)
        if len(candidates) < 2:
            return words
        wake = self.vocab.wake_word.capitalize()
        lead = self.model.token_count(f" {wake},")
        logprobs = self.model.phrase_logprobs(
            result, [f"{wake}, {phrase}." for phrase in candidates.values()])
        scores = np.array([float(np.mean(lp[lead:])) for lp in logprobs])
        order = np.argsort(-scores)
        intents, phrases = list(candidates), list(candidates.values())
        best, second = int(order[0]), int(order[1])
        intent, phrase = intents[best], phrases[best]
        margin = float(scores[best] - scores[second])
        how = (f"scored against the audio, {phrase!r} is likeliest (mean log p "
               f"{scores[best]:.2f}, {margin:.2f} above {phrases[second]!r})")
        if scores[best] < PHRASE_SCORE_MIN_LOGPROB or margin < PHRASE_SCORE_MIN_MARGIN:
            log.info("speech: whisper wrote %r; %s: not clear enough, nothing", result.text, how)
            return words
        # The text's words count here even where Whisper was unsure of them (a copy of the
        # prompt's was not scored, above).
        named = self._naming_another(intent, heard)
        if named:
            log.info("speech: whisper wrote %r; %s, but its words %s name another command: "
                     "nothing", result.text, how, ", ".join(repr(w) for w in named))
            return words
        log.info("speech: whisper wrote %r (mean log p %.2f), no command; %s: taken as %s",
                 result.text, result.avg_logprob, how, intent)
        # Its share among the candidates (a softmax of their scores), for the gate's floor.
        weights = np.exp(scores - scores[best])
        confidence = float(1.0 / weights.sum())
        return tuple(Word(w, confidence) for w in (*self.wake_words, *phrase.split()))

    def _loud_stretch(self) -> tuple[int, int] | None:
        """Frames [start, end) of the utterance's loud stretch (``LOUD_STRETCH_DB``), with
        ``LOUD_STRETCH_MARGIN_S`` either side; None when that would leave out less than
        ``LOUD_STRETCH_MIN_CUT_S``."""
        if not self._levels_db:
            return None
        levels = np.asarray(self._levels_db)
        loud = np.flatnonzero(levels >= self._peak_db - LOUD_STRETCH_DB)
        margin = round(LOUD_STRETCH_MARGIN_S * 100)
        start = max(0, int(loud[0]) - margin)
        end = min(len(levels), int(loud[-1]) + 1 + margin)
        if len(levels) - (end - start) < round(LOUD_STRETCH_MIN_CUT_S * 100):
            return None
        return start, end

    def _hear_loud_stretch(self, result: WhisperResult, words: tuple[Word, ...]
                           ) -> tuple[WhisperResult, tuple[Word, ...]]:
        """The loud stretch decoded again (``LOUD_STRETCH_DB``) when Whisper was unsure of an
        utterance that gave no command but wrote the wake word; its command, but not a stop,
        instead of the first reading, which stands otherwise."""
        if result.avg_logprob > RESCUE_MAX_LOGPROB or not self._wake_written(result):
            return result, words  # sure of what it wrote, or no said wake word in it
        support = self.command_support(result)
        if support is not None and support < MIN_UNPROMPTED_P:
            return result, words  # copied from the prompt: no evidence "robot" was said
        stretch = self._loud_stretch()
        if stretch is None:
            return result, words
        start, end = stretch
        log.info("speech: whisper wrote %r (mean log p %.2f), no command: the loud %.2f s of "
                 "the %.2f s heard again", result.text, result.avg_logprob,
                 (end - start) / 100, len(self._frames) / 100)
        second = self._transcribe(np.concatenate(self._frames[start:end]))
        again = self._read(second)
        after = self._said_after_wake([w.text for w in again])
        if not self._has_command(again) or set(after or ()) & self._stop_words:
            log.info("speech: the loud stretch was written %r: %s", second.text,
                     "a stop, not taken from a second hearing" if self._has_command(again)
                     else "no command either")
            return result, words
        log.info("speech: the loud stretch was written %r (mean log p %.2f): taken",
                 second.text, second.avg_logprob)
        return second, again

    def _weigh_wake_by_sound(self, result: WhisperResult, words: tuple[Word, ...]
                             ) -> tuple[Word, ...]:
        """A command other than stop from a text that begins with the wake word, read without
        it when the encoder states around the wake word's end sound like a name or another
        word before the command (``name_check``, chosen on the tune voices: docs/speech.md).
        Stop is never doubted: a false one ends in a hold."""
        after = self._said_after_wake([w.text for w in words])
        if not self._has_command(words) or set(after or ()) & self._stop_words:
            return words
        if self._wake_sounds_like_a_name(result):
            return tuple(w for w in words if w.text not in self.wake_words)
        return words

    def _wake_sounds_like_a_name(self, result: WhisperResult) -> bool:
        """The name check's verdict on a text that begins with the wake word, after fillers
        and lead-ins too (``_leading_wake``; logged when it refuses); False when there is no
        check or nothing to weigh. Only at the start of a text: the alignment places a wake
        word reliably only there.

        After a lead-in as well because the fitted decoder writes one with a wake word that
        nobody said ("Hey robot, stand up." for a bystander's "hello, stand up" in babble,
        "Okay robot, stand up." for it clean), which the copy check passes. On the tune
        voices (docs/speech.md): commands behind ordinary words that fired 5 -> 1 of 168;
        said commands lost 13.7 -> 15.6 % IER, mostly "Hey robot, ..." written where a fan
        starts under the command: a missed command, not a motion."""
        if self.name_check is None or result.encoded is None:
            return False
        leading = self._leading_wake(result)
        if leading is None or len(self.wake_words) != 1:
            return False  # not measured, or the text does not begin with the wake word
        features = junction_features(result.encoded, leading[1])
        p_wake = float(self.name_check.probability(features))
        if p_wake >= self.name_check.threshold:
            log.debug("speech: whisper wrote %r; the wake word sounds said (p=%.2f)",
                      result.text, p_wake)
            return False
        log.info("speech: whisper wrote %r, but where its wake word ends the audio sounds like "
                 "a name or another word before the command (p=%.2f < %.2f): read without it",
                 result.text, p_wake, self.name_check.threshold)
        return True

    def _doubt_against_stop(self, result: WhisperResult, words: tuple[Word, ...]
                            ) -> tuple[Word, ...]:
        """A one-word command other than stop, written after the wake word, read as stop when
        a stop word in its place fits the audio about as well (``STOP_DOUBT_MARGIN``). Only
        where the words are this text's own reading (not a take's, a score's or a joined
        hearing's): the written word is what is swapped."""
        said = self._said_after_wake([w.text for w in words])
        if said is None or len(said) != 1 or said[0] in self._stop_words:
            return words
        heard = self._said_after_wake(self._reading(result.text))
        if heard != said or result.window is None:
            return words
        spelt = [t for t in re.findall(r"[A-Za-z']+", result.text)
                 if t.lower() == said[0]]
        if len(spelt) != 1:
            return words
        written = spelt[0]
        stops = sorted(self._stop_words)
        texts = [result.text] + [re.sub(rf"\b{re.escape(written)}\b", stop, result.text)
                                 for stop in stops]
        scores = [float(np.sum(lp)) for lp in self.model.phrase_logprobs(result, texts)]
        if len(scores) != len(texts):
            return words
        best = max(range(len(stops)), key=lambda i: scores[i + 1])
        gap = scores[0] - scores[best + 1]
        log.debug("speech: whisper wrote %r (%.2f); with %r for %r: %.2f", result.text,
                  scores[0], stops[best], written, scores[best + 1])
        if gap > STOP_DOUBT_MARGIN:
            return words
        log.info("speech: whisper wrote %r, but %r in the place of %r fits the audio as well "
                 "(%.2f against %.2f, without the prompt): taken as stop", result.text,
                 stops[best], written, scores[best + 1], scores[0])
        confidence = words[-1].confidence
        at = self._last_wake([w.text for w in words])
        return (*words[: at + len(self.wake_words)], Word(stops[best], confidence))

    def _join_cut_command(self, result: WhisperResult, words: tuple[Word, ...]
                          ) -> tuple[Word, ...]:
        """A command cut by a pause longer than the endpointer's hangover: "robot, speed"
        ... "up". The first utterance, the wake word and the first words of a command that
        are no command themselves, gives the wake word alone (the gate arms its window) and
        its audio is kept. The next one, without the wake word, is heard again joined to it
        (Whisper wrote the lone "up" "Robot, stop.", its wake word copied): a command that
        begins with those first words is taken, without the wake word, so the gate takes it
        only in the window. Anything else without the wake word after them gives nothing,
        not even a stop: the window armed here is for the rest of that command alone
        (before, such first words armed nothing). All checks of a whole command apply to the
        joined hearing, the name check too."""
        cut, self._cut_command = self._cut_command, None
        texts = [w.text for w in words]
        if cut is not None and self._last_wake(texts) < 0:
            head, audio = cut
            joined = self._transcribe(np.concatenate([audio, *self._frames]))
            again = self._weigh_wake_by_sound(joined, self._read(joined))
            if not self._has_command(again) and joined.raw_text != joined.text:
                # The fitted decoder marks the pause inside the command as a sentence end
                # ("Robot... speed. Up."), and only the first sentence is kept: the joined
                # hearing is read whole. What it can give is still only the rest of these
                # first words (below), the wake word's checks on the same decoding.
                whole = dataclasses.replace(joined, text=collapse_repeats(joined.raw_text))
                again = self._weigh_wake_by_sound(whole, self._read(whole))
            heard = [w.text for w in again]
            after = self._said_after_wake(heard)
            if after is not None and after[: len(head)] == head and self._has_command(again):
                log.info("speech: whisper wrote %r after %r; the two heard as one: %r (mean "
                         "log p %.2f): taken in the window", result.text, " ".join(head),
                         joined.text, joined.avg_logprob)
                return again[self._last_wake(heard) + len(self.wake_words) :]
            log.info("speech: whisper wrote %r after %r; the two heard as one: %r: not the "
                     "rest of it, nothing", result.text, " ".join(head), joined.text)
            return ()
        after = self._said_after_wake(texts)
        # Exactly such words in the text, and the garbage word ``_exact`` gave them (not
        # an unknown word of the text: "Robot, keep sorry." is no first half).
        first = self._said_after_wake(self._reading(result.text))
        if not after or not first or after != [*first, OTHER_TOKEN] or \
                " ".join(first) not in self._command_heads:
            return words
        if self._wake_sounds_like_a_name(result):
            return tuple(w for w in words if w.text not in self.wake_words)
        log.info("speech: whisper wrote %r: the wake word and %r, the first words of a "
                 "command: waiting for the rest", result.text, " ".join(first))
        self._cut_command = (first, np.concatenate(self._frames))
        at = self._last_wake(texts)
        return words[: at + len(self.wake_words)]

    def finish(self, trailing_pause_s: float = 0.0) -> Transcript:
        self.deferred_ms = 0.0
        if self._cached is not None:
            cpu_ms, fed, _ = self._cached
            lead_ms = (len(self._frames) - fed) * FRAME_DURATION_S * 1000.0
            self.deferred_ms = max(0.0, cpu_ms - lead_ms)
        result = self._decode()
        words = self._read(result)
        if not self._has_command(words):
            result, words = self._hear_loud_stretch(result, words)
        words = self._weigh_wake_by_sound(result, words)
        words = self._join_cut_command(result, words)
        words = self._doubt_against_stop(result, words)
        self.last_result = result
        if words and OTHER_TOKEN in (w.text for w in words):
            log.info("speech: whisper wrote %r (mean log p %.2f): words that are no command",
                     result.text, result.avg_logprob)
        self._new_utterance()
        return Transcript(words)
