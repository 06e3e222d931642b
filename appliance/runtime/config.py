"""The ``[runtime]`` table of ``config/exovoice.toml``: the intent socket, the voice heartbeat,
the loop's real-time settings and the run log.

Parsed into a frozen dataclass at start-up so a bad value is refused with its dotted key before
the motion loop ever runs, never half-way through a walk.
"""

from __future__ import annotations

import dataclasses
import grp
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from appliance.settings import ConfigError, Section, load_toml

#: The shipped configuration file, next to the package in a checkout or an install.
SHIPPED_CONFIG_PATH = Path(__file__).resolve().parents[2] / "config" / "exovoice.toml"


@dataclass(frozen=True)
class RuntimeConfig:
    """Validated runtime settings. Times are seconds, sizes bytes."""

    socket_path: Path = Path("/run/exovoice/intent.sock")
    #: Group allowed to write to the socket (the voice process's group); "" = our own group.
    socket_group: str = ""
    #: Largest datagram accepted; anything longer is refused unread.
    max_message_bytes: int = 512
    #: An intent older than this (sender's CLOCK_MONOTONIC stamp) is refused as stale: a
    #: "walk" that sat in a buffer must not start a walk later.
    max_intent_age_s: float = 1.0
    #: Intents below this recogniser confidence are refused (the speech pipeline has its own
    #: threshold; this one is the motion side's, 0 = trust the sender's decision).
    min_intent_confidence: float = 0.0
    #: Voice process sends a heartbeat this often ...
    heartbeat_period_s: float = 0.5
    #: ... and silence longer than this while walking makes the exoskeleton stop to standing.
    heartbeat_timeout_s: float = 2.0
    #: Refuse "walk" while no voice heartbeat is live: the wearer could not say "stop".
    walk_requires_voice_heartbeat: bool = True
    #: Status feedback missing for longer than this -> protective stop and fault (issue: 30 ms).
    feedback_timeout_s: float = 0.03
    #: While the bus is down, try to reopen it this often.
    bus_retry_period_s: float = 1.0
    #: SCHED_FIFO priority of the loop thread (1-99) when permitted.
    realtime_priority: int = 50
    #: Lock the process's memory (mlockall) when permitted, so a page fault cannot stall a tick.
    lock_memory: bool = True
    #: Collect young garbage every this many ticks, after the tick's frame is on the bus.
    gc_every_ticks: int = 100
    run_log_path: Path = Path("/var/log/exovoice/run.log")
    run_log_max_bytes: int = 20_000_000
    run_log_backups: int = 5
    #: The run log is flushed to the file at least this often (power cut loses at most this).
    run_log_flush_period_s: float = 1.0

    def with_overrides(self, **changes: Any) -> RuntimeConfig:
        return dataclasses.replace(self, **changes)


def parse_runtime_config(table: Any, source: str | None = None) -> RuntimeConfig:
    """Validate a ``[runtime]`` table (None or missing keys give the defaults)."""
    s = Section(table, "runtime", source)
    d = RuntimeConfig()
    socket_path = Path(s.string("socket_path", str(d.socket_path)))
    if not socket_path.is_absolute():
        raise s.error("socket_path", "must be an absolute path")
    if len(str(socket_path).encode()) > 107:
        raise s.error("socket_path", "longer than a Unix socket address allows (107 bytes)")
    group = s.string("socket_group", d.socket_group)
    if group:
        try:
            grp.getgrnam(group)
        except KeyError:
            raise s.error("socket_group", f"no such group {group!r} on this system") from None
    cfg = RuntimeConfig(
        socket_path=socket_path,
        socket_group=group,
        max_message_bytes=s.integer("max_message_bytes", d.max_message_bytes, min_value=128,
                                    max_value=4096),
        max_intent_age_s=s.number("max_intent_age_s", d.max_intent_age_s, min_value=0.05,
                                  max_value=10.0),
        min_intent_confidence=s.number("min_intent_confidence", d.min_intent_confidence,
                                       min_value=0.0, max_value=1.0),
        heartbeat_period_s=s.number("heartbeat_period_s", d.heartbeat_period_s, min_value=0.05,
                                    max_value=5.0),
        heartbeat_timeout_s=s.number("heartbeat_timeout_s", d.heartbeat_timeout_s,
                                     min_value=0.2, max_value=30.0),
        walk_requires_voice_heartbeat=s.boolean("walk_requires_voice_heartbeat",
                                                d.walk_requires_voice_heartbeat),
        feedback_timeout_s=s.number("feedback_timeout_s", d.feedback_timeout_s, min_value=0.015,
                                    max_value=0.1),
        bus_retry_period_s=s.number("bus_retry_period_s", d.bus_retry_period_s, min_value=0.1,
                                    max_value=10.0),
        realtime_priority=s.integer("realtime_priority", d.realtime_priority, min_value=1,
                                    max_value=99),
        lock_memory=s.boolean("lock_memory", d.lock_memory),
        gc_every_ticks=s.integer("gc_every_ticks", d.gc_every_ticks, min_value=1,
                                 max_value=10_000),
        run_log_path=Path(s.string("run_log_path", str(d.run_log_path))),
        run_log_max_bytes=s.integer("run_log_max_bytes", d.run_log_max_bytes,
                                    min_value=100_000),
        run_log_backups=s.integer("run_log_backups", d.run_log_backups, min_value=1,
                                  max_value=100),
        run_log_flush_period_s=s.number("run_log_flush_period_s", d.run_log_flush_period_s,
                                        min_value=0.05, max_value=1.0),
    )
    if cfg.heartbeat_timeout_s < 2 * cfg.heartbeat_period_s:
        raise s.error("heartbeat_timeout_s",
                      "must be at least twice runtime.heartbeat_period_s (one lost heartbeat "
                      "must not stop a walk)")
    s.reject_unknown()
    return cfg


def load_config_file(path: str | Path | None) -> tuple[dict[str, Any], str]:
    """The whole appliance config as a dict (None = the shipped file) and its name."""
    p = Path(path) if path is not None else SHIPPED_CONFIG_PATH
    return load_toml(p), str(p)


def load_runtime_config(path: str | Path | None = None) -> RuntimeConfig:
    data, source = load_config_file(path)
    return parse_runtime_config(data.get("runtime"), source)


__all__ = [
    "SHIPPED_CONFIG_PATH",
    "ConfigError",
    "RuntimeConfig",
    "load_config_file",
    "load_runtime_config",
    "parse_runtime_config",
]
