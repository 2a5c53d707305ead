"""`python -m groundstation report FILE.rrd ...`: the summary of each recording read back (and
of each vehicle of a fleet's file), as `run` prints it for the flight it recorded."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from analysis.summary import INPUTS, summarize
from groundstation.client import GroundStationError
from groundstation.recording import MissingSignalsError, RecordingData, read_recording
from groundstation.recording import signal as table_signal


def report(paths: Sequence[Path]) -> list[dict[str, object]]:
    """The summary of each recording, and of each vehicle of a fleet's recording."""
    out = []
    for path in paths:
        try:
            whole = read_recording(path)
        except (RuntimeError, ValueError) as exc:
            raise GroundStationError(f"{path}: not a readable Rerun recording: {exc}") from exc
        parts = [whole] if whole.run_info or not whole.vehicle_trees else [
            whole.vehicle(tree) for tree in whole.vehicle_trees]
        out += [_summary_of(data, path) for data in parts]
    return out


def _summary_of(data: RecordingData, path: Path) -> dict[str, object]:
    info = dict(data.run_info)
    if not info:
        raise GroundStationError(f"{path}: no run/info in the recording (not ours?)")
    try:
        series = data.values_of([table_signal(p) for p in INPUTS])
    except MissingSignalsError as exc:
        raise GroundStationError(f"{path}: {exc}") from None
    steps = data.scalars[INPUTS[0]].step
    t_s = (steps - steps[0]) * float(info["dt_s"])
    info["rrd"] = str(path)
    # the mission's step count as recorded (lost samples are gaps), else what is there
    info["steps"] = int(info.get("steps") or len(steps))
    return summarize(info, t_s, series)
