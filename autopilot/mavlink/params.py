"""The parameter protocol's table, store and server: declared in `wire.params` (the SITL serves
its SIM_* parameters with them too); this name stays for the autopilot's modules and tests."""

from wire.params import (  # noqa: F401
    PARAM_ID_LEN,
    OnParamChange,
    ParamError,
    ParamRangeError,
    ParamRejected,
    ParamServer,
    ParamSpec,
    ParamStore,
    RelayedParams,
    UnknownParamError,
    ValueCheck,
)
