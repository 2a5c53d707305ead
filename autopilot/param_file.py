"""Parameter files: `.parm` files read and checked against the parameter table, all or nothing,
and the autopilot's kept file written atomically, off the control loop.

One format, read and written (ArduPilot's `.parm`, which MAVProxy's `param save` writes and its
`param load` reads):

- one parameter a line, NAME and VALUE separated by blanks, a comma or '=' (ArduPilot's
  `AP_Param::parse_param_line` splits on ", =\\t"; MAVProxy's `mavparm.load` turns commas into
  blanks); `#` starts a comment anywhere on a line (MAVProxy); blank lines are skipped;
- VALUE a decimal number (MAVProxy writes `%f`) or a whole number in hex, `0x...` (both read it).

Refused, naming the file and the line, where ArduPilot would skip or guess: a line that is not
NAME VALUE (a third field, ArduPilot's `@READONLY` among them: nothing here is read-only), a name
the table does not have (ArduPilot ignores it; a misspelt gain would then silently fly the
default), a name given twice in one file, a value the table refuses (its range, a whole number,
its validator: `ParamSpec.checked`), bytes that are not UTF-8. A file with any such line gives
no value at all: nothing is half-loaded. A SIM_* line is skipped: it is the SITL's parameter,
which the autopilot lists and relays (so MAVProxy's `param save` writes it), set over MAVLink
only (docs/thrusters.md).

The kept file (`ParamKeeper`) holds the values that differ from the start-up defaults (the
table's, then the `--defaults` files'), as ArduPilot's storage holds only what was set: a value
set back to its default leaves the file, and a later `--defaults` still moves the others. Each
value is written as Python's shortest round-trip decimal of the float the store holds, so a
restart gives back the very same float.
"""

from __future__ import annotations

import errno
import math
import os
import re
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from autopilot.mavlink.params import ParamError, ParamRangeError, ParamSpec
from wire.shutdown import block_stop_signals_in_this_thread
from wire.sim_params import is_sim_param
from wire.text_file import read_text

_SEPARATORS = re.compile(r"[\s,=]+")
_DECIMAL = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?")
_HEX = re.compile(r"0[xX][0-9a-fA-F]+")


class ParamFileError(ParamError, ValueError):
    """A parameter file that cannot be used; the text names the file and, where one is to
    blame, the line."""


@dataclass(frozen=True)
class ParamLine:
    line: int  # 1-based
    name: str
    value: float


def _number(text: str) -> float | None:
    if _DECIMAL.fullmatch(text):
        return float(text)
    if _HEX.fullmatch(text):
        return float(int(text, 16))
    return None


def parse_param_text(text: str, where: str) -> list[ParamLine]:
    """The NAME VALUE lines of a `.parm` file's text (`where` names it in the errors); the
    names are not checked here."""
    out: list[ParamLine] = []
    first_line: dict[str, int] = {}
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = [f for f in _SEPARATORS.split(line) if f]
        if len(fields) != 2:
            raise ParamFileError(f"{where}: line {n}: expected NAME VALUE, got {line!r}")
        name, value_text = fields
        value = _number(value_text)
        if value is None:
            raise ParamFileError(f"{where}: line {n}: {name}: {value_text!r} is not a number")
        if name in first_line:
            raise ParamFileError(f"{where}: line {n}: {name} again (first on line "
                                 f"{first_line[name]})")
        first_line[name] = n
        out.append(ParamLine(n, name, value))
    return out


def read_param_file(path: str | Path, specs: Sequence[ParamSpec]) -> dict[str, float]:
    """{name: value} of the `.parm` file at `path`, every line checked against `specs`
    (`ParamFileError` at the first line that fails, and then no value at all)."""
    where = str(path)
    text = read_text(path, ParamFileError, "parameter file")
    by_name = {s.name: s for s in specs}
    values: dict[str, float] = {}
    for entry in parse_param_text(text, where):
        spec = by_name.get(entry.name)
        if spec is None and is_sim_param(entry.name):
            continue  # the SITL's (listed by the autopilot, so in a `param save`): not ours
        if spec is None:
            hint = (f" (did you mean {entry.name.upper()}?)"
                    if entry.name.upper() in by_name else "")
            raise ParamFileError(f"{where}: line {entry.line}: no parameter {entry.name}"
                                 f"{hint}; this autopilot's are listed in docs/protocol.md")
        try:
            values[entry.name] = spec.checked(entry.value)
        except ParamRangeError as exc:
            raise ParamFileError(f"{where}: line {entry.line}: {exc}") from None
    return values


