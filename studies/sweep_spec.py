"""A sweep specification (TOML), checked, and expanded into the batch path's scenarios.

    [sweep]                       name (required), description, samples + seed (Monte Carlo),
                                  chunk_size (default: chosen per run, studies.sweep), worst_runs
    [fixed]                       parameter = value: the same for every scenario
    [axes]                        parameter = [v1, v2, ...]: a grid axis (crossed with the others)
                                  parameter = {uniform = [lo, hi]} | {log_uniform = [lo, hi]} |
                                  {normal = [mean, sd]} | {choice = [v1, v2, ...]}: drawn per
                                  Monte Carlo sample (needs [sweep] samples), crossed with the grid
    [report]                      across = [parameters]: a candidate is one setting of the
                                  other axes, judged by its worst case over these;
                                  max_saturation_fraction;
                                  heatmap = [x, y]: the two numeric grid axes of the results
                                  view's heat maps (default: the first two numeric swept axes)

The parameters (`PARAMS`) and their defaults are below; an unknown section, key or parameter, a
value of the wrong type or out of range is an error naming the file and the key. Scenario k of a
spec is always the same scenario: grid axes vary fastest last (in the order written), Monte Carlo
samples are drawn from default_rng(seed) axis by axis, and a Gauss-Markov current's generator is
seeded from (seed, k).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.laws import law_named
from autopilot.laws.settings import Gains
from sitl.current import GaussMarkovParams
from studies.missions import mission_file
from studies.scenarios import Scenario, param_values, vehicle_file
from studies.sweep_params import GAIN_KEYS, MISSION_KEYS, PARAMS
from wire.text_file import read_toml


class SweepSpecError(ValueError):
    """A sweep specification that cannot be run; the message names the file and the key."""


_mission = lru_cache(maxsize=64)(mission_file)  # each file read once, however many scenarios
DISTRIBUTIONS = ("uniform", "log_uniform", "normal", "choice")
SECTIONS = {"sweep", "fixed", "axes", "report"}
SWEEP_KEYS = {"name", "description", "samples", "seed", "chunk_size", "worst_runs"}
REPORT_KEYS = {"across", "max_saturation_fraction", "heatmap"}


@dataclass(frozen=True)
class Axis:
    name: str
    values: tuple[object, ...] | None = None  # a grid axis
    distribution: str | None = None  # a Monte Carlo axis
    args: tuple[object, ...] = ()


@dataclass(frozen=True)
class SweepSpec:
    source: str
    name: str
    description: str
    fixed: dict[str, object]
    axes: tuple[Axis, ...]
    samples: int | None
    seed: int
    chunk_size: int | None  # None: chosen when the sweep runs (studies.sweep.chunk_size_for)
    worst_runs: int
    across: tuple[str, ...]
    max_saturation_fraction: float
    sha256: str
    heatmap: tuple[str, ...] = ()  # () or the two axes of the heat maps, x then y

    @property
    def grid_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.values is not None)

    @property
    def random_axes(self) -> tuple[Axis, ...]:
        return tuple(a for a in self.axes if a.distribution is not None)

    def __len__(self) -> int:
        n = math.prod(len(a.values) for a in self.grid_axes)
        return n * (self.samples or 1)


def _value(source: str, key: str, raw: object) -> object:
    """One parameter value, converted to its type and checked."""
    param = PARAMS[key]
    if param.kind is bool:
        if not isinstance(raw, bool):
            raise SweepSpecError(f"{source}: {key} must be true or false, got {raw!r}")
        return raw
    if param.kind is str:
        if not isinstance(raw, str):
            raise SweepSpecError(f"{source}: {key} must be a string, got {raw!r}")
        value: object = raw
    else:
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise SweepSpecError(f"{source}: {key} must be a number, got {raw!r}")
        value = float(raw)
        if not math.isfinite(value):
            raise SweepSpecError(f"{source}: {key} must be finite, got {raw!r}")
    if param.check is not None and (problem := param.check(value)) is not None:
        raise SweepSpecError(f"{source}: {key} = {raw!r}: {problem}")
    return value


def _table(source: str, data: Mapping[str, Any], section: str) -> dict[str, Any]:
    table = data.get(section, {})
    if not isinstance(table, dict):
        raise SweepSpecError(f"{source}: [{section}] must be a table")
    return table


def _axis(source: str, key: str, raw: object) -> Axis:
    where = f"axes.{key}"
    if isinstance(raw, list):
        if not raw:
            raise SweepSpecError(f"{source}: {where} has no values")
        values = tuple(_value(source, key, v) for v in raw)
        if len(set(values)) != len(values):
            raise SweepSpecError(f"{source}: {where} lists a value twice")
        return Axis(key, values=values)
    if isinstance(raw, dict):
        if len(raw) != 1 or next(iter(raw)) not in DISTRIBUTIONS:
            raise SweepSpecError(f"{source}: {where} must be a list of values or one of "
                                 f"{{{' | '.join(f'{d} = [...]' for d in DISTRIBUTIONS)}}}")
        dist, args = next(iter(raw.items()))
        if not isinstance(args, list):
            raise SweepSpecError(f"{source}: {where}.{dist} must be a list")
        if dist == "choice":
            if not args:
                raise SweepSpecError(f"{source}: {where}.choice has no values")
            return Axis(key, distribution=dist, args=tuple(_value(source, key, v) for v in args))
        if PARAMS[key].kind is not float:
            raise SweepSpecError(f"{source}: {where}: {dist} needs a numeric parameter; use "
                                 "choice")
        if len(args) != 2 or any(isinstance(a, bool) or not isinstance(a, int | float)
                                 for a in args):
            raise SweepSpecError(f"{source}: {where}.{dist} must be two numbers")
        lo, hi = float(args[0]), float(args[1])
        if dist in ("uniform", "log_uniform"):
            if not lo < hi:
                raise SweepSpecError(f"{source}: {where}.{dist}: needs low < high, got {args}")
            if dist == "log_uniform" and lo <= 0.0:
                raise SweepSpecError(f"{source}: {where}.log_uniform: needs low > 0")
            _value(source, key, lo)
            _value(source, key, hi)
        elif not hi > 0.0:
            raise SweepSpecError(f"{source}: {where}.normal: needs a standard deviation > 0")
        return Axis(key, distribution=dist, args=(lo, hi))
    raise SweepSpecError(f"{source}: {where} must be a list of values or a distribution table")


def _whole(source: str, key: str, raw: object, low: int) -> int:
    if isinstance(raw, bool) or not isinstance(raw, int) or raw < low:
        raise SweepSpecError(f"{source}: {key} must be a whole number >= {low}, got {raw!r}")
    return raw


def load_spec(path: str | Path) -> SweepSpec:
    path = Path(path)
    return spec_from_dict(read_toml(path, SweepSpecError, "sweep spec"), str(path))


def spec_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> SweepSpec:
    unknown = sorted(set(data) - SECTIONS)
    if unknown:
        raise SweepSpecError(f"{source}: unknown section(s) {', '.join(unknown)} (known: "
                             f"{', '.join(sorted(SECTIONS))})")
    sweep = _table(source, data, "sweep")
    fixed_raw = _table(source, data, "fixed")
    axes_raw = _table(source, data, "axes")
    report = _table(source, data, "report")
    for section, table, known in (("sweep", sweep, SWEEP_KEYS), ("report", report, REPORT_KEYS),
                                  ("fixed", fixed_raw, PARAMS), ("axes", axes_raw, PARAMS)):
        extra = sorted(set(table) - set(known))
        if extra:
            raise SweepSpecError(f"{source}: unknown key(s) in [{section}]: {', '.join(extra)}")
    if "name" not in sweep or not isinstance(sweep["name"], str) or not sweep["name"]:
        raise SweepSpecError(f"{source}: sweep.name must be a non-empty string")
    description = sweep.get("description", "")
    if not isinstance(description, str):
        raise SweepSpecError(f"{source}: sweep.description must be a string")
    given = set(fixed_raw) | set(axes_raw)
    if {"trajectory", "mission"} <= given:
        raise SweepSpecError(f"{source}: give a trajectory or a mission, not both")
    both = sorted(set(fixed_raw) & set(axes_raw))
    if both:
        raise SweepSpecError(f"{source}: {', '.join(both)} both fixed and swept")
    fixed = {k: _value(source, f"{k}", v) for k, v in fixed_raw.items()}
    axes = tuple(_axis(source, k, v) for k, v in axes_raw.items())
    if not axes:
        raise SweepSpecError(f"{source}: [axes] is empty: nothing to sweep")
    has_random = any(a.distribution is not None for a in axes)
    samples = sweep.get("samples")
    if has_random and samples is None:
        raise SweepSpecError(f"{source}: sweep.samples is needed for the distribution axes")
    if not has_random and samples is not None:
        raise SweepSpecError(f"{source}: sweep.samples given, but no axis is a distribution")
    if samples is not None:
        samples = _whole(source, "sweep.samples", samples, 1)
    seed = _whole(source, "sweep.seed", sweep.get("seed", 0), 0)
    chunk_size = None if "chunk_size" not in sweep else _whole(source, "sweep.chunk_size",
                                                                sweep["chunk_size"], 1)
    worst_runs = _whole(source, "sweep.worst_runs", sweep.get("worst_runs", 4), 0)
    across = report.get("across", [])
    if not isinstance(across, list) or any(a not in axes_raw for a in across):
        raise SweepSpecError(f"{source}: report.across must list swept parameters "
                             f"(swept: {', '.join(axes_raw)}), got {across!r}")
    max_sat = report.get("max_saturation_fraction", 1.0)
    if isinstance(max_sat, bool) or not isinstance(max_sat, int | float) or \
            not 0.0 <= max_sat <= 1.0:
        raise SweepSpecError(f"{source}: report.max_saturation_fraction must be in [0, 1], "
                             f"got {max_sat!r}")
    heatmap = _heatmap(source, report.get("heatmap", []), axes_raw)
    canonical = json.dumps({"fixed": fixed_raw, "axes": axes_raw, "samples": samples,
                            "seed": seed, "chunk_size": chunk_size}, sort_keys=True)
    spec = SweepSpec(source, sweep["name"], description, fixed, axes, samples, seed, chunk_size,
                     worst_runs, tuple(across), float(max_sat),
                     hashlib.sha256(canonical.encode()).hexdigest(), heatmap)
    if len(spec) > 10_000_000:
        raise SweepSpecError(f"{source}: {len(spec)} scenarios: more than 10 million")
    return spec


def _draw(rng: np.random.Generator, axis: Axis, n: int) -> list[object]:
    if axis.distribution == "choice":
        return [axis.args[i] for i in rng.integers(len(axis.args), size=n)]
    lo, hi = axis.args
    if axis.distribution == "uniform":
        return [float(x) for x in rng.uniform(lo, hi, size=n)]
    if axis.distribution == "log_uniform":
        return [float(x) for x in np.exp(rng.uniform(math.log(lo), math.log(hi), size=n))]
    return [float(x) for x in rng.normal(lo, hi, size=n)]


def settings(spec: SweepSpec) -> list[dict[str, object]]:
    """Every scenario's parameters (the spec's values, not yet resolved to defaults), in
    scenario order: the Monte Carlo sample outermost, then the grid axes as written."""
    rng = np.random.default_rng(spec.seed)
    n = spec.samples or 1
    draws = {a.name: _draw(rng, a, n) for a in spec.random_axes}
    grid = list(itertools.product(*(a.values for a in spec.grid_axes)))
    names = [a.name for a in spec.grid_axes]
    out = []
    for s in range(n):
        sample = {k: v[s] for k, v in draws.items()}
        for combo in grid:
            out.append({**spec.fixed, **sample, **dict(zip(names, combo, strict=True))})
    return out


def _gm_seed(seed: int, index: int) -> int:
    return int(np.random.SeedSequence([seed, index]).generate_state(1)[0])


def resolve(spec: SweepSpec, index: int, given: Mapping[str, object]) -> tuple[Scenario,
                                                                              dict[str, object]]:
    """Scenario `index` and its table row of parameters (every one resolved to its value)."""
    p = {k: (given[k] if k in given else par.default) for k, par in PARAMS.items()}
    law = str(p["controller"])
    vehicle = str(p["vehicle"])
    file = vehicle_file(vehicle)
    base = law_named(law).paper_gains
    g = {}
    for axis in ("x", "y"):
        for k in ("kv", "kp", "ki"):
            v = p[f"{k}_{axis}"] if p[f"{k}_{axis}"] is not None else p[k]
            g[f"{k}_{axis}"] = float(v) if v is not None else getattr(base, f"{k}_{axis}")
    c, w = float(p["gain_scale"]), float(p["bandwidth_scale"])
    for axis in ("x", "y"):
        g[f"kv_{axis}"] *= c * w
        g[f"kp_{axis}"] *= c * w * w
        g[f"ki_{axis}"] *= c * w * w * w
    gains = Gains(**g)
    l_m = p["hand_point_l_m"]
    speed, direction = float(p["current_speed_m_s"]), math.radians(float(
        p["current_direction_deg"]))
    sigma = float(p["gm_sigma_m_s"])
    gm = GaussMarkovParams(sigma, float(p["gm_tau_s"])) if sigma > 0.0 else None
    seed = _gm_seed(spec.seed, index)
    start = file.model.start_eta + np.array([float(p["start_dx_m"]), float(p["start_dy_m"]),
                                             float(p["start_dpsi_rad"])])
    mission = None if p["mission"] is None else _mission(str(p["mission"]))
    wp_speed = p["wp_speed_m_s"]
    sc = Scenario(
        vehicle=vehicle, law=law, trajectory=str(p["trajectory"]), mission=mission,
        wp_speed_m_s=None if wp_speed is None else float(wp_speed),
        speed_scale=float(p["speed_scale"]), gains=gains,
        hand_point_l_m=None if l_m is None else float(l_m), model=str(p["model"]),
        eq42_factor=bool(p["eq42_factor"]), anti_windup=bool(p["anti_windup"]),
        current_ned_m_s=(speed * math.cos(direction), speed * math.sin(direction)),
        gauss_markov=gm, seed=seed, start=(float(start[0]), float(start[1]), float(start[2])))
    row: dict[str, object] = {"index": index, "seed": seed}
    for k in PARAMS:
        if k not in GAIN_KEYS and k not in MISSION_KEYS:
            row[k] = p[k]
    row["hand_point_l_m"] = file.control.hand_point_l_m if l_m is None else float(l_m)
    if mission is not None:  # columns of a spec that flies a mission; trajectory: its name
        row |= {"trajectory": sc.reference_name, "mission": str(p["mission"]),
                "wp_speed_m_s": param_values(sc)["WP_SPEED"]}
    for k, v in g.items():
        row[f"gain_{k}"] = v
    row["limit_u_N"] = file.model.max_surge_force_N
    row["limit_r_Nm"] = file.model.max_yaw_moment_Nm
    return sc, row


def _heatmap(source: str, raw: object, axes_raw: Mapping[str, Any]) -> tuple[str, ...]:
    """report.heatmap: two different swept parameters whose values are numbers on a grid."""
    if raw == []:
        return ()
    grid = [k for k, v in axes_raw.items()
            if isinstance(v, list) and v and all(isinstance(x, int | float)
                                                 and not isinstance(x, bool) for x in v)]
    if not (isinstance(raw, list) and len(raw) == 2 and raw[0] != raw[1]
            and all(a in grid for a in raw)):
        raise SweepSpecError(f"{source}: report.heatmap must name two different numeric grid "
                             f"axes (here: {', '.join(grid) or 'none'}), got {raw!r}")
    return tuple(axis_column(a) for a in raw)


def axis_column(name: str) -> str:
    """The table column that holds a swept parameter (gains: the value applied, per axis)."""
    if name in ("kv", "kp", "ki"):
        return f"gain_{name}_x"
    if name in GAIN_KEYS:
        return f"gain_{name}"
    return name
