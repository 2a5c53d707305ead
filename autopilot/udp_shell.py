"""The autopilot process's UDP shell around the node: its links, what it sends where, the select
loop, and the onboard log fed with what it sends and served over LOG_* (the command line and
the start are `autopilot.__main__`'s)."""

from __future__ import annotations

import math
import queue
import selectors
import time
from dataclasses import dataclass, field

from autopilot.mavlink.log_server import LOG_MESSAGES
from autopilot.message_builders import heartbeat_message
from autopilot.node import COMPONENT_ID, SYSTEM_ID, AutopilotNode, Outbox
from autopilot.onboard_log import OnboardLog
from autopilot.sitl_intake import SitlIntake, SitlRefused
from wire.codec import Codec, MavlinkMessage, mavlink
from wire.console_log import process_logger
from wire.faults import ENCODE, MESSAGE, RECEIVE, TICK, TIMESTAMP
from wire.geo import GeoOrigin
from wire.links import COMMAND_BUFFER_BYTES, LinkSpec, UdpLink, rx_counters, spin_for
from wire.shutdown import StopFlag
from wire.signing import Signing, Verdict, refusal_message
from wire.spin_window import SpinWindow
from wire.vehicle import Vehicle, VehicleFile

SPIN_START_S = 150e-6  # the next state is polled for this long until answer times are known
SPIN_CAP_S = 0.0005  # and never longer (a paced lockstep answers in tens of ms: no polling)
GCS_DATAGRAMS_PER_TURN = 16  # then the SITL link is served again


def from_ground_station(msg: MavlinkMessage, system_id: int = SYSTEM_ID) -> bool:
    """Not our own echo (our system, component 1 or 191): may make its sender a link's peer."""
    return not (msg.get_srcSystem() == system_id and msg.get_srcComponent() in (
        COMPONENT_ID, mavlink.MAV_COMP_ID_ONBOARD_COMPUTER))


@dataclass(frozen=True)
class Setup:
    """What the command line asks for, checked: the vehicle, the links, the signing key."""

    file: VehicleFile
    model: Vehicle
    origin: GeoOrigin
    system_id: int
    sitl: LinkSpec
    gcs: list[LinkSpec]
    api: set[LinkSpec]
    signing: Signing | None
    # the signing timestamp saver's failures, told from its thread, contained by the loop
    save_failures: queue.SimpleQueue[str] = field(default_factory=queue.SimpleQueue)


LOG = process_logger("autopilot")


def say(text: str) -> None:
    LOG.info(f"autopilot: {text}")


def warn(text: str) -> None:
    LOG.warning(f"autopilot: {text}")


def say_refused(addr: tuple[str, int], verdict: Verdict) -> None:
    LOG.warning(refusal_message("autopilot", verdict, addr))


