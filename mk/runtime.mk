# Runtime (motion process, voice process, intent socket, GPIO panel): tests and benchmarks.
.PHONY: runtime-test runtime-bench

runtime-test: $(STAMP)
	$(PY) -m pytest -q tests/runtime

runtime-bench: $(STAMP)
	$(PY) benchmarks/runtime_bench.py
