"""Feedback benchmark: the spoken confirmations measured against the issue's targets.

    python benchmarks/feedback_bench.py [latency] [loop] [recognition] [barge-in]
        [--split heldout|tune] [--leak-db -20]

- latency: decision -> first sample of its prompt handed to the audio device. The real motion
  process (virtual bus + H3 simulator), the real outcome socket, and in a second process (as
  on the appliance) the real receiver thread and player, pulled by a stream thread every
  10 ms the way PortAudio calls its callback.
- loop: the motion loop's tick work (cycle start -> frame sent) and the intent -> setpoint
  latency with sound on and off, alternating blocks in one run (same processes, same load).
- recognition: eval-speech on the split's clean, fan 5 dB and non-command files, each file
  followed by 2.5 s of its own background: prompts off vs prompts played where they would be
  and mixed into the microphone signal ``--leak-db`` down (appliance.feedback.echo_path).
- barge-in: every clean command of the split spoken while the longest prompt plays (started
  0.0 / 0.3 / 0.6 s before the speech): how often the command is still heard, and how often the
  prompt is cut short by the wake word.

Needs the evaluation set (``make speech-evalset``) for recognition and barge-in.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def pct(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def _rig(tmp: Path, feedback_socket: Path):  # type: ignore[no-untyped-def]
    from tests.runtime.rig import Rig

    return Rig(tmp, feedback_socket_path=feedback_socket)


class VoiceSide:
    """The voice process's feedback half (receiver thread, player, a stream pulling it every
    10 ms like PortAudio) in a child process, as on the appliance: its threads must not share
    the motion loop's interpreter lock, or the benchmark measures the GIL, not the design."""

    def __init__(self, sock: Path, out: Path) -> None:
        import subprocess

        self.out = out
        self.stop_file = out.with_suffix(".stop")
        self.proc = subprocess.Popen([sys.executable, __file__, "voice-side", str(sock),
                                      str(out)])
        deadline = time.monotonic() + 20.0
        while not sock.exists():
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError("the voice side did not start")
            time.sleep(0.05)

    def finish(self) -> list[dict]:
        import json

        self.stop_file.touch()
        self.proc.wait(timeout=20.0)
        return list(json.loads(self.out.read_text()))


def run_voice_side(sock: str, out: str) -> int:
    """The child of ``VoiceSide``: runs until the stop file appears, then writes the player's
    history (monotonic times are comparable across processes on one machine)."""
    import json

    from appliance.feedback.config import load_feedback_config
    from appliance.feedback.feedback_socket import OutcomeReceiver
    from appliance.feedback.player import PromptPlayer
    from appliance.feedback.prompt_bank import load_prompt_bank
    from appliance.feedback.voice_feedback import HeadsetFeedback

    cfg, language = load_feedback_config(None)
    bank = load_prompt_bank(language, None, cfg.volume_db)
    player = PromptPlayer(bank, cfg.echo_tail_s)
    feedback = HeadsetFeedback(cfg, player, OutcomeReceiver(Path(sock)), PulledStream(player))
    feedback.start()
    stop = Path(out).with_suffix(".stop")
    while not stop.exists():
        time.sleep(0.05)
    feedback.close()
    Path(out).write_text(json.dumps([
        {"outcome": p.outcome, "decided_s": p.decided_s, "first_sample_s": p.first_sample_s}
        for p in player.history]))
    return 0


def bench_latency(n: int = 200) -> None:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        sock = Path(tmp) / "feedback.sock"
        voice = VoiceSide(sock, Path(tmp) / "played.json")
        rig = _rig(Path(tmp), sock)
        try:
            rig.heartbeats()
            for i in range(n):
                # maintain is accepted in every state; sit while sitting is refused: both kinds
                rig.say("maintain" if i % 2 else "sit")
                time.sleep(0.12)  # longer than a block + the socket: one prompt at a time
            time.sleep(0.3)
        finally:
            rig.close()
            played = voice.finish()
    lat = [(p["first_sample_s"] - p["decided_s"]) * 1e3 for p in played
           if p["first_sample_s"] is not None and p["decided_s"] is not None]
    print(f"latency: decision -> first sample handed to the device, {len(lat)} of {n} "
          f"decisions: p50 {pct(lat, 50):.1f} ms, p95 {pct(lat, 95):.1f} ms, "
          f"max {max(lat):.1f} ms (target p95 <= 50 ms)")


