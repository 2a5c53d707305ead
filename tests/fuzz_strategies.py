"""Hypothesis strategies for the fuzzing tests: any message of pymavlink's common dialect, each
field from its type's extremes and randoms, built from a short byte string that Hypothesis draws.

Every message class of `mavlink.mavlink_map` is described once by its constructor's fields
(`fieldnames` with their `fieldtypes`; `array_lengths` follow `ordered_fieldnames`, the wire's
order): `FieldSpec`. A message is built from a blob of
`MESSAGE_BLOB` bytes (or fewer): two bytes choose the class (from a weighted table,
`MessageMix`: the messages a receiver handles are drawn more often than the rest), one selector
byte per field chooses its value, and a PRNG seeded with the whole blob supplies the randoms:

- selector 0: zero (0, 0.0, b""): a blob shrunk to zeros is the simplest message;
- 1..127: a value from the field's pools: values plausible for that field (the commands the node
  knows, modes, mission types, target ids 1 and 0 so that messages are not all dropped as not for
  us, parameter and record names), then the type's extremes: float32's NaN, +-inf, +-max
  (FLOAT32_MAX), the smallest subnormal and normal, -0.0, 2^24 + 1; an integer type's limits and
  their neighbours; a char array's empty, all-0xFF and full-length (no NUL) strings;
- 128..255: a random value: float32 bit patterns (any exponent, NaN payloads), moderate and small
  magnitudes, integers over the type's whole range or near zero, bytes of any value and length.

An array takes one selector: zeros, one pool value everywhere, or each element on its own. A
pool value outside a field's type (a lat in degE7 in an int16 field) is clamped to the type, so
every message packs. Fields beyond the blob's selectors take theirs from the PRNG.

Why a blob and not one Hypothesis strategy per field: on the project's 2-core machine drawing a
message field by field (`st.one_of(st.sampled_from(extremes), st.floats(width=32))` per field,
`st.builds` per class) generated about 220 messages a second, a list of 20-byte blobs about
16,000; the suite's 200,000 messages need the latter. Shrinking still works: a list of blobs
shrinks by dropping and zeroing blobs, and a zeroed selector is a zeroed field.
"""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from hypothesis import strategies as st

from wire.codec import FLOAT32_MAX, MavlinkMessage, mavlink
from wire.messages import DT_NAME, FAULT_NAME, FULL_SCALE_NAMES, SPEED_NAME
from wire.records import FAULT_PREFIX, MODEL_CONSTANT_NAMES, RX_BAD, RX_DROP, RX_SIGN

MESSAGE_BLOB = 18  # bytes: 2 choose the class, the rest are field selectors; all seed the PRNG
_F32 = struct.Struct("<f")
_D64 = struct.Struct("<d")

FLOAT32_EXTREMES = (
    math.nan, math.inf, -math.inf, FLOAT32_MAX, -FLOAT32_MAX,
    2.0**-149, -(2.0**-149), 2.0**-126,  # the smallest subnormal and normal float32
    -0.0, 1.0, -1.0, 0.5, 2.0, 16777217.0, 2.0**31, 2.0**32, 1e38, -1e38, 1e6, -1e6, 65535.0,
)
DOUBLE_EXTREMES = (*FLOAT32_EXTREMES, 1.7976931348623157e308, -1.7976931348623157e308, 5e-324,
                   1e300)
INT_LIMITS = {
    "uint8_t": (0, 2**8 - 1), "int8_t": (-(2**7), 2**7 - 1),
    "uint16_t": (0, 2**16 - 1), "int16_t": (-(2**15), 2**15 - 1),
    "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1), "int64_t": (-(2**63), 2**63 - 1),
}
SPEC_TYPES = {limits: name for name, limits in INT_LIMITS.items()}
_INT_NEAR = (1, -1, 2, 127, 128, 255, 256, 32767, 32768, 65535, 65536, 2**24, 2**31 - 1, 2**31,
             2**32 - 1)
