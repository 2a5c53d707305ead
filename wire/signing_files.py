"""MAVLink 2 signing's files: the secret key (`load_key`: 64 hex characters that only its owner may
read) and the last timestamp used with it (`TimestampFile`, `KEYFILE.timestamp` beside the key,
shared under a lock by the processes using the key, never lowered), and `TimestampSaver`, which
saves it from a thread of its own so that no frame sent waits on the file. The protocol itself
is `wire.signing`.
"""

from __future__ import annotations

import os
import stat
import threading
from collections.abc import Callable
from pathlib import Path

from wire.errors import SigningError
from wire.shutdown import block_stop_signals_in_this_thread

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


class TimestampSaver:
    """Saves `value()` (the last timestamp used) to `store` every `interval_s`, from a thread of
    its own (`start`), and once more at `close`.

    Off the send path: saving takes the file's lock, which other processes using the key share,
    and an fsync, either of which can take longer than a lockstep step (or than FS_SITL_TMO); a
    frame sent meanwhile only reads the clock. A save that fails (a disk full or read-only, a
    file garbled by another process) leaves the file as it was, the last good value, and is
    told to `on_failed` (from the saver's thread: it must only note it); the next interval tries
    again. `failures` counts them.
    """

    def __init__(self, store: TimestampFile, value: Callable[[], int], interval_s: float,
                 on_failed: Callable[[str], None] | None = None) -> None:
        if not interval_s > 0:
            raise ValueError(f"save interval must be > 0 s, got {interval_s}")
        self.store = store
        self.interval_s = interval_s
        self.failures = 0
        self.saved: int | None = None  # the value the file holds after our last good save
        self._value = value
        self._on_failed = on_failed
        self._lock = threading.Lock()  # one save at a time: the thread's and close's
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="signing-timestamp-saver",
                                        daemon=True)
        self._thread.start()

    def _run(self) -> None:
        block_stop_signals_in_this_thread()  # a Ctrl-C is the main thread's to handle
        while not self._stop.wait(self.interval_s):
            self.save_now()

    def save_now(self) -> bool:
        """Save the value now (waiting for a save under way); False if it failed."""
        with self._lock:
            value = self._value()
            if value < 0 or value == self.saved:
                return True
            try:
                self.saved = self.store.save(value)
            except SigningError as exc:
                self.failures += 1
                if self._on_failed is not None:
                    self._on_failed(f"{exc}; the file keeps the last value saved")
                return False
            return True

    def close(self) -> bool:
        """Stop the thread (it ends after the save under way, if any) and save once more."""
        self._stop.set()
        return self.save_now()
