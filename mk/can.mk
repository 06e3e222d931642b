# Exo-H3 CAN link (docs/can.md).
.PHONY: can-test can-bench

can-test: $(STAMP)
	$(PY) -m pytest -q tests/can

can-bench: $(STAMP)
	$(PY) benchmarks/can_bench.py
