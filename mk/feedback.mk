# Sound feedback in the headset (docs/feedback.md).
#   make prompts          render config/prompts.toml to WAV with eSpeak NG (build time; the
#                         files are committed, and a test checks they are what this renders)
#   make feedback-bench   decision -> sound latency, loop cost, recognition with prompts
#                         leaking into the microphone, "robot stop" over a prompt
.PHONY: prompts feedback-test feedback-bench

prompts: $(STAMP)
	$(PY) -m appliance.feedback.prompt_render
	$(PY) -m appliance.speech.enrollment_headset
	cp config/prompts.toml appliance/feedback/data/prompts.toml

feedback-test: $(STAMP)
	$(PY) -m pytest -q tests/feedback tests/runtime/test_motion_feedback.py

feedback-bench: $(STAMP)
	$(PY) benchmarks/feedback_bench.py
