"""`python -m autopilot --vehicle ropos --controller qv`: the tracking autopilot process.

Connects to the SITL (default 127.0.0.1:4560) and serves ground stations over UDP: by default it
sends to 127.0.0.1:14550 (QGroundControl, MAVProxy) and 127.0.0.1:14540 (the API port, where the
per-step telemetry goes from the start); `--gcs URL` (repeatable) replaces both. Parameters
start from the table's defaults, then `--defaults` files, then the kept file (`--params`), to
which every accepted change is written (`autopilot.param_file`).
"""

from __future__ import annotations

import argparse
import queue
import sys
from collections.abc import Sequence
from pathlib import Path

from autopilot.controller import diagonal_model
from autopilot.log_files import LogDirectory
from autopilot.navigation.tuning import tuning_for_profile
from autopilot.node import AutopilotNode
from autopilot.onboard_log import OnboardLog, flight_info
from autopilot.param_file import ParamKeeper, StartValues, start_values
from autopilot.param_table import param_specs, values_problem
from autopilot.sitl_intake import SitlRefused
from autopilot.state_dir import default_log_dir, default_params_file
from autopilot.udp_shell import LOG, Setup, UdpShell, say, warn
from wire.cli import (
    floats,
    host_port,
    instance_api_port,
    instance_number,
    instance_sitl_port,
    instance_system_id,
    join_negative_values,
)
from wire.console_log import add_verbosity_flags, set_verbosity
from wire.errors import LinkError, MessageError, VehicleFileError, WireError
from wire.faults import PARAMS
from wire.geo import GeoOrigin
from wire.links import (
    LinkSpec,
    parse_link,
)
from wire.modes import LAW_NAMES
from wire.sensor_profile import load_sensor_profile
from wire.shutdown import stop_requested_flag
from wire.signing import Signing
from wire.vehicle import load_vehicle_file

DEFAULT_GCS = ("udpout:127.0.0.1:14550", "udpout:127.0.0.1:14540")
API_PORT = 14540


class _Default(tuple):
    """An address the user did not give (argparse keeps a default that is not a string as it
    is): `--instance` moves it, an explicit one wins."""


def default_links(instance: int) -> tuple[str, str]:
    """Instance N's default links: QGroundControl's 14550 (shared) and its API port."""
    return (DEFAULT_GCS[0], f"udpout:127.0.0.1:{instance_api_port(instance)}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m autopilot", description=__doc__.splitlines()[0])
    p.add_argument("--vehicle", default="ropos", help="the model: bundled name or .toml file")
    p.add_argument("--controller", choices=LAW_NAMES, default="qv")
    p.add_argument("--ignore-m23", action="store_true",
                   help="model mismatch: the controller's model drops the inertial coupling m23")
    p.add_argument("--eq42", choices=("on", "off"), default="on",
                   help="QV: eq. (42)'s extra (l + Y23) factor on k_vy (default on, as printed)")
    p.add_argument("--anti-windup", choices=("on", "off"), default="on",
                   help="no integration while an actuator saturates (CTRL_AW; not in the seed; "
                        "default on)")
    p.add_argument("--sitl", default=_Default(("127.0.0.1", 4560)), type=host_port("--sitl"),
                   help="the SITL's HOST:PORT (default 127.0.0.1:4560 + N of --instance)")
    p.add_argument("--instance", type=instance_number, default=0, metavar="N",
                   help="vehicle N of several (PX4's px4 -i N): system id N + 1, the SITL on "
                        "4560 + N, the default links to 14550 and the API port 14540 + N")
    p.add_argument("--gcs", action="append", default=None, metavar="URL",
                   help="ground-station link, udpout:HOST:PORT or udpin:HOST:PORT (repeatable)")
    p.add_argument("--api", action="append", default=None, metavar="URL",
                   help="a link that gets per-step telemetry from the start (default: the "
                        "14540 link among the defaults); others ask with SET_MESSAGE_INTERVAL")
    default_origin = GeoOrigin()
    p.add_argument("--origin", type=floats(3, "--origin"),
                   default=(default_origin.lat_deg, default_origin.lon_deg, default_origin.alt_m),
                   help="LAT,LON,ALT of the local NED origin (GPS_GLOBAL_ORIGIN)")
    p.add_argument("--signing-key-file", default=None, metavar="PATH",
                   help="MAVLink 2 signing on every link with the key in PATH (64 hex "
                        "characters, mode 600; docs/security.md)")
    p.add_argument("--params", type=Path, default=None, metavar="FILE",
                   help="the kept parameters: loaded at start, every accepted change written "
                        "to it (default: params.parm in the instance's state directory)")
    p.add_argument("--defaults", action="append", default=[], metavar="FILE[,FILE...]",
                   help="parameter defaults from .parm files (ArduPilot's, MAVProxy's param "
                        "save), in order, before the kept file (repeatable)")
    p.add_argument("--sensors", default=None, metavar="PROFILE",
                   help="the sensor profile the SITL simulates (its --sensors): the navigation "
                        "filter's noise figures (docs/navigation.md)")
    p.add_argument("--log-dir", default=None, metavar="DIR",
                   help="where each armed flight's onboard log goes (default: the instance's "
                        "state directory, docs/recording.md)")
    add_verbosity_flags(p)
    return p


