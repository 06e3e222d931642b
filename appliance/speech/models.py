"""``exovoice models install PATH_OR_URL --sha256 HEX``: verify and unpack a model archive.

Vosk models are not on PyPI, and the device has no network in use, so a model arrives as an
archive (a file on the SD card, or a URL while building the image). The archive is untrusted:
its SHA-256 must match the one given before anything is unpacked, and members that would land
outside the models directory (absolute paths, "..", links) refuse the whole archive. Unpacking
goes to a temporary folder that is renamed into place, so a failed install leaves nothing.
"""

from __future__ import annotations

import hashlib
import shutil
import tarfile
import tempfile
import urllib.request
import zipfile
from pathlib import Path, PurePosixPath

CHUNK = 1 << 20


class ModelInstallError(RuntimeError):
    """One line for the user: checksum mismatch, unsafe member, unknown format."""


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        while chunk := fh.read(CHUNK):
            h.update(chunk)
    return h.hexdigest()


def _safe_member(name: str) -> PurePosixPath:
    p = PurePosixPath(name.replace("\\", "/"))
    if p.is_absolute() or ".." in p.parts or (p.parts and p.parts[0].endswith(":")):
        raise ModelInstallError(f"unsafe path in archive: {name!r} (refused)")
    return p


def _fetch(source: str, tmp: Path) -> Path:
    if source.startswith(("http://", "https://")):
        target = tmp / "download"
        try:
            with urllib.request.urlopen(source, timeout=60) as resp, target.open("wb") as out:
                shutil.copyfileobj(resp, out, CHUNK)
        except OSError as exc:
            raise ModelInstallError(f"cannot download {source}: {exc}") from None
        return target
    path = Path(source)
    if not path.is_file():
        raise ModelInstallError(f"{source}: no such file")
    return path


def _extract_zip(archive: Path, dest: Path) -> None:
    with zipfile.ZipFile(archive) as zf:
        for info in zf.infolist():
            rel = _safe_member(info.filename)
            if (info.external_attr >> 16) & 0o170000 == 0o120000:
                raise ModelInstallError(f"link in archive: {info.filename!r} (refused)")
            target = dest.joinpath(*rel.parts)
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            with zf.open(info) as src, target.open("wb") as out:
                shutil.copyfileobj(src, out, CHUNK)


def _extract_tar(archive: Path, dest: Path) -> None:
    with tarfile.open(archive) as tf:
        members = tf.getmembers()
        for m in members:
            _safe_member(m.name)
            if not (m.isfile() or m.isdir()):
                raise ModelInstallError(f"link or special file in archive: {m.name!r} (refused)")
        tf.extractall(dest, members=members, filter="data")


def install_model(source: str, sha256: str, models_dir: Path) -> Path:
    """Verify ``source`` against ``sha256``, unpack into ``models_dir``; return the model path."""
    expected = sha256.strip().lower()
    if len(expected) != 64 or any(c not in "0123456789abcdef" for c in expected):
        raise ModelInstallError("--sha256 must be 64 hexadecimal digits")
    models_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=models_dir, prefix=".install-") as tmp_name:
        tmp = Path(tmp_name)
        archive = _fetch(source, tmp)
        actual = sha256_of(archive)
        if actual != expected:
            raise ModelInstallError(
                f"checksum mismatch for {source}: expected {expected}, got {actual}; not installed")
        unpack = tmp / "unpack"
        unpack.mkdir()
        try:
            if zipfile.is_zipfile(archive):
                _extract_zip(archive, unpack)
            elif tarfile.is_tarfile(archive):
                _extract_tar(archive, unpack)
            else:
                raise ModelInstallError(f"{source}: not a zip or tar archive")
        except (zipfile.BadZipFile, tarfile.TarError, OSError) as exc:
            raise ModelInstallError(f"{source}: broken archive ({exc})") from None
        entries = [p for p in unpack.iterdir()]
        if len(entries) == 1 and entries[0].is_dir():
            root, name = entries[0], entries[0].name
        else:
            root, name = unpack, Path(source.rstrip("/").split("/")[-1]).name.split(".")[0]
        final = models_dir / name
        if final.exists():
            shutil.rmtree(final)
        root.rename(final)
    return final
