"""Vehicle side of the MAVLink command protocol.

``CommandHandler`` answers every COMMAND_LONG / COMMAND_INT addressed to this vehicle with exactly
one COMMAND_ACK that echoes the command id and is targeted at the sender. What a command does is
not decided here: the caller supplies a registry
``{MAV_CMD: callback(CommandParams) -> MAV_RESULT}``.
Unknown commands are acked MAV_RESULT_UNSUPPORTED; a callback that raises ``CommandRejected`` gets
an ACK with its result and a STATUSTEXT with its reason; one that raises ``ValueError`` or
``ArithmeticError`` (a parameter it could not convert, e.g. ``int(NaN)``) gets MAV_RESULT_DENIED
the same way, and one that raises anything else (a bug) MAV_RESULT_FAILED, the fault told to
``on_fault``: every command is acked once, whatever its callback does. The callback also learns
the link the command came in on (``handle(..., link=)``), for commands that act on that link
only (MAVLink's MAV_CMD_SET_MESSAGE_INTERVAL). A retransmission (COMMAND_LONG with
``confirmation`` > 0 and the same command and parameters, from the same sender, shortly after) is
acked again with the first result without running the callback twice.

``set_mission_current_callback`` is the command route of MAV_CMD_DO_SET_MISSION_CURRENT onto a
mission server.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Protocol

from autopilot.message_builders import statustext_message
from wire.bounded import RecentMap
from wire.codec import MavlinkMessage, addressed_to, enum_name, mavlink
from wire.errors import WireError

__all__ = [
    "CommandCallback",
    "CommandHandler",
    "CommandOutcome",
    "CommandParams",
    "CommandRejected",
    "MissionCurrentSetter",
    "command_ack_message",
    "set_mission_current_callback",
]


SENDERS_MAX = 64  # senders whose last command is kept for retransmissions
_VALID_RESULTS = frozenset(
    v for v in mavlink.enums["MAV_RESULT"] if v != mavlink.MAV_RESULT_ENUM_END
)


class CommandRejected(WireError):
    """Raised by a command callback to refuse the command with a MAV_RESULT and a reason."""

    def __init__(self, result: int, reason: str) -> None:
        if result not in _VALID_RESULTS or result in (
            mavlink.MAV_RESULT_ACCEPTED,
            mavlink.MAV_RESULT_IN_PROGRESS,
        ):
            raise WireError(
                f"CommandRejected.result must be a refusing MAV_RESULT, got {result!r}"
            )
        super().__init__(f"{enum_name('MAV_RESULT', result)}: {reason}")
        self.result = result
        self.reason = reason


@dataclass(frozen=True)
class CommandParams:
    """One received command, as its callback sees it.

    For COMMAND_INT, ``param5``/``param6`` are the message's integer ``x``/``y`` (as floats; exact
    up to 2**24, scaled as ``frame`` says) and ``param7`` is ``z``. For COMMAND_LONG ``frame`` is
    None.
    """

    command: int
    param1: float
    param2: float
    param3: float
    param4: float
    param5: float
    param6: float
    param7: float
    frame: int | None
    source_system: int
    source_component: int
    confirmation: int
    x: int | None = None
    """COMMAND_INT only: the raw int32 ``x`` (same value as ``param5``)."""
    y: int | None = None
    """COMMAND_INT only: the raw int32 ``y`` (same value as ``param6``)."""
    link: int | None = None
    """The caller's number of the link the command arrived on (None if not told)."""

    @property
    def message_type(self) -> str:
        return "COMMAND_LONG" if self.frame is None else "COMMAND_INT"


@dataclass(frozen=True)
class CommandOutcome:
    """What a callback may return instead of a bare MAV_RESULT: the result plus messages to send
    after the ACK (e.g. the MISSION_CURRENT that MAV_CMD_DO_SET_MISSION_CURRENT must emit)."""

    result: int
    messages: tuple[MavlinkMessage, ...] = ()
    progress: int = 0
    result_param2: int = 0


CommandCallback = Callable[[CommandParams], int | CommandOutcome]


@dataclass(frozen=True)
class _Answered:
    key: tuple[object, ...]
    outcome: CommandOutcome
    at_s: float


