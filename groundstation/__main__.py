"""`python -m groundstation`: upload trajectories as MAVLink missions, record runs to Rerun.

  upload MISSION                 upload to a running autopilot (listening on --listen)
  download --out FILE            the autopilot's mission to FILE.plan (QGC JSON) or a WPL 110 file
  run MISSION --out FILE.rrd     upload, arm, record until the mission ends, print the summary
  report FILE.rrd [FILE.rrd ...] read recordings back and print the same summary (side by side)
  demo [--out FILE.rrd]          start SITL + autopilot, run the ROPOS sine mission with QV
  run M1 M2 ... --instance N     several vehicles at once (instances N, N+1, ...), one file
  record --out FILE.rrd          record a flight another ground station flies (MAVProxy, QGC),
                                 arm to disarm, sending nothing that changes the vehicle
  demo --vehicles N              N SITL + autopilot pairs at once, one file (also --fleet)
  paper [--out-dir DIR]          the seed's eight scenarios, with the paper's values beside ours
  sweep SPEC.toml --out-dir DIR  a grid or Monte Carlo sweep (docs/sweeps.md): runs
                                 `python -m studies.sweep` with the same arguments
  logs list|download N|erase     the vehicle's onboard logs (LOG_*), as MAVProxy's `log`

MISSION is `linear` or `sine` (the seed's trajectories) or a file: a QGroundControl `.plan`, any
other name a QGC WPL 110 file (`.waypoints`, `.txt`). Progress goes to
stderr, so `--json` output stays clean. `run`, `demo` and `paper` take `--connect [URL]`: the
recording also streams live to the Rerun viewer there (default: Rerun's own,
rerun+http://127.0.0.1:9876/proxy, where `.venv/bin/rerun` listens).
"""

from __future__ import annotations

import signal
import sys


def _exit_quietly(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)  # the shell's status of a process stopped by it


# Until main() installs the handlers that stop a running command cleanly, a Ctrl-C or SIGTERM
# (nothing started, nothing written; the imports below and the first of main's) ends the
# command without a traceback.
for _sig in (signal.SIGINT, signal.SIGTERM):
    signal.signal(_sig, _exit_quietly)

import argparse
import json
from collections.abc import Callable, Sequence
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

# what the parser needs; each command imports the rest (numpy, Rerun) when it runs, so that
# `--help` takes a tenth of a second (tests/test_lazy_imports.py holds it to that)
from groundstation.fleet_spec import DEMO_SCENARIOS, parse_fleet_spec
from groundstation.interrupts import RunInterrupted, exit_status, interruptible
from groundstation.recording import DEFAULT_VIEWER_URL, check_live_viewer
from wire.cli import (
    host_port,
    instance_api_port,
    instance_number,
    instance_system_id,
    positive_seconds,
)
from wire.console_log import add_verbosity_flags, process_logger, set_verbosity
from wire.faults import TIMESTAMP, FaultLog
from wire.modes import LAW_NAMES
from wire.signing import Signing

if TYPE_CHECKING:
    from groundstation.client import VehicleConnection

LOG = process_logger("groundstation")

