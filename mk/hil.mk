# Hardware-in-the-loop tests: a QEMU VM with a SocketCAN kernel (docs/hil.md).
#   make hil                  boot one VM, run every HIL test (also part of `make test`)
#   make hil-prepare          fetch the guest kernel, build the initramfs (hil/.cache/)
#   make hil-run CMD='...'    run one command inside the VM, e.g. CMD='candump -n 1 vcan0'
.PHONY: hil hil-prepare hil-run

hil: $(STAMP)
	$(PY) -m pytest -p no:cacheprovider hil

hil-prepare: $(STAMP)
	$(PY) -m hil.vm prepare

hil-run: $(STAMP)
	$(PY) -m hil.vm run -- sh -c '$(CMD)'
