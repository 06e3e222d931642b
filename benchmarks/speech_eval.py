"""Speech benchmark: IER on clean speech and at 5 dB SNR, false activations, latency p95,
RTF on one core and voice-process RSS, per engine, with and without denoising (and with the
per-utterance raw/denoised switch when it is configured), on the tuning split and on the
held-out split (voices and noises never used to choose parameters).

    python benchmarks/speech_eval.py [--small] [--out out/speech_evalset] [--split both]

Generates the evaluation set first if it is not there (needs espeak-ng and flite). A Vosk
row appears when a Vosk model is installed (``exovoice models install``), else it says why not.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

from service_environment import voice_service_environment

from appliance.speech.evaluation.evalset import (
    HELDOUT_NOISES,
    HELDOUT_VOICES,
    TUNE_NOISES,
    TUNE_VOICES,
    generate_items,
    write_set,
)
from appliance.speech.evaluation.runner import FileEvaluator
from appliance.speech.evaluation.scoring import (
    Summary,
    evaluate,
    format_table,
    per_voice,
    read_manifest,
)
from appliance.speech.pipeline import SpeechPipeline
from appliance.speech.recognizer import EngineUnavailable

ROOT = Path(__file__).resolve().parents[1]


def pin_to_one_core() -> str:
    cpus = sorted(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpus[0]})
    return f"cpu {cpus[0]}"


def ensure_set(out: Path, split: str, small: bool) -> Path:
    manifest = out / split / "manifest.csv"
    if not manifest.is_file():
        voices, noises = ((TUNE_VOICES, TUNE_NOISES) if split == "tune"
                          else (HELDOUT_VOICES, HELDOUT_NOISES))
        print(f"generating the {split} set in {manifest.parent} ...", flush=True)
        write_set(manifest.parent, generate_items(voices, noises, small=small))
    return manifest


def voice_process_rss_mb(engine: str) -> float | None:
    """Peak RSS of a fresh process that builds the pipeline and transcribes the demo files,
    with the voice service's environment.

    VmHWM, not ru_maxrss: the latter survives exec and so carries the forking benchmark's own
    peak into the child's figure."""
    code = (
        "import sys\n"
        "from pathlib import Path\n"
        "from appliance.speech.pipeline import SpeechPipeline\n"
        "from appliance.speech.capture import WavFileSource\n"
        "from appliance.speech.events import ListPublisher\n"
        f"p = SpeechPipeline.from_config(engine={engine!r})\n"
        "for f in sorted(Path('appliance/speech/data/demo').glob('*.wav')):\n"
        "    p.reset(); p.run(WavFileSource(f), ListPublisher())\n"
        "print([l.split()[1] for l in open('/proc/self/status') if l.startswith('VmHWM')][0])\n"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       env=voice_service_environment())
    if r.returncode != 0:
        return None
    return int(r.stdout.strip().splitlines()[-1]) / 1024.0


