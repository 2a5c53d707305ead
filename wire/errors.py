"""The project's one exception root and the wire's own errors.

Every error the project raises on purpose derives from ``WireError``; leaves also subclass the
builtin they stand for, so ``except ValueError`` still catches a bad value. Messages name the file,
key, message, field or parameter that was wrong.

    WireError
    +-- CodecError                        a message cannot be framed (wire.codec)
    +-- LinkError(ValueError)             a link URL or HOST:PORT that cannot be used (wire.links)
    +-- SigningError(ValueError)          a signing key or timestamp file that cannot be used
    +-- MessageError(ValueError)          a plant/autopilot message not of the promised form
    +-- VehicleFileError(ValueError)      a vehicle file is missing, unreadable or wrong
    +-- SensorProfileError(ValueError)    a sensor profile is missing, unreadable or wrong
    +-- MissionItemError                  one MissionItem field is invalid (carries the result)
    +-- MissionRejected(ValueError)       the planner refuses a mission (carries the result)
    +-- (autopilot.mavlink)               CommandRejected, MissionError, ParamError ...
    +-- (autopilot.guided)                TargetError: a GUIDED target that cannot be used
    +-- (groundstation)                   GroundStationError, MissionFileError, ProcessError
"""

from __future__ import annotations


class WireError(Exception):
    """Root of every error the project raises on purpose."""


class CodecError(WireError):
    """A message could not be framed, or a codec argument is out of range."""


class LinkError(WireError, ValueError):
    """A link URL or address that cannot be used."""


class SigningError(WireError, ValueError):
    """A MAVLink 2 signing key file or timestamp file that cannot be used (wire.signing)."""


class MessageError(WireError, ValueError):
    """A message on the plant/autopilot link does not have the promised form."""


class VehicleFileError(WireError, ValueError):
    """A vehicle file is missing, unreadable, or has a wrong, missing or unknown key."""


class SensorProfileError(WireError, ValueError):
    """A sensor profile is missing, unreadable, or has a wrong, missing or unknown key."""


class MissionItemError(WireError):
    """One mission item field is invalid; ``result`` is the MAV_MISSION_RESULT to ack it with."""

    def __init__(self, message: str, result: int) -> None:
        super().__init__(message)
        self.result = result


class MissionRejected(WireError, ValueError):
    """A mission the planner cannot fly; ``result`` is the MAV_MISSION_RESULT, ``reason`` names
    the item."""

    def __init__(self, result: int, reason: str) -> None:
        super().__init__(reason)
        self.result = result
        self.reason = reason
