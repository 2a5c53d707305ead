"""SIGINT and SIGTERM as an exception for the ground station's commands, and the sections that a
signal must not cut in half.

A command runs inside `interruptible()`: either signal raises `RunInterrupted` where the main
thread then is, so every `finally` on the way out runs (the recording is closed, the vehicle
disarmed, the children stopped). What must happen whole (a telemetry sample moved from the queue
into the recording, a child started and remembered, the children's teardown) runs inside
`uninterrupted()`: a signal that comes meanwhile is held and raised when the outermost section
ends, not lost.

The handler itself decides, so a signal the interpreter has already caught but not yet handed
to Python when a section begins is held as well. (Blocking it in the OS with pthread_sigmask
would not do that, and every child started in a section would inherit the mask.)

A signal the kernel delivers to another thread (Rerun's, the signing timestamp saver's) runs the
handler only when the main thread next executes bytecode: `interruptible()` also routes every
signal's wake-up to `wakeup_socket()`, which the connection's waits select on, so the main
thread wakes at once. The command's exit status is `exit_status` of the signal (143 SIGTERM,
130 SIGINT).
"""

from __future__ import annotations

import signal
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from wire.shutdown import STOP_SIGNALS, exit_status, install_wakeup

__all__ = ["STOP_SIGNALS", "RunInterrupted", "exit_status", "interruptible", "uninterrupted",
           "wakeup_socket"]


class RunInterrupted(BaseException):
    """SIGINT or SIGTERM arrived; the message is the signal's name. `recording` is the file
    that was being written, closed complete, if there was one. A BaseException, like
    KeyboardInterrupt, so that no `except Exception` it passes through (pymavlink's parser is
    wrapped in one) can swallow it."""

    def __init__(self, signal_name: str) -> None:
        super().__init__(signal_name)
        self.recording: Path | None = None

    @property
    def exit_code(self) -> int:
        """The command's exit status: 128 + the signal's number (143 SIGTERM, 130 SIGINT)."""
        return exit_status(signal.Signals[str(self)].value)


class _Sections:
    """How deep the main thread is in uninterrupted sections, and what came meanwhile."""

    depth = 0
    held: list[str] = []  # noqa: RUF012 (one process-wide list, reset when raised)


def _on_stop_signal(signum: int, frame: object) -> None:
    name = signal.Signals(signum).name
    if _Sections.depth > 0:
        _Sections.held.append(name)
        return
    raise RunInterrupted(name)


class _Wakeup:
    """The socket pair every signal's wake-up byte goes to, once `interruptible()` has run."""

    readable: socket.socket | None = None
    written: socket.socket | None = None


def wakeup_socket() -> socket.socket | None:
    """Readable after any signal (once `interruptible()` has run; None before): a wait that
    selects on it wakes at once, whichever thread took the signal. The reader drains it."""
    return _Wakeup.readable


@contextmanager
def interruptible() -> Iterator[None]:
    """Turn SIGINT and SIGTERM into RunInterrupted for the block (main thread only)."""
    if _Wakeup.readable is None:
        _Wakeup.readable, _Wakeup.written = socket.socketpair()
        _Wakeup.readable.setblocking(False)
        _Wakeup.written.setblocking(False)
        install_wakeup(_Wakeup.written)
    previous = {sig: signal.signal(sig, _on_stop_signal) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


@contextmanager
def uninterrupted() -> Iterator[None]:
    """Hold SIGINT and SIGTERM until the outermost such block has ended, then raise the first
    as RunInterrupted."""
    _Sections.depth += 1
    try:
        yield
    finally:
        _Sections.depth -= 1
        if _Sections.depth == 0 and _Sections.held:
            name = _Sections.held[0]
            _Sections.held.clear()
            raise RunInterrupted(name)
