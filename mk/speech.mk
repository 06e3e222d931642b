# Speech pipeline (docs/speech.md).
#   make speech-test          the speech unit and pipeline tests (part of `make test`)
#   make speech-evalset       generate the evaluation set into out/speech_evalset/{tune,heldout}
#                             (its voices need `make speech-tts-deps`: MBROLA, Festival, RHVoice, Pico)
#   make speech-bench         IER/false activations/latency/RTF/RSS per engine, +- denoising
#   make speech-noise-change  the quiet -> fan noise step (the paper's open problem)
.PHONY: speech-test speech-evalset speech-bench speech-noise-change

speech-test: $(STAMP)
	$(PY) -m pytest -q tests/speech

speech-evalset: $(STAMP)
	$(PY) -m appliance.speech.evaluation.evalset out/speech_evalset/tune --split tune
	$(PY) -m appliance.speech.evaluation.evalset out/speech_evalset/heldout --split heldout

speech-bench: $(STAMP)
	$(PY) benchmarks/speech_eval.py

speech-noise-change: $(STAMP)
	$(PY) benchmarks/speech_noise_change.py

# The embedding engine's command model (docs/speech.md "The embedding engine"):
#   make speech-tts-deps   the synthesizers the training voices need (Debian contrib/non-free)
#   make train-speech      regenerate the synthetic training set and the model, from scratch
#   make wake-name-check   the whisper engine's wake word name check (wake_name_check.py;
#                          about 10 min here, from scratch, fixed seed)
#   make speech-anchor-bank  the training voices' clips that wearer adaptation fits against
#   make wearer-bench      enroll each held-out voice from separate takes, score before/after
#   make voice-bank        the whisper engine's bank of training voices' takes (voice_bank.py;
#                          about 3 min here; prints the sha256 to pin in voice_bank.py)
#   make train-whisper-decoder  Whisper's decoder fitted on the training voices (the shipped patch;
#                          needs PyTorch, installed into the venv here; about 36 min here)
.PHONY: speech-tts-deps train-speech wake-name-check speech-anchor-bank wearer-bench voice-bank \
	train-whisper-decoder

speech-tts-deps:
	sed -i 's/^Components: main$$/Components: main contrib non-free/' \
		/etc/apt/sources.list.d/debian.sources
	apt-get update -q
	apt-get install -y -q --no-install-recommends espeak-ng flite sox mbrola mbrola-us1 \
		mbrola-us2 mbrola-us3 mbrola-en1 mbrola-de1 mbrola-de2 mbrola-de4 mbrola-fr1 \
		mbrola-nl2 mbrola-pl1 mbrola-hu1 mbrola-gr2 mbrola-sw1 mbrola-af1 mbrola-ro1 \
		festival festvox-kdlpc16k festvox-rablpc16k festvox-don festvox-us1 festvox-us2 \
		festvox-us3 festvox-en1 rhvoice rhvoice-english libttspico-utils

train-speech: $(STAMP)
	$(PY) -m appliance.speech.training --out out/train_speech
	$(PY) -m appliance.speech.training.anchor_bank

wake-name-check: $(STAMP)
	$(PY) -m appliance.speech.training.wake_names --out out/train_speech

speech-anchor-bank: $(STAMP)
	$(PY) -m appliance.speech.training.anchor_bank

train-whisper-decoder: $(STAMP)
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m appliance.speech.training.whisper_decoder --out out/train_whisper_decoder

voice-bank: $(STAMP)
	$(PY) -m appliance.speech.voice_bank

wearer-bench: $(STAMP)
	test -f out/speech_evalset/heldout/manifest.csv || \
		$(PY) -m appliance.speech.evaluation.evalset out/speech_evalset/heldout --split heldout
	$(PY) benchmarks/wearer_enrollment.py --json out/wearer_bench.json
