"""`python -m sitl --vehicle ropos`: the vehicle-dynamics process, lockstepped to one autopilot.

Listens on UDP (default 127.0.0.1:4560, PX4's simulator port). The first autopilot that sends a
datagram is the peer; from then on every step's state goes to it (see `sitl.lockstep`).
What raises in one receive, one message's handling or one message's encoding is contained
(`wire.faults`): counted, said once per cause on stderr, the counts in the stop line; the loop
goes on. Exits 0 after --max-steps, 2 for a bad argument, 128 + N after signal N (143 SIGTERM,
130 SIGINT).
"""

from __future__ import annotations

import argparse
import math
import queue
import select
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from sitl.current import CurrentField, GaussMarkovParams
from sitl.lockstep import AutopilotWatch, LockstepSimulator, Outgoing
from sitl.plant import Plant, initial_state
from sitl.sim_param_server import PARAM_MESSAGES, SimParams
from wire.cli import (
    floats,
    host_port,
    instance_number,
    instance_sitl_port,
    instance_system_id,
    join_negative_values,
)
from wire.codec import Codec, MavlinkMessage
from wire.console_log import add_verbosity_flags, process_logger, set_verbosity
from wire.errors import MessageError, VehicleFileError
from wire.faults import ENCODE, MESSAGE, RECEIVE, TIMESTAMP, FaultLog
from wire.links import Address, LinkSpec, UdpLink, spin_for
from wire.messages import dt_to_usec
from wire.records import fault_counter_messages, rx_counter_messages
from wire.shutdown import StopFlag, stop_requested_flag
from wire.signing import Signing, refusal_message
from wire.sim_params import SITL_COMPONENT_ID
from wire.spin_window import SpinWindow
from wire.vehicle import Vehicle, load_vehicle

SITL_SYSTEM_ID = 1  # instance 0's: `--instance N` makes it N + 1, its vehicle's
SPIN_START_S = 300e-6  # at --speed 0 the command is polled for this long until answer times
SPIN_CAP_S = 0.0005  # are known, and never longer
PEER_TIMEOUT_S = 2.0  # an autopilot silent this long may be replaced by another
COUNTERS_INTERVAL_S = 1.0  # the link's and the faults' counters to the truth listeners, as the
# autopilot streams its own (NAMED_VALUE_INT RX_* and ERR_<kind>)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sitl", description=__doc__.splitlines()[0])
    p.add_argument("--vehicle", default="ropos", help="bundled vehicle name or a .toml file")
    p.add_argument("--listen", default=None, type=host_port("--listen"),
                   help="HOST:PORT to listen on (default 127.0.0.1:4560 + N of --instance; "
                        "port 0: a free one)")
    p.add_argument("--instance", type=instance_number, default=0, metavar="N",
                   help="vehicle N of several (PX4's px4 -i N): listens on 4560 + N, system id "
                        "N + 1 (default 0)")
    p.add_argument("--truth", action="append", default=[],
                   type=host_port("--truth"),
                   help="also send ground truth (DEBUG_FLOAT_ARRAY 'TRUTH') to HOST:PORT")
    p.add_argument("--speed", type=float, default=1.0,
                   help="1 = wall-clock pace, N = N times faster, 0 = as fast as possible")
    p.add_argument("--current", default="0.05,-0.08",
                   type=floats(2, "--current"), help="V_x,V_y in m/s (NED)")
    p.add_argument("--start", default=None, type=floats(3, "--start"),
                   help="X,Y,PSI start pose in m, m, rad (default: the vehicle file's)")
    p.add_argument("--dt", type=float, default=0.03, help="step in s (whole microseconds)")
    p.add_argument("--integrator", choices=("bs3", "rk4"), default="bs3")
    p.add_argument("--gm-sigma", type=float, default=0.0,
                   help="Gauss-Markov current: stationary std in m/s per axis (0 = constant)")
    p.add_argument("--gm-tau", type=float, default=60.0, help="Gauss-Markov time constant in s")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the Gauss-Markov current and of the sensors' noise")
    p.add_argument("--sensors", default=None, metavar="PROFILE",
                   help="simulated sensors: a bundled profile name or a .toml file "
                        "(docs/sensors.md); without it the autopilot gets the exact state")
    p.add_argument("--origin", type=floats(3, "--origin"), default=None, metavar="LAT,LON,ALT",
                   help="local NED origin of the position fixes' lat/lon, as the autopilot's "
                        "--origin (default: the same default)")
    p.add_argument("--max-steps", type=int, default=None, help="stop after this many steps")
    p.add_argument("--signing-key-file", default=None, metavar="PATH",
                   help="MAVLink 2 signing with the key in PATH (64 hex characters, mode 600; "
                        "docs/security.md): the autopilot must use the same key")
    add_verbosity_flags(p)
    return p


