"""The speech pipeline: audio frames in, one ``UtteranceEvent`` per utterance out.

API (used by ``exovoice listen/transcribe/eval-speech`` and by the runtime's voice process)::

    from appliance.speech.pipeline import SpeechPipeline
    from appliance.speech.capture import WavFileSource
    from appliance.speech.events import JsonlPublisher

    pipeline = SpeechPipeline.from_config(config_path=None, engine=None, denoise=None)
    pipeline.run(WavFileSource("robot_stop.wav"), JsonlPublisher())   # publish every event
    for event in pipeline.process(frames):                           # or iterate yourself
        ...  # event.intent is None or one of maintain, stand, sit, stop, walk, ...

``frames`` is any iterable of 10 ms, 16 kHz mono int16 numpy frames (``appliance.speech
.capture``). ``process`` is a generator: an event is yielded as soon as its utterance ends,
so it works on an endless microphone stream. One pipeline object handles one stream at a time
(call ``reset()`` between unrelated files). Construction trains the NLU and loads the acoustic
model (about a second); processing is single-threaded.

Stages: capture -> RNNoise (speech probability, and the denoised audio that the recogniser
hears unless the utterance is far above the background) -> level gate -> endpointer
(hysteresis, adaptive hangover, max length) -> streaming recogniser (constrained grammar
with a garbage way out) -> wake word gate -> NLU (with threshold) -> event.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from appliance.speech.capture import FRAME_DURATION_S, FRAME_SAMPLES, AudioSource, to_pcm16
from appliance.speech.config import SpeechConfig, load_speech_config
from appliance.speech.denoise import DenoisedFrame, RnnoiseDenoiser
from appliance.speech.echo_gate import SUPPRESSED_GAIN, EchoGate
from appliance.speech.endpoint import Endpointer, EndpointEvent
from appliance.speech.engines import create_recognizer
from appliance.speech.events import Publisher, Timings, UtteranceEvent
from appliance.speech.grammar import CommandVocabulary
from appliance.speech.noise_change import NoiseChangeDetector
from appliance.speech.recognizer import EngineUnavailable, Recognizer
from appliance.speech.vad import NoiseFloorGate, frame_level_db
from appliance.speech.wake_word import WakeWordGate

if TYPE_CHECKING:
    from appliance.speech.wake_name_check import WakeNameCheck
    from appliance.speech.wearer_templates import WearerTemplates

log = logging.getLogger(__name__)
DENOISED, RAW = 0, 1  # rows of the frame pairs the endpointer carries
SNR_WINDOW_S = 0.2  # of the utterance after its onset, to measure its level
SNR_WINDOW_FRAMES = round(SNR_WINDOW_S / FRAME_DURATION_S)


#: While the appliance sounds, the partial hypothesis is checked for the wake word this often
#: (frames) to cut the prompt short: the wearer is talking over it.
WAKE_CHECK_FRAMES = 5


class OwnSound(Protocol):
    """What the pipeline needs of the appliance's own sound output (feedback.PromptPlayer)."""

    def sounding(self) -> bool: ...

    def reference_db(self) -> float: ...

    def duck(self, on: bool) -> None: ...

    def cut(self) -> bool: ...


def _cpu_clock() -> float:
    """CPU time of this thread: processing cost (RTF, finalisation) measured this way does not
    depend on what else the machine runs; on a dedicated core it equals wall time."""
    return time.thread_time()


@dataclass(frozen=True)
class PipelineStats:
    frames_in: int
    processing_s: float
    utterances: int
    denoiser_resets: int

    @property
    def audio_s(self) -> float:
        return self.frames_in * FRAME_DURATION_S

    @property
    def rtf(self) -> float:
        return self.processing_s / self.audio_s if self.frames_in else 0.0


