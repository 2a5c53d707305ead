"""One mission flown by the three real processes, through lossy relays or not: what
tests/test_lossy_link.py, tests/test_soak.py and benchmarks/soak.py share.

The SITL runs at `--speed 0`; with `links`, a relay (tests/relay.py) sits on the autopilot's SITL
link and one on its ground-station link, each with its own seed and fates. Truth goes straight
from the SITL to the ground station (not relayed), so the run's every plant step is seen. The
SITL is stopped only once it has computed `after_steps` steps past the mission (its truth record
of that step seen), and its own count of steps is read from its last line.
"""

from __future__ import annotations

import re
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import psutil

from groundstation.client import VehicleConnection
from groundstation.session import run_mission
from tests.process_helpers import spawned, start_autopilot, start_sitl
from tests.relay import LossyRelay
from wire.codec import mavlink
from wire.mission_items import LOCAL_SCALE, MissionItem
from wire.records import TRUTH


@dataclass(frozen=True)
class RelayFates:
    """One relay's seed and the probability of each fate (tests/relay.py)."""

    seed: int
    drop: float = 0.10
    duplicate: float = 0.05
    reorder: float = 0.05
    duplicate_first_telemetry: int = 0


@dataclass
class Flown:
    recording: Path
    summary: dict
    truth: dict[int, list[float]]  # every TRUTH record the SITL sent, by step
    truth_records: int
    sitl_steps: int  # the SITL's own count, from its last line
    relays: tuple[LossyRelay, LossyRelay] | None
    rss_mb: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    """(mission time s, resident MB) of the SITL and the autopilot, about once a wall second."""
    said: list[str] = field(default_factory=list)  # the vehicle's STATUSTEXTs
    sitl_stderr: str = ""


def _memory_sampler(procs: dict[str, psutil.Process], into: dict[str, list[tuple[float, float]]]
                    ) -> Callable[[float, float], None]:
    def sample(mission_s: float, duration_s: float) -> None:
        for name, proc in procs.items():
            into.setdefault(name, []).append((mission_s, proc.memory_info().rss / 1e6))
    return sample


def fly(tmp: Path, name: str, items: list[MissionItem],
        links: tuple[RelayFates, RelayFates] | None, labels: dict[str, str], *,
        after_steps: int = 1, sample_memory: bool = False,
        stall_timeout_s: float = 30.0, sitl_args: tuple[str, ...] = ()) -> Flown:
    """`items` flown and recorded to tmp/name.rrd; `links`: the SITL link's relay, then the
    ground-station link's; `sitl_args` after the SITL's own (`--speed 1` paces it)."""
    conn = VehicleConnection(("127.0.0.1", 0), {"truth": ("127.0.0.1", 0)})
    truth: list[dict[str, float]] = []
    conn.on_message(lambda m: truth.append(TRUTH.decode(m)) if TRUTH.matches(m) else None,
                    "truth")
    relays: tuple[LossyRelay, LossyRelay] | None = None
    out = tmp / f"{name}.rrd"
    rss: dict[str, list[tuple[float, float]]] = {}
    try:
        with spawned() as spawn:
            sitl, sitl_port = start_sitl(spawn, "--truth", f"127.0.0.1:{conn.extra_port('truth')}",
                                         *sitl_args)
            gcs_port = conn.port
            if links is not None:
                relays = tuple(LossyRelay(port, f.seed, drop=f.drop, duplicate=f.duplicate,
                                          reorder=f.reorder,
                                          duplicate_first_telemetry=f.duplicate_first_telemetry)
                               for port, f in zip((sitl_port, conn.port), links, strict=True))
                for relay in relays:
                    relay.start()
                sitl_port, gcs_port = relays[0].port, relays[1].port
            autopilot = start_autopilot(spawn, sitl_port, gcs_port, gcs_port)
            sampler = None
            if sample_memory:
                sampler = _memory_sampler({"sitl": psutil.Process(sitl.pid),
                                           "autopilot": psutil.Process(autopilot.pid)}, rss)
            summary = run_mission(conn, items, out, labels, with_truth=True, progress=sampler,
                                  stall_timeout_s=stall_timeout_s)
            # the station keeping after the mission: run_mission returns on the report of the
            # mission's end, which may come before the SITL has computed the steps after it
            last = int(summary["steps"]) + after_steps - 1
            deadline = time.monotonic() + stall_timeout_s
            while (not any(t["step"] > last for t in truth[-64:])
                   and time.monotonic() < deadline):
                conn.poll(0.1)
            sitl.terminate()
            _, err = sitl.communicate(timeout=30)
            assert sitl.returncode == 128 + signal.SIGTERM and b"Traceback" not in err, err
            sitl_steps = int(re.search(rb"stopped at step (\d+)", err).group(1))
            deadline = time.monotonic() + 10.0
            while len(truth) < sitl_steps and time.monotonic() < deadline:
                conn.poll(0.1)  # the truth records still in the socket
            said = list(conn.statustexts)
    finally:
        conn.close()
        for relay in relays or ():
            relay.stop()
    by_step = {round(t["step"]): [t[f] for f in TRUTH.fields] for t in truth}
    return Flown(out, summary, by_step, len(truth), sitl_steps, relays, rss, said,
                 err.decode(errors="replace"))


def box_items(first: MissionItem, start_ned_m: tuple[float, float], side_m: tuple[float, float],
              speed_m_s: float, laps: int) -> list[MissionItem]:
    """A long mission: home (`first`), the start point, the speed, then `laps` times around a
    box of `side_m` (north, east) from the start, back to the start each lap."""
    x0, y0 = start_ned_m
    corners = [(x0 + side_m[0], y0), (x0 + side_m[0], y0 + side_m[1]), (x0, y0 + side_m[1]),
               (x0, y0)]
    points = [(x0, y0)] + corners * laps

    def waypoint(seq: int, x_m: float, y_m: float) -> MissionItem:
        return MissionItem(seq=seq, frame=mavlink.MAV_FRAME_LOCAL_NED,
                           command=mavlink.MAV_CMD_NAV_WAYPOINT, current=0, autocontinue=1,
                           param1=0.0, param2=0.0, param3=0.0, param4=0.0,
                           x=round(x_m * LOCAL_SCALE), y=round(y_m * LOCAL_SCALE), z=0.0)

    items = [first, waypoint(1, *points[0]),
             MissionItem(seq=2, frame=mavlink.MAV_FRAME_MISSION,
                         command=mavlink.MAV_CMD_DO_CHANGE_SPEED, current=0, autocontinue=1,
                         param1=1.0, param2=speed_m_s, param3=-1.0, param4=0.0, x=0, y=0,
                         z=0.0)]
    for p in points[1:]:
        items.append(waypoint(len(items), *p))
    return items
