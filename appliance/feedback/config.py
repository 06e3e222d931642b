"""The ``[feedback]`` table of ``config/exovoice.toml``: sound on/off, volume, language, the
headset output and the socket outcomes arrive on. Validated with the phrase list it names, so
``exovoice check-config`` refuses a prompt list with an unknown outcome before anything runs.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from appliance.feedback.prompt_list import PromptLanguage, default_prompts_path, load_prompt_list
from appliance.settings import ConfigError, Section, load_toml

SHIPPED_CONFIG_PATH = Path(__file__).resolve().parents[2] / "config" / "exovoice.toml"


@dataclass(frozen=True)
class FeedbackConfig:
    enabled: bool = True
    #: A table of the prompt list; its rendered WAVs live in prompts/<language>/.
    language: str = "en"
    #: Prompt level relative to the rendered files (which peak at -3 dBFS).
    volume_db: float = -6.0
    #: Substring of the headset's PortAudio output name; "" = the same name as
    #: ``speech.input_device`` (one USB headset is both), or the default output.
    output_device: str = ""
    #: The voice process binds it; the motion process sends outcomes to it.
    socket_path: Path = Path("/run/exovoice/feedback.sock")
    #: The phrase list; None = the shipped ``config/prompts.toml``.
    prompts_path: Path | None = None
    #: The rendered prompts; None = the ones shipped in the package.
    prompts_dir: Path | None = None
    #: After a prompt's last sample, its sound (output latency, echo) may still reach the
    #: microphone for this long: the recogniser treats it as the appliance's own sound.
    echo_tail_s: float = 0.3


def parse_feedback_table(table: Any, source: str | None = None) -> FeedbackConfig:
    """Validate ``[feedback]`` on its own (the phrase list is checked by the loader below)."""
    s = Section(table, "feedback", source)
    d = FeedbackConfig()
    base = Path(source).resolve().parent if source else None

    def path(name: str) -> Path | None:
        raw = s.string(name, "")
        if not raw:
            return None
        p = Path(raw).expanduser()
        return p if p.is_absolute() or base is None else base / p

    socket_path = Path(s.string("socket_path", str(d.socket_path)))
    if not socket_path.is_absolute():
        raise s.error("socket_path", "must be an absolute path")
    if len(str(socket_path).encode()) > 107:
        raise s.error("socket_path", "longer than a Unix socket address allows (107 bytes)")
    cfg = FeedbackConfig(
        enabled=s.boolean("enabled", d.enabled),
        language=s.string("language", d.language),
        volume_db=s.number("volume_db", d.volume_db, min_value=-40.0, max_value=0.0),
        output_device=s.string("output_device", d.output_device),
        socket_path=socket_path,
        prompts_path=path("prompts_path"),
        prompts_dir=path("prompts_dir"),
        echo_tail_s=s.number("echo_tail_s", d.echo_tail_s, min_value=0.0, max_value=2.0),
    )
    s.reject_unknown()
    return cfg


def load_feedback_table(path: str | Path | None = None) -> FeedbackConfig:
    """``[feedback]`` alone: what the motion process needs (the socket, on/off). The phrase
    list is the voice process's business, and a bad one must not keep the loop from starting
    (check-config refuses it at boot before either process runs)."""
    p = Path(path) if path is not None else SHIPPED_CONFIG_PATH
    return parse_feedback_table(load_toml(p).get("feedback"), str(p))


def load_feedback_config(path: str | Path | None = None
                         ) -> tuple[FeedbackConfig, PromptLanguage]:
    """``[feedback]`` of a config file (None: the shipped one) and its language's phrases."""
    p = Path(path) if path is not None else SHIPPED_CONFIG_PATH
    data = load_toml(p)
    cfg = parse_feedback_table(data.get("feedback"), str(p))
    speech = data.get("speech")
    wake = speech.get("wake_word", "robot") if isinstance(speech, dict) else "robot"
    prompts = load_prompt_list(cfg.prompts_path or default_prompts_path(),
                               wake if isinstance(wake, str) else "robot")
    return cfg, prompts.language(cfg.language)


def check_feedback_config(path: str | Path) -> FeedbackConfig:
    """check-config's validator (whole file: the phrase list is found relative to it)."""
    cfg, _ = load_feedback_config(path)
    return cfg


__all__ = ["ConfigError", "FeedbackConfig", "check_feedback_config", "load_feedback_config",
           "load_feedback_table", "parse_feedback_table"]
