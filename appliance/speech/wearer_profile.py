"""Per-wearer speech profiles: one folder per wearer under ``[speech] profiles_dir``.

Layout (``NAME`` is a symlink; the folder it points to is never changed after it is made):

    profiles_dir/
      NAME -> .NAME.20261217T180000-1a2b3c       the profile in use
      .NAME.20261217T180000-1a2b3c/
        profile.json      format, wearer, when, the sha256 of every other file
        model/            the embedding engine's adapted command model (command_model.{npz,json});
                          only when that engine was configured at enrollment, or asked for
        whisper_templates.npz   the whisper engine's templates of the takes (wearer_templates)
        takes/            the enrollment takes (WAV) and takes.csv
        report.json       before/after figures on the wearer's held-back takes

Why a symlink: a new profile is written completely into its own folder and then swapped in
with one ``rename`` of a symlink, which is atomic. An enrollment that is interrupted (power
cut, Ctrl-C) leaves the previous profile in use and a ``.partial`` folder that the next write
removes. Recordings are personal data: every folder is 0700 and every file 0600, owned by
the service user that wrote them, and nothing here sends them anywhere.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import secrets
import shutil
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

PROFILE_FORMAT = 1
PROFILE_FILE = "profile.json"
MODEL_DIR = "model"
TAKES_DIR = "takes"
REPORT_FILE = "report.json"
#: A plain identifier: it becomes a file name and a log word, so nothing else is allowed.
NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_-]{0,31}$")


class ProfileError(RuntimeError):
    """A wearer profile cannot be used: one line naming the file and the reason."""


def check_wearer_name(name: str) -> str:
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise ProfileError(f"wearer name {name!r} is not a plain identifier (a letter, then "
                           "up to 31 letters, digits, '_' or '-')")
    return name


@dataclass(frozen=True)
class WearerProfile:
    name: str
    path: Path  # the resolved folder
    meta: dict[str, Any]

    @property
    def model_dir(self) -> Path:
        return self.path / MODEL_DIR

    @property
    def has_model(self) -> bool:
        """Whether the embedding engine's adapted model is part of this profile (a profile
        made with the whisper engine has only its templates, unless asked for both)."""
        return self.model_dir.is_dir()

    @property
    def takes_dir(self) -> Path:
        return self.path / TAKES_DIR

    @property
    def report(self) -> dict[str, Any]:
        r = self.meta.get("report")
        return r if isinstance(r, dict) else {}


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _files(folder: Path) -> Iterator[Path]:
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name != PROFILE_FILE:
            yield p


def load_profile(profiles_dir: Path, name: str) -> WearerProfile:
    """The wearer's profile, checked end to end (every file against profile.json, the
    model against its own manifest); any failure is a ``ProfileError``."""
    from appliance.speech.command_model import CommandModelError, load_command_model

    check_wearer_name(name)
    link = profiles_dir / name
    if not link.exists():
        raise ProfileError(f"no profile for wearer {name!r} in {profiles_dir} "
                           f"(exovoice enroll --wearer {name} makes one)")
    folder = link.resolve()
    if folder.parent != profiles_dir.resolve():
        raise ProfileError(f"profile {link} points outside {profiles_dir}")
    meta_path = folder / PROFILE_FILE
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ProfileError(f"profile {link}: {PROFILE_FILE} missing") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProfileError(f"profile {link}: {PROFILE_FILE} unreadable ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format_version") != PROFILE_FORMAT:
        raise ProfileError(f"profile {link}: not a format {PROFILE_FORMAT} profile")
    if meta.get("wearer") != name:
        raise ProfileError(f"profile {link} is for wearer {meta.get('wearer')!r}, not {name!r}")
    recorded = meta.get("files")
    if not isinstance(recorded, dict) or not recorded:
        raise ProfileError(f"profile {link}: {PROFILE_FILE} lists no files")
    for rel, digest in recorded.items():
        p = folder / str(rel)
        if ".." in Path(str(rel)).parts or not p.is_file():
            raise ProfileError(f"profile {link}: {rel} missing")
        if _sha256(p) != digest:
            raise ProfileError(f"profile {link}: {rel} does not match its sha256 "
                               "(corrupt or altered)")
    # Every listed file matched its sha256 above, so a part that is absent was never made.
    _check_parts(folder, link)
    if (folder / MODEL_DIR).is_dir():
        try:
            load_command_model(folder / MODEL_DIR)
        except CommandModelError as exc:
            raise ProfileError(f"profile {link}: {exc}") from None
    return WearerProfile(name, folder, meta)


def _check_parts(folder: Path, shown: Path) -> None:
    from appliance.speech.wearer_templates import TEMPLATES_FILE

    if not (folder / MODEL_DIR).is_dir() and not (folder / TEMPLATES_FILE).is_file():
        raise ProfileError(f"profile {shown} has neither an adapted model nor Whisper templates")


def write_profile(profiles_dir: Path, name: str, build: Callable[[Path], dict[str, Any]]
                  ) -> WearerProfile:
    """Make a new profile for ``name``: ``build(folder)`` writes the model, takes and report
    into an empty folder and returns extra metadata; then the folder is sealed (checksums,
    permissions) and swapped in atomically. If ``build`` raises, nothing changes."""
    check_wearer_name(name)
    profiles_dir.mkdir(parents=True, exist_ok=True, mode=0o700)
    os.chmod(profiles_dir, 0o700)
    _remove_partials(profiles_dir, name)
    stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime()) + "-" + secrets.token_hex(3)
    final = profiles_dir / f".{name}.{stamp}"
    partial = profiles_dir / f".{name}.{stamp}.partial"
    partial.mkdir(mode=0o700)
    try:
        extra = build(partial)
        _check_parts(partial, profiles_dir / name)
        files = {str(p.relative_to(partial)): _sha256(p) for p in _files(partial)}
        meta = {"format_version": PROFILE_FORMAT, "wearer": name,
                "created_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "files": files, **extra}
        (partial / PROFILE_FILE).write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
        for p in partial.rglob("*"):
            os.chmod(p, 0o700 if p.is_dir() else 0o600)
            if p.is_file():
                with p.open("rb") as fh:
                    os.fsync(fh.fileno())
        os.rename(partial, final)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    link = profiles_dir / name
    old = link.resolve() if link.is_symlink() else None
    tmp_link = profiles_dir / f".{name}.link-{secrets.token_hex(3)}"
    os.symlink(final.name, tmp_link)
    os.replace(tmp_link, link)  # the atomic step: before it the old profile, after it the new
    _fsync_dir(profiles_dir)
    if old is not None and old != final and old.parent == profiles_dir.resolve():
        shutil.rmtree(old, ignore_errors=True)
    return load_profile(profiles_dir, name)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _remove_partials(profiles_dir: Path, name: str) -> None:
    for p in profiles_dir.glob(f".{name}.*.partial"):
        shutil.rmtree(p, ignore_errors=True)


def delete_profile(profiles_dir: Path, name: str) -> bool:
    """Remove the wearer's profile and every recording in it; False if there was none."""
    check_wearer_name(name)
    link = profiles_dir / name
    found = link.is_symlink() or link.exists()
    target = link.resolve() if link.is_symlink() else None
    if link.is_symlink():
        link.unlink()
    elif link.is_dir():
        shutil.rmtree(link)
    if target is not None and target.parent == profiles_dir.resolve():
        shutil.rmtree(target, ignore_errors=True)
    _remove_partials(profiles_dir, name)
    for p in profiles_dir.glob(f".{name}.*"):  # folders no link points to any more
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
            found = True
    return found


def list_profiles(profiles_dir: Path) -> list[tuple[str, WearerProfile | None, str]]:
    """(name, profile or None, why it is refused) for every wearer folder, by name."""
    out: list[tuple[str, WearerProfile | None, str]] = []
    if not profiles_dir.is_dir():
        return out
    for p in sorted(profiles_dir.iterdir()):
        if p.name.startswith(".") or not NAME_RE.match(p.name):
            continue
        try:
            out.append((p.name, load_profile(profiles_dir, p.name), ""))
        except ProfileError as exc:
            out.append((p.name, None, str(exc)))
    return out
