"""Rerun (.rrd) recordings of SITL runs: written as they fly, read back for summaries.

Written for, and only readable by, rerun-sdk 0.41.0 (``.rrd`` files are not portable across
Rerun versions). Modules, each with one job:

- ``signal_table``: every recorded signal once (record field, entity path, unit, label, colour,
  view), and the map layers; everything below is derived from it.
- ``blueprint``: the default layout, the seed's figures (a)-(f).
- ``recorder``: the writer, ``Recorder``: rows buffered, sent in columns, to the sink it is given.
- ``sinks``: where a recording goes: a vehicle's own file (``FileSink``, and its live copy),
  the stream setup and the map's rotation and grid, written once.
- ``fleet_file``: one file of several vehicles (``FleetRecording``), each vehicle's tree
  written through its ``VehicleSink``.
- ``live``: the live view (``--connect``): the recording's copy for a running viewer, kept apart
  from the file (``LiveView``), and the URL's check before a run.
- ``reader``: ``read_recording``, the file read back with Rerun's own reader.

Entity paths, units and layout: docs/recording.md.
"""

from groundstation.recording.blueprint import default_blueprint
from groundstation.recording.live import DEFAULT_VIEWER_URL, LiveViewError, check_live_viewer
from groundstation.recording.reader import (
    EventRecord,
    MissingSignalsError,
    RecordingData,
    ScalarSeries,
    read_recording,
)
from groundstation.recording.recorder import DEFAULT_FLUSH_EVERY, Recorder
from groundstation.recording.signal_table import SIGNALS, Signal, signal
from groundstation.recording.sinks import APPLICATION_ID, FileSink, RecordingSink

__all__ = [
    "APPLICATION_ID",
    "DEFAULT_FLUSH_EVERY",
    "DEFAULT_VIEWER_URL",
    "SIGNALS",
    "EventRecord",
    "FileSink",
    "LiveViewError",
    "MissingSignalsError",
    "Recorder",
    "RecordingData",
    "RecordingSink",
    "ScalarSeries",
    "Signal",
    "check_live_viewer",
    "default_blueprint",
    "read_recording",
    "signal",
]
