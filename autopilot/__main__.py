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
from collections.abc import Sequence

import numpy as np

from autopilot.controller import diagonal_model
from autopilot.message_builders import heartbeat_message
from autopilot.node import COMPONENT_ID, SYSTEM_ID, AutopilotNode, Outbox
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
from wire.messages import (
    decode_odometry,
    full_scale_index,
    full_scale_mismatch,
    is_dt_message,
    is_fault_message,
    is_speed_message,
)
from wire.modes import CONTROLLERS
from wire.shutdown import stop_requested_flag
from wire.signing import Signing, Verdict, refusal_message
from wire.vehicle import load_vehicle_file


class SitlRefused(Exception):
    """The SITL is not one this autopilot may drive (its actuator scale differs)."""


HOT_S = 0.002  # a state answered this recently: the lockstep runs as fast as it can
SPIN_S = 150e-6  # then the next state is polled for this long before the loop sleeps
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
    p.add_argument("--controller", choices=CONTROLLERS, default="qv")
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


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(
        join_negative_values(sys.argv[1:] if argv is None else argv, ("--origin",)))
    try:
        file = load_vehicle_file(args.vehicle)
        model = diagonal_model(file.model) if args.ignore_m23 else file.model
        lat, lon, alt = args.origin
        system_id = instance_system_id(args.instance)
        if isinstance(args.sitl, _Default):
            args.sitl = ("127.0.0.1", instance_sitl_port(args.instance))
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
        sitl_spec = LinkSpec("udpout", *args.sitl)
        signing = (Signing.from_key_file(args.signing_key_file)
                   if args.signing_key_file is not None else None)
    except (VehicleFileError, MessageError, LinkError, ValueError) as exc:
        print(f"autopilot: {exc}", file=sys.stderr)
        return 2
    try:
        node = AutopilotNode(file, args.controller, model=model, eq42_factor=args.eq42 == "on",
                             anti_windup=args.anti_windup == "on",
                             origin=GeoOrigin(lat, lon, alt),
                             api_links=[i for i, s in enumerate(specs) if s in api_specs],
                             system_id=system_id)
    except (WireError, ValueError) as exc:  # e.g. a value outside its parameter's range
        print(f"autopilot: {args.vehicle}: {exc}", file=sys.stderr)
        return 2
    node.defer_records = True  # the lockstep's command first, the per-step record after

    def say_refused(addr: tuple[str, int], verdict: Verdict) -> None:
        print(refusal_message("autopilot", verdict, addr), file=sys.stderr, flush=True)

    # signing link ids: 0 the SITL link, 1, 2, ... the ground-station links in order
    sitl_link = UdpLink(sitl_spec, Codec(system_id, COMPONENT_ID, signing=signing),
                        on_signing_refused=say_refused)
    links = [UdpLink(s, Codec(system_id, COMPONENT_ID, signing=signing, link_id=i + 1),
                     adopt=lambda m: from_ground_station(m, system_id),
                     recv_buffer_bytes=COMMAND_BUFFER_BYTES,
                     on_signing_refused=say_refused)
             for i, s in enumerate(specs)]
    selector = selectors.DefaultSelector()
    selector.register(sitl_link.sock, selectors.EVENT_READ, -1)
    for i, link in enumerate(links):
        selector.register(link.sock, selectors.EVENT_READ, i)

    stop_requested = stop_requested_flag()

    def dispatch(out: Outbox) -> None:
        for msg in out.to_sitl:
            sitl_link.send(msg)
        now = time.monotonic()
        for msg in out.telemetry:  # per-step records: queued, several to a datagram
            for i in node.telemetry_targets(msg):
                links[i].queue(msg, now)
        for msg in out.broadcast:
            for link in links:
                link.send(msg)
        for skip, msg in out.broadcast_except:
            for i, link in enumerate(links):
                if i not in skip:
                    link.send(msg)
        for i, msg in out.to_link:
            links[i].send(msg)

    print(f"autopilot: {args.controller} on {model.name}, SITL {sitl_spec.url}, links "
          f"{', '.join(s.url for s in specs)}, system id {system_id}", file=sys.stderr,
          flush=True)
    dt_us: int | None = None  # the SITL's step, learnt from its DT_US announcement
    next_sitl_hello = 0.0

    full_scale: list[float | None] = [None, None]  # the SITL's SIM_FS_U, SIM_FS_R
    last_state_s = [-math.inf]  # when the last state was answered

    def serve_sitl() -> None:
        nonlocal dt_us
        # one datagram a turn: the lockstep sends one state and waits, so draining the socket
        # would cost a failed read every step; anything more waiting wakes the next select
        for msg in sitl_link.receive(1):
            now = time.monotonic()
            index = full_scale_index(msg)
            if index is not None:
                full_scale[index] = float(msg.value)
                if None not in full_scale:
                    mismatch = full_scale_mismatch(np.array(full_scale), node.full_scale)
                    if mismatch is not None:
                        raise SitlRefused(mismatch)
                continue
            if is_fault_message(msg):
                dispatch(node.on_sitl_fault(int(msg.value)))
                continue
            if is_dt_message(msg):
                if msg.value != dt_us:
                    dt_us = int(msg.value)
                    node.set_dt_us(dt_us)
                    print(f"autopilot: SITL step {dt_us * 1e-6:g} s", file=sys.stderr, flush=True)
                continue
            if is_speed_message(msg):
                try:
                    node.sitl.set_speed(float(msg.value))
                except ValueError as exc:
                    print(f"autopilot: ignored SITL message: {exc}", file=sys.stderr)
                continue
            if msg.get_type() != "ODOMETRY" or dt_us is None or None in full_scale:
                continue  # not before the step and the actuator scale are known
            try:
                obs = decode_odometry(msg, dt_us)
            except MessageError as exc:
                print(f"autopilot: ignored SITL message: {exc}", file=sys.stderr)
                continue
            dispatch(node.on_sitl(obs, now))
            last_state_s[0] = now
            dispatch(node.take_records())  # built once the command has gone

    def serve_gcs(i: int) -> None:
        for msg in links[i].receive(GCS_DATAGRAMS_PER_TURN):
            if msg.get_srcSystem() == system_id and msg.get_srcComponent() in (
                    COMPONENT_ID, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER):
                continue  # our own echo
            dispatch(node.on_gcs_from(i, msg, time.monotonic()))

    all_links = (sitl_link, *links)
    try:
        while not stop_requested():
            now = time.monotonic()
            if now >= next_sitl_hello:
                # so a SITL learns where we are, also one restarted after we started
                sitl_link.send(node.heartbeat())
                next_sitl_hello = now + (1.0 if dt_us is not None else 0.5)
            flush_s = min(link.flush_deadline() for link in links) if links else math.inf
            timeout = max(0.0, min(node.next_deadline(), flush_s, now + 0.5) - now)
            # a lockstep running hot (a state answered within HOT_S) is waited for by polling a
            # little (SPIN_S) before sleeping: a wake-up costs more than the SITL's step
            if time.monotonic() - last_state_s[0] < HOT_S and spin_for(sitl_link.sock, SPIN_S):
                timeout = 0.0
            ready = {key.data for key, _ in selector.select(timeout)}
            # the lockstep first, and again after each ground-station link's share: a flood of
            # ground-station traffic delays a control step by one share at most
            if -1 in ready:
                serve_sitl()
            for i in sorted(ready - {-1}):
                serve_gcs(i)
                serve_sitl()
            now = time.monotonic()
            if now >= flush_s:
                for link in links:
                    link.flush(now)
            if now >= node.next_deadline():  # streams, failsafes, upload retries
                node.rx = rx_counters(all_links)
                dispatch(node.tick(now))
    except SitlRefused as exc:
        print(f"autopilot: refusing the SITL at {sitl_spec.host}:{sitl_spec.port}: {exc}",
              file=sys.stderr, flush=True)
        return 2
    finally:
        # so that ground stations know at once, not after a silence (a SIGKILL says nothing)
        goodbye = heartbeat_message(node.commander.mode, False, mavlink.MAV_STATE_POWEROFF)
        for link in links:
            link.send(goodbye)
        for link in (sitl_link, *links):
            link.close()
        if signing is not None:
            signing.close()  # the last timestamp, for the next start
        print(f"autopilot: stopped after {node.steps_computed} control steps", file=sys.stderr,
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
