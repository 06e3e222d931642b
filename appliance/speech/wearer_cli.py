"""``exovoice enroll`` and ``exovoice wearer list|delete`` (docs/wearers.md)."""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "enroll", help="record a wearer's commands and adapt the recogniser to them",
        description="Guided enrollment: prompts in the headset (or takes from --from-dir), "
                    "each take checked and re-prompted with the reason, then a profile "
                    "adapted to the wearer's voice. An interrupted enrollment leaves the "
                    "previous profile in use.")
    p.add_argument("--wearer", required=True, metavar="NAME", help="a plain identifier")
    p.add_argument("--from-dir", type=Path, default=None, metavar="DIR",
                   help="takes recorded elsewhere: DIR/manifest.csv (wav,key) names them")
    p.add_argument("--takes", type=int, default=3, help="takes per command (default 3)")
    p.add_argument("--config", default=None)
    p.add_argument("--profiles-dir", type=Path, default=None,
                   help="default: [speech] profiles_dir")
    p.add_argument("--print-script", action="store_true",
                   help="list the script's steps (the keys --from-dir uses) and exit")
    p.add_argument("--no-leds", action="store_true", help="progress on the terminal only")
    p.add_argument("--embedding-model", action="store_true",
                   help="with the whisper engine, also fit the embedding engine's model "
                        "(for a switch of [speech] engine later; about a minute more of CPU "
                        "on a Pi 4). The embedding and fusion engines always fit it")
    p.add_argument("--device", default=None, help="headset name (default: config)")
    p.set_defaults(func=cmd_enroll)

    w = subparsers.add_parser("wearer", help="wearer profiles: list, delete")
    wsub = w.add_subparsers(dest="wearer_command", required=True, metavar="ACTION")
    wl = wsub.add_parser("list", help="every profile, checked, with its before/after figures")
    wl.add_argument("--config", default=None)
    wl.add_argument("--profiles-dir", type=Path, default=None)
    wl.add_argument("--json", action="store_true")
    wl.set_defaults(func=cmd_wearer_list)
    wd = wsub.add_parser("delete", help="delete a wearer's profile and all its recordings")
    wd.add_argument("name", metavar="NAME")
    wd.add_argument("--config", default=None)
    wd.add_argument("--profiles-dir", type=Path, default=None)
    wd.set_defaults(func=cmd_wearer_delete)


def _profiles_dir(args: argparse.Namespace) -> Path:
    from appliance.speech.config import load_speech_config

    if args.profiles_dir is not None:
        return Path(args.profiles_dir)
    return load_speech_config(args.config).profiles_dir


def cmd_enroll(args: argparse.Namespace) -> int:
    from appliance.cli import CommandError
    from appliance.speech.command_model import CommandModelError
    from appliance.speech.enrollment import (
        FolderTakes,
        ManifestError,
        Progress,
        TerminalProgress,
        enrollment_script,
        run_session,
    )
    from appliance.speech.training.anchor_bank import AnchorBankError
    from appliance.speech.wearer_enroll import (
        EnrollmentError,
        TakeRuns,
        profile_parts,
        score_default_engine,
        summary_line,
        write_into,
    )
    from appliance.speech.wearer_profile import ProfileError, check_wearer_name, write_profile

    try:
        name = check_wearer_name(args.wearer)
        steps = enrollment_script(args.takes)
    except (ProfileError, ValueError) as exc:
        raise CommandError(str(exc)) from None
    if args.print_script:
        for s in steps:
            print(f"{s.key},{s.kind},{s.label},{s.text}")
        return 0
    profiles_dir = _profiles_dir(args)
    sinks: list[Progress] = [TerminalProgress()]
    source: Any
    if args.from_dir is not None:
        try:
            source = FolderTakes(args.from_dir, steps)
        except ManifestError as exc:
            raise CommandError(str(exc)) from None
    else:
        from appliance.speech.enrollment_headset import HeadsetTakes, HeadsetUnavailable

        try:
            source = HeadsetTakes.open(args.config, args.device)
        except HeadsetUnavailable as exc:
            raise CommandError(str(exc)) from None
    if not args.no_leds:
        from appliance.speech.enrollment_headset import open_led_progress

        leds = open_led_progress(args.config)
        if leds is not None:
            sinks.append(leds)
    pipeline = default_pipeline(args.config)
    runs = TakeRuns(pipeline) if pipeline is not None and pipeline.engine == "whisper" else None
    heard = pipeline_judge(runs) if runs is not None else generic_judge()
    from appliance.speech.enrollment_headset import HeadsetUnavailable

    try:
        session = run_session(steps, source, sinks, heard=heard)
    except HeadsetUnavailable as exc:
        raise CommandError(str(exc)) from None
    if session.missing:
        print(f"no usable take for: {', '.join(session.missing)}")
    finish = getattr(source, "finish", None)
    if finish is not None:
        finish()
    try:
        adapted, report, templates = profile_parts(session, name, runs,
                                                   fit_model=args.embedding_model)
        if runs is None and pipeline is not None:
            report["held_back_default"] = score_default_engine(
                TakeRuns(pipeline), session, set(report["held_back"]))
        profile = write_profile(profiles_dir, name, lambda folder: write_into(
            folder, session, adapted, report, templates))
    except (EnrollmentError, CommandModelError, AnchorBankError, ProfileError) as exc:
        raise CommandError(str(exc)) from None
    print(summary_line(profile))
    print(f"profile written: {profile.path} (set [speech] wearer = \"{name}\" to use it)")
    return 0


