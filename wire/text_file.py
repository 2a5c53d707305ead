"""A user's text file read whole: its bytes as UTF-8 text (or as TOML), or the caller's own error
naming the file and what was wrong (unreadable, the line with a byte that is not UTF-8, TOML that
does not parse), never a bare OSError, UnicodeDecodeError or TOMLDecodeError; and a bundled
file's name (a vehicle, a sensor profile) told from a path to the user's own."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any


def read_text(path: str | Path, error: type[Exception], what: str) -> str:
    """The text of `path`; `what` names the kind of file in the error ("vehicle file")."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot read {what}: {exc.strerror}") from exc
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise error(f"{path}: line {line}: not UTF-8 text (byte 0x{raw[exc.start]:02x}): "
                    f"not a {what}") from None


def read_toml(path: str | Path, error: type[Exception], what: str) -> dict[str, Any]:
    """The TOML table of `path` (the vehicle file, a sensor profile, a sweep spec)."""
    text = read_text(path, error, what)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from exc


def bundled_names(directory: Path) -> list[str]:
    """The names of the bundled TOML files in `directory`, sorted."""
    return sorted(p.stem for p in directory.glob("*.toml"))


def resolve_bundled(name_or_path: str | Path, directory: Path, error: type[Exception],
                    what: str) -> Path:
    """A bundled file's name (``ropos``) or a path to the user's own file; `what` names the kind
    in the error ("vehicle"), which lists the bundled ones."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or candidate.exists():
        return candidate
    bundled = directory / f"{name_or_path}.toml"
    if not bundled.exists():
        known = ", ".join(bundled_names(directory))
        raise error(f"unknown {what} {name_or_path!r}: bundled ones are {known}")
    return bundled
