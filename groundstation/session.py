"""One vehicle's recorded mission: the flight loop (`groundstation.flight`) with a fleet of one,
recorded to a file of its own.

Upload, AUTO, arm, record every control step until the mission ends. Only MAVLink reaches the
vehicle. The per-step telemetry (wire.records) becomes one row per control step of the
recording, by the recording's signal table; ground truth from the SITL's truth link, when given,
is recorded beside the autopilot's estimate. Which steps are the mission's, and what becomes of
a lost, repeated or late sample: `groundstation.mission_run`.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from groundstation.client import VehicleConnection
from groundstation.flight import (
    FleetMember,
    Flight,
    fly_and_summarise,
    prepare_flights,
)
from groundstation.recording import Recorder
from wire.mission_items import MissionItem


class OwnFile:
    """A single vehicle's recording: its own file, its paths at the root (and, with `live_url`,
    streamed to the Rerun viewer there)."""

    def __init__(self, path: Path, recording_name: str, live_url: str | None) -> None:
        self.recorder = Recorder(path, recording_name=recording_name, live_url=live_url)
        self.path = self.recorder.path

    def vehicle(self, tree: str) -> Recorder:
        return self.recorder

    def close(self) -> None:
        self.recorder.close()


def run_mission(
    conn: VehicleConnection,
    items: list[MissionItem],
    out_path: Path,
    labels: Mapping[str, str],
    with_truth: bool = False,
    progress: Callable[[float, float], None] | None = None,
    stall_timeout_s: float = 30.0,
    live_url: str | None = None,
) -> dict[str, object]:
    """Fly `items` and record them to `out_path` (and live to the Rerun viewer at `live_url`);
    returns the summary. The control step, the NED origin and the default mission speed are
    the vehicle's, learnt over MAVLink. A run may take as long as the mission does at the
    SITL's pace; it fails only when the control steps stop coming for `stall_timeout_s` of wall
    time. `progress(mission time, mission duration)` is told about once a wall second."""
    member = FleetMember(conn, items, dict(labels), with_truth)
    flights = prepare_flights([member], out_path, in_trees=False)

    def open_file(flights: Sequence[Flight]) -> OwnFile:
        return OwnFile(out_path, " ".join(labels.values()), live_url)

    def tell(flights: Sequence[Flight]) -> bool:
        (flight,) = flights
        if progress is None or not flight.run.recorded.t_s:
            return False
        progress(flight.mission_time_s, flight.duration_s)
        return True

    (summary,) = fly_and_summarise(flights, open_file, stall_timeout_s=stall_timeout_s,
                                   progress=tell)
    return summary


def print_progress(t_s: float, total_s: float) -> None:
    print(f"\r  mission time {t_s:7.1f} / {total_s:.1f} s", end="", file=sys.stderr, flush=True)