class UdpShell:
    """The UDP shell around the node: its links, what it sends where, the select loop.

    What raises in one link's receive, one message's handling or one message's encoding is
    contained by the node (`AutopilotNode.contain`): counted, said once, the loop goes on. Only
    a SITL of another actuator scale (SitlRefused) ends it."""

    def __init__(self, node: AutopilotNode, setup: Setup, stop: StopFlag,
                 log: OnboardLog) -> None:
        self.node = node
        self.log = log
        self.log_server = log.server(setup.system_id, COMPONENT_ID,
                                     lambda: node.commander.armed)
        self.system_id = setup.system_id
        self.stop = stop
        # what the savers' threads could not write: (fault kind, what, their failures)
        self.save_failures = [(TIMESTAMP, "signing timestamp not saved", setup.save_failures)]
        codec = Codec(setup.system_id, COMPONENT_ID, signing=setup.signing)
        # signing link ids: 0 the SITL link, 1, 2, ... the ground-station links in order
        # connected: a stranger's flood of this socket must never crowd out a SITL state
        self.sitl_link = UdpLink(setup.sitl, codec, on_signing_refused=say_refused,
                                 on_too_many=warn, connected=True)
        self.links = [UdpLink(s, Codec(setup.system_id, COMPONENT_ID, signing=setup.signing,
                                       link_id=i + 1),
                              adopt=lambda m: from_ground_station(m, setup.system_id),
                              recv_buffer_bytes=COMMAND_BUFFER_BYTES,
                              on_signing_refused=say_refused, on_too_many=warn)
                      for i, s in enumerate(setup.gcs)]
        self.selector = selectors.DefaultSelector()
        self.selector.register(self.sitl_link.sock, selectors.EVENT_READ, -1)
        for i, link in enumerate(self.links):
            self.selector.register(link.sock, selectors.EVENT_READ, i)
        # a signal wakes the loop at once, whichever thread the kernel gave it to
        self.selector.register(stop.wakeup, selectors.EVENT_READ, -2)
        self.intake = SitlIntake(node)
        self.spin = SpinWindow(SPIN_START_S, SPIN_CAP_S)  # the command sent -> the next state

    def dispatch(self, out: Outbox, *, nested: bool = False) -> None:
        """Send what the node asks; one that cannot be encoded is contained, the rest go."""
        for line in out.said:
            warn(line)
        failed = Outbox()

        def send(link: UdpLink, msg: MavlinkMessage, where: str, now: float | None = None
                 ) -> None:
            try:
                if now is None:
                    link.send(msg)
                else:
                    link.queue(msg, now)
            except Exception as exc:
                failed.extend(self.node.contain(ENCODE, f"{msg.get_type()} to {where}", exc))

        for msg in out.to_sitl:
            send(self.sitl_link, msg, "the SITL")
        try:  # the onboard log's copy, after the command, handed over without waiting
            logged = self.log.observe(out)
        except Exception as exc:
            logged = self.node.contain(ENCODE, "onboard log", exc)
        now = time.monotonic()
        for msg in out.telemetry:  # per-step records: queued, several to a datagram
            for i in self.node.telemetry_targets(msg):
                send(self.links[i], msg, f"link {i}", now)
        for msg in out.broadcast:
            for i, link in enumerate(self.links):
                send(link, msg, f"link {i}")
        for skip, msg in out.broadcast_except:
            for i, link in enumerate(self.links):
                if i not in skip:
                    send(link, msg, f"link {i}")
        for i, msg in out.to_link:
            send(self.links[i], msg, f"link {i}")
        if nested:  # the texts about a failed send failed too: stderr only, no loop
            for line in failed.said:
                warn(line)
        elif not failed.is_empty():
            self.dispatch(failed, nested=True)
        if not logged.is_empty():
            self.dispatch(logged, nested=nested)

    def _received(self, link: UdpLink, what: str, max_datagrams: int) -> list[MavlinkMessage]:
        try:
            return link.receive(max_datagrams)
        except Exception as exc:
            self.dispatch(self.node.contain(RECEIVE, f"{what} receive", exc))
            return []

    def serve_sitl(self) -> None:
        # one datagram a turn: the lockstep sends one state and waits, so draining the socket
        # would cost a failed read every step; anything more waiting wakes the next select
        for msg in self._received(self.sitl_link, "SITL link", 1):
            now = time.monotonic()
            try:
                fed = self.intake.feed(msg)
            except SitlRefused:
                raise
            except Exception as exc:
                self.dispatch(self.node.contain(MESSAGE, f"SITL {msg.get_type()}", exc))
                continue
            if fed.said is not None:
                say(fed.said)
            self.dispatch(fed.out)
            if fed.obs is not None:
                self.spin.answered(now)
                self.dispatch(self.node.on_sitl(fed.obs, now))
                self.spin.sent(time.monotonic())
                self.dispatch(self.node.take_records())  # built once the command has gone

    def serve_gcs(self, i: int) -> None:
        for msg in self._received(self.links[i], f"link {i}", GCS_DATAGRAMS_PER_TURN):
            if not from_ground_station(msg, self.system_id):
                continue  # our own echo
            if msg.get_type() in LOG_MESSAGES:
                self.serve_log(i, msg)
                continue
            self.dispatch(self.node.on_gcs_from(i, msg, time.monotonic()))

    def serve_log(self, i: int, msg: MavlinkMessage) -> None:
        """A LOG_* request: answered by the log server (the data go out from its ticks)."""
        try:
            replies = self.log_server.handle(msg, time.monotonic(), i)
        except Exception as exc:
            self.dispatch(self.node.contain(MESSAGE, f"{msg.get_type()} from link {i}", exc))
            return
        self.dispatch(Outbox(to_link=[(i, reply) for reply in replies]))

    def serve_log_tick(self, now: float) -> None:
        try:
            out = Outbox(to_link=self.log_server.tick(now))
        except Exception as exc:
            self.log_server.end()  # no retry of what raised at every turn
            out = self.node.contain(TICK, "log download", exc)
        self.dispatch(out)

    def _contain_save_failures(self) -> None:
        """The savers' failures (told from their threads): counted and said here."""
        for kind, what, failures in self.save_failures:
            while not failures.empty():
                try:
                    text = failures.get_nowait()
                except queue.Empty:
                    break
                self.dispatch(self.node.contain(kind, what, text))

    def run(self) -> None:
        """Serve until a signal asks to stop; raises SitlRefused for a SITL of another scale."""
        node, links, next_sitl_hello = self.node, self.links, 0.0
        all_links = (self.sitl_link, *links)
        while not self.stop():
            now = time.monotonic()
            if now >= next_sitl_hello:
                # so a SITL learns where we are, also one restarted after we started
                self.sitl_link.send(node.heartbeat())
                next_sitl_hello = now + (1.0 if self.intake.dt_us is not None else 0.5)
            flush_s = min(link.flush_deadline() for link in links) if links else math.inf
            timeout = max(0.0, min(node.next_deadline(), self.log_server.next_deadline(),
                                   flush_s, now + 0.5) - now)
            # the next state, when it is due within the window, is polled for before sleeping:
            # waking costs more than the SITL's step
            spin_s = self.spin.awaiting(time.monotonic())
            if spin_s > 0.0 and spin_for(self.sitl_link.sock, spin_s):
                timeout = 0.0
            ready = {key.data for key, _ in self.selector.select(timeout)}
            if -2 in ready:
                self.stop.drain()
            # the lockstep first, and again after each ground-station link's share: a flood of
            # ground-station traffic delays a control step by one share at most
            if -1 in ready:
                self.serve_sitl()
            for i in sorted(ready - {-1, -2}):
                self.serve_gcs(i)
                self.serve_sitl()
            self._contain_save_failures()
            now = time.monotonic()
            if now >= flush_s:
                for link in links:
                    link.flush(now)
            if now >= node.next_deadline():  # streams, failsafes, upload retries
                node.rx = rx_counters(all_links)
                self.dispatch(node.tick(now))
            if now >= self.log_server.next_deadline():  # a download's next burst
                self.serve_log_tick(now)

    def close(self) -> None:
        # so that ground stations know at once, not after a silence (a SIGKILL says nothing)
        goodbye = heartbeat_message(self.node.commander.mode, False, mavlink.MAV_STATE_POWEROFF)
        for link in self.links:
            try:
                link.send(goodbye)
            except Exception as exc:  # the way out goes on: every link is closed
                warn(f"goodbye HEARTBEAT not sent: {exc}")
        for link in (self.sitl_link, *self.links):
            link.close()