_WAIT_TURN_S = 0.5  # a wait for a child returns to Python this often (signal handlers run)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m groundstation", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    listen = {"default": None, "type": host_port("--listen"),
              "help": "where to listen for the autopilot (default 127.0.0.1:14540, or the "
                      "API port of --instance: 14540 + N)"}
    instance = {"type": instance_number, "default": None, "metavar": "N",
                "help": "the vehicle is instance N (its --instance): listen on its API port "
                        "14540 + N and take only system id N + 1; several missions: instances "
                        "N, N + 1, ..."}
    connect = {"nargs": "?", "const": DEFAULT_VIEWER_URL, "default": None, "metavar": "URL",
               "help": "also stream the recording live to the Rerun viewer at URL (default "
                       f"{DEFAULT_VIEWER_URL})"}
    signing = {"default": None, "type": Path, "metavar": "PATH",
               "help": "MAVLink 2 signing with the key in PATH (64 hex characters, mode 600; "
                       "docs/security.md); demo and paper give it to their SITL and autopilot"}
    up = sub.add_parser("upload", help="upload a mission")
    up.add_argument("mission")
    up.add_argument("--listen", **listen)
    up.add_argument("--instance", **instance)
    up.add_argument("--signing-key-file", **signing)
    down = sub.add_parser("download", help="download the vehicle's mission to a file")
    down.add_argument("--out", required=True, type=Path,
                      help="FILE.plan (QGroundControl's JSON) or any other name: QGC WPL 110")
    down.add_argument("--listen", **listen)
    down.add_argument("--instance", **instance)
    down.add_argument("--signing-key-file", **signing)
    run = sub.add_parser("run", help="fly a mission and record it")
    run.add_argument("mission", nargs="+",
                     help="one per vehicle: several fly at once, into one recording")
    run.add_argument("--out", required=True, type=Path)
    run.add_argument("--json", action="store_true")
    run.add_argument("--listen", **{**listen, "action": "append"})
    run.add_argument("--instance", **instance)
    run.add_argument("--vehicle", action="append", default=None,
                     help="the vehicle's label in the summary (MAVLink does not carry the "
                          "vehicle file's name; default: unknown); one per mission, or one")
    run.add_argument("--truth", type=host_port("--truth"), action="append", default=None,
                     help="also listen here for the SITL's ground truth (its --truth); one per "
                          "mission")
    run.add_argument("--connect", **connect)
    run.add_argument("--signing-key-file", **signing)
    _add_record(sub.add_parser("record", help="record a flight another ground station flies"),
                {"--listen": listen, "--instance": instance, "--connect": connect,
                 "--signing-key-file": signing})
    rep = sub.add_parser("report", help="summaries of recordings")
    rep.add_argument("files", nargs="+", type=Path)
    rep.add_argument("--json", action="store_true")
    demo = sub.add_parser("demo", help="the ROPOS sine mission with QV, end to end")
    demo.add_argument("--out", type=Path, default=Path("runs/demo.rrd"))
    demo.add_argument("--json", action="store_true")
    demo.add_argument("--connect", **connect)
    demo.add_argument("--signing-key-file", **signing)
    demo.add_argument("--vehicles", type=int, default=1, metavar="N",
                      help="N vehicles at once, the seed's scenarios in turn (ROPOS sine QV, "
                           "XX AUV sine CL, ROPOS linear CL, XX AUV linear QV, ...)")
    demo.add_argument("--fleet", action="append", default=None, type=parse_fleet_spec,
                      metavar="VEHICLE:MISSION:CONTROLLER",
                      help="a vehicle of the fleet (repeatable; instead of --vehicles)")
    demo.add_argument("--speed", type=float, default=0.0,
                      help="the SITLs' --speed (default 0: as fast as possible)")
    paper = sub.add_parser("paper", help="the seed paper's eight scenarios")
    paper.add_argument("--out-dir", type=Path, default=Path("runs/paper"))
    paper.add_argument("--json", action="store_true")
    paper.add_argument("--connect", **connect)
    paper.add_argument("--signing-key-file", **signing)
    logs = sub.add_parser("logs", help="the vehicle's onboard logs: list, download, erase")
    logs.add_argument("action", choices=("list", "download", "erase"))
    logs.add_argument("number", nargs="?", type=int, help="download: the log's number")
    logs.add_argument("--out", type=Path, default=None,
                      help="download: the file (default logN.rrd here)")
    logs.add_argument("--listen", **listen)
    logs.add_argument("--instance", **instance)
    logs.add_argument("--signing-key-file", **signing)
    sweep = sub.add_parser("sweep", help="a sweep on the batch path (python -m studies.sweep)")
    sweep.add_argument("args", nargs=argparse.REMAINDER,
                       help="SPEC.toml --out-dir DIR [--format csv] [--scheduler ...]")
    add_verbosity_flags(p)
    return p


def _add_record(rec: argparse.ArgumentParser, shared: dict[str, dict[str, object]]) -> None:
    """`record`'s options; `shared`: those spelled as the other commands' are."""
    rec.add_argument("--out", required=True, type=Path)
    rec.add_argument("--json", action="store_true")
    rec.add_argument("--vehicle", default="unknown", help="the vehicle's label in the summary")
    rec.add_argument("--max-seconds", type=positive_seconds("--max-seconds"), metavar="S",
                     help="stop after S seconds of wall time, the recording complete up to there")
    for flag, spec in shared.items():
        rec.add_argument(flag, **spec)


