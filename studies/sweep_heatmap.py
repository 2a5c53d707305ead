"""The sweep's heat maps: the worst settle time over two swept axes, one map per controller.

A cell is one pair of values of the two axes; its value is taken over every other axis (and every
Monte Carlo sample) of the runs in it: the worst settle time (0.05 m) when all of them settle,
else the share that does. Settled cells are coloured by their worst settle time on viridis
(dark fast, yellow slow, one scale for every map of the sweep, so the maps can be compared cell
by cell); a cell with a run that does not settle is grey, its label the share that settles
("50 %").

The map is drawn as an image (one pixel per cell, nearest-neighbour magnified) in a 2D view with
the cells' labels and both axes' tick labels as points: x = the first axis to the right, y = the
second, upwards. A sweep with fewer than two numeric swept axes has no heat map.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

# viridis at 0, 1/4, 1/2, 3/4, 1 (matplotlib's published anchors), interpolated linearly
_VIRIDIS = np.array([[0x44, 0x01, 0x54], [0x3B, 0x52, 0x8B], [0x21, 0x91, 0x8C],
                     [0x5E, 0xC9, 0x62], [0xFD, 0xE7, 0x25]], dtype=float)
NOT_SETTLED_RGB = (200, 200, 200)
MAX_CELLS_PER_AXIS = 24


@dataclass(frozen=True)
class HeatMap:
    """One map: the cells' values (rows: y values ascending; columns: x values ascending)."""

    title: str
    x_column: str
    y_column: str
    x_values: np.ndarray
    y_values: np.ndarray
    worst_settle_s: np.ndarray  # [ny, nx]; nan where a run does not settle or the cell is empty
    settled_share: np.ndarray  # [ny, nx]; nan where the cell is empty


def viridis(t: np.ndarray) -> np.ndarray:
    """RGB (uint8) of viridis at t in [0, 1] (clipped; NaN as 0)."""
    s = np.clip(np.nan_to_num(np.asarray(t, dtype=float)), 0.0, 1.0) * (len(_VIRIDIS) - 1)
    k = np.minimum(np.floor(s).astype(int), len(_VIRIDIS) - 2)
    f = (s - k)[..., None]
    return np.rint((1.0 - f) * _VIRIDIS[k] + f * _VIRIDIS[k + 1]).astype(np.uint8)


def heatmap_columns(given: Sequence[str], numeric: Sequence[str]) -> tuple[str, str] | None:
    """The two columns mapped: the spec's [report] heatmap, else the first two numeric axes."""
    if given:
        return given[0], given[1]
    return (numeric[0], numeric[1]) if len(numeric) >= 2 else None


def heat_maps(table: pa.Table, x_column: str, y_column: str) -> list[HeatMap]:
    """One map per controller in the table (side by side in the view), each over all its runs."""
    controllers = table.column("controller").to_pylist()
    x_all = table.column(x_column).to_numpy(zero_copy_only=False).astype(float)
    y_all = table.column(y_column).to_numpy(zero_copy_only=False).astype(float)
    settle = table.column("settle_time_s").to_numpy()
    xs, ys = np.unique(x_all), np.unique(y_all)
    if len(xs) > MAX_CELLS_PER_AXIS or len(ys) > MAX_CELLS_PER_AXIS:
        raise ValueError(f"heat map {x_column} x {y_column}: {len(xs)} x {len(ys)} values; at "
                         f"most {MAX_CELLS_PER_AXIS} per axis (a grid axis, not a distribution)")
    col, row = np.searchsorted(xs, x_all), np.searchsorted(ys, y_all)
    maps = []
    for name in sorted(set(controllers)):
        mine = np.array([c == name for c in controllers])
        worst = np.full((len(ys), len(xs)), math.nan)
        share = np.full((len(ys), len(xs)), math.nan)
        for j in range(len(ys)):
            for i in range(len(xs)):
                s = settle[mine & (row == j) & (col == i)]
                if len(s) == 0:
                    continue
                share[j, i] = float(np.mean(~np.isnan(s)))
                if share[j, i] == 1.0:
                    worst[j, i] = float(np.max(s))
        maps.append(HeatMap(f"{name.upper()}: worst settle (0.05 m) [s]", x_column,
                            y_column, xs, ys, worst, share))
    return maps


def scale_s(maps: Sequence[HeatMap]) -> tuple[float, float]:
    """The colour scale's ends, shared by all maps: the fastest and slowest settled cells."""
    values = np.concatenate([m.worst_settle_s.ravel() for m in maps] or [np.empty(0)])
    values = values[~np.isnan(values)]
    if len(values) == 0:
        return 0.0, 1.0
    lo, hi = float(values.min()), float(values.max())
    return lo, hi if hi > lo else lo + 1.0


def cell_rgb(hm: HeatMap, lo_s: float, hi_s: float) -> np.ndarray:
    """The image: [ny, nx, 3] uint8, the top row the largest y value (y upwards)."""
    rgb = viridis((hm.worst_settle_s - lo_s) / (hi_s - lo_s))
    rgb[np.isnan(hm.worst_settle_s)] = NOT_SETTLED_RGB
    return rgb[::-1]


def cell_label(worst_s: float, share: float) -> str:
    if math.isnan(share):
        return ""
    if share == 1.0:
        return f"{worst_s:.0f} s"
    return f"{100.0 * share:.0f} %"


def log_heat_map(rec, path: str, hm: HeatMap, lo_s: float, hi_s: float) -> None:
    """The image at `path`/cells, the labels at `path`/labels, the ticks at `path`/ticks."""
    import rerun as rr

    ny, nx = hm.worst_settle_s.shape
    rec.log(f"{path}/cells", rr.Image(cell_rgb(hm, lo_s, hi_s)), static=True)
    centres, labels = [], []
    for j in range(ny):
        for i in range(nx):
            centres.append((i + 0.5, ny - j - 0.5))
            labels.append(cell_label(hm.worst_settle_s[j, i], hm.settled_share[j, i]))
    rec.log(f"{path}/labels", rr.Points2D(centres, labels=labels, radii=[0.01],
                                          colors=[(255, 255, 255)], show_labels=True),
            static=True)
    ticks = [(i + 0.5, ny + 0.35) for i in range(nx)] + [(-0.5, ny - j - 0.5) for j in range(ny)]
    tick_labels = [f"{v:.3g}" for v in hm.x_values] + [f"{v:.3g}" for v in hm.y_values]
    ticks += [(nx / 2.0, ny + 0.8), (-0.5, -0.4)]
    tick_labels += [f"{hm.x_column} →", f"↑ {hm.y_column}"]
    rec.log(f"{path}/ticks", rr.Points2D(ticks, labels=tick_labels, radii=[0.01],
                                         colors=[(0, 0, 0)], show_labels=True), static=True)
