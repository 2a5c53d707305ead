"""Where every outgoing message goes: the `Outbox` each of the node's entry points returns, for the
UDP shell to send (the node itself touches no socket)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Outbox:
    """Messages to send: to the SITL, to every GCS link, to every link but some, to one link,
    and the per-step telemetry (to the links `Streams.telemetry_targets` names)."""

    to_sitl: list = field(default_factory=list)
    broadcast: list = field(default_factory=list)
    broadcast_except: list[tuple[frozenset[int], object]] = field(default_factory=list)
    to_link: list[tuple[int, object]] = field(default_factory=list)
    telemetry: list = field(default_factory=list)

    def extend(self, other: Outbox) -> None:
        self.to_sitl += other.to_sitl
        self.broadcast += other.broadcast
        self.broadcast_except += other.broadcast_except
        self.to_link += other.to_link
        self.telemetry += other.telemetry