@dataclass(frozen=True)
class _Setup:
    vehicle: Vehicle
    sim: LockstepSimulator
    dt_s: float
    sim_params: SimParams
    signing: Signing | None
    # the signing timestamp saver's failures, told from its thread, contained by the loop
    save_failures: queue.SimpleQueue[str] = field(default_factory=queue.SimpleQueue)


def _setup(args: argparse.Namespace) -> _Setup:
    """The simulator the command line asks for; raises VehicleFileError, MessageError or
    ValueError for a bad argument."""
    vehicle = load_vehicle(args.vehicle)
    dt_us = dt_to_usec(args.dt)
    if args.gm_sigma < 0:
        raise ValueError(f"--gm-sigma must be >= 0 (0: constant current), got {args.gm_sigma}")
    gm = GaussMarkovParams(args.gm_sigma, args.gm_tau) if args.gm_sigma > 0 else None
    field = CurrentField(args.current, gm, seed=args.seed)
    plant = Plant.from_vehicle(vehicle, args.integrator)
    dt_s = dt_us * 1e-6
    sensors = None
    if args.sensors is not None:  # imported only then: without them the SITL is as it was
        from sitl.sensors import SensorSuite
        from wire.geo import GeoOrigin
        from wire.sensor_profile import load_sensor_profile
        origin = GeoOrigin() if args.origin is None else GeoOrigin(*args.origin)
        sensors = SensorSuite(load_sensor_profile(args.sensors), dt_us, args.seed, origin)

    def current_at(k: int) -> np.ndarray:
        # the simulator asks once per step, in step order (a step is never recomputed)
        value = field.value()
        field.advance(dt_s)
        return value

    save_failures: queue.SimpleQueue[str] = queue.SimpleQueue()
    signing = (Signing.from_key_file(args.signing_key_file, on_save_failed=save_failures.put)
               if args.signing_key_file is not None else None)
    sim_params = SimParams(vehicle, dt_s, system_id=instance_system_id(args.instance),
                           component_id=SITL_COMPONENT_ID)
    sim = LockstepSimulator(
        initial_state(vehicle, args.start), dt_us,
        lambda k, x, f, v: plant.step_floats(k * dt_s, tuple(x), f[0], f[1], float(v[0]),
                                             float(v[1]), dt_s), current_at,
        vehicle.limits, speed=args.speed, publish_truth=bool(args.truth), sensors=sensors,
        actuators=sim_params.thrusters,
    )
    return _Setup(vehicle, sim, dt_s, sim_params, signing, save_failures)


LOG = process_logger("sitl")


def _say(text: str) -> None:
    LOG.info(f"sitl: {text}")


def _warn(text: str) -> None:
    LOG.warning(f"sitl: {text}")


