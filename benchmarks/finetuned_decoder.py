"""The pipeline with other Whisper weights than the shipped ones, for measuring them only:
another fit of the decoder (``make train-whisper-decoder``: ``out/train_whisper_decoder/
whisper_int8``) or the pretrained decoder (``python -m appliance.speech.whisper_int8
--pretrained "$(python -c 'from appliance.speech.whisper_model import float_model_dir as f;
print(f())')" out/whisper_pretrained``), run through ``exovoice eval-speech`` or a benchmark.

    python benchmarks/finetuned_decoder.py MODEL_DIR eval-speech MANIFEST [eval-speech options]
    python benchmarks/finetuned_decoder.py MODEL_DIR benchmarks/speech_near_misses.py [options]

The shipped weights are pinned by sha256 and the engine refuses any other; here the pins are
lifted for this process, which is why this is a benchmark and never a way to run the device.
The encoder is the same in all of them, so the voice bank and the name check keep their
binding to the shipped weights' sha256 (the name check's features were aligned by the shipped
decoder). The engine's thresholds are the shipped ones, chosen on the tune voices for the
shipped (fitted) decoder (docs/speech.md).
"""

from __future__ import annotations

import runpy
import sys
from pathlib import Path


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__, file=sys.stderr)
        return 2
    model_dir = Path(argv[0])
    from appliance.speech import whisper_model

    if not (model_dir / whisper_model.INT8_MARKER).is_file():
        print(f"finetuned-decoder: {model_dir} is not an int8 model folder (no "
              f"{whisper_model.INT8_MARKER})", file=sys.stderr)
        return 2
    whisper_model.default_model_dir = lambda: model_dir  # type: ignore[assignment]
    whisper_model.verify_model_dir = lambda *a, **k: None  # type: ignore[assignment]
    if argv[1].endswith(".py"):
        sys.argv = argv[1:]
        runpy.run_path(argv[1], run_name="__main__")
        return 0
    from appliance.cli import main as cli

    return int(cli(argv[1:]) or 0)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