def _with_wearer(cfg: SpeechConfig, name: str, strict: bool
                 ) -> tuple[SpeechConfig, Path | None]:
    """The configuration a wearer's profile makes, and for the whisper engine the profile's
    templates file (checked once the intents are known, ``_load_templates``)."""
    if not name:
        return cfg.replace(wearer=""), None
    from appliance.speech.wearer_profile import ProfileError, load_profile
    from appliance.speech.wearer_templates import TEMPLATES_FILE

    try:
        profile = load_profile(cfg.profiles_dir, name)
    except ProfileError as exc:
        if strict:
            raise EngineUnavailable(str(exc)) from None
        log.warning("speech: wearer profile refused, the generic %s engine runs: %s",
                    cfg.engine, exc)
        return cfg.replace(wearer=""), None
    if cfg.engine == "whisper":
        # Whisper itself is not retrained: the wearer's takes are its second opinion.
        templates = profile.path / TEMPLATES_FILE
        if templates.is_file():
            return cfg.replace(wearer=name), templates
        why = (f"wearer {name}'s profile ({profile.path.name}) has no Whisper templates (made "
               "before they existed: enroll again)")
        if strict:
            raise EngineUnavailable(why)
        log.warning("speech: %s; the generic whisper engine runs", why)
        return cfg.replace(wearer=""), None
    # The profile's model runs in the embedding engine, or as the fusion engine's second
    # opinion when that is the configured engine.
    engine = "fusion" if cfg.engine == "fusion" else "embedding"
    if not profile.has_model:
        why = (f"wearer {name}'s profile ({profile.path.name}) has Whisper templates but no "
               f"adapted model for the {engine} engine (enroll again with that engine "
               "configured, or with --embedding-model)")
        if strict:
            raise EngineUnavailable(why)
        log.warning("speech: %s; the generic %s engine runs", why, cfg.engine)
        return cfg.replace(wearer=""), None
    log.info("speech: wearer %s's profile (%s) in use: %s engine with its adapted model",
             name, profile.path.name, engine)
    return cfg.replace(engine=engine, command_model_dir=profile.model_dir, wearer=name), None


def _load_templates(cfg: SpeechConfig, path: Path | None, intents: Iterable[str],
                    strict: bool) -> tuple[SpeechConfig, WearerTemplates | None]:
    if path is None:
        return cfg, None
    from appliance.speech.wearer_templates import TemplatesError, WearerTemplates
    from appliance.speech.whisper_model import WhisperUnavailable, weights_sha256

    try:
        templates = WearerTemplates.load(path, weights_sha256(cfg.whisper_model_dir), intents)
    except (TemplatesError, WhisperUnavailable) as exc:
        why = f"wearer {cfg.wearer}'s profile refused: {exc}"
        if strict:
            raise EngineUnavailable(why) from None
        log.warning("speech: %s; the generic whisper engine runs", why)
        return cfg.replace(wearer=""), None
    log.info("speech: wearer %s's profile in use: the whisper engine with %d of the wearer's "
             "takes as templates", cfg.wearer, len(templates.labels))
    return cfg, templates


def _load_voice_bank(cfg: SpeechConfig, intents: Iterable[str]) -> WearerTemplates | None:
    """Other voices' takes for the whisper engine (after a wearer's). A damaged bank is an
    ``EngineUnavailable`` (the voice process stays down and says why, as for damaged
    weights); one made with other weights than the configured ones is logged and left out."""
    if cfg.engine != "whisper" or not cfg.whisper_voice_bank:
        return None
    from appliance.speech.voice_bank import VoiceBankUnavailable, load_voice_bank
    from appliance.speech.whisper_model import WhisperUnavailable, weights_sha256

    try:
        bank = load_voice_bank(weights_sha256(cfg.whisper_model_dir), intents)
    except (VoiceBankUnavailable, WhisperUnavailable) as exc:
        raise EngineUnavailable(str(exc)) from None
    if bank is not None:
        log.info("speech: the whisper engine with %d takes of other voices as its second "
                 "opinion", len(bank.labels))
    return bank


