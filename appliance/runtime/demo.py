"""``exovoice demo``: the whole appliance on a machine with no hardware.

The shipped command recordings (sit -> stand -> walk -> speed up -> slow down -> stop -> sit)
go through the real speech pipeline; its intents go over the real Unix socket; the real
motion loop drives the Exo-H3 simulator over python-can's in-process ``virtual`` bus (threads
in this process: traffic never leaves it), with gpiozero's MockFactory standing in for the
panel pins. Each command is played only after the previous motion has finished. At the end
it prints what happened and writes the run log and the paper-style plot.
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from appliance.runtime.realtime import try_thread_priority

log = logging.getLogger(__name__)

DEMO_WAV_DIR = Path(__file__).resolve().parents[1] / "speech" / "data" / "demo"
#: This is not a real-time host: other load can stall the whole process for tens of ms, which
#: the appliance's 30 ms feedback timeout would (correctly) treat as a lost link.
DEMO_FEEDBACK_TIMEOUT_S = 0.25
TRANSITIONAL = ("standing_up", "sitting_down", "initiation", "completion")
WALK_LINGER_S = 4.0
#: After each command: room for its spoken confirmation before the next recording plays.
PROMPT_GAP_S = 1.2


def demo_wavs(directory: Path = DEMO_WAV_DIR) -> list[Path]:
    return sorted(directory.glob("*.wav"))


def _wait_motion_done(process: object, timeout_s: float = 20.0) -> str:
    deadline = time.monotonic() + timeout_s
    time.sleep(0.1)
    while time.monotonic() < deadline:
        state = process.controller.state  # type: ignore[attr-defined]
        if state not in TRANSITIONAL:
            return str(state)
        time.sleep(0.05)
    return str(process.controller.state)  # type: ignore[attr-defined]


def run_demo(out_dir: Path, wav_dir: Path = DEMO_WAV_DIR) -> int:
    import can
    from gpiozero import Device
    from gpiozero.pins.mock import MockFactory

    from appliance.can.h3_simulator import simulator_from_config
    from appliance.cli import CommandError
    from appliance.runtime.assembly import AppConfig, build_motion_runtime
    from appliance.runtime.run_log import plot_run_log

    wavs = demo_wavs(wav_dir)
    if not wavs:
        raise CommandError(f"no demo recordings in {wav_dir}")
    out_dir.mkdir(parents=True, exist_ok=True)
    run_log = out_dir / "run.log"
    for old in out_dir.glob("run.log*"):
        old.unlink()
    sock_dir = Path(tempfile.mkdtemp(prefix="exovoice-demo-"))
    socket_path = sock_dir / "intent.sock"
    feedback_socket = sock_dir / "feedback.sock"
    prompts_wav = out_dir / "prompts.wav"
    for old in (prompts_wav, prompts_wav.with_suffix(".json")):
        old.unlink(missing_ok=True)

    config = AppConfig.load(None)
    config.runtime = config.runtime.with_overrides(feedback_timeout_s=DEMO_FEEDBACK_TIMEOUT_S)
    Device.pin_factory = MockFactory()
    print(f"exovoice demo: {len(wavs)} recordings, simulated Exo-H3 on the in-process virtual "
          f"CAN bus, intents on {socket_path}")
    print(f"  (feedback timeout {DEMO_FEEDBACK_TIMEOUT_S * 1e3:.0f} ms instead of "
          f"{0.03 * 1e3:.0f} ms: this host is not real-time)")

    channel = f"exovoice-demo-{time.monotonic_ns()}"
    sim_bus = can.Bus(interface="virtual", channel=channel)
    sim = simulator_from_config(sim_bus, "sit")
    sim_stop = threading.Event()

    def run_sim() -> None:
        try_thread_priority(85)  # stands for separate hardware
        sim.run(sim_stop)

    sim_thread = threading.Thread(target=run_sim, name="h3-simulator", daemon=True)
    sim_thread.start()
    runtime = build_motion_runtime(config, interface="virtual", channel=channel,
                                   socket_path=socket_path, run_log_path=run_log,
                                   use_gpio=True, feedback_socket_path=feedback_socket)
    voice: subprocess.Popen[str] | None = None
    rows: list[tuple[str, str, str, str]] = []
    misheard: list[str] = []
    final_state = ""
    try:
        runtime.start_thread()
        if not runtime.process.wait_started(10.0):
            raise CommandError("the motion process did not start (see the log)")
        process = runtime.process
        print(f"  start: measured posture -> {process.controller.state}")  # type: ignore[union-attr]
        # The voice process is a real separate process (its own interpreter, so recognition
        # never holds the loop's GIL), fed one recording at a time.
        voice = subprocess.Popen(
            [sys.executable, "-m", "appliance.cli", "voice", "--socket", str(socket_path),
             "--wav-stdin", "--feedback-socket", str(feedback_socket),
             "--prompts-out", str(prompts_wav)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert voice.stdin is not None and voice.stdout is not None
        for wav in wavs:
            n_before = len(process.intents)
            voice.stdin.write(f"{wav}\n")
            voice.stdin.flush()
            heard = []
            for line in voice.stdout:
                item = json.loads(line)
                if not item:
                    break
                heard.append(item)
            text = " | ".join(h["text"] for h in heard) or "(nothing)"
            intents = [h["intent"] for h in heard if h["intent"] and h["sent"]]
            deadline = time.monotonic() + 2.0
            while len(process.intents) < n_before + len(intents) and time.monotonic() < deadline:
                time.sleep(0.01)
            results = process.intents[n_before:]
            if not intents:
                outcome = "no command: " + (", ".join(h["reason"] for h in heard) or "silence")
            else:
                outcome = "; ".join(
                    f"{r.intent}: " + ("accepted" if r.accepted else f"refused ({r.reason})")
                    for r in results) or "not received"
            state = _wait_motion_done(process)
            if state == "walk":
                time.sleep(WALK_LINGER_S)
            time.sleep(PROMPT_GAP_S)  # the confirmation plays before the next command
            expected = wav.stem.split("_", 1)[-1]  # 03_walk.wav -> walk
            if intents != [expected]:
                misheard.append(f"{wav.name}: expected {expected}, got {intents or 'nothing'}")
            final_state = state
            rows.append((wav.name, text, ",".join(intents) or "-", f"{outcome} -> {state}"))
            print(f"  {wav.name}: heard {text!r} -> {outcome}; now {state}")
        time.sleep(0.5)
    finally:
        if voice is not None:
            if voice.stdin is not None:
                voice.stdin.close()
            try:
                voice.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                voice.kill()
        runtime.close()
        sim_stop.set()
        sim_thread.join(timeout=2.0)
        sim_bus.shutdown()
    stats = process.stats
    t0 = process.timeline[0][0] if process.timeline else 0.0
    print("\nstate timeline:")
    for t, state in process.timeline:
        print(f"  {t - t0:7.2f} s  {state}")
    resp = stats.percentiles("response")
    print(f"\nloop: {stats.ticks} ticks ({stats.burst_ticks} clocked by the H3 burst, "
          f"{stats.timer_ticks} by the local timer), {stats.overruns} overruns, "
          f"{stats.faults} faults; burst -> setpoint p50 {resp.get('p50', 0) * 1e3:.2f} ms, "
          f"p99 {resp.get('p99', 0) * 1e3:.2f} ms, max {resp.get('max', 0) * 1e3:.2f} ms")
    lat = [r.first_frame_s - r.sent_s for r in process.intents
           if r.accepted and r.first_frame_s is not None]
    if lat:
        print(f"intent sent -> first setpoint computed with it on the bus: "
              f"max {max(lat) * 1e3:.1f} ms over {len(lat)} intents")
    prompts = _report_prompts(prompts_wav)
    png = out_dir / "demo.png"
    plot_run_log([run_log], png, title="exovoice demo: simulated Exo-H3, recorded commands")
    print(f"\nwrote {run_log}, {png}" + (f", {prompts_wav} and its .json" if prompts else ""))
    accepted = sum(1 for r in process.intents if r.accepted)
    print(f"{accepted} of {len(process.intents)} intents accepted; "
          f"{len(rows)} recordings played")
    # Success: every recording was heard as the command its file names, nothing faulted, and
    # the session ended seated as scripted. Refusals are part of the script (the first "sit
    # down" while already sitting is refused on purpose, to show it).
    for line in misheard:
        print(f"misheard: {line}")
    # Every decision was answered in the headset: one confirmation per intent.
    answered = sum(1 for p in prompts if p["outcome"].startswith(("accepted.", "refused."))
                   and not p["dropped"])
    ok = (stats.faults == 0 and not misheard and accepted > 0 and final_state == "sit"
          and answered == len(process.intents))
    if not ok:
        print(f"demo FAILED: faults {stats.faults}, misheard {len(misheard)}, "
              f"final state {final_state}, {answered} of {len(process.intents)} decisions "
              "answered in the headset")
    return 0 if ok else 1


def _report_prompts(prompts_wav: Path) -> list[dict]:
    """Print what the headset would have played (the voice process wrote it on exit)."""
    listing = prompts_wav.with_suffix(".json")
    if not listing.is_file():
        print("\nheadset: no prompts written (feedback off or its prompts unusable: see log)")
        return []
    rows = json.loads(listing.read_text())
    print("\nheadset prompts (what the wearer would have heard):")
    for r in rows:
        start = "   -   " if r["start_s"] is None else f"{r['start_s']:7.2f}"
        lat = r["decision_to_first_sample_ms"]
        note = " (cut short)" if r["cut"] and not r["dropped"] else (
            " (not played)" if r["dropped"] else "")
        print(f"  {start} s  {r['outcome']:<26} {r['phrase'] or '(earcon)'!r}"
              + (f"  decision -> sound {lat:.0f} ms" if lat is not None else "") + note)
    return list(rows)