def format_param_file(values: Mapping[str, float], header: Sequence[str] = ()) -> str:
    """A `.parm` file's text: `header` as comment lines, then one NAME VALUE line a value, the
    name padded to 16 as MAVProxy's `param save` pads it."""
    lines = [f"# {h}" for h in header]
    for name, value in values.items():
        if not math.isfinite(value):
            raise ParamError(f"{name}: {value!r} cannot be written to a parameter file")
        lines.append(f"{name:<16} {float(value)!r}")
    return "\n".join(lines) + "\n"


def write_atomic(path: Path, text: str) -> None:
    """`text` into `path` whole or not at all: a temporary file in the same directory, synced,
    renamed over `path` (POSIX rename is atomic), the directory synced so the rename lasts."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except FileExistsError:  # what mkdir says of a file in the way: say what is wrong
        raise NotADirectoryError(errno.ENOTDIR, f"{path.parent} is not a directory") from None
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        try:
            data = text.encode("utf-8")
            while data:
                data = data[os.write(fd, data):]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # the old file stands, and no half-written one beside it
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


@dataclass(frozen=True)
class StartValues:
    """The values an autopilot starts with and where they came from."""

    defaults: dict[str, float]  # the table's defaults, then the --defaults files, in order
    kept: dict[str, float]  # the kept file's values
    said: tuple[str, ...]  # one line a file read, for the log

    @property
    def values(self) -> dict[str, float]:
        return {**self.defaults, **self.kept}


def start_values(specs: Sequence[ParamSpec], defaults_files: Sequence[Path], kept_file: Path,
                 problem: Callable[[Mapping[str, float]], str | None]) -> StartValues:
    """The table's defaults, then each `--defaults` file, then the kept file (ArduPilot's order),
    each file checked line by line, then the whole set by `problem` (what the values cannot do
    together: the controller they build, ...). `ParamFileError` for the first fault; a kept file
    that does not exist yet gives nothing."""
    defaults = {s.name: s.default for s in specs}
    said = []
    for path in defaults_files:
        got = read_param_file(path, specs)
        defaults |= got
        said.append(f"{len(got)} defaults from {path}")
    kept: dict[str, float] = {}
    if kept_file.exists():
        kept = read_param_file(kept_file, specs)
        said.append(f"{len(kept)} kept in {kept_file}")
    result = StartValues(defaults, kept, tuple(said))
    why = problem(result.values)
    if why is not None:
        files = [str(p) for p in defaults_files] + ([str(kept_file)] if kept else [])
        raise ParamFileError(f"{', '.join(files)}: the values cannot be used together: {why}")
    return result


class ParamKeeper:
    """Keeps the values that differ from `defaults` in the file at `path`, written by a thread
    of its own (`keep` only hands it a snapshot).

    The control loop never waits on the disk: an fsync can take longer than a lockstep step.
    ArduPilot does the same, its AP_Param::save queueing the write for its storage thread. A
    change handed over while a write is under way is written next, with every change before
    it (the latest snapshot holds them all), so the file always ends on the last accepted value;
    `close` writes what is still pending before it returns. A write that fails (a disk full or
    read-only) leaves the previous file whole and is told to `on_failed` from the writer's
    thread (it must only note it); the next change tries again.
    """

    def __init__(self, path: Path, defaults: Mapping[str, float], header: Sequence[str],
                 on_failed: Callable[[str], None] | None = None) -> None:
        self.path = path
        self.writes = 0  # files written
        self.failures = 0
        self._defaults = dict(defaults)
        self._header = tuple(header)
        self._on_failed = on_failed
        self._pending: dict[str, float] | None = None
        self._cond = threading.Condition()
        self._busy = False
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="param-keeper", daemon=True)
        self._thread.start()

    def keep(self, values: Mapping[str, float]) -> None:
        """The store's values after an accepted change: written soon, by the thread."""
        changed = {n: v for n, v in values.items() if v != self._defaults.get(n)}
        with self._cond:
            self._pending = changed
            self._cond.notify_all()

    def flush(self, timeout_s: float | None = None) -> bool:
        """Wait until everything handed over is on disk (or `timeout_s`); True if it is."""
        with self._cond:
            return self._cond.wait_for(lambda: self._pending is None and not self._busy,
                                       timeout_s)

    def close(self) -> None:
        """Write what is pending, then stop the thread."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._thread.join()

    def _run(self) -> None:
        block_stop_signals_in_this_thread()  # a Ctrl-C is the main thread's to handle
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._pending is not None or self._closed)
                if self._pending is None:  # closed, nothing left
                    return
                values, self._pending, self._busy = self._pending, None, True
            self._write(values)
            with self._cond:
                self._busy = False
                self._cond.notify_all()

    def _write(self, values: Mapping[str, float]) -> None:
        try:
            write_atomic(self.path, format_param_file(values, self._header))
            self.writes += 1
        except (OSError, ParamError) as exc:
            self.failures += 1
            if self._on_failed is not None:
                reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
                self._on_failed(f"{self.path}: {reason}; the file keeps the values before")
