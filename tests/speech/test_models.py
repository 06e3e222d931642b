import hashlib
import io
import subprocess
import sys
import tarfile
import zipfile

import pytest

from appliance.speech.models import ModelInstallError, install_model


def _zip(path, members):
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    return hashlib.sha256(path.read_bytes()).hexdigest()


MODEL = {"vosk-model-tiny/am/final.mdl": b"x" * 100, "vosk-model-tiny/conf/model.conf": b"c"}


def test_install_zip_with_correct_checksum(tmp_path):
    digest = _zip(tmp_path / "m.zip", MODEL)
    path = install_model(str(tmp_path / "m.zip"), digest.upper(), tmp_path / "models")
    assert path == tmp_path / "models" / "vosk-model-tiny"
    assert (path / "am" / "final.mdl").read_bytes() == b"x" * 100
    assert [p.name for p in (tmp_path / "models").iterdir()] == ["vosk-model-tiny"]


def test_wrong_checksum_installs_nothing(tmp_path):
    _zip(tmp_path / "m.zip", MODEL)
    with pytest.raises(ModelInstallError, match="checksum mismatch"):
        install_model(str(tmp_path / "m.zip"), "0" * 64, tmp_path / "models")
    assert list((tmp_path / "models").iterdir()) == []


@pytest.mark.parametrize("evil", ["../evil.txt", "/etc/evil.txt", "a/../../evil.txt"])
def test_zip_slip_is_refused(tmp_path, evil):
    digest = _zip(tmp_path / "m.zip", {**MODEL, evil: b"pwned"})
    with pytest.raises(ModelInstallError, match="unsafe path"):
        install_model(str(tmp_path / "m.zip"), digest, tmp_path / "models")
    assert not (tmp_path / "evil.txt").exists()
    assert list((tmp_path / "models").iterdir()) == []


def test_tar_with_symlink_is_refused(tmp_path):
    p = tmp_path / "m.tar.gz"
    with tarfile.open(p, "w:gz") as tf:
        info = tarfile.TarInfo("model/link")
        info.type = tarfile.SYMTYPE
        info.linkname = "/etc/passwd"
        tf.addfile(info)
    digest = hashlib.sha256(p.read_bytes()).hexdigest()
    with pytest.raises(ModelInstallError, match="link"):
        install_model(str(p), digest, tmp_path / "models")


def test_tar_install(tmp_path):
    p = tmp_path / "m.tar.gz"
    with tarfile.open(p, "w:gz") as tf:
        data = b"weights"
        info = tarfile.TarInfo("model-x/am/final.mdl")
        info.size = len(data)
        tf.addfile(info, io.BytesIO(data))
    digest = hashlib.sha256(p.read_bytes()).hexdigest()
    assert (install_model(str(p), digest, tmp_path / "m") / "am/final.mdl").read_bytes() == data


def test_not_an_archive_and_bad_hex(tmp_path):
    p = tmp_path / "x.bin"
    p.write_bytes(b"not an archive")
    with pytest.raises(ModelInstallError, match="not a zip or tar"):
        install_model(str(p), hashlib.sha256(b"not an archive").hexdigest(), tmp_path / "m")
    with pytest.raises(ModelInstallError, match="64 hexadecimal"):
        install_model(str(p), "abc", tmp_path / "m")


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "appliance.cli", *args], capture_output=True,
                          text=True)


def test_cli_install_and_errors_are_one_line(tmp_path):
    digest = _zip(tmp_path / "m.zip", MODEL)
    ok = _cli("models", "install", str(tmp_path / "m.zip"), "--sha256", digest,
              "--models-dir", str(tmp_path / "models"))
    assert ok.returncode == 0 and "installed" in ok.stdout
    bad = _cli("models", "install", str(tmp_path / "m.zip"), "--sha256", "1" * 64,
               "--models-dir", str(tmp_path / "models"))
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "checksum mismatch" in bad.stderr and "Traceback" not in bad.stderr


def test_missing_vosk_model_names_the_install_command(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[speech]\nengine = "vosk"\nmodels_dir = "{tmp_path}"\n')
    wav = tmp_path / "s.wav"
    import numpy as np

    from appliance.speech.capture import write_wav

    write_wav(wav, np.zeros(1600, np.int16))
    r = _cli("transcribe", "--config", str(cfg), str(wav))
    assert r.returncode == 2
    assert "exovoice models install PATH_OR_URL --sha256 HEX" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