PARAM_NAMES = (
    "CTRL_TYPE", "CTRL_KV_X", "CTRL_KP_X", "CTRL_KI_X", "CTRL_KV_Y", "CTRL_KP_Y", "CTRL_KI_Y",
    "CTRL_HAND_L", "CTRL_SF", "CTRL_EQ42", "CTRL_AW", "LIM_SURGE_N", "LIM_YAW_NM", "WP_SPEED",
    "FS_SITL_TMO", "FS_GCS_ENABLE", "FS_GCS_TMO", "SYSID_MYGCS", "MIS_DIST_1WP", "GUID_TIMEOUT",
    "NAV_POS_SD_MAX", "NAV_FS_ACTION",
)
"""The node's parameters (test_fuzz_node checks this against its table)."""
RECORD_NAMES = ("QVTLM", "TRUTH", DT_NAME, SPEED_NAME, *FULL_SCALE_NAMES, FAULT_NAME,
                RX_BAD, RX_DROP, RX_SIGN, *MODEL_CONSTANT_NAMES, f"{FAULT_PREFIX}MSG")
_M = mavlink
KNOWN_COMMANDS = (
    _M.MAV_CMD_COMPONENT_ARM_DISARM, _M.MAV_CMD_DO_SET_MODE, _M.MAV_CMD_MISSION_START,
    _M.MAV_CMD_DO_SET_MISSION_CURRENT, _M.MAV_CMD_DO_REPOSITION, _M.MAV_CMD_SET_MESSAGE_INTERVAL,
    _M.MAV_CMD_GET_MESSAGE_INTERVAL, _M.MAV_CMD_REQUEST_MESSAGE,
    _M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, _M.MAV_CMD_GET_HOME_POSITION,
)
"""The commands the node acts on (test_fuzz_node checks this against its registry)."""
LAT_LON_E7 = (368000000, -1219000000, 368001000, -1218999000, 2**31 - 1, 950000000)
# values plausible for a field, by "MESSAGE.field" or by field name (drawn before the extremes)
PLAUSIBLE: dict[str, tuple[object, ...]] = {
    "target_system": (1, 0), "target": (1, 0), "target_component": (1, 0),
    "command": (*KNOWN_COMMANDS, _M.MAV_CMD_NAV_WAYPOINT, _M.MAV_CMD_DO_CHANGE_SPEED),
    "custom_mode": (3, 4, 16, 19, 7), "base_mode": (1, 129, 217),
    "mission_type": (0, 0, 1, 2, 255), "seq": (0, 1, 2, 3, 4),
    "count": (0, 1, 2, 3, 5, 65534, 65535),
    "frame": (1, 7, 8, 9, 3, 5, 6, 10, 11, 2, 12), "coordinate_frame": (1, 7, 8, 9, 3, 5, 6, 11),
    # ArduPilot's GUIDED combinations: position, velocity, both, acceleration, velocity and
    # acceleration, all three, MAVProxy's `velocity`, velocity with yaw, with yaw rate
    "type_mask": (0b110111111000, 0b110111000111, 0b110111000000, 0b110000111111,
                  0b110000000111, 0b110000000000, 4039, 0b100111000111, 0b010111000111),
    "confirmation": (0, 1),
    "COMMAND_LONG.param1": (1.0, 0.0, 2.0, -1.0, 350.0, 11.0, 242.0),
    "COMMAND_LONG.param2": (3.0, 4.0, 16.0, 19.0, 30000.0, -1.0, 1.0),
    "COMMAND_LONG.param5": (36.8, 36.80001, 95.0), "COMMAND_LONG.param6": (-121.9, -121.89999),
    "COMMAND_INT.param1": (1.0, 0.0, -1.0), "COMMAND_INT.param2": (3.0, 4.0, 16.0, 19.0),
    "COMMAND_INT.x": LAT_LON_E7, "COMMAND_INT.y": LAT_LON_E7,
    "lat_int": LAT_LON_E7, "lon_int": LAT_LON_E7, "latitude": LAT_LON_E7,
    "longitude": LAT_LON_E7, "MISSION_ITEM_INT.x": (0, 60000, 5000, *LAT_LON_E7),
    "MISSION_ITEM_INT.y": (60000, 66000, 0, *LAT_LON_E7),
    "SET_POSITION_TARGET_LOCAL_NED.x": (-0.6, 0.3, 30.0, 3000.0, 3.4e38),
    "SET_POSITION_TARGET_LOCAL_NED.y": (6.0, 40.0, 4000.0, -3.4e38),
    "MANUAL_CONTROL.x": (500, -500, 1000, -1000, 32767), "MANUAL_CONTROL.r": (250, -1000, 32767),
    "time_usec": (0, 30000, 60000, 90000, 3000000, 29999, 1),
    "HIL_ACTUATOR_CONTROLS.mode": (128, 129, 0), "HIL_ACTUATOR_CONTROLS.flags": (1,),
    "HEARTBEAT.type": (_M.MAV_TYPE_GCS, _M.MAV_TYPE_SUBMARINE),
    "NAMED_VALUE_INT.value": (30000, 0, -30000, 2, 2**31 - 1),
    "NAMED_VALUE_FLOAT.value": (5000.0, 1.0, 0.0, 50.0, -1.0, 1e-30),
    "param_value": (0.5, 1.0, 2.0, 0.0, 60.0, 254.0, 4.0),
    "param_id": tuple(name.encode() for name in PARAM_NAMES),
    "name": tuple(name.encode() for name in RECORD_NAMES),
}
STRONG = frozenset({"target_system", "target_component", "target"})
"""Fields whose random branch is plausible nine times in ten (a message for us, mostly)."""


