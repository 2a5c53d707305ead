"""Where every outgoing message goes: the `Outbox` each of the node's entry points returns, for the
UDP shell to send (the node itself touches no socket), and the lines for the shell's stderr."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Outbox:
    """Messages to send: to the SITL, to every GCS link, to every link but some, to one link,
    and the per-step telemetry (to the links `Streams.telemetry_targets` names); `said`: lines
    for stderr (a fault's cause, the first time it is seen)."""

    to_sitl: list = field(default_factory=list)
    broadcast: list = field(default_factory=list)
    broadcast_except: list[tuple[frozenset[int], object]] = field(default_factory=list)
    to_link: list[tuple[int, object]] = field(default_factory=list)
    telemetry: list = field(default_factory=list)
    said: list[str] = field(default_factory=list)

    def is_empty(self) -> bool:
        return not (self.to_sitl or self.broadcast or self.broadcast_except or self.to_link
                    or self.telemetry or self.said)

    def extend(self, other: Outbox) -> None:
        self.to_sitl += other.to_sitl
        self.broadcast += other.broadcast
        self.broadcast_except += other.broadcast_except
        self.to_link += other.to_link
        self.telemetry += other.telemetry
        self.said += other.said
