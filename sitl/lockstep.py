"""The SITL's lockstep protocol, sans-IO: which state to send, when to step, when to resend.

Step k+1 is computed only after the actuator command stamped with step k's time arrived, so a run
is deterministic whatever the machine's load. The simulated clock stands still while the autopilot
reports itself disarmed (the vehicle rests at its start until it is armed, and after a disarm), so
that a mission starts from the same state however long the ground station took to upload it.
A datagram lost in either direction shows as silence: after `resend_after_s` the state is sent
again, and the autopilot answers a repeated step with the command it already computed. A step
whose result is not finite, or beyond float32's range (ODOMETRY's fields), or whose integration
raised an arithmetic error, is not taken: the state stays, SIM_FAULT says which step failed, and
the same state goes out again (never NaN, never a state that cannot be sent). A command that
cannot be decoded is dropped, counted (`LockstepStats.ignored_commands`), and said once.
With a sensor suite (`sitl.sensors`, `--sensors`), step k goes out as what the sensors deliver
at step k, closed by a HIL_SENSOR tick stamped k dt, instead of the exact state's ODOMETRY.
Time is passed in (wall-clock seconds); nothing here reads a clock or touches a socket.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

import numpy as np

from sitl.latency_histogram import LatencyHistogram
from wire.codec import FLOAT32_MAX, MavlinkMessage
from wire.errors import MessageError
from wire.messages import (
    ActuatorCommand,
    decode_actuator,
    dt_message,
    fault_message,
    full_scale_messages,
    odometry_message,
    speed_message,
)
from wire.records import TRUTH

if TYPE_CHECKING:  # a SITL without sensors imports nothing of them
    from sitl.sensors import SensorSuite


@dataclass
class LockstepStats:
    resends: int = 0
    stale_commands: int = 0
    faults: int = 0  # steps refused: their result was not finite or beyond float32, or raised
    ignored_commands: int = 0  # HIL_ACTUATOR_CONTROLS that could not be decoded
    # wall time from a state's send to the command that answers it (the autopilot's control
    # step plus two trips over the link), armed steps only
    command_latency: LatencyHistogram = field(default_factory=LatencyHistogram)


    def latency_text(self) -> str:
        """The command latency's p50 and p99, for the stop line ("" before any was measured)."""
        latency = self.command_latency
        p50, p99 = latency.percentile_s(50), latency.percentile_s(99)
        if p50 is None or p99 is None:
            return ""
        return f", command latency p50 {p50 * 1e3:.3f} ms p99 {p99 * 1e3:.3f} ms"


@dataclass
class Outgoing:
    to_autopilot: list = field(default_factory=list)
    to_truth: list = field(default_factory=list)
    said: list[str] = field(default_factory=list)  # lines for the process to print


class Actuators(Protocol):
    """Between the command and the plant (`sitl.thrusters.ThrusterBank`): `output(k, f)` is the
    force step k applies for the clipped command f, `taken()` commits the actuators' state once
    the step is taken."""

    def output(self, k: int, command: tuple[float, float]) -> tuple[float, float]: ...

    def taken(self) -> None: ...


StepFn = Callable[..., Sequence[float]]
"""step_fn(k, x, f, current) -> the next state: x a sequence of 6 floats (an array or a tuple,
whichever the function returns), f the (T_u, T_r) applied: the clipped command, through the
actuators when there are any, current (V_x, V_y)."""