@dataclass(frozen=True)
class FieldSpec:
    """One constructor argument of a message class: its kind, range, length and pools."""

    name: str
    kind: str  # "int", "float", "double" or "char"
    length: int  # 0: a scalar; else an array (of bytes for a char field)
    low: int = 0
    high: int = 0
    plausible: tuple[object, ...] = ()
    pool: tuple[object, ...] = ()


def clamp(spec: FieldSpec, value: object) -> object:
    """`value` as the field's type can carry it: an integer into its range, a float into
    float32's, a string cut to its length."""
    if spec.kind == "int":
        return min(max(int(value), spec.low), spec.high)  # type: ignore[call-overload]
    if spec.kind == "float":
        v = float(value)  # type: ignore[arg-type]
        return max(min(v, FLOAT32_MAX), -FLOAT32_MAX) if math.isfinite(v) else v
    if spec.kind == "char":
        return bytes(value)[: spec.length]  # type: ignore[call-overload]
    return float(value)  # type: ignore[arg-type]


def _dedupe(values: Sequence[object]) -> tuple[object, ...]:
    seen: dict[str, object] = {}
    for v in values:
        seen.setdefault(repr(v), v)
    return tuple(seen.values())


def _pool(spec: FieldSpec) -> tuple[object, ...]:
    if spec.kind == "int":
        return _dedupe([clamp(spec, v) for v in (spec.low, spec.high, spec.low + 1,
                                                  spec.high - 1, *_INT_NEAR)])
    if spec.kind == "char":
        n = spec.length
        return (b"\xff" * n, b"A" * n, b"\x00junk", b"\x80\xfe\x7f", b"a", b"%s%n\\", b" " * n)
    return FLOAT32_EXTREMES if spec.kind == "float" else DOUBLE_EXTREMES


def field_specs(cls: type) -> tuple[FieldSpec, ...]:
    """The constructor's fields of a message class, in its argument order."""
    specs = []
    # fieldtypes follow the constructor's order (fieldnames), array_lengths the wire's
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        length = lengths[name]
        if ftype == "char":
            kind, low, high = "char", 0, 0
        elif ftype in INT_LIMITS:
            kind, (low, high) = "int", INT_LIMITS[ftype]
        else:
            kind, low, high = ("float" if ftype == "float" else "double"), 0, 0
        bare = FieldSpec(name, kind, length, low, high)
        plausible = [v for v in PLAUSIBLE.get(f"{cls.msgname}.{name}", PLAUSIBLE.get(name, ()))
                     if isinstance(v, bytes) == (kind == "char")]  # a same-named other field
        specs.append(FieldSpec(name, kind, length, low, high,
                               _dedupe([clamp(bare, v) for v in plausible]), _pool(bare)))
    return tuple(specs)