def sweep(argv: Sequence[str]) -> int:
    """`python -m studies.sweep` as a child process (this layer may not import studies): its
    output and exit status pass through (a child stopped by signal N: 128 + N); a Ctrl-C
    reaches it from the terminal, a SIGTERM is passed on, and this process waits for it to
    stop, in waits that return to Python often enough for the handler to run whichever thread
    the signal was given to."""
    import subprocess

    child = subprocess.Popen([sys.executable, "-m", "studies.sweep", *argv])
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda signum, frame: child.terminate())
    while True:
        try:
            code = child.wait(timeout=_WAIT_TURN_S)
        except subprocess.TimeoutExpired:
            continue
        return code if code >= 0 else exit_status(-code)


def _print(summaries: list[dict[str, object]], as_json: bool, single: bool) -> None:
    from analysis.summary import format_table

    if as_json:
        print(json.dumps(summaries[0] if single else summaries, indent=2))
    else:
        print(format_table(summaries))


def demo(out: Path, live_url: str | None = None,
         signing: Signing | None = None, speed: float = 0.0) -> dict[str, object]:
    from groundstation.spawned_flight import fly

    return fly("ropos", "sine", "qv", out, live_url=live_url, signing=signing,
               sitl_args=["--speed", str(speed)] if speed else ())


def _listening(args: argparse.Namespace, signing: Signing | None) -> VehicleConnection:
    """A connection on --listen (or the API port of --instance), its port said on stderr."""
    from groundstation.client import VehicleConnection

    n = args.instance
    conn = VehicleConnection(
        args.listen or ("127.0.0.1", instance_api_port(n or 0)), signing=signing,
        system_id=None if n is None else instance_system_id(n))
    host, port = conn.sock.getsockname()
    LOG.info(f"groundstation: listening on {host}:{port}")
    return conn


def upload(args: argparse.Namespace, signing: Signing | None) -> None:
    from groundstation.missions import mission_from_argument

    items = mission_from_argument(args.mission)  # refused here, before any item is sent
    conn = _listening(args, signing)
    try:
        conn.wait_vehicle(ready=False)
        conn.upload(items)
    finally:
        conn.close()
    LOG.info(f"uploaded {len(items)} items")


def download(args: argparse.Namespace, signing: Signing | None) -> None:
    """`download --out FILE`: the vehicle's mission, written in the format FILE's name says."""
    from groundstation.missions import MissionFileError, save_mission_file

    if not args.out.parent.is_dir():  # said before the vehicle is asked, not after
        raise MissionFileError(f"{args.out}: no directory {args.out.parent}")
    conn = _listening(args, signing)
    try:
        conn.wait_vehicle(ready=False)
        items = list(conn.download())
    finally:
        conn.close()
    if not items:
        raise MissionFileError(f"the vehicle has no mission: {args.out} not written")
    save_mission_file(args.out, items)
    LOG.info(f"downloaded {len(items)} items to {args.out}")


def logs(args: argparse.Namespace, signing: Signing | None) -> None:
    """`logs ACTION`: the vehicle heard on --listen (or its instance's port)."""
    from groundstation.logs import logs_command

    conn = _listening(args, signing)
    try:
        logs_command(conn, args.action, args.number, args.out)
    finally:
        conn.close()


def run_one(args: argparse.Namespace, signing: Signing | None) -> dict[str, object]:
    """`run MISSION`: the vehicle already running, heard on --listen (or its instance's
    port); its controller asked for (CTRL_TYPE), its label given (--vehicle)."""
    from groundstation.client import VehicleConnection
    from groundstation.missions import mission_from_argument
    from groundstation.session import print_progress, run_mission

    (mission,), n = args.mission, args.instance
    if len(args.listen or ()) > 1 or len(args.truth or ()) > 1 or len(args.vehicle or ()) > 1:
        raise ValueError("one mission: give --listen, --truth, --vehicle once")
    items = mission_from_argument(mission)
    extra = {"truth": args.truth[0]} if args.truth else None
    listen = args.listen[0] if args.listen else ("127.0.0.1", instance_api_port(n or 0))
    conn = VehicleConnection(listen, extra, signing=signing,
                             system_id=None if n is None else instance_system_id(n))
    host, port = conn.sock.getsockname()
    LOG.info(f"groundstation: listening on {host}:{port}")
    try:
        conn.wait_vehicle()
        controller = LAW_NAMES[round(conn.read_param("CTRL_TYPE"))]
        return run_mission(
            conn, items, args.out,
            {"vehicle": (args.vehicle or ["unknown"])[0], "trajectory": Path(mission).stem,
             "controller": controller},
            with_truth=args.truth is not None, progress=print_progress, live_url=args.connect)
    finally:
        conn.close()