class CommandHandler:
    """Acks COMMAND_LONG and COMMAND_INT addressed to (system_id, component_id) or broadcast."""

    def __init__(
        self,
        system_id: int,
        component_id: int,
        registry: Mapping[int, CommandCallback],
        *,
        duplicate_window_s: float = 3.0,
        on_fault: Callable[[str, Exception], None] | None = None,
    ) -> None:
        self._on_fault = on_fault
        self._system_id = system_id
        self._component_id = component_id
        self._registry = dict(registry)
        self._duplicate_window_s = duplicate_window_s
        # the last answer per sender (system, component), for retransmissions; a sender's ids
        # are its own to choose, so the table is bounded (least recently heard dropped first)
        self._last: RecentMap[tuple[int, int], _Answered] = RecentMap(SENDERS_MAX)

    def handle(
        self, msg: MavlinkMessage, now_s: float, *, link: int | None = None
    ) -> list[MavlinkMessage]:
        """Answer one message that came in on ``link``; anything but a command for this vehicle
        gives ``[]``."""
        if not isinstance(
            msg, mavlink.MAVLink_command_long_message | mavlink.MAVLink_command_int_message
        ):
            return []
        if not addressed_to(msg, self._system_id, self._component_id):
            return []
        params = replace(_params_of(msg), link=link)
        sender = (params.source_system, params.source_component)
        key = _dedupe_key(params)
        previous = self._last.get(sender)
        if (
            params.confirmation > 0
            and previous is not None
            and previous.key == key
            and now_s - previous.at_s <= self._duplicate_window_s
        ):
            return [_ack(params, previous.outcome)]  # retransmission: same answer, no re-run
        out: list[MavlinkMessage] = []
        outcome = self._run(params, out)
        self._last[sender] = _Answered(key, outcome, now_s)
        return [_ack(params, outcome), *outcome.messages, *out]

    def _run(self, params: CommandParams, statustexts: list[MavlinkMessage]) -> CommandOutcome:
        callback = self._registry.get(params.command)
        if callback is None:
            return CommandOutcome(mavlink.MAV_RESULT_UNSUPPORTED)
        try:
            try:
                returned = callback(params)
            except (ValueError, ArithmeticError) as exc:
                # a parameter the callback could not convert (int(NaN), int(inf)...): the
                # command is refused, never left unacked, and the link survives
                raise CommandRejected(
                    mavlink.MAV_RESULT_DENIED, f"invalid parameter: {exc}"
                ) from exc
        except CommandRejected as refusal:
            statustexts.extend(
                statustext_message(
                    mavlink.MAV_SEVERITY_WARNING,
                    f"{_short_cmd_name(params.command)} rejected: {refusal.reason}",
                )
            )
            return CommandOutcome(refusal.result)
        except Exception as exc:  # a bug in the callback: FAILED, acked all the same
            if self._on_fault is not None:
                self._on_fault(f"{_short_cmd_name(params.command)}", exc)
            return CommandOutcome(mavlink.MAV_RESULT_FAILED)
        outcome = returned if isinstance(returned, CommandOutcome) else CommandOutcome(returned)
        if outcome.result not in _VALID_RESULTS:
            raise WireError(
                f"callback for {enum_name('MAV_CMD', params.command)} returned {outcome.result!r}, "
                "not a MAV_RESULT"
            )
        return outcome


def _params_of(msg: MavlinkMessage) -> CommandParams:
    common = {
        "command": int(msg.command),
        "param1": float(msg.param1),
        "param2": float(msg.param2),
        "param3": float(msg.param3),
        "param4": float(msg.param4),
        "source_system": msg.get_srcSystem(),
        "source_component": msg.get_srcComponent(),
    }
    if isinstance(msg, mavlink.MAVLink_command_int_message):
        return CommandParams(
            **common,
            param5=float(msg.x),
            param6=float(msg.y),
            param7=float(msg.z),
            frame=int(msg.frame),
            confirmation=0,
            x=int(msg.x),
            y=int(msg.y),
        )
    return CommandParams(
        **common,
        param5=float(msg.param5),
        param6=float(msg.param6),
        param7=float(msg.param7),
        frame=None,
        confirmation=int(msg.confirmation),
    )


def _dedupe_key(p: CommandParams) -> tuple[object, ...]:
    values = (p.param1, p.param2, p.param3, p.param4, p.param5, p.param6, p.param7)
    # NaN is a legal "use default" parameter value; compare it as a marker, not as a float
    return (p.command, p.frame, p.link, *(("nan",) if math.isnan(v) else v for v in values))


def _ack(params: CommandParams, outcome: CommandOutcome) -> MavlinkMessage:
    return command_ack_message(
        params.command,
        outcome.result,
        target_system=params.source_system,
        target_component=params.source_component,
        progress=outcome.progress,
        result_param2=outcome.result_param2,
    )


def _short_cmd_name(command: int) -> str:
    return enum_name("MAV_CMD", command).removeprefix("MAV_CMD_")


def command_ack_message(
    command: int,
    result: int,
    *,
    target_system: int,
    target_component: int,
    progress: int = 0,
    result_param2: int = 0,
) -> MavlinkMessage:
    """COMMAND_ACK for ``command`` (e.g. the final ACK after a MAV_RESULT_IN_PROGRESS)."""
    if result not in _VALID_RESULTS:
        raise WireError(f"COMMAND_ACK.result must be a MAV_RESULT, got {result!r}")
    return mavlink.MAVLink_command_ack_message(
        command, result, progress, result_param2, target_system, target_component
    )


class MissionCurrentSetter(Protocol):
    """What the DO_SET_MISSION_CURRENT route needs of a mission server."""

    @property
    def current_seq(self) -> int: ...

    def set_current(self, seq: int, *, reset: bool = False) -> list[MavlinkMessage]: ...


def set_mission_current_callback(server: MissionCurrentSetter) -> CommandCallback:
    """Callback for MAV_CMD_DO_SET_MISSION_CURRENT (param1 seq, -1 = keep; param2 reset 0/1).

    Per the command's definition: ACK MAV_RESULT_FAILED if seq is out of range (or the server
    refuses), MAV_RESULT_DENIED for a param2 other than 0 or 1; on success the server's
    MISSION_CURRENT is sent after the ACK.
    """

    def callback(p: CommandParams) -> CommandOutcome:
        if p.param2 not in (0.0, 1.0):
            raise CommandRejected(
                mavlink.MAV_RESULT_DENIED, f"param2 (reset) must be 0 or 1, got {p.param2:g}"
            )
        if not math.isfinite(p.param1) or p.param1 != int(p.param1) or p.param1 < -1:
            raise CommandRejected(
                mavlink.MAV_RESULT_FAILED, f"param1 (seq) must be an integer >= -1, got {p.param1}"
            )
        seq = server.current_seq if p.param1 == -1 else int(p.param1)
        try:
            messages = server.set_current(seq, reset=p.param2 == 1.0)
        except WireError as exc:
            raise CommandRejected(mavlink.MAV_RESULT_FAILED, str(exc)) from exc
        return CommandOutcome(mavlink.MAV_RESULT_ACCEPTED, tuple(messages))

    return callback
