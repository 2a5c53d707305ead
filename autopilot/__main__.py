"""`python -m autopilot --vehicle ropos --controller qv`: the tracking autopilot process.

Connects to the SITL (default 127.0.0.1:4560) and serves ground stations over UDP: by default it
sends to 127.0.0.1:14550 (QGroundControl, MAVProxy) and 127.0.0.1:14540 (the API port, where the
per-step telemetry goes from the start); `--gcs URL` (repeatable) replaces both.
"""

from __future__ import annotations

import argparse
import math
import selectors
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from autopilot.controller import diagonal_model
from autopilot.message_builders import heartbeat_message
from autopilot.node import COMPONENT_ID, SYSTEM_ID, AutopilotNode, Outbox
from autopilot.sitl_intake import SitlIntake, SitlRefused
from wire.cli import (
    floats,
    host_port,
    instance_api_port,
    instance_number,
    instance_sitl_port,
    instance_system_id,
    join_negative_values,
)
from wire.codec import Codec, MavlinkMessage, mavlink
from wire.errors import LinkError, MessageError, VehicleFileError, WireError
from wire.geo import GeoOrigin
from wire.links import (
    COMMAND_BUFFER_BYTES,
    LinkSpec,
    UdpLink,
    parse_link,
    rx_counters,
    spin_for,
)
from wire.modes import LAW_NAMES
from wire.shutdown import stop_requested_flag
from wire.signing import Signing, Verdict, refusal_message
from wire.spin_window import SpinWindow
from wire.vehicle import Vehicle, VehicleFile, load_vehicle_file

SPIN_START_S = 150e-6  # the next state is polled for this long until answer times are known
SPIN_CAP_S = 0.002  # and never longer (a paced lockstep answers in tens of ms: no polling)
GCS_DATAGRAMS_PER_TURN = 16  # then the SITL link is served again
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
    return p


def from_ground_station(msg: MavlinkMessage, system_id: int = SYSTEM_ID) -> bool:
    """Not our own echo (our system, component 1 or 191): may make its sender a link's peer."""
    return not (msg.get_srcSystem() == system_id and msg.get_srcComponent() in (
        COMPONENT_ID, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER))


@dataclass(frozen=True)
class _Setup:
    """What the command line asks for, checked: the vehicle, the links, the signing key."""

    file: VehicleFile
    model: Vehicle
    origin: GeoOrigin
    system_id: int
    sitl: LinkSpec
    gcs: list[LinkSpec]
    api: set[LinkSpec]
    signing: Signing | None


def _setup(args: argparse.Namespace) -> _Setup:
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
    signing = (Signing.from_key_file(args.signing_key_file)
               if args.signing_key_file is not None else None)
    return _Setup(file, diagonal_model(file.model) if args.ignore_m23 else file.model,
                  GeoOrigin(*args.origin), instance_system_id(args.instance),
                  LinkSpec("udpout", *sitl), specs, api_specs, signing)


def _say(text: str) -> None:
    print(f"autopilot: {text}", file=sys.stderr, flush=True)


def _say_refused(addr: tuple[str, int], verdict: Verdict) -> None:
    print(refusal_message("autopilot", verdict, addr), file=sys.stderr, flush=True)