class _Shell:
    """The UDP shell around the lockstep simulator: its link, the autopilot's watch, the loop."""

    def __init__(self, setup: _Setup, listen: Address, system_id: int,
                 truth: list[Address]) -> None:
        self.sim = setup.sim
        self.sim_params = setup.sim_params
        self.truth = truth
        self.faults = FaultLog()
        self.save_failures = setup.save_failures
        self.outgoing: list[Outgoing] = []
        self.watch = AutopilotWatch(PEER_TIMEOUT_S)  # says when the autopilot falls silent
        self.spin = SpinWindow(SPIN_START_S, SPIN_CAP_S)  # the state sent -> its command
        self.faults_told = 0
        self.started = time.monotonic()
        self.counters_due = self.started
        # one autopilot at a time; another takes over once it falls silent (raises OSError)
        self.link = UdpLink(LinkSpec("udpin", *listen),
                            Codec(system_id, SITL_COMPONENT_ID, signing=setup.signing),
                            peer_hold_s=PEER_TIMEOUT_S, on_peer=self._on_peer,
                            on_refused=self._on_refused,
                            on_signing_refused=lambda addr, verdict: LOG.warning(
                                refusal_message("sitl", verdict, addr)), on_too_many=_warn)

    def _on_peer(self, addr: Address) -> None:
        _say(f"autopilot at {addr[0]}:{addr[1]}")
        self.outgoing.append(self.sim.start(time.monotonic()))

    def _on_refused(self, addr: Address) -> None:
        peer = self.link.peer
        assert peer is not None
        _warn(f"ignoring {addr[0]}:{addr[1]}: serving the autopilot at {peer[0]}:{peer[1]}")

    def _timeout_s(self) -> float:
        due = self.sim.next_deadline()
        deadline = min(math.inf if due is None else due, self.link.flush_deadline())
        timeout = 0.5 if deadline == math.inf else max(0.0, deadline - time.monotonic())
        # at --speed 0 the command, when due within the window, is polled for before sleeping
        spin_s = self.spin.awaiting(time.monotonic()) if self.sim.speed == 0.0 else 0.0
        if spin_s > 0.0 and spin_for(self.link.sock, spin_s):
            timeout = 0.0
        return min(timeout, 0.5)

    def contain(self, kind: str, where: str, exc: BaseException | str) -> None:
        """Count a fault; say its cause on stderr the first time."""
        line = self.faults.record(kind, where, exc)
        if line is not None:
            _warn(line)

    def _send_one(self, msg: MavlinkMessage, to: Sequence[Address] | None = None,
                  now: float | None = None) -> bool:
        """Send (or, with `to`, queue) one message; one that cannot be encoded is contained."""
        try:
            if to is None:
                self.link.send(msg)
            else:
                self.link.queue_to(msg, to, now if now is not None else time.monotonic())
        except Exception as exc:
            self.contain(ENCODE, f"{msg.get_type()}", exc)
            return False
        return True

    def _receive(self) -> None:
        link = self.link
        try:
            msgs = link.receive(1)  # one a turn: no failed read a step
        except Exception as exc:
            self.contain(RECEIVE, "receive", exc)
            msgs = []
        for msg in msgs:
            if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
                self.spin.answered(time.monotonic())
            try:
                if msg.get_type() in PARAM_MESSAGES:  # between two steps: from step k on
                    self._on_param(msg)
                    continue
                self.outgoing.append(self.sim.on_message(msg, time.monotonic()))
            except Exception as exc:  # a bug in the lockstep: that message only
                self.contain(MESSAGE, f"{msg.get_type()}", exc)
        for out in self.outgoing:  # the next state at once, before the bookkeeping
            for msg in out.to_autopilot:
                if self._send_one(msg):
                    self.spin.sent(time.monotonic())
            out.to_autopilot.clear()
        back_s = self.watch.heard(time.monotonic()) if msgs else None
        if back_s is not None:
            _say(f"an autopilot again after {back_s:.1f} s of silence")

    def _on_param(self, msg: MavlinkMessage) -> None:
        answer = self.sim_params.handle(msg, self.sim.k)
        for text in answer.said:
            _say(text)
        # the change's text to the truth listeners too: what a recording of the truth keeps
        self.outgoing.append(Outgoing(to_autopilot=[*answer.replies, *answer.events],
                                      to_truth=list(answer.events) if self.truth else []))

    def _keep_time(self) -> None:
        sim, peer = self.sim, self.link.peer
        if peer is not None:
            self.outgoing.append(sim.tick(time.monotonic()))
            silent_s = self.watch.check(time.monotonic())
            if silent_s is not None:
                _warn(f"autopilot at {peer[0]}:{peer[1]} silent for {silent_s:.1f} s at step "
                     f"{sim.k}: waiting for an autopilot")
        if sim.stats.faults != self.faults_told:
            self.faults_told = sim.stats.faults
            _warn(f"step {sim.k} not taken: its state would not be finite "
                 f"({self.faults_told} so far)")

    def _send(self) -> None:
        now = time.monotonic()
        for out in self.outgoing:
            for text in out.said:
                _warn(text)
            for msg in out.to_autopilot:
                self._send_one(msg)
            for msg in out.to_truth:  # per-step records: queued, several to a datagram
                self._send_one(msg, self.truth, now)
        self.outgoing.clear()
        if self.truth and now >= self.counters_due:
            self.counters_due = now + COUNTERS_INTERVAL_S
            self._send_counters(now)
        self.link.flush(now)
        while not self.save_failures.empty():  # told from the saver's thread
            self.contain(TIMESTAMP, "signing timestamp not saved",
                         self.save_failures.get_nowait())

    def _send_counters(self, now: float) -> None:
        """What this SITL's link refused and what it contained, visible over MAVLink to its
        truth listeners (the only MAVLink peers it has besides the autopilot)."""
        t_ms = int((now - self.started) * 1000.0) & 0xFFFFFFFF
        for msg in (rx_counter_messages(self.link.counters, t_ms)
                    + fault_counter_messages(tuple(self.faults.nonzero()), t_ms)):
            self._send_one(msg, self.truth, now)

    def run(self, stop: StopFlag, max_steps: int | None) -> None:
        """Serve until a signal (its wake-up socket ends a wait at once) or `max_steps`."""
        while not stop():
            if max_steps is not None and self.sim.k >= max_steps:
                break
            try:
                readable, _, _ = select.select([self.link.sock, stop.wakeup], [], [],
                                               self._timeout_s())
            except InterruptedError:
                continue
            if stop.wakeup in readable:
                stop.drain()
            if self.link.sock in readable:
                self._receive()
            self._keep_time()
            self._send()


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(
        join_negative_values(sys.argv[1:] if argv is None else argv,
                             ("--current", "--start", "--origin")))
    set_verbosity(LOG, args)
    LOG.debug(f"sitl: options {vars(args)}")
    if args.listen is None:
        args.listen = ("127.0.0.1", instance_sitl_port(args.instance))
    try:
        setup = _setup(args)
    except (VehicleFileError, MessageError, ValueError) as exc:
        LOG.error(f"sitl: {exc}")
        return 2
    try:
        shell = _Shell(setup, args.listen, instance_system_id(args.instance), args.truth)
    except OSError as exc:
        LOG.error(f"sitl: cannot listen on {args.listen[0]}:{args.listen[1]}: {exc.strerror}")
        return 2
    stop = stop_requested_flag()
    host, port = shell.link.address
    sim = setup.sim
    _say(f"{setup.vehicle.name} listening on {host}:{port}, dt {setup.dt_s} s, "
         f"speed {args.speed}")
    if sim.sensors is not None:
        _say(sim.sensors.describe())
    try:
        shell.run(stop, args.max_steps)
    finally:
        shell.link.close()
        if setup.signing is not None:
            setup.signing.close()  # the last timestamp, for the next start
            while not setup.save_failures.empty():
                _warn(f"signing timestamp not saved: {setup.save_failures.get_nowait()}")
        faults = ", ".join(f"ERR_{kind} {n}" for kind, n in shell.faults.nonzero())
        ignored = sim.stats.ignored_commands
        _say(f"stopped at step {sim.k} (t = {sim.k * setup.dt_s:.2f} s), "
             f"{sim.stats.resends} resends{sim.stats.latency_text()}"
             + (f"; {ignored} commands ignored" if ignored else "")
             + (f"; faults contained: {faults}" if faults else ""))
    return stop.exit_code  # 143 after SIGTERM, 130 after SIGINT (wire.shutdown)


if __name__ == "__main__":
    sys.exit(main())
