"""Where the node sends each message from a ground station: the protocol endpoints (missions,
parameters, commands), and the messages with no protocol of their own (SET_MODE, MANUAL_CONTROL,
the GUIDED targets), each taken only when addressed to this vehicle.

Built once from what it routes to (`build_routes`), named explicitly, as the commander's
`Effects` are: the table knows no node.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from autopilot.commander import Commander, Situation
from autopilot.guided import TARGET_MESSAGES
from autopilot.mavlink.commands import CommandCallback, CommandHandler, set_mission_current_callback
from autopilot.mavlink.mission_server import MissionServer
from autopilot.mavlink.params import ParamServer, ParamStore, RelayedParams
from autopilot.sticks import Sticks
from autopilot.vehicle_status import VehicleStatus
from wire.codec import MavlinkMessage, mavlink
from wire.mission_items import MissionItem

_M = mavlink
Handler = Callable[[MavlinkMessage, float], None]


@dataclass(frozen=True)
class Endpoint:
    """A protocol endpoint, and the (request, reply) types its protocol sends to every link."""

    handle: Callable[[MavlinkMessage, float, int], list[MavlinkMessage]]
    to_every_link: frozenset[tuple[str, str]] = frozenset()


@dataclass(frozen=True)
class Routes:
    """The protocols' servers, the endpoints in the order asked, the other messages' handlers."""

    param_server: ParamServer
    mission_server: MissionServer
    commands: CommandHandler
    endpoints: tuple[Endpoint, ...]
    on_message: Mapping[str, Handler]


@dataclass(frozen=True)
class MissionHooks:
    """What the mission server asks of the node: accept a mission (its MAV_MISSION_RESULT),
    take the accepted one, set the current item."""

    validate: Callable[[tuple[MissionItem, ...]], int]
    taken: Callable[[tuple[MissionItem, ...]], None]
    set_current: Callable[[int, bool], bool]


def build_routes(system_id: int, component_id: int, *, params: ParamStore,
                 on_param_change: Callable[[str, float], None], missions: MissionHooks,
                 commander: Commander, situation: Callable[[], Situation], sticks: Sticks,
                 status: Callable[[], VehicleStatus],
                 stream_commands: Mapping[int, CommandCallback],
                 on_command_fault: Callable[[str, Exception], None],
                 relayed: RelayedParams | None = None) -> Routes:
    cmd, for_us = commander, (0, system_id)  # target_system of a message for this vehicle
    param_server = ParamServer(params, on_param_change, system_id=system_id,
                               component_id=component_id, relayed=relayed)
    mission_server = MissionServer(
        system_id, component_id, validate=missions.validate, on_mission_changed=missions.taken,
        on_set_current=missions.set_current, status=status)
    commands = CommandHandler(system_id, component_id, {
        _M.MAV_CMD_COMPONENT_ARM_DISARM: lambda p: cmd.arm(p, situation()),
        _M.MAV_CMD_DO_SET_MODE: lambda p: cmd.set_mode_command(p, situation()),
        _M.MAV_CMD_MISSION_START: lambda p: cmd.mission_start(p, situation()),
        _M.MAV_CMD_DO_SET_MISSION_CURRENT: set_mission_current_callback(mission_server),
        _M.MAV_CMD_DO_REPOSITION: lambda p: cmd.reposition(p, situation()),
        **stream_commands,
    }, on_fault=on_command_fault)
    endpoints = (
        Endpoint(lambda msg, now_s, link: mission_server.handle(msg, now_s)),
        # the parameter protocol: every ground station learns the value a PARAM_SET leaves
        Endpoint(lambda msg, now_s, link: param_server.handle(msg, now_s),
                 frozenset({("PARAM_SET", "PARAM_VALUE")})),
        Endpoint(lambda msg, now_s, link: commands.handle(msg, now_s, link=link)),
    )
    on_message: dict[str, Handler] = {
        "SET_MODE": lambda msg, now_s: cmd.set_mode(msg.custom_mode, situation())
        if msg.target_system in for_us else None,
        "MANUAL_CONTROL": lambda msg, now_s: sticks.on_message(msg, now_s)
        if msg.target in for_us else None,
        **dict.fromkeys(TARGET_MESSAGES, lambda msg, now_s: cmd.position_target(
            msg, situation()) if msg.target_system in for_us else None),
    }
    return Routes(param_server, mission_server, commands, endpoints, on_message)
