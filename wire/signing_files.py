"""MAVLink 2 signing's files: the secret key (`load_key`: 64 hex characters that only its owner may
read) and the last timestamp used with it (`TimestampFile`, `KEYFILE.timestamp` beside the key,
shared under a lock by the processes using the key, never lowered). The protocol itself is
`wire.signing`.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from wire.errors import SigningError

try:  # POSIX: processes sharing one timestamp file take turns
    import fcntl
except ImportError:  # pragma: no cover - not POSIX
    fcntl = None  # type: ignore[assignment]

KEY_BYTES = 32
_TIMESTAMP_WIDTH = 20  # digits in the timestamp file: one fixed-size write, never a short one


def timestamp_path(key_file: str | Path) -> Path:
    """Where the last timestamp used with `key_file` is kept: beside it, `KEYFILE.timestamp`."""
    key_file = Path(key_file)
    return key_file.with_name(key_file.name + ".timestamp")


def load_key(path: str | Path) -> bytes:
    """The 32-byte secret key in `path`: exactly 64 hex characters, optionally followed by one
    newline. On POSIX the file must be a regular file that neither group nor others may read,
    write or run (as ssh asks of a private key); otherwise `SigningError` says what to do."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError as exc:
        raise SigningError(f"signing key file {path}: cannot open: {exc.strerror}") from exc
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise SigningError(f"signing key file {path}: not a regular file")
        if os.name == "posix" and info.st_mode & 0o077:
            raise SigningError(
                f"signing key file {path}: group or others may access it (mode "
                f"{stat.S_IMODE(info.st_mode):04o}); make it private: chmod 600 {path}")
        raw = os.read(fd, 4 * KEY_BYTES)
    except OSError as exc:
        raise SigningError(f"signing key file {path}: cannot read: {exc.strerror}") from exc
    finally:
        os.close(fd)
    return parse_key(raw, str(path))


def parse_key(raw: bytes, where: str = "signing key") -> bytes:
    """The key from a key file's bytes (`where` names the file in the errors)."""
    text = raw[:-2] if raw.endswith(b"\r\n") else raw[:-1] if raw.endswith(b"\n") else raw
    want = 2 * KEY_BYTES
    if len(text) != want:
        more = " (only one newline may follow)" if text.rstrip() != text else ""
        raise SigningError(f"{where}: a signing key is {want} hex characters ({KEY_BYTES} "
                           f"bytes), the file holds {len(text)}{more}")
    for i, byte in enumerate(text):
        if chr(byte) not in "0123456789abcdefABCDEF":
            raise SigningError(f"{where}: character {i + 1} ({chr(byte)!r}) is not a hex digit")
    key = bytes.fromhex(text.decode("ascii"))
    if key == bytes(KEY_BYTES):
        raise SigningError(f"{where}: the key is all zeros, MAVLink's 'signing off' key: make a "
                           "random one (docs/security.md)")
    return key


class TimestampFile:
    """The last timestamp used, as one decimal number in a file. Several processes may share
    it (they take turns under a lock); a save never lowers the value in the file."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def load(self) -> int | None:
        """The stored timestamp; None when there is no file yet (or it is still empty)."""
        try:
            fd = os.open(self.path, os.O_RDONLY)
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise SigningError(f"signing timestamp file {self.path}: cannot open: "
                               f"{exc.strerror}") from exc
        try:
            _lock(fd, shared=True)
            return self._parse(os.read(fd, 256))
        finally:
            os.close(fd)

    def save(self, timestamp: int) -> int:
        """Store max(stored, timestamp); returns what the file now holds."""
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o600)
        except OSError as exc:
            raise SigningError(f"signing timestamp file {self.path}: cannot write: "
                               f"{exc.strerror} (it is kept beside the key file)") from exc
        try:
            _lock(fd, shared=False)
            stored = self._parse(os.read(fd, 256))
            value = max(timestamp, -1 if stored is None else stored)
            os.pwrite(fd, f"{value:0{_TIMESTAMP_WIDTH}d}\n".encode("ascii"), 0)
            os.ftruncate(fd, _TIMESTAMP_WIDTH + 1)
            os.fsync(fd)
            return value
        except OSError as exc:
            raise SigningError(f"signing timestamp file {self.path}: cannot write: "
                               f"{exc.strerror}") from exc
        finally:
            os.close(fd)

    def _parse(self, raw: bytes) -> int | None:
        text = raw.strip()
        if not text:
            return None
        if not text.isdigit():
            raise SigningError(
                f"signing timestamp file {self.path}: not a timestamp (a whole number of 10 us "
                f"since 2015-01-01): {text[:40]!r}; remove it to start from the clock")
        return int(text)


def _lock(fd: int, *, shared: bool) -> None:
    if fcntl is not None:
        fcntl.flock(fd, fcntl.LOCK_SH if shared else fcntl.LOCK_EX)  # released by close