SPECS: dict[type, tuple[FieldSpec, ...]] = {cls: field_specs(cls)
                                            for cls in mavlink.mavlink_map.values()}


def _zero(spec: FieldSpec) -> object:
    if spec.kind == "char":
        return b""
    zero = 0 if spec.kind == "int" else 0.0
    return [zero] * spec.length if spec.length else zero


def _random_scalar(spec: FieldSpec, rng: random.Random) -> object:
    r = rng.random()
    if spec.kind == "int":
        return (rng.randint(spec.low, spec.high) if r < 0.5
                else clamp(spec, rng.randint(-3, 300)))
    if r < 0.5:  # a bit pattern: any exponent, NaN payloads included
        if spec.kind == "double":
            return _D64.unpack(rng.getrandbits(64).to_bytes(8, "little"))[0]
        return _F32.unpack(rng.getrandbits(32).to_bytes(4, "little"))[0]
    return rng.uniform(-1e3, 1e3) if r < 0.8 else rng.uniform(-10.0, 10.0)


def _from_pools(spec: FieldSpec, selector: int) -> object:
    if spec.plausible and selector < 80:
        return spec.plausible[selector % len(spec.plausible)]
    return spec.pool[selector % len(spec.pool)]


def _random(spec: FieldSpec, rng: random.Random) -> object:
    if spec.plausible and rng.random() < (0.9 if spec.name in STRONG else 0.5):
        return rng.choice(spec.plausible)
    if spec.kind == "char":
        n = rng.randint(0, spec.length)
        if rng.random() < 0.5:
            return bytes(rng.randrange(32, 127) for _ in range(n))
        return bytes(rng.randrange(256) for _ in range(n))
    return _random_scalar(spec, rng)


_STRUCT_CODES = {"uint8_t": "B", "int8_t": "b", "uint16_t": "H", "int16_t": "h",
                 "uint32_t": "I", "int32_t": "i", "uint64_t": "Q", "int64_t": "q"}


def _random_array(spec: FieldSpec, rng: random.Random) -> list[object]:
    """Each element a pool value or random bits (half and half), drawn in bulk: arrays run to
    253 elements."""
    n = spec.length
    code = ("f" if spec.kind == "float" else "d" if spec.kind == "double"
            else _STRUCT_CODES[SPEC_TYPES[spec.low, spec.high]])
    layout = struct.Struct(f"<{n}{code}")
    raw = layout.unpack(rng.randbytes(layout.size))
    pool = spec.plausible + spec.pool
    return [raw[i] if s >= 128 else pool[s % len(pool)] for i, s in enumerate(rng.randbytes(n))]


def field_value(spec: FieldSpec, selector: int, rng: random.Random) -> object:
    """One field's value (the module's docstring: 0 zero, < 128 pools, else random)."""
    if selector == 0:
        return _zero(spec)
    if spec.length and spec.kind != "char":
        if selector < 128:
            return [_from_pools(spec, selector)] * spec.length
        return _random_array(spec, rng)
    if selector < 128:
        return _from_pools(spec, selector)
    return _random(spec, rng)


def build_message(cls: type, blob: bytes, extra: Mapping[str, Sequence[object]] = {},
                  ) -> MavlinkMessage:
    """A message of `cls` from `blob` (its selectors from byte 2 on); `extra`: values that are
    plausible now (the SITL's current time_usec), drawn for those fields one time in three."""
    rng = random.Random(blob)
    args, selectors = [], len(blob) - 2
    for j, spec in enumerate(SPECS[cls]):
        selector = blob[2 + j] if j < selectors else rng.randrange(256)
        now = extra.get(spec.name)
        if now and selector and rng.random() < 1 / 3:
            args.append(clamp(spec, rng.choice(now)))
        else:
            args.append(field_value(spec, selector, rng))
    return cls(*args)


