# Speech pipeline (docs/speech.md).
#   make speech-test          the speech unit and pipeline tests (part of `make test`)
#   make speech-evalset       generate the evaluation set into out/speech_evalset/{tune,heldout}
#   make speech-bench         IER/false activations/latency/RTF/RSS per engine, +- denoising
#   make speech-noise-change  the quiet -> fan noise step (the paper's open problem)
.PHONY: speech-test speech-evalset speech-bench speech-noise-change

speech-test: $(STAMP)
	$(PY) -m pytest -q tests/speech

speech-evalset: $(STAMP)
	$(PY) -m appliance.speech.evalset out/speech_evalset/tune --split tune
	$(PY) -m appliance.speech.evalset out/speech_evalset/heldout --split heldout

speech-bench: $(STAMP)
	$(PY) benchmarks/speech_eval.py

speech-noise-change: $(STAMP)
	$(PY) benchmarks/speech_noise_change.py
