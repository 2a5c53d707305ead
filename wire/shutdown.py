"""Stop a process cleanly on SIGINT or SIGTERM: a flag its main loop polls, a socket that wakes
the loop, and the exit status the shell convention gives a process stopped by a signal.

A signal may be delivered to any thread of a process that does not block it (the signing
timestamp saver's, a library's); Python then runs the handler in the main thread only once that
thread executes bytecode again, which a `select` with no timeout, a `signal.pause()` or a bare
`wait()` would never do. So the handler is never the only wake-up: `signal.set_wakeup_fd`
makes the C-level handler, in whatever thread it runs, write the signal's number to a socket
the loops select on (`StopFlag.wakeup`); they wake at once and find the flag set.

Exit status: 128 + the signal's number (130 for SIGINT, 143 for SIGTERM), as a shell reports a
process killed by it, so a caller tells "stopped by a signal" from "finished" (0) and from
"failed" (1, 2).
"""

from __future__ import annotations

import signal
import socket
import threading

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def exit_status(signum: int) -> int:
    """The exit status of a process stopped by signal `signum`: 128 + its number."""
    return 128 + int(signum)


class StopFlag:
    """Set by SIGINT or SIGTERM (the first one's number is `signum`); calling it says whether
    one has come. `wakeup` is readable once a signal has come (drain it with `drain`)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self.wakeup, self._bell = socket.socketpair()
        self.wakeup.setblocking(False)
        self._bell.setblocking(False)

    def __call__(self) -> bool:
        return self.signum is not None

    @property
    def exit_code(self) -> int:
        """0 if no signal came, else `exit_status` of the first."""
        return 0 if self.signum is None else exit_status(self.signum)

    def handler(self, signum: int, frame: object) -> None:
        if self.signum is None:
            self.signum = signum

    def drain(self) -> None:
        """Empty the wake-up socket (it stays readable until drained)."""
        try:
            while self.wakeup.recv(64):
                pass
        except (BlockingIOError, InterruptedError):
            pass


def stop_requested_flag() -> StopFlag:
    """Install SIGINT/SIGTERM handlers that set the returned flag, and route every signal's
    wake-up to its socket (main thread only, as `signal.signal` requires)."""
    flag = StopFlag()
    install_wakeup(flag._bell)
    for sig in STOP_SIGNALS:
        signal.signal(sig, flag.handler)
    return flag


def install_wakeup(sock: socket.socket) -> None:
    """Make every signal's C-level handler write to `sock` (non-blocking), from any thread."""
    if threading.current_thread() is threading.main_thread():
        signal.set_wakeup_fd(sock.fileno(), warn_on_full_buffer=False)


def block_stop_signals_in_this_thread() -> None:
    """For a worker thread: SIGINT and SIGTERM go to the other threads (the main one), where
    the handler runs without waiting for this thread's work."""
    signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