class MessageMix:
    """Which message classes a blob builds, and how often: every class of the dialect, the
    named ones `weights` times as often as the others (weight 1)."""

    def __init__(self, weights: Mapping[str, int], *, others: int = 1) -> None:
        classes = sorted(mavlink.mavlink_map.values(), key=lambda c: c.id)
        known = {c.msgname for c in classes}
        unknown = set(weights) - known
        if unknown:
            raise ValueError(f"not in the common dialect: {sorted(unknown)}")
        self.table: tuple[type, ...] = tuple(
            c for c in classes for _ in range(weights.get(c.msgname, others)))

    def cls(self, blob: bytes) -> type:
        return self.table[(blob[0] << 8 | blob[1]) * len(self.table) >> 16]

    def message(self, blob: bytes, extra: Mapping[str, Sequence[object]] = {},
                ) -> MavlinkMessage:
        return build_message(self.cls(blob), blob, extra)


def blobs(size: int = MESSAGE_BLOB) -> st.SearchStrategy[bytes]:
    """The raw material of one message (or one action of a test): `size` bytes."""
    return st.binary(min_size=size, max_size=size)


def messages(mix: MessageMix) -> st.SearchStrategy[MavlinkMessage]:
    """Messages of `mix`, shown as messages in a falsifying example (slower than raw blobs)."""
    return blobs().map(mix.message)


_HANDLED = {
    "COMMAND_LONG": 40, "COMMAND_INT": 15, "MISSION_COUNT": 10, "MISSION_ITEM_INT": 12,
    "MISSION_ITEM": 5, "MISSION_REQUEST_LIST": 6, "MISSION_REQUEST_INT": 6, "MISSION_REQUEST": 3,
    "MISSION_ACK": 5, "MISSION_CLEAR_ALL": 3, "MISSION_SET_CURRENT": 4,
    "MISSION_WRITE_PARTIAL_LIST": 2, "MISSION_REQUEST_PARTIAL_LIST": 2, "PARAM_SET": 12,
    "PARAM_REQUEST_READ": 6, "PARAM_REQUEST_LIST": 2, "SET_MODE": 8,
    "SET_POSITION_TARGET_LOCAL_NED": 10, "SET_POSITION_TARGET_GLOBAL_INT": 8,
    "MANUAL_CONTROL": 8, "HEARTBEAT": 10, "ODOMETRY": 3, "HIL_ACTUATOR_CONTROLS": 3,
}
GCS_MIX = MessageMix(_HANDLED)
"""What a ground station might send the node: the messages it handles about half the time."""
SITL_LINK_MIX = MessageMix({"ODOMETRY": 60, "NAMED_VALUE_INT": 40, "NAMED_VALUE_FLOAT": 40,
                            "HEARTBEAT": 5, "HIL_ACTUATOR_CONTROLS": 5})
"""What might come from the SITL's side: its states and announcements, mostly."""
SITL_MIX = MessageMix({"HIL_ACTUATOR_CONTROLS": 250, "COMMAND_LONG": 20, "NAMED_VALUE_FLOAT": 10,
                       "NAMED_VALUE_INT": 10, "HEARTBEAT": 10})
"""What might reach the SITL: commands, mostly."""
VEHICLE_MIX = MessageMix({"DEBUG_FLOAT_ARRAY": 60, "NAMED_VALUE_FLOAT": 20,
                          "NAMED_VALUE_INT": 20, "STATUSTEXT": 20, "HEARTBEAT": 15,
                          "GPS_GLOBAL_ORIGIN": 8, "MISSION_CURRENT": 5, "COMMAND_ACK": 5})
"""What might reach the ground station's telemetry reader from the vehicle."""
