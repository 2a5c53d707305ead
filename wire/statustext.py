"""STATUSTEXT as MAVLink sends it: a text cut into 50-byte chunks sharing one id.

Said by every part of the vehicle: the autopilot (its events and refusals) and the SITL (its
SIM_* parameter changes, docs/thrusters.md).
"""

from __future__ import annotations

import itertools

from wire.codec import MavlinkMessage, mavlink
from wire.errors import WireError

STATUSTEXT_LEN = 50
"""Bytes in STATUSTEXT.text."""

_VALID_SEVERITIES = frozenset(
    v for v in mavlink.enums["MAV_SEVERITY"] if v != mavlink.MAV_SEVERITY_ENUM_END
)

# STATUSTEXT.id of a chunked text: opaque, non-zero, unique per logical text. A module counter is
# deterministic (no clock, no randomness); it wraps in 1..65535.
_chunk_ids = itertools.cycle(range(1, 0x10000))


def statustext_message(severity: int, text: str) -> list[MavlinkMessage]:
    """STATUSTEXT message(s) carrying ``text`` (ASCII; other characters become '?').

    Returns a list: one message with id 0 if the text fits in 50 bytes; otherwise 50-byte chunks
    sharing one non-zero ``id`` with ``chunk_seq`` 0, 1, ... A receiver treats a chunk containing
    a NUL as the last one, so if the text is an exact multiple of 50 bytes an empty chunk ends it.
    """
    if severity not in _VALID_SEVERITIES:
        raise WireError(f"STATUSTEXT.severity must be a MAV_SEVERITY, got {severity!r}")
    raw = text.encode("ascii", errors="replace")
    if len(raw) <= STATUSTEXT_LEN:
        return [mavlink.MAVLink_statustext_message(severity, raw, 0, 0)]
    chunks = [raw[i : i + STATUSTEXT_LEN] for i in range(0, len(raw), STATUSTEXT_LEN)]
    if len(chunks[-1]) == STATUSTEXT_LEN:
        chunks.append(b"")
    if len(chunks) > 256:
        raise WireError(
            f"STATUSTEXT text of {len(raw)} bytes needs {len(chunks)} chunks; chunk_seq is a uint8"
        )
    chunk_id = next(_chunk_ids)
    return [
        mavlink.MAVLink_statustext_message(severity, chunk, chunk_id, seq)
        for seq, chunk in enumerate(chunks)
    ]