def record(args: argparse.Namespace, signing: Signing | None) -> dict[str, object]:
    """`record`: the vehicle heard on --listen (or its instance's port), watched."""
    from groundstation.observer import record_flight

    conn = _listening(args, signing)
    try:
        return record_flight(conn, args.out, vehicle=args.vehicle, max_seconds=args.max_seconds,
                             live_url=args.connect)
    finally:
        conn.close()


def run_command(args: argparse.Namespace, signing: Signing | None) -> None:
    """One command, its output printed (each imports what it needs)."""
    if args.command == "upload":
        upload(args, signing)
    elif args.command == "download":
        download(args, signing)
    elif args.command == "logs":
        logs(args, signing)
    elif args.command == "run" and len(args.mission) > 1:
        from groundstation.fleet import run_fleet

        _print(run_fleet(args.mission, args.out, instance=args.instance, listens=args.listen,
                         labels=args.vehicle, truths=args.truth, signing=signing,
                         live_url=args.connect), args.json, single=False)
    elif args.command == "run":
        _print([run_one(args, signing)], args.json, single=True)
    elif args.command == "record":
        _print([record(args, signing)], args.json, single=True)
    elif args.command == "report":
        from groundstation.report import report

        summaries = report(args.files)  # a fleet's file: one per vehicle
        _print(summaries, args.json, single=len(summaries) == 1)
    elif args.command == "demo" and (args.fleet or args.vehicles != 1):
        if args.vehicles < 1:
            raise ValueError(f"--vehicles must be at least 1, got {args.vehicles}")
        from groundstation.fleet import fly_local_fleet

        scenarios = args.fleet or [DEMO_SCENARIOS[i % len(DEMO_SCENARIOS)]
                                   for i in range(args.vehicles)]
        _print(fly_local_fleet(scenarios, args.out, speed=args.speed, live_url=args.connect,
                               signing=signing), args.json, single=False)
    elif args.command == "demo":
        _print([demo(args.out, args.connect, signing, args.speed)], args.json, single=True)
    elif args.command == "paper":
        from groundstation.paper import paper_json, paper_table, run_paper
        from groundstation.spawned_flight import fly

        summaries = run_paper(args.out_dir, partial(fly, live_url=args.connect, signing=signing))
        if args.json:
            print(json.dumps(paper_json(summaries), indent=2))
        else:
            print(paper_table(summaries))


def _save_failed_teller() -> Callable[[str], None]:
    """What the signing timestamp saver's thread calls on a failed save: said on stderr once
    per cause (it is called from that thread alone), counted."""
    faults = FaultLog()

    def tell(text: str) -> None:
        line = faults.record(TIMESTAMP, "signing timestamp not saved", text)
        if line is not None:
            LOG.warning(f"groundstation: {line}")

    return tell


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["sweep"] and argv[1:2] not in (["-h"], ["--help"]):
        return sweep(argv[1:])
    args = build_parser().parse_args(argv)
    set_verbosity(LOG, args)
    LOG.debug(f"groundstation: options {vars(args)}")
    from groundstation.client import GroundStationError
    from groundstation.missions import MissionFileError
    from groundstation.processes import ProcessError

    signing: Signing | None = None
    try:
        if getattr(args, "signing_key_file", None) is not None:
            signing = Signing.from_key_file(args.signing_key_file,
                                            on_save_failed=_save_failed_teller())
        if getattr(args, "connect", None) is not None:
            check_live_viewer(args.connect)  # before anything starts
        with interruptible():  # from here on a signal stops the command cleanly
            run_command(args, signing)
    except RunInterrupted as exc:
        kept = "" if exc.recording is None else f"; {exc.recording} is complete up to there"
        LOG.warning(f"\ngroundstation: stopped by {exc}{kept}")
        return exc.exit_code  # 143 after SIGTERM, 130 after SIGINT
    except (MissionFileError, GroundStationError, ProcessError, OSError, ValueError) as exc:
        LOG.error(f"groundstation: {exc}")
        return 1
    finally:
        if signing is not None:
            signing.close()  # the last timestamp, for the next start
    return 0


if __name__ == "__main__":
    sys.exit(main())
