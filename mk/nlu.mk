# NLU: the out-of-process venv for the real snips-nlu 0.20.2 (the `snips` engine and the parity
# test). snips-nlu installs only on CPython 3.7/3.8 x86_64, so the venv is made with such an
# interpreter when one is found (pyenv's, or python3.8/python3.7 on PATH); otherwise this
# step prints why it is skipped and the parity test skips with the same reason. Under CI=true
# a found interpreter that fails to build the venv fails the run.
SNIPS_VENV := .venv-snips
SNIPS_REQS := appliance/speech/nlu/snips_requirements.txt
SNIPS_STAMP := $(SNIPS_VENV)/.installed
SNIPS_PYTHON ?= $(firstword $(wildcard $(HOME)/.pyenv/versions/3.8*/bin/python \
	$(HOME)/.pyenv/versions/3.7*/bin/python) $(shell command -v python3.8 python3.7 2>/dev/null))

.PHONY: nlu-snips-venv nlu-snips-venv-if-possible nlu-snips-lock nlu-bench

$(SNIPS_STAMP): $(SNIPS_REQS)
	@test -n "$(SNIPS_PYTHON)" || { echo "nlu: no CPython 3.7/3.8 found (set SNIPS_PYTHON=...)"; exit 1; }
	rm -rf $(SNIPS_VENV)
	$(SNIPS_PYTHON) -m venv $(SNIPS_VENV)
	echo '*' > $(SNIPS_VENV)/.gitignore
	$(SNIPS_VENV)/bin/python -m pip install -q --disable-pip-version-check --require-hashes -r $(SNIPS_REQS)
	$(SNIPS_VENV)/bin/python -c 'import snips_nlu; print("nlu: snips-nlu", snips_nlu.__version__, "ready in $(SNIPS_VENV)")'
	touch $(SNIPS_STAMP)

nlu-snips-venv: $(SNIPS_STAMP)

# Part of `make test`: build the snips venv where an interpreter exists, explain otherwise.
nlu-snips-venv-if-possible:
	@if [ -n "$(SNIPS_PYTHON)" ]; then $(MAKE) --no-print-directory nlu-snips-venv; \
	else echo "nlu: no CPython 3.7/3.8 on this machine: the snips parity test will be skipped"; fi

test: nlu-snips-venv-if-possible

nlu-snips-lock: $(STAMP)
	$(VENV)/bin/uv pip compile --python-version 3.8 --python-platform x86_64-manylinux_2_17 \
		--generate-hashes $(SNIPS_REQS) -o $(SNIPS_REQS)

nlu-bench: $(STAMP)
	$(PY) benchmarks/nlu_bench.py