def _setup(args: argparse.Namespace) -> Setup:
    """Raises VehicleFileError, MessageError, LinkError or ValueError for a bad argument."""
    file = load_vehicle_file(args.vehicle)
    sitl = args.sitl
    if isinstance(sitl, _Default):
        sitl = ("127.0.0.1", instance_sitl_port(args.instance))
    if args.gcs is None:
        specs = [parse_link(u) for u in default_links(args.instance)]
        api_specs = {s for s in specs if s.port == instance_api_port(args.instance)}
    else:
        specs = [parse_link(u) for u in args.gcs]
        api_specs = set()
    for url in args.api or []:
        spec = parse_link(url)
        api_specs.add(spec)
        if spec not in specs:
            specs.append(spec)
    save_failures: queue.SimpleQueue[str] = queue.SimpleQueue()
    signing = (Signing.from_key_file(args.signing_key_file, on_save_failed=save_failures.put)
               if args.signing_key_file is not None else None)
    return Setup(file, diagonal_model(file.model) if args.ignore_m23 else file.model,
                  GeoOrigin(*args.origin), instance_system_id(args.instance),
                  LinkSpec("udpout", *sitl), specs, api_specs, signing, save_failures)


def _params_file(args: argparse.Namespace) -> Path:
    return default_params_file(args.instance) if args.params is None else args.params


def _start_values(args: argparse.Namespace, setup: Setup) -> StartValues:
    """The parameters' start values from the table, the `--defaults` files and the kept file,
    all checked by the table (ParamFileError naming the file and the line)."""
    specs = param_specs(args.controller, setup.file, model=setup.model,
                        eq42_factor=args.eq42 == "on", anti_windup=args.anti_windup == "on")
    defaults = [Path(p) for arg in args.defaults for p in arg.split(",") if p]
    return start_values(specs, defaults, _params_file(args),
                        lambda values: values_problem(values, setup.model))


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(
        join_negative_values(sys.argv[1:] if argv is None else argv, ("--origin",)))
    set_verbosity(LOG, args)
    LOG.debug(f"autopilot: options {vars(args)}")
    try:
        setup = _setup(args)
        start = _start_values(args, setup)  # a parameter file refused names file and line
    except (VehicleFileError, MessageError, LinkError, ValueError) as exc:
        LOG.error(f"autopilot: {exc}")
        return 2
    keep_failures: queue.SimpleQueue[str] = queue.SimpleQueue()
    keeper = ParamKeeper(_params_file(args), start.defaults,
                         [f"kept by python -m autopilot ({args.controller}, {setup.model.name}):"
                          " the values set that are not the defaults (MAVProxy: param load)"],
                         on_failed=keep_failures.put)
    try:
        node = AutopilotNode(setup.file, args.controller, model=setup.model,
                             eq42_factor=args.eq42 == "on",
                             anti_windup=args.anti_windup == "on", origin=setup.origin,
                             api_links=[i for i, s in enumerate(setup.gcs) if s in setup.api],
                             system_id=setup.system_id, param_values=start.values,
                             keep_params=keeper.keep)
        if args.sensors is not None:
            node.navigation.retune(tuning_for_profile(load_sensor_profile(args.sensors)))
    except (WireError, ValueError) as exc:  # e.g. a value outside its parameter's range
        keeper.close()
        LOG.error(f"autopilot: {args.vehicle}: {exc}")
        return 2
    node.defer_records = True  # the lockstep's command first, the per-step record after
    stop = stop_requested_flag()
    log_dir = default_log_dir(args.instance) if args.log_dir is None else args.log_dir
    log = OnboardLog(LogDirectory(log_dir), lambda: flight_info(node))
    shell = UdpShell(node, setup, stop, log)
    shell.save_failures.append((PARAMS, "parameters not kept", keep_failures))
    for line in start.said:
        say(f"parameters: {line}")
    say(f"{args.controller} on {setup.model.name}, SITL {setup.sitl.url}, links "
         f"{', '.join(s.url for s in setup.gcs)}, system id {setup.system_id}")
    try:
        shell.run()
    except SitlRefused as exc:
        LOG.error(f"autopilot: refusing the SITL at {setup.sitl.host}:{setup.sitl.port}: {exc}")
        return 2
    finally:
        shell.close()
        keeper.close()  # the last change, if still being written, is on disk before we exit
        while not keep_failures.empty():
            warn(f"parameters not kept: {keep_failures.get_nowait()}")
        for line in log.close():  # a flight still armed: its log closed and renamed
            say(line)
        if setup.signing is not None:
            setup.signing.close()  # the last timestamp, for the next start
            while not setup.save_failures.empty():
                warn(f"signing timestamp not saved: {setup.save_failures.get_nowait()}")
        faults = ", ".join(f"ERR_{kind} {n}" for kind, n in node.faults.nonzero())
        say(f"stopped after {node.steps_computed} control steps"
             + (f"; faults contained: {faults}" if faults else ""))
    return stop.exit_code  # 143 after SIGTERM, 130 after SIGINT (wire.shutdown)


if __name__ == "__main__":
    sys.exit(main())