def default_pipeline(config: str | None) -> Any:
    """The configured generic engine's pipeline (no wearer): it checks the takes when it is
    whisper, and scores the held-back takes. None (logged) when it cannot run: the profile
    is still made, from the embedding model alone."""
    from appliance.speech.pipeline import SpeechPipeline
    from appliance.speech.recognizer import EngineUnavailable

    try:
        return SpeechPipeline.from_config(config, wearer="")
    except EngineUnavailable as exc:
        log.warning("enroll: the default engine cannot run (%s): takes are checked by the "
                    "generic embedding model and the profile has no Whisper templates", exc)
        return None


def pipeline_judge(runs: Any) -> Any:
    """The take check's "sounded like another command", by the configured default engine
    when it is whisper (it hears the wearer's voice as the appliance will; the generic
    embedding model threw away right takes of held-out voices, 4 of 23 commands of Flite
    kal16, docs/wearers.md). ``runs``: a ``wearer_enroll.TakeRuns``, which keeps each run
    for the report and the templates. (class, confidence): "wake:<intent>" when exactly
    one command fired, with its event confidence (for whisper exp(mean token log p), so the
    check's 0.9 means a mean log p of -0.1 or better), else ("none", 0)."""

    def heard(samples: Any) -> tuple[str, float]:
        fired = runs.run(samples).fired
        if len(fired) != 1:
            return "none", 0.0
        return f"wake:{fired[0][0]}", fired[0][1]

    return heard


def generic_judge() -> Any:
    """(class, probability) of a take by the generic embedding model: the take check's
    "heard as another command". None (no such check) when the model cannot load."""
    from appliance.speech.adaptation import trim_take
    from appliance.speech.command_model import CommandModelError, load_command_model, pool_features
    from appliance.speech.speech_embedding import FrontEndUnavailable, embed_audio, shared_models

    try:
        model = load_command_model()
        models = shared_models()
    except (CommandModelError, FrontEndUnavailable) as exc:
        log.warning("enroll: no generic model to check takes against: %s", exc)
        return None

    def heard(samples: Any) -> tuple[str, float]:
        p = model.probabilities(pool_features(embed_audio(models, trim_take(samples))))
        k = int(p.argmax())
        return model.classes[k], float(p[k])

    return heard


def cmd_wearer_list(args: argparse.Namespace) -> int:
    from appliance.speech.wearer_enroll import summary_line
    from appliance.speech.wearer_profile import list_profiles

    profiles_dir = _profiles_dir(args)
    rows = list_profiles(profiles_dir)
    if args.json:
        print(json.dumps([{"wearer": n, "ok": p is not None, "refused": why,
                           "created_at": p.meta.get("created_at") if p else None,
                           "report": p.report if p else None} for n, p, why in rows],
                         sort_keys=True))
        return 0
    if not rows:
        print(f"no wearer profiles in {profiles_dir}")
    for name, profile, why in rows:
        print(summary_line(profile) if profile is not None else f"{name}: REFUSED: {why}")
    return 0


def cmd_wearer_delete(args: argparse.Namespace) -> int:
    from appliance.cli import CommandError
    from appliance.speech.wearer_profile import ProfileError, delete_profile

    profiles_dir = _profiles_dir(args)
    try:
        found = delete_profile(profiles_dir, args.name)
    except ProfileError as exc:
        raise CommandError(str(exc)) from None
    if not found:
        raise CommandError(f"no profile for wearer {args.name!r} in {profiles_dir}")
    print(f"deleted wearer {args.name}'s profile and recordings from {profiles_dir}")
    return 0