def headline(total: Summary, per: dict[str, Summary], trials) -> dict[str, float | None]:
    def ier(pred) -> float | None:
        s = Summary()
        for t in trials:
            if t.row.intent is not None and pred(t.row.condition):
                s.add(t)
        return s.metrics()["ier"]

    no_wake = [t for t in trials if t.row.intent is None and t.row.transcript
               and "robot" not in t.row.transcript.lower()]
    after_wake = [t for t in trials if t.row.condition == "distractor_after_wake"]
    m = total.metrics()
    return {
        "ier_clean": ier(lambda c: c == "clean"),
        "ier_5db": ier(lambda c: c.endswith("_5dB")),
        "ier_noise_change": ier(lambda c: c.startswith("noise_change")),
        "ier_fan_5db": ier(lambda c: c == "fan_5dB"),
        "ier_babble_10db": ier(lambda c: c == "babble_10dB"),
        "fa_after_wake": (sum(t.false_activation for t in after_wake) / len(after_wake)
                          if after_wake else None),
        "false_activation_rate": m["false_activation_rate"],
        "fa_no_wake_word": (sum(t.false_activation for t in no_wake) / len(no_wake)
                            if no_wake else None),
        "latency_ms_p95": m["latency_ms_p95"],
        "rtf": m["rtf"],
        "wer": m["wer"],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "speech_evalset")
    ap.add_argument("--small", action="store_true", help="a third of the commands")
    ap.add_argument("--split", choices=("tune", "heldout", "both"), default="both")
    ap.add_argument("--engines", default="whisper,embedding,pocketsphinx,vosk")
    ap.add_argument("--modes", default="",
                    help="denoise modes to run (switch,on,off; default: all that apply)")
    ap.add_argument("--tables", action="store_true", help="print per-condition tables")
    args = ap.parse_args()
    core = pin_to_one_core()
    print(f"machine: {platform.machine()} {platform.processor() or ''} "
          f"{os.cpu_count()} cpus, {core} used; python {platform.python_version()}")
    splits = ("tune", "heldout") if args.split == "both" else (args.split,)
    manifests = {s: ensure_set(args.out, s, args.small) for s in splits}
    header = (f"{'engine':13s} {'denoise':7s} {'split':8s} {'n':>4s} {'IERclean':>8s} "
              f"{'IER5dB':>7s} {'fan5':>6s} {'bab10':>6s} {'IERchg':>7s} {'FA':>6s} "
              f"{'FAnoWW':>6s} {'FAwake':>6s} {'WER':>6s} "
              f"{'p95ms':>6s} {'RTF':>6s}")
    rows = []
    for engine in args.engines.split(","):
        try:
            base = SpeechPipeline.from_config(engine=engine)
        except EngineUnavailable as exc:
            rows.append(f"{engine:13s} skipped: {exc}")
            continue
        # The recogniser hears: "switch" raw or denoised per utterance by its level above the
        # background (the shipped raw_min_snr_db), "on" always denoised, "off" always raw.
        modes = {"on": (True, 0.0), "off": (False, 0.0)}
        if base.config.denoise.raw_min_snr_db > 0:
            modes = {"switch": (True, base.config.denoise.raw_min_snr_db), **modes}
        if base.hears_raw_audio:  # the engine hears the microphone signal in every mode
            modes = {"raw": (True, 0.0)}
        if args.modes:
            modes = {k: v for k, v in modes.items() if k in args.modes.split(",")}
        for mode, (enabled, raw_min_snr_db) in modes.items():
            cfg = base.config.replace(denoise=dataclasses.replace(
                base.config.denoise, enabled=enabled, raw_min_snr_db=raw_min_snr_db))
            pipeline = SpeechPipeline(cfg, base.recognizer, base.vocab, base.intent_parser)
            for split, manifest in manifests.items():
                t0 = time.perf_counter()
                total, per, trials = evaluate(read_manifest(manifest),
                                              FileEvaluator(pipeline).run)
                h = headline(total, per, trials)
                if engine == "embedding":
                    h["wer"] = None  # it reports phrases, not the words that were said

                def pct(v: float | None) -> str:
                    return "   -" if v is None else f"{100 * v:5.1f}%"

                line = (f"{engine:13s} {mode:7s} {split:8s} "
                        f"{total.utterances:4d} {pct(h['ier_clean']):>8s} "
                        f"{pct(h['ier_5db']):>7s} {pct(h['ier_fan_5db']):>6s} "
                        f"{pct(h['ier_babble_10db']):>6s} {pct(h['ier_noise_change']):>7s} "
                        f"{pct(h['false_activation_rate']):>6s} "
                        f"{pct(h['fa_no_wake_word']):>6s} {pct(h['fa_after_wake']):>6s} "
                        f"{pct(h['wer']):>6s} "
                        f"{h['latency_ms_p95'] or 0:6.0f} {h['rtf'] or 0:6.3f}")
                rows.append(line)
                print(line, f"({time.perf_counter() - t0:.0f} s)", flush=True)
                if args.tables:
                    print(format_table(total, per))
                    print(format_table(total, per_voice(trials)))
        rss = voice_process_rss_mb(engine)
        rows.append(f"{engine:13s} voice process peak RSS: "
                    f"{'n/a' if rss is None else f'{rss:.0f} MB'}")
    print()
    print(header)
    for line in rows:
        print(line)
    print(f"(benchmark process peak RSS "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
