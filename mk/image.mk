# The SD card image (docs/image.md). Neither target is part of `make test`.
#   make image [VOSK_MODEL=model.zip [VOSK_MODEL_SHA256=hex]] [CONFIG=path.toml]
#       -> dist/exovoice-<version>-arm64.img.xz + .sha256 (root, 23-25 min on 2 cores)
#   make image-test    boot that image under qemu-system-aarch64 and check it comes up safe
.PHONY: image image-test

IMAGE_VERSION := $(shell sed -n 's/^__version__ = "\(.*\)"/\1/p' appliance/__init__.py)
IMAGE_XZ := dist/exovoice-$(IMAGE_VERSION)-arm64.img.xz

image: $(STAMP)
	VOSK_MODEL="$(VOSK_MODEL)" VOSK_MODEL_SHA256="$(VOSK_MODEL_SHA256)" \
		CONFIG="$(or $(CONFIG),config/exovoice.toml)" bash image/build.sh

$(IMAGE_XZ):
	$(MAKE) image

image-test: $(STAMP) $(IMAGE_XZ)
	$(PY) image/boot_test.py $(IMAGE_XZ)
