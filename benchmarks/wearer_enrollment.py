"""Per-wearer enrollment: for every held-out voice, enroll from synthetic takes made
separately from the test files, then score the voice's own evaluation files before and after.

    python benchmarks/wearer_enrollment.py [--split heldout|tune] [--voices flite-slt,...]
                                           [--engines whisper,whisper+profile,...]
                                           [--takes-dir out/enroll_takes]

Per voice and engine (default: the default engine, whisper, with the voice bank, without and
with the wearer's profile; whisper+profile-bank = the wearer's takes without the bank; also
pocketsphinx, embedding, profile = the embedding engine with its adapted
model, fusion+profile): IER clean / fan 5 dB / all commands, false activations without the
wake word and of "robot + non-command"; the enrollment's own numbers (takes refused, flagged,
the wearer's time the session would take with its fixed windows, adaptation CPU time), and
the voice process's memory with and without the profile (a fresh child process each).
Takes: ``appliance.speech.enrollment_synth`` with seed 100 + the voice's index for the
held-out voices, 200 + the index for the tune voices (the eval set uses seed 7, the voice's
own rate and pitch and other noises).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from evalset_files import require_manifest
from machine_info import describe_machine
from service_environment import voice_service_environment

from appliance.speech.enrollment import FolderTakes, enrollment_script, run_session
from appliance.speech.enrollment_headset import WINDOW_S, enrollment_phrases
from appliance.speech.enrollment_synth import parse_voice, write_synthetic_takes
from appliance.speech.evaluation.evalset import HELDOUT_VOICES, TUNE_VOICES
from appliance.speech.evaluation.runner import FileEvaluator
from appliance.speech.evaluation.scoring import evaluate, read_manifest
from appliance.speech.pipeline import SpeechPipeline
from appliance.speech.wearer_cli import generic_judge, pipeline_judge
from appliance.speech.wearer_enroll import (
    TakeRuns,
    profile_parts,
    write_into,
)
from appliance.speech.wearer_profile import write_profile

NEAR_MISS = "distractor_after_wake"
NO_WAKE = "distractor_speech"
ENGINES = {
    "pocketsphinx": {"engine": "pocketsphinx", "wearer": ""},
    "embedding": {"engine": "embedding", "wearer": ""},
    "profile": {"engine": "embedding", "strict_wearer": True},
    "fusion+profile": {"engine": "fusion", "strict_wearer": True},
    "whisper": {"engine": "whisper", "wearer": ""},
    "whisper+profile": {"engine": "whisper", "strict_wearer": True},
    # The wearer's takes alone, without the other voices' bank that the pipeline adds
    # after them: what a profile was before the bank (docs/wearers.md compares the two).
    "whisper+profile-bank": {"engine": "whisper", "strict_wearer": True},
}


def session_seconds(takes: int, prompts_dir: Path | None) -> float:
    """The wearer's time with the defaults: each prompt's length, the beep and the fixed
    recording window, plus the intro and closing prompts (no re-prompts)."""
    import wave

    from appliance.feedback.prompt_render import PACKAGED_PROMPTS_DIR
    from appliance.speech.enrollment_headset import prompt_key

    folder = prompts_dir or PACKAGED_PROMPTS_DIR / "en" / "enroll"
    manifest = json.loads((folder / "manifest.json").read_text())["prompts"]

    def dur(key: str) -> float:
        with wave.open(str(folder / manifest[key]["file"])) as w:
            return w.getnframes() / w.getframerate()

    total = dur("intro") + dur("done")
    for step in enrollment_script(takes):
        key = "background" if step.kind == "background" else f"say_{prompt_key(step.text)}"
        total += dur(key) + dur("wake") + WINDOW_S[step.kind] + 0.3
    assert set(manifest) >= set(enrollment_phrases())
    return total


def score(pipeline: SpeechPipeline, rows: list) -> dict:
    ev = FileEvaluator(pipeline)
    total, per_cond, trials = evaluate(rows, ev.run)

    def ier(conds: list[str]) -> str:
        errs = sum(per_cond[c].intent_errors for c in conds if c in per_cond)
        n = sum(per_cond[c].commands for c in conds if c in per_cond)
        return f"{100 * errs / n:.1f} % ({errs}/{n})" if n else "-"

    def fa(cond: str) -> str:
        s = per_cond.get(cond)
        return f"{s.false_activations}/{s.distractors}" if s else "-"

    m = total.metrics()
    return {"clean": ier(["clean"]), "fan5": ier(["fan_5dB"]),
            "all": f"{100 * (m['ier'] or 0):.1f} %", "fa_no_wake": fa(NO_WAKE),
            "fa_near_miss": fa(NEAR_MISS), "ier_all": m["ier"],
            "fa_nonspeech": fa("distractor_nonspeech"),
            "errors": [t.describe() for t in trials if t.wrong]}


def rss_mb(wearer: str, profiles_dir: Path, wav: Path, engine: str) -> float:
    # VmHWM, not ru_maxrss: ru_maxrss survives exec, so a child of this (large) process
    # reported this process's peak (183-203 MB) instead of its own.
    code = ("import sys;from appliance.speech.pipeline import SpeechPipeline;"
            "from appliance.speech.capture import WavFileSource;"
            f"p=SpeechPipeline.from_config(None, engine={engine!r}, wearer={wearer!r});"
            f"list(p.process(WavFileSource({str(wav)!r}).frames()));"
            "print([int(x.split()[1]) / 1024 for x in open('/proc/self/status') "
            "if x.startswith('VmHWM')][0])")
    cfg = f"[speech]\nprofiles_dir = \"{profiles_dir}\"\n"
    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as fh:
        fh.write(cfg)
    code = code.replace("from_config(None", f"from_config({fh.name!r}")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=voice_service_environment())
    return float(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", choices=("heldout", "tune"), default="heldout")
    ap.add_argument("--evalset", type=Path, default=None,
                    help="default: out/speech_evalset/SPLIT")
    ap.add_argument("--takes-dir", type=Path, default=None, help="default: out/enroll_takes"
                    " (held-out voices), out/enroll_takes_tune (tune voices)")
    ap.add_argument("--engines", default="whisper,whisper+profile",
                    help="comma-separated, of: " + ", ".join(ENGINES))
    ap.add_argument("--voices", default="", help="comma-separated voice labels (default all)")
    ap.add_argument("--json", type=Path, default=None, help="write the results here too")
    ap.add_argument("--errors", action="store_true",
                    help="list each engine's wrong files (as eval-speech --errors)")
    args = ap.parse_args()
    print(describe_machine())
    engines = [e for e in args.engines.split(",") if e]
    if unknown := [e for e in engines if e not in ENGINES]:
        print(f"unknown engines {unknown}: choose from {', '.join(ENGINES)}", file=sys.stderr)
        return 2
    voices, seed = (HELDOUT_VOICES, 100) if args.split == "heldout" else (TUNE_VOICES, 200)
    evalset = args.evalset or Path("out/speech_evalset") / args.split
    takes_root = args.takes_dir or Path(
        "out/enroll_takes" if args.split == "heldout" else "out/enroll_takes_tune")
    rows = read_manifest(require_manifest(evalset / "manifest.csv"))
    wanted = [v for v in args.voices.split(",") if v]
    results = {}
    print(f"enrollment script: {len(enrollment_script(3))} steps; the wearer's time with the "
          f"defaults: {session_seconds(3, None) / 60:.1f} min (prompts + beep + fixed windows)")
    with tempfile.TemporaryDirectory() as tmp_name:
        profiles = Path(tmp_name) / "wearers"
        cfg_path = Path(tmp_name) / "exovoice.toml"
        cfg_path.write_text(f"[speech]\nprofiles_dir = \"{profiles}\"\n")
        # As exovoice enroll does: with whisper the takes are checked by it, and each take's
        # run is kept for the report and the templates; the embedding model is fitted only
        # for the engines that run it.
        template_maker = SpeechPipeline.from_config(cfg_path, engine="whisper", wearer="") \
            if any(e.startswith("whisper") for e in engines) else None
        needs_model = any(ENGINES[e]["engine"] in ("embedding", "fusion") for e in engines
                          if ENGINES[e].get("strict_wearer"))
        for i, v in enumerate(voices):
            label = f"{v.engine}-{v.name}"
            voice_rows = [r for r in rows if r.voice == v.label]
            if (wanted and label not in wanted) or not voice_rows:
                continue
            takes = takes_root / label
            if not (takes / "manifest.csv").is_file():
                write_synthetic_takes(parse_voice(f"{v.engine}:{v.name}"), takes, seed=seed + i)
            steps = enrollment_script(3)
            runs = TakeRuns(template_maker) if template_maker else None
            judge = pipeline_judge(runs) if runs else generic_judge()
            t0 = time.process_time()
            session = run_session(steps, FolderTakes(takes, steps), [], heard=judge)
            session_cpu_s = time.process_time() - t0
            adapted, report, templates = profile_parts(session, f"w{i}", runs,
                                                       fit_model=needs_model)
            templates_cpu_s = report["cpu_s"].get("templates", 0.0)
            cpu_s = report["cpu_s"]["total"] - templates_cpu_s
            write_profile(profiles, f"w{i}", lambda f, s=session, a=adapted, r=report,
                          t=templates: write_into(f, s, a, r, t))
            enroll = {"refused": len(session.refused), "missing": session.missing,
                      "flagged": report["flagged"], "session_check_cpu_s": round(session_cpu_s, 1),
                      "adapt_cpu_s": round(cpu_s, 1), "templates_cpu_s": round(templates_cpu_s, 1)}
            for row in ("held_back_generic", "held_back_adapted", "held_back_default",
                        "held_back_default_profile"):
                if row in report:
                    enroll[row] = {k: report[row][k] for k in
                                   ("correct", "commands", "fired", "negatives")}
            res = {"enroll": enroll}
            for name in engines:
                kwargs = {"wearer": f"w{i}", **ENGINES[name]}
                pipe = SpeechPipeline.from_config(cfg_path, **kwargs)  # type: ignore[arg-type]
                if name.endswith("-bank"):
                    pipe.recognizer.voice_bank = None  # type: ignore[attr-defined]
                res[name] = score(pipe, voice_rows)
            results[label] = res
            print(f"\n{label} ({len(voice_rows)} files): enrollment refused "
                  f"{len(session.refused)} attempts, flagged {report['flagged']}; CPU: the "
                  f"session's take check {session_cpu_s:.1f} s, after the session: embedding "
                  f"model {cpu_s:.1f} s, Whisper report + templates {templates_cpu_s:.1f} s "
                  f"({report.get('cpu_s', {}).get('templates_take_runs', 0)} new take runs)")
            print(f"  {'':13s} {'IER clean':>14s} {'IER fan 5 dB':>14s} {'IER all':>8s} "
                  f"{'FA no wake':>10s} {'FA robot+other':>14s}")
            for name in engines:
                r = res[name]
                print(f"  {name:14s} {r['clean']:>14s} {r['fan5']:>14s} {r['all']:>8s} "
                      f"{r['fa_no_wake']:>10s} {r['fa_near_miss']:>14s}")
            if args.errors:
                for name in engines:
                    print(f"  {name} wrong files:")
                    for line in res[name]["errors"]:
                        print(f"    {line}")
            sys.stdout.flush()
        if results:
            wav = Path(voice_rows[0].wav)
            first = sorted(p.name for p in profiles.iterdir() if not p.name.startswith("."))[0]
            engine = "whisper" if template_maker else "embedding"
            generic_mb = rss_mb("", profiles, wav, engine)
            profile_mb = rss_mb(first, profiles, wav, engine)
            print(f"\nvoice process peak RSS ({engine} engine, one file): generic "
                  f"{generic_mb:.0f} MB, with a profile {profile_mb:.0f} MB "
                  f"(+{profile_mb - generic_mb:.0f} MB)")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
