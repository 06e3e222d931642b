"""Speech subcommands: ``listen``, ``transcribe``, ``eval-speech`` and ``models install``.

Heavy imports (RNNoise, PocketSphinx, Vosk, the NLU) happen inside the handlers.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from appliance.speech.engines import ENGINES


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--engine", choices=ENGINES, default=None,
                   help="recognition engine (default: [speech] engine)")
    p.add_argument("--config", default=None, help="config file (default: the shipped one)")


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("listen", help="live microphone: one JSON line per utterance")
    _add_common(p)
    p.add_argument("--device", default=None, help="input device name (default: config)")
    p.add_argument("--stdin", action="store_true",
                   help="read raw 16 kHz mono s16le PCM from stdin instead of the microphone")
    p.set_defaults(func=cmd_listen)

    p = subparsers.add_parser("transcribe", help="WAV files: one JSON line per utterance")
    _add_common(p)
    p.add_argument("files", nargs="+", metavar="FILE.wav")
    p.add_argument("--no-denoise", action="store_true", help="recognise the raw audio")
    p.set_defaults(func=cmd_transcribe)

    from appliance.speech.evaluation.scoring import MANIFEST_FORMAT

    p = subparsers.add_parser(
        "eval-speech", help="WER/IER/false activations/latency/RTF",
        description="Run the speech pipeline over the WAV files of a manifest (each file on "
                    "its own, the pipeline reset between files) and print word error rate, "
                    "intent error rate, false activations, latency and real-time factor, "
                    "per condition, per intent and per voice.",
        epilog=MANIFEST_FORMAT, formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_common(p)
    p.add_argument("manifest", metavar="MANIFEST.csv")
    p.add_argument("--no-denoise", action="store_true", help="recognise the raw audio")
    p.add_argument("--json", action="store_true", help="print a JSON summary as the last line")
    p.add_argument("--errors", action="store_true", help="list the files scored as errors")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="write the DET curve (false accepts vs false rejects over the "
                        "threshold; engines that score classes: embedding)")
    p.add_argument("--prompts-leak-db", type=float, default=None, metavar="DB",
                   help="play the spoken feedback where it would have played and mix it "
                        "into the microphone signal this many dB down (e.g. -20); every file "
                        "is followed by 2.5 s of its background")
    p.add_argument("--wearer", default=None, metavar="NAME",
                   help="evaluate with this wearer's profile (a profile that fails its "
                        "checks is an error here, not a fallback)")
    p.add_argument("--no-wearer", dest="wearer", action="store_const", const="",
                   help="the generic model, even if the config names a wearer")
    p.add_argument("--pad-s", type=float, default=None, metavar="S",
                   help="follow every file by this much of its background (the baseline "
                        "for --prompts-leak-db: same audio, no prompts)")
    p.set_defaults(func=cmd_eval_speech)

    p = subparsers.add_parser("models", help="speech model management")
    msub = p.add_subparsers(dest="models_command", metavar="ACTION", required=True)
    pi = msub.add_parser("install", help="verify (SHA-256) and unpack a model archive")
    pi.add_argument("source", metavar="PATH_OR_URL")
    pi.add_argument("--sha256", required=True, metavar="HEX")
    pi.add_argument("--models-dir", default=None, help="default: [speech] models_dir")
    pi.add_argument("--config", default=None)
    pi.set_defaults(func=cmd_models_install)


def _pipeline(args: argparse.Namespace, denoise: bool | None = None) -> Any:
    from appliance.cli import CommandError
    from appliance.speech.pipeline import SpeechPipeline
    from appliance.speech.recognizer import EngineUnavailable

    wearer = getattr(args, "wearer", None)
    try:
        return SpeechPipeline.from_config(args.config, engine=args.engine, denoise=denoise,
                                          wearer=wearer, strict_wearer=bool(wearer))
    except EngineUnavailable as exc:
        raise CommandError(str(exc)) from None


def cmd_listen(args: argparse.Namespace) -> int:
    from appliance.cli import CommandError
    from appliance.speech.capture import AudioReadError, RawStreamSource
    from appliance.speech.events import JsonlPublisher
    from appliance.speech.microphone import MicrophoneSource

    pipeline = _pipeline(args)
    source: Any
    if args.stdin:
        source = RawStreamSource()
    else:
        device = args.device if args.device is not None else pipeline.config.input_device
        source = MicrophoneSource(device)
    try:
        pipeline.run(source, JsonlPublisher())
    except AudioReadError as exc:
        raise CommandError(str(exc)) from None
    return 0


def cmd_transcribe(args: argparse.Namespace) -> int:
    from appliance.cli import CommandError
    from appliance.speech.capture import AudioReadError, WavFileSource
    from appliance.speech.events import JsonlPublisher

    try:  # open every file first: a bad one fails before any output
        sources = [WavFileSource(f) for f in args.files]
    except AudioReadError as exc:
        raise CommandError(str(exc)) from None
    pipeline = _pipeline(args, denoise=False if args.no_denoise else None)
    out = JsonlPublisher()
    for source in sources:
        pipeline.reset()
        for event in pipeline.process(source.frames()):
            record = event.to_dict()
            record["file"] = source.name
            out.stream.write(json.dumps(record, sort_keys=True) + "\n")
        out.stream.flush()
    return 0


def cmd_eval_speech(args: argparse.Namespace) -> int:
    from appliance.cli import CommandError
    from appliance.speech.capture import AudioReadError
    from appliance.speech.evaluation.runner import FileEvaluator
    from appliance.speech.evaluation.scoring import (
        ManifestError,
        ProgressBar,
        det_points,
        evaluate,
        format_table,
        per_intent,
        per_voice,
        plot_det,
        read_manifest,
    )

    try:
        rows = read_manifest(args.manifest)
    except ManifestError as exc:
        raise CommandError(str(exc)) from None
    pipeline = _pipeline(args, denoise=False if args.no_denoise else None)
    bank = None
    if args.prompts_leak_db is not None:
        if not -60.0 <= args.prompts_leak_db <= 0.0:
            raise CommandError("--prompts-leak-db must be within -60 .. 0")
        from appliance.feedback.config import load_feedback_config
        from appliance.feedback.prompt_bank import PromptError, load_prompt_bank

        fb, language = load_feedback_config(args.config)
        try:
            bank = load_prompt_bank(language, fb.prompts_dir, fb.volume_db)
        except PromptError as exc:
            raise CommandError(str(exc)) from None
    pad_s = args.pad_s if args.pad_s is not None else (2.5 if bank is not None else 0.0)
    if not 0.0 <= pad_s <= 10.0:
        raise CommandError("--pad-s must be within 0 .. 10")
    evaluator = FileEvaluator(pipeline, prompts=bank, leak_db=args.prompts_leak_db or 0.0,
                              pad_s=pad_s)
    bar = ProgressBar(len(rows))

    def run(row: Any) -> Any:
        try:
            result = evaluator.run(row)
        except AudioReadError as exc:
            raise CommandError(str(exc)) from None
        bar.step()
        return result

    total, per_condition, trials = evaluate(rows, run)
    dn = pipeline.config.denoise
    denoise = ("raw audio" if not dn.enabled else "raw audio (the engine's choice)"
               if pipeline.hears_raw_audio else "denoised" if dn.raw_min_snr_db <= 0
               else f"denoised, raw above {dn.raw_min_snr_db:g} dB over the background")
    feedback = ("" if bank is None else
                f", prompts mixed in {args.prompts_leak_db:g} dB down "
                f"({len(evaluator.played)} played)")
    padding = f", {pad_s:g} s of background after each file" if pad_s else ""
    who = f" (wearer {pipeline.config.wearer}'s profile)" if pipeline.config.wearer else ""
    print(f"engine {pipeline.engine}{who}, {denoise}, {len(rows)} files{feedback}{padding}")
    print(format_table(total, per_condition))
    print()
    print(format_table(total, per_intent(trials)).replace("condition", "intent   ", 1))
    voices = per_voice(trials)
    if voices:
        print()
        print(format_table(total, voices).replace("condition", "voice    ", 1))
    if args.plot:
        points = det_points(trials)
        if not points:
            print(f"no DET plot: engine {pipeline.engine} scored no command and no "
                  "non-command in these files")
        else:
            m = total.metrics()
            plot_det(points, args.plot, f"{pipeline.engine}: {Path(args.manifest).parent.name}"
                     f" ({len(rows)} files)",
                     {"far": float(m["false_activation_rate"] or 0.0),
                      "frr": float(m["ier"] or 0.0)})
            scored = ("" if evaluator.scores_classes else
                      " (from the fired events' confidence: thresholds above the engine's "
                      "own floors only)")
            print(f"wrote {args.plot}{scored}")
    if args.errors:
        for t in trials:
            if t.wrong:
                print(f"  {t.describe()}")
    if args.json:
        sys.stdout.flush()
        print(json.dumps(total.metrics(), sort_keys=True))
    return 0


def cmd_models_install(args: argparse.Namespace) -> int:
    from appliance.cli import CommandError
    from appliance.speech.config import load_speech_config
    from appliance.speech.models import ModelInstallError, install_model

    models_dir = Path(args.models_dir) if args.models_dir else load_speech_config(
        args.config).models_dir
    try:
        path = install_model(args.source, args.sha256, models_dir)
    except ModelInstallError as exc:
        raise CommandError(str(exc)) from None
    except PermissionError as exc:
        raise CommandError(f"cannot write to {models_dir}: {exc.strerror}") from None
    print(f"installed {path}")
    return 0