def _load_name_check(cfg: SpeechConfig) -> WakeNameCheck | None:
    """The whisper engine's wake word name check. Damaged or missing files are an
    ``EngineUnavailable``, as for damaged weights: the check guards every motion command, so
    the voice process does not start without the one it was configured with. One trained for
    other Whisper weights than the configured ones (the float model) is logged and left out,
    as the voice bank is: the names' check without the prompt still runs."""
    if cfg.engine != "whisper" or not cfg.whisper_name_check:
        return None
    from appliance.speech.wake_name_check import (
        OtherWhisperWeights,
        WakeNameCheckError,
        load_wake_name_check,
    )
    from appliance.speech.whisper_model import WhisperUnavailable, weights_sha256

    try:
        check = load_wake_name_check(weights_sha256(cfg.whisper_model_dir))
    except OtherWhisperWeights as exc:
        log.warning("speech: %s: the whisper engine runs without it", exc)
        return None
    except (WakeNameCheckError, WhisperUnavailable) as exc:
        raise EngineUnavailable(f"{exc}; or set [speech] whisper_name_check = false") from None
    log.info("speech: the whisper engine with the wake word's name check (threshold %.2f)",
             check.threshold)
    return check


class SpeechPipeline:
    def __init__(
        self, config: SpeechConfig, recognizer: Recognizer, vocab: CommandVocabulary,
        intent_parser: Any,
    ) -> None:
        self.config = config
        self.recognizer = recognizer
        self.vocab = vocab
        self.intent_parser = intent_parser
        #: Set by the voice process when it plays prompts (appliance.feedback).
        self.own_sound: OwnSound | None = None
        self.gate = WakeWordGate(
            config.wake_word, window_s=config.wake_window_s,
            min_confidence=config.min_word_confidence, fillers=vocab.fillers,
            garbage=vocab.garbage,
        )
        self.reset()

    @classmethod
    def from_config(
        cls, config_path: str | Path | None = None, *, config: SpeechConfig | None = None,
        engine: str | None = None, denoise: bool | None = None,
        wearer: str | None = None, strict_wearer: bool = False,
    ) -> SpeechPipeline:
        """Build from ``[speech]`` of a config file (None: the shipped one), with overrides.

        ``wearer`` (default: ``[speech] wearer``, unless ``engine`` is given) selects a wearer
        profile: its adapted model runs in the embedding engine, or its templates in the
        whisper engine. A profile that fails
        validation is logged and the generic configuration runs, unless ``strict_wearer``
        (evaluation), where it is an ``EngineUnavailable``."""
        from appliance.speech.nlu import load_dataset, load_intent_parser
        from appliance.speech.nlu.dataset import DatasetError

        cfg = config if config is not None else load_speech_config(config_path)
        if engine is not None:
            cfg = cfg.replace(engine=engine)
        if denoise is not None:
            cfg = cfg.replace(denoise=type(cfg.denoise)(**{**cfg.denoise.__dict__,
                                                           "enabled": denoise}))
        from appliance.settings import ConfigError

        # An engine named on the command line means that engine: a configured wearer applies
        # only when neither the engine nor the wearer is given.
        if wearer is None:
            wearer = "" if engine is not None else cfg.wearer
        cfg, templates_path = _with_wearer(cfg, wearer, strict_wearer)
        try:
            dataset = load_dataset(cfg.intents_path) if cfg.intents_path else None
            parser = load_intent_parser(engine=cfg.nlu_engine, dataset_path=cfg.intents_path,
                                        threshold=cfg.nlu_threshold)
        except DatasetError as exc:
            raise ConfigError("speech.intents_path", str(exc)) from None
        if dataset is None:
            from appliance.speech.nlu import default_dataset_path

            dataset = load_dataset(default_dataset_path())
        # A free-text engine knows every phrase; the word limit is for grammar decoders.
        max_words = 0 if cfg.engine == "whisper" else cfg.grammar_max_words
        vocab = CommandVocabulary.from_intents(dataset.intents, cfg.wake_word,
                                             max_words=max_words)
        cfg, templates = _load_templates(cfg, templates_path, dataset.intents, strict_wearer)
        # With a profile too: the wearer's takes first, the bank for what they leave alone
        # (on the tune voices never worse than either alone, docs/wearers.md).
        bank = _load_voice_bank(cfg, dataset.intents)
        recognizer = create_recognizer(
            cfg.engine, vocab, models_dir=cfg.models_dir, vosk_model=cfg.vosk_model,
            pocketsphinx=cfg.pocketsphinx, command_model_dir=cfg.command_model_dir,
            whisper_model_dir=cfg.whisper_model_dir, whisper_templates=templates,
            whisper_voice_bank=bank, whisper_name_check=_load_name_check(cfg),
            whisper_phrase_scores=cfg.whisper_phrase_scores,
            whisper_threads=cfg.whisper_threads,
        )
        vocab = getattr(recognizer, "vocab", vocab)
        return cls(cfg, recognizer, vocab, parser)

    @property
    def engine(self) -> str:
        return self.recognizer.engine

    @property
    def hears_raw_audio(self) -> bool:
        """The engine asked for the microphone signal (engine_whisper: RNNoise's artefacts
        cost it more than the noise does); RNNoise still drives the VAD and endpointer."""
        return bool(getattr(self.recognizer, "prefers_raw_audio", False))

    def reset(self) -> None:
        """Forget all state (between unrelated files): denoiser, endpointer, wake window."""
        if getattr(self, "_ducked", False) and self.own_sound is not None:
            self.own_sound.duck(False)  # never leave the player quieter across a reset
        # RNNoise always runs: its speech probability drives the endpointer, and
        # ``denoise.enabled`` only chooses which of its two output streams the recogniser hears.
        self.denoiser = RnnoiseDenoiser()
        self.noise_change = NoiseChangeDetector(self.config.denoise.noise_change_db)
        self.endpointer = Endpointer(self.config.endpoint, self._is_complete)
        self.level_gate = NoiseFloorGate(self.config.endpoint.noise_floor_window_s,
                                         self.config.endpoint.noise_floor_margin_db)
        self.echo_gate = EchoGate()
        self.gate.reset()
        self.recognizer.reset()
        self._frames_in = 0
        self._processing_s = 0.0
        self._utterances = 0
        self._resets = 0
        self._utt_start_frame = 0
        self._stream: int | None = None
        self._pending: list[np.ndarray] = []
        self._pending_needed = 0
        self._utt_floor_db = 0.0
        self._gain_db = 0.0
        self._sounding_until_frame = -1  # last frame during which the appliance sounded
        self._sounding_since_frame = -1  # first frame of that sounding stretch
        self._wake_cut = False
        self._ducked = False

    def stats(self) -> PipelineStats:
        return PipelineStats(self._frames_in, self._processing_s, self._utterances,
                             self._resets)

    def _is_complete(self) -> bool:
        return self.vocab.is_complete_command(self.recognizer.partial())

    def run(self, source: AudioSource, publisher: Publisher) -> int:
        """Publish an event per utterance until the source ends; returns the event count."""
        n = 0
        for event in self.process(source.frames()):
            publisher.publish(event)
            n += 1
        return n

    def _frames_of_160(self, frames: Iterable[np.ndarray]) -> Iterator[np.ndarray]:
        """Any chunking of mono int16 audio -> 10 ms frames (the denoiser pairs its raw and
        denoised streams frame by frame, so it must only ever see whole 10 ms frames)."""
        carry = np.zeros(0, dtype=np.int16)
        refused = 0
        for frame in frames:
            samples = np.asarray(frame, dtype=np.int16)
            if samples.ndim > 1 and samples.shape[-1] != 1:
                refused += 1
                if refused == 1:
                    log.warning("speech: refusing audio frames of shape %s (mono expected); "
                                "dropping them", samples.shape)
                continue
            samples = samples.reshape(-1)
            if samples.size == 0:
                continue
            carry = np.concatenate((carry, samples)) if carry.size else samples
            whole = carry.size - carry.size % FRAME_SAMPLES
            for start in range(0, whole, FRAME_SAMPLES):
                yield carry[start:start + FRAME_SAMPLES]
            carry = carry[whole:]
        # A last partial frame (< 10 ms) is dropped: no command ends in it.

    def process(self, frames: Iterable[np.ndarray]) -> Iterator[UtteranceEvent]:
        for frame in self._frames_of_160(frames):
            t0 = _cpu_clock()
            self._frames_in += 1
            events = []
            for den in self.denoiser.process(frame):
                events += self._after_denoise(den)
            if self.own_sound is not None:
                self._track_own_sound()
            self._processing_s += _cpu_clock() - t0
            yield from events
        t0 = _cpu_clock()
        events = [self._finish_utterance(out.speech_end_frame, out.reason, t0)
                  for out in self.endpointer.flush() if out.event is EndpointEvent.END]
        self._unduck()
        self._processing_s += _cpu_clock() - t0
        yield from events

    def _track_own_sound(self) -> None:
        """Note the frames during which the appliance sounds, and cut its prompt when the
        wearer says the wake word over it."""
        assert self.own_sound is not None
        frame = self._frames_in - 1
        if not self.own_sound.sounding():
            return
        if self._sounding_until_frame < frame - 1:
            self._sounding_since_frame = frame
        self._sounding_until_frame = frame
        if (self.endpointer.in_utterance and not self._wake_cut
                and frame % WAKE_CHECK_FRAMES == 0
                and self.gate.wake[0] in (w.lower() for w in self.recognizer.partial())):
            self._wake_cut = True
            if self.own_sound.cut():
                log.info("speech: wake word over a prompt: prompt cut short")

    def _unduck(self) -> None:
        if self._ducked and self.own_sound is not None:
            self.own_sound.duck(False)
        self._ducked = False

    def _means_stop(self, command_text: str) -> bool:
        return bool(self.intent_parser.parse(command_text).intent == "stop")

    def _overlaps_own_sound(self, first_frame: int, last_frame: int) -> bool:
        return (self._sounding_until_frame >= first_frame
                and self._sounding_since_frame <= last_frame)

    def _after_denoise(self, den: DenoisedFrame) -> list[UtteranceEvent]:
        if (self.config.denoise.reset_on_noise_change and not self.endpointer.in_utterance
                and self.noise_change.update(den.raw, den.speech_prob)):
            # A new acoustic environment: start RNNoise from scratch rather than wait for it
            # to unlearn the old one (the paper's missed wake words after a room change).
            self.denoiser.reset_network()
            self._resets += 1
        events = []
        # Levels are measured on the microphone signal: "the wearer is louder than the
        # background" is a statement about the sound at the headset, and RNNoise's output
        # (background removed in pauses, and the resamplers' start-up zeros, which pinned the
        # floor at 0 dB for the first second) is not a measurement of the background.
        score = self.level_gate.score(den.raw, den.speech_prob,
                                      track_floor=not self.endpointer.in_utterance)
        # Both streams travel through the endpointer (row 0 denoised, row 1 raw); which one
        # the recogniser hears is chosen per utterance (see ``_choose_stream``).
        pair = np.stack((den.samples, den.raw))
        if self.own_sound is not None and self.own_sound.sounding():
            echo = self.echo_gate.factor(frame_level_db(den.raw),
                                         self.own_sound.reference_db(),
                                         self.endpointer.in_utterance,
                                         self.level_gate.floor_db)
            score *= echo
            if echo < 1.0 and not self.endpointer.in_utterance:
                # Echo suppression before the wearer speaks: a frame that is the appliance's
                # own prompt is not heard. The preroll before the wearer's first word was
                # such frames, and the grammar decoder, anchored at the utterance start, lost
                # the command behind them. Inside an utterance nothing is attenuated: the
                # wearer's soft sounds would go with the prompt's. (Restoring the last 150 ms
                # before the opening, for a soft first consonant, brought prompt back in
                # front of "robot" and lost 8 of 8 commands.)
                gain = SUPPRESSED_GAIN + (1.0 - SUPPRESSED_GAIN) * echo
                pair = np.rint(pair * gain).astype(np.int16)
        for out in self.endpointer.push(pair, score):
            if out.event is EndpointEvent.START:
                self._utt_start_frame = self.endpointer.frame_index - len(out.frames) + 1
                self._wake_cut = False
                self.recognizer.start()
                self._stream = None
                self._pending = list(out.frames)
                self._pending_needed = len(out.frames) + SNR_WINDOW_FRAMES
                self._utt_floor_db = self._background_db(out.frames)
                if self.own_sound is not None and self.own_sound.sounding():
                    # The wearer talks over a prompt: it goes on 20 dB quieter, so what
                    # follows "robot" is not decoded against it; cut if the wake word comes.
                    self.own_sound.duck(True)
                    self._ducked = True
                self._maybe_choose_stream()
            elif out.event is EndpointEvent.AUDIO:
                if self._stream is None:
                    self._pending += out.frames
                    self._maybe_choose_stream()
                else:
                    for f in out.frames:
                        self._feed(f)
            elif out.event is EndpointEvent.END:
                events.append(self._finish_utterance(out.speech_end_frame, out.reason,
                                                     _cpu_clock()))
                self._unduck()
            elif out.event is EndpointEvent.DISCARD:
                self._unduck()
                self._pending = []
                self._stream = None
                self.recognizer.finish()
        return events

    def _background_db(self, preroll: list[np.ndarray]) -> float:
        """The background level just before this utterance: the gate's floor, or the median
        level of the preroll before the onset if that is higher. The floor follows a louder
        room only within its window, so right after walking into fan noise it still says
        "quiet", and the utterance would look clean (the noise-step case of the benchmark).
        """
        before_onset = preroll[: -self.config.endpoint.start_frames]
        if not before_onset:
            return self.level_gate.floor_db
        recent = float(np.median([frame_level_db(f[RAW]) for f in before_onset]))
        return max(self.level_gate.floor_db, recent)

    def _maybe_choose_stream(self, now: bool = False) -> None:
        if self._stream is None and (now or len(self._pending) >= self._pending_needed):
            # The loudest 10 ms of the utterance's start, on the microphone signal: it decides
            # both which stream is heard and the gain it is heard at.
            peak_db = max((frame_level_db(f[RAW]) for f in self._pending), default=None)
            self._stream = self._choose_stream(peak_db, self._utt_floor_db)
            self._gain_db = self._utterance_gain_db(peak_db)
            for f in self._pending:
                self._feed(f)
            self._pending = []

    def _feed(self, pair: np.ndarray) -> None:
        frame = pair[self._stream]
        if self._gain_db > 0:
            # Amplifying, and the utterance got louder than its start (it opened on a step
            # into fan noise and the command came later): never push a frame above the
            # reference, which clipped commands that had been heard correctly unamplified.
            cfg = self.config
            level_db = frame_level_db(pair[RAW])
            if level_db + self._gain_db > (cfg.recognizer_level_db
                                           + cfg.recognizer_level_tolerance_db):
                self._gain_db = max(0.0, cfg.recognizer_level_db - level_db)
        if self._gain_db != 0.0:
            gain = 10.0 ** (self._gain_db / 20.0)
            frame = to_pcm16(frame * gain)
        self.recognizer.feed(frame)

    def _utterance_gain_db(self, peak_db: float | None) -> float:
        """One gain for the whole utterance, so the recogniser hears every speaker at the
        level of its own reference (the evaluation set's -6 dBFS peaks).

        PocketSphinx's features include log energy, and its channel estimate starts each
        stream from the training data's mean: the same clean commands 20 dB quieter had
        IER 20 % instead of 12 % (and two false activations), 30 dB quieter 45 %, 6 dB
        louder 19 %. A headset's gain, the speaker's voice and the distance to the mouth
        all move the level by that much. The gain is fixed from the loudest 10 ms of the
        utterance's first ``SNR_WINDOW_S`` (the frames that wait for the stream choice
        anyway), so it adds no delay and does not pump within words; it scales speech and
        background alike, so the SNR is unchanged.

        ``peak_db`` is measured on the microphone signal, whichever stream is heard:
        RNNoise's output is near silence wherever it judged the sound to be noise (an
        utterance opened by a step into fan noise measured 30 dB too quiet on it, and its
        command was then amplified into clipping).
        """
        target = self.config.recognizer_level_db
        if target <= 0 or peak_db is None:
            return 0.0
        if abs(target - peak_db) <= self.config.recognizer_level_tolerance_db:
            return 0.0  # in range: small gains only moved decisions at random (docs)
        limit = self.config.recognizer_max_gain_db
        return float(min(limit, max(-limit, target - peak_db)))

    def _choose_stream(self, peak_db: float | None, floor_db: float) -> int:
        """Row of the (denoised, raw) pair the recogniser hears for this utterance.

        RNNoise's output costs accuracy on clean speech (its artefacts: tuning voices 26.9 %
        vs 12.0 % IER clean) and gains it in noise (5 dB: 70 % vs 86 %). Which case an
        utterance is in is measured, not configured: the loudest 10 ms of its first
        ``SNR_WINDOW_S`` against the background level measured before it. The frames wait (a few
        milliseconds of decoding to catch up, mid-utterance, not after its end).
        """
        dn = self.config.denoise
        if not dn.enabled or self.hears_raw_audio:
            return RAW
        if self.own_sound is not None and self._sounding_until_frame >= self._utt_start_frame:
            # The background is the appliance's own voice: RNNoise keeps speech, so it does
            # not remove a prompt, and its artefacts cost the wearer's words (measured:
            # "robot stop" over a prompt 20 dB down was lost when denoised, heard when raw).
            return RAW
        if dn.raw_min_snr_db <= 0 or peak_db is None:
            return DENOISED
        return RAW if peak_db - floor_db >= dn.raw_min_snr_db else DENOISED

    def _finish_utterance(self, speech_end_frame: int, reason: str, t0: float
                          ) -> UtteranceEvent:
        self._maybe_choose_stream(now=True)
        # Frames after the last speech frame were fed to the recogniser as the hangover: a
        # measured pause. Cut by the length limit or the stream's end, the end is speech.
        pause_s = ((self.endpointer.frame_index - speech_end_frame) * FRAME_DURATION_S
                   if reason == "silence" else 0.0)
        transcript = self.recognizer.finish(trailing_pause_s=max(pause_s, 0.0))
        decided_at_s = self._frames_in * FRAME_DURATION_S
        audio_end_s = (speech_end_frame + 1) * FRAME_DURATION_S
        own_sound = self.own_sound is not None and self._overlaps_own_sound(
            self._utt_start_frame, self._frames_in - 1)
        decision = self.gate.decide(transcript, decided_at_s, own_sound=own_sound,
                                    is_stop=self._means_stop)
        intent = None
        nlu_prob = 0.0
        nlu_engine = ""
        why = decision.reason
        word_conf = min((w.confidence for w in decision.command_words), default=0.0)
        if decision.passed:
            result = self.intent_parser.parse(decision.command_text)
            nlu_engine = result.engine
            nlu_prob = float(result.probability)
            intent = result.intent
            if intent is None:
                why = "nlu_none"
        if reason == "max_length" and intent is not None:
            # An utterance cut at the length limit may be missing its end ("robot stop ...
            # walking"): refuse rather than act on a fragment.
            intent, why = None, "max_length"
        confidence = min(word_conf, nlu_prob) if intent is not None else 0.0
        # An engine that decoded at the pause, before the endpointer closed the utterance
        # (engine_whisper), did that work while the stream waited: it counts as finalisation.
        finalize_ms = ((_cpu_clock() - t0) * 1000.0
                       + float(getattr(self.recognizer, "deferred_ms", 0.0)))
        self._utterances += 1
        return UtteranceEvent(
            text=transcript.text,
            intent=intent,
            confidence=round(confidence, 4),
            engine=self.recognizer.engine,
            timings=Timings(
                audio_start_s=round(self._utt_start_frame * FRAME_DURATION_S, 3),
                audio_end_s=round(audio_end_s, 3),
                decided_at_s=round(decided_at_s, 3),
                finalize_ms=round(finalize_ms, 2),
                latency_ms=round((decided_at_s - audio_end_s) * 1000.0 + finalize_ms, 1),
            ),
            command_text=decision.command_text,
            wake_word=decision.woke,
            reason=why,
            nlu_engine=nlu_engine,
            word_confidences={f"{i}:{w.text}": round(w.confidence, 3)
                              for i, w in enumerate(transcript.words)},
            heard="raw" if self._stream == RAW else "denoised",
        )
