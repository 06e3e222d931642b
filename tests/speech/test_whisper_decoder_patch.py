"""The fitted decoder layers as a patch over the pretrained int8 weights: made from two
models, applied only where it fits, refused with the reason otherwise; the shipped patch
gives the pinned model, byte for byte."""

from __future__ import annotations

import numpy as np
import pytest

from appliance.speech import whisper_decoder_patch as wdp
from appliance.speech.whisper_int8 import Variable, convert, read_model
from appliance.speech.whisper_model import (
    INT8_MODEL_FILES,
    PRETRAINED_INT8_SHA256,
    float_model_dir,
    verify_model_dir,
)


def _model() -> list[Variable]:
    rng = np.random.default_rng(0)
    return [Variable("encoder/layer_0/ffn/linear_0/weight",
                     rng.integers(-127, 127, (4, 3)).astype(np.int8)),
            Variable("decoder/embeddings/weight", rng.integers(-127, 127, (5, 3)).astype(np.int8)),
            Variable("decoder/layer_0/ffn/linear_0/weight",
                     rng.integers(-127, 127, (4, 3)).astype(np.int8)),
            Variable("decoder/layer_0/ffn/linear_0/weight_scale",
                     rng.random(4).astype(np.float32)),
            Variable("decoder/layer_0/ffn/layer_norm/gamma", rng.random(3).astype(np.float16))]


def test_the_difference_of_two_models_puts_the_fitted_one_back_together(tmp_path):
    base = _model()
    fitted = [Variable(v.name, v.array.copy()) for v in base]
    fitted[2].array[0, 0] += 1
    fitted[4].array[1] = np.float16(0.5)
    patch = wdp.difference(base, fitted)
    assert sorted(patch) == ["decoder/layer_0/ffn/layer_norm/gamma",
                             "decoder/layer_0/ffn/linear_0/weight"]
    sha = wdp.write_patch(tmp_path / "p.npz", patch)
    assert wdp.write_patch(tmp_path / "q.npz", patch) == sha  # no timestamps in the file
    back = wdp.apply_patch(base, wdp.read_patch(tmp_path / "p.npz", sha))
    assert [v.array.tobytes() for v in back] == [v.array.tobytes() for v in fitted]


def test_a_fit_that_changed_the_encoder_or_the_embedding_is_no_patch():
    for i in (0, 1):
        base = _model()
        fitted = [Variable(v.name, v.array.copy()) for v in base]
        fitted[i].array[0, 0] += 1
        with pytest.raises(wdp.PatchError, match="outside the decoder's layers"):
            wdp.difference(base, fitted)


@pytest.mark.parametrize(("name", "array", "message"), [
    ("encoder/layer_0/ffn/linear_0/weight", np.zeros((4, 3), np.int8), "not a decoder layer"),
    ("decoder/embeddings/weight", np.zeros((5, 3), np.int8), "not a decoder layer"),
    ("decoder/layer_9/ffn/linear_0/weight", np.zeros((4, 3), np.int8), "does not have"),
    ("decoder/layer_0/ffn/linear_0/weight", np.zeros((3, 4), np.int8), r"int8\(3, 4\)"),
    ("decoder/layer_0/ffn/linear_0/weight", np.zeros((4, 3), np.float32), "float32"),
])
def test_a_patch_that_does_not_fit_the_model_is_refused(name, array, message):
    with pytest.raises(wdp.PatchError, match=message):
        wdp.apply_patch(_model(), {name: array})


def test_a_patch_file_that_is_missing_altered_or_not_an_npz_is_refused(tmp_path):
    with pytest.raises(wdp.PatchError, match="cannot be read"):
        wdp.read_patch(tmp_path / "absent.npz", None)
    path = tmp_path / "p.npz"
    sha = wdp.write_patch(path, {"decoder/layer_0/ffn/layer_norm/gamma": np.ones(3, np.float16)})
    raw = bytearray(path.read_bytes())
    raw[-30] ^= 0xFF
    path.write_bytes(bytes(raw))
    with pytest.raises(wdp.PatchError, match="does not match its pinned sha256"):
        wdp.read_patch(path, sha)
    path.write_bytes(b"not a zip file")
    with pytest.raises(wdp.PatchError, match="cannot be read"):
        wdp.read_patch(path, None)


def test_the_shipped_patch_changes_only_the_decoders_layers_and_gives_the_pinned_model(
        tmp_path):
    patch = wdp.read_patch()  # the pinned file
    assert patch and all(n.startswith(wdp.PATCHABLE_PREFIX) for n in patch)
    assert not any("/attention/linear_1/" in n and "self_attention" not in n for n in patch)
    pretrained = convert(float_model_dir(), tmp_path / "pretrained")
    verify_model_dir(pretrained, {**INT8_MODEL_FILES, "model.bin": PRETRAINED_INT8_SHA256})
    fitted = convert(float_model_dir(), tmp_path / "fitted", patch)
    verify_model_dir(fitted, INT8_MODEL_FILES)
    _, _, before, _ = read_model((pretrained / "model.bin").read_bytes())
    _, _, after, _ = read_model((fitted / "model.bin").read_bytes())
    changed = {b.name for b, a in zip(before, after, strict=True)
               if b.array.tobytes() != a.array.tobytes()}
    assert changed == set(patch)


def test_the_pretrained_weights_are_never_written_into_the_packages_folder(capsys):
    from appliance.speech.whisper_int8 import main

    with pytest.raises(SystemExit):
        main(["--pretrained"])
    assert "not into the package's folder" in capsys.readouterr().err