class LockstepSimulator:
    """Owns the plant state and the step counter; the transport feeds it commands and time."""

    def __init__(
        self,
        x0: np.ndarray,
        dt_us: int,
        step_fn: StepFn,
        current_fn: Callable[[int], np.ndarray],
        limits: np.ndarray,
        speed: float = 1.0,
        # nine resends, not two, before the autopilot's 0.5 s SITL-loss failsafe (FS_SITL_TMO)
        # trips: on a 10 % lossy link three losses in a row come every few hundred steps
        resend_after_s: float = 0.05,
        paused_interval_s: float = 0.05,
        publish_truth: bool = True,
        sensors: SensorSuite | None = None,
        actuators: Actuators | None = None,  # None: the command acts at once and exactly
    ) -> None:
        if not 0 <= speed <= FLOAT32_MAX:  # NaN's pacing deadline would never come
            raise ValueError(f"speed must be >= 0 (0 = as fast as possible) and within "
                             f"float32 (SIM_SPEED), got {speed}")
        if not sendable(x0):
            raise ValueError(f"start state must be finite and within float32 (ODOMETRY), "
                             f"got {list(map(float, x0))}")
        self.x = np.array(x0, dtype=float)
        self.k = 0
        self.dt_us = dt_us
        self.step_fn = step_fn
        self.current_fn = current_fn
        self.limits = np.asarray(limits, dtype=float)
        self._limit_u, self._limit_r = float(self.limits[0]), float(self.limits[1])
        self.speed = speed
        self.publish_truth = publish_truth
        self.actuators = actuators
        self.resend_after_s = resend_after_s
        self.paused_interval_s = paused_interval_s
        self.stats = LockstepStats()
        self._last_sent_s: float | None = None
        self._next_send_s: float | None = None  # a send scheduled by pacing or pause
        self._pace_origin: tuple[float, int] | None = None
        self._current: tuple[int, np.ndarray] | None = None  # step k's current, once asked
        # with sensors, step k's messages (samples and the HIL_SENSOR tick) instead of the exact
        # state, measured once when first sent and resent as they were
        self.sensors = sensors
        self._sensed: tuple[int, list[MavlinkMessage]] | None = None

    @property
    def time_usec(self) -> int:
        return self.k * self.dt_us

    def start(self, now_s: float) -> Outgoing:
        """The autopilot is known: tell it the step and the pace, send it the current state."""
        return self._send_state(now_s, announce=True)

    def on_message(self, msg: MavlinkMessage, now_s: float) -> Outgoing:
        """One message from the autopilot: HIL_ACTUATOR_CONTROLS is its command (one that
        cannot be decoded is dropped, and said); the rest is not the lockstep's."""
        if msg.get_type() != "HIL_ACTUATOR_CONTROLS":
            return Outgoing()
        try:
            cmd = decode_actuator(msg)
        except MessageError as exc:
            self.stats.ignored_commands += 1
            first = self.stats.ignored_commands == 1
            return Outgoing(said=[f"ignored command: {exc} (further ones counted, not said)"]
                            if first else [])
        return self.on_command(cmd, now_s)

    def on_command(self, cmd: ActuatorCommand, now_s: float) -> Outgoing:
        out = Outgoing()
        if cmd.time_usec != self.time_usec or self._next_send_s is not None:
            # An answer to an earlier (resent) state, or one that is already being waited out.
            self.stats.stale_commands += 1
            return out
        if not cmd.armed:
            self._pace_origin = None
            self._next_send_s = now_s + self.paused_interval_s
            return out
        if self._last_sent_s is not None:
            self.stats.command_latency.add(now_s - self._last_sent_s)
        # the one clip of the command: HIL_ACTUATOR_CONTROLS are fractions of full scale, [-1, 1]
        n_u, n_r = float(cmd.normalized[0]), float(cmd.normalized[1])
        f = (min(max(n_u, -1.0), 1.0) * self._limit_u, min(max(n_r, -1.0), 1.0) * self._limit_r)
        if self.actuators is not None:
            f = self.actuators.output(self.k, f)
        current = self._step_current()
        try:
            x_next = self.step_fn(self.k, self.x, f, current)
        except (ArithmeticError, ValueError):  # an overflow or a domain error in the plant
            x_next = None
        if x_next is None or not sendable(x_next):
            self.stats.faults += 1
            out.to_autopilot.append(fault_message(self.k))
            out.to_autopilot.extend(self._send_state(now_s).to_autopilot)
            return out
        if self.publish_truth:
            out.to_truth.append(TRUTH.message(self.time_usec, [self.k, *self.x, *current, *f]))
        self.x = x_next
        self.k += 1
        if self.actuators is not None:
            self.actuators.taken()
        if self.speed == 0.0:
            out.to_autopilot.extend(self._send_state(now_s).to_autopilot)
            return out
        if self._pace_origin is None:
            self._pace_origin = (now_s, self.k - 1)
        origin_s, origin_k = self._pace_origin
        due = origin_s + (self.k - origin_k) * self.dt_us * 1e-6 / self.speed
        if due <= now_s:
            out.to_autopilot.extend(self._send_state(now_s).to_autopilot)
        else:
            self._next_send_s = due
        return out

    def tick(self, now_s: float) -> Outgoing:
        """Scheduled sends and resends after silence."""
        if self._next_send_s is not None:
            if now_s >= self._next_send_s:
                return self._send_state(now_s)
            return Outgoing()
        if self._last_sent_s is not None and now_s - self._last_sent_s >= self.resend_after_s:
            self.stats.resends += 1
            return self._send_state(now_s, announce=True)
        return Outgoing()

    def next_deadline(self) -> float | None:
        if self._next_send_s is not None:
            return self._next_send_s
        if self._last_sent_s is None:
            return None
        return self._last_sent_s + self.resend_after_s

    def _step_current(self) -> np.ndarray:
        if self._current is None or self._current[0] != self.k:
            self._current = (self.k, self.current_fn(self.k))  # asked once per step, in order
        return self._current[1]

    def _state_messages(self) -> list[MavlinkMessage]:
        """Step k as the autopilot learns it: the exact state (ODOMETRY), or with sensors what
        they deliver at step k, closed by its HIL_SENSOR tick (`sitl.sensors`)."""
        if self.sensors is None:
            return [odometry_message(self.time_usec, self.x)]
        if self._sensed is None or self._sensed[0] != self.k:
            current = self._step_current()
            self._sensed = (self.k, self.sensors.messages(
                self.k, tuple(map(float, self.x)), (float(current[0]), float(current[1]))))
        return self._sensed[1]

    def _send_state(self, now_s: float, announce: bool = False) -> Outgoing:
        self._last_sent_s = now_s
        self._next_send_s = None
        state = self._state_messages()
        if not announce:
            return Outgoing(to_autopilot=list(state))
        return Outgoing(to_autopilot=[dt_message(self.dt_us), speed_message(self.speed),
                                      *full_scale_messages(self.limits), *state])


def sendable(x: Sequence[float]) -> bool:
    """A state ODOMETRY can carry: every value finite and within float32's range."""
    return all(math.isfinite(v) and abs(v) <= FLOAT32_MAX for v in map(float, x))


class AutopilotWatch:
    """When the autopilot was last heard, and whether its silence has been said (once): a SITL
    keeps its state and waits for the same or another autopilot; time is passed in."""

    def __init__(self, silent_after_s: float) -> None:
        self.silent_after_s = silent_after_s
        self.heard_s: float | None = None
        self.silent = False

    def heard(self, now_s: float) -> float | None:
        """The autopilot spoke; how long it had been silent, if that silence was said."""
        back = None if not self.silent or self.heard_s is None else now_s - self.heard_s
        self.heard_s, self.silent = now_s, False
        return back

    def check(self, now_s: float) -> float | None:
        """How long the autopilot has been silent, when that has just crossed silent_after_s."""
        if self.silent or self.heard_s is None or now_s - self.heard_s < self.silent_after_s:
            return None
        self.silent = True
        return now_s - self.heard_s
