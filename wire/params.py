"""Tunable parameters: declared table, checked store, vehicle side of the parameter protocol.

Each parameter is declared once as a ``ParamSpec`` (MAVLink ``param_id`` name of at most 16
characters, default, range, unit, description). ``ParamStore`` holds the current values, starting
from the defaults, optionally overridden at construction (e.g. from the vehicle file); every value
it ever holds is finite and inside [min, max]. ``ParamServer`` serves the store over MAVLink:

- PARAM_REQUEST_LIST -> one PARAM_VALUE per parameter (param_index 0..n-1, param_count n,
  MAV_PARAM_TYPE_REAL32), all returned at once; pace them on the link if bandwidth matters;
- PARAM_REQUEST_READ by name (param_index -1) or by index -> PARAM_VALUE;
- PARAM_SET -> the value is stored and ``on_change(name, value)`` called if it is in range, and a
  PARAM_VALUE with the (new or unchanged) value is broadcast either way, as the protocol requires;
  a refusal (out of range, NaN, not REAL32) also returns a STATUSTEXT warning saying why.
  Unknown names have no value to broadcast, so they get only the STATUSTEXT.
- relayed parameters (another component's, `RelayedParams`) are listed after the own ones; a set
  of one is forwarded to its owner and answered by the owner's PARAM_VALUE (`confirmed`).

The project's actual parameter table is declared elsewhere; this module knows no parameter.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

from wire.codec import (
    MavlinkMessage,
    addressed_to,
    decode_char_field,
    encode_char_field,
    enum_name,
    float32,
    mavlink,
)
from wire.errors import WireError
from wire.statustext import statustext_message

__all__ = [
    "PARAM_ID_LEN",
    "OnParamChange",
    "ParamError",
    "ParamRangeError",
    "ParamRejected",
    "ParamServer",
    "ParamSpec",
    "ParamStore",
    "RelayedParams",
    "UnknownParamError",
    "ValueCheck",
]

PARAM_ID_LEN = 16
"""Characters in a MAVLink param_id (NUL-terminated only when shorter)."""


class ParamError(WireError):
    """A parameter declaration, override or value is wrong."""


class UnknownParamError(ParamError):
    """No parameter of that name (or index)."""


class ParamRejected(ParamError):
    """Raised by an ``on_change`` callback: the value is in range but unusable (e.g. it makes the
    controller singular); the server restores the previous value and says why."""


class ParamRangeError(ParamError):
    """A value is NaN, infinite or outside the parameter's [min, max].

    ``name`` is the parameter, ``reason`` the short why (e.g. '1200 outside [0, 1000]').
    """

    def __init__(self, name: str, reason: str) -> None:
        super().__init__(f"{name}: {reason}")
        self.name = name
        self.reason = reason


def _float32(value: float) -> float:
    """``value`` as the float32 PARAM_VALUE carries (overflow -> +-inf)."""
    try:
        return float32(value)
    except OverflowError:
        return math.copysign(math.inf, value)


ValueCheck = Callable[[float], str | None]
"""``check(value) -> why it cannot be used``, None if it can (beyond the range check)."""


@dataclass(frozen=True)
class ParamSpec:
    """Declaration of one parameter; all values are floats sent as MAV_PARAM_TYPE_REAL32.

    Every check of a value is declared here: the range, ``whole`` (only whole numbers, e.g. an
    index or a 0/1 switch) and ``check``, a validator for what a range cannot say.
    """

    name: str
    default: float
    min: float
    max: float
    unit: str
    description: str
    whole: bool = False
    check: ValueCheck | None = None

    def __post_init__(self) -> None:
        try:
            encode_char_field(self.name, PARAM_ID_LEN, field=f"ParamSpec.name {self.name!r}")
        except WireError as exc:
            raise ParamError(str(exc)) from exc
        if not self.name or "\x00" in self.name or self.name != self.name.strip():
            raise ParamError(
                f"ParamSpec.name must be non-empty, no NUL, no surrounding blanks: {self.name!r}"
            )
        for attr in ("default", "min", "max"):
            value = getattr(self, attr)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ParamError(
                    f"ParamSpec {self.name}: {attr} must be a finite number, got {value!r}"
                )
            object.__setattr__(self, attr, float(value))
        try:
            self.checked(self.default)
        except ParamRangeError as exc:
            raise ParamError(f"ParamSpec {self.name}: default {exc.reason}") from exc

    def checked(self, value: float) -> float:
        """``value`` if it is a finite number in [min, max] as float32 sees them, clamped to the
        exact bounds; else ``ParamRangeError`` naming the parameter.

        The float32 comparison lets a GCS set a bound it was shown (e.g. max 0.1 arrives as
        0.10000000149).
        """
        if not isinstance(value, int | float) or isinstance(value, bool):
            raise ParamRangeError(self.name, f"value must be a number, got {value!r}")
        if math.isnan(value):
            raise ParamRangeError(self.name, "value is NaN")
        v32 = _float32(value)
        if not math.isfinite(v32) or not _float32(self.min) <= v32 <= _float32(self.max):
            raise ParamRangeError(self.name, f"{value:g} outside [{self.min:g}, {self.max:g}]")
        value = min(max(float(value), self.min), self.max)
        if self.whole and value != round(value):
            raise ParamRangeError(self.name, f"a whole number is needed, got {value:g}")
        problem = None if self.check is None else self.check(value)
        if problem is not None:
            raise ParamRangeError(self.name, problem)
        return value


class ParamStore:
    """Current values of a fixed table of parameters (the table never changes after construction,
    as the parameter protocol requires)."""

    def __init__(
        self, specs: Sequence[ParamSpec], overrides: Mapping[str, float] | None = None
    ) -> None:
        self._specs: tuple[ParamSpec, ...] = tuple(specs)
        self._index: dict[str, int] = {}
        for i, spec in enumerate(self._specs):
            if not isinstance(spec, ParamSpec):
                raise ParamError(f"specs[{i}] must be a ParamSpec, got {type(spec).__name__}")
            if spec.name in self._index:
                raise ParamError(f"parameter {spec.name} declared twice (specs[{i}])")
            self._index[spec.name] = i
        if len(self._specs) > 0xFFFF:
            raise ParamError(f"{len(self._specs)} parameters; PARAM_VALUE.param_count is a uint16")
        self._values: list[float] = [s.default for s in self._specs]
        for name, value in (overrides or {}).items():
            if name not in self._index:
                raise UnknownParamError(f"override for unknown parameter {name!r}")
            try:
                self._values[self._index[name]] = self._specs[self._index[name]].checked(value)
            except ParamRangeError as exc:
                raise ParamRangeError(exc.name, f"override {exc.reason}") from exc

    def __len__(self) -> int:
        return len(self._specs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __iter__(self) -> Iterator[str]:
        return (s.name for s in self._specs)

    def __getitem__(self, name: str) -> float:
        return self._values[self.index_of(name)]

    @property
    def specs(self) -> tuple[ParamSpec, ...]:
        return self._specs

    def index_of(self, name: str) -> int:
        try:
            return self._index[name]
        except KeyError:
            raise UnknownParamError(f"unknown parameter {name!r}") from None

    def spec(self, name: str) -> ParamSpec:
        return self._specs[self.index_of(name)]

    def values(self) -> dict[str, float]:
        """A snapshot {name: value}, in table order."""
        return {s.name: v for s, v in zip(self._specs, self._values, strict=True)}

    def set(self, name: str, value: float) -> float:
        """Store ``value`` (raises ``UnknownParamError`` / ``ParamRangeError``); returns what was
        stored."""
        i = self.index_of(name)
        self._values[i] = self._specs[i].checked(value)
        return self._values[i]


OnParamChange = Callable[[str, float], None]


class RelayedParams(Protocol):
    """Another component's parameters that this one lists and relays (the autopilot lists the
    SITL's SIM_*, as ArduPilot's SITL builds show theirs): ``store`` mirrors the values the owner
    last confirmed; ``forward(name, value)`` sends it a checked set and returns None, or why it
    cannot (the set is then refused at once)."""

    store: ParamStore

    def forward(self, name: str, value: float) -> str | None: ...


class ParamServer:
    """Parameter-protocol endpoint of one component, over a ``ParamStore``, and optionally over
    the ``relayed`` parameters of another, listed after its own (indices n.., one param_count):
    a set of one of those is checked, forwarded, and answered only when the owner's PARAM_VALUE
    comes back (``confirmed``), so a ground station sees a value only once it is in force."""

    def __init__(
        self,
        store: ParamStore,
        on_change: OnParamChange,
        *,
        system_id: int,
        component_id: int,
        relayed: RelayedParams | None = None,
    ) -> None:
        self._store = store
        self._on_change = on_change
        self._system_id = system_id
        self._component_id = component_id
        self._relayed = relayed
        self._stores = (store,) if relayed is None else (store, relayed.store)
        self._count = sum(len(s) for s in self._stores)

    @property
    def store(self) -> ParamStore:
        return self._store

    def _locate(self, name: str) -> tuple[ParamStore, int] | None:
        """The store holding ``name`` and its index in this server's listing."""
        offset = 0
        for store in self._stores:
            if name in store:
                return store, offset + store.index_of(name)
            offset += len(store)
        return None

    def param_value(self, index: int) -> MavlinkMessage:
        """PARAM_VALUE of the parameter at ``index`` (also for re-broadcasting after a change)."""
        store, local = self._store, index
        if local >= len(store) and self._relayed is not None:
            store, local = self._relayed.store, local - len(store)
        spec = store.specs[local]
        return mavlink.MAVLink_param_value_message(
            encode_char_field(spec.name, PARAM_ID_LEN, field="PARAM_VALUE.param_id"),
            _float32(store[spec.name]),
            mavlink.MAV_PARAM_TYPE_REAL32,
            self._count,
            index,
        )

    def confirmed(self, name: str, value: float) -> list[MavlinkMessage]:
        """The owner of relayed parameter ``name`` says it holds ``value``: mirrored, and its
        PARAM_VALUE for every ground station ([] for a name or value this table does not
        know: the owner's table is not the one declared)."""
        located = self._locate(name)
        if self._relayed is None or located is None or located[0] is self._store:
            return []
        try:
            self._relayed.store.set(name, value)
        except ParamRangeError:
            return []
        return [self.param_value(located[1])]

    def handle(self, msg: MavlinkMessage, now_s: float) -> list[MavlinkMessage]:
        """Answer one message; anything but a parameter request for this component gives ``[]``."""
        if isinstance(msg, mavlink.MAVLink_param_request_list_message):
            if not addressed_to(msg, self._system_id, self._component_id):
                return []
            return [self.param_value(i) for i in range(self._count)]
        if isinstance(msg, mavlink.MAVLink_param_request_read_message):
            if not addressed_to(msg, self._system_id, self._component_id):
                return []
            return self._on_read(msg)
        if isinstance(msg, mavlink.MAVLink_param_set_message):
            if not addressed_to(msg, self._system_id, self._component_id):
                return []
            return self._on_set(msg)
        return []

    def _on_read(self, msg: MavlinkMessage) -> list[MavlinkMessage]:
        index = int(msg.param_index)
        if index == -1:  # the spec: -1 means "use param_id"; otherwise param_id is ignored
            name = decode_char_field(msg.param_id)
            located = self._locate(name)
            if located is None:
                return _warning(f"PARAM_REQUEST_READ: unknown param {name}")
            return [self.param_value(located[1])]
        if not 0 <= index < self._count:
            return _warning(f"PARAM_REQUEST_READ: no param_index {index}")
        return [self.param_value(index)]

    def _on_set(self, msg: MavlinkMessage) -> list[MavlinkMessage]:
        name = decode_char_field(msg.param_id)
        located = self._locate(name)
        if located is None:
            return _warning(f"PARAM_SET: unknown param {name}")
        store, index = located
        if msg.param_type != mavlink.MAV_PARAM_TYPE_REAL32:
            return [
                self.param_value(index),
                *_warning(
                    f"PARAM_SET {name} refused: param_type "
                    f"{enum_name('MAV_PARAM_TYPE', msg.param_type).removeprefix('MAV_PARAM_TYPE_')}"
                    "!=REAL32"
                ),
            ]
        if store is not self._store:
            return self._forward(name, index, float(msg.param_value))
        previous = self._store[name]
        try:
            value = self._store.set(name, float(msg.param_value))
        except ParamRangeError as exc:
            return [
                self.param_value(index),
                *_warning(f"PARAM_SET {name} refused: {exc.reason}"),
            ]
        try:
            self._on_change(name, value)
        except ParamRejected as exc:
            self._store.set(name, previous)  # undone: nothing is left half-applied
            return [self.param_value(index), *_warning(f"PARAM_SET {name} refused: {exc}")]
        return [self.param_value(index)]

    def _forward(self, name: str, index: int, value: float) -> list[MavlinkMessage]:
        """A set of a relayed parameter: checked by the same spec as its owner's, then sent on;
        no PARAM_VALUE until the owner confirms (`confirmed`)."""
        assert self._relayed is not None
        try:
            value = self._relayed.store.spec(name).checked(value)
        except ParamRangeError as exc:
            return [self.param_value(index), *_warning(f"PARAM_SET {name} refused: {exc.reason}")]
        why = self._relayed.forward(name, value)
        if why is not None:
            return [self.param_value(index), *_warning(f"PARAM_SET {name} refused: {why}")]
        return []


def _warning(text: str) -> list[MavlinkMessage]:
    return statustext_message(mavlink.MAV_SEVERITY_WARNING, text)