class _Shell:
    """The UDP shell around the node: its links, what it sends where, the select loop."""

    def __init__(self, node: AutopilotNode, setup: _Setup) -> None:
        self.node = node
        self.system_id = setup.system_id
        codec = Codec(setup.system_id, COMPONENT_ID, signing=setup.signing)
        # signing link ids: 0 the SITL link, 1, 2, ... the ground-station links in order
        self.sitl_link = UdpLink(setup.sitl, codec, on_signing_refused=_say_refused)
        self.links = [UdpLink(s, Codec(setup.system_id, COMPONENT_ID, signing=setup.signing,
                                       link_id=i + 1),
                              adopt=lambda m: from_ground_station(m, setup.system_id),
                              recv_buffer_bytes=COMMAND_BUFFER_BYTES,
                              on_signing_refused=_say_refused)
                      for i, s in enumerate(setup.gcs)]
        self.selector = selectors.DefaultSelector()
        self.selector.register(self.sitl_link.sock, selectors.EVENT_READ, -1)
        for i, link in enumerate(self.links):
            self.selector.register(link.sock, selectors.EVENT_READ, i)
        self.intake = SitlIntake(node)
        self.spin = SpinWindow(SPIN_START_S, SPIN_CAP_S)  # the command sent -> the next state

    def dispatch(self, out: Outbox) -> None:
        for msg in out.to_sitl:
            self.sitl_link.send(msg)
        now = time.monotonic()
        for msg in out.telemetry:  # per-step records: queued, several to a datagram
            for i in self.node.telemetry_targets(msg):
                self.links[i].queue(msg, now)
        for msg in out.broadcast:
            for link in self.links:
                link.send(msg)
        for skip, msg in out.broadcast_except:
            for i, link in enumerate(self.links):
                if i not in skip:
                    link.send(msg)
        for i, msg in out.to_link:
            self.links[i].send(msg)

    def serve_sitl(self) -> None:
        # one datagram a turn: the lockstep sends one state and waits, so draining the socket
        # would cost a failed read every step; anything more waiting wakes the next select
        for msg in self.sitl_link.receive(1):
            now = time.monotonic()
            fed = self.intake.feed(msg)
            if fed.said is not None:
                _say(fed.said)
            self.dispatch(fed.out)
            if fed.obs is not None:
                self.spin.answered(now)
                self.dispatch(self.node.on_sitl(fed.obs, now))
                self.spin.sent(time.monotonic())
                self.dispatch(self.node.take_records())  # built once the command has gone

    def serve_gcs(self, i: int) -> None:
        for msg in self.links[i].receive(GCS_DATAGRAMS_PER_TURN):
            if not from_ground_station(msg, self.system_id):
                continue  # our own echo
            self.dispatch(self.node.on_gcs_from(i, msg, time.monotonic()))

    def run(self, stop_requested: Callable[[], bool]) -> None:
        """Serve until asked to stop; raises SitlRefused for a SITL of another scale."""
        node, links, next_sitl_hello = self.node, self.links, 0.0
        all_links = (self.sitl_link, *links)
        while not stop_requested():
            now = time.monotonic()
            if now >= next_sitl_hello:
                # so a SITL learns where we are, also one restarted after we started
                self.sitl_link.send(node.heartbeat())
                next_sitl_hello = now + (1.0 if self.intake.dt_us is not None else 0.5)
            flush_s = min(link.flush_deadline() for link in links) if links else math.inf
            timeout = max(0.0, min(node.next_deadline(), flush_s, now + 0.5) - now)
            # the next state, when it is due within the window, is polled for before sleeping:
            # waking costs more than the SITL's step
            spin_s = self.spin.awaiting(time.monotonic())
            if spin_s > 0.0 and spin_for(self.sitl_link.sock, spin_s):
                timeout = 0.0
            ready = {key.data for key, _ in self.selector.select(timeout)}
            # the lockstep first, and again after each ground-station link's share: a flood of
            # ground-station traffic delays a control step by one share at most
            if -1 in ready:
                self.serve_sitl()
            for i in sorted(ready - {-1}):
                self.serve_gcs(i)
                self.serve_sitl()
            now = time.monotonic()
            if now >= flush_s:
                for link in links:
                    link.flush(now)
            if now >= node.next_deadline():  # streams, failsafes, upload retries
                node.rx = rx_counters(all_links)
                self.dispatch(node.tick(now))

    def close(self) -> None:
        # so that ground stations know at once, not after a silence (a SIGKILL says nothing)
        goodbye = heartbeat_message(self.node.commander.mode, False, mavlink.MAV_STATE_POWEROFF)
        for link in self.links:
            link.send(goodbye)
        for link in (self.sitl_link, *self.links):
            link.close()


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(
        join_negative_values(sys.argv[1:] if argv is None else argv, ("--origin",)))
    try:
        setup = _setup(args)
    except (VehicleFileError, MessageError, LinkError, ValueError) as exc:
        print(f"autopilot: {exc}", file=sys.stderr)
        return 2
    try:
        node = AutopilotNode(setup.file, args.controller, model=setup.model,
                             eq42_factor=args.eq42 == "on",
                             anti_windup=args.anti_windup == "on", origin=setup.origin,
                             api_links=[i for i, s in enumerate(setup.gcs) if s in setup.api],
                             system_id=setup.system_id)
    except (WireError, ValueError) as exc:  # e.g. a value outside its parameter's range
        print(f"autopilot: {args.vehicle}: {exc}", file=sys.stderr)
        return 2
    node.defer_records = True  # the lockstep's command first, the per-step record after
    shell = _Shell(node, setup)
    stop_requested = stop_requested_flag()
    _say(f"{args.controller} on {setup.model.name}, SITL {setup.sitl.url}, links "
         f"{', '.join(s.url for s in setup.gcs)}, system id {setup.system_id}")
    try:
        shell.run(stop_requested)
    except SitlRefused as exc:
        _say(f"refusing the SITL at {setup.sitl.host}:{setup.sitl.port}: {exc}")
        return 2
    finally:
        shell.close()
        if setup.signing is not None:
            setup.signing.close()  # the last timestamp, for the next start
        _say(f"stopped after {node.steps_computed} control steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
