"""Subcommands of the running appliance: ``motion``, ``voice``, ``demo``, ``send``, ``reset``
and ``plot``. Heavy imports (python-can, gpiozero, matplotlib, the speech engines) happen
inside the handlers so ``exovoice --help`` stays fast."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from appliance.runtime.intent_protocol import KNOWN_INTENTS


def _socket_path(args: argparse.Namespace) -> Path:
    if args.socket:
        return Path(args.socket)
    from appliance.runtime.config import load_runtime_config

    return load_runtime_config(args.config).socket_path


def _send(args: argparse.Namespace, kind: str) -> int:
    from appliance.cli import CommandError
    from appliance.runtime.intent_socket import IntentSender, describe_send_error

    path = _socket_path(args)
    with IntentSender(path, source=args.source) as sender:
        try:
            if kind == "intent":
                msg = sender.send_intent(args.intent, confidence=1.0)
            else:
                msg = sender.send_control(kind)
        except OSError as exc:
            raise CommandError(describe_send_error(path, exc)) from None
    what = msg.intent if kind == "intent" else kind
    print(f"sent {what} to {path} (the motion process logs whether it was accepted)")
    return 0


def cmd_send(args: argparse.Namespace) -> int:
    return _send(args, "intent")


def cmd_reset(args: argparse.Namespace) -> int:
    return _send(args, "reset")


def _add_socket_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--socket", metavar="PATH", help="intent socket (default: runtime.socket_path)")
    p.add_argument("--config", metavar="FILE", help="appliance config (default: shipped)")
    p.add_argument("--source", default="caregiver", help="sender name in the message")


def register(sub: Any) -> None:
    p = sub.add_parser("send", help="send one intent to the motion process",
                       description="Send one intent over the intent socket (tests, a caregiver).")
    p.add_argument("intent", choices=sorted(KNOWN_INTENTS), metavar="INTENT",
                   help="one of: " + ", ".join(sorted(KNOWN_INTENTS)))
    _add_socket_options(p)
    p.set_defaults(func=cmd_send)

    p = sub.add_parser("reset", help="clear a latched fault or e-stop (never starts motion)",
                       description="Ask the motion process to clear a latched fault or e-stop. "
                       "It re-reads the posture and holds it; it never starts a motion.")
    _add_socket_options(p)
    p.set_defaults(func=cmd_reset)
    register_runtime(sub)
    register_voice(sub)
    register_demo(sub)


def cmd_motion(args: argparse.Namespace) -> int:
    import os
    import signal
    import threading

    # Before numpy loads: one BLAS thread (the loop does 6-element arithmetic) and small
    # thread stacks, so the locked memory of this process stays small.
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    threading.stack_size(512 * 1024)

    from appliance.can.h3_driver import StartupError
    from appliance.cli import CommandError
    from appliance.panel.pin_factory import PanelUnavailable
    from appliance.runtime.assembly import AppConfig, build_motion_runtime, wait_for_bus
    from appliance.runtime.intent_socket import SocketSetupError
    from appliance.runtime.sd_notify import SystemdNotifier

    config = AppConfig.load(args.config)
    notifier = SystemdNotifier()
    stop_waiting = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop_waiting.set())
    signal.signal(signal.SIGINT, lambda *_: stop_waiting.set())
    bus = wait_for_bus(args.interface or config.can.interface,
                       args.channel or config.can.channel, config.runtime.bus_retry_period_s,
                       notifier, stop_waiting)
    if bus is None:
        return 0
    try:
        runtime = build_motion_runtime(
            config, interface=args.interface, channel=args.channel,
            socket_path=Path(args.socket) if args.socket else None,
            run_log_path=Path(args.run_log) if args.run_log else None,
            use_gpio=False if args.no_gpio else None, notifier=notifier, bus=bus)
    except (SocketSetupError, PanelUnavailable) as exc:
        raise CommandError(str(exc)) from None
    except (OSError, ImportError) as exc:  # CAN interface missing
        raise CommandError(f"cannot open the hardware: {exc}") from None
    except StartupError as exc:
        raise CommandError(str(exc)) from None

    def on_signal(signum: int, _frame: object) -> None:
        runtime.process.stop()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    with runtime:
        runtime.process.run()  # in the main thread: it is the real-time loop
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from appliance.cli import CommandError
    from appliance.runtime.run_log import plot_run_log

    paths = [Path(p) for p in args.run_logs]
    for p in paths:
        if not p.is_file():
            raise CommandError(f"{p}: no such run log")
    out = Path(args.out) if args.out else paths[-1].with_suffix(".png")
    try:
        data = plot_run_log(paths, out, title=args.title or paths[-1].name)
    except (ValueError, OSError) as exc:
        raise CommandError(f"{paths[-1]}: {exc}") from None
    print(f"wrote {out} ({data.t_s.size} ticks, {len(data.events)} events)")
    return 0


def register_runtime(sub: Any) -> None:
    p = sub.add_parser("motion", help="run the 100 Hz motion process (the H3 control loop)",
                       description="Run the motion process: intents from the socket, e-stop "
                       "and LEDs on GPIO, the H3 on CAN. Starts holding the measured posture.")
    p.add_argument("--config", metavar="FILE", help="appliance config (default: shipped)")
    p.add_argument("--channel", help="CAN channel (default: can.channel)")
    p.add_argument("--interface", choices=("socketcan", "virtual"),
                   help="python-can interface (default: can.interface)")
    p.add_argument("--socket", metavar="PATH", help="intent socket (default: runtime.socket_path)")
    p.add_argument("--run-log", metavar="FILE", help="run log (default: runtime.run_log_path)")
    p.add_argument("--no-gpio", action="store_true",
                   help="run without the GPIO panel (no e-stop button: development only)")
    p.set_defaults(func=cmd_motion)

    p = sub.add_parser("plot", help="draw the angles of a run log (paper-style figure)")
    p.add_argument("run_logs", nargs="+", metavar="RUN.log",
                   help="run log file(s), oldest first (rotated .N files included)")
    p.add_argument("--out", metavar="PNG", help="output image (default: RUN.png)")
    p.add_argument("--title", help="figure title")
    p.set_defaults(func=cmd_plot)


def cmd_voice(args: argparse.Namespace) -> int:
    from appliance.cli import CommandError
    from appliance.feedback.voice_feedback import open_headset_feedback
    from appliance.runtime.config import load_runtime_config
    from appliance.runtime.voice_process import VoiceProcess
    from appliance.speech.pipeline import SpeechPipeline
    from appliance.speech.recognizer import EngineUnavailable

    rt = load_runtime_config(args.config)
    socket_path = Path(args.socket) if args.socket else rt.socket_path
    try:
        pipeline = SpeechPipeline.from_config(args.config)
    except EngineUnavailable as exc:
        raise CommandError(str(exc)) from None
    feedback = None if args.no_feedback else open_headset_feedback(
        args.config, output="clocked" if args.prompts_out else "device",
        input_device=pipeline.config.input_device,
        socket_path=Path(args.feedback_socket) if args.feedback_socket else None,
        socket_group=rt.socket_group)
    voice = VoiceProcess(pipeline, socket_path, rt.heartbeat_period_s, feedback).start()
    try:
        if args.wav_stdin:
            # One WAV path per input line, one JSON line per heard utterance, then an empty
            # JSON object: the demo drives a separate voice process this way, command by
            # command (a separate process, so recognition never shares the loop's GIL).
            import json
            import sys

            for line in sys.stdin:
                path = Path(line.strip())
                utterances = voice.hear_file(path) if path.is_file() else []
                for h in utterances:
                    print(json.dumps({"audio": h.audio, "text": h.text, "intent": h.intent,
                                      "confidence": h.confidence, "reason": h.reason,
                                      "sent": h.sent}), flush=True)
                print("{}", flush=True)
        elif args.wav:
            for path in args.wav:
                if not Path(path).is_file():
                    raise CommandError(f"{path}: no such WAV file")
            for heard in voice.hear_files([Path(p) for p in args.wav]):
                result = f"sent {heard.intent}" if heard.sent else (
                    f"no command ({heard.reason or 'not sent'})")
                print(f"{heard.audio}: heard {heard.text!r} -> {result}")
        else:
            from appliance.speech.microphone import MicrophoneSource

            voice.listen(MicrophoneSource(pipeline.config.input_device))
    finally:
        voice.close()
        if args.prompts_out and feedback is not None:
            from appliance.feedback.session_record import write_session_prompts

            write_session_prompts(feedback, Path(args.prompts_out))
    return 0


def register_voice(sub: Any) -> None:
    p = sub.add_parser("voice", help="run the voice process (speech -> intents on the socket)",
                       description="Recognise commands (microphone, or WAV files) and send "
                       "them with periodic heartbeats to the motion process.")
    p.add_argument("--config", metavar="FILE", help="appliance config (default: shipped)")
    p.add_argument("--socket", metavar="PATH", help="intent socket (default: runtime.socket_path)")
    p.add_argument("--wav", nargs="+", metavar="FILE", help="WAV files instead of the microphone")
    p.add_argument("--wav-stdin", action="store_true",
                   help="read WAV paths from stdin, one per line (the demo's driver)")
    p.add_argument("--no-feedback", action="store_true",
                   help="no earcons or spoken confirmations (the LEDs still show decisions)")
    p.add_argument("--feedback-socket", metavar="PATH",
                   help="outcomes from the motion process (default: feedback.socket_path)")
    p.add_argument("--prompts-out", metavar="WAV",
                   help="no audio device: write what would have played to this WAV, and its "
                   "list next to it (.json)")
    p.set_defaults(func=cmd_voice)


def cmd_demo(args: argparse.Namespace) -> int:
    from appliance.runtime.demo import run_demo

    return run_demo(Path(args.out))


def register_demo(sub: Any) -> None:
    p = sub.add_parser("demo", help="voice + motion + simulated Exo-H3, no hardware needed",
                       description="Play the shipped command recordings through the speech "
                       "pipeline, the intent socket and the motion loop into the simulator.")
    p.add_argument("--out", default="out/demo", metavar="DIR", help="run log and plot here")
    p.set_defaults(func=cmd_demo)
