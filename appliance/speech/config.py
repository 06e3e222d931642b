"""The ``[speech]`` table of ``config/exovoice.toml``, validated into a frozen dataclass.

Relative paths (intents file, models directory) are resolved against the config file's own
folder, so a config on the SD card's boot partition can point at files next to it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from appliance.settings import ConfigError, Section, load_toml
from appliance.speech.endpoint import EndpointConfig
from appliance.speech.engines import ENGINES
from appliance.speech.recognizer import PocketsphinxSettings

SHIPPED_CONFIG_PATH = Path(__file__).resolve().parents[2] / "config" / "exovoice.toml"
NLU_ENGINES = ("builtin", "snips")


@dataclass(frozen=True)
class DenoiseConfig:
    #: Feed the recogniser the denoised audio (true) or the raw audio (false); the endpointer
    #: uses RNNoise's speech probability either way.
    enabled: bool = True
    #: With ``enabled``: an utterance whose loudest 10 ms (of its first 0.2 s) is this far
    #: (dB) above the background measured before it is recognised from the raw audio, where
    #: RNNoise's artefacts cost more than the noise it removes. 0: always the denoised audio.
    #: 40 lies in the gap of the tuning set between 20 dB SNR mixtures (estimates <= 30 dB,
    #: denoising helps) and clean speech (>= 50 dB, raw is better).
    raw_min_snr_db: float = 40.0
    #: Restart RNNoise when the background level jumps (quiet room -> fan), see denoise docs.
    reset_on_noise_change: bool = False
    noise_change_db: float = 10.0


@dataclass(frozen=True)
class SpeechConfig:
    engine: str = "whisper"
    wake_word: str = "robot"
    #: After an utterance that is only the wake word, the next one within this time is taken
    #: as the command ("robot ... stop"). 0 disables.
    wake_window_s: float = 3.0
    #: Minimum recogniser confidence of the wake word and of every command word.
    min_word_confidence: float = 0.1
    #: Longest command phrase (words) the decoder's grammar contains; 0 = all of them.
    grammar_max_words: int = 2
    intents_path: Path | None = None  # None: the shipped intents file
    nlu_engine: str = "builtin"
    nlu_threshold: float | None = None  # None: the NLU's own default
    models_dir: Path = Path("/var/lib/exovoice/models")
    vosk_model: str = "vosk-model-small-en-us-0.15"
    #: The embedding engine's command model folder; None: the one shipped in the package.
    command_model_dir: Path | None = None
    #: The whisper engine's model folder; None: the int8 copy, else the wheel's float file.
    #: Either way its files must match the pins in whisper_model.py.
    whisper_model_dir: Path | None = None
    #: Other voices' takes as the whisper engine's second opinion for an utterance it wrote
    #: without a command (voice_bank.py: over a sure text only under a stricter rule), after
    #: a wearer's own takes when a profile is active.
    #: False: Whisper (and a wearer's takes) alone.
    whisper_voice_bank: bool = True
    #: The wake word told from names like it by Whisper's encoder states around its end
    #: (wake_name_check.py) before a command other than stop is taken from a text that
    #: begins with it. False: the text's own checks alone.
    whisper_name_check: bool = True
    #: Where nothing else gave a command after a said wake word, every intent's phrase that
    #: sounds nearest to the text scored against the audio without the prompt, and the
    #: clearly likeliest taken (engine_whisper, PHRASE_SCORE_*). False: not scored.
    whisper_phrase_scores: bool = True
    #: CTranslate2's threads for one Whisper decoding (at most the voice process's three of
    #: the Pi's four cores). Two were slower than one here, wall and CPU
    #: (benchmarks/whisper_threads.py, docs/speech.md Known limits); more only when that
    #: benchmark on the Pi says so.
    whisper_threads: int = 1
    input_device: str = ""  # substring of the PortAudio device name; "" = default input
    #: The active wearer's profile (``exovoice enroll``); "" = the generic model.
    wearer: str = ""
    profiles_dir: Path = Path("/var/lib/exovoice/wearers")
    #: Per-utterance gain before the recogniser: the loudest 10 ms of the utterance's start
    #: is brought to this level (dB re 1 LSB^2; 74 = a peak near -6 dBFS). 0: off.
    recognizer_level_db: float = 74.0
    #: Largest gain (dB) it may apply in either direction.
    recognizer_max_gain_db: float = 30.0
    #: Utterances already within this many dB of ``recognizer_level_db`` are left as they are.
    recognizer_level_tolerance_db: float = 4.0
    denoise: DenoiseConfig = field(default_factory=DenoiseConfig)
    endpoint: EndpointConfig = field(default_factory=EndpointConfig)
    pocketsphinx: PocketsphinxSettings = field(default_factory=PocketsphinxSettings)

    def replace(self, **changes: Any) -> SpeechConfig:
        return dataclasses.replace(self, **changes)


def _path(s: Section, name: str, default: Path | None, base: Path | None) -> Path | None:
    raw = s.string(name, "" if default is None else str(default))
    if not raw:
        return None
    p = Path(raw).expanduser()
    return p if p.is_absolute() or base is None else base / p


def _wearer(s: Section) -> str:
    from appliance.speech.wearer_profile import NAME_RE

    name = s.string("wearer", "").strip()
    if name and not NAME_RE.match(name):
        raise s.error("wearer", "a plain identifier (a letter, then up to 31 letters, digits, "
                      "'_' or '-'), or \"\" for the generic model")
    return name


def parse_speech_config(table: Any, source: str | None = None) -> SpeechConfig:
    """Validate a ``[speech]`` table (None or missing keys give the defaults)."""
    s = Section(table, "speech", source)
    d = SpeechConfig()
    base = Path(source).resolve().parent if source else None
    engine = s.string("engine", d.engine, choices=ENGINES)
    wake = s.string("wake_word", d.wake_word).strip().lower()
    if not wake or not all(w.isalpha() for w in wake.split()):
        raise s.error("wake_word", "must be one or more plain words")
    threshold = s.raw("nlu_threshold", None)
    nlu_threshold = None if threshold is None else s.number(
        "nlu_threshold", min_value=0.0, max_value=1.0)

    dn = s.section("denoise")
    dd = DenoiseConfig()
    denoise = DenoiseConfig(
        enabled=dn.boolean("enabled", dd.enabled),
        raw_min_snr_db=dn.number("raw_min_snr_db", dd.raw_min_snr_db, min_value=0.0,
                                 max_value=120.0),
        reset_on_noise_change=dn.boolean("reset_on_noise_change", dd.reset_on_noise_change),
        noise_change_db=dn.number("noise_change_db", dd.noise_change_db, min_value=3.0,
                                  max_value=40.0),
    )
    dn.reject_unknown()

    ep = s.section("endpoint")
    de = EndpointConfig()
    start_threshold = ep.number("start_threshold", de.start_threshold, min_value=0.05,
                                max_value=0.99)
    end_threshold = ep.number("end_threshold", de.end_threshold, min_value=0.01,
                              max_value=0.99)
    if end_threshold > start_threshold:
        raise ep.error("end_threshold", "must not exceed start_threshold")
    complete = ep.number("hangover_complete_s", de.hangover_complete_s, min_value=0.02,
                         max_value=2.0)
    incomplete = ep.number("hangover_incomplete_s", de.hangover_incomplete_s, min_value=0.05,
                           max_value=3.0)
    if incomplete < complete:
        raise ep.error("hangover_incomplete_s", "must be >= hangover_complete_s")
    endpoint = EndpointConfig(
        start_threshold=start_threshold,
        end_threshold=end_threshold,
        start_frames=ep.integer("start_frames", de.start_frames, min_value=1, max_value=50),
        preroll_s=ep.number("preroll_s", de.preroll_s, min_value=0.0, max_value=1.0),
        hangover_complete_s=complete,
        hangover_incomplete_s=incomplete,
        max_utterance_s=ep.number("max_utterance_s", de.max_utterance_s, min_value=1.0,
                                  max_value=15.0),
        min_speech_s=ep.number("min_speech_s", de.min_speech_s, min_value=0.0, max_value=1.0),
        noise_floor_window_s=ep.number("noise_floor_window_s", de.noise_floor_window_s,
                                       min_value=0.3, max_value=5.0),
        noise_floor_margin_db=ep.number("noise_floor_margin_db", de.noise_floor_margin_db,
                                        min_value=0.0, max_value=20.0),
    )
    ep.reject_unknown()

    psec = s.section("pocketsphinx")
    dp = PocketsphinxSettings()
    ps = PocketsphinxSettings(
        beam=psec.number("beam", dp.beam, min_value=1e-80, max_value=1e-5),
        word_beam=psec.number("word_beam", dp.word_beam, min_value=1e-80, max_value=1e-3),
        garbage_weight=psec.number("garbage_weight", dp.garbage_weight, min_value=0.0,
                                   max_value=1.0),
        filler_prob=psec.number("filler_prob", dp.filler_prob, min_value=1e-20, max_value=0.5),
        wake_threshold=psec.number("wake_threshold", dp.wake_threshold, min_value=0.0,
                                   max_value=1.0),
        retry_tail_s=psec.number("retry_tail_s", dp.retry_tail_s, min_value=0.0,
                                 max_value=1.0),
    )
    psec.reject_unknown()

    vosk_model = s.string("vosk_model", d.vosk_model)
    if "/" in vosk_model.strip("/") and not Path(vosk_model).is_absolute():
        raise s.error("vosk_model", "a folder name inside models_dir, or an absolute path")
    cfg = SpeechConfig(
        engine=engine,
        wake_word=wake,
        wake_window_s=s.number("wake_window_s", d.wake_window_s, min_value=0.0,
                               max_value=10.0),
        min_word_confidence=s.number("min_word_confidence", d.min_word_confidence,
                                     min_value=0.0, max_value=1.0),
        grammar_max_words=s.integer("grammar_max_words", d.grammar_max_words, min_value=0,
                                    max_value=10),
        intents_path=_path(s, "intents_path", None, base),
        nlu_engine=s.string("nlu_engine", d.nlu_engine, choices=NLU_ENGINES),
        nlu_threshold=nlu_threshold,
        models_dir=_path(s, "models_dir", d.models_dir, base) or d.models_dir,
        vosk_model=vosk_model,
        command_model_dir=_path(s, "command_model_dir", None, base),
        whisper_model_dir=_path(s, "whisper_model_dir", None, base),
        whisper_voice_bank=s.boolean("whisper_voice_bank", d.whisper_voice_bank),
        whisper_name_check=s.boolean("whisper_name_check", d.whisper_name_check),
        whisper_phrase_scores=s.boolean("whisper_phrase_scores", d.whisper_phrase_scores),
        whisper_threads=s.integer("whisper_threads", d.whisper_threads, min_value=1,
                                  max_value=3),
        input_device=s.string("input_device", d.input_device),
        wearer=_wearer(s),
        profiles_dir=_path(s, "profiles_dir", d.profiles_dir, base) or d.profiles_dir,
        recognizer_level_db=s.number("recognizer_level_db", d.recognizer_level_db,
                                     min_value=0.0, max_value=90.0),
        recognizer_max_gain_db=s.number("recognizer_max_gain_db", d.recognizer_max_gain_db,
                                        min_value=0.0, max_value=40.0),
        recognizer_level_tolerance_db=s.number(
            "recognizer_level_tolerance_db", d.recognizer_level_tolerance_db, min_value=0.0,
            max_value=20.0),
        denoise=denoise,
        endpoint=endpoint,
        pocketsphinx=ps,
    )
    s.reject_unknown()
    return cfg


def load_speech_config(path: str | Path | None = None) -> SpeechConfig:
    """The ``[speech]`` table of a config file (None: the shipped ``config/exovoice.toml``)."""
    p = Path(path) if path is not None else SHIPPED_CONFIG_PATH
    if path is None and not p.is_file():
        return SpeechConfig()
    data = load_toml(p)
    if not isinstance(data, dict):
        raise ConfigError("speech", "config file is not a table", str(p))
    return parse_speech_config(data.get("speech"), str(p))