class PulledStream:
    """Calls ``player.fill`` every 10 ms from its own thread, as PortAudio calls a callback."""

    def __init__(self, player) -> None:  # type: ignore[no-untyped-def]
        self.player = player
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="pulled-stream")

    def start(self) -> None:
        self.player.output_available = True
        self._thread.start()

    def _run(self) -> None:
        buf = np.zeros(160, np.int16)
        next_t = time.monotonic()
        while not self._stop.is_set():
            self.player.fill(buf)
            next_t += 0.01
            time.sleep(max(0.0, next_t - time.monotonic()))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)


def bench_loop(blocks: int = 10, per_block: int = 40) -> None:
    import tempfile

    results: dict[bool, dict[str, list[float]]] = {True: {"work": [], "lat": []},
                                                   False: {"work": [], "lat": []}}
    with tempfile.TemporaryDirectory() as tmp:
        sock = Path(tmp) / "feedback.sock"
        voice = VoiceSide(sock, Path(tmp) / "played.json")
        rig = _rig(Path(tmp), sock)
        sender = rig.process.feedback
        try:
            rig.heartbeats()
            rig.say("stand")
            rig.wait_state("stand", 8.0)
            rig.say("walk")
            rig.wait_state("walk", 5.0)
            for b in range(blocks):
                sound = b % 2 == 0
                rig.process.feedback = sender if sound else None
                stats = rig.process.stats
                t0 = stats.ticks
                n0 = len(rig.process.intents)
                for _ in range(per_block):
                    rig.say("maintain")  # accepted while walking: a prompt each time
                    time.sleep(0.05)
                t1 = stats.ticks
                idx = [i % len(stats.work_s) for i in range(t0, t1)]
                results[sound]["work"] += list(stats.work_s[idx] * 1e3)
                results[sound]["lat"] += [(r.first_frame_s - r.sent_s) * 1e3
                                          for r in rig.process.intents[n0:]
                                          if r.first_frame_s is not None]
            rig.process.feedback = sender
            rig.say("stop")
            rig.wait_state("stand", 8.0)
        finally:
            rig.close()
            played = voice.finish()
    on, off = results[True], results[False]
    print(f"loop: {len(played)} prompts played by the voice side (a separate process)")
    for name, key, q in (("tick work p99", "work", 99), ("tick work p50", "work", 50),
                         ("intent -> setpoint p95", "lat", 95),
                         ("intent -> setpoint p50", "lat", 50)):
        a, b = pct(on[key], q), pct(off[key], q)
        print(f"loop: {name}: sound on {a:.2f} ms, off {b:.2f} ms, ratio {a / b:.2f} "
              f"({len(on[key])} / {len(off[key])} samples; target ratio <= 1.10)")


def _rows(split: str, conditions: set[str], intents_only: bool = False):  # type: ignore[no-untyped-def]
    from evalset_files import require_manifest

    from appliance.speech.evaluation.scoring import read_manifest

    manifest = require_manifest(ROOT / "out" / "speech_evalset" / split / "manifest.csv")
    rows = [r for r in read_manifest(manifest) if r.condition in conditions]
    return [r for r in rows if r.intent is not None] if intents_only else rows


def bench_recognition(split: str, leak_db: float) -> None:
    from appliance.feedback.config import load_feedback_config
    from appliance.feedback.prompt_bank import load_prompt_bank
    from appliance.speech.evaluation.runner import FileEvaluator
    from appliance.speech.evaluation.scoring import evaluate
    from appliance.speech.pipeline import SpeechPipeline

    rows = _rows(split, {"clean", "fan_5dB", "distractor_speech", "distractor_nonspeech"})
    cfg, language = load_feedback_config(None)
    bank = load_prompt_bank(language, None, cfg.volume_db)
    pipeline = SpeechPipeline.from_config(None)
    for label, prompts in (("prompts off", None), (f"prompts on, {leak_db:g} dB", bank)):
        ev = FileEvaluator(pipeline, prompts=prompts, leak_db=leak_db, pad_s=2.5)
        total, per_condition, _ = evaluate(rows, ev.run)
        cells = []
        for name, s in sorted(per_condition.items()):
            m = s.metrics()
            value = m["ier"] if m["ier"] is not None else m["false_activation_rate"]
            kind = "IER" if m["ier"] is not None else "FA"
            cells.append(f"{name} {kind} {100 * float(value or 0):.1f} %")
        m = total.metrics()
        print(f"recognition ({split}, {len(rows)} files), {label}: IER "
              f"{100 * float(m['ier'] or 0):.1f} %, FA "
              f"{100 * float(m['false_activation_rate'] or 0):.1f} %; " + "; ".join(cells)
              + (f"; {len(ev.played)} prompts played" if prompts is not None else ""))


