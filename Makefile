# Entry points. `make demo` and `make test` work from a clean clone on Debian/Ubuntu:
# they create the venv from the lock file first. Subsystem targets live in mk/*.mk.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: venv demo test lint lock bench fuzz clean

# The decoder patch too: the int8 copy below is remade when it changes.
$(STAMP): requirements.lock pyproject.toml appliance/speech/data/whisper_decoder/decoder_patch.npz
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "exovoice needs Python >= 3.11")'
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q --require-hashes -r requirements.lock
	@# setuptools warns on every editable install that a folder named like the package can
	@# shadow it; here that folder is the package itself, so the warning is noise.
	PYTHONWARNINGS=ignore $(PY) -m pip install -q --no-deps --no-build-isolation -e .
	@# Whisper's weights as int8 on disk (appliance/speech/data/whisper_int8, 39 MB, pinned
	@# by sha256), the decoder's fitted layers in place (whisper_decoder_patch): the voice
	@# process then loads without float copies (docs/speech.md).
	$(PY) -m appliance.speech.whisper_int8
	touch $(STAMP)

venv: $(STAMP)

# The main job: recorded voice commands -> speech pipeline -> intent socket -> motion loop ->
# simulated Exo-H3 on python-can's in-process virtual bus; writes out/demo/. Also writes the
# scripted motion-only session (exovoice simulate) next to it.
demo: $(STAMP)
	$(PY) -m appliance.cli demo --out out/demo
	$(PY) -m appliance.cli simulate --script "0:stand 5:walk 15:speed_up 25:slow_down 35:stop 42:sit" \
		--duration 50 --out out/demo/simulate.csv --plot out/demo/simulate.png

test: $(STAMP)
	$(PY) -m pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check appliance tests hil benchmarks
	$(VENV)/bin/mypy appliance

bench: $(STAMP)
	$(PY) benchmarks/run_all.py

# 10^6 intent-socket datagrams and 10^6 CAN frames per decoder through the real decoders
# (about 3 min here; make test runs the same harness with 10^5). Not part of make test.
fuzz: $(STAMP)
	$(PY) benchmarks/fuzz.py

# Regenerate the cross-platform lock (x86_64 CI and the aarch64 SD image install the same pins).
lock:
	$(VENV)/bin/uv pip compile pyproject.toml --extra dev --universal --python-version 3.11 \
		--generate-hashes -o requirements.lock

clean:
	rm -rf $(VENV) out build dist

-include mk/*.mk
