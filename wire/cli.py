"""Command-line value parsers shared by the processes' argument parsers (argparse `type=`)."""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence

from wire.errors import LinkError
from wire.links import Address, parse_host_port


def host_port(what: str) -> Callable[[str], Address]:
    """An argparse `type=` for HOST:PORT (port 0: any free one); `what` names the option."""

    def parse(text: str) -> Address:
        try:
            return parse_host_port(text, what)
        except LinkError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def floats(n: int, what: str) -> Callable[[str], tuple[float, ...]]:
    """An argparse `type=` for `n` comma-separated finite numbers."""

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(p) for p in text.split(","))
        except ValueError:
            values = ()
        if len(values) != n or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(
                f"{what} must be {n} comma-separated numbers, got {text!r}"
            )
        return values

    return parse


def positive_seconds(what: str) -> Callable[[str], float]:
    """An argparse `type=` for a finite duration above zero, in seconds."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{what} must be a number of seconds above 0, "
                                             f"got {text!r}")
        return value

    return parse


def join_negative_values(argv: Sequence[str], options: Sequence[str]) -> list[str]:
    """`--start -2,6,0` as `--start=-2,6,0`: argparse would take "-2,6,0" for an option."""
    out: list[str] = []
    items = list(argv)
    i = 0
    while i < len(items):
        if items[i] in options and i + 1 < len(items) and items[i + 1].startswith("-"):
            out.append(f"{items[i]}={items[i + 1]}")
            i += 2
        else:
            out.append(items[i])
            i += 1
    return out


# --- several vehicles on one machine: `--instance N` ------------------------------------------
# As PX4's `px4 -i N` (its sitl_multiple_run.sh): the simulator port, the API port and the
# MAVLink system id move with N, and every instance sends to the one QGroundControl port, where a
# ground station tells the vehicles apart by system id. docs/usage.md, "Several vehicles".
SITL_PORT = 4560  # PX4's simulator port
API_PORT = 14540  # PX4's offboard/API port (MAVSDK, MAVROS, the project's ground station)
QGC_PORT = 14550  # where QGroundControl and MAVProxy listen: shared by every instance
MAX_INSTANCE = 253  # system id 254; 255 is the ground station's


def instance_number(text: str) -> int:
    """An argparse `type=` for `--instance N`: a whole number 0 .. MAX_INSTANCE."""
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n <= MAX_INSTANCE:
        raise argparse.ArgumentTypeError(
            f"--instance must be a whole number 0 .. {MAX_INSTANCE}, got {text!r}")
    return n


def instance_sitl_port(n: int) -> int:
    return SITL_PORT + n


def instance_api_port(n: int) -> int:
    """14540 + N; from N = 10 on one more, so that no instance's API port is the shared 14550
    (PX4 gives instances 10 and up the one port 14549 instead)."""
    port = API_PORT + n
    return port + 1 if port >= QGC_PORT else port


def instance_system_id(n: int) -> int:
    """MAVLink system id N + 1 (PX4's MAV_SYS_ID, ArduPilot's SYSID_THISMAV with --auto-sysid)."""
    return n + 1