def bench_barge_in(split: str, leak_db: float, prompt: str = "refused.posture_unknown"
                   ) -> None:
    from appliance.feedback.config import load_feedback_config
    from appliance.feedback.echo_path import EchoPath
    from appliance.feedback.player import PromptPlayer
    from appliance.feedback.prompt_bank import load_prompt_bank
    from appliance.speech.capture import read_wav, split_frames
    from appliance.speech.pipeline import SpeechPipeline

    rows = _rows(split, {"clean"}, intents_only=True)
    cfg, language = load_feedback_config(None)
    bank = load_prompt_bank(language, None, cfg.volume_db)
    pipeline = SpeechPipeline.from_config(None)
    rng = np.random.default_rng(3)
    print(f"barge-in ({split}, {len(rows)} clean commands, {prompt!r} "
          f"{len(bank.sound(prompt)) / bank.rate_hz:.2f} s, leak {leak_db:g} dB):")
    for lead_s in (None, 0.0, 0.3, 0.6):
        ok = ok_stop = n_stop = cut = 0
        for row in rows:
            x = read_wav(row.wav)
            # speech onset: the first 10 ms within 30 dB of the loudest
            env = np.array([np.abs(f).max() for f in split_frames(x)], float)
            onset_s = int(np.flatnonzero(env > env.max() * 10 ** (-30 / 20))[0]) * 0.01
            mic = np.concatenate((rng.normal(0, 30, 8000).astype(np.int16), x,
                                  rng.normal(0, 30, 16000).astype(np.int16)))
            player = PromptPlayer(bank, cfg.echo_tail_s)
            pipeline.reset()
            pipeline.own_sound = player if lead_s is not None else None
            start_frame = (-1 if lead_s is None
                           else max(0, round((0.5 + onset_s - lead_s) / 0.01)))

            def microphone(mic=mic, player=player, start_frame=start_frame):  # type: ignore[no-untyped-def]
                for i, frame in enumerate(split_frames(mic)):
                    if i == start_frame:
                        player.play(prompt)  # before the device pulls this frame's block
                    yield frame

            fired = [e.intent for e in pipeline.process(
                EchoPath(player, leak_db).mix(microphone())) if e.intent]
            hit = fired == [row.intent]
            ok += hit
            if row.intent == "stop":
                n_stop += 1
                ok_stop += hit
            cut += bool(player.history and player.history[0].cut)
        label = "no prompt" if lead_s is None else f"prompt from {lead_s:.1f} s before"
        print(f"  {label:<26} commands heard {100 * ok / len(rows):5.1f} %, stop "
              f"{ok_stop}/{n_stop}" + ("" if lead_s is None else
                                       f", prompt cut by the wake word {cut}/{len(rows)}"))
    pipeline.own_sound = None


def main() -> int:
    if sys.argv[1:2] == ["voice-side"]:
        return run_voice_side(sys.argv[2], sys.argv[3])
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("parts", nargs="*", default=["latency", "loop", "recognition", "barge-in"])
    p.add_argument("--split", default="heldout", choices=("heldout", "tune"))
    p.add_argument("--leak-db", type=float, default=-20.0)
    args = p.parse_args()
    from benchmarks.machine_info import describe_machine

    print(describe_machine())
    for part in args.parts:
        t0 = time.monotonic()
        if part == "latency":
            bench_latency()
        elif part == "loop":
            bench_loop()
        elif part == "recognition":
            bench_recognition(args.split, args.leak_db)
        elif part == "barge-in":
            bench_barge_in(args.split, args.leak_db)
        else:
            raise SystemExit(f"unknown part {part!r}")
        print(f"  ({part}: {time.monotonic() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
