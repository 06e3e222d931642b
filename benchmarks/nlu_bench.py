"""NLU benchmark: training time, parse latency and accuracy on phrases not in the intents file.

Prints what it measured on this machine. The held-out phrases below were written for this
benchmark and are deliberately absent from config/intents.yaml (checked at start), so the
accuracy measures generalisation, not recall of the training set.

    .venv/bin/python benchmarks/nlu_bench.py [--engine builtin|snips] [--threshold T]
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # run from a checkout without an installed package

HELD_OUT: dict[str, list[str]] = {
    "maintain": [
        "keep walking like this",
        "keep moving please",
        "stay at the same speed",
        "keep this pace",
        "don't change the pace",
        "keep it going",
        "maintain your speed",
        "hold the pace",
        "carry on walking",
        "continue moving",
    ],
    "stand": [
        "please get up",
        "stand up straight",
        "help me up",
        "i want to stand",
        "get up please",
        "stand up for me",
        "rise please",
        "let me stand up",
    ],
    "sit": [
        "sit down for me",
        "i want to sit",
        "please have a seat",
        "let me sit down",
        "sit down right now",
        "take a seat please",
        "time to sit",
        "can i sit down",
    ],
    "stop": [
        "stop walking now",
        "please stop moving",
        "stop right here",
        "halt please",
        "stop please",
        "stop stop",
        "stop moving now",
        "freeze now",
    ],
    "walk": [
        "walk please",
        "start to walk",
        "begin to walk",
        "walk forward now",
        "move forward please",
        "go forward please",
        "let's move forward",
        "start walking please",
    ],
    "slow_down": [
        "slow down now",
        "walk slowly",
        "go a bit slower",
        "slower please",
        "slow down a little",
        "reduce your speed",
        "not so fast please",
        "move more slowly",
    ],
    "speed_up": [
        "go a bit faster",
        "faster please",
        "walk a little faster",
        "speed up now",
        "increase your speed",
        "quicker please",
        "go faster now",
        "move quicker",
    ],
}
DISTRACTORS: list[str] = [
    "hello",
    "hello robot how are you",
    "slow and steady",
    "stand by me",
    "slow and steady wins",
    "what a lovely day",
    "see you tomorrow",
    "i need a glass of water",
    "the meeting is at ten",
    "where are my keys",
    "turn on the lights",
    "call my sister",
    "how is the weather",
    "thank you",
    "good night",
    "that was a great film",
    "i can't stand it",
    "don't stop",
    "stop and go",
    "walk it off",
    "the bus stop is near",
    "speed limit",
    "slow cooker",
    "sit com",
    "a walk in the park",
    "move the chair",
    "forward the email",
    "stand up comedy",
    "keep the change",
    "",
]


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, round(q * (len(ordered) - 1)))]


def _cold_start_s(engine: str, fitted_file: bool = True) -> tuple[float, float]:
    """(import + load or train, the load/train part) in a fresh interpreter: what the voice
    process pays at start. ``fitted_file=False`` forces training (an edited intents file)."""
    if engine == "builtin":
        make = ("from appliance.speech.nlu import load_dataset, default_dataset_path;"
                "from appliance.speech.nlu.builtin import BuiltinIntentParser;"
                "p=BuiltinIntentParser(load_dataset(default_dataset_path()), 0.5,"
                f" use_shipped={fitted_file!r});")
    else:
        make = ("from appliance.speech.nlu import load_intent_parser;"
                f"p=load_intent_parser({engine!r});")
    code = (
        "import time; t0=time.perf_counter();" + make + "t1=time.perf_counter();"
        "print(t1-t0, getattr(p,'report',None).train_s if hasattr(p,'report') else p.train_s)"
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    out = subprocess.run(
        [sys.executable, "-c", code], check=True, capture_output=True, text=True, env=env
    )
    total, train = out.stdout.split()
    return float(total), float(train)


def main() -> int:
    from appliance.speech.nlu import load_dataset, load_intent_parser
    from appliance.speech.nlu.dataset import parse_dataset_text  # noqa: F401  (import cost)

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--engine", default="builtin")
    parser.add_argument("--threshold", type=float, default=None)
    parser.add_argument("--repeat", type=int, default=200)
    args = parser.parse_args()

    dataset = load_dataset(REPO / "config" / "intents.yaml")
    shipped = {p.lower() for ps in dataset.intents.values() for p in ps}
    leaked = [p for ps in HELD_OUT.values() for p in ps if p.lower() in shipped]
    if leaked:
        print(f"held-out phrases found in the intents file: {leaked}", file=sys.stderr)
        return 1

    print(
        f"machine: {platform.processor() or platform.machine()}, {platform.node()}, "
        f"Python {platform.python_version()}, {platform.platform()}"
    )
    cpuinfo = Path("/proc/cpuinfo")
    lines = cpuinfo.read_text().splitlines() if cpuinfo.exists() else []
    cpu = next((ln.split(":", 1)[1].strip() for ln in lines if "model name" in ln), "?")
    print(f"cpu: {cpu}")
    total_s, train_s = _cold_start_s(args.engine)
    print(
        f"cold start ({args.engine}, fresh process): import+load {total_s * 1e3:.0f} ms, "
        f"of which loading the model {train_s * 1e3:.1f} ms"
    )
    if args.engine == "builtin":
        total_s, train_s = _cold_start_s(args.engine, fitted_file=False)
        print(
            f"cold start training instead (edited intents file): import+train "
            f"{total_s * 1e3:.0f} ms, of which training {train_s * 1e3:.1f} ms"
        )
    trains = []
    for _ in range(5):
        t0 = time.perf_counter()
        nlu = load_intent_parser(args.engine, threshold=args.threshold)
        trains.append(time.perf_counter() - t0)
    print(f"warm load_intent_parser (5 runs): median {statistics.median(trains) * 1e3:.1f} ms")

    inputs = [p for ps in HELD_OUT.values() for p in ps] + DISTRACTORS
    latencies = []
    for _ in range(args.repeat):
        for text in inputs:
            t0 = time.perf_counter()
            nlu.parse(text)
            latencies.append(time.perf_counter() - t0)
    print(
        f"parse latency over {len(latencies)} calls: "
        f"p50 {_percentile(latencies, 0.5) * 1e6:.1f} us, "
        f"p99 {_percentile(latencies, 0.99) * 1e6:.1f} us, "
        f"max {max(latencies) * 1e6:.1f} us"
    )

    correct = wrong = missed = 0
    errors = []
    for intent, phrases in HELD_OUT.items():
        for phrase in phrases:
            got = nlu.parse(phrase).intent
            if got == intent:
                correct += 1
            elif got is None:
                missed += 1
                errors.append(f"  missed   {phrase!r} (want {intent})")
            else:
                wrong += 1
                errors.append(f"  WRONG    {phrase!r} -> {got} (want {intent})")
    total = correct + wrong + missed
    false_activations = [(d, nlu.parse(d).intent) for d in DISTRACTORS if nlu.parse(d).intent]
    print(
        f"held-out commands: {total}; correct {correct} ({correct / total:.1%}), "
        f"no command {missed} ({missed / total:.1%}), wrong command {wrong} ({wrong / total:.1%})"
    )
    print(
        f"distractors: {len(DISTRACTORS)}; false activations {len(false_activations)} "
        f"({len(false_activations) / len(DISTRACTORS):.1%}): {false_activations}"
    )
    print("\n".join(errors))
    return 0


if __name__ == "__main__":
    sys.exit(main())
